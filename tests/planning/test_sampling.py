"""The tree loop's hot helpers: numpy's draws without its checks, cached check points, the pool, the legacy loop."""

from __future__ import annotations

import numpy as np
import pytest
from _toys import REACH_EASY as EASY
from _toys import REACH_GOAL as GOAL
from _toys import REACH_Q0 as Q0
from _toys import CircleWorld, ee_position, reach_space_and_library

from bayeskino.containers import PlannerConfig, PlanningProblem
from bayeskino.planning import plan
from bayeskino.planning.motions import checkpoints
from bayeskino.planning.nodes import Pool
from bayeskino.planning.sampling import CheckpointCache, choice_without_replacement


@pytest.mark.parametrize("size", [1, 2, 3, 7])
def test_choice_without_replacement_equals_generator_choice(size):
    rng = np.random.default_rng(0)
    for trial in range(300):
        n = int(rng.integers(size, 60))
        w = rng.random(n) * (rng.random(n) < 0.6)
        w[rng.choice(n, size=size, replace=False)] += 1e-3  # at least `size` positive entries
        if trial % 5 == 0:
            w[rng.integers(n)] *= 1e6  # a dominant entry: the while loop repeats
        p = w / w.sum()
        a, b = np.random.default_rng(trial), np.random.default_rng(trial)
        want = b.choice(n, size=size, replace=False, p=p)
        np.testing.assert_array_equal(choice_without_replacement(a, p, size), want)
        assert a.bit_generator.state == b.bit_generator.state  # the same generator state after the draw


def test_checkpoint_cache_equals_checkpoints_up_to_rounding():
    rng = np.random.default_rng(1)
    step = 0.02
    cache = CheckpointCache(step)
    s = np.linspace(0, 1, 200)[:, None]
    for col in range(40):
        traj = (10 * s**3 - 15 * s**4 + 6 * s**5) * rng.normal(scale=0.4, size=7) + 0.02 * np.sin(9 * s)
        for _ in range(5):
            q_par = rng.uniform(-2, 2, 7)
            got, want = cache(q_par, col, traj), checkpoints(q_par + traj, step)
            assert got.shape == want.shape
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
            assert np.abs(np.diff(got, axis=0)).max() <= 0.5 * step + 1e-12


def _old_weighted_choice(items, weights, rng):
    """Pool.choose(weighted=True) as it was: the list converted per draw."""
    c = np.cumsum(np.asarray(weights))
    return items[int(np.searchsorted(c, rng.random() * c[-1], side="right").clip(0, len(weights) - 1))]


def test_pool_weighted_draws_equal_the_list_version():
    rng, ref_rng, ops = np.random.default_rng(2), np.random.default_rng(2), np.random.default_rng(3)
    pool, items, weights = Pool(), [], []
    for node in range(400):  # adds beyond the initial capacity, removals that swap the last item in
        w = float(np.exp(-3 * ops.random()))
        pool.add(node, w)
        items.append(node)
        weights.append(w)
        if ops.random() < 0.3:
            gone = int(ops.choice(items))
            pool.remove(gone)
            i = items.index(gone)
            last, lw = items.pop(), weights.pop()
            if i < len(items):
                items[i], weights[i] = last, lw
        assert pool.items == items
        np.testing.assert_array_equal(pool.weights, weights)
        if items:
            assert pool.choose(rng, weighted=True) == _old_weighted_choice(items, weights, ref_rng)


@pytest.mark.parametrize(
    "config",
    [
        PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05),
        PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05, node_selection="informed"),
        PlannerConfig(max_iterations=300, time_limit_s=None, waypoint_step=0.05, batch_children=3),
        PlannerConfig(max_iterations=300, time_limit_s=None, waypoint_step=0.05, perturbations=2, repair=True),
        # the informed path's per-node tilt factors, h tables and reused child distances against the
        # former per-visit tilt: with demands, a draw of T per extension, several children per
        # extension, deformed and repaired candidates (their distances are computed, the others reused)
        PlannerConfig(max_iterations=400, time_limit_s=None, waypoint_step=0.05, node_selection="informed",
                      require_visits=True),
        PlannerConfig(max_iterations=400, time_limit_s=None, waypoint_step=0.05, node_selection="informed",
                      draws="per_extension", batch_children=3),
        PlannerConfig(max_iterations=300, time_limit_s=None, waypoint_step=0.05, node_selection="informed",
                      perturbations=2, goal_completion=True, repair=True),
    ],
    ids=["uniform", "informed", "batched", "deformed+repair", "informed+visits", "informed+per-extension",
         "informed+deformed+repair"],
)  # fmt: skip
def test_legacy_loop_gives_the_same_plans(config):
    sp, lib = reach_space_and_library()
    world = CircleWorld(EASY)
    problem = PlanningProblem(Q0, GOAL, 0.08)
    for seed in range(4):
        a, b = (_plan(sp, lib, world, problem, config, seed=seed, legacy=legacy) for legacy in (True, False))
        assert a.status == b.status and a.num_iterations == b.num_iterations
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.tree.q_end, b.tree.q_end)


def _plan(sp, lib, world, problem, config, *, seed, legacy):
    config = PlannerConfig(**{**{f: getattr(config, f) for f in config.__slots__}, "legacy_loop": legacy})
    return plan(problem, sp, lib, is_valid=world.is_valid, check_motion=world.check_motion, ee_position=ee_position,
                config=config, seed=seed, clearance=world.clearance)  # fmt: skip


def test_goal_distance_is_numpy_norm():
    from bayeskino.planning.algorithm1 import GoalTest

    rng = np.random.default_rng(5)
    goal = GoalTest(position=np.array([0.3, -0.2, 0.5]), tolerance=0.05, ee_position=lambda q: q[:, :3] * 0.7,
                    finishing=np.ones(1, bool))  # fmt: skip
    q = rng.normal(size=(500, 7))
    np.testing.assert_array_equal(goal.distance(q), np.linalg.norm(q[:, :3] * 0.7 - goal.position, axis=1))


def test_variant_checks_are_memoised_per_space_library_and_step():
    from bayeskino.planning.motions import variant_table
    from bayeskino.planning.sampling import variant_checks

    sp, lib = reach_space_and_library()
    dq, cache = variant_checks(sp, lib, 0.05)
    np.testing.assert_array_equal(dq, variant_table(sp, lib))
    assert not dq.flags.writeable
    again = variant_checks(sp, lib, 0.05)
    assert again[0] is dq and again[1] is cache
    other = variant_checks(sp, lib, 0.02)
    assert other[1] is not cache and other[1].step == 0.02
