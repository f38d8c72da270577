"""Batched analytic collision checking of the arm's capsules against spheres, boxes and itself.

Every link carries one capsule (:attr:`RobotSpec.capsule_a` ... in the link frame). For a batch
of configurations the numpy FK of :mod:`bayeskino.kinematics` places them in the world, and the
exact kernels of :mod:`bayeskino.robot.geometry` give capsule-sphere, capsule-box (oriented
boxes, through the obstacle pose) and capsule-capsule signed distances. ``in_collision`` runs
cheap conservative tests first (bounding sphere of each box, separation along each box face
normal) and the exact segment-box kernel only on the pairs they cannot decide. Mesh obstacles
use the exact capsule-triangle-mesh kernels of :mod:`bayeskino.robot.meshes` (closed meshes are
solids: a capsule inside one collides); python-fcl
(:class:`~bayeskino.robot.fcl_check.FCLCollisionChecker`) is the oracle they are tested against.

The robot base link is never tested against the table: it is bolted onto it.
"""

from __future__ import annotations

import numpy as np

from bayeskino import kinematics as npkin
from bayeskino.containers.robot import RobotSpec, Scene
from bayeskino.errors import ValidationError
from bayeskino.robot.geometry import (
    _dot0,
    box_sdf,
    point_segment_distance,
    point_segment_distance2_cf,
    segment_box_sdf,
    segment_hits_box,
    segment_segment_distance,
    segment_segment_distance2_cf,
)
from bayeskino.robot.meshes import TriangleMesh, points_inside, segment_mesh_distance

__all__ = [
    "GEN3_SELF_PAIRS",
    "CollisionChecker",
    "capsule_points",
    "capsules_in_world",
    "default_self_pairs",
    "resolve_spec",
]

#: Link pairs checked for self-collision on the Gen3: the 7 pairs the Kinova MoveIt SRDF leaves
#: enabled (fact sheet section 6.2) plus the gripper capsule (on ``end_effector_link``) against
#: every link at least three joints away from it.
GEN3_SELF_PAIRS: tuple[tuple[str, str], ...] = (
    ("base_link", "spherical_wrist_1_link"),
    ("base_link", "spherical_wrist_2_link"),
    ("base_link", "bracelet_link"),
    ("shoulder_link", "spherical_wrist_2_link"),
    ("shoulder_link", "bracelet_link"),
    ("half_arm_1_link", "spherical_wrist_2_link"),
    ("half_arm_1_link", "bracelet_link"),
    ("base_link", "end_effector_link"),
    ("shoulder_link", "end_effector_link"),
    ("half_arm_1_link", "end_effector_link"),
    ("half_arm_2_link", "end_effector_link"),
    ("forearm_link", "end_effector_link"),
)


#: Configurations per block of :meth:`CollisionChecker.in_collision`.
_BLOCK = 2048


def resolve_spec(spec_or_robot: object) -> RobotSpec:
    """The :class:`RobotSpec` of a spec or of anything with a ``spec`` attribute (a Robot)."""
    spec = spec_or_robot if isinstance(spec_or_robot, RobotSpec) else getattr(spec_or_robot, "spec", None)
    if not isinstance(spec, RobotSpec):
        raise ValidationError(f"expected a RobotSpec or a Robot, got {type(spec_or_robot).__name__}.")
    return spec


def _joint_distance(spec: RobotSpec, la: int, lb: int) -> int:
    """Number of actuated joints between two links of the serial chain."""
    lo, hi = sorted((la, lb))
    nj = spec.num_joints
    return max(0, min(hi, nj) - min(lo, nj))


