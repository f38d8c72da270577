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

The kernel's state holds, as ``draw``, a :class:`GibbsDraw`: the parameters *used* for the
segmentation of the same sweep, so every draw is a consistent (theta, z) pair. ``numpyro.infer.MCMC``
collects its label-invariant summary (``postprocess_fn``) as the samples and every field as the
extra field ``"draw.<name>"``; the warm-up split-merge moves are scheduled from the state's
iteration counter (see :class:`HSMMGibbs`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import io_callback
from numpyro.infer.mcmc import MCMCKernel

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import HSMMError
from bayeskino.hsmm import boundaries, concentrations, offsets
from bayeskino.hsmm._random import log_dirichlet
from bayeskino.hsmm.durations import AbstractDuration, duration_family, duration_tables
from bayeskino.hsmm.emissions import AbstractEmission, emission_model
from bayeskino.hsmm.messages import HSMMSample

__all__ = [
    "DRAW_FIELDS",
    "MOVE_EVERY",
    "MOVE_FRACTION",
    "GibbsDraw",
    "GibbsParams",
    "GibbsState",
    "HSMMGibbs",
    "last_move_sweep",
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
        boundary: () concentration ``b`` of the boundary prior (:mod:`.boundaries`; resampled when
            the config gives ``boundary_hyperprior``; 1 and unused without a boundary prior).
        offset_var: () variance ``s^2`` of the offsets' prior (resampled when the config gives
            ``offset_scale_prior``; else ``offset_scale ** 2``).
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
    boundary: Array | None = None
    offset_var: Array | None = None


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
    boundary: Array | None = None
    offset_var: Array | None = None


class GibbsState(NamedTuple):
    """Sampler state: parameters for the next sweep, the last draw, the PRNG key and the warm-up bookkeeping.

    Attributes:
        params: the parameters the next sweep segments under.
        draw: the last sweep's :class:`GibbsDraw`.
        rng_key: the chain's PRNG key.
        iteration: () int32, sweeps done by :meth:`HSMMGibbs.sample` (compared with the warm-up
            length that ``MCMC`` hands to :meth:`HSMMGibbs.init` to schedule the split-merge moves).
        labels: (N, T) int32 labels the next sweep takes instead of its FFBS draw when
            ``use_labels`` holds (the starting labels, then each split-merge move's result).
        use_labels: () bool, see ``labels``.
        moves: (3,) int32 split-merge moves accepted so far (merges, splits, transfers).

    The last four are ``None`` in a bare state (e.g. ``GibbsState(params, draw, key)``);
    :meth:`HSMMGibbs.sample` fills them in. Under ``chain_method="vectorized"`` every field has a
    leading chain axis.
    """

    params: GibbsParams
    draw: GibbsDraw
    rng_key: Array
    iteration: Array | None = None
    labels: Array | None = None
    use_labels: Array | None = None
    moves: Array | None = None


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


#: Sweeps between two split-merge moves of the warm-up (the blocks of the former driver).
MOVE_EVERY = 10
#: The moves run at sweeps ``MOVE_EVERY, 2 MOVE_EVERY, ...`` up to this fraction of the warm-up.
MOVE_FRACTION = 0.7
#: Names of the draw's fields as numpyro extra fields (``MCMC.get_extra_fields()`` keys).
DRAW_FIELDS = tuple(f"draw.{name}" for name in GibbsDraw._fields)


def last_move_sweep(num_warmup: int) -> int:
    """Largest sweep index before which a split-merge move runs (0: none) for ``num_warmup`` sweeps.

    Moves run before sweeps ``i = MOVE_EVERY, 2 MOVE_EVERY, ...`` with ``i <= MOVE_FRACTION * num_warmup``.
    """
    ends = [i for i in range(MOVE_EVERY, num_warmup + 1, MOVE_EVERY) if i <= MOVE_FRACTION * num_warmup]
    return ends[-1] if ends else 0


class HSMMGibbs(MCMCKernel):
    """Blocked Gibbs sampler of the weak-limit sticky HDP-HSMM for ``numpyro.infer.MCMC``.

    ``MCMC(HSMMGibbs(x, lengths, config), num_warmup=W, num_samples=S, num_chains=C)`` is how
    :func:`bayeskino.hsmm.fit_arrays` runs it. Each :meth:`sample` call is one sweep; in the
    warm-up, before sweeps ``10, 20, ...`` up to ``MOVE_FRACTION * W``, the current labelling of
    every chain is improved by the greedy split-merge moves of :mod:`.moves` (a host callback) and
    the next sweep draws the parameters given the moved labels instead of drawing a segmentation
    (as the first sweep does with the starting labels of ``init_params``). The moves are not
    reversible and never run while draws are collected.

    Collected per iteration: ``MCMC.get_samples()`` holds label-invariant summary sites
    (:meth:`postprocess_fn`: ``log_joint``, ``log_likelihood`` (N,), ``num_segments`` (N,),
    ``num_states`` and the resampled concentrations: what ``MCMC.print_summary()`` reports), and
    ``MCMC.get_extra_fields()`` every :class:`GibbsDraw` field as ``"draw.<name>"``
    (:attr:`default_fields`, so no ``extra_fields`` argument is needed).

    Chains: numpyro's ``chain_method="vectorized"`` hands :meth:`init` and :meth:`sample` all
    chains at once; the kernel then maps its sweep over them by ``config.chain_method``
    (``"sequential"``: ``lax.map``, one chain after another in one compiled program;
    ``"vectorized"``: ``vmap``). numpyro's ``"sequential"`` and ``"parallel"`` hand it one chain
    at a time.

    Args:
        x: (N, T, F) standardised observations, padded to a common T.
        lengths: (N,) valid samples per sequence.
        config: the model and sampler configuration.
        on_sweep: optional host function called after every sweep with the summed marginal
            log-likelihood (``jax.debug.callback``).
        split_merge: run the warm-up split-merge moves.
        moves_seed: seed of one numpy generator that the moves of all chains draw from in chain
            order (the k-means seeds of the split proposals; what :func:`~bayeskino.hsmm.fit_arrays`
            passes). ``None``: every chain's moves take their seeds from its own PRNG key, so a
            chain's draws do not depend on the other chains nor on numpyro's chain method.
        speed: N arrays (T_n,) of speeds for the boundary prior (``config.boundary_prior``);
            default :func:`~bayeskino.hsmm.boundaries.feature_speed` of ``x`` (pass uncentred speeds,
            :func:`~bayeskino.hsmm.boundaries.scaled_speeds`, where ``x`` is centred, as the fits do).

    ``init_params`` of ``MCMC.run``: initial labels (N, T) ints (or (C, N, T) for C chains), or a
    mapping ``{"labels": ..., "offset": (N, F) starting demonstration offsets}``, or a
    :class:`GibbsState` to continue (a resumed chain, no warm-up). Without them the sampler starts
    from a prior draw of the parameters.

    Attributes:
        emission: the emission family (:func:`bayeskino.hsmm.emissions.emission_model`).
        rank_gaps: (N, T) ``log(1 - u)`` of every frame's speed rank (the boundary prior,
            :mod:`bayeskino.hsmm.boundaries`), or None without one.
        log_boundary: (N, T) log weight of a segment that starts at each frame at the config's
            ``boundary_concentration`` (:meth:`boundary_weights`), or None.
        family: the duration family (:func:`bayeskino.hsmm.durations.duration_family`).
        move_seconds: host seconds spent in the split-merge moves since the last :meth:`init`.
    """

    sample_field = "draw"

    def __init__(
        self,
        x: Array,
        lengths: Array,
        config: HSMMConfig,
        *,
        on_sweep: object = None,
        split_merge: bool = True,
        moves_seed: int | None = None,
        speed: Sequence[np.ndarray] | None = None,
    ) -> None:
        if config.coarsening == "auto":  # the rule of fit_arrays, on the sampler's own frames
            from bayeskino.hsmm.coarsening import resolve_coarsening

            xs, ls = np.asarray(x), np.asarray(lengths)
            config, _ = resolve_coarsening(config, [xs[i, : ls[i]] for i in range(xs.shape[0])])
        self.config = config
        self.on_sweep = on_sweep  # host callback after each sweep (progress bars), or None
        self.split_merge = bool(split_merge)
        self.moves_seed = None if moves_seed is None else int(moves_seed)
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
        # the boundary prior's speed ranks are host data (a kernel built under jit has no prior)
        gaps = boundaries.frame_rank_gaps(x, lengths, config, speed)
        self.rank_gaps = None if gaps is None else jnp.asarray(gaps, self.dtype)
        self.log_boundary = self.boundary_weights(jnp.asarray(config.boundary_concentration, self.dtype))
        self._init_jit = jax.jit(self._init_impl)
        self._last_move = 0  # set by init from num_warmup
        self._mover = None
        self._moves_rng: np.random.Generator | None = None
        self._x64 = bool(jax.config.jax_enable_x64)
        self.move_seconds = 0.0

    # ----------------------------------------------------------------------------- numpyro API
    @property
    def model(self) -> None:
        """No numpyro model: the kernel samples its own parameterisation."""
        return None

    @property
    def default_fields(self) -> tuple[str, ...]:
        """Collected every iteration: the summary sites (``"draw"``) and every draw field (``"draw.<name>"``)."""
        return (self.sample_field, *DRAW_FIELDS)

    def postprocess_fn(self, model_args: tuple, model_kwargs: dict) -> object:
        """Map one :class:`GibbsDraw` to its label-invariant summary sites (a dict of arrays).

        ``log_joint`` (), ``log_likelihood`` (N,) nats, ``num_segments`` (N,), ``num_states`` ()
        (states that label a frame), and those of ``alpha``, ``gamma``, ``kappa``, ``boundary``,
        ``offset_scale`` () that the config resamples (a hyperprior given; fixed ones are constants).
        The draws' parameters themselves are permuted by label switching, so their R-hat and ESS mean
        nothing before relabelling: they are collected unchanged as extra fields (:attr:`default_fields`).
        """
        cfg = self.config
        num = cfg.max_states
        resampled = [j for j, p in enumerate((cfg.alpha_prior, cfg.gamma_prior, cfg.kappa_prior)) if p is not None]
        boundary = self.rank_gaps is not None and cfg.boundary_hyperprior is not None
        offset_scale = self.offsets and cfg.offset_scale_prior is not None

        def sites(draw: GibbsDraw) -> dict[str, Array]:
            used = jnp.any(jax.nn.one_hot(draw.states, num, dtype=jnp.bool_), axis=(-3, -2))
            out = {
                "log_joint": draw.log_joint,
                "log_likelihood": draw.log_likelihood,
                "num_segments": draw.num_segments,
                "num_states": jnp.sum(used, axis=-1, dtype=jnp.int32),
            }
            for j in resampled:
                out[("alpha", "gamma", "kappa")[j]] = draw.hyper[..., j]
            if boundary:
                out["boundary"] = draw.boundary
            if offset_scale:
                out["offset_scale"] = jnp.sqrt(draw.offset_var)
            return out

        return sites

    def get_diagnostics_str(self, state: GibbsState) -> str:
        """Progress-bar postfix of one chain: summed log-likelihood and segments of the last sweep."""
        return (
            f"loglik {float(jnp.sum(state.draw.log_likelihood)):.1f}, {int(jnp.sum(state.draw.num_segments))} segments"
        )

    def init(
        self, rng_key: Array, num_warmup: int, init_params: object, model_args: tuple, model_kwargs: dict
    ) -> GibbsState:
        """Start one chain (or, for a batch of keys, every chain) and schedule the warm-up moves.

        Args:
            rng_key: a PRNG key, or (C,) keys (numpyro's ``chain_method="vectorized"``).
            num_warmup: warm-up sweeps; split-merge moves run before sweeps 10, 20, ... up to
                ``MOVE_FRACTION * num_warmup``.
            init_params: see the class docstring.
            model_args, model_kwargs: unused (the data live in the kernel).

        Returns:
            :class:`GibbsState` (leading (C,) axis on every field for a batch of keys).
        """
        self._last_move = last_move_sweep(int(num_warmup)) if self.split_merge else 0
        self._moves_rng = None if self.moves_seed is None else np.random.default_rng(self.moves_seed)
        self._x64 = bool(jax.config.jax_enable_x64)
        self.move_seconds = 0.0
        batch = jnp.shape(rng_key)
        if isinstance(init_params, GibbsState):
            return self._complete(init_params)
        labels, offset = init_params, None
        if isinstance(init_params, dict):
            labels, offset = init_params.get("labels"), init_params.get("offset")
        if labels is None:
            if batch != ():
                state = jax.jit(jax.vmap(lambda k: self._init_impl(k, None)))(rng_key)
            else:
                state = self._init_jit(rng_key, None)
            return self._complete(state)
        state = jax.jit(self._map_chains(self.start_state) if batch != () else self.start_state)(rng_key)
        if offset is not None:
            state = state._replace(params=state.params._replace(offset=jnp.asarray(offset, self.dtype)))
        labels = jnp.asarray(labels, jnp.int32)
        return state._replace(labels=labels, use_labels=jnp.ones(batch, bool))

    def start_state(self, rng_key: Array) -> GibbsState:
        """One chain's state before its first update given starting labels.

        The transition, initial-state, duration and concentration parameters are prior draws (the
        update given labels reads them); the emission parameters are placeholders (zero means and
        coefficients, identity covariances), which that update draws from their conditional. Leaving
        out the emission prior's draws keeps its compile (about 10 s) out of every fit. The labels
        are zeros and not used (set ``labels`` and ``use_labels`` to start from labels).
        """
        k_prior, k_run = jax.random.split(rng_key)
        params = self._prior_params(k_prior, emissions=False)
        return self._complete(GibbsState(params, self._empty_draw(params), k_run))

    def _complete(self, state: GibbsState) -> GibbsState:
        """``state`` with its warm-up bookkeeping filled in where ``None`` (batch shape of its key)."""
        batch = jnp.shape(state.rng_key)
        n, t, _ = self.x.shape
        fill = {
            "iteration": lambda: jnp.zeros(batch, jnp.int32),
            "labels": lambda: jnp.zeros((*batch, n, t), jnp.int32),
            "use_labels": lambda: jnp.zeros(batch, bool),
            "moves": lambda: jnp.zeros((*batch, 3), jnp.int32),
        }
        return state._replace(**{k: f() for k, f in fill.items() if getattr(state, k) is None})

    def _init_impl(self, rng_key: Array, labels: Array | None) -> GibbsState:
        k_prior, k_upd, k_run = jax.random.split(rng_key, 3)
        params = self._prior_params(k_prior)
        if labels is not None:
            segs = jax.vmap(_segments_from_states)(labels, self.lengths)
            params = self._update_params(k_upd, params, labels, segs)
        draw = self._empty_draw(params)
        return GibbsState(params, draw, k_run)

    def sample(self, state: GibbsState, model_args: tuple, model_kwargs: dict) -> GibbsState:
        """One blocked Gibbs sweep (of every chain at once for a chain-batched state).

        Before the sweep, at the scheduled warm-up iterations (see :meth:`init`), the split-merge
        moves replace the labels the sweep takes; the sweep takes ``state.labels`` instead of its
        FFBS draw where ``state.use_labels`` holds.
        """
        state = self._complete(state)
        batched = jnp.ndim(state.iteration) > 0
        if self._last_move > 0:
            i = state.iteration[0] if batched else state.iteration
            due = (i > 0) & (i % MOVE_EVERY == 0) & (i <= self._last_move)
            state = jax.lax.cond(due, self._moves, lambda s: s, state)
        return self._map_chains(self._chain_sweep)(state) if batched else self._chain_sweep(state)

    def _map_chains(self, fn: object) -> object:
        """``fn`` of one chain mapped over a leading chain axis (``vmap`` for ``"vectorized"``, else ``lax.map``)."""
        if self.config.chain_method == "vectorized":
            return jax.vmap(fn)
        return lambda args: jax.lax.map(fn, args)

    def _chain_sweep(self, state: GibbsState) -> GibbsState:
        """One chain's sweep, in the compiled form of the former block driver (for bit-identical draws).

        The sweep runs as the body of a ``fori_loop`` of a trip count XLA cannot see (one), writing its
        draw into a ``MOVE_EVERY``-long buffer, exactly as the former driver's blocks did: XLA fuses
        and compiles a loop body on its own, so the sweep's float arithmetic (fused multiply-adds,
        reduction order) and hence the draws are the same as that driver's for the same key.
        """
        core = GibbsState(state.params, state.draw, state.rng_key)
        given, use = state.labels, state.use_labels
        buf = jax.tree.map(lambda a: jnp.zeros((MOVE_EVERY, *a.shape), a.dtype), core.draw)

        def body(i: Array, carry: tuple) -> tuple:
            s, b = carry
            s = self._sweep_impl(s, given, use & (i == 0))
            return s, jax.tree.map(lambda bb, d: bb.at[i].set(d), b, s.draw)

        count = jnp.where(state.iteration >= 0, 1, 0).astype(jnp.int32)  # one, unknown to the compiler
        core, buf = jax.lax.fori_loop(0, count, body, (core, buf))
        return state._replace(
            params=core.params,
            draw=jax.tree.map(lambda b: b[0], buf),
            rng_key=core.rng_key,
            iteration=state.iteration + 1,
            use_labels=jnp.zeros_like(state.use_labels),
        )

    def _moves(self, state: GibbsState) -> GibbsState:
        """The split-merge moves of every chain's last labelling (a host callback); the next sweep takes them."""
        states = state.draw.states
        seeds = jnp.zeros(jnp.shape(state.rng_key), jnp.int32)
        if self.moves_seed is None:
            draw_seed = lambda k: jax.random.randint(jax.random.fold_in(k, 0x5EED), (), 0, 2**31 - 1)  # noqa: E731
            seeds = jax.vmap(draw_seed)(state.rng_key) if seeds.ndim else draw_seed(state.rng_key)
        shapes = (
            jax.ShapeDtypeStruct(states.shape, jnp.int32),
            jax.ShapeDtypeStruct(state.moves.shape, jnp.int32),
        )
        labels, counts = io_callback(
            self._host_moves, shapes, states, state.params.offset, state.params.boundary, seeds, ordered=False
        )
        return state._replace(labels=labels, use_labels=jnp.ones_like(state.use_labels), moves=state.moves + counts)

    def _host_moves(
        self, states: np.ndarray, offset: np.ndarray, boundary: np.ndarray, seeds: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Host side of :meth:`_moves`: (…, N, T) labels and (…, 3) accepted merges / splits / transfers per chain."""
        t0 = time.perf_counter()
        cur = np.maximum(np.asarray(states), 0).astype(np.int32)
        single = cur.ndim == 2
        cur = cur[None] if single else cur
        offs = np.asarray(offset).reshape(cur.shape[0], *np.shape(offset)[-2:]) if self.offsets else None
        seeds = np.asarray(seeds).reshape(cur.shape[0])
        bs = np.asarray(boundary, np.float64).reshape(cur.shape[0])
        labels = np.empty_like(cur)
        counts = np.zeros((cur.shape[0], 3), np.int32)
        with jax.enable_x64(self._x64):
            if self._mover is None:
                from bayeskino.hsmm.moves import SplitMerge

                self._mover = SplitMerge(self)
            for ci in range(cur.shape[0]):
                if self._moves_rng is not None:
                    rng = self._moves_rng
                else:
                    rng = np.random.default_rng(int(seeds[ci]))
                off = None if offs is None else jnp.asarray(offs[ci])
                res = self._mover.improve(cur[ci], rng, offset=off, boundary=float(bs[ci]))
                labels[ci] = res.labels
                counts[ci] = (res.merges, res.splits, res.transfers)
        self.move_seconds += time.perf_counter() - t0
        return (labels[0], counts[0]) if single else (labels, counts)

    # ----------------------------------------------------------------------------- pieces
    def boundary_weights(self, concentration: Array) -> Array | None:
        """(N, T) log weight of a segment that starts at each frame for the concentration ``b``, or None."""
        if self.rank_gaps is None:
            return None
        return boundaries.weights_from_gaps(self.rank_gaps, concentration)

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
        b = jnp.asarray(cfg.boundary_concentration if self.rank_gaps is not None else 1.0, dt)
        var = jnp.asarray(cfg.offset_scale**2, dt)
        return GibbsParams(log_beta, log_rows, log_initial, duration, mean, cov, ar, hyper, offset, b, var)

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
            params.boundary,
            params.offset_var,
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
        offset, var = params.offset, params.offset_var
        if self.offsets:
            offset = offsets.sample_offsets(
                jax.random.fold_in(k_em, 7), self.x, self.zeta * self.mask, labels, mean, cov, jnp.sqrt(var)
            )
            if cfg.offset_scale_prior is not None:
                var = offsets.sample_offset_variance(jax.random.fold_in(k_em, 8), offset, cfg.offset_scale_prior)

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
        b = params.boundary
        if self.rank_gaps is not None and cfg.boundary_hyperprior is not None:
            cut = seg_valid & (pos > 0)  # every segment but a sequence's first starts at a boundary
            b = boundaries.sample_concentration(
                jax.random.fold_in(key, 0xB0), self.rank_gaps, segs.seg_start, cut, cfg.boundary_hyperprior
            )
        return GibbsParams(log_beta, log_rows, log_initial, duration, mean, cov, ar, hyper, offset, b, var)

    def _log_joint(
        self,
        params: GibbsParams,
        log_tr: Array,
        tables: tuple,
        stats: tuple,
        smp: HSMMSample,
        log_boundary: Array | None = None,
    ) -> Array:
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
        lp_off = 0.0
        if self.offsets:
            lp_off = offsets.offset_log_prior(params.offset, jnp.sqrt(params.offset_var))
            if cfg.offset_scale_prior is not None:
                lp_off = lp_off + offsets.offset_variance_log_prior(params.offset_var, cfg.offset_scale_prior)
        lp_bound = 0.0
        if log_boundary is not None:  # every segment but a sequence's first starts at a boundary
            at = jnp.take_along_axis(log_boundary, jnp.clip(smp.seg_start, 0, t_max - 1), axis=1)
            lp_bound = jnp.sum(jnp.where(valid & (pos > 0), at, 0.0))
        return lp_emis + lp_dur + lp_tr + lp_init + lp_off + lp_bound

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
        lb = self.boundary_weights(params.boundary)

        def ffbs(_: None) -> tuple[HSMMSample, Array]:
            return self.emission.sample_segmentation(
                k_ffbs, params, params.log_initial, log_tr, tables[0], tables[1], censored=cfg.censored, log_boundary=lb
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
        log_joint = self._log_joint(params, log_tr, tables, stats, smp, lb)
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
            params.boundary,
            params.offset_var,
        )
        new_params = self._update_params(k_upd, params, labels, smp, stats)
        if self.on_sweep is not None:
            jax.debug.callback(self.on_sweep, loglik.sum())
        return state._replace(params=new_params, draw=draw, rng_key=key)
