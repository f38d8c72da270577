"""Exact distance kernels against dense sampling and hand-made cases."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.robot.geometry import (
    box_sdf,
    point_segment_distance,
    segment_box_sdf,
    segment_hits_box,
    segment_segment_distance,
)


def _random_segments(rng, n: int, n_parallel: int, n_point: int):
    """n random segments in [-1, 1]^3 and box half sizes; the first n_parallel run along x, the
    next n_point are points."""
    p0, p1 = rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, (n, 3))
    half = rng.uniform(0.05, 0.6, (n, 3))
    p1[:n_parallel, 1:] = p0[:n_parallel, 1:]  # parallel to an axis
    p1[n_parallel : n_parallel + n_point] = p0[n_parallel : n_parallel + n_point]  # degenerate (a point)
    return p0, p1, half


def test_segment_box_sdf_matches_dense_sampling(rng):
    p0, p1, half = _random_segments(rng, 1500, 200, 50)
    exact = segment_box_sdf(p0, p1, half)
    t = np.linspace(0, 1, 4001)
    brute = box_sdf(p0[:, None] + t[None, :, None] * (p1 - p0)[:, None], half[:, None]).min(axis=1)
    # Sampling can only overestimate the minimum; its step is below 0.9 mm here.
    assert np.all(exact <= brute + 1e-12)
    np.testing.assert_allclose(exact, brute, atol=1e-3)
    assert np.mean(exact < 0) > 0.1  # penetrating cases are covered


def test_the_face_prism_shortcut_equals_the_general_kernel(rng):
    from bayeskino.robot.geometry import _segment_box_sdf_general

    n = 3000
    half = rng.uniform(0.05, 0.6, (n, 3))
    axis, sign = rng.integers(0, 3, n), rng.choice([-1.0, 1.0], n)
    p0, p1 = rng.uniform(-1, 1, (2, n, 3)) * half  # inside the box's extent on every axis
    rows = np.arange(n)
    # move both ends over one face (some exactly on it); a quarter of them leave the prism sideways
    p0[rows, axis] = sign * (half[rows, axis] + rng.uniform(0, 0.3, n) * (rng.random(n) > 0.1))
    p1[rows, axis] = sign * (half[rows, axis] + rng.uniform(0, 0.3, n))
    side = rng.random(n) < 0.25
    p1[side, (axis[side] + 1) % 3] = 1.5 * half[side, (axis[side] + 1) % 3]
    np.testing.assert_allclose(segment_box_sdf(p0, p1, half), _segment_box_sdf_general(p0, p1, half), atol=1e-12)
    # and mixed with general segments in one call
    q0, q1, h = _random_segments(rng, 500, 50, 10)
    a0, a1, ah = np.concatenate([p0, q0]), np.concatenate([p1, q1]), np.concatenate([half, h])
    np.testing.assert_allclose(segment_box_sdf(a0, a1, ah), _segment_box_sdf_general(a0, a1, ah), atol=1e-12)


def test_segment_hits_box_equals_sign_of_exact_sdf(rng):
    p0, p1, half = _random_segments(rng, 3000, 300, 50)
    sdf = segment_box_sdf(p0, p1, half)
    hits = segment_hits_box(p0, p1, half)
    away = np.abs(sdf) > 1e-9
    np.testing.assert_array_equal(hits[away], sdf[away] < 0)
    assert 0.2 < hits.mean() < 0.8
    # Parallel to a face, just outside and just inside its slab.
    h = np.array([[0.5, 0.5, 0.5]])
    assert not segment_hits_box(np.array([[-2.0, 0, 0.51]]), np.array([[2.0, 0, 0.51]]), h)[0]
    assert segment_hits_box(np.array([[-2.0, 0, 0.49]]), np.array([[2.0, 0, 0.49]]), h)[0]


def test_segment_box_known_values():
    half = np.array([[0.5, 0.5, 0.5]])
    # Through the centre along x: deepest point is the centre, 0.5 inside.
    assert segment_box_sdf(np.array([[-2.0, 0, 0]]), np.array([[2.0, 0, 0]]), half)[0] == pytest.approx(-0.5)
    # Parallel to a face at height 1 above it.
    assert segment_box_sdf(np.array([[-2.0, 0, 1.5]]), np.array([[2.0, 0, 1.5]]), half)[0] == pytest.approx(1.0)
    # Passing an edge diagonally: closest to the edge x = z = 0.5.
    d = segment_box_sdf(np.array([[1.5, -1.0, 0.5 + 1.0]]), np.array([[1.5, 1.0, 0.5 + 1.0]]), half)[0]
    assert d == pytest.approx(np.sqrt(2.0))


def test_segment_segment_against_sampling(rng):
    n = 400
    a0, a1, b0, b1 = (rng.uniform(-1, 1, (n, 3)) for _ in range(4))
    b1[:50] = b0[:50] + 0.7 * (a1[:50] - a0[:50])  # parallel pairs
    exact = segment_segment_distance(a0, a1, b0, b1)
    # Exact point-segment distance from dense samples on the first segment (1-Lipschitz in s).
    s = np.linspace(0, 1, 4001)
    pa = a0[:, None] + s[None, :, None] * (a1 - a0)[:, None]
    brute = point_segment_distance(pa, b0[:, None], b1[:, None]).min(axis=1)
    assert np.all(exact <= brute + 1e-12)
    np.testing.assert_allclose(exact, brute, atol=5e-4)


def test_segment_segment_known_values():
    z = np.zeros((1, 3))
    x = np.array([[1.0, 0, 0]])
    # Crossing segments at height 0.3
    d = segment_segment_distance(z, x, np.array([[0.5, -1, 0.3]]), np.array([[0.5, 1, 0.3]]))
    assert d[0] == pytest.approx(0.3)
    # Collinear, apart by 0.5
    assert segment_segment_distance(z, x, np.array([[1.5, 0, 0]]), np.array([[3.0, 0, 0]]))[0] == pytest.approx(0.5)


def test_point_segment():
    d = point_segment_distance(np.array([[0.5, 1.0, 0], [2.0, 0, 0]]), np.zeros((2, 3)), np.array([[1.0, 0, 0]] * 2))
    np.testing.assert_allclose(d, [1.0, 1.0])
