"""Offscreen snapshots of the simulated arm (MuJoCo renderer), and its capsules for line drawings.

Rendering uses MuJoCo's offscreen OpenGL context (EGL or OSMesa); :func:`capsule_segments`
gives the arm's capsules in world coordinates for renderer-free drawings.

MuJoCo picks its OpenGL backend from the ``MUJOCO_GL`` environment variable when it is first
imported (``egl`` for headless GPUs or Mesa's software EGL, ``osmesa`` for pure software, unset
for a desktop window system). Set it before importing :mod:`bayeskino.sim`; the paper-figure
script probes which one works.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np

from bayeskino.containers.robot import RobotSpec, Scene
from bayeskino.containers.sim import SimConfig
from bayeskino.errors import SimulationError, ValidationError
from bayeskino.sim.model import SimModel, build_model

__all__ = ["CameraView", "Decoration", "capsule_segments", "render_frames"]


@dataclass(frozen=True, slots=True)
class CameraView:
    """A free camera orbiting ``lookat`` (MuJoCo ``mjvCamera`` conventions).

    Attributes:
        lookat: (3,) point looked at, m.
        distance: distance from ``lookat``, m.
        azimuth: heading about world z, degrees (0 looks along +x, 90 along +y).
        elevation: degrees, negative looks down.
    """

    lookat: tuple[float, float, float] = (0.35, 0.0, 0.35)
    distance: float = 1.9
    azimuth: float = 215.0
    elevation: float = -18.0


@dataclass(frozen=True, slots=True)
class Decoration:
    """A purely visual primitive drawn into one frame (a prop, a goal marker...).

    Attributes:
        kind: ``"sphere"``, ``"cylinder"`` or ``"box"``.
        position: (3,) centre, m.
        size: MuJoCo geom size: sphere (r, -, -), cylinder (r, half height, -), box (half extents), m.
        rgba: colour.
        rotation: (3, 3) world-from-geom rotation (cylinder axis = its z).
    """

    kind: Literal["sphere", "cylinder", "box"]
    position: tuple[float, float, float]
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (0.1, 0.6, 0.2, 1.0)
    rotation: tuple[float, ...] = field(default=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))


_KINDS = {
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
}


def _add_geom(
    scene: mujoco.MjvScene, kind: int, size: np.ndarray, pos: np.ndarray, mat: np.ndarray, rgba: Sequence[float]
) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(
        scene.geoms[scene.ngeom],
        kind,
        np.asarray(size, float),
        np.asarray(pos, float),
        mat,
        np.asarray(rgba, np.float32),
    )
    scene.ngeom += 1


def _add_trail(scene: mujoco.MjvScene, path: np.ndarray, rgba: Sequence[float], width: float) -> None:
    for a, b in itertools.pairwise(path):
        if scene.ngeom >= scene.maxgeom:
            return
        if np.linalg.norm(b - a) < 1e-6:
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.asarray(rgba, np.float32))  # fmt: skip
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, width, a, b)
        scene.ngeom += 1


def render_frames(
    spec: RobotSpec,
    scene: Scene,
    q: np.ndarray,
    *,
    camera: CameraView | None = None,
    width: int = 640,
    height: int = 480,
    trails: Sequence[np.ndarray | None] | None = None,
    decorations: Sequence[Sequence[Decoration]] | None = None,
    trail_rgba: Sequence[float] = (0.1, 0.35, 0.95, 1.0),
    config: SimConfig | None = None,
) -> np.ndarray:
    """Render the arm in ``scene`` at each configuration, offscreen.

    Args:
        spec: the robot.
        scene: table and obstacles.
        q: (N, J) configurations, rad.
        camera: the view (default: a Gazebo-like three-quarter view of the workcell).
        width, height: image size, pixels (at most 1280 x 960).
        trails: per frame, an optional (K, 3) end-effector path drawn as a thin tube, m.
        decorations: per frame, visual props (bottle, tray, goal markers).
        trail_rgba: colour of the trail.
        config: model settings (tool mass does not change the picture).

    Returns:
        (N, height, width, 3) uint8 RGB images.

    Raises:
        SimulationError: no OpenGL context could be created (set ``MUJOCO_GL=egl`` or
            ``osmesa`` before importing bayeskino.sim, or use the matplotlib fallback).
    """
    q = np.asarray(q, float)
    if q.ndim != 2 or q.shape[1] != spec.num_joints:
        raise ValidationError(f"q must be (N, {spec.num_joints}), got {q.shape}.")
    for name, seq in (("trails", trails), ("decorations", decorations)):
        if seq is not None and len(seq) != len(q):
            raise ValidationError(f"{name} needs one entry per frame ({len(q)}), got {len(seq)}.")
    camera = CameraView() if camera is None else camera
    sm: SimModel = build_model(spec, scene, config)
    m = sm.model
    d = mujoco.MjData(m)
    try:
        renderer = mujoco.Renderer(m, height=height, width=width)
    except Exception as exc:  # the GL backends raise a variety of types
        raise SimulationError(
            f"MuJoCo could not open an offscreen OpenGL context ({type(exc).__name__}: {exc}); set MUJOCO_GL=egl "
            "or MUJOCO_GL=osmesa before importing bayeskino.sim (Debian: libegl1 + libgl1-mesa-dri, or "
            "libosmesa6), or draw with bayeskino.viz.snapshots.plot_capsule_snapshots."
        ) from exc
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = camera.lookat
    cam.distance, cam.azimuth, cam.elevation = camera.distance, camera.azimuth, camera.elevation
    frames = np.empty((len(q), height, width, 3), np.uint8)
    try:
        for i, qi in enumerate(q):
            d.qpos[sm.qpos_index] = qi
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera=cam)
            if trails is not None and trails[i] is not None and len(trails[i]) > 1:
                _add_trail(renderer.scene, np.asarray(trails[i], float), trail_rgba, 0.004)
            for deco in decorations[i] if decorations is not None else ():
                _add_geom(
                    renderer.scene,
                    _KINDS[deco.kind],
                    np.asarray(deco.size),
                    np.asarray(deco.position),
                    np.asarray(deco.rotation, float),
                    deco.rgba,
                )
            frames[i] = renderer.render()
    finally:
        renderer.close()
    return frames


def capsule_segments(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """World end points of the arm's collision capsules (MuJoCo kinematics), for line drawings.

    Args:
        spec: the robot.
        q: (N, J) configurations, rad.

    Returns:
        (N, C, 2, 3) end points a, b of each of the spec's C capsules, m (radii: ``spec.capsule_radius``).
    """
    q = np.asarray(q, float)
    sm = build_model(spec, Scene(), SimConfig(tool_mass=0.0))
    m = sm.model
    d = mujoco.MjData(m)
    out = np.empty((len(q), sm.capsule_geoms.size, 2, 3))
    for i, qi in enumerate(q):
        d.qpos[sm.qpos_index] = qi
        mujoco.mj_kinematics(m, d)
        for c, g in enumerate(sm.capsule_geoms):
            pos, rot = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
            half = m.geom_size[g, 1] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
            # MuJoCo orients a fromto capsule's z axis from its second point to its first.
            out[i, c, 0] = pos + half * rot[:, 2]
            out[i, c, 1] = pos - half * rot[:, 2]
    return out
