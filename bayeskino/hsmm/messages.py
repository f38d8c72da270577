"""Explicit-duration HSMM message passing in pure JAX (log space; imports only ``jax``).

Conventions (0-based, half-open segments ``[s, e)``), for one sequence of length ``n``:

* ``log_likelihoods[t, j]``: emission log density of observation ``t`` under state ``j``, (T, L).
* ``log_duration[j, d-1]``: log P(duration = d | state j), d = 1..D, (L, D).
* ``log_survival[j, d-1]``: log P(duration >= d | state j), (L, D); used by the right-censored last
  segment (``censored=True``), which may be cut off by the end of the sequence.
* ``log_transition[i, j]``: log P(next segment j | segment i), (L, L); zero diagonal for an HSMM
  (``-inf`` in log space) although the code accepts any matrix.
* ``log_initial[j]``: log P(first segment j), (L,).

The forward recursion works with ``G[s, j] = log p(y[:s], segment j starts at s) - C[s, j]``, where
``C`` is the cumulative sum of emission log densities, so that the segment ending at ``e``
costs ``a[e, j] = C[e, j] + logsumexp_d(G[e-d, j] + log_duration[j, d-1])``: an O(D L) window per
step and no (T, D, L) tensor. The window of ``G`` rides in the carry of ``lax.scan``.

Backward sampling (and the Viterbi backtrack) chooses one segment at a time from the stored
forward messages, in two stages: its state from ``log_end`` and the transition into the next
segment (O(L)), then its duration from that state's column of ``G`` (O(D)).

Every function is written for one sequence; ``jax.vmap`` batches them over padded sequences
(pass ``length`` per sequence; positions past ``length`` are ignored).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

__all__ = [
    "HSMMBackward",
    "HSMMFiltered",
    "HSMMSample",
    "hsmm_backward",
    "hsmm_filter",
    "hsmm_log_likelihood",
    "hsmm_sample",
    "hsmm_viterbi",
]

Array = jax.Array


class HSMMFiltered(NamedTuple):
    """Forward messages of one sequence.

    Attributes:
        log_likelihood: () log marginal likelihood of ``y[:length]``.
        log_start: (T, L) ``G[s, j] = log p(y[:s], segment j starts at s) - C[s, j]``.
        log_end: (T, L) ``log p(y[:e], a segment of j ends at e)`` at row ``e - 1``.
        cumulative: (T + 1, L) ``C[e, j] = sum_{t < e} log_likelihoods[t, j]`` (row-centred).
        offset: (T + 1,) the per-step constants removed from ``log_likelihoods`` (cumulative).
    """

    log_likelihood: Array
    log_start: Array
    log_end: Array
    cumulative: Array
    offset: Array


class HSMMBackward(NamedTuple):
    """Backward messages of one (unpadded) sequence.

    Attributes:
        log_beta_end: (T + 1, L) ``log p(y[e:] | a segment of i ended at e)``; row T is 0.
        log_beta_start: (T, L) ``log p(y[s:] | a segment of j starts at s)``.
    """

    log_beta_end: Array
    log_beta_start: Array


class HSMMSample(NamedTuple):
    """A segmentation drawn (or decoded) backward from the forward messages.

    Attributes:
        states: (T,) int32 state of every time step (``-1`` past ``length``).
        seg_state: (T,) int32 state of segment ``k`` in time order (``-1`` for unused slots).
        seg_start: (T,) int32 first sample of segment ``k``.
        seg_length: (T,) int32 observed length of segment ``k`` (0 for unused slots).
        num_segments: () int32 number of segments.
    """

    states: Array
    seg_state: Array
    seg_start: Array
    seg_length: Array
    num_segments: Array


def _lse(x: Array, axis: int | tuple[int, ...]) -> Array:
    """Logsumexp that returns ``-inf`` (not NaN) when every entry is ``-inf``."""
    m = jnp.max(x, axis=axis, keepdims=True)
    m = jnp.where(jnp.isfinite(m), m, 0.0)
    return jnp.squeeze(m, axis=axis) + jnp.log(jnp.sum(jnp.exp(x - m), axis=axis))


def _max(x: Array, axis: int | tuple[int, ...]) -> Array:
    return jnp.max(x, axis=axis)


def _forward(
    log_initial: Array,
    log_transition: Array,
    log_duration: Array,
    log_survival: Array,
    log_likelihoods: Array,
    length: Array | int | None,
    censored: bool,
    reduce: object,
    log_boundary: Array | None = None,
) -> HSMMFiltered:
    """Batched time-major forward pass: ``log_likelihoods`` (N, T, L), ``length`` (N,) or None.

    ``log_boundary`` (N, T) or None: a segment that starts at ``s >= 1`` adds ``log_boundary[:, s]``.
    """
    num_seq, t_max, num_states = log_likelihoods.shape
    d_max = log_duration.shape[1]
    dtype = log_likelihoods.dtype
    n = jnp.broadcast_to(jnp.asarray(t_max if length is None else length, jnp.int32), (num_seq,))
    valid = jnp.arange(t_max)[None, :] < n[:, None]
    ll = jnp.where(valid[..., None], log_likelihoods, 0.0)
    # Centre every row: keeps C small in float32 and cancels in every sampling weight.
    row_max = jnp.max(ll, axis=2)
    row_max = jnp.where(jnp.isfinite(row_max), row_max, 0.0)
    ll = ll - row_max[..., None]
    cum = jnp.concatenate([jnp.zeros((num_seq, 1, num_states), dtype), jnp.cumsum(ll, axis=1)], axis=1)
    offset = jnp.concatenate([jnp.zeros((num_seq, 1), dtype), jnp.cumsum(row_max, axis=1)], axis=1)
    log_tr = log_transition.astype(dtype)
    g0 = jnp.broadcast_to(log_initial.astype(dtype), (num_seq, num_states))
    # Circular window, duration-major with the sequences and states flattened into one minor axis
    # (N L): G[s] lives in row s mod D; the duration table is rotated to match, using
    # rev2[(-e) mod D + q] = duration of the segment [(e-1-q) mod D .. e) for row q.
    rev = jnp.tile(log_duration.T.astype(dtype)[::-1], (1, num_seq))  # (D, N L)
    rev2 = jnp.concatenate([rev, rev], axis=0)  # (2D, N L)
    window0 = jnp.full((d_max, num_seq * num_states), -jnp.inf, dtype).at[0].set(g0.reshape(-1))

    def step(carry: tuple[Array, Array], inputs: tuple[Array, Array]) -> tuple[tuple, tuple[Array, Array]]:
        window, e = carry
        c_e, b_e = inputs
        dur_e = lax.dynamic_slice_in_dim(rev2, (-e) % d_max, d_max, axis=0)
        a_e = c_e + reduce(window + dur_e, 0).reshape(num_seq, num_states)  # a segment of j ends at e
        start_e = reduce(a_e[:, :, None] + log_tr[None], 1)  # (N, L) a segment of j starts at e
        if b_e is not None:
            start_e = start_e + b_e[:, None]
        g_e = start_e - c_e
        window = lax.dynamic_update_slice_in_dim(window, g_e.reshape(1, -1), e % d_max, axis=0)
        return (window, e + 1), (a_e, g_e)

    cum_tm = jnp.swapaxes(cum[:, 1:], 0, 1)  # (T, N, L)
    # step e (1..T) starts segments at e: it reads log_boundary[:, e] (nothing starts at T)
    b_tm = None  # no boundary prior: nothing scanned, nothing added
    if log_boundary is not None:
        lb = jnp.where(valid, log_boundary.astype(dtype), 0.0)
        b_tm = jnp.swapaxes(jnp.concatenate([lb[:, 1:], jnp.zeros((num_seq, 1), dtype)], axis=1), 0, 1)
    _, (log_end, g_rest) = lax.scan(step, (window0, jnp.asarray(1, jnp.int32)), (cum_tm, b_tm))
    log_end = jnp.swapaxes(log_end, 0, 1)
    g_rest = jnp.swapaxes(g_rest, 0, 1)
    log_start = jnp.concatenate([g0[:, None], g_rest[:, :-1]], axis=1)  # (N, T, L), rows s = 0..T-1
    end_table = log_survival.T.astype(dtype) if censored else log_duration.T.astype(dtype)

    def total_one(log_start_n: Array, cum_n: Array, offset_n: Array, n_n: Array) -> Array:
        last = _window(log_start_n, n_n, d_max)  # (D, L), row k is s = n - 1 - k
        c_n = lax.dynamic_index_in_dim(cum_n, n_n, 0, keepdims=False)
        return reduce(c_n[None, :] + last + end_table, (0, 1)) + lax.dynamic_index_in_dim(
            offset_n, n_n, 0, keepdims=False
        )

    total = jax.vmap(total_one)(log_start, cum, offset, n)
    return HSMMFiltered(total, log_start, log_end, cum, offset)


def _batched(fn_name: str, log_likelihoods: Array, length: Array | int | None) -> tuple[Array, Array | None, bool]:
    """Add a batch axis to a single (T, L) sequence; return (lls (N,T,L), lengths, was_single)."""
    if log_likelihoods.ndim == 2:
        ln = None if length is None else jnp.reshape(jnp.asarray(length, jnp.int32), (1,))
        return log_likelihoods[None], ln, True
    if log_likelihoods.ndim != 3:
        raise ValueError(f"{fn_name}: log_likelihoods must be (T, L) or (N, T, L), got {log_likelihoods.shape}.")
    return log_likelihoods, length, False


def _batched_boundary(log_boundary: Array | None, single: bool) -> Array | None:
    """(N, T) boundary weights (a (T,) vector for one sequence gains the batch axis), or None."""
    if log_boundary is None:
        return None
    lb = jnp.asarray(log_boundary)
    return lb[None] if single and lb.ndim == 1 else lb


def _unbatch(tree: object, single: bool) -> object:
    return jax.tree_util.tree_map(lambda x: x[0], tree) if single else tree


def _window(log_start: Array, e: Array, d_max: int) -> Array:
    """Rows ``s = e-1, e-2, ..., e-D`` of ``log_start`` (``-inf`` where ``s < 0``), shape (D, L)."""
    num_states = log_start.shape[1]
    pad = jnp.full((d_max, num_states), -jnp.inf, log_start.dtype)
    padded = jnp.concatenate([pad, log_start], axis=0)  # row s + D holds s
    rows = lax.dynamic_slice_in_dim(padded, e, d_max, axis=0)  # s = e - D .. e - 1
    return rows[::-1]


def hsmm_filter(
    log_initial: Array,
    log_transition: Array,
    log_duration: Array,
    log_survival: Array,
    log_likelihoods: Array,
    *,
    length: Array | int | None = None,
    censored: bool = True,
    log_boundary: Array | None = None,
) -> HSMMFiltered:
    """Forward filter of an explicit-duration HSMM in log space.

    Args:
        log_initial: (L,) log initial-state probabilities.
        log_transition: (L, L) log transition matrix (rows: from-state).
        log_duration: (L, D) log duration pmf, column ``d - 1`` for duration ``d`` samples.
        log_survival: (L, D) log P(duration >= d); read only when ``censored``.
        log_likelihoods: (T, L) emission log densities of one sequence, or (N, T, L) for a batch
            of padded sequences (one time-major scan for all); the dtype sets the precision.
        length: valid samples per sequence, () or (N,) ints ``<= T``; ``None`` means ``T``.
        censored: the last segment is right-censored (may continue past the end).
        log_boundary: (T,) or (N, T) log weight of a segment boundary before each sample: a segment
            that starts at ``s >= 1`` multiplies the joint by ``exp(log_boundary[s])`` (the
            boundary prior of :mod:`bayeskino.hsmm.boundaries`); None adds nothing.

    Returns:
        :class:`HSMMFiltered` (with a leading N axis for batched input); ``log_likelihood`` is the
        marginal log-likelihood of ``y[:length]``.
    """
    ll, ln, single = _batched("hsmm_filter", log_likelihoods, length)
    lb = _batched_boundary(log_boundary, single)
    out = _forward(log_initial, log_transition, log_duration, log_survival, ll, ln, censored, _lse, lb)
    return _unbatch(out, single)


def hsmm_log_likelihood(
    log_initial: Array,
    log_transition: Array,
    log_duration: Array,
    log_survival: Array,
    log_likelihoods: Array,
    *,
    length: Array | int | None = None,
    censored: bool = True,
    log_boundary: Array | None = None,
) -> Array:
    """Marginal log-likelihood only (see :func:`hsmm_filter`); differentiable, for ``numpyro.factor``.

    Returns:
        () for one sequence, (N,) for a batch.
    """
    return hsmm_filter(
        log_initial,
        log_transition,
        log_duration,
        log_survival,
        log_likelihoods,
        length=length,
        censored=censored,
        log_boundary=log_boundary,
    ).log_likelihood


def _backtrack(
    filt: HSMMFiltered,
    log_transition: Array,
    log_duration: Array,
    log_survival: Array,
    length: Array,
    censored: bool,
    choose: object,
    reduce: object,
    key: Array,
) -> HSMMSample:
    """Walk back from the end of one sequence, choosing one segment (state, duration) at a time.

    Each segment is drawn in two stages from the forward messages, ``p(j | e, next) ∝
    a[e, j] P[j, next]`` (``a`` is the filter's ``log_end``) and then ``p(d | j, e) ∝
    G[e - d, j] p_j(d)``: O(L + D) work per segment instead of O(L D) for the joint.
    """
    t_max, num_states = filt.log_start.shape
    d_max = log_duration.shape[1]
    dtype = filt.log_start.dtype
    # Tables with the durations reversed, so that slot q of a window is the segment [e - D + q, e).
    dur_rev = log_duration.astype(dtype)[:, ::-1]
    end_rev = log_survival.astype(dtype)[:, ::-1] if censored else dur_rev
    log_tr_t = log_transition.astype(dtype).T  # row j: P[:, j]
    dur_of_slot = jnp.arange(d_max, 0, -1, dtype=jnp.int32)
    # Column D + s of the state-major, left-padded copy holds G[s]: contiguous windows per state.
    padded_t = jnp.concatenate([jnp.full((num_states, d_max), -jnp.inf, dtype), filt.log_start.T], axis=1)
    n = length.astype(jnp.int32)
    # The last segment ends at n under the end table (survival when censored): a[n] recomputed.
    c_n = lax.dynamic_index_in_dim(filt.cumulative, n, 0, keepdims=False)
    last = lax.dynamic_slice_in_dim(padded_t, n, d_max, axis=1) + end_rev  # (L, D)
    a_last = c_n + reduce(jnp.where(dur_of_slot <= n, last, -jnp.inf), 1)
    # Two uniforms per segment, drawn up front (at most one segment per sample).
    uniforms = jax.random.uniform(key, (t_max, 2), dtype)

    def body(carry: tuple) -> tuple:
        e, nxt, k, marker = carry
        u = lax.dynamic_index_in_dim(uniforms, k, 0, keepdims=False)
        is_last = nxt < 0
        a_e = lax.dynamic_index_in_dim(filt.log_end, jnp.maximum(e - 1, 0), 0, keepdims=False)
        trans = lax.dynamic_index_in_dim(log_tr_t, jnp.maximum(nxt, 0), 0, keepdims=False)
        j = choose(u[0], jnp.where(is_last, a_last, a_e + trans)).astype(jnp.int32)
        window = lax.dynamic_slice(padded_t, (j, e), (1, d_max))[0]
        table = jnp.where(
            is_last,
            lax.dynamic_index_in_dim(end_rev, j, 0, keepdims=False),
            lax.dynamic_index_in_dim(dur_rev, j, 0, keepdims=False),
        )
        w = jnp.where(dur_of_slot <= e, window + table, -jnp.inf)
        s = e - lax.dynamic_index_in_dim(dur_of_slot, choose(u[1], w), 0, keepdims=False)
        marker = marker.at[s].set(j + 1)
        return s, j, k + 1, marker

    init = (n, jnp.asarray(-1, jnp.int32), jnp.asarray(0, jnp.int32), jnp.zeros((t_max,), jnp.int32))
    _, _, num, marker = lax.while_loop(lambda c: c[0] > 0, body, init)
    # marker[s] = state + 1 where a segment starts at s: labels by forward fill, segments in order.
    pos = jnp.arange(t_max, dtype=jnp.int32)
    starts = marker > 0
    idx = lax.cummax(jnp.where(starts, pos, 0))
    valid = pos < n
    states = jnp.where(valid, marker[idx] - 1, -1)
    seg = jnp.where(valid, jnp.cumsum(starts.astype(jnp.int32)) - 1, t_max)  # out of range -> dropped
    seg_at_start = jnp.where(starts, seg, t_max)
    seg_state = jnp.full((t_max,), -1, jnp.int32).at[seg_at_start].set(marker - 1, mode="drop")
    seg_start = jnp.zeros((t_max,), jnp.int32).at[seg_at_start].set(pos, mode="drop")
    seg_len = jnp.zeros((t_max,), jnp.int32).at[seg].add(1, mode="drop")
    return HSMMSample(states.astype(jnp.int32), seg_state, seg_start, seg_len, num)


def _inverse_cdf(p: Array, target: Array) -> Array:
    """First index whose cumulative mass (a triangular product, no scan) exceeds ``target``, (n,) p."""
    n = p.shape[0]
    c = p @ jnp.triu(jnp.ones((n, n), p.dtype))
    # Rounding may leave target at or past the total: never return an index of zero mass.
    last = jnp.max(jnp.where(p > 0, jnp.arange(n), 0))
    return jnp.minimum(jnp.sum(c <= target), last)


def _sample_choice(u: Array, logits: Array) -> Array:
    """One categorical draw by inverse CDF from a uniform ``u`` in [0, 1).

    Long vectors go in two levels (blocks of ``b ~ sqrt(n)``: block, then index in the block),
    which keeps the cumulative sums small products instead of a scan.
    """
    n = logits.shape[0]
    p = jnp.exp(logits - jnp.max(logits))
    if n <= 32:
        return _inverse_cdf(p, u * jnp.sum(p))
    b = math.isqrt(n - 1) + 1
    blocks = jnp.pad(p, (0, b * b - n)).reshape(b, b)
    sums = jnp.sum(blocks, axis=1)
    k = _inverse_cdf(sums, u * jnp.sum(sums))
    before = jnp.sum(jnp.where(jnp.arange(b) < k, sums, 0.0))
    row = lax.dynamic_index_in_dim(blocks, k, 0, keepdims=False)
    return k * b + _inverse_cdf(row, u * jnp.sum(sums) - before)


def _argmax_choice(u: Array, logits: Array) -> Array:
    del u
    return jnp.argmax(logits)


def _decode(
    filt: HSMMFiltered,
    log_transition: Array,
    log_duration: Array,
    log_survival: Array,
    length: Array | int | None,
    censored: bool,
    choose: object,
    reduce: object,
    key: Array,
) -> HSMMSample:
    num_seq, t_max, _ = filt.log_start.shape
    n = jnp.broadcast_to(jnp.asarray(t_max if length is None else length, jnp.int32), (num_seq,))
    keys = jax.random.split(key, num_seq)

    def one(f: HSMMFiltered, n_n: Array, k_n: Array) -> HSMMSample:
        return _backtrack(f, log_transition, log_duration, log_survival, n_n, censored, choose, reduce, k_n)

    return jax.vmap(one)(filt, n, keys)


def hsmm_sample(
    key: Array,
    log_initial: Array,
    log_transition: Array,
    log_duration: Array,
    log_survival: Array,
    log_likelihoods: Array,
    *,
    length: Array | int | None = None,
    censored: bool = True,
    log_boundary: Array | None = None,
) -> tuple[HSMMSample, Array]:
    """Forward-filter backward-sample one segmentation per sequence from its exact posterior.

    Args:
        key: JAX PRNG key.
        log_initial, log_transition, log_duration, log_survival, log_likelihoods: as in :func:`hsmm_filter`
            (one (T, L) sequence or an (N, T, L) batch).
        length, censored, log_boundary: as in :func:`hsmm_filter`.

    Returns:
        ``(sample, log_likelihood)``: the drawn segmentation(s) and the marginal log-likelihood(s).
    """
    ll, ln, single = _batched("hsmm_sample", log_likelihoods, length)
    lb = _batched_boundary(log_boundary, single)
    filt = _forward(log_initial, log_transition, log_duration, log_survival, ll, ln, censored, _lse, lb)
    smp = _decode(filt, log_transition, log_duration, log_survival, ln, censored, _sample_choice, _lse, key)
    return _unbatch((smp, filt.log_likelihood), single)


def hsmm_viterbi(
    log_initial: Array,
    log_transition: Array,
    log_duration: Array,
    log_survival: Array,
    log_likelihoods: Array,
    *,
    length: Array | int | None = None,
    censored: bool = True,
    log_boundary: Array | None = None,
) -> tuple[HSMMSample, Array]:
    """Most probable segmentation (max-product forward, argmax backtrack).

    Args:
        log_initial, log_transition, log_duration, log_survival, log_likelihoods: as in :func:`hsmm_filter`.
        length, censored, log_boundary: as in :func:`hsmm_filter`.

    Returns:
        ``(segmentation, log_joint)``: the MAP segmentation(s) and the log joint density with ``y``.
    """
    ll, ln, single = _batched("hsmm_viterbi", log_likelihoods, length)
    lb = _batched_boundary(log_boundary, single)
    filt = _forward(log_initial, log_transition, log_duration, log_survival, ll, ln, censored, _max, lb)
    smp = _decode(
        filt, log_transition, log_duration, log_survival, ln, censored, _argmax_choice, _max, jax.random.key(0)
    )
    return _unbatch((smp, filt.log_likelihood), single)


def hsmm_backward(
    log_initial: Array,
    log_transition: Array,
    log_duration: Array,
    log_survival: Array,
    log_likelihoods: Array,
    *,
    censored: bool = True,
) -> HSMMBackward:
    """Backward messages of one unpadded sequence (reverse scan with an O(D L) window).

    ``logsumexp_j(log_initial[j] + log_beta_start[0, j])`` is the marginal log-likelihood, and
    ``filtered.log_end[e-1] + log_beta_end[e]`` is ``log p(y, a segment of i ends at e)``.

    Args:
        log_initial: (L,) unused except for shape checks (kept for a uniform signature).
        log_transition, log_duration, log_survival, log_likelihoods, censored: as in
            :func:`hsmm_filter`.

    Returns:
        :class:`HSMMBackward`.
    """
    del log_initial
    t_max, num_states = log_likelihoods.shape
    d_max = log_duration.shape[1]
    dtype = log_likelihoods.dtype
    ll = log_likelihoods
    row_max = jnp.max(ll, axis=1)
    ll = ll - row_max[:, None]
    # Reverse cumulative sums R[s] = sum_{t >= s} ll[t]; a segment [s, s + d) costs R[s] - R[s + d].
    rev = jnp.concatenate([jnp.cumsum(ll[::-1], axis=0)[::-1], jnp.zeros((1, num_states), dtype)], axis=0)
    off = jnp.concatenate([jnp.cumsum(row_max[::-1])[::-1], jnp.zeros((1,), dtype)])
    dur_t = log_duration.T.astype(dtype)
    surv_t = log_survival.T.astype(dtype)
    log_tr = log_transition.astype(dtype)
    neg_inf = jnp.asarray(-jnp.inf, dtype)
    # H[e, j] = log_beta_end[e, j] - R[e, j]; a segment [s, s + d) then costs R[s] + H[s + d] + dur.
    window0 = jnp.full((d_max, num_states), neg_inf, dtype).at[0].set(jnp.zeros((num_states,), dtype))
    ks = jnp.arange(d_max)

    def step(window: Array, s: Array) -> tuple[Array, tuple[Array, Array]]:
        r_s = rev[s]
        terms = window + dur_t  # row k: duration k + 1, ending at s + 1 + k (window row k is H[s + 1 + k])
        if censored:
            reach_end = ((s + 1 + ks) == t_max)[:, None]
            terms = jnp.where(reach_end, surv_t + window, terms)
        beta_start = r_s + _lse(terms, 0)  # (L,)
        beta_end_s = _lse(log_tr + beta_start[None, :], 1)  # (L,) a segment of i ended at s
        window = jnp.concatenate([(beta_end_s - r_s)[None], window[:-1]], axis=0)
        return window, (beta_start, beta_end_s)

    _, (b_start, b_end) = lax.scan(step, window0, jnp.arange(t_max - 1, -1, -1))
    # Rows come out for s = T-1 .. 0; restore time order and the removed row offsets.
    b_start = b_start[::-1] + off[:-1, None]
    b_end = jnp.concatenate([b_end[::-1] + off[:-1, None], jnp.zeros((1, num_states), dtype)], axis=0)
    return HSMMBackward(b_end, b_start)
