"""The Comedi backend without a board: conversions, the calibration loader, and ComediPlant against a fake ``comedi``.

The fake module below stands in for comedilib's SWIG bindings. It knows the
Sensoray 626's layout under the ``s626`` driver (subdevice 1: 4 analog outputs,
+-10 V, maxdata 0x3fff; 2-4: DIO, 16 lines; 5: 6 counters, maxdata 0xffffff)
and records every call in order, so the tests can check which channel got which
raw value and in what order the safety steps ran. It checks our use of the API
as we understand it; it cannot check the real driver (see docs/comedi.md).
"""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sipfbm.core.errors import SipfbmError, StateError
from sipfbm.realtime.calibration import (
    DRIVE_NAMES,
    ENCODER_NAMES,
    EXAMPLE_PATH,
    Calibration,
    CalibrationError,
    Drive,
    EnableLine,
    Encoder,
    angle_to_counts,
    counts_to_angle,
    raw_to_volts,
    torque_to_volts,
    unwrap_counts,
    volts_to_raw,
    volts_to_torque,
)
from sipfbm.realtime.comedi import INSTALL_HINT, ComediPlant, _Api, import_comedi
from sipfbm.realtime.plant import Plant, PlantError, PlantTimeout

AO_MAX = 0x3FFF
COUNTER_MAX = 0xFFFFFF
INSN_CONFIG = 3 | 0x4000000 | 0x8000000
AREF_OTHER = 3


def cr_pack(chan: int, rng: int, aref: int) -> int:
    return ((aref & 3) << 24) | ((rng & 0xFF) << 16) | (chan & 0xFFFF)


def comedi_raw(volts: float, lo: float = -10.0, hi: float = 10.0, maxdata: int = AO_MAX) -> int:
    """comedilib's comedi_from_phys, written out independently of the code under test."""
    s = (volts - lo) / (hi - lo) * maxdata
    if s < 0:
        return 0
    if s > maxdata:
        return maxdata
    return int(math.floor(s + 0.5))


# ------------------------------------------------------------------ the fake
class FakeRange:
    def __init__(self, lo: float, hi: float, unit: int = 0) -> None:
        self.min, self.max, self.unit = lo, hi, unit


class FakePointer:
    """What SWIG's ``array.cast()`` returns: an ``lsampl_t *``."""

    def __init__(self, array: list) -> None:
        self.array = array

    def __getitem__(self, i: int) -> int:
        return self.array[i]


class FakeInsn:
    """comedi_insn_struct as SWIG exposes it; like SWIG, ``data`` takes only a pointer."""

    def __init__(self) -> None:
        self.insn = self.n = self.subdev = self.chanspec = 0
        self._data = None

    @property
    def data(self):
        return self._data

    @data.setter
    def data(self, value):
        if not isinstance(value, FakePointer):  # the real binding raises this for an array object
            raise TypeError("in method 'comedi_insn_struct_data_set', argument 2 of type 'lsampl_t *'")
        self._data = value


class FakeArray(list):
    """SWIG's %array_class: an indexable array of n unsigned ints, with ``cast()`` to its pointer."""

    def __init__(self, n: int) -> None:
        super().__init__([0] * n)

    def cast(self) -> FakePointer:
        return FakePointer(self)


class FakeDevice:
    pass


