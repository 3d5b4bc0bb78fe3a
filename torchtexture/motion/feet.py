"""Which joints are the feet of a skeleton: names first, topology second.

Feet are found from joint names (Foot/Ankle/Toe with Left/Right, L/R prefixes or .L/_R
suffixes) and, failing that, from topology (the two lowest End Sites of the rest pose); the
caller can always name them. A foot is three joints: the ankle (the heel point), the toe
(the ball of the foot) and the toe's End Site (the tip). Pure functions of a
:class:`~torchtexture.motion.skeleton.Skeleton`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

from ..errors import ContactError
from .skeleton import Skeleton

UP = 1  # Y is up in BVH


@dataclass(frozen=True)
class Foot:
    """Joint indices of one foot: ``ankle`` (heel point), ``toe`` (ball), ``tip`` (toe end)."""

    ankle: int
    toe: int
    tip: int



def _side(name: str) -> str | None:
    """'left'/'right' from a joint name: Left/Right anywhere, an L/R token (``foot_l``,
    ``Foot.R``, ``Bip01 L Foot``) or an L/R prefix before a capital (``LFoot``, ``rAnkle``)."""
    low = name.lower()
    for side, letter in (("left", "l"), ("right", "r")):
        if side in low or re.search(rf"(?:^|[\s_.\-:|]){letter}(?:[\s_.\-:|]|$)", low) \
                or re.match(rf"^[{letter}{letter.upper()}](?=[A-Z\d])", name):
            return side
    return None


def _foot_from_ankle(skel: Skeleton, ankle: int) -> Foot:
    desc = [k for k in range(ankle + 1, skel.num_joints) if ankle in skel.chain(k)]
    toes = [k for k in desc if "toe" in skel.names[k].lower() and not skel.is_end_site[k]]
    kids = [k for k in skel.children(ankle) if not skel.is_end_site[k]]
    toe = toes[0] if toes else (kids[0] if kids else ankle)
    tips = [k for k in skel.children(toe) if skel.is_end_site[k]]
    return Foot(ankle=ankle, toe=toe, tip=tips[0] if tips else toe)


def find_feet(skel: Skeleton,
              feet: Mapping[str, str | tuple[str, ...]] | None = None) -> dict[str, Foot]:
    """The joints of the left and right foot.

    Args:
        skel: the skeleton.
        feet: optional override, ``{'left': 'LeftFoot', 'right': 'RightFoot'}`` (ankle names)
            or ``{'left': ('LeftFoot', 'LeftToeBase'), ...}`` (ankle, toe).

    Raises:
        ContactError: feet cannot be found; says how to name them.
    """
    if feet:
        out = {}
        for side in ("left", "right"):
            if side not in feet:
                raise ContactError(f"feet override must name both 'left' and 'right', got {feet}")
            spec = feet[side]
            spec = (spec,) if isinstance(spec, str) else tuple(spec)
            ankle = skel.index(spec[0])
            foot = _foot_from_ankle(skel, ankle)
            if len(spec) > 1:
                toe = skel.index(spec[1])
                tips = [k for k in skel.children(toe) if skel.is_end_site[k]]
                foot = Foot(ankle, toe, tips[0] if tips else toe)
            out[side] = foot
        return out
    found: dict[str, Foot] = {}
    for j, name in enumerate(skel.names):
        low = name.lower()
        side = _side(name)
        if side and side not in found and ("foot" in low or "ankle" in low) and "toe" not in low \
                and not skel.is_end_site[j]:
            found[side] = _foot_from_ankle(skel, j)
    if len(found) == 2:
        return found
    # Topology: the two lowest End Sites in the rest pose, on different branches of the root.
    rest = skel.rest_positions()
    ends = [j for j in range(skel.num_joints) if skel.is_end_site[j]]
    ends.sort(key=lambda j: rest[j, UP])
    for a in ends:
        for b in ends:
            if b == a:
                continue
            ca, cb = skel.chain(a), skel.chain(b)
            if len(ca) < 4 or len(cb) < 4 or ca[1] == cb[1]:
                continue
            fa = Foot(ankle=ca[-3], toe=ca[-2], tip=a)
            fb = Foot(ankle=cb[-3], toe=cb[-2], tip=b)
            left, right = (fa, fb) if rest[a, 0] > rest[b, 0] else (fb, fa)
            return {"left": left, "right": right}
    raise ContactError(
        "could not find the feet of this skeleton from joint names (Left/Right + Foot/Ankle) "
        "or topology; name them, e.g. feet={'left': 'LeftFoot', 'right': 'RightFoot'} "
        f"(joints: {', '.join(skel.names)})"
    )
