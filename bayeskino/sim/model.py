"""Build the MuJoCo model of the arm in its scene from the planner's own URDF text.

MuJoCo compiles URDF directly. What it needs on top, done here:

- the URDF's collision geometry (each capsule written as a cylinder plus two spheres) is
  replaced by true MuJoCo capsules taken from ``RobotSpec.capsule_*``, the envelope the planner
  checks, so "collision-free in the planner" and "no contact in simulation" mean the same;
- ``inertiafromgeom`` is switched off: MuJoCo would otherwise give the massless flange frame
  the mass of its 15 cm gripper capsule at water density (4.3 kg);
- static bodies are not fused, so every URDF link keeps its name (contacts name the link);
- the tool's mass (the 2F-85 by default) is put on the flange; joint damping and armature;
- one torque motor per joint with the URDF effort limit as its control range;
- the table and the obstacles as static geoms, which collide with the arm only (arm–arm
  contacts are left to the planner's self-collision check and do not disturb tracking).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from bayeskino.containers.robot import Obstacle, RobotSpec, Scene
from bayeskino.containers.sim import SimConfig
from bayeskino.errors import SimulationError
from bayeskino.kinematics import rotation_to_quaternion

__all__ = ["ARM_RGBA", "SimModel", "build_model"]

#: Contact bits: arm geoms collide with obstacle geoms only.
_ARM_BIT, _OBSTACLE_BIT = 1, 2
ARM_RGBA = (0.72, 0.74, 0.78, 1.0)
_OBSTACLE_RGBA = (0.85, 0.15, 0.12, 1.0)
_TABLE_RGBA = (0.55, 0.42, 0.30, 1.0)


@dataclass(frozen=True, slots=True, eq=False)
class SimModel:
    """A compiled MuJoCo model of the arm in a scene, with the index maps the playback needs.

    Attributes:
        model: the compiled model.
        qpos_index: (J,) qpos address of each of ``spec.joint_names``.
        dof_index: (J,) dof address of each joint.
        actuator_index: (J,) actuator of each joint.
        ee_body: body id of ``spec.ee_link``.
        link_bodies: (L,) body id of each of ``spec.link_names``.
        geom_link: (ngeom,) index into ``spec.link_names`` of each arm geom, -1 for others.
        geom_obstacle: (ngeom,) index into ``obstacle_names`` of each obstacle geom, -1 else.
        obstacle_names: obstacle names, the table last if the scene has one.
        capsule_geoms: (C,) geom id of each of the spec's capsules.
    """

    model: mujoco.MjModel
    qpos_index: np.ndarray
    dof_index: np.ndarray
    actuator_index: np.ndarray
    ee_body: int
    link_bodies: np.ndarray
    geom_link: np.ndarray
    geom_obstacle: np.ndarray
    obstacle_names: tuple[str, ...]
    capsule_geoms: np.ndarray


def _strip_urdf(urdf: str) -> str:
    """The URDF without collision/visual geometry and without non-URDF (namespaced) elements."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise SimulationError(f"the robot's URDF text does not parse as XML ({exc}); check RobotSpec.urdf.") from exc
    for parent in root.iter():
        for child in list(parent):
            if child.tag in ("collision", "visual") or child.tag.startswith("{"):
                parent.remove(child)
    return ET.tostring(root, encoding="unicode")


def _add_obstacle(spec: mujoco.MjSpec, obstacle: Obstacle, name: str) -> None:
    geom = spec.worldbody.add_geom()
    geom.name = name
    geom.pos = obstacle.pose[:3, 3]
    geom.quat = rotation_to_quaternion(obstacle.pose[:3, :3])
    geom.contype, geom.conaffinity = _OBSTACLE_BIT, _ARM_BIT
    geom.rgba = _TABLE_RGBA if name == "obstacle_table" else _OBSTACLE_RGBA
    if obstacle.kind == "sphere":
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [obstacle.size[0], 0, 0]
    elif obstacle.kind == "box":
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = 0.5 * np.asarray(obstacle.size)
    else:
        mesh = spec.add_mesh()
        mesh.name = f"{name}_mesh"
        mesh.uservert = np.asarray(obstacle.vertices, np.float32).ravel()
        mesh.userface = np.asarray(obstacle.faces, np.int32).ravel()
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh.name


def _add_stage(spec: mujoco.MjSpec, scene: Scene) -> None:
    """Floor, light and sky for rendering (no collision)."""
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    tex = spec.add_texture()
    tex.name = "grid"
    tex.type = mujoco.mjtTexture.mjTEXTURE_2D
    tex.builtin = mujoco.mjtBuiltin.mjBUILTIN_CHECKER
    tex.rgb1 = [0.42, 0.42, 0.44]
    tex.rgb2 = [0.36, 0.36, 0.38]
    tex.width = tex.height = 512
    mat = spec.add_material()
    mat.name = "grid"
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    mat.texrepeat = [8, 8]
    sky = spec.add_texture()
    sky.name = "sky"
    sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
    sky.rgb1 = [0.75, 0.8, 0.88]
    sky.rgb2 = [0.95, 0.95, 0.97]
    sky.width = sky.height = 256
    floor_z = -0.75
    if scene.table is not None:
        floor_z = float(scene.table.pose[2, 3] - 0.5 * scene.table.size[2]) - 0.7
    floor = spec.worldbody.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [4, 4, 0.1]
    floor.pos = [0, 0, floor_z]
    floor.material = "grid"
    floor.contype = floor.conaffinity = 0
    light = spec.worldbody.add_light()
    light.pos = [0.5, -1.0, 2.5]
    light.dir = [-0.2, 0.4, -1.0]
    light.diffuse = [0.6, 0.6, 0.6]
    light.castshadow = True


