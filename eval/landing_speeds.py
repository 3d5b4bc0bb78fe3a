"""How fast a foot comes in to land and leaves after lift-off: real takes vs refined walks.

    python eval/landing_speeds.py [--takes 35_01 35_02] [-n 10] [--fixed 0.4 ...]

For every footfall (the real takes': from the contact detector, ``FootPlan.from_motion``;
the refined walks': their plans), the foot point lowest at touch-down (at lift-off) is
followed ``k`` frames back (forward), and its horizontal distance from where it lands (lifts
off) is divided by ``k`` frames' time: the mean speed over its last (first) ``k`` frames,
median over footfalls. The sole points are the MuJoCo humanoid's foot-box corners, as in
``torchtexture check``. Rows: the real takes; walks refined with the default ``RefineParams``
(tethers from the style's own landings, ``GaitStats.reach``, over 4 frames); and, per
``--fixed`` speed, the same walks refined with that fixed bound over 3 frames and no lower
bound (``landing_min=0``; 0.4 m/s was the default before), each with the check's skate ratio
(README, "Refinement").
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

import numpy as np

from torchtexture import StyleModel, read_bvh
from torchtexture.data import cmu_take
from torchtexture.physics import build_humanoid, check
from torchtexture.physics.replay import box_corners, replay
from torchtexture.style.plan import FootPlan
from torchtexture.style.refine import RefineParams

K = (1, 2, 3, 4, 5)


def approach_speeds(motions, plans, humanoid) -> tuple[dict[int, float], dict[int, float]]:
    """Median mean-speed (m/s) over the last / first ``k`` frames of every footfall's
    approach and lift-off, per ``k`` in :data:`K`."""
    before: dict[int, list[float]] = {k: [] for k in K}
    after: dict[int, list[float]] = {k: [] for k in K}
    for motion, plan in zip(motions, plans, strict=True):
        rep = replay(humanoid, motion, 0.0)
        fps = float(motion.fps)
        for f in plan.footfalls:
            g = humanoid.foot_geoms[f.foot]
            c = box_corners(rep.geom_xpos[:, g], rep.geom_xmat[:, g], humanoid.model.geom_size[g])
            T = c.shape[0]
            i0, i1 = np.argmin(c[f.start, :, 2]), np.argmin(c[f.end - 1, :, 2])
            for k in K:
                if f.start - k >= 0:
                    d = np.linalg.norm(c[f.start - k, i0, :2] - c[f.start, i0, :2])
                    before[k].append(d * fps / k)
                if f.end < T and f.end - 1 + k < T:
                    d = np.linalg.norm(c[f.end - 1 + k, i1, :2] - c[f.end - 1, i1, :2])
                    after[k].append(d * fps / k)
    med = {k: float(np.median(v)) if v else float("nan") for k, v in before.items()}
    return med, {k: float(np.median(v)) if v else float("nan") for k, v in after.items()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--takes", nargs="+", default=["35_01", "35_02"])
    p.add_argument("-n", type=int, default=10, help="refined walks per row (10 s each)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fixed", type=float, nargs="*", default=[0.4],
                   help="fixed landing speeds (m/s) to compare, over 3 frames")
    args = p.parse_args(argv)
    real = [read_bvh(cmu_take(t)) for t in args.takes]
    model = StyleModel().fit(real)
    takes = [model.prepare(r) for r in real]
    hum = build_humanoid(takes[0].skeleton)
    head = ("| walks | " + " | ".join(f"last {k} fr" for k in K) + " | "
            + " | ".join(f"first {k} fr" for k in K) + " | skate ratio |")
    print("Median mean horizontal speed (m/s) of a foot over its last k frames before touch-down "
          "and its first k frames after lift-off:\n")
    print(head)
    print("|---|" + "---:|" * (2 * len(K) + 1))

    def row(label, motions, plans):
        b, a = approach_speeds(motions, plans, hum)
        ratio = np.mean([check(m, humanoid=hum)["skate_ratio"] for m in motions])
        print(f"| {label} | " + " | ".join(f"{b[k]:.2f}" for k in K) + " | "
              + " | ".join(f"{a[k]:.2f}" for k in K) + f" | {ratio:.3f} |", flush=True)

    row(f"real {' + '.join(args.takes)}", takes, [FootPlan.from_motion(t) for t in takes])
    runs = [("refined, the style's own landings (default)", RefineParams())]
    runs += [(f"refined, fixed {v:g} m/s over 3 frames, no lower bound",
              replace(RefineParams(), landing_speed=v, landing_frames=3, landing_min=0.0))
             for v in args.fixed]
    for label, prm in runs:
        syn = model.synthesize(args.n, seconds=10.0, seed=args.seed, refine=True,
                               refine_params=prm)
        row(f"{label}, n = {args.n}", syn.motions, syn.plans)
    return 0


if __name__ == "__main__":
    sys.exit(main())
