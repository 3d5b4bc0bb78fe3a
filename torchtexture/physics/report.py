"""Report tables and plots of the physical checks: the foot check and the dynamic check.

Tables are markdown (first column left-aligned, the others right-aligned), one row per take
and optionally a row of means over samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .._files import atomic_write
from .checks import CheckParams, PhysicsReport
from .dynamics import TrackingParams, track_motions
from .humanoid import SIDES

CHECK_COLUMNS = (("frames", "frames", "{:d}"), ("floor_m", "floor mm", "{:+.1f}"),
                 ("skate_ratio", "skate ratio", "{:.3f}"), ("penetrate_mm", "penetrate mm",
                                                           "{:.2f}"),
                 ("float_mm", "float mm", "{:.2f}"), ("skate_mm", "skate mm", "{:.2f}"),
                 ("phys_err_mm", "phys-err mm", "{:.2f}"),
                 ("max_penetration_mm", "max pen mm", "{:.1f}"),
                 ("replay_fps", "replay frames/s", "{:,.0f}"))


def mean_row(rows: Sequence[dict], name: str, columns: Sequence[tuple] = CHECK_COLUMNS
             ) -> dict:
    """Row of means of the table's figures over ``rows`` (``frames`` summed; a boolean
    column such as ``fell`` becomes the fraction that is true)."""
    out: dict = {"name": name}
    for key, _, _ in columns:
        vals = [float(r[key]) for r in rows]
        out[key] = int(sum(vals)) if key == "frames" else float(np.mean(vals))
    return out


def markdown_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A markdown table: first column left-aligned, the others right-aligned."""
    lines = ["| " + " | ".join(head) + " |",
             "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    return "\n".join(lines)


def format_table(rows: Sequence[dict]) -> str:
    """Markdown table of report dicts (``floor_m`` shown in mm)."""
    body = []
    for r in rows:
        cells = [str(r["name"])]
        for key, _, fmt in CHECK_COLUMNS:
            v = r[key] * 1e3 if key == "floor_m" else r[key]
            cells.append(fmt.format(int(v)) if key == "frames" else fmt.format(v))
        body.append(cells)
    return markdown_table(["take"] + [h for _, h, _ in CHECK_COLUMNS], body)


def plot_report(report: PhysicsReport, path: str | Path, params: CheckParams | None = None
                ) -> Path:
    """Foot height and speed over time, contacts shaded and skating marked, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prm = params or CheckParams()
    s = report.series
    fig, axes = plt.subplots(2, 2, figsize=(12, 5.5), sharex=True)
    for col, side in enumerate(SIDES):
        t_pair = s.time[:-1] + 0.5 / report.fps
        for ax, y, label in ((axes[0, col], 1e2 * s.height[side], "lowest foot point (cm)"),
                             (axes[1, col], s.speed[side], "horizontal speed (m/s)")):
            ax.plot(s.time if y.shape[0] == s.time.shape[0] else t_pair, y, lw=1, color="k")
            lo, hi = ax.get_ylim()
            ax.fill_between(t_pair, lo, hi, where=s.contact[side], color="tab:blue", alpha=0.15,
                            lw=0, label="contact (< 5 cm)")
            ax.fill_between(t_pair, lo, hi, where=s.skating[side], color="tab:red", alpha=0.35,
                            lw=0, label="skating")
            ax.set_ylim(lo, hi)
            ax.set_ylabel(label)
        axes[0, col].axhline(1e2 * prm.contact_height, color="tab:blue", ls=":", lw=1)
        axes[0, col].axhline(0.0, color="0.4", lw=1)
        axes[1, col].axhline(prm.skate_speed, color="tab:red", ls=":", lw=1)
        axes[0, col].set_title(f"{report.name}: {side} foot, skate ratio "
                               f"{report.feet[side].skate_ratio:.3f}")
        axes[1, col].set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fmt = path.suffix[1:] or "png"
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=100, format=fmt))
    plt.close(fig)
    return path


DYNAMIC_TITLE = "Dynamic check (PD tracking; a separate figure, not part of Phys-Err)"
DYNAMIC_COLUMNS = (("seconds", "seconds", "{:.2f}"), ("upright_s", "upright s", "{:.2f}"),
                 ("upright_fraction", "upright %", "{:.0%}"), ("fell", "fell", None),
                 ("joint_error_deg", "joint err deg", "{:.2f}"),
                 ("root_error_m", "root err m", "{:.3f}"),
                 ("root_tilt_deg", "root tilt deg", "{:.1f}"),
                 ("helper_force_n", "helper N", "{:.0f}"),
                 ("realtime", "x real time", "{:.1f}"))


def dynamic_mean_row(rows: Sequence[dict], name: str) -> dict:
    """Row of means over dynamic-check rows (``fell`` becomes the fraction that fell)."""
    out = mean_row(rows, name, DYNAMIC_COLUMNS)
    out["helper"] = bool(rows[0]["helper"]) if rows else False
    return out


def format_dynamic_table(rows: Sequence[dict]) -> str:
    """Markdown table of :meth:`TrackingResult.to_dict` rows (or :func:`dynamic_mean_row` rows)."""
    cols = [c for c in DYNAMIC_COLUMNS if c[0] != "helper_force_n"
            or any(r.get("helper") for r in rows)]
    body = []
    for r in rows:
        cells = [str(r["name"])]
        for key, _, fmt in cols:
            v = r[key]
            if key == "fell":
                cells.append(("yes" if v else "no") if isinstance(v, bool) else f"{v:.0%}")
            else:
                cells.append(fmt.format(v))
        body.append(cells)
    return markdown_table(["take"] + [h for _, h, _ in cols], body)


def dynamic_section(motions: Sequence, floors: Sequence[float],
                    samples: Sequence = (), sample_floors: Sequence[float] = (),
                    params: TrackingParams | None = None) -> tuple[dict, str]:
    """The ``--dynamic`` part of ``torchtexture check``: JSON payload and printed text.

    One row per take, then (with samples) one row of means over the samples.
    """
    prm = params or TrackingParams()
    rows = [r.to_dict() for r in track_motions(motions, floors, prm)]
    sample_rows = [r.to_dict() for r in track_motions(samples, sample_floors, prm)]
    mean = f"samples (raw, mean of {len(sample_rows)})"
    table_rows = rows + ([dynamic_mean_row(sample_rows, mean)] if sample_rows else [])
    root = "pushed towards the reference by the helper force" if prm.helper else "unactuated"
    note = (f"note: stable PD on every ball joint (kp = {prm.stiffness:g} m g h), free root "
            f"{root}; down when the root or the head is below {prm.fall_fraction:.0%} of its "
            f"reference height; MuJoCo timestep "
            f"{table_rows[0]['timestep'] * 1e3:g} ms" if table_rows else "note: nothing tracked")
    text = "\n".join([DYNAMIC_TITLE, "", format_dynamic_table(table_rows), note])
    payload = {"title": DYNAMIC_TITLE, "params": asdict(prm), "rows": table_rows,
               "samples": sample_rows}
    return payload, text
