"""Pure metric functions on arrays, with hand-computed answers."""

from __future__ import annotations

import numpy as np
import pytest

from torchtexture.physics import metrics as M


def test_lowest_point_track_follows_one_material_point():
    # two points: a heel at x=0 and a toe at x=0.2; the heel is lowest, then the toe.
    T = 4
    pts = np.zeros((T, 2, 3))
    pts[:, 1, 0] = 0.2
    pts[:, 0, 2] = [0.0, 0.0, 0.05, 0.05]
    pts[:, 1, 2] = [0.03, 0.03, 0.0, 0.0]
    h, idx, d = M.lowest_point_track(pts)
    assert np.allclose(h, 0.0) and list(idx) == [0, 0, 1, 1]
    assert np.allclose(d, 0.0)  # the switch from heel to toe is not a 0.2 m jump
    pts[:, :, 1] += 0.01 * np.arange(T)[:, None]
    _, _, d2 = M.lowest_point_track(pts, stride=2)
    assert d2.shape == (2,) and np.allclose(d2, 0.02)
    with pytest.raises(ValueError):
        M.lowest_point_track(np.zeros((3, 3)))


def test_contact_needs_two_frames_below_the_height():
    h = np.array([0.01, 0.06, 0.01, 0.01, 0.04])
    assert list(M.contact_pairs(h, 0.05)) == [False, False, True, True]
    assert list(M.contact_pairs(h, 0.05, stride=2)) == [True, False, True]


def test_skating_needs_speed_per_frame_and_as_a_window_mean():
    fps = 20.0
    T = 41
    h = np.zeros(T)
    disp = np.full(T - 1, 0.01)  # 0.2 m/s: never skating
    disp[20] = 0.1  # one 2 m/s spike: its 5-frame (0.25 s) mean is 0.56 m/s
    contact, skating, speed = M.skating(h, disp, fps)
    assert contact.all() and np.isclose(speed[20], 2.0)
    assert list(np.flatnonzero(skating)) == [20]
    disp[20] = 0.05  # 1 m/s spike: the window mean (0.36 m/s) stays under 0.5
    assert not M.skating(h, disp, fps)[1].any()
    h[:] = 0.06  # above 5 cm: no contact, no skating however fast
    assert not M.skating(h, np.full(T - 1, 1.0), fps)[1].any()


def test_ratio_float_penetration():
    assert M.ratio(np.array([True, False, False, True])) == 0.5 and M.ratio(np.array([])) == 0
    assert np.allclose(M.float_height(np.array([0.003, 0.03, -0.01])), [0, 0.03, 0])
    assert np.allclose(M.penetration_depth(np.array([-0.02, 0.01, np.inf])), [0.02, 0, 0])


def test_skate_displacement_is_a_mean_over_contact():
    d = np.array([0.01, 0.03, 0.5])
    assert M.skate_displacement(d, np.array([True, True, False])) == pytest.approx(0.02)
    assert M.skate_displacement(d, np.zeros(3, bool)) == 0.0
    assert M.reference_stride(120.0) == 4 and M.reference_stride(30.0) == 1
    assert M.reference_stride(20.0) == 1


def test_estimate_floor_is_the_median_of_still_points():
    h = np.array([0.010, 0.012, 0.011, 0.3, -0.05])
    v = np.array([0.0, 0.05, 0.02, 3.0, 2.0])
    assert M.estimate_floor(h, v) == pytest.approx(0.011)
    assert M.estimate_floor(h, np.full(5, 5.0), percentile=0) == pytest.approx(-0.05)
    with pytest.raises(ValueError):
        M.estimate_floor(np.array([]), np.array([]))


def test_footfall_sliding():
    centre = np.zeros((10, 2))
    centre[:, 0] = 0.01 * np.arange(10)
    slide, err = M.footfall_sliding(centre, [(0, 5), (5, 10)], np.array([[0, 0], [0.07, 0]]))
    assert np.allclose(slide, [0.04, 0.04])
    assert np.allclose(err, [0.02, 0.012])
    s2, e2 = M.footfall_sliding(centre, [(2, 4)])
    assert np.allclose(s2, 0.01) and np.isnan(e2).all()
    with pytest.raises(ValueError):
        M.footfall_sliding(centre, [(12, 14)])
