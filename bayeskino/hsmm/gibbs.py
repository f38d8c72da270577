"""Weak-limit blocked Gibbs sampler of the sticky HDP-HSMM, as a numpyro ``MCMCKernel``.

One sweep (all jitted, float32 unless x64 is enabled):

1. one segmentation per sequence by forward-filter backward-sample (:mod:`.messages`) on the
   emission family's per-frame log densities, (N, T, L) (or, for segmental emissions, on whole-
   segment log-likelihoods);
2. conjugate updates given the segmentation, each owned by the module of its part of the model:

   * the emission parameters by the emission family (:mod:`.emissions`: Normal-inverse-Wishart
     or NIG Gaussians, MNIW autoregressions, per-joint ARs, segmental regressions), from their
     ζ-weighted sufficient statistics;
   * the demonstration offsets (:mod:`.offsets`, when the config has them);
   * the durations by the duration family (:mod:`.durations`: the censored last segment's full
     duration imputed, then Gamma-Poisson or grid-r / Beta-p NegBin with MH truncation
     corrections), which also gives the self-transition counts the rows see (auxiliary
     ``z_i ~ NegBin(n_i, 1 - pi_ii)`` for the HSMM; the segments' own for geometric durations,
     the sticky HDP-HMM, whose rows then get an MH truncation correction);
   * the table counts ``m_ij ~ CRT(n_ij, alpha beta_j + kappa [i=j])`` with the sticky override
     and the concentrations under their hyperpriors (:mod:`.concentrations`), giving
     ``beta ~ Dir(gamma / L + m_.j)``; the rows and the initial distribution are Dirichlet.

The kernel itself only wires these together, so it does not know emission or duration family
names: a new family is one new module plus its registration.

The kernel's collected sample (``sample_field = "draw"``) is a :class:`GibbsDraw`: the parameters
*used* for the segmentation of the same sweep, so every draw is a consistent (theta, z) pair.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from numpyro.infer.mcmc import MCMCKernel

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import HSMMError
from bayeskino.hsmm import concentrations, offsets
from bayeskino.hsmm._random import log_dirichlet
from bayeskino.hsmm.durations import AbstractDuration, duration_family, duration_tables
from bayeskino.hsmm.emissions import AbstractEmission, emission_model
from bayeskino.hsmm.messages import HSMMSample

__all__ = [
    "GibbsDraw",
    "GibbsParams",
    "GibbsState",
    "HSMMGibbs",
]

Array = jax.Array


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


class GibbsState(NamedTuple):
    """Sampler state: parameters for the next sweep, the last draw and the PRNG key."""

    params: GibbsParams
    draw: GibbsDraw
    rng_key: Array


def _hsmm_transition(log_rows: Array) -> Array:
    """Log transition of the HSMM: rows without their diagonal, renormalised (L, L)."""
    eye = jnp.eye(log_rows.shape[0], dtype=bool)
    off = jnp.where(eye, -jnp.inf, log_rows)
    return off - jax.nn.logsumexp(off, axis=1, keepdims=True)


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

    Attributes:
        emission: the emission family (:func:`bayeskino.hsmm.emissions.emission_model`).
        family: the duration family (:func:`bayeskino.hsmm.durations.duration_family`).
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
        self.num_features = self.x.shape[-1]
        # Coarsened (power) likelihood: every frame's emission density enters as p(x_t | theta)^zeta.
        self.zeta = float(config.coarsening)
        self.offsets = config.uses_offsets
        self.label_dtype = jnp.int8 if config.max_states < 127 else jnp.int16
        self.emission: AbstractEmission = emission_model(
            self.x, self.lengths, config, zeta=self.zeta, offsets=self.offsets
        )
        self.mask = self.emission.mask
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

    def start_state(self, rng_key: Array) -> GibbsState:
        """One chain's state before its first update given starting labels.

        The transition, initial-state, duration and concentration parameters are prior draws (the
        update given labels reads them); the emission parameters are placeholders (zero means and
        coefficients, identity covariances), which that update draws from their conditional. Leaving
        out the emission prior's draws keeps its compile (about 10 s) out of every fit.
        """
        k_prior, k_run = jax.random.split(rng_key)
        params = self._prior_params(k_prior, emissions=False)
        return GibbsState(params, self._empty_draw(params), k_run)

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
        """(N, T, L) emission log densities of the kernel's data under ``params`` (the emission family's).

        Segmental emissions have no per-frame densities: see :meth:`segment_log_likelihoods`.
        """
        return self.emission.log_likelihoods(params)

    def segment_log_likelihoods(self, params: GibbsParams) -> Array:
        """(N, T, D, L) log-likelihoods of every segment ``[s, s + d)`` under every state (segmental emissions)."""
        seg = getattr(self.emission, "segment_log_likelihoods", None)
        if seg is None:
            raise HSMMError(
                f"the {self.emission.name} emissions score frames, not segments: use "
                "HSMMGibbs.emission_log_likelihoods."
            )
        return seg(params)

    def _prior_params(self, key: Array, hyper: Array | None = None, *, emissions: bool = True) -> GibbsParams:
        """A draw of every parameter from the prior.

        ``hyper``: the concentrations (alpha, gamma, kappa) to draw under; default the config's values.
        ``emissions=False``: placeholders instead of emission draws (see :meth:`start_state`).
        """
        cfg, num, f, dt = self.config, self.config.max_states, self.num_features, self.dtype
        kb, kr, ki, kd, ke = jax.random.split(key, 5)
        hyper = jnp.asarray([cfg.alpha, cfg.gamma, cfg.kappa] if hyper is None else hyper, dt)
        alpha, gamma, kappa = hyper[0], hyper[1], hyper[2]
        log_beta = log_dirichlet(kb, jnp.full((num,), 1.0, dt) * gamma / num)
        conc = alpha * jnp.exp(log_beta)[None, :] + kappa * jnp.eye(num, dtype=dt)
        log_rows = log_dirichlet(kr, conc)
        log_initial = log_dirichlet(ki, jnp.full((num,), cfg.init_concentration / num, dt))
        duration = self.family.sample_prior(kd, num, cfg, dt)
        duration = self.family.tie_to_rows(duration, log_rows)
        if emissions:
            mean, cov, ar = self._sample_emissions(ke, *self.emission.zero_stats())
        else:
            shapes = jax.eval_shape(self._sample_emissions, ke, *self.emission.zero_stats())
            mean, cov, ar = (jnp.zeros(a.shape, a.dtype) for a in shapes)
            cov = cov + jnp.eye(cov.shape[-1], dtype=cov.dtype)
        offset = jnp.zeros((self.x.shape[0], f), dt)
        return GibbsParams(log_beta, log_rows, log_initial, duration, mean, cov, ar, hyper, offset)

    def _empty_draw(self, params: GibbsParams) -> GibbsDraw:
        n, t, _ = self.x.shape
        return GibbsDraw(
            jnp.exp(params.log_beta),
            jnp.exp(_hsmm_transition(params.log_rows)),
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
        """Conjugate posterior draws ``(mean (L, F), cov (L, F, F), ar (L, F, P))`` of the emission family."""
        return self.emission.sample(key, *stats)

    def _emission_stats(self, labels: Array, offset: Array | None = None) -> tuple[Array, ...]:
        """Per-state statistics of (N, T) labels (the emission family's, each with a leading (L,) axis).

        ``(count, sx, sxx)`` of all frames (less their demonstration ``offset`` (N, F) when the
        config has offsets), then the family's own (see :mod:`bayeskino.hsmm.emissions`).
        """
        return self.emission.stats(labels, offset)

    def _collapsed_emission(self, count: Array, sx: Array, sxx: Array, *ar_stats: Array) -> Array:
        """(L,) log marginal likelihood of each state's frames with its emission prior integrated out.

        ``stats`` as returned by :meth:`_emission_stats` (additive: merged states sum them).
        """
        return self.emission.collapsed(count, sx, sxx, *ar_stats)

    def _update_params(
        self, key: Array, params: GibbsParams, labels: Array, segs: HSMMSample, stats: tuple | None = None
    ) -> GibbsParams:
        """Conjugate (and MH-corrected) updates of every parameter given the segmentation."""
        cfg, num, dt = self.config, self.config.max_states, self.dtype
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

        keys = (k_imp, k_dur, k_mh)
        duration = self.family.gibbs_update(keys, params.duration, segs, onehot, is_last, seg_valid, cfg)
        self_counts = self.family.self_transition_counts(k_aux, params.log_rows, counts, segs, onehot)

        full_counts = counts + jnp.diag(self_counts)
        # Table counts, the concentrations (when resampled) and the global weights.
        alpha, gamma, kappa = params.hyper[0], params.hyper[1], params.hyper[2]
        beta = jnp.exp(params.log_beta)
        conc = alpha * beta[None, :] + kappa * jnp.eye(num, dtype=dt)
        m = concentrations.crt(k_crt, full_counts.astype(jnp.int32), conc)
        alpha, gamma, kappa, m = concentrations.update_concentrations(
            k_hyp, alpha, gamma, kappa, beta, m, full_counts, k_ovr, cfg
        )
        log_beta = log_dirichlet(k_beta, gamma / num + jnp.sum(m, axis=0))
        beta = jnp.exp(log_beta)
        conc = alpha * beta[None, :] + kappa * jnp.eye(num, dtype=dt)
        log_rows = log_dirichlet(k_rows, conc + full_counts)
        log_rows, duration = self.family.correct_rows(
            k_mh, params.log_rows, log_rows, duration, segs, onehot, is_last, cfg
        )
        log_initial = log_dirichlet(k_init, cfg.init_concentration / num + init_counts)
        hyper = jnp.stack([alpha, gamma, kappa]).astype(dt)
        return GibbsParams(log_beta, log_rows, log_initial, duration, mean, cov, ar, hyper, offset)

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

    def _sweep_impl(self, state: GibbsState, given: Array | None = None, use_given: Array | bool = False) -> GibbsState:
        """One sweep: a segmentation drawn by FFBS, then every parameter given it.

        ``given``: (N, T) labels to use instead of the FFBS draw where ``use_given`` (a traced
        bool) holds, so that one compiled sweep also starts chains and applies the split-merge
        moves' labellings (the draw of such a sweep has zero log-likelihoods; it is a warm-up sweep).
        """
        cfg = self.config
        params = state.params
        key, k_ffbs, k_upd = jax.random.split(state.rng_key, 3)
        log_tr = _hsmm_transition(params.log_rows)
        tables = duration_tables(self.family, params.duration, cfg.max_duration)

        def ffbs(_: None) -> tuple[HSMMSample, Array]:
            return self.emission.sample_segmentation(
                k_ffbs, params, params.log_initial, log_tr, tables[0], tables[1], censored=cfg.censored
            )

        if given is None:
            smp, loglik = ffbs(None)
        else:
            shapes = jax.eval_shape(ffbs, None)

            def from_given(_: None) -> tuple[HSMMSample, Array]:
                smp = jax.vmap(_segments_from_states)(given, self.lengths)
                return jax.tree.map(lambda a, s: a.astype(s.dtype), smp, shapes[0]), jnp.zeros(
                    shapes[1].shape, shapes[1].dtype
                )

            smp, loglik = jax.lax.cond(use_given, from_given, ffbs, None)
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
