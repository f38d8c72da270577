"""Fixtures of the HSMM tests: tiny random models in float64 numpy, one small fit shared by test_fit and test_mcmc."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bayeskino.containers.hsmm import HSMMConfig

#: 2 chains x (15 + 10) sweeps; one warm-up split-merge move (before sweep 10, as 10 <= 0.7 * 15)
SMALL = HSMMConfig(
    max_states=4, max_duration=12, num_chains=2, num_warmup=15, num_samples=10, emission="diag", duration_rate=0.2
)


def tiny_model(rng: np.random.Generator, t: int, num_states: int, d_max: int, *, zero_diag: bool = True):
    """Random (log_pi, log_a, log_dur, log_surv, ll) for an HSMM; log_surv from the pmf."""
    a = rng.dirichlet(np.ones(num_states), size=num_states)
    if zero_diag:
        np.fill_diagonal(a, 0.0)
        a /= a.sum(1, keepdims=True)
    pi = rng.dirichlet(np.ones(num_states))
    dur = rng.dirichlet(np.ones(d_max), size=num_states)
    surv = np.cumsum(dur[:, ::-1], 1)[:, ::-1]
    ll = rng.normal(size=(t, num_states)) * 2.0
    with np.errstate(divide="ignore"):
        return np.log(pi), np.log(a), np.log(dur), np.log(surv), ll


def planted(rng: np.random.Generator, n: int = 2, seg: int = 20) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Sequences of 3 planted states (one-hot means, noise 0.3), segments of ``seg`` samples, and their labels."""
    seqs, labels = [], []
    for _ in range(n):
        z = np.repeat(rng.permutation(3), seg)
        seqs.append(np.eye(3)[z] * 3.0 + 0.3 * rng.normal(size=(z.size, 3)))
        labels.append(z)
    return seqs, labels


@pytest.fixture(scope="session")
def small_fit():
    """``(seqs, labels, posterior)`` of ``fit_arrays(planted(default_rng(0)), SMALL, key=0)``.

    One fit (its sweep's compile is most of its time) for the tests of tests/hsmm/test_fit.py and
    those of test_mcmc.py that compare other drivers with it: they share the xdist group
    ``"hsmm_fit"``, so one worker computes it. It warns of D_max (segments of 20 samples,
    max_duration 12); any other warning fails it (the test configuration's filters).
    """
    from bayeskino import hsmm
    from bayeskino.errors import HSMMDurationWarning

    seqs, labels = planted(np.random.default_rng(0))
    with pytest.warns(HSMMDurationWarning):
        post = hsmm.fit_arrays(seqs, SMALL, key=0)
    return seqs, labels, post


@pytest.fixture
def x64():
    """Run the test body with JAX in float64."""
    import jax

    with jax.enable_x64(True):
        yield


def mniw_evidence(xr: np.ndarray, yr: np.ndarray, config) -> float:
    """Reference log evidence of stacked regression rows under the segmental / AR MNIW prior of ``config``.

    ``yr`` (n, F) on ``xr`` (n, P): ``Sigma ~ IW(nu0, psi_s I)``, ``B | Sigma ~ MN(0, Sigma, (lambda I)^-1)``
    with ``nu0 = F + niw_nu0_extra``, ``psi_s = ar_noise_scale (nu0 - F - 1)``, ``lambda = ar_prior_precision``.
    """
    from scipy.special import multigammaln

    f, p = yr.shape[1], xr.shape[1]
    nu0 = f + config.niw_nu0_extra
    psi_s = config.ar_noise_scale * (nu0 - f - 1.0)
    lam = config.ar_prior_precision
    kn = lam * np.eye(p) + xr.T @ xr
    mn = yr.T @ xr @ np.linalg.inv(kn)
    psin = psi_s * np.eye(f) + yr.T @ yr - mn @ kn @ mn.T
    nun = nu0 + yr.shape[0]
    return float(
        -0.5 * yr.size * math.log(math.pi)
        + 0.5 * f * (p * math.log(lam) - np.linalg.slogdet(kn)[1])
        + 0.5 * nu0 * f * math.log(psi_s)
        - 0.5 * nun * np.linalg.slogdet(psin)[1]
        + multigammaln(0.5 * nun, f)
        - multigammaln(0.5 * nu0, f)
    )
