"""Random draws used by the Gibbs sampler and the duration priors (pure JAX)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["gamma_sample", "log_dirichlet", "log_gamma_sample"]

Array = jax.Array


def log_gamma_sample(key: Array, shape: Array) -> Array:
    """Log of Gamma(shape, 1) draws, elementwise (``jax.random.loggamma``), same shape and dtype as ``shape``.

    Stable in log space for tiny shapes (Dirichlet rows with concentrations ~1e-20, where the
    Gamma draw itself underflows): ``jax.random.loggamma`` boosts ``shape < 1`` by ``U^(1/shape)``
    in log space. Shapes are floored at 1e-30 (a zero concentration gives a draw of about -1e30
    instead of -inf, so a Dirichlet row of only zeros stays finite).
    """
    a = jnp.maximum(shape, 1e-30)
    return jax.random.loggamma(key, a, dtype=a.dtype)


def gamma_sample(key: Array, shape: Array) -> Array:
    """Gamma(shape, 1) draws, elementwise: ``exp`` of :func:`log_gamma_sample`."""
    return jnp.exp(log_gamma_sample(key, shape))


def log_dirichlet(key: Array, alpha: Array) -> Array:
    """Log of a Dirichlet draw along the last axis, stable for tiny concentrations (same shape as alpha)."""
    g = log_gamma_sample(key, alpha)
    return g - jax.nn.logsumexp(g, axis=-1, keepdims=True)
