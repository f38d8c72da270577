"""Algorithm 1 in a pure-numpy planar-arm world: success rates, dense FCL re-check, termination."""

from __future__ import annotations

import numpy as np
import pytest
from _toys import (
    Q_LIM,
    REACH_TYPES,
    CircleWorld,
    ee_position,
    fcl_contact,
    make_library,
    make_posterior,
    reach_space_and_library,
)
from _toys import REACH_EASY as EASY
from _toys import REACH_GOAL as GOAL
from _toys import REACH_Q0 as Q0

from bayeskino.containers import PlannerConfig, PlanningProblem, PlanStatus
from bayeskino.errors import GoalUnreachableError, InvalidStartError, SampleSpaceError, ValidationError
from bayeskino.interfaces import densify
from bayeskino.planning import Termination, build_sample_space, max_iterations, plan, time_limit

# a closed ring of 10 circles around the goal: the tip cannot get in without a link crossing it
RING = np.array(
    [
        [GOAL[0] + 0.2 * np.cos(a), GOAL[1] + 0.2 * np.sin(a), 0.075]
        for a in np.linspace(0, 2 * np.pi, 10, endpoint=False)
    ]
)
CFG = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05)


@pytest.fixture(scope="module")
def setup():
    return reach_space_and_library()


def _plan(setup, world, *, seed, config=CFG, problem=None, **kw):
    sp, lib = setup
    problem = problem or PlanningProblem(Q0, GOAL, 0.08)
    return plan(problem, sp, lib, is_valid=world.is_valid, check_motion=world.check_motion,
                ee_position=ee_position, config=config, seed=seed, **kw)  # fmt: skip


def _assert_sound(p, sp, circles, tol=0.08):
    """The returned plan: dense FCL re-check, limits, finishing state, goal, allowed transitions."""
    fine = densify(p.q, 0.01)  # 5x finer than the planner's waypoint step
    assert not fcl_contact(fine, circles)
    assert np.all(np.abs(fine) <= Q_LIM)
    assert p.states[-1] in sp.finishing_states
    assert np.linalg.norm(ee_position(p.q[-1:])[0] - GOAL) <= tol
    kidx = [int(np.flatnonzero(sp.states == s)[0]) for s in p.states]
    assert sp.p_start[kidx[0]] > 0
    for a, b, vb in zip(kidx[:-1], kidx[1:], p.variants[1:], strict=True):
        col = np.flatnonzero((sp.variant_state == b) & (sp.variant_index == vb))[0]
        assert sp.p_next[p.draw, a, col] > 0
    np.testing.assert_allclose(p.q[p.segment_bounds[1:]], p.tree.q_end[p.nodes])


def test_success_rate_on_easy_scene(setup):
    # measured over seeds 0-99 on this scene: uniform 95 % (median 94 iterations), informed 94 %
    # (median 18); with 30 seeds, a true rate of 0.94 falls below 0.85 with probability ~3 %
    world = CircleWorld(EASY)
    iters = {}
    for selection in ("uniform", "informed"):
        cfg = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05, node_selection=selection)
        plans = [_plan(setup, world, seed=s, config=cfg) for s in range(30)]
        assert np.mean([p.success for p in plans]) >= 0.85
        for p in plans:
            if p.success:
                _assert_sound(p, setup[0], EASY)
        iters[selection] = np.median([p.num_iterations for p in plans])
    assert iters["informed"] < 0.5 * iters["uniform"]  # the informed sampler needs far fewer iterations


def test_enclosed_goal_never_succeeds(setup):
    world = CircleWorld(RING)
    cfg = PlannerConfig(max_iterations=300, time_limit_s=None, waypoint_step=0.05, node_selection="informed")
    for s in range(8):
        p = _plan(setup, world, seed=s, config=cfg)
        assert not p.success and p.status is PlanStatus.TIMEOUT
        assert p.goal_distance > 0.08
        assert not fcl_contact(densify(p.q, 0.01), RING)


def test_exhausted_space_reports_goal_unreachable(setup):
    cfg = PlannerConfig(max_children=2, max_depth=3, max_iterations=10_000, time_limit_s=None, waypoint_step=0.05)
    p = _plan(setup, CircleWorld(RING), seed=0, config=cfg)
    assert p.status is PlanStatus.GOAL_UNREACHABLE
    assert p.tree.size <= 1 + 2 + 4 + 8
    assert p.num_iterations < 10_000


