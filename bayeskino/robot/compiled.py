"""The planner's callables on the compiled kernels of :mod:`bayeskino.robot.kernels` (numba).

:func:`compiled_validity` and :func:`compiled_clearance` build the same callables as the numpy
path of :func:`~bayeskino.robot.validity.make_validity` and
:func:`~bayeskino.robot.validity.make_clearance`, from the same precomputed obstacle arrays
(those of :class:`~bayeskino.robot.collision.CollisionChecker`), with three differences in how
the work is done, none in the result:

* one compiled call per batch instead of tens of numpy calls (numpy's per-call overhead is
  most of the cost of the planner's batches of tens of configurations);
* a configuration's checks stop at the first pair in collision, and ``check_motion`` stops at
  the first invalid configuration of the densified path (which it makes one at a time);
* mesh obstacles still run through the numpy kernels of :mod:`bayeskino.robot.meshes`, on the
  capsule end points the compiled FK computed (for the configurations not already invalid).

Building the callables compiles the kernels in a fresh environment (20-35 s on the 2-core
machine; ``cache=True`` keeps the machine code in ``__pycache__``, so later processes load it
in about 0.3 s), so that the compilation never falls inside a planner's time limit.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bayeskino.containers.robot import RobotSpec
from bayeskino.interfaces import densify
from bayeskino.robot import kernels
from bayeskino.robot.collision import CollisionChecker
from bayeskino.robot.meshes import TriangleMesh, capsule_mesh_clearance

__all__ = ["compiled_clearance", "compiled_validity", "robot_arrays"]


def _own(x: np.ndarray, dtype: type = float) -> np.ndarray:
    """A C-contiguous, writeable array of ``x``: every kernel then sees one array type (one compilation)."""
    x = np.asarray(x, dtype)
    return x if x.flags.c_contiguous and x.flags.writeable else np.array(x, dtype, order="C")


def robot_arrays(spec: RobotSpec) -> tuple:
    """The robot tuple of :mod:`bayeskino.robot.kernels`: origins, axis kinds, Rodrigues terms, capsules, limits.

    Args:
        spec: the robot.

    Returns:
        ``(origins (L-1, 3, 4), kinds (J,) int64, rod (J, 2, 3, 3), cap_link (C,) int64,
        cap_w (C, 2, 4), q_lo (J,), q_hi (J,), n_frames)``.
    """
    nj = spec.num_joints
    origins = np.ascontiguousarray(np.concatenate([spec.joint_origins, spec.fixed_origins.reshape(-1, 4, 4)])[:, :3])
    z = np.array([0.0, 0.0, 1.0])
    kinds = np.array([1 if np.allclose(a, z) else -1 if np.allclose(a, -z) else 0 for a in spec.joint_axes], np.int64)
    rod = np.zeros((nj, 2, 3, 3))
    for j, ax in enumerate(spec.joint_axes):
        k = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
        rod[j] = k, k @ k
    n_caps = len(spec.capsule_link)
    cap_w = np.ones((n_caps, 2, 4))
    cap_w[:, 0, :3], cap_w[:, 1, :3] = spec.capsule_a, spec.capsule_b
    return (
        _own(origins),
        _own(kinds, np.int64),
        _own(rod),
        _own(spec.capsule_link, np.int64),
        _own(cap_w),
        _own(spec.q_min),
        _own(spec.q_max),
        len(spec.link_names),
    )


def _scene_arrays(checker: CollisionChecker) -> tuple:
    """The scene tuple of :func:`bayeskino.robot.kernels.collides` from a checker's precomputed arrays."""
    r, margin = checker.radius, checker.margin
    pairs = np.reshape(checker.self_pairs, (-1, 2))
    return (
        _own(np.reshape(checker._sph_c, (-1, 3))),
        _own(np.reshape(r[:, None] + checker._sph_r[None] + margin, (len(r), -1))),
        _own(np.reshape(checker._box_rot, (-1, 3, 3))),
        _own(np.reshape(checker._box_c_local, (-1, 3))),
        _own(np.reshape(checker._box_h, (-1, 3))),
        _own(np.argsort(np.reshape(checker._box_h, (-1, 3)), axis=1, kind="stable"), np.int64),
        _own(np.reshape(checker._box_mask, (len(r), -1)), bool),
        _own(r + margin),
        _own(pairs, np.int64),
        _own(r[pairs[:, 0]] + r[pairs[:, 1]] + margin),
    )


