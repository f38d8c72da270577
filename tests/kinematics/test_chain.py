"""bayeskino.kinematics: URDF parsing, numpy FK against the fact sheet, Jacobian, IK."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino import kinematics
from bayeskino.errors import RobotError, ValidationError

# specs/kinova_gen3.md section 4.3 (end_effector_link in base_link, exact pi URDF).
POSES = {
    "q0": np.zeros(7),
    "qA": np.array([0.3, -0.8, 1.2, 1.5, -0.6, 1.0, 0.4]),
    "qB": np.array([-1.9, 1.1, -2.6, -2.0, 2.4, -1.7, 3.0]),
    "Home": np.array([0, 0.26179939, 3.14159265, -2.26892803, 0, 0.95993109, 1.57079633]),
}
EE_POS = {
    "q0": (0.000000, -0.024850, 1.187385),
    "qA": (-0.197539, -0.327975, 0.668538),
    "qB": (0.096173, 0.524642, 0.274450),
    "Home": (0.456665, 0.001350, 0.433724),
}
EE_QUAT = {
    "q0": (1, 0, 0, 0),
    "qA": (0.710943, 0.476099, 0.515821, 0.042649),
    "qB": (0.353089, -0.416286, -0.285193, -0.787844),
    "Home": (0.5, 0.5, 0.5, 0.5),
}
TOOL_POS = {
    "q0": (0.000000, -0.024850, 1.307385),
    "qA": (-0.104653, -0.403930, 0.670280),
    "qB": (0.150717, 0.613843, 0.333339),
    "Home": (0.576665, 0.001350, 0.433724),
}
ELBOW = {"q0": (0, -0.018125, 0.705570), "qA": (-0.296464, 0.076990, 0.573694), "qB": (-0.115761, 0.358291, 0.472736)}
WRIST = {"q0": (0, -0.024675, 1.019930), "qA": (-0.327119, -0.221933, 0.666271), "qB": (0.019930, 0.400274, 0.192225)}
# Section 2.3: frame origins and z axes at q = 0.
ORIGINS_Q0 = {
    "shoulder_link": ((0, 0, 0.15643), (0, 0, -1)),
    "half_arm_1_link": ((0, -0.005375, 0.28481), (0, 1, 0)),
    "half_arm_2_link": ((0, -0.01175, 0.49519), (0, 0, -1)),
    "forearm_link": ((0, -0.018125, 0.70557), (0, 1, 0)),
    "spherical_wrist_1_link": ((0, -0.0245, 0.914), (0, 0, -1)),
    "spherical_wrist_2_link": ((0, -0.024675, 1.01993), (0, 1, 0)),
    "bracelet_link": ((0, -0.02485, 1.12586), (0, 0, -1)),
    "end_effector_link": ((0, -0.02485, 1.187385), (0, 0, 1)),
}

PLANAR = """<?xml version="1.0"?>
<robot name="planar2" xmlns:bayeskino="https://bayeskino.invalid/urdf">
  <link name="base"/>
  <link name="l1">
    <collision name="capsule"><origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry></collision>
  </link>
  <link name="l2"/>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/><bayeskino:acceleration value="2"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit velocity="1" effort="1"/></joint>
  <joint name="tipj" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.3 0 0"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def spec():
    return kinematics.gen3_spec()


def test_spec_contents(spec):
    assert spec.num_joints == 7
    assert spec.link_names[-2:] == ("end_effector_link", "tool_frame")
    assert spec.ee_link == "tool_frame"
    np.testing.assert_array_equal(spec.continuous, [True, False, True, False, True, False, True])
    np.testing.assert_allclose(spec.q_max[[1, 3, 5]], [2.24, 2.57, 2.09])
    assert np.all(np.isinf(spec.q_max[spec.continuous]))
    np.testing.assert_allclose(spec.qd_max, [1.3963] * 4 + [1.2218] * 3)
    np.testing.assert_allclose(spec.qdd_max, [20.0] * 4 + [25.0] * 3)
    np.testing.assert_allclose(spec.effort_max, [39] * 4 + [9] * 3)
    assert len(spec.capsule_radius) == 9  # 8 arm links + gripper
    np.testing.assert_allclose(spec.capsule_a[1], [0, 0.002, -0.042])
    np.testing.assert_allclose(spec.capsule_b[1], [0, 0.006, -0.132])
    assert spec.capsule_radius[1] == pytest.approx(0.061)
    assert kinematics.gen3_spec() is spec  # cached


