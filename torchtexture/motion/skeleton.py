"""Skeleton (names, parents, offsets, channel layout) and batched forward kinematics.

A :class:`Skeleton` is plain, immutable data: it holds no motion. Forward kinematics is a
pure torch function of per-joint local rotations and translations, so it is batched over any
leading dimensions ``(..., J, 3, 3)`` and differentiable with respect to both.

Conventions (those of BVH):

* Joints are stored parents-first; ``parents[0] == -1`` is the root. End Sites are joints with
  no channels (``is_end_site``), kept so that toe tips and head tops have positions.
* A joint's local rotation is the product of its rotation channels in the order they are
  listed: ``CHANNELS 3 Zrotation Yrotation Xrotation`` means ``R = Rz(z) @ Ry(y) @ Rx(x)``.
* A joint's local translation is its OFFSET, or its position channels where it has them
  (position channels replace the offset, as MotionBuilder and Blender read them).
* World: ``R_j = R_parent @ R_local_j``, ``p_j = p_parent + R_parent @ t_local_j``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

AXES = "XYZ"


@dataclass(frozen=True)
class Channel:
    """One BVH channel: which joint, whether it is a position or a rotation, which axis."""

    joint: int
    kind: str  # "position" or "rotation"
    axis: int  # 0 = X, 1 = Y, 2 = Z

    @property
    def bvh_name(self) -> str:
        return f"{AXES[self.axis]}{self.kind}"


@dataclass(frozen=True)
class Skeleton:
    """Joint hierarchy with offsets in metres and the BVH channel layout.

    Attributes:
        names: joint names, ``(J,)``; End Sites are named ``<parent>_End`` (or as given).
        parents: parent index per joint, ``-1`` for the root; parents come before children.
        offsets: rest offsets from the parent in metres, ``(J, 3)``.
        joint_channels: per joint, the BVH channel names in file order (``()`` for End Sites).
        is_end_site: per joint, whether it is an End Site.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    joint_channels: tuple[tuple[str, ...], ...]
    is_end_site: tuple[bool, ...]
    channels: tuple[Channel, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        object.__setattr__(self, "offsets", offsets)
        n = len(self.names)
        if not (len(self.parents) == n == len(self.joint_channels) == len(self.is_end_site)):
            raise ValueError("Skeleton fields must all have one entry per joint")
        if offsets.shape[0] != n:
            raise ValueError(f"offsets must be ({n}, 3), got {offsets.shape}")
        for j, p in enumerate(self.parents):
            if (j == 0) != (p == -1) or p >= j:
                raise ValueError("joints must be ordered parents-first with a single root at 0")
        chans = []
        for j, names in enumerate(self.joint_channels):
            for c in names:
                chans.append(_parse_channel(j, c))
        object.__setattr__(self, "channels", tuple(chans))

    # ----------------------------------------------------------------- structure
    @property
    def num_joints(self) -> int:
        return len(self.names)

    @property
    def num_channels(self) -> int:
        return len(self.channels)

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (raises ``KeyError`` listing the names)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}; joints are: "
                           f"{', '.join(self.names)}") from None

    def children(self, j: int) -> list[int]:
        return [k for k, p in enumerate(self.parents) if p == j]

    def depth(self) -> np.ndarray:
        """Depth of each joint in the tree, ``(J,)``; the root has depth 0."""
        d = np.zeros(self.num_joints, dtype=np.int64)
        for j, p in enumerate(self.parents):
            if p >= 0:
                d[j] = d[p] + 1
        return d

    def rest_positions(self) -> np.ndarray:
        """Joint positions ``(J, 3)`` of the rest pose (every rotation zero, offsets only)."""
        pos = np.zeros((self.num_joints, 3))
        for j, p in enumerate(self.parents):
            pos[j] = self.offsets[j] + (pos[p] if p >= 0 else 0.0)
        return pos

    def chain(self, j: int) -> list[int]:
        """Joint indices from the root down to ``j`` inclusive."""
        out = []
        while j >= 0:
            out.append(j)
            j = self.parents[j]
        return out[::-1]

    def channel_offset(self, j: int) -> int:
        """Index of joint ``j``'s first channel in the flat channel vector."""
        return sum(len(c) for c in self.joint_channels[:j])

    def rotation_order(self, j: int) -> str:
        """Rotation channel axes of joint ``j`` in file order, e.g. ``"ZYX"`` (may be shorter)."""
        return "".join(AXES[c.axis] for c in self.channels if c.joint == j and c.kind == "rotation")

    def same_layout(self, other: Skeleton, atol: float = 1e-6) -> bool:
        """True when both skeletons have the same joints, channels and (close) offsets."""
        return (
            self.names == other.names
            and self.parents == other.parents
            and self.joint_channels == other.joint_channels
            and np.allclose(self.offsets, other.offsets, atol=atol)
        )

    # ------------------------------------------------------------- channel maps
    def channel_index_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Index tables used to turn a flat channel vector into per-joint quantities.

        Returns:
            rot_idx: ``(J, 3)`` channel index of each joint's 1st/2nd/3rd rotation, ``-1`` if none.
            rot_axis: ``(J, 3)`` axis (0..2) of that rotation (0 where absent).
            pos_idx: ``(J, 3)`` channel index of the X/Y/Z position channel, ``-1`` if none.
            has_pos: ``(J,)`` whether the joint has any position channel.
        """
        J = self.num_joints
        rot_idx = -np.ones((J, 3), dtype=np.int64)
        rot_axis = np.zeros((J, 3), dtype=np.int64)
        pos_idx = -np.ones((J, 3), dtype=np.int64)
        nrot = np.zeros(J, dtype=np.int64)
        for ci, c in enumerate(self.channels):
            if c.kind == "rotation":
                k = nrot[c.joint]
                rot_idx[c.joint, k] = ci
                rot_axis[c.joint, k] = c.axis
                nrot[c.joint] += 1
            else:
                pos_idx[c.joint, c.axis] = ci
        return rot_idx, rot_axis, pos_idx, (pos_idx >= 0).any(axis=1)

    def local_transforms(self, channels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-joint local rotations and translations from flat channel values.

        Args:
            channels: ``(..., C)`` channel values, positions in metres, rotations in degrees.

        Returns:
            rotations ``(..., J, 3, 3)`` and translations ``(..., J, 3)`` in metres.
        """
        rot_idx, rot_axis, pos_idx, _ = self.channel_index_tables()
        dtype, device = channels.dtype, channels.device
        padded = torch.cat([channels, torch.zeros_like(channels[..., :1])], dim=-1)
        C = channels.shape[-1]
        ridx = torch.as_tensor(np.where(rot_idx >= 0, rot_idx, C), device=device)
        angles = torch.deg2rad(padded[..., ridx])  # (..., J, 3)
        rot = axis_angle_product(angles, torch.as_tensor(rot_axis, device=device))
        off = torch.as_tensor(self.offsets, dtype=dtype, device=device)
        pidx = torch.as_tensor(np.where(pos_idx >= 0, pos_idx, C), device=device)
        pos_vals = padded[..., pidx]  # (..., J, 3)
        use = torch.as_tensor(pos_idx >= 0, device=device)
        trans = torch.where(use, pos_vals, off.expand_as(pos_vals))
        return rot, trans

    def forward_kinematics(
        self, rotations: torch.Tensor, translations: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """World positions and rotations of every joint.

        Args:
            rotations: local rotations ``(..., J, 3, 3)``.
            translations: local translations ``(..., J, 3)`` (offsets or position channels).

        Returns:
            positions ``(..., J, 3)`` and world rotations ``(..., J, 3, 3)``.
        """
        return forward_kinematics(self.parents, rotations, translations)

    def positions(self, channels: torch.Tensor) -> torch.Tensor:
        """World joint positions ``(..., J, 3)`` from channel values ``(..., C)``."""
        rot, trans = self.local_transforms(channels)
        return self.forward_kinematics(rot, trans)[0]

    # ------------------------------------------------------------ (de)serialise
    def to_dict(self) -> dict:
        return {
            "names": list(self.names),
            "parents": list(self.parents),
            "offsets": self.offsets.tolist(),
            "joint_channels": [list(c) for c in self.joint_channels],
            "is_end_site": list(self.is_end_site),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Skeleton:
        return cls(
            names=tuple(d["names"]),
            parents=tuple(int(p) for p in d["parents"]),
            offsets=np.asarray(d["offsets"], dtype=np.float64),
            joint_channels=tuple(tuple(c) for c in d["joint_channels"]),
            is_end_site=tuple(bool(e) for e in d["is_end_site"]),
        )


def _parse_channel(joint: int, name: str) -> Channel:
    low = name.lower()
    if len(low) < 2 or low[0] not in "xyz" or low[1:] not in ("position", "rotation"):
        raise ValueError(f"unknown channel {name!r}: expected X/Y/Z followed by position/rotation")
    return Channel(joint=joint, kind=low[1:], axis="xyz".index(low[0]))


def axis_rotation(angle: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """Rotation matrices about coordinate axes.

    Args:
        angle: ``(...)`` angles in radians.
        axis: ``(...)`` integer axis 0/1/2 (broadcast against ``angle``).

    Returns:
        ``(..., 3, 3)``.
    """
    # Rodrigues about a unit axis e: R = I + sin θ K + (1 − cos θ) K², K = [e]ₓ.
    skew = torch.zeros(3, 3, 3, dtype=angle.dtype, device=angle.device)
    for a, (i, j) in enumerate(((2, 1), (0, 2), (1, 0))):
        skew[a, i, j], skew[a, j, i] = 1.0, -1.0
    k = skew[axis.expand(angle.shape)]  # (..., 3, 3)
    eye = torch.eye(3, dtype=angle.dtype, device=angle.device)
    s = torch.sin(angle)[..., None, None]
    c1 = (1.0 - torch.cos(angle))[..., None, None]
    return eye + s * k + c1 * (k @ k)


def axis_angle_product(angles: torch.Tensor, axes: torch.Tensor) -> torch.Tensor:
    """``R = R_{a0}(θ0) @ R_{a1}(θ1) @ R_{a2}(θ2)`` for Euler angles in a given axis order.

    Args:
        angles: ``(..., 3)`` radians; an absent rotation is angle 0.
        axes: ``(..., 3)`` axis indices, broadcast against ``angles``.

    Returns:
        ``(..., 3, 3)``.
    """
    axes = axes.expand(angles.shape)
    m = axis_rotation(angles, axes)  # (..., 3, 3, 3)
    return m[..., 0, :, :] @ m[..., 1, :, :] @ m[..., 2, :, :]


def euler_to_matrix(angles_deg: torch.Tensor, order: str) -> torch.Tensor:
    """Matrices from Euler angles in degrees, ``order`` like ``"ZYX"`` (BVH channel order).

    The product ``R_{o0}(θ0) @ R_{o1}(θ1) @ …`` is written out entry by entry for the order
    (zero and unit entries of the axis rotations skipped), so it costs a few elementwise
    products of the angles' sines and cosines instead of batched 3 × 3 matrix products.

    Args:
        angles_deg: ``(..., len(order))``.

    Returns:
        ``(..., 3, 3)``.
    """
    rad = torch.deg2rad(angles_deg)
    cos, sin = torch.cos(rad).unbind(-1), torch.sin(rad).unbind(-1)
    m: list[list] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    for i, a in enumerate(order):
        m = _entry_product(m, _axis_entries(AXES.index(a), cos[i], sin[i]))
    return _stack_entries(m, angles_deg.shape[:-1], angles_deg)


def axis_rotation_y(angle: torch.Tensor) -> torch.Tensor:
    """Rotations ``(..., 3, 3)`` about the up axis (Y) by ``angle`` ``(...)`` radians."""
    return _stack_entries(_axis_entries(1, torch.cos(angle), torch.sin(angle)), angle.shape,
                          angle)


def _stack_entries(m: list[list], shape: torch.Size, like: torch.Tensor) -> torch.Tensor:
    flat = [e if isinstance(e, torch.Tensor) else
            torch.full(shape, e, dtype=like.dtype, device=like.device)
            for row in m for e in row]
    return torch.stack(flat, dim=-1).view(*shape, 3, 3)


def _axis_entries(axis: int, c: torch.Tensor, s: torch.Tensor) -> list[list]:
    """The rotation about coordinate ``axis`` as 3 × 3 entries (tensors, or 0.0 / 1.0)."""
    if axis == 0:
        return [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
    if axis == 1:
        return [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def _is(e: torch.Tensor | float, value: float) -> bool:
    return isinstance(e, float) and e == value


def _entry_product(a: list[list], b: list[list]) -> list[list]:
    """``a @ b`` of 3 × 3 entry lists, skipping products with a zero and by a one."""
    out = []
    for i in range(3):
        row = []
        for j in range(3):
            acc: torch.Tensor | float = 0.0
            for k in range(3):
                x, y = a[i][k], b[k][j]
                if _is(x, 0.0) or _is(y, 0.0):
                    continue
                term = y if _is(x, 1.0) else x if _is(y, 1.0) else x * y
                acc = term if _is(acc, 0.0) else acc + term
            row.append(acc)
        out.append(row)
    return out


def forward_kinematics(
    parents: tuple[int, ...] | list[int], rotations: torch.Tensor, translations: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Batched forward kinematics over a parents-first hierarchy.

    Vectorised per depth level: the Python loop runs over tree depth, not joints. The joints
    are taken in level order (a gather there and one back; none if they already are, as
    :class:`Limbs` orders them), so a level is a slice and its parents are rows of the level
    before.

    Args:
        parents: ``(J,)`` parent indices, ``-1`` for the root.
        rotations: local rotations ``(..., J, 3, 3)``.
        translations: local translations ``(..., J, 3)``.

    Returns:
        world positions ``(..., J, 3)``, world rotations ``(..., J, 3, 3)``.
    """
    J = len(parents)
    depth = [0] * J
    for j, p in enumerate(parents):
        depth[j] = 0 if p < 0 else depth[p] + 1
    order = sorted(range(J), key=lambda j: (depth[j], j))
    ordered = order == list(range(J))
    if not ordered:
        perm = torch.as_tensor(order, device=rotations.device)
        rotations = rotations.index_select(-3, perm)
        translations = translations.index_select(-2, perm)
    slot = {j: k for k, j in enumerate(order)}  # joint → position in level order
    sizes = [sum(1 for j in order if depth[j] == d) for d in range(max(depth) + 1)]
    world_rot: list[torch.Tensor] = []
    world_pos: list[torch.Tensor] = []
    start = 0
    for d, (r_loc, t_loc) in enumerate(zip(rotations.split(sizes, dim=-3),
                                           translations.split(sizes, dim=-2), strict=True)):
        n = sizes[d]
        if d == 0:
            r, p = r_loc, t_loc
        else:
            # parents as rows of the previous level (one row: broadcast)
            prev_start = start - sizes[d - 1]
            rows = [slot[parents[j]] - prev_start for j in order[start:start + n]]
            r_prev, p_prev = world_rot[-1], world_pos[-1]
            if r_prev.shape[-3] > 1 and rows != list(range(r_prev.shape[-3])):
                it = torch.as_tensor(rows, device=rotations.device)
                r_prev, p_prev = r_prev.index_select(-3, it), p_prev.index_select(-2, it)
            r = r_prev @ r_loc
            p = p_prev + (r_prev @ t_loc[..., None])[..., 0]
        world_rot.append(r)
        world_pos.append(p)
        start += n
    pos, rot = torch.cat(world_pos, dim=-2), torch.cat(world_rot, dim=-3)
    if not ordered:
        inv = torch.as_tensor(np.argsort(order), device=rotations.device)
        pos, rot = pos.index_select(-2, inv), rot.index_select(-3, inv)
    return pos, rot
