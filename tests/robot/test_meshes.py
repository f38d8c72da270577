"""Mesh obstacles: exact capsule-mesh kernels against dense sampling, python-fcl and the analytic boxes."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fcl")
pytest.importorskip("trimesh")

import trimesh

from bayeskino import kinematics
from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.errors import ValidationError
from bayeskino.robot import CollisionChecker, FCLCollisionChecker
from bayeskino.robot.geometry import point_triangle_distance2_cf, segment_triangle_distance, winding_number
from bayeskino.robot.meshes import TriangleMesh, is_closed_mesh, points_inside, segment_mesh_distance
from bayeskino.scenes import bartender_table

#: A jug: the (radius, height) profile of a hollow, open-topped vessel with a neck, revolved.
JUG_PROFILE = np.array(
    [[0, 0], [0.07, 0], [0.08, 0.12], [0.05, 0.2], [0.03, 0.24], [0.03, 0.27], [0.02, 0.27], [0.02, 0.24],
     [0.04, 0.2], [0.07, 0.12], [0.06, 0.01], [0, 0.01]]
)  # fmt: skip

#: A shelf, (centre, extents) of its boxes in m: two side panels and three boards between them.
SHELF_PARTS = [
    ((-0.24, 0.0, 0.35), (0.02, 0.25, 0.7)),
    ((0.24, 0.0, 0.35), (0.02, 0.25, 0.7)),
    ((0.0, 0.0, 0.01), (0.46, 0.25, 0.02)),
    ((0.0, 0.0, 0.35), (0.46, 0.25, 0.02)),
    ((0.0, 0.0, 0.69), (0.46, 0.25, 0.02)),
]


def jug_mesh(scale: float = 1.0):
    return trimesh.creation.revolve(JUG_PROFILE * scale, sections=32)


def shelf_mesh():
    parts = []
    for c, e in SHELF_PARTS:
        box = trimesh.creation.box(extents=e)
        box.apply_translation(c)
        parts.append(box)
    return trimesh.util.concatenate(parts)


def _pose(xyz, yaw=0.0) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = kinematics.rpy_to_rotation(np.array([0.0, 0.0, yaw]))
    pose[:3, 3] = xyz
    return pose


SHELF_POSE = _pose([0.0, 0.5, 0.0], np.pi / 2)


@pytest.fixture(scope="module")
def spec():
    return kinematics.gen3_spec()


@pytest.fixture(scope="module")
def mesh_scene():
    """A jug (2x, 0.54 m tall) beside the arm and a shelf on its left, on the bartender table."""
    jug, shelf = jug_mesh(2.0), shelf_mesh()
    return Scene(
        (
            Obstacle.mesh(jug.vertices, jug.faces, _pose([0.45, -0.25, 0.0]), "jug"),
            Obstacle.mesh(shelf.vertices, shelf.faces, SHELF_POSE, "shelf"),
        ),
        bartender_table(),
    )


# --- kernels ----------------------------------------------------------------------------------


def test_segment_triangle_distance_matches_dense_sampling(rng):
    n = 300
    a, b = rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, (n, 3))
    tri = rng.uniform(-1, 1, (n, 3, 3))
    b[:30] = a[:30]  # points
    tri[30:60, 2] = tri[30:60, 0] + 0.3 * (tri[30:60, 1] - tri[30:60, 0])  # degenerate (collinear) triangles
    # Segments through the triangle (distance 0) and lying in its plane.
    centre = tri[60:90].mean(axis=1)
    step = rng.normal(size=(30, 3))
    a[60:90], b[60:90] = centre - step, centre + 0.5 * step
    e1, e2 = tri[90:120, 1] - tri[90:120, 0], tri[90:120, 2] - tri[90:120, 0]
    a[90:120] = tri[90:120, 0] + 1.5 * e1 - 0.4 * e2
    b[90:120] = tri[90:120, 0] - 0.3 * e1 + 1.2 * e2
    exact = segment_triangle_distance(a, b, tri)
    # Brute force: 201 points on the segment x a barycentric grid of 1,326 points on the triangle.
    t = np.linspace(0, 1, 201)
    g = np.linspace(0, 1, 51)
    u, v = np.meshgrid(g, g)
    keep = u + v <= 1 + 1e-12
    u, v = u[keep], v[keep]
    brute = np.empty(n)
    for i in range(n):
        seg = a[i] + t[:, None] * (b[i] - a[i])
        pts = tri[i, 0] + u[:, None] * (tri[i, 1] - tri[i, 0]) + v[:, None] * (tri[i, 2] - tri[i, 0])
        brute[i] = np.sqrt(((seg[:, None] - pts[None]) ** 2).sum(-1).min())
    assert np.all(exact <= brute + 1e-12)  # sampling can only overestimate the minimum
    np.testing.assert_allclose(exact, brute, atol=0.06)  # grid steps of up to 0.035 (triangle) + 0.017 (segment)
    np.testing.assert_allclose(exact[60:90], 0.0, atol=1e-12)
    np.testing.assert_allclose(exact[90:120], 0.0, atol=1e-12)
    # A point-triangle value by hand: the foot of the perpendicular inside the triangle.
    one = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]).T[..., None]  # (3, 3, 1)
    p = np.array([[0.2], [0.2], [0.7]])
    assert point_triangle_distance2_cf(p, one[:, 0], one[:, 1], one[:, 2])[0] == pytest.approx(0.49)


def test_winding_number_of_a_sphere_and_a_hollow_jug(rng):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    pts = rng.uniform(-0.7, 0.7, (2000, 3))
    r = np.linalg.norm(pts, axis=1)
    clear = np.abs(r - 0.5) > 0.01  # the icosphere's faces lie within 3 mm inside the sphere
    w = winding_number(pts[clear], sphere.triangles)
    np.testing.assert_allclose(w, (r[clear] < 0.5).astype(float), atol=1e-9)
    jug = TriangleMesh.from_obstacle(Obstacle.mesh(*_vf(jug_mesh())))
    axis = np.array([[0, 0, 0.005], [0, 0, 0.1], [0.075, 0, 0.11], [0, 0, 0.3], [0.2, 0, 0.1]])
    np.testing.assert_array_equal(points_inside(axis, jug), [True, False, True, False, False])


def _vf(m):
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_segment_mesh_distance_is_the_minimum_over_all_triangles(rng):
    mesh = TriangleMesh.from_obstacle(Obstacle.mesh(*_vf(jug_mesh(3.0)), _pose([0.1, 0.0, 0.0], 0.4)))
    a, b = rng.uniform(-0.5, 0.9, (400, 3)), rng.uniform(-0.5, 0.9, (400, 3))
    b[:100] = a[:100] + rng.normal(scale=0.05, size=(100, 3))
    full = segment_triangle_distance(a[:, None], b[:, None], mesh.triangles[None]).min(axis=1)
    np.testing.assert_allclose(segment_mesh_distance(a, b, mesh), full, atol=1e-12)
    upper = rng.uniform(0.0, 0.3, 400)
    np.testing.assert_allclose(segment_mesh_distance(a, b, mesh, upper=upper), np.minimum(full, upper), atol=1e-12)
    # In the cavity of the (hollow) jug, on its axis: free, 5 cm above the inner bottom (z = 0.03)
    # and farther (>= 0.17 m) from the walls and the shoulder.
    inner = np.array([[0.1, 0.0, 0.08], [0.1, 0.0, 0.45]])
    assert not points_inside(inner, mesh).any()
    assert segment_mesh_distance(inner[:1], inner[1:], mesh)[0] == pytest.approx(0.05, abs=1e-12)


def test_closed_mesh_detection():
    box = trimesh.creation.box()
    assert is_closed_mesh(box.faces)
    assert not is_closed_mesh(box.faces[1:])  # a hole
    flipped = box.faces.copy()
    flipped[0] = flipped[0, ::-1]
    assert not is_closed_mesh(flipped)  # inconsistent orientation
    assert is_closed_mesh(shelf_mesh().faces)  # five closed parts
    assert is_closed_mesh(jug_mesh().faces)


def test_obstacle_mesh_validates_its_input():
    box = trimesh.creation.box(extents=[0.1, 0.2, 0.3])
    o = Obstacle.mesh(box.vertices, box.faces, name="b")
    np.testing.assert_allclose(o.size, [0.1, 0.2, 0.3])
    assert o.kind == "mesh" and o.vertices.flags.writeable is False
    with pytest.raises(ValidationError, match="face indices"):
        Obstacle.mesh(box.vertices, box.faces + 100)
    with pytest.raises(ValidationError, match="vertices"):
        Obstacle.mesh(np.zeros((2, 3)), np.zeros((1, 3), int))


# --- the checker against python-fcl (exact agreement) ------------------------------------------


@pytest.mark.parametrize("margin", [0.0, 0.03])
def test_mesh_checker_agrees_with_fcl_on_5000_configurations(spec, mesh_scene, margin):
    q = kinematics.sample_configurations(spec, 5000, seed=2024)
    fast = CollisionChecker(spec, mesh_scene, margin=margin)
    hit = fast.in_collision(q)
    hit_fcl = FCLCollisionChecker(spec, mesh_scene, margin=margin).in_collision(q)
    # Every disagreement lies within 1 mm of the margin (FCL's GJK tolerance); measured: none,
    # 5000 of 5000 verdicts agree at both margins.
    differ = np.flatnonzero(hit != hit_fcl)
    assert len(differ) <= 10
    assert np.all(np.abs(fast.clearance(q[differ]) - margin) < 1e-3)
    assert 0.3 < hit.mean() < 0.7  # 44 % and 52 % in collision
    mesh_only = CollisionChecker(spec, Scene(mesh_scene.obstacles), margin=margin, self_collision=False)
    assert 0.2 < mesh_only.in_collision(q).mean() < 0.6  # the meshes decide many verdicts (33 %, 40 %)
    some = q[:300]
    np.testing.assert_array_equal(fast.in_collision(some), fast.clearance(some) < margin)


def test_mesh_clearance_agrees_with_fcl_distance(spec, mesh_scene):
    q = kinematics.sample_configurations(spec, 400, seed=5)
    scene = Scene(mesh_scene.obstacles)
    mine = CollisionChecker(spec, scene, self_collision=False).clearance(q)
    free = mine > 1e-3
    assert 100 < free.sum() < 400
    theirs = FCLCollisionChecker(spec, scene, self_collision=False).clearance(q[free])
    np.testing.assert_allclose(mine[free], theirs, atol=1e-4)  # FCL's GJK tolerance


def test_make_clearance_with_meshes_is_exact_within_its_cap(spec, mesh_scene):
    from bayeskino.robot.validity import make_clearance

    q = kinematics.sample_configurations(spec, 400, seed=8)
    scene = Scene(mesh_scene.obstacles)
    exact = CollisionChecker(spec, scene, self_collision=False).clearance(q)
    capped = make_clearance(spec, scene, cap=0.05)(q)
    near = (exact >= 0) & (exact < 0.05)
    assert near.sum() > 20
    np.testing.assert_allclose(capped[near], exact[near], atol=1e-12)
    np.testing.assert_allclose(capped[exact >= 0.05], 0.05, atol=1e-15)
    np.testing.assert_array_equal(capped < 0, exact < 0)
    np.testing.assert_allclose(make_clearance(spec, scene, margin=0.01, cap=0.05)(q), capped - 0.01)


def test_shelf_mesh_equals_the_shelf_as_analytic_boxes(spec):
    """Three implementations agree: the mesh kernels, FCL's BVH and the analytic box kernels."""
    shelf = shelf_mesh()
    mesh_scene = Scene((Obstacle.mesh(shelf.vertices, shelf.faces, SHELF_POSE, "shelf"),))
    boxes = []
    for c, e in SHELF_PARTS:
        pose = SHELF_POSE @ _pose(c)
        boxes.append(Obstacle("box", pose, np.array(e, float)))
    box_scene = Scene(tuple(boxes))
    q = kinematics.sample_configurations(spec, 5000, seed=11)
    as_mesh = CollisionChecker(spec, mesh_scene, self_collision=False)
    as_boxes = CollisionChecker(spec, box_scene, self_collision=False)
    np.testing.assert_array_equal(as_mesh.in_collision(q), as_boxes.in_collision(q))
    c_mesh, c_box = as_mesh.clearance(q), as_boxes.clearance(q)
    free = c_box > 0
    assert 0.5 < free.mean() < 0.95
    np.testing.assert_allclose(c_mesh[free], c_box[free], atol=1e-12)
    np.testing.assert_array_equal(c_mesh < 0, c_box < 0)


