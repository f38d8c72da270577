"""The MuJoCo model is the planner's Gen3: kinematics, masses, limits and gravity torques."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from bayeskino.containers import Obstacle, Scene, SimConfig
from bayeskino.errors import SimulationError
from bayeskino.kinematics import fk
from bayeskino.sim import body_positions, build_model
from bayeskino.sim.controllers import TrackingController

# Fact sheet section 4.3: tool_frame (0.12 m beyond the flange) positions, m.
Q_REF = {
    "q0": (np.zeros(7), (0.000000, -0.024850, 1.307385)),
    "qA": (np.array([0.3, -0.8, 1.2, 1.5, -0.6, 1.0, 0.4]), (-0.104653, -0.403930, 0.670280)),
    "qB": (np.array([-1.9, 1.1, -2.6, -2.0, 2.4, -1.7, 3.0]), (0.150717, 0.613843, 0.333339)),
}


def _inertials(urdf: str) -> dict[str, tuple[float, np.ndarray]]:
    out = {}
    for link in ET.fromstring(urdf).iter("link"):
        inertial = link.find("inertial")
        if inertial is not None:
            com = np.array([float(v) for v in inertial.find("origin").get("xyz").split()])
            out[link.get("name")] = (float(inertial.find("mass").get("value")), com)
    return out


def test_tool_frame_matches_fact_sheet_and_numpy_fk(spec, table_scene):
    sm = build_model(spec, table_scene)
    q = np.stack([v[0] for v in Q_REF.values()])
    p = body_positions(sm, q, sm.ee_body)
    np.testing.assert_allclose(p, np.array([v[1] for v in Q_REF.values()]), atol=2e-5)
    rng = np.random.default_rng(0)
    qr = rng.uniform(-2.0, 2.0, (20, 7))
    every = body_positions(sm, qr, sm.link_bodies)
    np.testing.assert_allclose(every, fk(spec, qr)[:, :, :3, 3], atol=1e-9)


def test_masses_limits_damping_and_capsules(spec, table_scene):
    cfg = SimConfig(tool_mass=0.921)
    sm = build_model(spec, table_scene, cfg)
    m = sm.model
    inertials = _inertials(spec.urdf)
    for name, (mass, com) in inertials.items():
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        assert m.body_mass[b] == pytest.approx(mass, abs=1e-12)
        np.testing.assert_allclose(m.body_ipos[b], com, atol=1e-12)
    flange = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "end_effector_link")
    # MuJoCo's own URDF import would have made this 4.3 kg (its gripper capsule at water density).
    assert m.body_mass[flange] == pytest.approx(0.921)
    assert m.body_mass.sum() == pytest.approx(8.052 + 0.921, abs=1e-3)  # fact sheet: 8.052 kg arm, no vision
    np.testing.assert_allclose(m.actuator_ctrlrange[sm.actuator_index, 1], spec.effort_max)
    np.testing.assert_allclose(m.dof_damping[sm.dof_index], 0.1)
    assert np.all(m.jnt_limited[[1, 3, 5]]) and not np.any(m.jnt_limited[[0, 2, 4, 6]])
    np.testing.assert_allclose(m.geom_size[sm.capsule_geoms, 0], spec.capsule_radius)
    assert sm.obstacle_names == ("table",)
    damped = build_model(spec, table_scene, SimConfig(joint_damping=0.5, armature=0.01)).model
    np.testing.assert_allclose(damped.dof_damping, 0.5)
    np.testing.assert_allclose(damped.dof_armature, 0.01)


@pytest.mark.parametrize("pose", ["qA", "qB"])
def test_static_gravity_torque_equals_lever_arm_sum(spec, table_scene, pose):
    """Holding torque from MuJoCo's inverse dynamics = sum over downstream links of axis . (r x m g)."""
    cfg = SimConfig(tool_mass=0.921)
    sm = build_model(spec, table_scene, cfg)
    q = Q_REF[pose][0]
    ctrl = TrackingController(sm, cfg, q)
    tau = ctrl.inverse_dynamics(q, np.zeros(7), np.zeros(7))
    frames = fk(spec, q[None])[0]
    masses = {**_inertials(spec.urdf), "end_effector_link": (0.921, np.array(cfg.tool_com))}
    expected = np.zeros(7)
    g = np.array([0.0, 0.0, -9.81])
    for name, (mass, com) in masses.items():
        li = spec.link_names.index(name)
        c = frames[li, :3, :3] @ com + frames[li, :3, 3]
        for j in range(min(li, 7)):
            axis, origin = frames[j + 1, :3, 2], frames[j + 1, :3, 3]
            expected[j] -= axis @ np.cross(c - origin, mass * g)
    np.testing.assert_allclose(tau, expected, atol=1e-6)
    assert np.abs(expected).max() > 5.0  # a pose that actually loads the shoulder


def test_obstacles_become_geoms(spec):
    box = Obstacle.box(np.array([0.4, 0.3, 0.2]), np.array([0.1, 0.2, 0.3]), "crate")
    ball = Obstacle.sphere(np.array([0.5, -0.2, 0.4]), 0.07, "ball")
    sm = build_model(spec, Scene((box, ball), None))
    m = sm.model
    assert sm.obstacle_names == ("crate", "ball")
    g_box, g_ball = np.flatnonzero(sm.geom_obstacle == 0)[0], np.flatnonzero(sm.geom_obstacle == 1)[0]
    np.testing.assert_allclose(m.geom_size[g_box], [0.05, 0.1, 0.15])
    np.testing.assert_allclose(m.geom_pos[g_ball], [0.5, -0.2, 0.4])
    assert m.geom_size[g_ball, 0] == pytest.approx(0.07)


def test_bad_urdf_raises(spec, table_scene):
    import dataclasses

    with pytest.raises(SimulationError, match="URDF"):
        build_model(dataclasses.replace(spec, urdf="<robot"), table_scene)
