"""Physical sanity check of a motion: kinematic replay in a MuJoCo humanoid.

A humanoid is built from any :class:`~torchtexture.Skeleton` with ``mujoco.MjSpec`` — no
hand-written XML per skeleton: a free joint at the root, a ball joint per rotating joint
(three slide joints under it where a non-root joint has position channels), a capsule per
bone, two boxes per foot (heel to ball, ball to toe tip) so heel and toe can touch the
floor, a sphere for joints with no bone of their own, and masses from one uniform density
scaled to ``total_mass``. The floor, light and materials come from ``models/scene.xml``.

Replay sets ``qpos`` for all frames at once (numpy), then runs MuJoCo's kinematics and
collision stages per frame and records geom poses, joint sites and foot-floor contacts.
:func:`check` turns that into the foot-skate report (see :mod:`torchtexture.metrics`).

Axes: BVH is Y-up, MuJoCo Z-up. :func:`bvh_to_mujoco` maps BVH ``(x, y, z)`` to MuJoCo
``(z, x, y)`` — a proper rotation, so joint rotations map by conjugation.

The floor: ``floor=0.0`` (the default of :func:`check`) takes the file's ``y = 0`` as the
floor — what a DCC tool or a simulator will do with the file. ``floor="auto"`` puts it at a
low percentile of the lowest foot point (mocap floors are calibrated only to a few cm).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from . import metrics
from .errors import TorchTextureError
from .phases import Foot, Step, find_feet
from .skeleton import Skeleton


def _scene_xml() -> Path:
    """``models/scene.xml``: beside the package in a checkout, or where a regular install puts
    the project's ``models/`` (``<prefix>/share/torchtexture/models``)."""
    here = Path(__file__).resolve().parent.parent / "models" / "scene.xml"
    installed = Path(sys.prefix) / "share" / "torchtexture" / "models" / "scene.xml"
    return here if here.exists() else installed


SCENE_XML = _scene_xml()
# MuJoCo (x, y, z) = BVH (z, x, y): AXES_BVH_TO_MJ @ v_bvh = v_mj.
AXES_BVH_TO_MJ = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
FOOT_CONTYPE, BODY_CONTYPE = 1, 2
SIDES = ("left", "right")


class PhysicsError(TorchTextureError, ValueError):
    """A motion or skeleton cannot be replayed or checked as given."""


def bvh_to_mujoco(v: np.ndarray) -> np.ndarray:
    """BVH Y-up vectors ``(..., 3)`` as MuJoCo Z-up vectors ``(..., 3)``."""
    return np.asarray(v, dtype=np.float64) @ AXES_BVH_TO_MJ.T


def mujoco_to_bvh(v: np.ndarray) -> np.ndarray:
    """MuJoCo Z-up vectors ``(..., 3)`` as BVH Y-up vectors ``(..., 3)``."""
    return np.asarray(v, dtype=np.float64) @ AXES_BVH_TO_MJ


def bvh_rotations_to_mujoco(r: np.ndarray) -> np.ndarray:
    """BVH rotation matrices ``(..., 3, 3)`` in MuJoCo axes ``(..., 3, 3)``."""
    return AXES_BVH_TO_MJ @ np.asarray(r, dtype=np.float64) @ AXES_BVH_TO_MJ.T


# ----------------------------------------------------------------------------- build
@dataclass(frozen=True)
class HumanoidParams:
    """Body shape of the humanoid, as fractions of bone lengths where it scales.

    Foot sizes are fractions of the ankle-to-ball length ``L`` (CMU: 0.13 m). The sole lies
    below the ankle by ``heel_height * L`` and below the ball by ``ball_height * L``, "below"
    being the direction of the shin in the rest pose (the shin is upright when the foot is
    planted) — measured on CMU stance: ankle 6-7 cm, ball 2.5 cm, tip 1-2 cm above the floor.
    """

    total_mass: float = 70.0  # kg
    bone_radius: float = 0.12  # capsule radius / bone length
    min_radius: float = 0.02  # m
    max_radius: float = 0.06  # m
    heel_height: float = 0.5
    ball_height: float = 0.2
    tip_height: float = 0.1
    heel_back: float = 0.25  # the heel reaches this far behind the ankle
    foot_width: float = 0.7
    sole_thickness: float = 0.3


