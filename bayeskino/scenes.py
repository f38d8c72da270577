"""Scenes: the bartender workcell and a hand-writable scene file format (numpy only).

A scene file is JSON (``.json``) or TOML (``.toml``)::

    name = "two spheres and a jug"
    table = true                       # the bartender table (default true)

    [[obstacles]]
    kind = "sphere"
    center = [0.45, -0.1, 0.35]        # m, robot base frame
    radius = 0.08

    [[obstacles]]
    kind = "box"
    center = [0.3, 0.4, 0.2]
    extents = [0.1, 0.1, 0.4]          # full edge lengths, m
    rpy = [0.0, 0.0, 0.3]              # optional orientation, see below

    [[obstacles]]
    kind = "mesh"
    file = "jug.stl"                   # STL, OBJ or PLY; relative to the scene file
    scale = 0.001                      # optional: one factor or [sx, sy, sz] (mm -> m here)
    position = [0.45, -0.25, 0.0]      # where the file's origin goes, m (default [0, 0, 0])
    quaternion = [1.0, 0.0, 0.0, 0.0]  # optional orientation, see below
    solid = true                       # default: the mesh must be closed (see below)

The JSON form has the same keys (``{"name": ..., "table": true, "obstacles": [...]}``).

Orientation (boxes and meshes, optional, at most one of the two): ``rpy`` is URDF's fixed-axis
roll/pitch/yaw in rad, ``R = Rz(yaw) Ry(pitch) Rx(roll)``; ``quaternion`` is ``[w, x, y, z]``
(normalised on reading). A mesh's vertices are scaled in the file's own frame, then rotated and
placed at ``position``.

Mesh files are read with trimesh (a lazy import: the ``robot`` extra), vertices merged. A mesh
obstacle is the solid it bounds, so by default its mesh must be closed and consistently oriented
(:func:`~bayeskino.containers.robot.is_closed_mesh`); ``solid = false`` accepts an open mesh,
which the collision checkers then treat as a surface (a capsule wholly inside it is not a
collision). :func:`save_scene` writes each mesh obstacle's mesh next to the scene file as a
binary PLY (``<scene stem>.<obstacle name>.ply``, atomically) and refers to it by that name.
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bayeskino.containers.robot import Obstacle, Scene, is_closed_mesh
from bayeskino.errors import SceneFileError, ValidationError

__all__ = [
    "MESH_SUFFIXES",
    "TABLE_TOP_Z",
    "bartender_table",
    "load_mesh_obstacle",
    "load_scene",
    "obstacle_from_trimesh",
    "save_scene",
    "scene_from_dict",
    "scene_to_dict",
]

#: Mesh file types a scene may name (read with trimesh).
MESH_SUFFIXES = (".stl", ".obj", ".ply")

_KEYS = {
    "sphere": {"kind", "name", "center", "radius"},
    "box": {"kind", "name", "center", "extents", "rpy", "quaternion"},
    "mesh": {"kind", "name", "file", "scale", "position", "rpy", "quaternion", "solid"},
}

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


def _vec3(entry: dict[str, Any], key: str, where: str, *, unit: str = "metres") -> np.ndarray:
    if key not in entry:
        raise SceneFileError(f"{where}: missing '{key}' (a list of 3 numbers in {unit}).")
    try:
        v = np.asarray(entry[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise SceneFileError(f"{where}: '{key}' must be 3 numbers, got {entry[key]!r}.") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SceneFileError(f"{where}: '{key}' must be 3 finite numbers, got {entry[key]!r}.")
    return v


def _rotation(entry: dict[str, Any], where: str) -> np.ndarray:
    """(3, 3) rotation from an entry's optional ``rpy`` (rad) or ``quaternion`` (w, x, y, z); identity if neither."""
    from scipy.spatial.transform import Rotation

    if "rpy" in entry and "quaternion" in entry:
        raise SceneFileError(f"{where}: give either 'rpy' or 'quaternion', not both.")
    if "rpy" in entry:
        return Rotation.from_euler("xyz", _vec3(entry, "rpy", where, unit="rad")).as_matrix()
    if "quaternion" in entry:
        try:
            quat = np.asarray(entry["quaternion"], dtype=float)
        except (TypeError, ValueError) as exc:
            raise SceneFileError(f"{where}: 'quaternion' must be 4 numbers [w, x, y, z].") from exc
        if quat.shape != (4,) or not np.all(np.isfinite(quat)) or np.linalg.norm(quat) < 1e-9:
            raise SceneFileError(f"{where}: 'quaternion' must be 4 finite numbers [w, x, y, z], not all 0.")
        return Rotation.from_quat(quat, scalar_first=True).as_matrix()
    return np.eye(3)


