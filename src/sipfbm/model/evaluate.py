"""Calling a generated kernel in plain Python (no JIT): used by the model and by the linearization."""

from __future__ import annotations

import numpy as np


def evaluate(kernel, shape: tuple[int, ...], *args) -> np.ndarray:
    """Call a generated kernel and return its output array.

    Parameters
    ----------
    kernel : callable
        A function of :mod:`sipfbm.model.numeric_generated` that writes into its last argument.
    shape : tuple of int
        Shape of that output.
    *args : numpy.ndarray
        The kernel's inputs (``rho``, maybe ``rhod``, and ``p``), in its order.

    Returns
    -------
    numpy.ndarray, shape ``shape``
    """
    out = np.empty(shape)
    kernel(*args, out)
    return out
