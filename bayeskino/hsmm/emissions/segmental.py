"""Segmental-regression emissions (``emission="segmental"``, experimental) as a kernel emission family.

The maths lives in :mod:`bayeskino.hsmm.segmental`. The segmentation is drawn from a
(N, T, D, L) tensor of whole-segment log-likelihoods instead of per-frame densities, and the
emission update is the MNIW one of :class:`~bayeskino.hsmm.emissions.ar.AREmission` on each
frame's segment-phase regressors and quasi-differenced observation (prior mean 0, no reference
centring: float64).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import HSMMError
from bayeskino.hsmm import segmental
from bayeskino.hsmm.emissions.ar import AREmission
from bayeskino.hsmm.messages import HSMMSample

__all__ = ["SegmentalEmission", "SegmentalStats"]

Array = jax.Array


class SegmentalStats(NamedTuple):
    """Per-state statistics of segmental emissions, in the AR layout.

    A named tuple (not a plain one) because they are not additive over states: relabelling
    frames joins or cuts segments, which changes their regressors, so split-merge scores
    recompute them from the labels.
    """

    count: Array
    sx: Array
    sxx: Array
    n: Array
    srr: Array
    syr: Array
    syy: Array


class SegmentalEmission(AREmission):
    """Each segment follows its state's Legendre curve in its own normalised phase (AR(1) residuals)."""

    name = "segmental"

    @classmethod
    def applies(cls, config: HSMMConfig) -> bool:  # noqa: D102
        return config.emission == "segmental" and config.segment_residual == "ar1"

    def setup(self) -> None:
        """Quasi-differenced observations; B_k has prior mean 0 (the curve is the data's)."""
        f = self.num_features
        p = segmental.SEGMENT_DEGREE + 1
        self.num_regressors = p
        self.y_tilde = segmental.quasi_differenced(self.x, segmental.SEGMENT_RHO) * self.mask[..., None]
        self.m_ref = jnp.zeros((f, p), self.dtype)
        self.m0 = jnp.zeros((f, p), self.dtype)

    def log_likelihoods(self, params: Any) -> Array:  # noqa: D102
        raise HSMMError(
            "emission='segmental' scores whole segments, not frames: use HSMMGibbs.segment_log_likelihoods."
        )

    def segment_log_likelihoods(self, params: Any) -> Array:
        """(N, T, D, L) log-likelihoods of every segment ``[s, s + d)`` under every state."""
        return segmental.segment_log_likelihoods(
            self.y_tilde,
            params.ar,
            params.cov,
            self.lengths,
            segmental.SEGMENT_DEGREE,
            segmental.SEGMENT_RHO,
            self.config.max_duration,
        )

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
        """One segmentation per sequence by FFBS on the segment log-likelihoods (see the base class)."""
        if log_boundary is not None:  # HSMMConfig refuses the combination; a direct caller gets told too
            raise HSMMError("segmental emissions score whole segments: they take no boundary prior (log_boundary).")
        return segmental.segment_sample(
            key,
            log_initial,
            log_transition,
            log_pmf,
            log_survival,
            self.zeta * self.segment_log_likelihoods(params),
            self.lengths,
            censored=censored,
        )

    def stats(self, labels: Array, offset: Array | None = None) -> SegmentalStats:  # noqa: D102
        _, w = self._weights(labels, self.mask)
        count, sx, sxx = self._moments(w)
        reg = segmental.frame_regressors(labels, self.lengths, segmental.SEGMENT_DEGREE, segmental.SEGMENT_RHO).astype(
            self.dtype
        )
        srr = jnp.einsum("ntl,ntp,ntq->lpq", w, reg, reg)
        syr = jnp.einsum("ntl,ntf,ntp->lfp", w, self.y_tilde, reg)
        syy = jnp.einsum("ntl,ntf,ntg->lfg", w, self.y_tilde, self.y_tilde)
        return SegmentalStats(count, sx, sxx, count, srr, syr, syy)
