"""Trajectory metrics of the evaluation: the shake's spectral peak and DTW to the demonstrations."""

from __future__ import annotations

import numpy as np

from bayeskino.errors import ValidationError

__all__ = ["SHAKE_BAND_HZ", "band_power_ratio", "dtw_to_nearest", "resample_path", "spectral_peak"]

#: Frequency band of the bartender's shake, Hz.
SHAKE_BAND_HZ: tuple[float, float] = (2.0, 4.0)


def _spectrum(signal: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(signal, float)
    if x.ndim == 1:
        x = x[:, None]
    if x.shape[0] < 8:
        raise ValidationError(f"a spectrum needs at least 8 samples, got {x.shape[0]}.")
    # cubic detrend: the slow part of a primitive (its blend from start to end) must not leak
    # into the low bins and hide an oscillation riding on it
    t = np.linspace(-1.0, 1.0, x.shape[0])
    basis = np.stack([t**k for k in range(4)], axis=1)
    x = x - basis @ np.linalg.lstsq(basis, x, rcond=None)[0]
    w = np.hanning(x.shape[0])[:, None]
    n_fft = int(2 ** np.ceil(np.log2(4 * x.shape[0])))
    power = (np.abs(np.fft.rfft(x * w, n=n_fft, axis=0)) ** 2).sum(axis=1)
    freqs = np.fft.rfftfreq(n_fft, d=1.0 / rate_hz)
    return freqs, power


def spectral_peak(signal: np.ndarray, rate_hz: float, *, min_hz: float = 0.5) -> float:
    """Frequency (Hz) of the strongest spectral peak above ``min_hz``.

    Args:
        signal: (T,) or (T, J) samples (e.g. joint angles), summed over columns in power.
        rate_hz: sampling rate, Hz.
        min_hz: ignore the slow components below this frequency.
    """
    freqs, power = _spectrum(signal, rate_hz)
    mask = freqs >= min_hz
    return float(freqs[mask][np.argmax(power[mask])])


def band_power_ratio(
    signal: np.ndarray, rate_hz: float, band: tuple[float, float] = SHAKE_BAND_HZ, *, min_hz: float = 0.5
) -> float:
    """Share of the spectral power above ``min_hz`` that lies in ``band`` (0..1)."""
    freqs, power = _spectrum(signal, rate_hz)
    above = freqs >= min_hz
    inband = (freqs >= band[0]) & (freqs <= band[1])
    total = power[above].sum()
    return float(power[inband].sum() / total) if total > 0 else 0.0


def resample_path(path: np.ndarray, num: int) -> np.ndarray:
    """Resample a (T, D) path to ``num`` samples uniformly in sample index (linear)."""
    path = np.asarray(path, float)
    s = np.linspace(0.0, 1.0, path.shape[0])
    u = np.linspace(0.0, 1.0, num)
    return np.stack([np.interp(u, s, path[:, d]) for d in range(path.shape[1])], axis=1)


def dtw_to_nearest(path: np.ndarray, demos: list[np.ndarray], *, num: int = 150) -> tuple[float, int]:
    """DTW distance of a (T, 3) end-effector path to the nearest demonstrated path.

    Both paths are resampled to ``num`` points; dtaidistance's DTW distance (the root of the
    summed squared point distances along the optimal warping path) is divided by sqrt(num), so
    the result is an RMS distance in metres.

    Returns:
        (distance, index of the nearest demonstration).
    """
    from dtaidistance import dtw_ndim

    a = resample_path(path, num)
    dists = [float(dtw_ndim.distance(a, resample_path(d, num), use_c=True)) / np.sqrt(num) for d in demos]
    i = int(np.argmin(dists))
    return dists[i], i