def _mesh_hits(checker: CollisionChecker, a: np.ndarray, b: np.ndarray, ok: np.ndarray) -> None:
    """Clear ``ok`` (B,) where the (B, C, 3) capsules of a still-valid configuration meet a mesh obstacle."""
    idx = np.flatnonzero(ok)
    if not idx.size:
        return
    hit = np.zeros(idx.size, bool)
    checker._mesh_block(
        np.ascontiguousarray(a[idx].transpose(2, 1, 0)), np.ascontiguousarray(b[idx].transpose(2, 1, 0)), hit
    )
    ok[idx[hit]] = False


def compiled_validity(
    spec: RobotSpec, checker: CollisionChecker, step: float
) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], bool], Callable[[np.ndarray], np.ndarray]]:
    """``(is_valid, check_motion, frame)`` on the compiled kernels; inputs already checked by the caller.

    Args:
        spec: the robot.
        checker: the scene's checker (its obstacle arrays, margin and self pairs are used).
        step: ``check_motion``'s densification step, rad.

    Returns:
        ``is_valid(q (B, J)) -> (B,) bool``, ``check_motion(q (T, J)) -> bool`` (False where q is not finite) and
        ``frame(q (B, J)) -> (B, 4, 3)``, the ``spec.ee_link`` frame (rotation columns, origin), m.
    """
    robot = robot_arrays(spec)
    scene = _scene_arrays(checker)
    meshes = bool(checker._meshes)
    n_caps, ee = len(spec.capsule_link), spec.ee_index

    def is_valid(q: np.ndarray) -> np.ndarray:
        q = _own(q)
        ok = np.empty(q.shape[0], bool)
        a, b = np.zeros((q.shape[0], n_caps, 3)), np.zeros((q.shape[0], n_caps, 3))
        kernels.valid_batch(q, robot, scene, ok, a, b)
        if meshes:
            _mesh_hits(checker, a, b, ok)
        return ok

    def check_motion(q: np.ndarray) -> bool:
        if meshes:  # the mesh kernels are numpy: densify, then one batched check
            return bool(np.all(np.isfinite(q))) and bool(np.all(is_valid(densify(q, step))))
        return bool(kernels.check_dense(_own(q), float(step), robot, scene))

    def frame(q: np.ndarray) -> np.ndarray:
        q = _own(q)
        out = np.empty((q.shape[0], 4, 3))
        kernels.ee_batch(q, robot, ee, out)
        return out

    # compile (or load from numba's cache) now: the first call must not fall inside a planner's time limit
    q0 = np.zeros((2, spec.num_joints))
    is_valid(q0), check_motion(q0), frame(q0)
    return is_valid, check_motion, frame


def compiled_clearance(
    spec: RobotSpec,
    box_items: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    spheres: tuple[np.ndarray, np.ndarray],
    meshes: tuple[TriangleMesh, ...],
    *,
    margin: float,
    cap: float,
) -> Callable[[np.ndarray], np.ndarray]:
    """The body of :func:`~bayeskino.robot.validity.make_clearance`'s callable on the compiled kernels.

    Args:
        spec: the robot.
        box_items: per box ``(R (3, 3), centre (3,), half extents (3,), capsule indices)``.
        spheres: ``(centres (S, 3), radii (S,))``, m.
        meshes: the prepared mesh obstacles.
        margin: subtracted from the distances, m.
        cap: the box and mesh pairs' cap, m.

    Returns:
        ``clearance(q (B, J) finite) -> (B,)`` m, as ``make_clearance`` defines it.
    """
    robot = robot_arrays(spec)
    radius = _own(spec.capsule_radius)
    n_caps = radius.size
    rot = _own(np.reshape([it[0] for it in box_items], (-1, 3, 3)))
    centre = _own(np.reshape([it[1] for it in box_items], (-1, 3)))
    half = _own(np.reshape([it[2] for it in box_items], (-1, 3)))
    mask = np.zeros((n_caps, len(box_items)), bool)
    for k, it in enumerate(box_items):
        mask[it[3], k] = True
    sph_c = _own(np.reshape(spheres[0], (-1, 3)))
    sph_r = _own(np.reshape(spheres[1], (-1,)))

    def clearance(q: np.ndarray) -> np.ndarray:
        q = _own(q)
        out = np.empty(q.shape[0])
        a, b = np.empty((q.shape[0], n_caps, 3)), np.empty((q.shape[0], n_caps, 3))
        kernels.clearance_batch(q, robot, sph_c, sph_r, radius, rot, centre, half, mask, float(cap), out, a, b)
        if meshes:
            out = np.minimum(out, capsule_mesh_clearance(a, b, radius, meshes, cap))
        return np.minimum(out, 1e3) - margin

    clearance(np.zeros((1, spec.num_joints)))  # compile or load now, as in compiled_validity
    return clearance
