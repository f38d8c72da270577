"""The coarsened likelihood: exact against enumeration and quadrature; the exponent's rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import chi2

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ConfigError
from bayeskino.hsmm.coarsening import coarsening_exponent, integrated_autocorrelation_time
from tests.hsmm.enumerate import enumerate_all, labels_of


@pytest.mark.statistical
@pytest.mark.parametrize(("zeta", "boundary"), [(0.3, False), (1.0, False), (0.3, True)])
def test_kernel_segmentation_draws_follow_the_tempered_posterior(x64, zeta, boundary):
    """The sweep's FFBS draws z ~ p(z) prod_t p(x_t | z_t, theta)^zeta (chi-square, alpha = 1e-3).

    With ``boundary``: times the boundary prior's weight of every cut (b = 10, a given speed).
    """
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.durations import duration_tables
    from bayeskino.hsmm.gibbs import HSMMGibbs, _hsmm_transition

    t, num, d_max = 6, 3, 4
    x = jnp.asarray(np.array([-1.2, -0.8, 0.9, 1.4, 0.1, -0.3])[None, :, None])
    cfg = HSMMConfig(
        max_states=num,
        max_duration=d_max,
        emission="diag",
        coarsening=zeta,
        float64=True,
        min_length=2,
        boundary_prior=boundary,
    )
    speed = [np.array([0.5, 0.1, 0.9, 0.3, 0.05, 0.7])]
    kernel = HSMMGibbs(x, jnp.asarray([t]), cfg, speed=speed)
    bw = None if not boundary else np.asarray(kernel.log_boundary)[0]
    assert (bw is None) == (not boundary)
    state = kernel._init_impl(jax.random.key(5), None)
    params = state.params
    log_tr = np.asarray(_hsmm_transition(params.log_rows))
    log_pmf, log_surv, _ = (np.asarray(a) for a in duration_tables(kernel.family, params.duration, d_max))
    ll = zeta * np.asarray(kernel.emission_log_likelihoods(params))[0]
    segs, lj = enumerate_all(np.asarray(params.log_initial), log_tr, log_pmf, log_surv, ll, censored=True, boundary=bw)
    probs = np.exp(lj - logsumexp(lj))
    index = {labels_of(*s): i for i, s in enumerate(segs)}

    n = 20_000
    keys = jax.random.split(jax.random.key(0), n)
    draws = jax.jit(jax.vmap(lambda k: kernel._sweep_impl(state._replace(rng_key=k)).draw.states[0]))(keys)
    counts = np.zeros(len(segs))
    for row in map(tuple, np.asarray(draws, np.int64)):
        counts[index[row]] += 1
    exp = probs * n
    big = exp >= 5
    obs, ex = np.r_[counts[big], counts[~big].sum()], np.r_[exp[big], exp[~big].sum()]
    keep = ex > 0
    stat = ((obs[keep] - ex[keep]) ** 2 / ex[keep]).sum()
    assert chi2.sf(stat, keep.sum() - 1) > 1e-3
    # and zeta matters: the untempered posterior is a different distribution here
    if zeta != 1.0:
        _, lj1 = enumerate_all(
            np.asarray(params.log_initial), log_tr, log_pmf, log_surv, ll / zeta, censored=True, boundary=bw
        )
        p1 = np.exp(lj1 - logsumexp(lj1))
        assert 0.5 * np.abs(p1 - probs).sum() > 0.05
    if boundary:  # and so does the prior: without its weights the posterior is another one
        _, lj0 = enumerate_all(np.asarray(params.log_initial), log_tr, log_pmf, log_surv, ll, censored=True)
        assert 0.5 * np.abs(np.exp(lj0 - logsumexp(lj0)) - probs).sum() > 0.05


@pytest.mark.parametrize("zeta", [0.25, 1.0])
def test_tempered_collapsed_evidence_equals_quadrature(x64, zeta):
    """log of int prod_t N(x_t; mu, s2)^zeta NIG(mu, s2) dmu ds2, one state, one feature (diag)."""
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import HSMMGibbs

    xs = np.array([0.3, 0.9, 1.4, 0.7, 1.1])
    cfg = HSMMConfig(max_states=2, max_duration=8, emission="diag", coarsening=zeta, float64=True)
    kernel = HSMMGibbs(jnp.asarray(xs[None, :, None]), jnp.asarray([xs.size]), cfg)
    stats = kernel._emission_stats(jnp.zeros((1, xs.size), jnp.int32))
    got = float(kernel._collapsed_emission(*stats)[0])
    # the prior the kernel uses: s2 ~ IG(nu0 / 2, psi0 / 2), mu | s2 ~ N(0, s2 / kappa0)
    nu0 = 1 + cfg.niw_nu0_extra
    psi0 = cfg.niw_scale * max(nu0 - 2.0, 1e-3)
    a0, b0, k0 = 0.5 * nu0, 0.5 * psi0, cfg.niw_kappa0
    mu = np.linspace(-8, 10, 1801)[:, None]
    log_s2 = np.linspace(-9, 6, 1501)[None, :]
    s2 = np.exp(log_s2)
    dens = -0.5 * np.log(2 * np.pi * s2)[..., None] - (xs - mu[..., None]) ** 2 / (2 * s2[..., None])
    log_lik = zeta * np.sum(dens, -1)
    log_prior_s2 = a0 * np.log(b0) - math.lgamma(a0) - (a0 + 1) * log_s2 - b0 / s2 + log_s2  # d s2 = s2 d log s2
    log_prior_mu = -0.5 * np.log(2 * np.pi * s2 / k0) - k0 * mu**2 / (2 * s2)
    f = log_lik + log_prior_s2 + log_prior_mu
    want = logsumexp(f) + np.log((mu[1, 0] - mu[0, 0]) * (log_s2[0, 1] - log_s2[0, 0]))
    assert got == pytest.approx(want, abs=2e-3)


def test_autocorrelation_time_of_ar1_signals():
    rng = np.random.default_rng(0)
    for phi in (0.0, 0.8):
        seqs = []
        for _ in range(4):
            e = rng.normal(size=4000)
            s = np.zeros_like(e)
            for i in range(1, e.size):
                s[i] = phi * s[i - 1] + e[i]
            seqs.append(s)
        tau = integrated_autocorrelation_time(seqs)
        assert tau == pytest.approx((1 + phi) / (1 - phi), rel=0.12), (phi, tau)


def test_rule_keeps_the_likelihood_of_independent_frames_and_coarsens_smooth_ones():
    rng = np.random.default_rng(1)
    centres = rng.normal(size=(4, 3)) * 4
    # frames independent given a state held for 40 samples
    iid = [centres[np.repeat(rng.integers(0, 4, 25), 40)] + rng.normal(size=(1000, 3)) for _ in range(3)]
    # a smooth motion: slow sinusoids plus a little noise
    t = np.arange(1000) / 50.0
    smooth = [np.stack([np.sin(0.5 * t + p), np.cos(0.3 * t + p), np.sin(0.2 * t)], 1) for p in (0.0, 1.0, 2.0)]
    smooth = [s + 0.01 * rng.normal(size=s.shape) for s in smooth]
    e_iid = coarsening_exponent(iid, 10)
    e_smooth = coarsening_exponent(smooth, 10)
    assert e_iid.zeta > 0.5 and e_iid.tau < 2.0
    assert e_smooth.zeta < 0.1 and e_smooth.tau > 10.0
    assert e_smooth.feature_tau.shape == (3,)


def test_coarsening_config_is_checked():
    for bad in (0.0, 1.5, -1, "half"):
        with pytest.raises(ConfigError, match="coarsening"):
            HSMMConfig(coarsening=bad)
    assert HSMMConfig(coarsening="auto").coarsening == "auto"


def test_rule_keeps_the_full_likelihood_for_iid_frames_with_few_potential_states():
    """Frames i.i.d. given 3 well-separated states, segments of 20: τ ≈ 1 even with L = 4.

    With k = L / 2 = 2 clusters one state's mean stayed in the residuals, constant over its
    segments, and the rule read τ = 14 (ζ = 0.07); k = max(10, L / 2) keeps ζ near 1.
    """
    from bayeskino.containers.hsmm import HSMMConfig
    from bayeskino.hsmm.coarsening import resolve_coarsening, rule_clusters

    rng = np.random.default_rng(0)
    seqs = [np.eye(3)[np.repeat(rng.permutation(3), 20)] * 3.0 + 0.3 * rng.normal(size=(60, 3)) for _ in range(3)]
    cfg, est = resolve_coarsening(HSMMConfig(max_states=4), seqs)
    assert rule_clusters(4) == 10 and est.num_clusters == 10
    assert est.tau < 1.5 and cfg.coarsening > 0.65, est
    # AR emissions and numbers pass through
    assert resolve_coarsening(HSMMConfig(ar_order=1), seqs)[0].coarsening == 1.0
    assert resolve_coarsening(HSMMConfig(coarsening=0.3), seqs) == (HSMMConfig(coarsening=0.3), None)