def _pose(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = position
    return pose


def _scale(entry: dict[str, Any], where: str) -> np.ndarray:
    raw = entry.get("scale", 1.0)
    try:
        scale = np.broadcast_to(np.asarray(raw, dtype=float), (3,)).copy()
    except (TypeError, ValueError) as exc:
        raise SceneFileError(f"{where}: 'scale' must be one number or 3 numbers, got {raw!r}.") from exc
    if not np.all(np.isfinite(scale) & (scale > 0)):
        raise SceneFileError(f"{where}: 'scale' must be positive, got {raw!r}.")
    return scale


def obstacle_from_trimesh(
    mesh: Any, pose: np.ndarray | None = None, *, name: str = "", solid: bool = True, source: str = "mesh"
) -> Obstacle:
    """A mesh :class:`Obstacle` from a ``trimesh.Trimesh`` (or anything with ``vertices`` and ``faces``).

    Args:
        mesh: the mesh; ``vertices`` (V, 3) m in the obstacle frame, ``faces`` (F, 3) int.
        pose: (4, 4) world-from-obstacle transform, m; default identity.
        name: the obstacle's name.
        solid: require a closed, consistently oriented mesh (the checkers treat it as the solid
            it bounds); False accepts an open mesh, checked as a surface.
        source: how error messages name the mesh.

    Returns:
        The obstacle (vertices and faces copied).

    Raises:
        SceneFileError: no triangles, non-finite vertices, or (with ``solid``) an open mesh.
    """
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=float).reshape(-1, 3)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    return _mesh_obstacle(vertices, faces, pose, name=name, solid=solid, source=source)


def _mesh_obstacle(
    vertices: np.ndarray, faces: np.ndarray, pose: np.ndarray | None, *, name: str, solid: bool, source: str
) -> Obstacle:
    """The checks of :func:`obstacle_from_trimesh` on plain arrays."""
    if len(faces) == 0 or len(vertices) < 3:
        raise SceneFileError(
            f"{source}: the mesh has no triangles; check the file (empty, corrupt, or a point cloud?)."
        )
    if not np.all(np.isfinite(vertices)):
        raise SceneFileError(f"{source}: the mesh has NaN or infinite vertices.")
    if solid and not is_closed_mesh(faces):
        raise SceneFileError(
            f"{source}: the mesh is not closed (watertight with consistently oriented faces), so it bounds "
            "no solid; repair it (e.g. trimesh's fill_holes and fix_normals) or set solid = false to check "
            "it as a surface."
        )
    try:
        return Obstacle.mesh(vertices, faces, pose, name)
    except ValidationError as exc:
        raise SceneFileError(f"{source}: {exc}") from exc


