"""The foot check of a motion: replay it in MuJoCo and measure skating, penetration, float.

:func:`check` / :func:`check_report` turn a kinematic replay (:mod:`.replay`) into the
foot-skate report (figures from :mod:`.metrics`).

The floor: ``floor=0.0`` (the default of :func:`check`) takes the file's ``y = 0`` as the
floor — what a DCC tool or a simulator will do with the file. ``floor="auto"`` puts it at a
low percentile of the lowest foot point (mocap floors are calibrated only to a few cm).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..analysis.phases import Step
from ..errors import PhysicsError
from . import metrics
from .humanoid import SIDES, Humanoid, build_humanoid, bvh_to_mujoco, humanoid_for
from .replay import Replay, box_corners, geom_lowest, replay


@dataclass(frozen=True)
class CheckParams:
    """Thresholds of the check, in metres and seconds (frame-rate independent)."""

    contact_height: float = 0.05  # skate ratio (GMD): contact below 5 cm in two frames
    skate_speed: float = 0.5  # skate ratio: above this horizontal speed (m/s) ...
    skate_window: float = 0.25  # ... per frame and as a mean over this (GMD: 5 frames, 20 fps)
    float_tolerance: float = 0.005  # PhysDiff: floating above 5 mm; at or below, on the floor
    reference_fps: float = metrics.REFERENCE_FPS  # PhysDiff skate: "adjacent" frames at 30 Hz
    still_speed: float = 0.1  # floor="auto": a foot point slower than this stands (m/s)


@dataclass(frozen=True)
class FootReport:
    """One foot's figures (mm; ratios in 0..1)."""

    skate_ratio: float  # frame pairs this foot skates (GMD rule)
    skate_mm: float  # PhysDiff skate of this foot
    penetrate_mm: float  # mean depth below the floor (MuJoCo)
    max_penetration_mm: float
    contact_ratio: float  # frame pairs with the foot below contact_height
    touch_ratio: float  # frames in which MuJoCo reports a foot-floor contact
    plan_footfalls: int = 0
    plan_slide_mm: float | None = None  # mean over footfalls of the foot's largest drift
    plan_error_mm: float | None = None  # mean distance from the planned position


@dataclass(frozen=True)
class FootSeries:
    """Per-frame traces for plots: ``time``/``height`` ``(T,)``; ``speed``, ``contact`` and
    ``skating`` ``(T-1,)`` per frame pair; dicts are keyed by foot."""

    time: np.ndarray
    height: dict[str, np.ndarray]
    speed: dict[str, np.ndarray]
    contact: dict[str, np.ndarray]
    skating: dict[str, np.ndarray]


@dataclass(frozen=True)
class PhysicsReport:
    """The physical check of one motion; :meth:`to_dict` is what :func:`check` returns."""

    name: str
    frames: int
    fps: float
    floor_m: float
    skate_ratio: float
    penetrate_mm: float
    float_mm: float
    skate_mm: float
    phys_err_mm: float
    max_penetration_mm: float
    feet: dict[str, FootReport]
    replay_fps: float
    plan_slide_mm: float | None = None
    plan_error_mm: float | None = None
    series: FootSeries | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """Plain dict (JSON-ready): every figure, ``feet`` per foot; no per-frame traces."""
        d = asdict(self)
        d.pop("series")
        return d


def _plan_by_foot(plan: Sequence, T: int) -> dict[str, list]:
    out: dict[str, list] = {s: [] for s in SIDES}
    for k, st in enumerate(plan):
        foot = getattr(st, "foot", None)
        if foot not in SIDES:
            raise PhysicsError(f"plan footfall {k} has foot {foot!r}; expected 'left' or 'right'")
        s, e = int(st.start), int(st.end)
        if not 0 <= s < e <= T:
            raise PhysicsError(f"plan footfall {k} spans frames {s}..{e}, outside the motion's "
                               f"{T} frames")
        out[foot].append(st)
    return out


def parse_floor(floor: float | str) -> float | None:
    """A floor height in metres from a number or its text; ``None`` for ``"auto"``.

    Raises:
        PhysicsError: neither a finite number nor ``"auto"``.
    """
    if isinstance(floor, str):
        if floor == "auto":
            return None
        try:
            floor = float(floor)
        except ValueError:
            raise PhysicsError(f"floor must be a height in metres or 'auto', got {floor!r}") \
                from None
    if not math.isfinite(float(floor)):
        raise PhysicsError(f"floor must be a finite height in metres, got {floor}")
    return float(floor)


def _plan_figures(hum: Humanoid, rep: Replay, steps: list) -> dict:
    if not steps:
        return {"plan_footfalls": 0, "plan_slide_mm": 0.0, "plan_error_mm": 0.0}
    f = hum.feet[steps[0].foot]
    centre = 0.5 * (rep.site_xpos[:, f.ankle, :2] + rep.site_xpos[:, f.toe, :2])
    targets = bvh_to_mujoco(np.array([np.asarray(st.position, float) for st in steps]))[:, :2]
    slide, err = metrics.footfall_sliding(centre, [(st.start, st.end) for st in steps], targets)
    return {"plan_footfalls": len(steps), "plan_slide_mm": 1e3 * float(slide.mean()),
            "plan_error_mm": 1e3 * float(err.mean())}


