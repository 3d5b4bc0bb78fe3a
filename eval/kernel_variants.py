"""Raw-sample foot figures of the sampler's variants on the normal walk (35_01 + 35_02).

    python eval/kernel_variants.py [--samples 6] [--seconds 6]

Rows: the paper's axis-aligned kernels conditioned on the phase label only; the same plus the
progress through the phase (the default); full-bandwidth kernels; then the real takes at the
samples' 30 fps. Columns are the MuJoCo foot figures of ``torchtexture.physics.check`` (means
over the samples), and the Figure 4 log-density ratio (samples vs held-out real frames; 1 is
the goal).
"""

from __future__ import annotations

import argparse

import numpy as np

from torchtexture import StyleModel, read_bvh
from torchtexture.analysis.floor import on_floor, standing_floor
from torchtexture.analysis.stats import hip_knee_angles
from torchtexture.data import cmu_take
from torchtexture.physics import check
from torchtexture.style.kde import kde_log_density

VARIANTS = {
    "paper: diagonal kernels, phase label": dict(progress_bandwidth=None, band_reach=None),
    "default: diagonal kernels, phase label + progress": dict(),
    "full kernels (shrinkage 0.01), phase label + progress": dict(kernel="full", shrinkage=0.01),
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=6)
    p.add_argument("--seconds", type=float, default=6.0)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    takes = [read_bvh(cmu_take(n)) for n in ("35_01", "35_02")]
    keys = ("skate_ratio", "penetrate_mm", "float_mm", "skate_mm", "phys_err_mm")
    print("| variant | " + " | ".join(keys) + " | Fig. 4 log-density ratio |")
    print("|---|" + "---:|" * (len(keys) + 1))
    for name, kw in VARIANTS.items():
        model = StyleModel(**kw).fit(takes)
        real = [model.prepare(t) for t in takes]
        samples = model.sample(args.samples, seconds=args.seconds, seed=args.seed)
        figs = [check(s) for s in samples]
        hk = np.concatenate([hip_knee_angles(s) for s in samples])
        held = np.mean([kde_log_density(hip_knee_angles(real[i]),
                                        hip_knee_angles(real[1 - i])).mean() for i in range(2)])
        samp = np.mean([kde_log_density(hk, hip_knee_angles(real[1 - i])).mean() for i in range(2)])
        vals = " | ".join(f"{np.mean([f[k] for f in figs]):.2f}" for k in keys)
        print(f"| {name} | {vals} | {samp / held:.3f} |")
    for t in takes:  # at the samples' 30 fps, over the 4 ways to pick every 4th frame
        ref = t.drop_first_frame()
        # on its floor, as the models see their takes (StyleModel(floor="auto"))
        cut = [ref.slice(off).resample(30.0) for off in range(4)]
        runs = [check(on_floor(c, standing_floor(c))) for c in cut]
        vals = " | ".join(f"{np.mean([r[k] for r in runs]):.2f} "
                          f"({min(r[k] for r in runs):.2f}–{max(r[k] for r in runs):.2f})"
                          for k in keys)
        print(f"| real take {t.name} at 30 fps on its floor, mean (range over 4 frame offsets) "
              f"| {vals} | – |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