def load_mesh_obstacle(
    path: str | os.PathLike[str],
    pose: np.ndarray | None = None,
    *,
    scale: float | np.ndarray = 1.0,
    name: str = "",
    solid: bool = True,
) -> Obstacle:
    """Read a mesh file (STL, OBJ or PLY) with trimesh into a mesh :class:`Obstacle`.

    Args:
        path: the mesh file.
        pose: (4, 4) world-from-mesh transform, m; default identity.
        scale: factor (or (3,) factors) applied to the file's vertices, in its own frame.
        name: the obstacle's name.
        solid: see :func:`obstacle_from_trimesh`.

    Returns:
        The obstacle, vertices in m (after ``scale``) in the mesh frame.

    Raises:
        SceneFileError: missing file, unknown type, unreadable, empty or (with ``solid``) open mesh.
    """
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise SceneFileError(f"{path}: unknown mesh file type; use one of {', '.join(MESH_SUFFIXES)}.")
    if not path.is_file():
        raise SceneFileError(f"{path}: no such mesh file.")
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - trimesh is in the robot extra
        raise SceneFileError(f"{path}: reading mesh files needs trimesh (pip install 'bayeskino[robot]').") from exc
    try:
        mesh = trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise SceneFileError(f"{path}: trimesh cannot read this mesh ({type(exc).__name__}: {exc}).") from exc
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=float).reshape(-1, 3)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    scale = np.broadcast_to(np.asarray(scale, dtype=float), (3,))
    if np.prod(scale) < 0:  # a mirroring scale turns the faces inside out
        faces = faces[:, ::-1]
    return _mesh_obstacle(vertices * scale, faces, pose, name=name, solid=solid, source=str(path))


def scene_from_dict(
    data: dict[str, Any], *, source: str = "<dict>", base_dir: str | os.PathLike[str] | None = None
) -> Scene:
    """Build a :class:`Scene` from the parsed file content (see the module docstring).

    Args:
        data: the parsed file.
        source: how error messages name the file.
        base_dir: directory that relative mesh ``file`` paths start from; default the working
            directory (:func:`load_scene` passes the scene file's directory).

    Raises:
        SceneFileError: missing or unknown keys, unknown kinds, non-positive sizes, bad meshes.
    """
    if not isinstance(data, dict):
        raise SceneFileError(f"{source}: the top level must be a table/object with an 'obstacles' list.")
    unknown = set(data) - {"name", "table", "obstacles"}
    if unknown:
        raise SceneFileError(f"{source}: unknown keys {sorted(unknown)}; allowed are name, table, obstacles.")
    obstacles_raw = data.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise SceneFileError(f"{source}: 'obstacles' must be a list.")
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    obstacles = []
    for i, entry in enumerate(obstacles_raw):
        where = f"{source}: obstacles[{i}]"
        if not isinstance(entry, dict) or "kind" not in entry:
            raise SceneFileError(f"{where}: each obstacle needs a 'kind' (sphere, box or mesh).")
        kind = entry["kind"]
        if kind not in _KEYS:
            raise SceneFileError(f"{where}: unknown kind {kind!r}; use 'sphere', 'box' or 'mesh'.")
        bad = set(entry) - _KEYS[kind]
        if bad:
            hint = " (a mesh is placed by 'position', where the file's origin goes)" if "center" in bad else ""
            raise SceneFileError(
                f"{where}: unknown keys {sorted(bad)} for a {kind}{hint}; allowed are {sorted(_KEYS[kind])}."
            )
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
                pose = _pose(_rotation(entry, where), _vec3(entry, "center", where))
                obstacles.append(Obstacle("box", pose, ext, name))
            else:
                if not isinstance(entry.get("file"), str) or not entry["file"]:
                    raise SceneFileError(f"{where}: a mesh needs 'file', the path of an STL, OBJ or PLY file.")
                solid = entry.get("solid", True)
                if not isinstance(solid, bool):
                    raise SceneFileError(f"{where}: 'solid' must be true or false.")
                position = _vec3(entry, "position", where) if "position" in entry else np.zeros(3)
                pose = _pose(_rotation(entry, where), position)
                try:
                    obstacles.append(
                        load_mesh_obstacle(
                            base / entry["file"], pose, scale=_scale(entry, where), name=name, solid=solid
                        )
                    )
                except SceneFileError as exc:
                    raise SceneFileError(f"{where}: {exc}") from exc
        except ValidationError as exc:
            if isinstance(exc, SceneFileError):
                raise
            raise SceneFileError(f"{where}: {exc}") from exc
    table = data.get("table", True)
    if not isinstance(table, bool):
        raise SceneFileError(f"{source}: 'table' must be true or false.")
    return Scene(tuple(obstacles), bartender_table() if table else None, str(data.get("name", "")))


