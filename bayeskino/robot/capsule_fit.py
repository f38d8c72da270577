"""A robot collision model from a URDF's link meshes: one conservative capsule per link.

bayeskino's checkers work on one capsule per link (:func:`bayeskino.kinematics.parse_urdf`
reads them from ``<collision>`` elements named ``<link>_capsule``, ``<link>_capsule_cap_a`` and
``<link>_capsule_cap_b``). A URDF that describes its links by meshes (``<mesh filename=...>``,
also boxes, cylinders and spheres) is turned into one that carries such capsules:

1. every collision (or visual) geometry of a link is read into points in the link frame
   (meshes with trimesh, STL/OBJ/PLY/DAE...; primitives as circumscribing polyhedra, so the
   points' convex hull contains the primitive);
2. :func:`fit_capsule` fits a capsule containing all of them: for an axis direction, the
   axis line through the centre of the smallest circle enclosing the points projected across
   it, then the radius (at least that circle's) and the segment that minimise the volume while
   every point stays inside; the direction is the best of six candidates (the three principal
   axes of the points and the link frame's x, y, z), refined by tilting it in shrinking steps.
   A capsule is convex, so it contains the points' convex hull and with it the mesh: the fit
   is conservative by construction (tested), not minimal. Volume over mesh volume in the
   tests: 1.20 for a 0.04 x 0.24 m cylinder, 1.61 for a stubby 0.06 x 0.1 m one, 1.84 for a
   0.06 x 0.06 x 0.3 m box (a square prism needs at least pi/2).

:func:`capsule_urdf` returns the URDF text with the capsules in place of the link's old
collision elements (visuals are kept), :func:`spec_from_mesh_urdf` the parsed
:class:`~bayeskino.containers.RobotSpec` that :class:`~bayeskino.robot.CollisionChecker` uses.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import RobotError
from bayeskino.kinematics import parse_urdf, rpy_to_rotation

__all__ = ["CapsuleFit", "capsule_urdf", "fit_capsule", "link_points", "spec_from_mesh_urdf"]

#: Sides of the polygons that stand in for cylinders and spheres (circumscribed: conservative).
_SIDES = 32

_CAPSULE_ROLES = ("capsule", "capsule_cap_a", "capsule_cap_b")


class CapsuleFit(NamedTuple):
    """A capsule fitted around points.

    Attributes:
        a, b: (3,) segment end points in the points' frame, m.
        radius: capsule radius, m.
        volume: capsule volume, m^3.
        hull_volume: volume of the points' convex hull, m^3 (0 when flat).
    """

    a: np.ndarray
    b: np.ndarray
    radius: float
    volume: float
    hull_volume: float


def _capsule_volume(radius: np.ndarray, length: np.ndarray) -> np.ndarray:
    return np.pi * radius**2 * length + 4.0 / 3.0 * np.pi * radius**3


def _circle2(p: np.ndarray) -> tuple[np.ndarray, float]:
    """Smallest circle through 1-3 points (2D): centre (2,), radius."""
    if len(p) == 1:
        return p[0], 0.0
    if len(p) == 2:
        c = 0.5 * (p[0] + p[1])
        return c, float(np.linalg.norm(p[0] - c))
    (ax, ay), (bx, by), (cx, cy) = p
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if abs(d) < 1e-18:  # collinear: the circle on the farthest pair
        pairs = [(0, 1), (0, 2), (1, 2)]
        i, j = max(pairs, key=lambda ij: np.linalg.norm(p[ij[0]] - p[ij[1]]))
        return _circle2(p[[i, j]])
    ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / d
    uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / d
    c = np.array([ux, uy])
    return c, float(np.linalg.norm(p[0] - c))


def _min_circle(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Smallest enclosing circle of (N, 2) points (Welzl's algorithm, iterative; unique result)."""
    p = points[np.random.default_rng(0).permutation(len(points))]  # order only: the circle is unique
    tol = 1e-12
    c, r = p[0], 0.0
    for i in range(1, len(p)):
        if np.linalg.norm(p[i] - c) <= r + tol:
            continue
        c, r = p[i], 0.0
        for j in range(i):
            if np.linalg.norm(p[j] - c) <= r + tol:
                continue
            c, r = _circle2(p[[i, j]])
            for k in range(j):
                if np.linalg.norm(p[k] - c) > r + tol:
                    c, r = _circle2(p[[i, j, k]])
    # Cover the tolerance: every point within r exactly.
    return c, float(max(r, np.linalg.norm(points - c, axis=1).max()))


