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


def _sbc_ranks(keys, config, n_seq, t, *, burn, draws, thin, of_state, of_truth, hyper=None):
    """One SBC replication: ranks (S,) of the true statistics among ``draws`` thinned posterior draws.

    Parameters from the sampler's prior (under concentrations ``hyper``, default the config's), data
    simulated from them, the sampler started from an independent prior draw, ``burn`` sweeps, then
    every ``thin``-th of ``draws * thin``. ``of_state`` maps a sampler state, ``of_truth`` the true
    parameters, to the statistics.
    """
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.durations import duration_tables
    from bayeskino.hsmm.gibbs import HSMMGibbs, _hsmm_transition
    from bayeskino.hsmm.model import _simulate

    k_true, k_sim, k_init = keys
    lengths = jnp.full((n_seq,), t)
    prior_kernel = HSMMGibbs(jnp.zeros((n_seq, t, 1)), lengths, config)
    truth = prior_kernel._prior_params(k_true, hyper)
    tables = duration_tables(prior_kernel.family, truth.duration, config.max_duration)
    p = {
        "log_initial": truth.log_initial,
        "log_transition": _hsmm_transition(truth.log_rows),
        "mean": truth.mean,
        "cov": truth.cov,
    }
    _, x = _simulate(k_sim, p, tables[0], n_seq, t)
    kernel = HSMMGibbs(x, lengths, config)
    state = kernel._init_impl(k_init, None)

    def sweep(s, _):
        s = kernel._sweep_impl(s)
        return s, of_state(s)

    state, _ = jax.lax.scan(sweep, state, None, length=burn)
    _, traj = jax.lax.scan(sweep, state, None, length=draws * thin)
    kept = traj[thin - 1 :: thin]  # (draws, S)
    return jnp.sum(kept < of_truth(truth)[None], axis=0)


def _assert_uniform_ranks(ranks: np.ndarray, draws: int, names) -> None:
    """Chi-square test of each column of (R, S) ranks on 0..draws against uniform (false alarm 1e-3)."""
    expected = ranks.shape[0] / (draws + 1)
    for s, name in enumerate(names):
        counts = np.bincount(ranks[:, s], minlength=draws + 1)
        p = chi2.sf(((counts - expected) ** 2 / expected).sum(), draws)
        assert p > 1e-3, (name, counts, p)


@pytest.mark.statistical
@pytest.mark.slow
def test_sbc_ranks_uniform():
    import jax

    from bayeskino.containers.hsmm import HSMMConfig

    config = HSMMConfig(
        max_states=2,
        max_duration=10,
        emission="diag",
        duration_shape=4.0,
        duration_rate=1.0,
        alpha=2.0,
        gamma=2.0,
        init_concentration=2.0,
        # the model _simulate draws from: fixed concentrations, the ordinary likelihood, no offsets
        alpha_prior=None,
        gamma_prior=None,
        coarsening=1.0,
        demo_offsets=False,
        boundary_prior=False,  # _simulate draws cuts without it
    )

    def one(key):
        return _sbc_ranks(jax.random.split(key, 3), config, N_SEQ, T, burn=BURN_IN, draws=DRAWS, thin=THIN,
                          of_state=lambda s: _stats(s.draw, config), of_truth=lambda p: _stats(p, config))  # fmt: skip

    ranks = np.asarray(jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(2024), REPLICATIONS)))
    _assert_uniform_ranks(ranks, DRAWS, range(ranks.shape[1]))


def _ordered_stats(params):
    """Label-invariant scalars of an L-state draw, states ordered by their emission means.

    beta of every state, the transition entries T[o_i, o_{i+1 mod L}] (each row of an L = 3 HSMM
    has two free entries, so these three fix T), the concentrations alpha and gamma.
    """
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import _hsmm_transition

    order = jnp.argsort(params.mean[:, 0])
    beta = jnp.exp(params.log_beta)[order]
    tr = jnp.exp(_hsmm_transition(params.log_rows))[order][:, order]
    ring = jnp.stack([tr[i, (i + 1) % order.size] for i in range(order.size)])
    return jnp.concatenate([beta, ring, params.hyper[:2]])


@pytest.mark.statistical
@pytest.mark.slow
def test_sbc_three_states_beta_transitions_and_concentrations():
    """L = 3, concentrations resampled under their hyperpriors, zeta = 1: ranks of the ordered beta,
    of T's entries and of alpha and gamma are uniform."""
    import jax
    import jax.numpy as jnp

    from bayeskino.containers.hsmm import HSMMConfig

    reps, burn, draws, thin, n_seq, t = 200, 120, 10, 12, 3, 30
    config = HSMMConfig(
        max_states=3,
        max_duration=8,
        emission="diag",
        duration_shape=6.0,
        duration_rate=1.5,
        init_concentration=3.0,
        alpha_prior=(4.0, 1.0),
        gamma_prior=(4.0, 1.0),
        niw_scale=0.05,
        coarsening=1.0,  # SBC holds for the ordinary posterior
        demo_offsets=False,  # _simulate has no offsets
        boundary_prior=False,  # nor a boundary prior
    )

    def one(key):
        k_hyp, *keys = jax.random.split(key, 4)
        ag = jax.random.gamma(k_hyp, jnp.array([4.0, 4.0]))  # Gamma(4, 1) hyperpriors
        # the stats of the parameters the sweep leaves (a consistent posterior draw), thinned
        return _sbc_ranks(keys, config, n_seq, t, burn=burn, draws=draws, thin=thin,
                          of_state=lambda s: _ordered_stats(s.params), of_truth=_ordered_stats,
                          hyper=jnp.array([ag[0], ag[1], 0.0]))  # fmt: skip

    ranks = np.asarray(jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(7), reps)))
    _assert_uniform_ranks(ranks, draws, ["beta_0", "beta_1", "beta_2", "T_01", "T_12", "T_20", "alpha", "gamma"])
