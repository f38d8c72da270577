"""Exactness of the autoregressive (MNIW) emission update and recovery of a simulated AR-HSMM.

References are brute-force numpy/scipy on tiny problems: the collapsed marginal must satisfy
the candidate's identity ``p(Y) = p(Y | A, Sigma) p(A, Sigma) / p(A, Sigma | Y)`` at arbitrary
points (which also checks the posterior parameters, computed here from raw sums without the
kernel's reference centring), and the sampler's draws must match the closed-form posterior
moments.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bayeskino.containers.hsmm import HSMMConfig


def _data(rng: np.random.Generator, t: int = 40, f: int = 2) -> np.ndarray:
    a = np.array([[0.9, -0.2], [0.15, 0.8]])[:f, :f]
    y = [rng.normal(size=f)]
    for _ in range(t - 1):
        y.append(a @ y[-1] + 0.3 + 0.2 * rng.normal(size=f))
    return np.array(y)


def _kernel(x: np.ndarray, cfg: HSMMConfig):
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import HSMMGibbs

    return HSMMGibbs(jnp.asarray(x[None]), jnp.asarray([x.shape[0]]), cfg)


def _regression(x: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(Y (n, F), X (n, P)) of frames t >= order with regressors [y_{t-1}; ...; y_{t-p}; 1]."""
    t = x.shape[0]
    reg = [np.concatenate([*(x[s - lag] for lag in range(1, order + 1)), [1.0]]) for s in range(order, t)]
    return x[order:], np.array(reg)


def _brute_posterior(y: np.ndarray, xr: np.ndarray, m0: np.ndarray, lam: float, psi0: np.ndarray, nu0: float):
    k0 = lam * np.eye(xr.shape[1])
    kn = k0 + xr.T @ xr
    mn = (m0 @ k0 + y.T @ xr) @ np.linalg.inv(kn)
    psin = psi0 + y.T @ y + m0 @ k0 @ m0.T - mn @ kn @ mn.T
    return kn, mn, psin, nu0 + y.shape[0]


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("emission", ["full", "diag"])
def test_collapsed_ar_marginal_satisfies_candidate_identity(x64, order, emission):
    rng = np.random.default_rng(3 + order)
    x = _data(rng)
    cfg = HSMMConfig(max_states=3, ar_order=order, emission=emission, ar_prior_precision=0.7, ar_noise_scale=0.05)
    kern = _kernel(x, cfg)
    labels = np.zeros((1, x.shape[0]), np.int32)
    labels[0, 25:] = 2  # state 0 keeps frames 0..24 (first `order` conditioned on), state 2 the rest
    got = np.asarray(kern._collapsed_emission(*kern._emission_stats(labels)))
    f = x.shape[1]
    p = order * f + 1
    nu0 = f + cfg.niw_nu0_extra
    m0 = np.eye(f, p)
    lam = cfg.ar_prior_precision
    for state, frames in ((0, slice(0, 25)), (2, slice(25 - order, None))):
        y, xr = _regression(x[frames], order)
        for _ in range(2):  # two arbitrary (A, Sigma): the identity holds at every point
            a = m0 + 0.3 * rng.normal(size=(f, p))
            if emission == "full":
                psi0 = cfg.ar_noise_scale * max(nu0 - f - 1.0, 1.0) * np.eye(f)
                kn, mn, psin, nun = _brute_posterior(y, xr, m0, lam, psi0, nu0)
                sig = stats.wishart.rvs(f + 3, np.eye(f) * 0.05, random_state=rng)
                lik = sum(stats.multivariate_normal.logpdf(y[i], a @ xr[i], sig) for i in range(y.shape[0]))
                prior = stats.invwishart.logpdf(sig, nu0, psi0) + stats.matrix_normal.logpdf(
                    a, m0, sig, np.linalg.inv(lam * np.eye(p))
                )
                post = stats.invwishart.logpdf(sig, nun, psin) + stats.matrix_normal.logpdf(
                    a, mn, sig, np.linalg.inv(kn)
                )
            else:
                psi_s = cfg.ar_noise_scale * max(nu0 - 2.0, 1e-3)
                var = rng.uniform(0.02, 0.2, size=f)
                lik = prior = post = 0.0
                for d in range(f):
                    kn, mn, psin, nun = _brute_posterior(
                        y[:, d : d + 1], xr, m0[d : d + 1], lam, np.eye(1) * psi_s, nu0
                    )
                    lik += np.sum(stats.norm.logpdf(y[:, d], xr @ a[d], np.sqrt(var[d])))
                    prior += stats.invgamma.logpdf(var[d], 0.5 * nu0, scale=0.5 * psi_s)
                    prior += stats.multivariate_normal.logpdf(a[d], m0[d], var[d] * np.eye(p) / lam)
                    post += stats.invgamma.logpdf(var[d], 0.5 * nun, scale=0.5 * psin[0, 0])
                    post += stats.multivariate_normal.logpdf(a[d], mn[0], var[d] * np.linalg.inv(kn))
            np.testing.assert_allclose(got[state], lik + prior - post, rtol=1e-8, atol=1e-6)
    assert got[1] == pytest.approx(0.0, abs=1e-9)  # an empty state: p(nothing) = 1


