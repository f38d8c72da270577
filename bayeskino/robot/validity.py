"""The planner's numpy callables (``bayeskino.interfaces``) for a robot in a scene."""

from __future__ import annotations

import numpy as np

from bayeskino import kinematics as npchain
from bayeskino.containers.robot import Scene
from bayeskino.errors import ValidationError
from bayeskino.interfaces import ClearanceFn, EndEffectorFn, MotionValidator, StateValidityChecker, densify
from bayeskino.robot._jit import resolve_kernel
from bayeskino.robot.collision import CollisionChecker, capsule_points, resolve_spec
from bayeskino.robot.compiled import compiled_clearance, compiled_validity
from bayeskino.robot.geometry import point_segment_distance2_cf, segment_box_sdf
from bayeskino.robot.meshes import TriangleMesh, capsule_mesh_clearance

__all__ = ["CHANCE_CAP", "lever_arms", "make_clearance", "make_validity"]


def make_validity(
    robot_or_spec: object,
    scene: Scene,
    *,
    margin: float = 0.0,
    step: float = 0.02,
    self_collision: bool = True,
    kernel: str | None = None,
) -> tuple[StateValidityChecker, MotionValidator, EndEffectorFn]:
    """Build ``(is_valid, check_motion, ee_position)`` for the planner (numpy FK + analytic collision).

    - ``is_valid(q (B, J)) -> (B,) bool``: finite, within the joint limits, and no collision
      closer than ``margin`` (obstacles, table, self pairs).
    - ``check_motion(q (T, J)) -> bool``: the path, densified by linear interpolation to at most
      ``step`` rad per joint between points (:func:`bayeskino.interfaces.densify`), is valid at
      every point (one batched check).
    - ``ee_position(q (B, J)) -> (B, 3)``: the end-effector (``spec.ee_link``, the Gen3's
      ``tool_frame``) position in the base frame, m.

    ``ee_position`` carries ``ee_position.task_points`` (the tool pose as three points, (B, 9) m)
    for the planner's null-space repair. ``is_valid`` also carries ``is_valid.checker`` (the
    :class:`CollisionChecker`) and ``is_valid.clearance`` (:func:`make_clearance` with the same
    margin), which the planner's collision repair uses when no clearance is passed to it
    explicitly, and ``is_valid.chance_clearance`` (the same with a :data:`CHANCE_CAP` cap, and
    its ``lever_arms`` (J,) m, :func:`lever_arms`) for the chance constraint.

    Args:
        robot_or_spec: a :class:`~bayeskino.containers.RobotSpec` or a :class:`~bayeskino.robot.Robot`.
        scene: obstacles and table.
        margin: safety margin, m.
        step: densification step for ``check_motion``, rad.
        self_collision: check self-collision pairs.
        kernel: ``"compiled"`` (numba kernels, :mod:`bayeskino.robot.compiled`: the same
            verdicts, positions within 1e-12 m) or ``"numpy"`` (the vectorised numpy kernels);
            None: ``$BAYESKINO_KERNEL``, else ``"compiled"`` where numba is installed
            (:func:`bayeskino.robot._jit.resolve_kernel`).

    Returns:
        The three callables of :mod:`bayeskino.interfaces`.
    """
    spec = resolve_spec(robot_or_spec)
    if not (np.isfinite(step) and step > 0):
        raise ValidationError(f"step must be a positive angle in rad, got {step}.")
    kernel = resolve_kernel(kernel)
    checker = CollisionChecker(spec, scene, margin=margin, self_collision=self_collision)
    nj = spec.num_joints
    if kernel == "compiled":
        fast_valid, fast_motion, fast_frame = compiled_validity(spec, checker, step)

    def _batch(q: np.ndarray, what: str) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != nj:
            raise ValidationError(f"{what}: q must have shape (N, {nj}), got {q.shape}.")
        return q

    def is_valid(q: np.ndarray, /) -> np.ndarray:
        """(B, J) rad -> (B,) bool: finite, within limits, collision-free."""
        q = _batch(q, "is_valid")
        if kernel == "compiled":
            return fast_valid(q)
        ok = np.all(np.isfinite(q), axis=1) & np.all((q >= spec.q_min) & (q <= spec.q_max), axis=1)
        if np.any(ok):
            idx = np.flatnonzero(ok)
            ok[idx] = ~checker.in_collision(q[idx])
        return ok

    def check_motion(q: np.ndarray, /) -> bool:
        """(T, J) rad -> True when the densified path is valid everywhere."""
        q = _batch(q, "check_motion")
        if kernel == "compiled":
            return fast_motion(q)  # non-finite waypoints: False
        if not np.all(np.isfinite(q)):
            return False
        return bool(np.all(is_valid(densify(q, step))))

    def ee_position(q: np.ndarray, /) -> np.ndarray:
        """(B, J) rad -> (B, 3) m end-effector positions."""
        if kernel == "compiled":
            return fast_frame(_batch(q, "ee_position"))[:, 3]
        return npchain.fk_columns(spec, _batch(q, "ee_position"), component_first=True)[spec.ee_index][1].T

    def task_points(q: np.ndarray, /) -> np.ndarray:
        """(B, J) rad -> (B, 9) m: the tool point and the points 0.1 m along the tool's x and z axes.

        Three points fix the tool pose; the planner's null-space repair keeps them.
        """
        if kernel == "compiled":
            f = fast_frame(_batch(q, "task_points"))
            return np.concatenate([f[:, 3], f[:, 3] + 0.1 * f[:, 0], f[:, 3] + 0.1 * f[:, 2]], axis=1)
        cols, pos = npchain.fk_columns(spec, _batch(q, "task_points"), component_first=True)[spec.ee_index]
        return np.concatenate([pos, pos + 0.1 * cols[0], pos + 0.1 * cols[2]]).T

    ee_position.task_points = task_points  # type: ignore[attr-defined]
    is_valid.checker = checker  # type: ignore[attr-defined]
    is_valid.clearance = make_clearance(spec, scene, margin=margin, kernel=kernel)  # type: ignore[attr-defined]
    chance = make_clearance(spec, scene, margin=margin, cap=CHANCE_CAP, kernel=kernel)
    chance.lever_arms = lever_arms(spec)  # type: ignore[attr-defined]
    is_valid.chance_clearance = chance  # type: ignore[attr-defined]
    return is_valid, check_motion, ee_position


