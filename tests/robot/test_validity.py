"""make_validity: the planner's numpy callables for the Gen3."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fcl")

from bayeskino import kinematics
from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.errors import ValidationError
from bayeskino.robot import make_validity
from bayeskino.scenes import bartender_table

HOME = np.array([0, 0.26179939, 3.14159265, -2.26892803, 0, 0.95993109, 1.57079633])


@pytest.fixture(scope="module")
def spec():
    return kinematics.gen3_spec()


def test_is_valid_limits_and_collisions(spec):
    is_valid, _, _ = make_validity(spec, Scene((), bartender_table()))
    over = HOME.copy()
    over[1] = 2.3  # beyond +-2.24
    down = np.array([0, 2.0, 0, 0, 0, 0, 0])
    nan = np.full(7, np.nan)
    np.testing.assert_array_equal(is_valid(np.stack([HOME, over, down, nan])), [True, False, False, False])


def test_check_motion_catches_a_collision_between_waypoints(spec):
    # Sweep joint 1 through a sphere that neither end point touches.
    start, end = HOME.copy(), HOME.copy()
    start[0], end[0] = -0.6, 0.6
    tool = kinematics.ee_pose(spec, HOME[None])[0, :3, 3]
    scene = Scene((Obstacle.sphere(tool, 0.05),), bartender_table())
    is_valid, check_motion, _ = make_validity(spec, scene)
    assert is_valid(np.stack([start, end])).all()
    assert not check_motion(np.stack([start, end]))
    assert check_motion(np.stack([start, start + 0.01]))
    coarse = make_validity(spec, scene, step=2.0)[1]
    assert coarse(np.stack([start, end]))  # a 1.2 rad jump is not densified at step = 2 rad


def test_ee_position_is_tool_frame(spec, rng):
    _, _, ee_position = make_validity(spec, Scene())
    q = kinematics.sample_configurations(spec, 10, seed=rng)
    np.testing.assert_allclose(ee_position(q), kinematics.fk(spec, q)[:, spec.link_names.index("tool_frame"), :3, 3])


def test_accepts_a_robot():
    pytest.importorskip("pytorch_kinematics")
    from bayeskino.robot import Robot

    is_valid, _, _ = make_validity(Robot.gen3(), Scene())
    assert is_valid(HOME[None])[0]


def test_bad_input(spec):
    is_valid, check_motion, _ = make_validity(spec, Scene())
    with pytest.raises(ValidationError, match="is_valid"):
        is_valid(np.zeros(7))
    with pytest.raises(ValidationError, match="step"):
        make_validity(spec, Scene(), step=0.0)
    assert not check_motion(np.full((2, 7), np.nan))
