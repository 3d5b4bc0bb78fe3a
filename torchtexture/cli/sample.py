"""``torchtexture sample``: synthesise new takes from a style model, one BVH per character."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "sample"
HELP = "synthesise new takes from a style model"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="style model file from 'torchtexture fit'")
    p.add_argument("-n", type=int, default=1, help="number of characters (default 1)")
    p.add_argument("--seconds", type=float, default=10.0, help="length of each take (default 10)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("-o", "--output", required=True, help="folder for one BVH per character")


def run(args: argparse.Namespace) -> int:
    from ..motion.bvh import write_bvh
    from ..style.model import StyleModel

    model = StyleModel.load(args.model)
    takes = model.sample(args.n, seconds=args.seconds, seed=args.seed, progress=True)
    out = Path(args.output)
    for m in takes:
        write_bvh(m, out / f"{m.name}.bvh")
    print(f"wrote {len(takes)} take(s) of {args.seconds:g} s to {out}/")
    return 0
