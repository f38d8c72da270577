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


def test_improve_transfers_a_misplaced_boundary(planted):
    """The state that most often follows state i takes the last 8 frames of every such segment of i:
    one transfer of part of state j back into state i mends it."""
    from bayeskino.hsmm.relabel import frame_accuracy

    z, mover = planted
    pairs = np.concatenate([np.stack([r[:-1], r[1:]], 1)[r[:-1] != r[1:]] for r in z])
    values, counts = np.unique(pairs, axis=0, return_counts=True)
    i, j = values[np.argmax(counts)]
    start = z.copy()
    for row in start:
        for e in np.flatnonzero((row[:-1] == i) & (row[1:] == j)):
            row[max(e - 7, 0) : e + 1] = j
    moved = int(np.sum(start != z))
    assert moved >= 24, moved
    # the best transfer candidate puts the frames back, and its gain is the score's rise
    flat = mover._flat(start)
    used = np.flatnonzero(np.bincount(flat, minlength=mover.num) > 0)
    stats, em = mover.emission_scores(start)
    base = mover.score(start)
    props = mover._proposals(flat, used, np.random.default_rng(0))
    cands = mover._transfer_candidates(start, flat, used, props, stats, em, base)
    best, gain = max(cands, key=lambda c: c[1])
    assert gain > 0 and np.sum(best != z) <= moved // 4
    assert gain == pytest.approx(mover.score(best) - base, abs=0.05)  # float32 statistics: rest = all - part
    # improve() mends it (a transfer, or a split and a merge: it takes merges and splits first)
    res = mover.improve(start, np.random.default_rng(0))
    assert frame_accuracy(list(res.labels), list(z)) >= 0.99


def test_transfers_off_keeps_the_moves_of_before(planted):
    from bayeskino.hsmm.moves import SplitMerge

    z, mover = planted
    plain = SplitMerge(mover.kernel, min_frames=5, transfers=False)
    start = np.where(z == 1, 0, z)
    res = plain.improve(start, np.random.default_rng(0))
    assert res.transfers == 0 and res.splits == 1


def test_slowest_cut_proposal_splits_consecutive_movements_at_the_speed_dip():
    """Two min-jerk moves back to back (A -> B -> C, 60 samples each) in one state: the third split
    proposal cuts every segment within 2 samples of the stop at B, where the speed rank is lowest."""
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import HSMMGibbs
    from bayeskino.hsmm.moves import SplitMerge

    rng = np.random.default_rng(4)
    s = np.linspace(0.0, 1.0, 60, endpoint=False)
    mj = s**3 * (10 - 15 * s + 6 * s**2)
    a, b, c = np.array([0.0, 0.0]), np.array([2.0, 1.0]), np.array([0.5, 3.0])
    pos = np.vstack([a + mj[:, None] * (b - a), b + mj[:, None] * (c - b), np.repeat(c[None], 30, 0)])
    seqs = []
    for _ in range(3):
        p = pos + 0.002 * rng.normal(size=pos.shape)
        v = np.gradient(p, axis=0) * 20.0
        seqs.append(np.hstack([p, v]))
    x = np.stack(seqs)
    cfg = HSMMConfig(max_states=6, max_duration=150, duration_rate=0.02)
    kernel = HSMMGibbs(jnp.asarray(x, jnp.float32), jnp.full((3,), 150), cfg)
    mover = SplitMerge(kernel, min_frames=10)
    labels = np.where(np.arange(150) < 120, 0, 1)[None].repeat(3, 0).astype(np.int32)
    flat = mover._flat(labels)
    props = mover._split_proposals(flat, 0, np.random.default_rng(0))
    idx = np.flatnonzero(flat == 0)
    cut = props[-1]  # the slowest-cut proposal comes last
    for n in range(3):
        first_moved = int(np.flatnonzero(cut[n * 120 : (n + 1) * 120])[0])
        assert abs(first_moved - 60) <= 2, first_moved
    assert cut.sum() == pytest.approx(idx.size / 2, abs=6)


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
