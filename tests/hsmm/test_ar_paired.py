"""Exactness of the per-joint ("paired") and "located" autoregressive emissions (``HSMMConfig.ar_structure``).

Brute-force references in numpy/scipy on a tiny 2-joint problem: the collapsed marginal of each
state must satisfy the candidate's identity ``p(Y) = p(Y | theta) p(theta) / p(theta | Y)`` at
arbitrary theta (per output dimension a Normal-inverse-gamma regression on the joint's own
position and velocity and an intercept; "located": the positions by a Normal-inverse-gamma
location instead), and the per-frame densities must equal scipy's.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ConfigError


def _data(rng: np.random.Generator, t: int = 40) -> np.ndarray:
    """(T, 4) [q1, q2, qd1, qd2]: two damped springs towards different goals, noisy."""
    q, qd = np.array([0.0, 1.0]), np.zeros(2)
    out = []
    for _ in range(t):
        qd = 0.85 * qd + 0.1 * (np.array([1.0, -0.5]) - q) + 0.02 * rng.normal(size=2)
        q = q + 0.2 * qd + 0.01 * rng.normal(size=2)
        out.append(np.r_[q, qd])
    return np.array(out)


def _kernel(x: np.ndarray, cfg: HSMMConfig):
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import HSMMGibbs

    return HSMMGibbs(jnp.asarray(x[None]), jnp.asarray([x.shape[0]]), cfg)


def _nig_regression_identity(y, xr, m0, lam, a0, b0, rng) -> float:
    """log p(y) of y ~ N(xr a, s2), a ~ N(m0, s2 / lam I), s2 ~ IG(a0, b0), by the candidate identity."""
    p = xr.shape[1]
    kn = lam * np.eye(p) + xr.T @ xr
    mn = np.linalg.solve(kn, lam * m0 + xr.T @ y)
    an = a0 + 0.5 * y.size
    bn = b0 + 0.5 * (y @ y + lam * m0 @ m0 - mn @ kn @ mn)
    a = m0 + 0.3 * rng.normal(size=p)
    s2 = 0.05 * rng.uniform(0.5, 2.0)
    lik = stats.norm.logpdf(y, xr @ a, np.sqrt(s2)).sum()
    prior = stats.invgamma.logpdf(s2, a0, scale=b0) + stats.multivariate_normal.logpdf(a, m0, s2 / lam * np.eye(p))
    post = stats.invgamma.logpdf(s2, an, scale=bn) + stats.multivariate_normal.logpdf(a, mn, s2 * np.linalg.inv(kn))
    return float(lik + prior - post)


def _nig_location_identity(y, kappa0, a0, b0, rng) -> float:
    n = y.size
    kn, mn = kappa0 + n, y.sum() / (kappa0 + n)
    an, bn = a0 + 0.5 * n, b0 + 0.5 * (y @ y - kn * mn**2)
    mu, s2 = 0.3 * rng.normal(), 0.5 * rng.uniform(0.5, 2.0)
    lik = stats.norm.logpdf(y, mu, np.sqrt(s2)).sum()
    prior = stats.invgamma.logpdf(s2, a0, scale=b0) + stats.norm.logpdf(mu, 0.0, np.sqrt(s2 / kappa0))
    post = stats.invgamma.logpdf(s2, an, scale=bn) + stats.norm.logpdf(mu, mn, np.sqrt(s2 / kn))
    return float(lik + prior - post)


@pytest.mark.parametrize("structure", ["paired", "located"])
def test_collapsed_paired_marginal_satisfies_candidate_identity(x64, structure):
    rng = np.random.default_rng(11)
    x = _data(rng)
    cfg = HSMMConfig(
        max_states=3, ar_order=1, ar_structure=structure, emission="diag", ar_prior_precision=0.7, ar_noise_scale=0.05
    )
    kern = _kernel(x, cfg)
    labels = np.zeros((1, x.shape[0]), np.int32)
    labels[0, 25:] = 2
    got = np.asarray(kern._collapsed_emission(*kern._emission_stats(labels)))
    f, j = 4, 2
    nu0 = f + cfg.niw_nu0_extra
    a0, b0 = 0.5 * nu0, 0.5 * cfg.ar_noise_scale * (nu0 - 2.0)
    la0, lb0 = 0.5 * nu0, 0.5 * cfg.niw_scale * (nu0 - 2.0)
    for state, frames in ((0, np.arange(1, 25)), (2, np.arange(25, x.shape[0]))):
        want = 0.0
        for out in range(j if structure == "located" else 0, f):
            jj = out % j
            xr = np.stack([x[frames - 1, jj], x[frames - 1, j + jj], np.ones(frames.size)], axis=1)
            m0 = np.array([1.0, 0.0, 0.0]) if out < j else np.array([0.0, 1.0, 0.0])
            vals = [
                _nig_regression_identity(x[frames, out], xr, m0, cfg.ar_prior_precision, a0, b0, rng) for _ in range(2)
            ]
            np.testing.assert_allclose(vals[0], vals[1], rtol=0, atol=1e-8)  # the identity holds at every point
            want += vals[0]
        if structure == "located":
            for out in range(j):
                want += _nig_location_identity(x[frames, out], cfg.niw_kappa0, la0, lb0, rng)
        np.testing.assert_allclose(got[state], want, rtol=1e-9, atol=1e-7)
    assert got[1] == pytest.approx(0.0, abs=1e-9)  # an empty state has evidence 1


@pytest.mark.parametrize("structure", ["paired", "located"])
def test_paired_frame_densities_match_scipy(x64, structure):
    import jax

    rng = np.random.default_rng(5)
    x = _data(rng, t=12)
    cfg = HSMMConfig(max_states=2, ar_order=1, ar_structure=structure, emission="diag")
    kern = _kernel(x, cfg)
    params = kern._prior_params(jax.random.key(0))
    ll = np.asarray(kern.emission_log_likelihoods(params))[0]
    coef, var, mean = np.asarray(params.ar), np.asarray(params.cov).diagonal(axis1=1, axis2=2), np.asarray(params.mean)
    assert np.all(ll[0] == 0.0)
    for t in range(1, x.shape[0]):
        for k in range(2):
            want = 0.0
            for out in range(4):
                jj = out % 2
                if structure == "located" and out < 2:
                    want += stats.norm.logpdf(x[t, out], mean[k, out], np.sqrt(var[k, out]))
                    continue
                reg = np.array([x[t - 1, jj], x[t - 1, 2 + jj], 1.0])
                want += stats.norm.logpdf(x[t, out], coef[k, out] @ reg, np.sqrt(var[k, out]))
            np.testing.assert_allclose(ll[t, k], want, rtol=1e-9, atol=1e-9)


def test_paired_structure_config_errors():
    with pytest.raises(ConfigError, match="emission='diag'"):
        HSMMConfig(ar_order=1, ar_structure="paired")
    with pytest.raises(ConfigError, match="ar_order >= 1"):
        HSMMConfig(ar_structure="located", emission="diag")
    with pytest.raises(ConfigError, match="full, paired or located"):
        HSMMConfig(ar_structure="blocks")
    with pytest.raises(ConfigError, match="even count"):
        _kernel(np.zeros((10, 3)), HSMMConfig(ar_order=1, ar_structure="paired", emission="diag"))


def test_paired_structure_is_gibbs_only():
    from bayeskino.hsmm.model import model_parameters

    with pytest.raises(ConfigError, match="sampler='gibbs'"):
        model_parameters(HSMMConfig(ar_order=1, ar_structure="paired", emission="diag"), 4)
