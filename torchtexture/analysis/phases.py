"""Foot contacts and the paper's phases (Figure 1).

Feet are found by :func:`~torchtexture.motion.feet.find_feet` (joint names, else topology;
the caller can always name them). A foot has two contact points: the heel (the ankle joint) and
the toe (the toe joint, the ball of the foot). Each point is in contact when it is near its
own floor level (a low percentile of its height over the take) and nearly still, with
hysteresis and a minimum duration so mocap noise does not flicker the labels.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .._signal import moving_average
from ..errors import ContactError
from ..motion.feet import UP, Foot, find_feet

PHASE_NAMES = ("right flat", "right toe", "left flat", "left toe", "both flat", "flight")
RIGHT_FLAT, RIGHT_TOE, LEFT_FLAT, LEFT_TOE, BOTH_FLAT, FLIGHT = range(6)
#: the labels with each foot down (flat or on its toe)
FOOT_LABELS = {"left": (LEFT_FLAT, LEFT_TOE, BOTH_FLAT), "right": (RIGHT_FLAT, RIGHT_TOE,
                                                                    BOTH_FLAT)}


@dataclass(frozen=True)
class ContactParams:
    """Thresholds of the contact detector, in metres and seconds (frame-rate independent)."""

    height_on: float = 0.02  # enter contact below floor level + this
    height_off: float = 0.035  # leave contact above floor level + this
    speed_on: float = 0.3  # enter contact below this horizontal speed (m/s)
    speed_off: float = 0.5  # leave contact above this horizontal speed (m/s)
    min_contact: float = 0.05  # shorter contacts are dropped (s)
    min_gap: float = 0.04  # shorter gaps between contacts are filled (s)
    floor_percentile: float = 2.0  # floor level of a point = this percentile of its height
    smooth: float = 0.04  # moving-average window on positions (s)
    support_height: float = 0.08  # with no contact at all, a still point this low holds (m)
    min_phase: float = 0.03  # shorter phase runs join the phase before them (s)


@dataclass(frozen=True)
class Step:
    """One footfall: ``foot`` ('left'/'right') in contact from ``start`` to ``end`` (exclusive).

    ``position`` is the planted foot centre (midpoint of heel and toe) in metres, on the floor.
    """

    foot: str
    start: int
    end: int
    position: np.ndarray

    @property
    def frames(self) -> int:
        return self.end - self.start


@dataclass(frozen=True)
class Contacts:
    """Per-frame contacts of both feet and the phase labels they give.

    Attributes:
        feet: the joints taken as feet.
        heel, toe: ``{'left': (T,) bool, 'right': (T,) bool}``.
        labels: ``(T,)`` phase index into :data:`PHASE_NAMES`.
        steps: footfalls of both feet, by start frame.
        floor: estimated floor height (m).
        fps: frame rate of the motion they came from.
    """

    feet: dict[str, Foot]
    heel: dict[str, np.ndarray]
    toe: dict[str, np.ndarray]
    labels: np.ndarray
    steps: list[Step]
    floor: float
    fps: float

    def segments(self) -> list[tuple[int, int, int]]:
        """Runs of one label: ``(label, start, end)`` with ``end`` exclusive."""
        return label_segments(self.labels)

    def phase_durations(self) -> dict[str, list[float]]:
        """Durations in seconds of each phase's complete runs (not cut by the take's ends)."""
        out: dict[str, list[float]] = {n: [] for n in PHASE_NAMES}
        segs = self.segments()
        for k, (lab, s, e) in enumerate(segs):
            if 0 < k < len(segs) - 1 or len(segs) == 1:
                out[PHASE_NAMES[lab]].append((e - s) / self.fps)
        return out


# ----------------------------------------------------------------------- contacts
def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean over ``n`` frames along axis 0 of ``(T, ...)``, edges repeated."""
    flat = x.reshape(len(x), -1)
    out = np.stack([moving_average(flat[:, i], n) for i in range(flat.shape[1])], axis=1)
    return out.reshape(x.shape)


