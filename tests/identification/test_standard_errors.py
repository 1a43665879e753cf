"""The standard errors of the fit when its residuals are correlated in time (Newey-West).

After the equation filter, neighbouring samples' residuals are not independent, and the textbook
``sigma^2 (X^T X)^-1`` understates how far an estimate can be from the truth. A regression whose
errors are an AR(1) process shows it: over many realizations the scatter of the estimates is
what ``hac_stderr`` reports, and about ``sqrt((1 + a) / (1 - a))`` times the textbook figure.
"""

from __future__ import annotations

import numpy as np

from sipfbm.identification.statistics import hac_stderr

A_AR = 0.8          # AR(1) coefficient of the errors (and of the regressors)
N, P, ROWS = 2000, 2, 2


def _ar1(rng, n, a, shape=()):
    e = rng.standard_normal((n, *shape))
    out = np.empty_like(e)
    out[0] = e[0] / np.sqrt(1 - a * a)
    for k in range(1, n):
        out[k] = a * out[k - 1] + e[k]
    return out


def _one_fit(rng):
    X = _ar1(rng, N, A_AR, (ROWS, P)).reshape(-1, P)         # two equations per sample, consecutive
    e = _ar1(rng, N, A_AR, (ROWS,)).reshape(-1)
    theta = np.array([1.0, -2.0])
    y = X @ theta + e
    x, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ x
    textbook = np.sqrt(np.diag(res @ res / (len(y) - P) * np.linalg.inv(X.T @ X)))
    hac = hac_stderr(X, res, ROWS, [N // 2, N // 2], lags=40)  # two logs, lags not crossing them
    return x - theta, textbook, hac


def test_newey_west_standard_errors_match_the_scatter_of_the_estimates():
    rng = np.random.default_rng(3)
    runs = [_one_fit(rng) for _ in range(300)]
    err = np.array([r[0] for r in runs])
    scatter = err.std(axis=0)
    textbook = np.mean([r[1] for r in runs], axis=0)
    hac = np.mean([r[2] for r in runs], axis=0)
    # Errors and regressors both AR(1) with a: the variance of the estimate is (1 + a^2) / (1 - a^2)
    # times the independent case's (3.6 for a = 0.8), which the textbook formula does not see.
    assert np.all(scatter / textbook > 1.6), (scatter, textbook)
    np.testing.assert_allclose(hac, scatter, rtol=0.2)


def test_with_independent_residuals_it_is_the_textbook_figure():
    rng = np.random.default_rng(4)
    X = rng.standard_normal((4000, 3))
    res = rng.standard_normal(4000)
    textbook = np.sqrt(np.diag(res @ res / (4000 - 3) * np.linalg.inv(X.T @ X)))
    np.testing.assert_allclose(hac_stderr(X, res, 1, [4000], lags=0), textbook, rtol=0.1)
