"""The interface of an emission family of the Gibbs kernel (:class:`AbstractEmission`).

An emission family owns everything of the sampler that depends on how a state explains its
frames: the per-frame log densities that the segmentation is drawn from, the ζ-weighted
sufficient statistics of each state's frames given the labels, their collapsed marginal (the
evidence the split-merge moves and the reference score use) and the conjugate posterior draw of
the state parameters. The kernel (:class:`~bayeskino.hsmm.gibbs.HSMMGibbs`) only calls these
methods, so a new family is one new module with an :class:`AbstractEmission` subclass and one
line in :data:`bayeskino.hsmm.emissions.EMISSIONS`.
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import jax
import jax.numpy as jnp

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm.messages import HSMMSample, hsmm_sample

__all__ = ["AbstractEmission"]

Array = jax.Array


class AbstractEmission(abc.ABC):
    """One emission family: densities, statistics, collapsed evidence and conjugate draws.

    Args:
        x: (N, T, F) standardised observations, padded to a common T.
        lengths: (N,) int32 valid samples per sequence.
        config: the model configuration.
        zeta: the coarsening exponent ζ (every frame enters as ``p(x_t | θ)^ζ``).
        offsets: whether the frames are taken less a per-demonstration offset.

    Every method is pure JAX and jit-compatible; the statistics carry a leading (L,) state axis.
    The parameters a family draws are ``(mean (L, F), cov (L, F, F), ar (L, F, P))`` (``P = 0``
    without regressors), the emission fields of the kernel's parameter tuple.
    """

    #: Short name (for messages and the registry).
    name: ClassVar[str]

    def __init__(self, x: Array, lengths: Array, config: HSMMConfig, *, zeta: float, offsets: bool) -> None:
        self.config = config
        self.x = x
        self.dtype = x.dtype
        self.lengths = lengths
        n, t, f = x.shape
        self.num_features = f
        self.num_states = config.max_states
        self.mask = (jnp.arange(t)[None, :] < lengths[:, None]).astype(self.dtype)
        self.zeta = zeta
        self.offsets = offsets
        self.xx = jnp.einsum("ntf,ntg->ntfg", x, x).reshape(n, t, f * f)
        #: P, the regressors per frame (0 for families without regressors)
        self.num_regressors = 0

    @classmethod
    @abc.abstractmethod
    def applies(cls, config: HSMMConfig) -> bool:
        """Whether this family is the one ``config`` asks for."""

    @abc.abstractmethod
    def log_likelihoods(self, params: Any) -> Array:
        """(N, T, L) log densities of every frame under every state (before ζ)."""

    @abc.abstractmethod
    def stats(self, labels: Array, offset: Array | None = None) -> tuple[Array, ...]:
        """ζ-weighted per-state sufficient statistics of (N, T) labels, each with a leading (L,) axis.

        The first three are always ``(count (L,), sx (L, F), sxx (L, F, F))`` of all valid frames;
        a plain tuple is additive over frames (a merge of two states sums its rows).
        """

    @abc.abstractmethod
    def collapsed(self, *stats: Array) -> Array:
        """(L,) log marginal likelihood of each state's frames with its prior integrated out (nats)."""

    @abc.abstractmethod
    def sample(self, key: Array, *stats: Array) -> tuple[Array, Array, Array]:
        """Conjugate posterior draws ``(mean (L, F), cov (L, F, F), ar (L, F, P))``, vectorised over states."""

    @abc.abstractmethod
    def zero_stats(self) -> tuple[Array, ...]:
        """Statistics of no frames (what :meth:`sample` turns into a prior draw)."""

    def sample_segmentation(
        self,
        key: Array,
        params: Any,
        log_initial: Array,
        log_transition: Array,
        log_pmf: Array,
        log_survival: Array,
        *,
        censored: bool,
        log_boundary: Array | None = None,
    ) -> tuple[HSMMSample, Array]:
        """One segmentation per sequence by forward-filter backward-sample.

        Args:
            key: PRNG key.
            params: the kernel's parameters (emission fields read by :meth:`log_likelihoods`).
            log_initial: (L,) log initial distribution.
            log_transition: (L, L) log HSMM transition (zero diagonal).
            log_pmf, log_survival: (L, D) truncated duration tables.
            censored: whether the last segment of a sequence is right-censored.
            log_boundary: (N, T) log weight of a segment starting at each frame (the boundary prior), or None.

        Returns:
            ``(segmentation, log_likelihood (N,))``.
        """
        return hsmm_sample(
            key,
            log_initial,
            log_transition,
            log_pmf,
            log_survival,
            self.zeta * self.log_likelihoods(params),
            length=self.lengths,
            censored=censored,
            log_boundary=log_boundary,
        )

    # ------------------------------------------------------------------ helpers for subclasses
    def _weights(self, labels: Array, mask: Array) -> tuple[Array, Array]:
        """(N, T, L) one-hot labels and their ζ-weighted, masked version."""
        onehot = jax.nn.one_hot(labels, self.num_states, dtype=self.dtype)
        return onehot, onehot * (self.zeta * mask)[..., None]

    def _moments(self, w: Array) -> tuple[Array, Array, Array]:
        """``(count (L,), sx (L, F), sxx (L, F, F))`` of the frames weighted by (N, T, L) ``w``."""
        num, f = self.num_states, self.num_features
        count = jnp.sum(w, axis=(0, 1))
        sx = jnp.einsum("ntl,ntf->lf", w, self.x)
        sxx = jnp.einsum("ntl,ntk->lk", w, self.xx).reshape(num, f, f)
        return count, sx, sxx

    def _zero_moments(self) -> tuple[Array, Array, Array]:
        num, f, dt = self.num_states, self.num_features, self.dtype
        return jnp.zeros((num,), dt), jnp.zeros((num, f), dt), jnp.zeros((num, f, f), dt)
