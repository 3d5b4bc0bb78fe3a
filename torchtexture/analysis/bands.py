"""Additive frequency bands with PyWavelets' multiresolution analysis.

``decompose(x, K)`` splits each column of a ``(T, D)`` signal into ``K`` bands, lowest first,
that sum back to the signal to rounding error (the stationary-wavelet MRA is additive by
construction). The stationary transform is circular, so the signal is first extended by odd
(point) reflection at both ends and the result cropped: a take's first and last frames are not
mixed with each other, and value and slope continue through the ends so they are not distorted.
"""

from __future__ import annotations

import numbers

import numpy as np
import pywt

DEFAULT_WAVELET = "sym4"


def max_bands(num_frames: int, wavelet: str = DEFAULT_WAVELET) -> int:
    """Largest band count a signal of ``num_frames`` frames supports."""
    return pywt.dwt_max_level(num_frames, pywt.Wavelet(wavelet).dec_len) + 1


def min_frames(bands: int, wavelet: str = DEFAULT_WAVELET) -> int:
    """Fewest frames a signal needs for ``bands`` bands (the inverse of :func:`max_bands`)."""
    return (pywt.Wavelet(wavelet).dec_len - 1) * 2 ** (bands - 1) if bands > 1 else 1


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
            f"{bands} bands need at least {min_frames(bands, wavelet)} frames with wavelet "
            f"{wavelet!r}; this signal has {T}: use at most {max_bands(T, wavelet)} bands"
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
    # one transform along time for all columns: [approx, detail_level, ..., detail_1], already
    # lowest frequency first (the same values as column by column, several times faster)
    stacked = np.stack(pywt.mra(xp, wavelet, level=level, transform="swt", axis=0))  # (K, Tp, D)
    out = np.ascontiguousarray(stacked[:, margin: margin + T])
    return out[:, :, 0] if squeeze else out


def band_energy(b: np.ndarray) -> np.ndarray:
    """Mean squared value of each band with its mean removed, ``(K, T, D) -> (K, D)``."""
    b = np.asarray(b)
    return ((b - b.mean(axis=1, keepdims=True)) ** 2).mean(axis=1)


def band_limited(b: np.ndarray, reach: int = 1, wavelet: str = DEFAULT_WAVELET) -> np.ndarray:
    """Each band with the frequencies of the bands more than ``reach`` above it removed.

    Band ``k`` of any signal is the output of a band-pass wavelet filter, so re-splitting it
    finds almost nothing in bands ``k + 2`` and up (the filter's stop band: for the CMU takes
    at 30 fps, 4 bands, under 10⁻⁴ of its energy). A band assembled from kernel draws does
    have energy there: a draw moves to another data frame, or adds its kernel noise, from one
    frame to the next, a white jitter of about one kernel width. In the lowest band that jitter
    is tens of times the real takes' top band (the paper's "glitches"), and where a draw moves
    to frames of another take it is a step. This removes it and leaves a real band as it is.
    (``reach = 0``, each band re-split to its own range, would take half the energy of a real
    band 1 or 2 away: neighbouring wavelet bands overlap.)

    Args:
        b: ``(..., K, T, D)`` bands, lowest first.
        reach: bands above its own a band keeps (≥ 1); bands ``K - 1 - reach`` and up are
            returned as they are.
        wavelet: the wavelet the bands were split with.

    Returns:
        ``(..., K, T, D)``, a new float64 array.
    """
    if isinstance(reach, bool) or not isinstance(reach, numbers.Integral) or reach < 1:
        raise ValueError(f"reach must be a whole number ≥ 1, got {reach!r}")
    reach = int(reach)
    b = np.asarray(b, dtype=np.float64)
    out = b.copy()
    *lead, K, T, D = b.shape
    for k in range(K - 1 - reach):
        # what is kept is the lowest band of a split into K - k - reach bands: the finest
        # levels of the wavelet transform do not depend on how many coarser ones follow
        levels = K - k - reach
        x = np.moveaxis(b[..., k, :, :], -2, 0).reshape(T, -1)  # (T, ·): every column at once
        # a take too short for that split is extended by odd reflection, as decompose
        # extends its ends
        short = max(0, min_frames(levels, wavelet) - T)
        if short:
            x = np.pad(x, [(short // 2, short - short // 2), (0, 0)], mode="reflect",
                       reflect_type="odd")
        kept = decompose(x, levels, wavelet)[0][short // 2: short // 2 + T]
        out[..., k, :, :] = np.moveaxis(kept.reshape(T, *lead, D), 0, -2)
    return out
