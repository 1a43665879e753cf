"""The one place where the API checks that a value is a real number.

Three functions, used by every validator of numbers in the package
(:class:`~sipfbm.core.params.Parameters`, the calibration of the real-time rig,
scenario files, the settings of the simulator and of the controllers):

* :func:`is_real` -- a predicate, for checks that build their own message;
* :func:`real` -- a checker that returns the value as a ``float`` (or an
  ``int``) and otherwise raises the caller's error class with a message that
  names the key;
* :func:`setting` -- :func:`real` for an argument of a computation: it raises
  :class:`~sipfbm.core.errors.SettingsError` naming the argument in ``exc.settings``,
  which the CLI turns into its option's name.

The rule, written once: a real number is an instance of
:class:`numbers.Real` (Python ``int`` and ``float``, NumPy integer and floating
scalars, :class:`fractions.Fraction`) that is not a ``bool`` (nor
``numpy.bool_``) and converts to a finite ``float``. A Python ``int`` too
large for a float (``10**400``) is not one: it gives a clean error naming the
key, never an ``OverflowError`` traceback.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any, Literal, overload

__all__ = ["ErrorFactory", "is_real", "real", "setting"]

#: A callable ``(name, detail) -> exception`` that :func:`real` raises, for
#: error classes that carry the key in an attribute (e.g.
#: ``lambda name, detail: CalibrationError(detail, key=name)``).
ErrorFactory = Callable[[str, str], BaseException]


def _as_float(x: Any) -> float | None:
    """``float(x)`` for a real number (see the module docstring), None for anything else."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        return None
    try:
        value = float(x)
    except (OverflowError, TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def is_real(x: Any) -> bool:
    """Whether ``x`` is a finite real number.

    Parameters
    ----------
    x : object
        Any value.

    Returns
    -------
    bool
        True for an ``int``, ``float``, NumPy integer or floating scalar or
        other :class:`numbers.Real` that converts to a finite ``float``; False
        for ``bool``, ``nan``, ``inf``, an ``int`` too large for a float
        (``10**400``), strings, arrays and the rest.
    """
    return _as_float(x) is not None


def _raise(error: type[BaseException] | ErrorFactory, name: str, detail: str) -> BaseException:
    if isinstance(error, type):
        return error(f"{name} {detail}")
    return error(name, detail)


@overload
def real(value: Any, name: str, *, error: type[BaseException] | ErrorFactory = ..., unit: str | None = ...,
         positive: bool = ..., integer: Literal[False] = ..., minimum: float | None = ...,
         maximum: float | None = ...) -> float: ...
@overload
def real(value: Any, name: str, *, error: type[BaseException] | ErrorFactory = ..., unit: str | None = ...,
         positive: bool = ..., integer: Literal[True], minimum: float | None = ...,
         maximum: float | None = ...) -> int: ...
def real(value: Any, name: str, *, error: type[BaseException] | ErrorFactory = ValueError,
         unit: str | None = None, positive: bool = False, integer: bool = False,
         minimum: float | None = None, maximum: float | None = None) -> float | int:
    """Check that ``value`` is a finite real number within bounds, and return it.

    Signature (for callers: params, calibration, scenario files)::

        real(value, name, *, error=ValueError, unit=None, positive=False,
             integer=False, minimum=None, maximum=None) -> float   # int if integer

    Parameters
    ----------
    value : object
        The value to check.
    name : str
        How the message names the value, e.g. ``"parameter 'L'"`` or
        ``"key 't_final'"`` when ``error`` is a class; the bare key (e.g.
        ``"offset"``) when ``error`` is an :data:`ErrorFactory`.
    error : exception class or ErrorFactory, optional
        What to raise. A class is raised as ``error(f"{name} {detail}")``; a
        callable is called as ``error(name, detail)`` and its result raised.
        ``detail`` reads ``"must be positive (kg), got 0.0"``, ``"must be a
        number (m), got '0.1' of type str"``, ``"must be finite (rad), got
        nan"``, ``"is too large (V): an integer of 400 digits"``,
        ``"must be >= 0 (m/s^2), got -9.81"``, ``"must be <= 62, got 63"``.
        Default :class:`ValueError`.
    unit : str, optional
        Unit named in the message, in parentheses; none if omitted.
    positive : bool, optional
        Require ``value > 0``.
    integer : bool, optional
        Require an integer (``int`` or NumPy integer, not a float such as
        ``2.0``) and return it as an ``int``.
    minimum, maximum : float, optional
        Inclusive bounds.

    Returns
    -------
    float or int
        ``float(value)``, or ``int(value)`` with ``integer=True``.

    Raises
    ------
    exception
        ``error`` (see above) if ``value`` is a bool, not a real number (or
        not an integer with ``integer=True``), an ``int`` too large for a
        float, not finite, or out of bounds.
    """
    u = f" ({unit})" if unit else ""
    kind = "an integer" if integer else "a number"
    wrong_type = isinstance(value, bool) or not isinstance(value, numbers.Integral if integer else numbers.Real)
    if wrong_type:
        raise _raise(error, name, f"must be {kind}{u}, got {value!r} of type {type(value).__name__}")
    try:
        number = float(value)
    except OverflowError:
        digits = len(str(abs(int(value))))
        raise _raise(error, name, f"is too large{u}: an integer of {digits} digits") from None
    except (TypeError, ValueError):
        raise _raise(error, name, f"must be {kind}{u}, got {value!r} of type {type(value).__name__}") from None
    if not math.isfinite(number):
        raise _raise(error, name, f"must be finite{u}, got {value!r}")
    if positive and not number > 0.0:
        raise _raise(error, name, f"must be positive{u}, got {value!r}")
    exact = int(value) if integer else number  # an int compares exactly, beyond 2**53 too
    if minimum is not None and exact < minimum:
        raise _raise(error, name, f"must be >= {minimum:g}{u}, got {value!r}")
    if maximum is not None and exact > maximum:
        raise _raise(error, name, f"must be <= {maximum:g}{u}, got {value!r}")
    return exact


def _settings_error(name: str, detail: str) -> BaseException:
    from sipfbm.core.errors import SettingsError

    return SettingsError(f"{name} {detail}", (name,))


def setting(value: Any, name: str, *, unit: str | None = None, positive: bool = False, integer: bool = False,
            minimum: float | None = None, maximum: float | None = None) -> float | int:
    """:func:`real` raising :class:`~sipfbm.core.errors.SettingsError` with ``settings == (name,)``.

    Parameters
    ----------
    value : object
    name : str
        The argument's name, as the caller's signature spells it (the CLI maps it to an option).
    unit : str, optional
        As :func:`real`.
    positive : bool, optional
        As :func:`real`.
    integer : bool, optional
        As :func:`real`.
    minimum : float, optional
        As :func:`real`.
    maximum : float, optional
        As :func:`real`.

    Returns
    -------
    float or int
    """
    return real(value, name, error=_settings_error, unit=unit, positive=positive, integer=integer, minimum=minimum,
                maximum=maximum)


def real_array(value, name: str, shape: tuple[int, ...], *, broadcast: bool = False,
                allow_inf: bool = False) -> np.ndarray:
    """``value`` as a float array of ``shape`` (finite unless ``allow_inf``), else a SettingsError naming ``name``.

    Parameters
    ----------
    value : array_like
        What the user gave.
    name : str
        Its name, said in the error.
    shape : tuple of int
        The shape it must have.
    broadcast : bool
        Broadcast ``value`` to ``shape`` first (a scalar for a vector of equal entries).
    allow_inf : bool
        Accept infinite entries (a limit that is "none").

    Returns
    -------
    numpy.ndarray
        A new float array of ``shape``.

    Raises
    ------
    SettingsError
        Not real, NaN, infinite (unless allowed) or of another shape.
    """
    import numpy as np

    from sipfbm.core.errors import SettingsError

    try:
        if np.iscomplexobj(value):
            raise TypeError("complex")
        arr = np.array(value, dtype=float)
        if broadcast:
            arr = np.broadcast_to(arr, shape).copy()
    except (TypeError, ValueError, OverflowError):
        arr = None
    ok = arr is not None and arr.shape == shape and not np.any(np.isnan(arr))
    ok = ok and (allow_inf or bool(np.all(np.isfinite(arr))))
    if not ok:
        text = repr(value)
        text = text if len(text) <= 80 else text[:77] + "..."
        raise SettingsError(f"{name} must be a finite real array of shape {shape}, got {text}", (name,))
    return arr