@dataclass
class Humanoid:
    """A compiled MuJoCo humanoid for one skeleton, with the index maps replay needs.

    Attributes:
        skeleton: the skeleton it was built from.
        model, data: MuJoCo model and a data buffer (not thread-safe; one per thread).
        feet: the joints taken as feet.
        foot_geoms: per side, geom ids of the foot's boxes.
        site_ids: ``(J,)`` site of every joint (End Sites included), at the joint.
        floor_geom: id of the floor plane.
    """

    skeleton: Skeleton
    model: mujoco.MjModel
    data: mujoco.MjData
    feet: dict[str, Foot]
    foot_geoms: dict[str, np.ndarray]
    site_ids: np.ndarray
    floor_geom: int
    params: HumanoidParams
    _qpos_map: dict = field(repr=False, default_factory=dict)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v


def _quat(rot: np.ndarray) -> list[float]:
    return [float(x) for x in Rotation.from_matrix(rot).as_quat(scalar_first=True)]


def _bone_radius(length: float, p: HumanoidParams) -> float:
    return float(np.clip(p.bone_radius * length, p.min_radius, p.max_radius))


def _sole_box(heel: np.ndarray, ball: np.ndarray, down: np.ndarray, width: float,
              thickness: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Box whose bottom face runs from ``heel`` to ``ball`` (BVH local coords).

    Returns centre ``(3,)``, rotation ``(3, 3)`` (columns: long axis, lateral, up) and
    half sizes ``(3,)``, all in MuJoCo axes.
    """
    u = _unit(ball - heel)
    up = _unit(-(down - (down @ u) * u))
    lat = np.cross(up, u)
    centre = 0.5 * (heel + ball) + 0.5 * thickness * up
    rot = np.stack([u, lat, up], axis=1)
    half = np.array([0.5 * np.linalg.norm(ball - heel), 0.5 * width, 0.5 * thickness])
    return bvh_to_mujoco(centre), AXES_BVH_TO_MJ @ rot, half


def _foot_boxes(skel: Skeleton, foot: Foot, p: HumanoidParams) -> list[tuple[int, tuple]]:
    """Foot boxes as ``(body joint, (centre, rot, half))`` in that joint's frame."""
    off = skel.offsets
    ball_joint = foot.toe if foot.toe != foot.ankle else foot.tip
    b = off[ball_joint] if ball_joint != foot.ankle else np.zeros(3)
    L = float(np.linalg.norm(b))
    if L < 1e-6:
        raise PhysicsError(f"foot {skel.names[foot.ankle]!r} has no length: its toe joint sits "
                           "on the ankle; name other foot joints")
    f = b / L
    shin = off[foot.ankle]
    if np.linalg.norm(shin) < 1e-6 or abs(_unit(shin) @ f) > 0.95:
        shin = np.array([0.0, -1.0, 0.0])
    down = _unit(_unit(shin) - (_unit(shin) @ f) * f)
    width, thick = p.foot_width * L, p.sole_thickness * L
    heel = p.heel_height * L * down - p.heel_back * L * f
    ball = b + p.ball_height * L * down
    boxes = [(foot.ankle, _sole_box(heel, ball, down, width, thick))]
    if ball_joint == foot.toe:  # a toe joint: a second box from the ball to the tip
        tip = off[foot.tip] if foot.tip != foot.toe else 0.4 * L * f
        if np.linalg.norm(tip) > 1e-6:
            boxes.append((foot.toe, _sole_box(p.ball_height * L * down,
                                              tip + p.tip_height * L * down, down, width,
                                              thick)))
    return boxes


def build_humanoid(skeleton: Skeleton, params: HumanoidParams | None = None,
                   feet: Mapping | None = None, scene: str | Path | None = None) -> Humanoid:
    """Compile a MuJoCo humanoid for ``skeleton``.

    Args:
        skeleton: the skeleton (offsets in metres).
        params: body shape and mass.
        feet: optional foot override for :func:`~torchtexture.phases.find_feet`.
        scene: MJCF with the floor (geom ``floor``); default ``models/scene.xml``, or a plain
            floor when the file is not there (an installed wheel without the assets).

    Raises:
        ContactError: the feet cannot be found.
        PhysicsError: the skeleton cannot be built (e.g. a zero-length foot).
    """
    p = params or HumanoidParams()
    skel = skeleton
    fd = find_feet(skel, feet)
    scene = Path(scene) if scene is not None else SCENE_XML
    if scene.exists():
        spec = mujoco.MjSpec.from_file(str(scene))
    else:
        spec = mujoco.MjSpec()
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[0, 0, 0.05], contype=0, conaffinity=3)
    spec.modelname = "torchtexture_humanoid"
    materials = {m.name for m in spec.materials}
    body_mat = "body" if "body" in materials else ""
    foot_mat = "foot" if "foot" in materials else ""

    foot_bones = set()  # (parent, child) bones replaced by the foot boxes
    boxes: dict[int, list] = {}
    foot_of: dict[int, str] = {}
    for side, ft in fd.items():
        for j, box in _foot_boxes(skel, ft, p):
            boxes.setdefault(j, []).append(box)
            foot_of[j] = side
        foot_bones |= {(ft.ankle, ft.toe), (ft.toe, ft.tip), (ft.ankle, ft.tip)}

    rot_idx, _, pos_idx, _ = skel.channel_index_tables()
    bodies: dict[int, mujoco.MjsBody] = {}
    pieces: list[tuple[mujoco.MjsGeom, float]] = []  # geom and its volume
    qmap: dict = {"free": None, "ball": [], "slide": []}
    for j in range(skel.num_joints):
        name = skel.names[j]
        if skel.is_end_site[j]:
            bodies[skel.parents[j]].add_site(name=f"site:{name}",
                                             pos=bvh_to_mujoco(skel.offsets[j]).tolist(),
                                             size=[0.01, 0, 0])
            continue
        if j == 0:
            body = spec.worldbody.add_body(name=name, pos=[0, 0, 0])
            body.add_freejoint(name=f"{name}:free")
            qmap["free"] = f"{name}:free"
        else:
            body = bodies[skel.parents[j]].add_body(
                name=name, pos=bvh_to_mujoco(skel.offsets[j]).tolist())
            for ax in range(3):
                if pos_idx[j, ax] >= 0:
                    jn = f"{name}:slide{'xyz'[ax]}"
                    body.add_joint(name=jn, type=mujoco.mjtJoint.mjJNT_SLIDE,
                                   axis=AXES_BVH_TO_MJ[:, ax].tolist())
                    qmap["slide"].append((jn, j, ax))
            if (rot_idx[j] >= 0).any():
                jn = f"{name}:ball"
                body.add_joint(name=jn, type=mujoco.mjtJoint.mjJNT_BALL, damping=1.0,
                               armature=0.01)
                qmap["ball"].append((jn, j))
        bodies[j] = body
        body.add_site(name=f"site:{name}", pos=[0, 0, 0], size=[0.01, 0, 0])
        has_geom = False
        for c in skel.children(j):
            seg = skel.offsets[c]
            length = float(np.linalg.norm(seg))
            if length < 1e-6 or (j, c) in foot_bones:
                continue
            r = _bone_radius(length, p)
            g = body.add_geom(name=f"bone:{name}>{skel.names[c]}",
                              type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[r, 0, 0],
                              fromto=[0, 0, 0, *bvh_to_mujoco(seg).tolist()],
                              contype=BODY_CONTYPE, conaffinity=0, material=body_mat)
            pieces.append((g, math.pi * r * r * length + 4.0 / 3.0 * math.pi * r ** 3))
            has_geom = True
        for k, (centre, rot, half) in enumerate(boxes.get(j, [])):
            g = body.add_geom(name=f"foot:{foot_of[j]}:{name}:{k}",
                              type=mujoco.mjtGeom.mjGEOM_BOX, size=half.tolist(),
                              pos=centre.tolist(), quat=_quat(rot), contype=FOOT_CONTYPE,
                              conaffinity=0, material=foot_mat, condim=3)
            pieces.append((g, 8.0 * float(np.prod(half))))
            has_geom = True
        if not has_geom:
            r = p.min_radius
            g = body.add_geom(name=f"joint:{name}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                              size=[r, 0, 0], contype=BODY_CONTYPE, conaffinity=0,
                              material=body_mat)
            pieces.append((g, 4.0 / 3.0 * math.pi * r ** 3))
    density = p.total_mass / sum(v for _, v in pieces)
    for g, _ in pieces:
        g.density = density
    try:
        model = spec.compile()
    except ValueError as e:  # MuJoCo compile errors
        raise PhysicsError(f"MuJoCo could not build a humanoid for this skeleton: {e}") from None

    def gid(n: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)

    foot_geoms = {side: np.array([i for i in range(model.ngeom)
                                  if model.geom(i).name.startswith(f"foot:{side}:")])
                  for side in SIDES}
    site_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"site:{n}")
                         for n in skel.names])
    adr = {n: int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)])
           for n in [qmap["free"]] + [b[0] for b in qmap["ball"]] + [s[0] for s in qmap["slide"]]}
    qpos_map = {"free": adr[qmap["free"]],
                "ball": [(adr[n], j) for n, j in qmap["ball"]],
                "slide": [(adr[n], j, ax) for n, j, ax in qmap["slide"]]}
    hum = Humanoid(skel, model, mujoco.MjData(model), fd, foot_geoms, site_ids, gid("floor"), p,
                   qpos_map)
    return hum


