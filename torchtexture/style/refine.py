"""§3.2.2 refinement: one Adam loop on the style log-likelihood and the foot constraints.

The variables are corrections to the sampled band values of the DOFs that carry the feet
(the root's and both legs'), in units of each band's spread, plus a correction of the root's
planar position and heading: a value per frame plus coarse control points every 4, 16 and 64
frames (linear between), so a drift is corrected in a few steps. The root path integrates
velocities and yaw rate, so a plant at frame ``t`` would depend on every earlier frame;
instead the feet move the path only through this correction (gradients stay local), while
the velocities keep the style's own values under the soft term. One objective, for every
character at once::

    loss = soft · (−mean log-likelihood of every DOF's band windows)           (the style)
         + hard(i) · (plant + heel + floor_w · (floor + clearance))             (the feet)
         + hard(i) · accel                                                      (the root)
         + smooth · ‖second difference of the corrections‖² + path · ‖root − plan path‖²

*plant*: every sole point a footfall stands on — all of them while the heel is down, the toe
box's while it is up — at its planned place on the floor (:mod:`~torchtexture.motion.soles`:
the corners of the MuJoCo humanoid's foot boxes, so what is pinned is what the check
measures). *accel*: the root's horizontal acceleration above ``root_accel`` or the sampled
path's own (the root correction may not jerk the pelvis to reach a foot), and with
``root_accel_y`` its vertical acceleration above that. *floor*: no corner of a foot box
below the floor at any frame — the sole points and the boxes' top corners, which a foot
turned over puts lowest (the check's MuJoCo contacts measure all eight). *clearance*: a foot
that is not down stays ``approach_height`` above the floor on the frames next to its
footfalls and ``clearance`` above it further away; on a footfall's toe frames the back of
the heel is as high as the style's is that long before toe off (a target weighed as a pin
is, in *plant*). The hard weight grows geometrically over the first part of the loop while
the step size decays; once the hard weight has reached its last value (and after
``min_iterations``), a character stops moving when its feet are within ``tolerance`` of
every target, and is no longer computed; one that is not within it when the schedule's
``iterations`` are done goes on for up to ``extra_iterations`` more steps at the schedule's
last step size (the root height's in full, see ``height_step``). Then a last pass, as the
paper's, moves only the free leg and the upper body under the same objective without the
path term: the root (its DOFs and its correction) is frozen on every frame and a leg
wherever its foot is down, so planted feet stay where the main loop put them.

Everything is batched over characters × bands × DOFs × frames; the kernel sums of the soft
term are exact and chunked (:mod:`~torchtexture.style.window_density`).
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import torch
from tqdm.auto import tqdm

from .._heap import keep_freed_memory
from ..analysis.gait import GaitStats
from ..motion.features import ROOT_DERIVED, FeatureSpec
from ..motion.limbs import Limbs, limb_points
from ..motion.soles import FlatFoot, Sole, SoleError
from .adam import RowAdam
from .plan import SIDES, FootPlan
from .window_density import WindowDensity


@dataclass(frozen=True)
class RefineParams:
    """Weights and schedule of the refinement (lengths in metres).

    Attributes:
        iterations: Adam steps of the main loop's schedule (the hard weight's ramp, the
            learning rate's decay).
        extra_iterations: steps after it, at the schedule's last learning rate and (with
            ``ramp`` ≤ 1) hard weight, of the characters not yet within ``tolerance`` (a
            stopped character is not computed, so these cost in proportion to the characters
            still moving). 1000 rather than 350: the funky walk's stragglers converge slowly
            at that step size, and at 350 4–6 of 20 per plan were still short of
            ``tolerance`` (a first footfall under a pelvis rising from a crouch was met at
            12 mm after 500 steps in all, 6.9 after 800, 3.5 after 1150). The normal walk's
            characters all stop within the schedule, so they never take these steps; a
            footfall out of reach costs its walker all of them (:meth:`capped` cuts them).
        min_iterations: steps before a character may stop.
        final_iterations: steps of the last pass (free leg and upper body).
        upper_step: the upper body's Adam steps in the last pass, as a fraction of the free
            leg's. Under the soft term alone the upper body drifts towards the densities'
            modes, so the walks grow alike; short steps let it follow the refined legs but stay
            the one sampled (diversity of the straight plan's walks: 0.658 at 1.0, 0.669 at
            0.5, 0.673 at 0.35, 0.676 at 0.25, raw 0.666). Longer steps smooth more of a
            glitchy style's top band (the funky walk's per angle: 10.7× real at 1.0, 20× at
            0.35, 23× at 0.25, raw 22×).
        height_step: the root height's Adam steps in the main loop's schedule, as a fraction
            of the other DOFs' (the last pass never moves it). The feet reach their plan partly by
            lowering the pelvis: the funky walk's samples stand 2–4 cm too high for their
            plans' steps, and while the kinematics read the height from the detached path
            table (so no foot could pull on it) its legs were straight at the footfalls it
            missed (251 / 194 / 468 / 175 missed on timeline / straight / circle / in-place;
            12 / 5 / 10 / 1 at full steps, 17 / 13 / 14 / 6 at 0.15). At full steps every
            normal walk's pelvis also sinks to the one height its plan allows, the same in
            every walk: the straight plan's diversity 0.654 at 1.0, 0.662 at 0.2, 0.665 at
            0.15 (raw 0.664). The extra steps of the characters still short of their plan
            after the schedule (``extra_iterations``) move the height in full steps: a funky
            sample's pelvis can jump up to 0.39 m in a frame (its takes crouch to 0.47 m, but
            move at most 4.4 cm a frame), and shorter steps do not bring it back in time
            (funky timeline, seed 2: 5 footfalls missed, worst 60 mm; in full steps 2, worst
            7 mm).
        lr: first Adam step, in band-std units (the root offset: in units of 5 cm);
            lr_end: the last.
        soft, smooth, path: weights of the style, smoothness and root-path terms.
        floor: weight of the floor and clearance term relative to the plant term. The floor
            term averages over every point and frame, the plant term over the pinned ones
            (46 % of them on the normal walk's plans), so per point and frame a sole point or
            a box's top corner 1 cm low costs 4.6 times what a pinned point 1 cm off costs.
            A toe part's heel rise is not weighed so: it is a target, weighed as a pin is.
        hard: (first, last) weight of the plant, floor, clearance and root-acceleration
            terms.
        ramp: fraction of ``iterations`` over which the hard weight grows.
        soft_frames: fraction of frames the soft term scores per step (a fresh random subset
            each step; 1.0 scores all; with the ±4-frame windows, 0.04 still puts a gradient
            on 3 frames in 10 each step). 0.04 rather than 0.06: the normal walk's refine
            report within 0.01 (its diversity 0.000–0.003 higher), the funky walk's feet,
            contacts and top band as good, and a third less of the soft term, the largest
            single part of a step at 100 characters (0.06 rather than 0.12 before: 9 % less
            time; 0.12 rather than 0.15: 5 %).
        sole_lift: planted sole points stand this high above the floor. The style model puts
            its takes on their floor (``StyleModel(floor="auto")``), so its walks' planted feet
            stand on ``y = 0`` and pinning them here keeps the takes' legs. (Fitted on the
            takes as recorded, whose planted feet stand 6–8 mm up, pinning them at 1 mm
            stretched the stance knee 9° straighter than the takes' on straight plans.) Lifts
            near ``check``'s 5-mm float tolerance would make its skate and float readings a
            coin flip per frame, so the lift stays well under it.
        approach_height: a free foot's lowest point on the frames next to its footfalls: it
            lands from and lifts off to this height in one frame, so the contact detector reads
            its footfalls where they are planned (a foot that hovers lower, slower than
            0.3 m/s, reads as down a frame or two early: planned-phase agreement 0.88 on the
            default plan with 8 mm, 0.91 with 18 mm).
        clearance, clearance_frames: a free foot further than ``clearance_frames`` from its
            footfalls stays this high.
        landing_frames, landing_speed: on this many frames before a footfall (and after it),
            the foot is no further from where it lands (lifts off) than the style's own feet
            are at that time (``landing_speed=None``: :meth:`GaitStats.reach`, the takes'
            median; :data:`LANDING_SPEED` × time where the style has no such figure), or
            than ``landing_speed`` (m/s) × time: it comes in to land and leaves as the
            style's feet do, instead of stopping dead or skimming the floor at speed.
        landing_min: on those frames the foot is also at least this fraction (0–1) of that
            distance away — no more than half its swing's length, for steps on the spot — so
            it does not creep in (the one-sided bound let refined feet come in at half the
            takes' speed, and the contact detector read their strikes early).
        tolerance: a character is done when every pinned point is this close to its target
            and no corner of a foot box is below the floor by more than this. A pinned
            foot still moves within it, so it sets the skate against the steps taken
            (default plan, 20 characters: 3 mm 0.76 mm skate after 87 steps, 2.5 mm ~0.5
            after ~95, 2 mm 0.31 after 107; the held-out walk 0.88 / 0.66 / 0.43 mm).
        miss: a footfall whose worst pinned point is further than this is reported missed.
        window: frames either side in the soft term's densities (paper: 8).
        betas, eps: Adam's.
        offset_levels: time scales (frames) of the root offset's variables: 1 is a value per
            frame; ``s > 1`` a control point every ``s`` frames, linear between. A drift of
            the root to correct over a second then moves a few coarse variables, not every
            frame's one Adam step at a time.
        root_accel: the root's horizontal acceleration (m/s²) above which the hard terms
            penalise it — or the sampled path's own acceleration at that frame where higher —
            so feet are not reached by jerking the pelvis (real normal walks at 30 fps peak at
            5–14, raw samples at about 9).
        root_accel_y: the root's vertical acceleration (m/s²) above which the hard terms
            penalise it — or the sample's own at that frame where higher (``None``: not
            penalised). The feet alone do not hold the pelvis height: to reach its footfalls a
            funky walker's refined pelvis moved by up to 0.10 m in a frame (3–13 of 20 walkers
            per plan over 5 cm, up to 157 m/s²; its takes at most 4.4 cm a frame, 11.8 m/s²).
            The normal walk's takes peak at 20.5 m/s², its refined walkers at 15–19.
    """

    iterations: int = 150
    extra_iterations: int = 1000
    min_iterations: int = 30
    final_iterations: int = 15
    upper_step: float = 0.35
    height_step: float = 0.15
    lr: float = 0.05
    lr_end: float = 0.02
    soft: float = 1.0
    floor: float = 10.0
    hard: tuple[float, float] = (10.0, 10000.0)
    ramp: float = 0.3
    smooth: float = 1.0
    path: float = 1.0
    soft_frames: float = 0.04
    sole_lift: float = 0.001
    approach_height: float = 0.018
    clearance: float = 0.015
    clearance_frames: int = 3
    landing_frames: int = 4
    landing_speed: float | None = None
    landing_min: float = 0.7
    tolerance: float = 0.0025
    miss: float = 0.005
    window: int = 4
    root_accel: float = 8.0
    root_accel_y: float | None = 40.0
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    offset_levels: tuple[int, ...] = (1, 4, 16, 64)

    def capped(self, iterations: int | None) -> RefineParams:
        """These parameters with at most ``iterations`` main-loop steps, extra ones included
        (``torchtexture sample --iterations``): the schedule is kept and the extra steps cut,
        or, below the schedule's length, the schedule itself is cut; ``None``: unchanged."""
        if iterations is None:
            return self
        n = int(iterations)
        if n >= self.iterations:
            return replace(self, extra_iterations=n - self.iterations)
        return replace(self, iterations=n, extra_iterations=0,
                       min_iterations=min(self.min_iterations, n))


