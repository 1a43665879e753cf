"""The Comedi plant: the real rig through a Sensoray 626 (kernel ``s626`` driver) and comedilib.

:class:`ComediPlant` implements :class:`~sipfbm.realtime.plant.Plant` with
comedilib's synchronous calls, through its SWIG Python bindings (the ``comedi``
module: Debian's ``python3-comedilib``, or built with comedilib; not on PyPI).
The module is imported in :meth:`ComediPlant.open`, never at import time, so
this file imports and its arithmetic tests run on any machine.

What ``open()`` does, in this order:

1. ``comedi.open(device)``; checks the subdevice types (``COMEDI_SUBD_AO`` for
   the drives, ``COMEDI_SUBD_DO``/``COMEDI_SUBD_DIO`` for enable lines,
   ``COMEDI_SUBD_COUNTER`` for the encoders) and channel counts.
2. Drives first, so the outputs are safe before anything else: picks each
   output's range (the calibration's ``range``, else ``comedi.find_range`` for
   ``+-voltage_limit`` V), reads it (``comedi.get_range``) and its maxdata
   (``comedi.get_maxdata``), writes 0 V, configures each enable line as an
   output (``comedi.dio_config``, DIO subdevices only) and drives it to its
   disabling level.
3. Encoders: checks that the counter's maxdata is ``2**n - 1`` (n = 24 on the
   626) and configures the counter. The ``s626`` driver requires every encoder
   channel to be configured before it is read, by an ``INSN_CONFIG``
   instruction (``comedi.do_insn``) whose ``data[0]`` is the value loaded into
   the counter (here 0) and whose chanspec is ``CR_PACK(channel, 0, AREF_OTHER)``;
   the driver then sets counter mode, x1 decoding, latch on read, and enables
   counting. So the counters read 0 in the pose the rig holds at ``open()``,
   and each encoder's ``offset`` is its joint angle in that pose.

``read()`` latches and reads the four counters with ``comedi.data_read``,
unwraps the 24-bit values, converts to rad (:mod:`.calibration`) and stamps the
reading with ``time.perf_counter_ns()`` (the midpoint of the four reads).
``write(tau)`` converts to volts (clipped to each drive's limit, reported in
:attr:`ComediPlant.last_command`) and to raw codes with comedilib's linear
rule, and writes both channels with ``comedi.data_write``.

Every failed comedilib call raises :class:`~sipfbm.realtime.plant.PlantError`
naming the call, the subdevice and the channel, with comedilib's error text.

Not tested on hardware: see ``docs/comedi.md`` for what was and was not checked.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Callable, Final, NamedTuple

import numpy as np

from sipfbm.core.errors import StateError
from sipfbm.realtime.calibration import (
    DRIVE_NAMES,
    ENCODER_NAMES,
    Calibration,
    Drive,
    EnableLine,
    counts_to_angle,
    torque_to_volts,
    unwrap_counts,
    volts_to_raw,
)
from sipfbm.realtime.plant import PlantError, PlantTimeout, Reading

#: What to install when ``import comedi`` fails.
INSTALL_HINT: Final = (
    "install comedilib's Python bindings (the 'comedi' module, not on PyPI): on Debian/Ubuntu "
    "`sudo apt install python3-comedilib` (a virtual environment sees it only if created with "
    "--system-site-packages), or build comedilib from source with its SWIG Python bindings "
    "(comedilib/swig/python); see docs/comedi.md"
)

# Values of comedi.h, used when the module does not export a constant.
_DEFAULTS: Final = {
    "SUBD_AO": 2,
    "SUBD_DO": 4,
    "SUBD_DIO": 5,
    "SUBD_COUNTER": 6,
    "INSN_CONFIG": 3 | 0x4000000 | 0x8000000,
    "AREF_GROUND": 0,
    "AREF_OTHER": 3,
    "UNIT_volt": 0,
    "OUTPUT": 1,
}


def _cr_pack(chan: int, rng: int, aref: int) -> int:
    """comedi.h's ``CR_PACK``: a chanspec from channel, range index and analog reference."""
    return ((aref & 0x3) << 24) | ((rng & 0xFF) << 16) | (chan & 0xFFFF)


def _is_binding(module: Any) -> bool:
    return any(callable(getattr(module, name, None)) for name in ("data_read", "comedi_data_read"))


