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