#: Cap of the chance constraint's clearance, m: its certificate needs the clearance up to
#: r_ε ‖R ⊙ σ‖ (tens of cm), which the repair's 5 cm cap would hide behind a lower bound.
CHANCE_CAP = 0.5


def lever_arms(robot_or_spec: object) -> np.ndarray:
    """(J,) R_j, m: no capsule point beyond joint j is ever farther than R_j from the joint's origin.

    For joint j (its child link j + 1 of the serial chain) and a capsule on link k beyond it,
    the distance from joint j's origin to a capsule end point is at most the sum of the
    distances between consecutive joint origins from j to the joint that moves link k, plus the
    end point's distance from that joint's origin — each a distance within one rigid link, the
    same in every configuration (measured at q = 0). So a joint change δ moves every capsule point
    by at most Σ_j R_j |δ_j| (the origin lies on the axis), and any clearance by as much: the
    Lipschitz bound the planner's chance certificate uses (:mod:`bayeskino.planning.chance`).
    Capsules on links before joint j do not move with it.

    Args:
        robot_or_spec: a :class:`~bayeskino.containers.RobotSpec` or a :class:`~bayeskino.robot.Robot`
            (a serial chain: link l + 1 is the child of joint l, fixed links after the last joint).

    Returns:
        (J,) lever arms, m.
    """
    spec = resolve_spec(robot_or_spec)
    nj = spec.num_joints
    q0 = np.zeros((1, nj))
    frames = npchain.fk(spec, q0)[0]  # (L, 4, 4)
    origin = frames[:, :3, 3]
    a, b = capsule_points(spec, q0)  # (1, C, 3)
    hop = np.concatenate([[0.0], np.linalg.norm(np.diff(origin[1 : nj + 1], axis=0), axis=1)])  # joint l-1 -> l
    chain = np.cumsum(hop)  # chain[l] = Σ of origin hops from joint 0 to joint l (0-based joints)
    arms = np.zeros(nj)
    for c, link in enumerate(np.asarray(spec.capsule_link, int)):
        mover = min(int(link), nj) - 1  # the joint that moves the capsule's link (-1: the base)
        if mover < 0:
            continue
        reach = max(np.linalg.norm(a[0, c] - origin[mover + 1]), np.linalg.norm(b[0, c] - origin[mover + 1]))
        for j in range(mover + 1):
            arms[j] = max(arms[j], chain[mover] - chain[j] + reach)
    return arms


