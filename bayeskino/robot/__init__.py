"""The Kinova Gen3, the Franka Panda or any serial arm: pytorch-kinematics FK/IK, analytic and FCL collision checking.

Mesh obstacles are checked exactly (:mod:`bayeskino.robot.meshes`); a URDF described by link
meshes gets one fitted capsule per link (:func:`spec_from_mesh_urdf`, :mod:`bayeskino.robot.capsule_fit`).

Numpy in, numpy out. ``Robot`` wraps a pytorch-kinematics chain; the hot paths (collision,
the planner's validity callables) use the numpy kernels of :mod:`bayeskino.kinematics`, tested equal,
and by default their numba-compiled form (:mod:`bayeskino.robot.kernels`, ``make_validity(kernel=...)``).
``Robot``, ``load_robot`` and ``read_urdf`` (a URDF read by ``urdf_parser_py``, the parser
pytorch-kinematics ships) are imported on first use: they bring in torch and
pytorch-kinematics (seconds per process), which the numpy checkers never need — the
evaluation's worker processes only build validity callables.
"""

from typing import TYPE_CHECKING, Any

from bayeskino.kinematics import IKResult as IKResult
from bayeskino.kinematics import gen3_spec as gen3_spec
from bayeskino.kinematics import panda_spec as panda_spec
from bayeskino.robot.capsule_fit import CapsuleFit as CapsuleFit
from bayeskino.robot.capsule_fit import capsule_urdf as capsule_urdf
from bayeskino.robot.capsule_fit import fit_capsule as fit_capsule
from bayeskino.robot.capsule_fit import spec_from_mesh_urdf as spec_from_mesh_urdf
from bayeskino.robot.collision import GEN3_SELF_PAIRS as GEN3_SELF_PAIRS
from bayeskino.robot.collision import CollisionChecker as CollisionChecker
from bayeskino.robot.collision import default_self_pairs as default_self_pairs
from bayeskino.robot.fcl_check import FCLCollisionChecker as FCLCollisionChecker
from bayeskino.robot.validity import make_validity as make_validity

if TYPE_CHECKING:  # for type checkers and the API docs; at run time see __getattr__ below
    from bayeskino.robot.description import read_urdf as read_urdf
    from bayeskino.robot.kinematics import Robot as Robot
    from bayeskino.robot.kinematics import load_robot as load_robot

__all__ = [
    "GEN3_SELF_PAIRS",
    "CapsuleFit",
    "CollisionChecker",
    "FCLCollisionChecker",
    "IKResult",
    "Robot",
    "capsule_urdf",
    "default_self_pairs",
    "fit_capsule",
    "gen3_spec",
    "load_robot",
    "make_validity",
    "panda_spec",
    "read_urdf",
    "spec_from_mesh_urdf",
]


def __getattr__(name: str) -> Any:
    if name in ("Robot", "load_robot"):
        from bayeskino.robot import kinematics

        return getattr(kinematics, name)
    if name == "read_urdf":
        from bayeskino.robot import description

        return description.read_urdf
    raise AttributeError(f"module 'bayeskino.robot' has no attribute {name!r}")
