"""Compiled per-configuration kernels: FK of a serial chain, capsule checks, clearance, densified motions.

These are the numpy kernels of :mod:`bayeskino.kinematics.fk`, :mod:`bayeskino.robot.geometry`,
:class:`~bayeskino.robot.collision.CollisionChecker` and :func:`~bayeskino.robot.validity.make_clearance`
written as scalar loops over one configuration at a time and compiled by numba
(:func:`bayeskino.robot._jit.njit`). They take the same decisions in the same order of floating-
point operations wherever numpy's order is known (the FK's products, the segment distances, the
box kernels); the box-frame products, which numpy hands to BLAS, may differ in the last bit.
``tests/robot/test_kernels.py`` holds them to the numpy kernels (distances within 1e-12 m,
identical verdicts). What they save is numpy's per-call overhead, which dominates the small
batches the planner checks (tens of configurations), and the work after the first invalid
configuration of a motion.

Array layouts (all float64 unless stated, C-contiguous):

* robot: ``origins`` (L - 1, 3, 4) the top rows of the joint origins then the fixed origins;
  ``kinds`` (J,) int64, +1 / -1 for an axis +z / -z, 0 for a general axis; ``rod`` (J, 2, 3, 3)
  the axis's cross-product matrix K and K² (general axes only); ``cap_link`` (C,) int64;
  ``cap_w`` (C, 2, 4) the capsules' homogeneous end points ``[a, 1]`` and ``[b, 1]`` in the
  link frame; ``q_lo``, ``q_hi`` (J,) joint limits, rad.
* frames (scratch): (L, 4, 3), per frame its rotation's three columns then its origin.
* capsules: ``a``, ``b`` (C, 3) world end points, m.

The kernels are not public API; :mod:`bayeskino.robot.compiled` wraps them.
"""

from __future__ import annotations

import math

import numpy as np

from bayeskino.robot._jit import njit

__all__ = [
    "box_sdf",
    "check_dense",
    "clearance_batch",
    "coarse_to_fine",
    "collides",
    "ee_batch",
    "fk_frames",
    "frame_points",
    "segment_box_sdf",
    "segment_hits_box",
    "segment_segment_distance2",
    "valid_batch",
]

_EPS = 1e-12


# ----------------------------------------------------------------------------------------------
# kinematics


@njit(inline=True)
def _comb(
    c0: float, c1: float, c2: float, x0: float, x1: float, x2: float,
    y0: float, y1: float, y2: float, z0: float, z1: float, z2: float,
) -> tuple[float, float, float]:  # fmt: skip
    """c0 X + c1 Y + c2 Z, per component, summed in numpy's order."""
    return (c0 * x0 + c1 * y0) + c2 * z0, (c0 * x1 + c1 * y1) + c2 * z1, (c0 * x2 + c1 * y2) + c2 * z2


