"""Takes that are not walks: each gives a clear error or a sensible result, in ``info``
(:func:`summarize`) and in ``StyleModel.fit`` — never a traceback from deep inside."""

from __future__ import annotations

import numpy as np
import pytest

from torchtexture import ContactError, StyleModel, StyleModelError
from torchtexture.analysis.info import format_summary, summarize
from torchtexture.analysis.phases import detect_contacts
from torchtexture.cli import main
from torchtexture.motion.bvh import write_bvh


@pytest.fixture(scope="module")
def walk(walk_35_01):
    return walk_35_01.drop_first_frame()


def _take(walk, name, channels, fps=None):
    return walk.with_channels(np.asarray(channels), fps=fps or walk.fps, name=name)


def _standing(walk, frames=360, noise=0.0):
    ch = np.repeat(walk.channels[50:51], frames, axis=0)
    if noise:
        rng = np.random.default_rng(0)
        rot = [i for i, c in enumerate(walk.skeleton.channels) if c.kind == "rotation"]
        ch[:, rot] += rng.normal(0, noise, (frames, len(rot)))
    return _take(walk, "standing", ch)


def _hops(walk, one_foot: bool):
    """Ballistic hops: the body held in one pose (one leg lifted when ``one_foot``), the root
    still for 0.25 s on the floor, then 0.25 s in the air moving 0.4 m forward."""
    pose = walk.channels[50].copy()
    if one_foot:  # the left hip and knee of a swing frame: that foot stays off the floor
        sk = walk.skeleton
        for name in ("LeftUpLeg", "LeftLeg"):
            j = sk.index(name)
            lo = sk.channel_offset(j)
            pose[lo:lo + len(sk.joint_channels[j])] = walk.channels[80, lo:lo + 3]
    fps = walk.fps
    n, period = 480, int(0.5 * fps)
    ch = np.repeat(pose[None], n, axis=0)
    t = np.arange(n) % period / period  # 0..1 in each hop
    hop = np.arange(n) // period
    air = np.clip((t - 0.5) * 2, 0, 1)  # 0 on the floor, 0..1 in the air
    ch[:, 2] += 0.4 * (hop + air)
    ch[:, 1] += 0.3 * 4 * air * (1 - air)  # 30 cm high
    return _take(walk, "hop_one_foot" if one_foot else "jump", ch)


def _root_fixed(walk):
    ch = walk.channels.copy()
    ch[:, [0, 2]] = ch[0, [0, 2]]
    return _take(walk, "treadmill", ch)


def _flight_only(walk):
    """A jump that never lands: the body rises and moves throughout (no still foot)."""
    ch = np.repeat(walk.channels[50:51], 240, axis=0)
    t = np.arange(240) / walk.fps
    ch[:, 2] += 2.0 * t
    ch[:, 1] += 0.5 * np.abs(np.sin(2 * t))
    return _take(walk, "flight", ch)


def test_standing_still_info_and_fit(walk):
    m = _standing(walk)
    s = summarize(m)
    assert s["root_path_m"] == 0.0
    assert s["steps"] == {"left": 1, "right": 1}  # each foot one contact, the take long
    assert s["cadence_steps_per_min"] is None and "n/a steps/min" in format_summary(s)
    format_summary(s)
    with pytest.raises(StyleModelError, match="do not move"):
        StyleModel().fit([m])


def test_standing_with_sensor_noise_fits_one_phase(walk):
    """An idle take (tiny jitter, both feet down, no steps) fits: a one-phase style."""
    m = _standing(walk, noise=0.05)
    s = summarize(m)
    assert s["steps"] == {"left": 1, "right": 1}
    model = StyleModel().fit([m])
    [out] = model.sample(1, seconds=1)
    assert out.num_frames == 30 and np.isfinite(out.channels).all()


def test_one_frame(walk, tmp_path, capsys):
    m = _take(walk, "one", walk.channels[50:51])
    with pytest.raises(ContactError, match="at least 2 frames"):
        detect_contacts(m)
    s = summarize(m)
    assert "at least 2 frames" in s["contacts_error"]
    assert "contacts     none" in format_summary(s)
    path = write_bvh(m, tmp_path / "one.bvh")
    assert main(["info", str(path)]) == 0
    with pytest.raises(StyleModelError, match="needs at least 6 frames"):
        StyleModel().fit([m])


def test_two_frames(walk):
    m = _take(walk, "two", walk.channels[50:52])
    format_summary(summarize(m))
    with pytest.raises(StyleModelError, match="at least 6 frames"):
        StyleModel().fit([m])


def test_jump_without_landing_is_a_clear_error(walk):
    m = _flight_only(walk)
    s = summarize(m)
    assert "no foot contact" in s["contacts_error"]
    with pytest.raises(StyleModelError, match="no foot contact found"):
        StyleModel().fit([m])


@pytest.mark.parametrize("one_foot", [False, True], ids=["jump", "hop on one foot"])
def test_hops(walk, one_foot):
    m = _hops(walk, one_foot)
    s = summarize(m)
    format_summary(s)
    if "contacts_error" not in s:
        assert "flight" in s["phases"]  # the hops' air time
    try:
        model = StyleModel().fit([m])
    except StyleModelError as e:
        assert "cannot fit take" in str(e)
    else:
        [out] = model.sample(1, seconds=2)
        assert np.isfinite(out.channels).all()


def test_walking_backwards(walk):
    m = _take(walk, "backwards", walk.channels[::-1])
    s = summarize(m)
    assert s["steps"]["left"] >= 2 and s["steps"]["right"] >= 2
    assert s["step_length_m"] == pytest.approx(summarize(walk)["step_length_m"], rel=0.1)
    [out] = StyleModel().fit([m]).sample(1, seconds=2)
    assert np.isfinite(out.channels).all()


def test_root_never_moves(walk):
    """A treadmill-like take: the stance foot slides back at walking speed, so it is never
    still: no contacts, named as such."""
    m = _root_fixed(walk)
    s = summarize(m)
    assert s["root_path_m"] == 0.0
    with pytest.raises(StyleModelError, match="cannot fit take 'treadmill'"):
        StyleModel().fit([m])


@pytest.mark.parametrize("fps", [120.0, 24.0])
def test_frame_rates(walk, fps):
    m = walk if fps == 120.0 else walk.resample(fps)
    s = summarize(m)
    assert s["steps"]["left"] >= 2 and s["cadence_steps_per_min"] == pytest.approx(107, abs=8)
    model = StyleModel().fit([m])
    [out] = model.sample(1, seconds=2)
    assert out.fps == 30.0 and out.num_frames == 60
