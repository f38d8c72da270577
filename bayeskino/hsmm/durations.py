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

Each family also owns its part of the blocked Gibbs sweep (:mod:`.gibbs`), so the kernel never
switches on family names and a new family is one new class plus its entry in ``_FAMILIES``:

* :meth:`AbstractDuration.gibbs_update`: the duration parameters given a segmentation. The
  explicit families (:class:`ExplicitDuration`) first impute the full duration of each censored
  last segment from ``p(d | d >= observed)``, then draw Poisson rates from their Gamma
  conditional, or NB ``r`` exactly on its grid and ``p`` from its Beta conditional, each proposal
  corrected for the D_max truncation by an independence Metropolis-Hastings step (acceptance
  ``(Z(old) / Z(new))^n``);
* :meth:`AbstractDuration.self_transition_counts`: the self-transitions the Dirichlet row update
  sees. An explicit-duration HSMM removes them from the rows and restores them as auxiliary
  counts ``z_i ~ NegBin(n_i, 1 - pi_ii)``; geometric durations count the self-transitions of
  the segments (the sticky HDP-HMM);
* :meth:`AbstractDuration.correct_rows`: geometric only, an MH truncation correction of the new
  rows (whose diagonal is ``p``); the identity otherwise;
* :meth:`AbstractDuration.collapsed_log_marginal` (numpy): the conjugate marginal of complete
  durations with the parameters integrated out, the duration term of the split-merge score
  (:mod:`.moves`).