class FakeComedi(types.ModuleType):
    """A stand-in for comedilib's ``comedi`` module, with a Sensoray 626 attached."""

    INSN_CONFIG = INSN_CONFIG
    AREF_GROUND = 0
    AREF_OTHER = AREF_OTHER
    UNIT_volt = 0
    # Long names only: the plant must also find COMEDI_-prefixed constants.
    COMEDI_SUBD_AI, COMEDI_SUBD_AO, COMEDI_SUBD_DO, COMEDI_SUBD_DIO, COMEDI_SUBD_COUNTER = 1, 2, 4, 5, 6
    COMEDI_OUTPUT = 1
    insn_struct = FakeInsn
    lsampl_array = FakeArray

    def __init__(self) -> None:
        super().__init__("comedi")
        self.log: list[tuple] = []
        self.types = {0: 1, 1: 2, 2: 5, 3: 5, 4: 5, 5: 6}
        self.n_channels = {0: 16, 1: 4, 2: 16, 3: 16, 4: 16, 5: 6}
        self.maxdata = {0: 0x3FFF, 1: AO_MAX, 2: 1, 3: 1, 4: 1, 5: COUNTER_MAX}
        self.ranges = {1: [FakeRange(-10.0, 10.0)]}
        self.counters = {ch: 0 for ch in range(6)}
        self.ao: dict[int, int] = {}
        self.dio: dict[tuple[int, int], int] = {}
        self.fail: dict[str, object] = {}  # call name -> predicate(args) returning True to fail
        self.device_ok = True
        self.open_devices = 0

    def _failing(self, name: str, *args) -> bool:
        predicate = self.fail.get(name)
        return predicate is not None and predicate(*args)

    # comedilib calls (SWIG short names)
    def open(self, path):
        self.log.append(("open", path))
        if not self.device_ok:
            return None
        self.open_devices += 1
        return FakeDevice()

    def close(self, dev):
        self.log.append(("close",))
        self.open_devices -= 1
        return -1 if self._failing("close") else 0

    def errno(self):
        return 19

    def strerror(self, n):
        return f"fake error {n}"

    def get_n_subdevices(self, dev):
        return len(self.types)

    def get_subdevice_type(self, dev, sd):
        return self.types.get(sd, -1)

    def get_n_channels(self, dev, sd):
        return self.n_channels.get(sd, -1)

    def get_maxdata(self, dev, sd, ch):
        return self.maxdata.get(sd, 0)

    def get_n_ranges(self, dev, sd, ch):
        return len(self.ranges.get(sd, []))

    def find_range(self, dev, sd, ch, unit, lo, hi):
        best = -1
        for i, r in enumerate(self.ranges.get(sd, [])):
            if r.unit == unit and r.min <= lo and r.max >= hi:
                if best < 0 or (r.max - r.min) < (self.ranges[sd][best].max - self.ranges[sd][best].min):
                    best = i
        return best

    def get_range(self, dev, sd, ch, idx):
        try:
            return self.ranges[sd][idx]
        except (KeyError, IndexError):
            return None

    def data_read(self, dev, sd, ch, rng, aref):
        self.log.append(("data_read", sd, ch))
        if self._failing("data_read", sd, ch):
            return [-1, 0]
        assert self.types[sd] == 6, "data_read on a non-counter subdevice"
        return [1, self.counters[ch]]

    def data_write(self, dev, sd, ch, rng, aref, value):
        self.log.append(("data_write", sd, ch, value))
        if self._failing("data_write", sd, ch, value):
            return -1
        assert self.types[sd] == 2 and 0 <= value <= AO_MAX and rng < len(self.ranges[sd])
        self.ao[ch] = value
        return 1

    def dio_config(self, dev, sd, ch, direction):
        self.log.append(("dio_config", sd, ch, direction))
        return 1

    def dio_write(self, dev, sd, ch, bit):
        self.log.append(("dio_write", sd, ch, bit))
        if self._failing("dio_write", sd, ch, bit):
            return -1
        self.dio[(sd, ch)] = bit
        return 1

    def do_insn(self, dev, insn):
        self.log.append(("do_insn", insn.insn, insn.subdev, insn.chanspec, insn.n, insn.data[0]))
        if insn.insn == INSN_CONFIG and self.types[insn.subdev] == 6:
            self.counters[insn.chanspec & 0xFFFF] = insn.data[0]  # the s626 preloads data[0]
        return insn.n


class LegacyComedi(FakeComedi):
    """Bindings that export only the comedi_-prefixed names (SWIG without the short aliases)."""

    def __getattribute__(self, name):
        short = ("open", "close", "errno", "strerror", "get_n_subdevices", "get_subdevice_type", "get_n_channels",
                 "get_maxdata", "get_n_ranges", "find_range", "get_range", "data_read", "data_write",
                 "dio_config", "dio_write", "do_insn")
        if name in short:
            raise AttributeError(name)
        if name.startswith("comedi_") and name[7:] in short:
            return object.__getattribute__(self, name[7:])
        if name == "insn_struct":
            raise AttributeError(name)
        if name == "comedi_insn_struct":
            return FakeInsn
        return object.__getattribute__(self, name)


@pytest.fixture
def fake(monkeypatch):
    module = FakeComedi()
    monkeypatch.setitem(sys.modules, "comedi", module)
    return module


# ---------------------------------------------------------- calibrations
def calibration_dict() -> dict:
    """A calibration with permuted channels and distinct scales, so a mix-up shows."""
    return {
        "device": "/dev/comedi3",
        "encoders": {
            "q1": {"subdevice": 5, "channel": 3, "counts_per_rev": 2000, "sign": 1, "offset": 0.1},
            "phi": {"subdevice": 5, "channel": 0, "counts_per_rev": 4096, "sign": -1, "offset": 0.0},
            "theta": {"subdevice": 5, "channel": 5, "counts_per_rev": 1024, "sign": 1, "offset": -0.2},
            "q2": {"subdevice": 5, "channel": 1, "counts_per_rev": 512, "sign": -1, "offset": math.pi / 2},
        },
        "drives": {
            "tau1": {"subdevice": 1, "channel": 2, "volts_per_amp": 2.0, "torque_constant": 0.0071,
                     "gear_ratio": 3.0, "sign": 1, "voltage_limit": 8.0,
                     "enable": {"subdevice": 3, "channel": 7, "active_level": 1}},
            "tau2": {"subdevice": 1, "channel": 0, "volts_per_amp": 0.5, "torque_constant": 0.02,
                     "sign": -1,
                     "enable": {"subdevice": 2, "channel": 4, "active_level": 0}},
        },
    }


@pytest.fixture
def cal() -> Calibration:
    return Calibration.from_dict(calibration_dict())


@pytest.fixture
def plant(fake, cal):
    p = ComediPlant(cal)
    p.open()
    yield p
    p.close()


def expected_angle(counts: int, cpr: float, sign: int, offset: float) -> float:
    return offset + sign * 2.0 * math.pi * counts / cpr


