"""The chance constraint: its maths, its decisions against brute-force Monte Carlo, ε = 1 = today's check."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _toys import LINKS, CircleWorld, ee_position, fk_points, reach_space_and_library
from _toys import REACH_EASY as EASY
from _toys import REACH_GOAL as GOAL
from _toys import REACH_Q0 as Q0

from bayeskino.containers import PlannerConfig, PlanningProblem
from bayeskino.errors import ConfigError
from bayeskino.planning import plan
from bayeskino.planning.chance import (
    ChanceConstraint,
    binomial_threshold,
    checkpoints_with,
    chi2_quantile,
)
from bayeskino.planning.motions import checkpoints

P = 40
S = np.linspace(0, 1, P)
PATH = np.array([0.2, 0.6, 0.4]) + S[:, None] * np.array([1.0, -0.4, -0.1])  # (P, 3) a straight joint path
SD = (0.01 + 0.05 * np.sin(np.pi * S))[:, None] * np.array([1.0, 0.8, 0.6])  # (P, 3) known σ, rad
ARMS = np.array([LINKS.sum(), LINKS[1:].sum(), LINKS[2]])  # lever arms of the planar arm, m


def _world(gap: float) -> CircleWorld:
    """One circle of radius 5 cm beside the tip's path at mid-phase, ``gap`` m beyond touching the tip."""
    mid = fk_points(PATH)[P // 2, -1]
    c = mid + mid / np.linalg.norm(mid) * (gap + 0.05)
    return CircleWorld(np.array([[c[0], c[1], 0.05]]))


def _brute(world: CircleWorld, n: int, seed: int) -> float:
    """P(collision) by brute force: n draws of z, each path checked on a 4x finer phase grid."""
    z = np.random.default_rng(seed).standard_normal((n, 3))
    f = np.linspace(0, P - 1, 4 * P)
    i = np.floor(f).astype(int).clip(0, P - 2)
    w = (f - i)[:, None]
    q, sd = PATH[i] * (1 - w) + PATH[i + 1] * w, SD[i] * (1 - w) + SD[i + 1] * w
    c = world.clearance((q[None] + sd[None] * z[:, None]).reshape(-1, 3)).reshape(n, -1)
    return float((c.min(axis=1) < 0).mean())


def _constraint(world: CircleWorld, eps: float, *, samples: int = 64, arms=ARMS, seed: int = 0) -> ChanceConstraint:
    return ChanceConstraint(
        std=SD[None], epsilon=eps, clearance=world.clearance, step=0.02, samples=samples, confidence=0.95,
        rng=np.random.default_rng(seed), lever_arms=arms,
    )  # fmt: skip


def test_chi2_quantile_and_binomial_threshold_match_scipy():
    stats = pytest.importorskip("scipy.stats")
    for dof in (1, 2, 3, 7):
        for p in (0.0, 0.5, 0.8, 0.95, 0.99):
            assert chi2_quantile(p, dof) == pytest.approx(stats.chi2.ppf(p, dof), rel=1e-9, abs=1e-12)
    for n, eps in ((64, 0.05), (300, 0.01), (64, 0.2), (500, 0.05)):
        k = binomial_threshold(n, eps, 0.05)
        assert (k < 0 or stats.binom.cdf(k, n, eps) <= 0.05) and stats.binom.cdf(k + 1, n, eps) > 0.05
    assert binomial_threshold(10, 0.05, 0.05) == -1  # too few draws to ever accept


def test_checkpoints_with_reproduces_checkpoints_and_interpolates_alike():
    rng = np.random.default_rng(3)
    for step in (0.02, 0.05, 0.3):
        path = np.cumsum(rng.normal(0, 0.01, (60, 3)), axis=0)
        q, a = checkpoints_with(path, path * 2.0, step)
        np.testing.assert_array_equal(q, checkpoints(path, step))
        np.testing.assert_allclose(a, 2.0 * q, atol=1e-12)


def test_monte_carlo_estimate_matches_brute_force():
    """The constraint's own estimate (check points, pruned by the Lipschitz bound) vs brute force.

    Tolerance: 4 combined standard errors plus 0.01 for the coarser check points (step 0.02 rad).
    """
    for gap in (0.01, 0.02, 0.03):
        world = _world(gap)
        truth = _brute(world, 20_000, seed=1)
        ch = _constraint(world, 0.05, samples=4000)
        ch.threshold = 4000  # never stop early: estimate with all draws
        r = ch.check(np.zeros(3), 0, PATH)
        est = r.collisions / r.samples
        se = np.sqrt(truth * (1 - truth) / 20_000 + est * (1 - est) / r.samples)
        assert abs(est - truth) <= 4 * se + 0.01, (gap, est, truth)
        assert 0.02 < truth < 0.8  # the cases are neither trivial nor hopeless


def test_rejects_well_above_and_accepts_well_below_epsilon():
    eps = 0.05
    above, below = _world(0.02), _world(0.05)
    assert _brute(above, 20_000, seed=2) > 4 * eps  # ~0.2, yet the plain check passes
    assert np.all(above.clearance(PATH) > 0)
    assert _brute(below, 20_000, seed=2) < 0.2 * eps
    for seed in range(5):
        assert not _constraint(above, eps, seed=seed)(np.zeros(3), 0, PATH)
        assert _constraint(below, eps, seed=seed)(np.zeros(3), 0, PATH)
    # without lever arms (no certificate, no pruning) the decisions are the same
    assert not _constraint(above, eps, arms=None)(np.zeros(3), 0, PATH)
    assert _constraint(below, eps, arms=None)(np.zeros(3), 0, PATH)


def test_certificate_is_sound():
    """Certified far from the circle; a certified case's brute-force probability is below ε."""
    far = _world(0.35)
    r = _constraint(far, 0.05).check(np.zeros(3), 0, PATH)
    assert r.certified and r.accepted and r.samples == 0
    assert _brute(far, 5000, seed=4) <= 0.05
    # the Lipschitz bound behind it: no joint change δ moves the clearance by more than Σ R_j |δ_j|
    rng = np.random.default_rng(5)
    q = rng.uniform(-1, 1, (2000, 3))
    d = rng.normal(0, 0.1, (2000, 3))
    world = _world(0.0)
    assert np.all(np.abs(world.clearance(q + d) - world.clearance(q)) <= np.abs(d) @ ARMS + 1e-12)


def test_gen3_lever_arms_bound_the_clearance_change():
    from bayeskino.containers import Obstacle, Scene
    from bayeskino.robot import gen3_spec
    from bayeskino.robot.validity import CHANCE_CAP, lever_arms, make_clearance

    spec = gen3_spec()
    table = Obstacle.box(np.array([0.0, 0.0, -0.05]), np.array([2.0, 2.0, 0.1]))
    scene = Scene(obstacles=(Obstacle.sphere(np.array([0.4, 0.1, 0.5]), 0.1),), table=table)
    clear = make_clearance(spec, scene, cap=CHANCE_CAP)
    arms = lever_arms(spec)
    rng = np.random.default_rng(0)
    q = rng.uniform(-1.5, 1.5, (500, 7))
    d = rng.normal(0, 0.03, (500, 7))
    c0, c1 = clear(q), clear(q + d)
    exact = (c0 < CHANCE_CAP) & (c1 < CHANCE_CAP)  # beyond the cap a clearance is only a lower bound
    assert exact.sum() > 100
    assert np.all(np.abs(c1 - c0)[exact] <= (np.abs(d) @ arms)[exact] + 1e-9)


# --- in the planner -------------------------------------------------------------------------------

CFG = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05)


