"""Physical plausibility metrics of a motion — pure functions on arrays.

Conventions: positions in metres in a Z-up world (MuJoCo's), heights measured above the
floor, speeds in m/s, time in frames at ``fps``. Every threshold is given in metres and
seconds, so a figure does not change with the frame rate of the take.

* Foot skating ratio (GMD / OmniControl): a foot is in contact over the frame pair
  ``(t, t+1)`` when its lowest point is below ``contact_height`` in both frames; it skates
  when its horizontal speed exceeds ``skate_speed`` both over that pair and as a moving mean
  over ``skate_window`` seconds. The ratio is the fraction of frame pairs that skate.
* PhysDiff figures: Penetrate (mean depth of the lowest foot point below the floor), Float
  (mean height of the lowest body point where it is above a tolerance), Skate (mean
  horizontal displacement of a foot on the floor between adjacent frames, "adjacent"
  meaning 1/``reference_fps`` s apart so 120 Hz and 30 Hz takes compare), and their sum.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._signal import moving_average
from ..analysis.floor import estimate_floor, lowest_point_track

__all__ = ["contact_pairs", "estimate_floor", "float_height", "footfall_sliding",
           "lowest_point_track", "penetration_depth", "ratio", "reference_stride",
           "skate_displacement", "skating"]

REFERENCE_FPS = 30.0  # PhysDiff's skate is a per-frame displacement; we report it at 30 Hz


def contact_pairs(height: np.ndarray, contact_height: float = 0.05,
                  stride: int = 1) -> np.ndarray:
    """Whether a point is below ``contact_height`` at frames ``t`` and ``t + stride``:
    ``(T-stride,)``."""
    low = np.asarray(height) < contact_height
    return low[:-stride] & low[stride:]


def skating(height: np.ndarray, displacement: np.ndarray, fps: float,
            contact_height: float = 0.05, skate_speed: float = 0.5,
            skate_window: float = 0.25) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """GMD/OmniControl foot skating of one foot.

    Args:
        height: ``(T,)`` height of the foot's lowest point above the floor (m).
        displacement: ``(T-1,)`` horizontal displacement of that point per frame pair (m).
        fps: frames per second.
        contact_height: contact when below this in both frames (m).
        skate_speed: skating above this horizontal speed (m/s).
        skate_window: the speed must also exceed ``skate_speed`` as a moving mean over this
            many seconds (GMD: 5 frames at 20 fps = 0.25 s).

    Returns:
        contact ``(T-1,)``, skating ``(T-1,)`` (bool) and speed ``(T-1,)`` (m/s).
    """
    speed = np.asarray(displacement, dtype=np.float64) * fps
    contact = contact_pairs(height, contact_height)
    window = max(1, int(round(skate_window * fps)))
    mean = moving_average(speed, window)
    return contact, contact & (speed > skate_speed) & (mean > skate_speed), speed


def ratio(mask: np.ndarray) -> float:
    """Fraction of true entries of ``mask`` ``(N,)``; 0 for an empty mask."""
    mask = np.asarray(mask, dtype=bool)
    return float(mask.mean()) if mask.size else 0.0


def penetration_depth(contact_distance: np.ndarray) -> np.ndarray:
    """Depth below the floor ``(T,)`` (m, >= 0) from signed contact distances ``(T,)``.

    Non-finite entries mean "no contact this frame" and give depth 0.
    """
    d = np.asarray(contact_distance, dtype=np.float64)
    return np.where(np.isfinite(d), np.maximum(-d, 0.0), 0.0)


def float_height(lowest: np.ndarray, tolerance: float = 0.005) -> np.ndarray:
    """PhysDiff float per frame ``(T,)``: the lowest body point's height where above
    ``tolerance``, else 0 (m)."""
    h = np.asarray(lowest, dtype=np.float64)
    return np.where(h > tolerance, h, 0.0)


def skate_displacement(displacement: np.ndarray, contact: np.ndarray) -> float:
    """PhysDiff skate: mean horizontal displacement (m) of a foot over the frame pairs where it
    is in contact, 0 when it never is.

    Args:
        displacement: ``(N,)`` displacement per frame pair (m); pairs of both feet may be pooled.
        contact: ``(N,)`` which pairs are in contact.
    """
    d = np.asarray(displacement, dtype=np.float64)[np.asarray(contact, dtype=bool)]
    return float(d.mean()) if d.size else 0.0


def reference_stride(fps: float, reference_fps: float = REFERENCE_FPS) -> int:
    """Frames between "adjacent frames" at ``reference_fps``: ``max(1, round(fps / ref))``."""
    return max(1, int(round(fps / reference_fps)))


def footfall_sliding(centre: np.ndarray, spans: Sequence[tuple[int, int]],
                     targets: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """How much a foot moves during footfalls, and how far it is from where it was planned.

    Args:
        centre: ``(T, 2)`` horizontal position of the foot's centre (m).
        spans: ``(start, end)`` frames of each footfall, ``end`` exclusive.
        targets: ``(S, 2)`` planned horizontal position of each footfall, or ``None``.

    Returns:
        slide ``(S,)``: largest horizontal distance of the foot from where it was at the
        footfall's first frame (m); error ``(S,)``: mean horizontal distance from the target
        over the footfall (m; NaN without targets).
    """
    centre = np.asarray(centre, dtype=np.float64)
    T = centre.shape[0]
    slide = np.zeros(len(spans))
    error = np.full(len(spans), np.nan)
    for k, (s, e) in enumerate(spans):
        s, e = max(0, int(s)), min(T, int(e))
        if e <= s:
            raise ValueError(f"footfall {k} spans frames {s}..{e}, outside the motion's {T}")
        seg = centre[s:e]
        slide[k] = np.linalg.norm(seg - seg[0], axis=1).max()
        if targets is not None:
            error[k] = np.linalg.norm(seg - np.asarray(targets, dtype=np.float64)[k],
                                      axis=1).mean()
    return slide, error
