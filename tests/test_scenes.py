"""Scene files: TOML/JSON round trip and specific errors for empty or malformed files."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.errors import SceneFileError
from bayeskino.scenes import load_scene, save_scene

TOML = """
name = "two spheres"
[[obstacles]]
kind = "sphere"
center = [0.45, -0.1, 0.35]
radius = 0.08
[[obstacles]]
kind = "box"
center = [0.3, 0.4, 0.2]
extents = [0.1, 0.1, 0.4]
"""


def test_toml_and_json_round_trip(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(TOML)
    scene = load_scene(f)
    assert scene.name == "two spheres" and scene.table is not None
    assert [o.kind for o in scene.obstacles] == ["sphere", "box"]
    np.testing.assert_allclose(scene.obstacles[0].position, [0.45, -0.1, 0.35])
    assert scene.obstacles[0].size[0] == pytest.approx(0.08)
    np.testing.assert_allclose(scene.obstacles[1].size, [0.1, 0.1, 0.4])
    out = tmp_path / "s.json"
    save_scene(scene, out)
    again = load_scene(out)
    for a, b in zip(scene.obstacles, again.obstacles, strict=True):
        np.testing.assert_allclose(a.pose, b.pose)
        np.testing.assert_allclose(a.size, b.size)


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("empty.toml", "   \n", "empty"),
        ("bad.toml", "[[obstacles]\nkind = ", "malformed"),
        ("bad.json", '{"obstacles": [', "malformed"),
        ("kind.toml", '[[obstacles]]\nkind = "cone"\ncenter = [0, 0, 0]', "unknown kind 'cone'"),
        ("radius.toml", '[[obstacles]]\nkind = "sphere"\ncenter = [0, 0, 0]', "positive 'radius'"),
        ("neg.json", '{"obstacles": [{"kind": "sphere", "center": [0, 0, 0], "radius": -1}]}', "positive 'radius'"),
        ("center.toml", '[[obstacles]]\nkind = "sphere"\ncenter = [0, 0]\nradius = 0.1', "'center' must be 3"),
        ("keys.toml", "obstacle = []", "unknown keys"),
        ("ext.yaml", "obstacles: []", "unknown scene file type"),
    ],
)
def test_bad_scene_files_name_the_problem(tmp_path, name, text, match):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(SceneFileError, match=match):
        load_scene(f)


def test_missing_file(tmp_path):
    with pytest.raises(SceneFileError, match="no such scene file"):
        load_scene(tmp_path / "nope.toml")


# --- mesh obstacles ---------------------------------------------------------------------------

MESH_TOML = """
name = "jug and shelf"
[[obstacles]]
kind = "mesh"
name = "jug"
file = "meshes/jug.stl"
scale = 2.0
position = [0.45, -0.25, 0.0]
rpy = [0.0, 0.0, 0.5]
[[obstacles]]
kind = "mesh"
name = "shelf"
file = "shelf.obj"
scale = [1000.0, 1000.0, 1000.0]
position = [0.0, 0.5, 0.0]
quaternion = [0.7071067811865476, 0.0, 0.0, 0.7071067811865476]
[[obstacles]]
kind = "box"
center = [0.3, 0.4, 0.2]
extents = [0.1, 0.1, 0.4]
rpy = [0.1, 0.2, 0.3]
"""


def _jug():
    import trimesh

    profile = np.array([[0, 0], [0.07, 0], [0.08, 0.12], [0.05, 0.2], [0.03, 0.24], [0.03, 0.27], [0.02, 0.27],
                        [0.02, 0.24], [0.04, 0.2], [0.07, 0.12], [0.06, 0.01], [0, 0.01]])  # fmt: skip
    return trimesh.creation.revolve(profile, sections=24)


@pytest.fixture()
def mesh_dir(tmp_path):
    pytest.importorskip("trimesh")
    import trimesh

    (tmp_path / "meshes").mkdir()
    _jug().export(tmp_path / "meshes" / "jug.stl")
    shelf = trimesh.util.concatenate(
        [trimesh.creation.box(extents=e, transform=trimesh.transformations.translation_matrix(c))
         for c, e in [((-0.24, 0, 0.35), (0.02, 0.25, 0.7)), ((0.24, 0, 0.35), (0.02, 0.25, 0.7)),
                      ((0, 0, 0.35), (0.46, 0.25, 0.02))]]
    )  # fmt: skip
    shelf.apply_scale(1e-3)  # written in mm, read back with scale = 1000
    shelf.export(tmp_path / "shelf.obj")
    (tmp_path / "scene.toml").write_text(MESH_TOML)
    return tmp_path


def test_mesh_obstacles_load_scaled_and_placed(mesh_dir):
    from scipy.spatial.transform import Rotation

    scene = load_scene(mesh_dir / "scene.toml")
    jug, shelf, box = scene.obstacles
    assert (jug.kind, shelf.kind, box.kind) == ("mesh", "mesh", "box")
    assert jug.is_solid and shelf.is_solid
    np.testing.assert_allclose(jug.vertices.max(axis=0)[2], 0.54)  # 0.27 m x 2
    np.testing.assert_allclose(np.ptp(shelf.vertices, axis=0), [0.5, 0.25, 0.7], atol=1e-9)
    np.testing.assert_allclose(jug.pose[:3, :3], Rotation.from_euler("z", 0.5).as_matrix(), atol=1e-15)
    np.testing.assert_allclose(jug.position, [0.45, -0.25, 0.0])
    np.testing.assert_allclose(shelf.pose[:3, :3], Rotation.from_euler("z", np.pi / 2).as_matrix(), atol=1e-15)
    np.testing.assert_allclose(box.pose[:3, :3], Rotation.from_euler("xyz", [0.1, 0.2, 0.3]).as_matrix())


def test_mesh_scene_round_trips_through_json_and_ply(mesh_dir):
    pytest.importorskip("fcl")
    from bayeskino.kinematics import gen3_spec, sample_configurations
    from bayeskino.robot import CollisionChecker

    scene = load_scene(mesh_dir / "scene.toml")
    out = mesh_dir / "saved" / "copy.json"
    out.parent.mkdir()
    save_scene(scene, out)
    assert sorted(p.name for p in out.parent.iterdir()) == ["copy.json", "copy.jug.ply", "copy.shelf.ply"]
    again = load_scene(out)
    for a, b in zip(scene.obstacles, again.obstacles, strict=True):
        assert (a.kind, a.name) == (b.kind, b.name)
        np.testing.assert_allclose(a.pose, b.pose, atol=1e-15)
        if a.kind == "mesh":
            # the same triangles (the reader may renumber vertices), to the last bit
            key = lambda o: np.sort(o.vertices[o.faces].reshape(len(o.faces), -1), axis=0)  # noqa: E731
            np.testing.assert_array_equal(key(a), key(b))
    spec = gen3_spec()
    q = sample_configurations(spec, 300, seed=0)
    np.testing.assert_array_equal(CollisionChecker(spec, scene).in_collision(q),
                                  CollisionChecker(spec, again).in_collision(q))  # fmt: skip


def test_open_meshes_need_solid_false_and_keep_it(mesh_dir):
    import trimesh

    box = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    trimesh.Trimesh(box.vertices, box.faces[2:], process=False).export(mesh_dir / "open.ply")
    text = '[[obstacles]]\nkind = "mesh"\nfile = "open.ply"\n'
    (mesh_dir / "open.toml").write_text(text)
    with pytest.raises(SceneFileError, match=r"not closed.*solid = false"):
        load_scene(mesh_dir / "open.toml")
    (mesh_dir / "open.toml").write_text(text + "solid = false\n")
    scene = load_scene(mesh_dir / "open.toml")
    assert not scene.obstacles[0].is_solid
    save_scene(scene, mesh_dir / "open2.json")
    assert '"solid": false' in (mesh_dir / "open2.json").read_text()
    assert not load_scene(mesh_dir / "open2.json").obstacles[0].is_solid


@pytest.mark.parametrize(
    ("entry", "files", "match"),
    [
        ('file = "nope.stl"', {}, "no such mesh file"),
        ('file = "jug.step"', {"jug.step": b"solid"}, "unknown mesh file type"),
        ('file = "junk.stl"', {"junk.stl": bytes(range(256)) * 4}, "junk.stl"),
        ('file = "empty.ply"', {"empty.ply": b""}, "empty.ply"),
        ('file = "e.obj"', {"e.obj": b"# nothing\n"}, "no triangles"),
        ("scale = 2.0", {}, "needs 'file'"),
        ('file = "j.stl"\ncenter = [0, 0, 0]', {}, "placed by 'position'"),
        ('file = "j.stl"\nrpy = [0, 0, 1]\nquaternion = [1, 0, 0, 0]', {}, "either 'rpy' or 'quaternion'"),
        ('file = "j.stl"\nquaternion = [0, 0, 0, 0]', {}, "not all 0"),
        ('file = "j.stl"\nscale = -1.0', {}, "'scale' must be positive"),
        ('file = "j.stl"\nsolid = "yes"', {}, "'solid' must be true or false"),
    ],
)
def test_bad_mesh_entries_name_the_problem(tmp_path, entry, files, match):
    pytest.importorskip("trimesh")
    _jug().export(tmp_path / "j.stl")
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    f = tmp_path / "s.toml"
    f.write_text(f'[[obstacles]]\nkind = "mesh"\n{entry}\n')
    with pytest.raises(SceneFileError, match=match):
        load_scene(f)


def test_obstacle_from_trimesh_and_scene_to_dict_needs_a_file_name():
    pytest.importorskip("trimesh")
    from bayeskino.containers import Scene
    from bayeskino.scenes import obstacle_from_trimesh, scene_to_dict

    jug = obstacle_from_trimesh(_jug(), name="jug")
    assert jug.kind == "mesh" and jug.is_solid and len(jug.faces) == len(_jug().faces)
    with pytest.raises(SceneFileError, match="use save_scene"):
        scene_to_dict(Scene((jug,)))
    entry = scene_to_dict(Scene((jug,)), mesh_files={0: "jug.ply"})["obstacles"][0]
    assert entry == {"kind": "mesh", "name": "jug", "file": "jug.ply", "position": [0.0, 0.0, 0.0]}
    with pytest.raises(SceneFileError, match="no triangles"):
        obstacle_from_trimesh(np.zeros(3))