# ============================================================ conversions
encoders = st.builds(
    Encoder,
    subdevice=st.just(5),
    channel=st.integers(0, 5),
    counts_per_rev=st.floats(1.0, 1e7),
    sign=st.sampled_from([1, -1]),
    offset=st.floats(-10.0, 10.0),
)


@settings(max_examples=200, deadline=None)
@given(encoder=encoders, counts=st.integers(-(2**23), 2**23))
def test_counts_angle_round_trip(encoder, counts):
    angle = counts_to_angle(counts, encoder)
    assert angle_to_counts(angle, encoder) == pytest.approx(counts, abs=1e-6 * max(1, abs(counts)))


@settings(max_examples=100, deadline=None)
@given(encoder=encoders, angles=st.lists(st.floats(-50.0, 50.0), min_size=1, max_size=8))
def test_angle_counts_round_trip_vectorised(encoder, angles):
    counts = angle_to_counts(np.array(angles), encoder)
    assert counts.shape == (len(angles),)
    np.testing.assert_allclose(counts_to_angle(counts, encoder), angles, rtol=1e-12, atol=1e-9)


def test_signs_and_offsets():
    plus = Encoder(subdevice=5, channel=0, counts_per_rev=400, sign=1, offset=math.pi / 2)
    minus = Encoder(subdevice=5, channel=0, counts_per_rev=400, sign=-1, offset=math.pi / 2)
    assert counts_to_angle(0, plus) == pytest.approx(math.pi / 2)  # the offset is the angle at count 0
    assert counts_to_angle(100, plus) == pytest.approx(math.pi)  # a quarter turn up
    assert counts_to_angle(100, minus) == pytest.approx(0.0)  # a quarter turn down
    assert counts_to_angle(-400, plus) == pytest.approx(math.pi / 2 - 2 * math.pi)
    assert plus.rad_per_count == pytest.approx(2 * math.pi / 400)


def test_counts_per_rev_is_of_the_joint():
    # A 500-line encoder read x1 on the motor shaft behind a 14:1 gear: 7000 counts per joint turn.
    enc = Encoder(subdevice=5, channel=0, counts_per_rev=500 * 1 * 14, sign=1, offset=0.0)
    assert counts_to_angle(7000, enc) == pytest.approx(2 * math.pi)


def drive(**changes) -> Drive:
    base = dict(subdevice=1, channel=0, volts_per_amp=2.0, torque_constant=0.01, sign=1)
    return Drive(**{**base, **changes})


def test_torque_to_volts_closed_form():
    d = drive(gear_ratio=4.0)
    # 0.02 N m at the joint = 0.005 N m at the motor = 0.5 A = 1 V.
    volts, clipped = torque_to_volts(0.02, d)
    assert volts == pytest.approx(1.0) and not clipped
    volts, _ = torque_to_volts(0.02, drive(gear_ratio=4.0, sign=-1))
    assert volts == pytest.approx(-1.0)
    assert d.newton_metres_per_volt == pytest.approx(0.02)
    assert d.torque_limit == pytest.approx(0.2)


def test_torque_to_volts_clips_and_reports():
    d = drive(voltage_limit=5.0)  # 0.005 N m per volt: the limit is 0.025 N m
    command = torque_to_volts(np.array([0.01, 0.03, -0.1, -0.025]), d)
    np.testing.assert_allclose(command.volts, [2.0, 5.0, -5.0, -5.0])
    assert command.clipped.tolist() == [False, True, True, False]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_torque_to_volts_refuses_non_finite(bad):
    with pytest.raises(StateError):
        torque_to_volts(np.array([0.0, bad]), drive())


@settings(max_examples=200, deadline=None)
@given(tau=st.floats(-1.0, 1.0), vpa=st.floats(0.05, 20.0), kt=st.floats(1e-3, 1.0),
       gear=st.floats(0.1, 100.0), sign=st.sampled_from([1, -1]))
def test_torque_volts_round_trip_within_limit(tau, vpa, kt, gear, sign):
    d = drive(volts_per_amp=vpa, torque_constant=kt, gear_ratio=gear, sign=sign, voltage_limit=1e6)
    volts, clipped = torque_to_volts(tau, d)
    assert not clipped
    assert volts_to_torque(volts, d) == pytest.approx(tau, rel=1e-12, abs=1e-15)
    if volts != 0.0:
        assert np.sign(volts) * sign == np.sign(tau)
    else:  # zero volts only for zero torque, or one so small that tau / (gear Kt) underflows
        assert abs(tau) < 1e-300


def test_torque_that_underflows_gives_zero_volts_not_nan():
    # 5e-324 N m (the smallest subnormal) divided by gear * Kt = 2 rounds to 0.0: 0 V, no error.
    command = torque_to_volts(5e-324, drive(torque_constant=1.0, gear_ratio=2.0))
    assert command.volts == 0.0 and not command.clipped


