"""Batched forward kinematics of a serial chain, and joint-space helpers (wrapping, sampling).

Frames: :func:`fk` returns every frame of ``RobotSpec.link_names`` in the robot base frame:
the base (identity), the child link of each joint, then the fixed frames after the last joint
(for the Gen3: ``end_effector_link`` = tool flange, ``tool_frame`` = gripper TCP 0.12 m beyond).
The vectorised product of transforms here is tested equal to pytorch-kinematics to 1e-9.
"""

from __future__ import annotations

import functools

import numpy as np

from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import ValidationError

__all__ = ["ee_pose", "fk", "fk_columns", "sample_configurations", "wrap_continuous"]


def _as_batch(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != spec.num_joints:
        raise ValidationError(f"q must have shape (B, {spec.num_joints}), got {q.shape}; use q[None] for one pose.")
    return q


@functools.cache
def _axis_kind(spec: RobotSpec) -> tuple[int, ...]:
    """Per joint: +1 axis +z, -1 axis -z, 0 general axis (Rodrigues)."""
    out = []
    for a in spec.joint_axes:
        out.append(1 if np.allclose(a, [0, 0, 1]) else -1 if np.allclose(a, [0, 0, -1]) else 0)
    return tuple(out)


def _lincomb(coef: np.ndarray, cols: list[np.ndarray]) -> np.ndarray | float:
    """sum_m coef[m] * cols[m], skipping zero coefficients (URDF rotations are mostly signed permutations)."""
    out: np.ndarray | float = 0.0
    for m in range(3):
        cm = coef[m]
        if cm == 0.0:
            continue
        term = cols[m] if cm == 1.0 else -cols[m] if cm == -1.0 else cm * cols[m]
        out = term if isinstance(out, float) else out + term
    return out


def fk_columns(
    spec: RobotSpec, q: np.ndarray, *, component_first: bool = False
) -> list[tuple[list[np.ndarray], np.ndarray]]:
    """FK as columns: the fast kernel behind :func:`fk`, without assembling 4x4 matrices.

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.
        component_first: return (3, B) arrays (x, y, z rows contiguous) instead of (B, 3);
            the batched collision kernels work in that layout.

    Returns:
        Per frame of ``spec.link_names``: ``([x, y, z], p)``, the rotation's columns and the
        origin, each (B, 3) in the base frame ((3, B) with ``component_first``).
    """
    q = _as_batch(spec, q)
    b, nj = q.shape
    kinds = _axis_kind(spec)
    # Computed in the (3, B) layout: every arithmetic step then runs on contiguous rows.
    c, s = np.cos(q.T), np.sin(q.T)  # (J, B)
    cols = [np.zeros((3, b)) for _ in range(3)]
    for k in range(3):
        cols[k][k] = 1.0
    pos = np.zeros((3, b))
    frames = [(cols, pos)]

    def step(cols: list[np.ndarray], pos: np.ndarray, origin: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        # A rotation has no zero column, so every new column is an array.
        new_cols = [_lincomb(origin[:3, k], cols) for k in range(3)]
        dp = _lincomb(origin[:3, 3], cols)
        return new_cols, (pos if isinstance(dp, float) else pos + dp)  # type: ignore[return-value]

    for j in range(nj):
        cols, pos = step(cols, pos, spec.joint_origins[j])
        if kinds[j] != 0:
            # Right-multiplying by Rz(q) mixes only the first two columns.
            cj, sj = c[j], kinds[j] * s[j]
            x, y = cols[0], cols[1]
            cols = [x * cj + y * sj, y * cj - x * sj, cols[2]]
        else:
            r = _axis_angle(spec.joint_axes[j], c[j], s[j])  # (B, 3, 3)
            cols = [sum(r[:, m, k] * cols[m] for m in range(3)) for k in range(3)]
        frames.append((cols, pos))
    for k in range(len(spec.link_names) - nj - 1):
        cols, pos = step(cols, pos, spec.fixed_origins[k])
        frames.append((cols, pos))
    if component_first:
        return frames
    return [([col.T for col in cols], pos.T) for cols, pos in frames]


def fk(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Forward kinematics of every frame in ``spec.link_names``, vectorised over the batch.

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.

    Returns:
        (B, L, 4, 4) base-from-link transforms, m.
    """
    q = _as_batch(spec, q)
    frames = fk_columns(spec, q, component_first=True)
    out = np.zeros((q.shape[0], len(frames), 4, 4))
    for li, (cols, pos) in enumerate(frames):
        for k in range(3):
            out[:, li, :3, k] = cols[k].T
        out[:, li, :3, 3] = pos.T
    out[:, :, 3, 3] = 1.0
    return out


def _axis_angle(axis: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + s[:, None, None] * k + (1 - c)[:, None, None] * (k @ k)


def ee_pose(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Pose of the end-effector frame ``spec.ee_link``.

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.

    Returns:
        (B, 4, 4) base-from-tool transforms, m.
    """
    return fk(spec, q)[:, spec.ee_index]


def wrap_continuous(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Wrap the continuous joints of ``q`` (..., J) into (-pi, pi]; other joints unchanged."""
    q = np.array(q, dtype=float)
    w = np.pi - np.mod(np.pi - q, 2 * np.pi)
    return np.where(spec.continuous, w, q)


def sample_configurations(spec: RobotSpec, n: int, *, seed: int | np.random.Generator) -> np.ndarray:
    """Uniform random configurations within the joint limits (continuous joints in [-pi, pi)).

    Args:
        spec: the robot.
        n: number of configurations.
        seed: seed or generator.

    Returns:
        (n, J) joint angles, rad.
    """
    rng = np.random.default_rng(seed)
    lo, hi = spec.sampling_bounds()
    return rng.uniform(lo, hi, size=(n, spec.num_joints))
