"""``torchtexture info``: what is in a take (skeleton, units, feet, steps, phases, bands)."""

from __future__ import annotations

import argparse
import json

NAME = "info"
HELP = "what is in a take: skeleton, units, feet, steps, phases, bands"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="a .bvh take")
    p.add_argument("--scale", type=float, default=None,
                   help="metres per file unit (default: detect from leg length)")
    p.add_argument("--bands", type=int, default=None,
                   help="number of frequency bands (default: lowest band below about 2 Hz)")
    p.add_argument("--feet", default=None, metavar="LEFT,RIGHT",
                   help="ankle joints of the left and right foot, e.g. LeftFoot,RightFoot")
    p.add_argument("--keep-first-frame", action="store_true",
                   help="analyse frame 0 even when it is a reference pose")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")


def run(args: argparse.Namespace) -> int:
    from ..analysis.info import format_summary, summarize
    from ..motion.bvh import read_bvh

    motion = read_bvh(args.file, scale=args.scale)
    feet = None
    if args.feet:
        parts = [x.strip() for x in args.feet.split(",")]
        if len(parts) != 2:
            raise ValueError(f"--feet needs two joint names, LEFT,RIGHT; got {args.feet!r}")
        feet = {"left": parts[0], "right": parts[1]}
    s = summarize(motion, bands=args.bands, feet=feet, skip_reference=not args.keep_first_frame,
                  scale_detected=args.scale is None)
    print(json.dumps(s, indent=2) if args.json else format_summary(s))
    return 0
