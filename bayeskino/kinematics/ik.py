"""Inverse kinematics of the end effector: damped least squares with random restarts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import ValidationError
from bayeskino.kinematics.fk import fk, sample_configurations, wrap_continuous
from bayeskino.kinematics.jacobian import _jacobian_from_frames

__all__ = ["IKResult", "ik", "pose_error"]


def pose_error(current: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and rotation error vectors from ``current`` to ``target`` poses.

    Args:
        current: (B, 4, 4) poses.
        target: (B, 4, 4) poses.

    Returns:
        ``(dp, dw)``: (B, 3) position difference target - current (m) and (B, 3) rotation
        vector (axis times angle, rad, base frame) of ``R_target R_current^T``.

    The rotation vector is ``scipy.spatial.transform.Rotation.from_matrix(r).as_rotvec()``
    (tested equal), written out because every IK iteration calls it and scipy is slower at
    the IK's batch sizes (``benchmarks/bench_rotations.py``, one thread: 39 vs 71 µs for 8
    poses, 58 vs 176 µs for 100).
    """
    dp = target[:, :3, 3] - current[:, :3, 3]
    r = target[:, :3, :3] @ np.swapaxes(current[:, :3, :3], 1, 2)
    v = 0.5 * np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1)
    sin = np.linalg.norm(v, axis=1)
    cos = 0.5 * (np.trace(r, axis1=1, axis2=2) - 1.0)
    angle = np.arctan2(sin, cos)
    scale = np.where(sin > 1e-9, angle / np.maximum(sin, 1e-300), 1.0)
    dw = v * scale[:, None]
    # Near a half turn v vanishes, and angle / sin amplifies its rounding (1e-12 rad at sin =
    # 1e-4). There the axis comes from the symmetric part R + R^T - 2 cos I = 2 (1 - cos) a a^T:
    # its largest diagonal entry gives a_k, row k the other components, and v (= sin a, still
    # nonzero short of the half turn itself) the overall sign.
    near_pi = (sin < 1e-2) & (cos < 0)
    if np.any(near_pi):
        rs, c_pi, v_pi = r[near_pi], cos[near_pi], v[near_pi]
        rows = np.arange(len(rs))
        d = (np.diagonal(rs, axis1=1, axis2=2) - c_pi[:, None]) / (1.0 - c_pi[:, None])  # a_i^2
        k = np.argmax(d, axis=1)
        a_k = np.sqrt(d[rows, k])  # >= 1/sqrt(3)
        ax = (rs[rows, k] + rs[rows, :, k]) / (2.0 * (1.0 - c_pi) * a_k)[:, None]
        ax[rows, k] = a_k
        ax = np.where((np.sum(ax * v_pi, axis=1) < 0)[:, None], -ax, ax)
        ax /= np.linalg.norm(ax, axis=1, keepdims=True)
        dw[near_pi] = ax * angle[near_pi, None]
    return dp, dw


@dataclass(frozen=True, slots=True, eq=False)
class IKResult:
    """Result of :func:`ik` for a batch of target poses.

    Attributes:
        q: (B, J) joint angles, rad (the best attempt also where ``success`` is False).
        success: (B,) bool, both tolerances met and joint limits respected.
        position_error: (B,) achieved position error, m.
        rotation_error: (B,) achieved rotation error, rad (0 for position-only IK).
    """

    q: np.ndarray
    success: np.ndarray
    position_error: np.ndarray
    rotation_error: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q", "success", "position_error", "rotation_error"):
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def all_succeeded(self) -> bool:
        """True when every target was solved."""
        return bool(np.all(self.success))


_STALL = 25


