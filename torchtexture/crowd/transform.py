"""Rigid placement of a finished take in the scene: its root turned about +Y, then moved.

The same transform as :meth:`FootPlan.shifted`: turn by ``turn`` rad about the origin (a take
heading +Z then heads along ``(sin turn, cos turn)``), then translate by ``(dx, dz)`` m.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..motion.motion import Motion


def moved(motion: Motion, dx: float = 0.0, dz: float = 0.0, turn: float = 0.0) -> Motion:
    """``motion`` with its root channels placed by the rigid transform; joint positions
    ``(T, J, 3)`` become ``R_y(turn) p + (dx, 0, dz)``. Channel order and skeleton are kept."""
    sk = motion.skeleton
    ch = motion.channels.copy()
    _, _, pos_idx, _ = sk.channel_index_tables()
    p = pos_idx[0]
    if (p < 0).any():  # the root needs X, Y, Z position channels to be moved
        raise ValueError(f"motion {motion.name!r}: the root has no X/Y/Z position channels, "
                         "so it cannot be placed in the scene")
    c, s = np.cos(turn), np.sin(turn)
    x, z = ch[:, p[0]].copy(), ch[:, p[2]].copy()
    ch[:, p[0]] = c * x + s * z + dx
    ch[:, p[2]] = -s * x + c * z + dz
    order = sk.rotation_order(0)
    if turn and order:
        cols = [sk.channel_offset(0) + k for k, name in enumerate(sk.joint_channels[0])
                if name.endswith("rotation")]
        base = Rotation.from_euler(order.upper() + _missing(order), _padded(ch[:, cols], order),
                                   degrees=True)
        full = (Rotation.from_euler("Y", turn) * base).as_euler(order.upper() + _missing(order),
                                                              degrees=True)
        ang = np.unwrap(full[:, : len(order)], period=360.0, axis=0)
        ang += 360.0 * np.round((ch[:1, cols] - ang[:1]) / 360.0)  # stay near the original
        ch[:, cols] = ang
    return motion.with_channels(ch)


def _missing(order: str) -> str:
    return "".join(a for a in "XYZ" if a not in order.upper())


def _padded(angles: np.ndarray, order: str) -> np.ndarray:
    """Angles ``(T, len(order))`` padded with zeros for the axes the joint lacks."""
    return np.concatenate([angles, np.zeros((len(angles), 3 - len(order)))], axis=1)


def as_motions(motions, caller: str) -> list[Motion]:
    """``motions`` as a non-empty list of :class:`Motion` (``caller`` names the function in
    the errors): ``ValueError`` when empty, ``TypeError`` for anything that is not a Motion."""
    motions = list(motions)
    if not motions:
        raise ValueError(f"{caller} needs at least one Motion, got an empty sequence")
    for i, m in enumerate(motions):
        if not isinstance(m, Motion):
            raise TypeError(f"motions[{i}] is a {type(m).__name__}, expected a Motion")
    return motions
