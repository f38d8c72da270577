"""The variant smoothing: its window from the demonstrated band, the filter's gain, exact ends."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_filter

from bayeskino.containers.primitives import PrimitiveInstance
from bayeskino.errors import ConfigError
from bayeskino.primitives.smoothing import savgol_gain, signal_band, smooth_paths, smoothing_window

DT = 0.02  # the demonstrations' 50 Hz


def _instance(dq: np.ndarray, state: int = 0) -> PrimitiveInstance:
    n = dq.shape[0]
    return PrimitiveInstance(
        state=state,
        demo=0,
        start=0,
        stop=n,
        phase=np.linspace(0, 1, n),
        dq=dq,
        q0=np.zeros(dq.shape[1]),
        duration=n * DT,
    )


def _shake(duration: float, hz: float, noise: float, seed: int) -> np.ndarray:
    """(T, 2) a reach on joint 0 and a shake of ``hz`` on joint 1 under an envelope, plus noise, rad."""
    u = np.linspace(0.0, 1.0, round(duration / DT))[:, None]
    reach = 0.5 * (3 * u**2 - 2 * u**3)
    shake = 0.035 * np.sin(2 * np.pi * hz * duration * u) * np.sin(np.pi * u) ** 2
    return np.hstack([reach, shake]) + noise * np.random.default_rng(seed).standard_normal((u.size, 2))


@pytest.mark.parametrize("cycles", [2.0, 6.5, 12.0])
def test_signal_band_brackets_the_demonstrated_frequency(cycles: float) -> None:
    """Band edge between the shake's frequency and that plus the Hann main lobe (about 2 cycles) plus the envelope."""
    for seed in range(3):
        dq = _shake(3.0, cycles / 3.0, 5e-4, seed)
        band = signal_band(dq)
        assert band is not None and cycles <= band <= cycles + 4.0, (cycles, band)


def test_signal_band_of_noise_short_and_still_paths() -> None:
    rng = np.random.default_rng(1)
    assert signal_band(1e-3 * rng.standard_normal((100, 3)), snr=1e6) is None  # nothing above the floor
    assert signal_band(np.zeros((50, 3))) is None  # does not move
    assert signal_band(rng.standard_normal((7, 3))) == 3.0  # too short for a spectrum: its Nyquist limit
    assert signal_band(np.zeros((5, 2))) is None
    line = np.linspace(0, 1, 60)[:, None] * np.ones((1, 2))
    assert signal_band(line) is None  # a straight line has nothing beyond its net motion


@pytest.mark.parametrize("window", [5, 9, 15, 21])
def test_savgol_gain_is_the_filter_s_measured_gain(window: int) -> None:
    """The analytic response equals the amplitude ratio of a long filtered sinusoid (interior)."""
    n = 4000
    for f in (0.01, 0.04, 0.08, 0.2):
        x = np.sin(2 * np.pi * f * np.arange(n))
        y = savgol_filter(x, window, 3)[500:-500]
        measured = np.sqrt(2 * np.mean(y**2))
        assert measured == pytest.approx(float(savgol_gain(window, np.array(f))), abs=2e-3)
    assert savgol_gain(window, np.array(0.0)) == pytest.approx(1.0)


def test_window_keeps_the_band_and_is_the_widest_that_does() -> None:
    """A shake of many cycles gets a narrow window, a reach the cap; either way the demonstrated shake keeps 95 %."""
    tol, cap = 0.05, 21
    reach = [_instance(_shake(1.2, 0.0, 5e-4, s)) for s in range(4)]
    assert smoothing_window(reach, 200, max_window=cap, tolerance=tol) == cap
    # the last: 150 points over a 5 s, 3.5 Hz shake, 17.5 cycles at 8.5 points each
    for duration, hz, P, most in ((2.2, 2.7, 200, 15), (4.0, 3.0, 200, 11), (5.0, 3.5, 150, 5)):
        inst = [_instance(_shake(duration, hz, 5e-4, s)) for s in range(4)]
        w = smoothing_window(inst, P, max_window=cap, tolerance=tol)
        assert 0 <= w <= most
        clean = _shake(duration, hz, 0.0, 0)
        u = np.linspace(0.0, 1.0, clean.shape[0])
        grid = np.stack([np.interp(np.linspace(0, 1, P), u, c) for c in clean.T], axis=1)
        kept = np.abs(smooth_paths(grid, w)[:, 1]).max() / np.abs(grid[:, 1]).max()
        assert kept >= 1 - tol, (duration, hz, w, kept)
        band = max(signal_band(i.dq) for i in inst) / (P - 1)
        if w:  # the next wider window would lose more than the tolerance somewhere in the band
            assert savgol_gain(w + 2, np.linspace(0, band, 32)).min() < 1 - tol


def test_window_bad_input() -> None:
    inst = [_instance(_shake(1.0, 0.0, 0.0, 0))]
    with pytest.raises(ConfigError, match="tolerance"):
        smoothing_window(inst, 200, max_window=21, tolerance=0.0)
    with pytest.raises(ConfigError, match="num_phase"):
        smoothing_window(inst, 2, max_window=21)
    assert smoothing_window(inst, 200, max_window=3) == 0


def test_smoothing_removes_grid_jitter_keeps_a_shake_and_the_ends() -> None:
    """A 2.2 s segment on 200 phase points: a 4 Hz oscillation survives, sample-to-sample jitter does not."""
    rng = np.random.default_rng(0)
    u = np.linspace(0.0, 1.0, 200)[:, None]
    shake = 0.035 * np.sin(2 * np.pi * 4.0 * 2.2 * u) * np.sin(np.pi * u)  # 4 Hz over 2.2 s, zero at both ends
    clean = 0.4 * u**2 + shake
    noisy = clean + 0.001 * rng.standard_normal(clean.shape)
    noisy[0], noisy[-1] = clean[0], clean[-1]
    out = smooth_paths(noisy, 15)
    np.testing.assert_allclose(out[[0, -1]], noisy[[0, -1]], atol=1e-12)  # start and endpoint exact
    second = lambda x: np.abs(np.diff(x, 2, axis=0)).max()  # noqa: E731
    assert second(noisy) > 2.5 * second(clean)  # the jitter dominates the raw second difference ...
    assert second(out) < 1.2 * second(clean)  # ... and is gone after smoothing
    assert np.abs(out - clean).max() < 0.1 * 0.035  # the 4 Hz shake kept to within 10 % of its amplitude
    np.testing.assert_array_equal(smooth_paths(noisy, 3), noisy)  # too short a window: unchanged
