"""Small synthetic skeletons shared by the tests (no third-party data)."""

from __future__ import annotations

import numpy as np

from torchtexture import Skeleton

ROT = ("Zrotation", "Yrotation", "Xrotation")


def walker() -> Skeleton:
    """Hips (6 channels), two 3-bone legs with toes and tips, a spine with a head top."""
    names, parents, offsets, chans, ends = [], [], [], [], []

    def add(name, parent, offset, ch=ROT, end=False):
        names.append(name)
        parents.append(parent)
        offsets.append(offset)
        chans.append(() if end else ch)
        ends.append(end)
        return len(names) - 1

    root = add("Hips", -1, (0, 0, 0), ("Xposition", "Yposition", "Zposition") + ROT)
    for side, x in (("Left", 0.1), ("Right", -0.1)):
        up = add(f"{side}UpLeg", root, (x, 0, 0))
        knee = add(f"{side}Leg", up, (0, -0.45, 0))
        ankle = add(f"{side}Foot", knee, (0, -0.45, 0))
        toe = add(f"{side}ToeBase", ankle, (0, -0.05, 0.12))
        add(f"{side}ToeBase_End", toe, (0, 0, 0.05), end=True)
    spine = add("Spine", root, (0, 0.25, 0))
    add("Head", spine, (0, 0.3, 0))
    add("Head_End", len(names) - 1, (0, 0.2, 0), end=True)
    return Skeleton(tuple(names), tuple(parents), np.array(offsets, float), tuple(chans),
                    tuple(ends))
