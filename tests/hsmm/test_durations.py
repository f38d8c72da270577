"""The explicit duration families' conjugate + MH updates under the D_max truncation."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers.hsmm import HSMMConfig

#: Complete durations d - 1 of one state's segments, against D_max = 10: the truncation binds.
K = np.array([5, 7, 6, 8, 9, 4, 6, 7, 8, 9, 5, 7, 6, 8, 9, 7], float)
CONFIG = HSMMConfig(max_duration=10, duration_shape=2.0, duration_rate=0.1, nb_r_max=6)


def _chain(family_name: str, start: np.ndarray, steps: int, seed: int) -> np.ndarray:
    """(steps, P) parameters of one state iterated through ``complete_update`` on the data ``K``."""
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.durations import duration_family, duration_tables

    family = duration_family(family_name)
    with jax.enable_x64(True):
        k = jnp.asarray(K)[None, :]
        onehot = jnp.ones((1, K.size, 1))
        n_i, s_i = jnp.asarray([float(K.size)]), jnp.asarray([K.sum()])

        def step(params, key):
            k1, k2 = jax.random.split(key)
            log_norm = duration_tables(family, params, CONFIG.max_duration)[2]
            new = family.complete_update(k1, k2, params, log_norm, k, n_i, s_i, onehot, CONFIG)
            return new, new[0]

        keys = jax.random.split(jax.random.key(seed), steps)
        _, out = jax.jit(lambda p, ks: jax.lax.scan(step, p, ks))(jnp.asarray(start, jnp.float64)[None, :], keys)
        return np.asarray(out)


def _poisson_posterior(grid: np.ndarray) -> np.ndarray:
    """Normalised posterior density of the rate on ``grid``: Gamma prior x truncated Poisson likelihood."""
    from scipy import stats

    a, b, d_max = CONFIG.duration_shape, CONFIG.duration_rate, CONFIG.max_duration
    log_p = stats.gamma.logpdf(grid, a, scale=1 / b)
    log_p += stats.poisson.logpmf(K[:, None], grid[None, :]).sum(0)
    log_p -= K.size * stats.poisson.logcdf(d_max - 1, grid)
    w = np.exp(log_p - log_p.max())
    return w / np.trapezoid(w, grid)


def _mean_mcse(x: np.ndarray) -> tuple[float, float]:
    from numpyro.diagnostics import effective_sample_size

    ess = float(effective_sample_size(x[None, :]))
    return float(x.mean()), float(x.std() / np.sqrt(max(ess, 1.0)))


@pytest.mark.statistical
def test_poisson_rate_draws_follow_the_truncated_posterior():
    """Mean of 6,000 draws within 4 MC standard errors of the quadrature mean (false alarm ~6e-5)."""
    # catches: the truncation correction dropped or inverted (the draws then follow the untruncated
    # Gamma posterior, mean 7.0 against the truncated 9.3), a walk step without its Jacobian, and the
    # independence step alone (mean 8.55 +- 0.17 from the same start: it sticks at high rates)
    grid = np.linspace(0.5, 40.0, 20001)
    post = _poisson_posterior(grid)
    exact = float(np.trapezoid(grid * post, grid))
    draws = _chain("poisson", np.array([5.0]), 6200, seed=0)[200:, 0]
    mean, se = _mean_mcse(draws)
    assert abs(mean - exact) < 4 * se, (mean, se, exact)
    untruncated = (CONFIG.duration_shape + K.sum()) / (CONFIG.duration_rate + K.size)
    assert abs(exact - untruncated) > 10 * se  # the test tells the two apart


def test_a_rate_far_beyond_d_max_returns_to_the_posterior():
    """From rate 50 (5 D_max), 20 updates bring it into the posterior's bulk."""
    # catches: the independence step alone, accepted with probability ~ Z(50)^16 < 1e-150 from there:
    # a state whose prior draw lay beyond D_max kept it for the whole fit (seen in a segmental fit
    # with D_max = 40: two states at rates 50 and 55 in every draw, segments of 18-30)
    draws = _chain("poisson", np.array([50.0]), 20, seed=1)[:, 0]
    assert draws[-1] < 15.0, draws


@pytest.mark.statistical
def test_negbin_success_probability_draws_follow_the_truncated_posterior():
    """Posterior mean of p (r on its grid 1..6) within 4 MC standard errors of the 2-D quadrature."""
    # catches: the truncation correction or the walk's Jacobian wrong; the independence step alone
    # gave 0.741 +- 0.022 against 0.839
    from scipy import special, stats

    a, b, d_max = CONFIG.nb_prob_a, CONFIG.nb_prob_b, CONFIG.max_duration
    p = np.linspace(1e-4, 1 - 1e-4, 4001)
    log_w = []
    for r in range(1, CONFIG.nb_r_max + 1):
        lw = stats.beta.logpdf(p, a, b) + stats.nbinom.logpmf(K[:, None], r, 1 - p[None, :]).sum(0)
        lw -= K.size * stats.nbinom.logcdf(d_max - 1, r, 1 - p)
        log_w.append(lw)
    log_w = np.array(log_w)  # (R, P), uniform prior on r
    w = np.exp(log_w - special.logsumexp(log_w))
    exact = float((w.sum(0) * p).sum() / w.sum())
    draws = _chain("negbin", np.array([3.0, 0.5]), 6200, seed=2)[200:, 1]
    mean, se = _mean_mcse(draws)
    assert abs(mean - exact) < 4 * se, (mean, se, exact)