def test_tree_respects_k_d_and_sampling_without_replacement(setup):
    cfg = PlannerConfig(max_children=3, max_depth=4, max_iterations=400, time_limit_s=None, waypoint_step=0.05)
    p = _plan(setup, CircleWorld(RING), seed=1, config=cfg)
    t = p.tree
    assert t.parent[0] == -1 and t.depth.max() <= 4
    counts = np.bincount(t.parent[1:], minlength=t.size)
    assert counts.max() <= 3
    for node in range(t.size):
        kids = np.flatnonzero(t.parent == node)
        pairs = {(int(t.state[c]), int(t.variant[c])) for c in kids}
        assert len(pairs) == kids.size  # SELECT_CHILD never draws the same (k, j) twice from a node
    np.testing.assert_array_equal(t.depth[1:], t.depth[t.parent[1:]] + 1)
    # the first primitive starts in a start state (Algorithm 1 line 1)
    sp = setup[0]
    assert all(sp.p_start[np.flatnonzero(sp.states == t.state[c])[0]] > 0 for c in np.flatnonzero(t.parent == 0))


@pytest.mark.parametrize("selection", ["uniform", "informed"])
def test_same_seed_same_plan(setup, selection):
    world = CircleWorld(EASY)
    cfg = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05, node_selection=selection)
    a, b, c = (_plan(setup, world, seed=s, config=cfg) for s in (7, 7, 8))
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tree.q_end, b.tree.q_end)
    assert a.num_state_checks == b.num_state_checks and a.draw == b.draw
    # the tree's table r and the posterior draw behind it, for the timing's durations
    sp = setup[0]
    for p in (a, c):
        assert 0 <= p.draw < sp.num_draws and p.posterior_draw == int(sp.draw_index[p.draw])
    assert a.tree.size != c.tree.size or not np.array_equal(a.tree.q_end, c.tree.q_end)


def test_termination_honoured(setup):
    world = CircleWorld(RING)
    p = _plan(setup, world, seed=0, termination=max_iterations(37))
    assert p.num_iterations == 37 and p.status is PlanStatus.TIMEOUT
    p = _plan(setup, world, seed=0, termination=Termination(lambda g: g.tree_size >= 25, "tree>=25"))
    assert 25 <= p.tree.size <= 25 + CFG.batch_children
    p = _plan(setup, world, seed=0, config=PlannerConfig(max_iterations=10**9, time_limit_s=None),
              termination=time_limit(0.2))  # fmt: skip
    assert p.status is PlanStatus.TIMEOUT and p.time_s < 0.2 + 1.0


def test_batched_children_one_call_per_extension(setup):
    world = CircleWorld(EASY)
    cfg = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05, batch_children=4)
    ok = 0
    for s in range(10):
        world.calls = 0
        p = _plan(setup, world, seed=s, config=cfg)
        ok += p.success
        assert world.calls <= p.num_iterations + 1 < p.num_motion_checks  # several children per call
        if p.success:
            _assert_sound(p, setup[0], EASY)
    assert ok >= 8


def test_per_extension_draws_and_shortcut(setup):
    world = CircleWorld(EASY)
    base = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05, draws="per_extension")
    p = _plan(setup, world, seed=3, config=base)
    assert p.draw == -1 and p.posterior_draw == -1
    short = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05, postprocess="shortcut",
                          shortcut_rounds=5)  # fmt: skip
    n_better = 0
    for s in range(10):
        raw = _plan(setup, world, seed=s)
        sc = _plan(setup, world, seed=s, config=short)
        assert sc.success == raw.success
        if raw.success:
            assert sc.cost <= raw.cost + 1e-12
            n_better += sc.cost < raw.cost - 1e-9
            _assert_sound(sc, setup[0], EASY)
    assert n_better >= 1


