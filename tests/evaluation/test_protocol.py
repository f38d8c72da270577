"""Evaluation protocol: Wilson interval reference values, trial draws, metrics."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers.evaluation import wilson_interval
from bayeskino.errors import ValidationError
from bayeskino.evaluation.metrics import band_amplitude, band_power_ratio, dtw_to_nearest, highpass, spectral_peak
from bayeskino.evaluation.protocol import trial_draws


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718)],
)
def test_wilson_matches_published_values(k: int, n: int, low: float, high: float) -> None:
    """Newcombe (1998), Stat. Med. 17:857, worked examples, method 3 (Wilson score without continuity correction, 95 %).

    wilson_interval calls scipy, so comparing it with scipy proves nothing; published values catch a
    wrong method (e.g. "exact" Clopper-Pearson or the Wald interval) or a wrong default level."""
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-5)
    assert hi == pytest.approx(high, abs=5e-5)
    lo99, hi99 = wilson_interval(k, n, confidence_level=0.99)
    assert lo99 <= lo and hi99 >= hi


def test_wilson_rejects_bad_counts() -> None:
    with pytest.raises(ValidationError):
        wilson_interval(3, 0)
    with pytest.raises(ValidationError):
        wilson_interval(5, 4)


def test_trial_draws_are_per_trial_and_distinct() -> None:
    a = trial_draws(12, 100, seed=3)
    b = trial_draws(12, 40, seed=3)
    assert all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(a[:40], b, strict=True))
    assert all(len(set(idx.tolist())) == 2 and idx.max() < 12 for idx, _ in a)
    pairs = {tuple(idx.tolist()) for idx, _ in a}
    assert len(pairs) > 30  # 66 possible pairs; 100 draws cover many of them
    assert trial_draws(12, 5, seed=4)[0][1] != a[0][1]


def test_shake_metrics_find_a_known_oscillation() -> None:
    rate = 100.0
    t = np.arange(0, 4, 1 / rate)
    drift = np.stack([0.3 * t, -0.1 * t], axis=1)
    shake = 0.05 * np.stack([np.sin(2 * np.pi * 3.1 * t), np.cos(2 * np.pi * 3.1 * t)], axis=1)
    assert spectral_peak(drift + shake, rate) == pytest.approx(3.1, abs=0.15)
    assert band_power_ratio(drift + shake, rate) > 0.8
    assert band_power_ratio(drift + 0.05 * np.sin(2 * np.pi * 0.8 * t)[:, None], rate) < 0.1


def test_shake_under_a_slow_bend_is_found_after_the_high_pass() -> None:
    # a shaking primitive bent around an obstacle: a 0.5 Hz bend of 0.3 rad under a 0.03 rad shake
    rate = 100.0
    t = np.arange(0, 3.2, 1 / rate)
    bend = 0.3 * np.exp(-(((t - 1.6) / 0.5) ** 2))[:, None] * np.array([1.0, 0.5])  # a bump, ~0.6 Hz
    shake = 0.03 * np.sin(2 * np.pi * 2.7 * t)[:, None] * np.array([1.0, 0.0])
    assert spectral_peak(bend + shake, rate) < 1.0  # the bend holds the peak of the raw spectrum
    assert spectral_peak(bend + shake, rate, min_hz=1.0, highpass_hz=1.0) == pytest.approx(2.7, abs=0.1)
    # band RMS of a sinusoid of amplitude a is a / sqrt(2); the bend does not count
    assert band_amplitude(bend + shake, rate) == pytest.approx(0.03 / np.sqrt(2), rel=0.05)
    assert band_amplitude(bend, rate) < 0.001
    assert highpass(bend, rate, 1.0).std() < 0.1 * bend.std()


def test_band_amplitude_window_measures_a_partial_oscillation_at_its_strength() -> None:
    rate = 100.0
    t = np.arange(0, 8, 1 / rate)
    x = np.where((t > 2) & (t < 4), 0.04 * np.sin(2 * np.pi * 3.0 * t), 0.0)
    whole = band_amplitude(x, rate)
    best = band_amplitude(x, rate, window_s=1.0)
    assert whole == pytest.approx(0.04 / np.sqrt(2) * 0.5, rel=0.1)  # a quarter of the time: RMS halves
    assert best == pytest.approx(0.04 / np.sqrt(2), rel=0.05)
    with pytest.raises(ValidationError):
        band_amplitude(x, rate, band=(2.0, 60.0))
    with pytest.raises(ValidationError):
        band_amplitude(x, rate, window_s=0.0)


def test_dtw_to_nearest_picks_the_closest_path() -> None:
    s = np.linspace(0, 1, 80)[:, None]
    demo_a = np.hstack([s, 0 * s, 0 * s])
    demo_b = np.hstack([s, 0.5 + 0 * s, 0 * s])
    path = np.hstack([s**2, 0.49 + 0 * s, 0 * s])  # b, but warped in time
    d, i = dtw_to_nearest(path, [demo_a, demo_b])
    assert i == 1
    assert d == pytest.approx(0.01, abs=0.01)


def test_find_shake_states_finds_a_shake_split_over_two_states() -> None:
    from dataclasses import replace

    from bayeskino.demos import make_bartender_demos
    from bayeskino.evaluation.run import find_shake_states
    from bayeskino.primitives.ground_truth import posterior_from_labels

    demos = make_bartender_demos(3, seed=0)
    shake, rest = demos.phase_names.index("shake"), demos.phase_names.index("rest")
    states, amp = find_shake_states(demos, posterior_from_labels(demos, "place"))
    assert states == (shake,)
    # the generator's elbow amplitude is 0.03-0.06 rad; the band RMS (norm over joints) is near amp / sqrt(2)
    elbow = demos.ground_truth["shake_amplitude"]
    assert 0.5 * elbow.min() / np.sqrt(2) < amp < 2.0 * elbow.max()
    # the second demonstration's shake segmented as another state (label 0 does not occur in the
    # placing slice): both states shake, and nothing else does
    d1 = demos.demos[1]
    split = replace(
        demos, demos=(demos.demos[0], replace(d1, phase=np.where(d1.phase == shake, rest, d1.phase)), *demos.demos[2:])
    )
    states, _ = find_shake_states(split, posterior_from_labels(split, "place"))
    assert sorted(states) == sorted((shake, rest))


def test_evaluation_config_rejects_an_unknown_shake_route() -> None:
    from bayeskino.errors import ConfigError
    from bayeskino.evaluation.run import EvaluationConfig

    assert EvaluationConfig().shake_route == "strongest_then_any"
    with pytest.raises(ConfigError, match="shake_route"):
        EvaluationConfig(shake_route="all")
    assert EvaluationConfig(shake_route="any").shake_route == "any"
