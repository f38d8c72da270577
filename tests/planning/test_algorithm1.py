"""Algorithm 1's loop on its own (``algorithm1.grow``): the paper's strategies, handed-in strategies, its counts."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from _toys import REACH_EASY as EASY
from _toys import REACH_GOAL as GOAL
from _toys import REACH_Q0 as Q0
from _toys import (
    CircleWorld,
    ee_position,
    reach_space_and_library,
)

from bayeskino.containers import PlannerConfig, PlanningProblem, PlanStatus
from bayeskino.planning import max_iterations, plan
from bayeskino.planning.algorithm1 import ChildPMF, GoalTest, TreeLimits, grow
from bayeskino.planning.motions import variant_table
from bayeskino.planning.strategies import Strategies, UniformNodes

CFG = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05)


@pytest.fixture(scope="module")
def setup():
    return reach_space_and_library()


class Counting:
    """The toy world's callables, counting calls."""

    def __init__(self, circles: np.ndarray) -> None:
        self.world = CircleWorld(circles)
        self.motion_calls = 0
        self.state_calls = 0

    def is_valid(self, q: np.ndarray) -> np.ndarray:
        self.state_calls += 1
        return self.world.is_valid(q)

    def check_motion(self, q: np.ndarray) -> bool:
        self.motion_calls += 1
        return self.world.check_motion(q)


def _grow(setup, world, *, seed, strategies=None, n_max=600):
    """The bare loop as plan() runs it with the default config: the tree's draw of T first, then the loop."""
    sp, lib = setup
    dq = variant_table(sp, lib)
    rng = np.random.default_rng(seed)
    draw = int(rng.integers(sp.num_draws))
    goal = GoalTest(GOAL, 0.08, ee_position, np.isin(sp.states, sp.finishing_states))
    d_root = float(np.linalg.norm(ee_position(Q0[None])[0] - GOAL))
    return grow(
        Q0, d_root, space=sp, select_child=ChildPMF.of(sp, sp.p_start, draw), goal=goal,
        limits=TreeLimits(CFG.max_children, CFG.max_depth, CFG.waypoint_step),
        strategies=strategies or Strategies.paper(dq), is_valid=world.is_valid, check_motion=world.check_motion,
        stop=max_iterations(n_max), rng=rng, start_time=time.perf_counter(),
    )  # fmt: skip


def test_plan_with_the_default_config_is_the_loop_with_the_papers_strategies(setup):
    # catches: plan() wiring a non-paper strategy (informed choice, deformation, repair, shortcut)
    # into the default config, or spending random numbers the bare loop does not
    sp, lib = setup
    world = CircleWorld(EASY)
    outcomes = set()
    for seed in range(6):
        p = plan(PlanningProblem(Q0, GOAL, 0.08), sp, lib, is_valid=world.is_valid, check_motion=world.check_motion,
                 ee_position=ee_position, config=CFG, seed=seed)  # fmt: skip
        g = _grow(setup, world, seed=seed)
        assert g.status is p.status and g.num_iterations == p.num_iterations
        assert g.nodes == p.nodes.tolist()
        np.testing.assert_array_equal(np.stack(g.tree.q), p.tree.q_end)
        assert (g.num_state_checks, g.num_motion_checks) == (p.num_state_checks, p.num_motion_checks)
        outcomes.add(p.status)
    assert PlanStatus.EXACT in outcomes


def test_papers_loop_checks_one_whole_primitive_per_iteration(setup):
    # catches: the paper's loop batching children or checking only endpoints (line 11 is
    # IN_COLLISION of the drawn primitive, one per iteration), or miscounting the checks
    world = Counting(EASY)
    g = _grow(setup, world, seed=3)
    assert world.state_calls == 0  # every check goes through check_motion, one per drawn child
    # one draw of T per tree: a pool node always has a column left, so every iteration draws one
    assert world.motion_calls == g.num_motion_checks == g.num_iterations
    assert len(g.tree.q) - 1 <= world.motion_calls
    assert g.num_state_checks > 1 + 2 * world.motion_calls  # whole primitives, not only their two ends


