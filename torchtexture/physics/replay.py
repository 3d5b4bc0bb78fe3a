"""Kinematic replay of a motion in its MuJoCo humanoid.

Replay sets ``qpos`` for all frames at once (numpy), then runs MuJoCo's kinematics and
collision stages per frame and records geom poses, joint sites and foot-floor contacts.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import PhysicsError
from ..motion.skeleton import Skeleton
from .humanoid import SIDES, Humanoid, bvh_to_mujoco


def validate_channels(motion, skeleton: Skeleton) -> np.ndarray:
    """``motion.channels`` as float64 ``(T, C)``, checked against ``skeleton``.

    Raises:
        PhysicsError: not ``(T, C)``, fewer than 2 frames, or not finite.
    """
    ch = np.asarray(motion.channels, dtype=np.float64)
    name = getattr(motion, "name", "") or "motion"
    if ch.ndim != 2 or ch.shape[1] != skeleton.num_channels:
        raise PhysicsError(f"{name} has channels of shape {ch.shape}; its skeleton has "
                           f"{skeleton.num_channels} channels, so (T, {skeleton.num_channels}) "
                           "was expected")
    if ch.shape[0] < 2:
        raise PhysicsError(f"{name} has {ch.shape[0]} frame(s); the check needs at least 2")
    bad = ~np.isfinite(ch)
    if bad.any():
        t, c = np.argwhere(bad)[0]
        raise PhysicsError(f"{name} has a non-finite value (NaN or inf) at frame {t}, channel "
                           f"{c} ({skeleton.names[skeleton.channels[c].joint]} "
                           f"{skeleton.channels[c].bvh_name}); fix or drop those frames")
    return ch


# BVH rotation axis (0 = X, 1 = Y, 2 = Z) -> the same axis in MuJoCo coordinates
_MJ_AXIS_NAME = "YZX"


def _joint_quats(skel: Skeleton, channels: np.ndarray, joints: Sequence[int]) -> np.ndarray:
    """Local rotations of ``joints`` as MuJoCo quaternions (w, x, y, z), ``(T, len, 4)``.

    BVH ``R = R_a0(θ0) R_a1(θ1) R_a2(θ2)`` is an intrinsic Euler sequence; in MuJoCo axes it
    is the same sequence about the mapped axes, so scipy builds it in one vectorised call per
    channel order.
    """
    rot_idx, rot_axis, _, _ = skel.channel_index_tables()
    T = channels.shape[0]
    out = np.zeros((T, len(joints), 4))
    out[..., 0] = 1.0
    groups: dict[str, list[int]] = {}
    for k, j in enumerate(joints):
        n = int((rot_idx[j] >= 0).sum())
        if n:
            groups.setdefault("".join(_MJ_AXIS_NAME[a] for a in rot_axis[j, :n]), []).append(k)
    for order, ks in groups.items():
        cols = np.stack([rot_idx[joints[k], :len(order)] for k in ks])  # (n_j, len(order))
        angles = channels[:, cols].reshape(-1, len(order))
        q = Rotation.from_euler(order, angles, degrees=True).as_quat(scalar_first=True)
        out[:, ks] = q.reshape(T, len(ks), 4)
    return out


def motion_qpos(humanoid: Humanoid, channels: np.ndarray) -> np.ndarray:
    """``qpos`` ``(T, nq)`` for channel values ``(T, C)`` (vectorised over frames)."""
    skel = humanoid.skeleton
    channels = np.asarray(channels, dtype=np.float64)
    _, _, pos_idx, _ = skel.channel_index_tables()
    T = channels.shape[0]
    q = np.tile(humanoid.model.qpos0, (T, 1))
    m = humanoid._qpos_map
    a = m["free"]
    root = np.tile(skel.offsets[0], (T, 1))
    for ax in range(3):
        if pos_idx[0, ax] >= 0:
            root[:, ax] = channels[:, pos_idx[0, ax]]
    q[:, a:a + 3] = bvh_to_mujoco(root)
    joints = [0] + [j for _, j in m["ball"]]
    quats = _joint_quats(skel, channels, joints)
    q[:, a + 3:a + 7] = quats[:, 0]
    for k, (adr, _) in enumerate(m["ball"]):
        q[:, adr:adr + 4] = quats[:, k + 1]
    for adr, j, ax in m["slide"]:
        q[:, adr] = channels[:, pos_idx[j, ax]] - skel.offsets[j, ax]
    return q


@dataclass(frozen=True)
class Replay:
    """What a kinematic replay recorded, per frame (MuJoCo axes, metres).

    Attributes:
        geom_xpos: ``(T, G, 3)`` geom centres; ``geom_xmat``: ``(T, G, 3, 3)`` orientations.
        site_xpos: ``(T, J, 3)`` joint positions (End Sites included), skeleton order.
        foot_contact_dist: ``(T, 2)`` most negative MuJoCo contact distance of each foot
            (left, right) with the floor, ``inf`` where it does not touch.
        seconds: wall time of the replay (qpos from channels, then the per-frame loop).

    Positions are in the motion's own frame (the floor is at MuJoCo ``z = floor``).
    """

    geom_xpos: np.ndarray
    geom_xmat: np.ndarray
    site_xpos: np.ndarray
    foot_contact_dist: np.ndarray
    seconds: float

    @property
    def frames_per_second(self) -> float:
        return self.geom_xpos.shape[0] / max(self.seconds, 1e-12)


def replay(humanoid: Humanoid, motion, floor: float = 0.0) -> Replay:
    """Kinematic replay: per frame set ``qpos``, run MuJoCo kinematics and collision.

    The floor plane of the scene stays at ``z = 0`` (MuJoCo treats world geoms as static);
    a floor at height ``floor`` is simulated by lowering the motion by ``floor``.

    Raises:
        PhysicsError: the channels are not ``(T, C)`` for the humanoid's skeleton, or not
            finite.
    """
    ch = validate_channels(motion, humanoid.skeleton)
    t0 = time.perf_counter()
    qpos = motion_qpos(humanoid, ch)
    qpos[:, humanoid._qpos_map["free"] + 2] -= floor
    m, d = humanoid.model, humanoid.data
    T, G = qpos.shape[0], m.ngeom
    foot_of = np.full(G, -1, dtype=np.int64)
    for k, side in enumerate(SIDES):
        foot_of[humanoid.foot_geoms[side]] = k
    xpos = np.empty((T, G, 3))
    xmat = np.empty((T, G, 9))
    sites = np.empty((T, len(humanoid.site_ids), 3))
    cdist = np.full((T, 2), np.inf)
    sid = humanoid.site_ids
    kin, col = mujoco.mj_kinematics, mujoco.mj_collision
    for t in range(T):
        d.qpos[:] = qpos[t]
        kin(m, d)
        col(m, d)
        xpos[t] = d.geom_xpos
        xmat[t] = d.geom_xmat
        sites[t] = d.site_xpos[sid]
        n = d.ncon
        if n:
            con = d.contact
            g = con.geom[:n]
            k = np.maximum(foot_of[g[:, 0]], foot_of[g[:, 1]])
            ok = k >= 0
            np.minimum.at(cdist[t], k[ok], con.dist[:n][ok])
    seconds = time.perf_counter() - t0
    xpos[..., 2] += floor
    sites[..., 2] += floor
    return Replay(xpos, xmat.reshape(T, G, 3, 3), sites, cdist, seconds)


def geom_lowest(model: mujoco.MjModel, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """Height of the lowest point of every geom ``(T, G)`` from poses ``(T, G, 3)``,
    ``(T, G, 3, 3)``; planes are ``inf``."""
    size, typ = model.geom_size, model.geom_type
    zrow = np.abs(xmat[..., 2, :])  # (T, G, 3): |z component| of each local axis
    low = xpos[..., 2].copy()
    box = typ == mujoco.mjtGeom.mjGEOM_BOX
    cap = typ == mujoco.mjtGeom.mjGEOM_CAPSULE
    sph = typ == mujoco.mjtGeom.mjGEOM_SPHERE
    low[:, box] -= (zrow[:, box] * size[box]).sum(-1)
    low[:, cap] -= zrow[:, cap, 2] * size[cap, 1] + size[cap, 0]
    low[:, sph] -= size[sph, 0]
    low[:, ~(box | cap | sph)] = np.inf
    return low


def box_corners(xpos: np.ndarray, xmat: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Corners ``(T, B*8, 3)`` of boxes with centres ``(T, B, 3)``, rotations
    ``(T, B, 3, 3)`` and half sizes ``(B, 3)``."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    local = signs[None, :, :] * half[:, None, :]  # (B, 8, 3)
    pts = xpos[:, :, None, :] + np.einsum("tbij,bkj->tbki", xmat, local)
    return pts.reshape(xpos.shape[0], -1, 3)
