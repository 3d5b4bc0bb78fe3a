"""The floor a take stands on: found from its planted feet, the same as the check's
``floor="auto"``, and moved to ``y = 0`` by lowering the root."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import walker

from torchtexture import Motion, Skeleton
from torchtexture.analysis.floor import FloorError, on_floor, standing_floor
from torchtexture.physics import check_report


def _raised(m: Motion, dy: float) -> Motion:
    col = [k for k, c in enumerate(m.skeleton.channels)
           if c.joint == 0 and c.kind == "position" and c.axis == 1][0]
    ch = m.channels.copy()
    ch[:, col] += dy
    return m.with_channels(ch)


def test_the_floor_is_where_the_cmu_feet_stand_and_what_check_finds(walk_35_01):
    """CMU 35_01's planted feet stand a few mm above its y = 0; the estimate follows the take
    up and down exactly, and is the check's own ``floor="auto"`` (its MuJoCo foot boxes are the
    same sole points)."""
    take = walk_35_01.without_reference_frame()
    f = standing_floor(take)
    assert 0.002 < f < 0.015
    assert standing_floor(_raised(take, 0.03)) == pytest.approx(f + 0.03, abs=1e-9)
    assert check_report(take, floor="auto").floor_m == pytest.approx(f, abs=1e-6)
    lowered = on_floor(take, f)
    assert standing_floor(lowered) == pytest.approx(0.0, abs=1e-9)
    assert check_report(lowered, floor="auto").floor_m == pytest.approx(0.0, abs=1e-6)
    # only the root's height moves
    diff = lowered.channels - take.channels
    assert np.count_nonzero(np.abs(diff).max(axis=0)) == 1
    assert np.allclose(lowered.positions()[..., 1], take.positions()[..., 1] - f)
    assert on_floor(take, 0.0) is take


def test_a_take_without_a_root_height_channel_or_frames_is_refused():
    s = walker()
    still = Motion(s, np.zeros((1, s.num_channels)), 30.0, name="one")
    with pytest.raises(FloorError, match="1 frame"):
        standing_floor(still)
    chans = (("Zrotation", "Yrotation", "Xrotation"),) + s.joint_channels[1:]
    fixed = Skeleton(s.names, s.parents, s.offsets, chans, s.is_end_site)
    m = Motion(fixed, np.zeros((4, fixed.num_channels)), 30.0, name="rooted")
    with pytest.raises(FloorError, match="no Yposition channel"):
        on_floor(m, 0.01)
    assert on_floor(m, 0.0) is m
