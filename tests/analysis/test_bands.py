"""Frequency bands: additive to 1e-9, undistorted ends, band order, limits, band limiting."""

from __future__ import annotations

import numpy as np
import pytest

from torchtexture.analysis.bands import (
    band_energy,
    band_limited,
    decompose,
    max_bands,
    min_frames,
)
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

    for K in range(2, 7):  # the fewest frames, as the message says
        assert max_bands(min_frames(K)) == K and max_bands(min_frames(K) - 1) == K - 1
    with pytest.raises(ValueError, match=f"at least {min_frames(4)} frames"):
        decompose(np.zeros(min_frames(4) - 1), 4)


@pytest.mark.parametrize("take", ["35_01", "131_01"])
def test_band_limited_leaves_real_bands_and_takes_white_jitter_out(take, cmu_path):
    """A real take's bands at the models' 30 fps are left as they are (nothing of theirs lies
    two bands up); white noise in the lowest band loses what lies above band 1; the top two
    bands are untouched; each band kept is the lowest of a shallower split."""
    from torchtexture import read_bvh

    m = read_bvh(cmu_path(take)).drop_first_frame().resample(30.0)
    x = FeatureSpec.from_motions([m]).encode(m)[0]
    K = 4
    b = decompose(x, K)
    lim = band_limited(b)
    assert lim.shape == b.shape
    assert np.array_equal(lim[K - 2:], b[K - 2:])
    for k in range(K - 2):
        live = band_energy(b[k][None])[0] > 1e-9
        moved = ((lim[k] - b[k]) ** 2).mean(0)[live] / band_energy(b[k][None])[0][live]
        assert moved.max() < 1e-3, (k, moved.max())
    noise = np.random.default_rng(0).normal(size=(2, K, 300, 3))
    out = band_limited(noise)
    kept = band_energy(out[0, 0][None])[0] / band_energy(noise[0, 0][None])[0]
    assert np.all((kept > 0.1) & (kept < 0.4)), kept  # about a quarter: bands 0 and 1 of white
    for i in range(2):
        for k in range(K - 2):
            assert np.allclose(out[i, k], decompose(noise[i, k], K - k - 1)[0], atol=1e-12)
            assert np.allclose(out[i, k], decompose(noise[i, k], K)[: k + 2].sum(0), atol=1e-9)
    # each character (leading index) alone gives what it gives among others, to the bit
    assert np.array_equal(band_limited(noise[1:]), band_limited(noise)[1:])


@pytest.mark.parametrize("T", [1, 5, 20, 40])
def test_band_limited_takes_any_length(T):
    """Shorter than the split needs (T < 56 for band 0, < 28 for band 1): extended by
    reflection as decompose extends its ends, so a straight line comes back as it was."""
    x = np.random.default_rng(T).normal(size=(4, T, 2))
    assert band_limited(x).shape == (4, T, 2) and np.all(np.isfinite(band_limited(x)))
    ramp = np.zeros((4, T, 2))
    ramp[0] = np.linspace(0.0, 1.0, T)[:, None] * [1.0, -2.0]
    ramp[1] = 0.5 * ramp[0]
    assert np.allclose(band_limited(ramp), ramp, atol=1e-9)
    with pytest.raises(ValueError, match="reach"):
        band_limited(x, reach=0)
    with pytest.raises(ValueError, match="reach"):
        band_limited(x, reach=True)
    assert np.array_equal(band_limited(x, reach=np.int64(1)), band_limited(x))
