"""The MuJoCo humanoid of a skeleton, built in code with ``mujoco.MjSpec``.

A humanoid is built from any :class:`~torchtexture.motion.skeleton.Skeleton` — no
hand-written XML per skeleton: a free joint at the root, a ball joint per rotating joint
(three slide joints under it where a non-root joint has position channels), a capsule per
bone, two boxes per foot (heel to arch, ball to toe tip: :mod:`~torchtexture.motion.soles`)
so heel and toe can touch the floor, a sphere for joints with no bone of their own, and
masses from one uniform density scaled to ``total_mass``. The floor, light and materials
come from ``models/scene.xml``.

Axes: BVH is Y-up, MuJoCo Z-up. :func:`bvh_to_mujoco` maps BVH ``(x, y, z)`` to MuJoCo
``(z, x, y)`` — a proper rotation, so joint rotations map by conjugation.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import PhysicsError
from ..motion.feet import Foot, find_feet
from ..motion.skeleton import Skeleton
from ..motion.soles import SoleError, SoleParams, sole_boxes


def _scene_xml() -> Path:
    """``models/scene.xml``: beside the package in a checkout, or where a regular install puts
    the project's ``models/`` (``<prefix>/share/torchtexture/models``)."""
    here = Path(__file__).resolve().parents[2] / "models" / "scene.xml"
    installed = Path(sys.prefix) / "share" / "torchtexture" / "models" / "scene.xml"
    return here if here.exists() else installed


SCENE_XML = _scene_xml()
# MuJoCo (x, y, z) = BVH (z, x, y): AXES_BVH_TO_MJ @ v_bvh = v_mj.
AXES_BVH_TO_MJ = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
FOOT_CONTYPE, BODY_CONTYPE = 1, 2
SIDES = ("left", "right")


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

    The feet are the sole boxes of :mod:`torchtexture.motion.soles` (``sole``), the same
    geometry that refinement pins to the floor.
    """

    total_mass: float = 70.0  # kg
    bone_radius: float = 0.12  # capsule radius / bone length
    min_radius: float = 0.02  # m
    max_radius: float = 0.06  # m
    sole: SoleParams = SoleParams()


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


def _foot_boxes(skel: Skeleton, foot: Foot, p: HumanoidParams) -> list[tuple[int, tuple]]:
    """Foot boxes as ``(body joint, (centre, rot, half))`` in that joint's frame, MuJoCo axes."""
    try:
        boxes = sole_boxes(skel, foot, p.sole)
    except SoleError as e:
        raise PhysicsError(str(e)) from None
    return [(b.joint, (bvh_to_mujoco(b.centre), AXES_BVH_TO_MJ @ b.rotation, b.half))
            for b in boxes]


def build_humanoid(skeleton: Skeleton, params: HumanoidParams | None = None,
                   feet: Mapping | None = None, scene: str | Path | None = None) -> Humanoid:
    """Compile a MuJoCo humanoid for ``skeleton``.

    Args:
        skeleton: the skeleton (offsets in metres).
        params: body shape and mass.
        feet: optional foot override for :func:`~torchtexture.motion.feet.find_feet`.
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


def humanoid_for(skeleton: Skeleton, built: list[Humanoid]) -> Humanoid:
    """The humanoid in ``built`` made for ``skeleton``'s layout, building (and appending) one
    when there is none: one humanoid per skeleton over many takes."""
    hum = next((h for h in built if h.skeleton.same_layout(skeleton)), None)
    if hum is None:
        hum = build_humanoid(skeleton)
        built.append(hum)
    return hum