@njit(inline=True)
def fk_frames(q: np.ndarray, origins: np.ndarray, kinds: np.ndarray, rod: np.ndarray, frames: np.ndarray) -> None:
    """Every frame of a serial chain for one configuration, in place (:func:`bayeskino.kinematics.fk_columns`).

    Args:
        q: (J,) joint angles, rad.
        origins: (L - 1, 3, 4) joint origins, then the fixed origins (top three rows).
        kinds: (J,) int64 axis kinds (+1: +z, -1: -z, 0: general).
        rod: (J, 2, 3, 3) K and K² of each general axis.
        frames: (L, 4, 3) output: rotation columns then origin per frame, m.
    """
    nj = q.shape[0]
    # the current frame in registers: rotation columns X, Y, Z and origin P
    x0, x1, x2, y0, y1, y2, z0, z1, z2 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    p0, p1, p2 = 0.0, 0.0, 0.0
    _store(frames, 0, x0, x1, x2, y0, y1, y2, z0, z1, z2, p0, p1, p2)
    for li in range(1, frames.shape[0]):
        o = origins[li - 1]
        # The origin's rotation and offset as combinations of the parent's columns. numpy skips
        # the zero coefficients (URDF rotations are mostly signed permutations); a zero term adds
        # an exact zero, so the dense sum gives the same values.
        a00, a01, a02, a03 = o[0, 0], o[0, 1], o[0, 2], o[0, 3]
        a10, a11, a12, a13 = o[1, 0], o[1, 1], o[1, 2], o[1, 3]
        a20, a21, a22, a23 = o[2, 0], o[2, 1], o[2, 2], o[2, 3]
        nx0, nx1, nx2 = _comb(a00, a10, a20, x0, x1, x2, y0, y1, y2, z0, z1, z2)
        ny0, ny1, ny2 = _comb(a01, a11, a21, x0, x1, x2, y0, y1, y2, z0, z1, z2)
        nz0, nz1, nz2 = _comb(a02, a12, a22, x0, x1, x2, y0, y1, y2, z0, z1, z2)
        d0, d1, d2 = _comb(a03, a13, a23, x0, x1, x2, y0, y1, y2, z0, z1, z2)
        p0, p1, p2 = p0 + d0, p1 + d1, p2 + d2
        x0, x1, x2, y0, y1, y2, z0, z1, z2 = nx0, nx1, nx2, ny0, ny1, ny2, nz0, nz1, nz2
        j = li - 1
        if j < nj:
            c, s = math.cos(q[j]), math.sin(q[j])
            if kinds[j] != 0:
                # right-multiplying by Rz(q) mixes only the first two columns
                sj = kinds[j] * s
                x0, x1, x2, y0, y1, y2 = (
                    x0 * c + y0 * sj,
                    x1 * c + y1 * sj,
                    x2 * c + y2 * sj,
                    y0 * c - x0 * sj,
                    y1 * c - x1 * sj,
                    y2 * c - x2 * sj,
                )
            else:
                r = np.empty((3, 3))
                for m in range(3):
                    for k in range(3):
                        r[m, k] = ((1.0 if m == k else 0.0) + s * rod[j, 0, m, k]) + (1.0 - c) * rod[j, 1, m, k]
                x0, x1, x2, y0, y1, y2, z0, z1, z2 = (
                    (r[0, 0] * x0 + r[1, 0] * y0) + r[2, 0] * z0,
                    (r[0, 0] * x1 + r[1, 0] * y1) + r[2, 0] * z1,
                    (r[0, 0] * x2 + r[1, 0] * y2) + r[2, 0] * z2,
                    (r[0, 1] * x0 + r[1, 1] * y0) + r[2, 1] * z0,
                    (r[0, 1] * x1 + r[1, 1] * y1) + r[2, 1] * z1,
                    (r[0, 1] * x2 + r[1, 1] * y2) + r[2, 1] * z2,
                    (r[0, 2] * x0 + r[1, 2] * y0) + r[2, 2] * z0,
                    (r[0, 2] * x1 + r[1, 2] * y1) + r[2, 2] * z1,
                    (r[0, 2] * x2 + r[1, 2] * y2) + r[2, 2] * z2,
                )
        _store(frames, li, x0, x1, x2, y0, y1, y2, z0, z1, z2, p0, p1, p2)


@njit(inline=True)
def _store(
    frames: np.ndarray,
    li: int,
    x0: float,
    x1: float,
    x2: float,
    y0: float,
    y1: float,
    y2: float,
    z0: float,
    z1: float,
    z2: float,
    p0: float,
    p1: float,
    p2: float,
) -> None:
    frames[li, 0, 0], frames[li, 0, 1], frames[li, 0, 2] = x0, x1, x2
    frames[li, 1, 0], frames[li, 1, 1], frames[li, 1, 2] = y0, y1, y2
    frames[li, 2, 0], frames[li, 2, 1], frames[li, 2, 2] = z0, z1, z2
    frames[li, 3, 0], frames[li, 3, 1], frames[li, 3, 2] = p0, p1, p2


