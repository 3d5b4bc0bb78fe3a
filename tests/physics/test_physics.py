"""Physical check: MuJoCo humanoid built from a Skeleton, replay, known-answer figures."""

from __future__ import annotations

import json

import numpy as np
import pytest
from synthetic import ROT

from torchtexture import ContactError, Motion, Skeleton, read_bvh
from torchtexture.analysis.phases import Step
from torchtexture.cli import main as cli_main
from torchtexture.data import cmu_take
from torchtexture.physics import (
    PhysicsError,
    box_corners,
    build_humanoid,
    bvh_to_mujoco,
    check,
    check_report,
    geom_lowest,
    mujoco_to_bvh,
    replay,
)

CMU_TAKES = ("35_01", "35_02", "131_01", "131_02")


@pytest.fixture(scope="module")
def sole(humanoid, skel):
    """Height of the lowest foot point above the root in the zero pose (from geom poses)."""
    one = Motion(skel, np.zeros((2, skel.num_channels)), fps=30.0)
    rep = replay(humanoid, one)
    low = geom_lowest(humanoid.model, rep.geom_xpos, rep.geom_xmat)
    feet = np.concatenate([humanoid.foot_geoms[s] for s in ("left", "right")])
    assert low[0, feet].min() == pytest.approx(low[0].min())  # the feet are the lowest geoms
    return float(low[0, feet].min())


def standing(skel, sole, frames=30, fps=30.0, height=0.0, slide=0.0) -> Motion:
    """Zero pose with the lowest foot point at ``height``; the root moves ``slide`` m/frame
    along X."""
    ch = np.zeros((frames, skel.num_channels))
    ch[:, 1] = height - sole
    ch[:, 0] = slide * np.arange(frames)
    return Motion(skel, ch, fps=fps, name="synthetic")


# ------------------------------------------------------------------- the humanoid
def test_axes_are_a_proper_rotation():
    v = np.array([[1.0, 2.0, 3.0]])
    assert np.allclose(bvh_to_mujoco(v), [[3.0, 1.0, 2.0]])  # BVH y (up) becomes MuJoCo z
    assert np.allclose(mujoco_to_bvh(bvh_to_mujoco(v)), v)


def test_build_has_free_root_ball_joints_capsules_and_foot_boxes(humanoid, skel):
    import mujoco

    m = humanoid.model
    jt = list(m.jnt_type)
    assert jt[0] == mujoco.mjtJoint.mjJNT_FREE and jt.count(mujoco.mjtJoint.mjJNT_FREE) == 1
    rotating = sum(1 for j in range(1, skel.num_joints) if skel.joint_channels[j])
    assert jt.count(mujoco.mjtJoint.mjJNT_BALL) == rotating
    for side in ("left", "right"):
        g = humanoid.foot_geoms[side]
        assert len(g) == 2 and all(m.geom_type[i] == mujoco.mjtGeom.mjGEOM_BOX for i in g)
    caps = [i for i in range(m.ngeom) if m.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE]
    assert len(caps) >= 7  # hips-legs-shins (x2) + spine + head
    shin = m.geom("bone:LeftLeg>LeftFoot").id
    assert m.geom_size[shin, 1] == pytest.approx(0.45 / 2)  # half length = bone length / 2
    assert m.body_mass.sum() == pytest.approx(70.0)
    assert (m.body_mass[1:] > 0).all() and (m.body_inertia[1:] > 0).all()


@pytest.mark.parametrize("take", CMU_TAKES)
def test_world_joint_positions_equal_fk_on_cmu(take):
    motion = read_bvh(cmu_take(take))
    rep = replay(build_humanoid(motion.skeleton), motion)
    err = np.abs(mujoco_to_bvh(rep.site_xpos) - motion.positions()).max()
    assert err < 1e-5


def test_replay_records_every_frame_of_a_10_second_take():
    """Replay speed is measured by eval/footskate.py; here: it covers the whole take."""
    motion = read_bvh(cmu_take("131_02"))  # 1247 frames at 120 Hz
    rep = replay(build_humanoid(motion.skeleton), motion)
    assert motion.duration > 10.0
    assert rep.site_xpos.shape == (motion.num_frames, motion.skeleton.num_joints, 3)
    assert np.isfinite(rep.geom_xpos).all() and rep.frames_per_second > 0


