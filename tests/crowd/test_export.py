"""The crowd export end to end on a small crowd: files, round trips, validator, manifest
figures against the physical check of the written files, seeds, failure, one walker alone,
walkers kept apart (files rewritten), the preview of cut-down takes."""

from __future__ import annotations

import copy
import json
import shlex
from pathlib import Path

import numpy as np
import pytest

from torchtexture import read_bvh
from torchtexture.cli import main
from torchtexture.crowd.export import _PREVIEW_FPS, _PreviewFrames, export
from torchtexture.crowd.gltf import read_gltf_summary
from torchtexture.crowd.preview import render_preview
from torchtexture.crowd.summary import missed_summary
from torchtexture.physics import build_humanoid, check
from torchtexture.style.plan import FootPlan

N, SECONDS, ITER = 3, 2.0, 20
SMALL = dict(n=N, seconds=SECONDS, iterations=ITER, gif_seconds=1.0, progress=False)


def _export(sources, out: Path, **kw):
    """The manifest and the final walkers (with their takes, as the hook hands them over)."""
    walkers = []
    opts = SMALL | kw
    manifest = export(sources, out, hook=lambda stage, x: walkers.append(x)
                      if stage == "walker" else None, **opts)
    assert [w.index for w in walkers] == list(range(opts["n"]))
    return manifest, walkers


@pytest.fixture(scope="module")
def takes(cmu_path) -> list[Path]:
    return [cmu_path("35_01"), cmu_path("35_02")]


@pytest.fixture(scope="module")
def crowd(tmp_path_factory, takes):
    out = tmp_path_factory.mktemp("crowd") / "crowd"
    manifest, walkers = _export(takes, out)
    return out, manifest, walkers


def test_files_present(crowd) -> None:
    out, manifest, _ = crowd
    names = [f"walker_{k:03d}" for k in range(N)]
    assert sorted(p.name for p in (out / "walkers").iterdir()) == [f"{n}.bvh" for n in names]
    assert sorted(p.name for p in (out / "plans").iterdir()) == [f"{n}.plan.json"
                                                                 for n in names]
    for f in ("crowd.glb", "manifest.json", "style.pt", "preview.png", "preview.gif"):
        assert (out / f).stat().st_size > 0, f
    assert sorted(p.name for p in out.iterdir()) == sorted(  # nothing else (no spill left)
        ["walkers", "plans", "crowd.glb", "manifest.json", "style.pt", "preview.png",
         "preview.gif"])
    assert [p.name for p in out.parent.iterdir()] == ["crowd"]  # no temporary folder left
    on_disk = json.loads((out / "manifest.json").read_text())
    assert on_disk == json.loads(json.dumps(manifest))
    assert set(on_disk["versions"]) >= {"torchtexture", "torch", "mujoco"}
    assert "crowd mean of 3" in manifest["summary"] and "35_01" in manifest["summary"]
    assert manifest["min_root_distance_m"] >= 0.5


def test_bvh_round_trip_and_scene(crowd) -> None:
    out, manifest, walkers = crowd
    for w, entry in zip(walkers, manifest["characters"], strict=True):
        m = read_bvh(out / entry["bvh"])
        assert m.skeleton.same_layout(w.motion.skeleton)
        assert m.skeleton.joint_channels == w.motion.skeleton.joint_channels
        np.testing.assert_allclose(m.positions(), w.motion.positions(), atol=1e-4)
        start = m.root_positions()[0, [0, 2]]
        assert np.hypot(*(start - [entry["placement"]["x"], entry["placement"]["z"]])) < 0.6


def test_placed_apart(crowd) -> None:
    _, manifest, walkers = crowd
    xs = sorted(e["placement"]["x"] for e in manifest["characters"])
    assert min(np.diff(xs)) >= 1.5 - 1e-9 or len({round(x, 6) for x in xs}) < N
    roots = np.stack([w.motion.root_positions()[:, [0, 2]] for w in walkers])
    d = np.linalg.norm(roots[:, None] - roots[None], axis=-1).min(axis=-1)
    d[np.eye(N, dtype=bool)] = np.inf
    assert d.min() == pytest.approx(manifest["min_root_distance_m"], abs=1e-6)


def test_gltf_valid_with_counts(crowd, gltf_validator) -> None:
    out, manifest, walkers = crowd
    s = read_gltf_summary(out / "crowd.glb")
    J = walkers[0].motion.skeleton.num_joints
    assert s["skins"] == N and s["nodes"] == N * (J + 2) + 1 and s["animations"] == 1
    assert s["characters"] == [e["name"] for e in manifest["characters"]]
    T = walkers[0].motion.num_frames
    assert s["time_range"][0] == 0.0
    assert s["time_range"][1] == pytest.approx((T - 1) / manifest["fps"], abs=1e-5)
    issues = gltf_validator(out / "crowd.glb")
    assert issues["numErrors"] == 0, issues["messages"]


