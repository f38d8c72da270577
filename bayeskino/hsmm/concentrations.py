"""Table counts of the HDP and Gibbs updates of its concentrations α, γ (and the sticky κ).

The transition update of the Gibbs sweep draws the table counts ``m_ij ~ CRT(n_ij, α β_j + κ
δ_ij)`` (:func:`crt`), applies the sticky override of Fox et al. and, where the config gives
hyperpriors, resamples the concentrations (:func:`update_concentrations`); ``β ~ Dir(γ / L +
m_.j)`` then sees the overridden counts.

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
from jax.scipy.special import digamma, gammaln, polygamma

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm._random import log_gamma_sample

__all__ = ["crt", "sample_alpha", "sample_gamma", "sample_rho", "update_concentrations"]

Array = jax.Array

#: Inner iterations of the auxiliary-variable scheme for α (each is exact; more mix faster).
_ALPHA_ITERATIONS = 5
#: Metropolis steps on log γ per sweep, and their proposal scale.
_GAMMA_STEPS = 6
_GAMMA_STEP_SCALE = 0.5
#: Bernoulli terms of a CRT draw computed exactly; larger counts add a moment-matched normal.
_CRT_EXACT = 256


def crt(key: Array, n: Array, c: Array) -> Array:
    """Chinese-restaurant table counts ``sum_{k<n} Bernoulli(c / (c + k))``, elementwise.

    Args:
        key: PRNG key.
        n: integer customer counts (any shape).
        c: concentrations (same shape, > 0).

    Returns:
        Table counts, ``c``'s dtype and shape: exact for the first :data:`_CRT_EXACT` customers,
        plus a rounded moment-matched normal for the rest.
    """
    ks = jnp.arange(_CRT_EXACT, dtype=c.dtype)
    k1, k2 = jax.random.split(key)
    u = jax.random.uniform(k1, (*n.shape, _CRT_EXACT), c.dtype)
    p = c[..., None] / (c[..., None] + ks)
    exact = jnp.sum((u < p) & (ks < n[..., None]), axis=-1).astype(c.dtype)
    # Tail k = CAP..n-1: mean c (psi(c + n) - psi(c + CAP)), variance mean - c^2 (psi1(c+CAP) - psi1(c+n)).
    nf = n.astype(c.dtype)
    cap = jnp.asarray(_CRT_EXACT, c.dtype)
    big = nf > cap
    nn = jnp.where(big, nf, cap + 1.0)
    mu = c * (digamma(c + nn) - digamma(c + cap))
    var = jnp.maximum(mu - c * c * (polygamma(1, c + cap) - polygamma(1, c + nn)), 0.0)
    tail = jnp.round(jnp.maximum(mu + jnp.sqrt(var) * jax.random.normal(k2, n.shape, c.dtype), 0.0))
    return exact + jnp.where(big, tail, 0.0)


def update_concentrations(
    key: Array,
    alpha: Array,
    gamma: Array,
    kappa: Array,
    beta: Array,
    m: Array,
    full_counts: Array,
    k_ovr: Array,
    config: HSMMConfig,
) -> tuple[Array, Array, Array, Array]:
    """Sticky override of the table counts and the concentrations under their hyperpriors.

    Args:
        key: PRNG key of the concentration draws; ``k_ovr`` the key of the override.
        alpha, gamma, kappa: () current concentrations.
        beta: (L,) global state weights.
        m: (L, L) table counts (:func:`crt`).
        full_counts: (L, L) transition counts with the self-transitions.
        config: the model configuration (``kappa``, ``alpha_prior``, ``kappa_prior``, ``gamma_prior``).

    Returns:
        ``(alpha, gamma, kappa, m_bar)``, ``m_bar`` the (L, L) table counts after the override
        (what ``beta`` sees). Concentrations without a hyperprior in the config stay as they are.
    """
    cfg = config
    k_a, k_r, k_g = jax.random.split(key, 3)
    total = jnp.sum(m)
    row_counts = jnp.sum(full_counts, axis=1)
    if cfg.kappa > 0:
        rho = kappa / (alpha + kappa)
        md = jnp.diagonal(m)
        w = jnp.minimum(jax.random.binomial(k_ovr, md, rho / (rho + beta * (1.0 - rho))).astype(m.dtype), md)
        m = m - jnp.diag(w)
        both = alpha + kappa
        if cfg.alpha_prior is not None:
            both = sample_alpha(k_a, both, row_counts, total, *cfg.alpha_prior)
        if cfg.kappa_prior is not None:
            rho = sample_rho(k_r, jnp.sum(w), total, *cfg.kappa_prior)
        alpha, kappa = (1.0 - rho) * both, rho * both
    elif cfg.alpha_prior is not None:
        alpha = sample_alpha(k_a, alpha, row_counts, total, *cfg.alpha_prior)
    if cfg.gamma_prior is not None:
        gamma = sample_gamma(k_g, gamma, jnp.sum(m, axis=0), *cfg.gamma_prior)
    return alpha, gamma, kappa, m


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