@pytest.fixture(scope="module")
def setup():
    sp, lib = reach_space_and_library()
    with_std = replace(lib, variants=tuple(replace(v, std=np.full(v.dq.shape, 0.03)) for v in lib.variants))
    return sp, lib, with_std


class _Spy(CircleWorld):
    def __init__(self, circles: np.ndarray) -> None:
        super().__init__(circles)
        self.clearance_calls = 0

    def clearance(self, q: np.ndarray) -> np.ndarray:
        self.clearance_calls += 1
        return super().clearance(q)


def _plan(sp, lib, world, config, seed):
    return plan(PlanningProblem(Q0, GOAL, 0.08), sp, lib, is_valid=world.is_valid, check_motion=world.check_motion,
                ee_position=ee_position, config=config, seed=seed, chance_clearance=world.clearance)  # fmt: skip


def test_epsilon_one_gives_today_s_decisions(setup):
    sp, lib, with_std = setup
    for config in (CFG, replace(CFG, batch_children=4, postprocess="shortcut")):
        for seed in range(6):
            a = _plan(sp, lib, CircleWorld(EASY), config, seed)  # no σ at all: today's planner
            spy = _Spy(EASY)
            b = _plan(sp, with_std, spy, replace(config, chance_epsilon=1.0), seed)
            assert spy.clearance_calls == 0
            assert a.status == b.status and a.num_state_checks == b.num_state_checks
            np.testing.assert_array_equal(a.nodes, b.nodes)
            np.testing.assert_array_equal(a.q, b.q)


def test_epsilon_below_one_bounds_each_primitive_s_collision_probability(setup):
    sp, lib, with_std = setup
    eps = 0.05
    cfg = replace(CFG, chance_epsilon=eps)
    with pytest.raises(ConfigError, match="with_variant_std"):
        _plan(sp, lib, CircleWorld(EASY), cfg, 0)
    world = CircleWorld(EASY)
    worst, solved = 0.0, 0
    for seed in range(8):
        p = _plan(sp, with_std, world, cfg, seed)
        if not p.success:
            continue
        solved += 1
        for m in range(p.nodes.size):
            rows = p.q[p.segment_bounds[m] : p.segment_bounds[m + 1] + 1]
            z = np.random.default_rng(seed * 100 + m).standard_normal((2000, 3))
            c = world.clearance((rows[None] + 0.03 * z[:, None]).reshape(-1, 3)).reshape(2000, -1)
            worst = max(worst, float((c.min(axis=1) < 0).mean()))
    assert solved >= 5
    assert worst <= eps + 3 * np.sqrt(eps * (1 - eps) / 2000)  # ε plus three Monte Carlo standard errors
