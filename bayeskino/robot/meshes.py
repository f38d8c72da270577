"""Triangle-mesh obstacles for the analytic checker: exact capsule-mesh distances in numpy.

A mesh obstacle (:class:`~bayeskino.containers.Obstacle` of kind ``"mesh"``) is the solid its
triangles bound when the mesh is closed (every edge shared by exactly two faces, consistently
oriented), and the surface alone when it is open. A capsule (segment ``a``-``b``, radius ``r``)
meets the solid when its segment comes closer than ``r`` to a triangle, or when the segment
lies inside the solid (then it touches no triangle, and one end point decides: a generalised
winding number, :func:`~bayeskino.robot.geometry.winding_number`). Both are exact up to
floating-point rounding; nothing is sampled and no convex decomposition is needed.

The segment-triangle distances run only on the triangles that can hold the minimum: with
``e`` the distance from a triangle's centroid to the segment and ``rho`` the triangle's radius
about its centroid, the segment-triangle distance lies in ``[e - rho, e]``, so a triangle whose
lower bound exceeds the smallest upper bound is skipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeskino.containers.robot import Obstacle, is_closed_mesh
from bayeskino.robot.geometry import point_segment_distance2_cf, segment_triangle_distance2_cf, winding_number

__all__ = ["TriangleMesh", "capsule_mesh_clearance", "is_closed_mesh", "points_inside", "segment_mesh_distance"]

#: Largest number of segment-triangle pairs evaluated at once (memory bound, ~100 MB).
_CHUNK = 1 << 20
#: Triangles per segment evaluated first, to tighten the upper bound that prunes the rest.
_FIRST = 4


@dataclass(frozen=True, eq=False)
class TriangleMesh:
    """A mesh obstacle's triangles in the world frame, prepared for :func:`segment_mesh_distance`.

    Attributes:
        triangles: (F, 3, 3) corners (triangle, corner, xyz), m.
        corners_cf: (3, 3, F) the same, component-first (xyz, corner, triangle).
        centroid: (F, 3) triangle centroids, m.
        radius: (F,) distance from each centroid to its farthest corner, m.
        lower, upper: (3,) axis-aligned bounds of the mesh, m.
        closed: the mesh bounds a solid (:func:`is_closed_mesh`): points inside count as collisions.
        name: the obstacle's name.
    """

    triangles: np.ndarray
    corners_cf: np.ndarray
    centroid: np.ndarray
    radius: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    closed: bool
    name: str = ""

    @staticmethod
    def from_obstacle(obstacle: Obstacle) -> TriangleMesh:
        """The world-frame triangles of a mesh obstacle (its vertices mapped through its pose)."""
        if obstacle.kind != "mesh" or obstacle.vertices is None or obstacle.faces is None:
            raise ValueError(f"obstacle {obstacle.name!r} is not a mesh.")
        v = obstacle.world_vertices
        tri = v[obstacle.faces]  # (F, 3, 3)
        centroid = tri.mean(axis=1)
        radius = np.linalg.norm(tri - centroid[:, None], axis=2).max(axis=1)
        return TriangleMesh(
            triangles=tri,
            corners_cf=np.ascontiguousarray(tri.transpose(2, 1, 0)),
            centroid=centroid,
            radius=radius,
            lower=v.min(axis=0),
            upper=v.max(axis=0),
            closed=is_closed_mesh(obstacle.faces),
            name=obstacle.name,
        )


def segment_mesh_distance(
    a: np.ndarray, b: np.ndarray, mesh: TriangleMesh, *, upper: float | np.ndarray = np.inf
) -> np.ndarray:
    """Distance from segments to a mesh's surface, exact below ``upper``: ``min(d, upper)``.

    Args:
        a: (N, 3) segment starts, world frame, m.
        b: (N, 3) segment ends, m.
        mesh: the prepared mesh.
        upper: scalar or (N,) bound, m: where the distance is at least ``upper`` the result is
            ``upper`` (the collision test needs no more, and skips more triangles).

    Returns:
        (N,) unsigned distances from each segment to the nearest triangle, m.
    """
    a = np.asarray(a, dtype=float).reshape(-1, 3)
    b = np.asarray(b, dtype=float).reshape(-1, 3)
    n_seg, n_tri = len(a), len(mesh.radius)
    out = np.broadcast_to(np.asarray(upper, dtype=float), (n_seg,)).copy()
    if not n_seg or not n_tri:
        return out
    step = max(1, _CHUNK // n_tri)
    cen = mesh.centroid.T[:, None, :]  # (3, 1, F)
    for s in range(0, n_seg, step):
        sl = slice(s, s + step)
        # The distance from a triangle's centroid to the segment bounds the segment-triangle
        # distance from above; minus the triangle's radius, from below.
        pa, pb = a[sl], b[sl]
        dcs = np.sqrt(point_segment_distance2_cf(cen, pa.T[:, :, None], pb.T[:, :, None]))  # (n, F)
        lb = dcs - mesh.radius[None]
        # First the exact distances to the few triangles of smallest lower bound: a tight upper bound.
        k = min(_FIRST, n_tri)
        first = np.argpartition(lb, k - 1, axis=1)[:, :k] if k < n_tri else np.broadcast_to(np.arange(n_tri), lb.shape)
        si = np.repeat(np.arange(len(pa)), k)
        best = np.minimum(out[sl], dcs.min(axis=1))
        np.minimum.at(best, si, _exact(pa, pb, mesh, si, first.ravel()))
        # Then every other triangle whose lower bound is below it.
        cand = lb <= best[:, None]
        cand[np.arange(len(pa))[:, None], first] = False
        si, fi = np.nonzero(cand)
        np.minimum.at(best, si, _exact(pa, pb, mesh, si, fi))
        out[sl] = best
    return out


def _exact(a: np.ndarray, b: np.ndarray, mesh: TriangleMesh, si: np.ndarray, fi: np.ndarray) -> np.ndarray:
    """(K,) exact distances of segments ``a[si]``-``b[si]`` (N, 3) to the triangles ``fi`` of ``mesh``."""
    corners = mesh.corners_cf[:, :, fi]  # (3, 3, K)
    return np.sqrt(segment_triangle_distance2_cf(a[si].T, b[si].T, corners[:, 0], corners[:, 1], corners[:, 2]))


def points_inside(points: np.ndarray, mesh: TriangleMesh) -> np.ndarray:
    """Whether points lie inside a closed mesh (``|winding number| > 1/2``); all False for an open mesh.

    The absolute value makes the test independent of the faces' orientation (all inward or all
    outward).

    Args:
        points: (P, 3) world-frame points, m.
        mesh: the prepared mesh.

    Returns:
        (P,) bool.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    inside = np.zeros(len(points), dtype=bool)
    if not mesh.closed:
        return inside
    box = np.all((points >= mesh.lower) & (points <= mesh.upper), axis=1)
    if np.any(box):
        inside[box] = np.abs(winding_number(points[box], mesh.triangles)) > 0.5
    return inside


def capsule_mesh_clearance(
    a: np.ndarray, b: np.ndarray, radius: np.ndarray, meshes: list[TriangleMesh], cap: float
) -> np.ndarray:
    """Smallest signed clearance of each configuration's capsules to the meshes, capped at ``cap``.

    Args:
        a, b: (B, C, 3) capsule segment ends of B configurations (C capsules each), m.
        radius: (C,) capsule radii, m.
        meshes: the scene's mesh obstacles (closed ones count as solids: inside is negative).
        cap: clearances above this are reported as ``cap``, m.

    Returns:
        (B,) clearance, m (``inf`` when there are no meshes).
    """
    num = a.shape[0]
    out = np.full(num, np.inf)
    fa, fb = a.reshape(-1, 3), b.reshape(-1, 3)  # (B C, 3), configuration-major
    r = np.tile(radius, num)
    for mesh in meshes:
        d = segment_mesh_distance(fa, fb, mesh, upper=r + cap)
        d = np.where(points_inside(fa, mesh), -d, d) - r
        out = np.minimum(out, np.minimum(d, cap).reshape(num, -1).min(axis=1))
    return out
