"""Forward kinematics of a few limbs straight from the DOF table, differentiable.

Refinement needs the feet, not the fingers: :func:`limb_kinematics` builds only the joints on
the chains from the root to the requested ones, so a foot constraint costs a leg's worth of
FK per frame, not a skeleton's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.autograd.function import once_differentiable

from .features import FeatureSpec, RootStart
from .skeleton import axis_rotation_y, euler_to_matrix, forward_kinematics


@dataclass(frozen=True)
class Limbs:
    """Index maps of a sub-skeleton: ``joints`` ``(L,)`` skeleton indices in level order;
    ``parents`` ``(L,)`` positions in ``joints`` (-1 root); per joint its rotation DOF columns
    in the full DOF vector and Euler order, and its position DOF columns."""

    joints: tuple[int, ...]
    parents: tuple[int, ...]
    rot_cols: tuple[tuple[int, ...], ...]
    orders: tuple[str, ...]
    pos_cols: tuple[tuple[int, ...], ...]

    @classmethod
    def of(cls, spec: FeatureSpec, targets: Sequence[int]) -> Limbs:
        """The chains from the root to every joint in ``targets``."""
        skel = spec.skeleton
        chains = {j for t in targets for j in skel.chain(int(t))}
        # in level order (by depth, so parents first): forward kinematics takes a level as a
        # slice
        keep = sorted(chains, key=lambda j: (len(skel.chain(j)), j))
        where = {j: k for k, j in enumerate(keep)}
        col_of = {c: i for i, c in enumerate(spec.channels) if c >= 0}
        rot, orders, pos = [], [], []
        for j in keep:
            chans = [ci for ci, c in enumerate(skel.channels) if c.joint == j]
            r = [ci for ci in chans if skel.channels[ci].kind == "rotation"]
            rot.append(tuple(col_of[ci] for ci in r))
            orders.append(skel.rotation_order(j))
            p = [ci for ci in chans if skel.channels[ci].kind == "position"]
            pos.append(tuple(col_of[ci] for ci in p) if j != 0 else ())
        parents = tuple(-1 if skel.parents[j] < 0 else where[skel.parents[j]] for j in keep)
        return cls(tuple(keep), parents, tuple(rot), tuple(orders), tuple(pos))


def limb_kinematics(spec: FeatureSpec, limbs: Limbs, table: torch.Tensor, fps: float,
                    start: RootStart | None = None, root_offset: torch.Tensor | None = None,
                    start_pose: torch.Tensor | None = None, path_table: torch.Tensor | None = None
                    ) -> tuple[torch.Tensor, torch.Tensor]:
    """World positions ``(..., T, L, 3)`` and rotations ``(..., T, L, 3, 3)`` of the limb
    joints from a DOF table ``(..., T, D)`` at ``fps``.

    Args:
        root_offset: optional ``(..., T, 3)`` added to the root's integrated ``x``, ``z`` (m)
            and heading (rad) per frame.
        start_pose: optional ``(..., 3)`` per-take start ``(x, z, heading rad)`` of the root
            path (instead of ``start``, for a batch whose takes start in different places).
        path_table: optional table the root's planar path and heading are integrated from
            instead of ``table`` (e.g. ``table.detach()``, so that the path moves only
            through ``root_offset``); the root's height is always ``table``'s.

    Same values as :meth:`FeatureSpec.positions` on those joints (tested).
    """
    skel = spec.skeleton
    full = spec.full(table)
    root_pos, heading = _root_placement(spec, table, fps, start, root_offset, start_pose,
                                        path_table)
    # local rotations: every joint of one Euler order in one closed-form call (a joint
    # without rotation channels turns by zero angles: exactly the identity)
    lead = full.shape[:-1]
    L = len(limbs.joints)
    groups: dict[str, list[int]] = {}
    for k, order in enumerate(limbs.orders):
        if limbs.rot_cols[k]:
            groups.setdefault(order, []).append(k)
    if len(groups) <= 1:
        order = next(iter(groups), "ZYX")
        pad = torch.nn.functional.pad(full, (0, 1))  # a zero column for absent channels
        zero = full.shape[-1]
        cols = torch.as_tensor([c for k in range(L) for c in
                                (limbs.rot_cols[k] or (zero,) * len(order))])
        rot = euler_to_matrix(pad.index_select(-1, cols).view(*lead, L, len(order)), order)
    else:
        parts, where = [], []
        for order, ks in groups.items():
            cols = torch.as_tensor([c for k in ks for c in limbs.rot_cols[k]])
            ang = full.index_select(-1, cols).view(*lead, len(ks), len(order))
            parts.append(euler_to_matrix(ang, order))
            where += ks
        missing = [k for k in range(L) if k not in where]
        parts.append(torch.eye(3, dtype=full.dtype).expand(*lead, len(missing), 3, 3))
        inverse = torch.as_tensor(np.argsort(where + missing))
        rot = torch.cat(parts, dim=-3).index_select(-3, inverse)
    # the root (joint 0, first in ``limbs.joints``) is turned to its heading and placed
    r_root, r_rest = rot.split([1, L - 1], dim=-3)
    rot = torch.cat([axis_rotation_y(heading).unsqueeze(-3) @ r_root, r_rest], dim=-3)
    offsets = torch.as_tensor(skel.offsets[list(limbs.joints[1:])], dtype=full.dtype)
    trans = torch.cat([root_pos.unsqueeze(-2), offsets.expand(*lead, L - 1, 3)], dim=-2)
    for k in range(1, L):
        if limbs.pos_cols[k]:
            axes = [skel.channels[spec.channels[c]].axis for c in limbs.pos_cols[k]]
            trans[..., k, axes] = full[..., list(limbs.pos_cols[k])]
    pos, wrot = forward_kinematics(limbs.parents, rot, trans)
    return pos, wrot


def _root_placement(spec: FeatureSpec, table: torch.Tensor, fps: float, start: RootStart | None,
                    root_offset: torch.Tensor | None, start_pose: torch.Tensor | None,
                    path_table: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """The root's world position ``(..., T, 3)`` and heading ``(..., T)`` (rad): the path
    integrated from ``path_table`` (default ``table``; the height always ``table``'s), turned
    and moved to ``start_pose``, plus ``root_offset`` (see :func:`limb_kinematics`)."""
    root_pos, heading = spec.root_path(table if path_table is None else path_table, fps, start)
    if path_table is not None:  # the path is path_table's; the root's height stays table's
        height = spec.full_columns(table, [0])[..., 0]
        root_pos = torch.stack([root_pos[..., 0], height, root_pos[..., 2]], dim=-1)
    if start_pose is not None:
        sp = start_pose.to(root_pos.dtype)
        c, s_ = torch.cos(sp[..., 2:3]), torch.sin(sp[..., 2:3])  # (..., 1)
        x, z = root_pos[..., 0], root_pos[..., 2]
        root_pos = torch.stack([c * x + s_ * z + sp[..., 0:1], root_pos[..., 1],
                                -s_ * x + c * z + sp[..., 1:2]], dim=-1)
        heading = heading + sp[..., 2:3]
    if root_offset is not None:
        root_pos = root_pos + torch.stack(
            [root_offset[..., 0], torch.zeros_like(root_offset[..., 0]), root_offset[..., 1]],
            dim=-1)
        heading = heading + root_offset[..., 2]
    return root_pos, heading


@dataclass(frozen=True)
class _PointChain:
    """What :class:`_PointKinematics` needs of the limbs and the points, as index tensors.

    ``groups``: per Euler order (three distinct axes; a joint with fewer rotation channels
    gets the missing axes at zero angle, which is exactly the identity) the limb joints of
    that order; ``axes`` ``(L, 3)`` each joint's axes in product order; ``third`` ``(L,)``,
    ``sign`` ``(L,)``: ``e_c × e_b = sign · e_third`` of its last two axes; ``parents``
    ``(L,)``; ``levels``: per depth ``(start, end, parent rows)``; ``joints`` ``(Q,)``,
    ``local`` ``(Q, 3)``: the points."""

    groups: tuple[tuple[str, torch.Tensor], ...]
    axes: torch.Tensor
    third: torch.Tensor
    sign: torch.Tensor
    parents: tuple[int, ...]
    levels: tuple[tuple[int, int, torch.Tensor], ...]
    joints: torch.Tensor
    local: torch.Tensor
    by_joint: tuple[tuple[int, torch.Tensor], ...]
    point_order: torch.Tensor | None

    @classmethod
    def of(cls, limbs: Limbs, orders: Sequence[str], joints: Sequence[int],
           local: torch.Tensor) -> _PointChain:
        by_order: dict[str, list[int]] = {}
        axes, third, sign = [], [], []
        for k, order in enumerate(orders):
            by_order.setdefault(order, []).append(k)
            a = ["XYZ".index(ch) for ch in order]
            axes.append(a)
            b, c = a[1], a[2]
            third.append(3 - b - c)
            sign.append(1.0 if (b - c) % 3 == 1 else -1.0)
        depth = _depths(limbs.parents)
        if depth != sorted(depth):
            raise ValueError("the limbs must be in level order (as Limbs.of makes them)")
        levels, start = [], 0
        for d in range(max(depth) + 1):
            n = depth.count(d)
            levels.append((start, start + n,
                           torch.as_tensor([max(p, 0) for p in limbs.parents[start:start + n]])))
            start += n
        joints = [int(j) for j in joints]
        by_joint: dict[int, list[int]] = {}
        for q, j in enumerate(joints):
            by_joint.setdefault(j, []).append(q)
        grouped = [q for qs in by_joint.values() for q in qs]
        order = None if grouped == list(range(len(joints))) else \
            torch.as_tensor(np.argsort(grouped))
        return cls(tuple((o, torch.as_tensor(ks)) for o, ks in by_order.items()),
                   torch.as_tensor(axes), torch.as_tensor(third),
                   torch.as_tensor(sign), tuple(limbs.parents), tuple(levels),
                   torch.as_tensor(joints, dtype=torch.int64), local,
                   tuple((j, torch.as_tensor(qs)) for j, qs in by_joint.items()), order)


def _depths(parents: Sequence[int]) -> list[int]:
    """Each joint's depth in the tree (root 0), parents listed before children."""
    depth: list[int] = []
    for p in parents:
        depth.append(0 if p < 0 else depth[p] + 1)
    return depth


def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``a × b`` over the last dimension (``torch.linalg.cross`` is several times slower on
    many short vectors)."""
    ax, ay, az = a.unbind(-1)
    bx, by, bz = b.unbind(-1)
    return torch.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], dim=-1)


def _column(m: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """Column ``axis[j]`` of every matrix ``m`` ``(N, L, 3, 3)`` → ``(N, L, 3)``."""
    if bool((axis == axis[0]).all()):
        return m[..., int(axis[0])]
    idx = axis.view(1, -1, 1, 1).expand(*m.shape[:-1], 1)
    return torch.gather(m, -1, idx).squeeze(-1)


def _points(pos: torch.Tensor, wrot: torch.Tensor, chain: _PointChain) -> torch.Tensor:
    """World points ``(N, Q, 3)`` from joint positions ``(N, L, 3)`` and rotations
    ``(N, L, 3, 3)``: per joint, one product of its rotations with its points' offsets."""
    out = []
    for j, rows in chain.by_joint:
        local = chain.local.index_select(0, rows).to(pos.dtype)  # (n, 3)
        out.append(pos[:, j].unsqueeze(1) + (wrot[:, j] @ local.T).transpose(1, 2))
    pts = torch.cat(out, dim=1)
    return pts if chain.point_order is None else pts.index_select(1, chain.point_order)


class _PointKinematics(torch.autograd.Function):
    """World points ``(N, Q, 3)`` from Euler angles ``(N, L, 3)`` (degrees), the root's
    position ``(N, 3)`` and heading ``(N,)`` (rad) and the local translations ``(N, L, 3)``
    (row 0 unused), with the gradient written out.

    The forward pass is :func:`forward_kinematics`. The backward pass works with 3-vectors
    only, as a Jacobian transpose: a point's gradient is a force on its joint; every joint
    sums the forces ``F`` and moments ``M`` of its subtree (one pass from the feet up), and
    its torque ``τ = M − p × F`` (about the joint, ``p`` its position; moments about the
    root, so numbers stay small far from the origin) gives each Euler angle's gradient as
    ``u · τ``, ``u`` the world axis that angle turns about; the heading's is ``τ_y`` of the
    root and the root position's ``F`` of the root."""

    @staticmethod
    def forward(ctx, angles: torch.Tensor, root_pos: torch.Tensor, heading: torch.Tensor,
                trans: torch.Tensor, chain: _PointChain) -> torch.Tensor:
        N, L = angles.shape[:2]
        if len(chain.groups) == 1:
            rot = euler_to_matrix(angles, chain.groups[0][0])
        else:
            rot = angles.new_empty(N, L, 3, 3)
            for order, ks in chain.groups:
                rot[:, ks] = euler_to_matrix(angles.index_select(1, ks), order)
        head = axis_rotation_y(heading)  # (N, 3, 3)
        rot[:, 0] = head @ rot[:, 0]
        tr = torch.cat([root_pos.unsqueeze(-2), trans[:, 1:]], dim=-2)
        pos, wrot = forward_kinematics(chain.parents, rot, tr)
        pts = _points(pos, wrot, chain)
        ctx.save_for_backward(angles, head, pos, wrot, pts)
        ctx.chain = chain
        return pts

    @staticmethod
    @once_differentiable
    def backward(ctx, g: torch.Tensor):
        angles, head, pos, wrot, pts = ctx.saved_tensors
        chain: _PointChain = ctx.chain
        N, L = angles.shape[:2]
        centre = pos[:, :1]  # moments about the root
        jq = chain.joints
        force = g.new_zeros(N, L, 3).index_add_(1, jq, g)
        moment = g.new_zeros(N, L, 3).index_add_(1, jq, _cross(pts - centre, g))
        for start, end, par in reversed(chain.levels[1:]):  # subtree sums, feet first
            force.index_add_(1, par, force[:, start:end])
            moment.index_add_(1, par, moment[:, start:end])
        torque = moment - _cross(pos - centre, force)  # (N, L, 3)
        parent = torch.as_tensor([max(p, 0) for p in chain.parents])
        ax = chain.axes
        theta = torch.deg2rad(angles[..., 2])
        # the first axis turns in the parent's frame (the root's parent: its heading)
        if bool((ax[:, 0] == ax[0, 0]).all()):  # one first axis: take columns, then parents
            up = _column(wrot, ax[:, 0]).index_select(1, parent[1:])
        else:
            up = _column(wrot.index_select(1, parent[1:]), ax[1:, 0])
        u0 = torch.cat([head[:, :, int(ax[0, 0])].unsqueeze(1), up], dim=1)
        u1 = (torch.cos(theta).unsqueeze(-1) * _column(wrot, ax[:, 1])
              - (torch.sin(theta) * chain.sign.to(g.dtype)).unsqueeze(-1)
              * _column(wrot, chain.third))
        u2 = _column(wrot, ax[:, 2])
        g_ang = torch.stack([(u0 * torque).sum(-1), (u1 * torque).sum(-1),
                             (u2 * torque).sum(-1)], dim=-1) * (math.pi / 180.0)
        g_trans = None
        if ctx.needs_input_grad[3]:
            w_par = torch.cat([head.unsqueeze(1), wrot[:, parent[1:]]], dim=1)
            g_trans = (w_par.transpose(-1, -2) @ force[..., None])[..., 0]
            g_trans[:, 0] = 0.0
        return g_ang, force[:, 0], torque[:, 0, 1], g_trans, None


def limb_points(spec: FeatureSpec, limbs: Limbs, table: torch.Tensor, fps: float,
                joints: Sequence[int], local: torch.Tensor, start: RootStart | None = None,
                root_offset: torch.Tensor | None = None, start_pose: torch.Tensor | None = None,
                path_table: torch.Tensor | None = None) -> torch.Tensor:
    """World positions ``(..., T, Q, 3)`` of points fixed to limb joints: point ``q`` sits at
    ``local[q]`` ``(Q, 3)`` in the frame of ``limbs.joints[joints[q]]``.

    The same values as :func:`limb_kinematics` followed by ``p + R @ local`` (the same
    operations), with the arguments of :func:`limb_kinematics`; its gradient is written out
    (:class:`_PointKinematics`: 3-vector torques instead of the 3 × 3 products autograd would
    run backwards), which makes a refinement step's kinematics about twice as fast. Joints
    whose rotation channels repeat an axis, and limbs not in level order, fall back to
    autograd; ``local`` gets no gradient; the gradient is not differentiable again.
    """
    skel = spec.skeleton
    root_pos, heading = _root_placement(spec, table, fps, start, root_offset, start_pose,
                                        path_table)
    lead = table.shape[:-1]
    L = len(limbs.joints)
    orders = []
    for k in range(L):
        order = limbs.orders[k] if limbs.rot_cols[k] else ""
        orders.append(order + "".join(a for a in "ZYX" if a not in order))
    local = torch.as_tensor(local, dtype=table.dtype)
    depth = _depths(limbs.parents)
    repeated = any(len(o) != 3 or len(set(o)) != 3 for o in orders)
    if repeated or depth != sorted(depth):  # repeated axes, or limbs not in level order
        pos, rot = limb_kinematics(spec, limbs, table, fps, start, root_offset, start_pose,
                                   path_table)
        idx = torch.as_tensor(list(joints), dtype=torch.int64)
        return pos.index_select(-2, idx) + (rot.index_select(-3, idx) @ local[..., None])[..., 0]
    # a joint's absent channels read column -1: zero
    cols = [c for k in range(L) for c in (tuple(limbs.rot_cols[k]) + (-1,) * 3)[:3]]
    angles = spec.full_columns(table, cols).reshape(-1, L, 3)
    offsets = torch.as_tensor(skel.offsets[list(limbs.joints)], dtype=table.dtype)
    trans = offsets.expand(*lead, L, 3)
    if any(limbs.pos_cols[k] for k in range(1, L)):
        full = spec.full(table)
        trans = trans.clone()
        for k in range(1, L):
            if limbs.pos_cols[k]:
                axes = [skel.channels[spec.channels[c]].axis for c in limbs.pos_cols[k]]
                trans[..., k, axes] = full[..., list(limbs.pos_cols[k])]
    chain = _PointChain.of(limbs, orders, joints, local)
    pts = _PointKinematics.apply(angles, root_pos.reshape(-1, 3), heading.reshape(-1),
                                 trans.reshape(-1, L, 3), chain)
    return pts.view(*lead, len(chain.joints), 3)


__all__ = ["Limbs", "limb_kinematics", "limb_points"]
