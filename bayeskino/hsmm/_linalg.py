"""Batched Cholesky factors and triangular solves that cannot hang XLA:CPU.

jaxlib 0.10's CPU LAPACK kernels split a batch of matrices over XLA's intra-op thread pool and
block until the chunks are done (``ParallelBatchMap`` in ``jaxlib/cpu/lapack_kernels.cc``). When
as many batched LAPACK calls run at once as the pool has threads (two on a 2-core machine, where
the thunk executor runs independent calls side by side), every pool thread waits for chunks
queued behind it and the process hangs with all threads idle. The AR sampler with
``ar_order=2`` on 14 features hung this way in its first sweep block (``AREmission.sample`` factors the
noise scale and inverts ``K_n`` independently); jax 0.9.2 does not hang but its sweep is 30 %
slower. These wrappers issue one LAPACK call per matrix inside a ``lax.map`` (a loop, one matrix
at a time), so no call has a batch to split.

Used where independent batched calls can meet: the AR emissions and their posterior
(:mod:`.emissions.ar`, :mod:`.ar_paired`), the segmental emissions and the collapsed evidence of the
split-merge moves. The Gaussian sampler path (its emission densities and inverse-Wishart draws)
keeps the batched calls: they form one chain of dependencies, and there the loop cost 50 %
(0.050 -> 0.075 s per sweep on the anchor data). Under ``vmap`` (``chain_method="vectorized"``)
the loop body is batched again over the chains.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["cholesky", "solve", "solve_triangular"]

Array = jax.Array


def _per_pair(fn: object, a: Array, b: Array) -> Array:
    """``fn(a_i, b_i)`` over the broadcast batch of (..., n, n) a and (..., n, k) b, one pair at a time."""
    if a.ndim == 2 and b.ndim == 2:
        return fn(a, b)
    batch = jnp.broadcast_shapes(a.shape[:-2], b.shape[:-2])

    def flat(x: Array) -> Array:
        return jnp.broadcast_to(x, (*batch, *x.shape[-2:])).reshape(-1, *x.shape[-2:])

    return jax.lax.map(lambda ab: fn(*ab), (flat(a), flat(b))).reshape(*batch, *b.shape[-2:])


def cholesky(a: Array) -> Array:
    """Lower Cholesky factors of (..., n, n) symmetric positive-definite matrices, same shape."""
    if a.ndim == 2:
        return jnp.linalg.cholesky(a)
    return jax.lax.map(jnp.linalg.cholesky, a.reshape(-1, *a.shape[-2:])).reshape(a.shape)


def solve_triangular(a: Array, b: Array, *, lower: bool, trans: int = 0) -> Array:
    """``op(a)^{-1} b`` for (..., n, n) triangular a and (..., n, k) b (batch dims broadcast).

    ``trans``: 0 solves with a, 1 with a^T (``jax.scipy.linalg.solve_triangular``'s meaning).
    """
    return _per_pair(lambda x, y: jax.scipy.linalg.solve_triangular(x, y, lower=lower, trans=trans), a, b)


def solve(a: Array, b: Array) -> Array:
    """``a^{-1} b`` for (..., n, n) a and (..., n, k) b (batch dims broadcast), LU per matrix."""
    return _per_pair(jnp.linalg.solve, a, b)
