"""Property tests over random skeletons (random channel orders per joint, 3- and 6-channel
joints, End Sites) and random channel values; seeded and bounded for CI."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from torchtexture import Motion, Skeleton, read_bvh, write_bvh
from torchtexture.analysis.bands import decompose, max_bands
from torchtexture.motion.features import FeatureSpec

PROPS = settings(max_examples=40, derandomize=True, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture,
                                        HealthCheck.too_slow])
ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]


@st.composite
def motions(draw: st.DrawFn, max_joints: int = 8) -> Motion:
    n = draw(st.integers(1, max_joints))
    names, parents, offsets, chans, ends = [], [], [], [], []
    for j in range(n):
        # parents-first in depth-first order (as a BVH file lists joints): the parent is on
        # the path from the root to the previous joint, and never an End Site
        path = []
        k = j - 1
        while k >= 0:
            if not ends[k]:
                path.append(k)
            k = parents[k]
        parent = -1 if j == 0 else draw(st.sampled_from(path))
        end = j > 0 and draw(st.booleans()) and draw(st.booleans())
        rot = tuple(f"{a}rotation" for a in draw(st.sampled_from(ORDERS)))
        pos = tuple(f"{a}position" for a in draw(st.sampled_from(ORDERS)))
        six = j == 0 or draw(st.integers(0, 4)) == 0
        if end:
            ch: tuple[str, ...] = ()
        elif six:
            ch = pos + rot if draw(st.booleans()) else rot + pos
        else:
            ch = rot
        names.append(f"j{parent}_End" if end else f"j{j}")
        parents.append(parent)
        offsets.append(draw(st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3)))
        chans.append(ch)
        ends.append(end)
    skel = Skeleton(tuple(names), tuple(parents), np.asarray(offsets), tuple(chans), tuple(ends))
    frames = draw(st.integers(2, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    values = np.zeros((frames, skel.num_channels))
    for i, c in enumerate(skel.channels):
        values[:, i] = rng.uniform(-1.0, 1.0, frames) if c.kind == "position" else \
            rng.uniform(-179.0, 179.0, frames)
    return Motion(skel, values, fps=float(draw(st.sampled_from([24, 30, 60, 120]))), scale=1.0)


@PROPS
@given(m=motions())
def test_write_read_round_trip(m, tmp_path_factory):
    path = write_bvh(m, tmp_path_factory.mktemp("rt") / "m.bvh")
    back = read_bvh(path, scale=1.0)
    assert back.skeleton.names == m.skeleton.names
    assert back.skeleton.joint_channels == m.skeleton.joint_channels
    assert back.skeleton.is_end_site == m.skeleton.is_end_site
    np.testing.assert_allclose(back.channels, m.channels, atol=1e-4)
    np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-6)


@PROPS
@given(m=motions())
def test_encode_decode_reproduces_positions(m):
    spec = FeatureSpec.from_motions([m])
    table, start = spec.encode(m)
    back = spec.decode(torch.as_tensor(table), m.fps, start=start, scale=m.scale)
    np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-6)


@PROPS
@given(x=st.integers(0, 2**31), frames=st.integers(1, 300), dofs=st.integers(1, 5),
       k=st.integers(1, 6))
def test_bands_sum_to_the_signal(x, frames, dofs, k):
    k = min(k, max_bands(frames))
    sig = np.random.default_rng(x).normal(0, 10, (frames, dofs)).cumsum(0)
    b = decompose(sig, k)
    assert b.shape == (k, frames, dofs)
    np.testing.assert_allclose(b.sum(0), sig, atol=1e-8 * max(1.0, np.abs(sig).max()))


@PROPS
@given(m=motions(max_joints=4))
def test_resample_to_the_same_rate_is_the_identity(m):
    np.testing.assert_array_equal(m.resample(m.fps).channels, m.channels)


@PROPS
@given(m=motions())
def test_limb_fk_matches_the_skeletons_fk(m):
    """Limb FK (closed-form Euler matrices grouped by order, levels as slices) gives every
    joint where the skeleton's own FK puts it, whatever the channel orders and position
    channels."""
    from torchtexture.motion.limbs import Limbs, limb_kinematics

    spec = FeatureSpec.from_motions([m])
    table, start = spec.encode(m)
    joints = list(range(m.skeleton.num_joints))[::-1]
    limbs = Limbs.of(spec, joints)
    pos, rot = limb_kinematics(spec, limbs, torch.as_tensor(table), m.fps, start=start)
    want = m.positions()[:, list(limbs.joints)]
    np.testing.assert_allclose(pos.numpy(), want, atol=1e-6)


@PROPS
@given(m=motions(), seed=st.integers(0, 2**31))
def test_limb_points_and_their_written_out_gradient_match_autograd(m, seed):
    """``limb_points`` (FK with its gradient written out as torques) gives the points and the
    gradients autograd gives through ``limb_kinematics``, on random skeletons, with a root
    correction and a start pose, whatever the channel orders and position channels."""
    from torchtexture.motion.limbs import Limbs, limb_kinematics, limb_points

    spec = FeatureSpec.from_motions([m])
    table, start = spec.encode(m)
    limbs = Limbs.of(spec, list(range(m.skeleton.num_joints)))
    rng = np.random.default_rng(seed)
    L = len(limbs.joints)
    joints = [0, *rng.integers(0, L, 4).tolist()]
    local = torch.as_tensor(rng.uniform(-0.3, 0.3, (len(joints), 3)))
    T = table.shape[0]
    weights = torch.as_tensor(rng.normal(size=(T, len(joints), 3)))
    off0 = torch.as_tensor(rng.normal(0, 0.1, (T, 3)))
    pose = torch.as_tensor([0.7, -1.3, 0.4], dtype=torch.float64)

    def run(fn):
        x = torch.as_tensor(table).clone().requires_grad_(True)
        off = off0.clone().requires_grad_(True)
        pts = fn(x, off)
        (pts * weights).sum().backward()
        return pts.detach(), x.grad, off.grad

    def by_autograd(x, off):
        pos, rot = limb_kinematics(spec, limbs, x, m.fps, root_offset=off, start_pose=pose,
                                   path_table=x.detach())
        idx = torch.as_tensor(joints)
        return pos[..., idx, :] + (rot[..., idx, :, :] @ local[..., None])[..., 0]

    def written(x, off):
        return limb_points(spec, limbs, x, m.fps, joints, local, root_offset=off,
                           start_pose=pose, path_table=x.detach())

    for a, b in zip(run(by_autograd), run(written), strict=True):
        np.testing.assert_allclose(b.numpy(), a.numpy(), rtol=1e-7, atol=1e-9)


def test_limb_points_fall_back_on_repeated_axes_and_read_a_table_of_constants():
    """A joint turning ``Z X Z`` (repeated axis) goes through autograd's FK and gives what
    ``limb_kinematics`` gives; a take with no moving DOF still has a root path."""
    from torchtexture.motion.limbs import Limbs, limb_kinematics, limb_points

    six = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    skel = Skeleton(("root", "a", "a_End"), (-1, 0, 1),
                    np.array([[0.0, 0.0, 0.0], [0.0, 0.4, 0.0], [0.0, 0.3, 0.1]]),
                    (six, ("Zrotation", "Xrotation", "Zrotation"), ()), (False, False, True))
    rng = np.random.default_rng(0)
    values = rng.uniform(-60, 60, (5, skel.num_channels))
    values[:, :3] = rng.uniform(-0.5, 0.5, (5, 3))
    m = Motion(skel, values, fps=30.0, scale=1.0)
    spec = FeatureSpec.from_motions([m])
    table = torch.as_tensor(spec.encode(m)[0]).requires_grad_(True)
    limbs = Limbs.of(spec, [1])
    local = torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.2, 0.3]], dtype=torch.float64)
    pts = limb_points(spec, limbs, table, m.fps, [0, 1], local)
    pos, rot = limb_kinematics(spec, limbs, table, m.fps)
    want = pos[..., [0, 1], :] + (rot[..., [0, 1], :, :] @ local[..., None])[..., 0]
    torch.testing.assert_close(pts, want)
    still = Motion(skel, np.repeat(values[:1], 4, axis=0), fps=30.0, scale=1.0)
    spec0 = FeatureSpec.from_motions([still])
    table0 = torch.as_tensor(spec0.encode(still)[0])
    assert table0.shape[-1] == 0
    root, heading = spec0.root_path(table0, 30.0)
    np.testing.assert_allclose(root[:, 1].numpy(), spec0.constants[0])
