"""Physical parameters of the SIP+FBM (Table 1 of the paper), with TOML I/O."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Final, Mapping

import numpy as np

from sipfbm.core.checks import real
from sipfbm.core.errors import ParameterError

#: Order of the parameters in the flat array passed to the generated kernels.
PARAM_NAMES: Final = (
    "L", "lc1", "lc2", "lc3", "lc4", "m1", "m2", "m3", "m4",
    "I1", "I2", "I3", "I4", "lcp", "mp", "Ipx", "Ipz", "g",
)

#: The six coordinates of rho, as in :data:`sipfbm.core.state.RHO_NAMES` (written here too: params imports no
#: module of the model; a test pins the two together).
_RHO = ("q1", "beta1", "phi", "theta", "q2", "beta2")
#: Viscous friction coefficient at each coordinate of rho, N m s/rad.
VISCOUS_NAMES: Final = tuple("b_" + n for n in _RHO)
#: Coulomb friction level at each coordinate of rho, N m (smoothed: ``Fc tanh(rhod / v_s)``).
COULOMB_NAMES: Final = tuple("Fc_" + n for n in _RHO)
#: Rotor (and coupling) inertia reflected at q1 and q2, kg m^2.
ROTOR_NAMES: Final = ("Jr1", "Jr2")
#: The model extensions, all zero in Table 1's model, in the order of :meth:`Parameters.extensions`
#: (then ``v_s``, the Coulomb smoothing rate): friction, rotor inertia, the actuator lag.
EXTENSION_NAMES: Final = VISCOUS_NAMES + COULOMB_NAMES + ROTOR_NAMES + ("T_act",)
#: Default smoothing rate of the Coulomb terms, rad/s (that of the identification's regressor).
DEFAULT_V_S: Final = 0.05

_LINK_COM = ("lc1", "lc2", "lc3", "lc4")
#: Largest accepted value of each kind, SI: far beyond any bench-top rig, small
#: enough that the model's arithmetic cannot overflow (a hostile file gets an
#: error naming the field, not an inf deep inside the dynamics).
_UPPER = {"m": 1e4, "kg": 1e4, "kg m^2": 1e4, "m/s^2": 1e3, "N m s/rad": 1e4, "N m": 1e4, "s": 1e3,
          "rad/s": 1e4}
_UNITS: Final = {
    "L": "m", "lc1": "m", "lc2": "m", "lc3": "m", "lc4": "m", "lcp": "m",
    "m1": "kg", "m2": "kg", "m3": "kg", "m4": "kg", "mp": "kg",
    "I1": "kg m^2", "I2": "kg m^2", "I3": "kg m^2", "I4": "kg m^2",
    "Ipx": "kg m^2", "Ipz": "kg m^2", "g": "m/s^2",
    **{n: "N m s/rad" for n in VISCOUS_NAMES}, **{n: "N m" for n in COULOMB_NAMES},
    "Jr1": "kg m^2", "Jr2": "kg m^2", "T_act": "s", "v_s": "rad/s",
}
#: Every field, in the dataclass's order.
_ALL_NAMES: Final = PARAM_NAMES + EXTENSION_NAMES + ("v_s",)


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
    b_q1, b_beta1, b_phi, b_theta, b_q2, b_beta2 : float
        Viscous friction at each coordinate of rho (:data:`sipfbm.core.state.RHO_NAMES`: the two base
        joints, the two elbows, the pendulum's two axes), N m s/rad, >= 0; default 0. Generalized
        force ``-b rhod`` at that coordinate.
    Fc_q1, Fc_beta1, Fc_phi, Fc_theta, Fc_q2, Fc_beta2 : float
        Coulomb friction at each coordinate of rho, N m, >= 0; default 0. Smoothed for
        integration: generalized force ``-Fc tanh(rhod / v_s)``.
    Jr1, Jr2 : float
        Rotor (and coupling, gearbox) inertia reflected at the actuated joints q1 and q2,
        kg m^2, >= 0; default 0. Added to the full-coordinate inertia at (q1, q1) and (q2, q2).
    T_act : float
        Time constant of a first-order lag between commanded and applied torque (the current
        loop), s, >= 0; default 0 (no lag).
    v_s : float
        Smoothing rate of the Coulomb terms, rad/s, > 0; default 0.05 (that of the
        identification's regressor). Below about ``v_s`` the Coulomb force is viscous-like
        (slope ``Fc / v_s``); at ``|rhod| = 3 v_s`` it is 99.5 % of ``Fc``. No stiction.

    Notes
    -----
    Table 1's model is the one with every extension zero (the default): then :attr:`extended`
    is False and every path computes exactly what it did without them. Every part takes an
    extended rig: :class:`sipfbm.SIPFBM`, :func:`sipfbm.simulate`, the sweep, the benchmark, the
    Gymnasium environments, the simulated rig of ``sipfbm run``, and the CasADi model of ``plan``,
    TVLQR and the NMPC. What a part cannot carry it refuses by name (:meth:`require_table_model`):
    the CasADi model has no actuator-lag state, and continuous control of an extended rig takes an
    LQRController only. The linearization includes the rotors and viscous friction, and leaves out
    Coulomb friction and the lag (:func:`sipfbm.model.linearization.design_notes` says so).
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
    b_q1: float = 0.0
    b_beta1: float = 0.0
    b_phi: float = 0.0
    b_theta: float = 0.0
    b_q2: float = 0.0
    b_beta2: float = 0.0
    Fc_q1: float = 0.0
    Fc_beta1: float = 0.0
    Fc_phi: float = 0.0
    Fc_theta: float = 0.0
    Fc_q2: float = 0.0
    Fc_beta2: float = 0.0
    Jr1: float = 0.0
    Jr2: float = 0.0
    T_act: float = 0.0
    v_s: float = DEFAULT_V_S

    def __post_init__(self) -> None:
        for f in fields(self):
            unit = _UNITS[f.name]
            nonneg = f.name == "g" or f.name in EXTENSION_NAMES
            value = real(getattr(self, f.name), f"parameter {f.name!r}", error=ParameterError, unit=unit,
                         positive=not nonneg, minimum=0.0 if nonneg else None)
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

    def extensions(self) -> tuple[float, ...]:
        """The model extensions and the smoothing rate as a tuple of 16 floats, the ``x`` of the extended paths.

        Returns
        -------
        tuple of float, length 16
            :data:`EXTENSION_NAMES` (``b_*`` N m s/rad, ``Fc_*`` N m, ``Jr1, Jr2`` kg m^2, ``T_act`` s),
            then ``v_s`` (rad/s).
        """
        return tuple(float(getattr(self, name)) for name in EXTENSION_NAMES) + (float(self.v_s),)

    @property
    def extended(self) -> bool:
        """Whether any model extension (friction, rotor inertia, actuator lag) is non-zero."""
        return any(getattr(self, name) != 0.0 for name in EXTENSION_NAMES)

    def extensions_set(self) -> tuple[str, ...]:
        """The names of the non-zero extensions, in the order of :data:`EXTENSION_NAMES`.

        Returns
        -------
        tuple of str
        """
        return tuple(name for name in EXTENSION_NAMES if getattr(self, name) != 0.0)

    def require_table_model(self, what: str, *, allow: tuple[str, ...] = ()) -> None:
        """Refuse the extensions a path does not simulate, naming the first one.

        Parameters
        ----------
        what : str
            The path, for the message (e.g. ``"the lockstep lanes"``).
        allow : tuple of str, optional
            Extensions the path does simulate.

        Raises
        ------
        ParameterError
            If an extension outside ``allow`` is non-zero (``exc.names`` holds them).
        """
        bad = tuple(n for n in self.extensions_set() if n not in allow)
        if bad:
            exc = ParameterError(
                f"parameter {bad[0]!r} = {getattr(self, bad[0])!r} {_UNITS[bad[0]]}: {what} do not model "
                f"{_kind(bad[0])}; set it to 0 or use a path that does (sipfbm.simulate, the sweep, the benchmark, "
                f"sipfbm run's sim rig)"
            )
            exc.names = bad
            raise exc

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
        unknown = sorted(set(data) - set(_ALL_NAMES))
        if unknown:
            raise ParameterError(
                f"{source}: unknown parameter {unknown[0]!r} (known: {', '.join(_ALL_NAMES)})"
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
        from sipfbm.core.tomlfiles import read_toml

        data = read_toml(path, ParameterError, "parameter file")
        if set(data) == {"parameters"}:
            data = data["parameters"]
        return cls.from_dict(data, source=str(path))

    def to_toml(self) -> str:
        """The parameters as TOML text (SI units in comments): Table 1's fields, then the non-zero extensions."""
        lines = ["# sipfbm parameters, SI units"]
        extra = self.extensions_set() + (("v_s",) if self.extended or self.v_s != DEFAULT_V_S else ())
        for name in PARAM_NAMES + extra:
            lines.append(f"{name} = {getattr(self, name)!r}  # {_UNITS[name]}")
        return "\n".join(lines) + "\n"

    def save_toml(self, path: str | Path) -> None:
        """Write :meth:`to_toml` to a file.

        Parameters
        ----------
        path : str or pathlib.Path
            The file, replaced through a temporary file and a rename (UTF-8).

        Raises
        ------
        sipfbm.core.outputs.OutputError
            ``path`` is not a regular file, or cannot be written (the file there before is intact).
        """
        from sipfbm.core.outputs import write_text

        write_text(path, self.to_toml())


def _kind(name: str) -> str:
    """What an extension field is, in words."""
    if name.startswith("b_"):
        return "viscous friction"
    if name.startswith("Fc_"):
        return "Coulomb friction"
    return "rotor inertia" if name.startswith("Jr") else "an actuator lag"
