"""bayeskino: Bayesian learning from demonstration with kinodynamic motion planning.

Importing the package loads only numpy: the containers, configs, errors and io. The stages
(``bayeskino.hsmm`` with JAX, ``bayeskino.primitives`` with torch + Pyro, ``bayeskino.robot``
with pytorch-kinematics...) are imported explicitly.
"""

from bayeskino import errors as errors
from bayeskino.containers import SLICE_GOALS as SLICE_GOALS
from bayeskino.containers import SLICE_NAMES as SLICE_NAMES
from bayeskino.containers import CNMPConfig as CNMPConfig
from bayeskino.containers import Demonstration as Demonstration
from bayeskino.containers import DemoSet as DemoSet
from bayeskino.containers import HSMMConfig as HSMMConfig
from bayeskino.containers import HSMMPosterior as HSMMPosterior
from bayeskino.containers import JointTrajectory as JointTrajectory
from bayeskino.containers import Obstacle as Obstacle
from bayeskino.containers import Plan as Plan
from bayeskino.containers import PlannerConfig as PlannerConfig
from bayeskino.containers import PlanningProblem as PlanningProblem
from bayeskino.containers import PlanStatus as PlanStatus
from bayeskino.containers import PrimitiveInstance as PrimitiveInstance
from bayeskino.containers import PrimitiveLibrary as PrimitiveLibrary
from bayeskino.containers import PrimitivePrediction as PrimitivePrediction
from bayeskino.containers import RobotSpec as RobotSpec
from bayeskino.containers import SampleSpace as SampleSpace
from bayeskino.containers import Scene as Scene
from bayeskino.containers import SearchTree as SearchTree
from bayeskino.containers import Segment as Segment
from bayeskino.containers import SimConfig as SimConfig
from bayeskino.containers import SimResult as SimResult
from bayeskino.containers import TaskGeometry as TaskGeometry
from bayeskino.containers import TaskPlan as TaskPlan
from bayeskino.containers import TrialResult as TrialResult
from bayeskino.containers import TrialResults as TrialResults
from bayeskino.containers import Variant as Variant
from bayeskino.io import load as load
from bayeskino.io import save as save

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "errors",
    "load",
    "save",
    "SLICE_GOALS",
    "SLICE_NAMES",
    "CNMPConfig",
    "DemoSet",
    "Demonstration",
    "HSMMConfig",
    "HSMMPosterior",
    "JointTrajectory",
    "Obstacle",
    "Plan",
    "PlanStatus",
    "PlannerConfig",
    "PlanningProblem",
    "PrimitiveInstance",
    "PrimitivePrediction",
    "PrimitiveLibrary",
    "RobotSpec",
    "SampleSpace",
    "Scene",
    "SearchTree",
    "Segment",
    "SimConfig",
    "SimResult",
    "TaskGeometry",
    "TaskPlan",
    "TrialResult",
    "TrialResults",
    "Variant",
]
