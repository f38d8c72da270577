"""Play a timed joint trajectory on the simulated arm and record what happened."""

from __future__ import annotations

import dataclasses
import time

import mujoco
import numpy as np
from rich.progress import Progress

from bayeskino.containers.robot import RobotSpec, Scene
from bayeskino.containers.sim import SimConfig, SimResult
from bayeskino.containers.timing import JointTrajectory
from bayeskino.errors import SimulationError, ValidationError
from bayeskino.sim.controllers import TrackingController
from bayeskino.sim.model import SimModel, build_model
from bayeskino.sim.reference import reference_on_grid

__all__ = ["body_positions", "simulate"]


def _check_inputs(traj: JointTrajectory, spec: RobotSpec) -> None:
    if traj.q.shape[1] != spec.num_joints:
        raise ValidationError(
            f"the trajectory has {traj.q.shape[1]} joints but {spec.name} has {spec.num_joints}; "
            "time a plan of this robot."
        )
    if traj.joint_names and tuple(traj.joint_names) != spec.joint_names:
        raise ValidationError(
            f"trajectory joint names {traj.joint_names} differ from the robot's {spec.joint_names}; "
            "reorder the columns or rename the joints."
        )


def body_positions(sim_model: SimModel, q: np.ndarray, bodies: np.ndarray | int) -> np.ndarray:
    """World positions of bodies for a batch of configurations (MuJoCo kinematics).

    Args:
        sim_model: the compiled model.
        q: (B, J) configurations, rad.
        bodies: body id or (K,) body ids.

    Returns:
        (B, 3) for one body id, (B, K, 3) for several, m.
    """
    m = sim_model.model
    d = mujoco.MjData(m)
    ids = np.atleast_1d(bodies)
    out = np.empty((len(q), ids.size, 3))
    for i, qi in enumerate(np.asarray(q, float)):
        d.qpos[sim_model.qpos_index] = qi
        mujoco.mj_kinematics(m, d)
        out[i] = d.xpos[ids]
    return out[:, 0] if np.ndim(bodies) == 0 else out


class _ContactLog:
    """Arm–obstacle contacts, one row per (physics step, link, obstacle) with the deepest point."""

    def __init__(self, sim_model: SimModel) -> None:
        self._sm = sim_model
        self._force = np.zeros(6)
        self.rows: list[tuple[float, int, int, float, float, np.ndarray]] = []

    def collect(self, m: mujoco.MjModel, d: mujoco.MjData, t: float) -> None:
        best: dict[tuple[int, int], tuple[float, float, np.ndarray]] = {}
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            link, obst = self._sm.geom_link[g1], self._sm.geom_obstacle[g2]
            if link < 0 or obst < 0:
                link, obst = self._sm.geom_link[g2], self._sm.geom_obstacle[g1]
            if link < 0 or obst < 0 or c.dist >= 0:
                continue
            mujoco.mj_contactForce(m, d, i, self._force)
            key = (int(link), int(obst))
            if key not in best or -c.dist > best[key][0]:
                best[key] = (-float(c.dist), float(self._force[0]), np.array(c.pos))
        for (link, obst), (depth, force, pos) in best.items():
            self.rows.append((t, link, obst, depth, force, pos))

    def arrays(self) -> dict[str, np.ndarray]:
        rows = self.rows
        return {
            "contact_time": np.array([r[0] for r in rows], float),
            "contact_link": np.array([r[1] for r in rows], int),
            "contact_obstacle": np.array([r[2] for r in rows], int),
            "contact_depth": np.array([r[3] for r in rows], float),
            "contact_force": np.array([r[4] for r in rows], float),
            "contact_position": np.array([r[5] for r in rows], float).reshape(-1, 3),
        }


