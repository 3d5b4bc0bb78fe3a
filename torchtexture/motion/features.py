"""Motion ⇄ DOF table: the degrees of freedom the style model sees.

The table ``(T, D)`` holds, per frame:

* ``root.height`` — root height above the origin (m);
* ``root.forward_velocity``, ``root.side_velocity`` — planar root velocity in the heading
  frame (m/s), and ``root.yaw_rate`` — change of heading (deg/s). Integrating these gives the
  root path back exactly, and a long synthetic walk integrates without drift in heading;
* the root's rotation with the heading taken out (its own Euler channels, degrees);
* every other rotation channel (degrees) and any non-root position channel (m), unwrapped
  so there is no ±180° jump.

Heading ``h`` is the yaw of the root's local Z axis about the up axis (Y): ``R_root =
Ry(h) @ R_local``. Channels whose spread over all takes is below a tolerance (CMU fingers)
are recorded and restored, not modelled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from .motion import Motion
from .skeleton import AXES, Skeleton, axis_rotation, euler_to_matrix

ROOT_DERIVED = ("root.height", "root.forward_velocity", "root.side_velocity", "root.yaw_rate")


@dataclass(frozen=True)
class RootStart:
    """Where an integrated root path starts: planar position (m) and heading (deg)."""

    x: float = 0.0
    z: float = 0.0
    heading: float = 0.0


@dataclass(frozen=True)
class FeatureSpec:
    """Layout of the DOF table for one skeleton.

    Attributes:
        skeleton: the skeleton the table describes.
        names: names of every DOF before constant ones are dropped.
        joints: joint index of each DOF (root DOFs are joint 0).
        channels: channel index each DOF comes from (``-1`` for the derived root DOFs).
        modelled: indices into ``names`` of the DOFs in the table.
        constants: value of each DOF not modelled (indexed like ``names``; unused where modelled).
    """

    skeleton: Skeleton
    names: tuple[str, ...]
    joints: tuple[int, ...]
    channels: tuple[int, ...]
    modelled: tuple[int, ...]
    constants: np.ndarray

    # -------------------------------------------------------------- building
    @classmethod
    def from_motions(cls, motions: Sequence[Motion], tol: float = 1e-6) -> FeatureSpec:
        """Layout for ``motions`` (one skeleton): DOFs with std below ``tol`` are constant."""
        if not motions:
            raise ValueError("need at least one motion")
        skel = motions[0].skeleton
        names, joints, chans = _layout(skel)
        full = np.concatenate([_full_table(m, skel, chans)[0] for m in motions], axis=0)
        std = full.std(axis=0)
        modelled = tuple(int(i) for i in np.flatnonzero(std > tol))
        return cls(skel, names, joints, chans, modelled, full.mean(axis=0))

    @property
    def dof_names(self) -> tuple[str, ...]:
        """Names of the modelled DOFs, the columns of the table."""
        return tuple(self.names[i] for i in self.modelled)

    @property
    def dof_joints(self) -> np.ndarray:
        """Joint index of each modelled DOF, ``(D,)``."""
        return np.asarray([self.joints[i] for i in self.modelled], dtype=np.int64)

    @property
    def num_dofs(self) -> int:
        return len(self.modelled)

    def column(self, name: str) -> int:
        """Column of the DOF called ``name`` (e.g. ``"LeftUpLeg.Xrotation"``)."""
        names = self.dof_names
        if name not in names:
            raise KeyError(f"{name!r} is not a modelled DOF; modelled: {', '.join(names)}")
        return names.index(name)

    # -------------------------------------------------------------- encoding
    def encode(self, motion: Motion) -> tuple[np.ndarray, RootStart]:
        """DOF table ``(T, D)`` of ``motion`` and where its root path starts."""
        if not motion.skeleton.same_layout(self.skeleton):
            raise ValueError(f"motion {motion.name!r} does not have this spec's skeleton")
        full, start = _full_table(motion, self.skeleton, self.channels)
        return full[:, list(self.modelled)], start

    def full(self, table: torch.Tensor) -> torch.Tensor:
        """All DOFs ``(..., T, F)`` from the modelled table ``(..., T, D)``."""
        shape = (*table.shape[:-1], len(self.names))
        out = torch.as_tensor(self.constants, dtype=table.dtype).expand(shape).clone()
        out[..., list(self.modelled)] = table
        return out

    def full_columns(self, table: torch.Tensor, columns: Sequence[int]) -> torch.Tensor:
        """``full(table)[..., columns]`` ``(..., T, C)`` without building every DOF (a column
        ``-1`` is zero): one gather from the table, the constant columns filled in."""
        where = {f: i for i, f in enumerate(self.modelled)}
        if table.shape[-1] == 0:  # nothing modelled: every column is a constant
            out = table.new_zeros(*table.shape[:-1], len(columns))
        else:
            idx = [where.get(c, 0) for c in columns]
            out = table.index_select(-1, torch.as_tensor(idx, dtype=torch.int64))
        fixed: dict[float, list[int]] = {}
        for k, c in enumerate(columns):
            if c not in where:
                fixed.setdefault(0.0 if c < 0 else float(self.constants[c]), []).append(k)
        for value, ks in fixed.items():
            out = out.index_fill(-1, torch.as_tensor(ks, dtype=torch.int64), value)
        return out

    def root_path(self, table: torch.Tensor, fps: float, start: RootStart | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor]:
        """Integrated root position ``(..., T, 3)`` (m) and heading ``(..., T)`` (rad) from a
        table ``(..., T, D)`` at ``fps``."""
        start = start or RootStart()
        full = self.full_columns(table, range(4))
        height = full[..., 0]
        v = full[..., 1:3] / fps  # per-frame forward, side displacement
        yaw = torch.deg2rad(full[..., 3] / fps)
        h0 = torch.full_like(yaw[..., :1], float(np.deg2rad(start.heading)))
        heading = torch.cat([h0, h0 + torch.cumsum(yaw[..., :-1], dim=-1)], dim=-1)
        s, c = torch.sin(heading), torch.cos(heading)
        dx = c * v[..., 1] + s * v[..., 0]  # Ry(h) @ (side, 0, fwd)
        dz = -s * v[..., 1] + c * v[..., 0]
        x0 = torch.full_like(dx[..., :1], start.x)
        z0 = torch.full_like(dz[..., :1], start.z)
        x = torch.cat([x0, x0 + torch.cumsum(dx[..., :-1], dim=-1)], dim=-1)
        z = torch.cat([z0, z0 + torch.cumsum(dz[..., :-1], dim=-1)], dim=-1)
        return torch.stack([x, height, z], dim=-1), heading

    def local_transforms(self, table: torch.Tensor, fps: float, start: RootStart | None = None
                         ) -> tuple[torch.Tensor, torch.Tensor]:
        """Differentiable local rotations ``(..., T, J, 3, 3)`` and translations
        ``(..., T, J, 3)`` from a table ``(..., T, D)`` at ``fps``, for forward kinematics."""
        full = self.full(table)
        skel = self.skeleton
        chans = torch.zeros(*full.shape[:-1], skel.num_channels, dtype=full.dtype)
        idx = [i for i, c in enumerate(self.channels) if c >= 0]
        chans[..., [self.channels[i] for i in idx]] = full[..., idx]
        rot, trans = skel.local_transforms(chans)
        root_pos, heading = self.root_path(table, fps, start)
        root_order = skel.rotation_order(0)
        root_idx = [i for i, c in enumerate(self.channels)
                    if c >= 0 and skel.channels[c].joint == 0 and skel.channels[c].kind ==
                    "rotation"]
        r_local = euler_to_matrix(full[..., root_idx], root_order) if root_order else \
            torch.eye(3, dtype=full.dtype).expand(*full.shape[:-1], 3, 3)
        r_head = axis_rotation(heading, torch.tensor(1))
        rot = rot.clone()
        rot[..., 0, :, :] = r_head @ r_local
        trans = trans.clone()
        trans[..., 0, :] = root_pos
        return rot, trans

    def positions(self, table: torch.Tensor, fps: float, start: RootStart | None = None
                  ) -> torch.Tensor:
        """World joint positions ``(..., T, J, 3)`` from a table ``(..., T, D)``."""
        rot, trans = self.local_transforms(table, fps, start)
        return self.skeleton.forward_kinematics(rot, trans)[0]

    def decode(self, table: np.ndarray | torch.Tensor, fps: float, start: RootStart | None = None,
               scale: float = 1.0, name: str = "", root_offset: np.ndarray | None = None
               ) -> Motion:
        """A :class:`Motion` from one table ``(T, D)`` (BVH channels, root Euler restored).

        ``root_offset`` ``(T, 3)``: added to the integrated root path per frame — planar
        ``x``, ``z`` (m) and heading (rad) — as refinement corrects it."""
        t = torch.as_tensor(np.asarray(table, dtype=np.float64))
        full = self.full(t).numpy()
        skel = self.skeleton
        ch = np.zeros((full.shape[0], skel.num_channels))
        for i, c in enumerate(self.channels):
            if c >= 0:
                ch[:, c] = full[:, i]
        root_pos, heading = self.root_path(t, fps, start)
        root_pos = root_pos.numpy().copy()
        if root_offset is not None:
            ro = np.asarray(root_offset, dtype=np.float64)
            root_pos[:, 0] += ro[:, 0]
            root_pos[:, 2] += ro[:, 1]
            heading = heading + torch.as_tensor(ro[:, 2])
        for c, chan in enumerate(skel.channels):
            if chan.joint == 0 and chan.kind == "position":
                ch[:, c] = root_pos[:, chan.axis]
        order = skel.rotation_order(0)
        if order:
            cols = [c for c, chan in enumerate(skel.channels)
                    if chan.joint == 0 and chan.kind == "rotation"]
            local = torch.as_tensor(ch[:, cols])
            r = (axis_rotation(heading, torch.tensor(1)) @ euler_to_matrix(local, order)).numpy()
            eul = _matrix_to_euler(r, order)
            ch[:, cols] = np.unwrap(eul, period=360.0, axis=0)
        return Motion(skel, ch, fps=fps, scale=scale, name=name)

    # ----------------------------------------------------------- save/load
    def to_dict(self) -> dict:
        return {"skeleton": self.skeleton.to_dict(), "names": list(self.names),
                "joints": list(self.joints), "channels": list(self.channels),
                "modelled": list(self.modelled), "constants": self.constants.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> FeatureSpec:
        return cls(Skeleton.from_dict(d["skeleton"]), tuple(d["names"]),
                   tuple(int(j) for j in d["joints"]), tuple(int(c) for c in d["channels"]),
                   tuple(int(m) for m in d["modelled"]), np.asarray(d["constants"], np.float64))


def _layout(skel: Skeleton) -> tuple[tuple[str, ...], tuple[int, ...], tuple[int, ...]]:
    root_pos = {c.axis for c in skel.channels if c.joint == 0 and c.kind == "position"}
    if root_pos != {0, 1, 2}:
        raise ValueError(
            f"the root joint {skel.names[0]!r} needs Xposition, Yposition and Zposition channels "
            "to model a walk's path"
        )
    names = list(ROOT_DERIVED)
    joints = [0] * len(ROOT_DERIVED)
    chans = [-1] * len(ROOT_DERIVED)
    for ci, c in enumerate(skel.channels):
        if c.joint == 0 and c.kind == "position":
            continue
        names.append(f"{skel.names[c.joint]}.{c.bvh_name}")
        joints.append(c.joint)
        chans.append(ci)
    return tuple(names), tuple(joints), tuple(chans)


def _matrix_to_euler(r: np.ndarray, order: str) -> np.ndarray:
    """Euler angles (deg) in BVH order (intrinsic, ``R = R_a R_b R_c``) from ``(T, 3, 3)``."""
    if len(order) == 3:
        return Rotation.from_matrix(r).as_euler(order.upper(), degrees=True)
    # fewer than 3 rotation channels: the rotation is about those axes only
    full = Rotation.from_matrix(r).as_euler(order.upper() + _missing_axes(order), degrees=True)
    return full[:, : len(order)]


def _missing_axes(order: str) -> str:
    return "".join(a for a in AXES if a not in order)[: 3 - len(order)]


def heading_of(r_root: np.ndarray) -> np.ndarray:
    """Heading (rad) of root rotations ``(T, 3, 3)``: yaw of the local Z axis about Y."""
    return np.arctan2(r_root[:, 0, 2], r_root[:, 2, 2])


def _full_table(motion: Motion, skel: Skeleton, chans: tuple[int, ...]
                ) -> tuple[np.ndarray, RootStart]:
    ch = motion.channels
    T = ch.shape[0]
    fps = motion.fps
    pos_cols = {c.axis: i for i, c in enumerate(skel.channels) if c.joint == 0 and
                c.kind == "position"}
    root = ch[:, [pos_cols[0], pos_cols[1], pos_cols[2]]]
    order = skel.rotation_order(0)
    rot_cols = [i for i, c in enumerate(skel.channels) if c.joint == 0 and c.kind == "rotation"]
    if order:
        r = euler_to_matrix(torch.as_tensor(ch[:, rot_cols]), order).numpy()
    else:
        r = np.broadcast_to(np.eye(3), (T, 3, 3))
    h = np.unwrap(heading_of(r))
    ry_inv = Rotation.from_euler("Y", -h[:, None]).as_matrix()
    local = _matrix_to_euler(ry_inv @ r, order) if order else np.zeros((T, 0))
    full = np.zeros((T, len(chans)))
    full[:, 0] = root[:, 1]
    if T > 1:
        d = np.diff(root[:, [0, 2]], axis=0)  # (T-1, 2) x, z
        hh = h[:-1]
        fwd = np.sin(hh) * d[:, 0] + np.cos(hh) * d[:, 1]
        side = np.cos(hh) * d[:, 0] - np.sin(hh) * d[:, 1]
        yaw = np.rad2deg(np.diff(h))
        for k, v in ((1, fwd * fps), (2, side * fps), (3, yaw * fps)):
            full[:-1, k] = v
            full[-1, k] = v[-1]
    unwrapped = np.unwrap(ch, period=360.0, axis=0)
    for i, c in enumerate(chans):
        if c < 0:
            continue
        cc = skel.channels[c]
        if cc.joint == 0 and cc.kind == "rotation":
            full[:, i] = np.unwrap(local[:, rot_cols.index(c)], period=360.0)
        elif cc.kind == "rotation":
            full[:, i] = unwrapped[:, c]
        else:
            full[:, i] = ch[:, c]
    start = RootStart(float(root[0, 0]), float(root[0, 2]), float(np.rad2deg(h[0])))
    return full, start
