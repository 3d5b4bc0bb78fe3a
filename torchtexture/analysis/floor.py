"""The floor a take's feet stand on, found from the take itself.

Mocap floors are calibrated only to a few centimetres, and the foot boxes of
:mod:`~torchtexture.motion.soles` are a guess at the actor's soles, so a take's planted feet
rarely stand exactly on its ``y = 0``: the CMU normal walks' stand 6–8 mm above it, the funky
walks' 2–3 cm. :func:`standing_floor` finds where they do stand — the median height of the
feet's lowest sole points while they stand still — and the style model puts each take on
that floor before analysing it, so its walks stand on ``y = 0`` (see
:class:`~torchtexture.StyleModel`'s ``floor``). The physical check's ``floor="auto"`` is the
same estimate, made on the MuJoCo foot boxes (the same points).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import TorchTextureError
from ..motion.feet import find_feet
from ..motion.motion import Motion
from ..motion.soles import sole


class FloorError(TorchTextureError, ValueError):
    """A take that cannot be put on its floor."""


STILL_SPEED = 0.1  # m/s: a sole point slower than this stands on the floor


def lowest_point_track(points: np.ndarray,
                       stride: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Height of the lowest of a set of body points and how that material point moves.

    Args:
        points: ``(T, K, 3)`` world positions (Z up) of ``K`` points fixed to the body (e.g.
            the corners of a foot's boxes).
        stride: displacement over this many frames.

    Returns:
        height ``(T,)`` of the lowest point, its index ``(T,)``, and the horizontal
        displacement ``(T-stride,)`` of the point that is lowest at frame ``t`` from ``t`` to
        ``t+stride``. Following one material point (not "whichever is lowest") means a foot
        rolling from heel to toe does not look like a jump.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"points must be (T, K, 3), got {points.shape}")
    if stride < 1:
        raise ValueError(f"stride must be at least 1, got {stride}")
    idx = np.argmin(points[..., 2], axis=1)
    t = np.arange(points.shape[0])
    height = points[t, idx, 2]
    a = t[:-stride] if stride < len(t) else t[:0]
    disp = np.linalg.norm(points[a + stride, idx[a], :2] - points[a, idx[a], :2], axis=-1)
    return height, idx, disp


def estimate_floor(height: np.ndarray, speed: np.ndarray, still_speed: float = STILL_SPEED,
                   percentile: float = 5.0) -> float:
    """Floor height (m) under a motion: the median height of the lowest foot points while they
    stand still.

    Args:
        height: ``(N,)`` heights of foot lowest points (frames of both feet may be pooled).
        speed: ``(N,)`` their horizontal speeds (m/s).
        still_speed: a point slower than this stands on the floor.
        percentile: without any still point, this percentile of all heights.

    Mocap floors are calibrated to within a few centimetres of zero; the median of planted
    heights is where the actor stood, and ignores marker noise on either side.
    """
    h = np.asarray(height, dtype=np.float64)
    if h.size == 0:
        raise ValueError("cannot estimate the floor of an empty motion")
    still = np.asarray(speed, dtype=np.float64) < still_speed
    return float(np.median(h[still])) if still.any() else float(np.percentile(h, percentile))


def sole_tracks(motion: Motion, feet: Mapping | None = None) -> dict[str, np.ndarray]:
    """World positions of each foot's sole points, Z up: ``{side: (T, P, 3)}`` (``x``, ``z``
    horizontal, ``y`` up, as :func:`lowest_point_track` takes them)."""
    skel = motion.skeleton
    pos, wrot = motion.world()
    out = {}
    for side, foot in find_feet(skel, feet).items():
        out[side] = sole(skel, foot).world(pos, wrot)[..., [0, 2, 1]]
    return out


def standing_floor(motion: Motion, feet: Mapping | None = None,
                   still_speed: float = STILL_SPEED) -> float:
    """Height (m, BVH ``y``) of the floor ``motion``'s feet stand on: :func:`estimate_floor`
    over both feet's lowest sole points.

    Raises:
        FloorError: fewer than 2 frames. ContactError / SoleError: the skeleton's feet cannot be
        found or have no length.
    """
    if motion.num_frames < 2:
        n = motion.num_frames
        raise FloorError(f"take {motion.name!r} has {n} frame{'' if n == 1 else 's'}: finding "
                         "its floor needs at least 2 (the feet's speed)")
    return tracks_floor(sole_tracks(motion, feet), motion.fps, still_speed)


def tracks_floor(tracks: Mapping[str, np.ndarray], fps: float,
                 still_speed: float = STILL_SPEED) -> float:
    """:func:`standing_floor` from sole point tracks already made: ``{side: (T, P, 3)}``,
    Z up (as :func:`sole_tracks` returns them), at ``fps``."""
    heights, speeds = [], []
    for pts in tracks.values():
        h, _, disp = lowest_point_track(pts)
        heights.append(h[:-1])
        speeds.append(disp * fps)
    return estimate_floor(np.concatenate(heights), np.concatenate(speeds), still_speed)


def on_floor(motion: Motion, floor: float) -> Motion:
    """``motion`` with its floor, ``floor`` metres up (BVH ``y``), moved to ``y = 0``: its
    root's ``Y`` position channel lowered by ``floor`` (the same take for ``floor == 0``).

    Raises:
        FloorError: the root has no ``Y`` position channel to lower.
    """
    if floor == 0.0:
        return motion
    skel = motion.skeleton
    col = [k for k, c in enumerate(skel.channels)
           if c.joint == 0 and c.kind == "position" and c.axis == 1]
    if not col:
        raise FloorError(f"take {motion.name!r} stands {1e3 * floor:.1f} mm off y = 0, but its "
                         f"root {skel.names[0]!r} has no Yposition channel to lower it by: "
                         "take it as recorded (floor=0.0)")
    ch = motion.channels.copy()
    ch[:, col[0]] -= floor
    return motion.with_channels(ch)
