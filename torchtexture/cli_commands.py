"""The subcommands of the ``torchtexture`` command, one entry each.

``COMMANDS`` holds ``(name, help, add_arguments(parser), run(args) -> int)``. Keep each
command's body in the module that owns its concern; this file only wires arguments to it.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

Command = tuple[str, str, Callable[[argparse.ArgumentParser], None],
                Callable[[argparse.Namespace], int]]

COMMANDS: list[Command] = []


# ------------------------------------------------------------------- fit / sample
def _fit_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("takes", nargs="+", help="BVH takes of one skeleton (e.g. 35_01.bvh 35_02.bvh)")
    p.add_argument("-o", "--output", required=True, help="style model file to write (.pt)")
    p.add_argument("--bands", type=int, default=4, help="frequency bands K (default 4)")
    p.add_argument("--order", type=int, default=4, help="past values N per DOF (default 4)")
    p.add_argument("--sigma-scale", type=float, default=0.1,
                   help="kernel width as a fraction of each feature's std (default 0.1)")
    p.add_argument("--fps", type=float, default=30.0, help="model frame rate (default 30)")
    p.add_argument("--scale", type=float, default=None,
                   help="metres per BVH unit (default: detected from leg length)")


def _fit_run(args: argparse.Namespace) -> int:
    from .bvh import read_bvh
    from .style import StyleModel

    takes = [read_bvh(t, scale=args.scale) for t in args.takes]
    model = StyleModel(bands=args.bands, order=args.order, sigma_scale=args.sigma_scale,
                       fps=args.fps).fit(takes)
    path = model.save(args.output)
    print(model)
    print(f"wrote {path}")
    return 0


def _sample_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="style model file from 'torchtexture fit'")
    p.add_argument("-n", type=int, default=1, help="number of characters (default 1)")
    p.add_argument("--seconds", type=float, default=10.0, help="length of each take (default 10)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("-o", "--output", required=True, help="folder for one BVH per character")


def _sample_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .bvh import write_bvh
    from .style import StyleModel

    model = StyleModel.load(args.model)
    takes = model.sample(args.n, seconds=args.seconds, seed=args.seed, progress=True)
    out = Path(args.output)
    for m in takes:
        write_bvh(m, out / f"{m.name}.bvh")
    print(f"wrote {len(takes)} take(s) of {args.seconds:g} s to {out}/")
    return 0


COMMANDS.append(("fit", "analyse BVH takes into a style model (no training)", _fit_args,
                 _fit_run))
COMMANDS.append(("sample", "synthesise new takes from a style model", _sample_args,
                 _sample_run))


# -------------------------------------------------------------------------- check
def _check_args(p: argparse.ArgumentParser) -> None:
    from .physics import add_check_arguments

    add_check_arguments(p)


def _check_run(args: argparse.Namespace) -> int:
    from .physics import run_check

    return run_check(args)


COMMANDS.append(("check", "physical check in MuJoCo: foot skating, penetration, float",
                 _check_args, _check_run))


# --------------------------------------------------------------------------- info
def _info_args(p: argparse.ArgumentParser) -> None:
    from .info import add_info_arguments

    add_info_arguments(p)


def _info_run(args: argparse.Namespace) -> int:
    from .info import run_info

    return run_info(args)


COMMANDS.append(("info", "what is in a take: skeleton, units, feet, steps, phases, bands",
                 _info_args, _info_run))
