"""Skeleton and forward kinematics: against scipy joint by joint, batched, dtypes, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from torchtexture import Skeleton
from torchtexture.motion.skeleton import euler_to_matrix


def tiny_skeleton() -> Skeleton:
    """Root (6 ch, XYZ pos + YXZ rot), a 2-axis joint, a 6-channel joint, End Sites."""
    return Skeleton(
        names=("root", "a", "b", "b_End", "c", "c_End"),
        parents=(-1, 0, 1, 2, 0, 4),
        offsets=np.array([[0, 0, 0], [0.1, -0.2, 0.05], [0, -0.4, 0], [0, -0.1, 0.15],
                          [0, 0.3, 0], [0.02, 0.2, 0]], dtype=np.float64),
        joint_channels=(
            ("Xposition", "Yposition", "Zposition", "Yrotation", "Xrotation", "Zrotation"),
            ("Zrotation", "Xrotation"),
            ("Xrotation", "Zrotation", "Yrotation"),
            (),
            ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"),
            (),
        ),
        is_end_site=(False, False, False, True, False, True),
    )


def reference_positions(skel: Skeleton, channels: np.ndarray) -> np.ndarray:
    """World positions ``(T, J, 3)`` by scipy's Rotation, one joint at a time (no torch)."""
    T = channels.shape[0]
    out = np.zeros((T, skel.num_joints, 3))
    for t in range(T):
        world_r: list[Rotation] = []
        for j in range(skel.num_joints):
            order, angles, trans = "", [], skel.offsets[j].copy()
            k = skel.channel_offset(j)
            for name in skel.joint_channels[j]:
                axis, kind = name[0].upper(), name[1:].lower()
                if kind == "rotation":
                    order += axis
                    angles.append(channels[t, k])
                else:
                    trans["XYZ".index(axis)] = channels[t, k]
                k += 1
            # uppercase = intrinsic: R = R_a R_b R_c, the BVH convention
            local = Rotation.from_euler(order, angles, degrees=True) if order else \
                Rotation.identity()
            p = skel.parents[j]
            if p < 0:
                world_r.append(local)
                out[t, j] = trans
            else:
                world_r.append(world_r[p] * local)
                out[t, j] = out[t, p] + world_r[p].apply(trans)
    return out


