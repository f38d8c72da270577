"""Endpoint distributions, eq. (1) loss at the mean, score rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bayeskino.errors import ConfigError, InsufficientDataError, ScoreError
from bayeskino.primitives.variants import (
    InverseScore,
    SoftmaxScore,
    endpoint_distribution,
    gaussian_nll,
    make_variants,
    sample_endpoints,
    score_rule,
    variant_loss,
)


def test_endpoint_distribution_full_covariance_with_many_points():
    rng = np.random.default_rng(0)
    cov = np.array([[1.0, 0.8, 0.0], [0.8, 1.0, 0.0], [0.0, 0.0, 0.25]]) * 0.01
    x = rng.multivariate_normal([0.1, -0.2, 0.3], cov, size=4000)
    mean, est, lam = endpoint_distribution(x)
    assert lam < 0.05
    np.testing.assert_allclose(mean, [0.1, -0.2, 0.3], atol=0.01)
    np.testing.assert_allclose(est, cov, atol=1e-3)


def test_endpoint_distribution_shrinks_with_few_points():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, 7))
    _mean, cov, lam = endpoint_distribution(x)
    assert 0 < lam <= 1
    assert np.all(np.linalg.eigvalsh(cov) > 0)  # positive definite although rank(S) = 4 < 7
    np.testing.assert_allclose(np.diag(cov), x.var(0, ddof=1), rtol=1e-9)
    _, cov2, lam2 = endpoint_distribution(x[:3])
    assert lam2 == 1.0 and np.allclose(cov2, np.diag(np.diag(cov2)))
    with pytest.raises(InsufficientDataError):
        endpoint_distribution(x[:1])


def test_sample_endpoints_seeded_and_checked():
    a = sample_endpoints(np.zeros(2), np.eye(2), 20, seed=3)
    assert a.shape == (20, 2)
    np.testing.assert_array_equal(a, sample_endpoints(np.zeros(2), np.eye(2), 20, seed=3))
    with pytest.raises(ConfigError, match="n_e must be >= 1"):
        sample_endpoints(np.zeros(2), np.eye(2), 0, seed=3)


def test_eq1_at_the_mean_is_the_predicted_log_uncertainty():
    std = np.array([[0.1, 0.2], [0.5, 1.0]])
    ref = float(np.sum(np.log(std)) + 4 * 0.5 * math.log(2 * math.pi))
    assert variant_loss(std) == pytest.approx(ref, rel=1e-12)
    assert gaussian_nll(np.ones((2, 2)), np.zeros((2, 2)), np.ones((2, 2))) == pytest.approx(
        4 * (0.5 + 0.5 * math.log(2 * math.pi))
    )
    assert variant_loss(np.full((3, 3), 0.01)) < 0  # small σ: L < 0, the inverse rule's problem


def test_scores_sum_to_one_and_are_monotone():
    losses = np.array([-50.0, -10.0, 3.0, 40.0])
    for rule in (SoftmaxScore(), SoftmaxScore(5.0), score_rule("softmax", temperature=0.1)):
        s = rule(losses)
        assert s.sum() == pytest.approx(1.0, abs=1e-12)
        assert np.all(np.diff(s) <= 0)  # lower loss, higher score
    s = InverseScore()(np.array([1.0, 2.0, 4.0]))
    np.testing.assert_allclose(s, np.array([4, 2, 1]) / 7)


def test_the_default_softmax_rule_is_scale_free_and_discriminates():
    # catches: a default temperature tied to the number of scored values (τ = P·J, about 1,400 on the
    # built-in demos), under which losses 10-130 nats apart all score within ±19 % of uniform
    rng = np.random.default_rng(3)
    losses = rng.normal(-2000.0, 60.0, size=20)
    s = SoftmaxScore()(losses)
    for a, b in ((1e-3, 0.0), (25.0, -7e4)):  # other units, other offsets: the same scores
        np.testing.assert_allclose(SoftmaxScore()(a * losses + b), s, rtol=1e-9)
    assert s.max() / s.min() > 20.0  # the best variant much more likely than the worst
    np.testing.assert_allclose(s.max() / s.min(), np.exp(np.ptp(losses) / losses.std()), rtol=1e-9)
    np.testing.assert_allclose(SoftmaxScore()(np.full(5, -3.0)), np.full(5, 0.2))  # nothing to prefer
    np.testing.assert_allclose(SoftmaxScore()(np.array([7.0])), [1.0])


def test_inverse_rule_refuses_nonpositive_losses():
    with pytest.raises(ScoreError, match="L > 0"):
        score_rule("inverse")(np.array([1.0, -0.5]))
    with pytest.raises(ScoreError):
        InverseScore()(np.array([0.0]))
    with pytest.raises(ConfigError):
        score_rule("nope")
    with pytest.raises(ScoreError):
        SoftmaxScore()(np.array([]))


def test_make_variants_per_type_scores():
    rng = np.random.default_rng(0)
    ends = rng.normal(size=(6, 2))
    means = np.zeros((6, 10, 2))
    means[:, -1] = ends
    stds = np.exp(rng.normal(-3, 0.3, size=(6, 10, 2)))
    vs = make_variants(4, means, stds, ends, SoftmaxScore())
    assert [v.index for v in vs] == list(range(6))
    assert sum(v.score for v in vs) == pytest.approx(1.0)
    losses = np.array([v.loss for v in vs])
    # the spread rule: τ = sd of the type's losses, Ŝ ∝ exp(-(L - min L) / sd L)
    expected = np.exp(-(losses - losses.min()) / losses.std())
    np.testing.assert_allclose([v.score for v in vs], expected / expected.sum())
    with pytest.raises(ScoreError):
        make_variants(4, means, stds, ends, InverseScore())  # these losses are negative
