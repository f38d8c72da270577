"""Trajectory metrics of the evaluation: the shake's spectral peak and DTW to the demonstrations."""

from __future__ import annotations

import numpy as np

from bayeskino.errors import ValidationError

__all__ = [
    "SHAKE_BAND_HZ",
    "SHAKE_HIGHPASS_HZ",
    "SHAKE_WINDOW_S",
    "band_amplitude",
    "band_power_ratio",
    "dtw_to_nearest",
    "highpass",
    "resample_path",
    "spectral_peak",
]

#: Frequency band of the bartender's shake, Hz.
SHAKE_BAND_HZ: tuple[float, float] = (2.0, 4.0)
#: Cut-off of the high-pass the shake test applies first (half the band's lower edge), Hz: a
#: primitive bent around an obstacle carries a slow bend of about 0.5 Hz under its shake, and
#: that bend, not the shake, would otherwise hold the spectral peak.
SHAKE_HIGHPASS_HZ: float = 1.0
#: Window over which the shake's amplitude is measured (:func:`band_amplitude`), s.
SHAKE_WINDOW_S: float = 1.0


def _butter_sos(rate_hz: float, cutoff_hz: float | tuple[float, float], btype: str) -> np.ndarray:
    from scipy.signal import butter

    return butter(4, cutoff_hz, btype=btype, fs=rate_hz, output="sos")


def _zero_phase(x: np.ndarray, sos: np.ndarray) -> np.ndarray:
    from scipy.signal import sosfiltfilt

    # reflect-padding as long as the signal allows (scipy's default pad needs ~27 samples)
    pad = min(x.shape[0] - 1, 3 * (2 * sos.shape[0] + 1))
    return sosfiltfilt(sos, x, axis=0, padlen=pad)


def _columns(signal: np.ndarray, *, min_len: int = 8) -> np.ndarray:
    x = np.asarray(signal, float)
    if x.ndim == 1:
        x = x[:, None]
    if x.shape[0] < min_len:
        raise ValidationError(f"a spectrum needs at least {min_len} samples, got {x.shape[0]}.")
    return x - x.mean(axis=0)


def highpass(signal: np.ndarray, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth high-pass of a (T,) or (T, J) signal (mean removed first).

    Returns an array of the input's shape (``(T, 1)`` for a 1-D input), in the signal's units.
    """
    if not 0.0 < cutoff_hz < rate_hz / 2:
        raise ValidationError(f"high-pass cut-off {cutoff_hz} Hz must lie in (0, {rate_hz / 2}) Hz (Nyquist).")
    x = _columns(signal)
    return _zero_phase(x, _butter_sos(rate_hz, cutoff_hz, "highpass"))


def band_amplitude(
    signal: np.ndarray,
    rate_hz: float,
    band: tuple[float, float] = SHAKE_BAND_HZ,
    *,
    window_s: float | None = None,
) -> float:
    """RMS amplitude of the oscillation of a (T,) or (T, J) signal within ``band`` (Hz).

    The signal is band-passed (zero-phase 4th-order Butterworth); the amplitude is the root of
    the time-mean of the squared norm over the columns, in the signal's units (rad for joint
    angles). A slow drift or bend under the oscillation does not count, nor does broadband noise
    outside the band.

    Args:
        window_s: if given, the largest RMS over all windows of this length (s; the whole signal
            when it is shorter), so an oscillation that fills only part of the signal (a shake
            inside a whole placing path) is measured at its own strength.
    """
    lo, hi = band
    if not 0.0 < lo < hi < rate_hz / 2:
        raise ValidationError(f"band {band} Hz must satisfy 0 < low < high < {rate_hz / 2} Hz (Nyquist).")
    x = _zero_phase(_columns(signal), _butter_sos(rate_hz, (lo, hi), "bandpass"))
    sq = np.sum(x**2, axis=1)
    if window_s is None:
        return float(np.sqrt(np.mean(sq)))
    if window_s <= 0:
        raise ValidationError(f"window_s must be > 0 s, got {window_s}.")
    w = int(np.clip(round(window_s * rate_hz), 1, sq.size))
    c = np.concatenate([[0.0], np.cumsum(sq)])
    return float(np.sqrt(np.max(c[w:] - c[:-w]) / w))


def _spectrum(signal: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    x = _columns(signal)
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


def spectral_peak(
    signal: np.ndarray, rate_hz: float, *, min_hz: float = 0.5, highpass_hz: float | None = None
) -> float:
    """Frequency (Hz) of the strongest spectral peak above ``min_hz``.

    Args:
        signal: (T,) or (T, J) samples (e.g. joint angles), summed over columns in power.
        rate_hz: sampling rate, Hz.
        min_hz: ignore the slow components below this frequency.
        highpass_hz: if given, high-pass the signal at this cut-off first (:func:`highpass`), so
            a strong slow component cannot leak into the bins above ``min_hz``.
    """
    if highpass_hz is not None:
        signal = highpass(signal, rate_hz, highpass_hz)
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
