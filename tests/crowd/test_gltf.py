"""glTF crowd export: structure, Khronos validation and, above all, that the node TRS the file
animates reproduce ``Motion.positions()`` (rotation order, quaternion convention, offsets)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pygltflib
import pytest

from torchtexture import Motion, Skeleton, read_bvh
from torchtexture.crowd.gltf import SceneWriter, read_gltf_summary, write_gltf


@pytest.fixture(scope="module")
def take(cmu_path) -> Motion:
    """60 frames of 35_01 (walk), reference frame dropped."""
    return read_bvh(cmu_path("35_01")).without_reference_frame().slice(0, 60)


def shifted(m: Motion, dx: float, dz: float) -> Motion:
    """A copy of ``m`` walked ``dx``, ``dz`` metres away (root position channels shifted)."""
    ch = m.channels.copy()
    sk = m.skeleton
    pos_idx = sk.channel_index_tables()[2]
    if pos_idx[0, 0] >= 0:
        ch[:, pos_idx[0, 0]] += dx
    if pos_idx[0, 2] >= 0:
        ch[:, pos_idx[0, 2]] += dz
    return m.with_channels(ch)


def odd_skeleton_motion(T: int = 12, seed: int = 0) -> Motion:
    """Every Euler order, 2- and 6-channel joints, a non-root joint with positions, End Sites."""
    rng = np.random.default_rng(seed)
    sk = Skeleton(
        names=("root", "a", "b", "c", "c_End", "d", "d_End"),
        parents=(-1, 0, 1, 2, 3, 0, 5),
        offsets=np.array([[0, 0.9, 0], [0.1, 0.2, 0.05], [0.0, 0.3, 0.1], [0.2, 0.0, -0.1],
                          [0.0, 0.15, 0.0], [-0.1, -0.4, 0.05], [0.0, -0.3, 0.1]]),
        joint_channels=(
            ("Zposition", "Xposition", "Yposition", "Yrotation", "Xrotation", "Zrotation"),
            ("Xrotation", "Zrotation", "Yrotation"),
            ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"),
            ("Yrotation", "Xrotation"),
            (),
            ("Zrotation", "Xrotation", "Yrotation"),
            (),
        ),
        is_end_site=(False, False, False, False, True, False, True),
    )
    ch = rng.uniform(-180, 180, size=(T, sk.num_channels))
    _, _, pos_idx, _ = sk.channel_index_tables()
    pos = pos_idx[pos_idx >= 0]
    ch[:, pos] = rng.uniform(-1, 1, size=(T, len(pos)))
    return Motion(skeleton=sk, channels=ch, fps=30.0, name="odd")


# ----------------------------------------------------------------------- glTF reading
def _load(path: Path) -> tuple[pygltflib.GLTF2, bytes]:
    gltf = pygltflib.GLTF2().load(str(path))
    return gltf, gltf.binary_blob()


def _accessor(gltf: pygltflib.GLTF2, blob: bytes, i: int) -> np.ndarray:
    a = gltf.accessors[i]
    view = gltf.bufferViews[a.bufferView]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[a.type]
    dtype = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}[a.componentType]
    assert not view.byteStride or view.byteStride == width * np.dtype(dtype).itemsize
    off = (view.byteOffset or 0) + (a.byteOffset or 0)
    return np.frombuffer(blob, dtype, a.count * width, off).reshape(a.count, width)


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def world_matrices(gltf: pygltflib.GLTF2, blob: bytes, frame: int | None) -> np.ndarray:
    """World ``(N, 4, 4)`` of every node from its TRS, animated values at ``frame`` (a key
    index; ``None`` for the static TRS)."""
    trs = {}
    for i, n in enumerate(gltf.nodes):
        trs[i] = {"translation": np.array(n.translation or [0, 0, 0], float),
                  "rotation": np.array(n.rotation or [0, 0, 0, 1], float),
                  "scale": np.array(n.scale or [1, 1, 1], float)}
    if frame is not None:
        for anim in gltf.animations:
            for c in anim.channels:
                s = anim.samplers[c.sampler]
                trs[c.target.node][c.target.path] = _accessor(gltf, blob, s.output)[frame]
    local = np.zeros((len(gltf.nodes), 4, 4))
    for i, d in trs.items():
        local[i] = np.eye(4)
        local[i, :3, :3] = _quat_matrix(d["rotation"]) * d["scale"]
        local[i, :3, 3] = d["translation"]
    world = np.full_like(local, np.nan)
    stack = [(r, np.eye(4)) for r in gltf.scenes[gltf.scene].nodes]
    while stack:
        i, parent = stack.pop()
        world[i] = parent @ local[i]
        stack += [(c, world[i]) for c in gltf.nodes[i].children]
    return world


# ----------------------------------------------------------------------------- tests
def test_counts_and_time_range(tmp_path: Path, take: Motion, cmu_path) -> None:
    other = read_bvh(cmu_path("131_01")).slice(0, 90)
    motions = [take, shifted(take, 1.5, 0.0), shifted(take, 0.0, 1.5), other]
    out = write_gltf(motions, tmp_path / "crowd.glb", names=["a", "b", "c", "d"])
    assert out == tmp_path / "crowd.glb" and out.stat().st_size > 0
    s = read_gltf_summary(out)
    J = take.skeleton.num_joints
    # per character: a group node, J joints, a body node; plus the floor
    assert s["nodes"] == 4 * (J + 2) + 1
    assert s["skins"] == 4 and s["characters"] == ["a", "b", "c", "d"]
    assert s["joints_per_skin"] == [J] * 4
    assert s["meshes"] == 5
    assert s["animations"] == 1 and s["animation_names"] == ["crowd"]
    animated = sum(1 for c in take.skeleton.joint_channels if c) + 1  # + root translation
    assert s["channels"] == s["samplers"] == 3 * animated + animated
    lo, hi = s["time_range"]
    assert lo == 0.0
    assert hi == pytest.approx((90 - 1) / other.fps, abs=1e-5)
    assert not [p for p in tmp_path.iterdir() if p.name != "crowd.glb"], "temp file left over"


@pytest.mark.parametrize("frame", [0, 17, 59])
def test_world_positions_match_motion(tmp_path: Path, take: Motion, frame: int) -> None:
    motions = [take, shifted(take, 2.0, -1.0)]
    gltf, blob = _load(write_gltf(motions, tmp_path / "c.glb"))
    world = world_matrices(gltf, blob, frame)
    for skin, m in zip(gltf.skins, motions, strict=True):
        got = world[skin.joints][:, :3, 3]
        np.testing.assert_allclose(got, m.positions()[frame], atol=1e-4)


def test_odd_orders_partial_channels_and_end_sites(tmp_path: Path) -> None:
    m = odd_skeleton_motion()
    gltf, blob = _load(write_gltf([m], tmp_path / "odd.glb"))
    want = m.positions()
    (skin,) = gltf.skins
    for frame in range(m.num_frames):
        world = world_matrices(gltf, blob, frame)
        np.testing.assert_allclose(world[skin.joints][:, :3, 3], want[frame], atol=1e-4)
    targets = {(c.target.node, c.target.path) for c in gltf.animations[0].channels}
    base = skin.joints[0]
    assert targets == {(base, "translation"), (base + 2, "translation")} | {
        (base + j, "rotation") for j in (0, 1, 2, 3, 5)}  # End Sites 4 and 6 are static


def test_quaternions_unit_and_continuous(tmp_path: Path, take: Motion) -> None:
    gltf, blob = _load(write_gltf([take], tmp_path / "q.glb"))
    anim = gltf.animations[0]
    for c in anim.channels:
        if c.target.path == "rotation":
            q = _accessor(gltf, blob, anim.samplers[c.sampler].output)
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)
            assert (np.sum(q[1:] * q[:-1], axis=1) >= 0).all()


def test_skin_binds_rest_pose_and_mesh_is_weighted(tmp_path: Path, take: Motion) -> None:
    gltf, blob = _load(write_gltf([take], tmp_path / "s.glb"))
    world = world_matrices(gltf, blob, None)
    (skin,) = gltf.skins
    ibm = _accessor(gltf, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    np.testing.assert_allclose(world[skin.joints] @ ibm, np.tile(np.eye(4), (len(ibm), 1, 1)),
                               atol=1e-5)
    body = next(n for n in gltf.nodes if n.skin is not None)
    prim = gltf.meshes[body.mesh].primitives[0]
    joints = _accessor(gltf, blob, prim.attributes.JOINTS_0)
    weights = _accessor(gltf, blob, prim.attributes.WEIGHTS_0)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0)
    used = set(np.unique(joints[:, 0]).tolist())
    sk = take.skeleton
    assert not used & {j for j, e in enumerate(sk.is_end_site) if e}  # End Sites carry nothing
    assert len(used) >= 15  # a body, not a few sticks
    pos = _accessor(gltf, blob, prim.attributes.POSITION)
    assert 1.4 < np.ptp(pos[:, 1]) < 2.2  # head to toes, in metres (bind pose: hips at 0)


def test_bad_input(tmp_path: Path, take: Motion) -> None:
    with pytest.raises(ValueError, match="at least one"):
        write_gltf([], tmp_path / "x.glb")
    with pytest.raises(ValueError, match="frame rate"):
        write_gltf([take, take.resample(30)], tmp_path / "x.glb")
    with pytest.raises(ValueError, match="one per motion"):
        write_gltf([take, take], tmp_path / "x.glb", names=["only"])
    with pytest.raises(ValueError, match="unique"):
        write_gltf([take, take], tmp_path / "x.glb", names=["a", "a"])
    with pytest.raises(ValueError, match="floor_size"):
        write_gltf([take], tmp_path / "x.glb", floor_size=0)
    assert not list(tmp_path.iterdir())


def test_scene_writer_streams_what_pygltflib_writes(tmp_path: Path, take: Motion) -> None:
    """One character at a time through a spill file: the bytes of write_gltf, which are the
    bytes pygltflib's own GLB writer gives for the document; a refused character changes
    nothing; the spill leaves no file."""
    motions = [take, shifted(take, 1.5, 0.5), odd_skeleton_motion().resample(take.fps)]
    whole = write_gltf(motions, tmp_path / "a.glb", names=["a", "b", "c"]).read_bytes()
    spill = tmp_path / "spill"
    spill.mkdir()
    with SceneWriter(spill_dir=spill) as scene:
        for m, name in zip(motions, "abc", strict=True):
            scene.add(m, name)
            with pytest.raises(ValueError, match="unique"):
                scene.add(take, name)
        with pytest.raises(ValueError, match="frame rate"):
            scene.add(take.resample(take.fps / 2), "d")
        scene.save(tmp_path / "b.glb")
    assert (tmp_path / "b.glb").read_bytes() == whole
    assert b"".join(pygltflib.GLTF2.load_from_bytes(whole).save_to_bytes()) == whole
    assert not list(spill.iterdir())


def test_khronos_validator(tmp_path: Path, take: Motion, gltf_validator) -> None:
    motions = [take, shifted(take, 1.5, 0.5), odd_skeleton_motion().resample(take.fps)]
    issues = gltf_validator(write_gltf(motions, tmp_path / "v.glb"))
    messages = [(m["code"], m.get("pointer")) for m in issues["messages"]]
    assert issues["numErrors"] == 0, messages
    assert issues["numWarnings"] == 0, messages