def _assert_figures_are_the_check(out, entry: dict, m, hum) -> None:
    """A manifest entry's figures are ``physics.check`` of its written BVH and plan."""
    got = check(m, plan=FootPlan.from_json(out / entry["plan_file"]).check_steps(),
                humanoid=hum)
    for key, want in entry["check"].items():
        tol = 0.01 if key == "skate_ratio" else 0.05
        assert got[key] == pytest.approx(want, abs=tol), (entry["name"], key)


def test_manifest_figures_are_the_check_of_the_files(crowd) -> None:
    out, manifest, _ = crowd
    hum = None
    for e in manifest["characters"]:
        m = read_bvh(out / e["bvh"])
        hum = hum or build_humanoid(m.skeleton)
        _assert_figures_are_the_check(out, e, m, hum)
    worst = manifest["crowd"]["worst"]
    assert worst["skate_mm"] == max(e["check"]["skate_mm"] for e in manifest["characters"])


def test_missed_footfalls_are_said(crowd) -> None:
    """The crowd command names every walker whose refinement missed footfalls, with how many
    and the worst error, as the manifest has them; nothing when none missed."""
    _, manifest, _ = crowd
    m = copy.deepcopy(manifest)
    for c in m["characters"]:
        c["refinement"]["missed"] = []
    assert missed_summary(m) == ""
    m["characters"][1]["refinement"]["missed"] = [
        {"footfall": 4, "foot": "left", "frames": [31, 82], "max_mm": 314.2},
        {"footfall": 5, "foot": "right", "frames": [82, 161], "max_mm": 12.5}]
    text = missed_summary(m)
    name = m["characters"][1]["name"]
    total = m["characters"][1]["refinement"]["footfalls"]
    assert text.splitlines()[0].startswith(f"1 of {N} walkers missed footfalls")
    assert f"{name}: 2 of {total} footfalls missed, worst by 314.2 mm" in text
    assert "(left 31..82, right 82..161)" in text
    assert m["characters"][0]["name"] not in text
    m["characters"][1]["refinement"]["missed"] += [
        {"footfall": k, "foot": "left", "frames": [200 + k, 210 + k], "max_mm": 6.0}
        for k in (8, 10)]
    assert "4 of" in missed_summary(m) and "right 82..161, left 208..218, …)" in missed_summary(m)
    # the real export (20 steps: some of its walkers may miss, or none): exactly the walkers
    # whose manifest entry lists a miss are named
    said = missed_summary(manifest)
    for c in manifest["characters"]:
        assert (f"{c['name']}:" in said) == bool(c["refinement"]["missed"])


def test_same_seed_same_files_other_seed_differs(crowd, tmp_path) -> None:
    out, _, _ = crowd
    again, _ = _export(out / "style.pt", tmp_path / "again")
    other, _ = _export(out / "style.pt", tmp_path / "other", seed=1)
    for f in ["crowd.glb", *[f"walkers/walker_{k:03d}.bvh" for k in range(N)],
              *[f"plans/walker_{k:03d}.plan.json" for k in range(N)]]:
        assert (tmp_path / "again" / f).read_bytes() == (out / f).read_bytes(), f
    for k in range(N):
        f = f"walkers/walker_{k:03d}.bvh"
        assert (tmp_path / "other" / f).read_bytes() != (out / f).read_bytes(), f
    assert again["characters"][1]["check"] == json.loads(
        (out / "manifest.json").read_text())["characters"][1]["check"]


def test_interrupted_export_leaves_nothing(crowd, tmp_path) -> None:
    out, _, _ = crowd

    def boom(stage, payload):
        if stage == "written" and payload.name == "walker_001.bvh":
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        export(out / "style.pt", tmp_path / "c", n=2, seconds=1.0, iterations=5,
               progress=False, preview=False, hook=boom)
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "keep.txt").write_text("old")
    with pytest.raises(KeyboardInterrupt):  # a forced export that fails keeps the old folder
        export(out / "style.pt", tmp_path / "c", n=2, seconds=1.0, iterations=5,
               progress=False, preview=False, hook=boom, force=True)
    assert [p.name for p in tmp_path.iterdir()] == ["c"]
    assert [p.name for p in (tmp_path / "c").iterdir()] == ["keep.txt"]


@pytest.fixture(scope="module", params=["straight", "timeline"])
def crowded(request, tmp_path_factory, crowd):
    """Three walkers 0.5 m apart in batches of two: keep_apart re-places some (re-synthesised
    on straight plans, moved rigidly on timelines) after their files were first written."""
    out, _, _ = crowd
    dest = tmp_path_factory.mktemp("crowded") / "crowd"
    walkers, written = [], []

    def hook(stage, x):
        (walkers if stage == "walker" else written).append(x)

    manifest = export(out / "style.pt", dest, hook=hook, **SMALL | dict(
        spacing=0.5, batch=2, plan=request.param, preview=False))
    return dest, manifest, walkers, [Path(p).name for p in written]