def test_volts_to_raw_at_range_ends():
    rng = (-10.0, 10.0)
    assert volts_to_raw(-10.0, AO_MAX, rng) == 0
    assert volts_to_raw(10.0, AO_MAX, rng) == AO_MAX
    assert volts_to_raw(-12.0, AO_MAX, rng) == 0  # clamped, like comedi_from_phys
    assert volts_to_raw(12.0, AO_MAX, rng) == AO_MAX
    assert volts_to_raw(0.0, AO_MAX, rng) == 8192  # floor(8191.5 + 0.5)
    assert raw_to_volts(0, AO_MAX, rng) == pytest.approx(-10.0)
    assert raw_to_volts(AO_MAX, AO_MAX, rng) == pytest.approx(10.0)
    # A comedi_range-like object works as well as a pair; a unipolar range too.
    assert volts_to_raw(5.0, 0xFFFF, FakeRange(0.0, 10.0)) == comedi_raw(5.0, 0.0, 10.0, 0xFFFF)
    np.testing.assert_array_equal(volts_to_raw([-10.0, 0.0, 10.0], AO_MAX, rng), [0, 8192, AO_MAX])


@settings(max_examples=300, deadline=None)
@given(raw=st.integers(0, AO_MAX))
def test_raw_volts_raw_is_exact(raw):
    assert volts_to_raw(raw_to_volts(raw, AO_MAX, (-10.0, 10.0)), AO_MAX, (-10.0, 10.0)) == raw


@settings(max_examples=300, deadline=None)
@given(volts=st.floats(-10.0, 10.0))
def test_volts_raw_matches_comedilib_within_half_a_step(volts):
    raw = int(volts_to_raw(volts, AO_MAX, (-10.0, 10.0)))
    assert raw == comedi_raw(volts)
    assert abs(raw_to_volts(raw, AO_MAX, (-10.0, 10.0)) - volts) <= 0.5 * 20.0 / AO_MAX + 1e-12


@pytest.mark.parametrize("maxdata, rng", [(0, (-10, 10)), (-1, (-10, 10)), (AO_MAX, (10, -10)),
                                          (AO_MAX, (1.0, 1.0)), (AO_MAX, (-math.inf, 10)), (1.5, (-10, 10))])
def test_raw_conversion_rejects_bad_range_or_maxdata(maxdata, rng):
    with pytest.raises(CalibrationError):
        volts_to_raw(0.0, maxdata, rng)


def test_unwrap_first_read_is_signed():
    assert unwrap_counts(5, None) == 5
    assert unwrap_counts(COUNTER_MAX, None) == -1
    assert unwrap_counts(2**23, None) == -(2**23)
    assert unwrap_counts(2**23 - 1, None) == 2**23 - 1
    np.testing.assert_array_equal(unwrap_counts(np.array([0, 1, COUNTER_MAX - 1]), None), [0, 1, -2])


def test_unwrap_across_the_24_bit_boundary():
    assert unwrap_counts(3, 2**24 - 2) == 2**24 + 3  # forwards through 0xFFFFFF -> 0
    assert unwrap_counts(COUNTER_MAX - 1, 0) == -2  # backwards through 0 -> 0xFFFFFF
    assert unwrap_counts(10, -(2**24) + 5) == -(2**24) + 10  # many turns down, still continuous
    np.testing.assert_array_equal(unwrap_counts(np.array([1, COUNTER_MAX]), np.array([2**24 - 1, 2**24])),
                                  [2**24 + 1, 2**24 - 1])


@settings(max_examples=100, deadline=None)
@given(steps=st.lists(st.integers(-(2**23) + 1, 2**23 - 1), min_size=1, max_size=50),
       start=st.integers(-(2**23), 2**23 - 1), bits=st.sampled_from([16, 24, 32]))
def test_unwrap_follows_any_walk_with_steps_under_half_the_range(steps, start, bits):
    half = 2 ** (bits - 1)
    steps = [s % half if s >= 0 else -((-s) % half) for s in steps]
    start = start % half if start >= 0 else -((-start) % half)
    true = start
    unwrapped = unwrap_counts(true % 2**bits, None, bits=bits)
    assert unwrapped == true
    for step in steps:
        true += step
        unwrapped = unwrap_counts(true % 2**bits, unwrapped, bits=bits)
        assert unwrapped == true


@pytest.mark.parametrize("raw", [-1, 2**24, 1.5, math.nan])
def test_unwrap_rejects_values_outside_the_counter(raw):
    with pytest.raises(StateError):
        unwrap_counts(raw, None)


# =============================================================== loader
def test_example_file_loads():
    cal = Calibration.from_toml(EXAMPLE_PATH)
    assert cal.device == "/dev/comedi0"
    assert len(cal.encoders) == 4 and len(cal.drives) == 2
    assert [e.channel for e in cal.encoders] == [0, 1, 2, 3]
    assert all(e.subdevice == 5 for e in cal.encoders)  # the s626 counters
    assert cal.encoder("q2").offset == pytest.approx(math.pi / 2)  # homed at the paper's equilibrium
    assert cal.encoder("q1").offset == 0.0
    assert all(d.subdevice == 1 and d.voltage_limit == 10.0 for d in cal.drives)  # the s626 outputs
    assert cal.drive("tau2").enable == EnableLine(subdevice=2, channel=1, active_level=1)


def test_example_file_is_self_describing():
    text = EXAMPLE_PATH.read_text()
    assert "PLACEHOLDER" in text  # the unknown numbers say so
    assert tomllib.loads(text)["device"] == "/dev/comedi0"


