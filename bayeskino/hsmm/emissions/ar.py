"""Autoregressive emissions (``ar_order = p >= 1``, ``ar_structure="full"``): one linear dynamical regime per state.

The AR-HSMM of Fox et al. 2011 ("Bayesian nonparametric inference of switching dynamic linear
models", IEEE TSP 59(4)) and pyhsmm's ``autoregressive`` package, used for demonstration
segmentation by Niekum et al. 2012 ("Learning and generalization of complex tasks from
unstructured demonstrations", IROS): ``y_t | y_{t-1..t-p}, z_t = k ~ N(A_k x_t, Sigma_k)`` with
regressors ``x_t = [y_{t-1}; ...; y_{t-p}; 1]`` (P = pF + 1) and the matrix-normal-inverse-Wishart
prior ``Sigma_k ~ IW(nu0, Psi0)``, ``A_k | Sigma_k ~ MN(M0, Sigma_k, K0^{-1})``, K0 = lambda I. One
state then holds a whole linear dynamical regime (a movement converging on a goal, an
oscillation) instead of one region of feature space. Given the labels the update is conjugate:
``K_n = K0 + sum x x^T``, ``M_n = (M0 K0 + sum y x^T) K_n^{-1}``, ``Psi_n = Psi0 + sum y y^T + M0 K0
M0^T - M_n K_n M_n^T``, ``nu_n = nu0 + n``; ``Sigma ~ IW(nu_n, Psi_n)``, ``A = M_n + Sigma^{1/2} Z
K_n^{-1/2}``. The statistics are additive over frames (so split-merge moves can sum them) and
taken of ``y - M_ref x`` with M_ref the pooled least-squares fit of all frames: the same model
with ``A = M_ref + B``, ``B ~ MN(M0 - M_ref, ...)``, but ``Psi_n`` no longer cancels ``sum y y^T``
down to the tiny innovations in float32. The first p frames of each sequence are conditioned on
(emission log-density 0 under every state, outside the statistics). With ``emission="diag"`` each
output dimension is an independent Normal-inverse-gamma regression.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm import _linalg
from bayeskino.hsmm._random import gamma_sample
from bayeskino.hsmm.emissions._conjugate import ig_evidence, inverse_wishart, iw_evidence
from bayeskino.hsmm.emissions.base import AbstractEmission

__all__ = ["AREmission", "ar_emission_log_likelihoods", "ar_noise_prior", "ar_prior_mean", "lagged_regressors"]

Array = jax.Array


def lagged_regressors(x: Array, order: int) -> Array:
    """AR regressors ``[y_{t-1}; ...; y_{t-p}; 1]`` of every frame (zeros before the start).

    Args:
        x: (N, T, F) observations.
        order: p >= 1.

    Returns:
        (N, T, p F + 1) regressors; rows t < p are incomplete (the sampler conditions on them).
    """
    lags = [jnp.pad(x, ((0, 0), (lag, 0), (0, 0)))[:, : x.shape[1]] for lag in range(1, order + 1)]
    return jnp.concatenate([*lags, jnp.ones((*x.shape[:2], 1), x.dtype)], axis=-1)


def ar_prior_mean(num_features: int, order: int, dtype: jnp.dtype = jnp.float32) -> Array:
    """(F, pF + 1) prior mean M0 of the AR coefficients: identity on the first lag (random walk)."""
    p = order * num_features + 1
    return jnp.eye(num_features, p, dtype=dtype)


def ar_emission_log_likelihoods(x: Array, reg: Array, coef: Array, cov: Array, order: int) -> Array:
    """AR log densities ``log N(y_t; A_k x_t, Sigma_k)`` of every frame under every state.

    Args:
        x: (N, T, F) observations y.
        reg: (N, T, P) regressors (:func:`lagged_regressors`).
        coef: (L, F, P) coefficients A_k.
        cov: (L, F, F) innovation covariances (positive definite).
        order: p; frames t < p get log density 0 (conditioned on).

    Returns:
        (N, T, L) log densities.
    """
    f = x.shape[-1]
    chol = _linalg.cholesky(cov)
    eye = jnp.broadcast_to(jnp.eye(f, dtype=x.dtype), cov.shape)
    inv = _linalg.solve_triangular(chol, eye, lower=True)
    pred = jnp.einsum("ntp,lfp->ntlf", reg, coef)
    z = jnp.einsum("ntlf,lgf->ntlg", x[:, :, None, :] - pred, inv)
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=1, axis2=2)), axis=1)
    ll = -0.5 * (jnp.sum(z * z, axis=-1) + logdet[None, None] + f * math.log(2.0 * math.pi))
    return jnp.where((jnp.arange(x.shape[1]) >= order)[None, :, None], ll, 0.0)


def ar_noise_prior(config: HSMMConfig, num_features: int) -> tuple[float, float]:
    """(nu0, psi_s) of the AR noise: IW(nu0, psi_s I) (full) or per-dimension IG(nu0 / 2, psi_s / 2) (diag)."""
    cfg, f = config, num_features
    nu0 = f + cfg.niw_nu0_extra
    if cfg.emission != "diag":
        return nu0, cfg.ar_noise_scale * (nu0 - f - 1.0 if nu0 - f - 1.0 > 0 else 1.0)
    return nu0, cfg.ar_noise_scale * max(nu0 - 2.0, 1e-3)


def _pooled_fit(x: Array, reg: Array, mask: Array) -> Array:
    """(F, P) least-squares AR coefficients of all frames pooled (a reference point, any value is exact)."""
    w = mask[..., None]
    srr = jnp.einsum("ntp,ntq->pq", reg * w, reg)
    syr = jnp.einsum("ntf,ntp->fp", x * w, reg)
    scale = jnp.trace(srr) / srr.shape[0]
    sol = _linalg.solve(srr + 1e-6 * scale * jnp.eye(srr.shape[0], dtype=x.dtype), syr.T)
    return sol.T


class AREmission(AbstractEmission):
    """Vector autoregression of order p per state under the MNIW prior (full or diagonal noise).

    Statistics: ``(count, sx, sxx)`` of all frames, then ``(n (L,), srr (L, P, P), syr (L, F, P),
    syy (L, F, F))`` of the frames with a complete regressor, about the pooled fit ``m_ref``.
    """

    name = "ar"

    @classmethod
    def applies(cls, config: HSMMConfig) -> bool:  # noqa: D102
        return config.ar_order > 0 and config.ar_structure == "full"

    def __init__(self, x: Array, lengths: Array, config: HSMMConfig, *, zeta: float, offsets: bool) -> None:
        super().__init__(x, lengths, config, zeta=zeta, offsets=offsets)
        self.setup()

    def setup(self) -> None:
        """Precompute the regressors, the pooled fit and the per-frame regression statistics."""
        n, t, f = self.x.shape
        self.ar_order = int(self.config.ar_order)
        self.reg = lagged_regressors(self.x, self.ar_order)  # (N, T, P)
        p = self.reg.shape[-1]
        self.num_regressors = p
        self.mask_ar = self.mask * (jnp.arange(t) >= self.ar_order)[None, :].astype(self.dtype)
        self.m_ref = _pooled_fit(self.x, self.reg, self.mask_ar)
        resid = self.x - jnp.einsum("ntp,fp->ntf", self.reg, self.m_ref)
        self.rr = jnp.einsum("ntp,ntq->ntpq", self.reg, self.reg).reshape(n, t, p * p)
        self.yr = jnp.einsum("ntf,ntp->ntfp", resid, self.reg).reshape(n, t, f * p)
        self.ryy = jnp.einsum("ntf,ntg->ntfg", resid, resid).reshape(n, t, f * f)
        self.m0 = ar_prior_mean(f, self.ar_order, self.dtype) - self.m_ref  # prior mean of B = A - M_ref

    def log_likelihoods(self, params: Any) -> Array:  # noqa: D102
        return ar_emission_log_likelihoods(self.x, self.reg, params.ar, params.cov, self.ar_order)

    def stats(self, labels: Array, offset: Array | None = None) -> tuple[Array, ...]:  # noqa: D102
        num, f, p = self.num_states, self.num_features, self.num_regressors
        onehot, w = self._weights(labels, self.mask)
        count, sx, sxx = self._moments(w)
        wa = onehot * (self.zeta * self.mask_ar)[..., None]
        srr = jnp.einsum("ntl,ntk->lk", wa, self.rr).reshape(num, p, p)
        syr = jnp.einsum("ntl,ntk->lk", wa, self.yr).reshape(num, f, p)
        syy = jnp.einsum("ntl,ntk->lk", wa, self.ryy).reshape(num, f, f)
        return count, sx, sxx, jnp.sum(wa, axis=(0, 1)), srr, syr, syy

    def zero_stats(self) -> tuple[Array, ...]:  # noqa: D102
        num, f, p, dt = self.num_states, self.num_features, self.num_regressors, self.dtype
        zero_n = jnp.zeros((num,), dt)
        extra = (zero_n, jnp.zeros((num, p, p), dt), jnp.zeros((num, f, p), dt), jnp.zeros((num, f, f), dt))
        return (*self._zero_moments(), *extra)

    def posterior(self, n: Array, srr: Array, syr: Array, syy: Array) -> tuple[Array, Array, Array]:
        """MNIW posterior of every state's ``B = A - M_ref`` from its additive regression statistics.

        Args:
            n: (L,) frames; srr: (L, P, P) ``sum x x^T``; syr: (L, F, P) ``sum r x^T``; syy: (L, F, F)
                ``sum r r^T``, with ``r = y - M_ref x``.

        Returns:
            ``(chol_k (L, P, P), m_n (L, F, P), psi_n (L, F, F))``: Cholesky factor of K_n, posterior
            mean of B and scale of Sigma.
        """
        lam = self.config.ar_prior_precision
        p, f, dt = self.num_regressors, self.num_features, self.dtype
        k_n = lam * jnp.eye(p, dtype=dt)[None] + srr
        chol_k = _linalg.cholesky(0.5 * (k_n + jnp.swapaxes(k_n, 1, 2)))
        rhs = lam * jnp.swapaxes(self.m0, 0, 1)[None] + jnp.swapaxes(syr, 1, 2)  # (L, P, F): K0 M0^T + sum x r^T
        half = _linalg.solve_triangular(chol_k, rhs, lower=True)  # R^{-1} rhs, K_n = R R^T
        m_n = jnp.swapaxes(_linalg.solve_triangular(chol_k, half, lower=True, trans=1), 1, 2)
        _, psi_s = ar_noise_prior(self.config, f)
        prior = psi_s * jnp.eye(f, dtype=dt) + lam * self.m0 @ self.m0.T
        psi_n = prior[None] + syy - jnp.swapaxes(half, 1, 2) @ half  # M_n K_n M_n^T = half^T half
        return chol_k, m_n, 0.5 * (psi_n + jnp.swapaxes(psi_n, 1, 2))

    def collapsed(self, count: Array, sx: Array, sxx: Array, *ar_stats: Array) -> Array:
        """(L,) log marginal likelihood ``p(Y_k | X_k)`` of each state's AR frames under the MNIW prior.

        ``-nF/2 log pi + F/2 (log|K0| - log|K_n|) + nu0/2 log|Psi0| - nu_n/2 log|Psi_n| +
        log Gamma_F(nu_n/2) - log Gamma_F(nu0/2)`` (full); a product of NIG regressions (diag).
        """
        n, srr, syr, syy = ar_stats
        cfg, f, p = self.config, self.num_features, self.num_regressors
        chol_k, _, psi_n = self.posterior(n, srr, syr, syy)
        nu0, psi_s = ar_noise_prior(cfg, f)
        logdet_k = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol_k, axis1=1, axis2=2)), axis=1)
        half_k = 0.5 * (p * math.log(cfg.ar_prior_precision) - logdet_k)
        if cfg.emission != "diag":
            return iw_evidence(n, nu0, psi_s, psi_n) + f * half_k
        b_n = 0.5 * jnp.diagonal(psi_n, axis1=1, axis2=2)
        per_dim = half_k[:, None] + ig_evidence(n, 0.5 * nu0, 0.5 * psi_s, b_n)
        return -0.5 * n * f * math.log(2.0 * math.pi) + jnp.sum(per_dim, axis=1)

    def sample(self, key: Array, count: Array, sx: Array, sxx: Array, *ar_stats: Array) -> tuple[Array, Array, Array]:
        """MNIW draws ``Sigma ~ IW(nu_n, Psi_n)``, ``A = M_ref + M_n + Sigma^{1/2} Z K_n^{-1/2}`` per state.

        Returns ``(mean (L, F), cov (L, F, F), ar (L, F, P))``, ``mean`` the frames' posterior mean
        (a summary only).
        """
        cfg, f, p, dt = self.config, self.num_features, self.num_regressors, self.dtype
        n = ar_stats[0]
        num = n.shape[0]
        chol_k, m_n, psi_n = self.posterior(*ar_stats)
        k_cov, k_a = jax.random.split(key)
        nu0, _ = ar_noise_prior(cfg, f)
        nu_n = nu0 + n
        if cfg.emission != "diag":
            cov, xf = inverse_wishart(k_cov, psi_n, nu_n)
        else:
            b_n = 0.5 * jnp.diagonal(psi_n, axis1=1, axis2=2)
            var = b_n / gamma_sample(k_cov, jnp.broadcast_to(0.5 * nu_n[:, None], b_n.shape))
            cov = var[:, :, None] * jnp.eye(f, dtype=dt)[None]
            xf = jnp.sqrt(var)[:, :, None] * jnp.eye(f, dtype=dt)[None]
        # K_n = R R^T: Z R^{-1} has row covariance K_n^{-1}.
        eye = jnp.broadcast_to(jnp.eye(p, dtype=dt), chol_k.shape)
        r_inv = _linalg.solve_triangular(chol_k, eye, lower=True)
        z = jax.random.normal(k_a, (num, f, p), dt)
        ar = self.m_ref[None] + m_n + xf @ z @ r_inv
        mean = sx / (cfg.niw_kappa0 + count)[:, None]
        return mean, cov, ar
