"""Time and memory of ``info`` and ``fit`` on a take of 100,000 frames (issue 10).

The take is CMU 35_01 (reference frame dropped) looped and joined end to end — its root path
carried on — until it has ``--frames`` frames at 120 Hz (about 14 minutes), written as BVH,
then read back, summarised (:func:`summarize`, what ``torchtexture info`` prints) and fitted
(``StyleModel().fit``). Prints wall time and the peak of traced Python/numpy memory of each
step (tracemalloc; torch's own allocations are not traced) and the process's peak RSS.

    python eval/hostile_inputs.py [--frames 100000] [--out out/hostile]
"""

from __future__ import annotations

import argparse
import resource
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

from torchtexture import StyleModel, read_bvh, write_bvh
from torchtexture.analysis.info import summarize
from torchtexture.data import cmu_take


def long_take(frames: int):
    """35_01 looped to ``frames`` frames, the root's horizontal path carried on per loop."""
    walk = read_bvh(cmu_take("35_01")).drop_first_frame()
    ch = walk.channels
    step = ch[-1, [0, 2]] - ch[0, [0, 2]]
    loops = -(-frames // len(ch))
    out = np.concatenate([ch] * loops)[:frames].copy()
    k = np.repeat(np.arange(loops), len(ch))[:frames]
    out[:, [0, 2]] += k[:, None] * step
    return walk.with_channels(out, name=f"35_01_x{loops}")


def measure(what: str, fn: Callable[[], object]) -> object:
    tracemalloc.start()
    t0 = time.perf_counter()
    result = fn()
    secs = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    print(f"{what:<28} {secs:8.2f} s   peak traced {peak / 2**20:8.1f} MB")
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--out", default="out/hostile")
    args = ap.parse_args()
    path = Path(args.out) / "long_take.bvh"
    take = long_take(args.frames)
    write_bvh(take, path)
    print(f"{path}: {take.num_frames} frames at {take.fps:.4g} fps ({take.duration / 60:.1f} "
          f"min), {path.stat().st_size / 2**20:.1f} MB")
    m = measure("read_bvh", lambda: read_bvh(path))
    s = measure("info (summarize)", lambda: summarize(m))
    print(f"  steps left {s['steps']['left']}, right {s['steps']['right']}; cadence "
          f"{s['cadence_steps_per_min']:.0f} steps/min")
    model = measure("fit (StyleModel().fit)", lambda: StyleModel().fit([m]))
    print(f"  {model!r}"[:160])
    measure("sample 1 × 10 s", lambda: model.sample(1, seconds=10))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS of the process: {rss:.0f} MB")


if __name__ == "__main__":
    main()
