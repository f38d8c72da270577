"""Label switching: map every posterior draw onto a reference segmentation (numpy only).

Each draw's labels are permuted by the one-to-one matching that maximises the number of frames
on which the draw agrees with the reference (Hungarian algorithm on the (L, L) co-occupancy).
The reference itself is renumbered ``0..K_used-1`` in order of first appearance, so state 0 is
the state that starts the first sequence.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["co_occupancy", "frame_accuracy", "match_permutation", "reference_order", "relabel_draws"]


def co_occupancy(labels: np.ndarray, reference: np.ndarray, num_states: int) -> np.ndarray:
    """(L, L) counts ``C[a, b]`` of frames with label ``a`` in ``labels`` and ``b`` in ``reference``.

    Args:
        labels: (..., T) int labels (negative entries = padding, ignored).
        reference: same shape as ``labels``.
        num_states: L.
    """
    a = np.asarray(labels).ravel()
    b = np.asarray(reference).ravel()
    ok = (a >= 0) & (b >= 0)
    return np.bincount(a[ok] * num_states + b[ok], minlength=num_states * num_states).reshape(num_states, num_states)


def match_permutation(labels: np.ndarray, reference: np.ndarray, num_states: int) -> np.ndarray:
    """Permutation ``perm`` (L,) with ``perm[old] = new`` maximising agreement with ``reference``."""
    cost = co_occupancy(labels, reference, num_states)
    rows, cols = linear_sum_assignment(-cost)
    perm = np.empty(num_states, np.int64)
    perm[rows] = cols
    return perm


def reference_order(reference: list[np.ndarray], num_states: int) -> np.ndarray:
    """Permutation renumbering states by first appearance (sequence by sequence); unused go last."""
    seen: list[int] = []
    for r in reference:
        for s in np.asarray(r)[np.r_[True, np.diff(r) != 0]]:
            if int(s) >= 0 and int(s) not in seen:
                seen.append(int(s))
    rest = [s for s in range(num_states) if s not in seen]
    perm = np.empty(num_states, np.int64)
    perm[np.array(seen + rest, np.int64)] = np.arange(num_states)
    return perm


def relabel_draws(states: list[np.ndarray], reference: list[np.ndarray], num_states: int) -> np.ndarray:
    """Per draw, the permutation onto the reference labels.

    Args:
        states: per sequence, (C, D, T_n) int labels.
        reference: per sequence, (T_n,) reference labels (already in their final numbering).
        num_states: L.

    Returns:
        (C, D, L) permutations, ``perm[c, d, old] = new``.
    """
    c, d = states[0].shape[:2]
    ref = np.concatenate([np.asarray(r) for r in reference])
    out = np.empty((c, d, num_states), np.int64)
    for i in range(c):
        for j in range(d):
            lab = np.concatenate([np.asarray(s[i, j]) for s in states])
            out[i, j] = match_permutation(lab, ref, num_states)
    return out


def frame_accuracy(labels: list[np.ndarray], truth: list[np.ndarray]) -> float:
    """Fraction of frames on which ``labels`` agree with ``truth`` after optimal one-to-one matching.

    Args:
        labels: per sequence, (T_n,) int labels.
        truth: per sequence, (T_n,) int ground-truth labels (any label set).

    Returns:
        Accuracy in [0, 1]; extra predicted states (more than truth has) count as errors.
    """
    a = np.concatenate([np.asarray(x, np.int64) for x in labels])
    b = np.concatenate([np.asarray(x, np.int64) for x in truth])
    n = int(max(a.max(), b.max())) + 1
    cost = co_occupancy(a, b, n)
    rows, cols = linear_sum_assignment(-cost)
    return float(cost[rows, cols].sum() / a.size)
