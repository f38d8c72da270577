"""Weak-limit blocked Gibbs sampler of the sticky HDP-HSMM, as a numpyro ``MCMCKernel``.

One sweep (all jitted, float32 unless x64 is enabled):

1. emission log densities of every frame under every state, (N, T, L);
2. one segmentation per sequence by forward-filter backward-sample (:mod:`.messages`);
3. the right-censored last segment's full duration is imputed from ``p(d | d >= observed)``
   (Poisson / NB), so every segment has a complete duration;
4. conjugate updates, vectorised over states: Normal-inverse-Wishart emissions (or NIG for
   ``emission="diag"``); Poisson rates from their Gamma conditional and NB ``p`` from its Beta
   conditional, each corrected for the D_max truncation by an independence Metropolis-Hastings
   step (acceptance ``(Z(old) / Z(new))^n``), NB ``r`` exactly on its grid; for the HSMM the
   self-transitions removed from the rows are restored as auxiliary counts
   ``z_i ~ NegBin(n_i, 1 - pi_ii)`` before the Dirichlet row update; for geometric durations the
   rows include the self-transitions (sticky HDP-HMM) with an MH truncation correction; the
   table counts ``m_ij ~ CRT(n_ij, alpha beta_j + kappa [i=j])`` (with the sticky override of Fox
   et al.) give ``beta ~ Dir(gamma / L + m_.j)``; the initial distribution is Dirichlet.

Autoregressive emissions (``config.ar_order = p >= 1``; the AR-HSMM of Fox et al. 2011,
"Bayesian nonparametric inference of switching dynamic linear models", IEEE TSP 59(4), and
pyhsmm's ``autoregressive`` package; used for demonstration segmentation by Niekum et al. 2012,
"Learning and generalization of complex tasks from unstructured demonstrations", IROS):
``y_t | y_{t-1..t-p}, z_t = k ~ N(A_k x_t, Sigma_k)`` with regressors ``x_t = [y_{t-1}; ...;
y_{t-p}; 1]`` (P = pF + 1) and the matrix-normal-inverse-Wishart prior ``Sigma_k ~ IW(nu0, Psi0)``,
``A_k | Sigma_k ~ MN(M0, Sigma_k, K0^{-1})``, K0 = lambda I. One state then holds a whole linear
dynamical regime (a movement converging on a goal, an oscillation) instead of one region of
feature space. Given the labels the update is conjugate: ``K_n = K0 + sum x x^T``,
``M_n = (M0 K0 + sum y x^T) K_n^{-1}``, ``Psi_n = Psi0 + sum y y^T + M0 K0 M0^T - M_n K_n M_n^T``,
``nu_n = nu0 + n``; ``Sigma ~ IW(nu_n, Psi_n)``, ``A = M_n + Sigma^{1/2} Z K_n^{-1/2}``. The
statistics are additive over frames (so split-merge moves can sum them) and taken of
``y - M_ref x`` with M_ref the pooled least-squares fit of all frames: the same model with
``A = M_ref + B``, ``B ~ MN(M0 - M_ref, ...)``, but ``Psi_n`` no longer cancels ``sum y y^T``
down to the tiny innovations in float32. The first p frames of each sequence are conditioned
on (emission log-density 0 under every state, outside the statistics).
With ``emission="diag"`` each output dimension is an independent Normal-inverse-gamma regression.

Segmental emissions (``emission="segmental"``, :mod:`.segmental`, experimental): step 2 draws the
segmentation from a (N, T, D, L) tensor of whole-segment log-likelihoods instead of per-frame
densities, and the emission update is the MNIW one above on each frame's segment-phase
regressors and quasi-differenced observation (prior mean 0, no reference centring: float64).

The kernel's collected sample (``sample_field = "draw"``) is a :class:`GibbsDraw`: the parameters
*used* for the segmentation of the same sweep, so every draw is a consistent (theta, z) pair.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import digamma, gammaln, polygamma
from numpyro.infer.mcmc import MCMCKernel

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import HSMMError
from bayeskino.hsmm import _linalg, ar_paired, concentrations, offsets, segmental
from bayeskino.hsmm._random import log_gamma_sample
from bayeskino.hsmm.durations import AbstractDuration, duration_family, duration_tables
from bayeskino.hsmm.messages import HSMMSample, hsmm_sample

__all__ = [
    "GibbsDraw",
    "GibbsParams",
    "GibbsState",
    "HSMMGibbs",
    "ar_emission_log_likelihoods",
    "ar_prior_mean",
    "emission_log_likelihoods",
    "lagged_regressors",
]

Array = jax.Array

#: Bernoulli terms of a CRT draw computed exactly; larger counts add a moment-matched normal.
_CRT_EXACT = 256


class GibbsParams(NamedTuple):
    """Parameters of the weak-limit HDP-HSMM (JAX arrays).

    Attributes:
        log_beta: (L,) log global state weights.
        log_rows: (L, L) log full transition rows pi_i (with the diagonal; the HSMM removes it).
        log_initial: (L,) log initial-state distribution.
        duration: (L, P) duration parameters.
        mean: (L, F) emission means (AR emissions: the posterior mean of each state's frames,
            a summary only).
        cov: (L, F, F) emission covariances (AR emissions: innovation covariances Sigma_k).
        ar: (L, F, P) AR coefficients A_k on ``[y_{t-1}; ...; y_{t-p}; 1]``; P = 0 for Gaussian
            emissions.
        hyper: (3,) the concentrations ``(alpha, gamma, kappa)`` (resampled under their hyperpriors
            when the config gives them, :mod:`.concentrations`; else the config's values).
        offset: (N, F) demonstration offsets ``b_n`` (:mod:`.offsets`; zeros unless
            ``config.demo_offsets``).
    """

    log_beta: Array
    log_rows: Array
    log_initial: Array
    duration: Array
    mean: Array
    cov: Array
    ar: Array | None = None
    hyper: Array | None = None
    offset: Array | None = None


class GibbsDraw(NamedTuple):
    """What the MCMC collects per iteration (one consistent (theta, z) pair).

    ``log_joint`` is ``log p(y, z)`` with the Gaussian emissions integrated out (so a state pays
    its Bayesian Occam penalty) plus the complete-data log density of the durations, transitions
    and initial states under theta: the score by which the reference draw is chosen.
    """

    beta: Array
    transition: Array
    initial: Array
    duration: Array
    mean: Array
    cov: Array
    states: Array
    log_likelihood: Array
    log_joint: Array
    num_segments: Array
    ar: Array | None = None
    hyper: Array | None = None
    offset: Array | None = None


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


class GibbsState(NamedTuple):
    """Sampler state: parameters for the next sweep, the last draw and the PRNG key."""

    params: GibbsParams
    draw: GibbsDraw
    rng_key: Array


def _log_dirichlet(key: Array, alpha: Array) -> Array:
    """Log of a Dirichlet draw along the last axis, stable for tiny concentrations."""
    g = log_gamma_sample(key, alpha)
    return g - jax.nn.logsumexp(g, axis=-1, keepdims=True)


def _gamma(key: Array, shape: Array) -> Array:
    return jnp.exp(log_gamma_sample(key, shape))


def _hsmm_transition(log_rows: Array, geometric: bool) -> Array:
    """Log transition of the HSMM: rows without their diagonal, renormalised (L, L)."""
    eye = jnp.eye(log_rows.shape[0], dtype=bool)
    off = jnp.where(eye, -jnp.inf, log_rows)
    return off - jax.nn.logsumexp(off, axis=1, keepdims=True)


def emission_log_likelihoods(x: Array, mean: Array, cov: Array) -> Array:
    """Gaussian log densities of every frame under every state.

    Args:
        x: (N, T, F) observations.
        mean: (L, F) means.
        cov: (L, F, F) covariances (positive definite).

    Returns:
        (N, T, L) log densities.
    """
    f = x.shape[-1]
    chol = jnp.linalg.cholesky(cov)
    eye = jnp.broadcast_to(jnp.eye(f, dtype=x.dtype), cov.shape)
    inv = jax.scipy.linalg.solve_triangular(chol, eye, lower=True)  # (L, F, F): inv @ (x - mu) whitens
    z = jnp.einsum("ntf,lgf->ntlg", x, inv) - jnp.einsum("lf,lgf->lg", mean, inv)[None, None]
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=1, axis2=2)), axis=1)
    return -0.5 * (jnp.sum(z * z, axis=-1) + logdet[None, None] + f * math.log(2.0 * math.pi))


def lagged_regressors(x: Array, order: int) -> Array:
    """AR regressors ``[y_{t-1}; ...; y_{t-p}; 1]`` of every frame (zeros before the start).

    Args:
        x: (N, T, F) observations.
        order: p >= 1.

    Returns:
        (N, T, p F + 1) regressors; rows t < p are incomplete (the sampler conditions on them).
    """
    lags = [jnp.pad(x, ((0, 0), (lag, 0), (0, 0)))[:, : x.shape[1]] for lag in range(1, order + 1)]
    return jnp.concatenate([*lags, jnp.ones((*x.shape[:2], 1), x.dtype)], axis=-1)


def ar_prior_mean(num_features: int, order: int, dtype: jnp.dtype = jnp.float32) -> Array:
    """(F, pF + 1) prior mean M0 of the AR coefficients: identity on the first lag (random walk)."""
    p = order * num_features + 1
    return jnp.eye(num_features, p, dtype=dtype)


def ar_emission_log_likelihoods(x: Array, reg: Array, coef: Array, cov: Array, order: int) -> Array:
    """AR log densities ``log N(y_t; A_k x_t, Sigma_k)`` of every frame under every state.

    Args:
        x: (N, T, F) observations y.
        reg: (N, T, P) regressors (:func:`lagged_regressors`).
        coef: (L, F, P) coefficients A_k.
        cov: (L, F, F) innovation covariances (positive definite).
        order: p; frames t < p get log density 0 (conditioned on).

    Returns:
        (N, T, L) log densities.
    """
    f = x.shape[-1]
    chol = _linalg.cholesky(cov)
    eye = jnp.broadcast_to(jnp.eye(f, dtype=x.dtype), cov.shape)
    inv = _linalg.solve_triangular(chol, eye, lower=True)
    pred = jnp.einsum("ntp,lfp->ntlf", reg, coef)
    z = jnp.einsum("ntlf,lgf->ntlg", x[:, :, None, :] - pred, inv)
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=1, axis2=2)), axis=1)
    ll = -0.5 * (jnp.sum(z * z, axis=-1) + logdet[None, None] + f * math.log(2.0 * math.pi))
    return jnp.where((jnp.arange(x.shape[1]) >= order)[None, :, None], ll, 0.0)


def _pooled_fit(x: Array, reg: Array, mask: Array) -> Array:
    """(F, P) least-squares AR coefficients of all frames pooled (a reference point, any value is exact)."""
    w = mask[..., None]
    srr = jnp.einsum("ntp,ntq->pq", reg * w, reg)
    syr = jnp.einsum("ntf,ntp->fp", x * w, reg)
    scale = jnp.trace(srr) / srr.shape[0]
    sol = _linalg.solve(srr + 1e-6 * scale * jnp.eye(srr.shape[0], dtype=x.dtype), syr.T)
    return sol.T


def _segments_from_states(states: Array, length: Array) -> HSMMSample:
    """Run-length encoding of one label sequence (T,) into an :class:`HSMMSample`."""
    t_max = states.shape[0]
    pos = jnp.arange(t_max, dtype=jnp.int32)
    valid = pos < length
    prev = jnp.concatenate([jnp.full((1,), -2, states.dtype), states[:-1]])
    starts = valid & ((pos == 0) | (states != prev))
    idx = jnp.cumsum(starts.astype(jnp.int32)) - 1
    num = jnp.sum(starts.astype(jnp.int32))
    seg_idx = jnp.where(valid, idx, t_max)  # out of range -> dropped
    seg_state = jnp.full((t_max,), -1, jnp.int32).at[seg_idx].set(states.astype(jnp.int32), mode="drop")
    seg_len = jnp.zeros((t_max,), jnp.int32).at[seg_idx].add(1, mode="drop")
    seg_start = jnp.zeros((t_max,), jnp.int32).at[jnp.where(starts, idx, t_max)].set(pos, mode="drop")
    return HSMMSample(jnp.where(valid, states, -1).astype(jnp.int32), seg_state, seg_start, seg_len, num)


def _crt(key: Array, n: Array, c: Array) -> Array:
    """Chinese-restaurant table counts ``sum_{k<n} Bernoulli(c / (c + k))``, elementwise."""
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


def _iw_evidence(count: Array, nu0: float, psi_s: float, psi_n: Array) -> Array:
    """Inverse-Wishart part of a collapsed Gaussian marginal, shared by the NIW and MNIW priors.

    ``-nF/2 log pi + log Gamma_F(nu_n/2) - log Gamma_F(nu0/2) + nu0/2 log|psi_s I| - nu_n/2 log|Psi_n|``
    with ``nu_n = nu0 + n``; the prior-precision (kappa or K) term is the caller's.

    Args:
        count: (L,) frames per state.
        nu0: prior degrees of freedom.
        psi_s: prior scale, Psi0 = psi_s I.
        psi_n: (L, F, F) posterior scale matrices.

    Returns:
        (L,) log evidence terms.
    """
    f = psi_n.shape[-1]
    nu_n = nu0 + count
    logdet_n = 2.0 * jnp.sum(jnp.log(jnp.diagonal(_linalg.cholesky(psi_n), axis1=1, axis2=2)), axis=1)
    i = jnp.arange(f, dtype=psi_n.dtype)
    mvlgamma = lambda v: jnp.sum(gammaln(0.5 * (v[:, None] - i[None, :])), axis=1)  # noqa: E731
    return (
        -0.5 * count * f * math.log(math.pi)
        + mvlgamma(nu_n)
        - mvlgamma(jnp.full_like(nu_n, nu0))
        + 0.5 * nu0 * f * math.log(psi_s)
        - 0.5 * nu_n * logdet_n
    )


def _ig_evidence(count: Array, a0: float, b0: float, b_n: Array) -> Array:
    """Inverse-gamma part of a collapsed marginal per dimension (NIG / diagonal MNIW priors).

    Args:
        count: (L,) frames per state.
        a0, b0: prior shape and rate.
        b_n: (L, F) posterior rates.

    Returns:
        (L, F) ``a0 log b0 - a_n log b_n + log Gamma(a_n) - log Gamma(a0)``, ``a_n = a0 + n/2``.
    """
    a_n = a0 + 0.5 * count[:, None]
    return a0 * math.log(b0) - a_n * jnp.log(b_n) + gammaln(a_n) - gammaln(a0)


class HSMMGibbs(MCMCKernel):
    """Blocked Gibbs sampler of the weak-limit sticky HDP-HSMM for ``numpyro.infer.MCMC``.

    Args:
        x: (N, T, F) standardised observations, padded to a common T.
        lengths: (N,) valid samples per sequence.
        config: the model and sampler configuration.
        on_sweep: optional host function called after every sweep with the summed marginal
            log-likelihood (drives progress bars; ``jax.debug.callback``).

    ``init_params`` of ``MCMC.run`` may be initial labels, (N, T) ints (or (C, N, T) for C
    chains); without them the sampler starts from a prior draw of the parameters.
    """

    sample_field = "draw"

    def __init__(self, x: Array, lengths: Array, config: HSMMConfig, *, on_sweep: object = None) -> None:
        if config.coarsening == "auto":  # the rule of fit_arrays, on the sampler's own frames
            from bayeskino.hsmm.coarsening import resolve_coarsening

            xs, ls = np.asarray(x), np.asarray(lengths)
            config, _ = resolve_coarsening(config, [xs[i, : ls[i]] for i in range(xs.shape[0])])
        self.config = config
        self.on_sweep = on_sweep  # host callback after each sweep (progress bars), or None
        self.family: AbstractDuration = duration_family(config.duration)
        self.x = jnp.asarray(x)
        self.dtype = self.x.dtype
        self.lengths = jnp.asarray(lengths, jnp.int32)
        n, t, f = self.x.shape
        self.num_features = f
        mask = (jnp.arange(t)[None, :] < self.lengths[:, None]).astype(self.dtype)
        self.mask = mask
        # Coarsened (power) likelihood: every frame's emission density enters as p(x_t | theta)^zeta.
        self.zeta = float(config.coarsening)
        self.offsets = config.uses_offsets
        self.xx = jnp.einsum("ntf,ntg->ntfg", self.x, self.x).reshape(n, t, f * f)
        self.label_dtype = jnp.int8 if config.max_states < 127 else jnp.int16
        self.ar_order = int(config.ar_order)
        self.segmental = config.emission == "segmental"
        self.paired = config.ar_structure in ("paired", "located") and self.ar_order > 0
        self.located = config.ar_structure == "located" and self.ar_order > 0
        if self.paired:
            self.num_joints = ar_paired.check_paired(f)
            self.reg = ar_paired.paired_regressors(self.x, self.ar_order)  # (N, T, J, P)
            self.num_regressors = self.reg.shape[-1]
            self.mask_ar = mask * (jnp.arange(t) >= self.ar_order)[None, :].astype(self.dtype)
            self.m_ref = ar_paired.pooled_fit(self.x, self.reg, self.mask_ar)
            self.rr, self.yr, self.ryy = ar_paired.frame_stats(self.x, self.reg, self.m_ref)
            self.m0 = ar_paired.paired_prior_mean(f, self.ar_order, self.dtype) - self.m_ref
        elif self.ar_order > 0:
            self.reg = lagged_regressors(self.x, self.ar_order)  # (N, T, P)
            p = self.reg.shape[-1]
            self.num_regressors = p
            self.mask_ar = mask * (jnp.arange(t) >= self.ar_order)[None, :].astype(self.dtype)
            self.m_ref = _pooled_fit(self.x, self.reg, self.mask_ar)
            resid = self.x - jnp.einsum("ntp,fp->ntf", self.reg, self.m_ref)
            self.rr = jnp.einsum("ntp,ntq->ntpq", self.reg, self.reg).reshape(n, t, p * p)
            self.yr = jnp.einsum("ntf,ntp->ntfp", resid, self.reg).reshape(n, t, f * p)
            self.ryy = jnp.einsum("ntf,ntg->ntfg", resid, resid).reshape(n, t, f * f)
            self.m0 = ar_prior_mean(f, self.ar_order, self.dtype) - self.m_ref  # prior mean of B = A - M_ref
        elif self.segmental:
            p = segmental.SEGMENT_DEGREE + 1
            self.num_regressors = p
            self.y_tilde = segmental.quasi_differenced(self.x, segmental.SEGMENT_RHO) * mask[..., None]
            self.m_ref = jnp.zeros((f, p), self.dtype)  # B_k has prior mean 0 (the curve is the data's)
            self.m0 = jnp.zeros((f, p), self.dtype)
        else:
            self.num_regressors = 0
        self._init_jit = jax.jit(self._init_impl)

    # ----------------------------------------------------------------------------- numpyro API
    @property
    def model(self) -> None:
        """No numpyro model: the kernel samples its own parameterisation."""
        return None

    def postprocess_fn(self, model_args: tuple, model_kwargs: dict) -> object:
        """Identity: draws are already constrained."""
        return lambda x: x

    def init(
        self, rng_key: Array, num_warmup: int, init_params: Array | None, model_args: tuple, model_kwargs: dict
    ) -> GibbsState:
        """Start one chain from initial labels (``init_params``) or from a prior draw."""
        labels = None if init_params is None else jnp.asarray(init_params, jnp.int32)
        if jnp.shape(rng_key) != ():  # chain_method="vectorized": a batch of chains
            if labels is None:
                return jax.jit(jax.vmap(lambda k: self._init_impl(k, None)))(rng_key)
            return jax.jit(jax.vmap(self._init_impl))(rng_key, labels)
        return self._init_jit(rng_key, labels)

    def start_offsets(self, state: GibbsState, offset: Array, labels: Array) -> GibbsState:
        """Restart one chain's parameters from demonstration offsets (N, F) and labels (N, T).

        The emission parameters are redrawn given the labels with the frames less ``offset``; the
        rest of the sweep then refines the offsets (``config.demo_offsets``).
        """
        params = state.params._replace(offset=offset)
        segs = jax.vmap(_segments_from_states)(labels, self.lengths)
        key, k_upd = jax.random.split(state.rng_key)
        return GibbsState(self._update_params(k_upd, params, labels, segs), state.draw, key)

    def _init_impl(self, rng_key: Array, labels: Array | None) -> GibbsState:
        k_prior, k_upd, k_run = jax.random.split(rng_key, 3)
        params = self._prior_params(k_prior)
        if labels is not None:
            segs = jax.vmap(_segments_from_states)(labels, self.lengths)
            params = self._update_params(k_upd, params, labels, segs)
        draw = self._empty_draw(params)
        return GibbsState(params, draw, k_run)

    def sample(self, state: GibbsState, model_args: tuple, model_kwargs: dict) -> GibbsState:
        """One blocked Gibbs sweep (of every chain at once under ``chain_method="vectorized"``)."""
        if jnp.shape(state.rng_key) != ():
            return jax.vmap(self._sweep_impl)(state)
        return self._sweep_impl(state)

    # ----------------------------------------------------------------------------- pieces
    def emission_log_likelihoods(self, params: GibbsParams) -> Array:
        """(N, T, L) emission log densities of the kernel's data under ``params`` (Gaussian or AR).

        Segmental emissions have no per-frame densities: see :meth:`segment_log_likelihoods`.
        """
        if self.segmental:
            raise HSMMError(
                "emission='segmental' scores whole segments, not frames: use HSMMGibbs.segment_log_likelihoods."
            )
        if self.paired:
            var = jnp.diagonal(params.cov, axis1=1, axis2=2)
            if not self.located:
                return ar_paired.paired_ar_emission_log_likelihoods(self.x, self.reg, params.ar, var, self.ar_order)
            j = self.num_joints
            ll = ar_paired.paired_ar_emission_log_likelihoods(self.x, self.reg, params.ar, var, self.ar_order, first=j)
            loc = emission_log_likelihoods(self.x[..., :j], params.mean[:, :j], params.cov[:, :j, :j])
            return ll + jnp.where((jnp.arange(self.x.shape[1]) >= self.ar_order)[None, :, None], loc, 0.0)
        if self.ar_order > 0:
            return ar_emission_log_likelihoods(self.x, self.reg, params.ar, params.cov, self.ar_order)
        return emission_log_likelihoods(self._centred(params.offset), params.mean, params.cov)

    def _centred(self, offset: Array | None) -> Array:
        """(N, T, F) observations less their demonstration's offset (the data when offsets are off)."""
        if not self.offsets or offset is None:
            return self.x
        return (self.x - offset[:, None, :]) * self.mask[..., None]

    def segment_log_likelihoods(self, params: GibbsParams) -> Array:
        """(N, T, D, L) log-likelihoods of every segment ``[s, s + d)`` under every state (segmental emissions)."""
        return segmental.segment_log_likelihoods(
            self.y_tilde,
            params.ar,
            params.cov,
            self.lengths,
            segmental.SEGMENT_DEGREE,
            segmental.SEGMENT_RHO,
            self.config.max_duration,
        )

    def _prior_params(self, key: Array, hyper: Array | None = None) -> GibbsParams:
        """A draw of every parameter from the prior.

        ``hyper``: the concentrations (alpha, gamma, kappa) to draw under; default the config's values.
        """
        cfg, num, f, dt = self.config, self.config.max_states, self.num_features, self.dtype
        kb, kr, ki, kd, ke = jax.random.split(key, 5)
        hyper = jnp.asarray([cfg.alpha, cfg.gamma, cfg.kappa] if hyper is None else hyper, dt)
        alpha, gamma, kappa = hyper[0], hyper[1], hyper[2]
        log_beta = _log_dirichlet(kb, jnp.full((num,), 1.0, dt) * gamma / num)
        conc = alpha * jnp.exp(log_beta)[None, :] + kappa * jnp.eye(num, dtype=dt)
        log_rows = _log_dirichlet(kr, conc)
        log_initial = _log_dirichlet(ki, jnp.full((num,), cfg.init_concentration / num, dt))
        duration = self.family.sample_prior(kd, num, cfg, dt)
        if cfg.duration == "geometric":
            duration = jnp.exp(jnp.diagonal(log_rows))[:, None]
        zero_n = jnp.zeros((num,), dt)
        zero_stats = (zero_n, jnp.zeros((num, f), dt), jnp.zeros((num, f, f), dt))
        if self.paired:
            p, j = self.num_regressors, self.num_joints
            zj = jnp.zeros((num, j), dt)
            zr, zy = jnp.zeros((num, j, p, p), dt), jnp.zeros((num, f, p), dt)
            zero_stats += (zero_n, zr, zy, jnp.zeros((num, f), dt), zj, zj)
        elif self.ar_order > 0 or self.segmental:
            p = self.num_regressors
            zero_stats += (zero_n, jnp.zeros((num, p, p), dt), jnp.zeros((num, f, p), dt), jnp.zeros((num, f, f), dt))
        mean, cov, ar = self._sample_emissions(ke, *zero_stats)
        offset = jnp.zeros((self.x.shape[0], f), dt)
        return GibbsParams(log_beta, log_rows, log_initial, duration, mean, cov, ar, hyper, offset)

    def _empty_draw(self, params: GibbsParams) -> GibbsDraw:
        n, t, _ = self.x.shape
        geometric = self.config.duration == "geometric"
        return GibbsDraw(
            jnp.exp(params.log_beta),
            jnp.exp(_hsmm_transition(params.log_rows, geometric)),
            jnp.exp(params.log_initial),
            params.duration,
            params.mean,
            params.cov,
            jnp.zeros((n, t), self.label_dtype),
            jnp.zeros((n,), self.dtype),
            jnp.zeros((), self.dtype),
            jnp.zeros((n,), jnp.int32),
            params.ar,
            params.hyper,
            params.offset,
        )

    def _sample_emissions(self, key: Array, *stats: Array) -> tuple[Array, Array, Array]:
        """Conjugate posterior draws of every state's emission parameters, vectorised over states.

        Gaussian: NIW (NIG) draws of ``(mean, cov)``; AR: MNIW draws of ``(A, Sigma)`` with the
        frames' posterior mean as ``mean``. Returns ``(mean (L, F), cov (L, F, F), ar (L, F, P))``.
        """
        if self.paired:
            return self._sample_paired(key, *stats)
        if self.ar_order > 0 or self.segmental:
            return self._sample_ar(key, *stats)
        mean, cov = self._sample_niw(key, *stats)
        return mean, cov, jnp.zeros((*mean.shape, 0), self.dtype)

    def _inverse_wishart(self, key: Array, psi_n: Array, nu_n: Array) -> tuple[Array, Array]:
        """``Sigma ~ IW(nu_n, Psi_n)`` per state (Bartlett) and a square root X (Sigma = X X^T)."""
        num, f, dt = psi_n.shape[0], psi_n.shape[1], self.dtype
        u = jnp.linalg.cholesky(psi_n)
        # Bartlett: A lower triangular, A_ii^2 ~ chi2(nu - i), A_ij ~ N(0, 1) below the diagonal.
        k1, k2 = jax.random.split(key)
        dof = nu_n[:, None] - jnp.arange(f, dtype=dt)[None, :]
        diag = jnp.sqrt(2.0 * _gamma(k1, 0.5 * dof))
        low = jnp.tril(jax.random.normal(k2, (num, f, f), dt), -1)
        a = low + diag[:, :, None] * jnp.eye(f, dtype=dt)[None]
        # Sigma = X X^T with X = U A^{-T}  (Sigma^{-1} = U^{-T} A A^T U^{-1} ~ Wishart(nu, Psi^{-1})).
        xt = jax.scipy.linalg.solve_triangular(a, jnp.swapaxes(u, 1, 2), lower=True)
        xf = jnp.swapaxes(xt, 1, 2)
        cov = xf @ jnp.swapaxes(xf, 1, 2)
        return 0.5 * (cov + jnp.swapaxes(cov, 1, 2)), xf

    def _sample_niw(self, key: Array, count: Array, sx: Array, sxx: Array) -> tuple[Array, Array]:
        """NIW (or NIG) posterior draws of every state's mean and covariance, vectorised over states."""
        cfg, f, dt = self.config, self.num_features, self.dtype
        num = count.shape[0]
        k_cov, k_mean = jax.random.split(key)
        kappa_n = cfg.niw_kappa0 + count
        nu0 = f + cfg.niw_nu0_extra
        nu_n = nu0 + count
        m_n = sx / kappa_n[:, None]
        if cfg.emission != "diag":
            psi0 = cfg.niw_scale * (nu0 - f - 1.0 if nu0 - f - 1.0 > 0 else 1.0) * jnp.eye(f, dtype=dt)
            psi_n = psi0[None] + sxx - kappa_n[:, None, None] * m_n[:, :, None] * m_n[:, None, :]
            psi_n = 0.5 * (psi_n + jnp.swapaxes(psi_n, 1, 2))
            cov, xf = self._inverse_wishart(k_cov, psi_n, nu_n)
            z = jax.random.normal(k_mean, (num, f), dt)
            mean = m_n + jnp.einsum("lfg,lg->lf", xf, z) / jnp.sqrt(kappa_n)[:, None]
        else:
            psi0 = cfg.niw_scale * max(nu0 - 2.0, 1e-3)
            sxx_d = jnp.diagonal(sxx, axis1=1, axis2=2) if sxx.ndim == 3 else sxx
            b_n = 0.5 * (psi0 + sxx_d - kappa_n[:, None] * m_n**2)
            a_n = 0.5 * nu_n[:, None]
            var = b_n / _gamma(k_cov, jnp.broadcast_to(a_n, b_n.shape))
            z = jax.random.normal(k_mean, (num, f), dt)
            mean = m_n + jnp.sqrt(var / kappa_n[:, None]) * z
            cov = var[:, :, None] * jnp.eye(f, dtype=dt)[None]
        return mean, cov

    def _ar_noise_prior(self) -> tuple[float, float]:
        """(nu0, psi_s): IW(nu0, psi_s I) (full) or per-dimension IG(nu0 / 2, psi_s / 2) (diag)."""
        cfg, f = self.config, self.num_features
        nu0 = f + cfg.niw_nu0_extra
        if cfg.emission != "diag":
            return nu0, cfg.ar_noise_scale * (nu0 - f - 1.0 if nu0 - f - 1.0 > 0 else 1.0)
        return nu0, cfg.ar_noise_scale * max(nu0 - 2.0, 1e-3)

    def _paired_noise_prior(self) -> tuple[float, float]:
        """(a0, b0) of the per-dimension IG prior of the paired AR (the diagonal full AR's)."""
        nu0, psi_s = self._ar_noise_prior()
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

    def _sample_paired(
        self, key: Array, count: Array, sx: Array, sxx: Array, *ar_stats: Array
    ) -> tuple[Array, Array, Array]:
        """Per-joint AR draws (see :mod:`.ar_paired`): ``(mean (L, F), cov (L, F, F) diag, coef (L, F, P))``."""
        a0, b0 = self._paired_noise_prior()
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

    def _ar_posterior(self, n: Array, srr: Array, syr: Array, syy: Array) -> tuple[Array, Array, Array]:
        """MNIW posterior of every state's ``B = A - M_ref`` from its additive regression statistics.

        Args:
            n: (L,) frames; srr: (L, P, P) ``sum x x^T``; syr: (L, F, P) ``sum r x^T``; syy: (L, F, F)
                ``sum r r^T``, with ``r = y - M_ref x``.

        Returns:
            ``(chol_k (L, P, P), m_n (L, F, P), psi_n (L, F, F))``: Cholesky factor of K_n, posterior
            mean of B and scale of Sigma.
        """
        lam = self.config.ar_prior_precision
        p, f, dt = self.num_regressors, self.num_features, self.dtype
        k_n = lam * jnp.eye(p, dtype=dt)[None] + srr
        chol_k = _linalg.cholesky(0.5 * (k_n + jnp.swapaxes(k_n, 1, 2)))
        rhs = lam * jnp.swapaxes(self.m0, 0, 1)[None] + jnp.swapaxes(syr, 1, 2)  # (L, P, F): K0 M0^T + sum x r^T
        half = _linalg.solve_triangular(chol_k, rhs, lower=True)  # R^{-1} rhs, K_n = R R^T
        m_n = jnp.swapaxes(_linalg.solve_triangular(chol_k, half, lower=True, trans=1), 1, 2)
        _, psi_s = self._ar_noise_prior()
        prior = psi_s * jnp.eye(f, dtype=dt) + lam * self.m0 @ self.m0.T
        psi_n = prior[None] + syy - jnp.swapaxes(half, 1, 2) @ half  # M_n K_n M_n^T = half^T half
        return chol_k, m_n, 0.5 * (psi_n + jnp.swapaxes(psi_n, 1, 2))

    def _sample_ar(
        self, key: Array, count: Array, sx: Array, sxx: Array, *ar_stats: Array
    ) -> tuple[Array, Array, Array]:
        """MNIW draws ``Sigma ~ IW(nu_n, Psi_n)``, ``A = M_ref + M_n + Sigma^{1/2} Z K_n^{-1/2}`` per state."""
        cfg, f, p, dt = self.config, self.num_features, self.num_regressors, self.dtype
        n = ar_stats[0]
        num = n.shape[0]
        chol_k, m_n, psi_n = self._ar_posterior(*ar_stats)
        k_cov, k_a = jax.random.split(key)
        nu0, _ = self._ar_noise_prior()
        nu_n = nu0 + n
        if cfg.emission != "diag":
            cov, xf = self._inverse_wishart(k_cov, psi_n, nu_n)
        else:
            b_n = 0.5 * jnp.diagonal(psi_n, axis1=1, axis2=2)
            var = b_n / _gamma(k_cov, jnp.broadcast_to(0.5 * nu_n[:, None], b_n.shape))
            cov = var[:, :, None] * jnp.eye(f, dtype=dt)[None]
            xf = jnp.sqrt(var)[:, :, None] * jnp.eye(f, dtype=dt)[None]
        # K_n = R R^T: Z R^{-1} has row covariance K_n^{-1}.
        eye = jnp.broadcast_to(jnp.eye(p, dtype=dt), chol_k.shape)
        r_inv = _linalg.solve_triangular(chol_k, eye, lower=True)
        z = jax.random.normal(k_a, (num, f, p), dt)
        ar = self.m_ref[None] + m_n + xf @ z @ r_inv
        mean = sx / (cfg.niw_kappa0 + count)[:, None]
        return mean, cov, ar

    def _emission_stats(self, labels: Array, offset: Array | None = None) -> tuple[Array, ...]:
        """Additive per-state statistics given (N, T) labels, each with a leading (L,) axis.

        ``(count, sx, sxx)`` of all frames (less their demonstration ``offset`` (N, F) when the
        config has offsets); AR emissions append ``(n, srr, syr, syy)`` of the frames with a
        complete regressor (see :meth:`_ar_posterior`).
        """
        num, f = self.config.max_states, self.num_features
        onehot = jax.nn.one_hot(labels, num, dtype=self.dtype)
        w = onehot * (self.zeta * self.mask)[..., None]  # (N, T, L), zeta-weighted (coarsened) frames
        count = jnp.sum(w, axis=(0, 1))
        if self.offsets and offset is not None:
            xc = self._centred(offset)
            sx = jnp.einsum("ntl,ntf->lf", w, xc)
            sxx = jnp.einsum("ntl,ntf,ntg->lfg", w, xc, xc)
            return count, sx, sxx
        sx = jnp.einsum("ntl,ntf->lf", w, self.x)
        sxx = jnp.einsum("ntl,ntk->lk", w, self.xx).reshape(num, f, f)
        if self.segmental:
            reg = segmental.frame_regressors(
                labels, self.lengths, segmental.SEGMENT_DEGREE, segmental.SEGMENT_RHO
            ).astype(self.dtype)
            srr = jnp.einsum("ntl,ntp,ntq->lpq", w, reg, reg)
            syr = jnp.einsum("ntl,ntf,ntp->lfp", w, self.y_tilde, reg)
            syy = jnp.einsum("ntl,ntf,ntg->lfg", w, self.y_tilde, self.y_tilde)
            return SegmentalStats(count, sx, sxx, count, srr, syr, syy)
        if self.ar_order == 0:
            return count, sx, sxx
        wa = onehot * (self.zeta * self.mask_ar)[..., None]
        if self.paired:
            return count, sx, sxx, *ar_paired.paired_stats(wa, self.rr, self.yr, self.ryy, self.x, self.num_joints)
        p = self.num_regressors
        srr = jnp.einsum("ntl,ntk->lk", wa, self.rr).reshape(num, p, p)
        syr = jnp.einsum("ntl,ntk->lk", wa, self.yr).reshape(num, f, p)
        syy = jnp.einsum("ntl,ntk->lk", wa, self.ryy).reshape(num, f, f)
        return count, sx, sxx, jnp.sum(wa, axis=(0, 1)), srr, syr, syy

    def _update_params(
        self, key: Array, params: GibbsParams, labels: Array, segs: HSMMSample, stats: tuple | None = None
    ) -> GibbsParams:
        """Conjugate (and MH-corrected) updates of every parameter given the segmentation."""
        cfg, num, dt = self.config, self.config.max_states, self.dtype
        geometric = cfg.duration == "geometric"
        k_em, k_imp, k_dur, k_aux, k_crt, k_ovr, k_beta, k_rows, k_mh, k_init = jax.random.split(key, 10)
        k_hyp = jax.random.fold_in(k_crt, 1)
        stats = self._emission_stats(labels, params.offset) if stats is None else stats
        mean, cov, ar = self._sample_emissions(k_em, *stats)
        offset = params.offset
        if self.offsets:
            offset = offsets.sample_offsets(
                jax.random.fold_in(k_em, 7), self.x, self.zeta * self.mask, labels, mean, cov, cfg.offset_scale
            )

        t_max = labels.shape[1]
        pos = jnp.arange(t_max)[None, :]
        seg_valid = pos < segs.num_segments[:, None]  # (N, T) over segment slots
        is_last = pos == (segs.num_segments[:, None] - 1)
        s_state = jnp.maximum(segs.seg_state, 0)
        onehot = jax.nn.one_hot(s_state, num, dtype=dt) * seg_valid[..., None]  # (N, S, L)

        # Transition counts between consecutive segments and the initial states.
        nxt_state = jnp.concatenate([s_state[:, 1:], jnp.zeros_like(s_state[:, :1])], axis=1)
        has_next = seg_valid & ~is_last
        counts = jnp.einsum("nsl,nsm->lm", onehot * has_next[..., None], jax.nn.one_hot(nxt_state, num, dtype=dt))
        init_counts = jnp.sum(jax.nn.one_hot(s_state[:, 0], num, dtype=dt), axis=0)

        if geometric:
            duration = params.duration
            self_counts = jnp.einsum("nsl,ns->l", onehot, (segs.seg_length - 1).astype(dt))
        else:
            duration = self._update_durations(k_imp, k_dur, k_mh, params.duration, segs, onehot, is_last, seg_valid)
            # Self-transitions rejected before each observed exit: z_i ~ NegBin(n_exit_i, 1 - pi_ii).
            n_exit = jnp.sum(counts, axis=1)
            p_self = jnp.exp(jnp.diagonal(params.log_rows))
            odds = jnp.minimum(p_self / jnp.maximum(1.0 - p_self, 1e-30), 1e6)
            k1, k2 = jax.random.split(k_aux)
            lam = _gamma(k1, jnp.maximum(n_exit, 1e-6)) * odds
            self_counts = jnp.where(n_exit > 0, jax.random.poisson(k2, lam).astype(dt), 0.0)

        full_counts = counts + jnp.diag(self_counts)
        # Table counts, the concentrations (when resampled) and the global weights.
        alpha, gamma, kappa = params.hyper[0], params.hyper[1], params.hyper[2]
        beta = jnp.exp(params.log_beta)
        conc = alpha * beta[None, :] + kappa * jnp.eye(num, dtype=dt)
        m = _crt(k_crt, full_counts.astype(jnp.int32), conc)
        alpha, gamma, kappa, m = self._update_concentrations(k_hyp, alpha, gamma, kappa, beta, m, full_counts, k_ovr)
        log_beta = _log_dirichlet(k_beta, gamma / num + jnp.sum(m, axis=0))
        beta = jnp.exp(log_beta)
        conc = alpha * beta[None, :] + kappa * jnp.eye(num, dtype=dt)
        log_rows = _log_dirichlet(k_rows, conc + full_counts)
        if geometric:
            log_rows, duration = self._geometric_mh(k_mh, params.log_rows, log_rows, segs, onehot, is_last)
        log_initial = _log_dirichlet(k_init, cfg.init_concentration / num + init_counts)
        hyper = jnp.stack([alpha, gamma, kappa]).astype(dt)
        return GibbsParams(log_beta, log_rows, log_initial, duration, mean, cov, ar, hyper, offset)

    def _update_concentrations(
        self,
        key: Array,
        alpha: Array,
        gamma: Array,
        kappa: Array,
        beta: Array,
        m: Array,
        full_counts: Array,
        k_ovr: Array,
    ) -> tuple[Array, Array, Array, Array]:
        """Sticky override of the table counts and the concentrations under their hyperpriors.

        Returns ``(alpha, gamma, kappa, m_bar)``, ``m_bar`` the table counts after the override
        (what ``beta`` sees). Concentrations without a hyperprior in the config stay as they are.
        """
        cfg = self.config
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
                both = concentrations.sample_alpha(k_a, both, row_counts, total, *cfg.alpha_prior)
            if cfg.kappa_prior is not None:
                rho = concentrations.sample_rho(k_r, jnp.sum(w), total, *cfg.kappa_prior)
            alpha, kappa = (1.0 - rho) * both, rho * both
        elif cfg.alpha_prior is not None:
            alpha = concentrations.sample_alpha(k_a, alpha, row_counts, total, *cfg.alpha_prior)
        if cfg.gamma_prior is not None:
            gamma = concentrations.sample_gamma(k_g, gamma, jnp.sum(m, axis=0), *cfg.gamma_prior)
        return alpha, gamma, kappa, m

    def _geometric_mh(
        self, key: Array, old_rows: Array, new_rows: Array, segs: HSMMSample, onehot: Array, is_last: Array
    ) -> tuple[Array, Array]:
        """Accept each proposed row with the truncation correction of the geometric durations."""
        d_max, dt = self.config.max_duration, self.dtype
        complete = (~is_last) if self.config.censored else jnp.ones_like(is_last)
        n_complete = jnp.einsum("nsl,ns->l", onehot, complete.astype(dt))
        censored_len = jnp.where(is_last, segs.seg_length, 0).astype(dt)

        def corr(log_rows: Array) -> Array:
            log_p = jnp.diagonal(log_rows)
            log_z = jnp.log(-jnp.expm1(d_max * log_p))  # log(1 - p^D)
            out = -n_complete * log_z
            if self.config.censored:
                # Censored segment: survival (p^(d-1) - p^D) / Z against p^(d-1) in the proposal.
                rest = jnp.maximum(d_max - censored_len + 1.0, 1.0)  # (N, S)
                tail = jnp.log(-jnp.expm1(rest[..., None] * log_p[None, None]))  # (N, S, L)
                out = out + jnp.einsum("nsl,nsl->l", onehot * is_last[..., None], tail - log_z[None, None])
            return out

        log_acc = corr(new_rows) - corr(old_rows)
        accept = jnp.log(jax.random.uniform(key, log_acc.shape, dt)) < log_acc
        rows = jnp.where(accept[:, None], new_rows, old_rows)
        return rows, jnp.exp(jnp.diagonal(rows))[:, None]

    def _update_durations(
        self,
        k_imp: Array,
        k_dur: Array,
        k_mh: Array,
        duration: Array,
        segs: HSMMSample,
        onehot: Array,
        is_last: Array,
        seg_valid: Array,
    ) -> Array:
        cfg, dt, d_max = self.config, self.dtype, self.config.max_duration
        log_pmf, _, log_norm = duration_tables(self.family, duration, d_max)
        lengths = segs.seg_length
        if cfg.censored:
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
        k1, k2, k3 = jax.random.split(k_dur, 3)
        if cfg.duration == "poisson":
            a = cfg.duration_shape + s_i
            b = cfg.duration_rate + n_i
            prop = (_gamma(k1, a) / b)[:, None]
            prop = jnp.maximum(prop, jnp.asarray(1e-6, dt))
            _, _, log_norm_new = duration_tables(self.family, prop, d_max)
            log_acc = n_i * (log_norm - log_norm_new)
            accept = jnp.log(jax.random.uniform(k_mh, n_i.shape, dt)) < log_acc
            return jnp.where(accept[:, None], prop, duration)
        # Negative binomial: r exactly on its grid given p, then p by MH-corrected Beta proposal.
        r_grid = jnp.arange(1, cfg.nb_r_max + 1, dtype=dt)  # (R,)
        p = duration[:, 1]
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
        log_z_grid = jax.nn.logsumexp(self.family.log_pmf(grid_params, dgrid), axis=1).reshape(p.shape[0], -1)
        loglik_r = (
            sum_lg
            - n_i[:, None] * gammaln(r_grid)[None, :]
            + n_i[:, None] * r_grid[None, :] * jnp.log1p(-p)[:, None]
            - n_i[:, None] * log_z_grid
        )
        r_idx = jax.random.categorical(k2, loglik_r, axis=-1)
        r = r_grid[r_idx]
        g = log_gamma_sample(k3, jnp.stack([cfg.nb_prob_a + s_i, cfg.nb_prob_b + n_i * r]))
        prop_p = jax.nn.sigmoid(g[0] - g[1])  # Beta(a, b) = Ga / (Ga + Gb)
        prop_p = jnp.clip(prop_p, 1e-6, 1.0 - 1e-6)
        _, _, log_norm_old = duration_tables(self.family, jnp.stack([r, p], axis=1), d_max)
        _, _, log_norm_new = duration_tables(self.family, jnp.stack([r, prop_p], axis=1), d_max)
        log_acc = n_i * (log_norm_old - log_norm_new)
        accept = jnp.log(jax.random.uniform(k_mh, n_i.shape, dt)) < log_acc
        return jnp.stack([r, jnp.where(accept, prop_p, p)], axis=1)

    def _collapsed_emission(self, count: Array, sx: Array, sxx: Array, *ar_stats: Array) -> Array:
        """(L,) log marginal likelihood of each state's frames with its emission prior integrated out.

        ``stats`` as returned by :meth:`_emission_stats` (additive: merged states sum them).
        """
        if self.paired:
            a0, b0 = self._paired_noise_prior()
            if not self.located:
                return ar_paired.paired_collapsed(*ar_stats[:4], self.m0, self.config.ar_prior_precision, a0, b0)
            j = self.num_joints
            ar = ar_paired.paired_collapsed(*ar_stats[:4], self.m0, self.config.ar_prior_precision, a0, b0, first=j)
            return ar + ar_paired.location_collapsed(*self._location_stats(ar_stats), *self._location_prior())
        if self.ar_order > 0 or self.segmental:
            return self._collapsed_ar(*ar_stats)
        return self._collapsed_niw(count, sx, sxx)

    def _collapsed_ar(self, n: Array, srr: Array, syr: Array, syy: Array) -> Array:
        """(L,) log marginal likelihood ``p(Y_k | X_k)`` of each state's AR frames under the MNIW prior.

        ``-nF/2 log pi + F/2 (log|K0| - log|K_n|) + nu0/2 log|Psi0| - nu_n/2 log|Psi_n| +
        log Gamma_F(nu_n/2) - log Gamma_F(nu0/2)`` (full); a product of NIG regressions (diag).
        """
        cfg, f, p = self.config, self.num_features, self.num_regressors
        chol_k, _, psi_n = self._ar_posterior(n, srr, syr, syy)
        nu0, psi_s = self._ar_noise_prior()
        logdet_k = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol_k, axis1=1, axis2=2)), axis=1)
        half_k = 0.5 * (p * math.log(cfg.ar_prior_precision) - logdet_k)
        if cfg.emission != "diag":
            return _iw_evidence(n, nu0, psi_s, psi_n) + f * half_k
        b_n = 0.5 * jnp.diagonal(psi_n, axis1=1, axis2=2)
        per_dim = half_k[:, None] + _ig_evidence(n, 0.5 * nu0, 0.5 * psi_s, b_n)
        return -0.5 * n * f * math.log(2.0 * math.pi) + jnp.sum(per_dim, axis=1)

    def _collapsed_niw(self, count: Array, sx: Array, sxx: Array) -> Array:
        """(L,) log marginal likelihood of each state's frames with its NIW (NIG) prior integrated out."""
        cfg, f, dt = self.config, self.num_features, self.dtype
        kappa_n = cfg.niw_kappa0 + count
        nu0 = f + cfg.niw_nu0_extra
        m_n = sx / kappa_n[:, None]
        half_log_kappa = 0.5 * f * (jnp.log(cfg.niw_kappa0) - jnp.log(kappa_n))
        if cfg.emission != "diag":
            psi_s = cfg.niw_scale * (nu0 - f - 1.0 if nu0 - f - 1.0 > 0 else 1.0)
            psi0 = psi_s * jnp.eye(f, dtype=dt)
            psi_n = psi0[None] + sxx - kappa_n[:, None, None] * m_n[:, :, None] * m_n[:, None, :]
            psi_n = 0.5 * (psi_n + jnp.swapaxes(psi_n, 1, 2))
            return _iw_evidence(count, nu0, psi_s, psi_n) + half_log_kappa
        psi0 = cfg.niw_scale * max(nu0 - 2.0, 1e-3)
        sxx_d = jnp.diagonal(sxx, axis1=1, axis2=2)
        b_n = 0.5 * (psi0 + sxx_d - kappa_n[:, None] * m_n**2)
        per_dim = _ig_evidence(count, 0.5 * nu0, 0.5 * psi0, b_n)
        return -0.5 * count * f * math.log(2.0 * math.pi) + half_log_kappa + jnp.sum(per_dim, axis=1)

    def _log_joint(self, params: GibbsParams, log_tr: Array, tables: tuple, stats: tuple, smp: HSMMSample) -> Array:
        """Reference score of one draw.

        ``log p(y, z)`` with the emissions integrated out, plus the complete-data log density of
        durations, transitions and initial states under ``params``.
        """
        cfg = self.config
        log_pmf, log_surv, _ = tables
        lp_emis = jnp.sum(self._collapsed_emission(*stats))
        t_max = smp.states.shape[1]
        pos = jnp.arange(t_max)[None, :]
        valid = pos < smp.num_segments[:, None]
        last = pos == smp.num_segments[:, None] - 1
        st = jnp.maximum(smp.seg_state, 0)
        dlen = jnp.maximum(smp.seg_length - 1, 0)
        dur_tab = log_pmf[st, dlen]
        if cfg.censored:
            dur_tab = jnp.where(last, log_surv[st, dlen], dur_tab)
        lp_dur = jnp.sum(jnp.where(valid, dur_tab, 0.0))
        nxt = jnp.concatenate([st[:, 1:], st[:, :1]], axis=1)
        lp_tr = jnp.sum(jnp.where(valid & ~last, log_tr[st, nxt], 0.0))
        lp_init = jnp.sum(params.log_initial[st[:, 0]])
        lp_off = offsets.offset_log_prior(params.offset, cfg.offset_scale) if self.offsets else 0.0
        return lp_emis + lp_dur + lp_tr + lp_init + lp_off

    def _sweep_impl(self, state: GibbsState) -> GibbsState:
        cfg = self.config
        params = state.params
        key, k_ffbs, k_upd = jax.random.split(state.rng_key, 3)
        geometric = cfg.duration == "geometric"
        log_tr = _hsmm_transition(params.log_rows, geometric)
        tables = duration_tables(self.family, params.duration, cfg.max_duration)
        if self.segmental:
            smp, loglik = segmental.segment_sample(
                k_ffbs,
                params.log_initial,
                log_tr,
                tables[0],
                tables[1],
                self.zeta * self.segment_log_likelihoods(params),
                self.lengths,
                censored=cfg.censored,
            )
        else:
            smp, loglik = hsmm_sample(
                k_ffbs,
                params.log_initial,
                log_tr,
                tables[0],
                tables[1],
                self.zeta * self.emission_log_likelihoods(params),
                length=self.lengths,
                censored=cfg.censored,
            )
        labels = jnp.maximum(smp.states, 0)
        stats = self._emission_stats(labels, params.offset)
        log_joint = self._log_joint(params, log_tr, tables, stats, smp)
        draw = GibbsDraw(
            jnp.exp(params.log_beta),
            jnp.exp(log_tr),
            jnp.exp(params.log_initial),
            params.duration,
            params.mean,
            params.cov,
            smp.states.astype(self.label_dtype),
            loglik,
            log_joint,
            smp.num_segments,
            params.ar,
            params.hyper,
            params.offset,
        )
        new_params = self._update_params(k_upd, params, labels, smp, stats)
        if self.on_sweep is not None:
            jax.debug.callback(self.on_sweep, loglik.sum())
        return GibbsState(new_params, draw, key)
