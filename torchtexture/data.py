"""Where the CMU takes are: ``$TORCHTEXTURE_DATA`` or ``../shared/data`` beside the checkout.

The takes are third-party data and are never copied into this repository.
"""

from __future__ import annotations

import os
from pathlib import Path

CMU_ACK = ("The data used in this project was obtained from mocap.cs.cmu.edu. The database was "
           "created with funding from NSF EIA-0196217.")


def data_dir() -> Path:
    """Folder holding ``cmu/*.bvh``.

    Raises:
        FileNotFoundError: neither ``$TORCHTEXTURE_DATA`` nor ``../shared/data`` has them.
    """
    env = os.environ.get("TORCHTEXTURE_DATA")
    candidates = [Path(env)] if env else []
    here = Path(__file__).resolve().parent.parent
    candidates += [here.parent / "shared" / "data", Path.cwd().parent / "shared" / "data"]
    for c in candidates:
        if (c / "cmu").is_dir():
            return c
        if c.is_dir() and any(c.glob("*.bvh")):
            return c.parent if c.name == "cmu" else c
    raise FileNotFoundError(
        "CMU takes not found: set TORCHTEXTURE_DATA to the folder that holds cmu/*.bvh "
        f"(looked in {', '.join(str(c) for c in candidates)})"
    )


def cmu_take(name: str) -> Path:
    """Path of a CMU take by its name, e.g. ``cmu_take("35_01")``."""
    d = data_dir()
    p = d / "cmu" / f"{name}.bvh"
    if not p.exists():
        raise FileNotFoundError(f"no take {name!r} in {d / 'cmu'}")
    return p
