"""P(k, j | i) = Ŝ_{k,j} T(i, k): rows sum to 1, pruning, dead ends, start/finishing sets."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _toys import PLACE_REF, PLACE_T, PLACE_TYPES, REACH_REF, REACH_T, REACH_TYPES, SHAKE, make_library, make_posterior

from bayeskino.errors import SampleSpaceError
from bayeskino.planning import build_sample_space, default_p_min, path_log_prob, required_states


@pytest.fixture(scope="module")
def reach():
    return make_posterior("pick", REACH_T, REACH_REF, seed=0), make_library("pick", REACH_TYPES, seed=1)


def _manual(post, lib, p_min):
    """Eq. (3) by hand, every draw, in the flattened column order (type-major, index order)."""
    st = np.array(lib.states)
    t = post.flat("transition")[:, st][:, :, st]
    t = t / t.sum(-1, keepdims=True)
    cols = [(ki, v) for ki, s in enumerate(st) for v in lib.variants_of(int(s))]
    sc = {ki: np.array([v.score for _, v in cols if _ == ki]) for ki in range(st.size)}
    shat = np.concatenate([sc[ki] / sc[ki].sum() for ki in range(st.size)])
    kcol = np.array([ki for ki, _ in cols])
    raw = t[:, :, kcol] * shat
    pruned = np.where(raw <= p_min, 0.0, raw)
    return raw, pruned / pruned.sum(-1, keepdims=True)


@pytest.mark.parametrize("p_min", [0.0, None, 0.01])
def test_rows_sum_to_one_and_match_eq3(reach, p_min):
    post, lib = reach
    sp = build_sample_space(post, lib, p_min=p_min, num_draws=None, seed=0)
    assert sp.p_next.shape == (post.flat("transition").shape[0], 3, 30)
    np.testing.assert_allclose(sp.p_next.sum(-1), 1.0, atol=1e-12)
    raw, expect = _manual(post, lib, sp.p_min)
    np.testing.assert_allclose(sp.p_next, expect, atol=1e-12)
    # pruning removes exactly the entries <= P_min, no more, no fewer
    np.testing.assert_array_equal(sp.p_next == 0, raw <= sp.p_min)
    if p_min == 0.01:
        assert np.any((raw > 0) & (raw <= 0.01))  # the threshold really pruned something


@pytest.mark.parametrize("num_draws", [None, 5])
def test_draw_index_names_the_posterior_draw_of_every_table(reach, num_draws):
    """p_next[r] is eq. (3) of posterior draw draw_index[r], and only draws occupying every type are kept."""
    post, lib = reach
    # draw 7 leaves a type empty (its row is then a prior draw): it must never be kept
    post = dataclasses.replace(
        post, state_draws=tuple(_empty_state_in_draw(s, 7, lib.states[1]) for s in post.state_draws)
    )
    assert not post.occupied().reshape(-1, post.num_states)[7, lib.states[1]]
    sp = build_sample_space(post, lib, p_min=0.0, num_draws=num_draws, seed=3)
    assert sp.draw_index.shape == (sp.num_draws,) and sp.num_draws == (19 if num_draws is None else 5)
    assert np.all(np.diff(sp.draw_index) > 0) and 7 not in sp.draw_index.tolist()
    _, expect = _manual(post, lib, 0.0)
    np.testing.assert_allclose(sp.p_next, expect[sp.draw_index], atol=1e-12)
    other = build_sample_space(post, lib, p_min=0.0, num_draws=num_draws, seed=4)
    assert num_draws is None or not np.array_equal(other.draw_index, sp.draw_index)


def _empty_state_in_draw(labels, draw, state):
    """(C, D, T) labels with ``state`` replaced by -1 in flat draw ``draw``."""
    lab = np.array(labels)
    flat = lab.reshape(-1, lab.shape[-1])
    flat[draw][flat[draw] == state] = -1
    return flat.reshape(lab.shape)


def test_unpruned_entry_is_score_times_transition(reach):
    post, lib = reach
    sp = build_sample_space(post, lib, p_min=0.0, num_draws=None, seed=0)
    t = post.flat("transition")[3]
    i, k = 0, 1  # states 2 -> 5
    t_ik = t[2, 5] / t[2, [2, 5, 7]].sum()
    v = lib.variants_of(5)[4]
    col = np.flatnonzero((sp.variant_state == k) & (sp.variant_index == 4))[0]
    assert sp.p_next[3, i, col] == pytest.approx(v.score * t_ik, rel=1e-12)
    np.testing.assert_allclose(sp.p_variant.sum(1), 1.0)


def test_default_p_min_scales_with_types_and_variants(reach):
    post, lib = reach
    assert build_sample_space(post, lib, seed=0).p_min == pytest.approx(0.1 / 30)
    assert default_p_min(10, 20) == pytest.approx(0.1 / 200)
    lib5 = make_library("pick", REACH_TYPES, n_e=5, seed=1)
    assert build_sample_space(post, lib5, seed=0).p_min == pytest.approx(0.1 / 15)


def test_row_emptied_by_pruning_is_an_error(reach):
    post, lib = reach
    with pytest.raises(SampleSpaceError, match="p_min"):
        build_sample_space(post, lib, p_min=0.5, seed=0)


def test_dead_end_state_is_flagged_not_nan():
    t = np.zeros((4, 4))
    t[0, 1] = 1.0
    t[1, 2] = 1.0
    t[2, 3] = 1.0  # state 3 has no primitives: state 2 is a dead end of the library's machine
    post = make_posterior("x", t, [[0, 1, 2]], noise=0.0, seed=0)
    types = {s: {"mean": np.zeros(3), "std": 0.1} for s in (0, 1, 2)}
    lib = make_library("x", types, n_e=3, seed=0)
    # the Dirichlet draws put ~1e-3 on 2->0, 2->1 (the +1e-3 floor); strip them to get a clean dead end
    tr = post.transition.copy()
    tr[..., 2, :3] = 0.0
    tr[..., 2, 3] = 1.0
    from dataclasses import replace

    post = replace(post, transition=tr)
    sp = build_sample_space(post, lib, seed=0)
    np.testing.assert_array_equal(sp.dead_end, [False, False, True])
    assert np.all(sp.p_next[:, 2] == 0) and np.all(np.isfinite(sp.p_next))
    np.testing.assert_allclose(sp.p_next[:, :2].sum(-1), 1.0)


def test_start_and_finishing_states_from_posterior(reach):
    post, lib = reach
    sp = build_sample_space(post, lib, seed=0)
    np.testing.assert_array_equal(sp.p_start, [1.0, 0.0, 0.0])  # every demo starts in 2
    np.testing.assert_array_equal(sp.finishing_states, [7])
    lib_nofinish = make_library("pick", {2: REACH_TYPES[2], 5: REACH_TYPES[5]}, seed=1)
    with pytest.raises(SampleSpaceError, match="finishing"):
        build_sample_space(post, lib_nofinish, seed=0)
    lib_nostart = make_library("pick", {5: REACH_TYPES[5], 7: REACH_TYPES[7]}, seed=1)
    with pytest.raises(SampleSpaceError, match="start"):
        build_sample_space(post, lib_nostart, seed=0)


def test_draw_selection_is_seeded(reach):
    post, lib = reach
    a = build_sample_space(post, lib, num_draws=5, seed=3)
    b = build_sample_space(post, lib, num_draws=5, seed=3)
    c = build_sample_space(post, lib, num_draws=5, seed=4)
    assert a.num_draws == 5
    np.testing.assert_array_equal(a.p_next, b.p_next)
    assert not np.array_equal(a.p_next, c.p_next)


def test_pruning_makes_the_shake_unavoidable():
    post = make_posterior("place", PLACE_T, PLACE_REF, seed=0)
    lib = make_library("place", PLACE_TYPES, seed=2)
    pruned = build_sample_space(post, lib, seed=0)
    unpruned = build_sample_space(post, lib, p_min=0.0, seed=0)
    for r in range(pruned.num_draws):
        assert SHAKE in required_states(pruned, draw=r)
        # the posterior's small mass on bypass edges (e.g. 3 -> 6) lets an unpruned plan skip it
        assert SHAKE not in required_states(unpruned, draw=r)


def test_path_log_prob(reach):
    post, lib = reach
    sp = build_sample_space(post, lib, seed=0)
    c0 = int(np.flatnonzero(sp.variant_state == 0)[2])
    c1 = int(np.flatnonzero(sp.variant_state == 2)[1])
    expect = np.log(sp.p_variant[0, 2]) + np.log(sp.p_next[1, 0, c1])
    assert path_log_prob(sp, np.array([c0, c1]), draw=1) == pytest.approx(expect)
    assert path_log_prob(sp, np.array([c1]), draw=1) == -np.inf  # 7 is not a start state


def test_scores_are_renormalised_over_each_type_s_variants(reach):
    """Eq. (2) with the sum over the variants j of type k: the space does not depend on the scores' scale per type.

    The toy libraries' scores sum to 1 per type to rounding, so the renormalisation never acted in
    the other tests; ``PrimitiveLibrary`` accepts per-type sums within 1e-6 of 1, so the scores here
    are scaled per type by 1 + 9e-7, 1 - 9e-7 and 1 + 4.5e-7. Bugs it catches: no renormalisation
    (rows then miss 1 by ~1e-7), and the paper's index slip, a sum over all types (rows of 1/3).
    """
    import dataclasses

    post, lib = reach
    factor = {s: 1.0 + f for s, f in zip(lib.states, (9e-7, -9e-7, 4.5e-7), strict=True)}
    scaled = dataclasses.replace(
        lib, variants=tuple(dataclasses.replace(v, score=v.score * factor[v.state]) for v in lib.variants)
    )
    sums = np.array([sum(v.score for v in scaled.variants_of(s)) for s in scaled.states])
    assert np.all(np.abs(sums - 1.0) > 4e-7)
    ref = build_sample_space(post, lib, p_min=0.0, num_draws=None, seed=0)
    got = build_sample_space(post, scaled, p_min=0.0, num_draws=None, seed=0)
    np.testing.assert_allclose(got.p_next.sum(-1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.p_next, ref.p_next, rtol=1e-12, atol=1e-15)
