"""Foot plans: which foot is down, when, and where.

A :class:`FootPlan` is an ordered list of :class:`Footfall` s — foot, the frames it is down
(heel strike, heel off, toe off), where its centre stands on the floor and which way it points
— plus, optionally, the root path the walker heads along. It implies the phase timeline the
style model samples in (the paper's Figure 1 phases) and gives refinement its targets.

Builders: :meth:`FootPlan.from_timeline` (a raw sample's own phases and foot positions, the
default of ``refine=True``), :meth:`FootPlan.from_motion` (a take's own steps),
:meth:`FootPlan.straight`, :meth:`FootPlan.circle`, :meth:`FootPlan.in_place`; and a JSON
file format (:meth:`FootPlan.to_json`, :meth:`FootPlan.from_json`).

Coordinates are BVH's: Y up, the floor the plane ``y = floor``; positions ``(x, z)`` in
metres; headings in radians (degrees in JSON), 0 along +Z, positive towards +X.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from .._files import atomic_write_text
from ..analysis.floor import standing_floor
from ..analysis.gait import GaitStats, foot_yaw
from ..analysis.phases import (
    BOTH_FLAT,
    FLIGHT,
    LEFT_FLAT,
    LEFT_TOE,
    RIGHT_FLAT,
    RIGHT_TOE,
    detect_contacts,
    label_segments,
    mask_runs,
    phase_labels,
)
from ..errors import TorchTextureError
from ..motion.skeleton import Skeleton

SIDES = ("left", "right")


def other_foot(side: str) -> str:
    """The foot that is not ``side`` (``"left"`` ↔ ``"right"``)."""
    return SIDES[1 - SIDES.index(side)]


PLAN_FORMAT = "torchtexture.FootPlan"
PLAN_VERSION = 1

#: m: a timeline plan rolls a foot onto its toe where the back of the sample's heel has risen
#: this far in the second half of its flat part (:meth:`FootPlan.from_timeline`'s default
#: ``heel_lift``). The contact detector, which labelled the takes the style was sampled from,
#: reads a heel as down until its point (the ankle joint) is 3.5 cm up — the back of the heel
#: rises further as the foot rolls about its toe; at 1 cm the plans' toe parts began 3-7
#: frames before the refined walks' heels read as lifted (normal walk: 0.66 of frames as
#: planned; 5 cm: 0.96, skate 0.72 → 0.24 mm; 3.5 cm: 0.89)
HEEL_LIFT = 0.05


class PlanError(TorchTextureError, ValueError):
    """A foot plan that cannot be walked or read: names the footfall (and file and line)."""


@dataclass(frozen=True)
class Footfall:
    """One foot on the floor from ``start`` (heel strike) to ``end`` (toe off, exclusive).

    Attributes:
        foot: ``"left"`` or ``"right"``.
        start: first frame on the floor.
        heel_off: first frame with the heel lifted (``start`` for a footfall on the toe only,
            ``end`` for one that stays flat).
        end: first frame off the floor.
        position: ``(2,)`` ``(x, z)`` of the foot centre (midpoint of ankle and toe joints) while
            flat, metres.
        heading: yaw of the foot (rad): 0 along +Z, positive towards +X.
    """

    foot: str
    start: int
    heel_off: int
    end: int
    position: np.ndarray
    heading: float

    @property
    def frames(self) -> int:
        return self.end - self.start

    def to_dict(self) -> dict:
        return {"foot": self.foot, "start": int(self.start), "heel_off": int(self.heel_off),
                "end": int(self.end), "x": round(float(self.position[0]), 6),
                "z": round(float(self.position[1]), 6),
                "heading_deg": round(math.degrees(self.heading), 4)}


@dataclass(frozen=True)
class PlannedStep:
    """A footfall as :func:`torchtexture.physics.check` reads a plan: ``foot``, frames
    ``start..end`` (the flat part) and the BVH ``position`` ``(3,)`` on the floor."""

    foot: str
    start: int
    end: int
    position: np.ndarray


@dataclass(frozen=True)
class FootPlan:
    """Footfalls of both feet over ``frames`` frames at ``fps``.

    Attributes:
        footfalls: by start frame.
        frames: length of the take the plan is for.
        fps: frame rate.
        floor: floor height (BVH ``y``, metres).
        path: optional ``(frames, 3)`` root path to head along: ``x``, ``z`` (m) and heading
            (rad) per frame; ``None`` leaves the root where sampling puts it.
        name: free label (the builder's name).
    """

    footfalls: tuple[Footfall, ...]
    frames: int
    fps: float
    floor: float = 0.0
    path: np.ndarray | None = field(default=None, compare=False)
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "footfalls", tuple(sorted(self.footfalls,
                                                           key=lambda f: (f.start, f.foot))))
        self.validate()

    # ------------------------------------------------------------------ checks
    def validate(self, leg_length: float | None = None, where: str = "") -> None:
        """Raise :class:`PlanError` naming the first footfall that cannot be walked.

        Args:
            leg_length: when given, consecutive footfalls of the two feet that are both down
                must lie within twice this distance (a step the legs cannot reach).
            where: prefix for messages (e.g. a file name).
        """
        pre = f"{where}: " if where else ""
        if not self.footfalls:
            raise PlanError(f"{pre}the plan has no footfalls")
        if not self.frames >= 1 or not self.fps > 0:
            raise PlanError(f"{pre}the plan needs frames ≥ 1 and fps > 0, got {self.frames} "
                            f"frames at {self.fps} fps")
        if self.path is not None and np.shape(self.path) != (self.frames, 3):
            raise PlanError(f"{pre}the plan's path is {np.shape(self.path)}, expected "
                            f"({self.frames}, 3)")
        last: dict[str, tuple[int, Footfall]] = {}
        for k, f in enumerate(self.footfalls):
            name = f"{pre}footfall {k} ({f.foot}, frames {f.start}..{f.end})"
            if f.foot not in SIDES:
                raise PlanError(f"{name}: foot must be 'left' or 'right', got {f.foot!r}")
            if not 0 <= f.start < f.end <= self.frames:
                raise PlanError(f"{name}: needs 0 ≤ start < end ≤ {self.frames} (the plan's "
                                "frames)")
            if not f.start <= f.heel_off <= f.end:
                raise PlanError(f"{name}: heel_off {f.heel_off} must lie in start..end")
            if not (np.all(np.isfinite(f.position)) and np.shape(f.position) == (2,)
                    and math.isfinite(f.heading)):
                raise PlanError(f"{name}: position must be two finite numbers (x, z) and "
                                "heading finite")
            if f.foot in last and last[f.foot][1].end > f.start:
                j = last[f.foot][0]
                raise PlanError(f"{name}: overlaps footfall {j} of the same foot (frames "
                                f"{last[f.foot][1].start}..{last[f.foot][1].end})")
            last[f.foot] = (k, f)
        if leg_length is not None:
            for k, (a, b) in enumerate(zip(self.footfalls[:-1], self.footfalls[1:],
                                           strict=True)):
                if a.foot == b.foot:
                    continue
                d = float(np.linalg.norm(b.position - a.position))
                if d > 2.0 * leg_length:
                    raise PlanError(
                        f"{pre}footfall {k + 1} ({b.foot}, frames {b.start}..{b.end}) is "
                        f"{d:.2f} m from footfall {k}: more than the legs reach "
                        f"(2 × {leg_length:.2f} m)")

    # --------------------------------------------------------------- timeline
    def contacts(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Heel and toe contact ``{'left': (T,) bool, 'right': ...}`` the plan implies."""
        heel = {s: np.zeros(self.frames, bool) for s in SIDES}
        toe = {s: np.zeros(self.frames, bool) for s in SIDES}
        for f in self.footfalls:
            heel[f.foot][f.start:f.heel_off] = True
            toe[f.foot][f.start:f.end] = True
        return heel, toe

    def labels(self) -> np.ndarray:
        """The phase timeline ``(T,)`` (indices into ``PHASE_NAMES``) the plan implies."""
        return phase_labels(*self.contacts())

    def planted(self) -> dict[str, np.ndarray]:
        """Per foot, ``(T,)`` int: index of the footfall it stands in, ``-1`` where free."""
        out = {s: np.full(self.frames, -1, dtype=np.int64) for s in SIDES}
        for k, f in enumerate(self.footfalls):
            out[f.foot][f.start:f.end] = k
        return out

    def check_steps(self) -> list[PlannedStep]:
        """Footfalls as the check measures them: the flat part (heel down) of each, at its
        planned centre. A footfall on the toe only (e.g. a take that starts mid push-off) is
        left out: the centre — the midpoint of ankle and toe — moves as the foot pivots on
        its toe, so its distance from the plan says nothing about a slide; its pinned points
        are still in the refinement's own footfall errors."""
        return [PlannedStep(f.foot, f.start, f.heel_off,
                            np.array([f.position[0], self.floor, f.position[1]]))
                for f in self.footfalls if f.heel_off > f.start]

    def shifted(self, dx: float = 0.0, dz: float = 0.0, turn: float = 0.0) -> FootPlan:
        """The plan turned by ``turn`` rad about the origin, then moved by ``(dx, dz)`` m."""
        c, s = math.cos(turn), math.sin(turn)

        def move(p: np.ndarray) -> np.ndarray:
            return np.array([c * p[0] + s * p[1] + dx, -s * p[0] + c * p[1] + dz])

        ffs = tuple(replace(f, position=move(f.position), heading=f.heading + turn)
                    for f in self.footfalls)
        path = None
        if self.path is not None:
            xz = self.path[:, :2] @ np.array([[c, -s], [s, c]]) + np.array([dx, dz])
            path = np.concatenate([xz, self.path[:, 2:] + turn], axis=1)
        return replace(self, footfalls=ffs, path=path)

    # ------------------------------------------------------------ (de)serialise
    def to_dict(self) -> dict:
        d = {"format": PLAN_FORMAT, "version": PLAN_VERSION, "name": self.name,
             "frames": int(self.frames), "fps": float(self.fps), "floor": float(self.floor),
             "footfalls": [f.to_dict() for f in self.footfalls]}
        if self.path is not None:
            d["path"] = [[round(float(x), 6), round(float(z), 6), round(math.degrees(h), 4)]
                         for x, z, h in self.path]
        return d

    def to_json(self, path: str | os.PathLike | None = None) -> str:
        """JSON text (one footfall per line); written atomically to ``path`` when given."""
        d = self.to_dict()
        lines = ["{"]
        for key in ("format", "version", "name", "frames", "fps", "floor"):
            lines.append(f"  {json.dumps(key)}: {json.dumps(d[key])},")
        lines.append('  "footfalls": [')
        lines += [f"    {json.dumps(f)}," for f in d["footfalls"]]
        lines[-1] = lines[-1].rstrip(",")
        if "path" in d:
            lines.append("  ],")
            lines.append('  "path": [')
            lines += [f"    {json.dumps(p)}," for p in d["path"]]
            lines[-1] = lines[-1].rstrip(",")
        lines.append("  ]")
        lines.append("}")
        text = "\n".join(lines) + "\n"
        if path is not None:
            atomic_write_text(path, text)
        return text

    @classmethod
    def from_json(cls, source: str | os.PathLike) -> FootPlan:
        """A plan from a JSON file (or JSON text). Errors name the file, line and footfall."""
        text, where = _read_source(source)
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise PlanError(f"{where}, line {e.lineno}: not valid JSON ({e.msg})") from None
        if not isinstance(d, dict):
            raise PlanError(f"{where}, line 1: expected a JSON object with 'footfalls'")
        if d.get("format", PLAN_FORMAT) != PLAN_FORMAT:
            raise PlanError(f"{where}: 'format' is {d.get('format')!r}, expected "
                            f"{PLAN_FORMAT!r}")
        if d.get("version", PLAN_VERSION) != PLAN_VERSION:
            raise PlanError(f"{where}: plan version {d.get('version')} is not supported (this "
                            f"torchtexture reads {PLAN_VERSION})")
        lines = _element_lines(text, "footfalls")
        raw = d.get("footfalls")
        if not isinstance(raw, list):
            raise PlanError(f"{where}: expected a list 'footfalls' of objects with foot, start, "
                            "end, x, z")
        ffs = []
        for k, f in enumerate(raw):
            at = f"{where}, line {lines[k] if k < len(lines) else '?'}: footfall {k}"
            if not isinstance(f, dict):
                raise PlanError(f"{at}: expected an object with foot, start, end, x, z")
            missing = [key for key in ("foot", "start", "end", "x", "z") if key not in f]
            if missing:
                raise PlanError(f"{at}: missing {', '.join(missing)}")
            try:
                start, end = _whole(f["start"]), _whole(f["end"])
                heel_off = _whole(f.get("heel_off", end))
                pos = np.array([float(f["x"]), float(f["z"])])
                heading = math.radians(float(f.get("heading_deg", 0.0)))
            except (TypeError, ValueError) as e:
                raise PlanError(f"{at}: {e}") from None
            ffs.append(Footfall(str(f["foot"]), start, heel_off, end, pos, heading))
        try:
            frames = _whole(d.get("frames", max((f.end for f in ffs), default=0)))
            fps = float(d.get("fps", 30.0))
            floor = float(d.get("floor", 0.0))
            path = d.get("path")
            if path is not None:
                path = np.asarray(path, dtype=np.float64)
                if path.ndim != 2 or path.shape[1] != 3:
                    raise ValueError("'path' must be a list of [x, z, heading_deg]")
                path[:, 2] = np.deg2rad(path[:, 2])
        except (TypeError, ValueError) as e:
            raise PlanError(f"{where}: {e}") from None
        order = sorted(range(len(ffs)), key=lambda k: (ffs[k].start, ffs[k].foot))
        try:
            return cls(tuple(ffs[k] for k in order), frames, fps, floor, path,
                       str(d.get("name", "")))
        except PlanError as e:
            msg = str(e)
            for k, src in enumerate(order):
                if msg.startswith(f"footfall {k} ") or msg.startswith(f"footfall {k}:"):
                    line = lines[src] if src < len(lines) else "?"
                    raise PlanError(f"{where}, line {line}: footfall {src}"
                                    f"{msg[len(f'footfall {k}'):]}") from None
            raise PlanError(f"{where}: {msg}") from None

    # --------------------------------------------------------------- builders
    @classmethod
    def from_contacts(cls, heel: Mapping[str, np.ndarray], toe: Mapping[str, np.ndarray],
                      centre: Mapping[str, np.ndarray], yaw: Mapping[str, np.ndarray],
                      fps: float, floor: float = 0.0, name: str = "") -> FootPlan:
        """Footfalls from per-frame contacts and where each foot is.

        Args:
            heel, toe: per foot ``(T,)`` bool contacts of the heel and the toe.
            centre: per foot ``(T, 2)`` ``(x, z)`` of the foot centre.
            yaw: per foot ``(T,)`` foot heading (rad).
        """
        T = len(next(iter(heel.values())))
        ffs = []
        for s in SIDES:
            down = np.asarray(heel[s]) | np.asarray(toe[s])
            for a, b in mask_runs(down):
                h = np.flatnonzero(np.asarray(heel[s])[a:b])
                heel_off = a + int(h[-1]) + 1 if len(h) else a
                flat = slice(a, heel_off) if heel_off > a else slice(a, b)
                pos = np.asarray(centre[s])[flat].mean(axis=0)
                ang = np.asarray(yaw[s])[flat]
                heading = float(np.angle(np.exp(1j * ang).mean()))
                ffs.append(Footfall(s, a, heel_off, b, pos, heading))
        return cls(tuple(ffs), T, fps, floor, None, name)

    @classmethod
    def from_motion(cls, motion, feet: Mapping | None = None, floor: float | None = None,
                    forward: Mapping[str, np.ndarray] | None = None) -> FootPlan:
        """A take's own footfalls, from the contact detector (``floor`` default: the floor its
        feet stand on, :func:`~torchtexture.analysis.floor.standing_floor`, what refinement
        and ``check --floor auto`` measure from; not the detector's own reference, the toe
        tips' low percentile, which lies 5-7 cm under the funky walks' soles).

        ``forward`` is the foot axis per side in the ankle frame (default: ankle → toe)."""
        c = detect_contacts(motion, feet=feet)
        pos, rot = motion.world()
        centre, yaw = {}, {}
        for s, f in c.feet.items():
            centre[s] = 0.5 * (pos[:, f.ankle, :] + pos[:, f.toe, :])[:, [0, 2]]
            axis = (forward or {}).get(s)
            if axis is None:
                axis = motion.skeleton.offsets[f.toe] if f.toe != f.ankle else \
                    motion.skeleton.offsets[f.tip]
            yaw[s] = foot_yaw(rot[:, f.ankle], np.asarray(axis, float))
        return cls.from_contacts(c.heel, c.toe, centre, yaw, motion.fps,
                                 standing_floor(motion, feet) if floor is None else floor,
                                 motion.name)

    @classmethod
    def from_timeline(cls, labels: np.ndarray, centre: Mapping[str, np.ndarray],
                      yaw: Mapping[str, np.ndarray], fps: float, floor: float = 0.0,
                      overlap: int = 0, name: str = "timeline",
                      heel_height: Mapping[str, np.ndarray] | None = None,
                      heel_lift: float = HEEL_LIFT,
                      toe_height: Mapping[str, np.ndarray] | None = None,
                      toe_lift: float = 0.04, max_flight: int = 0,
                      max_glide: float = 0.15, max_stray: float | None = 0.3) -> FootPlan:
        """Footfalls from a phase timeline (e.g. a raw sample's) and where its feet are.

        A foot is down with its heel in its own flat phase (and "both flat"), on its toe in its
        toe phase and for ``overlap`` frames after it (the trailing toe of double support).
        With ``heel_height``, a heel that rises more than ``heel_lift`` above its lowest in the
        second half of a flat part is lifted from there on: the foot rolls onto its toe when
        the sample's own heel leaves the floor, not only when its phase says so. With
        ``toe_height``, a footfall ends where its toe rises more than ``toe_lift`` above the
        lowest it was in the footfall: the sample has pushed off — but never so as to leave
        no foot down where the timeline has one down. A run of at most ``max_flight`` frames
        with no foot down between two footfalls is closed: the foot down before it stays
        down on its toe until the other strikes, as in the walking plans, or, where the same
        foot lands again, through to that landing, one footfall — unless the sample moved
        that foot more than ``max_glide`` from one to the other (the funky walk's
        timelines have 1-7-frame flights, 6 % of their frames; its takes' "flight" frames are
        a foot gliding on the floor, which pinned feet cannot do and swinging ones float
        over). A footfall whose foot the sample moves more than ``max_stray`` from the mean
        of where it is is split where the other foot is down for 3 frames or more (not at its
        ends): the foot lifts there and lands again. The funky walk's raw stance feet glide up
        to 0.73 m in one footfall while the body walks on; pinned at one place, the leg could
        not reach it (17 mm missed).

        Args:
            labels: ``(T,)`` phase labels.
            centre: per foot ``(T, 2)`` foot centre ``(x, z)``; yaw: per foot ``(T,)`` (rad).
            heel_height: per foot ``(T,)`` height of the back of the heel (m).
            toe_height: per foot ``(T,)`` height of the lowest point of the toe (m).
            max_flight: the longest flight (frames) that is closed; 0 closes none.
            max_glide: a flight between two footfalls of one foot stays open where the
                sample moved that foot more than this (m) from one to the other.
            max_stray: split a footfall whose sampled foot strays more than this (m) from
                its mean position; ``None`` splits none.
        """
        if max_stray is not None and not (math.isfinite(max_stray) and max_stray > 0):
            raise PlanError(f"max_stray must be a positive distance (m) or None, got "
                            f"{max_stray!r}")
        labels = np.asarray(labels)
        heel = {"left": np.isin(labels, (LEFT_FLAT, BOTH_FLAT)),
                "right": np.isin(labels, (RIGHT_FLAT, BOTH_FLAT))}
        toe = {"left": labels == LEFT_TOE, "right": labels == RIGHT_TOE}
        if heel_height is not None:
            for s in SIDES:
                h = np.asarray(heel_height[s], dtype=np.float64)
                for a, b in mask_runs(heel[s]):
                    mid = a + (b - a + 1) // 2
                    up = np.flatnonzero(h[mid:b] > h[a:b].min() + heel_lift)
                    if len(up):
                        heel[s][mid + int(up[0]):b] = False
                        toe[s][mid + int(up[0]):b] = True
        timeline = {}
        for s in SIDES:
            down = heel[s] | toe[s]
            ext = down.copy()
            for _a, b in mask_runs(down):
                ext[b:b + overlap] = True
            toe[s] = ext & ~heel[s]
            timeline[s] = ext  # what the timeline has down (toe[s] is a new array)
            if toe_height is not None:
                h = np.asarray(toe_height[s], dtype=np.float64)
                for a, b in mask_runs(ext):
                    lowest = h[a:b].min()
                    for c, e in mask_runs(toe[s][a:b]):
                        up = np.flatnonzero(h[a + c:a + e] > lowest + toe_lift)
                        if len(up):
                            toe[s][a + c + int(up[0]):a + e] = False
        if toe_height is not None:
            # a push-off read from the sample never leaves no foot down where its timeline had
            # one: the toe stays down until the other foot is (a glitchy sample's toe jumps
            # mid-stance; the funky walk's timeline plans had no foot down on 43 % of frames)
            none = ~(heel["left"] | toe["left"] | heel["right"] | toe["right"])
            for s in SIDES:
                toe[s] |= none & timeline[s] & ~heel[s]
        if max_flight > 0:
            T = len(labels)
            none = ~(heel["left"] | toe["left"] | heel["right"] | toe["right"])
            down = {s: heel[s] | toe[s] for s in SIDES}
            for a, b in mask_runs(none):
                if a == 0 or b >= T or b - a > max_flight:
                    continue
                # the foot that was down and that the other takes over from; else a foot
                # down before and after stays down through it (its two footfalls become one:
                # the funky walk's sampled timelines flicker so; kept as two, its timeline
                # plans float 2.2 mm against the takes' 1.9 and alternate 0.80, joined 0.33 mm
                # and 0.90)
                before = [s for s in SIDES if down[s][a - 1]]
                s = next((s for s in before if not down[s][b]), before[0])
                if down[s][b] and np.linalg.norm(
                        np.subtract(centre[s][b], centre[s][a - 1])) > max_glide:
                    continue  # it lands again where the sample swung it: two footfalls
                toe[s][a:b] = True
        if max_stray is not None:
            # a footfall the sample's foot glides through is split where the other foot is
            # down: the foot lifts there and lands again (pinned, a glide cannot be followed)
            for s in SIDES:
                o = other_foot(s)
                other = heel[o] | toe[o]
                for a, b in mask_runs(heel[s] | toe[s]):
                    c = np.asarray(centre[s][a:b], dtype=np.float64)
                    if len(c) < 6 or np.linalg.norm(c - c.mean(0), axis=1).max() <= max_stray:
                        continue
                    # 3 frames or more of the other foot down (a shorter tap is dropped by
                    # ``tidied``, which would leave a flight), not at the footfall's ends
                    runs = [(x, y) for x, y in mask_runs(other[a:b])
                            if x >= 2 and y <= b - a - 2 and y - x >= 3]
                    if runs:
                        mid = (b - a) / 2
                        x, y = min(runs, key=lambda r: abs((r[0] + r[1]) / 2 - mid))
                        heel[s][a + x:a + y] = False
                        toe[s][a + x:a + y] = False
        for s in SIDES:
            # a toe part belongs to the footfall before it: drop heel frames after a toe part
            # within one contact run, so each run is flat first and then on the toe (runs of
            # what is still down: a foot that pushed off stays lifted)
            down = heel[s] | toe[s]
            for a, b in mask_runs(down):
                h = np.flatnonzero(heel[s][a:b])
                if len(h):
                    heel[s][a:a + h[-1] + 1] = True
                    toe[s][a:a + h[-1] + 1] = False
        return cls.from_contacts(heel, toe, centre, yaw, fps, floor, name)

    @classmethod
    def along(cls, path_fn, steps: int, stats: GaitStats, fps: float, *,
              step_length: float | None = None, step_width: float | None = None,
              cadence: float | None = None, first: str = "right", left_sign: float = 1.0,
              seed: int = 0, lead_in: float = 0.3, floor: float = 0.0,
              name: str = "") -> FootPlan:
        """Footfalls laid along a path, steps drawn from the style's statistics.

        Args:
            path_fn: ``s (N,) -> (x (N,), z (N,), heading (N,), lateral axis (N, 2))``: where
                the path is after ``s`` metres.
            steps: number of footfalls.
            stats: the style's :class:`~torchtexture.gait.GaitStats`.
            step_length, step_width: metres; cadence: steps per minute; ``None`` draws each
                step from the style's mean and spread.
            first: the foot of the first footfall.
            left_sign: +1 when the left foot is on the path's +lateral side.
            seed: seed of the per-step draws.
            lead_in: seconds from the start to the second footfall's heel strike. The walker
                is already walking: the first footfall struck one step time before that and,
                while ``lead_in`` is shorter than a step, is down at frame 0 (its start clipped
                there), so no frame is without a foot down; and each footfall lasts at least
                until the next one strikes (rounding leaves no one-frame flights).
        """
        if not isinstance(steps, int) or steps < 1:
            raise PlanError(f"a plan needs at least one step, got steps={steps!r}")
        for what, v in (("step_length", step_length), ("step_width", step_width),
                        ("cadence", cadence)):
            if v is not None and not (math.isfinite(v) and v >= 0 and (what != "cadence"
                                                                       or v > 0)):
                raise PlanError(f"{what} must be a finite non-negative number (cadence > 0), "
                                f"got {v}")
        if not (math.isfinite(lead_in) and lead_in >= 0):
            raise PlanError(f"lead_in must be a finite number of seconds ≥ 0, got {lead_in}")
        g = torch.Generator().manual_seed(int(seed))

        def draw(mean: float, std: float, n: int) -> np.ndarray:
            return mean + std * torch.randn(n, generator=g, dtype=torch.float64).numpy()

        L = (np.full(steps, step_length) if step_length is not None else
             np.clip(draw(stats.step_length, stats.step_length_std, steps),
                     0.5 * stats.step_length, 1.5 * stats.step_length))
        W = (np.full(steps, step_width) if step_width is not None else
             np.clip(draw(stats.step_width, stats.step_width_std, steps), 0.0,
                     2.0 * stats.step_width + 0.05))
        step_time = 60.0 / cadence if cadence is not None else None
        dt = (np.full(steps, step_time) if step_time is not None else
              np.clip(draw(stats.step_time, stats.step_time_std, steps),
                      0.7 * stats.step_time, 1.3 * stats.step_time))
        s_along = np.concatenate([[0.0], np.cumsum(L[1:])])
        x, z, heading, lat = path_fn(s_along)
        # the first footfall struck one step before the second's strike at lead_in: it is down
        # at frame 0 (as long as lead_in is under a step)
        first_step = dt[1] if steps > 1 else dt[0]
        t_strike = lead_in - first_step + np.concatenate([[0.0], np.cumsum(dt[1:])])
        stance = stats.stance * dt
        strike = np.maximum(0, np.round(t_strike * fps).astype(int))
        frames = max(int(round((t_strike[-1] + stance[-1]) * fps)), int(strike[-1]) + 2)
        ffs = []
        for k in range(steps):
            foot = first if k % 2 == 0 else other_foot(first)
            side = 0.5 * W[k] * (left_sign if foot == "left" else -left_sign)
            pos = np.array([x[k], z[k]]) + side * lat[k]
            turn = math.radians(stats.toe_out[foot]) * (1 if foot == "left" else -1)
            start = int(strike[k])
            end = int(round((t_strike[k] + stance[k]) * fps))
            if k + 1 < steps:  # down until the other foot strikes: no frame in flight
                end = max(end, int(strike[k + 1]))
            end = min(frames, max(start + 2, end))
            if k + 2 < steps:  # the same foot's next strike: leave it at least 2 frames of swing
                end = max(start + 1, min(end, int(strike[k + 2]) - 2))
            # the heel lifts where it would have in the whole footfall (a clipped first one
            # may be on its toe from frame 0)
            heel_off = int(round((t_strike[k] + stats.flat_fraction * stance[k]) * fps))
            heel_off = min(max(heel_off, start), end)
            ffs.append(Footfall(foot, start, heel_off, end, pos, float(heading[k] + turn)))
        # at a strike the root is where the style's is: just past the mid-point of the two
        # feet (GaitStats.root_at_strike, its lead in proportion to the step: steps on the
        # spot keep the hips over the feet; the first footfall's predecessor, before frame 0,
        # was L[0] behind it)
        t = np.arange(frames) / fps
        ahead, across = stats.root_at_strike
        ahead = ahead * L / max(stats.step_length, 1e-6)
        at_strike = s_along - 0.5 * L + ahead
        s_root = np.interp(t, t_strike, at_strike)
        speed = (at_strike[-1] - at_strike[0]) / max(t_strike[-1] - t_strike[0], 1e-9) \
            if steps > 1 else 0.0
        s_root = np.where(t < t_strike[0], at_strike[0] - speed * (t_strike[0] - t), s_root)
        s_root = np.where(t > t_strike[-1], at_strike[-1] + speed * (t - t_strike[-1]), s_root)
        px, pz, ph, lat_root = path_fn(s_root)
        path = np.stack([px + across * lat_root[:, 0], pz + across * lat_root[:, 1], ph], axis=1)
        return cls(tuple(ffs), frames, fps, floor, path, name)

    @classmethod
    def straight(cls, steps: int, stats: GaitStats, fps: float = 30.0, **kw) -> FootPlan:
        """``steps`` footfalls along +Z from the origin (see :meth:`along` for options)."""
        def path(s: np.ndarray):
            s = np.asarray(s, float)
            return (np.zeros_like(s), s, np.zeros_like(s),
                    np.tile([1.0, 0.0], (len(s), 1)))
        return cls.along(path, steps, stats, fps, name="straight", **kw)

    @classmethod
    def circle(cls, radius: float, steps: int, stats: GaitStats, fps: float = 30.0,
               clockwise: bool = False, **kw) -> FootPlan:
        """``steps`` footfalls on a circle of ``radius`` m through the origin, starting along
        +Z and turning towards +X (``clockwise``) or −X."""
        if not (math.isfinite(radius) and radius > 0):
            raise PlanError(f"radius must be a positive number of metres, got {radius}")
        sgn = 1.0 if clockwise else -1.0

        def path(s: np.ndarray):
            a = np.asarray(s, float) / radius
            x = sgn * radius * (1.0 - np.cos(a))
            z = radius * np.sin(a)
            h = sgn * a
            lat = np.stack([np.cos(h), -np.sin(h)], axis=1)
            return x, z, h, lat
        return cls.along(path, steps, stats, fps, name=f"circle r={radius:g}", **kw)

    @classmethod
    def in_place(cls, steps: int, stats: GaitStats, fps: float = 30.0,
                 step_length: float = 0.05, **kw) -> FootPlan:
        """Tiny steps on the spot (the paper's "prances in place"): ``step_length`` m."""
        return cls.straight(steps, stats, fps, step_length=step_length, **kw) \
            .renamed("in-place")

    def truncated(self, frames: int) -> FootPlan:
        """The first ``frames`` frames of the plan (footfalls cut at the end)."""
        if frames >= self.frames:
            return self
        ffs = tuple(replace(f, end=min(f.end, frames), heel_off=min(f.heel_off, frames))
                    for f in self.footfalls if f.start < frames)
        path = None if self.path is None else self.path[:frames]
        return replace(self, footfalls=ffs, frames=int(frames), path=path)

    def tidied(self, min_frames: int = 3, merge_gap: int = 2) -> FootPlan:
        """The plan without touch-downs no foot could be pinned for.

        Footfalls of one foot less than ``merge_gap`` frames apart (the foot barely left the
        floor) become one, standing where the one with the longer flat part stood (the longer
        one where neither is flat). A footfall is flat first and then on its toe, so the
        merged one is flat over the first one's flat part and on its toe after — the heel is
        not pinned where the sample had lifted it; only when the first was on its toe alone
        is it flat from the start to the end of the second's flat part. Then footfalls
        shorter than ``min_frames`` frames (a toe tap of a frame or two) are dropped — that
        foot is free there. Meant for timelines sampled in a style whose phases
        flicker (the funky walk's do), where such footfalls cannot all be met. A plan that
        would be left without footfalls is returned as it is.
        """
        out = []
        for side in SIDES:
            own = sorted((f for f in self.footfalls if f.foot == side), key=lambda f: f.start)
            merged: list[Footfall] = []
            for f in own:
                if merged and f.start - merged[-1].end < merge_gap:
                    prev = merged[-1]
                    flat_p, flat_f = prev.heel_off - prev.start, f.heel_off - f.start
                    keep = prev if (flat_p, prev.end - prev.start) >= (flat_f, f.end - f.start) \
                        else f
                    heel_off = prev.heel_off if flat_p > 0 else f.heel_off
                    merged[-1] = Footfall(side, prev.start, heel_off, f.end, keep.position,
                                          keep.heading)
                else:
                    merged.append(f)
            out += [f for f in merged if f.end - f.start >= min_frames]
        if not out:
            return self
        out.sort(key=lambda f: (f.start, f.foot))
        return replace(self, footfalls=tuple(out))

    def renamed(self, name: str) -> FootPlan:
        return replace(self, name=name)


def left_sign(skel: Skeleton, feet) -> float:
    """+1 when the left leg sits on the skeleton's +X side in the rest pose, else −1."""
    rest = skel.rest_positions()
    return 1.0 if rest[feet["left"].ankle, 0] >= rest[feet["right"].ankle, 0] else -1.0


def _whole(v) -> int:
    if isinstance(v, bool) or not float(v).is_integer():
        raise ValueError(f"frame numbers must be whole numbers, got {v!r}")
    return int(v)


def _read_source(source: str | os.PathLike) -> tuple[str, str]:
    if isinstance(source, str) and source.lstrip().startswith("{"):
        return source, "<plan text>"
    p = Path(source)
    try:
        return p.read_text(encoding="utf-8"), str(p)
    except FileNotFoundError:
        raise PlanError(f"{p}: no such plan file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise PlanError(f"{p}: cannot read the plan file ({type(e).__name__}: {e})") from None


def _element_lines(text: str, key: str) -> list[int]:
    """1-based line of each element of the top-level array ``key`` in JSON ``text``."""
    dec = json.JSONDecoder()
    i = text.find(f'"{key}"')
    if i < 0:
        return []
    i = text.find("[", i)
    out = []
    j = i + 1
    while 0 <= i < len(text):
        while j < len(text) and text[j] in " \t\r\n,":
            j += 1
        if j >= len(text) or text[j] == "]":
            break
        try:
            _, end = dec.raw_decode(text, j)
        except json.JSONDecodeError:
            break
        out.append(text.count("\n", 0, j) + 1)
        j = end
    return out


def plan_labels_for(labels: np.ndarray, available: Sequence[int]) -> np.ndarray:
    """``labels`` ``(T,)`` with every phase the model has no data for replaced by the nearest
    one it has: both flat → the flat of the foot down longest before; flight → the toe phase
    before it; else the most common available phase."""
    labels = np.asarray(labels).copy()
    avail = set(int(a) for a in available)
    if set(np.unique(labels).tolist()) <= avail:
        return labels
    subst = {BOTH_FLAT: (RIGHT_FLAT, LEFT_FLAT), FLIGHT: (RIGHT_TOE, LEFT_TOE),
             RIGHT_TOE: (RIGHT_FLAT,), LEFT_TOE: (LEFT_FLAT,), RIGHT_FLAT: (BOTH_FLAT,),
             LEFT_FLAT: (BOTH_FLAT,)}
    prev = None
    for lab, s, e in label_segments(labels):
        if lab in avail:
            prev = lab
            continue
        cands = [c for c in subst.get(lab, ()) if c in avail]
        if lab == FLIGHT and prev in (RIGHT_FLAT, LEFT_FLAT):
            cands = [RIGHT_TOE if prev == RIGHT_FLAT else LEFT_TOE] + cands
        if lab == BOTH_FLAT and prev in (RIGHT_TOE, LEFT_TOE):
            cands = [LEFT_FLAT if prev == RIGHT_TOE else RIGHT_FLAT] + cands
        cands = [c for c in cands if c in avail] or sorted(avail)
        labels[s:e] = cands[0]
        prev = cands[0]
    return labels
