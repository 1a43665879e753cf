"""The standard errors of the fit: residuals correlated in time (Newey-West)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sipfbm.identification.filters import _DECIMATION


def _correlation_lags(settings: dict, dt: float) -> int:
    """Samples over which the fit's residuals are correlated: two periods of the last filter's cut-off."""
    if settings["equation_cutoff_hz"] is not None:
        return 2 * _DECIMATION
    angle = 0 if settings["cutoff_hz"] is None else int(2.0 / (settings["cutoff_hz"] * dt))
    return settings["window"] + angle


def hac_stderr(X: np.ndarray, e: np.ndarray, rows: int, lengths: Sequence[int], lags: int) -> np.ndarray:
    """Standard errors of a least-squares fit whose residuals are correlated in time (Newey-West).

    ``cov = (X^T X)^-1 S (X^T X)^-1`` with ``S`` the sum over each log of the products of the
    per-sample scores ``s_t = X_t^T e_t`` (the ``rows`` equations of one sample together) at lags up to
    ``lags``, Bartlett-weighted ``1 - l / (lags + 1)`` (Newey & West 1987): after the equation filter
    neighbouring samples are not independent, and the usual ``sigma^2 (X^T X)^-1`` understates the
    errors. With ``lags = 0`` it is the heteroskedasticity-consistent (White) estimate.

    Parameters
    ----------
    X : numpy.ndarray, shape (n rows, p)
        The (weighted, scaled) regressor, samples' equations consecutive.
    e : numpy.ndarray, shape (n rows,)
        Residuals of the fit.
    rows : int
        Equations per sample.
    lengths : sequence of int
        Samples per log (lags do not cross logs).
    lags : int
        Largest lag, samples.

    Returns
    -------
    numpy.ndarray, shape (p,)
    """
    p = X.shape[1]
    scores = (X * e[:, None]).reshape(-1, rows, p).sum(axis=1)
    S = np.zeros((p, p))
    start = 0
    for n in lengths:
        g = scores[start:start + n]
        start += n
        S += g.T @ g
        for lag in range(1, min(lags, n - 1) + 1):
            c = g[lag:].T @ g[:-lag]
            S += (1.0 - lag / (lags + 1.0)) * (c + c.T)
    inv = np.linalg.inv(X.T @ X)
    dof = X.shape[0] / max(X.shape[0] - p, 1)
    return np.sqrt(np.clip(np.diag(inv @ S @ inv) * dof, 0.0, None))
