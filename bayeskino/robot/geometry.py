"""Exact, vectorised distance kernels between segments, points and boxes (numpy only).

Capsule distances are these minus the radii. All functions broadcast over leading batch
dimensions and use no iteration: the segment-box distance evaluates the box's signed distance
function at every breakpoint of its restriction to the segment (the restriction is convex, so
its minimum is at one of them; see :func:`segment_box_sdf`). The ``*_cf`` kernels take
component-first arrays (3, ...): the collision checker's batched layout, in which every
arithmetic step runs on contiguous rows.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "box_sdf",
    "point_segment_distance",
    "point_segment_distance2",
    "point_segment_distance2_cf",
    "point_triangle_distance2_cf",
    "segment_box_sdf",
    "segment_hits_box",
    "segment_segment_distance",
    "segment_segment_distance2_cf",
    "segment_triangle_distance",
    "segment_triangle_distance2_cf",
    "winding_number",
]

_EPS = 1e-12


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Dot product over the last axis (3); faster than ``np.sum`` on tiny axes."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def _dot0(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Dot product over the first axis (3) of component-first arrays."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _norm(u: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(u, u))


def _first(x: np.ndarray) -> np.ndarray:
    """(..., 3) -> (3, ...) view."""
    return np.moveaxis(np.asarray(x, dtype=float), -1, 0)


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points to segments.

    Args:
        p: (..., 3) points, m.
        a: (..., 3) segment starts, m.
        b: (..., 3) segment ends, m.

    Returns:
        (...,) distances, m.
    """
    return np.sqrt(point_segment_distance2(p, a, b))


