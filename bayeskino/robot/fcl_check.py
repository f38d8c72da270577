"""Collision checking through python-fcl primitives: the oracle for the analytic checker, and meshes.

The arm's capsules become ``fcl.Capsule`` objects, spheres and boxes ``fcl.Sphere`` and
``fcl.Box``, meshes ``fcl.BVHModel``. FCL works one configuration at a time, so this is the
slow path; :class:`~bayeskino.robot.collision.CollisionChecker` is the fast one and is tested
to agree with it. A safety margin is applied exactly by inflating the capsules (by the margin
against obstacles, by half of it in the self pairs).

FCL's ``BVHModel`` is a triangle soup: it reports a capsule that crosses a mesh's surface but
not one wholly inside it. A closed mesh (:func:`~bayeskino.robot.meshes.is_closed_mesh`) is a
solid here as in the analytic checker, so a capsule FCL finds clear of every triangle is also
tested for lying inside, by ray parity (an odd number of surface crossings along a fixed ray
from a capsule end point; an algorithm independent of the analytic checker's winding number).
"""

from __future__ import annotations

import fcl
import numpy as np

from bayeskino import kinematics as npkin
from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.errors import ValidationError
from bayeskino.robot.collision import capsules_in_world, default_self_pairs, resolve_spec
from bayeskino.robot.meshes import is_closed_mesh

__all__ = ["FCLCollisionChecker", "obstacle_object"]


def _obstacle_geometry(o: Obstacle) -> fcl.CollisionGeometry:
    if o.kind == "sphere":
        return fcl.Sphere(float(o.size[0]))
    if o.kind == "box":
        return fcl.Box(*(float(x) for x in o.size))
    assert o.vertices is not None and o.faces is not None
    mesh = fcl.BVHModel()
    mesh.beginModel(len(o.vertices), len(o.faces))
    mesh.addSubModel(np.asarray(o.vertices, dtype=float), np.asarray(o.faces, dtype=np.int32))
    mesh.endModel()
    return mesh


def obstacle_object(o: Obstacle) -> fcl.CollisionObject:
    """An obstacle as a placed ``fcl.CollisionObject`` (sphere, box or BVH mesh at its pose)."""
    pose = np.asarray(o.pose, float)
    return fcl.CollisionObject(_obstacle_geometry(o), fcl.Transform(pose[:3, :3], pose[:3, 3]))


#: Direction of the parity rays: no symmetry of a hand-made mesh lines up with it.
_RAY = np.array([0.5773502691896258, 0.2113248654051871, 0.7886751345948129])
_RAY = _RAY / np.linalg.norm(_RAY)


