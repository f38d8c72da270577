"""Warm-up split-merge moves: the collapsed score prefers the planted segmentation, and greedy moves
repair a merged and a split state."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from bayeskino.containers.hsmm import HSMMConfig

CFG = HSMMConfig(max_states=8, max_duration=60, duration_rate=0.1)


@pytest.fixture(scope="module")
def planted():
    """4 states, well-separated 3-d means, segments of 15-30 frames, 3 sequences of 240 frames."""
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import HSMMGibbs
    from bayeskino.hsmm.moves import SplitMerge

    rng = np.random.default_rng(3)
    means = rng.normal(size=(4, 3)) * 3.0
    xs, zs = [], []
    for _ in range(3):
        z = []
        s = int(rng.integers(4))
        while len(z) < 240:
            z += [s] * int(rng.integers(15, 31))
            s = int((s + rng.integers(1, 4)) % 4)
        z = np.array(z[:240])
        xs.append(means[z] + 0.5 * rng.normal(size=(240, 3)))
        zs.append(z)
    x, z = np.stack(xs), np.stack(zs).astype(np.int32)
    kernel = HSMMGibbs(jnp.asarray(x, jnp.float32), jnp.full((3,), 240), CFG)
    return z, SplitMerge(kernel, min_frames=5)


def test_score_prefers_truth(planted):
    z, mover = planted
    merged = np.where(z == 1, 0, z)
    split = np.where((z == 2) & (np.arange(3)[:, None] == 0), 5, z)
    truth = mover.score(z)
    assert truth > mover.score(merged) + 50.0
    assert truth > mover.score(split) + 5.0
    # the segment-level merge agrees with relabelling the frames
    seg = mover.merged_segments(*mover.segments(z), 0, 1)
    assert mover.segment_score(*seg) == pytest.approx(mover.structure_score(merged), abs=1e-9)


@pytest.mark.parametrize("case", ["merged", "split"])
def test_improve_repairs(planted, case):
    from bayeskino.hsmm.relabel import frame_accuracy

    z, mover = planted
    if case == "merged":
        start = np.where(z == 1, 0, z)
    else:
        start = np.where((z == 2) & (np.arange(3)[:, None] == 0), 5, z)
    res = mover.improve(start, np.random.default_rng(0))
    assert res.gain > 0
    assert (res.splits, res.merges) == ((1, 0) if case == "merged" else (0, 1))
    assert frame_accuracy(list(res.labels), list(z)) >= 0.99
    # at the truth no move raises the score
    again = mover.improve(res.labels, np.random.default_rng(1))
    assert again.merges == again.splits == 0


def test_changepoint_labels_cut_at_speed_minima_and_cluster_by_place():
    """Min-jerk point-to-point moves between three goals (A -> B -> C -> A -> B), each 60 samples,
    noisy: the cuts land at the stops (within 3 samples) and moves to the same goal share a label."""
    from bayeskino.hsmm.moves import changepoint_labels

    rng = np.random.default_rng(0)
    goals = np.array([[0.0, 0.0], [2.0, 1.0], [0.5, 3.0]])
    order = [0, 1, 2, 0, 1]
    s = np.linspace(0.0, 1.0, 60, endpoint=False)
    mj = s**3 * (10 - 15 * s + 6 * s**2)
    seqs = []
    for _ in range(3):
        parts = [goals[a] + mj[:, None] * (goals[b] - goals[a]) for a, b in itertools.pairwise(order)]
        seqs.append(np.vstack(parts) + 0.002 * rng.normal(size=(240, 2)))
    labels = changepoint_labels(seqs, 3, seed=1)
    for lab in labels:
        cuts = np.flatnonzero(np.diff(lab)) + 1
        assert cuts.size == 3, cuts
        np.testing.assert_allclose(cuts, [60, 120, 180], atol=3)
        assert len({int(lab[30]), int(lab[90]), int(lab[150])}) == 3
        assert lab[210] == lab[30]  # the 1st and 4th moves are both A -> B
    assert len({int(lab[30]) for lab in labels}) == 1  # the same move gets the same label in every sequence


def test_init_changepoints_config_range():
    from bayeskino.errors import ConfigError

    with pytest.raises(ConfigError, match="init_changepoints"):
        HSMMConfig(num_chains=2, init_changepoints=3)
