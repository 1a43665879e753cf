"""sipfbm.core.checks: the one rule for "is this a real number", and the checker built on it."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from sipfbm import ParameterError, Parameters
from sipfbm.core.checks import is_real, real
from sipfbm.realtime.calibration import CalibrationError, Drive, Encoder

HUGE = 10**400


@pytest.mark.parametrize("x", [0, 1, -3, 2.5, np.float64(1.0), np.float32(0.5), np.int64(7), Fraction(1, 3)])
def test_is_real_accepts_finite_reals(x):
    assert is_real(x)


@pytest.mark.parametrize("x", [True, np.bool_(True), math.nan, math.inf, -math.inf, HUGE, -HUGE, "1", None,
                               1j, [1.0], np.array([1.0])])
def test_is_real_refuses_the_rest_without_raising(x):
    assert not is_real(x)


def test_real_returns_a_float_or_an_int():
    assert real(3, "x") == 3.0 and type(real(3, "x")) is float
    assert real(np.int64(3), "x", integer=True) == 3 and type(real(np.int64(3), "x", integer=True)) is int


@pytest.mark.parametrize("value, kwargs, words", [
    (True, {}, "must be a number (m), got True of type bool"),
    ("0.1", {}, "must be a number (m), got '0.1' of type str"),
    (math.nan, {}, "must be finite (m), got nan"),
    (HUGE, {}, "is too large (m): an integer of 401 digits"),
    (-HUGE, {"integer": True}, "is too large (m): an integer of 401 digits"),
    (0.0, {"positive": True}, "must be positive (m), got 0.0"),
    (-1, {"minimum": 0}, "must be >= 0 (m), got -1"),
    (63, {"maximum": 62, "integer": True}, "must be <= 62 (m), got 63"),
    (2.0, {"integer": True}, "must be an integer (m), got 2.0 of type float"),
])
def test_real_raises_the_given_class_naming_the_key(value, kwargs, words):
    with pytest.raises(KeyError) as info:
        real(value, "key 'arm'", error=KeyError, unit="m", **kwargs)
    assert info.value.args == (f"key 'arm' {words}",)


def test_real_calls_an_error_factory_with_the_name_and_the_detail():
    with pytest.raises(CalibrationError) as info:
        real(-1.0, "offset", error=lambda name, detail: CalibrationError(detail, key=name), positive=True)
    assert info.value.key == "offset" and info.value.detail == "must be positive, got -1.0"


def test_a_400_digit_integer_is_a_clean_error_naming_the_key_everywhere():
    with pytest.raises(ParameterError, match=r"parameter 'm1' is too large \(kg\): an integer of 400 digits"):
        Parameters(m1=10**399)
    with pytest.raises(CalibrationError, match="'offset' is too large") as info:
        Encoder(subdevice=0, channel=0, counts_per_rev=4096, sign=1, offset=10**399)
    assert info.value.key == "offset"
    with pytest.raises(CalibrationError, match="'channel' is too large"):
        Drive(subdevice=1, channel=10**399, volts_per_amp=1.0, torque_constant=0.1, sign=1)
