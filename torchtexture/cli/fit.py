"""``torchtexture fit``: analyse BVH takes into a style model (no training)."""

from __future__ import annotations

import argparse

NAME = "fit"
HELP = "analyse BVH takes into a style model (no training)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("takes", nargs="+", help="BVH takes of one skeleton (e.g. 35_01.bvh 35_02.bvh)")
    p.add_argument("-o", "--output", required=True, help="style model file to write (.pt)")
    p.add_argument("--bands", type=int, default=4, help="frequency bands K (default 4)")
    p.add_argument("--order", type=int, default=4, help="past values N per DOF (default 4)")
    p.add_argument("--sigma-scale", type=float, default=0.1,
                   help="kernel width as a fraction of each feature's std (default 0.1)")
    p.add_argument("--fps", type=float, default=30.0, help="model frame rate (default 30)")
    p.add_argument("--scale", type=float, default=None,
                   help="metres per BVH unit (default: detected from leg length)")
    p.add_argument("--floor", default="auto",
                   help="the takes' floor: 'auto' (default) puts each on the floor its feet "
                        "stand on; a height in metres (BVH y) lowers every take by it; 0 "
                        "takes them as recorded")
    p.add_argument("--band-reach", default="1",
                   help="each sampled band keeps frequencies up to this many bands above its "
                        "own (default 1); 'none' keeps the kernel draws as drawn (the paper)")


def run(args: argparse.Namespace) -> int:
    from ..errors import StyleModelError
    from ..motion.bvh import read_bvh
    from ..style.model import StyleModel

    floor = args.floor
    if floor != "auto":
        try:
            floor = float(floor)
        except ValueError:
            raise StyleModelError(f"--floor must be 'auto' or a height in metres, got "
                                  f"{floor!r}") from None
    reach = args.band_reach
    if str(reach).lower() == "none":
        reach = None
    else:
        try:
            reach = int(reach)
        except ValueError:
            raise StyleModelError(f"--band-reach must be a whole number ≥ 1 or 'none', got "
                                  f"{reach!r}") from None
    takes = [read_bvh(t, scale=args.scale) for t in args.takes]
    model = StyleModel(bands=args.bands, order=args.order, sigma_scale=args.sigma_scale,
                       fps=args.fps, floor=floor, band_reach=reach).fit(takes)
    path = model.save(args.output)
    print(model)
    print(f"wrote {path}")
    return 0
