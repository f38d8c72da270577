"""Log-gamma draws of the Gibbs sampler (``jax.random.loggamma``) against scipy's log-gamma law."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.statistical


def test_log_gamma_sample_matches_scipy_loggamma():
    # Catches a wrong boost for shapes < 1 (the reason the draws are in log space: Dirichlet rows
    # of concentration 1e-3 and below), an off-by-one shape (Gamma(a + 1) without the U^(1/a)
    # boost) or a rate instead of a scale. 20000 draws per shape give a KS distance of about
    # 0.0096 at p = 0.01; a shape off by 10 % moves the distance to > 0.02 for every shape here.
    # Failure rate of a correct sampler: < 7 x 1e-3 (seeded, so deterministic in practice).
    import jax
    import jax.numpy as jnp
    from scipy import stats

    from bayeskino.hsmm._random import log_gamma_sample

    shapes = np.array([1e-3, 0.05, 0.5, 1.0, 3.0, 30.0, 500.0], np.float32)
    a = jnp.broadcast_to(jnp.asarray(shapes), (20000, shapes.size))
    x = np.asarray(log_gamma_sample(jax.random.key(0), a), np.float64)
    assert np.all(np.isfinite(x))
    for j, s in enumerate(shapes):
        assert stats.kstest(x[:, j], stats.loggamma(c=float(s)).cdf).pvalue > 1e-3, f"shape {s}"


def test_log_gamma_sample_is_finite_for_zero_and_tiny_shapes():
    # Catches the float32 underflow the log-space draws exist for: exp-space Gamma draws of
    # shape 1e-20 are 0 and their log -inf, which would make a Dirichlet row NaN.
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm._random import log_dirichlet, log_gamma_sample

    x = np.asarray(log_gamma_sample(jax.random.key(0), jnp.asarray([0.0, 1e-30, 1e-20, 1e-6], jnp.float32)))
    assert np.all(np.isfinite(x))
    row = np.asarray(log_dirichlet(jax.random.key(1), jnp.full((5,), 1e-20, jnp.float32)))
    assert np.all(np.isfinite(row)) and abs(np.logaddexp.reduce(row)) < 1e-5