# ---------------------------------------------------------------------------- replay
def _validate(motion, skeleton: Skeleton) -> np.ndarray:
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
    ch = _validate(motion, humanoid.skeleton)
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


# ----------------------------------------------------------------------------- check
@dataclass(frozen=True)
class CheckParams:
    """Thresholds of the check, in metres and seconds (frame-rate independent)."""

    contact_height: float = 0.05  # skate ratio (GMD): contact below 5 cm in two frames
    skate_speed: float = 0.5  # skate ratio: above this horizontal speed (m/s) ...
    skate_window: float = 0.25  # ... per frame and as a mean over this (GMD: 5 frames, 20 fps)
    float_tolerance: float = 0.005  # PhysDiff: floating above 5 mm; at or below, on the floor
    reference_fps: float = metrics.REFERENCE_FPS  # PhysDiff skate: "adjacent" frames at 30 Hz
    still_speed: float = 0.1  # floor="auto": a foot point slower than this stands (m/s)


@dataclass(frozen=True)
class FootReport:
    """One foot's figures (mm; ratios in 0..1)."""

    skate_ratio: float  # frame pairs this foot skates (GMD rule)
    skate_mm: float  # PhysDiff skate of this foot
    penetrate_mm: float  # mean depth below the floor (MuJoCo)
    max_penetration_mm: float
    contact_ratio: float  # frame pairs with the foot below contact_height
    touch_ratio: float  # frames in which MuJoCo reports a foot-floor contact
    plan_footfalls: int = 0
    plan_slide_mm: float | None = None  # mean over footfalls of the foot's largest drift
    plan_error_mm: float | None = None  # mean distance from the planned position