@pytest.mark.statistical
def test_mniw_draws_match_closed_form_posterior(x64):
    """Posterior means of A and Sigma and the covariance of vec(A) from 20,000 draws.

    Tolerance: 5 Monte Carlo standard errors per entry (false alarm < 1e-4 over all entries) for
    the means; 8 % relative for the covariance of vec(A) (its MC error is ~1-2 %).
    """
    import jax

    rng = np.random.default_rng(11)
    x = _data(rng, t=14)
    cfg = HSMMConfig(max_states=2, ar_order=1, ar_prior_precision=0.5, ar_noise_scale=0.05, niw_nu0_extra=4.0)
    kern = _kernel(x, cfg)
    labels = np.zeros((1, x.shape[0]), np.int32)
    st = kern._emission_stats(labels)
    keys = jax.random.split(jax.random.key(0), 20_000)
    _, cov, ar = jax.jit(jax.vmap(lambda k: kern._sample_emissions(k, *st)))(keys)
    ar, cov = np.asarray(ar)[:, 0], np.asarray(cov)[:, 0]
    f, p = 2, 3
    nu0 = f + cfg.niw_nu0_extra
    y, xr = _regression(x, 1)
    psi0 = cfg.ar_noise_scale * (nu0 - f - 1.0) * np.eye(f)
    kn, mn, psin, nun = _brute_posterior(y, xr, np.eye(f, p), cfg.ar_prior_precision, psi0, nu0)
    e_sig = psin / (nun - f - 1.0)
    se_a = ar.std(0) / np.sqrt(ar.shape[0])
    assert np.all(np.abs(ar.mean(0) - mn) < 5 * se_a), (ar.mean(0), mn)
    se_s = cov.std(0) / np.sqrt(cov.shape[0])
    assert np.all(np.abs(cov.mean(0) - e_sig) < 5 * se_s), (cov.mean(0), e_sig)
    # vec(A) column-major: cov = K_n^{-1} kron E[Sigma].
    vec = ar.transpose(0, 2, 1).reshape(ar.shape[0], -1)
    want = np.kron(np.linalg.inv(kn), e_sig)
    np.testing.assert_allclose(np.cov(vec.T), want, rtol=0.08, atol=0.08 * np.abs(want).max())


def test_ar_emission_log_likelihoods_match_scipy(x64):
    import jax.numpy as jnp

    from bayeskino.hsmm.emissions.ar import ar_emission_log_likelihoods, lagged_regressors

    rng = np.random.default_rng(5)
    x = rng.normal(size=(2, 9, 3))
    reg = np.asarray(lagged_regressors(jnp.asarray(x), 2))
    coef = rng.normal(size=(4, 3, 7))
    covs = np.array([stats.wishart.rvs(5, np.eye(3) / 5, random_state=rng) for _ in range(4)])
    got = np.asarray(ar_emission_log_likelihoods(jnp.asarray(x), jnp.asarray(reg), coef, covs, 2))
    assert np.all(got[:, :2] == 0.0)
    for n in range(2):
        for t in range(2, 9):
            xr = np.concatenate([x[n, t - 1], x[n, t - 2], [1.0]])
            np.testing.assert_allclose(reg[n, t], xr)
            for k in range(4):
                want = stats.multivariate_normal.logpdf(x[n, t], coef[k] @ xr, covs[k])
                assert got[n, t, k] == pytest.approx(want, rel=1e-9)


