"""Simulation-based calibration of the blocked Gibbs sampler on a tiny HSMM (Talts et al. 2018).

Every replication draws parameters from the sampler's own prior, simulates data from the
truncated, right-censored HSMM, runs the sampler from an independent prior draw, and records the
rank of the true value of label-invariant functions among thinned posterior draws. An exact
sampler makes every rank uniform on 0..M; each chi-square test has false-alarm rate 1e-3.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

REPLICATIONS = 160
BURN_IN, DRAWS, THIN = 100, 10, 15
N_SEQ, T = 2, 24


def _stats(params, config):
    """Label-invariant scalars: lower/upper emission mean, lower/upper log variance, mean rate, log beta gap."""
    import jax.numpy as jnp

    m = params.mean[:, 0]
    v = jnp.log(params.cov[:, 0, 0])
    order = jnp.argsort(m)
    return jnp.stack(
        [m[order[0]], m[order[-1]], v[order[0]], v[order[-1]], jnp.mean(params.duration[:, 0])],
    )


@pytest.mark.statistical
@pytest.mark.slow
def test_sbc_ranks_uniform():
    import jax
    import jax.numpy as jnp

    from bayeskino.containers.hsmm import HSMMConfig
    from bayeskino.hsmm.durations import duration_tables
    from bayeskino.hsmm.gibbs import HSMMGibbs, _hsmm_transition
    from bayeskino.hsmm.model import _simulate

    config = HSMMConfig(
        max_states=2,
        max_duration=10,
        emission="diag",
        duration_shape=4.0,
        duration_rate=1.0,
        alpha=2.0,
        gamma=2.0,
        init_concentration=2.0,
    )
    lengths = jnp.full((N_SEQ,), T)

    def one(key):
        k_true, k_sim, k_init = jax.random.split(key, 3)
        prior_kernel = HSMMGibbs(jnp.zeros((N_SEQ, T, 1)), lengths, config)
        truth = prior_kernel._prior_params(k_true)
        tables = duration_tables(prior_kernel.family, truth.duration, config.max_duration)
        p = {
            "log_initial": truth.log_initial,
            "log_transition": _hsmm_transition(truth.log_rows, False),
            "mean": truth.mean,
            "cov": truth.cov,
        }
        _, x = _simulate(k_sim, p, tables[0], N_SEQ, T)
        kernel = HSMMGibbs(x, lengths, config)
        state = kernel._init_impl(k_init, None)

        def sweep(s, _):
            s = kernel._sweep_impl(s)
            return s, _stats(s.draw, config)

        state, _ = jax.lax.scan(sweep, state, None, length=BURN_IN)
        _, traj = jax.lax.scan(sweep, state, None, length=DRAWS * THIN)
        draws = traj[THIN - 1 :: THIN]  # (DRAWS, S)
        return jnp.sum(draws < _stats(truth, config)[None], axis=0)  # ranks (S,)

    ranks = np.asarray(jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(2024), REPLICATIONS)))
    for s in range(ranks.shape[1]):
        counts = np.bincount(ranks[:, s], minlength=DRAWS + 1)
        expected = REPLICATIONS / (DRAWS + 1)
        stat = ((counts - expected) ** 2 / expected).sum()
        p = chi2.sf(stat, DRAWS)
        assert p > 1e-3, (s, counts, p)