def build_model(spec: RobotSpec, scene: Scene, config: SimConfig | None = None) -> SimModel:
    """Compile the arm of ``spec`` (from its URDF text) in ``scene`` into a MuJoCo model.

    Args:
        spec: the robot; its ``urdf`` text, capsules, effort limits and joint names are used.
        scene: obstacles and table, in the robot base frame (m).
        config: damping, armature and tool mass; defaults to :class:`SimConfig` ().

    Returns:
        The compiled model and its index maps.

    Raises:
        SimulationError: the URDF does not compile or lacks a joint or link of ``spec``.
    """
    config = SimConfig() if config is None else config
    try:
        mj = mujoco.MjSpec.from_string(_strip_urdf(spec.urdf))
    except ValueError as exc:
        raise SimulationError(f"MuJoCo cannot compile the robot's URDF ({exc}); check RobotSpec.urdf.") from exc
    mj.compiler.fusestatic = False
    mj.compiler.discardvisual = False  # keep the floor and materials (visual-only)
    mj.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    mj.option.timestep = config.timestep
    mj.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST

    bodies = {b.name: b for b in mj.bodies}
    missing = [n for n in spec.link_names if n not in bodies]
    if missing:
        raise SimulationError(f"links {missing} of the RobotSpec are not in its URDF; rebuild the spec from the URDF.")
    joints = {jt.name: jt for jt in mj.joints}
    for name in spec.joint_names:
        if name not in joints:
            raise SimulationError(
                f"joint {name!r} of the RobotSpec is not in its URDF; rebuild the spec from the URDF."
            )
        if config.joint_damping is not None:
            joints[name].damping = [config.joint_damping, 0.0, 0.0]  # linear term only
        joints[name].armature = config.armature

    if config.tool_mass > 0:
        flange = bodies[spec.link_names[spec.num_joints + 1]] if len(spec.link_names) > spec.num_joints + 1 else None
        if flange is None:
            raise SimulationError("tool_mass > 0 needs a fixed flange frame after the last joint; set tool_mass=0.")
        # A solid cylinder 75 mm across and 150 mm long, roughly the 2F-85's envelope.
        m, r, h = config.tool_mass, 0.0375, 0.15
        flange.explicitinertial = True
        flange.mass = m
        flange.ipos = list(config.tool_com)
        flange.inertia = [m * (3 * r**2 + h**2) / 12, m * (3 * r**2 + h**2) / 12, m * r**2 / 2]

    for k, (li, a, b, r) in enumerate(
        zip(spec.capsule_link, spec.capsule_a, spec.capsule_b, spec.capsule_radius, strict=True)
    ):
        geom = bodies[spec.link_names[int(li)]].add_geom()
        geom.name = f"capsule_{k}"
        if np.allclose(a, b):
            geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
            geom.size = [r, 0, 0]
            geom.pos = a
        else:
            geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            geom.fromto = np.concatenate([a, b])
            geom.size = [r, 0, 0]
        geom.contype, geom.conaffinity = _ARM_BIT, _OBSTACLE_BIT
        geom.rgba = ARM_RGBA
        geom.mass = 0.0

    obstacle_names = []
    for i, o in enumerate(scene.obstacles):
        _add_obstacle(mj, o, f"obstacle_{i}")
        obstacle_names.append(o.name or f"obstacle{i}")
    if scene.table is not None:
        _add_obstacle(mj, scene.table, "obstacle_table")
        obstacle_names.append(scene.table.name or "table")
    _add_stage(mj, scene)

    for name, limit in zip(spec.joint_names, spec.effort_max, strict=True):
        act = mj.add_actuator()
        act.name = f"motor_{name}"
        act.set_to_motor()
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-float(limit), float(limit)]

    try:
        model = mj.compile()
    except ValueError as exc:
        raise SimulationError(f"MuJoCo rejected the model ({exc}).") from exc

    jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in spec.joint_names]
    link_bodies = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in spec.link_names])
    body_link = {int(b): i for i, b in enumerate(link_bodies)}
    geom_link = np.full(model.ngeom, -1)
    geom_obstacle = np.full(model.ngeom, -1)
    capsule_geoms = np.array(
        [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"capsule_{k}") for k in range(spec.capsule_link.size)],
        dtype=int,
    )
    for g in capsule_geoms:
        geom_link[g] = body_link[int(model.geom_bodyid[g])]
    for i in range(len(scene.obstacles)):
        geom_obstacle[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle_{i}")] = i
    if scene.table is not None:
        geom_obstacle[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "obstacle_table")] = len(scene.obstacles)
    return SimModel(
        model=model,
        qpos_index=model.jnt_qposadr[jid].copy(),
        dof_index=model.jnt_dofadr[jid].copy(),
        actuator_index=np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor_{n}") for n in spec.joint_names]
        ),
        ee_body=int(link_bodies[spec.ee_index]),
        link_bodies=link_bodies,
        geom_link=geom_link,
        geom_obstacle=geom_obstacle,
        obstacle_names=tuple(obstacle_names),
        capsule_geoms=capsule_geoms,
    )
