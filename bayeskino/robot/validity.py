"""The planner's numpy callables (``bayeskino.interfaces``) for a robot in a scene."""

from __future__ import annotations

import numpy as np

from bayeskino import chain as npchain
from bayeskino.containers.robot import Scene
from bayeskino.errors import ValidationError
from bayeskino.interfaces import EndEffectorFn, MotionValidator, StateValidityChecker
from bayeskino.robot.collision import CollisionChecker, resolve_spec

__all__ = ["densify", "make_validity"]


def densify(q: np.ndarray, step: float) -> np.ndarray:
    """Insert evenly spaced points into a joint path so no joint moves more than ``step`` per point.

    Args:
        q: (T, J) waypoints, rad.
        step: largest joint change between consecutive points, rad (> 0).

    Returns:
        (T', J) path through every waypoint, T' >= T.
    """
    q = np.asarray(q, dtype=float)
    if len(q) < 2:
        return q
    n = np.maximum(1, np.ceil(np.max(np.abs(np.diff(q, axis=0)), axis=1) / step).astype(np.int64))  # (T-1,)
    seg = np.repeat(np.arange(len(q) - 1), n)
    frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    out = q[seg] + frac[:, None] * (q[seg + 1] - q[seg])
    return np.concatenate([out, q[-1:]], axis=0)


def make_validity(
    robot_or_spec: object,
    scene: Scene,
    *,
    margin: float = 0.0,
    step: float = 0.02,
    self_collision: bool = True,
) -> tuple[StateValidityChecker, MotionValidator, EndEffectorFn]:
    """Build ``(is_valid, check_motion, ee_position)`` for the planner (numpy FK + analytic collision).

    - ``is_valid(q (B, J)) -> (B,) bool``: finite, within the joint limits, and no collision
      closer than ``margin`` (obstacles, table, self pairs).
    - ``check_motion(q (T, J)) -> bool``: the path, densified by linear interpolation to at most
      ``step`` rad per joint between points, is valid at every point (one batched check).
    - ``ee_position(q (B, J)) -> (B, 3)``: the end-effector (``spec.ee_link``, the Gen3's
      ``tool_frame``) position in the base frame, m.

    Args:
        robot_or_spec: a :class:`~bayeskino.containers.RobotSpec` or a :class:`~bayeskino.robot.Robot`.
        scene: obstacles and table.
        margin: safety margin, m.
        step: densification step for ``check_motion``, rad.
        self_collision: check self-collision pairs.

    Returns:
        The three callables of :mod:`bayeskino.interfaces`.
    """
    spec = resolve_spec(robot_or_spec)
    if not (np.isfinite(step) and step > 0):
        raise ValidationError(f"step must be a positive angle in rad, got {step}.")
    checker = CollisionChecker(spec, scene, margin=margin, self_collision=self_collision)
    nj = spec.num_joints

    def _batch(q: np.ndarray, what: str) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != nj:
            raise ValidationError(f"{what}: q must have shape (N, {nj}), got {q.shape}.")
        return q

    def is_valid(q: np.ndarray, /) -> np.ndarray:
        """(B, J) rad -> (B,) bool: finite, within limits, collision-free."""
        q = _batch(q, "is_valid")
        ok = np.all(np.isfinite(q), axis=1) & np.all((q >= spec.q_min) & (q <= spec.q_max), axis=1)
        if np.any(ok):
            idx = np.flatnonzero(ok)
            ok[idx] = ~checker.in_collision(q[idx])
        return ok

    def check_motion(q: np.ndarray, /) -> bool:
        """(T, J) rad -> True when the densified path is valid everywhere."""
        q = _batch(q, "check_motion")
        if not np.all(np.isfinite(q)):
            return False
        return bool(np.all(is_valid(densify(q, step))))

    def ee_position(q: np.ndarray, /) -> np.ndarray:
        """(B, J) rad -> (B, 3) m end-effector positions."""
        return npchain.fk(spec, _batch(q, "ee_position"))[:, spec.ee_index, :3, 3]

    is_valid.checker = checker  # type: ignore[attr-defined]
    return is_valid, check_motion, ee_position