def test_defaults():
    data = calibration_dict()
    del data["device"]
    del data["drives"]["tau1"]["gear_ratio"], data["drives"]["tau1"]["voltage_limit"]
    del data["drives"]["tau1"]["enable"]
    cal = Calibration.from_dict(data)
    assert cal.device == "/dev/comedi0"
    tau1 = cal.drive("tau1")
    assert tau1.gear_ratio == 1.0 and tau1.voltage_limit == 10.0 and tau1.range is None and tau1.enable is None
    assert cal.drive("tau2").enable.inactive_level == 1


def test_calibration_is_frozen(cal):
    with pytest.raises(AttributeError):
        cal.device = "/dev/comedi1"  # type: ignore[misc]
    with pytest.raises(AttributeError):
        cal.encoders[0].sign = -1  # type: ignore[misc]


def _without(path: str) -> dict:
    data = calibration_dict()
    *parents, last = path.split(".")
    node = data
    for p in parents:
        node = node[p]
    del node[last]
    return data


def _with(path: str, value) -> dict:
    data = calibration_dict()
    *parents, last = path.split(".")
    node = data
    for p in parents:
        node = node[p]
    node[last] = value
    return data


@pytest.mark.parametrize("path", [
    "encoders", "drives", "encoders.phi", "drives.tau2",
    "encoders.theta.counts_per_rev", "encoders.q1.subdevice", "encoders.q2.offset", "encoders.phi.sign",
    "drives.tau1.volts_per_amp", "drives.tau2.torque_constant", "drives.tau1.sign", "drives.tau2.channel",
    "drives.tau1.enable.channel",
])
def test_missing_key_is_named(path):
    with pytest.raises(CalibrationError, match="missing") as info:
        Calibration.from_dict(_without(path), source="rig.toml")
    assert info.value.key == path
    assert repr(path) in str(info.value) and str(info.value).startswith("rig.toml: ")


@pytest.mark.parametrize("path", [
    "devise", "encoders.q3", "drives.tau3", "encoders.q1.count_per_rev", "drives.tau1.volt_per_amp",
    "drives.tau2.enable.level",
])
def test_unknown_key_is_named(path):
    with pytest.raises(CalibrationError, match="unknown") as info:
        Calibration.from_dict(_with(path, 1))
    assert info.value.key == path


@pytest.mark.parametrize("path, value", [
    ("device", 0), ("device", ""),
    ("encoders", [1, 2]),
    ("encoders.q1", 5),
    ("encoders.q1.subdevice", 5.0), ("encoders.q1.subdevice", "5"), ("encoders.q1.subdevice", True),
    ("encoders.q1.channel", -1),
    ("encoders.phi.counts_per_rev", "4096"), ("encoders.phi.counts_per_rev", 0), ("encoders.phi.counts_per_rev", -5),
    ("encoders.phi.counts_per_rev", math.inf),
    ("encoders.theta.sign", 0), ("encoders.theta.sign", 1.0), ("encoders.theta.sign", "+1"), ("encoders.theta.sign", True),
    ("encoders.q2.offset", "pi/2"), ("encoders.q2.offset", math.nan),
    ("drives.tau1.volts_per_amp", 0.0), ("drives.tau1.volts_per_amp", "2 V/A"),
    ("drives.tau1.torque_constant", -0.01), ("drives.tau1.gear_ratio", 0),
    ("drives.tau2.voltage_limit", -10.0), ("drives.tau2.voltage_limit", [10]),
    ("drives.tau2.range", -1), ("drives.tau2.range", 0.0),
    ("drives.tau2.enable", "yes"), ("drives.tau2.enable.active_level", 2), ("drives.tau2.enable.active_level", True),
])
def test_wrong_value_is_named(path, value):
    with pytest.raises(CalibrationError) as info:
        Calibration.from_dict(_with(path, value))
    assert info.value.key == path
    assert repr(path) in str(info.value)
    assert isinstance(info.value, ValueError) and isinstance(info.value, SipfbmError)


def test_two_encoders_on_one_channel_are_refused():
    data = _with("encoders.theta.channel", 0)  # phi is on channel 0
    with pytest.raises(CalibrationError, match="encoders.phi") as info:
        Calibration.from_dict(data)
    assert info.value.key == "encoders.theta"


def test_two_drives_on_one_output_are_refused():
    with pytest.raises(CalibrationError) as info:
        Calibration.from_dict(_with("drives.tau2.channel", 2))
    assert info.value.key == "drives.tau2"


def test_toml_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("device = \n")
    with pytest.raises(CalibrationError, match="not valid TOML"):
        Calibration.from_toml(bad)
    with pytest.raises(CalibrationError, match="cannot read"):
        Calibration.from_toml(tmp_path / "absent.toml")
    typo = tmp_path / "typo.toml"
    typo.write_text(EXAMPLE_PATH.read_text().replace("volts_per_amp = 2.0", "volts_per_amp = \"2.0\"", 1))
    with pytest.raises(CalibrationError, match=r"typo\.toml: key 'drives\.tau1\.volts_per_amp' must be a number"):
        Calibration.from_toml(typo)


