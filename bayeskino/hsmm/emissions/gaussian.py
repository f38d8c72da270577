"""Gaussian emissions: one Normal-inverse-Wishart state per region of feature space (``ar_order=0``).

``x_t | z_t = k ~ N(mu_k, Sigma_k)`` with ``Sigma_k ~ IW(nu0, Psi0)``, ``mu_k | Sigma_k ~
N(0, Sigma_k / kappa0)``, ``nu0 = F + niw_nu0_extra``, ``Psi0 = niw_scale (nu0 - F - 1) I``; with
``emission="diag"`` every feature is an independent Normal-inverse-gamma. The statistics are the
ζ-weighted ``(count, sum x, sum x x^T)`` of each state's frames, taken less the demonstration
offsets when the config has them (:mod:`bayeskino.hsmm.offsets`).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm._random import gamma_sample
from bayeskino.hsmm.emissions._conjugate import ig_evidence, inverse_wishart, iw_evidence
from bayeskino.hsmm.emissions.base import AbstractEmission

__all__ = ["GaussianEmission", "emission_log_likelihoods"]

Array = jax.Array


def emission_log_likelihoods(x: Array, mean: Array, cov: Array) -> Array:
    """Gaussian log densities of every frame under every state.

    Args:
        x: (N, T, F) observations.
        mean: (L, F) means.
        cov: (L, F, F) covariances (positive definite).

    Returns:
        (N, T, L) log densities.
    """
    f = x.shape[-1]
    chol = jnp.linalg.cholesky(cov)
    eye = jnp.broadcast_to(jnp.eye(f, dtype=x.dtype), cov.shape)
    inv = jax.scipy.linalg.solve_triangular(chol, eye, lower=True)  # (L, F, F): inv @ (x - mu) whitens
    z = jnp.einsum("ntf,lgf->ntlg", x, inv) - jnp.einsum("lf,lgf->lg", mean, inv)[None, None]
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=1, axis2=2)), axis=1)
    return -0.5 * (jnp.sum(z * z, axis=-1) + logdet[None, None] + f * math.log(2.0 * math.pi))


class GaussianEmission(AbstractEmission):
    """Normal-inverse-Wishart (``emission="full"``) or Normal-inverse-gamma (``"diag"``) states."""

    name = "gaussian"

    @classmethod
    def applies(cls, config: HSMMConfig) -> bool:  # noqa: D102
        return config.ar_order == 0 and config.emission in ("full", "diag")

    def centred(self, offset: Array | None) -> Array:
        """(N, T, F) observations less their demonstration's (N, F) offset (the data when offsets are off)."""
        if not self.offsets or offset is None:
            return self.x
        return (self.x - offset[:, None, :]) * self.mask[..., None]

    def log_likelihoods(self, params: Any) -> Array:  # noqa: D102
        return emission_log_likelihoods(self.centred(params.offset), params.mean, params.cov)

    def stats(self, labels: Array, offset: Array | None = None) -> tuple[Array, ...]:  # noqa: D102
        _, w = self._weights(labels, self.mask)
        if self.offsets and offset is not None:
            count = jnp.sum(w, axis=(0, 1))
            xc = self.centred(offset)
            sx = jnp.einsum("ntl,ntf->lf", w, xc)
            sxx = jnp.einsum("ntl,ntf,ntg->lfg", w, xc, xc)
            return count, sx, sxx
        return self._moments(w)

    def zero_stats(self) -> tuple[Array, ...]:  # noqa: D102
        return self._zero_moments()

    def _prior(self) -> tuple[float, float]:
        """(nu0, psi_s) of the NIW prior ``IW(nu0, psi_s I)``, or (nu0, psi0) of the NIG's per-dimension IG."""
        cfg, f = self.config, self.num_features
        nu0 = f + cfg.niw_nu0_extra
        if cfg.emission != "diag":
            return nu0, cfg.niw_scale * (nu0 - f - 1.0 if nu0 - f - 1.0 > 0 else 1.0)
        return nu0, cfg.niw_scale * max(nu0 - 2.0, 1e-3)

    def collapsed(self, count: Array, sx: Array, sxx: Array) -> Array:  # noqa: D102
        cfg, f, dt = self.config, self.num_features, self.dtype
        kappa_n = cfg.niw_kappa0 + count
        nu0, psi_s = self._prior()
        m_n = sx / kappa_n[:, None]
        half_log_kappa = 0.5 * f * (jnp.log(cfg.niw_kappa0) - jnp.log(kappa_n))
        if cfg.emission != "diag":
            psi0 = psi_s * jnp.eye(f, dtype=dt)
            psi_n = psi0[None] + sxx - kappa_n[:, None, None] * m_n[:, :, None] * m_n[:, None, :]
            psi_n = 0.5 * (psi_n + jnp.swapaxes(psi_n, 1, 2))
            return iw_evidence(count, nu0, psi_s, psi_n) + half_log_kappa
        psi0 = psi_s
        sxx_d = jnp.diagonal(sxx, axis1=1, axis2=2)
        b_n = 0.5 * (psi0 + sxx_d - kappa_n[:, None] * m_n**2)
        per_dim = ig_evidence(count, 0.5 * nu0, 0.5 * psi0, b_n)
        return -0.5 * count * f * math.log(2.0 * math.pi) + half_log_kappa + jnp.sum(per_dim, axis=1)

    def sample(self, key: Array, count: Array, sx: Array, sxx: Array) -> tuple[Array, Array, Array]:  # noqa: D102
        mean, cov = self.sample_niw(key, count, sx, sxx)
        return mean, cov, jnp.zeros((*mean.shape, 0), self.dtype)

    def sample_niw(self, key: Array, count: Array, sx: Array, sxx: Array) -> tuple[Array, Array]:
        """NIW (or NIG) posterior draws of every state's mean (L, F) and covariance (L, F, F)."""
        cfg, f, dt = self.config, self.num_features, self.dtype
        num = count.shape[0]
        k_cov, k_mean = jax.random.split(key)
        kappa_n = cfg.niw_kappa0 + count
        nu0, psi_s = self._prior()
        nu_n = nu0 + count
        m_n = sx / kappa_n[:, None]
        if cfg.emission != "diag":
            psi0 = psi_s * jnp.eye(f, dtype=dt)
            psi_n = psi0[None] + sxx - kappa_n[:, None, None] * m_n[:, :, None] * m_n[:, None, :]
            psi_n = 0.5 * (psi_n + jnp.swapaxes(psi_n, 1, 2))
            cov, xf = inverse_wishart(k_cov, psi_n, nu_n)
            z = jax.random.normal(k_mean, (num, f), dt)
            mean = m_n + jnp.einsum("lfg,lg->lf", xf, z) / jnp.sqrt(kappa_n)[:, None]
        else:
            psi0 = psi_s
            sxx_d = jnp.diagonal(sxx, axis1=1, axis2=2) if sxx.ndim == 3 else sxx
            b_n = 0.5 * (psi0 + sxx_d - kappa_n[:, None] * m_n**2)
            a_n = 0.5 * nu_n[:, None]
            var = b_n / gamma_sample(k_cov, jnp.broadcast_to(a_n, b_n.shape))
            z = jax.random.normal(k_mean, (num, f), dt)
            mean = m_n + jnp.sqrt(var / kappa_n[:, None]) * z
            cov = var[:, :, None] * jnp.eye(f, dtype=dt)[None]
        return mean, cov
