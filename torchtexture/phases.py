"""Foot contacts and the paper's phases (Figure 1).

Feet are found from joint names (Foot/Ankle/Toe with Left/Right, L/R prefixes or .L/_R
suffixes) and, failing that, from topology (the two lowest End Sites of the rest pose); the
caller can always name them. A foot has two contact points: the heel (the ankle joint) and
the toe (the toe joint, the ball of the foot). Each point is in contact when it is near its
own floor level (a low percentile of its height over the take) and nearly still, with
hysteresis and a minimum duration so mocap noise does not flicker the labels.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .errors import ContactError
from .metrics import moving_average
from .skeleton import Skeleton

PHASE_NAMES = ("right flat", "right toe", "left flat", "left toe", "both flat", "flight")
RIGHT_FLAT, RIGHT_TOE, LEFT_FLAT, LEFT_TOE, BOTH_FLAT, FLIGHT = range(6)
UP = 1  # Y is up in BVH


@dataclass(frozen=True)
class Foot:
    """Joint indices of one foot: ``ankle`` (heel point), ``toe`` (ball), ``tip`` (toe end)."""

    ankle: int
    toe: int
    tip: int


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


# --------------------------------------------------------------------------- feet
def _side(name: str) -> str | None:
    """'left'/'right' from a joint name: Left/Right anywhere, an L/R token (``foot_l``,
    ``Foot.R``, ``Bip01 L Foot``) or an L/R prefix before a capital (``LFoot``, ``rAnkle``)."""
    low = name.lower()
    for side, letter in (("left", "l"), ("right", "r")):
        if side in low or re.search(rf"(?:^|[\s_.\-:|]){letter}(?:[\s_.\-:|]|$)", low) \
                or re.match(rf"^[{letter}{letter.upper()}](?=[A-Z\d])", name):
            return side
    return None


def _foot_from_ankle(skel: Skeleton, ankle: int) -> Foot:
    desc = [k for k in range(ankle + 1, skel.num_joints) if ankle in skel.chain(k)]
    toes = [k for k in desc if "toe" in skel.names[k].lower() and not skel.is_end_site[k]]
    kids = [k for k in skel.children(ankle) if not skel.is_end_site[k]]
    toe = toes[0] if toes else (kids[0] if kids else ankle)
    tips = [k for k in skel.children(toe) if skel.is_end_site[k]]
    return Foot(ankle=ankle, toe=toe, tip=tips[0] if tips else toe)


def find_feet(skel: Skeleton,
              feet: Mapping[str, str | tuple[str, ...]] | None = None) -> dict[str, Foot]:
    """The joints of the left and right foot.

    Args:
        skel: the skeleton.
        feet: optional override, ``{'left': 'LeftFoot', 'right': 'RightFoot'}`` (ankle names)
            or ``{'left': ('LeftFoot', 'LeftToeBase'), ...}`` (ankle, toe).

    Raises:
        ContactError: feet cannot be found; says how to name them.
    """
    if feet:
        out = {}
        for side in ("left", "right"):
            if side not in feet:
                raise ContactError(f"feet override must name both 'left' and 'right', got {feet}")
            spec = feet[side]
            spec = (spec,) if isinstance(spec, str) else tuple(spec)
            ankle = skel.index(spec[0])
            foot = _foot_from_ankle(skel, ankle)
            if len(spec) > 1:
                toe = skel.index(spec[1])
                tips = [k for k in skel.children(toe) if skel.is_end_site[k]]
                foot = Foot(ankle, toe, tips[0] if tips else toe)
            out[side] = foot
        return out
    found: dict[str, Foot] = {}
    for j, name in enumerate(skel.names):
        low = name.lower()
        side = _side(name)
        if side and side not in found and ("foot" in low or "ankle" in low) and "toe" not in low \
                and not skel.is_end_site[j]:
            found[side] = _foot_from_ankle(skel, j)
    if len(found) == 2:
        return found
    # Topology: the two lowest End Sites in the rest pose, on different branches of the root.
    rest = skel.rest_positions()
    ends = [j for j in range(skel.num_joints) if skel.is_end_site[j]]
    ends.sort(key=lambda j: rest[j, UP])
    for a in ends:
        for b in ends:
            if b == a:
                continue
            ca, cb = skel.chain(a), skel.chain(b)
            if len(ca) < 4 or len(cb) < 4 or ca[1] == cb[1]:
                continue
            fa = Foot(ankle=ca[-3], toe=ca[-2], tip=a)
            fb = Foot(ankle=cb[-3], toe=cb[-2], tip=b)
            left, right = (fa, fb) if rest[a, 0] > rest[b, 0] else (fb, fa)
            return {"left": left, "right": right}
    raise ContactError(
        "could not find the feet of this skeleton from joint names (Left/Right + Foot/Ankle) "
        "or topology; name them, e.g. feet={'left': 'LeftFoot', 'right': 'RightFoot'} "
        f"(joints: {', '.join(skel.names)})"
    )


# ----------------------------------------------------------------------- contacts
def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean over ``n`` frames along axis 0 of ``(T, ...)``, edges repeated."""
    flat = x.reshape(len(x), -1)
    out = np.stack([moving_average(flat[:, i], n) for i in range(flat.shape[1])], axis=1)
    return out.reshape(x.shape)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask.astype(bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def clean_runs(mask: np.ndarray, min_len: int, min_gap: int) -> np.ndarray:
    """Fill gaps shorter than ``min_gap`` frames, then drop runs shorter than ``min_len``."""
    out = mask.astype(bool).copy()
    runs = _runs(out)
    for (_, e0), (s1, _) in zip(runs[:-1], runs[1:], strict=True):
        if s1 - e0 < min_gap:
            out[e0:s1] = True
    for s, e in _runs(out):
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
        for s, e in _runs(heel[side] | toe[side]):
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
