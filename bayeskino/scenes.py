"""Scenes: the bartender workcell and a hand-writable scene file format (numpy only).

A scene file is JSON (``.json``) or TOML (``.toml``)::

    name = "two spheres"
    table = true                       # the bartender table (default true)

    [[obstacles]]
    kind = "sphere"
    center = [0.45, -0.1, 0.35]        # m, robot base frame
    radius = 0.08

    [[obstacles]]
    kind = "box"
    center = [0.3, 0.4, 0.2]
    extents = [0.1, 0.1, 0.4]          # full edge lengths, m

The JSON form has the same keys (``{"name": ..., "table": true, "obstacles": [...]}``).
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.errors import SceneFileError, ValidationError

__all__ = ["TABLE_TOP_Z", "bartender_table", "load_scene", "save_scene", "scene_from_dict", "scene_to_dict"]

#: Height of the table top in the robot base frame, m (the base is bolted onto the table).
TABLE_TOP_Z = 0.0


def bartender_table() -> Obstacle:
    """The table of the bartender workcell: a 1.4 m x 1.6 m slab whose top face is z = 0.

    The robot base stands on it at the origin, facing +x; the bottle and the tray stand on it.
    Collision checkers exclude the robot's base link from the table test (it is bolted on).
    """
    thickness = 0.05
    return Obstacle.box(
        np.array([0.35, 0.0, TABLE_TOP_Z - thickness / 2]), np.array([1.4, 1.6, thickness]), name="table"
    )


def _vec3(entry: dict[str, Any], key: str, where: str) -> np.ndarray:
    if key not in entry:
        raise SceneFileError(f"{where}: missing '{key}' (a list of 3 numbers in metres).")
    try:
        v = np.asarray(entry[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise SceneFileError(f"{where}: '{key}' must be 3 numbers, got {entry[key]!r}.") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SceneFileError(f"{where}: '{key}' must be 3 finite numbers, got {entry[key]!r}.")
    return v


def scene_from_dict(data: dict[str, Any], *, source: str = "<dict>") -> Scene:
    """Build a :class:`Scene` from the parsed file content (see the module docstring).

    Raises:
        SceneFileError: missing keys, unknown kinds, non-positive sizes.
    """
    if not isinstance(data, dict):
        raise SceneFileError(f"{source}: the top level must be a table/object with an 'obstacles' list.")
    unknown = set(data) - {"name", "table", "obstacles"}
    if unknown:
        raise SceneFileError(f"{source}: unknown keys {sorted(unknown)}; allowed are name, table, obstacles.")
    obstacles_raw = data.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise SceneFileError(f"{source}: 'obstacles' must be a list.")
    obstacles = []
    for i, entry in enumerate(obstacles_raw):
        where = f"{source}: obstacles[{i}]"
        if not isinstance(entry, dict) or "kind" not in entry:
            raise SceneFileError(f"{where}: each obstacle needs a 'kind' (sphere or box).")
        kind = entry["kind"]
        name = str(entry.get("name", f"{kind}{i}"))
        try:
            if kind == "sphere":
                r = float(entry.get("radius", float("nan")))
                if not r > 0:
                    raise SceneFileError(f"{where}: a sphere needs a positive 'radius' in metres.")
                obstacles.append(Obstacle.sphere(_vec3(entry, "center", where), r, name))
            elif kind == "box":
                ext = _vec3(entry, "extents", where)
                if not np.all(ext > 0):
                    raise SceneFileError(f"{where}: box 'extents' must be positive.")
                obstacles.append(Obstacle.box(_vec3(entry, "center", where), ext, name))
            else:
                raise SceneFileError(f"{where}: unknown kind {kind!r}; use 'sphere' or 'box'.")
        except ValidationError as exc:
            if isinstance(exc, SceneFileError):
                raise
            raise SceneFileError(f"{where}: {exc}") from exc
    table = data.get("table", True)
    if not isinstance(table, bool):
        raise SceneFileError(f"{source}: 'table' must be true or false.")
    return Scene(tuple(obstacles), bartender_table() if table else None, str(data.get("name", "")))


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The file form of a scene of spheres and axis-aligned boxes (inverse of :func:`scene_from_dict`)."""
    out: list[dict[str, Any]] = []
    for o in scene.obstacles:
        if o.kind == "sphere":
            out.append({"kind": "sphere", "name": o.name, "center": o.position.tolist(), "radius": float(o.size[0])})
        elif o.kind == "box" and np.allclose(o.pose[:3, :3], np.eye(3)):
            out.append({"kind": "box", "name": o.name, "center": o.position.tolist(), "extents": o.size.tolist()})
        else:
            raise SceneFileError(f"obstacle {o.name!r}: only spheres and axis-aligned boxes have a file form.")
    return {"name": scene.name, "table": scene.table is not None, "obstacles": out}


def load_scene(path: str | os.PathLike[str]) -> Scene:
    """Read a scene file (``.json`` or ``.toml``).

    Raises:
        SceneFileError: missing, empty or malformed file.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneFileError(f"{path}: no such scene file.")
    text = path.read_text()
    if not text.strip():
        raise SceneFileError(f"{path}: the scene file is empty; it needs at least 'obstacles = []'.")
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        elif path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            raise SceneFileError(f"{path}: unknown scene file type; use .json or .toml.")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise SceneFileError(f"{path}: malformed scene file ({exc}).") from exc
    return scene_from_dict(data, source=str(path))


def save_scene(scene: Scene, path: str | os.PathLike[str]) -> None:
    """Write a scene as JSON (atomically)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(scene_to_dict(scene), indent=2))
    os.replace(tmp, path)
