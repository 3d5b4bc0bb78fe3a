"""``export``: a crowd of distinct walkers in one scene, from takes or a style model.

Fit (or load) the style, give every character a placement and a plan, synthesise and refine
in batches of characters, keep them apart, check every one in MuJoCo, and write one folder:
``walkers/walker_###.bvh`` (root placed in the scene, the source's skeleton and channel order),
``plans/walker_###.plan.json``, ``style.pt``, ``crowd.glb``, ``preview.png`` + ``.gif`` and
``manifest.json``. The folder is built under a temporary name beside the target and renamed
at the end: a failed or interrupted export leaves nothing.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..motion.bvh import read_bvh, write_bvh
from ..motion.motion import Motion
from ..physics.checks import check
from ..physics.humanoid import build_humanoid
from ..style.model import StyleModel
from ..style.plan import FootPlan
from ..style.refine import RefineParams
from ..style.synthesis import data_motions
from .gltf import write_gltf
from .layout import MIN_DISTANCE, CrowdError, Placement, check_layout, place
from .plans import PLAN_KINDS, character_plans, check_plan_kind, plan_pitch, ring_radius
from .preview import render_preview
from .spacing import free_lane_shift, offenders, pair_min_distances, root_tracks
from .summary import FIGURES, crowd_stats, summary_table, versions
from .transform import moved

Source = str | os.PathLike | Motion | StyleModel


@dataclass
class Walker:
    """One finished character: its take (placed), plan, placement and refinement report."""

    index: int
    motion: Motion
    plan: FootPlan | None
    placement: Placement
    transform: tuple[float, float, float]  # rigid move after synthesis (timeline, re-placed)
    refinement: dict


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
    if iterations is None:
        return RefineParams()
    return RefineParams(iterations=int(iterations),
                        min_iterations=min(RefineParams().min_iterations, int(iterations)))


# ---------------------------------------------------------------------------- export
def export(source: Source | Sequence[Source], out: str | os.PathLike, n: int = 50,
           seconds: float = 10.0, layout: str = "grid", spacing: float = 1.5,
           plan: str = "straight", seed: int = 0, force: bool = False, batch: int = 25,
           progress: bool = True, iterations: int | None = None, radius: float = 3.0,
           area: float | None = None, preview: bool = True, gif_seconds: float = 3.0,
           plan_options: dict | None = None, timings: dict | None = None,
           hook: Callable[[str, object], None] | None = None) -> dict:
    """Export a crowd of ``n`` walkers of ``seconds`` each to the folder ``out``.

    Args:
        source: BVH takes (paths or Motions, one skeleton) fitted on the fly, or a style model
            (``.pt`` path or fitted :class:`StyleModel`).
        layout, spacing, area: placements (:func:`torchtexture.crowd.layout.place`).
        plan: ``straight``, ``circle`` (``radius``), ``in-place`` or ``timeline``.
        seed: the crowd's seed; character ``k`` is index ``k`` of it (its walk does not
            depend on ``n`` or ``batch``).
        batch: characters synthesised and refined together (bounds memory).
        iterations: most refinement steps (``torchtexture sample --iterations``).
        plan_options: ``step_length``, ``step_width``, ``cadence`` of the plans (default: the
            style's own, drawn per step).
        timings: filled with seconds per stage when given.
        hook: called as ``hook("walkers", list[Walker])`` once the walkers are final and
            ``hook("written", path)`` after each file of a walker is written (for tests and
            callers that want the takes in memory).

    Returns:
        The manifest (also written as ``manifest.json``), with ``"summary"`` the table text.
    """
    import time

    check_options(n, seconds, layout, spacing, plan, batch, radius, area)
    target = check_target(out, force)
    model, takes = load_source(source)
    stages = timings if timings is not None else {}
    bar = _Bar(progress, 3 * n + 3)
    t0 = time.perf_counter()
    bar.stage("fit")
    if model is None:
        model = StyleModel().fit(takes)
    sources = [model.prepare(t) for t in takes] if takes else data_motions(model)
    bar.update(1)
    stages["fit"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    bar.stage("sample+refine")
    params = refine_params(iterations)
    pitch = plan_pitch(plan, layout, spacing, radius)
    placements = place(n, layout, spacing, seed, pitch, area)
    plans, placements = character_plans(model, plan, placements, seconds, seed, layout,
                                        spacing, radius, **(plan_options or {}))
    walkers: list[Walker] = []
    for k0 in range(0, n, batch):
        k1 = min(n, k0 + batch)
        walkers += synthesize_walkers(model, range(k0, k1), seconds, seed,
                                      None if plans is None else plans[k0:k1],
                                      placements[k0:k1], params)
        bar.update(k1 - k0)
    min_dist, replaced = keep_apart(model, walkers, seconds, seed, spacing, params)
    if hook is not None:
        hook("walkers", walkers)
    stages["sample+refine"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    bar.stage("check")
    humanoid = build_humanoid(sources[0].skeleton)
    figures = []
    for w in walkers:
        steps = w.plan.check_steps() if w.plan is not None else None
        figures.append(_figures(check(w.motion, plan=steps, humanoid=humanoid)))
        bar.update(1)
    source_figures = [{"name": m.name, **_figures(check(m, humanoid=humanoid))}
                      for m in sources]
    stages["check"] = time.perf_counter() - t0

    manifest = {
        "format": "torchtexture-crowd", "version": 1,
        "n": n, "seconds": float(seconds), "fps": float(model.fps), "seed": int(seed),
        "layout": layout, "spacing_m": float(spacing), "plan": plan,
        "radius_m": float(ring_radius(n, spacing, radius) if plan == "circle"
                          and layout == "circle" else radius),
        "refine_iterations": params.iterations, "batch": batch,
        "sources": [m.name for m in sources], "style": "style.pt",
        "min_root_distance_m": float(min_dist), "replaced": replaced,
        "files": {"scene": "crowd.glb", "style": "style.pt", "manifest": "manifest.json",
                  **({"preview": "preview.png", "preview_gif": "preview.gif"}
                     if preview else {})},
        "characters": [character_entry(w, f, seed, seconds, iterations)
                       for w, f in zip(walkers, figures, strict=True)],
        "crowd": crowd_stats(figures),
        "source_takes": source_figures,
        "versions": versions(),
    }
    manifest["summary"] = summary_table(manifest)

    t0 = time.perf_counter()
    bar.stage("write")
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp",
                                dir=_parent(target)))
    try:
        _open_mode(tmp)
        (tmp / "walkers").mkdir()
        if plans is not None or plan == "timeline":
            (tmp / "plans").mkdir()
        model.save(tmp / "style.pt")
        for w in walkers:
            write_bvh(w.motion, tmp / "walkers" / f"{w.motion.name}.bvh")
            if w.plan is not None:
                w.plan.to_json(tmp / "plans" / f"{w.motion.name}.plan.json")
            if hook is not None:
                hook("written", tmp / "walkers" / f"{w.motion.name}.bvh")
            bar.update(1)
        write_gltf([w.motion for w in walkers], tmp / "crowd.glb",
                   names=[w.motion.name for w in walkers])
        stages["write"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if preview:
            bar.stage("preview")
            render_preview([w.motion for w in walkers], tmp / "preview.png",
                           tmp / "preview.gif", seconds=min(gif_seconds, seconds), fps=10.0)
        stages["preview"] = time.perf_counter() - t0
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


def keep_apart(model: StyleModel, walkers: list[Walker], seconds: float, seed: int,
               spacing: float, params: RefineParams, rounds: int = 3) -> tuple[float, list]:
    """Re-place characters closer than :data:`MIN_DISTANCE` to another, in a free lane, and
    re-synthesise them there. Returns the least root-to-root distance left and what moved."""
    replaced = []
    for _ in range(rounds):
        tracks = root_tracks([w.motion for w in walkers])
        dist = pair_min_distances(tracks)
        bad = offenders(dist, MIN_DISTANCE)
        if not bad:
            break
        keep = np.ones(len(walkers), bool)
        keep[bad] = False
        for k in bad:
            w = walkers[k]
            dx = free_lane_shift(tracks, keep, k, spacing)
            pl = Placement(w.placement.x + dx, w.placement.z, w.placement.heading)
            if _timeline(w):  # placed rigidly: move it further
                x, z, h = w.transform
                new = Walker(k, moved(w.motion, dx, 0.0, 0.0), w.plan.shifted(dx, 0.0, 0.0),
                             pl, (x + dx, z, h), w.refinement)
            else:
                (new,) = synthesize_walkers(model, range(k, k + 1), seconds, seed,
                                            [w.plan.shifted(dx, 0.0, 0.0)], [pl], params)
            j = int(np.argmin(dist[k]))
            replaced.append({"index": k, "dx_m": round(dx, 4), "was_within_m":
                             round(float(dist[k, j]), 4), "of": j})
            walkers[k] = new
            tracks[k] = root_tracks([new.motion])[0][: tracks.shape[1]]
            keep[k] = True
    dist = pair_min_distances(root_tracks([w.motion for w in walkers]))
    return (float(dist.min()) if len(walkers) > 1 else math.inf), replaced


def _timeline(w: Walker) -> bool:
    return w.plan is not None and w.plan.name == "timeline"


def character_entry(w: Walker, figures: dict, seed: int, seconds: float,
                    iterations: int | None) -> dict:
    """The manifest entry of one character, with the command that regenerates it alone."""
    name = w.motion.name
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
