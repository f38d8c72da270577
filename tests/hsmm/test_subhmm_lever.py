"""The two-level (sub-HMM emission) lever of ``benchmarks/bench_subhmm.py``, checked by exact enumeration.

The benchmark measures a model for issue 18; its numbers mean something only if its segment
likelihoods and its sub-state draws are the model's. Both are checked here on a tiny model whose
sub-state paths can be enumerated.
"""

from __future__ import annotations

import importlib.util
import itertools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

pytest.importorskip("jax")
_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_subhmm.py"
_spec = importlib.util.spec_from_file_location("bench_subhmm", _PATH)
sub = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sub)


def _tiny(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n, t, num, s = 1, 6, 2, 2
    frame_ll = rng.normal(size=(n, t, num, s))
    log_pi0 = np.log(rng.dirichlet(np.ones(s), size=num))
    log_a = np.log(rng.dirichlet(np.ones(s), size=(num, s)))
    return frame_ll, log_pi0, log_a


def _path_log_p(ll: np.ndarray, log_pi0: np.ndarray, log_a: np.ndarray, path: tuple[int, ...]) -> float:
    """log p(x, path) of one sub-state path of a segment (ll: (d, S) of its state)."""
    out = log_pi0[path[0]] + ll[0, path[0]]
    for i in range(1, len(path)):
        out += log_a[path[i - 1], path[i]] + ll[i, path[i]]
    return float(out)


def test_segment_likelihoods_equal_the_enumerated_sum_over_sub_state_paths() -> None:
    frame_ll, log_pi0, log_a = _tiny()
    d_max = 4
    got = np.asarray(
        sub.sub_segment_log_likelihoods(jnp.asarray(frame_ll), jnp.asarray(log_pi0), jnp.asarray(log_a), d_max)
    )
    _, t, num, s = frame_ll.shape
    for start in range(t):
        for d in range(1, min(d_max, t - start) + 1):
            for k in range(num):
                ll = frame_ll[0, start : start + d, k]
                want = np.logaddexp.reduce(
                    [_path_log_p(ll, log_pi0[k], log_a[k], p) for p in itertools.product(range(s), repeat=d)]
                )
                assert got[0, start, d - 1, k] == pytest.approx(want, abs=1e-4)


def test_sub_state_draws_follow_the_enumerated_posterior_within_each_segment() -> None:
    """Chi-square of 4,000 draws of the sub-state path of a two-segment labelling (state 0 then 1)."""
    frame_ll, log_pi0, log_a = _tiny(1)
    labels = jnp.asarray([[0, 0, 0, 1, 1, 1]], jnp.int32)
    lengths = jnp.asarray([6], jnp.int32)
    draw = jax.jit(
        jax.vmap(lambda k: sub.sample_substates(k, jnp.asarray(frame_ll), jnp.asarray(log_pi0), jnp.asarray(log_a),
                                                labels, lengths)[0])
    )  # fmt: skip
    paths = np.asarray(draw(jax.random.split(jax.random.key(3), 4000)))
    # the two segments' paths are independent given the labels: test the first one's 8 paths
    first = [tuple(p) for p in paths[:, :3]]
    cand = list(itertools.product(range(2), repeat=3))
    logp = np.array([_path_log_p(frame_ll[0, :3, 0], log_pi0[0], log_a[0], p) for p in cand])
    prob = np.exp(logp - np.logaddexp.reduce(logp))
    observed = np.array([first.count(p) for p in cand])
    _, pval = stats.chisquare(observed, prob * observed.sum())
    assert pval > 1e-3  # false alarm 0.1 % with this fixed seed
    # the second segment starts afresh from pi0 of state 1 (no transition across the boundary)
    second = [tuple(p) for p in paths[:, 3:]]
    logp2 = np.array([_path_log_p(frame_ll[0, 3:, 1], log_pi0[1], log_a[1], p) for p in cand])
    prob2 = np.exp(logp2 - np.logaddexp.reduce(logp2))
    _, pval2 = stats.chisquare(np.array([second.count(p) for p in cand]), prob2 * len(second))
    assert pval2 > 1e-3


def test_positional_sub_states_cut_each_segment_in_order() -> None:
    labels = jnp.asarray([[0, 0, 0, 0, 0, 0, 1, 1, 1, 0]], jnp.int32)
    got = np.asarray(sub.positional_substates(labels, jnp.asarray([10]), 3))[0]
    np.testing.assert_array_equal(got, [0, 0, 1, 1, 2, 2, 0, 1, 2, 0])
