"""``export``: a crowd of distinct walkers in one scene, from takes or a style model.

The output folder is built under a temporary name beside the target and renamed at the end, so
a failed or interrupted export leaves nothing. It holds ``walkers/walker_###.bvh`` (root placed
in the scene, the source's skeleton and channel order), ``plans/walker_###.plan.json``,
``style.pt``, ``crowd.glb``, ``preview.png`` + ``.gif`` and ``manifest.json``. The stages:

1. **fit** the style (or load it); give every character a placement and a plan.
2. **batches** of ``batch`` characters: synthesised and refined together, then each one
   checked in MuJoCo, its BVH and plan written, its take spilled (the exact channels, ``.npy``
   in a hidden folder of the temporary one) and dropped. What is kept of a walker is a
   :class:`WalkerRecord`: index, plan, placement, refinement, check figures and root track
   (some 30 kB), no take. So memory stays flat in ``n`` once batching starts: a batch's
   synthesis is the peak, and the freed heap it leaves is handed back to the system before
   the stages below (:func:`~torchtexture._heap.give_back_free_memory`), whose memory grows
   with ``n`` by about 0.2 MB a walker (the scene's JSON part; the preview's frames and drawing).
3. **keep apart**: every pair's root-to-root distance over time from the records' tracks; a
   character too close to another is re-placed in a free lane and re-synthesised there (a
   ``timeline`` take, re-read from its spill, moved rigidly), then checked, written and spilled
   again in place of the first.
4. **scene**: the takes re-read from the spill one at a time, in order, each added to the glTF
   scene (:class:`~torchtexture.crowd.gltf.SceneWriter`: its animation data goes to a spill
   of its own, streamed into ``crowd.glb``; the JSON part, some 10 kB a walker, is built in
   memory by pygltflib).
5. **preview**: the takes re-read once more, each cut down to the few frames the preview
   draws of it (:class:`_PreviewFrames`), and the preview drawn from those.
6. the spill removed, ``manifest.json`` written, the folder renamed into place.

The files are those of holding every walker in memory to the end, byte for byte.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._heap import give_back_free_memory
from ..motion.bvh import read_bvh, write_bvh
from ..motion.motion import Motion
from ..physics.checks import check
from ..physics.humanoid import Humanoid, build_humanoid
from ..style.model import StyleModel
from ..style.plan import FootPlan
from ..style.refine import RefineParams
from ..style.synthesis import data_motions
from .gltf import SceneWriter
from .layout import MIN_DISTANCE, CrowdError, Placement, check_layout, place
from .plans import PLAN_KINDS, character_plans, check_plan_kind, plan_pitch, ring_radius
from .preview import frame_index, preview_times, render_preview
from .spacing import free_lane_shift, offenders, padded_tracks, pair_min_distances
from .summary import FIGURES, crowd_stats, summary_table, versions
from .transform import moved

Source = str | os.PathLike | Motion | StyleModel
Hook = Callable[[str, object], None]

_PREVIEW_FPS = 10.0  # frame rate of preview.gif


@dataclass
class Walker:
    """One finished character: its take (placed), plan, placement and refinement report.
    Held only while it is checked and written (or handed to ``hook``)."""

    index: int
    motion: Motion
    plan: FootPlan | None
    placement: Placement
    transform: tuple[float, float, float]  # rigid move after synthesis (timeline, re-placed)
    refinement: dict


@dataclass
class WalkerRecord:
    """What the export keeps of a walker once it is checked and written: no take.

    Attributes:
        index, plan, placement, transform, refinement: the :class:`Walker`'s.
        name: ``walker_###``, the stem of its files (and of its spilled take).
        figures: its physical-check figures (the manifest's ``check``).
        track: ``(T, 2)`` root ``x``, ``z`` over time (for :func:`keep_apart`).
        duration: its length in seconds (the preview's still is at half the shortest).
        template: the take's first frame: skeleton, frame rate, scale and name, to rebuild
            the take from its spilled channels.
    """

    index: int
    name: str
    plan: FootPlan | None
    placement: Placement
    transform: tuple[float, float, float]
    refinement: dict
    figures: dict
    track: np.ndarray
    duration: float
    template: Motion


# ----------------------------------------------------------------------------- checks
def check_options(n: int, seconds: float, layout: str, spacing: float, plan: str,
                  batch: int, radius: float = 3.0, area: float | None = None) -> None:
    """Every option checked before any work: :class:`CrowdError` on the first bad one."""
    check_plan_kind(plan)
    check_layout(n, layout, spacing, plan_pitch(plan, layout, spacing, radius), area)
    if not (isinstance(seconds, int | float) and math.isfinite(seconds) and seconds > 0):
        raise CrowdError(f"seconds must be a positive number, got {seconds!r}")
    if not isinstance(batch, int) or batch < 1:
        raise CrowdError(f"batch must be a whole number ≥ 1, got {batch!r}")
    if plan == "circle" and not radius > 0:
        raise CrowdError(f"the circle radius must be positive, got {radius}")


def check_target(out: str | os.PathLike, force: bool) -> Path:
    """The output folder, refused when it is a file, or a non-empty folder without ``force``;
    its parent must be writable."""
    target = Path(out)
    if target.exists() and not target.is_dir():
        raise CrowdError(f"{target}: exists and is not a folder")
    if target.is_dir() and any(target.iterdir()) and not force:
        raise CrowdError(f"{target}: the folder is not empty; give --force (force=True) to "
                         "replace it")
    parent = target.absolute().parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise CrowdError(f"{target}: cannot write there ({probe} is not a writable folder)")
    return target


def load_source(source: Source | Sequence[Source]) -> tuple[StyleModel | None, list[Motion]]:
    """A style model file or fitted model, or BVH takes (paths or Motions) of one skeleton."""
    items = [source] if isinstance(source, str | os.PathLike | Motion | StyleModel) else \
        list(source)
    if not items:
        raise CrowdError("give BVH takes or a style model (.pt)")
    models = [s for s in items if isinstance(s, StyleModel)
              or (isinstance(s, str | os.PathLike) and str(s).lower().endswith(".pt"))]
    if models:
        if len(items) != 1:
            raise CrowdError("give either one style model (.pt) or BVH takes, not both")
        m = models[0]
        return (m if isinstance(m, StyleModel) else StyleModel.load(m)), []
    takes = [s if isinstance(s, Motion) else read_bvh(s) for s in items]
    for t in takes[1:]:
        if not takes[0].skeleton.same_layout(t.skeleton):
            raise CrowdError(f"takes {takes[0].name!r} and {t.name!r} have different skeletons "
                             "(joints, channels or offsets differ): one crowd needs takes of "
                             "one skeleton")
    return None, takes


def refine_params(iterations: int | None) -> RefineParams:
    """What ``torchtexture sample --iterations`` runs (the default without)."""
    return RefineParams().capped(iterations)


# ---------------------------------------------------------------------------- export
def export(source: Source | Sequence[Source], out: str | os.PathLike, n: int = 50,
           seconds: float = 10.0, layout: str = "grid", spacing: float = 1.5,
           plan: str = "straight", seed: int = 0, force: bool = False, batch: int = 100,
           progress: bool = True, iterations: int | None = None, radius: float = 3.0,
           area: float | None = None, preview: bool = True, gif_seconds: float = 3.0,
           plan_options: dict | None = None, timings: dict | None = None,
           hook: Hook | None = None) -> dict:
    """Export a crowd of ``n`` walkers of ``seconds`` each to the folder ``out``.

    Memory is bounded by the batch, not by ``n``: a walker is checked and written as soon as
    its batch is synthesised, then only a :class:`WalkerRecord` of it is kept; the scene and
    the preview read the takes back one at a time (see the module docstring for the stages).

    Args:
        source: BVH takes (paths or Motions, one skeleton) fitted on the fly, or a style model
            (``.pt`` path or fitted :class:`StyleModel`).
        layout, spacing, area: placements (:func:`torchtexture.crowd.layout.place`).
        plan: ``straight``, ``circle`` (``radius``), ``in-place`` or ``timeline``.
        seed: the crowd's seed; character ``k`` is index ``k`` of it (its walk does not
            depend on ``n`` or ``batch``).
        batch: characters synthesised and refined together (bounds memory).
        iterations: most main-loop refinement steps, extra ones included
            (:meth:`RefineParams.capped`, ``torchtexture sample --iterations``).
        plan_options: ``step_length``, ``step_width``, ``cadence`` of the plans (default: the
            style's own, drawn per step).
        timings: filled with seconds per stage when given (``fit``, ``sample+refine``,
            ``check``, ``write``, ``preview``; the stages interleave, each is a sum).
        hook: called as ``hook("written", path)`` after a walker's BVH (``path``) and plan are
            written, in the temporary folder (again for a walker :func:`keep_apart`
            re-placed), and as ``hook("walker", Walker)`` for each final walker, in index
            order, with its take, once all are final (for tests and callers that want the
            takes in memory: keeping them all holds them all).

    Returns:
        The manifest (also written as ``manifest.json``), with ``"summary"`` the table text.
    """
    check_options(n, seconds, layout, spacing, plan, batch, radius, area)
    target = check_target(out, force)
    model, takes = load_source(source)
    stages = timings if timings is not None else {}
    clock = _Clock(stages)
    bar = _Bar(progress, 3 * n + 3)
    bar.stage("fit")
    with clock("fit"):
        if model is None:
            model = StyleModel().fit(takes)
        sources = [model.prepare(t) for t in takes] if takes else data_motions(model)
    bar.update(1)

    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp",
                                dir=_parent(target)))
    try:
        with clock("sample+refine"):
            params = refine_params(iterations)
            pitch = plan_pitch(plan, layout, spacing, radius)
            placements = place(n, layout, spacing, seed, pitch, area)
            plans, placements = character_plans(model, plan, placements, seconds, seed, layout,
                                                spacing, radius, **(plan_options or {}))
        with clock("write"):
            _open_mode(tmp)
            (tmp / "walkers").mkdir()
            if plans is not None or plan == "timeline":
                (tmp / "plans").mkdir()
            model.save(tmp / "style.pt")
        with clock("check"):
            humanoid = build_humanoid(sources[0].skeleton)
        folder = _Folder(tmp, humanoid, clock, hook)

        bar.stage("sample+refine, check, write")
        records: list[WalkerRecord] = []
        for k0 in range(0, n, batch):
            k1 = min(n, k0 + batch)
            with clock("sample+refine"):
                walkers = synthesize_walkers(model, range(k0, k1), seconds, seed,
                                             None if plans is None else plans[k0:k1],
                                             placements[k0:k1], params)
            bar.update(k1 - k0)
            for w in walkers:
                records.append(folder.keep(w))
                bar.update(2)
            del walkers, w  # the batch's takes, before the next batch is synthesised
        bar.stage("keep apart")
        with clock("sample+refine"):
            min_dist, replaced = keep_apart(model, records, seconds, seed, spacing, params,
                                            folder.motion, folder.keep)
        with clock("check"):
            source_figures = [{"name": m.name, **_figures(check(m, humanoid=humanoid))}
                              for m in sources]

        manifest = {
            "format": "torchtexture-crowd", "version": 1,
            "n": n, "seconds": float(seconds), "fps": float(model.fps), "seed": int(seed),
            "layout": layout, "spacing_m": float(spacing), "plan": plan,
            "radius_m": float(ring_radius(n, spacing, radius) if plan == "circle"
                              and layout == "circle" else radius),
            "refine_iterations": params.iterations,
            "refine_extra_iterations": params.extra_iterations, "batch": batch,
            "sources": [m.name for m in sources], "style": "style.pt",
            "min_root_distance_m": float(min_dist), "replaced": replaced,
            "files": {"scene": "crowd.glb", "style": "style.pt", "manifest": "manifest.json",
                      **({"preview": "preview.png", "preview_gif": "preview.gif"}
                         if preview else {})},
            "characters": [character_entry(r, r.figures, seed, seconds, iterations)
                           for r in records],
            "crowd": crowd_stats([r.figures for r in records]),
            "source_takes": source_figures,
            "versions": versions(),
        }
        manifest["summary"] = summary_table(manifest)

        give_back_free_memory()
        bar.stage("scene")
        with clock("write"), SceneWriter(spill_dir=folder.spill) as scene:
            for r in records:  # one take in memory at a time
                motion = folder.motion(r)
                scene.add(motion, r.name)
                if hook is not None:
                    hook("walker", Walker(r.index, motion, r.plan, r.placement, r.transform,
                                          r.refinement))
                del motion
            scene.save(tmp / "crowd.glb")
        bar.update(1)
        with clock("preview"):
            if preview:
                bar.stage("preview")
                gif_seconds = min(gif_seconds, seconds)
                frames = _PreviewFrames([r.duration for r in records], gif_seconds,
                                        _PREVIEW_FPS)
                shown = [frames.take(folder.motion(r)) for r in records]  # a few frames each
                render_preview(shown, tmp / "preview.png", tmp / "preview.gif",
                               seconds=gif_seconds, fps=_PREVIEW_FPS)
                del shown
        with clock("write"):
            shutil.rmtree(folder.spill)
            (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
            _replace_folder(tmp, target)
        bar.update(1)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        bar.close()
    return manifest


def synthesize_walkers(model: StyleModel, indices: range, seconds: float, seed: int,
                       plans: Sequence[FootPlan] | None, placements: Sequence[Placement],
                       params: RefineParams) -> list[Walker]:
    """Characters ``indices`` (consecutive) of ``seed``, refined along their plans (or their
    own timelines, then placed rigidly).

    A plan is refined as its file will read back (``FootPlan.from_json`` of its
    ``to_json``, positions to the micrometre): the manifest's ``torchtexture sample --plan
    plans/….json`` then starts from the very same numbers. Refinement is a non-convex
    optimisation; a micrometre in a target can move a foot by millimetres."""
    if plans is not None:
        plans = [FootPlan.from_json(pl.to_json()) for pl in plans]
    syn = model.synthesize(len(indices), seconds=seconds, seed=seed,
                           plan=None if plans is None else list(plans), refine=True,
                           refine_params=params, first_index=indices.start, progress=False)
    out = []
    for i, k in enumerate(indices):
        motion, plan, pl = syn.motions[i], syn.plans[i], placements[i]
        transform = (0.0, 0.0, 0.0)
        if plans is None:  # timeline: the take and its own footfalls, placed rigidly
            transform = (pl.x, pl.z, pl.heading)
            motion = moved(motion, *transform)
            plan = plan.shifted(*transform)
        fits = syn.refinement.footfalls[i]
        refinement = {
            "iterations": int(syn.refinement.iterations[i]),
            "footfalls": len(fits),
            "mean_mm": float(np.mean([f.mean_mm for f in fits])) if fits else 0.0,
            "worst_mm": float(max((f.max_mm for f in fits), default=0.0)),
            "missed": [{"footfall": f.index, "foot": f.foot, "frames": [f.start, f.end],
                        "max_mm": round(float(f.max_mm), 3)} for f in fits if f.missed],
        }
        out.append(Walker(k, motion.with_channels(motion.channels, name=f"walker_{k:03d}"),
                          plan, pl, transform, refinement))
    return out


def keep_apart(model: StyleModel, records: list[WalkerRecord], seconds: float, seed: int,
               spacing: float, params: RefineParams, load: Callable[[WalkerRecord], Motion],
               keep: Callable[[Walker], WalkerRecord], rounds: int = 3) -> tuple[float, list]:
    """Re-place characters closer than :data:`MIN_DISTANCE` to another, in a free lane, and
    re-synthesise them there (a ``timeline`` take, ``load``-ed back, is moved rigidly);
    ``keep`` checks and writes the new walker and gives the record that replaces the old one
    in ``records``. Returns the least root-to-root distance left and what moved."""
    replaced = []
    for _ in range(rounds):
        tracks = padded_tracks([r.track for r in records])
        dist = pair_min_distances(tracks)
        bad = offenders(dist, MIN_DISTANCE)
        if not bad:
            break
        ok = np.ones(len(records), bool)
        ok[bad] = False
        for k in bad:
            r = records[k]
            dx = free_lane_shift(tracks, ok, k, spacing)
            pl = Placement(r.placement.x + dx, r.placement.z, r.placement.heading)
            if _timeline(r):  # placed rigidly: move it further
                x, z, h = r.transform
                new = Walker(k, moved(load(r), dx, 0.0, 0.0), r.plan.shifted(dx, 0.0, 0.0),
                             pl, (x + dx, z, h), r.refinement)
            else:
                (new,) = synthesize_walkers(model, range(k, k + 1), seconds, seed,
                                            [r.plan.shifted(dx, 0.0, 0.0)], [pl], params)
            j = int(np.argmin(dist[k]))
            replaced.append({"index": k, "dx_m": round(dx, 4), "was_within_m":
                             round(float(dist[k, j]), 4), "of": j})
            records[k] = keep(new)
            del new
            tracks[k] = records[k].track[: tracks.shape[1]]
            ok[k] = True
    dist = pair_min_distances(padded_tracks([r.track for r in records]))
    return (float(dist.min()) if len(records) > 1 else math.inf), replaced


def _timeline(w: Walker | WalkerRecord) -> bool:
    return w.plan is not None and w.plan.name == "timeline"


def character_entry(w: WalkerRecord, figures: dict, seed: int, seconds: float,
                    iterations: int | None) -> dict:
    """The manifest entry of one character, with the command that regenerates it alone."""
    name = w.name
    it = "" if iterations is None else f" --iterations {iterations}"
    timeline = w.plan is None or _timeline(w)
    plan_arg = "--refine --plan timeline" if timeline else f"--plan plans/{name}.plan.json"
    entry = {
        "index": w.index, "name": name, "seed": int(seed),
        "bvh": f"walkers/{name}.bvh",
        "plan_file": f"plans/{name}.plan.json" if w.plan is not None else None,
        "placement": w.placement.to_dict(),
        "regenerate": f"torchtexture sample style.pt --seed {seed} --index {w.index} -n 1 "
                      f"--seconds {seconds:g} {plan_arg}{it} -o regenerated",
        "check": figures, "refinement": w.refinement,
    }
    if timeline:
        x, z, h = w.transform
        entry["regenerate_then_move"] = {"dx_m": x, "dz_m": z, "turn_deg": math.degrees(h)}
    return entry


class _Folder:
    """The export's temporary folder as walkers arrive: their files, and their takes spilled
    (exact channels, ``.spill/walker_###.npy``, removed before the folder is renamed) so that
    no take has to stay in memory."""

    def __init__(self, root: Path, humanoid: Humanoid, clock: _Clock,
                 hook: Hook | None) -> None:
        self.root, self.humanoid, self.clock, self.hook = root, humanoid, clock, hook
        self.spill = root / ".spill"
        self.spill.mkdir()

    def keep(self, w: Walker) -> WalkerRecord:
        """Check ``w`` in MuJoCo, write its BVH and plan (over an earlier walker of its
        index), spill its take; its record."""
        m, name = w.motion, w.motion.name
        with self.clock("check"):
            steps = w.plan.check_steps() if w.plan is not None else None
            figures = _figures(check(m, plan=steps, humanoid=self.humanoid))
        with self.clock("write"):
            bvh = self.root / "walkers" / f"{name}.bvh"
            write_bvh(m, bvh)
            if w.plan is not None:
                w.plan.to_json(self.root / "plans" / f"{name}.plan.json")
            np.save(self.spill / f"{name}.npy", m.channels)
        if self.hook is not None:
            self.hook("written", bvh)
        with self.clock("sample+refine"):
            track = m.root_positions()[:, [0, 2]]
        return WalkerRecord(w.index, name, w.plan, w.placement, w.transform, w.refinement,
                            figures, track, m.duration, m.slice(0, 1))

    def motion(self, r: WalkerRecord) -> Motion:
        """The take of ``r`` as it was kept (the very channels)."""
        return r.template.with_channels(np.load(self.spill / f"{r.name}.npy"))


class _PreviewFrames:
    """Each walker cut down to the frames :func:`render_preview` draws of it: a shorter take
    that it draws alike, so the preview needs only those of every walker in memory.

    ``render_preview(takes, png, gif, seconds=seconds, fps=fps)`` draws the instants of
    :func:`~torchtexture.crowd.preview.preview_times` — frame
    :func:`~torchtexture.crowd.preview.frame_index` of each take at each of them. The cut
    take has the same duration (so the same still's instant) and a frame rate at which that
    formula picks, at every one of those instants, a frame holding the take's own frame; its
    other frames are any of the take's. It has about ``duration × fps`` frames, the fewest
    that keep the instants apart; the take itself where none fits
    (``tests/crowd/test_export.py`` draws both ways and compares the bytes)."""

    def __init__(self, durations: Sequence[float], seconds: float, fps: float) -> None:
        self.times = preview_times(durations, True, None, seconds, fps)
        self.cuts: dict[tuple[int, float], tuple[float, np.ndarray]] = {}

    def take(self, m: Motion) -> Motion:
        """``m`` cut down (its frames at the preview's instants)."""
        key = (m.num_frames, float(m.fps))
        if key not in self.cuts:
            self.cuts[key] = self._cut(*key)
        fps, rows = self.cuts[key]
        return m.with_channels(m.channels[rows], fps=fps)

    def _cut(self, frames: int, fps: float) -> tuple[float, np.ndarray]:
        """Frame rate and source frame of each frame of the cut take of ``frames`` at
        ``fps``; ``(fps, arange(frames))`` when no shorter take fits."""
        want = frame_index(frames, fps, self.times)
        duration = frames / fps
        for length in range(1, frames):
            f = fps * length / frames
            for _ in range(4):  # the duration must be the very same float
                if length / f == duration:
                    break
                f = np.nextafter(f, np.inf if length / f > duration else -np.inf)
            if length / f != duration:
                continue
            got = frame_index(length, f, self.times)
            rows = np.minimum(np.arange(length) * frames // length, frames - 1)
            rows[got] = want
            if np.array_equal(rows[got], want):  # no frame wanted twice with two sources
                return float(f), rows
        return fps, np.arange(frames)


class _Clock:
    """Seconds per stage, summed over the times a stage is entered; a stage entered inside
    another pauses the outer one."""

    def __init__(self, stages: dict) -> None:
        self.stages = stages
        self.stack: list[str] = []
        self.t = time.perf_counter()

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        self._charge()
        self.stack.append(name)
        try:
            yield
        finally:
            self._charge()
            self.stack.pop()

    def _charge(self) -> None:
        now = time.perf_counter()
        if self.stack:
            self.stages[self.stack[-1]] = self.stages.get(self.stack[-1], 0.0) + now - self.t
        self.t = now


def _figures(d: dict) -> dict:
    return {k: float(d[k]) for k in FIGURES if d.get(k) is not None} | {"frames": int(d["frames"])}


def _parent(target: Path) -> Path:
    parent = target.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    return parent


def _open_mode(folder: Path) -> None:
    """Give a ``mkdtemp`` folder (mode 0700) the mode a plain ``mkdir`` would have."""
    mask = os.umask(0o022)
    os.umask(mask)
    folder.chmod(0o777 & ~mask)


def _replace_folder(tmp: Path, target: Path) -> None:
    """Rename ``tmp`` to ``target``; an existing ``target`` (``force``) is moved aside first
    and removed only once the new folder is in place."""
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old.{os.getpid()}")
        os.replace(target, old)
    try:
        os.replace(tmp, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


class _Bar:
    """A tqdm bar over the stages (characters per stage), or nothing."""

    def __init__(self, enabled: bool, total: int) -> None:
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, unit="step", desc="crowd")

    def stage(self, name: str) -> None:
        if self.bar is not None:
            self.bar.set_description(f"crowd: {name}")

    def update(self, k: int) -> None:
        if self.bar is not None:
            self.bar.update(k)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


__all__ = ["PLAN_KINDS", "CrowdError", "export"]
