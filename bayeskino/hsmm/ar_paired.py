"""Per-joint ("paired") affine autoregressive emissions of the HSMM (``HSMMConfig.ar_structure="paired"``).

The features are ``[positions (J); velocities (J)]`` (F = 2J: ``features="q+qd"`` of the joint
angles, or 2-D pen positions and velocities). Under state k each joint j is its own affine AR
model of its own position and velocity::

    y_{t,f} = a_{k,f}^T x_{t,j} + e_{t,f},   e_{t,f} ~ N(0, s2_{k,f}),   f in {j, J + j},
    x_{t,j} = [y_{t-1,j}, y_{t-1,J+j}, ..., y_{t-p,j}, y_{t-p,J+j}, 1]     (P = 2p + 1),

i.e. the full AR of :mod:`.emissions.ar` with the coefficient matrix restricted to 2x2 blocks per
joint (plus the intercept) and a diagonal innovation covariance. With p = 1 a state is a
second-order linear system per joint, ``qd_t = a qd_{t-1} + c q_{t-1} + b``: a damped spring
towards its own goal ``-b / c`` (or a constant drift), so a state holds one movement to one
goal, and two movements to different goals are different states however the joints' profiles
correlate. The full AR (F x (pF + 1) coefficients) can predict one joint's acceleration from the
others' and fits consecutive movements in one state, and it pays so large an Occam penalty per
state (~ F^2 parameters) that a rest at a goal is not worth a state of its own.

Prior, per output dimension f: ``s2 ~ IG(a0, b0)``, ``a | s2 ~ N(m0, s2 / lambda I)`` with m0 = 1
on the dimension's own first lag (a random walk) and 0 elsewhere; ``a0, b0`` as the diagonal
full AR (:func:`.emissions.ar.ar_noise_prior`). Conjugate: with the per-joint statistics
``K_n = lambda I + sum x x^T``, ``m_n = K_n^{-1} (lambda m0 + sum x y)``, ``b_n = b0 + (sum y^2 +
lambda m0^T m0 - m_n^T K_n m_n) / 2``, ``a_n = a0 + n / 2``. As in :mod:`.emissions.ar`, the statistics
are taken of ``y - m_ref^T x`` with ``m_ref`` the pooled least-squares fit (exact for any
reference; it keeps the tiny innovations resolvable in float32).

Measured (issue 3, bartender seed 0, ``fit_arrays`` with split-merge, 2 chains x 80 sweeps): neither
structure beats the full AR. ``"paired"`` pick 0.72 / place 0.51 / reset 0.76 (2 / 5 / 2 states):
a per-joint random walk fits every hold wherever it is (rest and grasp share a state) and the
shake splits into three phase-of-cycle states; ``"located"`` pick 0.62 / place 0.39 / reset 0.61
(6 / 15 / 6 states): the location term splits each movement like the Gaussian emissions. LASA
(key 0) ``"paired"`` 0.79, ``"located"`` 0.46 even with the location variances held near 0.5
(``niw_nu0_extra=100, niw_scale=0.5``). Under both the ground-truth labelling has a lower collapsed score than
the found one (a model limit, not a sampler one), so they stay opt-in.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax.scipy.special import gammaln

from bayeskino.errors import ConfigError
from bayeskino.hsmm import _linalg

__all__ = [
    "paired_ar_emission_log_likelihoods",
    "paired_collapsed",
    "paired_posterior",
    "paired_prior_mean",
    "paired_regressors",
    "paired_stats",
]

Array = jax.Array


def check_paired(num_features: int) -> int:
    """Number of joints J of ``[positions; velocities]`` features; raises when F is odd."""
    if num_features % 2:
        raise ConfigError(
            f"HSMMConfig.ar_structure='paired' needs features [positions (J); velocities (J)] (an even count), "
            f"got F={num_features}; use features='q+qd' or ar_structure='full'."
        )
    return num_features // 2


def paired_regressors(x: Array, order: int) -> Array:
    """Per-joint AR regressors ``x_{t,j}`` (zeros before the start).

    Args:
        x: (N, T, F) observations, F = 2J ordered ``[positions; velocities]``.
        order: p >= 1.

    Returns:
        (N, T, J, 2p + 1): for each lag the joint's position and velocity, then 1.
    """
    j = check_paired(x.shape[-1])
    parts = []
    for lag in range(1, order + 1):
        xl = jnp.pad(x, ((0, 0), (lag, 0), (0, 0)))[:, : x.shape[1]]
        parts += [xl[..., :j, None], xl[..., j:, None]]
    parts.append(jnp.ones((*x.shape[:2], j, 1), x.dtype))
    return jnp.concatenate(parts, axis=-1)


def _per_output(reg: Array) -> Array:
    """(N, T, J, P) joint regressors -> (N, T, F, P), output f using joint f mod J."""
    return jnp.concatenate([reg, reg], axis=2)


def paired_prior_mean(num_features: int, order: int, dtype: jnp.dtype = jnp.float32) -> Array:
    """(F, 2p + 1) prior mean m0: 1 on the output's own first lag (position for f < J, velocity else)."""
    j = check_paired(num_features)
    p = 2 * order + 1
    m0 = jnp.zeros((num_features, p), dtype)
    return m0.at[:j, 0].set(1.0).at[j:, 1].set(1.0)


