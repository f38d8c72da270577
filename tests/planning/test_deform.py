"""Endpoint deformation and goal completion (PlannerConfig options) in the planar-arm toy world."""

from __future__ import annotations

import numpy as np
import pytest
from _toys import REACH_EASY as EASY
from _toys import REACH_GOAL as GOAL
from _toys import REACH_Q0 as Q0
from _toys import REACH_REF, REACH_T, REACH_TYPES, CircleWorld, ee_position, fcl_contact, make_library, make_posterior

from bayeskino.containers import PlannerConfig, PlanningProblem
from bayeskino.interfaces import densify
from bayeskino.planning import build_sample_space, plan
from bayeskino.planning.deform import complete_to_goal, deform, mahalanobis, min_jerk_blend, sample_offsets

BASE = PlannerConfig(max_iterations=400, time_limit_s=None, waypoint_step=0.05, node_selection="informed")
DEFORM = PlannerConfig(
    max_iterations=400, time_limit_s=None, waypoint_step=0.05, node_selection="informed",
    goal_completion=True, perturbations=3, max_mahalanobis=3.0,
)  # fmt: skip


@pytest.fixture(scope="module")
def setup():
    post = make_posterior("pick", REACH_T, REACH_REF, seed=0)
    lib = make_library("pick", REACH_TYPES, seed=1)
    return build_sample_space(post, lib, seed=0), lib


def _plan(setup, config, seed, tol=0.08):
    sp, lib = setup
    world = CircleWorld(EASY)
    return plan(PlanningProblem(Q0, GOAL, tol), sp, lib, is_valid=world.is_valid, check_motion=world.check_motion,
                ee_position=ee_position, config=config, seed=seed)  # fmt: skip


def test_deform_keeps_start_ends_and_residual():
    rng = np.random.default_rng(0)
    phase = np.linspace(0, 1, 50)
    m = min_jerk_blend(phase)
    e = np.array([0.3, -0.2, 0.1])
    residual = 0.02 * np.sin(2 * np.pi * 6 * phase)[:, None] * np.sin(np.pi * phase)[:, None] ** 2 * [1, 0, 1]
    dq = m[:, None] * e + residual
    delta = rng.normal(size=3) * 0.1
    out = deform(dq, delta, m)
    np.testing.assert_array_equal(out[0], 0.0)  # dq(0) = 0
    np.testing.assert_allclose(out[-1], e + delta, atol=1e-15)  # ends at the moved endpoint
    np.testing.assert_allclose(out - m[:, None] * (e + delta), residual, atol=1e-15)  # the residual (shake) is kept
    # the blend adds no velocity at the ends: end slopes of the deformed and original match to O(h²)
    h = phase[1]
    for i in (0, -2):
        np.testing.assert_allclose((out[i + 1] - out[i]) - (dq[i + 1] - dq[i]), 0.0, atol=20 * h**3)


def test_complete_to_goal_hits_the_goal_and_respects_the_metric():
    q = np.array([[0.2, 0.6, 0.4], [0.0, 0.5, 0.5]])
    goal = np.array([0.85, 0.5, 0.0])  # reachable with joint 0 held (elbow to goal < 0.7 m)
    cov = np.diag([0.0, 0.04, 0.09])  # joint 0 has no endpoint variance: it must not move
    delta, res = complete_to_goal(q, goal, cov, ee_position)
    assert np.all(res <= 1e-4)
    np.testing.assert_allclose(ee_position(q + delta), np.tile(goal, (2, 1)), atol=1e-4)
    np.testing.assert_allclose(delta[:, 0], 0.0, atol=1e-12)
    # with the full metric the answer is the least-Mahalanobis one to first order (Gauss–Newton
    # steps are least-norm for the linearised constraint): 50 other solutions (the same solver
    # from perturbed starts) are at most 5 % closer in Σ⁻¹ (measured: the closest is 1.9 % closer)
    cov = np.diag([0.01, 0.04, 0.09])
    prec = np.linalg.inv(cov)
    d0, _ = complete_to_goal(q[:1], goal, cov, ee_position)
    best = mahalanobis(q[0] + d0, q[0], prec)[0]
    rng = np.random.default_rng(1)
    starts = q[:1] + sample_offsets(cov, 50, scale=0.3, rng=rng)
    d1, r1 = complete_to_goal(starts, goal, cov, ee_position)
    other = mahalanobis(starts + d1, q[0], prec)[r1 <= 1e-4]
    assert other.size > 10 and np.all(other >= 0.95 * best)


def test_goal_completion_lands_exactly_on_the_goal(setup):
    # δ = 1 mm: only a completed primitive can end close enough; Algorithm 1's variants cannot
    lib = setup[1]
    hits = 0
    for seed in range(10):
        p = _plan(setup, DEFORM, seed, tol=1e-3)
        if not p.success:
            continue
        hits += 1
        assert p.goal_distance <= 1e-4
        assert not fcl_contact(densify(p.q, 0.01), EASY)
        assert p.endpoint_offsets is not None and np.any(p.endpoint_offsets[-1] != 0)
        # Plan.q holds the deformed primitives, each within the Mahalanobis bound of its type
        for m, (st, v) in enumerate(zip(p.states, p.variants, strict=True)):
            var = next(x for x in lib.variants if x.state == st and x.index == v)
            k = lib.states.index(int(st))
            a, b = p.segment_bounds[m], p.segment_bounds[m + 1]
            want = p.q[a] + deform(var.dq, p.endpoint_offsets[m], min_jerk_blend(lib.phase))
            np.testing.assert_allclose(p.q[a : b + 1], want, atol=1e-12)
            if np.any(p.endpoint_offsets[m] != 0):
                prec = np.linalg.inv(lib.endpoint_cov[k])
                assert mahalanobis(var.endpoint + p.endpoint_offsets[m], lib.endpoint_mean[k], prec)[0] <= 3.0 + 1e-9
    assert hits >= 8
    assert sum(_plan(setup, BASE, s, tol=1e-3).success for s in range(10)) == 0


def test_same_seed_same_deformed_plan(setup):
    a, b, c = (_plan(setup, DEFORM, s) for s in (3, 3, 4))
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.endpoint_offsets, b.endpoint_offsets)
    assert a.num_state_checks == b.num_state_checks
    assert not np.array_equal(a.tree.q_end, c.tree.q_end) or a.tree.size != c.tree.size
