"""Fitting the HDP-HSMM: numpy in, :class:`HSMMPosterior` out (the numpy <-> JAX boundary).

``fit_arrays`` takes any list of (T_n, F) feature arrays; ``fit`` extracts one task slice of a
:class:`DemoSet` (joint angles and/or velocities), standardises and calls ``fit_arrays``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
import warnings
from collections.abc import Iterator, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from bayeskino.containers.demos import DemoSet
from bayeskino.containers.hsmm import HSMMConfig, HSMMPosterior, Segment
from bayeskino.errors import (
    ConfigError,
    HSMMConvergenceWarning,
    HSMMDurationWarning,
    InsufficientDataError,
    ValidationError,
)
from bayeskino.hsmm.boundaries import scaled_speeds
from bayeskino.hsmm.coarsening import resolve_coarsening
from bayeskino.hsmm.moves import changepoint_labels, kmeans_labels
from bayeskino.hsmm.relabel import reference_order, relabel_draws

__all__ = ["demo_features", "fit", "fit_arrays", "fit_slices", "kmeans_labels"]


@contextlib.contextmanager
def _precision(config: HSMMConfig) -> Iterator[None]:
    if config.float64:
        with jax.enable_x64(True):
            yield
    else:
        yield


def _as_key(key: object) -> jax.Array:
    if isinstance(key, int | np.integer):
        return jax.random.key(int(key))
    if isinstance(key, jax.Array) and jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key
    if isinstance(key, jax.Array | np.ndarray) and np.shape(key) == (2,):
        return jax.random.wrap_key_data(jnp.asarray(key, jnp.uint32))
    raise ValidationError(f"key must be an int seed or a jax PRNG key, got {type(key).__name__}.")


def _check_sequences(sequences: Sequence[np.ndarray], config: HSMMConfig) -> list[np.ndarray]:
    if len(sequences) == 0:
        raise InsufficientDataError("fit_arrays: no sequences given; pass a list of (T_n, F) arrays.")
    out = []
    f = None
    for i, s in enumerate(sequences):
        a = np.asarray(s, dtype=np.float64)
        if a.ndim != 2:
            raise ValidationError(f"sequence {i}: expected a (T, F) array, got shape {a.shape}.")
        if f is None:
            f = a.shape[1]
        elif a.shape[1] != f:
            raise ValidationError(
                f"sequence {i} has {a.shape[1]} features but sequence 0 has {f}; "
                "every sequence needs the same features."
            )
        if not np.all(np.isfinite(a)):
            t, j = np.argwhere(~np.isfinite(a))[0]
            raise ValidationError(
                f"sequence {i} contains NaN or inf (first at sample {t}, feature {j}); clean or interpolate it first."
            )
        if a.shape[0] < config.min_length:
            raise InsufficientDataError(
                f"sequence {i} has {a.shape[0]} samples, fewer than config.min_length={config.min_length}; "
                "drop it or lower min_length."
            )
        out.append(a)
    if f == 0:
        raise ValidationError("sequences have zero features.")
    return out


def _init_clusters(config: HSMMConfig, num_frames: int, *, wide: bool = False) -> list[int]:
    """k-means sizes per chain: ``init_clusters``, or spread over L/3 .. L/2 (``wide``: L/4 .. 3L/4).

    Without split-merge moves a chain keeps about the state count of its start, so the starts
    stay near L/3 .. L/2; with the moves (``wide``) over- and under-segmented starts are spread
    wider and the moves and the choice of the reference by ``log_joint`` pick among them.
    Sizes are >= 2 and <= ``num_frames``.
    """
    if config.init_clusters > 0:
        ks = [config.init_clusters] * config.num_chains
    else:
        lo, hi = (
            (config.max_states / 4, 3 * config.max_states / 4)
            if wide
            else (config.max_states // 3, config.max_states // 2)
        )
        lo, hi = max(2, round(lo)), max(2, round(hi))
        ks = [round(float(v)) for v in np.linspace(hi, lo, config.num_chains)]
    return [min(k, num_frames) for k in ks]


def _split_rhat_ess(x: np.ndarray) -> tuple[float, float]:
    """Split R-hat and bulk ESS of a (C, D) array (numpyro's diagnostics)."""
    from numpyro.diagnostics import effective_sample_size, split_gelman_rubin

    x = np.asarray(x, np.float64)
    if x.shape[1] < 4 or not np.all(np.isfinite(x)):
        return float("nan"), float("nan")
    if np.all(x == x[:, :1]):
        # every chain constant: agreeing chains have converged (R-hat 1), disagreeing ones have not (inf)
        same = bool(np.all(x == x[0, 0]))
        return (1.0, float(x.size)) if same else (float("inf"), float(x.shape[0]))
    with warnings.catch_warnings():  # constant draws have zero variance: NaN diagnostics, not errors
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(split_gelman_rubin(x)), float(effective_sample_size(x))


def _segments(reference: list[np.ndarray]) -> tuple[Segment, ...]:
    segs = []
    for n, r in enumerate(reference):
        cut = np.flatnonzero(np.diff(r)) + 1
        starts = np.r_[0, cut]
        stops = np.r_[cut, r.size]
        segs.extend(Segment(n, int(a), int(b), int(r[a])) for a, b in zip(starts, stops))
    return tuple(segs)


def _state_to_numpy(state: object) -> dict[str, np.ndarray]:
    """Flatten a chain-stacked :class:`GibbsState` (leading axis C) to numpy arrays."""
    flat: dict[str, np.ndarray] = {}
    for name, leaf in zip(type(state.params)._fields, state.params):
        flat[f"params.{name}"] = np.asarray(leaf)
    for name, leaf in zip(type(state.draw)._fields, state.draw):
        flat[f"draw.{name}"] = np.asarray(leaf)
    flat["rng_key"] = np.asarray(jax.random.key_data(state.rng_key))
    return flat


def _state_from_numpy(flat: dict[str, np.ndarray], num_chains: int, dtype: jnp.dtype) -> object:
    """Rebuild the chain-stacked :class:`GibbsState` saved by :func:`_state_to_numpy`."""
    from bayeskino.hsmm.gibbs import GibbsDraw, GibbsParams, GibbsState

    def arr(k: str) -> jax.Array:
        if k not in flat:
            raise ValidationError(
                f"resume: the saved sampler state has no {k!r} (it was saved by an older bayeskino); refit "
                "without resume."
            )
        v = np.asarray(flat[k])
        if v.shape[0] != num_chains:
            raise ValidationError(
                f"resume: the saved sampler state has {v.shape[0]} chains but config.num_chains={num_chains}; "
                "resume with the config of the saved fit."
            )
        return jnp.asarray(v, dtype if np.issubdtype(v.dtype, np.floating) else v.dtype)

    params = GibbsParams(*(arr(f"params.{n}") for n in GibbsParams._fields))
    draw = GibbsDraw(*(arr(f"draw.{n}") for n in GibbsDraw._fields))
    return GibbsState(params, draw, jax.random.wrap_key_data(jnp.asarray(arr("rng_key"), jnp.uint32)))


def fit_arrays(
    sequences: Sequence[np.ndarray],
    config: HSMMConfig,
    *,
    key: object,
    num_samples: int | None = None,
    slice_name: str = "arrays",
    dt: float = 0.02,
    offsets: Sequence[int] | None = None,
    standardise: bool = True,
    progress_bar: bool = False,
    resume: HSMMPosterior | None = None,
    split_merge: bool = True,
    driver: str = "mcmc",
    speed: Sequence[np.ndarray] | None = None,
) -> HSMMPosterior:
    """Fit the sticky HDP-HSMM to feature sequences and relabel the draws to a reference.

    Args:
        sequences: N arrays of shape (T_n, F) (any units; standardised per feature unless
            ``standardise=False``).
        config: model and sampler settings (``config.sampler`` picks Gibbs or NUTS).
        key: int seed or JAX PRNG key (keyword-only, no default).
        num_samples: overrides ``config.num_samples``.
        slice_name: stored on the posterior.
        dt: sample period, s.
        offsets: (N,) start of each sequence in its demonstration (default zeros).
        standardise: standardise features to zero mean and unit variance over all sequences.
        progress_bar: show numpyro's progress bar (one step per sweep of all chains; off, the
            whole run is one compiled loop).
        resume: a previous Gibbs posterior of the same data and config; its chains continue
            from their saved sampler state without warm-up.
        split_merge: Gibbs only: apply the greedy split-merge(-transfer) moves of :mod:`.moves` before every
            tenth sweep of the first ``MOVE_FRACTION`` (0.7) of the warm-up (never while collecting
            draws; :class:`~bayeskino.hsmm.gibbs.HSMMGibbs` schedules them from its iteration
            counter), and spread the chains' k-means starts over L/4 .. 3L/4 instead of L/3 .. L/2.
            ``diagnostics["split_merge_merges"]``, ``["split_merge_splits"]``, ``["split_merge_transfers"]``
            count the accepted moves over all chains.
        driver: Gibbs only: ``"mcmc"`` (default), ``numpyro.infer.MCMC`` runs the
            :class:`~bayeskino.hsmm.gibbs.HSMMGibbs` kernel; ``"blocks"``, the former driver
            (compiled blocks of 10 sweeps, moves between blocks on the host), kept as the reference
            the MCMC driver is tested against (the same draws for the same key) and timed against
            (benchmarks/bench_hsmm.py).
        speed: N arrays (T_n,) of speeds whose ranks place the boundary prior's weights
            (``config.boundary_prior``, :mod:`bayeskino.hsmm.boundaries`); default: the norm of the
            velocity features divided by their standard deviations, not centred
            (:func:`~bayeskino.hsmm.boundaries.scaled_speeds`), of ``[positions, velocities]`` sequences (the layout of
            :func:`~bayeskino.hsmm.features.motion_features`, ``config.features="q+qd"``, an even
            feature count); features without velocities get no boundary prior unless given speeds.

    Returns:
        :class:`HSMMPosterior` with draws in ``(chain, draw, ...)`` layout, relabelled to the
        reference (the highest ``log_joint`` draw), states renumbered by first appearance.

    Raises:
        ValidationError: NaN/inf, wrong shapes, mismatched feature counts.
        InsufficientDataError: no sequences, or one shorter than ``config.min_length``.
    """
    if not isinstance(config, HSMMConfig):
        raise ConfigError(f"config must be an HSMMConfig, got {type(config).__name__}.")
    seqs = _check_sequences(sequences, config)
    num_samples = config.num_samples if num_samples is None else int(num_samples)
    if num_samples < 1:
        raise ConfigError(f"num_samples must be >= 1, got {num_samples}.")
    allx = np.concatenate(seqs)
    f = allx.shape[1]
    if standardise:
        mu = allx.mean(0)
        sd = allx.std(0)
        sd = np.where(sd > 1e-12 * max(1.0, float(np.abs(allx).max())), sd, 1.0)
    else:
        mu, sd = np.zeros(f), np.ones(f)
    if speed is None and config.uses_boundary_prior:
        speed = scaled_speeds(seqs, sd, config.features)  # scaled, not centred: a velocity's zero is rest
    lengths = np.array([s.shape[0] for s in seqs])
    t_max = int(lengths.max())
    n = len(seqs)
    xpad = np.zeros((n, t_max, f))
    for i, s in enumerate(seqs):
        xpad[i, : s.shape[0]] = (s - mu) / sd
    config, coarse = resolve_coarsening(config, [xpad[i, : lengths[i]] for i in range(n)])
    jkey = _as_key(key)
    start = time.perf_counter()
    with _precision(config):
        dtype = jnp.float64 if config.float64 else jnp.float32
        if config.sampler == "nuts":
            from bayeskino.hsmm.model import run_nuts

            draws, last_state = run_nuts(
                xpad, lengths, config, key=jkey, num_samples=num_samples, progress_bar=progress_bar, speed=speed
            )
        else:
            draws, last_state = _run_gibbs(
                xpad, lengths, config, jkey, num_samples, progress_bar, resume, dtype, split_merge, driver, speed
            )
    elapsed = time.perf_counter() - start
    post = _build_posterior(draws, last_state, config, lengths, mu, sd, slice_name, dt, offsets, elapsed)
    if coarse is not None:
        diag = dict(post.diagnostics, coarsening_tau=coarse.tau)
        post = dataclasses.replace(post, diagnostics=diag)
    return post


def _starting_labels(
    xpad: np.ndarray, lengths: np.ndarray, config: HSMMConfig, key: jax.Array, *, wide: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Every chain's starting labels (C, N, T) int32 and the demonstrations' starting offsets (N, F) or None.

    k-means of the frames at :func:`_init_clusters` sizes (the last ``config.init_changepoints``
    chains: change points of the speed profile), seeds drawn from ``key``. With demonstration
    offsets, every demonstration's offset starts at its mean's deviation from the grand mean and
    the clusters are taken of the shifted frames, so that they already share states across
    shifted demonstrations.
    """
    c = config.num_chains
    n, t_max, _ = xpad.shape
    labels = np.zeros((c, n, t_max), np.int32)
    seqs = [xpad[i, : lengths[i]] for i in range(n)]
    offset0 = None
    if config.uses_offsets:
        grand = np.concatenate(seqs).mean(0)
        offset0 = np.stack([s.mean(0) - grand for s in seqs])
        seqs = [s - o for s, o in zip(seqs, offset0, strict=True)]
    flat = np.concatenate(seqs)
    seed = int(jax.random.randint(key, (), 0, 2**31 - 1))
    first_cp = c - config.init_changepoints
    for ci, k in enumerate(_init_clusters(config, flat.shape[0], wide=wide)):
        if ci >= first_cp:
            parts = changepoint_labels(seqs, k, seed=seed + ci)
        else:
            parts = np.split(kmeans_labels(flat, k, seed=seed + ci), np.cumsum(lengths)[:-1])
        for i, s in enumerate(parts):
            labels[ci, i, : s.size] = s
    return labels, offset0


def _moves_seed(key: jax.Array) -> int:
    """Seed of the numpy generator of the warm-up split-merge moves (all chains, in chain order)."""
    return int(jax.random.randint(jax.random.fold_in(key, 0x5EED), (), 0, 2**31 - 1))


def _run_gibbs(
    xpad: np.ndarray,
    lengths: np.ndarray,
    config: HSMMConfig,
    key: jax.Array,
    num_samples: int,
    progress_bar: bool,
    resume: HSMMPosterior | None,
    dtype: jnp.dtype,
    split_merge: bool = True,
    driver: str = "mcmc",
    speed: Sequence[np.ndarray] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    from bayeskino.hsmm.gibbs import HSMMGibbs

    if driver not in ("mcmc", "blocks"):
        raise ConfigError(f"driver must be 'mcmc' or 'blocks', got {driver!r}.")
    state = None
    if resume is not None:
        if not resume.sampler_state:
            raise ValidationError("resume: this posterior holds no sampler state (a NUTS fit?); fit it again.")
        saved = {k: v for k, v in dict(resume.sampler_state).items() if not k.startswith("moves")}
        state = _state_from_numpy(saved, config.num_chains, dtype)
    # numpyro's "parallel" maps whole chains over devices, one chain per kernel call: the moves then
    # seed themselves from each chain's key (one shared generator would be read in no fixed order)
    parallel = driver == "mcmc" and config.chain_method == "parallel" and config.num_chains > 1
    kernel = HSMMGibbs(
        jnp.asarray(xpad, dtype),
        jnp.asarray(lengths),
        config,
        split_merge=split_merge and resume is None,
        moves_seed=None if parallel else _moves_seed(key),
        speed=speed,
    )
    labels = offset0 = None
    if state is None:
        labels, offset0 = _starting_labels(xpad, lengths, config, key, wide=split_merge)
    if driver == "blocks":
        from bayeskino.hsmm._blocks import run_blocks

        return run_blocks(kernel, config, key, num_samples, state, labels, offset0, dtype)
    return _run_mcmc(kernel, config, key, num_samples, progress_bar, state, labels, offset0, dtype)


def _numpyro_chain_method(config: HSMMConfig) -> str:
    """Numpyro's chain method for ``config.chain_method`` (see :class:`~bayeskino.hsmm.gibbs.HSMMGibbs`).

    ``"sequential"`` and ``"vectorized"``: numpyro's ``"vectorized"``, which hands the kernel every
    chain at once; the kernel then runs them one after another (``lax.map``) or batched (``vmap``)
    inside one compiled sweep, and the moves read one generator in chain order. numpyro's own
    ``"sequential"`` would run (and trace) each chain's whole MCMC apart. ``"parallel"``: numpyro's
    ``"parallel"`` (``pmap``) when there are a device per chain, else its ``"sequential"``.
    """
    if config.num_chains == 1:
        return "sequential"
    if config.chain_method == "parallel":
        return "parallel" if jax.local_device_count() >= config.num_chains else "sequential"
    return "vectorized"


def _run_mcmc(
    kernel: object,
    config: HSMMConfig,
    key: jax.Array,
    num_samples: int,
    progress_bar: bool,
    state: object | None,
    labels: np.ndarray | None,
    offset0: np.ndarray | None,
    dtype: jnp.dtype,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Run the chains with ``numpyro.infer.MCMC`` driving :class:`~bayeskino.hsmm.gibbs.HSMMGibbs`.

    Chains start from ``labels`` (C, N, T) and ``offset0`` (N, F) (or continue ``state``, a
    chain-stacked :class:`~bayeskino.hsmm.gibbs.GibbsState`, without warm-up). With no warm-up the
    first sweep, which takes the starting labels, still runs and is not kept.

    Returns:
        ``(draws, sampler_state)``: draws by :class:`GibbsDraw` field, (C, num_samples, ...);
        the final chain-stacked sampler state as numpy arrays (plus ``"moves"``: (C, 3)
        accepted merges, splits and transfers, and ``"moves_s"``: seconds spent in the moves).
    """
    from numpyro.infer import MCMC

    from bayeskino.hsmm.gibbs import GibbsDraw

    c, thin = config.num_chains, config.thinning
    chains = jax.random.split(key, c)
    if state is not None:
        num_warmup = 0
        init = state if c > 1 else jax.tree.map(lambda a: a[0], state)
        run_key = init.rng_key  # numpyro hands each chain its key: the saved ones continue the chains' streams
    else:
        num_warmup = max(config.num_warmup, 1)
        init = {"labels": labels}
        if offset0 is not None:
            init["offset"] = np.broadcast_to(np.asarray(offset0, dtype), (c, *offset0.shape))
        if c == 1:
            init = jax.tree.map(lambda a: a[0], init)
        run_key = chains if c > 1 else chains[0]
    mcmc = MCMC(
        kernel,
        num_warmup=num_warmup,
        num_samples=num_samples * thin,
        num_chains=c,
        thinning=thin,
        chain_method=_numpyro_chain_method(config),
        progress_bar=progress_bar,
    )
    mcmc.run(run_key, init_params=init)
    extra = mcmc.get_extra_fields(group_by_chain=True)
    draws = {name: np.asarray(extra[f"draw.{name}"]) for name in GibbsDraw._fields if f"draw.{name}" in extra}
    last = mcmc.last_state
    if c == 1:
        last = jax.tree.map(lambda a: a[None], last)
    last = jax.block_until_ready(last)
    flat = _state_to_numpy(last)
    flat["moves"] = np.asarray(last.moves, np.int64)
    flat["moves_s"] = np.asarray(kernel.move_seconds)
    return draws, flat


def _build_posterior(
    draws: dict[str, np.ndarray],
    last_state: dict[str, np.ndarray],
    config: HSMMConfig,
    lengths: np.ndarray,
    mu: np.ndarray,
    sd: np.ndarray,
    slice_name: str,
    dt: float,
    offsets: Sequence[int] | None,
    elapsed: float,
) -> HSMMPosterior:
    num = config.max_states
    n = lengths.size
    last_state = dict(last_state)
    moves = last_state.pop("moves", None)
    moves_s = last_state.pop("moves_s", None)
    states = draws["states"].astype(np.int64)  # (C, D, N, T)
    c, d = states.shape[:2]
    per_seq = [states[:, :, i, : lengths[i]] for i in range(n)]
    log_joint = draws["log_joint"].astype(np.float64)
    ci, di = np.unravel_index(int(np.nanargmax(log_joint)), log_joint.shape)
    order = reference_order([s[ci, di] for s in per_seq], num)
    reference = [order[s[ci, di]] for s in per_seq]
    perms = relabel_draws(per_seq, reference, num)  # perm[c, d, old] = new
    inv = np.argsort(perms, axis=-1)  # inv[c, d, new] = old

    def by_state(a: np.ndarray) -> np.ndarray:  # permute the state axis (axis 2) of (C, D, K, ...)
        idx = inv.reshape(c, d, num, *([1] * (a.ndim - 3)))
        return np.take_along_axis(a, np.broadcast_to(idx, (c, d, num, *a.shape[3:])), axis=2)

    trans = by_state(draws["transition"].astype(np.float64))
    trans = np.take_along_axis(trans, np.broadcast_to(inv[:, :, None, :], trans.shape), axis=3)
    trans = trans / trans.sum(-1, keepdims=True)
    initial = by_state(draws["initial"].astype(np.float64)[..., None])[..., 0]
    initial = initial / initial.sum(-1, keepdims=True)
    relab = [np.take_along_axis(perms, s.reshape(c, d, -1), axis=2).reshape(s.shape) for s in per_seq]
    used = np.unique(np.concatenate(reference))
    ll = draws["log_likelihood"].astype(np.float64)
    nseg = draws["num_segments"].astype(np.int64)
    diag: dict[str, float] = {"time_s": float(elapsed), "num_used_states": float(used.size)}
    for name, arr in (("log_likelihood", ll.sum(-1)), ("num_segments", nseg.sum(-1).astype(float))):
        rhat, ess = _split_rhat_ess(arr)
        diag[f"rhat_{name}"] = rhat
        diag[f"ess_{name}"] = ess
    diag["log_joint_reference"] = float(log_joint[ci, di])
    if config.uses_boundary_prior and draws.get("boundary") is not None:
        b = draws["boundary"].astype(np.float64)  # (C, D) the boundary prior's concentration
        diag["boundary_concentration"] = float(b.mean())
        diag["rhat_boundary_concentration"] = _split_rhat_ess(b)[0]
    if config.uses_offsets and config.offset_scale_prior is not None and draws.get("offset_var") is not None:
        s = np.sqrt(draws["offset_var"].astype(np.float64))  # (C, D) the offsets' prior sd
        diag["offset_scale"] = float(s.mean())
        diag["rhat_offset_scale"] = _split_rhat_ess(s)[0]
    if moves is not None:
        diag["split_merge_merges"] = float(moves[:, 0].sum())
        diag["split_merge_splits"] = float(moves[:, 1].sum())
        diag["split_merge_transfers"] = float(moves[:, 2].sum())
        diag["split_merge_s"] = float(moves_s)
    diag["reference_chain"] = float(ci)
    post = HSMMPosterior(
        slice_name=slice_name,
        config=config,
        transition=trans,
        initial=initial,
        duration_family=config.duration,
        duration_params=by_state(draws["duration"].astype(np.float64)),
        emission_mean=by_state(draws["mean"].astype(np.float64)),
        emission_cov=by_state(draws["cov"].astype(np.float64)),
        state_draws=tuple(relab),
        log_likelihood=ll,
        log_joint=log_joint,
        reference=_segments(reference),
        reference_states=tuple(reference),
        used_states=used,
        feature_mean=mu,
        feature_scale=sd,
        offsets=np.zeros(n, np.int64) if offsets is None else np.asarray(offsets, np.int64),
        dt=float(dt),
        diagnostics=diag,
        num_segments=nseg,
        sampler_state=last_state,
        relabelled=True,
        concentration=None if draws.get("hyper") is None else draws["hyper"].astype(np.float64),
        demo_offset=draws["offset"].astype(np.float64) if config.uses_offsets and "offset" in draws else None,
    )
    _warn_duration_pileup(post)
    _warn_unconverged(post)
    return post


#: Split R-hat above which a fit is reported as unconverged (Gelman et al.'s classic 1.1).
RHAT_THRESHOLD = 1.1


def _warn_unconverged(post: HSMMPosterior) -> None:
    """Warn when the chains disagree on the log-likelihood or the number of segments."""
    d = post.diagnostics
    # NaN (too few draws to tell) compares False; inf (constant chains that differ) is reported
    bad = {n: d[f"rhat_{n}"] for n in ("log_likelihood", "num_segments") if d.get(f"rhat_{n}", 0.0) > RHAT_THRESHOLD}
    if not bad:
        return
    what = ", ".join(f"{k} {v:.2f}" for k, v in bad.items())
    warnings.warn(
        f"HSMM fit of {post.slice_name!r}: the chains disagree (split R-hat {what} > {RHAT_THRESHOLD}); the "
        "posterior is multimodal or the chains have not mixed. The reference segmentation is the draw of highest "
        f"joint density (chain {int(d.get('reference_chain', 0))}); run more warm-up sweeps or chains "
        "(docs/segmenting.md) before trusting posterior spreads.",
        HSMMConvergenceWarning,
        stacklevel=3,
    )


#: Share of a used state's duration distribution beyond ``max_duration`` above which the fit warns.
#: A cut of a few percent moves the state's segments little (a 4.3 s shake at 50 Hz, Poisson mean
#: 215 samples, loses about 1 % at D_max = 250); beyond 5 % its long segments get split.
TRUNCATION_THRESHOLD = 0.05


def truncated_duration_mass(post: HSMMPosterior) -> np.ndarray:
    """(K,) per state: the duration distribution's mass beyond ``max_duration``, averaged over draws.

    ``P(d > D_max | theta)`` of each draw's untruncated duration law (the model cuts it at D_max),
    averaged over the draws in which the state labels frames (an empty state's durations are prior
    draws); 0 for a state that labels none.
    """
    from scipy import stats

    d_max = post.config.max_duration
    p = post.duration_params
    if post.duration_family == "poisson":  # d - 1 ~ Poisson(lam)
        tail = stats.poisson.sf(d_max - 1, p[..., 0])
    elif post.duration_family == "negbin":  # d - 1 ~ NegBin(r, p), mean r p / (1 - p)
        tail = stats.nbinom.sf(d_max - 1, p[..., 0], 1.0 - p[..., 1])
    else:  # P(d) = (1 - s) s^(d - 1)
        tail = p[..., 0] ** d_max
    occ = post.occupied()
    return np.where(occ, tail, 0.0).sum(axis=(0, 1)) / np.maximum(occ.sum(axis=(0, 1)), 1)


def _warn_duration_pileup(post: HSMMPosterior) -> None:
    """Warn when reference segments (not cut off by the end) reach D_max, or the truncation cuts durations."""
    d_max = post.config.max_duration
    at_max = sum(1 for s in post.complete_segments() if s.stop - s.start >= d_max)
    tail = truncated_duration_mass(post)
    worst = int(np.argmax(tail))
    if at_max > 0 or tail[worst] > TRUNCATION_THRESHOLD:
        warnings.warn(
            f"HSMM durations pile up at max_duration={d_max}: {at_max} reference segment(s) have the maximal "
            f"length and state {worst}'s duration law puts {100 * tail[worst]:.1f} % of its mass beyond it; raise "
            "config.max_duration (or downsample the data) so long segments are not cut.",
            HSMMDurationWarning,
            stacklevel=3,
        )


def demo_features(demos: DemoSet, config: HSMMConfig, slice_name: str) -> tuple[list[np.ndarray], np.ndarray, float]:
    """Per-demonstration features of one slice (unstandardised) per ``config.features``.

    Returns:
        ``(features, offsets, dt)``: N arrays (T_n, F) (F = J or 2J), (N,) slice starts, sample period s.
    """
    if not isinstance(demos, DemoSet):
        raise ValidationError(f"demos must be a DemoSet, got {type(demos).__name__}.")
    parts = demos.slice_arrays(slice_name)
    feats = []
    for _t, q, qd in parts:
        if config.features == "q":
            feats.append(np.asarray(q))
        elif config.features == "qd":
            feats.append(np.asarray(qd))
        else:
            feats.append(np.concatenate([q, qd], axis=1))
    offsets = np.array([a for a, _ in demos.slices[slice_name]], np.int64)
    dt = float(np.median(np.concatenate([np.diff(t) for t, _, _ in parts])))
    return feats, offsets, dt


def fit(
    demos: DemoSet,
    config: HSMMConfig,
    *,
    key: object,
    slice_name: str,
    progress_bar: bool = False,
    split_merge: bool = True,
) -> HSMMPosterior:
    """Fit one HSMM to one task slice of the demonstrations.

    Features are joint angles and/or velocities (``config.features``), each standardised over
    all demonstrations; with ``"q+qd"`` the velocities are multiplied by ``config.velocity_weight``
    after standardisation.

    Args:
        demos: the demonstrations with their slices.
        config: model and sampler settings.
        key: int seed or JAX PRNG key (keyword-only, no default).
        slice_name: ``"pick"``, ``"place"``, ``"reset"`` (any slice of ``demos``).
        progress_bar: show the sampler's progress bar.
        split_merge: warm-up split-merge moves (see :func:`fit_arrays`), on as there (one default for
            every data set): on the bartender slices they raised the coarsened fits' accuracy from
            0.76-0.86 to 0.81-0.94 (docs/segmenting.md).

    Returns:
        :class:`HSMMPosterior` of that slice (segment indices relative to the slice; add
        ``posterior.offsets[demo]`` for demonstration indices).
    """
    feats, offsets, dt = demo_features(demos, config, slice_name)
    seqs = _check_sequences(feats, config)
    allx = np.concatenate(seqs)
    mu = allx.mean(0)
    sd = allx.std(0)
    sd = np.where(sd > 1e-9, sd, 1.0)
    scaled = [(s - mu) / sd for s in seqs]
    if config.features == "q+qd" and config.velocity_weight != 1.0:
        j = demos.num_joints
        for s in scaled:
            s[:, j:] *= config.velocity_weight
    post = fit_arrays(
        scaled,
        config,
        key=key,
        slice_name=slice_name,
        dt=dt,
        offsets=offsets,
        standardise=False,
        progress_bar=progress_bar,
        split_merge=split_merge,
        speed=scaled_speeds(seqs, sd, config.features) if config.uses_boundary_prior else None,
    )
    w = np.ones_like(sd)
    if config.features == "q+qd":
        w[demos.num_joints :] = config.velocity_weight
    return _with_scaling(post, mu, sd / w)


def _with_scaling(post: HSMMPosterior, mu: np.ndarray, sd: np.ndarray) -> HSMMPosterior:
    import dataclasses

    return dataclasses.replace(post, feature_mean=mu, feature_scale=sd)


def fit_slices(
    demos: DemoSet, config: HSMMConfig, *, key: object, progress_bar: bool = False
) -> dict[str, HSMMPosterior]:
    """Fit one HSMM per slice of ``demos`` (in slice order), keys derived from ``key``."""
    base = _as_key(key)
    return {
        name: fit(demos, config, key=jax.random.fold_in(base, i), slice_name=name, progress_bar=progress_bar)
        for i, name in enumerate(demos.slices)
    }