"""

from __future__ import annotations

import abc
import math
from typing import TYPE_CHECKING, ClassVar, final

import jax
import jax.numpy as jnp
import numpy as np
import scipy.special
from jax.scipy.special import gammaln

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm._random import gamma_sample, log_gamma_sample

if TYPE_CHECKING:
    from bayeskino.hsmm.messages import HSMMSample

__all__ = [
    "AbstractDuration",
    "ExplicitDuration",
    "GeometricDuration",
    "NegBinDuration",
    "PoissonDuration",
    "duration_family",
    "duration_tables",
]

Array = jax.Array


#: Standard deviation of the random-walk MH step on the explicit families' transformed parameter
#: (log rate, logit p): a wide step, for leaving a value the truncation makes improbable; the
#: independence step does the mixing within the posterior's bulk.
WALK_SCALE = 0.5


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

    # ------------------------------------------------------------------ the family's Gibbs updates
    def tie_to_rows(self, params: Array, log_rows: Array) -> Array:
        """(L, P) parameters consistent with the (L, L) log transition rows (identity unless tied)."""
        return params

    @abc.abstractmethod
    def gibbs_update(
        self,
        keys: tuple[Array, Array, Array],
        params: Array,
        segs: HSMMSample,
        onehot: Array,
        is_last: Array,
        seg_valid: Array,
        config: HSMMConfig,
    ) -> Array:
        """Draw (L, P) parameters given a segmentation (conjugate or MH-corrected).

        Args:
            keys: ``(k_impute, k_draw, k_mh)`` PRNG keys.
            params: (L, P) current parameters.
            segs: the segmentation (per sequence, (N, S) segment slots).
            onehot: (N, S, L) one-hot state of every valid segment slot (zeros elsewhere).
            is_last: (N, S) the last segment of its sequence.
            seg_valid: (N, S) slots holding a segment.
            config: the model configuration.

        Returns:
            (L, P) new parameters.
        """

    def self_transition_counts(
        self, key: Array, log_rows: Array, counts: Array, segs: HSMMSample, onehot: Array
    ) -> Array:
        """(L,) self-transition counts for the row update: auxiliary ``z_i ~ NegBin(n_exit_i, 1 - pi_ii)``.

        Args:
            key: PRNG key.
            log_rows: (L, L) current log full transition rows.
            counts: (L, L) segment-to-segment transition counts (zero diagonal).
            segs: the segmentation.
            onehot: (N, S, L) one-hot states of the segment slots.
        """
        dt = onehot.dtype
        # Self-transitions rejected before each observed exit: z_i ~ NegBin(n_exit_i, 1 - pi_ii).
        n_exit = jnp.sum(counts, axis=1)
        p_self = jnp.exp(jnp.diagonal(log_rows))
        odds = jnp.minimum(p_self / jnp.maximum(1.0 - p_self, 1e-30), 1e6)
        k1, k2 = jax.random.split(key)
        lam = gamma_sample(k1, jnp.maximum(n_exit, 1e-6)) * odds
        return jnp.where(n_exit > 0, jax.random.poisson(k2, lam).astype(dt), 0.0)

    def correct_rows(
        self,
        key: Array,
        old_rows: Array,
        new_rows: Array,
        params: Array,
        segs: HSMMSample,
        onehot: Array,
        is_last: Array,
        config: HSMMConfig,
    ) -> tuple[Array, Array]:
        """``(log_rows (L, L), params (L, P))`` after the family's correction of the newly drawn rows.

        The identity for families whose durations do not live in the rows.
        """
        return new_rows, params

    @abc.abstractmethod
    def collapsed_log_marginal(
        self, state: np.ndarray, k: np.ndarray, num_states: int, config: HSMMConfig
    ) -> np.ndarray:
        """(L,) log marginal of complete durations per state, parameters integrated out (numpy, nats).

        Args:
            state: (S,) state of every complete segment.
            k: (S,) its duration less one, ``d - 1``.
            num_states: L.
            config: the model configuration (the prior).

        Returns:
            (L,) per-state log marginals (the truncation to D_max ignored); meaningful where a
            state has segments.
        """


class ExplicitDuration(AbstractDuration):
    """A family with its own duration parameters: censored last segments imputed, then a conjugate step."""

    def gibbs_update(  # noqa: D102
        self,
        keys: tuple[Array, Array, Array],
        params: Array,
        segs: HSMMSample,
        onehot: Array,
        is_last: Array,
        seg_valid: Array,
        config: HSMMConfig,
    ) -> Array:
        k_imp, k_dur, k_mh = keys
        dt, d_max = onehot.dtype, config.max_duration
        log_pmf, _, log_norm = duration_tables(self, params, d_max)
        lengths = segs.seg_length
        if config.censored:
            # Impute the full duration of each censored last segment: p(d | d >= observed).
            last_idx = jnp.maximum(segs.num_segments - 1, 0)
            last_state = jnp.take_along_axis(jnp.maximum(segs.seg_state, 0), last_idx[:, None], 1)[:, 0]
            last_len = jnp.take_along_axis(lengths, last_idx[:, None], 1)[:, 0]
            d = jnp.arange(1, d_max + 1)
            w = jnp.where(d[None, :] >= last_len[:, None], log_pmf[last_state], -jnp.inf)
            full = jax.random.categorical(k_imp, w, axis=-1).astype(jnp.int32) + 1
            lengths = jnp.where(is_last, full[:, None], lengths)
        k = (lengths - 1).astype(dt) * seg_valid
        n_i = jnp.sum(onehot, axis=(0, 1))
        s_i = jnp.einsum("nsl,ns->l", onehot, k)
        return self.complete_update(k_dur, k_mh, params, log_norm, k, n_i, s_i, onehot, config)

    @abc.abstractmethod
    def complete_update(
        self,
        key: Array,
        k_mh: Array,
        params: Array,
        log_norm: Array,
        k: Array,
        n_i: Array,
        s_i: Array,
        onehot: Array,
        config: HSMMConfig,
    ) -> Array:
        """(L, P) parameters given complete durations.

        Args:
            key: PRNG key of the proposal; ``k_mh`` the key of the truncation MH step.
            params: (L, P) current parameters; ``log_norm`` (L,) their truncated mass.
            k: (N, S) ``d - 1`` of every segment slot (0 where empty).
            n_i: (L,) segments per state; ``s_i`` (L,) their summed ``d - 1``.
            onehot: (N, S, L) one-hot states of the segment slots.
            config: the model configuration.
        """


@final
class PoissonDuration(ExplicitDuration):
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

    def complete_update(  # noqa: D102
        self,
        key: Array,
        k_mh: Array,
        params: Array,
        log_norm: Array,
        k: Array,
        n_i: Array,
        s_i: Array,
        onehot: Array,
        config: HSMMConfig,
    ) -> Array:
        # Gamma(a + sum k, b + n) proposal, accepted with the truncation correction (Z(old) / Z(new))^n.
        dt = onehot.dtype
        k1, k_walk, k_walk_u = jax.random.split(key, 3)
        a = config.duration_shape + s_i
        b = config.duration_rate + n_i
        prop = (gamma_sample(k1, a) / b)[:, None]
        prop = jnp.maximum(prop, jnp.asarray(1e-6, dt))
        _, _, log_norm_new = duration_tables(self, prop, config.max_duration)
        log_acc = n_i * (log_norm - log_norm_new)
        accept = jnp.log(jax.random.uniform(k_mh, n_i.shape, dt)) < log_acc
        rate = jnp.where(accept, prop[:, 0], params[:, 0])
        log_norm = jnp.where(accept, log_norm_new, log_norm)
        # Then a random-walk MH step on log(rate), which leaves the same truncated posterior invariant.
        # The independence proposal ignores the truncation: from a rate far beyond D_max (a prior draw
        # of a state that has just got its first segments) it is accepted with probability about
        # Z(rate)^n, so such a state kept that rate for the whole fit; the walk brings it back.
        walk = rate * jnp.exp(WALK_SCALE * jax.random.normal(k_walk, rate.shape, dt))
        walk = jnp.maximum(walk, jnp.asarray(1e-6, dt))
        _, _, log_norm_walk = duration_tables(self, walk[:, None], config.max_duration)

        def log_target(r: Array, log_z: Array) -> Array:  # in log(rate), Jacobian included
            return a * jnp.log(r) - b * r - n_i * log_z

        log_acc = log_target(walk, log_norm_walk) - log_target(rate, log_norm)
        accept = jnp.log(jax.random.uniform(k_walk_u, n_i.shape, dt)) < log_acc
        return jnp.where(accept, walk, rate)[:, None]

    def collapsed_log_marginal(  # noqa: D102
        self, state: np.ndarray, k: np.ndarray, num_states: int, config: HSMMConfig
    ) -> np.ndarray:
        # Gamma-Poisson.
        n_i = np.bincount(state, minlength=num_states).astype(float)
        s_i = np.bincount(state, weights=k, minlength=num_states)
        a, b = config.duration_shape, config.duration_rate
        lk = np.bincount(state, weights=scipy.special.gammaln(k + 1.0), minlength=num_states)
        lg = scipy.special.gammaln
        return a * math.log(b) - lg(a) + lg(a + s_i) - (a + s_i) * np.log(b + n_i) - lk


@final
class NegBinDuration(ExplicitDuration):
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

    def complete_update(  # noqa: D102
        self,
        key: Array,
        k_mh: Array,
        params: Array,
        log_norm: Array,
        k: Array,
        n_i: Array,
        s_i: Array,
        onehot: Array,
        config: HSMMConfig,
    ) -> Array:
        # r exactly on its grid given p, then p by MH-corrected Beta proposal.
        dt, d_max = onehot.dtype, config.max_duration
        _, k2, k3 = jax.random.split(key, 3)
        r_grid = jnp.arange(1, config.nb_r_max + 1, dtype=dt)  # (R,)
        p = params[:, 1]
        lg = gammaln(k[..., None] + r_grid)  # (N, S, R)
        sum_lg = jnp.einsum("nsl,nsr->lr", onehot, lg)
        dgrid = jnp.arange(1, d_max + 1)
        grid_params = jnp.stack(
            [
                jnp.broadcast_to(r_grid[None, :], (p.shape[0], r_grid.shape[0])),
                jnp.broadcast_to(p[:, None], (p.shape[0], r_grid.shape[0])),
            ],
            axis=-1,
        ).reshape(-1, 2)
        log_z_grid = jax.nn.logsumexp(self.log_pmf(grid_params, dgrid), axis=1).reshape(p.shape[0], -1)
        loglik_r = (
            sum_lg
            - n_i[:, None] * gammaln(r_grid)[None, :]
            + n_i[:, None] * r_grid[None, :] * jnp.log1p(-p)[:, None]
            - n_i[:, None] * log_z_grid
        )
        r_idx = jax.random.categorical(k2, loglik_r, axis=-1)
        r = r_grid[r_idx]
        g = log_gamma_sample(k3, jnp.stack([config.nb_prob_a + s_i, config.nb_prob_b + n_i * r]))
        prop_p = jax.nn.sigmoid(g[0] - g[1])  # Beta(a, b) = Ga / (Ga + Gb)
        prop_p = jnp.clip(prop_p, 1e-6, 1.0 - 1e-6)
        _, _, log_norm_old = duration_tables(self, jnp.stack([r, p], axis=1), d_max)
        _, _, log_norm_new = duration_tables(self, jnp.stack([r, prop_p], axis=1), d_max)
        log_acc = n_i * (log_norm_old - log_norm_new)
        accept = jnp.log(jax.random.uniform(k_mh, n_i.shape, dt)) < log_acc
        p = jnp.where(accept, prop_p, p)
        log_norm = jnp.where(accept, log_norm_new, log_norm_old)
        # Then a random-walk MH step on logit(p) given r (see PoissonDuration: the independence
        # proposal alone stays stuck at a p whose durations lie far beyond D_max).
        k_walk, k_walk_u = jax.random.split(jax.random.fold_in(key, 1))
        walk = jax.nn.sigmoid(jax.scipy.special.logit(p) + WALK_SCALE * jax.random.normal(k_walk, p.shape, dt))
        walk = jnp.clip(walk, 1e-6, 1.0 - 1e-6)
        _, _, log_norm_walk = duration_tables(self, jnp.stack([r, walk], axis=1), d_max)
        a, b = config.nb_prob_a + s_i, config.nb_prob_b + n_i * r

        def log_target(q: Array, log_z: Array) -> Array:  # in logit(p), Jacobian q (1 - q) included
            return a * jnp.log(q) + b * jnp.log1p(-q) - n_i * log_z

        log_acc = log_target(walk, log_norm_walk) - log_target(p, log_norm)
        accept = jnp.log(jax.random.uniform(k_walk_u, n_i.shape, dt)) < log_acc
        return jnp.stack([r, jnp.where(accept, walk, p)], axis=1)

    def collapsed_log_marginal(  # noqa: D102
        self, state: np.ndarray, k: np.ndarray, num_states: int, config: HSMMConfig
    ) -> np.ndarray:
        # Beta-NegBin, averaged over the uniform r grid.
        lgam, betaln = scipy.special.gammaln, scipy.special.betaln
        num = num_states
        n_i = np.bincount(state, minlength=num).astype(float)
        s_i = np.bincount(state, weights=k, minlength=num)
        r = np.arange(1, config.nb_r_max + 1, dtype=float)
        lg = lgam(k[:, None] + r[None]) - lgam(r)[None] - lgam(k + 1.0)[:, None]  # (S, R)
        sum_lg = np.stack([np.bincount(state, weights=lg[:, j], minlength=num) for j in range(r.size)], axis=1)
        a, b = config.nb_prob_a, config.nb_prob_b
        per_r = sum_lg + betaln(a + s_i[:, None], b + n_i[:, None] * r[None]) - betaln(a, b)
        return scipy.special.logsumexp(per_r, axis=1) - math.log(r.size)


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

    def tie_to_rows(self, params: Array, log_rows: Array) -> Array:  # noqa: D102
        return jnp.exp(jnp.diagonal(log_rows))[:, None]

    def gibbs_update(  # noqa: D102
        self,
        keys: tuple[Array, Array, Array],
        params: Array,
        segs: HSMMSample,
        onehot: Array,
        is_last: Array,
        seg_valid: Array,
        config: HSMMConfig,
    ) -> Array:
        return params  # p is the rows' diagonal: drawn with the rows, then corrected (correct_rows)

    def self_transition_counts(  # noqa: D102
        self, key: Array, log_rows: Array, counts: Array, segs: HSMMSample, onehot: Array
    ) -> Array:
        # The rows include the self-transitions (sticky HDP-HMM): d - 1 of every segment.
        return jnp.einsum("nsl,ns->l", onehot, (segs.seg_length - 1).astype(onehot.dtype))

    def correct_rows(  # noqa: D102
        self,
        key: Array,
        old_rows: Array,
        new_rows: Array,
        params: Array,
        segs: HSMMSample,
        onehot: Array,
        is_last: Array,
        config: HSMMConfig,
    ) -> tuple[Array, Array]:
        # Accept each proposed row with the truncation correction of the geometric durations.
        d_max, dt = config.max_duration, onehot.dtype
        complete = (~is_last) if config.censored else jnp.ones_like(is_last)
        n_complete = jnp.einsum("nsl,ns->l", onehot, complete.astype(dt))
        censored_len = jnp.where(is_last, segs.seg_length, 0).astype(dt)

        def corr(log_rows: Array) -> Array:
            log_p = jnp.diagonal(log_rows)
            log_z = jnp.log(-jnp.expm1(d_max * log_p))  # log(1 - p^D)
            out = -n_complete * log_z
            if config.censored:
                # Censored segment: survival (p^(d-1) - p^D) / Z against p^(d-1) in the proposal.
                rest = jnp.maximum(d_max - censored_len + 1.0, 1.0)  # (N, S)
                tail = jnp.log(-jnp.expm1(rest[..., None] * log_p[None, None]))  # (N, S, L)
                out = out + jnp.einsum("nsl,nsl->l", onehot * is_last[..., None], tail - log_z[None, None])
            return out

        log_acc = corr(new_rows) - corr(old_rows)
        accept = jnp.log(jax.random.uniform(key, log_acc.shape, dt)) < log_acc
        rows = jnp.where(accept[:, None], new_rows, old_rows)
        return rows, jnp.exp(jnp.diagonal(rows))[:, None]

    def collapsed_log_marginal(  # noqa: D102
        self, state: np.ndarray, k: np.ndarray, num_states: int, config: HSMMConfig
    ) -> np.ndarray:
        # Beta(1, 1)-geometric.
        n_i = np.bincount(state, minlength=num_states).astype(float)
        s_i = np.bincount(state, weights=k, minlength=num_states)
        return scipy.special.betaln(1.0 + s_i, 1.0 + n_i)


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