# ========================================================== ComediPlant
def test_missing_comedi_module_gives_the_install_hint(monkeypatch, cal):
    monkeypatch.setitem(sys.modules, "comedi", None)  # import comedi -> ImportError
    p = ComediPlant(cal)
    with pytest.raises(PlantError, match="python3-comedilib") as info:
        p.open()
    assert INSTALL_HINT in str(info.value)
    assert not p.is_open
    p.disable()  # safe without a device
    p.close()


def test_debian_layout_is_found(monkeypatch, cal):
    # python3-comedilib installs dist-packages/comedi/comedi.py and no __init__.py:
    # "import comedi" then yields an empty namespace package; the binding is comedi.comedi.
    namespace = types.ModuleType("comedi")
    namespace.__path__ = []
    binding = FakeComedi()
    monkeypatch.setitem(sys.modules, "comedi", namespace)
    monkeypatch.setitem(sys.modules, "comedi.comedi", binding)
    with ComediPlant(cal) as p:
        assert p.read(1.0).seq == 1
    assert ("open", "/dev/comedi3") in binding.log


def test_an_unrelated_comedi_module_is_refused(monkeypatch, cal):
    monkeypatch.setitem(sys.modules, "comedi", types.ModuleType("comedi"))
    monkeypatch.setitem(sys.modules, "comedi.comedi", None)
    with pytest.raises(PlantError, match="not comedilib's binding"):
        ComediPlant(cal).open()


