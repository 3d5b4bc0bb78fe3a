"""The small shared signal helpers."""

from __future__ import annotations

import numpy as np

from torchtexture._signal import moving_average


def test_moving_average_is_centred_and_keeps_edges():
    x = np.array([0.0, 0.0, 3.0, 0.0, 0.0])
    assert np.allclose(moving_average(x, 3), [0, 1, 1, 1, 0])
    assert np.allclose(moving_average(np.ones(4), 5), 1.0)  # edges repeated, not zero
    assert np.allclose(moving_average(x, 1), x)
