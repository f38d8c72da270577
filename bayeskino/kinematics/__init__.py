"""Serial-chain kinematics in pure numpy: URDF parsing, batched FK, Jacobian and IK.

This package sits below the stages (the numpy-only :mod:`bayeskino.demos` uses it to turn
task-space keyposes into joint angles). It is also the fast path of
:class:`bayeskino.robot.Robot`, which wraps pytorch-kinematics and is tested equal to it.

Modules, each importing only the ones above it:

- :mod:`~bayeskino.kinematics.rotations`: roll/pitch/yaw and quaternion conversions;
- :mod:`~bayeskino.kinematics.urdf`: :func:`parse_urdf` into a :class:`RobotSpec` (the torch-free
  reader; :func:`bayeskino.robot.read_urdf` reads with ``urdf_parser_py``), the shipped arms
  :func:`gen3_spec` and :func:`panda_spec`;
- :mod:`~bayeskino.kinematics.fk`: :func:`fk`, :func:`fk_columns`, :func:`ee_pose`, joint wrapping
  and sampling;
- :mod:`~bayeskino.kinematics.jacobian`: the geometric :func:`jacobian`;
- :mod:`~bayeskino.kinematics.ik`: :func:`ik` by damped least squares, :func:`pose_error`.
"""

from bayeskino.kinematics.fk import ee_pose as ee_pose
from bayeskino.kinematics.fk import fk as fk
from bayeskino.kinematics.fk import fk_columns as fk_columns
from bayeskino.kinematics.fk import sample_configurations as sample_configurations
from bayeskino.kinematics.fk import wrap_continuous as wrap_continuous
from bayeskino.kinematics.ik import IKResult as IKResult
from bayeskino.kinematics.ik import ik as ik
from bayeskino.kinematics.ik import pose_error as pose_error
from bayeskino.kinematics.jacobian import jacobian as jacobian
from bayeskino.kinematics.rotations import quaternion_to_rotation as quaternion_to_rotation
from bayeskino.kinematics.rotations import rotation_to_quaternion as rotation_to_quaternion
from bayeskino.kinematics.rotations import rpy_to_rotation as rpy_to_rotation
from bayeskino.kinematics.urdf import URDFJoint as URDFJoint
from bayeskino.kinematics.urdf import URDFTree as URDFTree
from bayeskino.kinematics.urdf import gen3_spec as gen3_spec
from bayeskino.kinematics.urdf import panda_spec as panda_spec
from bayeskino.kinematics.urdf import parse_urdf as parse_urdf
from bayeskino.kinematics.urdf import read_tree as read_tree
from bayeskino.kinematics.urdf import shipped_spec as shipped_spec
from bayeskino.kinematics.urdf import spec_from_tree as spec_from_tree

__all__ = [
    "IKResult",
    "URDFJoint",
    "URDFTree",
    "ee_pose",
    "fk",
    "fk_columns",
    "gen3_spec",
    "ik",
    "jacobian",
    "panda_spec",
    "parse_urdf",
    "pose_error",
    "quaternion_to_rotation",
    "read_tree",
    "rotation_to_quaternion",
    "rpy_to_rotation",
    "sample_configurations",
    "shipped_spec",
    "spec_from_tree",
    "wrap_continuous",
]
