"""Robot and scene containers (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from bayeskino.containers._validate import check, frozen_array
from bayeskino.errors import ValidationError

__all__ = ["Obstacle", "RobotSpec", "Scene", "is_closed_mesh"]


@dataclass(frozen=True, slots=True, eq=False)
class RobotSpec:
    """Numpy-only description of a serial arm, parsed from its URDF.

    The kinematic chain is ``base -> joint_1 -> ... -> joint_J -> fixed tool frames``. Link ``l``
    (``l = 0`` is the base) has pose ``T_base_link[l]``; FK returns all ``L = J + 1 + n_fixed``
    link frames in the order of ``link_names``.

    Attributes:
        name: robot name from the URDF.
        urdf: the URDF text (the single source of truth).
        joint_names: (J,) actuated joint names in chain order.
        link_names: (L,) link names: base, one child link per joint, then fixed frames.
        joint_origins: (J, 4, 4) parent-to-child transform of each joint at q = 0.
        fixed_origins: (L - J - 1, 4, 4) transforms of the fixed frames after the last joint,
            each relative to the previous frame in ``link_names``.
        q_min, q_max: (J,) position limits in rad (``-inf``/``inf`` for continuous joints).
        continuous: (J,) bool, joint without position limit.
        qd_max: (J,) velocity limits, rad/s.
        qdd_max: (J,) acceleration limits, rad/s^2 (a documented choice, see the URDF comment).
        effort_max: (J,) torque limits, N m.
        capsule_link: (C,) index into ``link_names`` of each collision capsule.
        capsule_a, capsule_b: (C, 3) capsule segment end points in the link frame, m.
        capsule_radius: (C,) capsule radii, m.
        ee_link: name of the tool frame used as end effector.
        joint_axes: (J, 3) unit rotation axis of each joint in its child link frame; None means
            +z for every joint (the Gen3 convention).
    """

    name: str
    urdf: str
    joint_names: tuple[str, ...]
    link_names: tuple[str, ...]
    joint_origins: np.ndarray
    fixed_origins: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    continuous: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    effort_max: np.ndarray
    capsule_link: np.ndarray
    capsule_a: np.ndarray
    capsule_b: np.ndarray
    capsule_radius: np.ndarray
    ee_link: str
    joint_axes: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "link_names", tuple(self.link_names))
        j = len(self.joint_names)
        check(j >= 1, self, "a robot needs at least one joint.")
        frozen_array(self, "joint_origins", self.joint_origins, shape=(j, 4, 4))
        n_fixed = len(self.link_names) - j - 1
        check(n_fixed >= 0, self, "link_names must hold the base, one link per joint and the fixed frames.")
        frozen_array(self, "fixed_origins", np.reshape(self.fixed_origins, (n_fixed, 4, 4)), shape=(n_fixed, 4, 4))
        frozen_array(self, "q_min", self.q_min, shape=(j,), finite=False)
        frozen_array(self, "q_max", self.q_max, shape=(j,), finite=False)
        frozen_array(self, "continuous", self.continuous, shape=(j,), dtype=bool)
        for n in ("qd_max", "qdd_max", "effort_max"):
            arr = frozen_array(self, n, getattr(self, n), shape=(j,))
            check(bool(np.all(arr > 0)), self, f"{n} must be positive.")
        check(bool(np.all(self.q_min < self.q_max)), self, "q_min must be below q_max for every joint.")
        c = len(np.atleast_1d(self.capsule_link))
        frozen_array(self, "capsule_link", self.capsule_link, shape=(c,), dtype=np.int64)
        frozen_array(self, "capsule_a", self.capsule_a, shape=(c, 3))
        frozen_array(self, "capsule_b", self.capsule_b, shape=(c, 3))
        r = frozen_array(self, "capsule_radius", self.capsule_radius, shape=(c,))
        check(bool(np.all(r > 0)), self, "capsule radii must be positive.")
        check(self.ee_link in self.link_names, self, f"ee_link {self.ee_link!r} is not one of link_names.")
        axes = np.tile([0.0, 0.0, 1.0], (j, 1)) if self.joint_axes is None else self.joint_axes
        axes = frozen_array(self, "joint_axes", axes, shape=(j, 3))
        check(bool(np.allclose(np.linalg.norm(axes, axis=1), 1.0)), self, "joint_axes must be unit vectors.")

    @property
    def num_joints(self) -> int:
        """Number of actuated joints J."""
        return len(self.joint_names)

    @property
    def ee_index(self) -> int:
        """Index of ``ee_link`` in ``link_names``."""
        return self.link_names.index(self.ee_link)

    def sampling_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Finite (J,) bounds for random configurations: the limits, or ±π for continuous joints."""
        lo = np.where(self.continuous, -np.pi, self.q_min)
        hi = np.where(self.continuous, np.pi, self.q_max)
        return lo, hi