def _orientation(o: Obstacle) -> dict[str, Any]:
    """``{}`` for an unrotated obstacle, else its ``quaternion`` (w, x, y, z)."""
    from scipy.spatial.transform import Rotation

    rot = o.pose[:3, :3]
    if np.allclose(rot, np.eye(3), atol=1e-15):
        return {}
    return {"quaternion": Rotation.from_matrix(rot).as_quat(canonical=True, scalar_first=True).tolist()}


def scene_to_dict(scene: Scene, *, mesh_files: Mapping[int, str] | None = None) -> dict[str, Any]:
    """The file form of a scene (inverse of :func:`scene_from_dict`).

    Args:
        scene: the scene.
        mesh_files: for each mesh obstacle, by its index in ``scene.obstacles``, the file name the
            entry refers to (its mesh must be written there, in the obstacle frame, unscaled;
            :func:`save_scene` does both).

    Raises:
        SceneFileError: a mesh obstacle without an entry in ``mesh_files``.
    """
    mesh_files = dict(mesh_files or {})
    out: list[dict[str, Any]] = []
    for i, o in enumerate(scene.obstacles):
        if o.kind == "sphere":
            out.append({"kind": "sphere", "name": o.name, "center": o.position.tolist(), "radius": float(o.size[0])})
        elif o.kind == "box":
            entry = {"kind": "box", "name": o.name, "center": o.position.tolist(), "extents": o.size.tolist()}
            out.append(entry | _orientation(o))
        else:
            if i not in mesh_files:
                raise SceneFileError(
                    f"obstacle {o.name!r}: a mesh's file form names a mesh file; use save_scene (which writes "
                    "it next to the scene file) or pass mesh_files={index: file name}."
                )
            entry = {"kind": "mesh", "name": o.name, "file": mesh_files[i], "position": o.position.tolist()}
            entry |= _orientation(o)
            if not o.is_solid:
                entry["solid"] = False
            out.append(entry)
    return {"name": scene.name, "table": scene.table is not None, "obstacles": out}


def load_scene(path: str | os.PathLike[str]) -> Scene:
    """Read a scene file (``.json`` or ``.toml``); mesh files are found relative to it.

    Raises:
        SceneFileError: missing, empty or malformed file, or a bad obstacle (see :func:`scene_from_dict`).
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
    return scene_from_dict(data, source=str(path), base_dir=path.parent)


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def save_scene(scene: Scene, path: str | os.PathLike[str]) -> None:
    """Write a scene as JSON, each mesh obstacle's mesh beside it as binary PLY (all atomically).

    Mesh files are named ``<path stem>.<obstacle name>.ply`` (the name reduced to letters,
    digits, ``-`` and ``_``; ``mesh<i>`` when empty or taken) and overwritten if present. The
    meshes are written before the scene file, so a reader never sees a scene naming a missing mesh.

    Args:
        scene: the scene.
        path: the ``.json`` file to write.
    """
    path = Path(path)
    mesh_files: dict[int, str] = {}
    for i, o in enumerate(scene.obstacles):
        if o.kind != "mesh":
            continue
        stem = re.sub(r"[^A-Za-z0-9_-]+", "_", o.name).strip("_") or f"mesh{i}"
        if f"{path.stem}.{stem}.ply" in mesh_files.values():
            stem = f"mesh{i}"
        mesh_files[i] = f"{path.stem}.{stem}.ply"
        _write_atomic(path.with_name(mesh_files[i]), _ply_bytes(o))
    _write_atomic(path, json.dumps(scene_to_dict(scene, mesh_files=mesh_files), indent=2).encode())


def _ply_bytes(o: Obstacle) -> bytes:
    """Binary little-endian PLY of a mesh obstacle's vertices (float64, obstacle frame) and faces."""
    assert o.vertices is not None and o.faces is not None
    v, f = np.asarray(o.vertices, "<f8"), np.asarray(o.faces, "<i4")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment bayeskino scene mesh, m, obstacle frame\n"
        f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    faces = np.empty(len(f), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    faces["n"], faces["idx"] = 3, f
    return header.encode("ascii") + v.tobytes() + faces.tobytes()