# -------------------------------------------------------------------- known answers
def test_standing_pose_gives_zeros(skel, humanoid, sole):
    r = check(standing(skel, sole), humanoid=humanoid)
    for key in ("skate_ratio", "penetrate_mm", "float_mm", "skate_mm", "phys_err_mm",
                "max_penetration_mm"):
        assert r[key] == pytest.approx(0.0, abs=1e-6), key
    assert set(r["feet"]) == {"left", "right"}


def test_slide_of_1cm_per_frame_at_30fps_gives_10mm_skate(skel, humanoid, sole):
    r = check(standing(skel, sole, slide=0.01), humanoid=humanoid)
    assert r["skate_mm"] == pytest.approx(10.0, abs=1e-6)
    assert r["feet"]["left"]["skate_mm"] == pytest.approx(10.0, abs=1e-6)
    assert r["skate_ratio"] == 0.0  # 0.3 m/s is below the 0.5 m/s skating speed
    assert r["penetrate_mm"] == pytest.approx(0.0, abs=1e-6)


def test_skate_does_not_depend_on_frame_rate(skel, humanoid, sole):
    r = check(standing(skel, sole, frames=120, fps=120.0, slide=0.0025), humanoid=humanoid)
    assert r["skate_mm"] == pytest.approx(10.0, abs=1e-6)  # the same 0.3 m/s as above


def test_fast_slide_is_skating(skel, humanoid, sole):
    r = check(standing(skel, sole, slide=0.02), humanoid=humanoid)  # 0.6 m/s on the floor
    assert r["skate_ratio"] == pytest.approx(1.0)
    assert r["feet"]["right"]["skate_ratio"] == pytest.approx(1.0)
    assert r["skate_mm"] == pytest.approx(20.0, abs=1e-6)


def test_pushed_2cm_into_the_floor_gives_20mm_penetration_from_mujoco(skel, humanoid, sole):
    rep = check_report(standing(skel, sole, height=-0.02), humanoid=humanoid)
    assert rep.penetrate_mm == pytest.approx(20.0, abs=0.5)
    assert rep.max_penetration_mm == pytest.approx(20.0, abs=0.5)
    assert rep.feet["left"].touch_ratio == 1.0
    assert rep.float_mm == 0.0


def test_penetration_is_read_from_mujoco_contacts(skel, humanoid, sole):
    rep = replay(humanoid, standing(skel, sole, height=-0.02))
    assert np.allclose(rep.foot_contact_dist, -0.02, atol=5e-4)  # MuJoCo's own distances


def test_foot_3cm_above_the_floor_floats_30mm_without_contact(skel, humanoid, sole):
    r = check(standing(skel, sole, height=0.03), humanoid=humanoid)
    assert r["float_mm"] == pytest.approx(30.0, abs=1e-6)
    assert r["penetrate_mm"] == 0.0 and r["max_penetration_mm"] == 0.0
    assert r["feet"]["left"]["touch_ratio"] == 0.0 and r["feet"]["right"]["touch_ratio"] == 0.0


def test_floor_argument_moves_the_floor(skel, humanoid, sole):
    m = standing(skel, sole, height=0.03)
    assert check(m, floor=0.03, humanoid=humanoid)["float_mm"] == pytest.approx(0.0, abs=1e-6)
    assert check(m, floor=0.05, humanoid=humanoid)["penetrate_mm"] == pytest.approx(20, abs=0.5)
    auto = check(m, floor="auto", humanoid=humanoid)
    assert auto["floor_m"] == pytest.approx(0.03, abs=1e-9) and auto["float_mm"] < 1e-6


def test_heel_and_toe_can_touch_the_floor(skel, humanoid):
    """Rolling the foot forward by 40 degrees puts the toe box lowest, back the heel box."""
    m = humanoid.model
    ch = np.zeros((2, skel.num_channels))
    ankle = skel.index("LeftFoot")
    ch[0, skel.channel_offset(ankle) + 2] = 40.0  # Xrotation: toes down
    ch[1, skel.channel_offset(ankle) + 2] = -40.0  # toes up
    rep = replay(humanoid, Motion(skel, ch, fps=30.0))
    heel_box, toe_box = humanoid.foot_geoms["left"]
    low = geom_lowest(m, rep.geom_xpos, rep.geom_xmat)
    assert low[0, toe_box] < low[0, heel_box] - 0.02
    assert low[1, heel_box] < low[1, toe_box] - 0.02
    corners = box_corners(rep.geom_xpos[:, [heel_box]], rep.geom_xmat[:, [heel_box]],
                          m.geom_size[[heel_box]])
    assert np.allclose(corners[..., 2].min(axis=1), low[:, heel_box])


