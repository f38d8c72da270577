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
