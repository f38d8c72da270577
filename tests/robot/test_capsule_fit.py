"""Capsules fitted to a URDF's link meshes: conservative (every vertex inside) and not much larger."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("trimesh")

import trimesh

from bayeskino import kinematics
from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.errors import RobotError
from bayeskino.robot import CollisionChecker
from bayeskino.robot.capsule_fit import capsule_urdf, fit_capsule, link_points, spec_from_mesh_urdf
from bayeskino.robot.collision import capsule_points
from bayeskino.robot.geometry import point_segment_distance

URDF = """<?xml version="1.0"?>
<robot name="meshy">
  <link name="base"><collision><geometry><mesh filename="meshes/base.stl"/></geometry></collision></link>
  <link name="upper">
    <collision><origin xyz="0 0 0.15" rpy="0 0 0.3"/>
      <geometry><mesh filename="package://meshy_description/meshes/upper.obj" scale="0.001 0.001 0.001"/></geometry>
    </collision>
  </link>
  <link name="fore">
    <visual><origin xyz="0.12 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><mesh filename="meshes/fore.ply"/></geometry></visual>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="10"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1" effort="10"/></joint>
  <joint name="j3" type="fixed"><parent link="fore"/><child link="tool"/><origin xyz="0.25 0 0"/></joint>
