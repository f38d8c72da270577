"""Compile-friendly random draws used by the Gibbs sampler and the duration priors (pure JAX)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["gamma_sample", "log_dirichlet", "log_gamma_sample"]

Array = jax.Array


def log_gamma_sample(key: Array, shape: Array, *, rounds: int = 12) -> Array:
    """Log of Gamma(shape, 1) draws, elementwise, without a while loop (fast to compile).

    Marsaglia-Tsang for ``shape + 1`` with ``rounds`` vectorised proposals (acceptance >= 0.95
    per round, so all fail with probability < 1e-15), boosted by ``U^(1/shape)``; stable in log
    space for tiny shapes (Dirichlet rows with concentrations ~1e-20).
    """
    a = jnp.maximum(shape, 1e-30)
    dt = a.dtype
    b = a + 1.0
    d = b - 1.0 / 3.0
    c = 1.0 / jnp.sqrt(9.0 * d)
    k_n, k_u, k_b = jax.random.split(key, 3)
    x = jax.random.normal(k_n, (rounds, *a.shape), dt)
    tiny = jnp.finfo(dt).tiny  # not 1e-38: that is subnormal in float32, flushed to 0 on CPU, and log(0) = -inf
    u = jax.random.uniform(k_u, (rounds, *a.shape), dt, minval=tiny)
    v = 1.0 + c * x
    v3 = v * v * v
    ok = (v > 0) & (jnp.log(u) < 0.5 * x * x + d - d * v3 + d * jnp.log(jnp.where(v3 > 0, v3, 1.0)))
    first = jnp.argmax(ok, axis=0)
    v3_acc = jnp.take_along_axis(v3, first[None], 0)[0]
    v3_acc = jnp.where(jnp.any(ok, axis=0), v3_acc, 1.0)
    log_g = jnp.log(d) + jnp.log(v3_acc)
    ub = jax.random.uniform(k_b, a.shape, dt, minval=tiny)
    return log_g + jnp.log(ub) / a


def gamma_sample(key: Array, shape: Array) -> Array:
    """Gamma(shape, 1) draws, elementwise: ``exp`` of :func:`log_gamma_sample`."""
    return jnp.exp(log_gamma_sample(key, shape))


def log_dirichlet(key: Array, alpha: Array) -> Array:
    """Log of a Dirichlet draw along the last axis, stable for tiny concentrations (same shape as alpha)."""
    g = log_gamma_sample(key, alpha)
    return g - jax.nn.logsumexp(g, axis=-1, keepdims=True)