@pytest.mark.parametrize("name", list(POSES))
def test_fk_matches_fact_sheet(spec, name):
    frames = kinematics.fk(spec, POSES[name][None])[0]
    ee = frames[spec.link_names.index("end_effector_link")]
    np.testing.assert_allclose(ee[:3, 3], EE_POS[name], atol=1e-5)
    np.testing.assert_allclose(kinematics.rotation_to_quaternion(ee[:3, :3]), EE_QUAT[name], atol=1e-5)
    np.testing.assert_allclose(frames[spec.ee_index, :3, 3], TOOL_POS[name], atol=1e-5)
    if name in ELBOW:
        np.testing.assert_allclose(frames[spec.link_names.index("forearm_link"), :3, 3], ELBOW[name], atol=1e-5)
        np.testing.assert_allclose(
            frames[spec.link_names.index("spherical_wrist_2_link"), :3, 3], WRIST[name], atol=1e-5
        )


def test_rotation_matrix_qa(spec):
    r = kinematics.fk(spec, POSES["qA"][None])[0, spec.link_names.index("end_effector_link"), :3, :3]
    want = [[0.464220, 0.430521, 0.774049], [0.551805, 0.543022, -0.632960], [-0.692828, 0.720957, 0.014518]]
    np.testing.assert_allclose(r, want, atol=1e-5)


def test_frame_origins_at_zero(spec):
    frames = kinematics.fk(spec, np.zeros((1, 7)))[0]
    np.testing.assert_array_equal(frames[0], np.eye(4))
    for link, (origin, z) in ORIGINS_Q0.items():
        f = frames[spec.link_names.index(link)]
        np.testing.assert_allclose(f[:3, 3], origin, atol=1e-6, err_msg=link)  # sheet: 6 decimals
        np.testing.assert_allclose(f[:3, 2], z, atol=1e-12, err_msg=link)


def test_batched_equals_looped_and_rigid(spec, rng):
    q = kinematics.sample_configurations(spec, 64, seed=rng)
    batched = kinematics.fk(spec, q)
    looped = np.stack([kinematics.fk(spec, qi[None])[0] for qi in q])
    np.testing.assert_array_equal(batched, looped)
    r = batched[..., :3, :3]
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    np.testing.assert_allclose(kinematics.ee_pose(spec, q), batched[:, spec.ee_index])


def test_jacobian_matches_finite_differences(spec, rng):
    q = kinematics.sample_configurations(spec, 5, seed=rng)
    jac = kinematics.jacobian(spec, q)
    eps = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = eps
        tp, tm = kinematics.ee_pose(spec, q + dq), kinematics.ee_pose(spec, q - dq)
        np.testing.assert_allclose(jac[:, :3, j], (tp[:, :3, 3] - tm[:, :3, 3]) / (2 * eps), atol=1e-8)
        _, dw = kinematics.pose_error(tm, tp)
        np.testing.assert_allclose(jac[:, 3:, j], dw / (2 * eps), atol=1e-8)


