"""Brute-force enumeration of every segmentation of a tiny HSMM (float64 numpy oracle)."""

from __future__ import annotations

import itertools

import numpy as np
from scipy.special import logsumexp


def compositions(n: int, d_max: int, *, censored: bool) -> list[tuple[int, ...]]:
    """All ordered duration tuples summing to n with parts in 1..d_max."""
    out = []

    def rec(rem: int, acc: tuple[int, ...]) -> None:
        if rem == 0:
            out.append(acc)
            return
        for d in range(1, min(d_max, rem) + 1):
            rec(rem - d, (*acc, d))

    rec(n, ())
    return out


def segmentations(n: int, num_states: int, d_max: int, *, censored: bool = True):
    """Yield (durations, states) for every segmentation (states of neighbours may be equal)."""
    for durs in compositions(n, d_max, censored=censored):
        for states in itertools.product(range(num_states), repeat=len(durs)):
            yield durs, states


def log_joint(durs, states, log_pi, log_a, log_dur, log_surv, ll, *, censored: bool = True, boundary=None) -> float:
    """log p(y, segmentation); ``boundary`` (T,): log weight added for every segment starting at t >= 1."""
    total = log_pi[states[0]]
    t = 0
    for k, (d, j) in enumerate(zip(durs, states)):
        if k > 0 and boundary is not None:
            total += boundary[t]
        last = k == len(durs) - 1
        total += log_surv[j, d - 1] if (last and censored) else log_dur[j, d - 1]
        total += ll[t : t + d, j].sum()
        if not last:
            total += log_a[j, states[k + 1]]
        t += d
    return float(total)


def enumerate_all(log_pi, log_a, log_dur, log_surv, ll, *, censored: bool = True, boundary=None):
    """Return (list of (durs, states)), array of log joints (``boundary``: see :func:`log_joint`)."""
    n, num_states = ll.shape
    segs = list(segmentations(n, num_states, log_dur.shape[1], censored=censored))
    lj = np.array(
        [log_joint(d, s, log_pi, log_a, log_dur, log_surv, ll, censored=censored, boundary=boundary) for d, s in segs]
    )
    return segs, lj


def log_marginal(*args, censored: bool = True) -> float:
    """Marginal log-likelihood by enumeration."""
    _, lj = enumerate_all(*args, censored=censored)
    return float(logsumexp(lj))


def labels_of(durs, states) -> tuple[int, ...]:
    """Frame labels of a segmentation."""
    out: list[int] = []
    for d, s in zip(durs, states):
        out.extend([s] * d)
    return tuple(out)
