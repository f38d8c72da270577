"""Joint-space tracking controllers on MuJoCo's own inverse dynamics of the nominal model.

The controller sees a copy of the model with contacts and joint-limit constraints switched
off: it knows the arm's rigid-body dynamics, damping and tool mass, not the obstacles.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from bayeskino.containers.sim import SimConfig
from bayeskino.sim.model import SimModel

__all__ = ["TrackingController"]


class TrackingController:
    """Computed torque or PD with gravity compensation, one call per physics step.

    Args:
        sim_model: the compiled arm model.
        config: controller kind, bandwidth and damping ratio.
        q0: (J,) configuration used to scale the PD gains of ``pd_gravity``, rad.
    """

    def __init__(self, sim_model: SimModel, config: SimConfig, q0: np.ndarray) -> None:
        self._model = copy.copy(sim_model.model)
        self._model.opt.disableflags |= int(
            mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        )
        self._data = mujoco.MjData(self._model)
        self._qi = sim_model.qpos_index
        self._di = sim_model.dof_index
        self.kind = config.controller
        w, z = config.gain, config.damping_ratio
        if self.kind == "computed_torque":
            self.kp = np.full(self._qi.size, w**2)
            self.kd = np.full(self._qi.size, 2 * z * w)
        else:
            inertia = self._effective_inertia(q0)
            self.kp = inertia * w**2
            self.kd = inertia * 2 * z * w

    def _effective_inertia(self, q: np.ndarray) -> np.ndarray:
        """(J,) ``1 / (M^-1)_ii``: the inertia one joint feels with the others free.

        Gains scaled by ``M_ii`` instead go unstable at 1 kHz near configurations where two
        joint axes align (``M^-1 diag(M)`` then has eigenvalues of 50 and more); with
        ``1 / (M^-1)_ii`` the eigenvalues of ``M^-1 K`` stay below J.
        """
        d = self._data
        d.qpos[self._qi] = q
        mujoco.mj_forward(self._model, d)
        full = np.zeros((self._model.nv, self._model.nv))
        mujoco.mj_fullM(self._model, d, full)
        return 1.0 / np.diag(np.linalg.inv(full))[self._di]

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques that give acceleration ``qdd`` at state ``(q, qd)`` on the nominal model.

        Args:
            q, qd, qdd: (J,) positions (rad), velocities (rad/s), accelerations (rad/s^2).

        Returns:
            (J,) torques, N m (rigid body, gravity, damping and armature included).
        """
        d = self._data
        d.qpos[self._qi] = q
        d.qvel[self._di] = qd
        d.qacc[self._di] = qdd
        mujoco.mj_inverse(self._model, d)
        return d.qfrc_inverse[self._di].copy()

    def __call__(
        self, q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray
    ) -> np.ndarray:
        """The commanded torque (J,), N m, before actuator saturation."""
        e, ed = q_ref - q, qd_ref - qd
        if self.kind == "computed_torque":
            return self.inverse_dynamics(q, qd, qdd_ref + self.kp * e + self.kd * ed)
        return self.inverse_dynamics(q, np.zeros_like(qd), np.zeros_like(q)) + self.kp * e + self.kd * ed
