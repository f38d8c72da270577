"""The Kinova Gen3 (or any serial arm): pytorch-kinematics FK/IK, analytic and FCL collision checking.

Numpy in, numpy out. ``Robot`` wraps a pytorch-kinematics chain; the hot paths (collision,
the planner's validity callables) use the numpy kernels of :mod:`bayeskino.chain`, tested equal.
"""

from bayeskino.chain import IKResult as IKResult
from bayeskino.chain import gen3_spec as gen3_spec
from bayeskino.robot.collision import GEN3_SELF_PAIRS as GEN3_SELF_PAIRS
from bayeskino.robot.collision import CollisionChecker as CollisionChecker
from bayeskino.robot.collision import default_self_pairs as default_self_pairs
from bayeskino.robot.fcl_check import FCLCollisionChecker as FCLCollisionChecker
from bayeskino.robot.kinematics import Robot as Robot
from bayeskino.robot.kinematics import load_robot as load_robot
from bayeskino.robot.validity import densify as densify
from bayeskino.robot.validity import make_validity as make_validity

__all__ = [
    "GEN3_SELF_PAIRS",
    "CollisionChecker",
    "FCLCollisionChecker",
    "IKResult",
    "Robot",
    "default_self_pairs",
    "densify",
    "gen3_spec",
    "load_robot",
    "make_validity",
]
