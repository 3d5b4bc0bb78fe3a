"""From a fitted :class:`~torchtexture.style.model.StyleModel` to finished takes.

``synthesize`` is what ``StyleModel.sample`` runs: per character a random stream of its own
(from the call's seed and the character's index, so a walker does not depend on how many were
drawn with it), a phase timeline — drawn from the data, or the one a :class:`FootPlan`
implies — the §3.2.1 sampling, the root led along the plan's path, and, with ``refine``, the
§3.2.2 refinement towards the plan's footfalls (by default the sample's own, pinned to the
floor where it put them).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .._signal import moving_average
from ..analysis.bands import band_limited
from ..analysis.gait import GaitStats, foot_yaw, gait_statistics
from ..analysis.phases import phase_progress
from ..errors import StyleModelError
from ..motion.features import ROOT_DERIVED, RootStart
from ..motion.feet import find_feet
from ..motion.limbs import Limbs
from ..motion.motion import Motion
from ..motion.soles import flat_foot, sole
from .plan import SIDES, FootPlan, PlanError, left_sign, plan_labels_for
from .refine import FootGeometry, RefineParams, RefineProblem, RefineResult, refine
from .sampler import sample_bands
from .window_density import WindowDensity

MAX_FLIGHT = 0.25  # s: a timeline plan's flights up to this long are closed (a walk has none)


def check_band_reach(reach) -> None:
    """``StyleModel.band_reach``: ``None`` or a whole number ≥ 1 (``StyleModelError``)."""
    if reach is not None and (isinstance(reach, bool) or not isinstance(reach, numbers.Integral)
                              or reach < 1):
        raise StyleModelError(f"band_reach must be a whole number ≥ 1 or None, got {reach!r}")


def character_seed(seed: int, index: int) -> int:
    """The seed of character ``index`` of a call with ``seed`` (a 63-bit integer)."""
    state = np.random.SeedSequence([int(seed) & (2**63 - 1), int(index)]).generate_state(
        2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & (2**63 - 1)


def character_generators(seed: int | torch.Generator, n: int, first_index: int = 0
                         ) -> list[torch.Generator]:
    """One generator per character ``first_index … first_index + n − 1``."""
    if isinstance(seed, torch.Generator):
        seed = int(torch.randint(2**62, (1,), generator=seed))
    return [torch.Generator().manual_seed(character_seed(seed, first_index + i))
            for i in range(n)]


@dataclass
class Synthesis:
    """The result of :meth:`StyleModel.synthesize`.

    Attributes:
        motions: the finished takes (refined when asked).
        raw: the raw samples (§3.2.1), before refinement.
        bands: ``(n, K, T, D)`` final band values; raw_bands: before refinement.
        phases, progress: ``(n, T)`` the timeline sampled in.
        plans: the plans followed (``None`` without plan and refinement).
        starts: ``(n, 3)`` where each root path starts: ``x``, ``z`` (m), heading (rad).
        root_offset: ``(n, T, 2)`` planar root correction of the refinement (m).
        refinement: the :class:`RefineResult`, or ``None``.
        seed, first_index: what reproduces the characters (character ``i`` is index
            ``first_index + i`` of ``seed``).
    """

    motions: list[Motion]
    raw: list[Motion]
    bands: torch.Tensor
    raw_bands: torch.Tensor
    phases: torch.Tensor
    progress: torch.Tensor
    plans: list[FootPlan] | None
    starts: torch.Tensor
    root_offset: torch.Tensor | None
    refinement: RefineResult | None
    seed: int | None
    first_index: int


# ------------------------------------------------------------------ model-derived tables
def model_gait(model) -> GaitStats:
    """Gait statistics of the takes a model was fitted on."""
    return gait_statistics(data_motions(model), feet=model.feet)


def data_motions(model) -> list[Motion]:
    """The fitted takes as the model sees them (resampled, reference frame dropped, on their
    floor)."""
    return [model.spec_.decode(b.sum(0).double(), model.fps, scale=model.scale_, name=name)
            for b, name in zip(model.band_takes_, model.take_names_, strict=True)]


def refine_problem(model, window: int = 4) -> RefineProblem:
    """The refinement tables of a fitted model: feet, DOF groups and soft-term densities."""
    spec = model.spec_
    skel = spec.skeleton
    fd = find_feet(skel, model.feet)
    soles = {s: sole(skel, fd[s]) for s in SIDES}
    # the chains down to the joints the sole points hang from (not to the toe tips: no sole
    # point hangs there; on a rig whose toe tip is a joint with channels, those DOFs fall in
    # the upper set, moved by the last pass only — they do not move a sole point)
    limbs = Limbs.of(spec, sorted({int(j) for so in soles.values() for j in so.joints}))
    geom = FootGeometry(limbs, soles, {s: flat_foot(skel, fd[s]) for s in SIDES})
    joints = spec.dof_joints
    in_limb = np.isin(joints, limbs.joints)
    # the root's velocities and yaw rate stay as sampled: refinement moves the path through
    # a per-frame correction instead (see refine.py)
    path_dofs = np.isin(np.asarray(spec.dof_names), ROOT_DERIVED[1:])
    lower = torch.as_tensor(np.flatnonzero(in_limb & ~path_dofs))
    upper = torch.as_tensor(np.flatnonzero(~in_limb & ~path_dofs))
    leg_of = np.full(len(joints), -1)
    for i, s in enumerate(SIDES):
        chain = set(skel.chain(fd[s].tip)) - {0}
        leg_of[np.isin(joints, list(chain))] = i
    D = spec.num_dofs
    P = max(lv.parents.shape[1] for lv in model.levels_)
    parents = -torch.ones(D, P, dtype=torch.int64)
    for lv in model.levels_:
        parents[lv.dofs, : lv.parents.shape[1]] = lv.parents
    all_x = torch.cat([b for b in model.band_takes_], dim=1)  # (K, M, D)
    band_std = all_x.std(dim=1).clamp(min=1e-8)
    labels = model.phase_model_.labels
    common = dict(window=window, sigma=model.sigma_, phase_labels=labels,
                  progress_bandwidth=model.progress_bandwidth,
                  typical_durations=model.phase_model_.typical_durations)
    # the last pass scores the DOFs it moves (and any conditioned on one): the root's and
    # the path's are frozen there, so their densities would only add a constant
    moving = np.zeros(D, bool)
    moving[lower.numpy()] = True
    moving[upper.numpy()] = True
    moving[joints == 0] = False
    par = parents.numpy()
    scored = [d for d in range(D) if moving[d] or any(moving[q] for q in par[d] if q >= 0)]
    scored_t = torch.as_tensor(scored, dtype=torch.int64)
    dens_all = WindowDensity.build(model.band_takes_, model.labels_, scored_t, parents[scored_t],
                                   **common)
    dens_low = WindowDensity.build(model.band_takes_, model.labels_, lower, parents[lower],
                                   **common)
    return RefineProblem(spec, model.fps, geom, lower, upper, torch.as_tensor(leg_of),
                         torch.as_tensor(joints == 0), band_std, dens_low, dens_all,
                         torch.as_tensor(list(labels)), model.gait_)


# ------------------------------------------------------------------------- plans
def plan_timeline(model, plans: Sequence[FootPlan]) -> tuple[torch.Tensor, torch.Tensor]:
    """Phase labels and progress ``(n, T)`` the plans imply, in the model's phases."""
    labs, progs = [], []
    for plan in plans:
        lab = plan_labels_for(plan.labels(), model.phase_model_.labels)
        labs.append(torch.as_tensor(lab))
        progs.append(torch.as_tensor(phase_progress(lab, model.phase_model_.typical_durations)))
    return torch.stack(labs), torch.stack(progs)


