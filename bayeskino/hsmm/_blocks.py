"""The former Gibbs driver: compiled blocks of sweeps, split-merge moves on the host between them.

Kept as the reference that the ``numpyro.infer.MCMC`` driver of :func:`bayeskino.hsmm.fit_arrays`
is tested against (``driver="blocks"``: the same draws for the same key, tests/hsmm/test_mcmc.py)
and timed against (benchmarks/bench_hsmm.py). It calls the kernel's private sweep in its own
``jax.lax`` loop, so it is not how the package fits.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm.gibbs import MOVE_EVERY, MOVE_FRACTION

__all__ = ["run_blocks"]


def _map_chains(config: HSMMConfig, fn: object) -> object:
    """Map a one-chain function over the leading chain axis (``config.chain_method``)."""
    c = config.num_chains
    if config.chain_method == "vectorized":
        return jax.vmap(fn)
    if c == 1 or config.chain_method != "parallel":
        return lambda args: jax.lax.map(fn, args)
    groups = jax.local_device_count()
    while groups > 1 and c % groups:
        groups -= 1
    if groups == 1:
        return lambda args: jax.lax.map(fn, args)

    def run(args: object) -> object:
        split = jax.tree.map(lambda a: a.reshape(groups, c // groups, *a.shape[1:]), args)
        out = jax.pmap(lambda a: jax.lax.map(fn, a))(split)
        return jax.tree.map(lambda a: a.reshape(c, *a.shape[2:]), out)

    return run


def run_blocks(
    kernel: object,
    config: HSMMConfig,
    key: jax.Array,
    num_samples: int,
    state: object | None,
    labels: np.ndarray | None,
    offset0: np.ndarray | None,
    dtype: jnp.dtype,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Run the chains in compiled blocks of ``MOVE_EVERY`` sweeps; split-merge moves between warm-up blocks.

    Chains start from ``labels`` (C, N, T) (and demonstration offsets ``offset0`` (N, F)) or continue
    ``state`` (chain-stacked, without warm-up). After each warm-up block ending within
    ``MOVE_FRACTION`` of the warm-up, every chain's labelling is improved by the moves (one numpy
    generator seeded from ``key``, chains in order) and the next block's first sweep
    takes the moved labels instead of its FFBS draw.

    Returns:
        ``(draws, sampler_state)`` as :func:`bayeskino.hsmm.fit._run_mcmc`.
    """
    from bayeskino.hsmm.fit import _moves_seed, _state_to_numpy

    c, thin = config.num_chains, config.thinning
    split_merge = kernel.split_merge

    def one_block(args: tuple) -> tuple:
        st, count, given, use = args
        buf = jax.tree.map(lambda a: jnp.zeros((MOVE_EVERY, *a.shape), a.dtype), st.draw)

        def body(i: jax.Array, carry: tuple) -> tuple:
            s, b = carry
            s = kernel._sweep_impl(s, given, use & (i == 0))
            return s, jax.tree.map(lambda bb, d: bb.at[i].set(d), b, s.draw)

        return jax.lax.fori_loop(0, count, body, (st, buf))

    block = jax.jit(_map_chains(config, one_block))
    n, t_max, _ = kernel.x.shape
    use = np.zeros((c,), bool)
    if state is not None:
        labels = np.zeros((c, n, t_max), np.int32)
        num_warmup = 0
    else:
        state = jax.jit(_map_chains(config, kernel.start_state))(jax.random.split(key, c))
        if offset0 is not None:
            offset = jnp.broadcast_to(jnp.asarray(offset0, dtype), (c, *offset0.shape))
            state = state._replace(params=state.params._replace(offset=offset))
        use[:] = True
        num_warmup = config.num_warmup
    mover = None
    moves = np.zeros((c, 3), np.int64)
    rng = np.random.default_rng(_moves_seed(key))
    done, move_s = 0, 0.0
    while done < num_warmup:
        count = min(MOVE_EVERY, num_warmup - done)
        state, _ = block((state, jnp.full((c,), count, jnp.int32), jnp.asarray(labels), jnp.asarray(use)))
        use[:] = False
        done += count
        if split_merge and done <= MOVE_FRACTION * num_warmup:
            if mover is None:
                from bayeskino.hsmm.moves import SplitMerge

                mover = SplitMerge(kernel)
            jax.block_until_ready(state)
            t0 = time.perf_counter()
            cur = np.maximum(np.asarray(state.draw.states), 0).astype(np.int32)
            offs = np.asarray(state.params.offset) if config.uses_offsets else None
            for ci in range(c):
                res = mover.improve(cur[ci], rng, offset=None if offs is None else jnp.asarray(offs[ci]))
                labels[ci] = res.labels
                moves[ci] += (res.merges, res.splits, res.transfers)
            use[:] = True
            move_s += time.perf_counter() - t0
    if use.any():  # no warm-up sweep took the starting labels (num_warmup = 0): one sweep, not kept
        state, _ = block((state, jnp.ones((c,), jnp.int32), jnp.asarray(labels), jnp.asarray(use)))
        use[:] = False
    total = num_samples * thin
    parts = []
    done = 0
    while done < total:
        count = min(MOVE_EVERY, total - done)
        state, buf = block((state, jnp.full((c,), count, jnp.int32), jnp.asarray(labels), jnp.asarray(use)))
        use[:] = False
        parts.append(jax.tree.map(lambda a, k=count: np.asarray(a[:, :k]), jax.device_get(buf)))
        done += count
    draws = {}
    for name in type(state.draw)._fields:
        full = np.concatenate([getattr(p, name) for p in parts], axis=1)
        draws[name] = full[:, thin - 1 :: thin]
    last = _state_to_numpy(jax.block_until_ready(state))
    last["moves"] = moves
    last["moves_s"] = np.asarray(move_s)
    return draws, last
