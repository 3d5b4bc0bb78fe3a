"""Style statistics used by the eval reports."""

from __future__ import annotations

import numpy as np

from torchtexture.analysis.stats import (
    band_energy_table,
    hip_knee_angles,
    nearest_window_distance,
    windows,
)


def test_windows_and_nearest_distance():
    t = np.arange(20.0)[:, None] * np.ones((1, 3))
    w = windows(t, 5, stride=2)
    assert w.shape == (8, 15) and np.array_equal(w[1], t[2:7].ravel())
    assert np.allclose(nearest_window_distance(w, w), 0.0)
    assert np.allclose(nearest_window_distance(w + 0.5, windows(t, 5)), 0.5)  # RMS of 0.5




def test_band_energy_table_is_variance_per_band():
    b = np.stack([np.ones((100, 2)), np.sin(np.linspace(0, 20, 100))[:, None] * [1, 2]])
    e = band_energy_table([b])
    assert np.allclose(e[0], 0.0) and np.isclose(e[1, 1] / e[1, 0], 4.0)


def test_hip_knee_angles_of_a_walk(walk_35_01):
    hk = hip_knee_angles(walk_35_01.drop_first_frame())
    assert hk.shape == (walk_35_01.num_frames - 1, 2)
    assert 25 < np.ptp(hk[:, 0]) < 60 and 50 < np.ptp(hk[:, 1]) < 90  # hip and knee swing
