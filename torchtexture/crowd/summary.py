"""The crowd's figures: means and worsts over characters, the summary table, versions."""

from __future__ import annotations

from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version

import numpy as np

from ..physics.report import markdown_table

# physical-check figures kept per character (physics.check keys), and how the table shows them
FIGURES = ("skate_ratio", "penetrate_mm", "float_mm", "skate_mm", "phys_err_mm",
           "max_penetration_mm", "plan_error_mm", "plan_slide_mm")
COLUMNS = (("frames", "frames", "{:d}"), ("skate_ratio", "skate ratio", "{:.3f}"),
           ("penetrate_mm", "penetrate mm", "{:.2f}"), ("float_mm", "float mm", "{:.2f}"),
           ("skate_mm", "skate mm", "{:.2f}"), ("phys_err_mm", "phys-err mm", "{:.2f}"),
           ("max_penetration_mm", "max pen mm", "{:.1f}"),
           ("plan_error_mm", "planted-foot err mm", "{:.2f}"),
           ("plan_slide_mm", "planted-foot slide mm", "{:.2f}"))


def crowd_stats(figures: Sequence[dict]) -> dict:
    """``{"mean": {...}, "worst": {...}, "worst_index": {...}}`` over characters' figures
    (worst = largest; ``frames`` summed in the mean)."""
    keys = [k for k in FIGURES if all(k in f for f in figures)]
    vals = {k: np.array([f[k] for f in figures], dtype=np.float64) for k in keys}
    mean = {k: float(v.mean()) for k, v in vals.items()}
    mean["frames"] = int(sum(f["frames"] for f in figures))
    worst = {k: float(v.max()) for k, v in vals.items()}
    worst["frames"] = int(max(f["frames"] for f in figures))
    return {"mean": mean, "worst": worst,
            "worst_index": {k: int(v.argmax()) for k, v in vals.items()}}


def summary_table(manifest: dict) -> str:
    """Markdown table: every source take's figures, then the crowd's mean and worst."""
    n = manifest["n"]
    rows = [(f"{s['name']} (source, {manifest['fps']:g} fps)", s)
            for s in manifest["source_takes"]]
    rows += [(f"crowd mean of {n}", manifest["crowd"]["mean"]),
             (f"crowd worst of {n}", manifest["crowd"]["worst"])]
    body = []
    for name, r in rows:
        cells = [name]
        for key, _, fmt in COLUMNS:
            v = r.get(key)
            cells.append("–" if v is None else fmt.format(int(v) if key == "frames" else v))
        body.append(cells)
    return markdown_table(["take"] + [h for _, h, _ in COLUMNS], body)


def missed_summary(manifest: dict) -> str:
    """A header, then one line per character whose refinement missed footfalls (how many,
    the worst error, the frames of the first three), or ``""`` when every footfall was met."""
    lines = []
    for c in manifest["characters"]:
        missed = c["refinement"]["missed"]
        if missed:
            worst = max(f["max_mm"] for f in missed)
            where = ", ".join(f"{f['foot']} {f['frames'][0]}..{f['frames'][1]}"
                              for f in missed[:3]) + (", …" if len(missed) > 3 else "")
            lines.append(f"{c['name']}: {len(missed)} of {c['refinement']['footfalls']} "
                         f"footfalls missed, worst by {worst:.1f} mm ({where})")
    if not lines:
        return ""
    return (f"{len(lines)} of {manifest['n']} walkers missed footfalls (listed per character "
            "in manifest.json; more --iterations or another --seed may meet them):\n"
            + "\n".join(lines))


def versions() -> dict:
    """Versions of torchtexture, torch and mujoco (and numpy)."""
    out = {}
    for pkg in ("torchtexture", "torch", "mujoco", "numpy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out
