"""No walking through each other: root-to-root distances over time, and free lanes.

Every pair of characters is compared at every frame (vectorised, in time chunks so memory
stays at about ``chunk_elems`` floats whatever ``n``). A character that comes within
:data:`~torchtexture.crowd.layout.MIN_DISTANCE` of another is moved sideways (along +X of the
scene) to a lane of its own beyond every other character's path.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch


def pair_min_distances(tracks: np.ndarray, chunk_elems: int = 2_000_000) -> np.ndarray:
    """``(n, n)`` least horizontal distance over time between every pair of root tracks
    ``(n, T, 2)`` (``x``, ``z`` in m); the diagonal is ``inf``. Tracks of different lengths
    must be padded with their last value first. The time chunks hold about ``chunk_elems``
    distances (16 MB of float64) whatever ``n`` (the distances do not depend on them)."""
    x = torch.as_tensor(np.asarray(tracks, dtype=np.float64))
    n, T, _ = x.shape
    best = torch.full((n, n), float("inf"), dtype=torch.float64)
    step = max(1, chunk_elems // max(1, n * n))
    for t0 in range(0, T, step):
        pts = x[:, t0:t0 + step].transpose(0, 1)  # (t, n, 2)
        d = torch.cdist(pts, pts).amin(dim=0)
        best = torch.minimum(best, d)
    best.fill_diagonal_(float("inf"))
    return best.numpy()


def offenders(dist: np.ndarray, min_distance: float) -> list[int]:
    """Characters to re-place so that no pair left is closer than ``min_distance``: the
    later character of each close pair, greedily (earlier characters keep their place)."""
    n = len(dist)
    close = dist < min_distance
    out: list[int] = []
    moving = np.zeros(n, bool)
    for i in range(n):
        for j in np.flatnonzero(close[i, :i]):
            if not moving[j] and not moving[i]:
                moving[i] = True
                out.append(i)
    return out


def free_lane_shift(tracks: np.ndarray, keep: np.ndarray, k: int, spacing: float) -> float:
    """``dx`` (m) that moves character ``k``'s track clear of every kept track by
    ``spacing``, to the +X side of them all."""
    right = float(tracks[keep, :, 0].max()) if keep.any() else float(tracks[k, :, 0].min())
    return right + spacing - float(tracks[k, :, 0].min())


def root_tracks(motions) -> np.ndarray:
    """``(n, T, 2)`` root ``x``, ``z`` of each motion, shorter ones padded with their end."""
    return padded_tracks([m.root_positions()[:, [0, 2]] for m in motions])


def padded_tracks(tracks: Sequence[np.ndarray]) -> np.ndarray:
    """``(n, T, 2)`` of ``n`` tracks ``(T_i, 2)``, shorter ones padded with their end
    (``T`` the longest)."""
    T = max(len(r) for r in tracks)
    out = np.zeros((len(tracks), T, 2))
    for i, r in enumerate(tracks):
        out[i, : len(r)] = r
        out[i, len(r):] = r[-1]
    return out