@dataclass(frozen=True)
class FootSeries:
    """Per-frame traces for plots: ``time``/``height`` ``(T,)``; ``speed``, ``contact`` and
    ``skating`` ``(T-1,)`` per frame pair; dicts are keyed by foot."""

    time: np.ndarray
    height: dict[str, np.ndarray]
    speed: dict[str, np.ndarray]
    contact: dict[str, np.ndarray]
    skating: dict[str, np.ndarray]


@dataclass(frozen=True)
class PhysicsReport:
    """The physical check of one motion; :meth:`to_dict` is what :func:`check` returns."""

    name: str
    frames: int
    fps: float
    floor_m: float
    skate_ratio: float
    penetrate_mm: float
    float_mm: float
    skate_mm: float
    phys_err_mm: float
    max_penetration_mm: float
    feet: dict[str, FootReport]
    replay_fps: float
    plan_slide_mm: float | None = None
    plan_error_mm: float | None = None
    series: FootSeries | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """Plain dict (JSON-ready): every figure, ``feet`` per foot; no per-frame traces."""
        d = asdict(self)
        d.pop("series")
        return d


def _plan_by_foot(plan: Sequence, T: int) -> dict[str, list]:
    out: dict[str, list] = {s: [] for s in SIDES}
    for k, st in enumerate(plan):
        foot = getattr(st, "foot", None)
        if foot not in SIDES:
            raise PhysicsError(f"plan footfall {k} has foot {foot!r}; expected 'left' or 'right'")
        s, e = int(st.start), int(st.end)
        if not 0 <= s < e <= T:
            raise PhysicsError(f"plan footfall {k} spans frames {s}..{e}, outside the motion's "
                               f"{T} frames")
        out[foot].append(st)
    return out


