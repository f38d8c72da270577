"""Segmental regressions with per-state AR(2) residuals (``segment_residual="ar2"``, experimental).

The maths lives in :mod:`bayeskino.hsmm.segmental_ar2`. Each state's residual coefficients
``(a_1, a_2)`` are one row of a fixed grid (uniform prior); given the labels the collapsed
evidence of every grid row is the MNIW evidence of its quasi-differenced regression, the draw
takes a row from that conditional and ``(B, Sigma)`` from the row's MNIW posterior. The drawn
coefficients ride in the parameters' ``ar`` array as two extra columns (``ar[:, :, P]`` = a_1,
``ar[:, :, P + 1]`` = a_2, repeated over features).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm import segmental, segmental_ar2
from bayeskino.hsmm.emissions.ar import AREmission
from bayeskino.hsmm.emissions.segmental import SegmentalEmission

__all__ = ["SegmentalAR2Emission", "SegmentalAR2Stats"]

Array = jax.Array


class SegmentalAR2Stats(NamedTuple):
    """Per-state statistics: frame moments and the lagged 3 × 3 block sums (not additive over states)."""

    count: Array
    sx: Array
    sxx: Array
    n: Array
    s_pp: Array  # (L, 3, 3, P, P)
    s_yp: Array  # (L, 3, 3, F, P)
    s_yy: Array  # (L, 3, 3, F, F)


class SegmentalAR2Emission(SegmentalEmission):
    """Each segment follows its state's Legendre curve; its residuals are the state's own AR(2)."""

    name = "segmental-ar2"

    @classmethod
    def applies(cls, config: HSMMConfig) -> bool:  # noqa: D102
        return config.emission == "segmental" and config.segment_residual == "ar2"

    def setup(self) -> None:
        """Lagged observations, the grid and the gram blocks; B_k has prior mean 0."""
        f = self.num_features
        p = segmental.SEGMENT_DEGREE + 1
        self.num_regressors = p
        self.ys = segmental_ar2.lagged(self.x) * self.mask[None, ..., None]
        self.grid = jnp.asarray(segmental_ar2.residual_grid(), self.dtype)
        self.gram = segmental_ar2.gram_blocks(self.config.max_duration, segmental.SEGMENT_DEGREE).astype(self.dtype)
        self.m_ref = jnp.zeros((f, p), self.dtype)
        self.m0 = jnp.zeros((f, p), self.dtype)

    def residual_coefficients(self, params: Any) -> Array:
        """(L, 2) drawn ``(a_1, a_2)`` of every state."""
        p = self.num_regressors
        return params.ar[:, 0, p : p + 2]

    def segment_log_likelihoods(self, params: Any) -> Array:
        """(N, T, D, L) log-likelihoods of every segment ``[s, s + d)`` under every state."""
        p = self.num_regressors
        return segmental_ar2.segment_log_likelihoods_ar2(
            self.ys,
            params.ar[..., :p],
            params.cov,
            self.residual_coefficients(params),
            self.gram,
            self.lengths,
            segmental.SEGMENT_DEGREE,
            self.config.max_duration,
        )

    def stats(self, labels: Array, offset: Array | None = None) -> SegmentalAR2Stats:  # noqa: D102
        _, w = self._weights(labels, self.mask)
        count, sx, sxx = self._moments(w)
        s_pp, s_yp, s_yy = segmental_ar2.lagged_moments(w, self.ys, labels, self.lengths, segmental.SEGMENT_DEGREE)
        return SegmentalAR2Stats(count, sx, sxx, count, s_pp, s_yp, s_yy)

    def zero_stats(self) -> SegmentalAR2Stats:  # noqa: D102
        num, f, p, dt = self.num_states, self.num_features, self.num_regressors, self.dtype
        count, sx, sxx = self._zero_moments()
        return SegmentalAR2Stats(
            count,
            sx,
            sxx,
            count,
            jnp.zeros((num, 3, 3, p, p), dt),
            jnp.zeros((num, 3, 3, f, p), dt),
            jnp.zeros((num, 3, 3, f, f), dt),
        )

    def _grid_evidence(self, n: Array, s_pp: Array, s_yp: Array, s_yy: Array) -> tuple[Array, tuple[Array, ...]]:
        """(G, L) collapsed evidence of every grid row and its (G, L, ...) regression statistics."""
        g, num = self.grid.shape[0], n.shape[0]
        srr, syr, syy = (segmental_ar2.combine(b, self.grid) for b in (s_pp, s_yp, s_yy))
        flat = (
            jnp.tile(n, g),
            srr.reshape(g * num, *srr.shape[2:]),
            syr.reshape(g * num, *syr.shape[2:]),
            syy.reshape(g * num, *syy.shape[2:]),
        )
        ev = AREmission.collapsed(self, None, None, None, *flat)  # the frame moments do not enter it
        return ev.reshape(g, num), (srr, syr, syy)

    def collapsed(self, count: Array, sx: Array, sxx: Array, *ar_stats: Array) -> Array:
        """(L,) log marginal of each state's frames: the grid rows' MNIW evidence averaged (uniform prior)."""
        ev, _ = self._grid_evidence(*ar_stats)
        return jax.nn.logsumexp(ev, axis=0) - math.log(self.grid.shape[0])

    def sample(self, key: Array, count: Array, sx: Array, sxx: Array, *ar_stats: Array) -> tuple[Array, Array, Array]:
        """A grid row per state from its collapsed conditional, then ``(B, Sigma)`` from that row's MNIW posterior.

        Returns ``(mean (L, F), cov (L, F, F), ar (L, F, P + 2))``; the last two columns of ``ar``
        hold ``(a_1, a_2)``.
        """
        k_row, k_mniw = jax.random.split(key)
        n = ar_stats[0]
        num, f = n.shape[0], self.num_features
        ev, (srr, syr, syy) = self._grid_evidence(*ar_stats)
        row = jax.random.categorical(k_row, ev, axis=0)  # (L,)
        pick = jnp.arange(num)
        mean, cov, coef = AREmission.sample(
            self, k_mniw, count, sx, sxx, n, srr[row, pick], syr[row, pick], syy[row, pick]
        )
        a = jnp.broadcast_to(self.grid[row][:, None, :], (num, f, 2))
        return mean, cov, jnp.concatenate([coef, a], axis=-1)