def import_comedi() -> Any:
    """Import comedilib's ``comedi`` module.

    Debian's ``python3-comedilib`` installs the bindings as
    ``dist-packages/comedi/comedi.py`` without an ``__init__.py``, so ``import
    comedi`` finds an empty namespace package there; the bindings are then its
    submodule ``comedi.comedi``, which is imported instead.

    Returns
    -------
    module
        The SWIG module of comedilib.

    Raises
    ------
    PlantError
        If it is not installed; the message says what to install.
    """
    try:
        module = importlib.import_module("comedi")
    except ImportError as exc:
        raise PlantError(f"the Comedi backend cannot import 'comedi' ({exc}): {INSTALL_HINT}") from None
    if _is_binding(module):
        return module
    try:
        inner = importlib.import_module("comedi.comedi")
    except ImportError as exc:
        raise PlantError(
            f"'import comedi' found {getattr(module, '__file__', None) or list(getattr(module, '__path__', []))}, "
            f"which is not comedilib's binding, and 'comedi.comedi' failed ({exc}): {INSTALL_HINT}"
        ) from None
    if not _is_binding(inner):
        raise PlantError(f"neither 'comedi' nor 'comedi.comedi' is comedilib's binding: {INSTALL_HINT}")
    return inner


class _Api:
    """Name resolution over the SWIG module: short names (``data_read``) first, then ``comedi_data_read``."""

    def __init__(self, module: Any) -> None:
        self.module = module

    def fn(self, name: str) -> Callable[..., Any]:
        for candidate in (name, f"comedi_{name}"):
            f = getattr(self.module, candidate, None)
            if callable(f):
                return f
        raise PlantError(
            f"the 'comedi' module has neither {name} nor comedi_{name}: is it comedilib's SWIG binding? "
            f"({INSTALL_HINT})"
        )

    def const(self, name: str) -> int:
        for candidate in (name, f"COMEDI_{name}"):
            value = getattr(self.module, candidate, None)
            if isinstance(value, int) and not isinstance(value, bool):
                return value
        return _DEFAULTS[name]

    def new(self, *names: str) -> Any:
        """An instance of the first class of ``names`` the module exports."""
        for candidate in names:
            cls = getattr(self.module, candidate, None)
            if callable(cls):
                return cls()
        raise PlantError(f"the 'comedi' module exports none of {', '.join(names)}: cannot configure the counters")

    def error_text(self) -> str:
        try:
            number = self.fn("errno")()
            return f"{self.fn('strerror')(number)} (comedi errno {number})"
        except Exception:  # the error text is a courtesy; the caller reports the failure itself
            return "comedilib gave no error text"

    def call(self, name: str, where: str, *args: Any) -> Any:
        """``comedi.<name>(*args)``, with any exception of the binding turned into a PlantError."""
        f = self.fn(name)
        try:
            return f(*args)
        except PlantError:
            raise
        except Exception as exc:
            raise PlantError(f"comedi.{name} failed ({where}): {type(exc).__name__}: {exc}") from exc

    def check(self, name: str, where: str, *args: Any) -> int:
        """``comedi.<name>(*args)`` for calls that return a negative number on failure."""
        ret = self.call(name, where, *args)
        try:
            value = int(ret)
        except (TypeError, ValueError):
            raise PlantError(f"comedi.{name} returned {ret!r} ({where}), expected an integer") from None
        if value < 0:
            raise PlantError(f"comedi.{name} failed ({where}): {self.error_text()}")
        return value


@dataclass(frozen=True)
class _Output:
    """An analog output as opened: where it is and how volts map to raw codes."""

    name: str
    drive: Drive
    range_index: int
    maxdata: int
    limits: tuple[float, float]
    zero_raw: int

    @property
    def where(self) -> str:
        return f"drive {self.name}: subdevice {self.drive.subdevice}, channel {self.drive.channel}"


@dataclass(frozen=True)
class _Counter:
    name: str
    index: int
    bits: int

    def where(self, cal: Calibration) -> str:
        enc = cal.encoders[self.index]
        return f"encoder {self.name}: subdevice {enc.subdevice}, channel {enc.channel}"


