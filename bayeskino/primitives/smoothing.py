"""Smoothing of the generated variants, with a window set by what the demonstrations contain.

The CNMP mean carries sample-to-sample jitter along its phase grid that no demonstration has.
It is small in radians but not in acceleration: its second difference put a shaking variant of
the demos of seed 2 at 1.45x the Gen3's acceleration limit, and the timing's limit scaling then
slowed the shake from 2.7 to 1.9 Hz (73 of 100 trials lost it). A cubic Savitzky-Golay filter
removes the jitter; the question is how wide a window a type can take without damping its own
motion. A fixed fraction of the grid cannot answer it: a long shake with many cycles has few
grid points per cycle.

:func:`signal_band` measures the highest frequency each demonstrated instance carries above its
noise floor, in cycles per segment (so independent of the duration and of the sampling rate);
:func:`smoothing_window` picks the widest window whose frequency response keeps that whole band
of every instance of the type within a tolerance on the grid the variants live on.
:func:`smooth_paths` applies it with the ends kept exact.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bayeskino.containers.primitives import PrimitiveInstance
from bayeskino.errors import ConfigError

__all__ = ["savgol_gain", "signal_band", "smooth_paths", "smoothing_window"]

_MIN_WINDOW = 5  # a cubic fit needs more than 4 points to smooth anything


def signal_band(dq: np.ndarray, *, rel: float = 1e-3, snr: float = 10.0) -> float | None:
    """Highest frequency of a demonstrated path above its noise floor, in cycles per segment.

    The path minus its straight line from start to end (so the net motion adds no edge) is
    Hann-windowed and its power spectrum, summed over joints, is taken with 4x zero padding.
    The band edge is the highest frequency whose power is at least ``rel`` times the peak and
    ``snr`` times the noise floor (the median power over the upper half of the frequencies).
    The Hann main lobe widens the band by about two cycles per segment, on the safe side.

    Args:
        dq: (T, J) samples of one instance at its own uniform rate, rad.
        rel: the lowest power kept, as a fraction of the peak power.
        snr: the lowest power kept, as a multiple of the noise floor.

    Returns:
        The band edge in cycles per segment (multiply by 1/duration for Hz); for a path shorter
        than 8 samples its Nyquist limit (T - 1) / 2; None when the path does not move or is
        noise throughout.
    """
    dq = np.asarray(dq, float)
    n = dq.shape[0]
    if n < 8:  # too short for a spectrum: the most its samples can carry
        return (n - 1) / 2 if np.ptp(dq, axis=0).max() > 0 else None
    ramp = np.linspace(0.0, 1.0, n)[:, None]
    x = dq - dq[0] - ramp * (dq[-1] - dq[0])
    power = (np.abs(np.fft.rfft(x * np.hanning(n)[:, None], n=4 * n, axis=0)) ** 2).sum(axis=1)
    peak = power.max()
    if not peak > 0:
        return None
    floor = np.median(power[power.size // 2 :])
    kept = np.nonzero(power >= max(rel * peak, snr * floor))[0]
    if kept.size == 0:  # nothing stands above the noise
        return None
    return float(kept.max() / (4 * n) * (n - 1))


def savgol_gain(window: int, frequency: np.ndarray) -> np.ndarray:
    """Amplitude response of the cubic Savitzky-Golay smoother of ``window`` points.

    Args:
        window: odd number of points, >= 5.
        frequency: (...,) frequencies in cycles per sample (0 to 0.5).

    Returns:
        (...,) gains |H(f)|; 1 at f = 0.
    """
    from scipy.signal import savgol_coeffs

    c = savgol_coeffs(window, 3)
    k = np.arange(window) - window // 2
    f = np.asarray(frequency, float)[..., None]
    return np.abs(np.exp(-2j * np.pi * f * k) @ c)


def smoothing_window(
    instances: Sequence[PrimitiveInstance],
    num_phase: int,
    *,
    max_window: int,
    tolerance: float = 0.05,
) -> int:
    """The widest cubic Savitzky-Golay window that keeps a type's demonstrated band.

    A window passes when its gain is at least ``1 - tolerance`` at every frequency up to the
    widest :func:`signal_band` of the instances, mapped onto the ``num_phase`` grid
    (band / (num_phase - 1) cycles per sample). Instances that give no band (still, or noise
    only) constrain nothing.

    Args:
        instances: the raw (unaligned) instances of one primitive type.
        num_phase: P, the points of the grid the variants are stored on.
        max_window: the widest window allowed, points (< 5: no smoothing).
        tolerance: the largest amplitude loss allowed inside the band, in (0, 1).

    Returns:
        An odd window in [5, max_window], or 0 when even 5 points would damp the band (or
        ``max_window`` < 5).

    Raises:
        ConfigError: tolerance outside (0, 1) or num_phase < 3.
    """
    if not 0.0 < tolerance < 1.0:
        raise ConfigError(f"smoothing tolerance must be in (0, 1), got {tolerance}.")
    if num_phase < 3:
        raise ConfigError(f"num_phase must be >= 3, got {num_phase}.")
    bands = [b for b in (signal_band(i.dq) for i in instances) if b is not None]
    top = min(max(bands, default=0.0) / (num_phase - 1), 0.5)
    grid = np.linspace(0.0, top, 32)
    limit = min(max_window, num_phase if num_phase % 2 else num_phase - 1)
    best = 0
    for w in range(_MIN_WINDOW, limit + 1, 2):
        if savgol_gain(w, grid).min() < 1.0 - tolerance:
            break
        best = w
    return best


def smooth_paths(dq: np.ndarray, window: int) -> np.ndarray:
    """Cubic Savitzky-Golay smoothing along the phase of (..., P, J) Δθ paths, ends kept exact.

    The start and end errors of the filtered path are removed by a linear ramp, so dq[0] and
    dq[-1] (the endpoint) are unchanged. ``window`` < 5 (or > P) returns the input.
    """
    from scipy.signal import savgol_filter

    dq = np.asarray(dq, float)
    p = dq.shape[-2]
    w = min(window, p if p % 2 else p - 1)
    if w < _MIN_WINDOW:
        return dq
    out = savgol_filter(dq, w | 1, 3, axis=-2)
    ramp = np.linspace(0.0, 1.0, p)[:, None]
    out = out - (1.0 - ramp) * (out[..., :1, :] - dq[..., :1, :]) - ramp * (out[..., -1:, :] - dq[..., -1:, :])
    out[..., 0, :], out[..., -1, :] = dq[..., 0, :], dq[..., -1, :]  # exact, not merely to rounding
    return out
