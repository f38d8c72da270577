"""Planning on the Gen3 among mesh obstacles: a jug made with trimesh on the direct route, and one around the goal."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fcl")
pytest.importorskip("trimesh")

import trimesh
from _toys import REACH_REF, REACH_T, make_library, make_posterior

from bayeskino.containers import PlannerConfig, PlanningProblem, Scene
from bayeskino.interfaces import densify
from bayeskino.kinematics import gen3_spec
from bayeskino.planning import build_sample_space, plan
from bayeskino.robot import FCLCollisionChecker, make_validity
from bayeskino.robot.meshes import TriangleMesh, points_inside
from bayeskino.scenes import bartender_table, obstacle_from_trimesh

Q0 = np.array([0.0, 0.6, 0.0, 1.6, 0.0, 0.9, 1.57])  # the tool 16 cm above the table
#: A reach slice over three primitive types of the Gen3 (rad): 2 -> {5, 7}, 5 <-> 7, 7 -> 2.
TYPES = {
    2: {"mean": np.array([0.3, 0.1, 0.0, -0.2, 0.0, 0.1, 0.0]), "std": 0.1},
    5: {"mean": np.array([-0.2, 0.05, 0.0, 0.15, 0.0, -0.05, 0.0]), "std": 0.1},
    7: {"mean": np.array([0.25, -0.1, 0.0, 0.1, 0.0, 0.0, 0.0]), "std": 0.1},
}
Q_GOAL = Q0 + TYPES[2]["mean"] + TYPES[7]["mean"]
CFG = PlannerConfig(max_iterations=300, time_limit_s=None, waypoint_step=0.05, node_selection="informed")
JUG_PROFILE = np.array(
    [[0, 0], [0.07, 0], [0.08, 0.12], [0.05, 0.2], [0.03, 0.24], [0.03, 0.27], [0.02, 0.27], [0.02, 0.24],
     [0.04, 0.2], [0.07, 0.12], [0.06, 0.01], [0, 0.01]]
)  # fmt: skip


@pytest.fixture(scope="module")
def setup():
    post = make_posterior("pick", REACH_T, REACH_REF, seed=0)
    lib = make_library("pick", TYPES, seed=1)
    spec = gen3_spec()
    _, _, ee = make_validity(spec, Scene((), bartender_table()))
    return spec, build_sample_space(post, lib, seed=0), lib, ee(Q_GOAL[None])[0]


def _jug_scene(scale: float, xyz: np.ndarray) -> Scene:
    jug = trimesh.creation.revolve(JUG_PROFILE * scale, sections=24)
    pose = np.eye(4)
    pose[:3, 3] = xyz
    return Scene((obstacle_from_trimesh(jug, pose, name="jug"),), bartender_table())


def _plans(setup, scene, seeds):
    spec, space, lib, goal = setup
    is_valid, check_motion, ee = make_validity(spec, scene)
    return [
        plan(PlanningProblem(Q0, goal, 0.05), space, lib, is_valid=is_valid, check_motion=check_motion,
             ee_position=ee, config=CFG, seed=s)
        for s in seeds
    ]  # fmt: skip


def test_plans_go_around_a_jug_on_the_direct_route(setup):
    spec, _, _, goal = setup
    direct = Q0 + np.linspace(0, 1, 50)[:, None] * (Q_GOAL - Q0)
    _, _, ee = make_validity(spec, Scene())
    scene = _jug_scene(0.7, np.array([*ee(direct[25:26])[0, :2], 0.0]))  # a 19 cm jug under the route's middle
    is_valid, check_motion, _ = make_validity(spec, scene)
    oracle = FCLCollisionChecker(spec, scene)
    # The mesh blocks the direct motion, and FCL agrees; both ends are free.
    assert not check_motion(direct)
    assert oracle.in_collision(densify(direct, 0.01)).any()
    assert is_valid(direct[[0, -1]]).all()
    plans = _plans(setup, scene, range(20))
    # measured 16 of 20 (80 %); a true rate of 0.8 gives fewer than 12 of 20 with probability ~1 %
    assert sum(p.success for p in plans) >= 12
    for p in plans:
        fine = densify(p.q, 0.01)  # 5x finer than the planner's waypoint step
        assert not oracle.in_collision(fine).any()  # every returned path, successful or not
        if p.success:
            assert np.linalg.norm(ee(p.q[-1:])[0] - goal) <= 0.05


def test_a_goal_inside_a_jug_is_never_reached(setup):
    spec, _, _, goal = setup
    # The goal point lies in the cavity of a 0.54 m jug: not in the solid, but behind walls and a
    # 4 cm neck no capsule passes.
    scene = _jug_scene(2.0, goal - np.array([0.0, 0.0, 0.15]))
    assert not points_inside(goal[None], TriangleMesh.from_obstacle(scene.obstacles[0]))[0]
    oracle = FCLCollisionChecker(spec, scene)
    for p in _plans(setup, scene, range(6)):
        assert not p.success and p.goal_distance > 0.05
        assert not oracle.in_collision(densify(p.q, 0.01)).any()