def follow_paths(model, bands: torch.Tensor, plans: Sequence[FootPlan]) -> torch.Tensor:
    """Bands whose root velocities and yaw rate follow each plan's path.

    The lowest band of ``root.forward_velocity``, ``root.side_velocity`` and
    ``root.yaw_rate`` is shifted by the path's value minus the sample's own mean over a gait
    cycle, so the sampled sway and stride rhythm stay while the walker heads along the path;
    then the drift left in the integrated heading and position is taken out
    (:func:`_undrift`): 10-s straight walks wandered up to 0.5 m off their path, which the
    refinement could not fully make up (late footfalls missed by up to 12 mm).
    """
    spec = model.spec_
    out = bands.clone()
    fps = model.fps
    cycle = max(1, int(round(2 * model.gait_.step_time * fps)))
    cols = {n: spec.column(n) for n in ROOT_DERIVED[1:] if n in spec.dof_names}
    for b, plan in enumerate(plans):
        if plan.path is None:
            continue
        want = path_velocities(plan.path, fps)
        table = bands[b].sum(0)
        for k, name in enumerate(("root.forward_velocity", "root.side_velocity",
                                  "root.yaw_rate")):
            if name not in cols:
                continue
            c = cols[name]
            have = torch.as_tensor(moving_average(table[:, c].double().numpy(), cycle))
            out[b, 0, :, c] = bands[b, 0, :, c] + (torch.as_tensor(want[:, k]) - have).to(
                bands.dtype)
        if all(n in cols for n in ROOT_DERIVED[1:]):
            _undrift(spec, out[b], plan.path, fps, cycle, [cols[n] for n in ROOT_DERIVED[1:]])
    return out