def test_handed_in_node_choice_is_used(setup):
    # catches: the loop ignoring the node-choice strategy (line 7) and drawing from the pool itself
    sp, lib = setup

    class RootOnly(UniformNodes):
        def choose(self, pool, rng):
            rng.integers(len(pool))  # keep the stream as the uniform choice spends it
            return 0 if 0 in pool.pos else pool.items[0]

    g = _grow(setup, CircleWorld(EASY), seed=0, strategies=replace(Strategies.paper(variant_table(sp, lib)),
              node_choice=RootOnly()), n_max=CFG.max_children)  # fmt: skip
    depth = np.array(g.tree.depth)
    assert depth.max() == 1 and depth.size - 1 == g.tree.children[0]


def test_an_extension_without_candidates_exhausts_the_root(setup):
    # catches: line 20 not removing an exhausted node (the loop would spin to N_max) and
    # SELECT_CHILD drawing a column twice (more iterations than the root has columns)
    sp, _lib = setup

    class Nothing:
        def candidates(self, cols, q_par, rng):
            return [], [], []

        def keep(self, dist, room):
            return np.arange(dist.size)

    g = _grow(setup, CircleWorld(EASY), seed=0, strategies=Strategies(UniformNodes(), Nothing()))
    start = ChildPMF.of(sp, sp.p_start, 0).start
    assert g.status is PlanStatus.GOAL_UNREACHABLE
    assert g.num_iterations == np.count_nonzero(start) and len(g.tree.q) == 1 and g.nodes == []


def test_postprocess_runs_on_success_only_and_its_checks_count(setup):
    # catches: a post-processing strategy ignored, run on a failed search, or its checks dropped
    sp, lib = setup
    calls = []

    def first_only(tree, nodes):
        calls.append(list(nodes))
        return nodes[:1], 5

    paper = Strategies.paper(variant_table(sp, lib))
    plain = _grow(setup, CircleWorld(EASY), seed=0)
    post = _grow(setup, CircleWorld(EASY), seed=0, strategies=replace(paper, postprocess=first_only))
    assert plain.status is PlanStatus.EXACT and calls == [plain.nodes]
    assert post.nodes == plain.nodes[:1] and post.num_motion_checks == plain.num_motion_checks + 5
    failed = _grow(setup, CircleWorld(EASY), seed=0, strategies=replace(paper, postprocess=first_only), n_max=1)
    assert failed.status is PlanStatus.TIMEOUT and len(calls) == 1


def test_the_evaluations_faithful_rows_plan_as_the_papers_loop_and_bayeskino_does_not(setup):
    # catches: an extension (informed choice, deformation, repair, shortcut) leaking into the
    # evaluation's faithful Algorithm 1 rows through default_methods or a PlannerConfig default, and
    # a bayeskino row that silently lost its extensions (then it would plan as the paper's loop) or
    # spends more than Algorithm 1's budget N_max over its restarts
    from bayeskino.evaluation.run import default_methods

    sp, lib = setup
    world = CircleWorld(EASY)
    methods = {m.name: m for m in default_methods(CFG)}
    for name in ("algorithm1", "algorithm1_published"):
        m = methods[name]
        assert (m.attempts, m.alternate) == (1, None)
        for seed in range(4):
            p = plan(PlanningProblem(Q0, GOAL, 0.08), sp, lib, is_valid=world.is_valid,
                     check_motion=world.check_motion, ee_position=ee_position, config=m.planner, seed=seed)  # fmt: skip
            g = _grow(setup, world, seed=seed, n_max=m.planner.max_iterations)
            assert g.status is p.status and g.nodes == p.nodes.tolist(), (name, seed)
    b = methods["bayeskino"]
    assert b.attempts * b.planner.max_iterations == CFG.max_iterations
    differs = False
    for seed in range(4):
        p = plan(PlanningProblem(Q0, GOAL, 0.08), sp, lib, is_valid=world.is_valid, check_motion=world.check_motion,
                 ee_position=ee_position, config=b.planner, seed=seed, clearance=world.clearance)  # fmt: skip
        g = _grow(setup, world, seed=seed, n_max=b.planner.max_iterations)
        differs |= g.nodes != p.nodes.tolist() or g.num_iterations != p.num_iterations
    assert differs
