"""Conjugate pieces shared by the emission families: inverse-Wishart draws and collapsed evidence terms."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax.scipy.special import gammaln, multigammaln

from bayeskino.hsmm import _linalg
from bayeskino.hsmm._random import gamma_sample

__all__ = ["ig_evidence", "inverse_wishart", "iw_evidence"]

Array = jax.Array


def inverse_wishart(key: Array, psi_n: Array, nu_n: Array) -> tuple[Array, Array]:
    """``Sigma ~ IW(nu_n, Psi_n)`` per state (Bartlett) and a square root X (Sigma = X X^T).

    Args:
        key: PRNG key.
        psi_n: (L, F, F) scale matrices (positive definite).
        nu_n: (L,) degrees of freedom (> F - 1).

    Returns:
        ``(cov (L, F, F), root (L, F, F))``.
    """
    num, f, dt = psi_n.shape[0], psi_n.shape[1], psi_n.dtype
    u = jnp.linalg.cholesky(psi_n)
    # Bartlett: A lower triangular, A_ii^2 ~ chi2(nu - i), A_ij ~ N(0, 1) below the diagonal.
    k1, k2 = jax.random.split(key)
    dof = nu_n[:, None] - jnp.arange(f, dtype=dt)[None, :]
    diag = jnp.sqrt(2.0 * gamma_sample(k1, 0.5 * dof))
    low = jnp.tril(jax.random.normal(k2, (num, f, f), dt), -1)
    a = low + diag[:, :, None] * jnp.eye(f, dtype=dt)[None]
    # Sigma = X X^T with X = U A^{-T}  (Sigma^{-1} = U^{-T} A A^T U^{-1} ~ Wishart(nu, Psi^{-1})).
    xt = jax.scipy.linalg.solve_triangular(a, jnp.swapaxes(u, 1, 2), lower=True)
    xf = jnp.swapaxes(xt, 1, 2)
    cov = xf @ jnp.swapaxes(xf, 1, 2)
    return 0.5 * (cov + jnp.swapaxes(cov, 1, 2)), xf


def iw_evidence(count: Array, nu0: float, psi_s: float, psi_n: Array) -> Array:
    """Inverse-Wishart part of a collapsed Gaussian marginal, shared by the NIW and MNIW priors.

    ``-nF/2 log pi + log Gamma_F(nu_n/2) - log Gamma_F(nu0/2) + nu0/2 log|psi_s I| - nu_n/2 log|Psi_n|``
    with ``nu_n = nu0 + n``; the prior-precision (kappa or K) term is the caller's.

    Args:
        count: (L,) frames per state.
        nu0: prior degrees of freedom.
        psi_s: prior scale, Psi0 = psi_s I.
        psi_n: (L, F, F) posterior scale matrices.

    Returns:
        (L,) log evidence terms.
    """
    f = psi_n.shape[-1]
    nu_n = nu0 + count
    logdet_n = 2.0 * jnp.sum(jnp.log(jnp.diagonal(_linalg.cholesky(psi_n), axis1=1, axis2=2)), axis=1)
    return (
        -0.5 * count * f * math.log(math.pi)
        + multigammaln(0.5 * nu_n, f)
        - multigammaln(jnp.full_like(nu_n, 0.5 * nu0), f)
        + 0.5 * nu0 * f * math.log(psi_s)
        - 0.5 * nu_n * logdet_n
    )


def ig_evidence(count: Array, a0: float, b0: float, b_n: Array) -> Array:
    """Inverse-gamma part of a collapsed marginal per dimension (NIG / diagonal MNIW priors).

    Args:
        count: (L,) frames per state.
        a0, b0: prior shape and rate.
        b_n: (L, F) posterior rates.

    Returns:
        (L, F) ``a0 log b0 - a_n log b_n + log Gamma(a_n) - log Gamma(a0)``, ``a_n = a0 + n/2``.
    """
    a_n = a0 + 0.5 * count[:, None]
    return a0 * math.log(b0) - a_n * jnp.log(b_n) + gammaln(a_n) - gammaln(a0)