def is_closed_mesh(faces: np.ndarray) -> bool:
    """Whether a triangle mesh is closed and consistently oriented (watertight, winding-consistent).

    Every directed edge ``(i, j)`` must occur exactly once and its reverse ``(j, i)`` exactly
    once: each edge is shared by two faces that traverse it in opposite directions. The
    collision checkers treat such a mesh as the solid it bounds, any other as a surface.

    Args:
        faces: (F, 3) int vertex indices.

    Returns:
        True for a closed, consistently oriented mesh.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not len(f):
        return False
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = int(f.max()) + 1
    key = edges[:, 0] * n + edges[:, 1]
    if len(np.unique(key)) != len(key):
        return False
    return bool(np.all(np.isin(edges[:, 1] * n + edges[:, 0], key)))


@dataclass(frozen=True, slots=True, eq=False)
class Obstacle:
    """A rigid obstacle in the world (robot base) frame.

    Attributes:
        kind: ``"sphere"`` (size[0] = radius), ``"box"`` (size = full edge lengths), or
            ``"mesh"`` (``vertices``/``faces`` in the obstacle frame).
        pose: (4, 4) world-from-obstacle transform, m.
        size: (3,) see ``kind``.
        name: free label.
        vertices: (V, 3) mesh vertices or None.
        faces: (F, 3) int mesh faces or None.
    """

    kind: Literal["sphere", "box", "mesh"]
    pose: np.ndarray
    size: np.ndarray
    name: str = ""
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None

    def __post_init__(self) -> None:
        check(self.kind in ("sphere", "box", "mesh"), self, f"kind must be sphere, box or mesh, got {self.kind!r}.")
        pose = frozen_array(self, "pose", self.pose, shape=(4, 4))
        check(np.allclose(pose[3], [0, 0, 0, 1]), self, "pose must be a homogeneous transform (last row 0 0 0 1).")
        size = frozen_array(self, "size", self.size, shape=(3,))
        if self.kind in ("sphere", "box"):
            check(bool(np.all(size[: 1 if self.kind == "sphere" else 3] > 0)), self, "sizes must be positive.")
        if self.kind == "mesh":
            check(self.vertices is not None and self.faces is not None, self, "a mesh needs vertices and faces.")
        if self.vertices is not None:
            frozen_array(self, "vertices", self.vertices, shape=(None, 3))
        if self.faces is not None:
            frozen_array(self, "faces", self.faces, shape=(None, 3), dtype=np.int64)

    @property
    def position(self) -> np.ndarray:
        """(3,) centre of the obstacle in the world frame, m (for a mesh: its frame's origin)."""
        return self.pose[:3, 3]

    @property
    def world_vertices(self) -> np.ndarray:
        """(V, 3) a mesh's vertices in the world frame (mapped through its pose), m.

        Raises:
            ValidationError: the obstacle is not a mesh.
        """
        check(self.kind == "mesh" and self.vertices is not None, self, f"{self.name!r} is a {self.kind}, not a mesh.")
        return self.vertices @ self.pose[:3, :3].T + self.pose[:3, 3]

    @property
    def is_solid(self) -> bool:
        """Spheres, boxes and closed meshes (:func:`is_closed_mesh`) are solids; an open mesh is a surface."""
        return self.kind != "mesh" or is_closed_mesh(self.faces)  # type: ignore[arg-type]

    @staticmethod
    def sphere(center: np.ndarray, radius: float, name: str = "") -> Obstacle:
        """A sphere of ``radius`` (m) centred at ``center`` (3,) m."""
        pose = np.eye(4)
        pose[:3, 3] = center
        return Obstacle("sphere", pose, np.array([radius, radius, radius], float), name)

    @staticmethod
    def box(center: np.ndarray, extents: np.ndarray, name: str = "") -> Obstacle:
        """An axis-aligned box centred at ``center`` (3,) with full edge lengths ``extents`` (3,), m."""
        pose = np.eye(4)
        pose[:3, 3] = center
        return Obstacle("box", pose, np.asarray(extents, float), name)

    @staticmethod
    def mesh(vertices: np.ndarray, faces: np.ndarray, pose: np.ndarray | None = None, name: str = "") -> Obstacle:
        """A triangle mesh, ``vertices`` (V, 3) m and ``faces`` (F, 3) int in the obstacle frame, placed by ``pose``.

        ``size`` is set to the extents of the vertices' axis-aligned bounds in the obstacle frame
        (informative; the checkers read the triangles). A closed, consistently oriented mesh is
        a solid for the collision checkers, an open one a surface.

        Args:
            vertices: (V, 3) vertex positions in the obstacle frame, m.
            faces: (F, 3) vertex indices, counter-clockwise seen from outside.
            pose: (4, 4) world-from-obstacle transform; default identity.
            name: free label.
        """
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(faces, dtype=np.int64)
        if not (v.ndim == 2 and v.shape[1] == 3 and len(v) >= 3 and np.all(np.isfinite(v))):
            raise ValidationError(f"Obstacle.mesh: needs (V >= 3, 3) finite vertices, got shape {v.shape}.")
        if not (f.ndim == 2 and f.shape[1] == 3 and len(f) >= 1):
            raise ValidationError(f"Obstacle.mesh: needs (F >= 1, 3) faces, got shape {f.shape}.")
        if not (f.min() >= 0 and f.max() < len(v)):
            raise ValidationError(f"Obstacle.mesh: face indices must lie in [0, {len(v)}).")
        return Obstacle("mesh", np.eye(4) if pose is None else pose, np.ptp(v, axis=0), name, v, f)


@dataclass(frozen=True, slots=True, eq=False)
class Scene:
    """Obstacles around the robot. The table is a box kept apart so it can be toggled.

    Attributes:
        obstacles: the obstacles other than the table.
        table: the table box, or None for free space.
        name: free label.
    """

    obstacles: tuple[Obstacle, ...] = field(default_factory=tuple)
    table: Obstacle | None = None
    name: str = ""

    def __post_init__(self) -> None:
        obs = tuple(self.obstacles)
        for o in obs:
            check(isinstance(o, Obstacle), self, f"obstacles must be Obstacle values, got {type(o).__name__}.")
        object.__setattr__(self, "obstacles", obs)
        check(self.table is None or isinstance(self.table, Obstacle), self, "table must be an Obstacle or None.")

    @property
    def all_obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles plus the table (if any)."""
        return self.obstacles + ((self.table,) if self.table is not None else ())

    def with_obstacles(self, extra: tuple[Obstacle, ...], name: str | None = None) -> Scene:
        """A new scene with ``extra`` obstacles added."""
        return Scene(self.obstacles + tuple(extra), self.table, self.name if name is None else name)
