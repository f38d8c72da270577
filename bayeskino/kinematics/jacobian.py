"""Geometric Jacobian of a serial chain, from the frames of :func:`bayeskino.kinematics.fk.fk`."""

from __future__ import annotations

import numpy as np

from bayeskino.containers.robot import RobotSpec
from bayeskino.kinematics.fk import fk

__all__ = ["jacobian"]


def _jacobian_from_frames(spec: RobotSpec, frames: np.ndarray, ee_index: int) -> np.ndarray:
    p_ee = frames[:, ee_index, :3, 3]
    joint_frames = frames[:, 1 : spec.num_joints + 1]  # child link of each joint
    w = np.einsum("bjik,jk->bji", joint_frames[:, :, :3, :3], spec.joint_axes)  # (B,J,3)
    v = np.cross(w, p_ee[:, None, :] - joint_frames[:, :, :3, 3])
    return np.concatenate([v, w], axis=2).transpose(0, 2, 1)


def jacobian(spec: RobotSpec, q: np.ndarray, *, link: str | None = None) -> np.ndarray:
    """Geometric Jacobian of a frame's origin, expressed in the base frame.

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.
        link: frame name (default ``spec.ee_link``).

    Returns:
        (B, 6, J): rows 0-2 linear velocity (m/rad), rows 3-5 angular velocity (rad/rad).
    """
    idx = spec.ee_index if link is None else spec.link_names.index(link)
    return _jacobian_from_frames(spec, fk(spec, q), idx)
