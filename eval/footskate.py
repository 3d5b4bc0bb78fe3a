"""Foot-skate report: replay takes in a MuJoCo humanoid, print one table, write JSON and plots.

    python eval/footskate.py ../shared/data/cmu/*.bvh
    python eval/footskate.py --model style.pt -n 8 [FILE.bvh ...]
    python eval/footskate.py ../shared/data/cmu/*.bvh --dynamic [--dynamic-helper]

Rows: each BVH take, then (with --model) the mean of raw samples. Columns: GMD skate ratio,
PhysDiff Penetrate / Float / Skate / Phys-Err (mm), max penetration and replay frames/s.
``--dynamic`` adds a separate table (JSON key ``dynamic``): PD tracking in simulation, how
long the humanoid stays up and how closely it follows (:mod:`torchtexture.physics.dynamics`).
Same as ``torchtexture check`` (:mod:`torchtexture.cli.check`); the figures come from
:mod:`torchtexture.physics`.
"""

from __future__ import annotations

import argparse
import sys

from torchtexture.cli.check import add_arguments, run
from torchtexture.errors import TorchTextureError


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except (TorchTextureError, FileNotFoundError, ValueError) as e:
        print(f"footskate: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
