"""Duration families of the explicit-duration HSMM, truncated to 1..D_max and renormalised.

Each family is a final subclass of :class:`AbstractDuration` holding no state, with pure-JAX
methods over a (L, P) parameter array:

* :class:`PoissonDuration`: ``d - 1 ~ Poisson(rate)``, params ``(rate,)``, prior
  ``rate ~ Gamma(duration_shape, duration_rate)``.
* :class:`NegBinDuration`: ``d - 1 ~ NegBin(r, p)`` (mean ``r p / (1 - p)``), params ``(r, p)``,
  prior ``r ~ Uniform{1..nb_r_max}``, ``p ~ Beta(nb_prob_a, nb_prob_b)``.
* :class:`GeometricDuration`: ``P(d) ∝ (1 - p) p^(d-1)``, params ``(p,)``; ``p`` is the
  self-transition probability of the full transition row, so geometric + kappa is the sticky
  HDP-HMM.
"""

from __future__ import annotations

import abc
from typing import ClassVar, final

import jax
import jax.numpy as jnp
from jax.scipy.special import gammaln

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm._random import log_gamma_sample

__all__ = [
    "AbstractDuration",
    "GeometricDuration",
    "NegBinDuration",
    "PoissonDuration",
    "duration_family",
    "duration_tables",
]

Array = jax.Array


class AbstractDuration(abc.ABC):
    """A duration family: an untruncated log pmf over d = 1, 2, ... and its prior."""

    name: ClassVar[str]
    num_params: ClassVar[int]

    @abc.abstractmethod
    def log_pmf(self, params: Array, d: Array) -> Array:
        """Untruncated log P(duration = d): params (L, P), d (D,) ints >= 1 -> (L, D)."""

    @abc.abstractmethod
    def sample_prior(self, key: Array, num_states: int, config: HSMMConfig, dtype: jnp.dtype) -> Array:
        """Draw (L, P) parameters from the prior."""

    @abc.abstractmethod
    def log_prior(self, params: Array, config: HSMMConfig, *, per_state: bool = False) -> Array:
        """Log prior density of (L, P) parameters: () summed, or (L,) with ``per_state``."""

    def mean(self, params: Array) -> Array:
        """(L,) untruncated mean duration in samples."""
        raise NotImplementedError


@final
class PoissonDuration(AbstractDuration):
    """Shifted Poisson: ``d - 1 ~ Poisson(rate)``."""

    name = "poisson"
    num_params = 1

    def log_pmf(self, params: Array, d: Array) -> Array:  # noqa: D102
        rate = params[:, :1]
        k = (d - 1).astype(params.dtype)[None, :]
        return k * jnp.log(rate) - rate - gammaln(k + 1.0)

    def sample_prior(self, key: Array, num_states: int, config: HSMMConfig, dtype: jnp.dtype) -> Array:  # noqa: D102
        g = jnp.exp(log_gamma_sample(key, jnp.full((num_states, 1), config.duration_shape, dtype)))
        return g / config.duration_rate

    def log_prior(self, params: Array, config: HSMMConfig, *, per_state: bool = False) -> Array:  # noqa: D102
        a, b = config.duration_shape, config.duration_rate
        x = params[:, 0]
        lp = a * jnp.log(b) - gammaln(a) + (a - 1) * jnp.log(x) - b * x
        return lp if per_state else jnp.sum(lp)

    def mean(self, params: Array) -> Array:  # noqa: D102
        return 1.0 + params[:, 0]


@final
class NegBinDuration(AbstractDuration):
    """Shifted negative binomial: ``d - 1 ~ NegBin(r, p)`` with mean ``r p / (1 - p)``."""

    name = "negbin"
    num_params = 2

    def log_pmf(self, params: Array, d: Array) -> Array:  # noqa: D102
        r, p = params[:, :1], params[:, 1:2]
        k = (d - 1).astype(params.dtype)[None, :]
        return gammaln(k + r) - gammaln(r) - gammaln(k + 1.0) + k * jnp.log(p) + r * jnp.log1p(-p)

    def sample_prior(self, key: Array, num_states: int, config: HSMMConfig, dtype: jnp.dtype) -> Array:  # noqa: D102
        k1, k2 = jax.random.split(key)
        r = jax.random.randint(k1, (num_states, 1), 1, config.nb_r_max + 1).astype(dtype)
        g = log_gamma_sample(
            k2, jnp.stack([jnp.full((num_states, 1), a, dtype) for a in (config.nb_prob_a, config.nb_prob_b)])
        )
        p = jax.nn.sigmoid(g[0] - g[1])
        return jnp.concatenate([r, p], axis=1)

    def log_prior(self, params: Array, config: HSMMConfig, *, per_state: bool = False) -> Array:  # noqa: D102
        a, b = config.nb_prob_a, config.nb_prob_b
        p = params[:, 1]
        lbeta = gammaln(a) + gammaln(b) - gammaln(a + b)
        lp = (a - 1) * jnp.log(p) + (b - 1) * jnp.log1p(-p) - lbeta - jnp.log(config.nb_r_max)
        return lp if per_state else jnp.sum(lp)

    def mean(self, params: Array) -> Array:  # noqa: D102
        r, p = params[:, 0], params[:, 1]
        return 1.0 + r * p / (1.0 - p)


@final
class GeometricDuration(AbstractDuration):
    """Geometric: ``P(d) ∝ (1 - p) p^(d-1)``, ``p`` = the self-transition probability."""

    name = "geometric"
    num_params = 1

    def log_pmf(self, params: Array, d: Array) -> Array:  # noqa: D102
        p = params[:, :1]
        k = (d - 1).astype(params.dtype)[None, :]
        return k * jnp.log(p) + jnp.log1p(-p)

    def sample_prior(self, key: Array, num_states: int, config: HSMMConfig, dtype: jnp.dtype) -> Array:  # noqa: D102
        # Only a placeholder: the Gibbs sampler and the model derive p from the transition rows.
        return jnp.full((num_states, 1), 0.5, dtype)

    def log_prior(self, params: Array, config: HSMMConfig, *, per_state: bool = False) -> Array:  # noqa: D102
        zero = jnp.zeros(params.shape[:1], params.dtype)  # its prior lives in the transition rows
        return zero if per_state else jnp.sum(zero)

    def mean(self, params: Array) -> Array:  # noqa: D102
        return 1.0 / (1.0 - params[:, 0])


_FAMILIES: dict[str, AbstractDuration] = {
    "poisson": PoissonDuration(),
    "negbin": NegBinDuration(),
    "geometric": GeometricDuration(),
}


def duration_family(name: str) -> AbstractDuration:
    """The duration family called ``name`` (``"poisson"``, ``"negbin"`` or ``"geometric"``)."""
    return _FAMILIES[name]


def duration_tables(family: AbstractDuration, params: Array, d_max: int) -> tuple[Array, Array, Array]:
    """Truncated duration tables for message passing.

    Args:
        family: the duration family.
        params: (L, P) parameters.
        d_max: D_max, the longest duration.

    Returns:
        ``(log_pmf, log_survival, log_norm)``: (L, D) ``log P(d)`` renormalised over 1..D,
        (L, D) ``log P(duration >= d)`` and (L,) the log of the truncated mass (the normaliser).
    """
    d = jnp.arange(1, d_max + 1)
    raw = family.log_pmf(params, d)
    log_norm = jax.nn.logsumexp(raw, axis=1)
    log_pmf = raw - log_norm[:, None]
    log_surv = jax.lax.cumlogsumexp(log_pmf, axis=1, reverse=True)
    return log_pmf, jnp.minimum(log_surv, 0.0), log_norm