def _undrift(spec, bands: torch.Tensor, path: np.ndarray, fps: float, cycle: int,
             cols: list[int]) -> None:
    """Take the drift out of a path-following sample's integrated root, in place.

    Velocities matched on average still integrate to a heading and a position that wander
    off the path (a tenth of a degree per second of yaw is 20 cm across in 10 s), which the
    refinement's root correction then has to make up. The error of the integrated heading,
    smoothed over a gait cycle, comes off the yaw rate, then that of the position off the
    forward and side velocities (``bands`` ``(K, T, D)``, lowest band), so the sample's own
    sway within a cycle stays.
    """
    fwd, side, yaw = cols
    start = RootStart(float(path[0, 0]), float(path[0, 1]), math.degrees(float(path[0, 2])))

    def integrated() -> tuple[np.ndarray, np.ndarray]:
        root, heading = spec.root_path(bands.sum(0).double(), fps, start)
        return root[:, [0, 2]].numpy(), heading.numpy()

    _, heading = integrated()
    err = moving_average(heading - path[:, 2], cycle)
    step = np.diff(err, append=err[-1])  # per frame, rad
    bands[0, :, yaw] -= torch.as_tensor(np.rad2deg(step) * fps, dtype=bands.dtype)
    xz, heading = integrated()
    err = np.stack([moving_average(xz[:, i] - path[:, i], cycle) for i in (0, 1)], axis=1)
    d = np.diff(err, axis=0, append=err[-1:])  # per frame, m
    sn, cs = np.sin(heading), np.cos(heading)
    bands[0, :, fwd] -= torch.as_tensor((sn * d[:, 0] + cs * d[:, 1]) * fps, dtype=bands.dtype)
    bands[0, :, side] -= torch.as_tensor((cs * d[:, 0] - sn * d[:, 1]) * fps, dtype=bands.dtype)


def path_velocities(path: np.ndarray, fps: float) -> np.ndarray:
    """``(T, 3)`` forward, side velocity (m/s) and yaw rate (deg/s) of a path ``(T, 3)``
    (``x``, ``z``, heading rad), in the heading frame as the DOF table keeps them."""
    path = np.asarray(path, dtype=np.float64)
    T = len(path)
    out = np.zeros((T, 3))
    if T < 2:
        return out
    d = np.diff(path[:, :2], axis=0)
    h = path[:-1, 2]
    out[:-1, 0] = (np.sin(h) * d[:, 0] + np.cos(h) * d[:, 1]) * fps
    out[:-1, 1] = (np.cos(h) * d[:, 0] - np.sin(h) * d[:, 1]) * fps
    out[:-1, 2] = np.rad2deg(np.diff(path[:, 2])) * fps
    out[-1] = out[-2]
    return out


