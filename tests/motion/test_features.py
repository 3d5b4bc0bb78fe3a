"""DOF features: Motion ⇄ table round trips, heading frame, unwrapping, constant channels."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from torchtexture import read_bvh
from torchtexture.motion.features import ROOT_DERIVED, FeatureSpec, RootStart

CMU_TAKES = ("35_01", "35_02", "131_01", "131_02")


@pytest.mark.parametrize("take", CMU_TAKES)
def test_round_trip_whole_take_within_1mm(take, cmu_path):
    m = read_bvh(cmu_path(take))
    spec = FeatureSpec.from_motions([m])
    table, start = spec.encode(m)
    assert table.shape == (m.num_frames, spec.num_dofs)
    back = spec.decode(table, m.fps, start, scale=m.scale, name=m.name)
    assert back.skeleton.same_layout(m.skeleton)
    err = np.linalg.norm(back.positions() - m.positions(), axis=-1).max()
    assert err < 1e-3
    # rotation channels unwrapped: a frame-to-frame change never reaches 180 degrees
    rot_cols = [k for k, i in enumerate(spec.modelled) if spec.channels[i] >= 0 and
                m.skeleton.channels[spec.channels[i]].kind == "rotation"]
    assert np.abs(np.diff(table[:, rot_cols], axis=0)).max() <= 180.0


def test_layout_names_and_constants(walk_35_01):
    m = walk_35_01
    spec = FeatureSpec.from_motions([m])
    assert spec.names[:4] == ROOT_DERIVED
    assert "Hips.Xposition" not in spec.names  # the root path is in the derived DOFs
    assert {"LeftUpLeg.Xrotation", "LeftLeg.Xrotation", "Hips.Zrotation"} <= set(spec.dof_names)
    constant = [n for i, n in enumerate(spec.names) if i not in spec.modelled]
    assert "LHipJoint.Zrotation" in constant and "LeftHandIndex1.Xrotation" in constant
    # constants are recorded with their values and restored on decoding
    table, start = spec.encode(m)
    back = spec.decode(table, m.fps, start)
    for name in constant:
        c = spec.channels[spec.names.index(name)]
        assert np.allclose(back.channels[:, c], m.channels[:, c], atol=1e-9)
    assert spec.column("LeftUpLeg.Xrotation") == spec.dof_names.index("LeftUpLeg.Xrotation")
    with pytest.raises(KeyError, match="not a modelled DOF"):
        spec.column("LHipJoint.Zrotation")
    assert FeatureSpec.from_dict(spec.to_dict()).dof_names == spec.dof_names


def test_two_takes_one_spec(cmu_path):
    a, b = read_bvh(cmu_path("35_01")), read_bvh(cmu_path("35_02"))
    spec = FeatureSpec.from_motions([a, b])
    for m in (a, b):
        table, start = spec.encode(m)
        back = spec.decode(table, m.fps, start)
        assert np.abs(back.positions() - m.positions()).max() < 1e-3
    with pytest.raises(ValueError, match="does not have this spec's skeleton"):
        spec.encode(read_bvh(cmu_path("131_01")))


def _turned(m, yaw_deg: float, shift=(0.0, 0.0)):
    """``m`` rotated about the vertical by ``yaw_deg`` and moved by ``shift`` (x, z)."""
    sk = m.skeleton
    order = sk.rotation_order(0)
    rot = [i for i, c in enumerate(sk.channels) if c.joint == 0 and c.kind == "rotation"]
    pos = [next(i for i, c in enumerate(sk.channels)
                if c.joint == 0 and c.kind == "position" and c.axis == a) for a in range(3)]
    ry = Rotation.from_euler("Y", yaw_deg, degrees=True)
    ch = m.channels.copy()
    ch[:, rot] = (ry * Rotation.from_euler(order, ch[:, rot], degrees=True)).as_euler(
        order, degrees=True)
    p = ry.apply(ch[:, pos])
    p[:, 0] += shift[0]
    p[:, 2] += shift[1]
    ch[:, pos] = p
    return m.with_channels(ch)


def test_table_is_in_the_heading_frame(walk_35_01):
    """Turning and moving the whole take changes where it starts, not its DOF table."""
    m = walk_35_01.slice(1)
    spec = FeatureSpec.from_motions([m])
    table, start = spec.encode(m)
    turned = _turned(m, 100.0, shift=(3.0, -2.0))
    t2, s2 = spec.encode(turned)
    assert np.abs(t2 - table).max() < 1e-6
    assert s2.heading == pytest.approx(start.heading + 100.0, abs=1e-6)
    # decoding the original table from the turned start gives the turned take
    back = spec.decode(table, m.fps, s2)
    assert np.abs(back.positions() - turned.positions()).max() < 1e-6
    # the walk goes forward in its heading frame
    fwd = table[:, spec.column("root.forward_velocity")]
    side = table[:, spec.column("root.side_velocity")]
    assert 1.0 < fwd.mean() < 2.0 and abs(side.mean()) < 0.2


def test_integration_straight_line_and_circle(walk_35_01):
    spec = FeatureSpec.from_motions([walk_35_01])
    T, fps = 1201, 120.0
    table = np.tile(spec.constants[list(spec.modelled)], (T, 1))
    table[:, spec.column("root.forward_velocity")] = 1.5
    table[:, spec.column("root.side_velocity")] = 0.0
    table[:, spec.column("root.yaw_rate")] = 0.0
    pos, heading = spec.root_path(torch.as_tensor(table), fps, RootStart(1.0, 2.0, 90.0))
    # heading 90 degrees walks along +x, no drift sideways over 10 s
    assert pos[-1, 0].item() == pytest.approx(1.0 + 1.5 * (T - 1) / fps, abs=1e-9)
    assert pos[-1, 2].item() == pytest.approx(2.0, abs=1e-9)
    assert torch.allclose(heading, torch.full_like(heading, np.pi / 2))
    # a constant yaw rate of 36 deg/s closes a circle after 10 s
    table[:, spec.column("root.yaw_rate")] = 36.0
    pos, heading = spec.root_path(torch.as_tensor(table), fps, RootStart(1.0, 2.0, 0.0))
    assert np.rad2deg(heading[-1].item()) == pytest.approx(360.0, abs=1e-9)
    assert pos[-1, 0].item() == pytest.approx(1.0, abs=1e-2)
    assert pos[-1, 2].item() == pytest.approx(2.0, abs=1e-2)


def test_unwrapping_of_spinning_channels(walk_35_01):
    """A joint and the root turning past ±180 degrees give continuous DOFs."""
    m = walk_35_01.slice(1, 241)
    sk = m.skeleton
    spin = np.linspace(0, 720, m.num_frames)
    ch = m.channels.copy()
    head = sk.channels.index(next(c for c in sk.channels if sk.names[c.joint] == "Head"
                                  and c.bvh_name == "Yrotation"))
    ch[:, head] = (spin + 180) % 360 - 180  # wrapped as a file would store it
    root_rot = [i for i, c in enumerate(sk.channels) if c.joint == 0 and c.kind == "rotation"]
    r = Rotation.from_euler("Y", spin[:, None], degrees=True) * Rotation.from_euler(
        sk.rotation_order(0), ch[:, root_rot], degrees=True)
    ch[:, root_rot] = r.as_euler(sk.rotation_order(0), degrees=True)  # wrapped too
    spun = m.with_channels(ch)
    spec = FeatureSpec.from_motions([spun])
    table, start = spec.encode(spun)
    assert np.abs(np.diff(table[:, spec.column("Head.Yrotation")])).max() < 10
    yaw = table[:, spec.column("root.yaw_rate")]
    assert np.abs(np.diff(yaw)).max() < 2000  # no ±360 deg/frame spikes
    assert np.sum(yaw[:-1]) / m.fps == pytest.approx(720, abs=30)  # 2 turns + the walk's own
    back = spec.decode(table, spun.fps, start)
    assert np.abs(back.positions() - spun.positions()).max() < 1e-6


def test_differentiable_positions_from_table(walk_35_01):
    m = walk_35_01.slice(1, 21)
    spec = FeatureSpec.from_motions([walk_35_01])
    table, start = spec.encode(m)
    t = torch.as_tensor(table).requires_grad_(True)
    pos = spec.positions(t, m.fps, start)
    assert pos.shape == (20, m.skeleton.num_joints, 3)
    assert torch.abs(pos - torch.as_tensor(m.positions())).max() < 1e-6
    pos[-1, 0].sum().backward()
    assert torch.isfinite(t.grad).all() and t.grad[:, 1].abs().sum() > 0  # forward velocity
    batched = spec.positions(torch.stack([t.detach()] * 3), m.fps, start)
    assert batched.shape == (3, 20, m.skeleton.num_joints, 3)
