"""Demonstration-specific offsets of the Gaussian emissions: a random effect per sequence (pure JAX).

The same phase recorded at another place or posture gets a state of its own when every
demonstration must share the state means exactly. With offsets the emission model is

    x_{n,t} = b_n + mu_{z_{n,t}} + e,   e ~ N(0, Sigma_{z_{n,t}}),   b_n ~ N(0, s^2 I),

one offset ``b_n`` (F,) per sequence shared by all its states. Given the segmentation and the
emission parameters the offset's conditional is Gaussian (with the coarsened likelihood every
frame weighted by ζ):

    P_n = I / s^2 + ζ Σ_k c_nk Σ_k^{-1},   h_n = ζ Σ_k Σ_k^{-1} (S_nk - c_nk mu_k),
    b_n ~ N(P_n^{-1} h_n, P_n^{-1}),

``c_nk`` the frames of sequence n in state k and ``S_nk`` their sum. The sampler alternates it
with the segmentation and the emission parameters (which then see ``x - b_n``): exact blocked
Gibbs for the extended model.

With a hyperprior ``s^2 ~ InvGamma(a, c)`` (``HSMMConfig.offset_scale_prior``) the variance is a
random effect's variance like any other: given the N offsets of F components its conditional is

    s^2 | b ~ InvGamma(a + N F / 2, c + sum_n |b_n|^2 / 2),

drawn after the offsets in every sweep. The offsets are not coarsened (they are parameters, not
frames), so their variance's conditional is the ordinary one.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpyro.distributions as dist

from bayeskino.hsmm import _linalg

__all__ = ["offset_log_prior", "offset_variance_log_prior", "sample_offset_variance", "sample_offsets"]

Array = jax.Array


def sample_offsets(
    key: Array, x: Array, weight: Array, labels: Array, mean: Array, cov: Array, prior_scale: float
) -> Array:
    """Draw every sequence's offset from its Gaussian conditional.

    Args:
        key: PRNG key.
        x: (N, T, F) observations (without offsets).
        weight: (N, T) frame weights: ζ on valid frames, 0 on padding.
        labels: (N, T) int state labels.
        mean: (L, F) state means.
        cov: (L, F, F) state covariances.
        prior_scale: s, prior standard deviation of each offset component.

    Returns:
        (N, F) offsets.
    """
    num, f = mean.shape
    dt = x.dtype
    onehot = jax.nn.one_hot(labels, num, dtype=dt) * weight[..., None]  # (N, T, L), ζ-weighted
    counts = jnp.sum(onehot, axis=1)  # (N, L)
    sums = jnp.einsum("ntl,ntf->nlf", onehot, x)  # (N, L, F)
    eye = jnp.eye(f, dtype=dt)
    chol_cov = _linalg.cholesky(cov)
    prec = _linalg.solve_triangular(chol_cov, jnp.broadcast_to(eye, cov.shape), lower=True)
    prec = jnp.swapaxes(prec, 1, 2) @ prec  # (L, F, F) Sigma_k^{-1}
    p = eye / prior_scale**2 + jnp.einsum("nl,lfg->nfg", counts, prec)
    h = jnp.einsum("lfg,nlg->nf", prec, sums - counts[..., None] * mean[None])
    chol = _linalg.cholesky(0.5 * (p + jnp.swapaxes(p, 1, 2)))  # P = R R^T
    # mean P^{-1} h; a draw adds R^{-T} z (covariance P^{-1})
    half = _linalg.solve_triangular(chol, h[..., None], lower=True)
    centre = _linalg.solve_triangular(chol, half, lower=True, trans=1)[..., 0]
    z = jax.random.normal(key, h.shape, dt)[..., None]
    return centre + _linalg.solve_triangular(chol, z, lower=True, trans=1)[..., 0]


def offset_log_prior(offset: Array, prior_scale: float | Array) -> Array:
    """() log density of the (N, F) offsets under their N(0, s^2 I) prior (``prior_scale`` s, () or float)."""
    n = offset.size
    return -0.5 * jnp.sum(offset**2) / prior_scale**2 - n * (jnp.log(prior_scale) + 0.5 * math.log(2 * math.pi))


def sample_offset_variance(key: Array, offset: Array, prior: tuple[float, float]) -> Array:
    """() draw of the offsets' variance s^2 from its InvGamma conditional given the (N, F) offsets.

    ``prior``: (shape a, scale c) of the InvGamma hyperprior; the draw is
    ``(c + sum b^2 / 2) / G`` with ``G ~ Gamma(a + N F / 2, 1)``.
    """
    a, c = prior
    shape = a + 0.5 * offset.size
    g = jax.random.gamma(key, jnp.asarray(shape, offset.dtype), dtype=offset.dtype)
    return (c + 0.5 * jnp.sum(offset**2)) / g


def offset_variance_log_prior(var: Array, prior: tuple[float, float]) -> Array:
    """() log density of the variance ``var`` (s^2) under its InvGamma(shape a, scale c) hyperprior."""
    return dist.InverseGamma(*prior).log_prob(var)