@dataclass(frozen=True)
class FootfallFit:
    """How well one footfall was met: errors of its pinned sole points (mm)."""

    index: int
    foot: str
    start: int
    end: int
    mean_mm: float
    max_mm: float
    missed: bool


@dataclass
class RefineResult:
    """What refinement returns.

    Attributes:
        bands: ``(B, K, T, D)`` refined band values.
        root_offset: ``(B, T, 3)`` root correction added to the integrated path: ``x``, ``z``
            (m) and heading (rad).
        iterations: ``(B,)`` main-loop steps each character took.
        converged: ``(B,)`` bool, met ``tolerance`` before the main loop ran out (extra
            iterations included).
        footfalls: per character, one :class:`FootfallFit` per footfall.
        history: per step of both loops, the mean of every term (and the worst pinned point)
            over the characters still moving at that step, its hard weight and step size.
        seconds: wall time.
    """

    bands: torch.Tensor
    root_offset: torch.Tensor
    iterations: np.ndarray
    converged: np.ndarray
    footfalls: list[list[FootfallFit]]
    history: list[dict] = field(default_factory=list)
    seconds: float = 0.0

    def missed(self) -> list[list[FootfallFit]]:
        """Per character, the footfalls that missed their targets by more than ``miss``."""
        return [[f for f in ff if f.missed] for ff in self.footfalls]

    def summary(self) -> str:
        """One line per character: iterations, worst footfall, and any misses."""
        lines = []
        for b, ff in enumerate(self.footfalls):
            worst = max((f.max_mm for f in ff), default=0.0)
            mean = float(np.mean([f.mean_mm for f in ff])) if ff else 0.0
            miss = [f for f in ff if f.missed]
            text = (f"character {b}: {int(self.iterations[b])} iterations, {len(ff)} footfalls, "
                    f"planted-foot error mean {mean:.2f} mm, worst {worst:.2f} mm")
            if miss:
                text += "; missed: " + ", ".join(
                    f"#{f.index} {f.foot} frames {f.start}..{f.end} by {f.max_mm:.1f} mm"
                    for f in miss)
            lines.append(text)
        return "\n".join(lines)