def _parse_floor(floor: float | str) -> float | None:
    if isinstance(floor, str):
        if floor == "auto":
            return None
        try:
            floor = float(floor)
        except ValueError:
            raise PhysicsError(f"floor must be a height in metres or 'auto', got {floor!r}") \
                from None
    if not math.isfinite(float(floor)):
        raise PhysicsError(f"floor must be a finite height in metres, got {floor}")
    return float(floor)


def _plan_figures(hum: Humanoid, rep: Replay, steps: list) -> dict:
    if not steps:
        return {"plan_footfalls": 0, "plan_slide_mm": 0.0, "plan_error_mm": 0.0}
    f = hum.feet[steps[0].foot]
    centre = 0.5 * (rep.site_xpos[:, f.ankle, :2] + rep.site_xpos[:, f.toe, :2])
    targets = bvh_to_mujoco(np.array([np.asarray(st.position, float) for st in steps]))[:, :2]
    slide, err = metrics.footfall_sliding(centre, [(st.start, st.end) for st in steps], targets)
    return {"plan_footfalls": len(steps), "plan_slide_mm": 1e3 * float(slide.mean()),
            "plan_error_mm": 1e3 * float(err.mean())}


def check_report(motion, plan: Sequence[Step] | None = None, floor: float | str = 0.0,
                 params: CheckParams | None = None, humanoid: Humanoid | None = None,
                 feet: Mapping | None = None) -> PhysicsReport:
    """Replay ``motion`` in MuJoCo and measure foot skating, penetration and float.

    Args:
        motion: a :class:`~torchtexture.Motion` (BVH axes, metres).
        plan: optional planned footfalls (objects with ``foot``, ``start``, ``end`` and a BVH
            ``position``, e.g. :class:`~torchtexture.phases.Step`); adds sliding and
            placement error during them.
        floor: floor height in metres (BVH ``y``; default the file's ``y = 0``), or ``"auto"``
            for the median height of the feet's lowest points while they stand still.
        params: thresholds.
        humanoid: a humanoid built for this skeleton (built when ``None``).
        feet: optional foot override when building.

    Raises:
        PhysicsError: bad channels (shape, NaN), bad plan or floor.
        ContactError: the skeleton has no detectable feet.
    """
    prm = params or CheckParams()
    skel = motion.skeleton
    floor_m = _parse_floor(floor)
    hum = humanoid or build_humanoid(skel, feet=feet)
    if not hum.skeleton.same_layout(skel):
        raise PhysicsError("the humanoid was built for a different skeleton than this motion's")
    rep = replay(hum, motion, floor_m or 0.0)
    fps = float(motion.fps)
    T = rep.geom_xpos.shape[0]
    m = hum.model
    k = metrics.reference_stride(fps, prm.reference_fps)
    corners = {s: box_corners(rep.geom_xpos[:, g], rep.geom_xmat[:, g], m.geom_size[g])
               for s, g in hum.foot_geoms.items()}
    tracks = {s: metrics.lowest_point_track(c) for s, c in corners.items()}
    if floor_m is None:  # penetration is read from MuJoCo: replay again with the floor there
        floor_m = metrics.estimate_floor(
            np.concatenate([tracks[s][0][:-1] for s in SIDES]),
            np.concatenate([tracks[s][2] * fps for s in SIDES]), prm.still_speed)
        rep = replay(hum, motion, floor_m)
    plan_steps = _plan_by_foot(plan, T) if plan is not None else None
    body_low = geom_lowest(m, rep.geom_xpos, rep.geom_xmat).min(axis=1) - floor_m
    series = FootSeries(np.arange(T) / fps, {}, {}, {}, {})
    feet_out: dict[str, FootReport] = {}
    depth, skating, stride_disp, stride_contact = {}, {}, [], []
    for i, s in enumerate(SIDES):
        height, _, disp = tracks[s]
        height = height - floor_m
        contact, skating[s], speed = metrics.skating(height, disp, fps, prm.contact_height,
                                                     prm.skate_speed, prm.skate_window)
        # PhysDiff skate: displacement between adjacent 30 Hz frames, on the floor in both
        _, _, d_k = metrics.lowest_point_track(corners[s], k)
        c_k = metrics.contact_pairs(height, prm.float_tolerance + 1e-9, k)
        d_k = d_k * (fps / (k * prm.reference_fps))  # per 1/reference_fps s when fps/ref is odd
        stride_disp.append(d_k)
        stride_contact.append(c_k)
        depth[s] = metrics.penetration_depth(rep.foot_contact_dist[:, i])
        feet_out[s] = FootReport(
            skate_ratio=metrics.ratio(skating[s]),
            skate_mm=1e3 * metrics.skate_displacement(d_k, c_k),
            penetrate_mm=1e3 * float(depth[s].mean()),
            max_penetration_mm=1e3 * float(depth[s].max()),
            contact_ratio=metrics.ratio(contact),
            touch_ratio=metrics.ratio(np.isfinite(rep.foot_contact_dist[:, i])),
            **(_plan_figures(hum, rep, plan_steps[s]) if plan_steps is not None else {}))
        series.height[s], series.speed[s] = height, speed
        series.contact[s], series.skating[s] = contact, skating[s]
    deepest = np.maximum(depth["left"], depth["right"])
    pen = 1e3 * float(deepest.mean())
    flo = 1e3 * float(metrics.float_height(body_low, prm.float_tolerance).mean())
    sk = 1e3 * metrics.skate_displacement(np.concatenate(stride_disp),
                                          np.concatenate(stride_contact))
    plan_keys = {}
    if plan_steps is not None:
        n = sum(f.plan_footfalls for f in feet_out.values())
        plan_keys = {key: (sum(getattr(f, key) * f.plan_footfalls for f in feet_out.values()) / n
                           if n else 0.0) for key in ("plan_slide_mm", "plan_error_mm")}
    return PhysicsReport(
        name=getattr(motion, "name", "") or "motion", frames=T, fps=fps, floor_m=floor_m,
        skate_ratio=metrics.ratio(skating["left"] | skating["right"]),
        penetrate_mm=pen, float_mm=flo, skate_mm=sk, phys_err_mm=pen + flo + sk,
        max_penetration_mm=1e3 * float(deepest.max()), feet=feet_out,
        replay_fps=rep.frames_per_second, series=series, **plan_keys)