def simulate_ar_hsmm(seed: int, num_seq: int = 4) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Three 2-D AR(1) regimes (a damped rotation, a decay to a goal, a drift), 40-70 frames each."""
    rng = np.random.default_rng(seed)

    def rot(w: float) -> np.ndarray:
        return np.array([[np.cos(w), -np.sin(w)], [np.sin(w), np.cos(w)]])

    coefs = [0.99 * rot(0.3), 0.9 * np.eye(2), rot(-0.1)]
    bias = [np.zeros(2), np.array([0.1, -0.1]), np.array([0.05, 0.05])]
    seqs, labs = [], []
    for _ in range(num_seq):
        y, z = [rng.normal(size=2)], []
        for k in [*rng.permutation(3).tolist(), *rng.permutation(3).tolist()]:
            for _ in range(int(rng.integers(40, 70))):
                y.append(coefs[k] @ y[-1] + bias[k] + 0.05 * rng.normal(size=2))
                z.append(k)
        seqs.append(np.array(y[1:]))
        labs.append(np.array(z))
    return seqs, labs


@pytest.mark.slow
def test_ar_hsmm_recovers_simulated_states():
    """2 chains x (40 + 20) sweeps: 0.989-0.996 with 3 states on keys 0-4; the Gaussian emission gets 0.39 (8 states).

    One chain gave 0.83-0.995 over keys 0-4 (a regime split over two states on some keys), too close to the bound.
    """
    from bayeskino import hsmm

    seqs, labs = simulate_ar_hsmm(0)
    cfg = HSMMConfig(max_states=8, max_duration=150, num_chains=2, num_warmup=40, num_samples=20, ar_order=1)
    post = hsmm.fit_arrays(seqs, cfg, key=0)
    acc = hsmm.frame_accuracy(list(post.reference_states), labs)
    assert acc >= 0.9, acc
    assert 3 <= post.used_states.size <= 6


@pytest.mark.parametrize("emission", ["full", "diag"])
def test_prior_predictive_ar_hsmm_follows_its_own_dynamics(emission):
    """Simulated AR sequences: whitened one-step residuals under the drawn (A, Sigma) are N(0, 1)."""
    import jax
    import jax.numpy as jnp
    from numpyro.infer import Predictive

    from bayeskino.hsmm.emissions.ar import lagged_regressors
    from bayeskino.hsmm.model import hsmm_model

    # lambda = 1 keeps prior draws of A near the random walk (coefficient sd ~0.1): with the default
    # lambda (sd ~1) most draws are explosive and 60 float32 frames overflow.
    cfg = HSMMConfig(
        max_states=4, max_duration=30, ar_order=2, emission=emission, ar_noise_scale=0.01, ar_prior_precision=1.0
    )
    lengths = np.array([60, 45])
    out = Predictive(hsmm_model, num_samples=3)(jax.random.key(1), None, lengths, cfg, 2)
    x, states, ar = (np.asarray(out[k], np.float64) for k in ("x", "states", "ar"))
    cov = np.asarray(out["cov"]) if emission == "full" else np.asarray(out["var"])[..., None] * np.eye(2)
    assert x.shape == (3, 2, 60, 2) and ar.shape == (3, 4, 2, 5)
    z2 = []
    for d in range(3):
        reg = np.asarray(lagged_regressors(jnp.asarray(x[d]), 2), np.float64)
        for n, length in enumerate(lengths):
            for t in range(2, length):
                s = int(states[d, n, t])
                r = x[d, n, t] - ar[d, s] @ reg[n, t]
                w = np.linalg.solve(np.linalg.cholesky(cov[d, s]), r)
                z2.append(w @ w / 2.0)
    # mean of chi2(2)/2 over ~300 frames: 1 +- 0.06 (sd); 0.25 tolerance is > 4 sd
    assert np.mean(z2) == pytest.approx(1.0, abs=0.25)
    assert np.all(states[:, 1, 45:] == -1)
