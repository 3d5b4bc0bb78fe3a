"""Gait statistics measured from the floor the feet stand on."""

from __future__ import annotations

import numpy as np

from torchtexture import read_bvh
from torchtexture.analysis.floor import standing_floor
from torchtexture.analysis.gait import gait_statistics
from torchtexture.analysis.phases import detect_contacts


def test_swing_heights_are_above_the_floor_the_soles_stand_on(cmu_path):
    """A swing starts at toe off and ends at heel strike, so its lowest sole point is near the
    floor at both ends. The funky walk's toe tips reach 5-7 cm under its soles' floor, where
    the contact detector puts its reference: measured from there, every swing read 5-7 cm
    high (first and last bins 0.069 / 0.070 m), and refinement lifted the feet by as much."""
    take = read_bvh(cmu_path("131_01"))
    g = gait_statistics([take])
    sh = np.asarray(g.swing_height)
    # the detector's reference is far under the soles' floor
    assert standing_floor(take) - detect_contacts(take).floor > 0.03
    assert abs(sh[0]) < 0.02 and abs(sh[-1]) < 0.02
    assert sh.max() > 0.03  # and the swing itself still lifts the foot


def test_heel_floor_counts_back_from_toe_off_capped_by_the_lift_from_heel_off():
    """The least heel height ``s`` before toe off is the takes' rise there, no more than their
    heel is ``a`` after heel off, and 0 before what the takes measured."""
    from torchtexture.analysis.gait import GaitStats

    g = GaitStats(0.7, 0.0, 0.1, 0.0, 0.55, 0.0, 1.2, 0.8, {"left": 0.0, "right": 0.0}, 0.0,
                  1.3, 0.9, fps=30.0, heel_rise=(0.10, 0.07, 0.05), heel_lift=(0.04, 0.08))
    before = np.array([1, 2, 3, 4]) / 30.0
    np.testing.assert_allclose(g.heel_floor(before), [0.10, 0.07, 0.05, 0.0])
    # a one-frame toe part: 1 frame before toe off is 1 frame after heel off
    np.testing.assert_allclose(g.heel_floor(before[:1], before[:1]), [0.04])
    # a long one: the lift is not measured that far after heel off, so no cap
    np.testing.assert_allclose(g.heel_floor(before[:2], np.array([5, 4]) / 30.0), [0.10, 0.07])
    assert (GaitStats(0.7, 0.0, 0.1, 0.0, 0.55, 0.0, 1.2, 0.8, {}, 0.0, 1.3, 0.9)
            .heel_floor(before) == 0).all()
