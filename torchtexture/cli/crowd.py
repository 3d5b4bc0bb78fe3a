"""``torchtexture crowd``: a crowd of distinct walkers in one scene (BVH per character, a glTF
scene, a manifest, a preview), fitted on the fly from takes or from a style model.
"""

from __future__ import annotations

import argparse

from .sample import add_plan_arguments

NAME = "crowd"
HELP = "export a crowd: N refined walkers in one scene (BVH, glTF, manifest, preview)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", nargs="+",
                   help="BVH takes of one skeleton (fitted on the fly), or one style model .pt")
    p.add_argument("-n", type=int, default=50, help="number of characters (default 50)")
    p.add_argument("--seconds", type=float, default=10.0, help="length of each walk (default 10)")
    p.add_argument("--layout", default="grid",
                   help="grid (lanes), random or circle (default grid)")
    p.add_argument("--spacing", type=float, default=1.5,
                   help="metres between neighbouring characters (default 1.5; at least 0.5)")
    p.add_argument("--area", type=float, default=None,
                   help="side in metres of the square the starts must fit in (default: any)")
    p.add_argument("--seed", type=int, default=0, help="the crowd's random seed (default 0)")
    p.add_argument("--batch", type=int, default=100,
                   help="characters synthesised and refined together (default 100; memory "
                        "grows with it and with --seconds: about 1.2 GB for 100 of 10 s)")
    p.add_argument("--force", action="store_true", help="replace a non-empty output folder")
    p.add_argument("--no-preview", action="store_true", help="skip preview.png / preview.gif")
    p.add_argument("-o", "--output", required=True, help="folder to write the crowd to")
    add_plan_arguments(p)
    p.set_defaults(plan="straight")


def run(args: argparse.Namespace) -> int:
    from ..crowd.export import export
    from ..crowd.layout import CrowdError
    from ..crowd.summary import missed_summary

    if args.steps is not None:
        raise CrowdError("--steps is not used by crowd: every plan lasts --seconds")
    opts = {k: v for k, v in (("step_length", args.step_length), ("step_width",
                                                                   args.step_width),
                              ("cadence", args.cadence)) if v is not None}
    sources = args.source[0] if len(args.source) == 1 else args.source
    manifest = export(sources, args.output, n=args.n, seconds=args.seconds, layout=args.layout,
                      spacing=args.spacing, plan=args.plan, seed=args.seed, force=args.force,
                      batch=args.batch, progress=True, iterations=args.iterations,
                      radius=args.radius, area=args.area, preview=not args.no_preview,
                      plan_options=opts)
    print(manifest["summary"])
    missed = missed_summary(manifest)
    if missed:
        print(missed)
    moved = len(manifest["replaced"])
    print(f"least root-to-root distance over time: {manifest['min_root_distance_m']:.2f} m"
          + (f" ({moved} character(s) moved to a free lane)" if moved else ""))
    print(f"wrote {manifest['n']} walkers of {manifest['seconds']:g} s to {args.output}/ "
          "(walkers/*.bvh, plans/, crowd.glb, manifest.json"
          + (", preview.png, preview.gif" if "preview" in manifest["files"] else "") + ")")
    return 0
