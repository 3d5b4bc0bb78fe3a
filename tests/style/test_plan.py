"""Foot plans: builders, the timeline they imply, the JSON format and bad plans."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from torchtexture import StyleModel
from torchtexture.analysis.phases import (
    BOTH_FLAT,
    FLIGHT,
    LEFT_FLAT,
    LEFT_TOE,
    RIGHT_FLAT,
    RIGHT_TOE,
)
from torchtexture.style.plan import HEEL_LIFT, Footfall, FootPlan, PlanError


@pytest.fixture(scope="module")
def model(cmu_path):
    from torchtexture import read_bvh

    return StyleModel().fit([read_bvh(cmu_path("35_01")), read_bvh(cmu_path("35_02"))])


def _steps(plan: FootPlan) -> np.ndarray:
    pos = np.array([f.position for f in plan.footfalls])
    return np.linalg.norm(np.diff(pos, axis=0), axis=1)


def test_straight_plan_alternates_feet_at_the_style_step_length(model):
    plan = model.plan("straight", steps=12, seed=0)
    feet = [f.foot for f in plan.footfalls]
    assert len(feet) == 12 and all(a != b for a, b in zip(feet, feet[1:], strict=False))
    g = model.gait_
    along = np.diff([f.position[1] for f in plan.footfalls])
    assert np.all(np.abs(along - g.step_length) < 4 * g.step_length_std + 1e-9)
    assert along.std() > 0  # drawn per step: steps still vary
    lat = {f.foot: np.sign(f.position[0]) for f in plan.footfalls}
    assert lat["left"] != lat["right"]  # the feet on either side of the path
    assert plan.path is not None and plan.path.shape == (plan.frames, 3)
    assert np.all(np.diff(plan.path[:, 1]) > 0)  # the root heads along +Z
    for f in plan.footfalls:
        assert f.start <= f.heel_off <= f.end


def test_step_options_override_the_style(model):
    plan = model.plan("straight", steps=6, step_length=0.5, cadence=120, seed=1)
    np.testing.assert_allclose(np.diff([f.position[1] for f in plan.footfalls]), 0.5)
    starts = [f.start for f in plan.footfalls]
    # the walker is mid-stride at frame 0: the first footfall is down, the second strikes
    # after the 0.3-s lead-in, then a step every 15 frames (120 steps/min at 30 fps)
    assert starts[:2] == [0, 9]
    assert np.all(np.abs(np.diff(starts[1:]) - 15) <= 1)


def test_a_walking_plan_has_a_foot_down_on_every_frame(model):
    """Mid-stride from frame 0, and every footfall lasts until the other foot strikes: the
    plan itself puts no frame in flight (a walk has none)."""
    for kind, kw in (("straight", {}), ("circle", {"radius": 3.0}), ("in-place", {})):
        for seed in range(5):
            plan = model.plan(kind, steps=12, seed=seed, **kw)
            down = np.zeros(plan.frames, dtype=bool)
            for f in plan.footfalls:
                down[f.start:f.end] = True
            assert down.all(), (kind, seed, np.flatnonzero(~down))


def test_circle_plan_keeps_its_radius(model):
    plan = model.plan("circle", steps=16, radius=3.0, seed=0)
    centre = np.array([-3.0, 0.0])  # default: turning towards -X
    r = np.array([np.linalg.norm(f.position - centre) for f in plan.footfalls])
    assert np.all(np.abs(r - 3.0) < 0.2)
    assert abs(plan.footfalls[-1].heading) > 0.5  # the feet turn with the path


def test_in_place_takes_tiny_steps(model):
    plan = model.plan("in-place", steps=10, seed=0)
    assert np.all(_steps(plan) < 0.3)
    assert np.all(np.abs(np.diff([f.position[1] for f in plan.footfalls])) <= 0.05 + 1e-9)


def test_plan_sized_by_seconds(model):
    plan = model.plan("straight", seconds=4.0, seed=0)
    assert plan.frames == 120


def test_timeline_implied_by_footfalls():
    ff = (Footfall("right", 0, 10, 14, np.zeros(2), 0.0),
          Footfall("left", 14, 24, 28, np.array([0.1, 0.7]), 0.0))
    lab = FootPlan(ff, 30, 30.0).labels()
    assert (lab[:10] == RIGHT_FLAT).all() and (lab[10:14] == RIGHT_TOE).all()
    assert (lab[14:24] == LEFT_FLAT).all() and (lab[24:28] == LEFT_TOE).all()


def test_from_timeline_reads_footfalls_from_phases():
    lab = np.array([RIGHT_FLAT] * 10 + [RIGHT_TOE] * 3 + [LEFT_FLAT] * 9 + [LEFT_TOE] * 4)
    T = len(lab)
    centre = {"left": np.tile([0.1, 1.0], (T, 1)), "right": np.tile([-0.1, 0.3], (T, 1))}
    yaw = {"left": np.zeros(T), "right": np.full(T, 0.1)}
    plan = FootPlan.from_timeline(lab, centre, yaw, 30.0)
    r, left = plan.footfalls
    assert (r.foot, r.start, r.heel_off, r.end) == ("right", 0, 10, 13)
    assert (left.foot, left.start, left.heel_off, left.end) == ("left", 13, 22, 26)
    np.testing.assert_allclose(left.position, [0.1, 1.0])
    assert r.heading == pytest.approx(0.1)


def test_from_timeline_closes_short_flights_with_the_foot_down_before():
    """A flight of at most ``max_flight`` frames between footfalls of the two feet: the foot
    down before it stays down on its toe until the other strikes. Longer ones, one the
    timeline starts or ends with, stay flights; between two footfalls of one foot, it stays
    down through it: one footfall."""
    from torchtexture.analysis.phases import FLIGHT

    lab = np.array([FLIGHT] * 2 + [RIGHT_FLAT] * 8 + [RIGHT_TOE] * 3 + [FLIGHT] * 4
                   + [LEFT_FLAT] * 9 + [LEFT_TOE] * 4 + [FLIGHT] * 5 + [RIGHT_FLAT] * 6
                   + [FLIGHT] * 2 + [RIGHT_FLAT] * 6 + [FLIGHT] * 3)
    T = len(lab)
    centre = {"left": np.tile([0.1, 1.0], (T, 1)), "right": np.tile([-0.1, 0.3], (T, 1))}
    yaw = {"left": np.zeros(T), "right": np.zeros(T)}
    plan = FootPlan.from_timeline(lab, centre, yaw, 30.0, max_flight=4)
    r, left, r2 = plan.footfalls
    assert (r.foot, r.start, r.heel_off, r.end) == ("right", 2, 10, 17)  # toe down 13..16
    assert (left.foot, left.start, left.end) == ("left", 17, 30)  # the 5-frame flight stays
    assert (r2.foot, r2.start, r2.end) == ("right", 35, 49)  # down through its 2-frame lift
    heel, toe = plan.contacts()
    down = heel["left"] | toe["left"] | heel["right"] | toe["right"]
    assert not down[:2].any() and not down[-3:].any()
    plain = FootPlan.from_timeline(lab, centre, yaw, 30.0)
    assert plain.footfalls[0].end == 13


def test_from_timeline_keeps_two_footfalls_of_a_foot_the_sample_moved_between_them():
    """A short flight between two footfalls of one foot joins them into one — unless the
    sample moved that foot more than ``max_glide`` (15 cm) from one to the other: then it
    stepped (a hop), and one footfall would pin it at the mean of two places. Between
    footfalls of the two feet the flight is closed however the first foot moved."""
    lab = np.array([RIGHT_FLAT] * 8 + [FLIGHT] * 3 + [RIGHT_FLAT] * 9)
    T = len(lab)
    centre = {"left": np.tile([0.1, 1.0], (T, 1)), "right": np.tile([-0.1, 0.3], (T, 1))}
    yaw = {"left": np.zeros(T), "right": np.zeros(T)}
    (one,) = FootPlan.from_timeline(lab, centre, yaw, 30.0, max_flight=4).footfalls
    assert (one.start, one.end) == (0, 20)
    centre["right"][8:, 1] = np.linspace(0.45, 0.65, T - 8)  # 0.3 → 0.50 m by the landing
    first, second = FootPlan.from_timeline(lab, centre, yaw, 30.0, max_flight=4).footfalls
    assert (first.end, second.start) == (8, 11)
    assert second.position[1] > first.position[1] + 0.15
    assert len(FootPlan.from_timeline(lab, centre, yaw, 30.0, max_flight=4,
                                      max_glide=0.25).footfalls) == 1
    hand = np.array([RIGHT_FLAT] * 8 + [RIGHT_TOE] * 3 + [FLIGHT] * 3 + [LEFT_FLAT] * 9)
    T = len(hand)
    centre = {"left": np.tile([0.1, 1.0], (T, 1)), "right": np.tile([-0.1, 0.3], (T, 1))}
    centre["right"][11:, 1] = np.linspace(0.4, 0.8, T - 11)
    yaw = {"left": np.zeros(T), "right": np.zeros(T)}
    assert FootPlan.from_timeline(hand, centre, yaw, 30.0, max_flight=4).footfalls[0].end == 14


def test_from_timeline_splits_a_footfall_the_sample_glides_through():
    """A right footfall whose sampled foot glides 0.8 m while the left taps in its middle is
    split at the tap: two right footfalls, each where the foot was, the left between; a glide
    of 0.3 m, or no frame of the other foot down inside it, leaves one footfall."""
    lab = np.array([RIGHT_FLAT] * 12 + [BOTH_FLAT] * 3 + [RIGHT_FLAT] * 13)
    T = len(lab)
    centre = {"left": np.tile([0.1, 0.9], (T, 1)), "right": np.tile([-0.1, 0.0], (T, 1))}
    centre["right"][:, 1] = np.linspace(0.0, 0.8, T)
    yaw = {"left": np.zeros(T), "right": np.zeros(T)}
    rights = [f for f in FootPlan.from_timeline(lab, centre, yaw, 30.0).footfalls
              if f.foot == "right"]
    assert [(f.start, f.end) for f in rights] == [(0, 12), (15, 28)]
    assert rights[1].position[1] > rights[0].position[1] + 0.4
    one = FootPlan.from_timeline(lab, centre, yaw, 30.0, max_stray=None).footfalls
    assert [(f.foot, f.start, f.end) for f in one if f.foot == "right"] == [("right", 0, 28)]
    centre["right"][:, 1] = np.linspace(0.0, 0.3, T)  # strays 0.15 m from its mean
    assert len([f for f in FootPlan.from_timeline(lab, centre, yaw, 30.0).footfalls
                if f.foot == "right"]) == 1
    alone = np.array([RIGHT_FLAT] * T)
    centre["right"][:, 1] = np.linspace(0.0, 0.8, T)
    assert len(FootPlan.from_timeline(alone, centre, yaw, 30.0).footfalls) == 1
    with pytest.raises(PlanError, match="max_stray"):
        FootPlan.from_timeline(lab, centre, yaw, 30.0, max_stray=0.0)


def test_from_timeline_lifts_a_heel_the_sample_lifts():
    """A heel rising over 1 cm in the second half of its flat part rolls the foot onto its toe
    from there on: one footfall still, flat for less long; a rise in the first half (landing)
    changes nothing."""
    lab = np.array([RIGHT_FLAT] * 10 + [RIGHT_TOE] * 3 + [LEFT_FLAT] * 9 + [LEFT_TOE] * 4)
    T = len(lab)
    centre = {"left": np.tile([0.1, 1.0], (T, 1)), "right": np.tile([-0.1, 0.3], (T, 1))}
    yaw = {"left": np.zeros(T), "right": np.zeros(T)}
    heel = {"left": np.zeros(T), "right": np.zeros(T)}
    heel["right"][7:10] = [0.02, 0.06, 0.09]  # rises past 5 cm at frame 8, flat part 0..9
    heel["left"][13:15] = 0.08  # the landing: first half of the left's flat part 13..21
    plan = FootPlan.from_timeline(lab, centre, yaw, 30.0, heel_height=heel)
    r, left = plan.footfalls
    assert (r.foot, r.start, r.heel_off, r.end) == ("right", 0, 8, 13)
    assert (left.foot, left.start, left.heel_off, left.end) == ("left", 13, 22, 26)
    plain = FootPlan.from_timeline(lab, centre, yaw, 30.0)
    assert plain.footfalls[0].heel_off == 10
    assert HEEL_LIFT == 0.05  # the default: at 1 cm the frame-7 rise of 2 cm would lift it
    low = FootPlan.from_timeline(lab, centre, yaw, 30.0, heel_height=heel, heel_lift=0.01)
    assert low.footfalls[0].heel_off == 7


def test_from_timeline_ends_a_footfall_when_the_toe_pushes_off_but_leaves_a_foot_down():
    lab = np.array([RIGHT_FLAT] * 10 + [RIGHT_TOE] * 6 + [LEFT_FLAT] * 9 + [LEFT_TOE] * 4)
    T = len(lab)
    centre = {"left": np.tile([0.1, 1.0], (T, 1)), "right": np.tile([-0.1, 0.3], (T, 1))}
    yaw = {"left": np.zeros(T), "right": np.zeros(T)}
    toe = {"left": np.zeros(T), "right": np.zeros(T)}
    toe["right"][13:16] = [0.02, 0.05, 0.08]  # 5 cm up at frame 14: pushed off
    # ... but the timeline has no foot down but the right until the left strikes at 16, so the
    # toe stays down till then (no frame without a foot down where the timeline had one)
    plan = FootPlan.from_timeline(lab, centre, yaw, 30.0, toe_height=toe)
    r, left = plan.footfalls
    assert (r.start, r.heel_off, r.end) == (0, 10, 16)
    assert (left.start, left.heel_off, left.end) == (16, 25, 29)
    # with the trailing toe down past the left's strike (overlap), the push-off ends it
    toe["right"][:] = 0.0
    toe["right"][16:19] = [0.02, 0.05, 0.08]  # up at frame 17, the left down since 16
    plan = FootPlan.from_timeline(lab, centre, yaw, 30.0, overlap=3, toe_height=toe)
    r, left = plan.footfalls
    assert (r.start, r.heel_off, r.end) == (0, 10, 17)
    assert left.start == 16
    heel, toe_ = plan.contacts()
    assert np.all(heel["left"] | toe_["left"] | heel["right"] | toe_["right"])


def test_tidied_merges_near_footfalls_and_drops_taps():
    ffs = (Footfall("right", 0, 8, 10, np.array([0.0, 0.0]), 0.0),
           Footfall("left", 4, 5, 6, np.array([0.2, 0.3]), 0.0),  # a 2-frame tap: dropped
           Footfall("right", 11, 14, 20, np.array([0.01, 0.0]), 0.1),  # 1 frame after: merged
           Footfall("left", 20, 26, 30, np.array([0.2, 0.6]), 0.0))
    plan = FootPlan(ffs, 30, 30.0).tidied()
    got = [(f.foot, f.start, f.heel_off, f.end) for f in plan.footfalls]
    # flat over the first's flat part only: its heel was up from frame 8
    assert got == [("right", 0, 8, 20), ("left", 20, 26, 30)]
    np.testing.assert_allclose(plan.footfalls[0].position, [0.0, 0.0])  # longer flat part
    toe_first = (Footfall("right", 0, 0, 3, np.array([0.05, 0.0]), 0.0),
                 Footfall("right", 4, 9, 12, np.array([0.0, 0.0]), 0.0))
    (f,) = FootPlan(toe_first, 20, 30.0).tidied().footfalls
    assert (f.start, f.heel_off, f.end) == (0, 9, 12)
    np.testing.assert_allclose(f.position, [0.0, 0.0])
    only_taps = FootPlan((Footfall("left", 2, 3, 4, np.array([0.0, 0.0]), 0.0),), 10, 30.0)
    assert only_taps.tidied() is only_taps  # nothing would be left: kept as it is


def test_from_timeline_keeps_a_pushed_off_foot_lifted_while_another_is_down():
    """A toe that rose past the push-off height is not put back down as a flat heel by a
    flat phase later in the same contact run (a flickering timeline) — while the other foot is
    down; with no other foot down, the toe stays down and the run is one footfall."""
    lab = np.array([RIGHT_FLAT] * 6 + [RIGHT_TOE] * 4 + [RIGHT_FLAT] * 3 + [LEFT_FLAT] * 9)
    T = len(lab)
    centre = {"left": np.tile([0.1, 1.0], (T, 1)), "right": np.tile([-0.1, 0.3], (T, 1))}
    yaw = {"left": np.zeros(T), "right": np.zeros(T)}
    toe = {"left": np.zeros(T), "right": np.zeros(T)}
    toe["right"][8:10] = 0.06  # pushed off at frame 8, then the labels say flat again
    plan = FootPlan.from_timeline(lab, centre, yaw, 30.0, toe_height=toe)
    right = [(f.start, f.heel_off, f.end) for f in plan.footfalls if f.foot == "right"]
    assert right == [(0, 13, 13)]  # nothing else was down at 8..9: no frame left without
    # the other foot down over the flicker (its trailing toe, overlap): the push-off holds
    lab2 = np.array([LEFT_FLAT] * 4 + [RIGHT_FLAT] * 6 + [RIGHT_TOE] * 4 + [RIGHT_FLAT] * 3
                    + [LEFT_FLAT] * 9)
    T2 = len(lab2)
    centre2 = {"left": np.tile([0.1, 1.0], (T2, 1)), "right": np.tile([-0.1, 0.3], (T2, 1))}
    yaw2 = {"left": np.zeros(T2), "right": np.zeros(T2)}
    toe2 = {"left": np.zeros(T2), "right": np.zeros(T2)}
    toe2["right"][12:14] = 0.06  # pushed off at frame 12; the left's toe is down 4..15
    plan = FootPlan.from_timeline(lab2, centre2, yaw2, 30.0, overlap=11, toe_height=toe2)
    right = [(f.start, f.heel_off, f.end) for f in plan.footfalls if f.foot == "right"]
    assert right == [(4, 10, 12), (14, 17, 26)]  # (its last flat part trails its toe too)


def test_from_motion_finds_the_takes_steps(model, walk_35_01):
    take = model.prepare(walk_35_01)
    plan = FootPlan.from_motion(take)
    from torchtexture.analysis.phases import detect_contacts

    c = detect_contacts(take)
    assert len(plan.footfalls) == len(c.steps)
    for f, st in zip(plan.footfalls, sorted(c.steps, key=lambda s: (s.start, s.foot)),
                     strict=True):
        assert f.foot == st.foot and f.start == st.start and f.end == st.end
        assert np.linalg.norm(f.position - st.position[[0, 2]]) < 0.05
    from torchtexture.analysis.floor import standing_floor

    # the plan stands where the take's soles do, not at the detector's toe-tip percentile
    assert plan.floor == pytest.approx(standing_floor(take), abs=1e-9)
    assert FootPlan.from_motion(take, floor=0.25).floor == 0.25


def test_json_round_trip(model, tmp_path):
    plan = model.plan("circle", steps=8, radius=2.0, seed=3)
    path = tmp_path / "plan.json"
    plan.to_json(path)
    back = FootPlan.from_json(path)
    assert back.frames == plan.frames and back.fps == plan.fps and back.name == plan.name
    for a, b in zip(plan.footfalls, back.footfalls, strict=True):
        assert (a.foot, a.start, a.heel_off, a.end) == (b.foot, b.start, b.heel_off, b.end)
        np.testing.assert_allclose(a.position, b.position, atol=1e-6)
        assert a.heading == pytest.approx(b.heading, abs=1e-6)
    np.testing.assert_allclose(back.path, plan.path, atol=1e-5)
    assert not list(tmp_path.glob(".*tmp"))


def test_shifted_and_truncated(model):
    plan = model.plan("straight", steps=8, seed=0)
    moved = plan.shifted(2.0, -1.0, math.pi / 2)
    f0, g0 = plan.footfalls[0], moved.footfalls[0]
    # heading +Z turned by 90° heads along +X
    np.testing.assert_allclose(g0.position, [f0.position[1] + 2.0, -f0.position[0] - 1.0],
                               atol=1e-9)
    assert g0.heading == pytest.approx(f0.heading + math.pi / 2)
    cut = plan.truncated(60)
    assert cut.frames == 60 and all(f.end <= 60 for f in cut.footfalls)


def _plan_text(footfalls: list[dict]) -> str:
    lines = ['{"format": "torchtexture.FootPlan", "version": 1, "frames": 40, "fps": 30,',
             ' "footfalls": [']
    lines += [("  " + json.dumps(f) + ",") for f in footfalls]
    lines[-1] = lines[-1].rstrip(",")
    return "\n".join(lines + [" ]}"])


def test_bad_plans_name_the_footfall(tmp_path):
    with pytest.raises(PlanError, match="no footfalls"):
        FootPlan((), 10, 30.0)
    ok = {"foot": "left", "start": 0, "end": 10, "x": 0, "z": 0}
    overlap = {"foot": "left", "start": 5, "end": 15, "x": 0, "z": 0.5}
    p = tmp_path / "overlap.json"
    p.write_text(_plan_text([ok, overlap]))
    with pytest.raises(PlanError, match=r"overlap\.json, line 4: footfall 1 .*overlaps"):
        FootPlan.from_json(p)
    p.write_text(_plan_text([ok, {"foot": "left", "start": 20, "x": 0, "z": 0}]))
    with pytest.raises(PlanError, match=r"line 4: footfall 1: missing end"):
        FootPlan.from_json(p)
    p.write_text(_plan_text([ok, {"foot": "middle", "start": 20, "end": 30, "x": 0, "z": 1}]))
    with pytest.raises(PlanError, match=r"line 4: footfall 1 .*'left' or 'right'"):
        FootPlan.from_json(p)
    p.write_text('{"footfalls": [\n  {"foot": "left",, }\n]}')
    with pytest.raises(PlanError, match=r"line 2: not valid JSON"):
        FootPlan.from_json(p)
    with pytest.raises(PlanError, match="no such plan file"):
        FootPlan.from_json(tmp_path / "missing.json")


def test_unreachable_step_and_short_plan_are_refused(model):
    far = (Footfall("right", 0, 10, 14, np.zeros(2), 0.0),
           Footfall("left", 14, 24, 28, np.array([0.0, 5.0]), 0.0))
    with pytest.raises(PlanError, match="footfall 1 .* more than the legs reach"):
        model.synthesize(1, plan=FootPlan(far, 30, 30.0))
    short = model.plan("straight", steps=4, seed=0)
    with pytest.raises(PlanError, match="covers .* frames"):
        model.synthesize(1, seconds=60, plan=short)
    with pytest.raises(PlanError, match="2 plans for 3 characters"):
        model.synthesize(3, plan=[short, short])
    with pytest.raises(PlanError, match="at least one step"):
        model.plan("straight", steps=0)
    with pytest.raises(PlanError, match="unknown plan"):
        model.plan("zigzag")
    with pytest.raises(PlanError, match="lead_in must be"):
        model.plan("straight", steps=4, lead_in=-0.2)


def test_plans_of_a_style_with_uneven_steps_never_overlap(cmu_path):
    """The funky walk's step times vary widely: a foot still lands after it lifted off."""
    from torchtexture import read_bvh

    funky = StyleModel().fit([read_bvh(cmu_path("131_01"))])
    for seed in range(40):
        plan = funky.plan("straight", steps=12, seed=1000 + seed)  # validates on creation
        for foot in ("left", "right"):
            own = [f for f in plan.footfalls if f.foot == foot]
            assert all(a.end < b.start for a, b in zip(own, own[1:], strict=False))


