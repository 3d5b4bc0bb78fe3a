"""Do the feet hold on other seeds? Refined walks of several sampling seeds, feet only.

    python eval/seed_report.py OUT [--seeds 0,1,2] [--n 20] [--seconds 10]
        [--styles normal,funky] [--plans timeline]

``eval/refine_report.py`` measures everything on one sampling seed; a walker whose footfall
lands where no step reaches shows up on some seeds only. For each style, seed and plan this
draws ``n`` refined characters exactly as the refine report does (``refine_report.synthesize``,
the library's default ``RefineParams``, the same plan seeds), checks them in MuJoCo and prints
one row: footfalls missed (beyond the 5-mm tolerance) of all, the worst footfall, mean skate,
the worst character's max penetration, mean float, characters converged, main-loop steps;
then, per style and plan, the same over all seeds. Writes ``seed_report.md`` and
``seed_report.json`` to OUT (after every row, so a cut run keeps what it measured).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from torchtexture import StyleModel, read_bvh
from torchtexture.data import cmu_take
from torchtexture.physics import build_humanoid

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe  # noqa: E402
from refine_report import (  # noqa: E402  (not a package)
    PLANS,
    STYLES,
    check_rows,
    choices,
    refine_params,
    summarise,
    synthesize,
)

HEAD = ("| style | plan | seed | missed / footfalls | worst footfall mm | skate mm | "
        "max pen mm (worst) | float mm | converged | steps (mean) |")


def seed_row(model: StyleModel, hum, kind: str, n: int, seconds: float, seed: int) -> dict:
    """The feet of ``n`` refined characters of one seed and plan kind."""
    t0 = time.perf_counter()
    syn, _ = synthesize(model, kind, n, seconds, refine_params(None), seed)
    res = syn.refinement
    s = summarise(check_rows(syn.motions, syn.plans, hum), res.footfalls)
    missed = [{"character": b, "footfall": f.index, "foot": f.foot, "start": f.start,
               "max_mm": f.max_mm} for b, ff in enumerate(res.footfalls) for f in ff if f.missed]
    return {"seed": seed, "plan": kind, "footfalls": s["mean"]["footfalls"],
            "missed": s["mean"]["missed_footfalls"], "missed_list": missed,
            "worst_mm": s["worst"]["planted_max_mm"], "skate_mm": s["mean"]["skate_mm"],
            "max_penetration_mm": s["worst"]["max_penetration_mm"],
            "float_mm": s["mean"]["float_mm"], "converged": int(np.sum(res.converged)), "n": n,
            "steps": float(np.mean(res.iterations)), "wall_s": time.perf_counter() - t0}


def line(style: str, r: dict, seed: str | None = None) -> str:
    return (f"| {style} | {r['plan']} | {r['seed'] if seed is None else seed} | "
            f"{r['missed']} / {r['footfalls']} | {r['worst_mm']:.1f} | {r['skate_mm']:.2f} | "
            f"{r['max_penetration_mm']:.1f} | {r['float_mm']:.2f} | {r['converged']}/{r['n']} | "
            f"{r['steps']:.0f} |")


def pooled(rows: list[dict]) -> dict:
    """One style and plan over all its seeds: sums, worst and means."""
    return {"plan": rows[0]["plan"], "footfalls": sum(r["footfalls"] for r in rows),
            "missed": sum(r["missed"] for r in rows),
            "worst_mm": max(r["worst_mm"] for r in rows),
            "skate_mm": float(np.mean([r["skate_mm"] for r in rows])),
            "max_penetration_mm": max(r["max_penetration_mm"] for r in rows),
            "float_mm": float(np.mean([r["float_mm"] for r in rows])),
            "converged": sum(r["converged"] for r in rows), "n": sum(r["n"] for r in rows),
            "steps": float(np.mean([r["steps"] for r in rows]))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="?", default="out/seed_report")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--styles", default="normal,funky")
    p.add_argument("--plans", default="timeline")
    args = p.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        p.error(f"--seeds: comma-separated integers, got {args.seeds!r}")
    styles = choices(p, args.styles, STYLES, "style")
    plans = choices(p, args.plans, PLANS, "plan")
    if not seeds or args.n < 1:
        p.error("give at least one seed and --n ≥ 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    report = {"settings": {"seeds": seeds, "n": args.n, "seconds": args.seconds,
                           "styles": styles, "plans": plans}, "machine": describe(),
              "rows": {}}
    lines = [f"Feet over sampling seeds: {args.n} characters per style, plan and seed "
             f"({args.seconds:g} s; straight and in-place plans 12 steps, as in the refine "
             f"report); {describe()}.\n", HEAD, "|---|---|" + "---:|" * 8]

    def save() -> None:
        report["wall_s"] = time.perf_counter() - t_all
        (out / "seed_report.md").write_text("\n".join(lines) + "\n")
        (out / "seed_report.json").write_text(json.dumps(report, indent=1, default=float))

    for key in styles:
        name, takes = STYLES[key]
        model = StyleModel().fit([read_bvh(cmu_take(t)) for t in takes])
        hum = build_humanoid(model.spec_.skeleton)
        for kind in plans:
            rows = report["rows"].setdefault(f"{key}/{kind}", [])
            for seed in seeds:
                rows.append(seed_row(model, hum, kind, args.n, args.seconds, seed))
                lines.append(line(name, rows[-1]))
                print(lines[-1], flush=True)
                save()
            if len(rows) > 1:
                lines.append(line(name, pooled(rows), seed="**all**"))
                print(lines[-1], flush=True)
    save()
    print(f"\nwrote {out / 'seed_report.md'} and .json (wall {report['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
