"""The soles of the feet: the points a foot stands on, defined once for every wing.

Each foot is two boxes, as in the MuJoCo humanoid: a *heel box* on the ankle joint whose bottom
face runs from the heel (behind and below the ankle) to the arch (just above the ball, below
the toe joint), and a *toe box* on the toe joint from the ball to the tip. The bottom corners
of the boxes are the *sole points*: what refinement pins to the floor is what the physical
check measures.

Sizes are fractions of the ankle-to-ball length ``L`` (CMU: 0.13 m). The sole lies below the
ankle by ``heel_height * L`` and below the ball by ``ball_height * L``, "below" being the
direction of the shin in the rest pose (the shin is upright when the foot is planted) —
measured on CMU stance: ankle 6-7 cm, ball 2.5 cm, tip 1-2 cm above the floor.

The heel box's front end stands ``arch * L`` (4 mm on CMU) above the ball, under the arch, so
the ball is the toe box's alone. A foot rolling onto its toes turns its heel box about the toe
joint, 2.6 cm above the floor: a heel-box corner on the ball would sweep forward about 1 mm a
frame while still the lowest point of the foot — read as skating by the check — although the
toe box, which carries the ball, stands still. With the arch the toe box's corners are the
lowest points whenever the toe box is down (on the refined walks: skate 0.86 → 0.31 mm on the
default plan at a 2-mm refinement tolerance; the takes' own 5.9 → 6.6 mm mean). A foot without
a toe box stands on its heel box alone, which then runs to the ball.

Coordinates are BVH's (Y up), in metres, in the frame of the joint a box hangs from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TorchTextureError
from .feet import Foot
from .skeleton import Skeleton

# bottom corners of a box, in order: back-left, back-right, front-left, front-right
CORNERS = ("back_left", "back_right", "front_left", "front_right")


class SoleError(TorchTextureError, ValueError):
    """A foot whose sole cannot be built (e.g. its toe joint sits on its ankle)."""


@dataclass(frozen=True)
class SoleParams:
    """Foot box shape as fractions of the ankle-to-ball length (see the module docstring)."""

    heel_height: float = 0.5
    ball_height: float = 0.2
    arch: float = 0.03  # the heel box's front end stands this much above the ball
    tip_height: float = 0.1
    heel_back: float = 0.25  # the heel reaches this far behind the ankle
    foot_width: float = 0.7
    sole_thickness: float = 0.3
    toe_length: float = 0.4  # toe box length where the toe joint has no End Site


@dataclass(frozen=True)
class SoleBox:
    """One foot box in its joint's frame (BVH axes, metres).

    Attributes:
        joint: the joint it hangs from.
        centre: ``(3,)`` box centre.
        rotation: ``(3, 3)`` columns: long axis (back to front), lateral, up.
        half: ``(3,)`` half sizes along those axes.
        part: ``"heel"`` (ankle box) or ``"toe"`` (toe box).
    """

    joint: int
    centre: np.ndarray
    rotation: np.ndarray
    half: np.ndarray
    part: str

    def bottom_corners(self) -> np.ndarray:
        """The four bottom corners ``(4, 3)`` in :data:`CORNERS` order, joint frame."""
        return self._face(-1.0)

    def top_corners(self) -> np.ndarray:
        """The four top corners ``(4, 3)``, above the bottom ones in the same order."""
        return self._face(1.0)

    def _face(self, side: float) -> np.ndarray:
        u, lat, up = self.rotation.T
        h = self.half
        base = self.centre + side * h[2] * up
        return np.stack([base + s_u * h[0] * u + s_l * h[1] * lat
                         for s_u, s_l in ((-1, 1), (-1, -1), (1, 1), (1, -1))])


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v


def _box(joint: int, back: np.ndarray, front: np.ndarray, down: np.ndarray, width: float,
         thickness: float, part: str) -> SoleBox:
    """Box whose bottom face runs from ``back`` to ``front``, ``width`` wide."""
    u = _unit(front - back)
    up = _unit(-(down - (down @ u) * u))
    lat = np.cross(up, u)
    centre = 0.5 * (back + front) + 0.5 * thickness * up
    half = np.array([0.5 * np.linalg.norm(front - back), 0.5 * width, 0.5 * thickness])
    return SoleBox(joint, centre, np.stack([u, lat, up], axis=1), half, part)


def sole_boxes(skel: Skeleton, foot: Foot, params: SoleParams | None = None) -> list[SoleBox]:
    """The heel box (and the toe box, where the foot has a toe joint) of ``foot``.

    Raises:
        SoleError: the foot has no length (its toe joint sits on its ankle).
    """
    p = params or SoleParams()
    off = skel.offsets
    ball_joint = foot.toe if foot.toe != foot.ankle else foot.tip
    b = off[ball_joint] if ball_joint != foot.ankle else np.zeros(3)
    L = float(np.linalg.norm(b))
    if L < 1e-6:
        raise SoleError(f"foot {skel.names[foot.ankle]!r} has no length: its toe joint sits on "
                        "the ankle; name other foot joints")
    f = b / L
    shin = off[foot.ankle]
    if np.linalg.norm(shin) < 1e-6 or abs(_unit(shin) @ f) > 0.95:
        shin = np.array([0.0, -1.0, 0.0])
    down = _unit(_unit(shin) - (_unit(shin) @ f) * f)
    width, thick = p.foot_width * L, p.sole_thickness * L
    heel = p.heel_height * L * down - p.heel_back * L * f
    tip = None
    if ball_joint == foot.toe:  # a toe joint: a second box from the ball to the tip
        tip = off[foot.tip] if foot.tip != foot.toe else p.toe_length * L * f
        tip = tip if np.linalg.norm(tip) > 1e-6 else None
    # with a toe box, the heel box ends under the arch, just above the ball the toe box
    # stands on; without one it stands on the ball itself
    arch = p.arch if tip is not None else 0.0
    ball = b + (p.ball_height - arch) * L * down
    boxes = [_box(foot.ankle, heel, ball, down, width, thick, "heel")]
    if tip is not None:
        boxes.append(_box(foot.toe, p.ball_height * L * down, tip + p.tip_height * L * down,
                          down, width, thick, "toe"))
    return boxes


@dataclass(frozen=True)
class Sole:
    """The sole points of one foot, and its boxes' top corners.

    Attributes:
        joints: ``(P,)`` joint each point is fixed to.
        local: ``(P, 3)`` point in its joint's frame (BVH axes, metres).
        part: ``(P,)`` ``"heel"`` or ``"toe"``: which box the point belongs to; a foot on its
            toe (heel lifted) stands on its ``"toe"`` points (the heel box's front corners lie
            just above the ball, under the arch; without a toe box they lie on it).
        front: ``(P,)`` bool, the point lies on the front edge of its box.
        top_local: ``(P, 3)`` the boxes' top corners, above the sole points in the same
            order, in the same joints' frames (a box's corners hang from one joint). A
            foot turned over (its box tilted past 90°) has them lower than its sole; the
            check's MuJoCo contacts measure every corner, so refinement keeps these above
            the floor too.
    """

    joints: np.ndarray
    local: np.ndarray
    part: tuple[str, ...]
    front: np.ndarray
    top_local: np.ndarray

    def world(self, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """The points in the world ``(T, P, 3)`` (BVH axes) from world joint positions
        ``(T, J, 3)`` and rotations ``(T, J, 3, 3)``."""
        return pos[:, self.joints] + np.einsum("tpij,pj->tpi", rot[:, self.joints], self.local)

    @property
    def ball(self) -> np.ndarray:
        """``(P,)`` bool: the points a foot stands on with its heel lifted — the toe box's
        corners, or the heel box's front corners where the foot has no toe box."""
        part = np.asarray(self.part)
        return part == "toe" if (part == "toe").any() else np.asarray(self.front, bool)

    @property
    def heel_back(self) -> np.ndarray:
        """``(P,)`` bool: the back corners of the heel box."""
        return (np.asarray(self.part) == "heel") & ~np.asarray(self.front, bool)


