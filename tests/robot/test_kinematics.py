"""Robot (pytorch-kinematics) against the fact sheet and against the numpy fast path."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytorch_kinematics")

from bayeskino import kinematics
from bayeskino.errors import ValidationError
from bayeskino.robot import Robot, load_robot

# specs/kinova_gen3.md section 4.3 (end_effector_link; tool_frame = +0.12 m along its z).
CHECK = {
    "q0": ([0, 0, 0, 0, 0, 0, 0], (0.000000, -0.024850, 1.187385), (1, 0, 0, 0), (0.000000, -0.024850, 1.307385)),
    "qA": (
        [0.3, -0.8, 1.2, 1.5, -0.6, 1.0, 0.4],
        (-0.197539, -0.327975, 0.668538),
        (0.710943, 0.476099, 0.515821, 0.042649),
        (-0.104653, -0.403930, 0.670280),
    ),
    "qB": (
        [-1.9, 1.1, -2.6, -2.0, 2.4, -1.7, 3.0],
        (0.096173, 0.524642, 0.274450),
        (0.353089, -0.416286, -0.285193, -0.787844),
        (0.150717, 0.613843, 0.333339),
    ),
    "Home": (
        [0, 0.26179939, 3.14159265, -2.26892803, 0, 0.95993109, 1.57079633],
        (0.456665, 0.001350, 0.433724),
        (0.5, 0.5, 0.5, 0.5),
        (0.576665, 0.001350, 0.433724),
    ),
}


@pytest.fixture(scope="module")
def robot():
    return Robot.gen3()


@pytest.mark.parametrize("name", list(CHECK))
def test_pk_fk_matches_fact_sheet(robot, name):
    q, ee_p, ee_quat, tool_p = CHECK[name]
    frames = robot.fk(np.array([q], dtype=float))
    assert frames.shape == (1, len(robot.link_names), 4, 4) and frames.dtype == np.float64
    ee = frames[0, robot.link_names.index("end_effector_link")]
    np.testing.assert_allclose(ee[:3, 3], ee_p, atol=1e-5)
    np.testing.assert_allclose(kinematics.rotation_to_quaternion(ee[:3, :3]), ee_quat, atol=1e-5)
    np.testing.assert_allclose(frames[0, -1, :3, 3], tool_p, atol=1e-5)
    np.testing.assert_allclose(robot.ee_position(np.array([q], dtype=float))[0], tool_p, atol=1e-5)
    np.testing.assert_allclose(robot.ee_orientation(np.array([q], dtype=float))[0], ee_quat, atol=1e-5)


def test_fast_path_equals_pytorch_kinematics(robot, rng):
    q = kinematics.sample_configurations(robot.spec, 1000, seed=rng)
    q[:100] *= 3.0  # continuous joints beyond +-pi too
    np.testing.assert_allclose(robot.fk(q), robot.fk_fast(q), rtol=0, atol=1e-9)


def test_pk_batched_equals_looped(robot, rng):
    q = kinematics.sample_configurations(robot.spec, 32, seed=rng)
    looped = np.stack([robot.fk(qi[None])[0] for qi in q])
    np.testing.assert_allclose(robot.fk(q), looped, rtol=0, atol=1e-12)


def test_jacobian_equals_pytorch_kinematics(robot, rng):
    import torch

    q = kinematics.sample_configurations(robot.spec, 20, seed=rng)
    jac_pk = robot.chain.jacobian(torch.as_tensor(q)).numpy()
    np.testing.assert_allclose(robot.jacobian(q), jac_pk, atol=1e-9)


def test_ik_position_and_quaternion_round_trip(robot):
    q_true = kinematics.sample_configurations(robot.spec, 50, seed=8)
    pos, quat = robot.ee_position(q_true), robot.ee_orientation(q_true)
    res = robot.ik(position=pos, orientation=quat, seed=0)
    assert res.success.mean() >= 0.98
    ok = res.success
    np.testing.assert_allclose(robot.fk(res.q)[ok, -1, :3, 3], pos[ok], atol=1e-3)
    got = robot.ee_orientation(res.q[ok])
    angle = 2 * np.arccos(np.clip(np.abs(np.sum(got * quat[ok], axis=1)), 0, 1))
    assert np.all(angle <= np.deg2rad(0.5))
    assert np.all((res.q >= robot.spec.q_min) & (res.q <= robot.spec.q_max))


def test_ik_unreachable_position_fails(robot):
    res = robot.ik(position=[0.0, 0.0, 1.6], seed=0, restarts=2)
    assert not res.success[0]


def test_bad_input(robot):
    with pytest.raises(ValidationError, match="exactly one"):
        robot.ik(seed=0)
    with pytest.raises(ValidationError, match=r"\(B, 7\)"):
        robot.fk(np.zeros((2, 6)))
    with pytest.raises(ValidationError, match="NaN"):
        robot.fk(np.full((1, 7), np.nan))


def test_load_robot_is_gen3(robot):
    other = load_robot(kinematics.gen3_spec())
    q = kinematics.sample_configurations(other.spec, 3, seed=1)
    np.testing.assert_array_equal(other.fk(q), robot.fk(q))