@njit(inline=True)
def frame_points(frames: np.ndarray, cap_link: np.ndarray, cap_w: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
    """Capsule end points in the world frame from the frames of :func:`fk_frames`, in place.

    Args:
        frames: (L, 4, 3) frames.
        cap_link: (C,) int64 link of each capsule.
        cap_w: (C, 2, 4) homogeneous end points in the link frame.
        a: (C, 3) output starts, m.
        b: (C, 3) output ends, m.
    """
    for ci in range(cap_link.shape[0]):
        li = cap_link[ci]
        for x in range(3):
            f0, f1, f2, f3 = frames[li, 0, x], frames[li, 1, x], frames[li, 2, x], frames[li, 3, x]
            a[ci, x] = ((cap_w[ci, 0, 0] * f0 + cap_w[ci, 0, 1] * f1) + cap_w[ci, 0, 2] * f2) + cap_w[ci, 0, 3] * f3
            b[ci, x] = ((cap_w[ci, 1, 0] * f0 + cap_w[ci, 1, 1] * f1) + cap_w[ci, 1, 2] * f2) + cap_w[ci, 1, 3] * f3


# ----------------------------------------------------------------------------------------------
# geometry (one pair at a time; see bayeskino.robot.geometry for the maths)


@njit(inline=True)
def _dot3(u0: float, u1: float, u2: float, v0: float, v1: float, v2: float) -> float:
    return (u0 * v0 + u1 * v1) + u2 * v2


@njit(inline=True)
def _clip01(x: float) -> float:
    return min(max(x, 0.0), 1.0)


@njit(inline=True)
def point_segment_distance2(p: np.ndarray, pi: int, a: np.ndarray, b: np.ndarray, ci: int) -> float:
    """Squared distance from the point p[pi] to the segment a[ci]-b[ci] ((N, 3) arrays), m²."""
    d0, d1, d2 = b[ci, 0] - a[ci, 0], b[ci, 1] - a[ci, 1], b[ci, 2] - a[ci, 2]
    p0, p1, p2 = p[pi, 0] - a[ci, 0], p[pi, 1] - a[ci, 1], p[pi, 2] - a[ci, 2]
    t = _clip01(_dot3(p0, p1, p2, d0, d1, d2) / max(_dot3(d0, d1, d2, d0, d1, d2), _EPS))
    e0, e1, e2 = p0 - t * d0, p1 - t * d1, p2 - t * d2
    return _dot3(e0, e1, e2, e0, e1, e2)


@njit(inline=True)
def segment_segment_distance2(a: np.ndarray, b: np.ndarray, i: int, j: int) -> float:
    """Squared distance between the segments a[i]-b[i] and a[j]-b[j] ((N, 3) arrays), m² (Ericson 5.1.9)."""
    d10, d11, d12 = b[i, 0] - a[i, 0], b[i, 1] - a[i, 1], b[i, 2] - a[i, 2]
    d20, d21, d22 = b[j, 0] - a[j, 0], b[j, 1] - a[j, 1], b[j, 2] - a[j, 2]
    r0, r1, r2 = a[i, 0] - a[j, 0], a[i, 1] - a[j, 1], a[i, 2] - a[j, 2]
    a = _dot3(d10, d11, d12, d10, d11, d12)
    e = _dot3(d20, d21, d22, d20, d21, d22)
    f = _dot3(d20, d21, d22, r0, r1, r2)
    c = _dot3(d10, d11, d12, r0, r1, r2)
    bb = _dot3(d10, d11, d12, d20, d21, d22)
    denom = a * e - bb * bb
    a_ok, e_ok = a > _EPS, e > _EPS
    a_safe = a if a_ok else 1.0
    s = (bb * f - c * e) / (denom if denom > 0 else 1.0) if denom > _EPS * max(a * e, _EPS) else 0.0
    s = _clip01(s) if a_ok else 0.0
    t = (bb * s + f) / e if e_ok else 0.0
    if t < 0.0:
        t = 0.0
        s = _clip01(-c / a_safe)
    elif t > 1.0:
        t = 1.0
        s = _clip01((bb - c) / a_safe)
    if not a_ok:
        s = 0.0
    w0, w1, w2 = (r0 + s * d10) - t * d20, (r1 + s * d11) - t * d21, (r2 + s * d12) - t * d22
    return _dot3(w0, w1, w2, w0, w1, w2)


@njit(inline=True)
def box_sdf(p0: float, p1: float, p2: float, h: np.ndarray) -> float:
    """Signed distance from a point (box frame) to an origin-centred box of half extents ``h`` (3,), m."""
    q0, q1, q2 = abs(p0) - h[0], abs(p1) - h[1], abs(p2) - h[2]
    o0, o1, o2 = max(q0, 0.0), max(q1, 0.0), max(q2, 0.0)
    return math.sqrt(_dot3(o0, o1, o2, o0, o1, o2)) + min(max(max(q0, q1), q2), 0.0)


@njit
def segment_hits_box(p0: np.ndarray, p1: np.ndarray, h: np.ndarray, grow: float) -> bool:
    """Whether the segment p0-p1 (box frame) meets the box of half extents ``h + grow`` (slab test)."""
    lo_max, hi_min = -np.inf, np.inf
    for m in range(3):
        hm = h[m] + grow
        d = p1[m] - p0[m]
        if abs(d) <= _EPS:
            inside = abs(p0[m]) <= hm
            lo, hi = (0.0, 1.0) if inside else (np.inf, -np.inf)
        else:
            inv = 1.0 / d
            t1, t2 = (-hm - p0[m]) * inv, (hm - p0[m]) * inv
            lo, hi = min(t1, t2), max(t1, t2)
        lo_max, hi_min = max(lo_max, lo), min(hi_min, hi)
    enter, leave = max(lo_max, 0.0), min(hi_min, 1.0)
    return enter <= leave


@njit
def segment_box_sdf(p0: np.ndarray, p1: np.ndarray, h: np.ndarray) -> float:
    """Minimum over the segment p0-p1 (box frame, (3,) each) of the box's signed distance, m.

    :func:`bayeskino.robot.geometry.segment_box_sdf` for one segment: the face-prism fast case,
    else the box SDF at every candidate parameter (ends, face and zero crossings, kinks, the
    quadratic pieces' minimisers).
    """
    inner = np.empty(3, np.bool_)
    for m in range(3):
        inner[m] = abs(p0[m]) <= h[m] and abs(p1[m]) <= h[m]
    out = np.nan
    for i in range(3):
        others = True
        for m in range(3):
            if m != i and not inner[m]:
                others = False
        if not others:
            continue
        for sign in (1.0, -1.0):
            if sign * p0[i] >= h[i] and sign * p1[i] >= h[i]:
                out = min(sign * p0[i], sign * p1[i]) - h[i]
    if not math.isnan(out):
        return out
    d = np.empty(3)
    ok = np.empty(3, np.bool_)
    for m in range(3):
        d[m] = p1[m] - p0[m]
        ok[m] = abs(d[m]) > _EPS
    t_all = np.empty(30)  # 0, 1, 6 face crossings, 3 zero crossings, 12 kinks, 7 quadratic minimisers
    bps = np.empty(8)
    t_all[0], t_all[1] = 0.0, 1.0
    bps[0], bps[1] = 0.0, 1.0
    for m in range(3):
        ds = d[m] if ok[m] else 1.0
        tp = (h[m] - p0[m]) / ds if ok[m] else 0.0
        tn = (-h[m] - p0[m]) / ds if ok[m] else 0.0
        t_all[2 + m], t_all[5 + m] = tp, tn
        t_all[8 + m] = -p0[m] / ds if ok[m] else 0.0
        bps[2 + m], bps[5 + m] = _clip01(tp), _clip01(tn)
    n = 11
    for i, j in ((0, 1), (0, 2), (1, 2)):
        for si in (1.0, -1.0):
            for sj in (1.0, -1.0):
                den = si * d[i] - sj * d[j]
                num = ((h[i] - h[j]) - si * p0[i]) + sj * p0[j]
                t_all[n] = num / den if abs(den) > _EPS else 0.0
                n += 1
    # insertion sort of the 8 breakpoints
    for i in range(1, 8):
        v = bps[i]
        k = i - 1
        while k >= 0 and bps[k] > v:
            bps[k + 1] = bps[k]
            k -= 1
        bps[k + 1] = v
    for iv in range(7):
        lo, hi = bps[iv], bps[iv + 1]
        mid = 0.5 * (lo + hi)
        num, den = 0.0, 0.0
        for m in range(3):
            pm = p0[m] + mid * d[m]
            if abs(pm) > h[m]:
                sg = 1.0 if pm > 0 else -1.0
                num += d[m] * (p0[m] - sg * h[m])
                den += d[m] * d[m]
        tq = -num / den if den > _EPS else lo
        t_all[23 + iv] = min(max(tq, lo), hi)
    best = np.inf
    for n in range(30):
        t = _clip01(t_all[n])
        best = min(best, box_sdf(p0[0] + t * d[0], p0[1] + t * d[1], p0[2] + t * d[2], h))
    return best


# ----------------------------------------------------------------------------------------------
# the collision checker's decision for one configuration


@njit(inline=True)
def collides(
    a: np.ndarray,
    b: np.ndarray,
    sph_c: np.ndarray,
    sph_reach: np.ndarray,
    box_rot: np.ndarray,
    box_cr: np.ndarray,
    box_h: np.ndarray,
    box_axes: np.ndarray,
    box_mask: np.ndarray,
    reach_c: np.ndarray,
    pairs: np.ndarray,
    pair_reach: np.ndarray,
    half: np.ndarray,
    mid: np.ndarray,
    pa: np.ndarray,
    pb: np.ndarray,
    h: np.ndarray,
) -> bool:
    """:meth:`~bayeskino.robot.collision.CollisionChecker.in_collision` of one configuration (no meshes).

    Args:
        a: (C, 3) capsule starts, world, m.
        b: (C, 3) capsule ends, m.
        sph_c: (S, 3) sphere centres, m.
        sph_reach: (C, S) capsule radius + sphere radius + margin, m.
        box_rot: (K, 3, 3) box rotations R (world from box).
        box_cr: (K, 3) c R per box (its centre as a row vector times R), m.
        box_h: (K, 3) half extents, m.
        box_axes: (K, 3) int64 each box's axes by increasing half extent.
        box_mask: (C, K) bool, the capsule-box pairs checked.
        reach_c: (C,) capsule radius + margin, m.
        pairs: (P, 2) int64 self pairs.
        pair_reach: (P,) the two radii + margin, m.
        half: (C,) scratch.
        mid: (C, 3) scratch.
        pa: (3,) scratch.
        pb: (3,) scratch.
        h: (3,) scratch.

    The arguments after ``a, b`` up to ``pair_reach`` are the scene tuple
    (:func:`bayeskino.robot.compiled.compiled_validity` builds it); the batch kernels unpack it
    once per batch (unpacking per configuration costs reference counts).

    Returns:
        Whether anything is closer than the margin.
    """
    n_caps = a.shape[0]
    # each capsule segment's bounding sphere (mid point, half length): pairs farther apart than
    # the two spheres' radii and the reach are free without the exact distance
    for ci in range(n_caps):
        u0, u1, u2 = b[ci, 0] - a[ci, 0], b[ci, 1] - a[ci, 1], b[ci, 2] - a[ci, 2]
        half[ci] = 0.5 * math.sqrt(_dot3(u0, u1, u2, u0, u1, u2))
        for x in range(3):
            mid[ci, x] = 0.5 * (a[ci, x] + b[ci, x])
    for ci in range(n_caps):
        for si in range(sph_c.shape[0]):
            reach = sph_reach[ci, si]
            m0, m1, m2 = sph_c[si, 0] - mid[ci, 0], sph_c[si, 1] - mid[ci, 1], sph_c[si, 2] - mid[ci, 2]
            lim = half[ci] + reach
            if _dot3(m0, m1, m2, m0, m1, m2) <= lim * lim:
                if point_segment_distance2(sph_c, si, a, b, ci) < reach * reach:
                    return True
    for p in range(pairs.shape[0]):
        i, j = pairs[p, 0], pairs[p, 1]
        m0, m1, m2 = mid[i, 0] - mid[j, 0], mid[i, 1] - mid[j, 1], mid[i, 2] - mid[j, 2]
        lim = (half[i] + half[j]) + pair_reach[p]
        if _dot3(m0, m1, m2, m0, m1, m2) <= lim * lim:
            if segment_segment_distance2(a, b, i, j) < pair_reach[p] * pair_reach[p]:
                return True
    for k in range(box_h.shape[0]):
        h[0], h[1], h[2] = box_h[k, 0], box_h[k, 1], box_h[k, 2]
        for ci in range(n_caps):
            if not box_mask[ci, k]:
                continue
            rc = reach_c[ci]
            sep = False
            for t in range(3):  # the box's thinnest axis first: the likeliest to separate
                m = box_axes[k, t]
                r0, r1, r2 = box_rot[k, 0, m], box_rot[k, 1, m], box_rot[k, 2, m]
                pa[m] = ((a[ci, 0] * r0 + a[ci, 1] * r1) + a[ci, 2] * r2) - box_cr[k, m]
                pb[m] = ((b[ci, 0] * r0 + b[ci, 1] * r1) + b[ci, 2] * r2) - box_cr[k, m]
                lim = h[m] + rc
                if (pa[m] > lim and pb[m] > lim) or (pa[m] < -lim and pb[m] < -lim):
                    sep = True
                    break
            if sep:
                continue
            # an end point within reach decides; then the slab tests; the exact kernel for edges and corners
            if box_sdf(pa[0], pa[1], pa[2], h) < rc or box_sdf(pb[0], pb[1], pb[2], h) < rc:
                return True
            if segment_hits_box(pa, pb, h, 0.0):
                return True
            if segment_hits_box(pa, pb, h, rc) and segment_box_sdf(pa, pb, h) < rc:
                return True
    return False


# ----------------------------------------------------------------------------------------------
# batches


@njit(inline=True)
def _within_limits(x: np.ndarray, q_lo: np.ndarray, q_hi: np.ndarray) -> bool:
    for j in range(x.shape[0]):
        v = x[j]
        if not (math.isfinite(v) and v >= q_lo[j] and v <= q_hi[j]):
            return False
    return True


@njit
def valid_batch(
    q: np.ndarray,
    robot: tuple,
    scene: tuple,
    out_ok: np.ndarray,
    out_a: np.ndarray,
    out_b: np.ndarray,
) -> None:
    """``is_valid`` of (B, J) configurations without the mesh obstacles, in place.

    Args:
        q: (B, J) joint angles, rad.
        robot: ``(origins, kinds, rod, cap_link, cap_w, q_lo, q_hi, n_frames)`` (module docstring).
        scene: :func:`collides`'s arguments from ``sph_c`` to ``pair_reach``.
        out_ok: (B,) bool output: finite, within the limits, no sphere/box/self collision.
        out_a: (B, C, 3) output capsule starts of every configuration that passed the limits, m.
        out_b: (B, C, 3) output capsule ends, m.
    """
    origins, kinds, rod, cap_link, cap_w, q_lo, q_hi, n_frames = robot
    sph_c, sph_reach, box_rot, box_cr, box_h, box_axes, box_mask, reach_c, pairs, pair_reach = scene
    n_caps = cap_link.shape[0]
    frames = np.empty((n_frames, 4, 3))
    a, b = np.empty((n_caps, 3)), np.empty((n_caps, 3))
    half, mid, pa, pb, h = np.empty(n_caps), np.empty((n_caps, 3)), np.empty(3), np.empty(3), np.empty(3)
    for i in range(q.shape[0]):
        x = q[i]
        ok = _within_limits(x, q_lo, q_hi)
        if ok:
            fk_frames(x, origins, kinds, rod, frames)
            frame_points(frames, cap_link, cap_w, a, b)
            ok = not collides(
                a, b, sph_c, sph_reach, box_rot, box_cr, box_h, box_axes, box_mask, reach_c, pairs, pair_reach,
                half, mid, pa, pb, h,
            )  # fmt: skip
            out_a[i] = a
            out_b[i] = b
        out_ok[i] = ok


@njit
def coarse_to_fine(total: int) -> np.ndarray:
    """(total,) int64 the indices 0 .. total - 1: the last, then every 2^k-th for decreasing k, each once."""
    order = np.empty(total, np.int64)
    order[0] = total - 1
    n = 1
    stride = 1
    while 2 * stride < total:
        stride *= 2
    level = stride
    while level >= 1:
        # the multiples of level not taken at a coarser one (all of them at the first), the last excluded
        i, inc = (0, level) if level == stride else (level, 2 * level)
        while i < total - 1:
            order[n] = i
            n += 1
            i += inc
        level //= 2
    return order


@njit
def check_dense(q: np.ndarray, step: float, robot: tuple, scene: tuple) -> bool:
    """Whether the path q (T, J), densified as :func:`bayeskino.interfaces.densify` does, is valid everywhere.

    The densified configurations are made one at a time (``densify``'s arithmetic) and checked
    coarse to fine (:func:`coarse_to_fine`) until the first invalid one: an obstacle across the
    path is found after a few checks, wherever it lies. Sphere, box and self pairs; no meshes.

    Args:
        q: (T, J) joint waypoints, rad.
        step: largest per-joint change between checked configurations, rad.
        robot: as in :func:`valid_batch`.
        scene: as in :func:`valid_batch`.

    Returns:
        True when every waypoint is finite and every densified configuration is within the
        limits and collision-free.
    """
    origins, kinds, rod, cap_link, cap_w, q_lo, q_hi, n_frames = robot
    sph_c, sph_reach, box_rot, box_cr, box_h, box_axes, box_mask, reach_c, pairs, pair_reach = scene
    n_rows, nj = q.shape
    for s in range(n_rows):
        for j in range(nj):
            if not math.isfinite(q[s, j]):
                return False
    if n_rows == 0:
        return True
    n_caps = cap_link.shape[0]
    frames = np.empty((n_frames, 4, 3))
    a, b = np.empty((n_caps, 3)), np.empty((n_caps, 3))
    half, mid, pa, pb, h = np.empty(n_caps), np.empty((n_caps, 3)), np.empty(3), np.empty(3), np.empty(3)
    x = np.empty(nj)
    # densify's sub-steps per segment: row s of q is densified configuration start[s]
    start = np.empty(n_rows, np.int64)
    total = 0
    for s in range(n_rows - 1):
        d = 0.0
        for j in range(nj):
            d = max(d, abs(q[s + 1, j] - q[s, j]))
        start[s] = total
        total += max(1, math.ceil(d / step - 1e-12))
    start[n_rows - 1] = total
    total += 1
    for i in coarse_to_fine(total):
        s = np.searchsorted(start, i, side="right") - 1
        if s == n_rows - 1:
            for j in range(nj):
                x[j] = q[s, j]
        else:
            frac = (i - start[s]) / (start[s + 1] - start[s])
            for j in range(nj):
                x[j] = q[s, j] + frac * (q[s + 1, j] - q[s, j])
        if not _within_limits(x, q_lo, q_hi):
            return False
        fk_frames(x, origins, kinds, rod, frames)
        frame_points(frames, cap_link, cap_w, a, b)
        if collides(
            a, b, sph_c, sph_reach, box_rot, box_cr, box_h, box_axes, box_mask, reach_c, pairs, pair_reach,
            half, mid, pa, pb, h,
        ):  # fmt: skip
            return False
    return True


@njit
def clearance_batch(
    q: np.ndarray,
    robot: tuple,
    sph_c: np.ndarray,
    sph_r: np.ndarray,
    radius: np.ndarray,
    box_rot: np.ndarray,
    box_c: np.ndarray,
    box_h: np.ndarray,
    box_mask: np.ndarray,
    cap: float,
    out: np.ndarray,
    out_a: np.ndarray,
    out_b: np.ndarray,
) -> None:
    """The sphere and box part of :func:`~bayeskino.robot.validity.make_clearance`'s clearance, in place.

    Per configuration the smallest of: sphere pairs ``sqrt(d²) - r - r_s`` (exact), box pairs
    ``min(segment_box_sdf - r, cap)``, or ``cap`` for a pair separated by more than ``cap``
    along a box axis. The caller adds the meshes, the 1e3 cap and the margin.

    Args:
        q: (B, J) joint angles, rad (finite).
        robot: as in :func:`valid_batch`.
        sph_c: (S, 3) sphere centres, m.
        sph_r: (S,) sphere radii, m.
        radius: (C,) capsule radii, m.
        box_rot: (K, 3, 3) box rotations (world from box).
        box_c: (K, 3) box centres, m.
        box_h: (K, 3) half extents, m.
        box_mask: (C, K) bool, the capsule-box pairs measured.
        cap: the box pairs' cap, m.
        out: (B,) output clearances (inf when nothing is measured), m.
        out_a: (B, C, 3) output capsule starts, m.
        out_b: (B, C, 3) output capsule ends, m.
    """
    origins, kinds, rod, cap_link, cap_w, _, _, n_frames = robot
    frames = np.empty((n_frames, 4, 3))
    a, b = np.empty((cap_link.shape[0], 3)), np.empty((cap_link.shape[0], 3))
    pa, pb, h = np.empty(3), np.empty(3), np.empty(3)
    for i in range(q.shape[0]):
        fk_frames(q[i], origins, kinds, rod, frames)
        frame_points(frames, cap_link, cap_w, a, b)
        out_a[i] = a
        out_b[i] = b
        best = np.inf
        for ci in range(a.shape[0]):
            for si in range(sph_c.shape[0]):
                best = min(best, (math.sqrt(point_segment_distance2(sph_c, si, a, b, ci)) - radius[ci]) - sph_r[si])
        for k in range(box_h.shape[0]):
            h[0], h[1], h[2] = box_h[k, 0], box_h[k, 1], box_h[k, 2]
            for ci in range(a.shape[0]):
                if not box_mask[ci, k]:
                    continue
                far = False
                for m in range(3):
                    r0, r1, r2 = box_rot[k, 0, m], box_rot[k, 1, m], box_rot[k, 2, m]
                    c0, c1, c2 = box_c[k, 0], box_c[k, 1], box_c[k, 2]
                    pa[m] = (r0 * (a[ci, 0] - c0) + r1 * (a[ci, 1] - c1)) + r2 * (a[ci, 2] - c2)
                    pb[m] = (r0 * (b[ci, 0] - c0) + r1 * (b[ci, 1] - c1)) + r2 * (b[ci, 2] - c2)
                    lim = (h[m] + radius[ci]) + cap
                    if (pa[m] > lim and pb[m] > lim) or (pa[m] < -lim and pb[m] < -lim):
                        far = True
                        break
                best = min(best, cap if far else min(segment_box_sdf(pa, pb, h) - radius[ci], cap))
        out[i] = best


@njit
def ee_batch(q: np.ndarray, robot: tuple, ee_index: int, out: np.ndarray) -> None:
    """The frame ``ee_index`` of (B, J) configurations: out (B, 4, 3), its rotation columns then its origin."""
    origins, kinds, rod, _, _, _, _, n_frames = robot
    frames = np.empty((n_frames, 4, 3))
    for i in range(q.shape[0]):
        fk_frames(q[i], origins, kinds, rod, frames)
        out[i] = frames[ee_index]
