"""Segmental regressions with per-state AR(2) residuals: a segment's curve plus an oscillation.

The segmental emission (:mod:`bayeskino.hsmm.segmental`) explains a segment of state k by the
state's Legendre curve in the segment's normalised phase with AR(1) residuals of one fixed
``rho``. That finds the movements between speed minima (a reach, a wiping half-stroke) but cuts an
oscillation (a shake) into half-oscillations: the curve of a quintic cannot follow several
periods, and AR(1) residuals cannot either. Here every state has its own AR(2) residual process,

``y_t = B_k phi(u_t) + r_t``,  ``r_t = a_1k r_{t-1} + a_2k r_{t-2} + e_t``,  ``e_t ~ N(0, Sigma_k)``,

so a state whose residual roots are complex (``a_1 = 2 r cos w``, ``a_2 = -r^2``) carries an
oscillation of ``w`` radians per sample about its curve, and one with real roots near 1 a smooth
misfit. Given ``a_k = (a_1k, a_2k)`` the model is the quasi-differenced regression

``y_t - a_1 y_{t-1} - a_2 y_{t-2} = B_k x^a_{d, tau} + e_t``,
``x^a_{d, tau} = phi(u_tau) - a_1 phi(u_{tau - 1}) - a_2 phi(u_{tau - 2})``, ``u_tau = (tau + 1/2) / d``,

conjugate in ``(B_k, Sigma_k)`` under the segmental MNIW prior; ``a_k`` takes one of the values
of a fixed grid (:func:`residual_grid`, uniform prior), drawn from its collapsed conditional, so
the family stays exact and conjugate. The lags before a segment are the data's (the previous
segment's frames), the curve's lags its extrapolation; before a sequence ``y_{-1} = y_{-2} = y_0``.

Everything is quadratic in ``a``: the statistics of a state are kept as the 3 × 3 blocks of lagged
sums (:func:`lagged_moments`) and combined for every grid value (:func:`combine`); the (d, P, P)
gram of the regressors likewise (:func:`gram_blocks`).

Status: experimental (``HSMMConfig(emission="segmental", segment_residual="ar2")``), measured in
docs/segmenting.md.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from bayeskino.hsmm import _linalg
from bayeskino.hsmm.segmental import SEGMENT_RHO, _phi, frame_phase, legendre_monomials

__all__ = [
    "combine",
    "gram_blocks",
    "lagged",
    "lagged_moments",
    "phase_bases",
    "residual_grid",
    "segment_log_likelihoods_ar2",
]

Array = jax.Array


def residual_grid() -> np.ndarray:
    """(G, 2) grid of residual AR(2) coefficients ``(a_1, a_2)``, every one stationary.

    The AR(1) residual of the segmental default (``a = (rho, 0)``, :data:`SEGMENT_RHO`) and
    oscillations: complex roots of modulus {0.8, 0.9, 0.95} at {pi/8, pi/6, pi/4, pi/3, pi/2}
    radians per sample (``a_1 = 2 r cos w``, ``a_2 = -r^2``; periods of 16 down to 4 samples, at
    25 Hz oscillations of 1.6-6 Hz). No slower residual: a residual with roots near 1 at low
    frequency (a double real root 0.95, or w = pi/16) is an integrated process that explains any
    smooth movement without the curve, and every movement then fits one state (measured on chained
    LASA: 1 state, docs/segmenting.md).
    """
    rows = [(SEGMENT_RHO, 0.0)]
    for r in (0.8, 0.9, 0.95):
        for w in (np.pi / 8, np.pi / 6, np.pi / 4, np.pi / 3, np.pi / 2):
            rows.append((2.0 * r * math.cos(w), -r * r))
    return np.asarray(rows)


def lagged(x: Array) -> Array:
    """(3, N, T, F) ``y_t, y_{t-1}, y_{t-2}`` of (N, T, F) sequences, ``y_{-1} = y_{-2} = y_0``."""
    first = x[:, :1]
    y1 = jnp.concatenate([first, x[:, :-1]], axis=1)
    y2 = jnp.concatenate([first, first, x[:, :-2]], axis=1)[:, : x.shape[1]]
    return jnp.stack([x, y1, y2])


def phase_bases(tau: Array, duration: Array, degree: int) -> Array:
    """(3, *shape, K + 1) ``phi(u_tau), phi(u_{tau - 1}), phi(u_{tau - 2})`` of frames in their segments."""
    dt = jnp.result_type(float)
    tau = jnp.asarray(tau).astype(dt)
    d = jnp.maximum(jnp.asarray(duration).astype(dt), 1.0)
    return jnp.stack([_phi((tau + 0.5 - lag) / d, degree) for lag in range(3)])


def combine(blocks: Array, grid: Array) -> Array:
    """Quadratic form ``sum_ij c_i c_j blocks[..., i, j, :, :]`` with ``c = (1, -a_1, -a_2)`` per grid row.

    Args:
        blocks: (..., 3, 3, A, B) lagged block sums.
        grid: (G, 2) coefficients.

    Returns:
        (G, ..., A, B).
    """
    c = jnp.concatenate([jnp.ones((grid.shape[0], 1), grid.dtype), -grid], axis=1)  # (G, 3)
    return jnp.einsum("gi,gj,...ijab->g...ab", c, c, blocks)


def gram_blocks(max_duration: int, degree: int) -> Array:
    """(3, 3, D, P, P) ``sum_{tau < d} phi(u_{tau - i}) phi(u_{tau - j})^T`` for every duration d."""
    tt = jnp.arange(max_duration)
    dur = tt + 1.0
    phis = phase_bases(tt[None, :], dur[:, None], degree)  # (3, D, D, P) [lag, d - 1, tau]
    phis = jnp.where((tt[None, :] < dur[:, None])[None, ..., None], phis, 0.0)
    return jnp.einsum("idtp,jdtq->ijdpq", phis, phis)


def lagged_moments(w: Array, ys: Array, labels: Array, lengths: Array, degree: int) -> tuple[Array, Array, Array]:
    """Per-state lagged block sums of the frames weighted by (N, T, L) ``w`` under (N, T) ``labels``.

    Returns:
        ``(s_pp (L, 3, 3, P, P), s_yp (L, 3, 3, F, P), s_yy (L, 3, 3, F, F))``: sums of
        ``phi_i phi_j^T``, ``y_i phi_j^T`` and ``y_i y_j^T`` (i, j the lags 0-2), from which
        :func:`combine` gives any grid value's ``sum x x^T``, ``sum y~ x^T``, ``sum y~ y~^T``.
    """
    tau, dur = frame_phase(labels, lengths)
    phis = phase_bases(tau, dur, degree).astype(ys.dtype)  # (3, N, T, P)
    s_pp = jnp.einsum("ntl,intp,jntq->lijpq", w, phis, phis)
    s_yp = jnp.einsum("ntl,intf,jntp->lijfp", w, ys, phis)
    s_yy = jnp.einsum("ntl,intf,jntg->lijfg", w, ys, ys)
    return s_pp, s_yp, s_yy


def segment_log_likelihoods_ar2(
    ys: Array,
    coef: Array,
    cov: Array,
    ar: Array,
    gram: Array,
    lengths: Array,
    degree: int,
    max_duration: int,
) -> Array:
    """Log-likelihood of every segment ``[s, s + d)`` under every state, (N, T, D, L).

    ``sum_tau log N(y~^k_{s+tau}; B_k x^{a_k}_{d, tau}, Sigma_k)`` with ``y~^k = y_t - a_1k y_{t-1} -
    a_2k y_{t-2}``: the per-frame quadratic (windowed sums), a cross term ``sum_m d^{-m} sum_tau
    b_km(s + tau) h_km(tau)`` with ``h_km(tau) = (tau + 1/2)^m - a_1k (tau - 1/2)^m - a_2k (tau -
    3/2)^m``, and a (d, k) term from the gram blocks. Entries with ``s + d`` past the end are -inf.

    Args:
        ys: (3, N, T, F) :func:`lagged` observations.
        coef: (L, F, K + 1) curve coefficients B_k.
        cov: (L, F, F) innovation covariances Sigma_k.
        ar: (L, 2) residual coefficients ``(a_1k, a_2k)``.
        gram: (3, 3, D, P, P) :func:`gram_blocks`.
        lengths: (N,) valid frames per sequence.
        degree: K.
        max_duration: D.

    Returns:
        (N, T, D, L) segment log-likelihoods (float64: the cross term cancels).
    """
    t_max, f = ys.shape[2:]
    dt = ys.dtype
    d_max = max_duration
    chol = _linalg.cholesky(cov)
    eye = jnp.broadcast_to(jnp.eye(f, dtype=dt), cov.shape)
    inv_l = _linalg.solve_triangular(chol, eye, lower=True)
    prec = jnp.swapaxes(inv_l, 1, 2) @ inv_l
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=1, axis2=2)), axis=1)
    c = jnp.concatenate([jnp.ones((ar.shape[0], 1), dt), -ar.astype(dt)], axis=1)  # (L, 3)
    y_tilde = jnp.einsum("li,intf->ntlf", c, ys)  # (N, T, L, F)
    z = jnp.einsum("ntlf,lgf->ntlg", y_tilde, inv_l)
    quad = -0.5 * (jnp.sum(z * z, axis=-1) + logdet[None, None] + f * math.log(2.0 * math.pi))
    mono = jnp.asarray(legendre_monomials(degree), dt)
    a = jnp.einsum("ntlf,lfg,lgp->ntlp", y_tilde, prec, coef)
    b = jnp.einsum("ntlp,pm->ntlm", a, mono)
    tau = jnp.arange(d_max, dtype=dt)
    dur = tau + 1.0
    idx = jnp.arange(t_max)[:, None] + jnp.arange(d_max)[None, :]
    inside = idx < lengths[:, None, None]
    idx = jnp.minimum(idx, t_max - 1)

    total = jnp.cumsum(jnp.where(inside[..., None], quad[:, idx], 0.0), axis=2)
    lags = jnp.stack([(tau + 0.5 - lag) for lag in range(3)], axis=1)  # (D, 3)
    for m in range(degree + 1):
        h = (lags**m) @ c.T  # (D, L)
        w = jnp.where(inside[..., None], b[..., m][:, idx] * h[None, None], 0.0)
        total = total + jnp.cumsum(w, axis=2) * (dur ** (-m))[None, None, :, None]
    g = jnp.einsum("lfp,lfg,lgq->lpq", coef, prec, coef)  # B^T Sigma^{-1} B
    gram_l = jnp.einsum("li,lj,ijdpq->ldpq", c, c, gram)  # (L, D, P, P)
    total = total - 0.5 * jnp.einsum("ldpq,lpq->dl", gram_l, g)[None, None]
    return jnp.where(inside[..., None], total, -jnp.inf)