def make_clearance(
    robot_or_spec: object, scene: Scene, *, margin: float = 0.0, cap: float = 0.05, kernel: str | None = None
) -> ClearanceFn:
    """Build ``clearance(q (B, J)) -> (B,)``: signed distance of the arm to the nearest obstacle, minus ``margin``, m.

    Spheres and boxes (the table included, not against the base capsules, as in
    :class:`CollisionChecker`) are exact while a pair is within ``cap`` of touching; a
    capsule-box pair separated by more than ``cap`` along a box axis reports ``cap`` (a lower
    bound), which keeps the exact segment-box kernel off the far pairs. Self-collision and
    joint limits are not part of it (the planner re-checks repairs with ``is_valid``). Mesh
    obstacles (:mod:`bayeskino.robot.meshes`) follow the same rule: exact within ``cap``, ``cap``
    beyond; a capsule inside a closed mesh counts ``-(s + r)`` with ``s`` its segment's distance
    to the surface, at most ``cap + r`` (negative, not a penetration depth).

    Args:
        robot_or_spec: a :class:`~bayeskino.containers.RobotSpec` or a :class:`~bayeskino.robot.Robot`.
        scene: obstacles and table.
        margin: safety margin subtracted from the distances, m.
        cap: distance beyond which box pairs report only a lower bound, m (> 0).
        kernel: ``"compiled"`` or ``"numpy"`` (as in :func:`make_validity`; None: the default).

    Returns:
        The clearance callable of :mod:`bayeskino.interfaces` (``ClearanceFn``).
    """
    spec = resolve_spec(robot_or_spec)
    if not (np.isfinite(cap) and cap > 0):
        raise ValidationError(f"cap must be a positive distance in m, got {cap}.")
    nj = spec.num_joints
    meshes = tuple(TriangleMesh.from_obstacle(o) for o in scene.obstacles if o.kind == "mesh")
    radius = np.asarray(spec.capsule_radius, float)
    spheres = [o for o in scene.obstacles if o.kind == "sphere"]
    sph_c = np.array([o.position for o in spheres], float).reshape(-1, 3)
    sph_r = np.array([o.size[0] for o in spheres], float)
    boxes = [(o, False) for o in scene.obstacles if o.kind == "box"]
    if scene.table is not None:
        boxes.append((scene.table, True))
    base = np.asarray(spec.capsule_link) == 0
    box_items = []
    for o, is_table in boxes:
        caps = np.flatnonzero(~base) if is_table else np.arange(radius.size)
        box_items.append((o.pose[:3, :3], o.pose[:3, 3], 0.5 * np.asarray(o.size, float), caps))
    fast = (
        compiled_clearance(spec, box_items, (sph_c, sph_r), meshes, margin=margin, cap=cap)
        if resolve_kernel(kernel) == "compiled"
        else None
    )

    def clearance(q: np.ndarray, /) -> np.ndarray:
        """(B, J) rad -> (B,) m signed clearance to the obstacles beyond the margin."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != nj:
            raise ValidationError(f"clearance: q must have shape (N, {nj}), got {q.shape}.")
        out = np.full(q.shape[0], np.inf)
        if q.shape[0] == 0:
            return out
        if fast is not None:
            return fast(q)
        a, b = capsule_points(spec, q, component_first=True)  # (3, C, B)
        if sph_r.size:
            d2 = point_segment_distance2_cf(sph_c.T[:, None, :, None], a[:, :, None], b[:, :, None])  # (C, S, B)
            d = np.sqrt(d2) - radius[:, None, None] - sph_r[None, :, None]
            out = np.minimum(out, d.min(axis=(0, 1)))
        for rot, centre, half, caps in box_items:
            # box frame: p_box = Rᵀ (p − c), rows (3, C', B)
            pa = np.einsum("ji,jcb->icb", rot, a[:, caps] - centre[:, None, None])
            pb = np.einsum("ji,jcb->icb", rot, b[:, caps] - centre[:, None, None])
            lim = half[:, None, None] + radius[caps][None, :, None] + cap
            far = np.any(((pa > lim) & (pb > lim)) | ((pa < -lim) & (pb < -lim)), axis=0)  # (C', B)
            d = np.full(far.shape, cap)
            near = ~far
            if np.any(near):
                ci, bi = np.nonzero(near)
                exact_d = segment_box_sdf(pa[:, ci, bi].T, pb[:, ci, bi].T, half) - radius[caps][ci]
                d[ci, bi] = np.minimum(exact_d, cap)
            out = np.minimum(out, d.min(axis=0))
        if meshes:  # the ends are (3, C, B); the helper takes (B, C, 3)
            ends = a.transpose(2, 1, 0), b.transpose(2, 1, 0)
            out = np.minimum(out, capsule_mesh_clearance(*ends, radius, meshes, cap))
        return np.minimum(out, 1e3) - margin

    return clearance
