"""Rotation conversions used by the kinematics: URDF roll/pitch/yaw, quaternions (w, x, y, z).

numpy only; the conversions are :class:`scipy.spatial.transform.Rotation`'s, with bayeskino's
conventions (scalar-first quaternions with ``w >= 0``, batch dimensions of any shape) on top.
``tests/kinematics/test_rotations.py`` checks them against the closed forms to 1e-12.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from bayeskino.errors import ValidationError

__all__ = ["quaternion_to_rotation", "rotation_to_quaternion", "rpy_to_rotation"]

#: Entries this close to 0 or +-1 are snapped to them (see :func:`rpy_to_rotation`).
_SNAP = 1e-15


def rpy_to_rotation(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll/pitch/yaw to a rotation matrix, R = Rz(yaw) Ry(pitch) Rx(roll).

    Entries within 1e-15 of 0 or +-1 are set to exactly 0 or +-1, so the quarter and half
    turns URDFs are full of give signed permutation matrices (``cos(pi/2)`` is 6e-17
    otherwise), which :func:`bayeskino.kinematics.fk.fk_columns` multiplies without
    arithmetic.

    Args:
        rpy: (..., 3) angles in rad.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    rpy = np.asarray(rpy, dtype=float)
    # Lower-case "xyz": extrinsic rotations about the fixed axes, roll first.
    out = Rotation.from_euler("xyz", rpy.reshape(-1, 3)).as_matrix().reshape(*rpy.shape[:-1], 3, 3)
    out = np.where(np.abs(out) < _SNAP, 0.0, out)
    return np.where(np.abs(np.abs(out) - 1.0) < _SNAP, np.sign(out), out)


def rotation_to_quaternion(rot: np.ndarray) -> np.ndarray:
    """Rotation matrices to unit quaternions (w, x, y, z) with w >= 0.

    For half turns (w = 0) the first non-zero of x, y, z is positive.

    Args:
        rot: (..., 3, 3) rotation matrices.

    Returns:
        (..., 4) quaternions.
    """
    r = np.asarray(rot, dtype=float)
    quat = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat(canonical=True, scalar_first=True)
    return quat.reshape(*r.shape[:-2], 4)


def quaternion_to_rotation(quat: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) to rotation matrices.

    Args:
        quat: (..., 4) quaternions (normalised here).

    Returns:
        (..., 3, 3) rotation matrices.

    Raises:
        ValidationError: a quaternion that is zero or not finite.
    """
    q = np.asarray(quat, dtype=float)
    norm = np.linalg.norm(q, axis=-1)
    if not np.all(np.isfinite(norm) & (norm > 0)):
        raise ValidationError("quaternions (w, x, y, z) must be finite and non-zero.")
    return Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(*q.shape[:-1], 3, 3)