class DriveCommand(NamedTuple):
    """What :meth:`ComediPlant.write` last sent.

    Attributes
    ----------
    tau : numpy.ndarray, shape (2,)
        Requested joint torques [tau1, tau2], N m.
    volts : numpy.ndarray, shape (2,)
        Command voltages after clipping, V.
    raw : numpy.ndarray of int, shape (2,)
        Raw codes written to the outputs.
    clipped : numpy.ndarray of bool, shape (2,)
        True where the voltage limit clipped the command.
    """

    tau: np.ndarray
    volts: np.ndarray
    raw: np.ndarray
    clipped: np.ndarray


class ComediPlant:
    """The rig through Comedi: four encoder counters in, two current-mode drives out.

    Parameters
    ----------
    calibration : Calibration
        Channels and scales (:meth:`Calibration.from_toml`).

    Attributes
    ----------
    calibration : Calibration
    last_command : DriveCommand or None
        What the last :meth:`write` sent (None before the first).

    Notes
    -----
    * The drives stay disabled until :meth:`enable`, which writes 0 V and then
      asserts the enable lines; :meth:`write` refuses to run while disabled.
    * :meth:`disable` writes 0 V to both outputs first, then releases the enable
      lines; it tries every step even if one fails, raises a PlantError listing
      the failures afterwards, and does nothing when the device is not open.
    * ``read(timeout_s)``: comedilib's reads are synchronous, so nothing can
      "not arrive"; a read whose four counter reads took longer than
      ``timeout_s`` raises :class:`PlantTimeout` (its counts still update the
      unwrapping).
    * Usable as a context manager: ``with ComediPlant(cal) as plant:`` opens, and
      disables and closes on the way out.
    """

    def __init__(self, calibration: Calibration) -> None:
        if not isinstance(calibration, Calibration):
            raise TypeError(f"calibration must be a Calibration, got {type(calibration).__name__}")
        self.calibration = calibration
        self.last_command: DriveCommand | None = None
        self._api: _Api | None = None
        self._dev: Any = None
        self._outputs: list[_Output] = []
        self._lines: list[EnableLine] = []
        self._lines_ready: list[EnableLine] = []
        self._counters: list[_Counter] = []
        self._unwrapped: list[int | None] = [None] * len(ENCODER_NAMES)
        self._enabled = False
        self._seq = 0

    # ---------------------------------------------------------------- status
    @property
    def is_open(self) -> bool:
        """Whether the device is open."""
        return self._dev is not None

    @property
    def enabled(self) -> bool:
        """Whether the drives are enabled (since the last :meth:`enable`)."""
        return self._enabled

    def __repr__(self) -> str:
        state = "closed" if self._dev is None else ("enabled" if self._enabled else "open, disabled")
        return f"ComediPlant({self.calibration.device!r}, {state})"

    # ------------------------------------------------------------------ open
    def open(self) -> None:
        """Open the device, zero the outputs, release the enable lines and load 0 into the counters.

        Does nothing if already open.

        Raises
        ------
        PlantError
            If the ``comedi`` module is missing (the message says what to
            install), the device cannot be opened, a subdevice has the wrong type
            or too few channels, a range cannot hold the voltage limit, or any
            comedilib call fails. The device is closed again before the error
            propagates.
        """
        if self._dev is not None:
            return
        api = _Api(import_comedi())
        path = self.calibration.device
        dev = api.call("open", f"device {path!r}", path)
        if not dev:
            raise PlantError(
                f"comedi.open({path!r}) failed: {api.error_text()}. Is the driver loaded "
                f"(`lsmod | grep s626`), does {path} exist, and may this user read and write it "
                f"(group iocard or a udev rule; see docs/comedi.md)?"
            )
        self._api, self._dev = api, dev
        self._outputs, self._lines, self._lines_ready, self._counters = [], [], [], []
        self._unwrapped = [None] * len(ENCODER_NAMES)
        self._enabled = False
        self._seq = 0
        try:
            self._configure()
        except BaseException as exc:
            for note in self._abandon():
                exc.add_note(note)
            raise

    def _configure(self) -> None:
        api, dev, cal = self._api, self._dev, self.calibration
        n_sub = api.check("get_n_subdevices", f"device {cal.device!r}", dev)

        # Drives first: outputs at 0 V and drives inhibited before anything else.
        for name, drive in zip(DRIVE_NAMES, cal.drives):
            self._outputs.append(self._open_output(name, drive, n_sub))
        for output in self._outputs:
            self._write_raw(output, output.zero_raw)
        for name, drive in zip(DRIVE_NAMES, cal.drives):
            line = drive.enable
            if line is None or any((line.subdevice, line.channel) == (seen.subdevice, seen.channel)
                                   for seen in self._lines):
                continue
            self._open_line(name, line, n_sub)
            self._lines.append(line)
        for line in self._lines:
            self._write_line(line, line.inactive_level)
            self._lines_ready.append(line)

        # Encoders: check, then load 0 into each counter.
        counter_type = api.const("SUBD_COUNTER")
        for index, (name, enc) in enumerate(zip(ENCODER_NAMES, cal.encoders)):
            key = f"encoders.{name}"
            where = f"encoder {name}: subdevice {enc.subdevice}, channel {enc.channel}"
            self._expect_subdevice(enc.subdevice, enc.channel, (counter_type,), "a counter subdevice", key, n_sub)
            maxdata = api.check("get_maxdata", where, dev, enc.subdevice, enc.channel)
            if maxdata <= 0 or (maxdata + 1) & maxdata:
                raise PlantError(f"{where}: maxdata {maxdata} is not 2**n - 1, so the counter's width is unknown")
            bits = (maxdata + 1).bit_length() - 1
            self._configure_counter(enc.subdevice, enc.channel, where)
            self._counters.append(_Counter(name, index, bits))

    def _expect_subdevice(self, subdevice: int, channel: int, types: tuple[int, ...], what: str,
                          key: str, n_sub: int) -> int:
        api, dev = self._api, self._dev
        if subdevice >= n_sub:
            raise PlantError(f"{key}.subdevice = {subdevice}, but {self.calibration.device} has "
                             f"only {n_sub} subdevices")
        kind = api.check("get_subdevice_type", f"{key}: subdevice {subdevice}", dev, subdevice)
        if kind not in types:
            raise PlantError(f"{key}.subdevice = {subdevice} is not {what} (comedi subdevice type {kind}, "
                             f"expected {' or '.join(map(str, types))})")
        n_chan = api.check("get_n_channels", f"{key}: subdevice {subdevice}", dev, subdevice)
        if channel >= n_chan:
            raise PlantError(f"{key}.channel = {channel}, but subdevice {subdevice} has only {n_chan} channels")
        return kind

    def _open_output(self, name: str, drive: Drive, n_sub: int) -> _Output:
        api, dev = self._api, self._dev
        key = f"drives.{name}"
        where = f"drive {name}: subdevice {drive.subdevice}, channel {drive.channel}"
        self._expect_subdevice(drive.subdevice, drive.channel, (api.const("SUBD_AO"),),
                               "an analog-output subdevice", key, n_sub)
        volt = api.const("UNIT_volt")
        limit = drive.voltage_limit
        if drive.range is None:
            index = api.call("find_range", where, dev, drive.subdevice, drive.channel, volt, -limit, limit)
            if not isinstance(index, int) or index < 0:
                raise PlantError(f"{where}: no output range holds +-{limit:g} V ({key}.voltage_limit); "
                                 f"lower the limit or set {key}.range")
        else:
            index = drive.range
            n_ranges = api.check("get_n_ranges", where, dev, drive.subdevice, drive.channel)
            if index >= n_ranges:
                raise PlantError(f"{key}.range = {index}, but {where} has only {n_ranges} ranges")
        rng = api.call("get_range", f"{where}, range {index}", dev, drive.subdevice, drive.channel, index)
        if rng is None:
            raise PlantError(f"comedi.get_range failed ({where}, range {index}): {api.error_text()}")
        unit = getattr(rng, "unit", volt)
        if unit != volt:
            raise PlantError(f"{where}: range {index} is not in volts (comedi unit {unit})")
        lo, hi = float(rng.min), float(rng.max)
        if lo > -limit or hi < limit:
            raise PlantError(f"{where}: range {index} is [{lo:g}, {hi:g}] V, which does not hold "
                             f"+-{limit:g} V ({key}.voltage_limit)")
        maxdata = api.check("get_maxdata", where, dev, drive.subdevice, drive.channel)
        if maxdata <= 0:
            raise PlantError(f"comedi.get_maxdata failed ({where}): {api.error_text()}")
        zero = int(volts_to_raw(0.0, maxdata, (lo, hi)))
        return _Output(name, drive, int(index), int(maxdata), (lo, hi), zero)

    def _open_line(self, name: str, line: EnableLine, n_sub: int) -> None:
        api = self._api
        key = f"drives.{name}.enable"
        kind = self._expect_subdevice(line.subdevice, line.channel, (api.const("SUBD_DO"), api.const("SUBD_DIO")),
                                      "a digital-output subdevice", key, n_sub)
        if kind == api.const("SUBD_DIO"):
            api.check("dio_config", f"enable line of {name}: subdevice {line.subdevice}, channel {line.channel}",
                      self._dev, line.subdevice, line.channel, api.const("OUTPUT"))

    def _configure_counter(self, subdevice: int, channel: int, where: str) -> None:
        """The s626 encoder set-up: ``INSN_CONFIG`` with ``data[0]`` = the value loaded (0)."""
        api = self._api
        insn = api.new("insn_struct", "comedi_insn_struct", "comedi_insn", "insn")
        data = self._lsampl_array(1)  # kept alive until do_insn returns
        data[0] = 0
        try:
            insn.insn = api.const("INSN_CONFIG")
            insn.n = 1
            # SWIG wants the array's pointer (lsampl_t *), not the array object.
            insn.data = data.cast() if callable(getattr(data, "cast", None)) else data
            insn.subdev = subdevice
            insn.chanspec = _cr_pack(channel, 0, api.const("AREF_OTHER"))
        except Exception as exc:
            raise PlantError(f"cannot build the INSN_CONFIG instruction ({where}): {exc}") from exc
        api.check("do_insn", f"{where}, INSN_CONFIG", self._dev, insn)

    def _lsampl_array(self, n: int) -> Any:
        module = self._api.module
        for candidate in ("lsampl_array", "chanlist"):
            cls = getattr(module, candidate, None)
            if callable(cls):
                return cls(n)
        raise PlantError("the 'comedi' module exports neither lsampl_array nor chanlist: "
                         "cannot configure the counters")

    # ------------------------------------------------------------------ I/O
    def _require_open(self, what: str) -> None:
        if self._dev is None:
            raise PlantError(f"{what}() on a closed ComediPlant: call open() first")

    def _write_raw(self, output: _Output, raw: int) -> None:
        self._api.check("data_write", output.where, self._dev, output.drive.subdevice, output.drive.channel,
                        output.range_index, self._api.const("AREF_GROUND"), int(raw))

    def _write_line(self, line: EnableLine, level: int) -> None:
        self._api.check("dio_write", f"enable line: subdevice {line.subdevice}, channel {line.channel}",
                        self._dev, line.subdevice, line.channel, int(level))

    def read(self, timeout_s: float) -> Reading:
        """Read the four counters and convert them to angles.

        Parameters
        ----------
        timeout_s : float
            Deadline for the four reads, s.

        Returns
        -------
        Reading
            ``t_ns`` from ``time.perf_counter_ns()`` (midpoint of the reads),
            angles [q1, phi, theta, q2] in rad, ``seq`` the number of this read
            since ``open()`` (1, 2, ...).

        Raises
        ------
        PlantTimeout
            If the reads took longer than ``timeout_s``.
        PlantError
            If the device is not open or a read fails.
        """
        self._require_open("read")
        api, dev, cal = self._api, self._dev, self.calibration
        ground = api.const("AREF_GROUND")
        raws = []
        t0 = time.perf_counter_ns()
        for counter in self._counters:
            enc = cal.encoders[counter.index]
            where = counter.where(cal)
            result = api.call("data_read", where, dev, enc.subdevice, enc.channel, 0, ground)
            try:
                ret, value = result
                ret, value = int(ret), int(value)
            except (TypeError, ValueError):
                raise PlantError(f"comedi.data_read returned {result!r} ({where}), expected (status, value)") from None
            if ret < 0:
                raise PlantError(f"comedi.data_read failed ({where}): {api.error_text()}")
            raws.append(value)
        t1 = time.perf_counter_ns()
        angles = np.empty(len(ENCODER_NAMES))
        for counter, value in zip(self._counters, raws):
            try:
                unwrapped = int(unwrap_counts(value, self._unwrapped[counter.index], bits=counter.bits))
            except StateError:
                raise PlantError(f"comedi.data_read returned {value}, beyond the {counter.bits}-bit counter "
                                 f"({counter.where(cal)})") from None
            self._unwrapped[counter.index] = unwrapped
            angles[counter.index] = float(counts_to_angle(unwrapped, cal.encoders[counter.index]))
        self._seq += 1
        elapsed = (t1 - t0) * 1e-9
        if elapsed > timeout_s:
            raise PlantTimeout(f"reading the encoders took {elapsed * 1e3:.3f} ms, beyond the "
                               f"{timeout_s * 1e3:.3f} ms timeout (read {self._seq})")
        return Reading((t0 + t1) // 2, angles, self._seq)

    def write(self, tau: np.ndarray) -> None:
        """Command the joint torques [tau1, tau2], N m.

        Both commands are converted (and checked) before either is written.
        Clipping by the voltage limits is reported in :attr:`last_command`.

        Parameters
        ----------
        tau : numpy.ndarray, shape (2,)
            ``[tau1, tau2]``, N m.

        Raises
        ------
        StateError
            If ``tau`` is not a finite array of shape (2,) (nothing is written).
        PlantError
            If the device is not open, the drives are disabled, or a write fails.
        """
        self._require_open("write")
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (len(DRIVE_NAMES),) or not np.all(np.isfinite(tau)):
            raise StateError(f"tau must be a finite array of shape (2,), N m, got {tau!r}")
        if not self._enabled:
            raise PlantError("write() while the drives are disabled: call enable() first")
        volts = np.empty(len(DRIVE_NAMES))
        raw = np.empty(len(DRIVE_NAMES), dtype=np.int64)
        clipped = np.empty(len(DRIVE_NAMES), dtype=bool)
        for i, output in enumerate(self._outputs):
            command = torque_to_volts(tau[i], output.drive)
            volts[i] = float(command.volts)
            clipped[i] = bool(command.clipped)
            raw[i] = int(volts_to_raw(volts[i], output.maxdata, output.limits))
        for i, output in enumerate(self._outputs):
            self._write_raw(output, int(raw[i]))
        self.last_command = DriveCommand(tau.copy(), volts, raw, clipped)

    def enable(self) -> None:
        """Write 0 V to both outputs, then assert the enable lines.

        Raises
        ------
        PlantError
            If the device is not open or a write fails (the drives are then
            disabled again before the error propagates).
        """
        self._require_open("enable")
        try:
            for output in self._outputs:
                self._write_raw(output, output.zero_raw)
            for line in self._lines:
                self._write_line(line, line.active_level)
        except BaseException as exc:
            try:
                self.disable()
            except PlantError as again:
                exc.add_note(f"disabling after the failed enable() also failed: {again}")
            raise
        self._enabled = True

    def disable(self) -> None:
        """Write 0 V to both outputs FIRST, then release the enable lines.

        Safe to call at any time and more than once; does nothing when the device
        is not open. Every step is tried even if an earlier one fails.

        Raises
        ------
        PlantError
            After trying every step, if any failed (the message lists them).
        """
        self._enabled = False
        if self._dev is None:
            return
        failures = self._safe_state(self._outputs, self._lines_ready)
        if failures:
            raise PlantError("disable() could not bring the drives to a safe state: " + "; ".join(failures))

    def _safe_state(self, outputs: list[_Output], lines: list[EnableLine]) -> list[str]:
        failures = []
        for output in outputs:
            try:
                self._write_raw(output, output.zero_raw)
            except PlantError as exc:
                failures.append(str(exc))
        for line in lines:
            try:
                self._write_line(line, line.inactive_level)
            except PlantError as exc:
                failures.append(str(exc))
        return failures

    def close(self) -> None:
        """Disable the drives and close the device (does nothing if closed).

        Raises
        ------
        PlantError
            If disabling or closing failed (the device handle is released anyway).
        """
        if self._dev is None:
            return
        failures = []
        try:
            self.disable()
        except PlantError as exc:
            failures.append(str(exc))
        try:
            self._api.check("close", f"device {self.calibration.device!r}", self._dev)
        except PlantError as exc:
            failures.append(str(exc))
        finally:
            self._dev = None
            self._api = None
        if failures:
            raise PlantError("; ".join(failures))

    def _abandon(self) -> list[str]:
        """After a failed open: zero what was set up, close, and return what went wrong doing so."""
        failures = self._safe_state(self._outputs, self._lines_ready)
        try:
            self._api.check("close", f"device {self.calibration.device!r}", self._dev)
        except PlantError as exc:
            failures.append(str(exc))
        self._dev = None
        self._api = None
        self._enabled = False
        return [f"while cleaning up: {f}" for f in failures]

    # ------------------------------------------------------- context manager
    def __enter__(self) -> "ComediPlant":
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
