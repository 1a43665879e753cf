"""Calibration of a Comedi rig: channels, encoder scales, drive gains, and the pure conversions.

Everything here is independent of the ``comedi`` module, so the arithmetic of
the hardware backend (:mod:`sipfbm.realtime.comedi`) can be tested without a
board. A :class:`Calibration` is loaded from TOML (see
``calibration-example.toml`` beside this module and ``docs/comedi.md``)::

    device = "/dev/comedi0"

    [encoders.q1]            # one table each for q1, phi, theta, q2
    subdevice = 5            # the s626 counter subdevice
    channel = 0
    counts_per_rev = 512     # counts per revolution of the JOINT
    sign = 1                 # +1 or -1
    offset = 0.0             # rad: the joint angle when the counter reads 0

    [drives.tau1]            # one table each for tau1, tau2
    subdevice = 1            # the s626 analog-output subdevice
    channel = 0
    volts_per_amp = 1.0      # command volts per amp of motor current
    torque_constant = 0.0071 # N m / A (motor)
    gear_ratio = 1.0         # joint torque per motor torque (default 1)
    sign = 1
    voltage_limit = 10.0     # V (default 10)
    # range = 0              # comedi range index (default: comedi_find_range)

    [drives.tau1.enable]     # optional: digital line to the drive's enable input
    subdevice = 2
    channel = 0
    active_level = 1         # 1: high enables, 0: low enables

Conversions (all vectorised with NumPy)
---------------------------------------
============================  ==================================================
:func:`counts_to_angle`       counter counts -> joint angle, rad
:func:`angle_to_counts`       joint angle, rad -> counts (float, not rounded)
:func:`unwrap_counts`         raw n-bit counter values -> continuous counts
:func:`torque_to_volts`       joint torque, N m -> command voltage, V (clipped)
:func:`volts_to_torque`       command voltage, V -> joint torque, N m
:func:`volts_to_raw`          V -> raw DAC code, comedi's ``comedi_from_phys``
:func:`raw_to_volts`          raw code -> V, comedi's ``comedi_to_phys``
============================  ==================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Mapping, NamedTuple

import numpy as np

from sipfbm.core.checks import real
from sipfbm.core.errors import SipfbmError, StateError

#: Encoders in the order of :attr:`sipfbm.realtime.plant.Reading.angles`.
ENCODER_NAMES: Final = ("q1", "phi", "theta", "q2")
#: Drives in the order of the torque vector passed to ``Plant.write``.
DRIVE_NAMES: Final = ("tau1", "tau2")
#: Default Comedi device file.
DEFAULT_DEVICE: Final = "/dev/comedi0"
#: The example calibration shipped beside this module (placeholder numbers; see docs/comedi.md).
EXAMPLE_PATH: Final = Path(__file__).with_name("calibration-example.toml")

_TWO_PI: Final = 2.0 * math.pi


class CalibrationError(SipfbmError, ValueError):
    """A calibration (or calibration file) is invalid.

    Attributes
    ----------
    key : str or None
        Dotted name of the offending key, e.g. ``"encoders.q2.offset"``.
    detail : str
        What is wrong with it.
    source : str or None
        The file (or other origin) the calibration came from.
    """

    def __init__(self, detail: str, *, key: str | None = None, source: str | None = None) -> None:
        self.key = key
        self.detail = detail
        self.source = source
        text = detail if key is None else f"key {key!r} {detail}"
        if source is not None:
            text = f"{source}: {text}"
        super().__init__(text)

    def within(self, prefix: str | None = None, source: str | None = None) -> "CalibrationError":
        """The same error with its key placed under ``prefix`` and its origin set.

        Parameters
        ----------
        prefix : str, optional
            Dotted name of the table the key sits in (``"encoders.q2"``).
        source : str, optional
            The file the calibration came from; default the error's own.

        Returns
        -------
        CalibrationError
        """
        key = self.key
        if prefix is not None:
            key = prefix if key is None else f"{prefix}.{key}"
        return CalibrationError(self.detail, key=key, source=source if source is not None else self.source)


# ----------------------------------------------------------------- validation
def _calibration_error(key: str, detail: str) -> CalibrationError:
    return CalibrationError(detail, key=key)


def _integer(value: Any, key: str, *, minimum: int | None = 0) -> int:
    return real(value, key, error=_calibration_error, integer=True, minimum=minimum)


def _number(value: Any, key: str, unit: str, *, positive: bool = False) -> float:
    return real(value, key, error=_calibration_error, unit=unit, positive=positive)


def _sign(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) not in (1, -1):
        raise CalibrationError(f"must be +1 or -1, got {value!r}", key=key)
    return int(value)


def _table(data: Any, key: str | None) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise CalibrationError(f"must be a table, got {type(data).__name__}", key=key)
    return data


def _check_keys(data: Mapping[str, Any], required: tuple[str, ...], optional: tuple[str, ...]) -> None:
    for name in data:
        if name not in required and name not in optional:
            raise CalibrationError(
                f"is unknown (known: {', '.join(required + optional)})", key=str(name)
            )
    for name in required:
        if name not in data:
            raise CalibrationError("is missing", key=name)


# ---------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class Encoder:
    """One incremental encoder, read through a Comedi counter channel.

    Attributes
    ----------
    subdevice : int
        Comedi counter subdevice (5 on the Sensoray 626).
    channel : int
        Counter channel (0-5 on the Sensoray 626: 0A, 1A, 2A, 0B, 1B, 2B).
    counts_per_rev : float
        Counts per revolution **of the measured joint**: encoder lines per
        revolution of the encoder shaft, times the counter's decoding
        multiplier (1 with the mainline ``s626`` driver, which programs x1),
        times the gear ratio between the encoder shaft and the joint (encoder
        revolutions per joint revolution; 1 when the encoder sits on the joint).
    sign : int
        +1 if increasing counts mean an increasing joint angle (the sense of
        :mod:`sipfbm.core.state`), -1 otherwise.
    offset : float
        The joint angle when the counter reads 0, rad. The backend loads 0 into
        every counter at ``open()``, so this is the joint angle the rig holds when
        it is opened (e.g. pi/2 for q2 on a rig homed at the paper's equilibrium).
    """

    subdevice: int
    channel: int
    counts_per_rev: float
    sign: int
    offset: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "subdevice", _integer(self.subdevice, "subdevice"))
        object.__setattr__(self, "channel", _integer(self.channel, "channel"))
        object.__setattr__(self, "counts_per_rev",
                           _number(self.counts_per_rev, "counts_per_rev", "counts/rev", positive=True))
        object.__setattr__(self, "sign", _sign(self.sign, "sign"))
        object.__setattr__(self, "offset", _number(self.offset, "offset", "rad"))

    @property
    def rad_per_count(self) -> float:
        """Resolution of the joint angle, rad per count (unsigned)."""
        return _TWO_PI / self.counts_per_rev

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Encoder":
        """Build from a table with keys ``subdevice, channel, counts_per_rev, sign, offset``.

        Parameters
        ----------
        data : Mapping
            The table, as parsed from TOML.

        Raises
        ------
        CalibrationError
            On a missing, unknown or invalid key (the error's ``key`` names it).
        """
        data = _table(data, None)
        _check_keys(data, ("subdevice", "channel", "counts_per_rev", "sign", "offset"), ())
        return cls(**dict(data))


@dataclass(frozen=True)
class EnableLine:
    """A digital output wired to a drive's enable (or inhibit) input.

    Attributes
    ----------
    subdevice : int
        Comedi digital subdevice (DO or DIO; 2, 3 or 4 on the Sensoray 626).
    channel : int
        Line in that subdevice.
    active_level : int
        The level (1 high, 0 low) that ENABLES the drive. An active-low inhibit
        input wired straight to the line needs ``active_level = 1`` (high = not
        inhibited); check your wiring.
    """

    subdevice: int
    channel: int
    active_level: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "subdevice", _integer(self.subdevice, "subdevice"))
        object.__setattr__(self, "channel", _integer(self.channel, "channel"))
        level = self.active_level
        if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or int(level) not in (0, 1):
            raise CalibrationError(f"must be 0 or 1, got {level!r}", key="active_level")
        object.__setattr__(self, "active_level", int(level))

    @property
    def inactive_level(self) -> int:
        """The level that disables the drive."""
        return 1 - self.active_level

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "EnableLine":
        """Build from a table with keys ``subdevice, channel`` and optional ``active_level``.

        Parameters
        ----------
        data : Mapping
            The table, as parsed from TOML.

        Raises
        ------
        CalibrationError
            On a missing, unknown or invalid key (the error's ``key`` names it).
        """
        data = _table(data, None)
        _check_keys(data, ("subdevice", "channel"), ("active_level",))
        return cls(**dict(data))


@dataclass(frozen=True)
class Drive:
    """One servo amplifier in current (torque) mode, commanded by an analog output.

    The joint torque ``tau`` (N m) becomes the command voltage

    .. math:: v = \\mathrm{sign} \\cdot \\frac{\\tau}{N K_t} \\cdot k_{VA},

    clipped to ``+-voltage_limit``, with N = ``gear_ratio``, K_t =
    ``torque_constant`` and k_VA = ``volts_per_amp``.

    Attributes
    ----------
    subdevice : int
        Comedi analog-output subdevice (1 on the Sensoray 626).
    channel : int
        Output channel (0-3 on the Sensoray 626).
    volts_per_amp : float
        Command volts per amp of motor current, V/A: the inverse of the
        amplifier's current-mode gain (AMC data sheets give it in A/V, set by
        the drive's reference-gain potentiometer; measure it on your drive).
    torque_constant : float
        Motor torque constant K_t, N m/A (the data sheet's k_M in mN m/A, / 1000).
    gear_ratio : float
        Joint torque per motor torque (1 for direct drive, the default).
    sign : int
        +1 if a positive voltage produces a positive joint torque (the sense of
        :mod:`sipfbm.core.state`), -1 otherwise.
    voltage_limit : float
        Largest command magnitude, V (default 10, the Sensoray 626's +-10 V range).
        Commands beyond it are clipped and reported.
    range : int or None
        Comedi range index of the output; None (default): the smallest range
        holding ``+-voltage_limit`` (``comedi_find_range``).
    enable : EnableLine or None
        Optional digital line driving the amplifier's enable/inhibit input.
    """

    subdevice: int
    channel: int
    volts_per_amp: float
    torque_constant: float
    sign: int
    gear_ratio: float = 1.0
    voltage_limit: float = 10.0
    range: int | None = None
    enable: EnableLine | None = field(default=None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "subdevice", _integer(self.subdevice, "subdevice"))
        object.__setattr__(self, "channel", _integer(self.channel, "channel"))
        object.__setattr__(self, "volts_per_amp", _number(self.volts_per_amp, "volts_per_amp", "V/A", positive=True))
        object.__setattr__(self, "torque_constant",
                           _number(self.torque_constant, "torque_constant", "N m/A", positive=True))
        object.__setattr__(self, "sign", _sign(self.sign, "sign"))
        object.__setattr__(self, "gear_ratio", _number(self.gear_ratio, "gear_ratio", "1", positive=True))
        object.__setattr__(self, "voltage_limit", _number(self.voltage_limit, "voltage_limit", "V", positive=True))
        if self.range is not None:
            object.__setattr__(self, "range", _integer(self.range, "range"))
        if self.enable is not None and not isinstance(self.enable, EnableLine):
            raise CalibrationError(f"must be an EnableLine, got {type(self.enable).__name__}", key="enable")

    @property
    def newton_metres_per_volt(self) -> float:
        """Joint torque per command volt, N m/V (unsigned)."""
        return self.gear_ratio * self.torque_constant / self.volts_per_amp

    @property
    def torque_limit(self) -> float:
        """Largest joint torque the voltage limit lets through, N m."""
        return self.voltage_limit * self.newton_metres_per_volt

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Drive":
        """Build from a table (see the module docstring for the keys).

        Parameters
        ----------
        data : Mapping
            The table, as parsed from TOML.

        Raises
        ------
        CalibrationError
            On a missing, unknown or invalid key (the error's ``key`` names it).
        """
        data = dict(_table(data, None))
        _check_keys(data, ("subdevice", "channel", "volts_per_amp", "torque_constant", "sign"),
                    ("gear_ratio", "voltage_limit", "range", "enable"))
        if "enable" in data:
            try:
                data["enable"] = EnableLine.from_dict(_table(data["enable"], None))
            except CalibrationError as exc:
                raise exc.within("enable") from None
        return cls(**data)


@dataclass(frozen=True)
class Calibration:
    """Everything the Comedi backend needs to know about the rig's wiring and scales.

    Attributes
    ----------
    encoders : tuple of 4 Encoder
        q1, phi, theta, q2, in the order of :data:`ENCODER_NAMES`.
    drives : tuple of 2 Drive
        tau1 (on q1) and tau2 (on q2), in the order of :data:`DRIVE_NAMES`.
    device : str
        Comedi device file (default ``/dev/comedi0``).
    """

    encoders: tuple[Encoder, Encoder, Encoder, Encoder]
    drives: tuple[Drive, Drive]
    device: str = DEFAULT_DEVICE

    def __post_init__(self) -> None:
        if not isinstance(self.device, str) or not self.device:
            raise CalibrationError(f"must be a non-empty string (a device path), got {self.device!r}", key="device")
        encoders = tuple(self.encoders)
        if len(encoders) != len(ENCODER_NAMES) or not all(isinstance(e, Encoder) for e in encoders):
            raise CalibrationError(f"must be {len(ENCODER_NAMES)} Encoder objects ({', '.join(ENCODER_NAMES)})",
                                   key="encoders")
        drives = tuple(self.drives)
        if len(drives) != len(DRIVE_NAMES) or not all(isinstance(d, Drive) for d in drives):
            raise CalibrationError(f"must be {len(DRIVE_NAMES)} Drive objects ({', '.join(DRIVE_NAMES)})",
                                   key="drives")
        object.__setattr__(self, "encoders", encoders)
        object.__setattr__(self, "drives", drives)
        _no_shared_channel("encoders", ENCODER_NAMES, encoders)
        _no_shared_channel("drives", DRIVE_NAMES, drives)

    def encoder(self, name: str) -> Encoder:
        """The encoder of a coordinate.

        Parameters
        ----------
        name : str
            One of :data:`ENCODER_NAMES`.

        Returns
        -------
        Encoder
        """
        return self.encoders[ENCODER_NAMES.index(name)]

    def drive(self, name: str) -> Drive:
        """A drive by name.

        Parameters
        ----------
        name : str
            One of :data:`DRIVE_NAMES`.

        Returns
        -------
        Drive
        """
        return self.drives[DRIVE_NAMES.index(name)]

    # -------------------------------------------------------------------- TOML
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "calibration") -> "Calibration":
        """Build from a mapping shaped like the TOML file.

        Parameters
        ----------
        data : Mapping
            Tables ``encoders`` and ``drives`` and an optional ``device``.
        source : str, optional
            Where ``data`` came from (a file name), for error messages.

        Raises
        ------
        CalibrationError
            On a missing, unknown, wrong-typed or invalid key; the message and the
            error's ``key`` attribute name it (e.g. ``drives.tau2.volts_per_amp``).
        """
        try:
            data = _table(data, None)
            _check_keys(data, ("encoders", "drives"), ("device",))
            encoders_table = _table(data["encoders"], "encoders")
            drives_table = _table(data["drives"], "drives")
            try:
                _check_keys(encoders_table, ENCODER_NAMES, ())
            except CalibrationError as exc:
                raise exc.within("encoders") from None
            try:
                _check_keys(drives_table, DRIVE_NAMES, ())
            except CalibrationError as exc:
                raise exc.within("drives") from None
            encoders = []
            for name in ENCODER_NAMES:
                try:
                    encoders.append(Encoder.from_dict(_table(encoders_table[name], None)))
                except CalibrationError as exc:
                    raise exc.within(f"encoders.{name}") from None
            drives = []
            for name in DRIVE_NAMES:
                try:
                    drives.append(Drive.from_dict(_table(drives_table[name], None)))
                except CalibrationError as exc:
                    raise exc.within(f"drives.{name}") from None
            kwargs = {"device": data["device"]} if "device" in data else {}
            return cls(encoders=tuple(encoders), drives=tuple(drives), **kwargs)
        except CalibrationError as exc:
            raise exc.within(source=source) from None

    @classmethod
    def from_toml(cls, path: str | Path) -> "Calibration":
        """Load from a TOML file (keys as in the module docstring and ``docs/comedi.md``).

        Parameters
        ----------
        path : str or pathlib.Path
            The calibration file.

        Raises
        ------
        CalibrationError
            If the file cannot be read or parsed, or holds an invalid key.
        """
        from sipfbm.core.tomlfiles import read_toml

        return cls.from_dict(read_toml(path, CalibrationError, "calibration file"), source=str(path))


def _no_shared_channel(group: str, names: tuple[str, ...], items: tuple) -> None:
    seen: dict[tuple[int, int], str] = {}
    for name, item in zip(names, items):
        where = (item.subdevice, item.channel)
        if where in seen:
            raise CalibrationError(
                f"uses subdevice {where[0]} channel {where[1]}, already used by {group}.{seen[where]}",
                key=f"{group}.{name}",
            )
        seen[where] = name


# ---------------------------------------------------------------- conversions
def counts_to_angle(counts: Any, encoder: Encoder) -> np.ndarray:
    """Joint angle of a (continuous, unwrapped) counter value.

    .. math:: q = \\mathrm{offset} + \\mathrm{sign} \\cdot 2\\pi \\cdot \\mathrm{counts} / \\mathrm{counts\\_per\\_rev}

    Parameters
    ----------
    counts : array_like
        Counter values, counts (any shape; see :func:`unwrap_counts`).
    encoder : Encoder

    Returns
    -------
    numpy.ndarray
        Angles, rad, same shape as ``counts``.
    """
    counts = np.asarray(counts, dtype=float)
    return encoder.offset + encoder.sign * counts * (_TWO_PI / encoder.counts_per_rev)


def angle_to_counts(angle: Any, encoder: Encoder) -> np.ndarray:
    """Counter value of a joint angle: the inverse of :func:`counts_to_angle`.

    Parameters
    ----------
    angle : array_like
        Joint angles, rad.
    encoder : Encoder

    Returns
    -------
    numpy.ndarray
        Counts as floats (not rounded; round for the nearest counter value).
    """
    angle = np.asarray(angle, dtype=float)
    return encoder.sign * (angle - encoder.offset) * (encoder.counts_per_rev / _TWO_PI)


def unwrap_counts(raw: Any, previous_unwrapped: Any | None, bits: int = 24) -> np.ndarray:
    """Continuous counts from raw ``bits``-bit counter values (the 626's are 24-bit).

    The counter wraps modulo ``2**bits``. With a previous unwrapped value, the
    change since then is taken as the one of least magnitude modulo
    ``2**bits``, in ``[-2**(bits-1), 2**(bits-1))``: correct as long as the joint
    turns less than half the counter's range between two reads (2**23 counts on
    the 626, thousands of revolutions). Without one (the first read after the
    counter was loaded with 0), the raw value is read as a two's-complement
    signed number.

    Parameters
    ----------
    raw : array_like of int
        Raw counter values, in ``[0, 2**bits)``.
    previous_unwrapped : array_like of int or None
        Unwrapped counts of the previous read (same shape), or None.
    bits : int
        Counter width, bits (default 24).

    Returns
    -------
    numpy.ndarray of int64
        Unwrapped counts, same shape as ``raw``.

    Raises
    ------
    StateError
        If a raw value is outside ``[0, 2**bits)`` or ``bits`` is not in 1..62.
    """
    if isinstance(bits, bool) or not isinstance(bits, (int, np.integer)) or not 1 <= int(bits) <= 62:
        raise StateError(f"bits must be an integer in 1..62, got {bits!r}")
    modulus = 1 << int(bits)
    half = modulus >> 1
    raw_arr = np.asarray(raw)
    if raw_arr.dtype.kind not in "iu":
        if raw_arr.dtype.kind == "f" and np.all(np.isfinite(raw_arr)) and np.all(raw_arr == np.round(raw_arr)):
            raw_arr = raw_arr.astype(np.int64)
        else:
            raise StateError(f"raw counter values must be integers, got {raw!r}")
    raw_arr = raw_arr.astype(np.int64)
    if np.any(raw_arr < 0) or np.any(raw_arr >= modulus):
        raise StateError(f"raw counter values must be in [0, 2**{int(bits)}), got {raw!r}")
    if previous_unwrapped is None:
        return np.where(raw_arr >= half, raw_arr - modulus, raw_arr)
    prev = np.asarray(previous_unwrapped).astype(np.int64)
    delta = (raw_arr - prev + half) % modulus - half
    return prev + delta


class VoltageCommand(NamedTuple):
    """Result of :func:`torque_to_volts`.

    Attributes
    ----------
    volts : numpy.ndarray
        Command voltages, V, clipped to ``+-voltage_limit``.
    clipped : numpy.ndarray of bool
        True where the unclipped voltage exceeded the limit.
    """

    volts: np.ndarray
    clipped: np.ndarray


def torque_to_volts(tau: Any, drive: Drive) -> VoltageCommand:
    """Command voltage for a joint torque: ``tau / (gear * Kt)`` amps, times volts per amp, signed, clipped.

    Parameters
    ----------
    tau : array_like
        Joint torques, N m (any shape).
    drive : Drive

    Returns
    -------
    VoltageCommand
        ``(volts, clipped)``, both of the shape of ``tau``.

    Raises
    ------
    StateError
        If a torque is not finite (nothing should be sent then).
    """
    tau = np.asarray(tau, dtype=float)
    if not np.all(np.isfinite(tau)):
        raise StateError(f"torque must be finite (N m), got {tau!r}")
    amps = tau / (drive.gear_ratio * drive.torque_constant)
    volts = drive.sign * amps * drive.volts_per_amp
    clipped = np.abs(volts) > drive.voltage_limit
    return VoltageCommand(np.clip(volts, -drive.voltage_limit, drive.voltage_limit), clipped)


def volts_to_torque(volts: Any, drive: Drive) -> np.ndarray:
    """Joint torque a command voltage produces: the inverse of :func:`torque_to_volts` (unclipped).

    Parameters
    ----------
    volts : array_like
        Command voltages, V.
    drive : Drive

    Returns
    -------
    numpy.ndarray
        Joint torques, N m.
    """
    volts = np.asarray(volts, dtype=float)
    return drive.sign * volts / drive.volts_per_amp * drive.torque_constant * drive.gear_ratio


def _limits(range: Any) -> tuple[float, float]:
    """(min, max) of a comedi_range-like object or a 2-sequence."""
    if hasattr(range, "min") and hasattr(range, "max"):
        lo, hi = range.min, range.max
    else:
        try:
            lo, hi = range
        except (TypeError, ValueError):
            raise CalibrationError(f"a range must be (min, max) or have .min and .max, got {range!r}") from None
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise CalibrationError(f"a range needs finite min < max, got ({lo!r}, {hi!r})")
    return lo, hi


def _maxdata(maxdata: Any) -> int:
    if isinstance(maxdata, bool) or not isinstance(maxdata, (int, np.integer)) or int(maxdata) <= 0:
        raise CalibrationError(f"maxdata must be a positive integer, got {maxdata!r}")
    return int(maxdata)


def volts_to_raw(volts: Any, maxdata: int, range: Any) -> np.ndarray:
    """Raw output code of a voltage, as comedilib's ``comedi_from_phys`` computes it.

    .. math:: s = (v - \\min) / (\\max - \\min) \\cdot \\mathrm{maxdata},\\quad
              \\mathrm{raw} = \\lfloor s + 1/2 \\rfloor \\text{ clamped to } [0, \\mathrm{maxdata}]

    Parameters
    ----------
    volts : array_like
        Voltages, V.
    maxdata : int
        Largest raw code of the channel (``comedi_get_maxdata``; 0x3fff on the 626).
    range : comedi_range or (float, float)
        The channel range, V: an object with ``min`` and ``max`` (what
        ``comedi_get_range`` returns) or a ``(min, max)`` pair.

    Returns
    -------
    numpy.ndarray of int64
        Raw codes, same shape as ``volts``.

    Raises
    ------
    CalibrationError
        On an invalid range or maxdata.
    StateError
        On a non-finite voltage.
    """
    lo, hi = _limits(range)
    top = _maxdata(maxdata)
    volts = np.asarray(volts, dtype=float)
    if not np.all(np.isfinite(volts)):
        raise StateError(f"voltage must be finite (V), got {volts!r}")
    s = (volts - lo) / (hi - lo) * top
    return np.clip(np.floor(s + 0.5), 0, top).astype(np.int64)


def raw_to_volts(raw: Any, maxdata: int, range: Any) -> np.ndarray:
    """Voltage of a raw code, as comedilib's ``comedi_to_phys`` computes it: ``min + raw / maxdata * (max - min)``.

    Parameters
    ----------
    raw : array_like of int
        Raw codes.
    maxdata : int
        Largest raw code of the channel.
    range : comedi_range or (float, float)
        The channel range, V.

    Returns
    -------
    numpy.ndarray
        Voltages, V.
    """
    lo, hi = _limits(range)
    top = _maxdata(maxdata)
    raw = np.asarray(raw, dtype=float)
    return lo + raw / top * (hi - lo)