def test_solids_hollow_solids_and_open_surfaces(spec):
    """A closed mesh is a solid, a cavity (an inward-facing inner box) is free, an open mesh is a surface.

    FCL's BVH alone sees no contact inside a solid; each checker's inside test (winding number,
    ray parity) is what catches it.
    """
    q = kinematics.sample_configurations(spec, 300, seed=4)
    outer, inner = trimesh.creation.box(extents=[3.0, 3.0, 3.0]), trimesh.creation.box(extents=[2.8, 2.8, 2.8])
    solid = Obstacle.mesh(outer.vertices, outer.faces, name="solid")  # the whole arm inside it
    hollow_v = np.concatenate([outer.vertices, inner.vertices])
    hollow_f = np.concatenate([outer.faces, inner.faces[:, ::-1] + len(outer.vertices)])
    hollow = Obstacle.mesh(hollow_v, hollow_f, name="room")  # the arm in a closed room, walls 0.1 m thick
    shell = Obstacle.mesh(outer.vertices, outer.faces[2:], name="open")  # one face (two triangles) removed
    for obstacle, expect in ((solid, True), (hollow, False), (shell, False)):
        scene = Scene((obstacle,))
        fast = CollisionChecker(spec, scene, self_collision=False)
        np.testing.assert_array_equal(fast.in_collision(q), expect, err_msg=obstacle.name)
        np.testing.assert_array_equal(
            FCLCollisionChecker(spec, scene, self_collision=False).in_collision(q), expect, err_msg=obstacle.name
        )
        assert np.all((fast.clearance(q) < 0) == expect)
    # In the solid every capsule is inside: s = -(distance to the nearest face), so s - r < -r.
    d = CollisionChecker(spec, Scene((solid,)), self_collision=False).pair_distances(q[:5])["mesh"][..., 0]
    assert np.all(d < -spec.capsule_radius[None])
    fcl_d = FCLCollisionChecker(spec, Scene((solid,)), self_collision=False).clearance(q[:5])
    np.testing.assert_allclose(d.min(axis=1), fcl_d, atol=1e-4)
    # A block around the arm's reach: the mesh kernels, FCL and the analytic box agree.
    block = trimesh.creation.box(extents=[0.7, 0.7, 0.7])
    pose = _pose([0.5, 0.0, 0.35])
    q = kinematics.sample_configurations(spec, 1000, seed=4)
    scene = Scene((Obstacle.mesh(block.vertices, block.faces, pose),))
    hit = CollisionChecker(spec, scene, self_collision=False)
    hit_fcl = FCLCollisionChecker(spec, scene, self_collision=False)
    as_box = CollisionChecker(spec, Scene((Obstacle.box(pose[:3, 3], np.full(3, 0.7)),)), self_collision=False)
    verdict = hit.in_collision(q)
    np.testing.assert_array_equal(verdict, hit_fcl.in_collision(q))
    np.testing.assert_array_equal(verdict, as_box.in_collision(q))
    assert 0.2 < verdict.mean() < 0.9