def default_self_pairs(spec: RobotSpec) -> np.ndarray:
    """Capsule index pairs checked for self-collision.

    For the Gen3 (recognised by its link names) :data:`GEN3_SELF_PAIRS`; for other robots
    every pair of capsules on links at least three joints apart (adjacent links touch by
    construction, and a capsule two joints away from another usually overlaps it at rest).

    Returns:
        (P, 2) int capsule indices.
    """
    caps = list(spec.capsule_link)
    names = [spec.link_names[li] for li in caps]
    if all(a in names and b in names for a, b in GEN3_SELF_PAIRS):
        pairs = [(names.index(a), names.index(b)) for a, b in GEN3_SELF_PAIRS]
    else:
        pairs = [
            (i, j)
            for i in range(len(caps))
            for j in range(i + 1, len(caps))
            if _joint_distance(spec, caps[i], caps[j]) >= 3
        ]
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def capsule_points(spec: RobotSpec, q: np.ndarray, *, component_first: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Capsule segment end points in the world frame straight from the FK columns (the fast path).

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.
        component_first: return (3, C, B) arrays (the layout of the batched kernels).

    Returns:
        ``(a, b)``: (B, C, 3) each ((3, C, B) with ``component_first``), m.
    """
    frames = npkin.fk_columns(spec, q, component_first=True)
    # (C, 4, 3, B): the rotation columns and origin of every capsule's link, then both end
    # points in one contraction with the homogeneous local end points (C, 4).
    f = np.array([[*frames[li][0], frames[li][1]] for li in spec.capsule_link])
    ones = np.ones((len(spec.capsule_link), 1))
    a_cf = np.einsum("cm,cmkb->kcb", np.hstack([spec.capsule_a, ones]), f)  # (3, C, B)
    b_cf = np.einsum("cm,cmkb->kcb", np.hstack([spec.capsule_b, ones]), f)
    if component_first:
        return a_cf, b_cf
    return a_cf.transpose(2, 1, 0), b_cf.transpose(2, 1, 0)


def capsules_in_world(spec: RobotSpec, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Capsule segment end points in the world frame.

    Args:
        spec: the robot.
        frames: (B, L, 4, 4) link poses from :func:`bayeskino.kinematics.fk`.

    Returns:
        ``(a, b)``: (B, C, 3) each, m.
    """
    f = frames[:, spec.capsule_link]  # (B, C, 4, 4)
    ca, cb = spec.capsule_a, spec.capsule_b
    a = f[..., :3, 3] + f[..., :3, 0] * ca[:, 0, None] + f[..., :3, 1] * ca[:, 1, None] + f[..., :3, 2] * ca[:, 2, None]
    b = f[..., :3, 3] + f[..., :3, 0] * cb[:, 0, None] + f[..., :3, 1] * cb[:, 1, None] + f[..., :3, 2] * cb[:, 2, None]
    return a, b


class CollisionChecker:
    """Signed distance and collision tests of the arm against a scene, batched over configurations.

    A configuration is in collision when any checked pair (capsule-obstacle, or a self pair)
    is closer than ``margin``: ``in_collision(q) == (clearance(q) < margin)``.

    Args:
        spec_or_robot: a :class:`RobotSpec` or a :class:`~bayeskino.robot.Robot`.
        scene: obstacles and table.
        margin: safety margin, m (>= 0).
        self_collision: also check the self-collision pairs.
        self_pairs: (P, 2) capsule index pairs; default :func:`default_self_pairs`.
    """

    def __init__(
        self,
        spec_or_robot: object,
        scene: Scene,
        *,
        margin: float = 0.0,
        self_collision: bool = True,
        self_pairs: np.ndarray | None = None,
    ) -> None:
        """Precompute the obstacle arrays (see the class docstring)."""
        self.spec = resolve_spec(spec_or_robot)
        if not isinstance(scene, Scene):
            raise ValidationError(f"scene must be a Scene, got {type(scene).__name__}.")
        if not (np.isfinite(margin) and margin >= 0):
            raise ValidationError(f"margin must be a finite distance >= 0 m, got {margin}.")
        self.scene = scene
        self.margin = float(margin)
        spec = self.spec
        n_caps = len(spec.capsule_radius)
        self.radius = np.asarray(spec.capsule_radius)
        base_caps = spec.capsule_link == 0
        spheres = [o for o in scene.obstacles if o.kind == "sphere"]
        self._sph_c = np.array([o.position for o in spheres]).reshape(-1, 3)
        self._sph_r = np.array([o.size[0] for o in spheres])
        boxes = [(o, False) for o in scene.obstacles if o.kind == "box"]
        if scene.table is not None:
            if scene.table.kind != "box":
                raise ValidationError("the scene's table must be a box obstacle.")
            boxes.append((scene.table, True))
        self._box_rot = np.array([o.pose[:3, :3] for o, _ in boxes]).reshape(-1, 3, 3)
        self._box_c = np.array([o.pose[:3, 3] for o, _ in boxes]).reshape(-1, 3)
        self._box_h = np.array([0.5 * o.size for o, _ in boxes]).reshape(-1, 3)
        self._box_rot_all = np.concatenate(list(self._box_rot), axis=1) if boxes else np.zeros((3, 0))  # (3, 3K)
        self._box_c_local = np.einsum("ki,kij->kj", self._box_c, self._box_rot)  # c R per box
        # Component-first forms: rows (component m, box k) of R_k^T, and c_k R_k as (3, K, 1, 1).
        self._box_rot_cf = self._box_rot.transpose(2, 0, 1).reshape(-1, 3)
        self._box_c_cf = self._box_c_local.T.reshape(3, -1, 1, 1)
        # (C, K) which capsule-box pairs are tested: not the base against the table.
        self._box_mask = np.ones((n_caps, len(boxes)), dtype=bool)
        for k, (_, is_table) in enumerate(boxes):
            if is_table:
                self._box_mask[base_caps, k] = False
        self._meshes = tuple(TriangleMesh.from_obstacle(o) for o in scene.obstacles if o.kind == "mesh")
        pairs = default_self_pairs(spec) if self_pairs is None else np.asarray(self_pairs, dtype=np.int64)
        if pairs.size and (pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.min() < 0 or pairs.max() >= n_caps):
            raise ValidationError(f"self_pairs must be (P, 2) capsule indices below {n_caps}.")
        self.self_pairs = pairs.reshape(-1, 2) if self_collision else np.zeros((0, 2), dtype=np.int64)

    # ----------------------------------------------------------------------------------------

    def _checked(self, q: np.ndarray) -> np.ndarray:
        """``q`` as a finite (B, J) float array, or a ValidationError."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.spec.num_joints:
            raise ValidationError(f"q must have shape (B, {self.spec.num_joints}), got {q.shape}.")
        if not np.all(np.isfinite(q)):
            raise ValidationError("q contains NaN or inf.")
        return q

    def _capsules(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return capsule_points(self.spec, self._checked(q))

    def _box_frame(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Capsule end points in every box frame: (B, C, K, 3) each."""
        # p_box = R^T (p - c): as row vectors p R - c R, all boxes in one matrix product.
        bsz, n_caps = a.shape[:2]
        k = len(self._box_h)
        pa = (a.reshape(-1, 3) @ self._box_rot_all).reshape(bsz, n_caps, k, 3) - self._box_c_local
        pb = (b.reshape(-1, 3) @ self._box_rot_all).reshape(bsz, n_caps, k, 3) - self._box_c_local
        return pa, pb

    def pair_distances(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Signed distances of every checked pair (exact), m.

        Args:
            q: (B, J) joint angles, rad.

        Returns:
            ``{"sphere": (B, C, S), "box": (B, C, K), "mesh": (B, C, M), "self": (B, P)}``; box
            pairs that are not checked (base vs table) hold ``inf``. Boxes are the scene's boxes,
            then the table; meshes in scene order. A mesh pair's value is ``s - r``, with ``s`` the
            distance of the capsule's segment to the mesh surface, negated when the segment lies
            inside a closed mesh: exact when positive; when negative it says "in collision" but
            is not a penetration depth (a segment crossing the surface gives ``-r``).
        """
        a, b = self._capsules(q)
        return self._pair_distances(a, b)

    def _pair_distances(self, a: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
        bsz, n_caps = a.shape[:2]
        r = self.radius
        d_sph = (
            point_segment_distance(self._sph_c[None, None], a[:, :, None], b[:, :, None])
            - r[None, :, None]
            - self._sph_r[None, None]
        )
        k = len(self._box_h)
        d_box = np.full((bsz, n_caps, k), np.inf)
        if k:
            pa, pb = self._box_frame(a, b)
            h = np.broadcast_to(self._box_h, (bsz, n_caps, k, 3))
            m = np.broadcast_to(self._box_mask, (bsz, n_caps, k))
            d_box[m] = segment_box_sdf(pa[m], pb[m], h[m]) - np.broadcast_to(r[None, :, None], m.shape)[m]
        d_mesh = np.full((bsz, n_caps, len(self._meshes)), np.inf)
        fa, fb = a.reshape(-1, 3), b.reshape(-1, 3)
        for m, mesh in enumerate(self._meshes):
            d = segment_mesh_distance(fa, fb, mesh)
            d = np.where(points_inside(fa, mesh), -d, d)
            d_mesh[:, :, m] = d.reshape(bsz, n_caps) - r[None]
        i, j = self.self_pairs[:, 0], self.self_pairs[:, 1]
        d_self = segment_segment_distance(a[:, i], b[:, i], a[:, j], b[:, j]) - r[i] - r[j]
        return {"sphere": d_sph, "box": d_box, "mesh": d_mesh, "self": d_self}

    def clearance(self, q: np.ndarray) -> np.ndarray:
        """Signed distance of the closest checked pair (negative: penetration depth), m.

        Args:
            q: (B, J) joint angles, rad.

        Returns:
            (B,) distances, m (``inf`` when nothing is checked).
        """
        d = self.pair_distances(q)
        out = np.full(len(d["self"]), np.inf)
        for v in d.values():
            if v.size:
                out = np.minimum(out, v.reshape(len(out), -1).min(axis=1))
        return out

    def in_collision(self, q: np.ndarray) -> np.ndarray:
        """Whether each configuration is in collision (closer than ``margin`` to anything).

        Args:
            q: (B, J) joint angles, rad.

        Returns:
            (B,) bool.
        """
        q = self._checked(q)
        # Blocks of a few thousand configurations keep the temporaries in cache.
        hit = (
            np.concatenate([self._in_collision_block(q[i : i + _BLOCK]) for i in range(0, len(q), _BLOCK)])
            if len(q)
            else np.zeros(0, dtype=bool)
        )
        return hit

    def _in_collision_block(self, q: np.ndarray) -> np.ndarray:
        """:meth:`in_collision` of the analytic pairs on (B, J) valid angles, component-first kernels."""
        a, b = capsule_points(self.spec, q, component_first=True)  # (3, C, B)
        margin, r = self.margin, self.radius
        hit = np.zeros(a.shape[2], dtype=bool)
        if len(self._sph_r):
            reach2 = (r[:, None] + self._sph_r[None] + margin) ** 2  # (C, S)
            centers = self._sph_c.T[:, None, :, None]  # (3, 1, S, 1)
            d2 = point_segment_distance2_cf(centers, a[:, :, None], b[:, :, None])  # (C, S, B)
            hit |= np.any(d2 < reach2[..., None], axis=(0, 1))
        if len(self.self_pairs):
            i, j = self.self_pairs[:, 0], self.self_pairs[:, 1]
            reach = r[i] + r[j] + margin  # (P,)
            # Bounding spheres of the two segments apart: the pair is free, no exact distance needed.
            mid, half = 0.5 * (a + b), 0.5 * np.sqrt(_dot0(b - a, b - a))  # (3, C, B), (C, B)
            dm = mid[:, i] - mid[:, j]
            near = _dot0(dm, dm) <= (half[i] + half[j] + reach[:, None]) ** 2  # (P, B)
            near &= ~hit[None]
            if np.any(near):
                pi, bi = np.nonzero(near)
                d2 = segment_segment_distance2_cf(a[:, i[pi], bi], b[:, i[pi], bi], a[:, j[pi], bi], b[:, j[pi], bi])
                hit[bi[d2 < reach[pi] ** 2]] = True
        k = len(self._box_h)
        if k:
            n_caps, bsz = a.shape[1:]
            # p_box = R^T (p - c) for every box in one matrix product; rows (component, box).
            pa = (self._box_rot_cf @ a.reshape(3, -1)).reshape(3, k, n_caps, bsz) - self._box_c_cf
            pb = (self._box_rot_cf @ b.reshape(3, -1)).reshape(3, k, n_caps, bsz) - self._box_c_cf
            reach = (r + margin)[None, None, :, None]
            h = self._box_h.T[:, :, None, None]  # (3, K, 1, 1)
            lim = h + reach
            # Separated along a box face normal: both end points beyond the same face.
            sep = np.any(((pa > lim) & (pb > lim)) | ((pa < -lim) & (pb < -lim)), axis=0)  # (K, C, B)
            undecided = ~sep & self._box_mask.T[:, :, None] & ~hit[None, None]
            if np.any(undecided):
                ki, ci, bi = np.nonzero(undecided)
                p0, p1, hk, rc = pa[:, ki, ci, bi].T, pb[:, ki, ci, bi].T, self._box_h[ki], r[ci] + margin
                # An end point within reach decides the pair; the exact segment kernel runs on the rest.
                ends = (box_sdf(p0, hk) < rc) | (box_sdf(p1, hk) < rc)
                hit[bi[ends]] = True
                rest = ~ends & ~hit[bi]
                if np.any(rest):
                    # Slab tests: through the box itself -> hit; missing the box grown by the
                    # reach in every direction -> free; only the pairs in between (passing an
                    # edge or a corner) need the exact kernel.
                    p0, p1, hk, rc, bi = p0[rest], p1[rest], hk[rest], rc[rest], bi[rest]
                    through = segment_hits_box(p0, p1, hk)
                    hit[bi[through]] = True
                    edge = ~through & segment_hits_box(p0, p1, hk + rc[:, None])
                    if np.any(edge):
                        d = segment_box_sdf(p0[edge], p1[edge], hk[edge])
                        hit[bi[edge][d < rc[edge]]] = True
        if self._meshes:
            self._mesh_block(a, b, hit)
        return hit

    def _mesh_block(self, a: np.ndarray, b: np.ndarray, hit: np.ndarray) -> None:
        """Mark in ``hit`` (B,) the configurations whose capsules (3, C, B) meet a mesh obstacle."""
        reach_c = self.radius + self.margin  # (C,)
        mid, half = 0.5 * (a + b), 0.5 * np.sqrt(_dot0(b - a, b - a))  # (3, C, B), (C, B)
        grow = half + reach_c[:, None]
        for mesh in self._meshes:
            # The capsule's bounding sphere against the mesh's bounding box, then the exact kernel.
            near = np.all((mid + grow >= mesh.lower[:, None, None]) & (mid - grow <= mesh.upper[:, None, None]), axis=0)
            near &= ~hit[None]
            if not np.any(near):
                continue
            ci, bi = np.nonzero(near)
            pa, pb, reach = a[:, ci, bi].T, b[:, ci, bi].T, reach_c[ci]
            touch = segment_mesh_distance(pa, pb, mesh, upper=reach) < reach
            hit[bi[touch]] = True
            if mesh.closed:
                # A segment clear of every triangle is wholly inside or wholly outside: one end decides.
                rest = ~touch & ~hit[bi]
                if np.any(rest):
                    hit[bi[rest][points_inside(pa[rest], mesh)]] = True
