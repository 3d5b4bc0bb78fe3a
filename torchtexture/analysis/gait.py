"""Gait statistics of walks: how long, wide and often a style steps, measured on its takes.

These are the numbers a foot plan is drawn from when the user leaves a value to the style
(:meth:`~torchtexture.style.plan.FootPlan.straight` and friends): step length, width and time
with their spread, how a footfall divides into flat and toe parts, how far a foot turns out
from the walking direction, and how long the trailing toe stays down after the other foot's
phase has begun (the double support that the exclusive phase labels do not show).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .._signal import moving_average
from ..motion.soles import flat_foot, sole
from .floor import tracks_floor
from .phases import FOOT_LABELS, Contacts, detect_contacts

SIDES = ("left", "right")
SWING_BINS = 10
# a swinging foot's least height: this percentile of the takes' (the funky walk's timeline
# plans skate ratio 0.27 at 60, 0.14 at 75, its takes 0.222; the normal walk's 0.51 -> 0.46)
SWING_PERCENTILE = 75.0
HEEL_FRAMES = 8
LANDING_FRAMES = 5


@dataclass(frozen=True)
class GaitStats:
    """Per-style walking figures (metres, seconds, degrees).

    Attributes:
        step_length, step_length_std: distance between consecutive footfalls of alternating
            feet along the walking direction.
        step_width, step_width_std: their distance across it.
        step_time, step_time_std: time between consecutive heel strikes.
        stance: a footfall's duration as a multiple of the step time.
        flat_fraction: the part of a footfall with the heel down.
        toe_out: ``{'left': deg, 'right': deg}`` foot yaw minus walking direction (positive
            turns the toes away from the body's centre line).
        overlap: how long (s) a foot's toe stays down after its own phase labels end.
        speed: mean forward speed of the root (m/s).
        leg_length: hip to sole, the longest distance a foot can be from the hip (m).
        swing_height: ``(SWING_BINS,)`` how high a swinging foot's lowest sole point is
            through its swing (toe off → heel strike, in equal bins of progress): the 75th
            percentile over the takes' swings, metres above the floor its feet stand on
            (:func:`~torchtexture.analysis.floor.standing_floor`).
        heel_rise: up to ``(HEEL_FRAMES,)`` how high the back of the heel (the lower of the
            heel box's back sole points) is ``k = 1, 2, …`` frames before toe off, in the toe
            part of a footfall: the median over the takes' footfalls whose toe part is at
            least that long, metres above the floor its feet stand on (at :attr:`fps`) — what
            makes the contact detector read the heel up.
        heel_lift: the same ``k = 1, 2, …`` frames after heel off (from the first frame of
            the toe part).
        landing_reach, liftoff_reach: up to ``(LANDING_FRAMES,)`` how far (m,
            horizontally) the sole point that touches down first is from where it lands
            ``k = 1, 2, …`` frames before (the one that lifts off last, ``k`` frames after it
            lifts off): the median over the takes' footfalls — how the style's feet come in
            to land and leave; shorter (or empty) where the takes have no footfall with that
            many frames before (after) it; the frames are the takes' (``fps``).
        fps: the frame rate those frames are at.
        root_at_strike: ``(along, across)`` where the root is at a heel strike, relative to
            the mid-point of the striking foot and the other foot's footfall before it, along
            the walking direction and across it (the plans' lateral axis ``(cos h, −sin h)``
            for heading ``h``: +X when walking along +Z), metres — the mean of the two feet's
            means (the pelvis sways over the trailing foot, so each foot's sign differs);
            walkers' hips are a few cm past that mid-point when the heel strikes.
    """

    step_length: float
    step_length_std: float
    step_width: float
    step_width_std: float
    step_time: float
    step_time_std: float
    stance: float
    flat_fraction: float
    toe_out: dict[str, float]
    overlap: float
    speed: float
    leg_length: float
    swing_height: tuple[float, ...] = ()
    landing_reach: tuple[float, ...] = ()
    liftoff_reach: tuple[float, ...] = ()
    fps: float = 0.0
    root_at_strike: tuple[float, float] = (0.0, 0.0)
    heel_rise: tuple[float, ...] = ()
    heel_lift: tuple[float, ...] = ()

    def to_dict(self) -> dict:
        return asdict(self)

    def reach(self, seconds: float, lift: bool = False, beyond_speed: float | None = None
              ) -> float | None:
        """How far (m) a landing foot is from where it lands ``seconds`` before touch-down
        (``lift``: after lift-off, from where it lifted off), from :attr:`landing_reach`
        (:attr:`liftoff_reach`) at the takes' frame rate. Beyond what they measured: the
        last figure plus ``beyond_speed`` (m/s) × the time past it, or ``None`` without a
        ``beyond_speed`` (and ``None`` whenever there are no figures)."""
        r = self.liftoff_reach if lift else self.landing_reach
        if not r or not self.fps:
            return None
        times = np.arange(len(r) + 1) / self.fps
        if seconds > times[-1] + 1e-9:
            if beyond_speed is None:
                return None
            return float(r[-1] + beyond_speed * (seconds - times[-1]))
        return float(np.interp(seconds, times, (0.0, *r)))

    def swing_floor(self, progress: np.ndarray) -> np.ndarray:
        """Least height (m) of a swinging foot at ``progress`` ``(N,)`` through its swing."""
        if not self.swing_height:
            return np.zeros_like(np.asarray(progress, float))
        centres = (np.arange(len(self.swing_height)) + 0.5) / len(self.swing_height)
        return np.interp(progress, centres, self.swing_height)

    def heel_floor(self, before_off: np.ndarray, after_lift: np.ndarray | None = None
                   ) -> np.ndarray:
        """Least height (m) of the back of a heel ``before_off`` s ``(N,)`` before toe off, in
        the toe part of its footfall: :attr:`heel_rise` at the takes' frame rate, 0 before
        what it measured (and everywhere without figures) — and, with ``after_lift`` ``(N,)``
        (s since the toe part began, its first frame 1 / fps), no more than the takes' heel
        is that long after heel off (:attr:`heel_lift`), so a short toe part lifts the heel
        as the takes' begin to, not at once to where theirs end."""
        s = np.asarray(before_off, dtype=np.float64)
        if not self.heel_rise or not self.fps:
            return np.zeros_like(s)
        times = np.arange(1, len(self.heel_rise) + 1) / self.fps
        out = np.where(s <= times[-1] + 1e-9, np.interp(s, times, self.heel_rise), 0.0)
        if after_lift is not None and self.heel_lift:
            a = np.asarray(after_lift, dtype=np.float64)
            lt = np.arange(1, len(self.heel_lift) + 1) / self.fps
            cap = np.where(a <= lt[-1] + 1e-9, np.interp(a, lt, self.heel_lift), np.inf)
            out = np.minimum(out, cap)
        return out


def _mean_std(v: Sequence[float], default: float, default_std: float = 0.0
              ) -> tuple[float, float]:
    v = [x for x in v if np.isfinite(x)]
    return (float(np.mean(v)), float(np.std(v))) if v else (default, default_std)


def foot_yaw(world_rot: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """Yaw (rad) of the foot axis ``forward`` ``(3,)`` under ankle rotations ``(..., 3, 3)``:
    0 along +Z, positive towards +X."""
    d = world_rot @ forward
    return np.arctan2(d[..., 0], d[..., 2])


def gait_statistics(motions: Sequence, contacts: Sequence[Contacts] | None = None,
                    feet: Mapping | None = None) -> GaitStats:
    """Gait figures of walks of one skeleton (each a :class:`~torchtexture.Motion`)."""
    contacts = list(contacts) if contacts is not None else [detect_contacts(m, feet=feet)
                                                              for m in motions]
    lengths, widths, times, stances, flats, overlaps, speeds = [], [], [], [], [], [], []
    root_along: dict[str, list[float]] = {s: [] for s in SIDES}
    root_across: dict[str, list[float]] = {s: [] for s in SIDES}
    toe_out: dict[str, list[float]] = {s: [] for s in SIDES}
    skel = motions[0].skeleton
    fd = contacts[0].feet
    fwd_axis = {s: flat_foot(skel, fd[s]).forward for s in SIDES}
    soles = {s: sole(skel, fd[s]) for s in SIDES}
    backs = {s: soles[s].heel_back for s in SIDES}
    swing: list[list[float]] = [[] for _ in range(SWING_BINS)]
    heel_up: list[list[float]] = [[] for _ in range(HEEL_FRAMES)]
    heel_lift: list[list[float]] = [[] for _ in range(HEEL_FRAMES)]
    landing: list[list[float]] = [[] for _ in range(LANDING_FRAMES)]
    liftoff: list[list[float]] = [[] for _ in range(LANDING_FRAMES)]
    for m, c in zip(motions, contacts, strict=True):
        pos, rot = m.world()
        tracks = {s: soles[s].world(pos, rot) for s in SIDES}
        # heights above the floor the take's sole points stand on (standing_floor: what
        # refinement pins them to and the check measures from), not the contact detector's
        # reference, a low percentile of the toe tips' height: 5-6 mm above it in the CMU
        # normal walks, 5-7 cm under it in the funky walks, whose swings it had read 5-7 cm
        # too high
        ground = tracks_floor({s: p[..., [0, 2, 1]] for s, p in tracks.items()}, m.fps)
        for s in SIDES:
            pts = tracks[s]
            low = pts[..., 1].min(axis=1) - ground
            back = pts[:, backs[s], 1].min(axis=1) - ground
            own = sorted((st.start, st.end) for st in c.steps if st.foot == s)
            for a, e in own:
                # only whole footfalls: one the take starts or ends in is left out of both
                # figures (its own landing or lift-off is not in the take)
                if a == 0 or e >= m.num_frames:
                    continue
                down = np.flatnonzero(c.heel[s][a:e])
                off = a + (int(down[-1]) + 1 if len(down) else 0)  # the toe part: off..e-1
                for k in range(1, min(HEEL_FRAMES, e - off) + 1):
                    heel_up[k - 1].append(float(back[e - k]))
                    heel_lift[k - 1].append(float(back[off + k - 1]))
                first, last = np.argmin(pts[a, :, 1]), np.argmin(pts[e - 1, :, 1])
                for k in range(1, LANDING_FRAMES + 1):
                    if a - k >= 0:
                        landing[k - 1].append(float(np.linalg.norm(
                            (pts[a - k, first] - pts[a, first])[[0, 2]])))
                    if e - 1 + k < m.num_frames:
                        liftoff[k - 1].append(float(np.linalg.norm(
                            (pts[e - 1 + k, last] - pts[e - 1, last])[[0, 2]])))
            for (_, e0), (s1, _) in zip(own[:-1], own[1:], strict=True):
                if s1 - e0 < 2:
                    continue
                prog = (np.arange(e0, s1) - e0 + 0.5) / (s1 - e0)
                for t, q in zip(range(e0, s1), prog, strict=True):
                    swing[min(SWING_BINS - 1, int(q * SWING_BINS))].append(float(low[t]))
        root = pos[:, 0, [0, 2]]
        vel = np.gradient(root, axis=0) * m.fps if len(root) > 1 else np.zeros_like(root)
        speed = np.linalg.norm(vel, axis=1)
        if len(speed):
            speeds.append(float(np.mean(speed)))
        # the walking direction: the root's velocity averaged over a stride (two steps), so
        # the pelvis' sway does not turn it from side to side — the sway turns the
        # instantaneous velocity by a few degrees towards the stance foot, which read the
        # step width 2-3 cm narrow (a 0.7-m step × 0.035 rad) and the feet's toe-out askew
        starts = sorted(st.start for st in c.steps)
        stride = 2 * float(np.median(np.diff(starts))) if len(starts) > 1 else 0.0
        win = max(1, int(round(stride)))
        heading = np.arctan2(moving_average(vel[:, 0], win), moving_average(vel[:, 1], win))
        moving = speed > 0.2
        steps = c.steps
        for a, b in zip(steps[:-1], steps[1:], strict=True):
            if a.foot == b.foot:
                continue
            t = min(max((a.start + b.start) // 2, 0), len(heading) - 1)
            if not moving[t]:
                continue
            h = heading[t]
            d = (b.position - a.position)[[0, 2]]
            along = d[0] * np.sin(h) + d[1] * np.cos(h)
            across = d[0] * np.cos(h) - d[1] * np.sin(h)
            lengths.append(float(along))
            widths.append(float(abs(across)))
            if a.start > 0:
                times.append((b.start - a.start) / m.fps)
            if moving[b.start]:
                hb = heading[b.start]
                r = root[b.start] - 0.5 * (a.position + b.position)[[0, 2]]
                root_along[b.foot].append(float(r[0] * np.sin(hb) + r[1] * np.cos(hb)))
                root_across[b.foot].append(float(r[0] * np.cos(hb) - r[1] * np.sin(hb)))
        for st in steps:
            f = fd[st.foot]
            heel = c.heel[st.foot][st.start:st.end]
            if st.start > 0 and st.end < m.num_frames:
                flats.append(float(heel.mean()))
                stances.append((st.end - st.start) / m.fps)
            mid = (st.start + st.end) // 2
            if moving[mid]:
                yaw = foot_yaw(rot[st.start:st.end, f.ankle], fwd_axis[st.foot]).mean()
                dev = float(np.rad2deg(np.angle(np.exp(1j * (yaw - heading[mid])))))
                toe_out[st.foot].append(dev if st.foot == "left" else -dev)
            own = np.flatnonzero(np.isin(c.labels[st.start:st.end], FOOT_LABELS[st.foot]))
            if len(own) and st.end < m.num_frames:
                overlaps.append((st.end - st.start - 1 - own[-1]) / m.fps)
    step_time, step_time_std = _mean_std(times, 0.55, 0.02)
    stance, _ = _mean_std(stances, 1.2 * step_time)
    rest = skel.rest_positions()
    legs = [np.linalg.norm(rest[fd[s].tip] - rest[skel.chain(fd[s].ankle)[1]]) for s in SIDES]
    return GaitStats(
        *_mean_std(lengths, 0.7, 0.03), *_mean_std(widths, 0.12, 0.02), step_time,
        step_time_std, stance / step_time, _mean_std(flats, 0.8)[0],
        {s: _mean_std(toe_out[s], 0.0)[0] for s in SIDES}, _mean_std(overlaps, 0.0)[0],
        _mean_std(speeds, 0.0)[0], float(max(legs)),
        tuple(float(np.percentile(v, SWING_PERCENTILE)) if v else 0.0 for v in swing),
        _medians(landing), _medians(liftoff), _one_rate(motions),
        (_per_foot_mean(root_along), _per_foot_mean(root_across)),
        _medians(heel_up), _medians(heel_lift))


def _per_foot_mean(per_foot: Mapping[str, Sequence[float]]) -> float:
    """Mean of the feet's own means (feet with no value left out; 0 with none)."""
    means = [_mean_std(v, np.nan)[0] for v in per_foot.values() if len(v)]
    return float(np.mean(means)) if means else 0.0


def _one_rate(motions: Sequence) -> float:
    """The frame rate every take is at (the landing figures are counted in its frames)."""
    rates = {float(m.fps) for m in motions}
    if len(rates) != 1:
        raise ValueError(f"gait statistics need takes at one frame rate, got "
                         f"{sorted(rates)} fps: resample them first")
    return rates.pop()


def _medians(per_k: list[list[float]]) -> tuple[float, ...]:
    """Medians of the first lists that have values (an empty tuple if the first is empty)."""
    out = []
    for v in per_k:
        if not v:
            break
        out.append(float(np.median(v)))
    return tuple(out)