def check(motion, plan: Sequence[Step] | None = None, floor: float | str = 0.0,
          params: CheckParams | None = None, humanoid: Humanoid | None = None,
          feet: Mapping | None = None) -> dict:
    """The physical check of ``motion`` as a dict (see :func:`check_report` for arguments).

    Keys: ``skate_ratio``, ``penetrate_mm``, ``float_mm``, ``skate_mm``, ``phys_err_mm``,
    ``max_penetration_mm``, ``feet`` (``{'left': {...}, 'right': {...}}``), ``floor_m``,
    ``frames``, ``fps``, ``replay_fps``, ``name`` and, with a plan, ``plan_slide_mm`` and
    ``plan_error_mm``.
    """
    return check_report(motion, plan, floor, params, humanoid, feet).to_dict()


# ------------------------------------------------------------------ report and command
TABLE_COLUMNS = (("frames", "frames", "{:d}"), ("floor_m", "floor mm", "{:+.1f}"),
                 ("skate_ratio", "skate ratio", "{:.3f}"), ("penetrate_mm", "penetrate mm",
                                                           "{:.2f}"),
                 ("float_mm", "float mm", "{:.2f}"), ("skate_mm", "skate mm", "{:.2f}"),
                 ("phys_err_mm", "phys-err mm", "{:.2f}"),
                 ("max_penetration_mm", "max pen mm", "{:.1f}"),
                 ("replay_fps", "replay frames/s", "{:,.0f}"))


def mean_row(rows: Sequence[dict], name: str) -> dict:
    """Row of means of the table's figures over ``rows`` (``frames`` summed)."""
    out: dict = {"name": name}
    for key, _, _ in TABLE_COLUMNS:
        vals = [float(r[key]) for r in rows]
        out[key] = int(sum(vals)) if key == "frames" else float(np.mean(vals))
    return out