def simulate(
    traj: JointTrajectory,
    scene: Scene,
    spec: RobotSpec,
    *,
    controller: str | None = None,
    config: SimConfig | None = None,
    progress: bool = False,
) -> SimResult:
    """Play ``traj`` on the simulated arm in ``scene`` and record tracking, torques and contacts.

    The arm starts in the state ``(traj.q[0], traj.qd[0])``; every physics step the
    controller reads the state, computes a torque from the reference interpolated onto the
    physics grid, the motors saturate it at the URDF effort limits, and MuJoCo integrates.

    Args:
        traj: the timed trajectory (T samples, J = ``spec.num_joints`` joints).
        scene: table and obstacles in the robot base frame.
        spec: the robot (from ``bayeskino.kinematics.gen3_spec()`` for the Gen3).
        controller: ``"computed_torque"`` or ``"pd_gravity"``; overrides ``config.controller``.
        config: physics and controller settings; defaults to :class:`SimConfig` ().
        progress: show a progress bar.

    Returns:
        The record at the trajectory's T sample times, with tracking error, peak torque and
        speed against the limits, arm–obstacle contacts and the end-effector path.

    Raises:
        ValidationError: the trajectory does not match the robot.
        SimulationError: the model does not compile or the physics diverged.
    """
    config = SimConfig() if config is None else config
    if controller is not None and controller != config.controller:
        config = dataclasses.replace(config, controller=controller)
    _check_inputs(traj, spec)
    start = time.perf_counter()
    sm = build_model(spec, scene, config)
    m = sm.model
    d = mujoco.MjData(m)
    qi, di, ai = sm.qpos_index, sm.dof_index, sm.actuator_index
    times, q_ref, qd_ref, qdd_ref = reference_on_grid(traj, config.timestep)
    ctrl = TrackingController(sm, config, traj.q[0])
    limit = spec.effort_max

    rec_step = np.clip(np.round((traj.t - traj.t[0]) / config.timestep).astype(int), 0, times.size - 1)
    n, j = traj.t.size, spec.num_joints
    q_rec, qd_rec, tau_rec, cmd_rec = (np.empty((n, j)) for _ in range(4))
    peak_tau, peak_qd, saturated = np.zeros(j), np.zeros(j), np.zeros(j)
    contacts = _ContactLog(sm)

    d.qpos[qi] = traj.q[0]
    d.qvel[di] = traj.qd[0]
    mujoco.mj_forward(m, d)
    r = 0
    steps = times.size
    with Progress(disable=not progress, transient=True) as bar:
        task = bar.add_task("simulating", total=steps)
        for k in range(steps):
            q, qd = d.qpos[qi].copy(), d.qvel[di].copy()
            tau = ctrl(q, qd, q_ref[k], qd_ref[k], qdd_ref[k])
            applied = np.clip(tau, -limit, limit)
            np.maximum(peak_tau, np.abs(tau), out=peak_tau)
            np.maximum(peak_qd, np.abs(qd), out=peak_qd)
            saturated += np.abs(tau) > limit
            while r < n and rec_step[r] == k:
                q_rec[r], qd_rec[r], cmd_rec[r], tau_rec[r] = q, qd, tau, applied
                r += 1
            if k == steps - 1:
                mujoco.mj_forward(m, d)  # contacts of the final state
                contacts.collect(m, d, float(times[k]))
                break
            d.ctrl[ai] = applied
            mujoco.mj_step(m, d)
            if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0 or not np.all(np.isfinite(d.qpos)):
                raise SimulationError(
                    f"the physics diverged at t = {times[k]:.3f} s; lower SimConfig.bandwidth or the timestep."
                )
            if d.ncon:
                contacts.collect(m, d, float(times[k]))
            if progress and k % 1000 == 0:
                bar.update(task, completed=k)

    err = traj.q - q_rec
    return SimResult(
        t=traj.t,
        q=q_rec,
        qd=qd_rec,
        q_ref=traj.q,
        torque=tau_rec,
        torque_command=cmd_rec,
        ee_path=body_positions(sm, q_rec, sm.ee_body),
        ee_path_ref=body_positions(sm, traj.q, sm.ee_body),
        tracking_rms=np.sqrt(np.mean(err**2, axis=0)),
        tracking_max=np.max(np.abs(err), axis=0),
        peak_torque=peak_tau,
        peak_velocity=peak_qd,
        saturation=saturated / steps,
        effort_max=limit,
        qd_max=spec.qd_max,
        **contacts.arrays(),
        joint_names=spec.joint_names,
        link_names=spec.link_names,
        obstacle_names=sm.obstacle_names,
        controller=config.controller,
        timestep=config.timestep,
        rms_tolerance=config.rms_tolerance,
        max_tolerance=config.max_tolerance,
        velocity_margin=config.velocity_margin,
        wall_time=time.perf_counter() - start,
    )
