"""Forward kinematics of a few limbs straight from the DOF table, differentiable.

Refinement needs the feet, not the fingers: :func:`limb_kinematics` builds only the joints on
the chains from the root to the requested ones, so a foot constraint costs a leg's worth of
FK per frame, not a skeleton's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from .features import FeatureSpec, RootStart
from .skeleton import axis_rotation, euler_to_matrix, forward_kinematics


@dataclass(frozen=True)
class Limbs:
    """Index maps of a sub-skeleton: ``joints`` ``(L,)`` skeleton indices, parents first;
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
        keep = sorted({j for t in targets for j in skel.chain(int(t))})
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
    rots, trans = [], []
    eye = torch.eye(3, dtype=full.dtype)
    for k, j in enumerate(limbs.joints):
        cols = list(limbs.rot_cols[k])
        r = euler_to_matrix(full[..., cols], limbs.orders[k]) if cols else \
            eye.expand(*full.shape[:-1], 3, 3)
        if j == 0:
            r = axis_rotation(heading, torch.tensor(1)) @ r
            t = root_pos
        else:
            t = torch.as_tensor(skel.offsets[j], dtype=full.dtype).expand(*full.shape[:-1], 3)
            if limbs.pos_cols[k]:
                axes = [skel.channels[spec.channels[c]].axis for c in limbs.pos_cols[k]]
                t = t.clone()
                t[..., axes] = full[..., list(limbs.pos_cols[k])]
        rots.append(r)
        trans.append(t)
    pos, wrot = forward_kinematics(limbs.parents, torch.stack(rots, -3), torch.stack(trans, -2))
    return pos, wrot


__all__ = ["Limbs", "limb_kinematics"]
