"""Null-space collision repair on the Gen3: an obstacle on the forearm, the tool's path kept."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers import Obstacle, Scene
from bayeskino.interfaces import densify
from bayeskino.kinematics import fk, gen3_spec
from bayeskino.planning.deform import bump_basis, min_jerk_blend, nullspace_projectors, nullspace_repair
from bayeskino.robot import make_validity

PHASE = np.linspace(0.0, 1.0, 120)
Q_A = np.array([0.0, 0.6, 0.0, 1.6, 0.0, 0.9, 1.57])
DELTA = np.array([0.5, -0.2, 0.1, -0.4, 0.0, 0.3, 0.0])


def _world(frac: float, depth: float):
    """A sphere beside the forearm at phase ``frac``, moved out until the arm enters it by ``depth`` m."""
    spec = gen3_spec()
    path = Q_A + min_jerk_blend(PHASE)[:, None] * DELTA
    t = round(frac * (len(path) - 1))
    frames = fk(spec, path[t : t + 1])[0]
    elbow, wrist = frames[4, :3, 3], frames[6, :3, 3]
    side = np.cross(wrist - elbow, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    radius = 0.04
    for d in np.arange(0.0, 0.3, 0.002):
        centre = 0.5 * (elbow + wrist) + d * side
        scene = Scene((Obstacle.sphere(centre, radius, name="beside_forearm"),), None)
        is_valid, _, _ = make_validity(spec, scene)
        if float(is_valid.clearance(path).min()) >= -depth:
            return spec, path, scene, centre, radius
    raise AssertionError("no placement found")


@pytest.mark.parametrize(("task", "max_offset"), [("pose", 1.5), ("position", 0.8)])
def test_nullspace_repair_clears_the_forearm_and_keeps_the_tool(task, max_offset):
    """Measured: the pose task (elbow self-motion only) needs about 1.1 rad of joint motion here,
    the position task (the tool may tilt) about 0.25 rad."""
    spec, path, scene, centre, radius = _world(0.5, 0.02)
    is_valid, _, ee = make_validity(spec, scene, margin=0.01)
    assert not np.all(is_valid(densify(path, 0.01)))
    tool = ee(path)
    assert np.linalg.norm(tool - centre, axis=1).min() > radius + 0.1  # the tool is nowhere near it
    fn = ee.task_points if task == "pose" else ee
    _, proj = nullspace_projectors(fn, path[:1])
    assert round(float(np.trace(proj[0]))) == (1 if task == "pose" else 4)  # 7 joints: 6 or 3 task dims
    new = nullspace_repair(
        path, bump_basis(PHASE, 3), min_jerk_blend(PHASE), is_valid.clearance, fn, target=0.01, max_offset=max_offset
    )
    assert new is not None
    assert np.all(is_valid(densify(new, 0.01)))
    np.testing.assert_array_equal(new[0], path[0])
    drift = np.abs(fn(new) - fn(path)).max()
    assert drift <= 2e-3, drift  # the tool's path (and pose for "pose") kept along the whole primitive
    assert np.abs(new - path).max() > 0.05  # the arm did move


def test_nullspace_repair_gives_up_without_a_null_space():
    """A task as wide as the joint space leaves no self-motion: nothing to move, None."""
    spec, path, scene, _, _ = _world(0.5, 0.02)
    is_valid, _, _ = make_validity(spec, scene, margin=0.01)
    out = nullspace_repair(
        path, bump_basis(PHASE, 3), min_jerk_blend(PHASE), is_valid.clearance, lambda q: np.asarray(q), target=0.01,
        max_offset=0.8,
    )  # fmt: skip
    assert out is None


def test_the_bayeskino_methods_bump_bends_the_forearm_off_an_obstacle_above_the_bottle():
    # catches: the evaluation's bayeskino method back at PlannerConfig's 0.3 rad bump bound, which
    # cannot bend the reach of seed 3's demonstration 2 off the obstacle above the bottle (the
    # evaluation's candidate 9 of seed 3; the wrist enters it by 6 cm at phase 0.75): 5 pick:timeout
    # in that seed's 100 trials with 0.3 rad, 2 with 0.6 (docs/evaluation.md)
    from bayeskino.containers import PlannerConfig
    from bayeskino.demos import make_bartender_demos
    from bayeskino.evaluation import default_methods
    from bayeskino.planning.deform import repair
    from bayeskino.scenes import bartender_table

    demos = make_bartender_demos(5, seed=int(np.random.SeedSequence(3).generate_state(8)[0]))  # bayeskino run --seed 3
    a, b = demos.slices["pick"][2]
    path = demos.demos[2].q[a:b]
    scene = Scene((Obstacle.sphere([0.576, -0.218, 0.59], 0.054, name="above_bottle"),), bartender_table())
    is_valid, _, _ = make_validity(gen3_spec(), scene, margin=0.01)
    assert float(is_valid.clearance(path).min()) < -0.05
    bound = {m.name: m for m in default_methods(PlannerConfig())}["bayeskino"].planner.repair_max_offset
    phase = np.linspace(0.0, 1.0, len(path))
    basis = bump_basis(phase, PlannerConfig().repair_bumps)
    default = PlannerConfig().repair_max_offset  # 0.3 rad
    clearance = {}
    for max_offset in (default, bound):
        coef, _ = repair(path, basis, is_valid.clearance, target=0.01, max_offset=max_offset)
        clearance[max_offset] = float(is_valid.clearance(densify(path + basis.T @ coef, 0.01)).min())
    assert clearance[default] < -0.03 and clearance[bound] > 0.0, clearance
