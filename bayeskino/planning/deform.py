"""Continuous endpoint deformation of a primitive, and goal-directed completion (beyond the paper).

A library variant is the CNMP mean conditioned on one sampled endpoint e::

    dq(s) = e · m(s) + c · w(s) · μ_net(s),      m(s) = 10s³ − 15s⁴ + 6s⁵ (minimum jerk),

an interpolant plus a windowed residual (:mod:`bayeskino.primitives.cnmp`). Moving the endpoint
to e + δ while keeping the residual is therefore

    dq'(s) = dq(s) + m(s) · δ,

which keeps dq'(0) = 0, zero velocity and acceleration change at both ends (m' = m'' = 0 at
s = 0, 1), ends exactly at e + δ, and leaves the residual — the shape the network learnt, the
shake included — untouched: dq' − e'·m = dq − e·m. The variants then are centres of a local
continuous family of primitives of their type.

δ is kept within what the CNMP supports: the deformed endpoint's Mahalanobis distance to the
type's endpoint mean μ_k under its endpoint covariance Σ_k must not exceed a bound r
(``PlannerConfig.max_mahalanobis``); types whose Σ_k is degenerate cannot move at all.

**Goal completion** solves for the δ that puts the end effector of the deformed primitive on
the goal point with the least Mahalanobis change: min ‖δ‖²_{Σ⁻¹} s.t. ee(q_end + δ) = g, by
Gauss–Newton steps δ ← δ + Σ Jᵀ (J Σ Jᵀ + λ I)⁻¹ (g − ee(q_end + δ)) with a central
finite-difference Jacobian J of ``ee_position`` (numpy only: the planner never imports the
robot) and a small damping λ (damped least squares).
"""

from __future__ import annotations

import numpy as np

from bayeskino.interfaces import EndEffectorFn

__all__ = ["complete_to_goal", "deform", "mahalanobis", "min_jerk_blend", "sample_offsets"]