def test_kept_apart_walkers_replaced_files_and_figures(crowded) -> None:
    out, manifest, walkers, written = crowded
    moved = sorted(r["index"] for r in manifest["replaced"])
    assert moved, "the test needs a crowd that keep_apart re-places"
    for k in range(N):  # written once, and again for every re-placement
        again = sum(r["index"] == k for r in manifest["replaced"])
        assert written.count(f"walker_{k:03d}.bvh") == 1 + again
    hum = None
    for w, e in zip(walkers, manifest["characters"], strict=True):
        m = read_bvh(out / e["bvh"])  # the final take, not the first one written
        np.testing.assert_allclose(m.positions(), w.motion.positions(), atol=1e-4)
        assert (out / e["plan_file"]).read_text() == w.plan.to_json()
        assert e["placement"] == w.placement.to_dict()
        hum = hum or build_humanoid(m.skeleton)
        _assert_figures_are_the_check(out, e, m, hum)
    assert all(r["dx_m"] > 0 for r in manifest["replaced"])  # to a free lane on +X
    roots = np.stack([read_bvh(out / e["bvh"]).root_positions()[:, [0, 2]]
                      for e in manifest["characters"]])
    d = np.linalg.norm(roots[:, None] - roots[None], axis=-1).min(axis=-1)
    d[np.eye(N, dtype=bool)] = np.inf
    assert d.min() >= 0.5 - 1e-3
    assert d.min() == pytest.approx(manifest["min_root_distance_m"], abs=1e-3)
    assert sorted(p.name for p in out.iterdir()) == [
        "crowd.glb", "manifest.json", "plans", "style.pt", "walkers"]


def test_preview_of_cut_takes_is_the_preview_of_the_takes(crowd, tmp_path) -> None:
    """The export hands render_preview each walker cut down to the frames it draws
    (_PreviewFrames): the same PNG and GIF, byte for byte, as from the whole takes. Fails
    when preview.py picks other instants or frames than _PreviewFrames assumes."""
    _, _, walkers = crowd
    takes = [w.motion for w in walkers] + [walkers[0].motion.slice(0, 47)]  # odd, shortest
    seconds, fps = 1.0, _PREVIEW_FPS
    frames = _PreviewFrames([m.duration for m in takes], seconds, fps)
    cut = [frames.take(m) for m in takes]
    assert all(c.num_frames < m.num_frames for c, m in zip(cut, takes, strict=True))
    assert [c.duration for c in cut] == [m.duration for m in takes]
    render_preview(takes, tmp_path / "a.png", tmp_path / "a.gif", seconds=seconds, fps=fps)
    render_preview(cut, tmp_path / "b.png", tmp_path / "b.gif", seconds=seconds, fps=fps)
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    assert (tmp_path / "a.gif").read_bytes() == (tmp_path / "b.gif").read_bytes()


def test_walker_regenerated_alone(crowd, tmp_path, monkeypatch) -> None:
    """The manifest's command, run as printed, gives walker k again: walker k does not depend
    on n or the batch (its random stream is (seed, k))."""
    out, manifest, _ = crowd
    entry = manifest["characters"][2]
    argv = shlex.split(entry["regenerate"])
    assert argv[:2] == ["torchtexture", "sample"]
    argv[argv.index("-o") + 1] = str(tmp_path / "again")
    monkeypatch.chdir(out)
    assert main(argv[1:]) == 0
    (alone,) = (tmp_path / "again").glob("*.bvh")
    a, b = read_bvh(alone).positions(), read_bvh(out / entry["bvh"]).positions()
    np.testing.assert_allclose(a, b, atol=1e-4)


def test_bad_input_fails_before_any_work(crowd, takes, tmp_path, cmu_path, capsys) -> None:
    out, _, _ = crowd
    style = str(out / "style.pt")
    target = str(tmp_path / "x")
    cases = [
        ([str(takes[0]), str(cmu_path("131_01"))], "different skeletons"),
        ([style, "-n", "0"], "at least 1 character"),
        ([style, "--layout", "hex"], "unknown layout"),
        ([style, "--plan", "zigzag"], "unknown plan"),
        ([style, "--spacing", "0.3"], "too small"),
        ([style, "-n", "50", "--area", "3"], "spacing too small for 50"),
        ([style, "-o", str(out)], "not empty"),
        ([style, "-o", str(out / "manifest.json" / "sub")], "cannot write"),
    ]
    for args, message in cases:
        argv = ["crowd", *args] + ([] if "-o" in args else ["-o", target])
        assert main(argv) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], (args, err)
    assert not (tmp_path / "x").exists()


def test_bench_export_runs() -> None:
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, str(root / "eval" / "bench.py"), "--export", "2",
                          "--export-only", "--seconds", "1", "--iterations", "5"], cwd=root,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "| 2 |" in out.stdout and "peak RSS" in out.stdout
