"""The eval scripts behind the README's numbers still run (small settings, real data)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run(script: str, *args: str) -> str:
    out = subprocess.run([sys.executable, str(ROOT / "eval" / script), *args], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_style_report(tmp_path):
    text = run("style_report.py", str(tmp_path), "--samples", "2", "--seconds", "3")
    assert "### normal walk" in text and "### funky walk" in text and "Not a copy" in text
    report = json.loads((tmp_path / "style_report.json").read_text())
    assert [r["style"] for r in report] == ["normal walk", "funky walk"]
    assert (tmp_path / "figure4_samples.png").stat().st_size > 10_000


def test_bench():
    text = run("bench.py", "--crowd", "3", "--seconds", "1", "--skip-loop")
    assert "batched, 3 characters" in text and "targets:" in text


def test_kernel_variants():
    text = run("kernel_variants.py", "--samples", "1", "--seconds", "2")
    assert text.count("\n| ") >= 5 and "real take 35_01" in text


@pytest.mark.parametrize("script, args, made", [
    ("figures.py", [], ["fig2_hip_phases.png", "fig3_hip_bands.png", "fig4_knee_vs_hip.png"]),
    ("footskate.py", ["--no-plots", "--out"], ["footskate.json"]),
])
def test_figures_and_footskate(script, args, made, tmp_path, cmu_path):
    argv = [str(tmp_path)] if script == "figures.py" else [str(cmu_path("35_01")), *args,
                                                           str(tmp_path)]
    run(script, *argv)
    for name in made:
        assert (tmp_path / name).is_file()


def test_refine_report(tmp_path):
    text = run("refine_report.py", str(tmp_path), "--n", "1", "--seconds", "2",
               "--iterations", "20", "--styles", "normal", "--plans", "timeline",
               "--skip-dynamic", "--skip-speed", "--skip-heldout")
    assert "### normal walk" in text and "timeline: refined (worst character)" in text
    assert "- targets, timeline" in text and "Style kept" in text and "Pelvis height" in text
    report = json.loads((tmp_path / "refine_report.json").read_text())
    plan = report["styles"]["normal"]["plans"]["timeline"]
    assert plan["refined"]["mean"]["footfalls"] > 0 and plan["history"]
    assert (tmp_path / "refine_report.md").read_text().startswith("### normal walk")
    for name in ("feet_normal.png", "pin_error_normal.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_seed_report(tmp_path):
    text = run("seed_report.py", str(tmp_path), "--seeds", "0,1", "--n", "1", "--seconds", "2",
               "--styles", "normal", "--plans", "timeline")
    rows = [ln for ln in text.splitlines() if ln.startswith("| normal walk | timeline |")]
    assert [r.split("|")[3].strip() for r in rows] == ["0", "1", "**all**"]
    report = json.loads((tmp_path / "seed_report.json").read_text())
    a, b = report["rows"]["normal/timeline"]
    assert a["footfalls"] > 0 and b["footfalls"] > 0 and a["seed"] == 0 and b["seed"] == 1
    assert (tmp_path / "seed_report.md").read_text().count("\n| normal walk") == 3