def min_jerk_blend(phase: np.ndarray) -> np.ndarray:
    """The minimum-jerk blend m(s) = 10s³ − 15s⁴ + 6s⁵, 0 → 1 with zero end velocities.

    Args:
        phase: (P,) normalised phase in [0, 1].

    Returns:
        (P,) m(phase).
    """
    s = np.clip(np.asarray(phase, float), 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def deform(dq: np.ndarray, delta: np.ndarray, blend: np.ndarray) -> np.ndarray:
    """Move a primitive's endpoint by δ and keep its residual: dq(s) + m(s) δ.

    Args:
        dq: (..., P, J) primitive trajectories Δθ, rad.
        delta: (..., J) endpoint offsets, rad.
        blend: (P,) the blend m(s) (:func:`min_jerk_blend` of the library's phase grid).

    Returns:
        (..., P, J) the deformed primitives.
    """
    return np.asarray(dq, float) + blend[:, None] * np.asarray(delta, float)[..., None, :]


def mahalanobis(x: np.ndarray, mean: np.ndarray, precision: np.ndarray) -> np.ndarray:
    """Mahalanobis distance sqrt((x − μ)ᵀ Σ⁻¹ (x − μ)) of each row.

    Args:
        x: (B, J) points.
        mean: (J,) μ.
        precision: (J, J) Σ⁻¹.

    Returns:
        (B,) distances.
    """
    d = np.atleast_2d(x) - mean
    return np.sqrt(np.maximum(np.einsum("bi,ij,bj->b", d, precision, d), 0.0))


def sample_offsets(cov: np.ndarray, num: int, *, scale: float, rng: np.random.Generator) -> np.ndarray:
    """δ ~ N(0, scale² Σ): random endpoint offsets of one type.

    Args:
        cov: (J, J) endpoint covariance Σ_k, rad².
        num: offsets to draw.
        scale: s, multiplies the standard deviations.
        rng: the planner's generator (every random choice comes from it).

    Returns:
        (num, J) offsets, rad.
    """
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    root = v * np.sqrt(np.maximum(w, 0.0))
    return scale * rng.standard_normal((num, cov.shape[0])) @ root.T


def _jacobians(ee_position: EndEffectorFn, q: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """End-effector positions (B, 3) and the central finite-difference Jacobians (B, 3, J), one batched call."""
    b, j = q.shape
    steps = h * np.eye(j)
    rows = np.concatenate([q[:, None, :], q[:, None, :] + steps, q[:, None, :] - steps], axis=1)
    ee = np.asarray(ee_position(rows.reshape(-1, j)), float).reshape(b, 2 * j + 1, 3)
    jac = (ee[:, 1 : j + 1] - ee[:, j + 1 :]).transpose(0, 2, 1) / (2 * h)
    return ee[:, 0], jac


def complete_to_goal(
    q_end: np.ndarray,
    goal: np.ndarray,
    cov: np.ndarray,
    ee_position: EndEffectorFn,
    *,
    iterations: int = 6,
    tol: float = 1e-4,
    damping: float = 1e-4,
    h: float = 1e-5,
) -> tuple[np.ndarray, np.ndarray]:
    """Endpoint offsets δ that put the end effector on the goal with (nearly) the least Mahalanobis change.

    Each Gauss–Newton step is the least-Σ⁻¹-norm solution of the linearised constraint, so the
    result is least-Mahalanobis to first order (within a few per cent in the toy tests).

    Gauss–Newton on ee(q_end + δ) = g with the Σ-weighted damped least-squares step
    δ ← δ + Σ Jᵀ (J Σ Jᵀ + λ I)⁻¹ r, λ = a · ``damping`` · tr(J Σ Jᵀ) / 3 + 1e-12, where the
    factor a grows tenfold after a step that does not reduce the residual (the step is then
    retaken from the best point) and shrinks threefold after one that does
    (Levenberg–Marquardt), batched over B candidates (``ee_position`` calls of B·(2J + 1) rows).

    Args:
        q_end: (B, J) end configurations of the undeformed candidates, rad.
        goal: (3,) goal point, m.
        cov: (J, J) endpoint covariance Σ_k of the candidates' type, rad² (the metric).
        ee_position: ``(B, J) -> (B, 3)``, m.
        iterations: most Gauss–Newton steps.
        tol: residual at which a candidate counts as converged, m.
        damping: relative damping of the least-squares step.
        h: finite-difference step, rad.

    Returns:
        ``(delta (B, J) rad, residual (B,) m)``: the offsets and the remaining distance of
        ee(q_end + δ) to the goal (≤ ``tol`` when converged).
    """
    q_end = np.atleast_2d(np.asarray(q_end, float))
    n = q_end.shape[0]
    delta, best = np.zeros_like(q_end), np.zeros_like(q_end)
    res, best_res = np.full(n, np.inf), np.full(n, np.inf)
    lam_scale = np.ones(n)
    active = np.ones(n, bool)
    for it in range(iterations + 1):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        ee, jac = _jacobians(ee_position, q_end[idx] + delta[idx], h)
        r = goal[None] - ee
        res[idx] = np.linalg.norm(r, axis=1)
        better = res[idx] < best_res[idx]
        # Levenberg–Marquardt: keep an improving step and relax the damping, else go back and damp more
        best[idx[better]], best_res[idx[better]] = delta[idx[better]], res[idx[better]]
        lam_scale[idx] = np.where(better, lam_scale[idx] / 3.0, lam_scale[idx] * 10.0)
        done = best_res[idx] <= tol
        active[idx[done]] = False
        if it == iterations:
            break
        keep = ~done
        idx = idx[keep]
        if idx.size == 0:
            break
        ee, jac = _jacobians(ee_position, q_end[idx] + best[idx], h)
        r = goal[None] - ee
        js = jac @ cov  # (B, 3, J)
        a = js @ jac.transpose(0, 2, 1)  # J Σ Jᵀ (B, 3, 3)
        lam = lam_scale[idx] * damping * np.trace(a, axis1=1, axis2=2) / 3.0 + 1e-12
        a = a + lam[:, None, None] * np.eye(3)
        step = np.einsum("bji,bj->bi", js, np.linalg.solve(a, r[..., None])[..., 0])  # Σ Jᵀ a⁻¹ r
        delta[idx] = best[idx] + step
    return best, best_res