def paired_ar_emission_log_likelihoods(
    x: Array, reg: Array, coef: Array, var: Array, order: int, *, first: int = 0
) -> Array:
    """Per-joint AR log densities ``sum_f log N(y_{t,f}; a_{k,f}^T x_{t,j(f)}, s2_{k,f})``.

    Args:
        x: (N, T, F) observations.
        reg: (N, T, J, P) regressors (:func:`paired_regressors`).
        coef: (L, F, P) coefficients a_{k,f}.
        var: (L, F) innovation variances s2_{k,f} (> 0).
        order: p; frames t < p get log density 0 (conditioned on).
        first: only outputs ``f >= first`` enter (``first = J``: the velocities only).

    Returns:
        (N, T, L) log densities.
    """
    x, reg, coef, var = x[..., first:], _per_output(reg)[:, :, first:], coef[:, first:], var[:, first:]
    pred = jnp.einsum("ntfp,lfp->ntlf", reg, coef)
    r = x[:, :, None, :] - pred
    ll = -0.5 * jnp.sum(r * r / var[None, None] + jnp.log(2.0 * math.pi * var)[None, None], axis=-1)
    return jnp.where((jnp.arange(x.shape[1]) >= order)[None, :, None], ll, 0.0)


def pooled_fit(x: Array, reg: Array, mask: Array) -> Array:
    """(F, P) least-squares coefficients of every output on its joint's regressors, all frames pooled."""
    ro = _per_output(reg) * mask[..., None, None]
    srr = jnp.einsum("ntfp,ntfq->fpq", ro, _per_output(reg))
    syr = jnp.einsum("ntf,ntfp->fp", x * mask[..., None], _per_output(reg))
    scale = jnp.trace(srr, axis1=1, axis2=2)[:, None, None] / srr.shape[-1]
    eye = jnp.eye(srr.shape[-1], dtype=x.dtype)[None]
    return _linalg.solve(srr + 1e-6 * scale * eye, syr[..., None])[..., 0]


def frame_stats(x: Array, reg: Array, m_ref: Array) -> tuple[Array, Array, Array]:
    """Per-frame statistics (flattened for a one-hot contraction).

    Returns:
        ``rr (N, T, J P P)``, ``yr (N, T, F P)``, ``yy (N, T, F)`` of the residuals ``y - m_ref^T x``.
    """
    n, t, j, p = reg.shape
    resid = x - jnp.einsum("ntfp,fp->ntf", _per_output(reg), m_ref)
    rr = jnp.einsum("ntjp,ntjq->ntjpq", reg, reg).reshape(n, t, j * p * p)
    yr = jnp.einsum("ntf,ntfp->ntfp", resid, _per_output(reg)).reshape(n, t, 2 * j * p)
    return rr, yr, resid * resid


def paired_stats(
    w: Array, rr: Array, yr: Array, yy: Array, x: Array, num_joints: int
) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Additive per-state statistics from (N, T, L) frame weights (zero where conditioned on).

    Returns:
        ``(n (L,), srr (L, J, P, P), syr (L, F, P), syy (L, F), sq (L, J), sqq (L, J))``: the
        regression statistics, then sums and sums of squares of the positions (``"located"``).
    """
    num = w.shape[-1]
    p = round(math.sqrt(rr.shape[-1] // num_joints))
    n = jnp.sum(w, axis=(0, 1))
    srr = jnp.einsum("ntl,ntk->lk", w, rr).reshape(num, num_joints, p, p)
    syr = jnp.einsum("ntl,ntk->lk", w, yr).reshape(num, 2 * num_joints, p)
    syy = jnp.einsum("ntl,ntf->lf", w, yy)
    q = x[..., :num_joints]
    return n, srr, syr, syy, jnp.einsum("ntl,ntj->lj", w, q), jnp.einsum("ntl,ntj->lj", w, q * q)


def paired_posterior(
    srr: Array, syr: Array, syy: Array, m0: Array, lam: float, b0: float
) -> tuple[Array, Array, Array]:
    """Conjugate posterior of every state's and output's ``B = a - m_ref`` (prior mean ``m0``, (F, P)).

    Returns:
        ``(chol_k (L, F, P, P), m_n (L, F, P), b_n (L, F))``: Cholesky factor of K_n, posterior
        mean and inverse-gamma rate.
    """
    p = srr.shape[-1]
    dt = srr.dtype
    k_n = lam * jnp.eye(p, dtype=dt) + _per_output_stat(srr)  # (L, F, P, P)
    chol = _linalg.cholesky(0.5 * (k_n + jnp.swapaxes(k_n, -1, -2)))
    rhs = lam * m0[None] + syr  # (L, F, P)
    half = _linalg.solve_triangular(chol, rhs[..., None], lower=True)  # R^{-1} rhs
    m_n = _linalg.solve_triangular(chol, half, lower=True, trans=1)[..., 0]
    quad = jnp.sum(half[..., 0] ** 2, axis=-1)  # m_n^T K_n m_n
    b_n = b0 + 0.5 * (syy + lam * jnp.sum(m0 * m0, axis=-1)[None] - quad)
    return chol, m_n, jnp.maximum(b_n, 1e-3 * b0)


def _per_output_stat(srr: Array) -> Array:
    """(L, J, P, P) -> (L, F, P, P), output f using joint f mod J."""
    return jnp.concatenate([srr, srr], axis=1)


def paired_collapsed(
    n: Array, srr: Array, syr: Array, syy: Array, m0: Array, lam: float, a0: float, b0: float, *, first: int = 0
) -> Array:
    """(L,) log marginal likelihood of each state's frames, coefficients and variances integrated out."""
    p = srr.shape[-1]
    chol, _, b_n = paired_posterior(srr, syr, syy, m0, lam, b0)
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)  # (L, F)
    a_n = a0 + 0.5 * n[:, None]
    per = (
        -0.5 * n[:, None] * math.log(2.0 * math.pi)
        + 0.5 * (p * math.log(lam) - logdet)
        + a0 * math.log(b0)
        - a_n * jnp.log(b_n)
        + gammaln(a_n)
        - gammaln(a0)
    )
    return jnp.sum(per[:, first:], axis=1)


