"""Segmental-regression emissions of the HSMM: each segment follows its state's curve in its own phase.

Within a segment ``[s, s + d)`` of state k every frame ``t = s + tau`` is explained by a smooth
curve of the segment's *normalised* phase ``u = (tau + 1/2) / d`` (so that a movement of the same
shape done faster or slower is the same state), with autocorrelated residuals:

``y_t - rho y_{t-1} = B_k x_{d, tau} + e_t,  e_t ~ N(0, Sigma_k)``,
``x_{d, tau} = phi(u_tau) - rho phi(u_{tau - 1})``, ``phi_j(u) = P_j(2u - 1)`` (Legendre, j = 0..K),

i.e. ``y_t = B_k phi(u_t) + r_t`` with AR(1) residuals ``r_t = rho r_{t-1} + e_t`` whose lag-one
value is taken from the state's own curve extrapolated half a sample before the segment (the
quasi-differenced regression of Cochrane and Orcutt). ``rho`` is fixed (:data:`SEGMENT_RHO`):
with white residuals (rho = 0) the smooth misfit of a phase's curve counts as independent
evidence at every frame and any phase is split into pieces; with rho -> 1 positions enter only
through their differences and holds at different places look alike. The first frame of a
sequence uses ``y_{-1} = y_0``. The MNIW prior ``Sigma_k ~ IW``, ``B_k | Sigma_k ~ MN(0, Sigma_k,
(lambda I)^{-1})`` is the AR emissions' (``ar_prior_precision``, ``ar_noise_scale``), so the Gibbs
update given a segmentation is the AR's conjugate update on the per-frame pairs
``(x_{d, tau}, y_t - rho y_{t-1})``.

Because the regressors depend on each segment's start *and* duration, the HSMM messages take a
(N, T, D, L) tensor of segment log-likelihoods (``[n, s, d - 1, k]`` = segment ``[s, s + d)`` of
state k) instead of per-frame log densities: :func:`segment_log_likelihoods` builds it in
O(N T D L (K + 1)) from per-frame projections (the polynomial in tau is expanded in monomials of
the shifted Legendre basis; the alternating coefficients cancel, so it needs float64), and
:func:`segment_sample` is forward-filter backward-sample on it. Both are exact; a sweep costs about
25 times the AR emissions' (1.5 s on the 5-demonstration bartender place slice, CPU float64).

Status: experimental, opt-in (``HSMMConfig(emission="segmental", float64=True)``). It makes the
ground truth beat the AR(1) fits' wrong segmentations by thousands of nats on the place slices,
but not the alternatives that give a group of demonstrations' segments of a phase a state of
their own (the demonstrations differ by more than the residual model allows), so the sampler
finds those: see benchmarks/hsmm_segment_score.py and issues #3 / #8.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from bayeskino.hsmm import _linalg
from bayeskino.hsmm.messages import HSMMSample, _lse, _sample_choice

__all__ = [
    "SEGMENT_DEGREE",
    "SEGMENT_RHO",
    "frame_phase",
    "frame_regressors",
    "legendre_monomials",
    "quasi_differenced",
    "segment_log_likelihoods",
    "segment_regressors",
    "segment_sample",
]

Array = jax.Array

#: K of ``HSMMConfig(emission="segmental")``: Legendre polynomials of degree <= 5 in the phase (a
#: minimum-jerk position profile is a quintic); chosen with benchmarks/hsmm_segment_score.py.
SEGMENT_DEGREE = 5
#: rho of ``HSMMConfig(emission="segmental")``: residual autocorrelation per sample.
SEGMENT_RHO = 0.9


def legendre_monomials(degree: int) -> np.ndarray:
    """(K + 1, K + 1) monomial coefficients of the shifted Legendre basis: ``P_j(2u - 1) = sum_m C[j, m] u^m``."""
    c = np.zeros((degree + 1, degree + 1))
    for j in range(degree + 1):
        for m in range(j + 1):
            c[j, m] = (-1) ** (j + m) * math.comb(j, m) * math.comb(j + m, m)
    return c


def _phi(u: Array, degree: int) -> Array:
    """Legendre basis ``P_j(2u - 1)``, j = 0..K, on the last axis (three-term recurrence)."""
    z = 2.0 * u - 1.0
    out = [jnp.ones_like(z), z]
    for j in range(1, degree):
        out.append(((2 * j + 1) * z * out[j] - j * out[j - 1]) / (j + 1))
    return jnp.stack(out[: degree + 1], axis=-1)


def segment_regressors(tau: Array, duration: Array, degree: int, rho: float) -> Array:
    """Regressors ``x_{d, tau} = phi((tau + 1/2) / d) - rho phi((tau - 1/2) / d)`` of frames.

    Args:
        tau: frame index within its segment (any shape, ints or floats).
        duration: d of the frame's segment (broadcast with ``tau``, >= 1).
        degree: K (K + 1 regressors).
        rho: residual autocorrelation.

    Returns:
        ``(*shape, K + 1)`` regressors.
    """
    dt = jnp.result_type(float)
    tau = jnp.asarray(tau).astype(dt)
    d = jnp.maximum(jnp.asarray(duration).astype(dt), 1.0)
    return _phi((tau + 0.5) / d, degree) - rho * _phi((tau - 0.5) / d, degree)


def quasi_differenced(x: Array, rho: float) -> Array:
    """``y_t - rho y_{t-1}`` of (N, T, F) sequences, ``y_{-1} = y_0``."""
    prev = jnp.concatenate([x[:, :1], x[:, :-1]], axis=1)
    return x - rho * prev


def frame_phase(labels: Array, lengths: Array) -> tuple[Array, Array]:
    """(N, T) index tau of every frame within its segment and d of that segment (runs of one label).

    Frames past each length get d = 1 and a meaningless tau: mask them.
    """
    t_max = labels.shape[1]
    pos = jnp.arange(t_max)

    def one(lab: Array, n: Array) -> tuple[Array, Array]:
        valid = pos < n
        prev = jnp.concatenate([jnp.full((1,), -2, lab.dtype), lab[:-1]])
        start = valid & ((pos == 0) | (lab != prev))
        first = lax.cummax(jnp.where(start, pos, 0))  # start of each frame's segment
        seg = jnp.cumsum(start.astype(jnp.int32)) - 1
        seg_len = jnp.zeros((t_max,), jnp.int32).at[jnp.where(valid, seg, t_max)].add(1, mode="drop")
        return pos - first, jnp.where(valid, seg_len[jnp.maximum(seg, 0)], 1)

    return jax.vmap(one)(labels, lengths)


def frame_regressors(labels: Array, lengths: Array, degree: int, rho: float) -> Array:
    """(N, T, K + 1) regressors of every frame given (N, T) labels (runs of one label are segments).

    Frames past each length get zeros.
    """
    tau, dur = frame_phase(labels, lengths)
    mask = (jnp.arange(labels.shape[1])[None, :] < lengths[:, None])[..., None]
    return jnp.where(mask, segment_regressors(tau, dur, degree, rho), 0.0)


def segment_log_likelihoods(
    y_tilde: Array, coef: Array, cov: Array, lengths: Array, degree: int, rho: float, max_duration: int
) -> Array:
    """Log-likelihood of every segment ``[s, s + d)`` under every state, (N, T, D, L).

    ``sum_tau log N(y~_{s+tau}; B_k x_{d, tau}, Sigma_k)``, expanded as a per-frame quadratic
    (windowed sums), a cross term ``sum_m d^{-m} sum_tau b_km(s + tau) h_m(tau)`` with
    ``b_k = C^T B_k^T Sigma_k^{-1} y~`` and ``h_m(tau) = (tau + 1/2)^m - rho (tau - 1/2)^m``, and a
    term of (k, d) only. Entries with ``s + d`` past the sequence end are ``-inf``.

    Args:
        y_tilde: (N, T, F) quasi-differenced observations (:func:`quasi_differenced`).
        coef: (L, F, K + 1) coefficients B_k.
        cov: (L, F, F) residual covariances Sigma_k (positive definite).
        lengths: (N,) valid frames per sequence.
        degree: K.
        rho: residual autocorrelation.
        max_duration: D.

    Returns:
        (N, T, D, L) segment log-likelihoods (use float64: the cross term cancels).
    """
    t_max, f = y_tilde.shape[1:]
    dt = y_tilde.dtype
    d_max = max_duration
    chol = _linalg.cholesky(cov)
    eye = jnp.broadcast_to(jnp.eye(f, dtype=dt), cov.shape)
    inv_l = _linalg.solve_triangular(chol, eye, lower=True)  # L^{-1}
    prec = jnp.swapaxes(inv_l, 1, 2) @ inv_l  # Sigma^{-1}
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=1, axis2=2)), axis=1)
    z = jnp.einsum("ntf,lgf->ntlg", y_tilde, inv_l)
    quad = -0.5 * (jnp.sum(z * z, axis=-1) + logdet[None, None] + f * math.log(2.0 * math.pi))  # (N, T, L)
    c = jnp.asarray(legendre_monomials(degree), dt)
    a = jnp.einsum("ntf,lfg,lgp->ntlp", y_tilde, prec, coef)  # B^T Sigma^{-1} y~
    b = jnp.einsum("ntlp,pm->ntlm", a, c)  # (N, T, L, M)
    tau = jnp.arange(d_max, dtype=dt)
    dur = tau + 1.0
    idx = jnp.arange(t_max)[:, None] + jnp.arange(d_max)[None, :]  # (T, D): frame s + tau
    inside = idx < lengths[:, None, None]  # (N, T, D)
    idx = jnp.minimum(idx, t_max - 1)

    total = jnp.cumsum(jnp.where(inside[..., None], quad[:, idx], 0.0), axis=2)  # (N, T, D, L)
    for m in range(degree + 1):
        h = (tau + 0.5) ** m - rho * (tau - 0.5) ** m  # (D,) by tau
        w = jnp.where(inside[..., None], b[..., m][:, idx] * h[None, None, :, None], 0.0)
        total = total + jnp.cumsum(w, axis=2) * (dur ** (-m))[None, None, :, None]
    # -1/2 tr(B^T Sigma^{-1} B X_d), X_d = sum_tau x_{d, tau} x_{d, tau}^T: a (D, L) table.
    tt = jnp.arange(d_max)
    xs = segment_regressors(tt[None, :], dur[:, None], degree, rho)  # (D, D, P) [d - 1, tau]
    xs = jnp.where((tt[None, :] < dur[:, None])[..., None], xs, 0.0)
    gram = jnp.einsum("dtp,dtq->dpq", xs, xs)
    g = jnp.einsum("lfp,lfg,lgq->lpq", coef, prec, coef)
    total = total - 0.5 * jnp.einsum("dpq,lpq->dl", gram, g)[None, None]
    return jnp.where(inside[..., None], total, -jnp.inf)


def segment_sample(
    key: Array,
    log_initial: Array,
    log_transition: Array,
    log_duration: Array,
    log_survival: Array,
    segment_ll: Array,
    lengths: Array,
    *,
    censored: bool = True,
) -> tuple[HSMMSample, Array]:
    """Forward-filter backward-sample one segmentation per sequence from segment log-likelihoods.

    Args:
        key: JAX PRNG key.
        log_initial: (L,) log initial-state probabilities.
        log_transition: (L, L) log transitions (rows: from-state).
        log_duration: (L, D) log duration pmf (column d - 1 for d samples).
        log_survival: (L, D) log P(duration >= d) (the censored last segment).
        segment_ll: (N, T, D, L) :func:`segment_log_likelihoods`.
        lengths: (N,) valid frames per sequence (>= 1).
        censored: the last segment is right-censored.

    Returns:
        ``(sample, log_likelihood (N,))`` as :func:`bayeskino.hsmm.messages.hsmm_sample`.
    """
    n_seq, t_max, d_max, num = segment_ll.shape
    dt = segment_ll.dtype
    dur_t = log_duration.T.astype(dt)  # (D, L)
    end_t = log_survival.T.astype(dt) if censored else dur_t
    log_tr = log_transition.astype(dt)
    ds = jnp.arange(1, d_max + 1)
    # End-indexed scores: E[n, e - 1, d - 1, k] = segment [e - d, e); -inf where e - d < 0.
    src = jnp.arange(1, t_max + 1)[:, None] - ds[None, :]  # (T, D) start of the segment ending at e
    ends = jnp.where(
        (src >= 0)[None, :, :, None], segment_ll[:, jnp.maximum(src, 0), ds[None, :] - 1], -jnp.inf
    )  # (N, T, D, L)

    def step(window: Array, e_ll: Array) -> tuple[Array, tuple[Array, Array]]:
        # window[n, q] = alpha_start[e - 1 - q] (q = d - 1); e_ll (N, D, L) segments ending at e.
        a_e = _lse(window + e_ll + dur_t[None], 1)  # (N, L) a segment of k ends at e
        start = _lse(a_e[:, :, None] + log_tr[None], 1)  # (N, L) a segment of j starts at e
        window = jnp.concatenate([start[:, None], window[:, :-1]], axis=1)
        return window, (start, a_e)

    w0 = jnp.full((n_seq, d_max, num), -jnp.inf, dt).at[:, 0].set(log_initial.astype(dt))
    _, (starts, _) = lax.scan(step, w0, jnp.swapaxes(ends, 0, 1))
    alpha = jnp.concatenate([jnp.broadcast_to(log_initial.astype(dt), (n_seq, 1, num)), jnp.swapaxes(starts, 0, 1)], 1)
    # alpha[n, s] = log p(y[:s], a segment of k starts at s), s = 0..T.
    pad = jnp.full((n_seq, d_max, num), -jnp.inf, dt)
    alpha_p = jnp.concatenate([pad, alpha], axis=1)  # row s + D holds s
    keys = jax.random.split(key, n_seq)

    def one(alpha_n: Array, ends_n: Array, n: Array, k: Array) -> tuple[HSMMSample, Array]:
        def weights(e: Array, nxt: Array) -> Array:
            # (D, L): alpha[e - d] + E[e - 1, d - 1] + duration (+ transition into nxt).
            prev = lax.dynamic_slice_in_dim(alpha_n, e, d_max, axis=0)[::-1]  # rows e - 1 .. e - D -> s = e - d
            last = nxt < 0
            table = jnp.where(last, end_t, dur_t)
            trans = jnp.where(last, 0.0, lax.dynamic_index_in_dim(log_tr.T, jnp.maximum(nxt, 0), 0, keepdims=False))
            w = prev + lax.dynamic_index_in_dim(ends_n, e - 1, 0, keepdims=False) + table + trans[None]
            return jnp.where((ds <= e)[:, None], w, -jnp.inf)

        total = _lse(weights(n, jnp.asarray(-1, jnp.int32)), (0, 1))
        uniforms = jax.random.uniform(k, (t_max,), dt)

        def body(carry: tuple) -> tuple:
            e, nxt, i, marker = carry
            w = weights(e, nxt).reshape(-1)
            flat = _sample_choice(lax.dynamic_index_in_dim(uniforms, i, 0, keepdims=False), w)
            d, j = (flat // num + 1).astype(jnp.int32), (flat % num).astype(jnp.int32)
            s = (e - d).astype(jnp.int32)
            return s, j, i + 1, marker.at[s].set(j + 1)

        init = (n, jnp.asarray(-1, jnp.int32), jnp.asarray(0, jnp.int32), jnp.zeros((t_max,), jnp.int32))
        _, _, num_seg, marker = lax.while_loop(lambda c: c[0] > 0, body, init)
        pos = jnp.arange(t_max, dtype=jnp.int32)
        is_start = marker > 0
        states = jnp.where(pos < n, marker[lax.cummax(jnp.where(is_start, pos, 0))] - 1, -1)
        seg = jnp.where(pos < n, jnp.cumsum(is_start.astype(jnp.int32)) - 1, t_max)
        at_start = jnp.where(is_start, seg, t_max)
        seg_state = jnp.full((t_max,), -1, jnp.int32).at[at_start].set(marker - 1, mode="drop")
        seg_start = jnp.zeros((t_max,), jnp.int32).at[at_start].set(pos, mode="drop")
        seg_len = jnp.zeros((t_max,), jnp.int32).at[seg].add(1, mode="drop")
        return HSMMSample(states.astype(jnp.int32), seg_state, seg_start, seg_len, num_seg), total

    return jax.vmap(one)(alpha_p, ends, lengths.astype(jnp.int32), keys)