def check_soles(soles: dict[str, Sole]) -> None:
    """Refinement follows both feet's sole points as one ``(2, P)`` block, four bottom corners
    per box, and reads each box's top corners off its bottom ones: raise
    :class:`~torchtexture.motion.soles.SoleError` where the feet have different numbers (a
    toe box on one foot only), or where a foot's points are not whole boxes (each box's top
    corners one offset above its bottom ones)."""
    n = {s: len(soles[s].local) for s in SIDES}
    if n["left"] != n["right"]:
        raise SoleError(f"the left foot has {n['left']} sole points and the right {n['right']}: "
                        "refinement needs both feet alike (a toe box on both, or on neither)")
    for s in SIDES:
        if _boxes(soles[s]) is None:
            raise SoleError(f"the {s} foot's {n[s]} sole points are not boxes of four bottom "
                            "corners with their top corners one offset above them")


def _boxes(so: Sole) -> np.ndarray | None:
    """Per box of ``so`` (four bottom corners in :data:`~torchtexture.motion.soles.CORNERS`
    order), the coefficients ``(P / 4, 3)`` of its top offset ``v`` (top corner − bottom
    corner) on ``e_u = front_left − back_left``, ``e_l = back_left − back_right`` and
    ``e_u × e_l``: a rotation keeps them, so in the world ``v`` is the same combination of
    the corners' own differences. ``None`` if the points are not such boxes."""
    local = np.asarray(so.local, np.float64)
    top = np.asarray(so.top_local, np.float64)
    P = len(local)
    joints = np.asarray(so.joints)
    if P == 0 or P % 4 or top.shape != local.shape:
        return None
    out = []
    tol = 1e-6 * max(float(np.abs(local).max()), 1e-3)  # a sole kept in float32 passes
    for c, v, j in zip(local.reshape(-1, 4, 3), (top - local).reshape(-1, 4, 3),
                       joints.reshape(-1, 4), strict=True):
        if (j != j[0]).any() or np.abs(v - v[0]).max() > tol:
            return None
        e_u, e_l = c[2] - c[0], c[0] - c[1]
        basis = np.stack([e_u, e_l, np.cross(e_u, e_l)], axis=1)
        if abs(np.linalg.det(basis)) < 1e-15:
            return None
        out.append(np.linalg.solve(basis, v[0]))
    return np.asarray(out)


def _top_heights(pts: torch.Tensor, coef: torch.Tensor) -> torch.Tensor:
    """Heights ``(..., P)`` of the boxes' top corners from the sole points ``(..., P, 3)``
    (four bottom corners per box) and :func:`_boxes`' coefficients ``(2, P / 4, 3)`` of each
    foot: a top corner is its bottom corner plus the box's top offset, which a rigid foot
    turns as it turns the corners' differences — so no more kinematics is run for them
    (16 more points had made a refinement step's kinematics about 40 % longer)."""
    c = pts.unflatten(-2, (-1, 4))  # (..., 2, nb, 4, 3)
    e_u = c[..., 2, :] - c[..., 0, :]
    e_l = c[..., 0, :] - c[..., 1, :]
    cross_y = e_u[..., 2] * e_l[..., 0] - e_u[..., 0] * e_l[..., 2]
    v_y = coef[..., 0] * e_u[..., 1] + coef[..., 1] * e_l[..., 1] + coef[..., 2] * cross_y
    return (c[..., 1] + v_y.unsqueeze(-1)).flatten(-2)


@dataclass(frozen=True)
class FootGeometry:
    """The feet of one skeleton for refinement: its limbs and each foot's sole."""

    limbs: Limbs
    soles: dict[str, Sole]
    flat: dict[str, FlatFoot]

    def __post_init__(self) -> None:
        check_soles(self.soles)

    def points(self) -> tuple[list[int], np.ndarray]:
        """The points refinement follows, for :func:`limb_points`: the root, then the left
        and the right sole points — positions in ``limbs.joints`` ``(1 + 2P,)`` and offsets
        in their joints' frames ``(1 + 2P, 3)``. The boxes' top corners are read off the
        sole points (:meth:`top_coefficients`)."""
        where = {j: k for k, j in enumerate(self.limbs.joints)}
        joints, local = [0], [np.zeros((1, 3))]
        for s in SIDES:
            so = self.soles[s]
            joints += [where[int(j)] for j in so.joints]
            local.append(np.asarray(so.local, dtype=np.float64))
        return joints, np.concatenate(local)

    def top_coefficients(self) -> np.ndarray:
        """``(2, P / 4, 3)``: per foot and box, :func:`_boxes`' coefficients, from which
        :func:`_top_heights` gives the top corners' heights."""
        return np.stack([_boxes(self.soles[s]) for s in SIDES])


