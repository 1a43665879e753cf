"""Physical parameters of the SIP+FBM (Table 1 of the paper), with TOML I/O."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Final, Mapping

import numpy as np

from ._checks import real
from .errors import ParameterError

#: Order of the parameters in the flat array passed to the generated kernels.
PARAM_NAMES: Final = (
    "L", "lc1", "lc2", "lc3", "lc4", "m1", "m2", "m3", "m4",
    "I1", "I2", "I3", "I4", "lcp", "mp", "Ipx", "Ipz", "g",
)

_LINK_COM = ("lc1", "lc2", "lc3", "lc4")
#: Largest accepted value of each kind, SI: far beyond any bench-top rig, small
#: enough that the model's arithmetic cannot overflow (a hostile file gets an
#: error naming the field, not an inf deep inside the dynamics).
_UPPER = {"m": 1e4, "kg": 1e4, "kg m^2": 1e4, "m/s^2": 1e3}
_UNITS: Final = {
    "L": "m", "lc1": "m", "lc2": "m", "lc3": "m", "lc4": "m", "lcp": "m",
    "m1": "kg", "m2": "kg", "m3": "kg", "m4": "kg", "mp": "kg",
    "I1": "kg m^2", "I2": "kg m^2", "I3": "kg m^2", "I4": "kg m^2",
    "Ipx": "kg m^2", "Ipz": "kg m^2", "g": "m/s^2",
}


@dataclass(frozen=True)
class Parameters:
    """Physical parameters of the rig, SI units; defaults are Table 1 of the paper.

    Attributes
    ----------
    L : float
        Length of each of the four moving links of the five-bar, m. The base
        joints are at (0, 0) and (2 L, 0).
    lc1, lc2, lc3, lc4 : float
        Distance from the proximal joint of link i to its centre of mass, m
        (links 1 and 4 are actuated; link 2 carries the pendulum).
    m1, m2, m3, m4 : float
        Link masses, kg.
    I1, I2, I3, I4 : float
        Link inertias about the vertical axis through the centre of mass, kg m^2.
    lcp : float
        Distance from the universal joint to the pendulum's centre of mass, m.
    mp : float
        Pendulum mass, kg.
    Ipx : float
        Pendulum inertia about a transverse axis through its centre of mass, kg m^2.
    Ipz : float
        Pendulum inertia about its own long axis, kg m^2 (Table 1 calls it Ipy).
    g : float
        Gravitational acceleration, m/s^2 (not in Table 1; 9.81 assumed).
    """

    L: float = 0.127
    lc1: float = 0.047
    lc2: float = 0.069
    lc3: float = 0.062
    lc4: float = 0.045
    m1: float = 0.126
    m2: float = 0.08535
    m3: float = 0.063
    m4: float = 0.121
    I1: float = 0.0017
    I2: float = 0.00001
    I3: float = 0.00001
    I4: float = 0.0014
    lcp: float = 0.155
    mp: float = 0.125
    Ipx: float = 0.0017
    Ipz: float = 0.000003
    g: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            unit = _UNITS[f.name]
            value = real(getattr(self, f.name), f"parameter {f.name!r}", error=ParameterError, unit=unit,
                         positive=f.name != "g", minimum=0.0 if f.name == "g" else None)
            object.__setattr__(self, f.name, value)
            upper = _UPPER[unit]
            if value > upper:  # plausibility, not a number check: its own message
                raise ParameterError(
                    f"parameter {f.name!r} = {value!r} {unit} is implausibly large (at most {upper:g})"
                )
        for name in _LINK_COM:
            value = getattr(self, name)
            if value > self.L:
                raise ParameterError(
                    f"parameter {name!r} = {value!r} m puts the centre of mass outside its link "
                    f"(0 < {name} <= L = {self.L!r} m)"
                )

    # ------------------------------------------------------------------ arrays
    def as_array(self) -> np.ndarray:
        """The parameters as a float array in the order of :data:`PARAM_NAMES`.

        Returns
        -------
        numpy.ndarray, shape (18,)
        """
        return np.array([getattr(self, name) for name in PARAM_NAMES], dtype=float)

    def replace(self, **changes: float) -> "Parameters":
        """A copy with some fields changed, validated like the constructor.

        Parameters
        ----------
        **changes : float
            New values by field name, SI units (see the class docstring).

        Returns
        -------
        Parameters

        Raises
        ------
        ParameterError
            On an unknown field or an invalid value.
        """
        return Parameters.from_dict({**asdict(self), **changes})

    # -------------------------------------------------------------------- TOML
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "parameters") -> "Parameters":
        """Build from a mapping; missing keys keep Table 1's values.

        Parameters
        ----------
        data : Mapping
            ``{field name: value}``, SI units.
        source : str, optional
            Where ``data`` came from (a file name), put in front of error messages.

        Returns
        -------
        Parameters

        Raises
        ------
        ParameterError
            On an unknown key or an invalid value (the message names it).
        """
        if not isinstance(data, Mapping):
            raise ParameterError(f"{source}: expected a table of parameters, got {type(data).__name__}")
        unknown = sorted(set(data) - set(PARAM_NAMES))
        if unknown:
            raise ParameterError(
                f"{source}: unknown parameter {unknown[0]!r} (known: {', '.join(PARAM_NAMES)})"
            )
        try:
            return cls(**dict(data))
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> "Parameters":
        """Load from a TOML file.

        The file holds ``name = value`` pairs at top level, or in a
        ``[parameters]`` table; fields it does not set keep Table 1's values.

        Parameters
        ----------
        path : str or pathlib.Path
            The TOML file.

        Returns
        -------
        Parameters

        Raises
        ------
        ParameterError
            If the file cannot be read or parsed, or holds an invalid value.
        """
        from ._toml import read_toml

        data = read_toml(path, ParameterError, "parameter file")
        if set(data) == {"parameters"}:
            data = data["parameters"]
        return cls.from_dict(data, source=str(path))

    def to_toml(self) -> str:
        """The parameters as TOML text (every field, SI units in comments)."""
        lines = ["# sipfbm parameters, SI units"]
        for name in PARAM_NAMES:
            lines.append(f"{name} = {getattr(self, name)!r}  # {_UNITS[name]}")
        return "\n".join(lines) + "\n"

    def save_toml(self, path: str | Path) -> None:
        """Write :meth:`to_toml` to a file.

        Parameters
        ----------
        path : str or pathlib.Path
            The file, overwritten (UTF-8).
        """
        Path(path).write_text(self.to_toml(), encoding="utf-8")
