"""The tree loop's hot helpers: SELECT_CHILD's draw without numpy's checks, and cached check points.

* :func:`choice_without_replacement` is ``rng.choice(n, size=b, replace=False, p=p)`` of
  ``numpy.random.Generator`` (numpy's own algorithm: uniforms from ``rng.random``, the CDF of
  the PMF with the drawn entries zeroed, ``searchsorted``, until b distinct entries), without
  the argument checks that cost most of its 30 µs per call. Same generator, same draws, same
  generator state after: ``tests/planning/test_sampling.py`` holds it to ``Generator.choice``.
* :class:`CheckpointCache` keeps each library variant's check points relative to its start, so
  that a candidate's check points are ``q_par + checkpoints(dq)`` instead of
  ``checkpoints(q_par + dq)``: the same configurations up to floating-point rounding (the
  check points' selection depends only on the differences along the path).
  :func:`variant_checks` keeps the variant table and its cache of the last few (space, library,
  step) queries, so that the slices of a task and the restarts of a trial share them.
"""

from __future__ import annotations

import numpy as np

from bayeskino.containers import PrimitiveLibrary, SampleSpace
from bayeskino.planning.motions import checkpoints, variant_table

__all__ = ["CheckpointCache", "choice_without_replacement", "variant_checks"]

#: How many (space, library, step) queries :func:`variant_checks` remembers.
_KEEP = 8
_RECENT: list[tuple[SampleSpace, PrimitiveLibrary, float, np.ndarray, CheckpointCache]] = []


def choice_without_replacement(rng: np.random.Generator, p: np.ndarray, size: int) -> np.ndarray:
    """``rng.choice(p.size, size=size, replace=False, p=p)``, the same draws, without its argument checks.

    Args:
        rng: the generator (advanced exactly as ``Generator.choice`` advances it).
        p: (n,) float64 probabilities summing to 1 (checked by the caller), with at least
            ``size`` positive entries.
        size: number of distinct entries to draw (>= 1).

    Returns:
        (size,) int64 entries, in drawing order.
    """
    if size == 1:  # the loop's single pass, without the copy and the bookkeeping (same uniform, same CDF)
        cdf = np.cumsum(p)
        cdf /= cdf[-1]
        return np.array([cdf.searchsorted(rng.random(), side="right")], np.int64)
    found = np.zeros(size, np.int64)
    p = np.array(p, dtype=np.float64)  # a copy: drawn entries are zeroed in it
    n_uniq = 0
    while n_uniq < size:
        x = rng.random((size - n_uniq,))
        if n_uniq > 0:
            p[found[:n_uniq]] = 0
        cdf = np.cumsum(p)
        cdf /= cdf[-1]
        new = cdf.searchsorted(x, side="right")
        if new.size > 1:
            _, first = np.unique(new, return_index=True)
            first.sort()
            new = new.take(first)
        found[n_uniq : n_uniq + new.size] = new
        n_uniq += new.size
    return found


class CheckpointCache:
    """Check points of undeformed variants, relative to their start, computed once per column.

    Args:
        step: the check resolution, rad (:func:`~bayeskino.planning.motions.checkpoints`).
    """

    def __init__(self, step: float) -> None:
        self.step = float(step)
        self._rel: dict[int, np.ndarray] = {}

    def __call__(self, q_par: np.ndarray, col: int, traj: np.ndarray) -> np.ndarray:
        """(T, J) check points of ``q_par + traj``, where ``traj`` (P, J) is column ``col``'s variant (undeformed)."""
        rel = self._rel.get(col)
        if rel is None:
            rel = self._rel[col] = checkpoints(traj, self.step)
        return q_par + rel


def variant_checks(space: SampleSpace, library: PrimitiveLibrary, step: float) -> tuple[np.ndarray, CheckpointCache]:
    """The (V, P, J) variant table of ``space`` and ``library`` and its :class:`CheckpointCache` at ``step``, memoised.

    The last few queries (by identity of the space and the library, both frozen) are kept, so
    that planning the same slice again (another trial, restart or attempt) reuses the table and
    the check points already computed.

    Args:
        space: the sample space.
        library: the primitive library it was built from.
        step: the check resolution, rad.

    Returns:
        ``(dq, cache)``; ``dq`` is read-only.

    Raises:
        SampleSpaceError: the space and the library disagree (:func:`~bayeskino.planning.motions.variant_table`).
    """
    for entry in _RECENT:
        if entry[0] is space and entry[1] is library and entry[2] == step:
            return entry[3], entry[4]
    dq = variant_table(space, library)
    dq.setflags(write=False)
    cache = CheckpointCache(step)
    _RECENT.append((space, library, float(step), dq, cache))
    del _RECENT[:-_KEEP]
    return dq, cache
