"""Forward kinematics of a few limbs straight from the DOF table, differentiable.

Refinement needs the feet, not the fingers: :func:`limb_kinematics` builds only the joints on
the chains from the root to the requested ones, so a foot constraint costs a leg's worth of
FK per frame, not a skeleton's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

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
        path_table: optional table the root path is integrated from instead of ``table``
            (e.g. ``table.detach()``, so that the path moves only through ``root_offset``).

    Same values as :meth:`FeatureSpec.positions` on those joints (tested).
    """
    skel = spec.skeleton
    full = spec.full(table)
    root_pos, heading = spec.root_path(table if path_table is None else path_table, fps, start)
    if start_pose is not None:
        sp = start_pose.to(full.dtype)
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


__all__ = ["Limbs", "limb_kinematics"]
