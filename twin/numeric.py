"""Small numeric helpers for the control-rate hot path."""

from __future__ import annotations

import numpy as np


def clip(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``np.clip(a, lo, hi)`` for a float array, as two ufunc calls.

    The same values as ``np.clip`` (NaN propagates through both, signed zeros are
    kept), without its Python-level dispatch, which costs several times the clipping
    of a few elements.
    """
    return np.minimum(np.maximum(a, lo), hi)