</robot>
"""

#: The meshes written by the fixture, in their files' frames (before origin and scale).
BASE = trimesh.creation.cylinder(radius=0.06, height=0.1, sections=48)
UPPER_M = trimesh.creation.box(extents=[60.0, 60.0, 300.0])  # mm
FORE = trimesh.creation.cylinder(radius=0.04, height=0.24, sections=48)


@pytest.fixture()
def robot_dir(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "meshes").mkdir(parents=True)
    (tmp_path / "meshes").mkdir()
    BASE.export(tmp_path / "meshes" / "base.stl")
    UPPER_M.export(pkg / "meshes" / "upper.obj")
    FORE.export(tmp_path / "meshes" / "fore.ply")
    (tmp_path / "meshy.urdf").write_text(URDF)
    return tmp_path, {"meshy_description": pkg}


def _transform(xyz, rpy):
    t = np.eye(4)
    t[:3, :3] = kinematics.rpy_to_rotation(np.array(rpy, float))
    t[:3, 3] = xyz
    return t


#: Each link's mesh in its link frame: (vertices (V, 3), mesh volume).
def _link_meshes():
    up = _transform([0, 0, 0.15], [0, 0, 0.3])
    fo = _transform([0.12, 0, 0], [0, np.pi / 2, 0])
    return {
        "base": (BASE.vertices, BASE.volume),
        "upper": (1e-3 * UPPER_M.vertices @ up[:3, :3].T + up[:3, 3], 1e-9 * UPPER_M.volume),
        "fore": (FORE.vertices @ fo[:3, :3].T + fo[:3, 3], FORE.volume),
    }


def test_fitted_capsules_contain_every_vertex_and_stay_tight(robot_dir):
    d, pkgs = robot_dir
    text, fits = capsule_urdf(d / "meshy.urdf", package_dirs=pkgs)
    assert sorted(fits) == ["base", "fore", "upper"]
    # Volume bounds, capsule / mesh: a capsule around a cylinder of radius r and length h adds
    # two half spheres (1 + 4r/3h: 1.8 for the base, 1.22 for the forearm; the 48-gon is within
    # 0.2 % of the circle); around a square prism it needs at least pi/2 (+ its caps).
    bound = {"base": 1.85, "upper": 2.0, "fore": 1.25}
    for name, (verts, volume) in _link_meshes().items():
        fit = fits[name]
        dist = point_segment_distance(verts, fit.a[None], fit.b[None])
        assert np.all(dist <= fit.radius + 1e-9), name  # conservative: every vertex inside
        assert 1.0 < fit.volume / volume <= bound[name], (name, fit.volume / volume)
        np.testing.assert_allclose(fit.hull_volume, volume, rtol=1e-6)
    # The cylinder's capsule lies on its axis, a little wider than it: a slightly larger radius
    # lets the segment end short of the rims, which saves more volume than the radius costs.
    fore = fits["fore"]
    assert 0.04 <= fore.radius < 0.042
    np.testing.assert_allclose([fore.a[1:], fore.b[1:]], 0.0, atol=1e-9)
    assert 0.0 < min(fore.a[0], fore.b[0]) and max(fore.a[0], fore.b[0]) < 0.24
    assert np.hypot(0.03, 0.03) <= fits["upper"].radius < 1.05 * np.hypot(0.03, 0.03)
    assert "upper_capsule_cap_a" in text and "package://" not in text


def test_spec_from_mesh_urdf_feeds_the_checker_conservatively(robot_dir):
    d, pkgs = robot_dir
    spec = spec_from_mesh_urdf(d / "meshy.urdf", ee_link="tool", default_acceleration=5.0, package_dirs=pkgs)
    assert [spec.link_names[i] for i in spec.capsule_link] == ["base", "upper", "fore"]
    meshes = _link_meshes()
    q = np.random.default_rng(0).uniform([-3, -2], [3, 2], (200, 2))
    frames = kinematics.fk(spec, q)
    a, b = capsule_points(spec, q)
    for c, li in enumerate(spec.capsule_link):
        verts = meshes[spec.link_names[li]][0]
        world = np.einsum("bij,vj->bvi", frames[:, li, :3, :3], verts) + frames[:, li, None, :3, 3]
        dist = point_segment_distance(world, a[:, c, None], b[:, c, None])
        assert np.all(dist <= spec.capsule_radius[c] + 1e-9)
    # A sphere just beyond the forearm's mesh surface at q = 0 (x up to 0.24 m, radius 0.04 m):
    # the capsule (conservative) reaches it, a sphere beyond the capsule is clear.
    tip = kinematics.fk(spec, np.zeros((1, 2)))[0, 2, :3, 3]
    touching = Scene((Obstacle.sphere(tip + np.array([0.12, 0.0, 0.045]), 0.01),))
    clear = Scene((Obstacle.sphere(tip + np.array([0.12, 0.0, 0.055]), 0.01),))
    assert CollisionChecker(spec, touching, self_collision=False).in_collision(np.zeros((1, 2)))[0]
    assert not CollisionChecker(spec, clear, self_collision=False).in_collision(np.zeros((1, 2)))[0]


def test_geometry_choice_primitives_and_errors(robot_dir, tmp_path):
    d, pkgs = robot_dir
    assert sorted(link_points(d / "meshy.urdf", package_dirs=pkgs, geometry="collision")) == ["base", "upper"]
    assert sorted(link_points(d / "meshy.urdf", package_dirs=pkgs, geometry="visual")) == ["fore"]
    with pytest.raises(RobotError, match="package_dirs"):
        link_points(d / "meshy.urdf")
    with pytest.raises(RobotError, match="not found"):
        link_points(URDF, base_dir=tmp_path / "elsewhere", package_dirs=pkgs)
    # Primitives: a box's capsule holds its corners; a sphere's is a sphere that holds the sphere.
    prim = '<robot name="p"><link name="l"><collision><geometry>{}</geometry></collision></link></robot>'
    _, fits = capsule_urdf(prim.format('<box size="0.1 0.1 0.4"/>'))
    assert np.hypot(0.05, 0.05) <= fits["l"].radius < 1.05 * np.hypot(0.05, 0.05)
    _, fits = capsule_urdf(prim.format('<sphere radius="0.1"/>'))
    assert fits["l"].radius >= 0.1 and fits["l"].volume < 1.25 * 4 / 3 * np.pi * 0.1**3
    _, fits = capsule_urdf(prim.format('<cylinder radius="0.05" length="0.3"/>'))
    assert 0.05 <= fits["l"].radius < 0.05 * 1.02  # the circumscribed 32-gon is 0.5 % wider
    # The shipped Gen3 already carries capsules: nothing is refitted.
    gen3 = kinematics.gen3_spec()
    text, fits = capsule_urdf(gen3.urdf)
    assert fits == {}
    again = kinematics.parse_urdf(text)
    np.testing.assert_array_equal(again.capsule_a, gen3.capsule_a)
    np.testing.assert_array_equal(again.capsule_radius, gen3.capsule_radius)
    np.testing.assert_array_equal(again.qdd_max, gen3.qdd_max)  # the bayeskino namespace survives


def test_fit_capsule_on_points():
    rng = np.random.default_rng(3)
    # points on a segment-with-radius (a capsule's surface): the fit recovers it
    axis = np.array([0.3, -0.2, 0.5])
    u = axis / np.linalg.norm(axis)
    t = rng.uniform(0, 1, 800)
    e1 = np.cross(u, [1.0, 0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    ang = rng.uniform(0, 2 * np.pi, 800)
    pts = t[:, None] * axis + 0.05 * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)
    fit = fit_capsule(pts)
    true_volume = np.pi * 0.05**2 * np.linalg.norm(axis) + 4 / 3 * np.pi * 0.05**3
    assert 0.05 <= fit.radius < 0.055
    assert fit.volume <= 1.01 * true_volume  # about the capsule the points were drawn on
    assert np.all(point_segment_distance(pts, fit.a[None], fit.b[None]) <= fit.radius + 1e-9)
    one = fit_capsule(np.ones((1, 3)))
    assert one.radius == 0.0 or one.radius < 1e-9
    padded = fit_capsule(pts, padding=0.01)
    assert padded.radius == pytest.approx(fit.radius + 0.01)
    with pytest.raises(RobotError, match="finite"):
        fit_capsule(np.full((3, 3), np.nan))