def mask_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Runs of true entries of ``mask`` ``(T,)`` as ``(start, end)``, ``end`` exclusive."""
    m = np.concatenate([[False], mask.astype(bool), [False]])
    d = np.diff(m.astype(np.int8))
    return [(int(a), int(b)) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1),
                                             strict=True)]


def clean_runs(mask: np.ndarray, min_len: int, min_gap: int) -> np.ndarray:
    """Fill gaps shorter than ``min_gap`` frames, then drop runs shorter than ``min_len``."""
    out = mask.astype(bool).copy()
    runs = mask_runs(out)
    for (_, e0), (s1, _) in zip(runs[:-1], runs[1:], strict=True):
        if s1 - e0 < min_gap:
            out[e0:s1] = True
    for s, e in mask_runs(out):
        if e - s < min_len:
            out[s:e] = False
    return out


def point_contact(height: np.ndarray, speed: np.ndarray, floor: float, fps: float,
                  params: ContactParams) -> np.ndarray:
    """Contact of one point from its height ``(T,)`` and horizontal speed ``(T,)`` (m/s)."""
    on = (height < floor + params.height_on) & (speed < params.speed_on)
    stay = (height < floor + params.height_off) & (speed < params.speed_off)
    out = np.zeros_like(on)
    state = False
    for t in range(len(on)):
        state = stay[t] if state else on[t]
        out[t] = state
    return clean_runs(out, max(1, round(params.min_contact * fps)),
                      max(1, round(params.min_gap * fps)))


def _add_support(heel: dict[str, np.ndarray], toe: dict[str, np.ndarray],
                 support: list[tuple[dict[str, np.ndarray], str, np.ndarray]], fps: float,
                 params: ContactParams) -> None:
    """Where no point is in contact, points that are still and within ``support_height`` of
    their floor hold the body up (a pose held a few cm above the walking floor level)."""
    none = ~np.logical_or.reduce([heel[s] | toe[s] for s in ("left", "right")])
    if not none.any():
        return
    for store, side, ok in support:
        store[side] = clean_runs(store[side] | (none & ok), max(1, round(params.min_contact * fps)),
                                 max(1, round(params.min_gap * fps)))


def phase_labels(heel: Mapping[str, np.ndarray], toe: Mapping[str, np.ndarray]) -> np.ndarray:
    """Per-frame phase from heel/toe contacts of both feet (flat has priority over toe).

    When both feet are on their toes, the frame keeps the foot of the phase before it (a foot
    that was flat is now on its toe); with no such phase before, right toe."""
    rf, lf = heel["right"], heel["left"]
    rt, lt = toe["right"] & ~rf, toe["left"] & ~lf
    T = len(rf)
    lab = np.full(T, FLIGHT, dtype=np.int64)
    lab[lt] = LEFT_TOE
    lab[rt] = RIGHT_TOE
    lab[lf] = LEFT_FLAT
    lab[rf] = RIGHT_FLAT
    lab[rf & lf] = BOTH_FLAT
    to_toe = {LEFT_FLAT: LEFT_TOE, RIGHT_FLAT: RIGHT_TOE, LEFT_TOE: LEFT_TOE,
              RIGHT_TOE: RIGHT_TOE}
    for t in np.flatnonzero(rt & lt):
        lab[t] = to_toe.get(int(lab[t - 1]), RIGHT_TOE) if t > 0 else RIGHT_TOE
    return lab


def merge_short_phases(labels: np.ndarray, min_len: int) -> np.ndarray:
    """Labels ``(T,)`` with runs shorter than ``min_len`` frames given the label before them
    (the first run, the label after it): a toe that lands one frame before its heel is not a
    phase of its own."""
    out = labels.copy()
    segs = label_segments(out)
    for k, (_, s, e) in enumerate(segs):
        if e - s < min_len and len(segs) > 1:
            out[s:e] = out[s - 1] if s > 0 else segs[k + 1][0]
    return out


def phase_progress(labels: np.ndarray, typical: Mapping[int, float] | None = None
                   ) -> np.ndarray:
    """How far each frame is through its phase run, ``(T,) -> (T,)`` in ``[0, 1]``.

    Frame ``t`` of a run ``[s, e)`` gets ``(t - s + 0.5) / (e - s)``. A run cut by the start
    or end of the take has an unknown length: with ``typical`` (frames per label) the first
    run is counted back from its end and the last run forward from its start over that
    typical length, clipped to ``[0, 1]``.
    """
    labels = np.asarray(labels)
    T = len(labels)
    out = np.zeros(T)
    segs = label_segments(labels)
    for lab, s, e in segs:
        t = np.arange(s, e) + 0.5
        d = (typical or {}).get(lab)
        if d and len(segs) > 1 and s == 0:
            out[s:e] = 1.0 - (e - t) / d
        elif d and len(segs) > 1 and e == T:
            out[s:e] = (t - s) / d
        else:
            out[s:e] = (t - s) / (e - s)
    return np.clip(out, 0.0, 1.0)


def label_segments(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs of equal labels as ``(label, start, end)``, ``end`` exclusive."""
    if len(labels) == 0:
        return []
    cut = np.flatnonzero(np.diff(labels) != 0) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [len(labels)]])
    return [(int(labels[s]), int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


def detect_contacts(motion, feet: Mapping | None = None,
                    params: ContactParams | None = None) -> Contacts:
    """Heel and toe contacts, phase labels and steps of a walk.

    Args:
        motion: a :class:`~torchtexture.Motion`.
        feet: optional foot override for :func:`find_feet`.
        params: detector thresholds.

    Raises:
        ContactError: a foot never touches the floor (says which joints were taken as feet).
    """
    params = params or ContactParams()
    skel = motion.skeleton
    fd = find_feet(skel, feet)
    if motion.num_frames < 2:
        raise ContactError(f"{motion.name or 'the take'} has {motion.num_frames} frame: foot "
                           "contacts need at least 2 frames (a foot's speed)")
    pos = _moving_average(motion.positions(), max(1, round(params.smooth * motion.fps)))
    heel: dict[str, np.ndarray] = {}
    toe: dict[str, np.ndarray] = {}
    floors = []
    support: list[tuple[dict[str, np.ndarray], str, np.ndarray]] = []
    for side, f in fd.items():
        for joint, store in ((f.ankle, heel), (f.toe, toe)):
            h = pos[:, joint, UP]
            vel = np.gradient(pos[:, joint, [0, 2]], axis=0) * motion.fps
            speed = np.linalg.norm(vel, axis=1)
            floor = float(np.percentile(h, params.floor_percentile))
            store[side] = point_contact(h, speed, floor, motion.fps, params)
            support.append((store, side, (h < floor + params.support_height) &
                            (speed < params.speed_on)))
        floors.append(float(np.percentile(pos[:, f.tip, UP], params.floor_percentile)))
    _add_support(heel, toe, support, motion.fps, params)
    missing = [s for s in ("left", "right") if not (heel[s] | toe[s]).any()]
    if missing:
        desc = "; ".join(f"{s}: heel {skel.names[fd[s].ankle]!r}, toe {skel.names[fd[s].toe]!r}"
                         for s in ("left", "right"))
        raise ContactError(
            f"no foot contact found for the {' and '.join(missing)} foot of {motion.name!r} "
            f"(feet taken as {desc}). If these are not the feet, name them, e.g. "
            "feet={'left': 'LeftFoot', 'right': 'RightFoot'}; if they are, the take may not "
            "contain a walk on a floor."
        )
    labels = merge_short_phases(phase_labels(heel, toe), round(params.min_phase * motion.fps))
    steps = []
    for side, f in fd.items():
        for s, e in mask_runs(heel[side] | toe[side]):
            centre = 0.5 * (pos[s:e, f.ankle] + pos[s:e, f.toe]).mean(axis=0)
            centre[UP] = min(floors)
            steps.append(Step(side, int(s), int(e), centre))
    steps.sort(key=lambda st: st.start)
    return Contacts(fd, heel, toe, labels, steps, float(min(floors)), motion.fps)


def step_statistics(contacts: Contacts) -> dict[str, float]:
    """Mean/std step length (m, between consecutive footfalls of alternating feet) and
    duration (s, between consecutive footfall starts), and cadence (steps per minute)."""
    st = contacts.steps
    lengths, durations = [], []
    for a, b in zip(st[:-1], st[1:], strict=True):
        if a.foot != b.foot:
            d = b.position - a.position
            d[UP] = 0.0
            lengths.append(float(np.linalg.norm(d)))
            if a.start > 0:  # a footfall already under way at frame 0 has no start time
                durations.append((b.start - a.start) / contacts.fps)

    def mean_std(v: list[float]) -> tuple[float, float]:
        return (float(np.mean(v)), float(np.std(v))) if v else (float("nan"), float("nan"))

    (lm, ls), (tm, ts) = mean_std(lengths), mean_std(durations)
    return {"steps": len(st), "step_length_mean": lm, "step_length_std": ls,
            "step_time_mean": tm, "step_time_std": ts,
            "cadence": 60.0 / tm if tm > 0 else float("nan")}
