"""Motion: fps, resample, slice, reference frame, concatenation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from torchtexture import Motion, read_bvh
from torchtexture.motion.motion import has_reference_frame, unwrap_rotations

CMU_TAKES = ("35_01", "35_02", "131_01", "131_02")


def test_basics(walk_35_01):
    m = walk_35_01
    assert m.num_frames == len(m) == 359
    assert m.fps == pytest.approx(120, rel=1e-4)
    assert m.duration == pytest.approx(359 / 120, rel=1e-4)
    assert m.root_positions().shape == (359, 3)
    assert "35_01" in repr(m)


def test_resample_integer_ratio_keeps_frames(walk_35_01):
    m = walk_35_01
    m30 = m.resample(m.fps / 4)
    assert m30.num_frames == 90
    assert np.array_equal(m30.channels, m.channels[::4])
    assert m30.fps == pytest.approx(30, rel=1e-4)


def test_resample_120_to_30_hz(walk_35_01):
    # the file's Frame Time 0.0083333 s is 120.0005 Hz: still every 4th frame, exactly
    m30 = walk_35_01.resample(30)
    assert m30.fps == 30 and m30.num_frames == 90
    assert np.array_equal(m30.channels, walk_35_01.channels[::4])


def test_resample_non_integer_interpolates_unwrapped(walk_131_01):
    m = walk_131_01
    m50 = m.resample(50)
    assert m50.fps == 50
    assert m50.num_frames == int(np.floor((m.num_frames - 1) / m.fps * 50 + 1e-9)) + 1
    # no blend across a ±180 wrap: a channel that goes 179 -> -179 passes through 180
    ch = np.zeros((3, m.skeleton.num_channels))
    rot = next(i for i, c in enumerate(m.skeleton.channels) if c.kind == "rotation")
    ch[:, rot] = [178, -178, -174]
    w = Motion(m.skeleton, ch, fps=2.0).resample(4.0)
    assert np.allclose(w.channels[:, rot], [178, 180, 182, 184, 186])


def test_slice_and_drop_first_frame(walk_35_01):
    m = walk_35_01
    s = m.slice(10, 20)
    assert s.num_frames == 10 and np.array_equal(s.channels, m.channels[10:20])
    assert s.fps == m.fps and s.skeleton is m.skeleton
    d = m.drop_first_frame()
    assert d.num_frames == 358 and np.array_equal(d.channels[0], m.channels[1])
    with pytest.raises(ValueError, match="empty"):
        m.slice(400)


@pytest.mark.parametrize("take", CMU_TAKES)
def test_has_reference_frame(take, cmu_path):
    m = read_bvh(cmu_path(take))
    expected = take.startswith("35_")  # 35_* start with a reference pose, 131_* do not
    assert has_reference_frame(m) is expected
    assert has_reference_frame(m.drop_first_frame()) is False


def test_has_reference_frame_short_or_still(walk_35_01):
    assert has_reference_frame(walk_35_01.slice(0, 2)) is False
    still = walk_35_01.with_channels(np.repeat(walk_35_01.channels[5:6], 10, axis=0))
    assert has_reference_frame(still) is False


def test_concatenate(cmu_path):
    a = read_bvh(cmu_path("35_01"), skip_first_frame=True)
    b = read_bvh(cmu_path("35_02"), skip_first_frame=True)
    c = Motion.concatenate([a, b])
    assert c.num_frames == a.num_frames + b.num_frames
    assert np.array_equal(c.channels[a.num_frames:], b.channels)
    with pytest.raises(ValueError, match="resample first"):
        Motion.concatenate([a, b.resample(30)])
    other = read_bvh(cmu_path("131_01"))
    with pytest.raises(ValueError, match="skeleton differs"):
        Motion.concatenate([a, other])
    with pytest.raises(ValueError, match="at least one"):
        Motion.concatenate([])


def test_invalid_motions(walk_35_01):
    m = walk_35_01
    with pytest.raises(ValueError, match=r"\(T, 96\)"):
        Motion(m.skeleton, np.zeros((3, 5)), fps=30)
    bad = m.channels[:3].copy()
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match="non-finite value at frame 1, channel 4"):
        Motion(m.skeleton, bad, fps=30)
    with pytest.raises(ValueError, match="fps"):
        replace(m, fps=0.0)
    with pytest.raises(ValueError, match="fps"):
        m.resample(-1)


def test_unwrap_rotations_leaves_positions(walk_35_01):
    m = walk_35_01
    ch = m.channels.copy()
    ch[5, 0] += 720.0  # a position channel: left alone
    rot = next(i for i, c in enumerate(m.skeleton.channels) if c.kind == "rotation")
    ch[5:, rot] += 360.0
    out = unwrap_rotations(m.skeleton, ch)
    assert out[5, 0] == ch[5, 0]
    assert np.allclose(out[:, rot], m.channels[:, rot])