def sole(skel: Skeleton, foot: Foot, params: SoleParams | None = None) -> Sole:
    """The bottom corners of ``foot``'s boxes as one :class:`Sole` (4 or 8 points), with the
    top corners above them."""
    joints, pts, tops, part, front = [], [], [], [], []
    for box in sole_boxes(skel, foot, params):
        joints += [box.joint] * 4
        pts.append(box.bottom_corners())
        tops.append(box.top_corners())
        part += [box.part] * 4
        front += [False, False, True, True]
    return Sole(np.asarray(joints), np.concatenate(pts), tuple(part), np.asarray(front),
                np.concatenate(tops))


@dataclass(frozen=True)
class FlatFoot:
    """Where a foot's sole points are when it stands flat on the floor.

    Attributes:
        offsets: ``(P, 2)`` horizontal position of each sole point (in :class:`Sole` order)
            relative to the foot centre, in the foot's heading frame: ``[:, 0]`` lateral
            (BVH +X when heading along +Z), ``[:, 1]`` forward.
        heights: ``(P,)`` height of each point above the lowest one (the heel box lies flat
            and the toe box hangs from the toe joint as in the rest pose: with the arch, 1–3 mm
            below the heel box on CMU, so a flat foot stands on its toe box).
        forward: ``(3,)`` the heel box's long axis in the ankle frame: the foot's heading is
            the yaw of this axis.

    The foot centre is the midpoint of the ankle and toe joints, as in
    :class:`~torchtexture.phases.Step` and the check's planted-foot error.
    """

    offsets: np.ndarray
    heights: np.ndarray
    forward: np.ndarray


def _flatten(box: SoleBox) -> np.ndarray:
    """Rotation taking ``box``'s (long, lateral, up) axes to world (+Z, +X, +Y)."""
    target = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # columns ez, ex, ey
    return target @ box.rotation.T


def flat_foot(skel: Skeleton, foot: Foot, params: SoleParams | None = None) -> FlatFoot:
    """The flat-foot layout of ``foot``'s sole points (heading along +Z): the heel box's bottom
    lies flat and the toe box hangs from the toe joint as in the rest pose, which with the
    ``arch`` puts it 1.4–2.4 mm below the heel box on CMU — a flat foot stands on its toe box,
    its heel just clear (the takes' own flat feet are pitched further: their heel corners
    stand 1–2.5 cm above their ball's)."""
    boxes = sole_boxes(skel, foot, params)
    r_a = _flatten(boxes[0])
    pts = [boxes[0].bottom_corners() @ r_a.T]
    toe = r_a @ (skel.offsets[foot.toe] if foot.toe != foot.ankle else np.zeros(3))
    for box in boxes[1:]:
        pts.append(toe + box.bottom_corners() @ _flatten(box).T)
    p = np.concatenate(pts)
    centre = 0.5 * toe
    return FlatFoot(offsets=(p - centre)[:, [0, 2]], heights=p[:, 1] - p[:, 1].min(),
                    forward=boxes[0].rotation[:, 0].copy())
