"""Sampling benchmark: prints wall time, output frames per second and peak memory.

    python eval/bench.py [--style 35] [--crowd 100] [--seconds 10]
    python eval/bench.py --export 10 100 [1000] --export-only   # the crowd export, end to end

Measures, in one run on this machine's CPU threads:
  * one character × 10 s at 30 fps with the batched sampler;
  * a crowd of 100 characters × 10 s;
  * the straightforward loop — one character, one DOF, one band at a time, the same kernel
    tables and the same exact draws — and the batched sampler's speed-up over it. The batched
    times are ``StyleModel.sample_tables``'s, so they include the band-limiting of the draws
    (``band_reach``); the loop's are the draws alone.
Targets (issue): one 10-s walk under 1 s; 100 × 10 s under 10 s; memory under 2 GB.

``--export N …``: ``torchtexture.crowd.export`` of N walkers × ``--seconds`` (takes fitted on
the fly, straight plans in a grid, refined, checked, written to a temporary folder), each N in
a fresh process so its peak RSS is its own; a table of seconds per stage (fit, sample+refine,
check, write BVH + glTF, preview), seconds per character and peak RSS.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from torchtexture import StyleModel, read_bvh
from torchtexture.analysis.phases import phase_progress
from torchtexture.data import cmu_take
from torchtexture.style.sampler import SamplerTables

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe  # noqa: E402  (a script beside this one, not a package)

TAKES = {"35": ("35_01", "35_02"), "131": ("131_01", "131_02")}


def peak_rss_mb() -> float:
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024 if sys.platform != "darwin" else kb / 2**20


def sample_loop(tables: SamplerTables, phases: np.ndarray, seed: int = 0) -> np.ndarray:
    """The same sampling, one character, one DOF and one band at a time (the reference).

    Args:
        phases: ``(T,)`` phase labels of one character.

    Returns:
        ``(K, T, D)`` band values.
    """
    rng = np.random.default_rng(seed)
    K, N = tables.bands, tables.order
    T = len(phases)
    slot = {int(lab): i for i, lab in enumerate(tables.phase_labels)}
    prog = phase_progress(phases)
    hist = np.zeros((K, T, tables.num_dofs))

    def np_(xs):
        return [x.double().numpy() for x in xs]

    levels = [(lt.level.dofs.numpy(), lt.level.parents.numpy(), lt.whiten_t.double().numpy(),
               lt.beta.double().numpy(), lt.sd.double().numpy(),
               (np_(lt.start_data_w), np_(lt.start_bias), np_(lt.start_offset)),
               (np_(lt.data_w), np_(lt.bias), np_(lt.offset))) for lt in tables.levels]
    for t in range(T):
        p = slot[int(phases[t])]
        n_av = min(t, N)
        for dofs, par, whiten_t, beta, sd, first, rest in levels:
            S = len(dofs)
            for s, d in enumerate(dofs):
                for k in range(K):
                    g = k * S + s
                    c = np.zeros(whiten_t.shape[-1])
                    for n in range(n_av):
                        c[n] = hist[k, t - 1 - n, d]
                    for i, pd in enumerate(par[s]):
                        if pd >= 0:
                            c[N + i] = hist[k, t, pd]
                    if tables.progress:
                        c[-1] = prog[t]
                    c_w = c @ whiten_t[n_av, g]
                    if t == 0:
                        data, bias, offset = (x[p][g] for x in first)
                    else:
                        data, bias, offset = (x[p][n_av, g] for x in rest)
                    log_w = c_w @ data + bias
                    w = np.exp(np.maximum(log_w - log_w.max(), -80.0))
                    i = min(int(np.searchsorted(np.cumsum(w), rng.random() * w.sum(),
                                                side="right")), len(w) - 1)
                    hist[k, t, d] = (offset[i] + c @ beta[n_av, g]
                                     + sd[n_av, g] * rng.standard_normal())
    return hist


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def export_one(style: str, n: int, seconds: float, iterations: int | None, batch: int) -> dict:
    """One crowd export in this process: seconds per stage and peak RSS."""
    from torchtexture.crowd.export import export

    stages: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        export([cmu_take(t) for t in TAKES[style]], f"{tmp}/crowd", n=n, seconds=seconds,
               iterations=iterations, batch=batch, progress=False, timings=stages)
        total = time.perf_counter() - t0
    return {"n": n, "stages": stages, "total": total, "peak_rss_mb": peak_rss_mb()}


def export_bench(args: argparse.Namespace) -> None:
    """The crowd export for each N of ``--export``, in a fresh process each."""
    rows = []
    for n in args.export:
        cmd = [sys.executable, __file__, "--export-one", str(n), "--style", args.style,
               "--seconds", str(args.seconds), "--batch", str(args.batch)]
        if args.iterations is not None:
            cmd += ["--iterations", str(args.iterations)]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    names = ("fit", "sample+refine", "check", "write", "preview")
    print(f"crowd export, {args.seconds:g} s walkers, batch {args.batch}, refinement "
          f"{args.iterations or 'default'} iterations; {describe()}:\n")
    print("| characters | " + " | ".join(f"{s} s" for s in names)
          + " | total s | s per character | peak RSS (MB) |")
    print("|---:|" + "---:|" * (len(names) + 3))
    for r in rows:
        st = r["stages"]
        print(f"| {r['n']} | " + " | ".join(f"{st.get(s, 0.0):.2f}" for s in names)
              + f" | {r['total']:.1f} | {r['total'] / r['n']:.3f} | {r['peak_rss_mb']:,.0f} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--style", choices=sorted(TAKES), default="35")
    p.add_argument("--crowd", type=int, default=100)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--skip-loop", action="store_true", help="skip the slow reference loop")
    p.add_argument("--export", type=int, nargs="+", default=None,
                   help="also time the crowd export for these crowd sizes (e.g. 10 100 1000)")
    p.add_argument("--export-only", action="store_true", help="only the crowd export")
    p.add_argument("--iterations", type=int, default=None,
                   help="refinement iterations of the crowd export (default: the default)")
    p.add_argument("--batch", type=int, default=100, help="crowd export batch (default 100)")
    p.add_argument("--export-one", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.export_one is not None:
        print(json.dumps(export_one(args.style, args.export_one, args.seconds, args.iterations,
                                    args.batch)))
        return 0
    if args.export and args.export_only:
        export_bench(args)
        return 0
    takes = [read_bvh(cmu_take(n)) for n in TAKES[args.style]]
    model, fit_s = timed(lambda: StyleModel().fit(takes))
    frames = int(round(args.seconds * model.fps))
    print(f"{describe()}; model: {model}")
    print(f"fit: {fit_s:.2f} s\n")
    model.sample_tables(1, frames=10, seed=0)  # warm-up (allocator, kernels)
    rows = []
    (_, _), one_s = timed(lambda: model.sample_tables(1, frames=frames, seed=0))
    rows.append(("batched, 1 character", 1, one_s, peak_rss_mb()))
    (_, _), crowd_s = timed(lambda: model.sample_tables(args.crowd, frames=frames, seed=0))
    rows.append((f"batched, {args.crowd} characters", args.crowd, crowd_s, peak_rss_mb()))
    loop_s = math.nan
    if not args.skip_loop:
        phases = model.phase_model_.sample(1, frames, torch.Generator().manual_seed(0))[0]
        (_, loop_s) = timed(lambda: sample_loop(model.tables_, phases.numpy()))
        rows.append(("loop (1 character, 1 DOF, 1 band at a time)", 1, loop_s, peak_rss_mb()))
    print(f"| sampler | characters × {args.seconds:g} s | wall time (s) | output frames/s |"
          " peak RSS (MB) |")
    print("|---|---:|---:|---:|---:|")
    for name, n, secs, mem in rows:
        print(f"| {name} | {n} | {secs:.3f} | {n * frames / secs:,.0f} | {mem:,.0f} |")
    if not args.skip_loop:
        print(f"\nspeed-up of the batched sampler over the loop: {loop_s / one_s:.1f}× for one "
              f"character, {loop_s * args.crowd / crowd_s:.0f}× per character in the crowd")
    ok1, ok2 = one_s < 1.0, crowd_s < 10.0
    print(f"targets: 1 × {args.seconds:g} s under 1 s: {'yes' if ok1 else 'NO'}; "
          f"{args.crowd} × {args.seconds:g} s under 10 s: {'yes' if ok2 else 'NO'}; "
          f"peak memory under 2 GB: {'yes' if peak_rss_mb() < 2048 else 'NO'}")
    if args.export:
        print()
        export_bench(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