def point_segment_distance2(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared distance from points to segments, (..., 3) each -> (...,) m^2."""
    return point_segment_distance2_cf(_first(p), _first(a), _first(b))


def point_segment_distance2_cf(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`point_segment_distance2` on component-first arrays: (3, ...) each -> (...,) m^2."""
    d = b - a
    pa = p - a
    t = np.clip(_dot0(pa, d) / np.maximum(_dot0(d, d), _EPS), 0.0, 1.0)
    e = pa - t * d
    return _dot0(e, e)


def segment_segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Distance between segments a0-a1 and b0-b1 (closest points, Ericson 5.1.9).

    Args:
        a0: (..., 3) first segment start, m.
        a1: (..., 3) first segment end, m.
        b0: (..., 3) second segment start, m.
        b1: (..., 3) second segment end, m.

    Returns:
        (...,) distances, m.
    """
    return np.sqrt(segment_segment_distance2_cf(_first(a0), _first(a1), _first(b0), _first(b1)))


def segment_segment_distance2_cf(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Squared :func:`segment_segment_distance` on component-first arrays: (3, ...) each -> (...,) m^2."""
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a, e, f, c, bb = _dot0(d1, d1), _dot0(d2, d2), _dot0(d2, r), _dot0(d1, r), _dot0(d1, d2)
    denom = a * e - bb * bb
    a_ok, e_ok = a > _EPS, e > _EPS
    a_safe = np.where(a_ok, a, 1.0)
    # s on the first segment for the closest points of the infinite lines (0 when parallel).
    s = np.where(denom > _EPS * np.maximum(a * e, _EPS), (bb * f - c * e) / np.where(denom > 0, denom, 1.0), 0.0)
    s = np.where(a_ok, np.clip(s, 0.0, 1.0), 0.0)
    t = np.where(e_ok, (bb * s + f) / np.where(e_ok, e, 1.0), 0.0)
    # Clamp t to [0, 1] and recompute s for the clamped t.
    t_lo, t_hi = t < 0.0, t > 1.0
    t = np.clip(t, 0.0, 1.0)
    s = np.where(t_lo, np.clip(-c / a_safe, 0.0, 1.0), s)
    s = np.where(t_hi, np.clip((bb - c) / a_safe, 0.0, 1.0), s)
    s = np.where(a_ok, s, 0.0)
    w = r + s * d1 - t * d2
    return _dot0(w, w)


def box_sdf(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance from points to an origin-centred axis-aligned box (negative inside).

    Args:
        p: (..., 3) points in the box frame, m.
        half: (..., 3) half edge lengths, m.

    Returns:
        (...,) signed distances, m.
    """
    q = np.abs(p) - half
    outside = _norm(np.maximum(q, 0.0))
    inside = np.minimum(np.maximum(np.maximum(q[..., 0], q[..., 1]), q[..., 2]), 0.0)
    return outside + inside


def segment_hits_box(p0: np.ndarray, p1: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Whether segments meet origin-centred axis-aligned boxes (slab test, boundary included).

    Args:
        p0: (N, 3) segment starts in the box frame, m.
        p1: (N, 3) segment ends in the box frame, m.
        half: (N, 3) or (3,) half edge lengths, m.

    Returns:
        (N,) bool.
    """
    d = p1 - p0
    flat = np.abs(d) <= _EPS
    inv = 1.0 / np.where(flat, 1.0, d)
    t1, t2 = (-half - p0) * inv, (half - p0) * inv
    # A segment parallel to a slab is inside it for every t or for none.
    inside = np.abs(p0) <= half
    lo = np.where(flat, np.where(inside, 0.0, np.inf), np.minimum(t1, t2))
    hi = np.where(flat, np.where(inside, 1.0, -np.inf), np.maximum(t1, t2))
    enter = np.maximum(lo.max(axis=1), 0.0)
    leave = np.minimum(hi.min(axis=1), 1.0)
    return enter <= leave


def segment_box_sdf(p0: np.ndarray, p1: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Minimum over a segment of the signed distance to an axis-aligned box, exactly.

    The box SDF is convex, so along the segment it is a convex function of the segment
    parameter t. Outside the box it is the root of a quadratic on each interval between the
    face-plane crossings; inside it is ``max_i |p_i| - h_i``, piecewise linear with kinks where
    a coordinate crosses 0 or two terms are equal. The minimum is at an end point, at one of
    these kinks, or at a quadratic piece's minimiser; every candidate is evaluated.

    Args:
        p0: (N, 3) segment starts in the box frame, m.
        p1: (N, 3) segment ends in the box frame, m.
        half: (N, 3) or (3,) half edge lengths, m.

    Returns:
        (N,) signed distances (negative when the segment enters the box), m.
    """
    n = p0.shape[0]
    half = np.broadcast_to(half, (n, 3))
    # Fast exact case: both ends in the prism over one face (|p_j| <= h_j for the other two axes,
    # s p_i >= h_i): that prism is convex, so the whole segment lies in it, where the SDF is the
    # linear s p_i - h_i; its minimum is at an end. The arm over the table is this case.
    inner = (np.abs(p0) <= half) & (np.abs(p1) <= half)  # (N, 3) per axis
    out = np.full(n, np.nan)
    for i in range(3):
        others = inner[:, [j for j in range(3) if j != i]].all(axis=1)
        for sign in (1.0, -1.0):
            face = others & (sign * p0[:, i] >= half[:, i]) & (sign * p1[:, i] >= half[:, i])
            out = np.where(face, np.minimum(sign * p0[:, i], sign * p1[:, i]) - half[:, i], out)
    rest = np.isnan(out)
    if not rest.any():
        return out
    if not rest.all():
        out[rest] = _segment_box_sdf_general(p0[rest], p1[rest], half[rest])
        return out
    return _segment_box_sdf_general(p0, p1, half)


def _segment_box_sdf_general(p0: np.ndarray, p1: np.ndarray, half: np.ndarray) -> np.ndarray:
    """:func:`segment_box_sdf` by its candidate parameters (every case), ``half`` (N, 3)."""
    n = p0.shape[0]
    d = p1 - p0
    ok = np.abs(d) > _EPS
    dsafe = np.where(ok, d, 1.0)
    # Face-plane crossings p_i(t) = +-h_i (6) and zero crossings p_i(t) = 0 (3).
    t_face = np.concatenate([(half - p0) / dsafe, (-half - p0) / dsafe], axis=1)
    t_face = np.where(np.concatenate([ok, ok], axis=1), t_face, 0.0)
    t_zero = np.where(ok, -p0 / dsafe, 0.0)
    # Kinks of max_i(|p_i| - h_i): s_i p_i - h_i = s_j p_j - h_j for the 3 pairs x 4 signs.
    t_pair = []
    for i, j in ((0, 1), (0, 2), (1, 2)):
        for si in (1.0, -1.0):
            for sj in (1.0, -1.0):
                den = si * d[:, i] - sj * d[:, j]
                num = half[:, i] - half[:, j] - si * p0[:, i] + sj * p0[:, j]
                good = np.abs(den) > _EPS
                t_pair.append(np.where(good, num / np.where(good, den, 1.0), 0.0))
    # Minimisers of the squared outside distance on each interval between face crossings.
    bps = np.sort(np.clip(np.concatenate([np.zeros((n, 1)), np.ones((n, 1)), t_face], axis=1), 0.0, 1.0), axis=1)
    lo, hi = bps[:, :-1], bps[:, 1:]
    mid = 0.5 * (lo + hi)
    pm = p0[:, None, :] + mid[..., None] * d[:, None, :]  # (N, 7, 3)
    sgn = np.sign(pm)
    active = np.abs(pm) > half[:, None, :]
    num = np.sum(np.where(active, d[:, None, :] * (p0[:, None, :] - sgn * half[:, None, :]), 0.0), axis=2)
    den = np.sum(np.where(active, d[:, None, :] ** 2, 0.0), axis=2)
    t_quad = np.clip(np.where(den > _EPS, -num / np.where(den > _EPS, den, 1.0), lo), lo, hi)
    t_all = np.clip(
        np.concatenate([np.zeros((n, 1)), np.ones((n, 1)), t_face, t_zero, np.stack(t_pair, axis=1), t_quad], axis=1),
        0.0,
        1.0,
    )
    pts = p0[:, None, :] + t_all[..., None] * d[:, None, :]
    return np.min(box_sdf(pts, half[:, None, :]), axis=1)


def _cross0(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross product of component-first arrays (3, ...)."""
    return np.stack([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]])


def point_triangle_distance2_cf(p: np.ndarray, v0: np.ndarray, v1: np.ndarray, v2: np.ndarray) -> np.ndarray:
    """Squared distance from points to triangles, component-first: (3, ...) each -> (...,) m^2.

    The closest point is the projection onto the triangle's plane when that lies inside the
    triangle (all three edge tests non-negative), else on one of the three edges. Degenerate
    (zero-area) triangles are their edges.
    """
    e0, e1, e2 = v1 - v0, v2 - v1, v0 - v2
    n = _cross0(e0, -e2)
    nn = _dot0(n, n)
    inside = (
        (_dot0(_cross0(e0, p - v0), n) >= 0)
        & (_dot0(_cross0(e1, p - v1), n) >= 0)
        & (_dot0(_cross0(e2, p - v2), n) >= 0)
        & (nn > _EPS * _EPS)
    )
    plane = _dot0(n, p - v0) ** 2 / np.where(nn > 0, nn, 1.0)
    edges = np.minimum(
        np.minimum(point_segment_distance2_cf(p, v0, v1), point_segment_distance2_cf(p, v1, v2)),
        point_segment_distance2_cf(p, v2, v0),
    )
    return np.where(inside, plane, edges)


def segment_triangle_distance2_cf(
    a: np.ndarray, b: np.ndarray, v0: np.ndarray, v1: np.ndarray, v2: np.ndarray
) -> np.ndarray:
    """Squared distance between segments a-b and triangles v0 v1 v2, component-first: (3, ...) each -> (...,) m^2.

    Two disjoint convex sets, a segment and a triangle, have a closest pair in which a segment
    end point meets the triangle or the segment meets a triangle edge (Ericson, *Real-Time
    Collision Detection*, 5.1.10): the minimum of those five distances, and 0 where the segment
    crosses the triangle (a segment lying in the triangle's plane meets an edge or has an end
    point inside, so the five distances already give 0 there).
    """
    d2 = np.minimum(point_triangle_distance2_cf(a, v0, v1, v2), point_triangle_distance2_cf(b, v0, v1, v2))
    for p, q in ((v0, v1), (v1, v2), (v2, v0)):
        d2 = np.minimum(d2, segment_segment_distance2_cf(a, b, p, q))
    n = _cross0(v1 - v0, v2 - v0)
    sa, sb = _dot0(n, a - v0), _dot0(n, b - v0)
    opposite = (sa * sb <= 0) & (sa != sb)
    t = np.where(opposite, sa / np.where(opposite, sa - sb, 1.0), 0.0)
    x = a + t * (b - a)
    crosses = (
        opposite
        & (_dot0(_cross0(v1 - v0, x - v0), n) >= 0)
        & (_dot0(_cross0(v2 - v1, x - v1), n) >= 0)
        & (_dot0(_cross0(v0 - v2, x - v2), n) >= 0)
    )
    return np.where(crosses, 0.0, d2)


def segment_triangle_distance(a: np.ndarray, b: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Distance between segments and triangles (see :func:`segment_triangle_distance2_cf`).

    Args:
        a: (..., 3) segment starts, m.
        b: (..., 3) segment ends, m.
        triangles: (..., 3, 3) triangle corners (corner, xyz), m.

    Returns:
        (...,) distances, m.
    """
    tri = np.moveaxis(np.asarray(triangles, dtype=float), -1, 0)  # (3 xyz, ..., 3 corners)
    return np.sqrt(segment_triangle_distance2_cf(_first(a), _first(b), tri[..., 0], tri[..., 1], tri[..., 2]))


def winding_number(points: np.ndarray, triangles: np.ndarray, *, chunk: int = 1 << 21) -> np.ndarray:
    """Generalised winding number of a triangle mesh at points (Jacobson et al. 2013).

    The sum of the signed solid angles of the triangles seen from each point (Van Oosterom and
    Strackee's formula), over 4 pi: 1 inside a closed, outward-oriented mesh, 0 outside, with
    no degenerate cases away from the surface itself. Nested or overlapping closed parts add up.

    Args:
        points: (P, 3) query points, m.
        triangles: (F, 3, 3) triangle corners, counter-clockwise seen from outside, m.
        chunk: largest number of point-triangle pairs evaluated at once (memory bound).

    Returns:
        (P,) winding numbers (inside: > 0.5 for a closed mesh).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    tri = np.asarray(triangles, dtype=float).reshape(-1, 3, 3)
    out = np.zeros(len(points))
    if not len(tri):
        return out
    step = max(1, chunk // len(tri))
    for s in range(0, len(points), step):
        p = points[s : s + step, None, :]  # (P', 1, 3)
        x, y, z = tri[None, :, 0] - p, tri[None, :, 1] - p, tri[None, :, 2] - p  # (P', F, 3)
        lx, ly, lz = _norm(x), _norm(y), _norm(z)
        det = _dot(x, np.cross(y, z))
        den = lx * ly * lz + _dot(x, y) * lz + _dot(x, z) * ly + _dot(y, z) * lx
        out[s : s + step] = np.arctan2(det, den).sum(axis=1) / (2 * np.pi)
    return out
