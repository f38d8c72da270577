"""Physics playback: tracking within limits, too-fast motions flagged, contacts reported."""

from __future__ import annotations

import numpy as np
import pytest
from _sim_motion import sphere_clearance

from bayeskino.containers import JointTrajectory, Obstacle, Scene, SimConfig, SimResult
from bayeskino.errors import ValidationError
from bayeskino.io import load, save
from bayeskino.kinematics import fk
from bayeskino.scenes import bartender_table
from bayeskino.sim import scale_time, simulate


@pytest.fixture(scope="module")
def nominal(motion, table_scene, spec) -> SimResult:
    return simulate(motion, table_scene, spec)


def test_motion_is_within_the_urdf_limits(motion, spec):
    # The reference itself must be feasible, or the next test would prove nothing.
    assert np.all(np.abs(motion.qd).max(axis=0) <= spec.qd_max)
    assert np.all(np.abs(motion.qdd).max(axis=0) <= spec.qdd_max)


def test_tracks_within_tolerance_and_torque_limits(nominal, motion, spec):
    assert nominal.t.shape == motion.t.shape
    assert np.all(nominal.tracking_rms < 0.02), nominal.summary()
    assert nominal.tracking_ok and nominal.torque_ok and nominal.velocity_ok, nominal.summary()
    assert nominal.collision_free and nominal.ok
    assert np.all(nominal.peak_torque <= spec.effort_max)
    assert np.all(nominal.saturation == 0)
    # The shoulder carries the arm: its torque is far from zero, so torques were really recorded.
    assert nominal.peak_torque[1] > 5.0
    np.testing.assert_allclose(nominal.torque, nominal.torque_command)
    # The end-effector path is the FK of the simulated joints and close to the reference's.
    np.testing.assert_allclose(nominal.ee_path, fk(spec, nominal.q)[:, spec.ee_index, :3, 3], atol=1e-9)
    np.testing.assert_allclose(nominal.ee_path_ref, fk(spec, motion.q)[:, spec.ee_index, :3, 3], atol=1e-9)
    assert np.abs(nominal.ee_path - nominal.ee_path_ref).max() < 0.01


def test_five_times_faster_is_reported_as_violating(motion, table_scene, spec):
    fast = scale_time(motion, 0.2)
    assert fast.duration == pytest.approx(0.2 * motion.duration)
    r = simulate(fast, table_scene, spec)
    assert not (r.torque_ok and r.tracking_ok)
    assert not r.ok
    assert r.torque_ratio.max() > 2.0  # 25x the accelerations: far beyond the motors
    assert r.saturation.max() > 0
    assert not r.torque_ok and "VIOLATED" in r.summary()


def test_pd_with_gravity_compensation_tracks_too(motion, table_scene, spec):
    r = simulate(motion, table_scene, spec, controller="pd_gravity")
    assert r.controller == "pd_gravity"
    assert np.all(r.tracking_rms < 0.02) and r.torque_ok, r.summary()
    # Without feed-forward it lags more than computed torque does.
    ct = simulate(motion, table_scene, spec, config=SimConfig(controller="computed_torque"))
    assert r.tracking_rms.max() > 10 * ct.tracking_rms.max()


def test_clear_obstacle_no_contact_and_obstacle_on_the_path_reports_it(motion, spec):
    i_hit = int(np.searchsorted(motion.t, 3.0))  # mid-way from picking to shaking
    ee = fk(spec, motion.q)[:, spec.ee_index, :3, 3]
    hit = ee[i_hit]
    r_obs = 0.05
    clearance_hit = sphere_clearance(spec, motion.q, hit, r_obs)
    assert clearance_hit[0] > 0.02 and clearance_hit.min() < -0.05  # starts free, then runs through it

    # An obstacle the planner's capsule check sees 4 cm clear of the arm all along.
    free_center = np.array([0.15, -0.45, 0.35])
    clearance_free = sphere_clearance(spec, motion.q, free_center, r_obs)
    assert clearance_free.min() > 0.04

    free_scene = Scene((Obstacle.sphere(free_center, r_obs, "ball"),), bartender_table())
    hit_scene = Scene((Obstacle.sphere(hit, r_obs, "ball"),), bartender_table())
    # The planner's own collision checker agrees: every sample free in one scene, not in the other.
    from bayeskino.robot import CollisionChecker

    assert not CollisionChecker(spec, free_scene, self_collision=False).in_collision(motion.q).any()
    assert CollisionChecker(spec, hit_scene, self_collision=False).in_collision(motion.q).any()

    free = simulate(motion, free_scene, spec)
    assert free.collision_free and free.ok, free.summary()
    assert free.obstacle_names == ("ball", "table")

    blocked = simulate(motion, hit_scene, spec)
    assert not blocked.collision_free
    pairs = blocked.contact_pairs()
    assert all(obstacle == "ball" for _, obstacle in pairs)
    assert {link for link, _ in pairs} & {"bracelet_link", "end_effector_link", "spherical_wrist_2_link"}
    first = blocked.contact_time.min()
    # First contact where the planner's model says the clearance runs out (within 0.1 s).
    t_cross = motion.t[np.argmax(clearance_hit < 0)]
    assert abs(first - t_cross) < 0.1
    assert blocked.contact_depth.max() > 0 and blocked.contact_force.max() > 0
    assert np.all(np.linalg.norm(blocked.contact_position - hit, axis=1) < r_obs + 0.01)
    assert not blocked.tracking_ok  # the rigid ball stops the arm


def test_rejects_a_trajectory_of_another_robot(table_scene, spec):
    t = np.linspace(0, 1, 11)
    z = np.zeros((11, 6))
    with pytest.raises(ValidationError, match="6 joints"):
        simulate(JointTrajectory(t, z, z, z), table_scene, spec)
    z7 = np.zeros((11, 7))
    wrong = JointTrajectory(t, z7, z7, z7, joint_names=tuple(f"j{i}" for i in range(7)))
    with pytest.raises(ValidationError, match="joint names"):
        simulate(wrong, table_scene, spec)


def test_result_round_trips_through_io(nominal, tmp_path):
    path = save(nominal, tmp_path / "sim.npz")
    back = load(path, SimResult)
    np.testing.assert_array_equal(back.q, nominal.q)
    np.testing.assert_array_equal(back.peak_torque, nominal.peak_torque)
    assert back.link_names == nominal.link_names and back.ok == nominal.ok


def test_result_validates_shapes(nominal):
    import dataclasses

    with pytest.raises(ValidationError, match="q_ref"):
        dataclasses.replace(nominal, q_ref=nominal.q_ref[:-1])
    with pytest.raises(ValidationError, match="contact_link"):
        dataclasses.replace(nominal, contact_time=np.zeros(1), contact_link=np.zeros(2, int))