def random_channels(skel: Skeleton, shape, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ch = np.zeros((*shape, skel.num_channels))
    for i, c in enumerate(skel.channels):
        ch[..., i] = rng.uniform(-179, 179, shape) if c.kind == "rotation" else \
            rng.normal(0, 0.5, shape)
    return ch


def test_fk_matches_scipy_on_tiny_skeleton():
    skel = tiny_skeleton()
    ch = random_channels(skel, (7,))
    got = skel.positions(torch.as_tensor(ch)).numpy()
    assert got.shape == (7, 6, 3)
    assert np.abs(got - reference_positions(skel, ch)).max() < 1e-9


def test_fk_matches_scipy_on_cmu_take(walk_131_01):
    m = walk_131_01.slice(200, 230)
    got = m.positions()
    assert got.shape == (30, m.skeleton.num_joints, 3)
    assert np.abs(got - reference_positions(m.skeleton, m.channels)).max() < 1e-6


def test_cmu_end_sites_and_metres(walk_35_01):
    skel = walk_35_01.skeleton
    pos = walk_35_01.positions()
    ends = [j for j in range(skel.num_joints) if skel.is_end_site[j]]
    assert len(ends) == 7  # two toes, head, two index fingers, two thumbs
    height = pos[10:, :, 1].max(axis=1) - pos[10:, :, 1].min(axis=1)
    assert 1.4 < np.median(height) < 2.0  # an adult, in metres


def test_batched_shapes_and_dtypes():
    skel = tiny_skeleton()
    ch = random_channels(skel, (2, 3, 4))
    ref = reference_positions(skel, ch.reshape(-1, skel.num_channels)).reshape(2, 3, 4, 6, 3)
    for dtype, tol in ((torch.float64, 1e-9), (torch.float32, 2e-5)):
        got = skel.positions(torch.as_tensor(ch, dtype=dtype))
        assert got.dtype == dtype and got.shape == (2, 3, 4, 6, 3)
        assert np.abs(got.double().numpy() - ref).max() < tol
    rot, trans = skel.local_transforms(torch.as_tensor(ch))
    pos, world = skel.forward_kinematics(rot, trans)
    assert rot.shape == (2, 3, 4, 6, 3, 3) and trans.shape == (2, 3, 4, 6, 3)
    assert world.shape == (2, 3, 4, 6, 3, 3)
    eye = torch.eye(3, dtype=torch.float64)
    assert torch.allclose(world @ world.transpose(-1, -2), eye.expand_as(world), atol=1e-12)


def test_end_sites_have_no_channels_and_take_offset():
    skel = tiny_skeleton()
    ch = np.zeros((1, skel.num_channels))
    pos = skel.positions(torch.as_tensor(ch)).numpy()[0]
    # zero angles and root at the origin: positions are summed offsets (c has position channels)
    assert np.allclose(pos[3], [0.1, -0.7, 0.2])
    assert np.allclose(pos[4], [0, 0, 0]) and np.allclose(pos[5], [0.02, 0.2, 0])


def test_fk_gradcheck_float64():
    skel = tiny_skeleton()
    ch = torch.as_tensor(random_channels(skel, (2,), seed=3), dtype=torch.float64)
    ch.requires_grad_(True)
    assert torch.autograd.gradcheck(skel.positions, (ch,), eps=1e-6, atol=1e-6)


def test_gradient_wrt_angles_and_root_translation():
    skel = tiny_skeleton()
    ch = torch.as_tensor(random_channels(skel, (3,), seed=5), dtype=torch.float64)
    ch.requires_grad_(True)
    skel.positions(ch)[..., 3, :].sum().backward()  # tip of the a-b chain
    g = ch.grad
    assert torch.allclose(g[:, :3], torch.ones(3, 3, dtype=torch.float64))  # root translation
    assert (g[:, 3:11].abs() > 0).any()  # root, a and b angles move the tip
    assert torch.all(g[:, 11:] == 0)  # the other branch does not


def test_fk_float32_gradients():
    skel = tiny_skeleton()
    ch = torch.as_tensor(random_channels(skel, (4,)), dtype=torch.float32).requires_grad_(True)
    skel.positions(ch).square().sum().backward()
    assert ch.grad.dtype == torch.float32 and torch.isfinite(ch.grad).all()


@pytest.mark.parametrize("order", ["ZYX", "XZY", "YXZ", "ZX", "Y"])
def test_euler_to_matrix_matches_scipy(order):
    ang = np.random.default_rng(1).uniform(-180, 180, (5, len(order)))
    got = euler_to_matrix(torch.as_tensor(ang), order).numpy()
    assert np.allclose(got, Rotation.from_euler(order, ang, degrees=True).as_matrix(), atol=1e-12)


def test_structure_helpers():
    skel = tiny_skeleton()
    assert skel.num_joints == 6 and skel.num_channels == 17
    assert skel.chain(3) == [0, 1, 2, 3]
    assert skel.children(0) == [1, 4]
    assert list(skel.depth()) == [0, 1, 2, 3, 1, 2]
    assert skel.rotation_order(0) == "YXZ" and skel.rotation_order(1) == "ZX"
    assert skel.channel_offset(4) == 11
    assert Skeleton.from_dict(skel.to_dict()).same_layout(skel)
    with pytest.raises(KeyError, match="no joint named 'zz'"):
        skel.index("zz")


def test_invalid_skeletons():
    with pytest.raises(ValueError, match="parents-first"):
        Skeleton(("a", "b"), (1, -1), np.zeros((2, 3)), ((), ()), (False, False))
    with pytest.raises(ValueError, match="unknown channel"):
        Skeleton(("a",), (-1,), np.zeros((1, 3)), (("Wrotation",),), (False,))