def _lowest(pos: np.ndarray, wrot: np.ndarray, points: dict) -> dict:
    """Per foot ``(T,)`` height of the lowest of its ``points`` (joint, local ``(n, 3)``)
    from world joint positions ``(T, J, 3)`` and rotations ``(T, J, 3, 3)``."""
    return {s: (pos[:, j, None] + np.einsum("tij,pj->tpi", wrot[:, j], loc))[..., 1].min(-1)
            for s, (j, loc) in points.items()}


def timeline_plans(model, motions: Sequence[Motion], phases: torch.Tensor) -> list[FootPlan]:
    """Per raw sample, the plan of its own timeline with each foot pinned where it put it
    (flights of up to :data:`MAX_FLIGHT` s closed, the heel lifted where the sample's has risen
    :data:`~torchtexture.style.plan.HEEL_LIFT`, see :meth:`FootPlan.from_timeline`)."""
    skel = model.spec_.skeleton
    fd = find_feet(skel, model.feet)
    overlap = int(round(model.gait_.overlap * model.fps))
    flat = {s: flat_foot(skel, fd[s]) for s in SIDES}
    back, ball = {}, {}  # the heel box's back corners, the ball points: joint, local (n, 3)
    for s in SIDES:
        so = sole(skel, fd[s])
        sel = so.heel_back
        back[s] = (int(so.joints[sel][0]), so.local[sel])
        ball[s] = (int(so.joints[so.ball][0]), so.local[so.ball])
    plans = []
    for m, lab in zip(motions, phases, strict=True):
        pos, wrot = m.world()
        centre = {s: 0.5 * (pos[:, fd[s].ankle] + pos[:, fd[s].toe])[:, [0, 2]] for s in SIDES}
        yaw = {s: foot_yaw(wrot[:, fd[s].ankle], flat[s].forward) for s in SIDES}
        plans.append(FootPlan.from_timeline(
            lab.numpy(), centre, yaw, model.fps, 0.0, overlap, name="timeline",
            heel_height=_lowest(pos, wrot, back), toe_height=_lowest(pos, wrot, ball),
            max_flight=int(round(MAX_FLIGHT * model.fps))).tidied())
    return plans


def build_plan(model, kind: str, steps: int | None = None, seed: int = 0,
               seconds: float | None = None, **kw) -> FootPlan:
    """``"straight"``, ``"circle"`` (``radius``) or ``"in-place"`` plan in this style:
    ``steps`` footfalls, or (``steps=None``) as many as fill ``seconds`` (default 12 steps);
    with ``seconds`` the plan is cut to exactly that length."""
    gait = model.gait_
    fd = find_feet(model.spec_.skeleton, model.feet)
    opts = dict(seed=seed, left_sign=left_sign(model.spec_.skeleton, fd), **kw)
    if steps is None:
        steps = 12 if seconds is None else int(math.ceil(seconds / (0.7 * gait.step_time))) + 2
    if seconds is not None:
        frames = int(round(seconds * model.fps))
        plan = build_plan(model, kind, steps, seed, **kw)
        if plan.frames < frames:
            raise PlanError(f"{steps} steps of this style last {plan.frames / model.fps:.2f} s, "
                            f"less than the {seconds:g} s asked for: give more steps")
        return plan.truncated(frames)
    if kind == "straight":
        return FootPlan.straight(steps, gait, model.fps, **opts)
    if kind == "circle":
        radius = opts.pop("radius", 3.0)
        return FootPlan.circle(radius, steps, gait, model.fps, **opts)
    if kind in ("in-place", "in_place"):
        return FootPlan.in_place(steps, gait, model.fps, **opts)
    raise PlanError(f"unknown plan {kind!r}: expected straight, circle, in-place, timeline or a "
                    "plan file (.json)")


