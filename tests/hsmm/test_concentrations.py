"""The concentration updates leave their exact conditionals invariant (moments against quadrature)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import gammaln

from bayeskino.hsmm import concentrations


def _grid_moments(log_density, lo: float, hi: float) -> tuple[float, float]:
    """Mean and sd of a 1-D density known up to a constant, by quadrature on a log grid."""
    x = np.exp(np.linspace(np.log(lo), np.log(hi), 20000))
    lp = log_density(x) + np.log(x)  # integrate in log x: dx = x d(log x)
    w = np.exp(lp - lp.max())
    w /= w.sum()
    mean = float(np.sum(w * x))
    return mean, float(np.sqrt(np.sum(w * (x - mean) ** 2)))


def _chain(step, x0: float, n: int, seed: int) -> np.ndarray:
    """Run ``x <- step(key, x)`` n times in one compiled loop; returns the (n,) draws."""

    def body(x, key):
        x = step(key, x)
        return x, x

    _, xs = jax.lax.scan(body, jnp.asarray(x0, jnp.float64), jax.random.split(jax.random.key(seed), n))
    return np.asarray(xs)


@pytest.mark.parametrize("rows,tables", [((40, 3, 0, 12), 9), ((400, 250, 90, 5), 30)])
def test_alpha_update_matches_its_conditional(rows, tables):
    n = np.asarray(rows, float)
    a0, b0 = 1.0, 0.25

    def log_p(a):
        used = n[n > 0]
        per = gammaln(a)[:, None] - gammaln(a[:, None] + used[None, :])
        return (a0 - 1) * np.log(a) - b0 * a + tables * np.log(a) + per.sum(1)

    mean, sd = _grid_moments(log_p, 1e-3, 1e3)
    with jax.enable_x64(True):
        draws = _chain(
            lambda k, a: concentrations.sample_alpha(k, a, jnp.asarray(n), jnp.asarray(float(tables)), a0, b0),
            5.0,
            6000,
            seed=1,
        )
    # each call runs 10 exact auxiliary iterations: the draws are nearly independent; 6000 of them
    # put the mean within ~4 standard errors of the quadrature mean
    assert abs(draws[500:].mean() - mean) < 4 * sd / np.sqrt(2000), (draws.mean(), mean, sd)
    assert abs(draws[500:].std() - sd) < 0.1 * sd, (draws.std(), sd)


@pytest.mark.parametrize("tables", [(5, 3, 1, 0, 0, 0, 0, 0), (60, 22, 9, 4, 2, 1, 1, 0)])
def test_gamma_update_matches_its_weak_limit_conditional(tables):
    m = np.asarray(tables, float)
    num = m.size
    a0, b0 = 1.0, 0.25

    def log_p(g):
        lp = gammaln(g) - gammaln(g + m.sum())
        lp = lp + np.sum(gammaln(g[:, None] / num + m[None, :]) - gammaln(g[:, None] / num), axis=1)
        return lp + (a0 - 1) * np.log(g) - b0 * g

    mean, sd = _grid_moments(log_p, 1e-4, 1e4)
    with jax.enable_x64(True):
        draws = _chain(lambda k, g: concentrations.sample_gamma(k, g, jnp.asarray(m), a0, b0), 3.0, 8000, seed=2)
    # 10 Metropolis steps a call: autocorrelated; allow ~6 standard errors of 8000 / 10 draws
    assert abs(draws[500:].mean() - mean) < 6 * sd / np.sqrt(750), (draws.mean(), mean, sd)
    assert abs(draws[500:].std() - sd) < 0.15 * sd, (draws.std(), sd)


def test_rho_update_is_its_beta_conditional():
    with jax.enable_x64(True):
        keys = jax.random.split(jax.random.key(3), 20000)
        draws = np.asarray(jax.vmap(lambda k: concentrations.sample_rho(k, 30.0, 40.0, 2.0, 1.0))(keys))
    a, b = 2.0 + 30.0, 1.0 + 10.0
    mean = a / (a + b)
    sd = np.sqrt(a * b / ((a + b) ** 2 * (a + b + 1)))
    assert abs(draws.mean() - mean) < 4 * sd / np.sqrt(draws.size)
    assert abs(draws.std() - sd) < 0.05 * sd
