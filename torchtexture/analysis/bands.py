"""Additive frequency bands with PyWavelets' multiresolution analysis.

``decompose(x, K)`` splits each column of a ``(T, D)`` signal into ``K`` bands, lowest first,
that sum back to the signal to rounding error (the stationary-wavelet MRA is additive by
construction). The stationary transform is circular, so the signal is first extended by odd
(point) reflection at both ends and the result cropped: a take's first and last frames are not
mixed with each other, and value and slope continue through the ends so they are not distorted.
"""

from __future__ import annotations

import numpy as np
import pywt

DEFAULT_WAVELET = "sym4"


def max_bands(num_frames: int, wavelet: str = DEFAULT_WAVELET) -> int:
    """Largest band count a signal of ``num_frames`` frames supports."""
    return pywt.dwt_max_level(num_frames, pywt.Wavelet(wavelet).dec_len) + 1


def decompose(x: np.ndarray, bands: int, wavelet: str = DEFAULT_WAVELET) -> np.ndarray:
    """Additive band decomposition.

    Args:
        x: ``(T, D)`` or ``(T,)`` signal.
        bands: number of bands ``K >= 1``; ``K - 1`` wavelet levels.
        wavelet: PyWavelets wavelet name.

    Returns:
        ``(K, T, D)`` (or ``(K, T)``), band 0 the smoothest; ``out.sum(0) == x``.
    """
    x = np.asarray(x, dtype=np.float64)
    squeeze = x.ndim == 1
    if squeeze:
        x = x[:, None]
    T = x.shape[0]
    if bands < 1:
        raise ValueError(f"bands must be at least 1, got {bands}")
    if bands == 1:
        out = x[None].copy()
        return out[:, :, 0] if squeeze else out
    if bands > max_bands(T, wavelet):
        raise ValueError(
            f"{bands} bands need at least {pywt.Wavelet(wavelet).dec_len * 2 ** (bands - 2)} "
            f"frames with wavelet {wavelet!r}; this signal has {T}: use at most "
            f"{max_bands(T, wavelet)} bands"
        )
    if x.shape[1] == 0:
        return np.zeros((bands, T, 0))
    level = bands - 1
    block = 2**level
    margin = min(T - 1, pywt.Wavelet(wavelet).dec_len * block)
    total = T + 2 * margin
    extra = (-total) % block
    # Odd reflection (2 x[0] - x[k]) continues value and slope through the ends, so a trend
    # or a take that starts mid-swing gives no spurious detail there (even reflection would
    # put a kink at each end).
    xp = np.pad(x, [(margin, margin + extra), (0, 0)], mode="reflect", reflect_type="odd")
    parts = [pywt.mra(xp[:, d], wavelet, level=level, transform="swt") for d in range(x.shape[1])]
    # parts[d] = [approx, detail_level, ..., detail_1]: already lowest frequency first.
    stacked = np.stack([np.stack(p, axis=0) for p in parts], axis=-1)  # (K, Tp, D)
    out = np.ascontiguousarray(stacked[:, margin: margin + T])
    return out[:, :, 0] if squeeze else out


def band_energy(b: np.ndarray) -> np.ndarray:
    """Mean squared value of each band with its mean removed, ``(K, T, D) -> (K, D)``."""
    b = np.asarray(b)
    return ((b - b.mean(axis=1, keepdims=True)) ** 2).mean(axis=1)