def test_quaternion_round_trip(rng):
    quat = rng.normal(size=(200, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat[quat[:, 0] < 0] *= -1
    np.testing.assert_allclose(
        kinematics.rotation_to_quaternion(kinematics.quaternion_to_rotation(quat)), quat, atol=1e-12
    )
    # half turns (w = 0) are the hard case of the conversion
    for axis in np.eye(3):
        r = kinematics.quaternion_to_rotation(np.r_[0.0, axis])
        np.testing.assert_allclose(np.abs(kinematics.rotation_to_quaternion(r)), np.abs(np.r_[0.0, axis]), atol=1e-12)


def test_pose_error_angles(rng):
    axis = rng.normal(size=(50, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0, np.pi, 50)
    angle[:3] = [0.0, np.pi, np.pi - 1e-6]
    quat = np.c_[np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis]
    target = np.tile(np.eye(4), (50, 1, 1))
    target[:, :3, :3] = kinematics.quaternion_to_rotation(quat)
    _, dw = kinematics.pose_error(np.tile(np.eye(4), (50, 1, 1)), target)
    np.testing.assert_allclose(np.linalg.norm(dw, axis=1), angle, atol=1e-7)
    # direction is the axis (up to sign at exactly pi)
    cos = np.abs(np.sum(dw[3:] * axis[3:], axis=1)) / np.linalg.norm(dw[3:], axis=1)
    np.testing.assert_allclose(cos, 1.0, atol=1e-9)


def test_planar_two_link_closed_form():
    spec = kinematics.parse_urdf(PLANAR, ee_link="tip", default_acceleration=5.0)
    assert spec.joint_names == ("j1", "j2")
    np.testing.assert_allclose(spec.qdd_max, [2.0, 5.0])
    np.testing.assert_array_equal(spec.continuous, [False, True])
    np.testing.assert_allclose(spec.capsule_a, [[0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(spec.capsule_b, [[0.5, 0, 0]], atol=1e-12)
    q = np.array([[0.3, 0.7], [-1.2, 2.5], [0.0, 0.0]])
    p = kinematics.ee_pose(spec, q)[:, :3, 3]
    a1, a12 = q[:, 0], q[:, 0] - q[:, 1]  # j2 turns about -z
    want = np.c_[0.5 * np.cos(a1) + 0.3 * np.cos(a12), 0.5 * np.sin(a1) + 0.3 * np.sin(a12), np.full(3, 0.1)]
    np.testing.assert_allclose(p, want, atol=1e-12)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("<robot><link", "not valid XML"),
        ("<robt/>", "root element"),
        (PLANAR.replace('type="revolute"', 'type="prismatic"'), "not supported"),
        (PLANAR.replace('<limit lower="-3" upper="3"', "<limit"), "lower and upper"),
        (PLANAR, "acceleration"),  # j2 has no acceleration and no default is given
    ],
)
def test_parse_errors(text, match):
    with pytest.raises(RobotError, match=match):
        kinematics.parse_urdf(text, ee_link="tip")


def test_parse_unknown_ee_link():
    with pytest.raises(RobotError, match="ee_link"):
        kinematics.parse_urdf(PLANAR, ee_link="gripper", default_acceleration=1.0)


def test_fk_rejects_bad_shape(spec):
    with pytest.raises(ValidationError, match=r"\(B, 7\)"):
        kinematics.fk(spec, np.zeros(7))


def test_ik_round_trip_200_poses(spec):
    q_true = kinematics.sample_configurations(spec, 200, seed=7)
    target = kinematics.ee_pose(spec, q_true)
    res = kinematics.ik(spec, target, seed=3)
    # Every reported success really is within 1 mm and 0.5 deg (checked by an independent FK call).
    dp, dw = kinematics.pose_error(kinematics.ee_pose(spec, res.q), target)
    assert np.all(np.linalg.norm(dp, axis=1)[res.success] <= 1e-3)
    assert np.all(np.linalg.norm(dw, axis=1)[res.success] <= np.deg2rad(0.5))
    np.testing.assert_allclose(res.position_error, np.linalg.norm(dp, axis=1), atol=1e-12)
    # All these poses are reachable: allow at most 2 % explicit failures (measured: 0 of 200).
    assert res.success.mean() >= 0.98
    assert np.all(res.q >= spec.q_min) and np.all(res.q <= spec.q_max)
    assert np.all(np.abs(res.q[:, spec.continuous]) <= np.pi)


def test_ik_reports_unreachable_target(spec):
    far = np.eye(4)
    far[:3, 3] = [2.0, 0.0, 0.5]  # 2 m away: beyond the 0.9 m + 0.12 m reach
    res = kinematics.ik(spec, far, seed=0, restarts=3)
    assert not res.success[0]
    assert res.position_error[0] > 0.5


def test_ik_warm_start_stays_near(spec):
    q_true = kinematics.sample_configurations(spec, 20, seed=11)
    q_init = q_true + 0.05
    res = kinematics.ik(spec, kinematics.ee_pose(spec, q_true), seed=0, q_init=q_init, branch="nearest")
    assert res.all_succeeded
    # Redundant arm: not the same q, but close to the warm start.
    assert np.max(np.abs(res.q - q_init)) < 0.3


def test_ik_position_only(spec):
    q_true = kinematics.sample_configurations(spec, 20, seed=5)
    p = kinematics.ee_pose(spec, q_true)
    target = np.tile(np.eye(4), (20, 1, 1))
    target[:, :3, 3] = p[:, :3, 3]
    res = kinematics.ik(spec, target, seed=1, position_only=True)
    assert res.all_succeeded
    np.testing.assert_allclose(kinematics.ee_pose(spec, res.q)[:, :3, 3], p[:, :3, 3], atol=1e-3)
    np.testing.assert_array_equal(res.rotation_error, 0.0)


def test_ik_same_seed_same_answer(spec):
    target = kinematics.ee_pose(spec, kinematics.sample_configurations(spec, 5, seed=2))
    a, b = kinematics.ik(spec, target, seed=4), kinematics.ik(spec, target, seed=4)
    np.testing.assert_array_equal(a.q, b.q)


def test_ik_bad_input(spec):
    with pytest.raises(ValidationError, match="target_pose"):
        kinematics.ik(spec, np.eye(3), seed=0)
    with pytest.raises(ValidationError, match="q_init"):
        kinematics.ik(spec, np.eye(4), seed=0, q_init=np.zeros(6))
    with pytest.raises(ValidationError, match="nearest"):
        kinematics.ik(spec, np.eye(4), seed=0, branch="nearest")
