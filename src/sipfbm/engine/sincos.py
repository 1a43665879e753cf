"""A branch-free sine and cosine in plain arithmetic (fdlibm's kernels), for SIMD lanes.

``math.sin`` and ``math.cos`` are calls into libm, which LLVM cannot vectorize;
:func:`sincos` is written in operations it can (``floor``, multiply, add, select),
so that the lockstep loop of :mod:`sipfbm.engine.lockstep` runs many lanes in one
instruction. The argument is reduced by ``pi/2`` in two Cody-Waite steps (three
parts of ``pi/2``, fdlibm's ``__ieee754_rem_pio2`` medium case) and the
polynomials are fdlibm's ``__kernel_sin`` and ``__kernel_cos`` (error below one
ulp on ``[-pi/4, pi/4]``). Within 1e-15 of libm for ``|x| <= RANGE``
(``tests/test_lockstep.py`` checks it on a dense grid); beyond that the
reduction loses accuracy, so callers stay within it.
"""

from __future__ import annotations

import math

#: Largest ``|x|`` for which the reduction keeps the result within 1e-15 of libm (tested), rad.
RANGE = 1.0e5

_INVPIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_1T = 6.07710050650619224932e-11
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


def sincos(x):
    """``(sin x, cos x)`` without a libm call (see the module docstring).

    Parameters
    ----------
    x : float
        Angle, rad; within 1e-15 of libm for ``|x| <= RANGE``.

    Returns
    -------
    (float, float)
    """
    fn = math.floor(x * _INVPIO2 + 0.5)
    r = x - fn * _PIO2_1
    w = fn * _PIO2_1T
    t = r
    w = fn * _PIO2_2
    r = t - w
    w = fn * _PIO2_2T - ((t - r) - w)
    y = r - w
    yt = (r - y) - w
    z = y * y
    v = z * y
    ps = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    s = y - ((z * (0.5 * yt - v * ps) - yt) - v * _S1)
    pc = z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    hz = 0.5 * z
    ww = 1.0 - hz
    c = ww + (((1.0 - ww) - hz) + (z * pc - y * yt))
    # Quadrant fn mod 4, as a float: 0 -> (s, c), 1 -> (c, -s), 2 -> (-s, -c), 3 -> (-c, s).
    qd = fn - 4.0 * math.floor(fn * 0.25)
    odd = qd == 1.0 or qd == 3.0
    sn = c if odd else s
    cn = s if odd else c
    sn = -sn if qd >= 2.0 else sn
    cn = -cn if (qd == 1.0 or qd == 2.0) else cn
    return sn, cn
