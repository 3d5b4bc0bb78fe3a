"""Small pure signal helpers shared by more than one wing (numpy only)."""

from __future__ import annotations

import numpy as np


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving mean of ``x`` ``(N,)`` over ``window`` samples, edges repeated.

    Returns ``(N,)``. (GMD pads with zeros; repeating the edge avoids biasing the ends low.)
    """
    x = np.asarray(x, dtype=np.float64)
    if window <= 1 or len(x) == 0:
        return x.copy()
    pad = window // 2
    xp = np.pad(x, (pad, window - 1 - pad), mode="edge")
    c = np.concatenate([[0.0], np.cumsum(xp)])
    return (c[window:] - c[:-window]) / window
