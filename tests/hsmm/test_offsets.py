"""Demonstration offsets: the Gaussian conditional exactly, and recovery of planted offsets."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ConfigError


def test_offset_draws_follow_their_gaussian_conditional(x64):
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.offsets import sample_offsets

    rng = np.random.default_rng(0)
    n, t, f, num, zeta, s = 2, 30, 2, 2, 0.4, 0.7
    x = rng.normal(size=(n, t, f))
    labels = rng.integers(0, num, size=(n, t))
    mean = rng.normal(size=(num, f))
    a = rng.normal(size=(num, f, f))
    cov = a @ np.swapaxes(a, 1, 2) + 0.5 * np.eye(f)
    weight = np.full((n, t), zeta)
    weight[1, 25:] = 0.0  # padding of a shorter second sequence
    args = [jnp.asarray(a) for a in (x, weight, labels, mean, cov)]
    draws = jax.vmap(lambda k: sample_offsets(k, *args, s))(jax.random.split(jax.random.key(1), 40000))
    draws = np.asarray(draws)
    prec_k = np.linalg.inv(cov)
    for i in range(n):
        p = np.eye(f) / s**2
        h = np.zeros(f)
        for tt in range(t):
            k = labels[i, tt]
            p += weight[i, tt] * prec_k[k]
            h += weight[i, tt] * prec_k[k] @ (x[i, tt] - mean[k])
        cov_i = np.linalg.inv(p)
        mu_i = cov_i @ h
        se = np.sqrt(np.diag(cov_i) / draws.shape[0])
        np.testing.assert_array_less(np.abs(draws[:, i].mean(0) - mu_i), 5 * se)
        np.testing.assert_allclose(np.cov(draws[:, i].T), cov_i, rtol=0.05, atol=1e-4)


def test_offset_variance_draws_follow_their_inverse_gamma_conditional(x64):
    import jax
    import jax.numpy as jnp
    import scipy.stats

    from bayeskino.hsmm.offsets import offset_variance_log_prior, sample_offset_variance

    prior = (1.5, 0.8)
    offset = jnp.asarray(np.random.default_rng(2).normal(scale=0.6, size=(3, 4)))
    draws = jax.vmap(lambda k: sample_offset_variance(k, offset, prior))(jax.random.split(jax.random.key(0), 20000))
    post = scipy.stats.invgamma(prior[0] + 6.0, scale=prior[1] + 0.5 * float(jnp.sum(offset**2)))
    assert scipy.stats.kstest(np.asarray(draws), post.cdf).pvalue > 0.01
    v = jnp.asarray([0.05, 0.7, 3.0])
    expected = scipy.stats.invgamma(prior[0], scale=prior[1]).logpdf(v)
    np.testing.assert_allclose([float(offset_variance_log_prior(x, prior)) for x in v], expected)


def test_offsets_and_their_variance_leave_the_joint_prior_invariant(x64):
    """Getting it right (Geweke 2004): without data the two conditionals keep (b, s^2) at its prior.

    Chains start at exact prior draws of (s^2, b) and alternate the offsets' and the variance's
    conditionals with zero frame weights; any error in either (a wrong shape, a scale for a
    variance) moves the variance's distribution away from its InvGamma prior.
    """
    import jax
    import jax.numpy as jnp
    import scipy.stats

    from bayeskino.hsmm.offsets import sample_offset_variance, sample_offsets

    prior, n, f, t, num = (2.0, 1.0), 2, 3, 5, 2
    x = jnp.asarray(np.random.default_rng(1).normal(size=(n, t, f)))
    weight = jnp.zeros((n, t))
    labels = jnp.zeros((n, t), jnp.int32)
    mean, cov = jnp.zeros((num, f)), jnp.broadcast_to(jnp.eye(f), (num, f, f))

    def chain(key: jax.Array) -> jax.Array:
        k0, key = jax.random.split(key)
        var = prior[1] / jax.random.gamma(k0, prior[0], dtype=x.dtype)

        def step(var: jax.Array, k: jax.Array) -> tuple[jax.Array, None]:
            ka, kb = jax.random.split(k)
            b = sample_offsets(ka, x, weight, labels, mean, cov, jnp.sqrt(var))
            return sample_offset_variance(kb, b, prior), None

        var, _ = jax.lax.scan(step, var, jax.random.split(key, 10))
        return var

    draws = np.asarray(jax.vmap(chain)(jax.random.split(jax.random.key(3), 8000)))
    assert scipy.stats.kstest(draws, scipy.stats.invgamma(prior[0], scale=prior[1]).cdf).pvalue > 0.01


def _shifted_demos(rng: np.random.Generator) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Three sequences of the same three phases, each shifted by its own offset of 3 noise sd."""
    centres = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]])
    seqs, labels = [], []
    for shift in ([0.0, 0.0], [0.9, -0.9], [-0.9, 0.9]):
        z = np.repeat([0, 1, 2, 0, 1], [40, 30, 40, 30, 40])
        seqs.append(centres[z] + np.asarray(shift) + 0.3 * rng.normal(size=(z.size, 2)))
        labels.append(z)
    return seqs, labels


@pytest.mark.slow
def test_offsets_let_shifted_demonstrations_share_their_states():
    from bayeskino import hsmm

    seqs, labels = _shifted_demos(np.random.default_rng(3))
    base = dict(max_states=8, max_duration=150, num_chains=2, num_warmup=60, num_samples=30, emission="diag")
    with_offsets = hsmm.fit_arrays(seqs, HSMMConfig(**base, demo_offsets=True), key=0, standardise=False)
    scores = hsmm.segmentation_scores(list(with_offsets.reference_states), labels)
    assert scores.accuracy > 0.97 and scores.num_states == 3, scores
    # the offsets are found up to their common shift (which the state means absorb)
    off = with_offsets.demo_offset.mean(axis=(0, 1))
    true = np.array([[0.0, 0.0], [0.9, -0.9], [-0.9, 0.9]])
    np.testing.assert_allclose(off - off.mean(0), true - true.mean(0), atol=0.1)
    without = hsmm.fit_arrays(seqs, HSMMConfig(**base, demo_offsets=False), key=0, standardise=False)
    assert without.used_states.size > 3  # the shifted copies get states of their own


def test_offsets_need_gaussian_emissions():
    with pytest.raises(ConfigError, match="demo_offsets"):
        HSMMConfig(demo_offsets=True, ar_order=1)
    with pytest.raises(ConfigError, match="offset_scale"):
        HSMMConfig(demo_offsets=True, offset_scale=0.0)
    with pytest.raises(ConfigError, match=r"offset_scale_prior.*\(shape, scale\)"):
        HSMMConfig(offset_scale_prior=(1.0, -1.0))
