"""Collision repair (PlannerConfig.repair): interior bumps and bounded endpoint moves, planar-arm toy world."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _toys import (
    LINK_RADIUS,
    REACH_REF,
    REACH_T,
    REACH_TYPES,
    CircleWorld,
    ee_position,
    fk_points,
    make_library,
    make_posterior,
)
from _toys import REACH_GOAL as GOAL
from _toys import REACH_Q0 as Q0

from bayeskino.containers import PlannerConfig, PlanningProblem
from bayeskino.errors import ConfigError
from bayeskino.interfaces import densify
from bayeskino.planning import build_sample_space, plan
from bayeskino.planning.deform import bump_basis, bump_peak, min_jerk_blend, repair

PHASE = np.linspace(0.0, 1.0, 60)
Q_A = np.array([0.0, 0.5, 0.5])
E = np.array([0.6, -0.3, 0.2])
SHAKE = 0.02 * np.sin(2 * np.pi * 6 * PHASE)[:, None] * np.sin(np.pi * PHASE)[:, None] ** 2 * np.array([0.0, 0.0, 1.0])


def _primitive() -> np.ndarray:
    return min_jerk_blend(PHASE)[:, None] * E + SHAKE


def _circle_on_path(path: np.ndarray, s: float, depth: float, radius: float = 0.06) -> np.ndarray:
    """A circle just beyond the tip that the tip enters by ``depth`` m at phase ``s`` (a retracted tip passes)."""
    t = round(s * (len(path) - 1))
    pts = fk_points(path[t : t + 1])[0]
    u = pts[3] - pts[2]
    u /= np.linalg.norm(u)
    c = pts[3] + u * (radius + LINK_RADIUS - depth)
    return np.array([[c[0], c[1], radius]])


def test_bump_basis_vanishes_to_second_order_at_both_ends():
    for num in (1, 3, 5):
        b = bump_basis(PHASE, num)
        assert b.shape == (num, PHASE.size)
        np.testing.assert_allclose(b.max(axis=1), 1.0, atol=0.02)  # peaks of 1 (on the grid)
        fine = bump_basis(np.array([0.0, 1e-3, 2e-3, 1 - 2e-3, 1 - 1e-3, 1.0]), num)
        # value, first and second differences at the ends are O(h³): a cubic root
        assert np.all(np.abs(fine) <= 1e-6 * 1e3)
        np.testing.assert_array_equal(fine[:, [0, -1]], 0.0)
    one = bump_basis(PHASE, 1)[0]
    np.testing.assert_allclose(one, 64 * PHASE**3 * (1 - PHASE) ** 3, atol=1e-12)


def test_repair_bends_a_primitive_around_a_circle_and_keeps_its_ends_and_shake():
    path = Q_A + _primitive()
    world = CircleWorld(_circle_on_path(path, 0.45, depth=0.02))
    assert not world.check_motion(densify(path, 0.01))
    basis = bump_basis(PHASE, 3)
    res = repair(path, basis, world.clearance, target=0.005, max_offset=0.3, steps=6)
    assert res is not None
    coef, delta = res
    np.testing.assert_array_equal(delta, 0.0)  # without blend and cov the endpoint stays
    new = path + basis.T @ coef
    assert world.check_motion(densify(new, 0.01))
    np.testing.assert_allclose(new[0], path[0], atol=1e-15)
    np.testing.assert_allclose(new[-1], path[-1], atol=1e-15)
    # end velocities unchanged (to O(h³) of the grid), the change lies in the bump span (the
    # shake residual is untouched), and it stays within the bound
    h = PHASE[1]
    for i in (0, -2):
        np.testing.assert_allclose(new[i + 1] - new[i], path[i + 1] - path[i], atol=30 * h**3)
    change = new - path
    fit, *_ = np.linalg.lstsq(basis.T, change, rcond=None)
    np.testing.assert_allclose(basis.T @ fit, change, atol=1e-12)
    assert 0.0 < bump_peak(basis, coef) <= 0.3 + 1e-12


def test_repair_respects_its_bound():
    path = Q_A + _primitive()
    world = CircleWorld(_circle_on_path(path, 0.5, depth=0.04))
    basis = bump_basis(PHASE, 3)
    coef, _ = repair(path, basis, world.clearance, target=0.005, max_offset=0.01, steps=6)
    assert bump_peak(basis, coef) <= 0.01 + 1e-12
    assert not world.check_motion(densify(path + basis.T @ coef, 0.01))  # too tight a bound: still collides


def test_repair_moves_the_endpoint_within_its_bound_when_the_end_collides():
    path = Q_A + _primitive()
    world = CircleWorld(_circle_on_path(path, 1.0, depth=0.01, radius=0.04))
    assert not world.is_valid(path[-1:])[0]
    basis, blend = bump_basis(PHASE, 3), min_jerk_blend(PHASE)
    cov = np.diag([0.04, 0.04, 0.04]) ** 2
    prec = np.linalg.inv(cov)
    assert repair(path, basis, world.clearance, target=0.005, max_offset=0.3)[1].tolist() == [0.0] * 3

    def within(delta: np.ndarray) -> np.ndarray:  # Mahalanobis 4 around the undeformed end
        m = float(np.sqrt(delta @ prec @ delta))
        return delta if m <= 4.0 else delta * 4.0 / m

    coef, delta = repair(path, basis, world.clearance, target=0.005, max_offset=0.3, steps=6, blend=blend, cov=cov,
                         bound_end=within)  # fmt: skip
    new = path + basis.T @ coef + blend[:, None] * delta
    assert np.sqrt(delta @ prec @ delta) <= 4.0 + 1e-9 and np.any(delta != 0)
    assert world.check_motion(densify(new, 0.01))
    np.testing.assert_allclose(new[0], path[0], atol=1e-15)
    np.testing.assert_allclose(new[-1], path[-1] + delta, atol=1e-15)


# --- in the planner ---------------------------------------------------------------------------

BASE = PlannerConfig(max_iterations=150, time_limit_s=None, waypoint_step=0.05, node_selection="informed")
REPAIR = dataclasses.replace(BASE, repair=True, repair_max_offset=0.4)


@pytest.fixture(scope="module")
def setup():
    post = make_posterior("pick", REACH_T, REACH_REF, seed=0)
    lib = make_library("pick", REACH_TYPES, seed=1)
    return build_sample_space(post, lib, seed=0), lib


def _blocking_world(setup) -> CircleWorld:
    """Circles just beyond the tip at mid-phase of some first primitives a plan from Q0 could take."""
    lib = setup[1]
    circles = []
    for v in lib.variants[:: len(lib.variants) // 3]:
        c = _circle_on_path(Q0 + v.dq, 0.5, depth=0.015, radius=0.05)
        if not CircleWorld(c).is_valid(Q0[None])[0]:
            continue
        circles.append(c)
    return CircleWorld(np.concatenate(circles))


def _plan(setup, world, config, seed):
    sp, lib = setup
    return plan(PlanningProblem(Q0, GOAL, 0.08), sp, lib, is_valid=world.is_valid, check_motion=world.check_motion,
                ee_position=ee_position, config=config, seed=seed, clearance=world.clearance)  # fmt: skip


def test_repair_raises_the_success_rate_and_plans_stay_collision_free(setup):
    world = _blocking_world(setup)
    plain = [_plan(setup, world, BASE, s) for s in range(12)]
    fixed = [_plan(setup, world, REPAIR, s) for s in range(12)]
    n_plain, n_fixed = sum(p.success for p in plain), sum(p.success for p in fixed)
    assert n_fixed >= n_plain + 3, (n_plain, n_fixed)
    for p in fixed:
        if p.success:
            assert world.check_motion(densify(p.q, 0.01))
            assert np.linalg.norm(ee_position(p.q[-1:])[0] - GOAL) <= 0.08


def test_same_seed_same_repaired_plan_and_repair_needs_a_clearance(setup):
    world = _blocking_world(setup)
    a, b = _plan(setup, world, REPAIR, 5), _plan(setup, world, REPAIR, 5)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.num_state_checks == b.num_state_checks
    sp, lib = setup
    with pytest.raises(ConfigError, match="clearance"):
        plan(PlanningProblem(Q0, GOAL, 0.08), sp, lib, is_valid=world.is_valid, check_motion=world.check_motion,
             ee_position=ee_position, config=REPAIR, seed=0)  # fmt: skip


def test_repair_off_by_default():
    assert PlannerConfig().repair is False