# ----------------------------------------------------------------------- synthesis
def synthesize(model, n: int, frames: int | None, seed: int | torch.Generator = 0,
               plan: FootPlan | Sequence[FootPlan] | None = None, refine_: bool = False,
               params: RefineParams | None = None, progress: bool = False,
               first_index: int = 0, log=None) -> Synthesis:
    """See :meth:`StyleModel.synthesize`."""
    gens = character_generators(seed, n, first_index)
    plans = None
    if plan is not None:
        plans = [plan] * n if isinstance(plan, FootPlan) else list(plan)
        if len(plans) != n:
            raise PlanError(f"{len(plans)} plans for {n} characters: give one plan or one per "
                            "character")
        T = plans[0].frames
        for k, pl in enumerate(plans):
            if pl.frames != T:
                raise PlanError(f"plan {k} covers {pl.frames} frames, plan 0 {T}: plans of one "
                                "call must have one length")
            if abs(pl.fps - model.fps) > 1e-9:
                raise PlanError(f"plan {k} is at {pl.fps:g} fps; this style samples at "
                                f"{model.fps:g} fps")
            pl.validate(leg_length=model.gait_.leg_length, where=f"plan {k}")
        if frames is not None and frames > T:
            raise PlanError(f"the plan covers {T} frames ({T / model.fps:.2f} s) but {frames} "
                            f"frames ({frames / model.fps:.2f} s) were asked for: give a longer "
                            "plan or a shorter length")
        if frames is not None and frames < T:
            plans = [pl.truncated(frames) for pl in plans]
            T = frames
        frames = T
        phases, prog = plan_timeline(model, plans)
    else:
        if frames is None:
            frames = int(round(10.0 * model.fps))
        tl = [model.phase_model_.timeline(1, frames, g) for g in gens]
        phases = torch.cat([p for p, _ in tl])
        prog = torch.cat([q for _, q in tl])
    raw_bands = sample_bands(model.tables_, phases, gens, progress=progress,
                             timeline_progress=prog)
    check_band_reach(model.band_reach)
    if model.band_reach is not None:
        raw_bands = torch.as_tensor(band_limited(raw_bands.numpy(), int(model.band_reach),
                                                 model.wavelet), dtype=raw_bands.dtype)
    starts = torch.zeros(n, 3, dtype=torch.float64)
    if plans is not None:
        raw_bands = follow_paths(model, raw_bands, plans)
        for b, pl in enumerate(plans):
            if pl.path is not None:
                starts[b] = torch.as_tensor(pl.path[0])
    tag = seed if isinstance(seed, int) else "g"
    raw = to_motions(model, raw_bands, starts, None, f"{'raw' if refine_ else 'sample'}_{tag}",
                     first_index)
    if not refine_:
        return Synthesis(raw, raw, raw_bands, raw_bands, phases, prog, plans, starts, None,
                         None, seed if isinstance(seed, int) else None, first_index)
    if plans is None:
        plans = timeline_plans(model, raw, phases)
    p = params or RefineParams()
    problem = model.refine_problem(p.window)
    res = refine(problem, raw_bands, plans, phases, prog, p, gens, progress, log, starts)
    motions = to_motions(model, res.bands, starts, res.root_offset, f"sample_{tag}",
                         first_index)
    return Synthesis(motions, raw, res.bands, raw_bands, phases, prog, plans, starts,
                     res.root_offset, res, seed if isinstance(seed, int) else None, first_index)


def to_motions(model, bands: torch.Tensor, starts: torch.Tensor,
               root_offset: torch.Tensor | None, prefix: str, first_index: int = 0
               ) -> list[Motion]:
    """Motions from bands ``(n, K, T, D)``, root starts ``(n, 3)`` and offsets ``(n, T, 3)``."""
    spec = model.spec_
    tables = bands.sum(1).double()
    out = []
    for i in range(tables.shape[0]):
        x, z, h = (float(v) for v in starts[i])
        off = None if root_offset is None else root_offset[i].double().numpy()
        out.append(spec.decode(tables[i], model.fps, start=RootStart(x, z, math.degrees(h)),
                               scale=model.scale_, name=f"{prefix}_{first_index + i:03d}",
                               root_offset=off))
    return out


__all__ = ["Synthesis", "character_generators", "character_seed", "refine_problem",
           "synthesize"]
