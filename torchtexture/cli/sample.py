"""``torchtexture sample``: synthesise new takes from a style model, one BVH per character.

``--refine`` runs the §3.2.2 refinement: by default each take's feet are pinned to the floor
where its own phase timeline put them (``--plan timeline``); ``--plan straight|circle|in-place``
lays footfalls along a path in the style's own step length, width and timing, and ``--plan
FILE.json`` reads a plan (see the README's "Foot plans"). The plan of each take is written
beside it as ``<take>.plan.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "sample"
HELP = "synthesise new takes from a style model"
PLANS = ("timeline", "straight", "circle", "in-place")


def add_plan_arguments(p: argparse.ArgumentParser) -> None:
    """The plan and refinement options shared by ``sample`` and ``crowd``."""
    p.add_argument("--refine", action="store_true",
                   help="pin the feet: the §3.2.2 refinement (implied by --plan other than "
                        "timeline)")
    p.add_argument("--plan", default=None,
                   help="foot plan: timeline (default with --refine: each take's own), "
                        "straight, circle, in-place, or a plan file (.json)")
    p.add_argument("--steps", type=int, default=None,
                   help="footfalls of a straight/circle/in-place plan (default: enough for "
                        "--seconds)")
    p.add_argument("--radius", type=float, default=3.0, help="circle radius in m (default 3)")
    p.add_argument("--step-length", type=float, default=None,
                   help="m per step (default: the style's, drawn per step)")
    p.add_argument("--step-width", type=float, default=None,
                   help="m between the feet across the path (default: the style's)")
    p.add_argument("--cadence", type=float, default=None,
                   help="steps per minute (default: the style's, drawn per step)")
    p.add_argument("--iterations", type=int, default=None,
                   help="most Adam steps of the refinement's main loop (default: 150, and up to "
                        "350 more for walkers whose feet are not yet within 2.5 mm)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="style model file from 'torchtexture fit'")
    p.add_argument("-n", type=int, default=1, help="number of characters (default 1)")
    p.add_argument("--seconds", type=float, default=None,
                   help="length of each take (default 10, or a plan file's length)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--index", type=int, default=0,
                   help="index of the first character (character k of a crowd alone: --seed "
                        "SEED --index k -n 1)")
    add_plan_arguments(p)
    p.add_argument("-o", "--output", required=True, help="folder for one BVH per character")


def plans_from_args(model, args: argparse.Namespace, n: int, seed_of=None) -> list | None:
    """One plan per character from the plan options (``None``: the sample's own timeline).

    ``seed_of(i)`` gives the seed of character ``i``'s step draws (default ``seed + i``)."""
    from ..style.plan import FootPlan, PlanError

    kind = args.plan
    if kind is None or kind == "timeline":
        return None
    if kind.lower().endswith(".json") or Path(kind).is_file():
        plan = FootPlan.from_json(kind)
        return [plan] * n
    if kind not in PLANS:
        raise PlanError(f"unknown plan {kind!r}: expected {', '.join(PLANS)} or a plan file "
                        "(.json)")
    opts = {k: v for k, v in (("step_length", args.step_length),
                              ("step_width", args.step_width), ("cadence", args.cadence))
            if v is not None}
    if kind == "circle":
        opts["radius"] = args.radius
    seconds = None if args.steps else (args.seconds or 10.0)
    seed_of = seed_of or (lambda i: args.seed + args.index + i)
    return [model.plan(kind, steps=args.steps, seed=seed_of(i), seconds=seconds, **opts)
            for i in range(n)]


def refine_params_from_args(args: argparse.Namespace):
    from ..style.refine import RefineParams

    return RefineParams().capped(args.iterations)


def run(args: argparse.Namespace) -> int:
    from ..motion.bvh import write_bvh
    from ..style.model import StyleModel

    model = StyleModel.load(args.model)
    plans = plans_from_args(model, args, args.n)
    refine = args.refine or plans is not None
    seconds = args.seconds
    if seconds is None and (plans is None or not (args.plan or "").lower().endswith(".json")):
        seconds = None if plans is not None and args.steps else 10.0
    syn = model.synthesize(args.n, seconds=seconds, seed=args.seed, plan=plans, refine=refine,
                           refine_params=refine_params_from_args(args), progress=True,
                           first_index=args.index)
    out = Path(args.output)
    for k, m in enumerate(syn.motions):
        write_bvh(m, out / f"{m.name}.bvh")
        if syn.plans is not None:
            syn.plans[k].to_json(out / f"{m.name}.plan.json")
    secs = syn.motions[0].num_frames / model.fps
    print(f"wrote {len(syn.motions)} take(s) of {secs:g} s to {out}/"
          + (" (refined; plans beside them)" if syn.refinement is not None else ""))
    if syn.refinement is not None:
        print(syn.refinement.summary())
    return 0
