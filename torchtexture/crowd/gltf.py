"""A crowd of takes as one glTF 2.0 binary scene (``.glb``).

Every character is a skinned low-poly mesh (a tapered hexagonal prism per bone, rigidly
weighted to the bone's parent joint) on its own joint-node hierarchy, and every take is
animated by joint TRS channels: the position channels become ``translation`` and the BVH
Euler channels (any order, any subset of axes) become ``rotation`` quaternions. All channels
sit in one animation, ``"crowd"``, so every viewer plays the characters together; a floor quad
lies under them.

Conventions match :mod:`torchtexture.motion.skeleton`: a joint node's local transform is its local
translation (OFFSET, or position channels where present) then its local rotation, exactly the
glTF ``T * R`` of a node, so the world positions that a glTF viewer computes are those of
:meth:`Motion.positions`. Units are metres and +Y is up in BVH (CMU) and glTF alike.

The container is built with :mod:`pygltflib`; the binary blob is filled from numpy arrays, the
animation (the bulk of it) through a spill, so :class:`SceneWriter` can take one character at a
time and stream it to the file.
"""

from __future__ import annotations

import colorsys
import io
import os
import shutil
import struct
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pygltflib as g

from .._files import atomic_write
from ..motion.motion import Motion
from ..motion.skeleton import Skeleton
from .transform import as_motions

__all__ = ["SceneWriter", "read_gltf_summary", "write_gltf"]

_FLOAT = g.FLOAT
_SIDES = 6  # prism sides per bone
_MIN_BONE = 1e-4  # bones shorter than this (metres) get no geometry
_GLB_HEADER, _CHUNK_HEADER = 12, 8  # bytes: magic, version, length; length, type


# --------------------------------------------------------------------------- public API
def write_gltf(
    motions: Sequence[Motion],
    path: str | os.PathLike,
    names: Sequence[str] | None = None,
    floor_size: float | None = None,
) -> Path:
    """Write ``motions`` as one glTF binary scene, one skinned character per motion.

    Args:
        motions: ``N`` takes at one frame rate (lengths and skeletons may differ).
        path: output ``.glb`` path; written atomically (temporary name, then rename).
        names: ``N`` unique character names (default ``walker000``, ``walker001``, ...); joint
            nodes are named ``<name>_<joint>``.
        floor_size: side of the square floor in metres, centred under the crowd; by default
            the root paths' extent plus 2 m.

    Returns:
        The path written.

    Raises:
        ValueError: no motions, motions at different frame rates, or bad ``names`` /
            ``floor_size``.
    """
    motions = as_motions(motions, "write_gltf")
    fps = float(motions[0].fps)
    for i, m in enumerate(motions):
        if abs(m.fps - fps) > 1e-6 * fps:
            raise ValueError(_fps_message(fps, m, i))
    if names is None:
        names = [f"walker{i:03d}" for i in range(len(motions))]
    names = [str(n) for n in names]
    if len(names) != len(motions):
        raise ValueError(f"names has {len(names)} entries, expected one per motion "
                         f"({len(motions)})")
    if len(set(names)) != len(names):
        raise ValueError("names must be unique")
    with SceneWriter(floor_size) as scene:
        for motion, name in zip(motions, names, strict=True):
            scene.add(motion, name)
        return scene.save(path)


