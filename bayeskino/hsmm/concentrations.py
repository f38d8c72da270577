"""Gibbs updates of the HDP concentrations α, γ (and the sticky κ) under Gamma / Beta hyperpriors.

Fixed concentrations decide how many states the data may buy; the anchors of the field resample
them (Teh et al. 2006, "Hierarchical Dirichlet processes", JASA, section 5.4 and appendix; Fox
et al. 2011, "A sticky HDP-HMM with application to speaker diarization", AoAS, appendix C).
Every update here is exact for the weak-limit model, given the table counts ``m`` that the
transition update already draws (``m_ij ~ CRT(n_ij, α β_j + κ δ_ij)``):

* **α** (or α + κ for the sticky HMM): with the rows integrated out,
  ``p(α | m, n) ∝ p(α) α^{m..} ∏_i Γ(α) / Γ(α + n_i.)``, sampled by the auxiliary-variable
  scheme of Escobar & West (1995) per restaurant: ``w_i ~ Beta(α + 1, n_i.)``,
  ``s_i ~ Bernoulli(n_i. / (n_i. + α))``, ``α ~ Gamma(a + m.. - Σ s_i, b - Σ log w_i)``, iterated.
* **κ** through ``ρ = κ / (α + κ) ~ Beta(c + w.., d + m.. - w..)``, ``w`` the override counts of
  the sticky table counts (Fox et al.).
* **γ**: the global weights ``β ~ Dir(γ / L)`` see the tables' dishes as multinomial draws, so
  ``p(γ | m) ∝ p(γ) Γ(γ) / Γ(γ + m..) ∏_k Γ(γ / L + m.k) / Γ(γ / L)`` (Dirichlet-multinomial,
  exact in the weak limit), sampled by a random-walk Metropolis chain on ``log γ``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.scipy.special import gammaln

from bayeskino.hsmm._random import log_gamma_sample

__all__ = ["sample_alpha", "sample_gamma", "sample_rho"]

Array = jax.Array

#: Inner iterations of the auxiliary-variable scheme for α (each is exact; more mix faster).
_ALPHA_ITERATIONS = 5
#: Metropolis steps on log γ per sweep, and their proposal scale.
_GAMMA_STEPS = 6
_GAMMA_STEP_SCALE = 0.5


def _gamma_draw(key: Array, shape: Array, rate: Array) -> Array:
    return jnp.exp(log_gamma_sample(key, shape)) / rate


def sample_alpha(key: Array, alpha: Array, row_counts: Array, total_tables: Array, shape: float, rate: float) -> Array:
    """Draw the row concentration given the customers per restaurant and the table count.

    Args:
        key: PRNG key.
        alpha: () current value (> 0).
        row_counts: (L,) customers n_i. of every restaurant (transitions out of state i,
            self-transitions included); rows with none carry no information.
        total_tables: () m.., the total table count.
        shape, rate: Gamma(shape, rate) hyperprior.

    Returns:
        () the new value.
    """
    n = row_counts.astype(alpha.dtype)
    active = n > 0

    def body(i: Array, a: Array) -> Array:
        k_w, k_s, k_a = jax.random.split(jax.random.fold_in(key, i), 3)
        # w_i ~ Beta(a + 1, n_i) as Ga / (Ga + Gb)
        lg = log_gamma_sample(k_w, jnp.stack([jnp.broadcast_to(a + 1.0, n.shape), jnp.maximum(n, 1.0)]))
        log_w = lg[0] - jnp.logaddexp(lg[0], lg[1])
        s = jax.random.uniform(k_s, n.shape, a.dtype) < n / (n + a)
        new_shape = shape + total_tables - jnp.sum(jnp.where(active, s, False))
        new_rate = rate - jnp.sum(jnp.where(active, log_w, 0.0))
        return _gamma_draw(k_a, jnp.maximum(new_shape, 1e-3), new_rate)

    return jax.lax.fori_loop(0, _ALPHA_ITERATIONS, body, alpha)


def _log_gamma_conditional(log_g: Array, tables: Array, shape: float, rate: float) -> Array:
    g = jnp.exp(log_g)
    num = tables.shape[0]
    lp = gammaln(g) - gammaln(g + jnp.sum(tables)) + jnp.sum(gammaln(g / num + tables) - gammaln(g / num))
    return lp + shape * log_g - rate * g  # Gamma prior in log g (Jacobian included: g^shape)


def sample_gamma(key: Array, gamma: Array, tables: Array, shape: float, rate: float) -> Array:
    """Draw the top-level concentration from its exact weak-limit conditional (Metropolis on log γ).

    Args:
        key: PRNG key.
        gamma: () current value (> 0).
        tables: (L,) table counts per dish, m.k.
        shape, rate: Gamma(shape, rate) hyperprior.

    Returns:
        () the new value.
    """
    tables = tables.astype(gamma.dtype)

    def body(i: Array, log_g: Array) -> Array:
        k_p, k_u = jax.random.split(jax.random.fold_in(key, i))
        prop = log_g + _GAMMA_STEP_SCALE * jax.random.normal(k_p, (), log_g.dtype)
        log_acc = _log_gamma_conditional(prop, tables, shape, rate) - _log_gamma_conditional(log_g, tables, shape, rate)
        return jnp.where(jnp.log(jax.random.uniform(k_u, (), log_g.dtype)) < log_acc, prop, log_g)

    return jnp.exp(jax.lax.fori_loop(0, _GAMMA_STEPS, body, jnp.log(gamma)))


def sample_rho(key: Array, overrides: Array, total_tables: Array, a: float, b: float) -> Array:
    """Draw the sticky share ρ = κ / (α + κ) ~ Beta(a + w.., b + m.. - w..).

    Args:
        key: PRNG key.
        overrides: () w.., the tables that the sticky override sent to the self-transition.
        total_tables: () m.. before the override.
        a, b: Beta(a, b) hyperprior.

    Returns:
        () ρ in (0, 1).
    """
    lg = log_gamma_sample(key, jnp.stack([a + overrides, b + total_tables - overrides]))
    return jax.nn.sigmoid(lg[0] - lg[1])