def _dls_solve(
    spec: RobotSpec,
    target: np.ndarray,
    q: np.ndarray,
    group: np.ndarray,
    *,
    position_only: bool,
    rot_weight: float,
    damping: float,
    max_iterations: int,
    max_step: float,
    pos_tol: float,
    rot_tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Damped least squares from starts ``q`` (N, J) towards ``target`` (N, 4, 4).

    Starts sharing a ``group`` id (N,) solve the same target: the whole group stops at the
    iteration in which one of its starts reaches the tolerances. A start also stops when its
    error has not improved by 1 % over ``_STALL`` iterations (stuck at a limit or a local
    minimum). Returns the final ``q`` and the position and rotation errors of each start.
    """
    lo, hi = spec.q_min, spec.q_max
    ee = spec.ee_index
    n = q.shape[0]
    active = np.ones(n, dtype=bool)
    pos_err = np.full(n, np.inf)
    rot_err = np.full(n, np.inf)
    best_cost = np.full(n, np.inf)
    since_best = np.zeros(n, dtype=np.int64)
    rows = slice(0, 3) if position_only else slice(0, 6)
    w = np.array([1.0, 1.0, 1.0, rot_weight, rot_weight, rot_weight])[rows]
    # Converge well inside the tolerance (Gauss-Newton takes one or two more steps for it).
    inner_p, inner_r = 0.1 * pos_tol, 0.1 * rot_tol
    for it in range(max_iterations + 1):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        frames = fk(spec, q[idx])
        dp, dw = pose_error(frames[:, ee], target[idx])
        pe = np.linalg.norm(dp, axis=1)
        re = np.zeros(idx.size) if position_only else np.linalg.norm(dw, axis=1)
        pos_err[idx], rot_err[idx] = pe, re
        solved = (pe <= inner_p) & (re <= inner_r)
        cost = pe / pos_tol + re / max(rot_tol, 1e-12)
        improved = cost < 0.99 * best_cost[idx]
        best_cost[idx] = np.where(improved, cost, best_cost[idx])
        since_best[idx] = np.where(improved, 0, since_best[idx] + 1)
        stalled = since_best[idx] > _STALL
        if np.any(solved):
            active[np.isin(group, group[idx[solved]])] = False
        active[idx[stalled]] = False
        if it == max_iterations:
            break
        keep = active[idx]
        idx, frames, dp, dw = idx[keep], frames[keep], dp[keep], dw[keep]
        if idx.size == 0:
            break
        jac = _jacobian_from_frames(spec, frames, ee)[:, rows] * w[None, :, None]
        err = np.concatenate([dp, dw], axis=1)[:, rows] * w[None]
        # Damping grows with the error: Gauss-Newton near the goal, gradient-like far from it.
        lam2 = (damping**2) * (1.0 + np.sum(err**2, axis=1))
        jjt = jac @ np.swapaxes(jac, 1, 2) + lam2[:, None, None] * np.eye(jac.shape[1])
        dq = np.einsum("bji,bj->bi", jac, np.linalg.solve(jjt, err[..., None])[..., 0])
        norm = np.linalg.norm(dq, axis=1, keepdims=True)
        dq *= np.minimum(1.0, max_step / np.maximum(norm, 1e-300))
        q[idx] = np.clip(q[idx] + dq, lo, hi)
    return q, pos_err, rot_err


def ik(
    spec: RobotSpec,
    target_pose: np.ndarray,
    *,
    seed: int | np.random.Generator,
    q_init: np.ndarray | None = None,
    restarts: int = 8,
    pos_tol: float = 1e-3,
    rot_tol: float = np.deg2rad(0.5),
    position_only: bool = False,
    rot_weight: float = 0.5,
    damping: float = 0.05,
    max_iterations: int = 150,
    max_step: float = 0.5,
    branch: str = "wrap",
) -> IKResult:
    """Inverse kinematics of ``spec.ee_link`` by damped least squares with random restarts.

    All starts (the warm start ``q_init`` if given, then uniform random configurations within
    the limits) run as one vectorised batch; revolute joints are clipped to their limits at
    every step. Of the starts that meet both tolerances, the one closest to ``q_init`` (or
    the first) is returned; targets that no start reaches get ``success = False`` and the
    closest attempt.

    Args:
        spec: the robot.
        target_pose: (4, 4) or (B, 4, 4) base-from-tool target poses, m.
        seed: seed or generator for the random restarts.
        q_init: (J,) or (B, J) warm start, rad, or None.
        restarts: number of random starts per target (besides ``q_init``).
        pos_tol: position tolerance, m.
        rot_tol: rotation tolerance, rad.
        position_only: ignore the target orientation.
        rot_weight: weight of rotation error (rad) relative to position error (m) in the steps.
        damping: damping factor lambda of the least squares.
        max_iterations: iterations per start.
        max_step: largest joint step per iteration (norm, rad).
        branch: ``"wrap"`` puts continuous joints in (-pi, pi]; ``"nearest"`` puts them on
            the 2 pi branch nearest ``q_init`` (needs ``q_init``; keeps paths short).

    Returns:
        An :class:`IKResult` with (B,) arrays (B = 1 for a single (4, 4) target).

    Raises:
        ValidationError: malformed target or warm start.
    """
    target = np.asarray(target_pose, dtype=float)
    if target.shape == (4, 4):
        target = target[None]
    if target.ndim != 3 or target.shape[1:] != (4, 4) or not np.all(np.isfinite(target)):
        raise ValidationError(f"target_pose must be a finite (4, 4) or (B, 4, 4) array, got shape {target.shape}.")
    if branch not in ("wrap", "nearest"):
        raise ValidationError(f"branch must be 'wrap' or 'nearest', got {branch!r}.")
    if branch == "nearest" and q_init is None:
        raise ValidationError("branch='nearest' needs q_init.")
    if restarts < 0:
        raise ValidationError(f"restarts must be >= 0, got {restarts}.")
    b, nj = target.shape[0], spec.num_joints
    rng = np.random.default_rng(seed)
    kw = dict(
        position_only=position_only,
        rot_weight=rot_weight,
        damping=damping,
        max_iterations=max_iterations,
        max_step=max_step,
        pos_tol=pos_tol,
        rot_tol=rot_tol,
    )
    q_best = np.zeros((b, nj))
    pe_best = np.full(b, np.inf)
    re_best = np.full(b, np.inf)
    q0 = None
    if q_init is not None:
        q0 = np.asarray(q_init, dtype=float)
        q0 = np.broadcast_to(q0, (b, nj)) if q0.shape == (nj,) else q0
        if q0.shape != (b, nj) or not np.all(np.isfinite(q0)):
            raise ValidationError(f"q_init must be a finite ({nj},) or ({b}, {nj}) array, got {np.shape(q_init)}.")
        # Phase 1: the warm start alone; it usually converges in a few steps near q_init.
        q_best, pe_best, re_best = _dls_solve(
            spec, target.copy(), np.clip(q0, spec.q_min, spec.q_max), np.arange(b), **kw
        )
    elif restarts == 0:
        raise ValidationError("no starts: give q_init or restarts >= 1.")
    ok = (pe_best <= pos_tol) & (re_best <= rot_tol)
    todo = np.flatnonzero(~ok)
    if todo.size and restarts > 0:
        # Phase 2: random restarts for the unsolved targets; a target stops at its first success.
        starts = sample_configurations(spec, todo.size * restarts, seed=rng)
        group = np.repeat(todo, restarts)
        q_r, pe_r, re_r = _dls_solve(spec, target[group], starts, group, **kw)
        ok_r = (pe_r <= pos_tol) & (re_r <= rot_tol)
        if q0 is not None:
            d = q_r - q0[group]
            rank = np.sum(np.where(spec.continuous, wrap_continuous(spec, d), d) ** 2, axis=1)
        else:
            rank = np.zeros(group.size)
        cost = pe_r / pos_tol + re_r / max(rot_tol, 1e-12)
        # Successes first (nearest q_init), then failures by their error.
        score = np.where(ok_r, rank, 1e6 + cost).reshape(todo.size, restarts)
        pick = todo.size and np.argmin(score, axis=1) + np.arange(todo.size) * restarts
        better = ok_r[pick] | (cost[pick] < pe_best[todo] / pos_tol + re_best[todo] / max(rot_tol, 1e-12))
        sel = todo[better]
        q_best[sel], pe_best[sel], re_best[sel] = q_r[pick][better], pe_r[pick][better], re_r[pick][better]
    if branch == "nearest":
        assert q0 is not None
        q_best = np.where(spec.continuous, q0 + wrap_continuous(spec, q_best - q0), q_best)
    else:
        q_best = wrap_continuous(spec, q_best)
    ok = (pe_best <= pos_tol) & (re_best <= rot_tol)
    return IKResult(q=q_best, success=ok, position_error=pe_best, rotation_error=re_best)