def test_a_sample_along_a_plan_keeps_to_its_path(model):
    """Raw samples along 10-s straight and circle plans stay on the plans' paths (their
    velocities follow the path and the drift of the integrated root is taken out: without
    that, a 10-s straight walk wandered up to 0.5 m across)."""
    plans = [model.plan("straight", seconds=10.0, seed=7), model.plan("circle", seconds=10.0,
                                                                        seed=8)]
    syn = model.synthesize(2, seconds=10, seed=3, plan=plans)
    for m, plan in zip(syn.motions, plans, strict=True):
        off = np.linalg.norm(m.root_positions()[:, [0, 2]] - plan.path[:, :2], axis=1)
        assert off.max() < 0.08, off.max()


def test_timeline_plans_leave_no_frame_without_a_foot_down_where_the_timeline_has_one(
        walk_131_01):
    """The funky walk's raw samples jerk their toes up mid-stance; reading those as push-offs
    had left no foot down on 43 % of its timeline plans' frames (its timelines: 9 % flight). A
    plan keeps a foot down wherever the sampled timeline has one, but for the taps too short
    to pin (``tidied``)."""
    from torchtexture.analysis.phases import FLIGHT
    from torchtexture.style.synthesis import timeline_plans

    model = StyleModel().fit(walk_131_01)
    syn = model.synthesize(4, seconds=4, seed=0)
    plans = timeline_plans(model, syn.raw, syn.phases)
    lost = []
    for plan, lab in zip(plans, syn.phases.numpy(), strict=True):
        heel, toe = plan.contacts()
        down = heel["left"] | toe["left"] | heel["right"] | toe["right"]
        want = lab[:plan.frames] != FLIGHT
        lost.append((want & ~down).sum() / want.sum())
    assert max(lost) < 0.03, lost
    # and its short flights between the two feet's footfalls are closed (the funky walk's
    # takes' flights are a foot gliding on the floor) but between two footfalls of a foot the
    # sample moved more than ``max_glide`` (15 cm) between them
    from torchtexture.analysis.phases import mask_runs
    from torchtexture.motion.feet import find_feet
    from torchtexture.style.synthesis import MAX_FLIGHT

    longest = int(round(MAX_FLIGHT * model.fps))
    fd = find_feet(model.spec_.skeleton, model.feet)
    short_flights = opened = 0
    for plan, m, lab in zip(plans, syn.raw, syn.phases.numpy(), strict=True):
        pos, _ = m.world()
        heel, toe = plan.contacts()
        down = {s: heel[s] | toe[s] for s in ("left", "right")}
        for a, b in mask_runs(~(down["left"] | down["right"])):
            if a == 0 or b == plan.frames or b - a > longest:
                continue
            opened += 1
            moved = []
            for s in ("left", "right"):
                c = 0.5 * (pos[:, fd[s].ankle] + pos[:, fd[s].toe])[:, [0, 2]]
                if down[s][a - 1] and down[s][b]:  # one foot's two footfalls
                    moved.append(np.linalg.norm(c[b] - c[a - 1]))
            assert moved and max(moved) > 0.15, (a, b, moved)
        short_flights += sum(1 for a, b in mask_runs(lab[:plan.frames] == FLIGHT)
                      if 0 < a and b < plan.frames and b - a <= longest)
    assert opened < short_flights / 2, (opened, short_flights)  # most are closed
