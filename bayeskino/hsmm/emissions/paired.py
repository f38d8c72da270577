"""Per-joint ("paired") affine AR emissions and their "located" variant, as a kernel emission family.

The maths (regressors, statistics, conjugate posterior, collapsed evidence) lives in
:mod:`bayeskino.hsmm.ar_paired`; this module adapts it to :class:`AbstractEmission`.
``ar_structure="paired"``: per joint an AR model of its own position and velocity with a diagonal
innovation covariance. ``ar_structure="located"``: the same plus a Normal-inverse-gamma location
of each state's joint positions (the diag NIG prior of the Gaussian emissions).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm import ar_paired
from bayeskino.hsmm.emissions.ar import ar_noise_prior
from bayeskino.hsmm.emissions.base import AbstractEmission
from bayeskino.hsmm.emissions.gaussian import emission_log_likelihoods

__all__ = ["LocatedAREmission", "PairedAREmission"]

Array = jax.Array


class PairedAREmission(AbstractEmission):
    """Per-joint affine AR of order p on ``[positions; velocities]`` features (F = 2J).

    Statistics: ``(count, sx, sxx)`` of all frames, then :func:`~bayeskino.hsmm.ar_paired.paired_stats`
    ``(n, srr, syr, syy, sq, sqq)`` of the frames with a complete regressor.
    """

    name = "paired"
    #: whether the joint positions also get a per-state Normal-inverse-gamma location
    located = False

    @classmethod
    def applies(cls, config: HSMMConfig) -> bool:  # noqa: D102
        return config.ar_order > 0 and config.ar_structure == "paired"

    def __init__(self, x: Array, lengths: Array, config: HSMMConfig, *, zeta: float, offsets: bool) -> None:
        super().__init__(x, lengths, config, zeta=zeta, offsets=offsets)
        t = x.shape[1]
        self.ar_order = int(config.ar_order)
        self.num_joints = ar_paired.check_paired(self.num_features)
        self.reg = ar_paired.paired_regressors(self.x, self.ar_order)  # (N, T, J, P)
        self.num_regressors = self.reg.shape[-1]
        self.mask_ar = self.mask * (jnp.arange(t) >= self.ar_order)[None, :].astype(self.dtype)
        self.m_ref = ar_paired.pooled_fit(self.x, self.reg, self.mask_ar)
        self.rr, self.yr, self.ryy = ar_paired.frame_stats(self.x, self.reg, self.m_ref)
        self.m0 = ar_paired.paired_prior_mean(self.num_features, self.ar_order, self.dtype) - self.m_ref

    def _noise_prior(self) -> tuple[float, float]:
        """(a0, b0) of the per-dimension IG prior of the paired AR (the diagonal full AR's)."""
        nu0, psi_s = ar_noise_prior(self.config, self.num_features)
        return 0.5 * nu0, 0.5 * psi_s

    def _location_prior(self) -> tuple[float, float, float]:
        """(kappa0, a0, b0) of the per-dimension Normal-inverse-gamma location (the diag NIG prior)."""
        cfg, f = self.config, self.num_features
        nu0 = f + cfg.niw_nu0_extra
        return cfg.niw_kappa0, 0.5 * nu0, 0.5 * cfg.niw_scale * max(nu0 - 2.0, 1e-3)

    def _location_stats(self, ar_stats: tuple) -> tuple[Array, Array, Array]:
        """Location statistics (count, sum, sum of squares) of the positions of the AR frames."""
        j = self.num_joints
        return ar_stats[0], ar_stats[4][:, :j], ar_stats[5][:, :j]

    def log_likelihoods(self, params: Any) -> Array:  # noqa: D102
        var = jnp.diagonal(params.cov, axis1=1, axis2=2)
        if not self.located:
            return ar_paired.paired_ar_emission_log_likelihoods(self.x, self.reg, params.ar, var, self.ar_order)
        j = self.num_joints
        ll = ar_paired.paired_ar_emission_log_likelihoods(self.x, self.reg, params.ar, var, self.ar_order, first=j)
        loc = emission_log_likelihoods(self.x[..., :j], params.mean[:, :j], params.cov[:, :j, :j])
        return ll + jnp.where((jnp.arange(self.x.shape[1]) >= self.ar_order)[None, :, None], loc, 0.0)

    def stats(self, labels: Array, offset: Array | None = None) -> tuple[Array, ...]:  # noqa: D102
        onehot, w = self._weights(labels, self.mask)
        count, sx, sxx = self._moments(w)
        wa = onehot * (self.zeta * self.mask_ar)[..., None]
        return count, sx, sxx, *ar_paired.paired_stats(wa, self.rr, self.yr, self.ryy, self.x, self.num_joints)

    def zero_stats(self) -> tuple[Array, ...]:  # noqa: D102
        num, f, p, j, dt = self.num_states, self.num_features, self.num_regressors, self.num_joints, self.dtype
        zero_n = jnp.zeros((num,), dt)
        zj = jnp.zeros((num, j), dt)
        zr, zy = jnp.zeros((num, j, p, p), dt), jnp.zeros((num, f, p), dt)
        return (*self._zero_moments(), zero_n, zr, zy, jnp.zeros((num, f), dt), zj, zj)

    def collapsed(self, count: Array, sx: Array, sxx: Array, *ar_stats: Array) -> Array:  # noqa: D102
        a0, b0 = self._noise_prior()
        lam = self.config.ar_prior_precision
        if not self.located:
            return ar_paired.paired_collapsed(*ar_stats[:4], self.m0, lam, a0, b0)
        j = self.num_joints
        ar = ar_paired.paired_collapsed(*ar_stats[:4], self.m0, lam, a0, b0, first=j)
        return ar + ar_paired.location_collapsed(*self._location_stats(ar_stats), *self._location_prior())

    def sample(self, key: Array, count: Array, sx: Array, sxx: Array, *ar_stats: Array) -> tuple[Array, Array, Array]:
        """Per-joint AR draws: ``(mean (L, F), cov (L, F, F) diagonal, coef (L, F, P))``."""
        a0, b0 = self._noise_prior()
        b, var = ar_paired.paired_sample(key, *ar_stats[:4], self.m0, self.config.ar_prior_precision, a0, b0)
        mean = sx / (self.config.niw_kappa0 + count)[:, None]
        if self.located:
            j = self.num_joints
            k_loc = jax.random.fold_in(key, 1)
            mu, var_q = ar_paired.location_sample(k_loc, *self._location_stats(ar_stats), *self._location_prior())
            mean = mean.at[:, :j].set(mu)
            var = var.at[:, :j].set(var_q)
        cov = var[:, :, None] * jnp.eye(self.num_features, dtype=self.dtype)[None]
        return mean, cov, self.m_ref[None] + b


class LocatedAREmission(PairedAREmission):
    """The paired AR plus a Normal-inverse-gamma location of every state's joint positions."""

    name = "located"
    located = True

    @classmethod
    def applies(cls, config: HSMMConfig) -> bool:  # noqa: D102
        return config.ar_order > 0 and config.ar_structure == "located"