def check_report(motion, plan: Sequence[Step] | None = None, floor: float | str = 0.0,
                 params: CheckParams | None = None, humanoid: Humanoid | None = None,
                 feet: Mapping | None = None) -> PhysicsReport:
    """Replay ``motion`` in MuJoCo and measure foot skating, penetration and float.

    Args:
        motion: a :class:`~torchtexture.Motion` (BVH axes, metres).
        plan: optional planned footfalls (objects with ``foot``, ``start``, ``end`` and a BVH
            ``position``, e.g. :class:`~torchtexture.analysis.phases.Step`); adds sliding and
            placement error during them.
        floor: floor height in metres (BVH ``y``; default the file's ``y = 0``), or ``"auto"``
            for the median height of the feet's lowest points while they stand still.
        params: thresholds.
        humanoid: a humanoid built for this skeleton (built when ``None``).
        feet: optional foot override when building.

    Raises:
        PhysicsError: bad channels (shape, NaN), bad plan or floor.
        ContactError: the skeleton has no detectable feet.
    """
    prm = params or CheckParams()
    skel = motion.skeleton
    floor_m = parse_floor(floor)
    hum = humanoid or build_humanoid(skel, feet=feet)
    if not hum.skeleton.same_layout(skel):
        raise PhysicsError("the humanoid was built for a different skeleton than this motion's")
    rep = replay(hum, motion, floor_m or 0.0)
    fps = float(motion.fps)
    T = rep.geom_xpos.shape[0]
    m = hum.model
    k = metrics.reference_stride(fps, prm.reference_fps)
    corners = {s: box_corners(rep.geom_xpos[:, g], rep.geom_xmat[:, g], m.geom_size[g])
               for s, g in hum.foot_geoms.items()}
    tracks = {s: metrics.lowest_point_track(c) for s, c in corners.items()}
    if floor_m is None:  # penetration is read from MuJoCo: replay again with the floor there
        floor_m = metrics.estimate_floor(
            np.concatenate([tracks[s][0][:-1] for s in SIDES]),
            np.concatenate([tracks[s][2] * fps for s in SIDES]), prm.still_speed)
        rep = replay(hum, motion, floor_m)
    plan_steps = _plan_by_foot(plan, T) if plan is not None else None
    body_low = geom_lowest(m, rep.geom_xpos, rep.geom_xmat).min(axis=1) - floor_m
    series = FootSeries(np.arange(T) / fps, {}, {}, {}, {})
    feet_out: dict[str, FootReport] = {}
    depth, skating, stride_disp, stride_contact = {}, {}, [], []
    for i, s in enumerate(SIDES):
        height, _, disp = tracks[s]
        height = height - floor_m
        contact, skating[s], speed = metrics.skating(height, disp, fps, prm.contact_height,
                                                     prm.skate_speed, prm.skate_window)
        # PhysDiff skate: displacement between adjacent 30 Hz frames, on the floor in both
        _, _, d_k = metrics.lowest_point_track(corners[s], k)
        c_k = metrics.contact_pairs(height, prm.float_tolerance + 1e-9, k)
        d_k = d_k * (fps / (k * prm.reference_fps))  # per 1/reference_fps s when fps/ref is odd
        stride_disp.append(d_k)
        stride_contact.append(c_k)
        depth[s] = metrics.penetration_depth(rep.foot_contact_dist[:, i])
        feet_out[s] = FootReport(
            skate_ratio=metrics.ratio(skating[s]),
            skate_mm=1e3 * metrics.skate_displacement(d_k, c_k),
            penetrate_mm=1e3 * float(depth[s].mean()),
            max_penetration_mm=1e3 * float(depth[s].max()),
            contact_ratio=metrics.ratio(contact),
            touch_ratio=metrics.ratio(np.isfinite(rep.foot_contact_dist[:, i])),
            **(_plan_figures(hum, rep, plan_steps[s]) if plan_steps is not None else {}))
        series.height[s], series.speed[s] = height, speed
        series.contact[s], series.skating[s] = contact, skating[s]
    deepest = np.maximum(depth["left"], depth["right"])
    pen = 1e3 * float(deepest.mean())
    flo = 1e3 * float(metrics.float_height(body_low, prm.float_tolerance).mean())
    sk = 1e3 * metrics.skate_displacement(np.concatenate(stride_disp),
                                          np.concatenate(stride_contact))
    plan_keys = {}
    if plan_steps is not None:
        n = sum(f.plan_footfalls for f in feet_out.values())
        plan_keys = {key: (sum(getattr(f, key) * f.plan_footfalls for f in feet_out.values()) / n
                           if n else 0.0) for key in ("plan_slide_mm", "plan_error_mm")}
    return PhysicsReport(
        name=getattr(motion, "name", "") or "motion", frames=T, fps=fps, floor_m=floor_m,
        skate_ratio=metrics.ratio(skating["left"] | skating["right"]),
        penetrate_mm=pen, float_mm=flo, skate_mm=sk, phys_err_mm=pen + flo + sk,
        max_penetration_mm=1e3 * float(deepest.max()), feet=feet_out,
        replay_fps=rep.frames_per_second, series=series, **plan_keys)


def check(motion, plan: Sequence[Step] | None = None, floor: float | str = 0.0,
          params: CheckParams | None = None, humanoid: Humanoid | None = None,
          feet: Mapping | None = None) -> dict:
    """The physical check of ``motion`` as a dict (see :func:`check_report` for arguments).

    Keys: ``skate_ratio``, ``penetrate_mm``, ``float_mm``, ``skate_mm``, ``phys_err_mm``,
    ``max_penetration_mm``, ``feet`` (``{'left': {...}, 'right': {...}}``), ``floor_m``,
    ``frames``, ``fps``, ``replay_fps``, ``name`` and, with a plan, ``plan_slide_mm`` and
    ``plan_error_mm``.
    """
    return check_report(motion, plan, floor, params, humanoid, feet).to_dict()


def check_motions(motions: Sequence, floor: float | str = 0.0) -> list[PhysicsReport]:
    """Reports of motions, one humanoid per skeleton."""
    humanoids: list[Humanoid] = []
    return [check_report(m, floor=floor, humanoid=humanoid_for(m.skeleton, humanoids))
            for m in motions]