def test_bad_input(setup):
    sp, _lib = setup
    world = CircleWorld(EASY)
    bad_world = CircleWorld([[1.0, 0.45, 0.05]])  # sits on the start arm's tip
    with pytest.raises(InvalidStartError, match="collision"):
        _plan(setup, bad_world, seed=0)
    lim = PlanningProblem(np.array([0.0, 2.9, 0.0]), GOAL, 0.08, q_min=-Q_LIM, q_max=Q_LIM)
    with pytest.raises(InvalidStartError, match="joint limits at joint 1"):
        _plan(setup, world, seed=0, problem=lim)
    far = PlanningProblem(Q0, np.array([2.0, 0.0, 0.0]), 0.08, reach=1.2)
    with pytest.raises(GoalUnreachableError, match="workspace"):
        _plan(setup, world, seed=0, problem=far)
    with pytest.raises(ValidationError, match="joints"):
        _plan(setup, world, seed=0, problem=PlanningProblem(np.zeros(7), GOAL, 0.08))
    with pytest.raises(SampleSpaceError, match="start_state"):
        _plan(setup, world, seed=0, problem=PlanningProblem(Q0, GOAL, 0.08, start_state=3))
    other = make_library("pick", {2: REACH_TYPES[2], 7: REACH_TYPES[7]}, seed=1)
    with pytest.raises(SampleSpaceError, match="differ"):
        plan(PlanningProblem(Q0, GOAL, 0.08), sp, other, is_valid=world.is_valid, check_motion=world.check_motion,
             ee_position=ee_position, config=CFG, seed=0)  # fmt: skip


def test_require_visits_keeps_the_demonstrated_states(setup):
    sp, _ = setup
    # every reference sequence visits 2, 5 and 7, although the posterior lets 2 -> 7 bypass 5
    np.testing.assert_array_equal(sp.visited_states, [2, 5, 7])
    world = CircleWorld(EASY)
    strict = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05, require_visits=True)
    plain = [_plan(setup, world, seed=s) for s in range(30)]
    kept = [_plan(setup, world, seed=s, config=strict) for s in range(30)]
    assert any(p.success and 5 not in p.states for p in plain)  # without the option the bypass is taken
    assert sum(p.success for p in kept) >= 20
    assert all({2, 5, 7} <= set(p.states.tolist()) for p in kept if p.success)


def test_visit_any_needs_one_state_of_the_group(setup):
    from dataclasses import replace

    sp, lib = setup
    world = CircleWorld(EASY)
    strict = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05, require_visits=True)
    # one-state group: as strict as requiring state 5
    only5 = replace(sp, visited_states=np.zeros(0, np.int64), visit_any=np.array([5]))
    kept = [_plan((only5, lib), world, seed=s, config=strict) for s in range(20)]
    assert sum(p.success for p in kept) >= 14
    assert all(5 in p.states for p in kept if p.success)
    # a group that also holds the start type 2 is met by every path: the bypass 2 -> 7 comes back
    either = replace(sp, visited_states=np.zeros(0, np.int64), visit_any=np.array([2, 5]))
    loose = [_plan((either, lib), world, seed=s, config=strict) for s in range(30)]
    assert any(p.success and 5 not in p.states for p in loose)
    assert all({2, 5} & set(p.states.tolist()) for p in loose if p.success)
    with pytest.raises(SampleSpaceError, match="visit_any"):
        _plan((replace(sp, visit_any=np.array([99])), lib), world, seed=0, config=strict)


def test_hops_through_a_required_state():
    from _toys import PLACE_REF, PLACE_T, PLACE_TYPES

    from bayeskino.planning.informed import hops_to

    post = make_posterior("place", PLACE_T, PLACE_REF, seed=1, noise=0.0)
    lib = make_library("place", PLACE_TYPES, seed=2)
    sp = build_sample_space(post, lib, seed=0)
    table = sp.p_next.mean(0)
    idx = {int(s): i for i, s in enumerate(sp.states)}  # labels 1, 3, 4, 6, 8
    to_shake = hops_to(sp, table, sp.states == 4)
    # 1 -> 3 -> 4 -> 6 -> 8; from 6 and 8 (the 6 <-> 8 loop) the shake is out of reach (K + 1)
    assert [int(to_shake[idx[s]]) for s in (1, 3, 4, 6, 8)] == [2, 1, 0, 6, 6]
    fin = hops_to(sp, table, np.isin(sp.states, sp.finishing_states))
    assert int(fin[idx[1]]) == 4 and int(fin[idx[8]]) == 0