def test_importing_the_backend_does_not_import_comedi():
    code = ("import sys, sipfbm.realtime.comedi, sipfbm.realtime.calibration; "
            "assert 'comedi' not in sys.modules, 'comedi imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_is_a_plant(cal):
    assert isinstance(ComediPlant(cal), Plant)


def test_open_failure_names_the_device_and_permissions(fake, cal):
    fake.device_ok = False
    with pytest.raises(PlantError, match=r"comedi\.open\('/dev/comedi3'\) failed.*fake error 19.*read and write"):
        ComediPlant(cal).open()


def test_open_sequence(plant, fake, cal):
    log = fake.log
    assert log[0] == ("open", "/dev/comedi3")
    writes = [i for i, c in enumerate(log) if c[0] == "data_write"]
    lines = [i for i, c in enumerate(log) if c[0] == "dio_write"]
    configs = [i for i, c in enumerate(log) if c[0] == "do_insn"]
    # Outputs to 0 V first, then the enable lines to their disabling level, then the counters.
    assert [log[i][1:] for i in writes] == [(1, 2, 8192), (1, 0, 8192)]
    assert [log[i][1:] for i in lines] == [(3, 7, 0), (2, 4, 1)]
    assert max(writes) < min(lines) < max(lines) < min(configs)
    assert ("dio_config", 3, 7, 1) in log and ("dio_config", 2, 4, 1) in log
    # Each encoder channel is configured once, by INSN_CONFIG with data[0] = 0 and AREF_OTHER.
    assert [c[1:] for c in log if c[0] == "do_insn"] == [
        (INSN_CONFIG, 5, cr_pack(ch, 0, AREF_OTHER), 1, 0) for ch in (3, 0, 5, 1)
    ]
    assert plant.is_open and not plant.enabled


def test_read_converts_counts_in_the_right_order(plant, fake):
    counts = {3: 500, 0: 1024, 5: -256, 1: 128}  # by counter channel
    for ch, c in counts.items():
        fake.counters[ch] = c % 2**24
    r = plant.read(timeout_s=1.0)
    expected = [
        expected_angle(500, 2000, 1, 0.1),  # q1 on channel 3
        expected_angle(1024, 4096, -1, 0.0),  # phi on channel 0
        expected_angle(-256, 1024, 1, -0.2),  # theta on channel 5
        expected_angle(128, 512, -1, math.pi / 2),  # q2 on channel 1
    ]
    np.testing.assert_allclose(r.angles, expected, rtol=0, atol=1e-15)
    assert r.angles.shape == (4,)
    assert [c[2] for c in fake.log if c[0] == "data_read"] == [3, 0, 5, 1]


def test_read_at_open_pose_gives_the_offsets(plant):
    r = plant.read(timeout_s=1.0)
    np.testing.assert_allclose(r.angles, [0.1, 0.0, -0.2, math.pi / 2])


def test_read_unwraps_across_reads(plant, fake):
    fake.counters[1] = COUNTER_MAX - 9  # q2 went 10 counts down from its start
    assert plant.read(1.0).angles[3] == pytest.approx(expected_angle(-10, 512, -1, math.pi / 2))
    fake.counters[1] = 2**22  # then far up, but by less than half the range per read
    assert plant.read(1.0).angles[3] == pytest.approx(expected_angle(2**22, 512, -1, math.pi / 2))
    fake.counters[1] = (2**22 + 2**22 + 7) % 2**24  # past 2**23 raw: still continuous
    assert plant.read(1.0).angles[3] == pytest.approx(expected_angle(2**23 + 7, 512, -1, math.pi / 2))


def test_read_stamps_and_counts(plant):
    a, b = plant.read(1.0), plant.read(1.0)
    assert (a.seq, b.seq) == (1, 2)
    assert b.t_ns >= a.t_ns > 0


def test_read_timeout(plant):
    with pytest.raises(PlantTimeout, match="timeout"):
        plant.read(timeout_s=1e-12)


def test_read_failure_names_call_and_channel(plant, fake):
    fake.fail["data_read"] = lambda sd, ch: ch == 5
    with pytest.raises(PlantError, match=r"comedi\.data_read failed \(encoder theta: subdevice 5, channel 5\)"):
        plant.read(1.0)


def test_write_sends_the_right_raw_to_the_right_channel(plant, fake):
    plant.enable()
    fake.log.clear()
    tau = np.array([0.05, -0.004])
    plant.write(tau)
    v1 = 1 * 0.05 / (3.0 * 0.0071) * 2.0  # tau1: channel 2, gear 3, sign +1
    v2 = -1 * -0.004 / (1.0 * 0.02) * 0.5  # tau2: channel 0, sign -1
    assert fake.log == [("data_write", 1, 2, comedi_raw(v1)), ("data_write", 1, 0, comedi_raw(v2))]
    assert fake.ao == {2: comedi_raw(v1), 0: comedi_raw(v2)}
    cmd = plant.last_command
    np.testing.assert_allclose(cmd.volts, [v1, v2])
    assert cmd.clipped.tolist() == [False, False]
    np.testing.assert_array_equal(cmd.tau, tau)


def test_write_reports_clipping(plant, fake):
    plant.enable()
    plant.write(np.array([1.0, -1.0]))  # far beyond both limits
    cmd = plant.last_command
    assert cmd.clipped.tolist() == [True, True]
    np.testing.assert_allclose(cmd.volts, [8.0, 10.0])  # tau1's limit is 8 V; tau2's sign flips -1 N m to +
    assert fake.ao[2] == comedi_raw(8.0) and fake.ao[0] == AO_MAX


def test_write_refuses_while_disabled_and_bad_torques(plant, fake):
    fake.log.clear()
    with pytest.raises(PlantError, match="enable"):
        plant.write(np.zeros(2))
    plant.enable()
    fake.log.clear()
    for bad in (np.array([0.0, math.nan]), np.zeros(3), np.array([math.inf, 0.0])):
        with pytest.raises(StateError):
            plant.write(bad)
    assert fake.log == []  # nothing was sent


def test_enable_zeroes_then_asserts(plant, fake):
    fake.log.clear()
    plant.enable()
    assert fake.log == [("data_write", 1, 2, 8192), ("data_write", 1, 0, 8192),
                        ("dio_write", 3, 7, 1), ("dio_write", 2, 4, 0)]
    assert plant.enabled


def test_disable_writes_zero_volts_before_releasing_the_enable_lines(plant, fake):
    plant.enable()
    plant.write(np.array([0.03, 0.002]))
    fake.log.clear()
    plant.disable()
    assert fake.log == [("data_write", 1, 2, 8192), ("data_write", 1, 0, 8192),
                        ("dio_write", 3, 7, 0), ("dio_write", 2, 4, 1)]
    assert fake.dio == {(3, 7): 0, (2, 4): 1}  # both disabling levels (tau2's line is active-low)
    assert not plant.enabled
    plant.disable()  # twice is fine
    assert fake.ao == {2: 8192, 0: 8192}


def test_disable_tries_every_step_and_then_reports(plant, fake):
    plant.enable()
    fake.fail["data_write"] = lambda sd, ch, value: ch == 2
    fake.log.clear()
    with pytest.raises(PlantError, match=r"data_write failed \(drive tau1: subdevice 1, channel 2\)"):
        plant.disable()
    # tau2 was still zeroed and both lines were still released.
    assert ("data_write", 1, 0, 8192) in fake.log
    assert fake.dio == {(3, 7): 0, (2, 4): 1}
    assert not plant.enabled
    with pytest.raises(PlantError):
        plant.write(np.zeros(2))
    fake.fail.clear()  # the output recovers: the fixture's close() then succeeds


def test_close_disables_and_releases(fake, cal):
    p = ComediPlant(cal)
    p.open()
    p.enable()
    p.write(np.array([0.01, 0.01]))
    fake.log.clear()
    p.close()
    assert [c[0] for c in fake.log] == ["data_write", "data_write", "dio_write", "dio_write", "close"]
    assert fake.open_devices == 0 and not p.is_open
    p.close()  # twice is fine
    p.disable()
    with pytest.raises(PlantError, match="open"):
        p.read(1.0)


def test_context_manager(fake, cal):
    with ComediPlant(cal) as p:
        p.enable()
        p.write(np.array([0.01, -0.01]))
    assert fake.open_devices == 0 and fake.ao == {2: 8192, 0: 8192}


def test_wrong_subdevice_type_is_named_and_the_device_closed(fake):
    cal = Calibration.from_dict(_with("encoders.q1.subdevice", 1))  # an analog output, not a counter
    with pytest.raises(PlantError, match=r"encoders\.q1\.subdevice = 1 is not a counter subdevice") as info:
        ComediPlant(cal).open()
    assert fake.open_devices == 0
    assert fake.ao == {2: 8192, 0: 8192}  # the outputs it had set up were left at 0 V
    assert "encoders.q1" in str(info.value)


@pytest.mark.parametrize("path, value, message", [
    ("drives.tau1.subdevice", 5, r"drives\.tau1\.subdevice = 5 is not an analog-output"),
    ("drives.tau2.enable.subdevice", 1, r"drives\.tau2\.enable\.subdevice = 1 is not a digital-output"),
    ("encoders.phi.channel", 6, r"encoders\.phi\.channel = 6, but subdevice 5 has only 6 channels"),
    ("encoders.phi.subdevice", 9, r"encoders\.phi\.subdevice = 9, but /dev/comedi3 has only 6 subdevices"),
    ("drives.tau2.voltage_limit", 12.0, r"no output range holds \+-12 V \(drives\.tau2\.voltage_limit\)"),
    ("drives.tau2.range", 1, r"drives\.tau2\.range = 1, but .* has only 1 ranges"),
])
def test_configuration_mismatches_are_named(fake, path, value, message):
    cal = Calibration.from_dict(_with(path, value))
    with pytest.raises(PlantError, match=message):
        ComediPlant(cal).open()
    assert fake.open_devices == 0


def test_counter_width_comes_from_the_device(fake, cal):
    fake.maxdata[5] = 0xFFFF  # a 16-bit counter board
    with ComediPlant(cal) as p:
        fake.counters[0] = 0xFFFF  # phi one count below its start
        assert p.read(1.0).angles[1] == pytest.approx(expected_angle(-1, 4096, -1, 0.0))
    fake.maxdata[5] = 1000
    with pytest.raises(PlantError, match="not 2\\*\\*n - 1"):
        ComediPlant(cal).open()


def test_legacy_prefixed_names_work(monkeypatch, cal):
    legacy = LegacyComedi()
    monkeypatch.setitem(sys.modules, "comedi", legacy)
    with ComediPlant(cal) as p:
        legacy.counters[3] = 1000
        assert p.read(1.0).angles[0] == pytest.approx(expected_angle(1000, 2000, 1, 0.1))
        p.enable()
        p.write(np.zeros(2))
    assert legacy.open_devices == 0


def test_a_binding_without_a_function_is_reported(monkeypatch, cal):
    class NoInsn(FakeComedi):
        do_insn = None

    monkeypatch.setitem(sys.modules, "comedi", NoInsn())
    with pytest.raises(PlantError, match="neither do_insn nor comedi_do_insn"):
        ComediPlant(cal).open()


def test_exceptions_of_the_binding_become_plant_errors(plant, fake):
    def broken(*args):
        raise TypeError("in method 'comedi_data_read', argument 2 of type 'unsigned int'")

    fake.data_read = broken
    with pytest.raises(PlantError, match=r"comedi\.data_read failed \(encoder q1: subdevice 5, channel 3\): TypeError"):
        plant.read(1.0)


def test_calibration_order_is_the_reading_order():
    assert ENCODER_NAMES == ("q1", "phi", "theta", "q2")  # Reading.angles
    assert DRIVE_NAMES == ("tau1", "tau2")  # Plant.write


# ------------------------------------------- the real binding, if installed
@pytest.fixture
def real_comedi():
    """comedilib's SWIG module when it is importable (skipped otherwise: no board is needed)."""
    saved = {name: sys.modules.get(name) for name in ("comedi", "comedi.comedi")}
    try:
        module = import_comedi()
    except PlantError:
        pytest.skip("comedilib's Python bindings are not installed")
    yield module
    for name, value in saved.items():
        if value is None:
            sys.modules.pop(name, None)
        else:
            sys.modules[name] = value


def test_real_binding_names_and_calls(real_comedi, cal):
    api = _Api(real_comedi)
    for name in ("open", "close", "data_read", "data_write", "get_maxdata", "get_range", "find_range",
                 "get_n_ranges", "get_subdevice_type", "get_n_subdevices", "get_n_channels", "dio_config",
                 "dio_write", "do_insn", "errno", "strerror"):
        assert callable(api.fn(name))
    assert (api.const("SUBD_AO"), api.const("SUBD_DO"), api.const("SUBD_DIO"), api.const("SUBD_COUNTER")) == (2, 4, 5, 6)
    assert api.const("INSN_CONFIG") == INSN_CONFIG and api.const("AREF_OTHER") == AREF_OTHER
    assert real_comedi.cr_pack(2, 0, AREF_OTHER) == cr_pack(2, 0, AREF_OTHER)
    # Without a device every call fails the documented way: -1, or [-1, value] for data_read.
    status, _ = api.call("data_read", "probe", None, 5, 0, 0, 0)
    assert status == -1
    assert api.call("data_write", "probe", None, 1, 0, 0, 0, 8192) == -1


def test_real_binding_builds_the_counter_instruction(real_comedi, cal):
    p = ComediPlant(cal)
    p._api, p._dev = _Api(real_comedi), None  # no device: only the SWIG structures are exercised
    with pytest.raises(PlantError, match=r"comedi\.do_insn failed \(probe, INSN_CONFIG\)"):
        p._configure_counter(5, 2, "probe")  # a TypeError here would mean the structure was built wrong


def test_real_binding_open_failure(real_comedi):
    data = _with("device", "/nonexistent/comedi9")
    with pytest.raises(PlantError, match=r"comedi\.open\('/nonexistent/comedi9'\) failed: No such file"):
        ComediPlant(Calibration.from_dict(data)).open()