def _inside_by_ray_parity(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(P, 3) points inside the closed mesh (F, 3, 3): odd number of crossings of the ray p + t u, t > 0."""
    v0, e1, e2 = triangles[:, 0], triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    pvec = np.cross(_RAY, e2)  # Moller-Trumbore
    det = np.einsum("fi,fi->f", e1, pvec)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    out = np.zeros(len(points), dtype=bool)
    for n, p in enumerate(points):
        tvec = p - v0
        u = np.einsum("fi,fi->f", tvec, pvec) * inv
        qvec = np.cross(tvec, e1)
        v = (qvec @ _RAY) * inv
        t = np.einsum("fi,fi->f", qvec, e2) * inv
        out[n] = int(np.count_nonzero(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0))) % 2 == 1
    return out


def _capsule_frames(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (..., 3, 3) taking z onto b - a, and the midpoints (..., 3): FCL capsules are centred on z."""
    axis = b - a
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    z = np.where(n > 1e-12, axis / np.maximum(n, 1e-300), [0.0, 0.0, 1.0])
    helper = np.where(np.abs(z[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=-1), 0.5 * (a + b)


class FCLCollisionChecker:
    """The same tests as :class:`~bayeskino.robot.collision.CollisionChecker`, through python-fcl.

    Args:
        spec_or_robot: a :class:`RobotSpec` or a :class:`~bayeskino.robot.Robot`.
        scene: obstacles (spheres, boxes, meshes) and table.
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
        """Build the FCL objects (see the class docstring)."""
        self.spec = spec = resolve_spec(spec_or_robot)
        if not (np.isfinite(margin) and margin >= 0):
            raise ValidationError(f"margin must be a finite distance >= 0 m, got {margin}.")
        self.margin = float(margin)
        a, b = spec.capsule_a, spec.capsule_b
        lengths = np.linalg.norm(b - a, axis=1)
        r = spec.capsule_radius
        self._caps = [fcl.CollisionObject(fcl.Capsule(r[c] + margin, lengths[c])) for c in range(len(r))]
        self._self_caps = [fcl.CollisionObject(fcl.Capsule(r[c] + margin / 2, lengths[c])) for c in range(len(r))]
        base = spec.capsule_link == 0
        self._arm_ids = np.flatnonzero(~base)
        self._base_ids = np.flatnonzero(base)
        self._world = fcl.DynamicAABBTreeCollisionManager()  # everything except the table
        self._table = fcl.DynamicAABBTreeCollisionManager()
        self._obstacles = [obstacle_object(o) for o in scene.obstacles]
        self._world.registerObjects(self._obstacles)
        # Closed meshes as world-frame triangles, for the inside test; (obstacle index, triangles).
        self._solids = [
            (k, o.world_vertices[o.faces])
            for k, o in enumerate(scene.obstacles)
            if o.kind == "mesh" and is_closed_mesh(o.faces)
        ]
        self._world.setup()
        self._table_obj = None
        if scene.table is not None:
            self._table_obj = obstacle_object(scene.table)
            self._table.registerObjects([self._table_obj])
            self._table.setup()
        self._arm = fcl.DynamicAABBTreeCollisionManager()
        self._arm.registerObjects([self._caps[c] for c in self._arm_ids])
        self._arm.setup()
        self._all = fcl.DynamicAABBTreeCollisionManager()
        self._all.registerObjects(self._caps)
        self._all.setup()
        pairs = default_self_pairs(spec) if self_pairs is None else np.asarray(self_pairs, dtype=np.int64)
        self.self_pairs = pairs.reshape(-1, 2) if self_collision else np.zeros((0, 2), dtype=np.int64)

    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capsule rotations (B, C, 3, 3), centres (B, C, 3) and start points (B, C, 3)."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.spec.num_joints:
            raise ValidationError(f"q must have shape (B, {self.spec.num_joints}), got {q.shape}.")
        a, b = capsules_in_world(self.spec, npkin.fk(self.spec, q))
        return (*_capsule_frames(a, b), a)

    def _place(self, rot: np.ndarray, center: np.ndarray) -> None:
        for c in range(len(self._caps)):
            tf = fcl.Transform(rot[c], center[c])
            self._caps[c].setTransform(tf)
            self._self_caps[c].setTransform(tf)
        self._arm.update()
        self._all.update()

    def in_collision(self, q: np.ndarray) -> np.ndarray:
        """Whether each configuration (B, J) rad is in collision: (B,) bool."""
        rot, center, ends = self._frames(q)
        out = np.zeros(len(rot), dtype=bool)
        req = fcl.CollisionRequest()
        for n in range(len(rot)):
            self._place(rot[n], center[n])
            data = fcl.CollisionData(request=req)
            self._all.collide(self._world, data, fcl.defaultCollisionCallback)
            hit = data.result.is_collision
            for _, tris in self._solids if not hit else ():
                if np.any(_inside_by_ray_parity(ends[n], tris)):
                    hit = True
                    break
            if not hit and self._table_obj is not None:
                data = fcl.CollisionData(request=req)
                self._arm.collide(self._table, data, fcl.defaultCollisionCallback)
                hit = data.result.is_collision
            if not hit:
                for i, j in self.self_pairs:
                    res = fcl.CollisionResult()
                    if fcl.collide(self._self_caps[i], self._self_caps[j], req, res):
                        hit = True
                        break
            out[n] = hit
        return out

    def clearance(self, q: np.ndarray) -> np.ndarray:
        """Distance of the closest capsule-obstacle pair for each configuration (B, J) rad: (B,) m.

        FCL's signed distance is used, so penetration gives a negative value (its depth is only
        approximate for meshes). A capsule inside a closed mesh gives ``-(s + r) - r``, ``s + r``
        being FCL's (positive) distance to the surface, the convention of
        :meth:`~bayeskino.robot.collision.CollisionChecker.pair_distances`. Self pairs are not included.
        """
        rot, center, ends = self._frames(q)
        solid = {k for k, _ in self._solids}
        tris = dict(self._solids)
        out = np.full(len(rot), np.inf)
        req = fcl.DistanceRequest(enable_signed_distance=True)
        targets = [(o, np.arange(len(self._caps))) for o in self._obstacles]
        if self._table_obj is not None:
            targets.append((self._table_obj, self._arm_ids))
        for n in range(len(rot)):
            self._place(rot[n], center[n])
            best = np.inf
            for k, (obj, ids) in enumerate(targets):
                inside = _inside_by_ray_parity(ends[n], tris[k]) if k in solid else np.zeros(len(self._caps), bool)
                for c in ids:
                    res = fcl.DistanceResult()
                    # The capsules carry the margin; add it back for the raw distance.
                    d = fcl.distance(self._caps[c], obj, req, res) + self.margin
                    if inside[c] and d > 0:
                        d = -(d + self.spec.capsule_radius[c]) - self.spec.capsule_radius[c]
                    best = min(best, d)
            out[n] = best
        return out
