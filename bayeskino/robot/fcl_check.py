"""Collision checking through python-fcl primitives: the oracle for the analytic checker, and meshes.

The arm's capsules become ``fcl.Capsule`` objects, spheres and boxes ``fcl.Sphere`` and
``fcl.Box``, meshes ``fcl.BVHModel``. FCL works one configuration at a time, so this is the
slow path; :class:`~bayeskino.robot.collision.CollisionChecker` is the fast one and is tested
to agree with it. A safety margin is applied exactly by inflating the capsules (by the margin
against obstacles, by half of it in the self pairs).
"""

from __future__ import annotations

import fcl
import numpy as np

from bayeskino import kinematics as npkin
from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.errors import ValidationError
from bayeskino.robot.collision import capsules_in_world, default_self_pairs, resolve_spec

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
        self._obstacles = [fcl.CollisionObject(_obstacle_geometry(o), fcl.Transform(o.pose[:3, :3], o.pose[:3, 3]))
                           for o in scene.obstacles]  # fmt: skip
        self._world.registerObjects(self._obstacles)
        self._world.setup()
        self._table_obj = None
        if scene.table is not None:
            t = scene.table
            self._table_obj = fcl.CollisionObject(_obstacle_geometry(t), fcl.Transform(t.pose[:3, :3], t.pose[:3, 3]))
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

    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.spec.num_joints:
            raise ValidationError(f"q must have shape (B, {self.spec.num_joints}), got {q.shape}.")
        return _capsule_frames(*capsules_in_world(self.spec, npkin.fk(self.spec, q)))

    def _place(self, rot: np.ndarray, center: np.ndarray) -> None:
        for c in range(len(self._caps)):
            tf = fcl.Transform(rot[c], center[c])
            self._caps[c].setTransform(tf)
            self._self_caps[c].setTransform(tf)
        self._arm.update()
        self._all.update()

    def in_collision(self, q: np.ndarray) -> np.ndarray:
        """Whether each configuration (B, J) rad is in collision: (B,) bool."""
        rot, center = self._frames(q)
        out = np.zeros(len(rot), dtype=bool)
        req = fcl.CollisionRequest()
        for n in range(len(rot)):
            self._place(rot[n], center[n])
            data = fcl.CollisionData(request=req)
            self._all.collide(self._world, data, fcl.defaultCollisionCallback)
            hit = data.result.is_collision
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
        approximate for meshes). Self pairs are not included.
        """
        rot, center = self._frames(q)
        out = np.full(len(rot), np.inf)
        req = fcl.DistanceRequest(enable_signed_distance=True)
        targets = [(o, np.arange(len(self._caps))) for o in self._obstacles]
        if self._table_obj is not None:
            targets.append((self._table_obj, self._arm_ids))
        for n in range(len(rot)):
            self._place(rot[n], center[n])
            best = np.inf
            for obj, ids in targets:
                for c in ids:
                    res = fcl.DistanceResult()
                    # The capsules carry the margin; add it back for the raw distance.
                    best = min(best, fcl.distance(self._caps[c], obj, req, res) + self.margin)
            out[n] = best
        return out