def markdown_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A markdown table: first column left-aligned, the others right-aligned."""
    lines = ["| " + " | ".join(head) + " |",
             "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    return "\n".join(lines)


def format_table(rows: Sequence[dict]) -> str:
    """Markdown table of report dicts (``floor_m`` shown in mm)."""
    body = []
    for r in rows:
        cells = [str(r["name"])]
        for key, _, fmt in TABLE_COLUMNS:
            v = r[key] * 1e3 if key == "floor_m" else r[key]
            cells.append(fmt.format(int(v)) if key == "frames" else fmt.format(v))
        body.append(cells)
    return markdown_table(["take"] + [h for _, h, _ in TABLE_COLUMNS], body)


def plot_report(report: PhysicsReport, path: str | Path, params: CheckParams | None = None
                ) -> Path:
    """Foot height and speed over time, contacts shaded and skating marked, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prm = params or CheckParams()
    s = report.series
    fig, axes = plt.subplots(2, 2, figsize=(12, 5.5), sharex=True)
    for col, side in enumerate(SIDES):
        t_pair = s.time[:-1] + 0.5 / report.fps
        for ax, y, label in ((axes[0, col], 1e2 * s.height[side], "lowest foot point (cm)"),
                             (axes[1, col], s.speed[side], "horizontal speed (m/s)")):
            ax.plot(s.time if y.shape[0] == s.time.shape[0] else t_pair, y, lw=1, color="k")
            lo, hi = ax.get_ylim()
            ax.fill_between(t_pair, lo, hi, where=s.contact[side], color="tab:blue", alpha=0.15,
                            lw=0, label="contact (< 5 cm)")
            ax.fill_between(t_pair, lo, hi, where=s.skating[side], color="tab:red", alpha=0.35,
                            lw=0, label="skating")
            ax.set_ylim(lo, hi)
            ax.set_ylabel(label)
        axes[0, col].axhline(1e2 * prm.contact_height, color="tab:blue", ls=":", lw=1)
        axes[0, col].axhline(0.0, color="0.4", lw=1)
        axes[1, col].axhline(prm.skate_speed, color="tab:red", ls=":", lw=1)
        axes[0, col].set_title(f"{report.name}: {side} foot, skate ratio "
                               f"{report.feet[side].skate_ratio:.3f}")
        axes[1, col].set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def add_check_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``torchtexture check`` and ``eval/footskate.py``."""
    p.add_argument("files", nargs="*", help="BVH takes to check (one table row each)")
    p.add_argument("--model", help="a saved StyleModel (.pt): also check samples from it")
    p.add_argument("-n", "--samples", type=int, default=8,
                   help="samples to draw from --model (default 8)")
    p.add_argument("--seconds", type=float, default=10.0, help="length of each sample (s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samples")
    p.add_argument("--floor", default="0",
                   help="floor height in metres (BVH y), or 'auto' to estimate it from the "
                        "planted feet (default 0: the file's y = 0)")
    p.add_argument("--fps", type=float, default=None,
                   help="resample every take to this frame rate first, so takes at different "
                        "rates (120 Hz mocap, 30 fps samples) are compared at one rate")
    p.add_argument("--keep-first-frame", action="store_true",
                   help="keep frame 0 even when it is a reference pose (CMU 35_*: a T-pose)")
    p.add_argument("--out", default="out/footskate",
                   help="folder for footskate.json and the plots (default out/footskate)")
    p.add_argument("--no-plots", action="store_true", help="write the JSON only")
    p.add_argument("--dynamic", action="store_true",
                   help="also PD-track each take in simulation and report how long the "
                        "humanoid stays up (a separate table and JSON key 'dynamic')")
    p.add_argument("--dynamic-helper", action="store_true",
                   help="--dynamic, with the root pushed towards the reference by a helper "
                        "force (reported in N)")


def load_takes(paths: Sequence[str | Path], keep_first_frame: bool = False,
               fps: float | None = None) -> tuple[list, list[str]]:
    """BVH takes (frame 0 left out where it is a reference pose; resampled to ``fps`` if
    given), and notes about that."""
    from .bvh import read_bvh

    motions, notes = [], []
    for path in paths:
        motion = read_bvh(path)
        if not keep_first_frame:
            kept = motion.without_reference_frame()
            if kept.num_frames < motion.num_frames:
                notes.append(f"{motion.name}: frame 0 is a reference pose, left out")
            motion = kept
        if fps is not None and abs(motion.fps - fps) > 1e-3 * fps:
            notes.append(f"{motion.name}: resampled from {motion.fps:.4g} to {fps:g} fps")
            motion = motion.resample(fps)
        motions.append(motion)
    return motions, notes


def check_motions(motions: Sequence, floor: float | str = 0.0) -> list[PhysicsReport]:
    """Reports of motions, one humanoid per skeleton."""
    reports = []
    humanoids: list[Humanoid] = []
    for motion in motions:
        hum = next((h for h in humanoids if h.skeleton.same_layout(motion.skeleton)), None)
        if hum is None:
            hum = build_humanoid(motion.skeleton)
            humanoids.append(hum)
        reports.append(check_report(motion, floor=floor, humanoid=hum))
    return reports


def check_files(paths: Sequence[str | Path], floor: float | str = 0.0,
                keep_first_frame: bool = False) -> tuple[list[PhysicsReport], list[str]]:
    """Reports of BVH files (one humanoid per skeleton), and notes about what was done."""
    motions, notes = load_takes(paths, keep_first_frame)
    return check_motions(motions, floor), notes


def sample_motions(model_path: str | Path, n: int, seconds: float, seed: int) -> list:
    """``n`` raw samples of a saved StyleModel."""
    from .style import StyleModel

    if n < 1:
        raise PhysicsError(f"the number of samples must be at least 1, got {n}")
    return StyleModel.load(model_path).sample(n, seconds=seconds, seed=seed)


def check_samples(model_path: str | Path, n: int, seconds: float, seed: int,
                  floor: float | str = 0.0) -> list[PhysicsReport]:
    """Reports of ``n`` raw samples of a saved StyleModel."""
    return check_motions(sample_motions(model_path, n, seconds, seed), floor)


def run_check(args: argparse.Namespace) -> int:
    """``torchtexture check`` / ``eval/footskate.py``: table on stdout, JSON and plots.

    With ``--dynamic`` a second, separate table: PD tracking in simulation
    (:mod:`torchtexture.dynamics`), under the JSON key ``dynamic``.
    """
    if not args.files and not args.model:
        raise PhysicsError("give BVH files to check, or --model style.pt to check samples")
    floor = _parse_floor(args.floor)
    floor = "auto" if floor is None else floor
    motions, notes = load_takes(args.files, args.keep_first_frame, getattr(args, "fps", None))
    reports = check_motions(motions, floor)
    rows = [r.to_dict() for r in reports]
    samples: list = []
    sample_reports: list[PhysicsReport] = []
    if args.model:
        samples = sample_motions(args.model, args.samples, args.seconds, args.seed)
        fps = getattr(args, "fps", None)
        if fps is not None:
            samples = [m.resample(fps) if abs(m.fps - fps) > 1e-3 * fps else m for m in samples]
        sample_reports = check_motions(samples, floor)
        rows.append(mean_row([r.to_dict() for r in sample_reports],
                             f"samples (raw, mean of {len(samples)})"))
        notes.append("refined samples: not available yet (no refinement step in this version)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    payload = {"floor": floor, "params": asdict(CheckParams()), "rows": rows,
               "samples": [r.to_dict() for r in sample_reports], "notes": notes}
    dynamic_text = ""
    if getattr(args, "dynamic", False) or getattr(args, "dynamic_helper", False):
        from .dynamics import TrackingParams, dynamic_section

        payload["dynamic"], dynamic_text = dynamic_section(
            motions, [r.floor_m for r in reports], samples,
            [r.floor_m for r in sample_reports],
            TrackingParams(helper=getattr(args, "dynamic_helper", False)))
    (out / "footskate.json").write_text(json.dumps(payload, indent=2))
    if not args.no_plots:
        for r in reports + sample_reports:
            plot_report(r, out / f"{r.name}_feet.png")
    print(format_table(rows))
    for note in notes:
        print(f"note: {note}")
    print(f"floor: {'estimated per take' if floor == 'auto' else f'y = {floor:g} m'}; "
          f"replay speed is MuJoCo kinematics + collision per frame; wrote {out}/")
    if dynamic_text:
        print()
        print(dynamic_text)
    return 0