class SceneWriter:
    """A crowd scene built one character at a time: :func:`write_gltf` for crowds that are not
    held in memory at once.

    :meth:`add` turns a take into its character (nodes, skin, body, animation channels) and
    appends its animation data (the file's bulk) to a spill, so only the document's JSON part
    grows with the crowd; :meth:`save` writes the ``.glb`` with its binary chunk streamed from
    the spill. The bytes are those :func:`write_gltf` writes for the same takes and names.

    Args:
        floor_size: as for :func:`write_gltf`.
        spill_dir: folder of the spill, an anonymous temporary file there (gone when the
            writer is closed, or the process ends); ``None`` keeps the animation in memory.

    Use it as a context manager (or call :meth:`close`).
    """

    def __init__(self, floor_size: float | None = None,
                 spill_dir: str | os.PathLike | None = None) -> None:
        if floor_size is not None and not floor_size > 0:
            raise ValueError(f"floor_size must be a positive number of metres, got {floor_size}")
        self.floor_size = floor_size
        spill: BinaryIO = (io.BytesIO() if spill_dir is None
                           else tempfile.TemporaryFile(dir=spill_dir))
        self.builder = _Builder(spill)
        self.scene_nodes: list[int] = []
        self.layouts: list[tuple[Skeleton, int, tuple]] = []  # (skeleton, ibm, geometry)
        self.time_accessors: dict[int, int] = {}
        self.anim = g.Animation(name="crowd")
        self.fps: float | None = None  # the first take's
        self.names: set[str] = set()
        self.xz_lo = np.full(2, np.inf)  # root x, z extent so far (the floor's)
        self.xz_hi = np.full(2, -np.inf)

    def __enter__(self) -> SceneWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Drop the spill (its file, where it has one)."""
        self.builder.spill.close()

    def add(self, motion: Motion, name: str) -> None:
        """Character ``len(added)``: ``motion`` (at the first take's frame rate) as ``name``
        (unique). Raises ``ValueError`` otherwise."""
        if not isinstance(motion, Motion):
            raise TypeError(f"expected a Motion, got a {type(motion).__name__}")
        ci = len(self.names)
        if self.fps is None:
            self.fps = float(motion.fps)
        fps = self.fps
        if abs(motion.fps - fps) > 1e-6 * fps:
            raise ValueError(_fps_message(fps, motion, ci))
        name = str(name)
        if name in self.names:
            raise ValueError("names must be unique")
        self.names.add(name)
        builder = self.builder
        sk = motion.skeleton
        key = next((k for k, (s, _, _) in enumerate(self.layouts)
                    if s.same_layout(sk, atol=1e-9)), None)
        if key is None:
            key = len(self.layouts)
            self.layouts.append((sk, builder.inverse_bind_matrices(sk),
                                 builder.body_geometry(sk)))
        _, ibm, geom = self.layouts[key]
        rot, trans, rot_joints, trans_joints = _joint_tracks(motion)
        xz = trans[:, 0, [0, 2]]
        self.xz_lo = np.minimum(self.xz_lo, xz.min(axis=0))
        self.xz_hi = np.maximum(self.xz_hi, xz.max(axis=0))

        # A group node per character, so importers (Blender) make one armature per character;
        # the skinned mesh node stays at the scene root (its parents' transforms would be
        # ignored by the skin anyway).
        group = len(builder.gltf.nodes)
        base = group + 1
        builder.gltf.nodes.append(g.Node(name=name, children=[base]))
        for j, jname in enumerate(sk.names):
            builder.gltf.nodes.append(g.Node(
                name=f"{name}_{jname}",
                translation=[float(v) for v in sk.offsets[j]],
                children=[base + k for k in sk.children(j)],
            ))
        skin = len(builder.gltf.skins)
        builder.gltf.skins.append(g.Skin(name=name, inverseBindMatrices=ibm, skeleton=base,
                                         joints=list(range(base, base + sk.num_joints))))
        material = builder.material(f"{name}_material", _character_colour(ci))
        mesh = len(builder.gltf.meshes)
        attrs, indices = geom
        builder.gltf.meshes.append(g.Mesh(name=f"{name}_body", primitives=[
            g.Primitive(attributes=g.Attributes(**attrs), indices=indices, material=material)]))
        body = len(builder.gltf.nodes)
        builder.gltf.nodes.append(g.Node(name=f"{name}_body", mesh=mesh, skin=skin))
        self.scene_nodes += [group, body]

        T = motion.num_frames
        if T not in self.time_accessors:
            times = np.arange(T, dtype=np.float64) / fps
            self.time_accessors[T] = builder.data_accessor(times.astype(np.float32)[:, None],
                                                           "SCALAR", minmax=True)
        t_acc = self.time_accessors[T]
        anim = self.anim
        for path_name, joints, values in (("translation", trans_joints, trans),
                                          ("rotation", rot_joints, rot)):
            if len(joints) == 0:
                continue
            block = np.ascontiguousarray(values[:, joints].transpose(1, 0, 2), dtype=np.float32)
            accs = builder.data_accessors(block, "VEC3" if path_name == "translation" else "VEC4")
            for j, acc in zip(joints, accs, strict=True):
                anim.samplers.append(g.AnimationSampler(input=t_acc, output=acc,
                                                        interpolation=g.ANIM_LINEAR))
                anim.channels.append(g.AnimationChannel(
                    sampler=len(anim.samplers) - 1,
                    target=g.AnimationChannelTarget(node=base + int(j), path=path_name)))

    def save(self, path: str | os.PathLike) -> Path:
        """The floor under the characters added, then the ``.glb`` written atomically to
        ``path`` (once: the writer is spent). Returns the path."""
        if not self.names:
            raise ValueError("write_gltf needs at least one Motion, got an empty sequence")
        builder = self.builder
        centre = (self.xz_lo + self.xz_hi) / 2
        size = (float(self.floor_size) if self.floor_size is not None
                else float((self.xz_hi - self.xz_lo).max()) + 2)
        self.scene_nodes.insert(0, builder.floor(centre, size))
        if self.anim.channels:
            builder.gltf.animations.append(self.anim)
        builder.gltf.scenes.append(g.Scene(name="crowd", nodes=self.scene_nodes))
        builder.gltf.scene = 0
        return builder.save(Path(path))


def _fps_message(fps: float, m: Motion, i: int) -> str:
    return (f"all motions must share one frame rate: motions[0] is at {fps:g} fps but "
            f"motions[{i}] ({m.name!r}) is at {m.fps:g} fps; resample first")


def read_gltf_summary(path: str | os.PathLike) -> dict:
    """Counts and time range of a ``.glb`` (for tests and quick looks).

    Returns:
        ``{"nodes", "meshes", "skins", "materials", "animations", "channels", "samplers"}``
        counts, ``"characters"`` (skin names), ``"joints_per_skin"``, ``"animation_names"``
        and ``"time_range"`` ``(start, end)`` in seconds (``(0.0, 0.0)`` without animation).
    """
    gltf = g.GLTF2().load(str(path))
    starts, ends = [], []
    for a in gltf.animations:
        for s in a.samplers:
            acc = gltf.accessors[s.input]
            starts.append(float(acc.min[0]))
            ends.append(float(acc.max[0]))
    return {
        "nodes": len(gltf.nodes),
        "meshes": len(gltf.meshes),
        "skins": len(gltf.skins),
        "materials": len(gltf.materials),
        "animations": len(gltf.animations),
        "animation_names": [a.name for a in gltf.animations],
        "channels": sum(len(a.channels) for a in gltf.animations),
        "samplers": sum(len(a.samplers) for a in gltf.animations),
        "characters": [s.name for s in gltf.skins],
        "joints_per_skin": [len(s.joints) for s in gltf.skins],
        "time_range": (min(starts), max(ends)) if starts else (0.0, 0.0),
    }


# --------------------------------------------------------------------------- kinematics
def _joint_tracks(motion: Motion) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Local joint rotations as quaternions and local translations, for every frame.

    Returns:
        rotations ``(T, J, 4)`` as ``x, y, z, w`` (sign-continuous over time), translations
        ``(T, J, 3)`` in metres, and the indices of the joints with rotation channels and
        with position channels.
    """
    sk = motion.skeleton
    rot_idx, rot_axis, pos_idx, has_pos = sk.channel_index_tables()
    ch = motion.channels
    T, C = ch.shape
    padded = np.concatenate([ch, np.zeros((T, 1))], axis=1)
    half = np.deg2rad(padded[:, np.where(rot_idx >= 0, rot_idx, C)]) / 2  # (T, J, 3)
    # q_k = (sin(θ_k/2) e_axis, cos(θ_k/2)); R = R_0 R_1 R_2  <=>  q = q_0 ⊗ q_1 ⊗ q_2.
    onehot = np.eye(3)[rot_axis]  # (J, 3, 3)
    qs = np.concatenate([np.sin(half)[..., None] * onehot, np.cos(half)[..., None]], axis=-1)
    q = _qmul(_qmul(qs[:, :, 0], qs[:, :, 1]), qs[:, :, 2])  # (T, J, 4)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    if T > 1:  # same hemisphere frame to frame, so component-wise interpolation is fine too
        flip = np.sign(np.sum(q[1:] * q[:-1], axis=-1))
        flip[flip == 0] = 1
        q[1:] *= np.cumprod(flip, axis=0)[..., None]
    pos = padded[:, np.where(pos_idx >= 0, pos_idx, C)]  # (T, J, 3)
    trans = np.where(pos_idx >= 0, pos, sk.offsets)
    rot_joints = np.flatnonzero((rot_idx >= 0).any(axis=1))
    return q, trans, rot_joints, np.flatnonzero(has_pos)


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of ``(..., 4)`` quaternions stored ``x, y, z, w``."""
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    v = aw * bv + bw * av + np.cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def _character_colour(i: int) -> tuple[float, float, float]:
    """A distinct, saturated colour per character (golden-ratio hue steps)."""
    return colorsys.hsv_to_rgb((0.07 + 0.618034 * i) % 1.0, 0.65, 0.9)


# --------------------------------------------------------------------------- glTF builder
class _Builder:
    """One glTF document and its binary blob, assembled buffer view by buffer view: the
    animation data (one shared view) appended to ``spill`` as it comes, every other view's
    bytes kept (the bodies, the floor: small)."""

    def __init__(self, spill: BinaryIO) -> None:
        self.gltf = g.GLTF2(asset=g.Asset(version="2.0", generator="torchtexture.crowd.gltf"))
        self.gltf.buffers.append(g.Buffer(byteLength=0))
        self.blobs: dict[int, bytes] = {}  # view -> its bytes, but for the data view
        self.spill = spill  # the data view's bytes
        self.data_offset = 0
        self.data_view = self.view(b"")  # byteLength fixed up in save()

    def view(self, data: bytes, target: int | None = None) -> int:
        """A buffer view of ``data``; its offset in the buffer is fixed in :meth:`save`."""
        self.gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=0,
                                                  byteLength=len(data), target=target))
        i = len(self.gltf.bufferViews) - 1
        self.blobs[i] = data
        return i

    def accessor(self, view: int, offset: int, arr: np.ndarray, kind: str,
                 minmax: bool = False, component: int = _FLOAT) -> int:
        acc = g.Accessor(bufferView=view, byteOffset=offset, componentType=component,
                         count=int(arr.shape[0]), type=kind)
        if minmax:
            acc.min = [float(v) for v in arr.min(axis=0)]
            acc.max = [float(v) for v in arr.max(axis=0)]
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def data_accessors(self, block: np.ndarray, kind: str, minmax: bool = False) -> list[int]:
        """Accessors for ``block[i]`` (each ``(count, width)`` float32), one shared view."""
        data = np.ascontiguousarray(block, dtype=np.float32)
        start = self.data_offset
        self.spill.write(data.tobytes())
        self.data_offset += data.nbytes
        stride = data[0].nbytes
        return [self.accessor(self.data_view, start + i * stride, data[i], kind, minmax)
                for i in range(data.shape[0])]

    def data_accessor(self, arr: np.ndarray, kind: str, minmax: bool = False) -> int:
        return self.data_accessors(arr[None], kind, minmax)[0]

    def material(self, name: str, rgb: tuple[float, float, float], rough: float = 0.8) -> int:
        pbr = g.PbrMetallicRoughness(baseColorFactor=[*map(float, rgb), 1.0], metallicFactor=0.0,
                                     roughnessFactor=rough)
        self.gltf.materials.append(g.Material(name=name, pbrMetallicRoughness=pbr))
        return len(self.gltf.materials) - 1

    def inverse_bind_matrices(self, sk: Skeleton) -> int:
        """Accessor of ``(J, 4, 4)`` column-major inverse bind matrices of the rest pose."""
        ibm = np.tile(np.eye(4, dtype=np.float32), (sk.num_joints, 1, 1))
        ibm[:, 3, :3] = -sk.rest_positions()  # column-major: translation in the 4th column
        ibm = ibm.reshape(-1, 16)
        return self.accessor(self.view(ibm.tobytes()), 0, ibm, "MAT4")  # own view: IBM usage

    def body_geometry(self, sk: Skeleton) -> tuple[dict[str, int], int]:
        """Attribute accessors and index accessor of the body mesh in the rest (bind) pose."""
        pos, nrm, joints, idx = _bone_prisms(sk)
        out = {}
        for key, arr, kind in (("POSITION", pos, "VEC3"), ("NORMAL", nrm, "VEC3")):
            view = self.view(arr.tobytes(), g.ARRAY_BUFFER)
            out[key] = self.accessor(view, 0, arr, kind, minmax=key == "POSITION")
        comp = g.UNSIGNED_BYTE if sk.num_joints <= 256 else g.UNSIGNED_SHORT
        jarr = np.zeros((len(pos), 4), dtype=np.uint8 if comp == g.UNSIGNED_BYTE else np.uint16)
        jarr[:, 0] = joints
        out["JOINTS_0"] = self.accessor(self.view(jarr.tobytes(), g.ARRAY_BUFFER), 0, jarr,
                                        "VEC4", component=comp)
        warr = np.zeros((len(pos), 4), dtype=np.float32)
        warr[:, 0] = 1.0
        out["WEIGHTS_0"] = self.accessor(self.view(warr.tobytes(), g.ARRAY_BUFFER), 0, warr,
                                         "VEC4")
        iarr = idx.astype(np.uint16 if len(pos) < 65536 else np.uint32).reshape(-1, 1)
        comp = g.UNSIGNED_SHORT if iarr.dtype == np.uint16 else g.UNSIGNED_INT
        indices = self.accessor(self.view(iarr.tobytes(), g.ELEMENT_ARRAY_BUFFER), 0, iarr,
                                "SCALAR", component=comp)
        return out, indices

    def floor(self, centre: np.ndarray, size: float) -> int:
        """A grey quad at y = 0, ``size`` metres square around ``centre`` (x, z)."""
        h = size / 2
        x0, x1, z0, z1 = centre[0] - h, centre[0] + h, centre[1] - h, centre[1] + h
        pos = np.array([[x0, 0, z0], [x1, 0, z0], [x1, 0, z1], [x0, 0, z1]], dtype=np.float32)
        nrm = np.tile(np.array([0, 1, 0], dtype=np.float32), (4, 1))
        idx = np.array([0, 2, 1, 0, 3, 2], dtype=np.uint16).reshape(-1, 1)  # faces +Y
        attrs = {
            "POSITION": self.accessor(self.view(pos.tobytes(), g.ARRAY_BUFFER), 0, pos, "VEC3",
                                      minmax=True),
            "NORMAL": self.accessor(self.view(nrm.tobytes(), g.ARRAY_BUFFER), 0, nrm, "VEC3"),
        }
        indices = self.accessor(self.view(idx.tobytes(), g.ELEMENT_ARRAY_BUFFER), 0, idx,
                                "SCALAR", component=g.UNSIGNED_SHORT)
        material = self.material("floor", (0.55, 0.55, 0.52), rough=1.0)
        self.gltf.meshes.append(g.Mesh(name="floor", primitives=[
            g.Primitive(attributes=g.Attributes(**attrs), indices=indices, material=material)]))
        self.gltf.nodes.append(g.Node(name="floor", mesh=len(self.gltf.meshes) - 1))
        return len(self.gltf.nodes) - 1

    def save(self, path: Path) -> Path:
        """The ``.glb`` written to ``path`` atomically, chunk by chunk, the data view streamed
        from the spill.

        The layout is the one :meth:`pygltflib.GLTF2.save_to_bytes` gives (the views packed
        in index order, each padded to the alignment; the JSON chunk padded with spaces so
        the binary chunk starts aligned), so the bytes are those of pygltflib's own writer,
        without the whole blob in memory (a few copies of it, there)."""
        align = self.gltf.required_alignment()
        offset = 0
        for i, view in enumerate(self.gltf.bufferViews):
            if i == self.data_view:
                view.byteLength = self.data_offset
            view.buffer, view.byteOffset = 0, offset
            offset += view.byteLength + -view.byteLength % align
        self.gltf.buffers = [g.Buffer(byteLength=offset)]
        json_blob = self.gltf.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8")
        json_blob += b" " * (-(_GLB_HEADER + len(json_blob)) % align)
        length = _GLB_HEADER + 2 * _CHUNK_HEADER + len(json_blob) + offset

        def write(tmp: Path) -> None:
            with tmp.open("wb") as fh:
                fh.write(g.MAGIC + struct.pack("<II", g.GLTF_VERSION, length))
                fh.write(struct.pack("<I", len(json_blob)) + g.JSON.encode("utf-8"))
                fh.write(json_blob)
                fh.write(struct.pack("<I", offset) + g.BIN.encode("utf-8"))
                for i, view in enumerate(self.gltf.bufferViews):
                    if i == self.data_view:
                        self.spill.flush()
                        self.spill.seek(0)
                        shutil.copyfileobj(self.spill, fh, 1 << 20)
                    else:
                        fh.write(self.blobs[i])
                    fh.write(b"\0" * (-view.byteLength % align))

        return atomic_write(path, write)


def _bone_prisms(sk: Skeleton) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Tapered hexagonal prisms from each parent joint to its child, in the rest pose.

    Returns:
        positions ``(V, 3)``, normals ``(V, 3)`` float32, the joint of each vertex ``(V,)``
        (the bone's parent joint) and triangle indices ``(F * 3,)``.
    """
    rest = sk.rest_positions()
    child = np.array([j for j in range(1, sk.num_joints)
                      if np.linalg.norm(sk.offsets[j]) > _MIN_BONE], dtype=np.int64)
    parent = np.asarray(sk.parents)[child]
    p0, p1 = rest[parent], rest[child]  # (B, 3)
    d = p1 - p0
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    d = d / length
    # A unit u perpendicular to d (via the axis least aligned with d), v = d x u: u x v = d.
    helper = np.eye(3)[np.argmin(np.abs(d), axis=-1)]
    u = np.cross(d, helper)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    v = np.cross(d, u)
    r0 = np.clip(0.22 * length, 0.018, 0.055)  # (B, 1)
    r1 = 0.7 * r0
    if len(child):  # the bone reaching highest (the head) gets a head-sized prism
        top = np.argmax(p1[:, 1])
        r0[top], r1[top] = 0.085, 0.07
    n = _SIDES
    ang = 2 * np.pi * np.arange(n) / n
    radial = (np.cos(ang)[None, :, None] * u[:, None] + np.sin(ang)[None, :, None] * v[:, None])
    ring0 = p0[:, None] + r0[:, None] * radial  # (B, n, 3)
    ring1 = p1[:, None] + r1[:, None] * radial
    nxt = np.roll(np.arange(n), -1)
    # sides: quad k = ring0[k], ring0[k+1], ring1[k+1], ring1[k] with outward normal
    side = np.stack([ring0, ring0[:, nxt], ring1[:, nxt], ring1], axis=2)  # (B, n, 4, 3)
    mid = ang + np.pi / n
    side_n = (np.cos(mid)[None, :, None] * u[:, None] + np.sin(mid)[None, :, None] * v[:, None])
    side_n = np.broadcast_to(side_n[:, :, None], side.shape)
    B = len(child)
    pos = np.concatenate([side.reshape(B, 4 * n, 3), ring1, ring0], axis=1)  # (B, 6n, 3)
    nrm = np.concatenate([side_n.reshape(B, 4 * n, 3),
                          np.broadcast_to(d[:, None], (B, n, 3)),
                          np.broadcast_to(-d[:, None], (B, n, 3))], axis=1)
    quad = (4 * np.arange(n))[:, None] + np.array([0, 1, 2, 0, 2, 3])  # (n, 6)
    fan = np.arange(1, n - 1)[:, None] + np.array([0, 0, 1])  # (n-2, 3) without centre
    fan[:, 0] = 0
    cap1 = 4 * n + fan  # +d cap: ccw seen from +d
    cap0 = 5 * n + fan[:, [0, 2, 1]]  # -d cap: reversed
    tri = np.concatenate([quad.reshape(-1), cap1.reshape(-1), cap0.reshape(-1)])
    idx = (tri[None] + (6 * n) * np.arange(B)[:, None]).reshape(-1)
    vjoint = np.repeat(parent, 6 * n)
    return (pos.reshape(-1, 3).astype(np.float32), nrm.reshape(-1, 3).astype(np.float32),
            vjoint, idx)