def location_collapsed(count: Array, sx: Array, sxx: Array, kappa0: float, a0: float, b0: float) -> Array:
    """(L,) log marginal of the positions under independent Normal-inverse-gamma locations per dimension.

    Args:
        count: (L,) frames; sx: (L, J) sums; sxx: (L, J) sums of squares (of the positions only).
        kappa0, a0, b0: ``mu | s2 ~ N(0, s2 / kappa0)``, ``s2 ~ IG(a0, b0)``.
    """
    kappa_n = kappa0 + count[:, None]
    b_n = b0 + 0.5 * (sxx - sx * sx / kappa_n)
    a_n = a0 + 0.5 * count[:, None]
    per = (
        -0.5 * count[:, None] * math.log(2.0 * math.pi)
        + 0.5 * (math.log(kappa0) - jnp.log(kappa_n))
        + a0 * math.log(b0)
        - a_n * jnp.log(b_n)
        + gammaln(a_n)
        - gammaln(a0)
    )
    return jnp.sum(per, axis=1)


def location_sample(
    key: Array, count: Array, sx: Array, sxx: Array, kappa0: float, a0: float, b0: float
) -> tuple[Array, Array]:
    """Conjugate draws ``(mu (L, J), s2 (L, J))`` of the Normal-inverse-gamma locations."""
    kappa_n = kappa0 + count[:, None]
    m_n = sx / kappa_n
    b_n = b0 + 0.5 * (sxx - sx * m_n)
    a_n = a0 + 0.5 * count[:, None]
    k_v, k_m = jax.random.split(key)
    var = b_n / jnp.exp(jnp.maximum(_log_gamma(k_v, jnp.broadcast_to(a_n, b_n.shape)), -30.0))
    mu = m_n + jnp.sqrt(var / kappa_n) * jax.random.normal(k_m, m_n.shape, m_n.dtype)
    return mu, var


def paired_sample(
    key: Array, n: Array, srr: Array, syr: Array, syy: Array, m0: Array, lam: float, a0: float, b0: float
) -> tuple[Array, Array]:
    """Conjugate draws ``(B (L, F, P), s2 (L, F))`` of every state (add ``m_ref`` for the coefficients)."""
    chol, m_n, b_n = paired_posterior(srr, syr, syy, m0, lam, b0)
    k_v, k_z = jax.random.split(key)
    a_n = a0 + 0.5 * n[:, None]
    # The clamp guards a log-uniform of 0 (float32 flushes log_gamma_sample's 1e-38 floor to 0, -inf);
    # with a_n >= a0 > 1 a Gamma draw below e^-30 has no probability worth keeping.
    log_g = jnp.maximum(_log_gamma(k_v, jnp.broadcast_to(a_n, b_n.shape)), -30.0)
    var = b_n / jnp.exp(log_g)
    z = jax.random.normal(k_z, m_n.shape, m_n.dtype)
    # cov = s2 K_n^{-1} = s2 R^{-T} R^{-1}: B = m_n + sqrt(s2) R^{-T} z.
    dev = _linalg.solve_triangular(chol, z[..., None], lower=True, trans=1)[..., 0]
    return m_n + jnp.sqrt(var)[..., None] * dev, var


def _log_gamma(key: Array, shape: Array) -> Array:
    from bayeskino.hsmm._random import log_gamma_sample

    return log_gamma_sample(key, shape)
