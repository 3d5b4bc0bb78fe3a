"""Dynamic check: PD tracking in simulation — known answers, a real take, the CLI table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from torchtexture import Motion, read_bvh
from torchtexture.cli import main as cli_main
from torchtexture.data import cmu_take
from torchtexture.physics import PhysicsError, geom_lowest, replay
from torchtexture.physics.dynamics import (
    TrackingParams,
    head_joint,
    reference,
    track,
)
from torchtexture.physics.report import DYNAMIC_TITLE as TABLE_TITLE

RESULT_KEYS = {"name", "seconds", "upright_s", "upright_fraction", "fell", "fall_reason",
               "joint_error_deg", "root_error_m", "root_tilt_deg", "helper_force_n", "helper",
               "timestep", "steps", "realtime"}


def _one_frame(skel, ch):
    return Motion(skel, np.stack([ch, ch]), fps=30.0)


def _box_pitch(humanoid, ch, geom) -> float:
    """Slope (deg) of a foot box's long axis in the pose ``ch``."""
    rep = replay(humanoid, _one_frame(humanoid.skeleton, ch))
    u = rep.geom_xmat[0, geom][:, 0]
    return float(np.degrees(np.arctan2(u[2], np.hypot(u[0], u[1]))))


@pytest.fixture(scope="module")
def standing(skel, humanoid):
    """3 s of one pose with both feet flat on the floor: ankle and toe pitched (Xrotation)
    until each foot box lies flat (the zero pose stands on the balls of the feet), then
    lowered until the lowest point touches the floor."""
    ch = np.zeros(skel.num_channels)
    for side in ("left", "right"):
        f = humanoid.feet[side]
        for j, g in zip((f.ankle, f.toe), humanoid.foot_geoms[side], strict=True):
            c = skel.channel_offset(j) + 2  # Xrotation
            for _ in range(3):  # Newton on the box's slope
                p0 = _box_pitch(humanoid, ch, g)
                ch[c] += 1.0
                p1 = _box_pitch(humanoid, ch, g)
                ch[c] -= 1.0 + p0 / (p1 - p0)
            assert abs(_box_pitch(humanoid, ch, g)) < 1e-6
    rep = replay(humanoid, _one_frame(skel, ch))
    ch[1] -= geom_lowest(humanoid.model, rep.geom_xpos, rep.geom_xmat)[0].min()
    return Motion(skel, np.tile(ch, (91, 1)), fps=30.0, name="standing")


# -------------------------------------------------------------------- known answers
def test_standing_pose_is_held_for_the_whole_duration(standing, humanoid):
    r = track(standing, humanoid)
    assert r.seconds == pytest.approx(3.0)
    assert not r.fell and r.fall_reason == "" and r.upright_s == r.seconds
    assert r.upright_fraction == 1.0 and r.steps == 1500
    assert r.joint_error_deg < 0.1 and r.root_error_m < 0.005 and r.root_tilt_deg < 0.5
    assert r.helper_force_n == 0.0 and not r.helper


def test_without_pd_gains_the_same_pose_falls(standing, humanoid):
    r = track(standing, humanoid, params=TrackingParams(stiffness=0.0))
    assert r.fell and r.fall_reason in ("root", "head")
    assert r.upright_s < 0.6 * r.seconds and r.upright_fraction < 0.6
    assert r.joint_error_deg > 2.0  # the joints sag before it is down
    assert r.steps == round(r.upright_s / r.timestep) + 1  # stopped at the fall


def test_tracking_is_deterministic(standing, humanoid):
    prm = TrackingParams(seconds=0.5, stiffness=0.5)
    a, b = (track(standing, humanoid, params=prm).to_dict() for _ in range(2))
    a.pop("realtime"), b.pop("realtime")
    assert a == b


def test_reference_interpolates_at_constant_velocity(skel, humanoid):
    """A knee turning 3 degrees per frame and a root moving 1 cm per frame: half-way between
    frames the reference is at the half angle and half distance."""
    ch = np.zeros((4, skel.num_channels))
    knee = skel.index("LeftLeg")
    ch[:, skel.channel_offset(knee) + 2] = 3.0 * np.arange(4)
    ch[:, 0] = 0.01 * np.arange(4)
    ref = reference(humanoid, Motion(skel, ch, fps=30.0))
    q = np.empty(humanoid.model.nq)
    ref.at(humanoid.model, 1.5 / 30.0, q)
    adr = dict((j, a) for a, j in humanoid._qpos_map["ball"])[knee]
    angle = 2 * np.degrees(np.arccos(np.clip(abs(q[adr]), 0, 1)))
    assert angle == pytest.approx(4.5, abs=1e-9)
    assert q[1] == pytest.approx(0.015)  # BVH x is MuJoCo y
    assert ref.seconds == pytest.approx(0.1)


def test_head_is_the_highest_joint_named_head(skel):
    assert skel.names[head_joint(skel)] == "Head_End"


# ---------------------------------------------------------------------- a real take
@pytest.fixture(scope="module")
def walk():
    return read_bvh(cmu_take("35_01")).drop_first_frame()  # frame 0 is a T-pose


def test_cmu_take_for_2_seconds_gives_finite_figures(walk):
    r = track(walk, params=TrackingParams(seconds=2.0))
    d = r.to_dict()
    assert set(d) == RESULT_KEYS
    assert r.seconds == pytest.approx(2.0) and 0.0 < r.upright_s <= 2.0
    assert 0.0 < r.upright_fraction <= 1.0
    for key in ("joint_error_deg", "root_error_m", "root_tilt_deg", "realtime"):
        assert np.isfinite(d[key]) and d[key] >= 0, key
    assert r.joint_error_deg < 5.0  # the joints track while it is up
    json.dumps(d)


def test_helper_force_keeps_the_cmu_take_up(walk):
    r = track(walk, params=TrackingParams(seconds=2.0, helper=True))
    assert not r.fell and r.upright_s == pytest.approx(2.0)
    assert r.root_error_m < 0.05 and r.helper_force_n > 0


# ------------------------------------------------------------------------ bad input
def test_bad_input_is_a_clear_error(standing, humanoid, walk):
    with pytest.raises(PhysicsError, match="floor"):
        track(standing, humanoid, floor="auto")
    with pytest.raises(PhysicsError, match="stiffness"):
        track(standing, humanoid, params=TrackingParams(stiffness=-1.0))
    with pytest.raises(PhysicsError, match="fall_fraction"):
        track(standing, humanoid, params=TrackingParams(fall_fraction=1.5))
    with pytest.raises(PhysicsError, match="different skeleton"):
        track(walk, humanoid)


# ----------------------------------------------------------------------------- CLI
def test_cli_check_dynamic_is_a_separate_table_and_json_key(tmp_path, capsys):
    rc = cli_main(["check", str(cmu_take("35_01")), "--dynamic", "--no-plots", "--out",
                   str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0 and TABLE_TITLE in out and "upright s" in out
    assert out.index("phys-err mm") < out.index(TABLE_TITLE)
    data = json.loads((tmp_path / "footskate.json").read_text())
    assert "upright_s" not in data["rows"][0]  # the Phys-Err rows are unchanged
    dyn = data["dynamic"]
    assert dyn["title"] == TABLE_TITLE and len(dyn["rows"]) == 1
    assert set(dyn["rows"][0]) == RESULT_KEYS and dyn["rows"][0]["name"] == "35_01"
    assert dyn["params"]["helper"] is False