@dataclass(frozen=True)
class Targets:
    """Per character the plan as tensors: ``target`` ``(B, T, 2, P, 3)`` sole point
    positions, ``pin`` ``(B, T, 2, P)`` which are pinned; ``tether`` ``(B, T, 2, P, 3)``,
    ``tether_mask`` ``(B, T, 2, P)`` and ``tether_radius`` ``(B, T, 2)``: near a footfall, how
    far a point may be from where it lands or lifted off, and ``tether_inner`` ``(B, T, 2)``
    how far it is at least; ``low`` ``(B, T, 2, P)`` the least
    height of each foot's sole points, ``heel`` ``(B, T, 2, P)`` bool where that is a toe
    part's heel rise (a target, weighed as a pin), ``planted`` ``(B, T, 2)`` bool, ``path``
    ``(B, T, 3)`` or ``None`` and ``has_path`` ``(B,)``."""

    target: torch.Tensor
    pin: torch.Tensor
    tether: torch.Tensor
    tether_mask: torch.Tensor
    tether_radius: torch.Tensor
    tether_inner: torch.Tensor
    low: torch.Tensor
    heel: torch.Tensor
    planted: torch.Tensor
    path: torch.Tensor
    has_path: torch.Tensor


def plan_targets(plans: Sequence[FootPlan], geom: FootGeometry, params: RefineParams,
                 dtype: torch.dtype = torch.float32, swing: GaitStats | None = None
                 ) -> Targets:
    """Sole point targets, pins and least heights of every character's plan.

    A swinging foot between two footfalls stays above ``swing``'s height profile (the
    style's own swing, :attr:`GaitStats.swing_height`) and above ``params.clearance``; on the
    last frames of a footfall's toe part the back of the heel is as high as the style's is
    that long before toe off (:attr:`GaitStats.heel_rise`), so the contact detector reads the
    heel up where the plan has it."""
    B, T = len(plans), plans[0].frames
    P = geom.soles["left"].local.shape[0]
    target = np.zeros((B, T, 2, P, 3))
    pin = np.zeros((B, T, 2, P), bool)
    tether = np.zeros((B, T, 2, P, 3))
    tmask = np.zeros((B, T, 2, P), bool)
    tradius = np.zeros((B, T, 2))
    tinner = np.zeros((B, T, 2))
    low = np.zeros((B, T, 2))
    heel_low = np.full((B, T, 2, P), -np.inf)  # the back of the heel in a toe part
    planted = np.zeros((B, T, 2), bool)
    path = np.zeros((B, T, 3))
    has_path = np.zeros(B, bool)
    backs = {s: np.flatnonzero(geom.soles[s].heel_back) for s in SIDES}
    for b, plan in enumerate(plans):
        if plan.frames != T:
            raise ValueError("every plan of one refinement must have the same number of frames")
        low[b] = plan.floor + params.clearance
        if plan.path is not None:
            path[b] = plan.path
            has_path[b] = True
        for i, s in enumerate(SIDES):
            near = np.zeros(T, bool)
            adjacent = np.zeros(T, bool)
            ball = geom.soles[s].ball
            own = [f for f in plan.footfalls if f.foot == s]
            for j, f in enumerate(own):
                a, e = f.start, f.end
                # the swing's length into (out of) this footfall: a foot need not keep further
                # from its footfall than half of it (steps on the spot)
                stride = [np.inf if not 0 <= j + d < len(own) else
                          float(np.linalg.norm(np.subtract(f.position, own[j + d].position)))
                          for d in (-1, 1)]
                c, sn = math.cos(f.heading), math.sin(f.heading)
                off = geom.flat[s].offsets  # (P, 2) lateral, forward
                xz = np.stack([f.position[0] + c * off[:, 0] + sn * off[:, 1],
                               f.position[1] - sn * off[:, 0] + c * off[:, 1]], axis=1)
                y = plan.floor + params.sole_lift + geom.flat[s].heights
                target[b, a:e, i] = np.stack([xz[:, 0], y, xz[:, 1]], axis=1)
                pin[b, a:f.heel_off, i] = True
                pin[b, f.heel_off:e, i] = ball
                for k in range(1, params.landing_frames + 1):
                    for t, t_ref, lift in ((a - k, a, False), (e - 1 + k, e - 1, True)):
                        if 0 <= t < T and not planted[b, t, i]:
                            tether[b, t, i] = target[b, t_ref, i]
                            tmask[b, t, i] = pin[b, t_ref, i]
                            tradius[b, t, i] = _reach(swing, params, k / plan.fps, lift)
                            tinner[b, t, i] = min(params.landing_min * tradius[b, t, i],
                                                  0.5 * stride[int(lift)])
                planted[b, a:e, i] = True
                m = params.clearance_frames
                near[max(0, a - m):min(T, e + m)] = True
                adjacent[max(0, a - 1):a] = True
                adjacent[e:min(T, e + 1)] = True
            swinging = np.zeros(T, bool)
            for f0, f1 in zip(own[:-1], own[1:], strict=True):
                if swing is None or f1.start - f0.end < 2:
                    continue
                t = np.arange(f0.end, f1.start)
                h = np.clip(swing.swing_floor((t - f0.end + 0.5) / (f1.start - f0.end)), 0, None)
                low[b, t, i] = plan.floor + np.where(near[t], h, np.maximum(h, params.clearance))
                swinging[t] = True
            low[b, near & ~swinging, i] = plan.floor
            low[b, adjacent, i] = np.maximum(low[b, adjacent, i],
                                             plan.floor + params.approach_height)
            low[b, planted[b, :, i], i] = plan.floor
            tmask[b, planted[b, :, i], i] = False
            if swing is not None and swing.heel_rise:
                back = backs[s]
                for f in own:
                    if f.heel_off < f.end:
                        t = np.arange(f.heel_off, f.end)
                        h = swing.heel_floor((f.end - t) / plan.fps,
                                             (t - f.heel_off + 1) / plan.fps)
                        heel_low[b, t[:, None], i, back[None, :]] = plan.floor + h[:, None]

    def t(x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(x, dtype=dtype)

    return Targets(t(target), torch.as_tensor(pin), t(tether), torch.as_tensor(tmask),
                   t(tradius), t(tinner), t(np.maximum(low[..., None], heel_low)),
                   torch.as_tensor(heel_low > low[..., None]),
                   torch.as_tensor(planted), t(path),
                   torch.as_tensor(has_path))


#: m/s: how fast a landing foot may come in where the style has no landing figures
LANDING_SPEED = 0.4


def _reach(gait: GaitStats | None, params: RefineParams, seconds: float, lift: bool) -> float:
    """How far a foot may be from where it lands (lifts off) ``seconds`` before (after): a
    fixed ``landing_speed`` × ``seconds``, or as far as the style's own feet are
    (:meth:`GaitStats.reach`), else :data:`LANDING_SPEED` × ``seconds``."""
    if params.landing_speed is not None:
        return params.landing_speed * seconds
    # past the frames the takes measured, the bound keeps growing (never tightens)
    r = None if gait is None else gait.reach(seconds, lift, beyond_speed=LANDING_SPEED)
    return LANDING_SPEED * seconds if r is None else r


@dataclass(frozen=True)
class RefineProblem:
    """Everything one refinement needs besides the samples.

    Attributes:
        spec: the DOF table layout (FK through it).
        fps: frame rate.
        geom: the feet.
        lower: DOF columns of the root and legs (moved by the main loop), ``(S_l,)``.
        upper: the other modelled DOF columns (moved by the last pass only), ``(S_u,)``.
        leg_of: ``(D,)`` 0 = left leg, 1 = right leg, -1 = root or upper body.
        root_dofs: ``(D,)`` bool, the root's DOFs.
        band_std: ``(K, D)`` spread of every band of every DOF in the data (variable units).
        density_lower, density_all: soft-term densities of the lower DOFs / of every DOF
            the last pass moves (and any conditioned on one; read from the whole table).
        phase_labels: labels of the densities' phase slots.
        gait: the style's gait statistics (its swing height profile bounds free feet).
    """

    spec: FeatureSpec
    fps: float
    geom: FootGeometry
    lower: torch.Tensor
    upper: torch.Tensor
    leg_of: torch.Tensor
    root_dofs: torch.Tensor
    band_std: torch.Tensor
    density_lower: WindowDensity
    density_all: WindowDensity
    phase_labels: torch.Tensor
    gait: GaitStats | None = None


def _slots(phases: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    lut = torch.full((int(max(int(labels.max()), int(phases.max()))) + 1,), 0, dtype=torch.int64)
    lut[labels] = torch.arange(len(labels))
    return lut[phases]


def _floor_violations(y: torch.Tensor, top_y: torch.Tensor, low: torch.Tensor,
                      heel: torch.Tensor, floor: torch.Tensor
                      ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """How far the feet are under what holds them up (m, ≥ 0).

    Args:
        y, top_y: ``(b, T, 2, P)`` heights of the sole points and of the boxes' top corners.
        low: ``(b, T, 2, P)`` each sole point's least height (the floor, a free foot's
            clearance, a toe part's heel rise); heel: ``(b, T, 2, P)`` bool, where that is
            the heel rise; floor: ``(b,)`` floor heights.

    Returns:
        ``floor_v`` ``(b, T, 2, P, 2)``: the sole points under their least height — the heel
        rise's points under the floor only — and the top corners under the floor (a foot
        turned over: the check's MuJoCo contacts measure every corner, so refinement keeps
        them all up); ``heel_v`` ``(b, T, 2, P)``: a heel short of the style's rise, a target
        missed that refinement weighs as it does a pin (as a floor it had weighed 4.6 times
        more than a pin, and a funky walker whose toe part was five frames long turned its
        foot over to lift its heel 75 mm in a frame); ``below`` ``(b, T, 2, P, 2)``: every
        point under the floor.
    """
    f = floor.view(-1, 1, 1, 1)
    low_v = torch.relu(low - y)
    below = torch.stack([torch.relu(f - y), torch.relu(f - top_y)], dim=-1)
    floor_v = torch.stack([torch.where(heel, below[..., 0], low_v), below[..., 1]], dim=-1)
    return floor_v, low_v * heel, below


def _second_difference(x: torch.Tensor) -> torch.Tensor:
    """``x[t+1] − 2 x[t] + x[t−1]`` along frames: ``(B, T, ...) -> (B, T − 2, ...)``."""
    return x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]


def _roughness(x: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
    """Mean squared second difference along time of ``x`` ``(B, T, ..., D)`` → ``(B,)``;
    with ``weight`` ``(D,)``, the squares of column ``d`` weigh ``weight[d]`` and are summed
    over the last dimension instead of averaged (so weights ``1/n`` on a set of ``n``
    columns give that set's mean)."""
    return _Roughness.apply(x, weight)


class _Roughness(torch.autograd.Function):
    """:func:`_roughness` with its gradient written out. The tensors are as large as the
    refinement's variables, so every pass over one counts: the second differences are made in
    two passes, their squares summed per column in one (a norm), and the gradient — the
    second differences' own second differences, ``Dᵀ D x`` — in four."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
        if x.shape[1] < 3:
            ctx.short = True
            return x.new_zeros(x.shape[0])
        ctx.short = False
        d = x[:, 2:] + x[:, :-2]
        d.sub_(x[:, 1:-1], alpha=2.0)  # (B, T-2, ..., D)
        if weight is None:
            ctx.save_for_backward(d, None)
            return torch.linalg.vector_norm(d.flatten(1), dim=1).square() / d[0].numel()
        per = d[0].numel() // d.shape[-1]  # averaged over all but the last dimension
        w = weight.to(d.dtype) / per
        ctx.save_for_backward(d, w)
        sq = torch.linalg.vector_norm(d, dim=tuple(range(1, d.dim() - 1))).square()  # (B, D)
        return (sq * w).sum(-1)  # not sq @ w: a matrix product's rows depend on the batch

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        if ctx.short:
            return None, None
        d, w = ctx.saved_tensors
        scale = (2.0 * grad).view(-1, *([1] * (d.dim() - 1)))
        scale = scale / d[0].numel() if w is None else scale * w
        # Dᵀ g for the second difference D: g padded by two frames either side, then the
        # same stencil again; out_t = g_t − 2 g_{t−1} + g_{t−2}
        pad = [0, 0] * (d.dim() - 2) + [2, 2]
        gp = torch.nn.functional.pad(d, pad)  # (B, T+2, ..., D)
        out = gp[:, 2:] + gp[:, :-2]
        out.sub_(gp[:, 1:-1], alpha=2.0)
        return out.mul_(scale), None


def refine(problem: RefineProblem, bands: torch.Tensor, plans: Sequence[FootPlan],
           phases: torch.Tensor, progress: torch.Tensor, params: RefineParams | None = None,
           generators: Sequence[torch.Generator] | None = None, show_progress: bool = False,
           log: Callable[[dict], None] | None = None, starts: torch.Tensor | None = None
           ) -> RefineResult:
    """Refine sampled bands so the feet follow ``plans`` while the style holds.

    Args:
        problem: the model's refinement tables (:meth:`StyleModel.refine_problem`).
        bands: ``(B, K, T, D)`` sampled band values.
        plans: one :class:`FootPlan` per character, each of ``T`` frames.
        phases: ``(B, T)`` phase labels the samples were drawn in; progress: ``(B, T)``.
        params: weights and schedule.
        generators: one per character, for the soft term's random frame subsets (default:
            seeded by the character's index).
        show_progress: a tqdm bar over steps with the current terms.
        log: called with every step's terms.
        starts: ``(B, 3)`` where each root path starts (``x``, ``z``, heading rad).

    Returns:
        :class:`RefineResult`; the characters are independent of each other (a character's
        result does not depend on the others in the batch).

    While it runs, the C heap keeps freed memory for reuse
    (:func:`~torchtexture._heap.keep_freed_memory`): each step frees and allocates the same
    tensors of up to tens of MB.
    """
    with keep_freed_memory():
        return _refine(problem, bands, plans, phases, progress, params, generators,
                       show_progress, log, starts)


def _refine(problem: RefineProblem, bands: torch.Tensor, plans: Sequence[FootPlan],
            phases: torch.Tensor, progress: torch.Tensor, params: RefineParams | None,
            generators: Sequence[torch.Generator] | None, show_progress: bool,
            log: Callable[[dict], None] | None, starts: torch.Tensor | None) -> RefineResult:
    t0 = time.perf_counter()
    p = params or RefineParams()
    B, K, T, D = bands.shape
    if len(plans) != B:
        raise ValueError(f"{len(plans)} plans for {B} characters")
    dtype = torch.float32
    prob = problem
    raw = bands.to(dtype)
    tg = plan_targets(plans, prob.geom, p, dtype, prob.gait)
    slot = _slots(phases, prob.phase_labels)
    prog = progress.to(dtype)
    gens = list(generators) if generators is not None else \
        [torch.Generator().manual_seed(b) for b in range(B)]
    lower, upper = prob.lower, prob.upper
    std = prob.band_std.to(dtype)
    std_low, std_all = std[:, lower].view(1, 1, K, -1), std.view(1, 1, K, D)
    # frame-major (B, T, K, ·): a frame's values of every band side by side, as the soft
    # term's windows read them; the main loop's soft term sees only the lower DOFs and the
    # (fixed) DOFs they are conditioned on, so no (B, T, K, D) tensor is made per step
    raw_f = raw.transpose(1, 2).contiguous()  # (B, T, K, D)
    raw_table = raw.sum(1)  # (B, T, D)
    par = prob.density_lower.parents
    extra = torch.as_tensor(sorted(set(par[par >= 0].tolist()) - set(lower.tolist())),
                            dtype=torch.int64)
    raw_low, raw_extra = raw_f[..., lower], raw_f[..., extra]
    dens_low = prob.density_lower.on_columns(torch.cat([lower, extra]))
    z_low = torch.zeros(B, T, K, len(lower), dtype=dtype, requires_grad=True)
    # the last pass moves every DOF but the path's (its variables are made from z_low then);
    # its smoothness is the mean over the lower DOFs plus the mean over the upper ones
    z_all: list[torch.Tensor] = []  # [(B, T, K, D)] once the last pass begins
    rough_w = torch.zeros(D, dtype=dtype)
    rough_w[lower] = 1.0 / max(1, len(lower))
    rough_w[upper] = 1.0 / max(1, len(upper))
    # the root offset at several time scales: per frame, and linear between control points
    # every s frames, so a drift to correct over a second moves a few coarse variables
    # instead of every frame's by one Adam step at a time
    levels = tuple(int(s_) for s_ in p.offset_levels)
    if not levels or min(levels) < 1:
        raise ValueError(f"offset_levels must be frame counts ≥ 1, got {p.offset_levels!r}")
    if not (math.isfinite(p.upper_step) and p.upper_step >= 0):
        raise ValueError(f"upper_step must be a finite fraction ≥ 0, got {p.upper_step!r}")
    if p.root_accel_y is not None and not (math.isfinite(p.root_accel_y)
                                           and p.root_accel_y > 0):
        raise ValueError(f"root_accel_y must be None or a finite acceleration > 0 (m/s²), "
                         f"got {p.root_accel_y!r}")
    if not (math.isfinite(p.height_step) and p.height_step >= 0):
        raise ValueError(f"height_step must be a finite fraction ≥ 0, got {p.height_step!r}")
    if not (math.isfinite(p.landing_min) and 0 <= p.landing_min <= 1):
        raise ValueError(f"landing_min must be a fraction in [0, 1], got {p.landing_min!r}")
    for name in ("iterations", "extra_iterations"):
        v = getattr(p, name)
        least = 1 if name == "iterations" else 0
        if not isinstance(v, numbers.Integral) or isinstance(v, bool) or v < least:
            raise ValueError(f"{name} must be a whole number ≥ {least}, got {v!r}")
    offs = [torch.zeros(B, (T - 1) // s_ + 2 if s_ > 1 else T, 3, dtype=dtype,
                        requires_grad=True) for s_ in levels]
    interp = []
    for s_ in levels:
        t_ = torch.arange(T)
        interp.append((t_ // s_, ((t_ % s_).to(dtype) / s_).view(1, T, 1)))
    OFF_UNIT = 0.05  # m and rad
    fps2 = float(prob.fps) ** 2
    own_y = None  # (B, T - 2) the vertical acceleration the root may have: the sample's own
    if p.root_accel_y is not None and T > 2:
        # root.height is column 0 of the full DOF table (a constant when not modelled)
        hy = prob.spec.full_columns(raw_table, [0])[..., 0]
        own_y = (_second_difference(hy).abs() * fps2).clamp(min=p.root_accel_y)
    start_pose = None if starts is None else starts.to(dtype)
    floors = torch.as_tensor([pl.floor for pl in plans], dtype=dtype)
    point_joints, point_local = prob.geom.points()
    point_local = torch.as_tensor(point_local, dtype=dtype)
    top_coef = torch.as_tensor(prob.geom.top_coefficients(), dtype=dtype)
    history: list[dict] = []

    def rows(t: torch.Tensor | None, sel: torch.Tensor | None) -> torch.Tensor | None:
        return t if sel is None or t is None else t.index_select(0, sel)

    def assemble(sel: torch.Tensor | None, full: bool
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Of the characters ``sel`` (default all): the band values the soft term reads —
        all DOFs ``(b, T, K, D)`` if ``full`` (the last pass), else the lower DOFs and the
        DOFs they are conditioned on —, the DOF table ``(b, T, D)``, the root offset
        ``(b, T, 3)`` and the correction (``(b, T, K, D)`` or the lower ``(b, T, K, S_l)``)."""
        if full:
            z = rows(z_all[0], sel)
            x = torch.addcmul(rows(raw_f, sel), z, std_all)
            return x, x.sum(2), offset(sel) * OFF_UNIT, z
        zl = rows(z_low, sel)
        c_low = zl * std_low
        x = torch.cat([rows(raw_low, sel) + c_low, rows(raw_extra, sel)], dim=-1)
        table = rows(raw_table, sel).index_add(-1, lower, c_low.sum(2))
        return x, table, offset(sel) * OFF_UNIT, zl

    def offset(sel: torch.Tensor | None) -> torch.Tensor:
        total = None
        for s_, v, (i0, fr) in zip(levels, offs, interp, strict=True):
            v = rows(v, sel)
            part = v if s_ == 1 else v[:, i0] * (1 - fr) + v[:, i0 + 1] * fr
            total = part if total is None else total + part
        return total

    def frames_subset(who: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, T)`` frames the soft term scores this step: a fresh random subset for each
        character in ``who`` (default all), none for the others — a character's stream
        advances only on its own steps, so it does not depend on when the others stop."""
        if p.soft_frames >= 1.0:
            full = torch.ones(B, T, dtype=torch.bool)
            return full if who is None else full & who.unsqueeze(1)
        return torch.stack([torch.rand(T, generator=g) < p.soft_frames
                            if who is None or bool(who[b]) else torch.zeros(T, dtype=torch.bool)
                            for b, g in enumerate(gens)])

    def terms(density: WindowDensity | None, use: torch.Tensor | None,
              sel: torch.Tensor | None = None, full: bool = True) -> dict[str, torch.Tensor]:
        """Every term, per character ``(b,)``, of the characters ``sel`` (default all); no
        soft term without a ``density``; ``full``: all DOFs move (else the lower ones)."""
        x, table, o, zl = assemble(sel, full)
        world = limb_points(prob.spec, prob.geom.limbs, table, prob.fps, point_joints,
                            point_local, root_offset=o, start_pose=rows(start_pose, sel),
                            path_table=table.detach())  # (b, T, 1 + 2P, 3)
        root_xz = world[..., 0, 0::2]
        pts = world[..., 1:, :].unflatten(-2, (2, -1))  # (b, T, 2, P, 3)
        top_y = _top_heights(pts, top_coef)  # (b, T, 2, P)
        err = (pts - rows(tg.target, sel)).pow(2).sum(-1)  # (b, T, 2, P)
        pin_b = rows(tg.pin, sel)
        pin = pin_b.to(dtype)
        n_pin = pin.sum((1, 2, 3)).clamp(min=1.0)
        plant = (err * pin).sum((1, 2, 3)) / n_pin / 0.01**2
        gap = (pts - rows(tg.tether, sel))[..., 0::2].contiguous().norm(dim=-1)  # (b,T,2,P)
        over = ((torch.relu(gap - rows(tg.tether_radius, sel).unsqueeze(-1))
                 + torch.relu(rows(tg.tether_inner, sel).unsqueeze(-1) - gap))
                * rows(tg.tether_mask, sel))
        plant = plant + over.pow(2).sum((1, 2, 3)) / n_pin / 0.01**2
        y = pts[..., 1]
        fl = rows(floors, sel)
        floor_v, heel_v, below = _floor_violations(y, top_y, rows(tg.low, sel),
                                                   rows(tg.heel, sel), fl)
        plant = plant + heel_v.pow(2).sum((1, 2, 3)) / n_pin / 0.01**2
        floor = p.floor * floor_v.pow(2).sum(-1).mean((1, 2, 3)) / 0.01**2
        soft = (fl * 0.0 if density is None else
                -density.log_prob_frames(x, rows(slot, sel), rows(prog, sel), rows(use, sel)))
        smooth = (_roughness(zl, rough_w if full else None)
                  + _roughness(o / OFF_UNIT) * (OFF_UNIT / 0.01) ** 2)
        # the correction may not make the pelvis jump to reach a foot: the root's acceleration
        # stays under root_accel, or under the sampled path's own where that is higher (the
        # style's own peaks are kept; the path is detached, only the correction answers)
        acc = _second_difference(root_xz).norm(dim=-1) * fps2
        with torch.no_grad():
            path_xz = root_xz - o[..., :2]
            own = (_second_difference(path_xz).norm(dim=-1) * fps2).clamp(min=p.root_accel)
        accel = torch.relu(acc - own).pow(2).mean(-1) if T > 2 else fl * 0.0
        if own_y is not None:
            # nor jump up or down to reach one: the vertical acceleration stays under
            # root_accel_y, or under the sample's own where that is higher
            ry = world[..., 0, 1]
            acc_y = _second_difference(ry).abs() * fps2
            accel = accel + torch.relu(acc_y - rows(own_y, sel)).pow(2).mean(-1)
        path_err = ((root_xz - rows(tg.path, sel)[..., :2]).pow(2).sum(-1).mean(-1) / 0.1**2
                    * rows(tg.has_path, sel).to(dtype))
        with torch.no_grad():
            pin_err = torch.where(pin_b, err.sqrt(), torch.zeros_like(err)).amax((1, 2, 3))
            below_max = below.amax((1, 2, 3, 4))
        return {"soft": soft, "plant": plant, "floor": floor, "smooth": smooth,
                "path": path_err, "accel": accel, "pin_max": pin_err, "below_max": below_max,
                "err": err, "x": x, "o": o}

    def record(stage: str, i: int, tm: dict, w_hard: float, lr: float) -> dict:
        row = {"stage": stage, "iteration": i, "hard_weight": w_hard, "lr": lr}
        for k in ("soft", "plant", "floor", "accel", "smooth", "path"):
            row[k] = float(tm[k].detach().mean())
        row["pin_max_mm"] = 1e3 * float(tm["pin_max"].max())
        row["below_max_mm"] = 1e3 * float(tm["below_max"].max())
        history.append(row)
        if log is not None:
            log(row)
        return row

    # ----------------------------------------------------------------- main loop
    opt = RowAdam([z_low, *offs], lr=p.lr, betas=p.betas, eps=p.eps)
    # the root's height takes shorter steps
    height_cols = torch.as_tensor([k for k, d in enumerate(lower.tolist())
                                   if prob.spec.dof_names[d] == ROOT_DERIVED[0]],
                                  dtype=torch.int64)
    short_height = p.height_step != 1.0 and len(height_cols) > 0
    active = torch.ones(B, dtype=torch.bool)
    iters = np.zeros(B, dtype=np.int64)
    converged = np.zeros(B, dtype=bool)
    n_ramp = max(1, int(p.ramp * p.iterations))
    bar = tqdm(total=p.iterations + p.final_iterations, desc="refining", unit="step",
               disable=not show_progress, leave=False)
    for i in range(p.iterations + p.extra_iterations):
        if i == p.iterations:  # the stragglers' extra steps: the bar grows to show them
            bar.total += p.extra_iterations
            bar.refresh()
        frac = min(1.0, i / n_ramp)
        w_hard = p.hard[0] * (p.hard[1] / p.hard[0]) ** frac
        lr = p.lr * (p.lr_end / p.lr) ** (min(i, p.iterations - 1) / max(1, p.iterations - 1))
        opt.lr = lr
        # only the characters still moving are computed; the others keep their values
        sel = None if bool(active.all()) else torch.nonzero(active).flatten()
        tm = terms(dens_low, frames_subset(active), sel, full=False)
        row = record("main", i, tm, w_hard, lr)
        bar.update(1)
        bar.set_postfix(pin=f"{row['pin_max_mm']:.2f}mm", soft=f"{row['soft']:.1f}")
        if i >= p.min_iterations and frac >= 1.0:
            # a character within tolerance stops with the values these terms were computed
            # from, before this step moves them (checked after it, a straggler whose last
            # step was long kept a footfall 7 mm off as "converged")
            ok = (tm["pin_max"] < p.tolerance) & (tm["below_max"] < p.tolerance)
            done = np.zeros(B, dtype=bool)
            done[active.numpy()] = ok.numpy()
            converged |= done
            active &= ~torch.as_tensor(done)
            if not bool(active.any()):
                break
            if done.any():
                opt.hold(torch.as_tensor(done))  # a stopped character keeps its values
        per_char = (p.soft * tm["soft"] + w_hard * (tm["plant"] + tm["floor"] + tm["accel"]) +
                    p.smooth * tm["smooth"] + p.path * tm["path"])
        opt.zero_grad()
        per_char.sum().backward()  # a stopped character is not computed: its gradient is 0
        short = short_height and i < p.iterations
        if short:
            with torch.no_grad():
                h_before = z_low[..., height_cols]  # indexing by a tensor copies
        opt.step()
        if short:
            with torch.no_grad():
                z_low[..., height_cols] = h_before.lerp_(z_low[..., height_cols],
                                                         p.height_step)
        iters[active.numpy()] += 1

    # ----------------------------------------------------------------- last pass
    legs = prob.leg_of
    planted = tg.planted  # (B, T, 2)
    # which DOF may move at which frame: the upper ones always, a leg's while its foot is
    # not down, the root's and the path's never
    free = torch.zeros(B, T, D, dtype=dtype)
    free[:, :, upper] = 1.0
    for i_leg in (0, 1):
        cols = lower[legs[lower] == i_leg]
        free[:, :, cols] = (~planted[:, :, i_leg]).to(dtype).unsqueeze(-1)
    others = lower[(legs[lower] < 0) & ~prob.root_dofs[lower]]
    free[:, :, others] = 1.0
    free = free.unsqueeze(2)  # (B, T, 1, D)
    step_scale = torch.ones(D, dtype=dtype)
    step_scale[upper] = p.upper_step
    with torch.no_grad():
        start_all = torch.zeros(B, T, K, D, dtype=dtype).index_copy_(-1, lower, z_low)
    z_all.append(start_all.requires_grad_(True))
    w_hard = p.hard[1]
    # density_all scores only the DOFs this pass moves (the frozen ones' densities are a
    # constant): its mean over them, times S/D, has the gradient of the mean over every DOF
    soft_all = p.soft * len(prob.density_all.dofs) / D
    if p.final_iterations > 0:
        opt2 = RowAdam(z_all, lr=p.lr * 0.5, betas=p.betas, eps=p.eps)
        for i in range(p.final_iterations):
            tm = terms(prob.density_all, frames_subset())
            per_char = (soft_all * tm["soft"] + w_hard * (tm["floor"] + tm["plant"] + tm["accel"]) +
                        p.smooth * tm["smooth"])
            opt2.zero_grad()
            per_char.sum().backward()
            with torch.no_grad():
                z_all[0].grad *= free
                before = z_all[0].detach().clone()
            opt2.step()
            with torch.no_grad():  # the upper body's steps are shorter (p.upper_step); lerp is
                # exact at weights 0 and 1, so the legs' steps are Adam's to the last bit
                z_all[0].copy_(before.lerp_(z_all[0], step_scale))
            record("final", i, tm, w_hard, opt2.lr)
            bar.update(1)
    bar.close()

    with torch.no_grad():
        tm = terms(None, None)  # the feet only: what the result reports
        x, o = tm["x"], tm["o"]
        err = tm["err"].sqrt()  # (B, T, 2, P)
        fits = []
        for b, plan in enumerate(plans):
            out = []
            for k, f in enumerate(plan.footfalls):
                i_side = SIDES.index(f.foot)
                sel = tg.pin[b, f.start:f.end, i_side]  # (n, P)
                e = err[b, f.start:f.end, i_side][sel]
                mean = 1e3 * float(e.mean()) if e.numel() else 0.0
                worst = 1e3 * float(e.max()) if e.numel() else 0.0
                out.append(FootfallFit(k, f.foot, f.start, f.end, mean, worst,
                                       worst > 1e3 * p.miss))
            fits.append(out)
    return RefineResult(x.detach().transpose(1, 2).contiguous(), o.detach(), iters, converged,
                        fits, history,
                        time.perf_counter() - t0)
