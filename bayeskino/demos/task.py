"""Geometry of the bartender task: where the bottle, the tray and the rest posture are.

The workcell of :mod:`bayeskino.scenes`: the table top is z = 0, the Gen3 base stands at the
origin facing +x. The bottle stands on the table in front and to the right of the robot
(-y), the tray in front and to the left (+y); the person shakes the bottle in front of the
robot, higher up. The gripper grasps the bottle's neck from above (tool z axis pointing
down), so the bottle stays upright while it is carried.
"""

from __future__ import annotations

import numpy as np

from bayeskino.containers.demos import DemoSet, TaskGeometry
from bayeskino.containers.robot import RobotSpec
from bayeskino.kinematics import ee_pose, gen3_spec

__all__ = ["GRASP_HEIGHT", "REST_Q", "bartender_task", "mean_start_posture", "tool_pose"]

#: Rest posture (rad): upper arm near vertical, forearm folded forward and down, gripper
#: pointing at the table in front of the base, tool about 0.33 m ahead and 0.25 m above it.
REST_Q = np.array([0.0, 0.15, np.pi, -1.97, 0.0, -1.02, np.pi / 2])
#: Height of the grasp point (the tool frame between the fingertips) above the bottle's base, m.
GRASP_HEIGHT = 0.19
_BOTTLE_BASE = np.array([0.50, -0.22, 0.0])
_BOTTLE_SIZE = np.array([0.035, 0.24])  # radius, height
_TRAY_BASE = np.array([0.42, 0.30, 0.0])
_TRAY_SIZE = np.array([0.24, 0.20, 0.015])
_SHAKE = np.array([0.40, 0.02, 0.50])


def tool_pose(position: np.ndarray, azimuth: float, pitch: float) -> np.ndarray:
    """A tool pose whose fingers close horizontally, pointing ``pitch`` below the horizontal.

    The tool z axis (approach direction) points along ``azimuth`` in the horizontal plane,
    tilted down by ``pitch`` (pi/2: straight down, a grasp from above); the tool x axis (the
    fingers' closing direction) stays horizontal.

    Args:
        position: (3,) tool position, m.
        azimuth: heading of the approach direction about the base z axis, rad.
        pitch: downward tilt of the approach direction, rad.

    Returns:
        (4, 4) base-from-tool transform.
    """
    radial = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    z = np.cos(pitch) * radial - np.sin(pitch) * np.array([0.0, 0.0, 1.0])
    x = np.cross([0.0, 0.0, 1.0], radial)
    y = np.cross(z, x)
    out = np.eye(4)
    out[:3, :3] = np.stack([x, y, z], axis=1)
    out[:3, 3] = position
    return out


def bartender_task(spec: RobotSpec | None = None) -> TaskGeometry:
    """The nominal bartender task geometry (the demonstrations vary around it by a few cm).

    Goal points are tool-frame (TCP) positions in the robot base frame: ``"bottle"`` the grasp
    point on the bottle's neck, ``"tray"`` the same point once the bottle stands on the tray,
    ``"rest"`` the tool position of the rest posture.

    Args:
        spec: the robot (default :func:`bayeskino.kinematics.gen3_spec`), used for the rest position.

    Returns:
        The :class:`~bayeskino.containers.demos.TaskGeometry`.
    """
    spec = gen3_spec() if spec is None else spec
    rest = ee_pose(spec, REST_Q[None])[0, :3, 3]
    lift = np.array([0.0, 0.0, GRASP_HEIGHT])
    return TaskGeometry(
        rest_q=REST_Q,
        goals={
            "bottle": _BOTTLE_BASE + lift,
            "tray": _TRAY_BASE + lift + np.array([0.0, 0.0, _TRAY_SIZE[2]]),
            "rest": rest,
        },
        bottle_base=_BOTTLE_BASE,
        tray_base=_TRAY_BASE,
        shake=_SHAKE,
        bottle_size=_BOTTLE_SIZE,
        tray_size=_TRAY_SIZE,
    )


def mean_start_posture(demos: DemoSet, continuous: np.ndarray) -> np.ndarray:
    """(J,) mean start posture of the demonstrations, rad; continuous joints averaged on the circle.

    Args:
        demos: the demonstrations.
        continuous: (J,) bool, joints without position limits (``RobotSpec.continuous``).
    """
    q0 = np.stack([d.q[0] for d in demos.demos])
    ref = q0[0]
    diff = q0 - ref
    diff[:, continuous] = (diff[:, continuous] + np.pi) % (2 * np.pi) - np.pi
    return ref + diff.mean(axis=0)
