"""Style and variation statistics of takes: pure functions on arrays.

Used by ``eval/style_report.py`` to put real takes and samples side by side.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from ..motion.feet import Foot, find_feet
from ..motion.motion import unwrap_rotations
from ..motion.skeleton import Skeleton
from .bands import band_energy


def leg_joints(skel: Skeleton, foot: Foot) -> tuple[int, int]:
    """``(hip, knee)`` joint indices above a foot: the knee is the ankle's parent, the hip the
    knee's parent (names are never assumed)."""
    knee = skel.parents[foot.ankle]
    hip = skel.parents[knee] if knee >= 0 else -1
    if hip < 0:
        raise ValueError(f"the ankle {skel.names[foot.ankle]!r} has no knee and hip above it")
    return hip, knee


def main_rotation_column(channels: np.ndarray, skel: Skeleton, joint: int) -> int:
    """Channel index of ``joint``'s rotation channel with the largest variance (for a hip or
    knee, its flexion) in ``channels`` ``(T, C)``."""
    cols = [i for i, c in enumerate(skel.channels) if c.joint == joint and c.kind == "rotation"]
    if not cols:
        raise ValueError(f"joint {skel.names[joint]!r} has no rotation channel")
    return cols[int(np.argmax(channels[:, cols].var(axis=0)))]


def hip_knee_angles(motion, side: str = "left") -> np.ndarray:
    """``(T, 2)`` hip and knee flexion (deg, unwrapped) of one leg: the paper's Figure 4."""
    skel = motion.skeleton
    hip, knee = leg_joints(skel, find_feet(skel)[side])
    ch = unwrap_rotations(skel, motion.channels)
    return ch[:, [main_rotation_column(ch, skel, hip), main_rotation_column(ch, skel, knee)]]


def windows(table: np.ndarray, length: int, stride: int = 1) -> np.ndarray:
    """Sliding windows of a ``(T, D)`` table flattened to ``(W, length·D)``."""
    T = table.shape[0]
    if T < length:
        return np.zeros((0, length * table.shape[1]))
    idx = np.arange(0, T - length + 1, stride)[:, None] + np.arange(length)[None]
    return table[idx].reshape(len(idx), -1)


def nearest_window_distance(query: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """For each query window ``(Wq, F)``, RMS distance to the nearest reference window
    ``(Wr, F)``; returns ``(Wq,)``."""
    q = torch.as_tensor(query, dtype=torch.float64)
    r = torch.as_tensor(reference, dtype=torch.float64)
    d = torch.cdist(q, r).min(dim=1).values / np.sqrt(query.shape[1])
    return d.numpy()


def band_energy_table(bands: Sequence[np.ndarray]) -> np.ndarray:
    """Mean energy per band, ``[(K, T_i, D), ...] -> (K, D)``: :func:`bands.band_energy` of
    each take, averaged over takes weighted by length."""
    total = sum(b.shape[1] for b in bands)
    return sum(band_energy(b) * b.shape[1] for b in bands) / total
