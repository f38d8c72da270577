"""Analytic collision checker against python-fcl, known configurations, margins, meshes."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fcl")

from bayeskino import kinematics
from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.errors import ValidationError
from bayeskino.robot import CollisionChecker, FCLCollisionChecker
from bayeskino.robot.collision import capsule_points, capsules_in_world
from bayeskino.scenes import bartender_table

HOME = np.array([0, 0.26179939, 3.14159265, -2.26892803, 0, 0.95993109, 1.57079633])
FOLDED = np.array([0, 0.5, 0, 2.4, 0, 2.0, 0])  # gripper folded back onto base and shoulder
DOWN = np.array([0, 2.0, 0, 0, 0, 0, 0])  # the arm swung down through the table top


@pytest.fixture(scope="module")
def spec():
    return kinematics.gen3_spec()


def _random_scene(rng):
    """Three spheres and three randomly rotated boxes in the arm's workspace, plus the table."""
    obstacles = []
    for _ in range(3):
        obstacles.append(Obstacle.sphere(rng.uniform([-0.6, -0.6, 0.1], [0.6, 0.6, 0.9]), rng.uniform(0.05, 0.15)))
    for _ in range(3):
        quat = rng.normal(size=4)
        pose = np.eye(4)
        pose[:3, :3] = kinematics.quaternion_to_rotation(quat)
        pose[:3, 3] = rng.uniform([-0.6, -0.6, 0.1], [0.6, 0.6, 0.9])
        obstacles.append(Obstacle("box", pose, rng.uniform(0.05, 0.3, 3)))
    return Scene(tuple(obstacles), bartender_table())


@pytest.mark.parametrize("margin", [0.0, 0.03])
def test_agrees_with_fcl_on_5000_configurations(spec, margin):
    # 5,000 configurations: more than two blocks of the batched kernel.
    rng = np.random.default_rng(2024)
    scene = _random_scene(rng)
    q = kinematics.sample_configurations(spec, 5000, seed=rng)
    fast = CollisionChecker(spec, scene, margin=margin)
    oracle = FCLCollisionChecker(spec, scene, margin=margin)
    hit, hit_fcl = fast.in_collision(q), oracle.in_collision(q)
    clearance = fast.clearance(q)
    # Exact agreement away from a 1 mm band around the margin.
    away = np.abs(clearance - margin) > 1e-3
    assert away.sum() > 4750
    np.testing.assert_array_equal(hit[away], hit_fcl[away])
    assert 0.2 < hit.mean() < 0.8  # both verdicts well represented
    np.testing.assert_array_equal(hit, clearance < margin)


def test_obstacle_distances_match_fcl(spec):
    rng = np.random.default_rng(7)
    scene = _random_scene(rng)
    q = kinematics.sample_configurations(spec, 300, seed=rng)
    fast = CollisionChecker(spec, scene, self_collision=False)
    d = fast.pair_distances(q)
    mine = np.minimum(d["sphere"].reshape(300, -1).min(1), d["box"].reshape(300, -1).min(1))
    free = mine > 0
    fcl_d = FCLCollisionChecker(spec, scene, self_collision=False).clearance(q[free])
    np.testing.assert_allclose(mine[free], fcl_d, atol=1e-4)  # FCL's GJK tolerance


def test_known_configurations_bartender_table(spec):
    checker = CollisionChecker(spec, Scene((), bartender_table()))
    q = np.stack([np.zeros(7), HOME, DOWN, FOLDED])
    np.testing.assert_array_equal(checker.in_collision(q), [False, False, True, True])
    np.testing.assert_array_equal(FCLCollisionChecker(spec, Scene((), bartender_table())).in_collision(q), [0, 0, 1, 1])
    # The base capsule reaches 5.5 cm below its mounting face: excluded from the table test.
    base = spec.capsule_link == 0
    assert np.all(spec.capsule_a[base][:, 2] - spec.capsule_radius[base] < 0)
    assert checker.clearance(np.zeros((1, 7)))[0] > 0.1


def test_self_collision_switch(spec):
    q = FOLDED[None]
    assert CollisionChecker(spec, Scene()).in_collision(q)[0]
    assert not CollisionChecker(spec, Scene(), self_collision=False).in_collision(q)[0]
    # Adjacent links overlap by construction and are never flagged: the vertical arm is free.
    assert not CollisionChecker(spec, Scene()).in_collision(np.zeros((1, 7)))[0]


def test_random_postures_rarely_self_collide(spec):
    q = kinematics.sample_configurations(spec, 5000, seed=3)
    frac = CollisionChecker(spec, Scene()).in_collision(q).mean()
    assert 0.005 < frac < 0.1  # measured 3 %: real folds only, no always-colliding pair


def test_sphere_at_tool_and_clearance_monotone(spec):
    tool = kinematics.ee_pose(spec, HOME[None])[0, :3, 3]
    gaps = np.array([0.3, 0.2, 0.1, 0.05, 0.0])
    clear = []
    for g in gaps:
        scene = Scene((Obstacle.sphere(tool + np.array([g + 0.15, 0, 0]), 0.05),))
        clear.append(CollisionChecker(spec, scene, self_collision=False).clearance(HOME[None])[0])
    assert np.all(np.diff(clear) < 0)
    inside = Scene((Obstacle.sphere(tool, 0.05),))
    assert CollisionChecker(spec, inside).in_collision(HOME[None])[0]


def test_margin_flags_near_misses(spec):
    tool = kinematics.ee_pose(spec, HOME[None])[0, :3, 3]
    scene = Scene((Obstacle.sphere(tool + np.array([0.0, 0.0, -0.3]), 0.05),))
    c = CollisionChecker(spec, scene).clearance(HOME[None])[0]
    assert c > 0
    assert not CollisionChecker(spec, scene, margin=0.9 * c).in_collision(HOME[None])[0]
    assert CollisionChecker(spec, scene, margin=1.1 * c).in_collision(HOME[None])[0]


def test_mesh_obstacle_goes_through_fcl(spec):
    import trimesh

    center = np.array([0.45, 0.0, 0.35])
    box = trimesh.creation.box(extents=[0.2, 0.3, 0.4])
    pose = np.eye(4)
    pose[:3, 3] = center
    mesh = Obstacle("mesh", pose, np.ones(3), vertices=box.vertices, faces=box.faces)
    q = kinematics.sample_configurations(spec, 300, seed=9)
    as_mesh = CollisionChecker(spec, Scene((mesh,))).in_collision(q)
    as_box = CollisionChecker(spec, Scene((Obstacle.box(center, np.array([0.2, 0.3, 0.4])),)))
    clear = as_box.clearance(q)
    away = np.abs(clear) > 1e-3
    np.testing.assert_array_equal(as_mesh[away], as_box.in_collision(q)[away])
    assert as_mesh.any() and not as_mesh.all()


def test_bad_input(spec):
    with pytest.raises(ValidationError, match="margin"):
        CollisionChecker(spec, Scene(), margin=-0.1)
    with pytest.raises(ValidationError, match="RobotSpec"):
        CollisionChecker("gen3", Scene())
    with pytest.raises(ValidationError, match=r"\(B, 7\)"):
        CollisionChecker(spec, Scene()).in_collision(np.zeros(7))


def test_capsule_points_fast_path(spec, rng):
    q = kinematics.sample_configurations(spec, 50, seed=rng)
    a, b = capsule_points(spec, q)
    a_ref, b_ref = capsules_in_world(spec, kinematics.fk(spec, q))
    np.testing.assert_allclose(a, a_ref, atol=1e-14)
    np.testing.assert_allclose(b, b_ref, atol=1e-14)