def test_plan_sliding(skel, humanoid, sole):
    m = standing(skel, sole, slide=0.01)
    hum = humanoid
    f = hum.feet["left"]
    start = 0.5 * (m.positions()[0, f.ankle] + m.positions()[0, f.toe])
    plan = [Step("left", 0, 10, start), Step("right", 5, 15, np.zeros(3))]
    r = check(m, plan=plan, humanoid=hum)
    assert r["feet"]["left"]["plan_slide_mm"] == pytest.approx(90.0, abs=1e-6)  # 9 frames
    assert r["feet"]["left"]["plan_error_mm"] == pytest.approx(45.0, abs=1e-6)  # mean 0..9 cm
    assert r["feet"]["right"]["plan_footfalls"] == 1
    assert r["plan_slide_mm"] == pytest.approx(90.0, abs=1e-6)
    with pytest.raises(PhysicsError, match="outside"):
        check(m, plan=[Step("left", 20, 40, start)], humanoid=hum)


def test_real_takes_are_physically_plausible():
    motion = read_bvh(cmu_take("35_01")).drop_first_frame()  # frame 0 is a T-pose
    r = check(motion)
    assert r["penetrate_mm"] < 2.0 and r["float_mm"] < 15.0 and r["skate_mm"] < 15.0
    assert 0.0 < r["skate_ratio"] < 1.0


# ------------------------------------------------------------------------ bad input
def test_skeleton_without_feet_is_a_clear_error():
    skel = Skeleton(("Root", "Arm", "Arm_End"), (-1, 0, 1),
                    np.array([[0, 0, 0], [0.3, 0, 0], [0.3, 0, 0]]),
                    (("Xposition", "Yposition", "Zposition") + ROT, ROT, ()),
                    (False, False, True))
    with pytest.raises(ContactError, match="feet"):
        check(Motion(skel, np.zeros((3, 9)), fps=30.0))


def test_nan_in_a_motion_is_a_clear_error(skel, humanoid, sole):
    m = standing(skel, sole)
    m.channels[3, 4] = np.nan  # slipped past Motion's own check
    with pytest.raises(PhysicsError, match="frame 3, channel 4"):
        check(m, humanoid=humanoid)
    with pytest.raises(ValueError, match="non-finite"):
        Motion(skel, m.channels, fps=30.0)


def test_wrong_number_of_channels_is_a_clear_error(skel, humanoid, sole):
    m = standing(skel, sole)
    object.__setattr__(m, "channels", m.channels[:, :-2])
    with pytest.raises(PhysicsError, match=r"\(T, 36\) was expected"):
        check(m, humanoid=humanoid)


def test_bad_floor_is_a_clear_error(skel, humanoid, sole):
    with pytest.raises(PhysicsError, match="floor"):
        check(standing(skel, sole), floor="sometimes", humanoid=humanoid)


# ----------------------------------------------------------------------------- CLI
def test_cli_check_writes_table_json_and_plot(tmp_path, capsys):
    rc = cli_main(["check", str(cmu_take("35_01")), "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0 and "| 35_01 |" in out and "skate ratio" in out
    data = json.loads((tmp_path / "footskate.json").read_text())
    row = data["rows"][0]
    for key in ("skate_ratio", "penetrate_mm", "float_mm", "skate_mm", "phys_err_mm",
                "max_penetration_mm", "feet"):
        assert key in row
    assert (tmp_path / "35_01_feet.png").stat().st_size > 10_000


def test_cli_check_bad_file_is_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition "
                   "Zposition\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 nan 0\n")
    rc = cli_main(["check", str(bad), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "bad.bvh" in err
    assert cli_main(["check", "--out", str(tmp_path)]) == 2
