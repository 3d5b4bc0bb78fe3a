"""Frequency bands: additive to 1e-9, undistorted ends, band order, limits."""

from __future__ import annotations

import numpy as np
import pytest

from torchtexture.analysis.bands import band_energy, decompose, max_bands
from torchtexture.motion.features import FeatureSpec


@pytest.fixture(scope="module")
def table(walk_35_01):
    m = walk_35_01.drop_first_frame()
    spec = FeatureSpec.from_motions([m])
    return spec, spec.encode(m)[0]


@pytest.mark.parametrize("K", [1, 2, 4, 6])
def test_bands_sum_back_on_real_dofs(table, K):
    spec, x = table
    b = decompose(x, K)
    assert b.shape == (K, *x.shape)
    assert np.abs(b.sum(axis=0) - x).max() < 1e-9


@pytest.mark.parametrize("T", [17, 64, 100, 333])
def test_bands_sum_back_any_length(T):
    x = np.random.default_rng(T).normal(size=(T, 3)).cumsum(axis=0)
    K = min(4, max_bands(T))
    assert np.abs(decompose(x, K).sum(axis=0) - x).max() < 1e-9
    one = decompose(x[:, 0], K)
    assert one.shape == (K, T) and np.allclose(one, decompose(x, K)[:, :, 0])


def test_ends_not_distorted():
    """A trend plus a slow swing lands in the lowest band right up to both ends."""
    T = 300
    t = np.arange(T)
    x = 0.05 * t + 3.0 * np.sin(2 * np.pi * t / 120 + 1.0)
    b = decompose(x, 4)
    detail = np.abs(b[1:]).max(axis=0)
    # vs an amplitude of 3 and a trend of 15 (mirroring the ends would put 0.2 there)
    assert detail[40:-40].max() < 1e-3
    assert detail[:40].max() < 0.02 and detail[-40:].max() < 0.02
    # the first and last frames are not mixed with each other
    assert abs(b[0, 0] - x[0]) < 0.02 and abs(b[0, -1] - x[-1]) < 0.02


def test_band_order_lowest_first(table):
    spec, x = table
    hip = x[:, spec.column("LeftUpLeg.Xrotation")]
    b = decompose(hip, 4)
    # band 0 holds the walk itself (about 1 Hz); each higher band is rougher and smaller
    rough = [np.abs(np.diff(bk)).mean() / (np.abs(bk - bk.mean()).mean() + 1e-12) for bk in b]
    assert rough == sorted(rough)
    e = band_energy(b[:, :, None])[:, 0]
    assert e.shape == (4,)
    assert e[0] > 0.95 * e.sum()
    assert np.isclose(band_energy(b[:, :, None]).sum(), e.sum())


def test_band_limits():
    with pytest.raises(ValueError, match="at least 1"):
        decompose(np.zeros(50), 0)
    with pytest.raises(ValueError, match="use at most"):
        decompose(np.zeros(20), 6)
    assert max_bands(358) == 6
    assert decompose(np.zeros((50, 0)), 3).shape == (3, 50, 0)  # no DOFs: no bands to fill
