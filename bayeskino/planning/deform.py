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

from collections.abc import Callable

import numpy as np

from bayeskino.interfaces import ClearanceFn, EndEffectorFn

__all__ = [
    "bump_basis",
    "bump_peak",
    "complete_to_goal",
    "deform",
    "mahalanobis",
    "min_jerk_blend",
    "nullspace_projectors",
    "nullspace_repair",
    "repair",
    "sample_offsets",
]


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


def _forward_jacobian(fn: Callable[[np.ndarray], np.ndarray], q: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Values (B, M) and forward finite-difference Jacobians (B, M, J) of ``fn`` at (B, J) ``q``.

    One batched call of B·(J + 1) rows; a scalar-valued ``fn`` (clearance) gives M = 1.
    """
    b, j = q.shape
    rows = np.concatenate([q[:, None, :], q[:, None, :] + h * np.eye(j)], axis=1).reshape(-1, j)
    f = np.asarray(fn(rows), float).reshape(b, j + 1, -1)
    return f[:, 0], ((f[:, 1:] - f[:, :1]) / h).transpose(0, 2, 1)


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


# --- interior deformation: collision repair (beyond the paper) -----------------------------


def bump_basis(phase: np.ndarray, num: int) -> np.ndarray:
    """Smooth bumps that vanish with zero velocity and acceleration at both ends of a primitive.

    The Bernstein polynomials b_{i,n}(s) = C(n, i) sᶦ (1 − s)ⁿ⁻ᶦ of degree n = num + 5 for
    i = 3 … num + 2, each scaled to a peak of 1: every one has a triple root at s = 0 and at
    s = 1, so a bump Σ_i b_i(s) c_i leaves a primitive's start, end, end velocities and end
    accelerations unchanged. ``num = 1`` is the single window 64 s³(1 − s)³; more bumps peak
    at i / n, spread over the middle of the phase (0.3 … 0.7 for 5).

    Args:
        phase: (P,) normalised phase in [0, 1].
        num: number of bumps (>= 1).

    Returns:
        (num, P) the bumps on the phase grid.
    """
    s = np.clip(np.asarray(phase, float), 0.0, 1.0)
    n = num + 5
    out = []
    for i in range(3, num + 3):
        b = s**i * (1.0 - s) ** (n - i)
        peak = (i / n) ** i * (1.0 - i / n) ** (n - i)  # the maximum of sⁱ(1 − s)ⁿ⁻ⁱ, at s = i / n
        out.append(b / peak)
    return np.stack(out)


def bump_peak(basis: np.ndarray, coef: np.ndarray) -> float:
    """Largest joint displacement max_{s, j} |Σ_i b_i(s) c_ij| of a bump on the phase grid, rad."""
    return float(np.abs(basis.T @ coef).max()) if coef.size else 0.0


def repair(
    path: np.ndarray,
    basis: np.ndarray,
    clearance: ClearanceFn,
    *,
    target: float,
    max_offset: float,
    steps: int = 4,
    blend: np.ndarray | None = None,
    cov: np.ndarray | None = None,
    bound_end: Callable[[np.ndarray], np.ndarray] | None = None,
    ee_position: EndEffectorFn | None = None,
    ee_hold: np.ndarray | None = None,
    points: int | None = 50,
    h: float = 1e-4,
    damping: float = 1e-3,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Bend a colliding primitive out of collision: a smooth interior bump, and the endpoint if it must move.

    The repaired path is ``path + basisᵀ c + m(s) δ``. The bump basisᵀ c (:func:`bump_basis`)
    leaves the start, the end and the end velocities and accelerations unchanged; the
    endpoint offset δ (only with ``blend`` and ``cov``) is the endpoint deformation of
    :func:`deform`. Neither touches what they do not span — the learnt residual, the shake
    included, rides on top. (c, δ) solves min ‖c‖²/σ_b² + ‖δ‖²_{Σ⁻¹} s.t. clearance(q_t) ≥
    ``target`` at every phase point (σ_b = ``max_offset`` / 2, Σ = ``cov``: the endpoint only
    moves where the bump cannot help, near the end, and along the directions the type's
    endpoints vary in), by Gauss–Newton on the active points (clearance below ``target``): the
    linearised constraints G Δx = target − clearance with forward finite-difference gradients
    of ``clearance`` (one batched call of A·(J + 1) rows per step) and the weighted damped
    least-norm step Δx = W Gᵀ (G W Gᵀ + λ I)⁻¹ r, λ = ``damping`` · tr(G W Gᵀ) / A. With
    ``ee_hold`` the end effector of the end configuration is held there (three more rows,
    finite-difference Jacobian of ``ee_position``). After each step the bump is scaled down to
    its bound ``max_offset`` (peak joint displacement, rad) and δ is passed through
    ``bound_end`` (e.g. the Mahalanobis bound of the endpoint).

    Args:
        path: (P, J) the colliding primitive in absolute joint angles (parent + dq), rad.
        basis: (nb, P) bumps on the primitive's phase grid.
        clearance: ``(B, J) -> (B,)`` signed clearance beyond the safety margin, m.
        target: clearance to reach at every phase point, m (a small buffer above 0, so the
            linearly interpolated waypoints between phase points stay free too).
        max_offset: bound on the bump's peak joint displacement, rad.
        steps: most Gauss–Newton steps.
        blend: (P,) the endpoint blend m(s) (:func:`min_jerk_blend`); None keeps the endpoint.
        cov: (J, J) endpoint covariance Σ_k of the primitive's type, rad² (the endpoint metric).
        bound_end: δ (J,) -> δ projected into the allowed endpoint offsets.
        ee_position: ``(B, J) -> (B, 3)``, for ``ee_hold``.
        ee_hold: (3,) end-effector position the end configuration must keep, m, or None.
        points: phase points the clearance is evaluated at (evenly spread, both ends
            included; None: all P). The bump is smooth, so a coarse set suffices to find it,
            and the caller's dense re-check decides.
        h: finite-difference step, rad.
        damping: relative damping of the least-norm step.

    Returns:
        ``(c (nb, J) rad, δ (J,) rad)``, or None when no step was possible (no active point
        with a usable gradient). The caller re-checks the repaired path with the validity
        checker; this routine only proposes it.
    """
    full_path = np.asarray(path, float)
    sel = np.arange(full_path.shape[0])
    if points is not None and points < sel.size:
        sel = np.unique(np.linspace(0, sel.size - 1, max(points, 2)).round().astype(np.int64))
    full_basis = np.asarray(basis, float)
    path, basis = full_path[sel], full_basis[:, sel]
    blend = None if blend is None else np.asarray(blend, float)[sel]
    nb, j = basis.shape[0], path.shape[1]
    move_end = blend is not None and cov is not None
    hold = move_end and ee_hold is not None and ee_position is not None
    coef, delta = np.zeros((nb, j)), np.zeros(j)
    w = np.full(nb * j, (0.5 * max_offset) ** 2)
    wmat = np.diag(w)
    if move_end:
        wmat = np.zeros((nb * j + j, nb * j + j))
        wmat[: nb * j, : nb * j] = np.diag(w)
        wmat[nb * j :, nb * j :] = 0.5 * (cov + cov.T)
    moved = False
    for _ in range(steps):
        q = path + basis.T @ coef
        if move_end:
            q = q + blend[:, None] * delta
        c = np.asarray(clearance(q), float)
        act = np.flatnonzero(c < target)
        if act.size == 0:
            break
        grad = _forward_jacobian(clearance, q[act], h)[1][:, 0]  # (A, J)
        g = (basis[:, act].T[:, :, None] * grad[:, None, :]).reshape(act.size, nb * j)  # (A, nb·J)
        r = target - c[act]
        if move_end:
            g = np.concatenate([g, blend[act, None] * grad], axis=1)
            if hold:
                ee, jac = _forward_jacobian(ee_position, q[-1:], h)  # (1, 3), (1, 3, J)
                g = np.concatenate([g, np.concatenate([np.zeros((3, nb * j)), jac[0]], axis=1)])
                r = np.concatenate([r, ee_hold - ee[0]])
        gw = g @ wmat
        gg = gw @ g.T
        tr = float(np.trace(gg))
        if not np.isfinite(tr) or tr <= 1e-18:
            break
        lam = damping * tr / gg.shape[0]
        step = gw.T @ np.linalg.solve(gg + lam * np.eye(gg.shape[0]), r)
        coef = coef + step[: nb * j].reshape(nb, j)
        peak = bump_peak(full_basis, coef)  # the bound holds on the whole phase grid
        if peak > max_offset:
            coef *= max_offset / peak
        if move_end:
            delta = delta + step[nb * j :]
            if bound_end is not None:
                delta = bound_end(delta)
        moved = True
    return (coef, delta) if moved else None


# --- null-space repair: move the arm, keep the end effector (beyond the paper) -------------


def nullspace_projectors(
    task_points: EndEffectorFn, q: np.ndarray, *, h: float = 1e-6, rtol: float = 1e-4
) -> tuple[np.ndarray, np.ndarray]:
    """Task values and projectors onto the null space of the task Jacobian, per configuration.

    The task is any map ``task_points(q (B, J)) -> (B, M)`` of the end effector (its position,
    M = 3, or three points of the tool frame, M = 9, which fix the whole pose); its Jacobian J_t
    (forward finite differences, one batched call of B·(J + 1) rows) has rank r ≤ min(M, J), and
    N_t = V₀ V₀ᵀ projects onto the J − r joint directions that leave the task unchanged to first
    order (V₀: right singular vectors of singular value below ``rtol`` times the largest). For
    the 7-joint Gen3 with the pose task this is the one-dimensional elbow self-motion.

    Args:
        task_points: the task map (:data:`EndEffectorFn`-like, any output width M).
        q: (B, J) configurations, rad.
        h: finite-difference step, rad.
        rtol: relative singular-value threshold of the null space.

    Returns:
        ``(x (B, M), N (B, J, J))``: the task values and the symmetric projectors.
    """
    q = np.atleast_2d(np.asarray(q, float))
    b, j = q.shape
    x, jac = _forward_jacobian(task_points, q, h)  # (B, M), (B, M, J)
    _, s, vt = np.linalg.svd(jac)  # vt: (B, J, J)
    sv = np.zeros((b, j))
    sv[:, : s.shape[1]] = s
    null = (sv < rtol * np.maximum(sv[:, :1], 1e-300)).astype(float)  # (B, J)
    proj = np.einsum("bki,bk,bkj->bij", vt, null, vt)
    return x, proj


def _task_correct(
    task_points: EndEffectorFn, q: np.ndarray, x_ref: np.ndarray, *, steps: int = 2, h: float = 1e-6
) -> np.ndarray:
    """Newton steps q ← q + J⁺ (x_ref − x(q)) per configuration: pull the task back onto its reference.

    Args:
        task_points: the task map.
        q: (B, J) configurations, rad.
        x_ref: (B, M) task values to restore.
        steps: Newton steps.
        h: finite-difference step, rad.

    Returns:
        (B, J) corrected configurations, rad.
    """
    q = np.array(q, float)
    for _ in range(steps):
        x, jac = _forward_jacobian(task_points, q, h)
        q = q + np.einsum("bjm,bm->bj", np.linalg.pinv(jac, rcond=1e-4), x_ref - x)
    return q


def nullspace_repair(
    path: np.ndarray,
    basis: np.ndarray,
    blend: np.ndarray,
    clearance: ClearanceFn,
    task_points: EndEffectorFn,
    *,
    target: float,
    max_offset: float,
    steps: int = 12,
    trust: float = 0.3,
    points: int | None = 50,
    h: float = 1e-4,
    damping: float = 1e-3,
) -> np.ndarray | None:
    """Bend a colliding primitive in the null space of its end-effector task: the arm moves, the tool does not.

    A 7-joint arm reaches every tool pose along a one-parameter family of arm postures (the
    elbow self-motion), and every tool position along a four-parameter one. When an obstacle
    touches the arm but not the tool, the repair moves the primitive along that family. Each
    step displaces the path by N(s) D(s), D(s) = basis(s)ᵀ c + m(s) δ (interior bumps as in
    :func:`repair` and an endpoint offset with the minimum-jerk blend m), N(s) the null-space
    projector of the task Jacobian at the path's current configuration at phase s, so the
    tool's path — where it goes and how it moves there, the shake included — is kept to first
    order; a Newton step then pulls every point back onto its original task value. The start
    stays fixed (D(0) = 0); the end moves only in the null space, so the tool still ends where
    the primitive ended. (c, δ) is the damped least-norm solution of the linearised constraints
    clearance ≥ ``target`` on the active phase points (gradients projected by N), its peak
    joint displacement limited to ``trust`` per step (the clearance is far from linear over
    the large self-motions needed) and the whole displacement to ``max_offset``.

    Args:
        path: (P, J) the colliding primitive in absolute joint angles, rad.
        basis: (nb, P) bumps on the phase grid (:func:`bump_basis`).
        blend: (P,) the endpoint blend m(s) (:func:`min_jerk_blend`).
        clearance: ``(B, J) -> (B,)`` signed clearance beyond the safety margin, m.
        task_points: ``(B, J) -> (B, M)`` the task to keep (tool position, or tool-frame points
            for the whole pose).
        target: clearance to reach at every phase point, m.
        max_offset: bound on the peak joint displacement from ``path``, rad.
        steps: most Gauss–Newton steps.
        trust: most peak joint displacement per step, rad.
        points: phase points the clearance is evaluated at (both ends included; None: all).
        h: finite-difference step of the clearance gradient, rad.
        damping: relative damping of the least-norm step.

    Returns:
        (P, J) the repaired path in absolute joint angles, rad, or None when half the
        clearance target was not reached on the phase points within the bounds, or the task
        has no null space. The caller re-checks it with the validity checker.
    """
    full_path = np.asarray(path, float)
    n_pts, j = full_path.shape
    sel = np.arange(n_pts)
    if points is not None and points < n_pts:
        sel = np.unique(np.linspace(0, n_pts - 1, max(points, 2)).round().astype(np.int64))
    shape = np.concatenate([np.asarray(basis, float), np.asarray(blend, float)[None]])[:, sel]  # (nb + 1, S)
    base = full_path[sel]
    x_ref = np.asarray(task_points(base), float)
    q = base.copy()  # the iterations move the phase points only; the full path follows at the end
    best = -np.inf
    stalled = 0
    for it in range(steps + 1):
        c = np.asarray(clearance(q), float)
        if bool(np.all(c >= 0.5 * target)):  # Gauss–Newton approaches the target from below
            return _full_nullspace_path(full_path, sel, q - base, task_points)
        if it == steps:
            break
        if float(c.min()) < best + 5e-4:  # less than 0.5 mm gained: a second such step ends it
            stalled += 1
            if stalled >= 2:
                return None
        else:
            stalled = 0
        best = max(best, float(c.min()))
        act = np.flatnonzero(c < target)
        _, proj = nullspace_projectors(task_points, q)
        if not np.any(np.trace(proj, axis1=1, axis2=2) > 0.5):
            return None
        grad = np.einsum("aij,aj->ai", proj[act], _forward_jacobian(clearance, q[act], h)[1][:, 0])  # N ∇clearance
        g = (shape[:, act].T[:, :, None] * grad[:, None, :]).reshape(act.size, -1)
        gg = g @ g.T
        tr = float(np.trace(gg))
        if not np.isfinite(tr) or tr <= 1e-18:
            return None
        step = g.T @ np.linalg.solve(gg + damping * tr / gg.shape[0] * np.eye(gg.shape[0]), target - c[act])
        disp = np.einsum("pij,pj->pi", proj, shape.T @ step.reshape(shape.shape[0], j))
        peak = float(np.abs(disp).max())
        if peak > trust:
            disp *= trust / peak
        q = q + disp
        q[1:] = _task_correct(task_points, q[1:], x_ref[1:], steps=1)
        q[0] = base[0]
        if float(np.abs(q - base).max()) > max_offset:
            return None
    return None


def _full_nullspace_path(path: np.ndarray, sel: np.ndarray, disp: np.ndarray, task_points: EndEffectorFn) -> np.ndarray:
    """The whole repaired path from the displacements of its phase points ``sel``.

    The displacement is smooth in the phase, so it is interpolated linearly between the phase
    points; one Newton step per point then restores the original task values (the
    interpolated displacement is in the null space only up to first order).
    """
    idx = np.arange(path.shape[0])
    full = np.stack([np.interp(idx, sel, disp[:, k]) for k in range(path.shape[1])], axis=1)
    out = path + full
    out[1:] = _task_correct(task_points, out[1:], np.asarray(task_points(path[1:]), float), steps=1)
    out[0] = path[0]
    return out