def _fit_along(points: np.ndarray, u: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Best capsule with axis direction ``u`` (unit): volume, a, b, radius."""
    helper = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    centre2, r0 = _min_circle(np.stack([points @ e1, points @ e2], axis=1))
    origin = centre2[0] * e1 + centre2[1] * e2
    t = (points - origin) @ u
    rho2 = np.sum((points - origin - t[:, None] * u) ** 2, axis=1)
    r0 = max(r0, float(np.sqrt(rho2.max())))
    # A larger radius can shorten the segment (a cube wants a near-sphere); search r in
    # [r0, the radius of the smallest sphere on the axis], finely near r0.
    ts = np.sqrt(np.maximum(r0**2 - rho2, 0.0))
    span = max(float((t + ts).max() - (t - ts).min()), 0.0)
    radii = r0 + np.concatenate([[0.0], np.geomspace(1e-6, 1.0, 199)]) * (0.5 * span + 1e-12)
    s = np.sqrt(np.maximum(radii[:, None] ** 2 - rho2[None], 0.0))  # (R, N)
    t_hi = (t[None] - s).max(axis=1)  # the segment must reach every point's lower cap limit...
    t_lo = (t[None] + s).min(axis=1)  # ...and start before its upper one
    length = np.maximum(t_hi - t_lo, 0.0)
    vol = _capsule_volume(radii, length)
    k = int(np.argmin(vol))
    lo, hi = (t_lo[k], t_hi[k]) if t_hi[k] >= t_lo[k] else ((t_lo[k] + t_hi[k]) / 2,) * 2
    return float(vol[k]), origin + lo * u, origin + hi * u, float(radii[k])


def fit_capsule(points: np.ndarray, *, padding: float = 0.0) -> CapsuleFit:
    """A capsule that contains every point (so their convex hull), of small volume.

    Args:
        points: (N, 3) points, m (e.g. a link mesh's vertices in the link frame).
        padding: added to the radius, m (>= 0).

    Returns:
        The capsule (see the module docstring for the method).

    Raises:
        RobotError: fewer than one point, or non-finite points.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(p) or not np.all(np.isfinite(p)):
        raise RobotError("fit_capsule needs at least one finite 3-D point.")
    if not (np.isfinite(padding) and padding >= 0):
        raise RobotError(f"padding must be a distance >= 0 m, got {padding}.")
    hull_volume = 0.0
    try:
        hull = ConvexHull(p)
        p, hull_volume = p[hull.vertices], float(hull.volume)
    except (QhullError, ValueError):  # flat or too few points: use them all
        pass
    centred = p - p.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    axes = np.concatenate([vt.reshape(-1, 3), np.eye(3)])
    dirs = [u / np.linalg.norm(u) for u in axes]
    fits = [_fit_along(p, u) for u in dirs]
    k = int(np.argmin([f[0] for f in fits]))
    best, u = fits[k], dirs[k]
    # Refine the direction: tilt it about two perpendicular axes by shrinking steps.
    for step in (0.2, 0.07, 0.02, 0.007, 0.002):
        improved = True
        while improved:
            improved = False
            e1 = np.cross(u, np.eye(3)[int(np.argmin(np.abs(u)))])
            e1 /= np.linalg.norm(e1)
            for tilt in (e1, np.cross(u, e1), -e1, -np.cross(u, e1)):
                cand = np.cos(step) * u + np.sin(step) * tilt
                fit = _fit_along(p, cand)
                if fit[0] < best[0] * (1 - 1e-9):
                    best, u, improved = fit, cand, True
                    break
    _, a, b, r = best
    r += padding
    return CapsuleFit(a, b, r, float(_capsule_volume(np.float64(r), np.linalg.norm(b - a))), hull_volume)


# --- URDF ------------------------------------------------------------------------------------


def _resolve(filename: str, base_dir: Path, package_dirs: Mapping[str, str | os.PathLike[str]]) -> Path:
    if filename.startswith("package://"):
        pkg, _, rel = filename[len("package://") :].partition("/")
        if pkg not in package_dirs:
            raise RobotError(f"mesh {filename!r}: pass package_dirs={{{pkg!r}: <the package's directory>}}.")
        return Path(package_dirs[pkg]) / rel
    if filename.startswith("file://"):
        return Path(filename[len("file://") :])
    path = Path(filename)
    return path if path.is_absolute() else base_dir / path


def _geometry_points(geom: ET.Element, where: str, base_dir: Path, package_dirs: Mapping) -> np.ndarray:
    """Points (N, 3) in the geometry's own frame whose convex hull contains the geometry."""
    import trimesh

    mesh_el, box, cyl, sph = (geom.find(t) for t in ("mesh", "box", "cylinder", "sphere"))
    if mesh_el is not None:
        path = _resolve(mesh_el.get("filename", ""), base_dir, package_dirs)
        if not path.is_file():
            raise RobotError(f"{where}: mesh file {path} not found.")
        try:
            mesh = trimesh.load(str(path), force="mesh")
        except Exception as exc:  # trimesh raises many types for corrupt files
            raise RobotError(f"{where}: trimesh cannot read {path} ({type(exc).__name__}: {exc}).") from exc
        v = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=float).reshape(-1, 3)
        if not len(v):
            raise RobotError(f"{where}: mesh file {path} has no vertices.")
        scale = np.array([float(x) for x in mesh_el.get("scale", "1 1 1").split()])
        return v * np.broadcast_to(scale, (3,))
    if box is not None:
        size = np.array([float(x) for x in box.get("size", "").split()])
        if size.shape != (3,):
            raise RobotError(f"{where}: <box size> needs 3 numbers.")
        return 0.5 * size * np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T
    if cyl is not None:
        r, h = float(cyl.get("radius", "nan")), float(cyl.get("length", "nan"))
        ang = np.linspace(0, 2 * np.pi, _SIDES, endpoint=False)
        ring = r / np.cos(np.pi / _SIDES) * np.stack([np.cos(ang), np.sin(ang)], axis=1)  # circumscribed polygon
        return np.concatenate([np.c_[ring, np.full(_SIDES, -h / 2)], np.c_[ring, np.full(_SIDES, h / 2)]])
    if sph is not None:
        r = float(sph.get("radius", "nan"))
        ico = trimesh.creation.icosphere(subdivisions=2)
        inner = np.abs(np.einsum("fi,fi->f", ico.face_normals, ico.triangles[:, 0])).min()
        return ico.vertices * (r / inner)  # every face at least r from the centre
    raise RobotError(f"{where}: unsupported geometry; use mesh, box, cylinder or sphere.")


def _origin(el: ET.Element | None) -> np.ndarray:
    t = np.eye(4)
    if el is not None:
        t[:3, :3] = rpy_to_rotation(np.array([float(x) for x in el.get("rpy", "0 0 0").split()]))
        t[:3, 3] = [float(x) for x in el.get("xyz", "0 0 0").split()]
    return t


def _is_capsule(el: ET.Element) -> bool:
    name = el.get("name", "")
    return any(name == r or name.endswith("_" + r) for r in _CAPSULE_ROLES)


def _read(urdf: str | os.PathLike[str], base_dir: str | os.PathLike[str] | None) -> tuple[ET.Element, Path]:
    text, base = str(urdf), Path(base_dir) if base_dir is not None else Path.cwd()
    if not text.lstrip().startswith("<"):
        path = Path(urdf)
        if not path.is_file():
            raise RobotError(f"{path}: no such URDF file.")
        text, base = path.read_text(), Path(base_dir) if base_dir is not None else path.parent
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotError(f"URDF is not valid XML ({exc}).") from exc
    return root, base


def link_points(
    urdf: str | os.PathLike[str],
    *,
    base_dir: str | os.PathLike[str] | None = None,
    package_dirs: Mapping[str, str | os.PathLike[str]] | None = None,
    geometry: Literal["collision", "visual", "any"] = "any",
) -> dict[str, np.ndarray]:
    """The points of every link's geometry in the link frame.

    Args:
        urdf: URDF text, or the path of a URDF file.
        base_dir: directory relative mesh file names start from; default the URDF file's
            directory (the working directory for text).
        package_dirs: ``{package: directory}`` for ``package://package/...`` file names.
        geometry: read ``<collision>`` elements, ``<visual>`` ones, or (``"any"``) collision
            where a link has some and visual otherwise. Existing bayeskino capsule elements are
            skipped.

    Returns:
        ``{link name: (N, 3) points, m}`` for the links that have geometry.

    Raises:
        RobotError: bad XML, missing or unreadable mesh files, unknown packages.
    """
    root, base = _read(urdf, base_dir)
    out = {}
    for link in root.findall("link"):
        name = link.get("name", "")
        cols = [c for c in link.findall("collision") if not _is_capsule(c)]
        kinds = {"collision": cols, "visual": link.findall("visual"), "any": cols or link.findall("visual")}
        pts = []
        for el in kinds[geometry]:
            geom = el.find("geometry")
            if geom is None:
                continue
            p = _geometry_points(geom, f"link {name!r}", base, package_dirs or {})
            t = _origin(el.find("origin"))
            pts.append(p @ t[:3, :3].T + t[:3, 3])
        if pts:
            out[name] = np.concatenate(pts)
    return out


def _fmt(v: np.ndarray) -> str:
    return " ".join(f"{x:.17g}" for x in np.asarray(v, float).ravel())


def capsule_urdf(
    urdf: str | os.PathLike[str],
    *,
    base_dir: str | os.PathLike[str] | None = None,
    package_dirs: Mapping[str, str | os.PathLike[str]] | None = None,
    geometry: Literal["collision", "visual", "any"] = "any",
    padding: float = 0.0,
) -> tuple[str, dict[str, CapsuleFit]]:
    """The URDF with one fitted capsule per link that has geometry (see the module docstring).

    Each such link loses its non-capsule ``<collision>`` elements and gains
    ``<link>_capsule`` (a cylinder along the segment) and ``<link>_capsule_cap_a/_b`` (spheres
    at its ends), which :func:`~bayeskino.kinematics.parse_urdf` reads. Links that already
    carry bayeskino capsules keep them. Arguments as in :func:`link_points`; ``padding`` (m)
    is added to every radius.

    Returns:
        ``(urdf text, {link name: CapsuleFit})``.
    """
    points = link_points(urdf, base_dir=base_dir, package_dirs=package_dirs, geometry=geometry)
    root, _ = _read(urdf, base_dir)
    fits = {}
    for link in root.findall("link"):
        name = link.get("name", "")
        if name not in points or any(_is_capsule(c) for c in link.findall("collision")):
            continue
        fit = fit_capsule(points[name], padding=padding)
        fits[name] = fit
        for c in link.findall("collision"):
            link.remove(c)
        axis = fit.b - fit.a
        length = float(np.linalg.norm(axis))
        z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
        # x horizontal (no z component): pitch stays off +-pi/2, no gimbal lock in the rpy.
        x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 1.0 - 1e-12 else np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        rpy = Rotation.from_matrix(np.stack([x, np.cross(z, x), z], axis=1)).as_euler("xyz")
        parts = [
            ("capsule", 0.5 * (fit.a + fit.b), rpy, f'<cylinder radius="{fit.radius:.17g}" length="{length:.17g}"/>'),
            ("capsule_cap_a", fit.a, np.zeros(3), f'<sphere radius="{fit.radius:.17g}"/>'),
            ("capsule_cap_b", fit.b, np.zeros(3), f'<sphere radius="{fit.radius:.17g}"/>'),
        ]
        for role, xyz, ang, shape in parts:
            link.append(
                ET.fromstring(
                    f'<collision name="{name}_{role}"><origin xyz="{_fmt(xyz)}" rpy="{_fmt(ang)}"/>'
                    f"<geometry>{shape}</geometry></collision>"
                )
            )
    return ET.tostring(root, encoding="unicode"), fits


def spec_from_mesh_urdf(
    urdf: str | os.PathLike[str],
    *,
    ee_link: str,
    default_acceleration: float | None = None,
    base_dir: str | os.PathLike[str] | None = None,
    package_dirs: Mapping[str, str | os.PathLike[str]] | None = None,
    geometry: Literal["collision", "visual", "any"] = "any",
    padding: float = 0.0,
) -> RobotSpec:
    """A :class:`RobotSpec` whose capsules are fitted to the URDF's link meshes.

    :func:`capsule_urdf`, then :func:`~bayeskino.kinematics.parse_urdf` (``ee_link`` and
    ``default_acceleration`` are its arguments; the spec's ``urdf`` is the capsule URDF).

    Returns:
        The robot, ready for :class:`~bayeskino.robot.CollisionChecker` and ``make_validity``.
    """
    text, _ = capsule_urdf(urdf, base_dir=base_dir, package_dirs=package_dirs, geometry=geometry, padding=padding)
    return parse_urdf(text, ee_link=ee_link, default_acceleration=default_acceleration)
