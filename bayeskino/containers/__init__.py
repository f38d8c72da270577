"""Every inter-stage container, numpy only, one module per stage in pipeline order.

demos -> hsmm -> primitives -> planning -> timing; robot/scene values are shared by all.
"""

from bayeskino.containers.demos import SLICE_GOALS as SLICE_GOALS
from bayeskino.containers.demos import SLICE_NAMES as SLICE_NAMES
from bayeskino.containers.demos import Demonstration as Demonstration
from bayeskino.containers.demos import DemoSet as DemoSet
from bayeskino.containers.demos import TaskGeometry as TaskGeometry
from bayeskino.containers.evaluation import TaskSetup as TaskSetup
from bayeskino.containers.evaluation import TrialResult as TrialResult
from bayeskino.containers.evaluation import TrialResults as TrialResults
from bayeskino.containers.hsmm import HSMMConfig as HSMMConfig
from bayeskino.containers.hsmm import HSMMPosterior as HSMMPosterior
from bayeskino.containers.hsmm import Segment as Segment
from bayeskino.containers.planning import Plan as Plan
from bayeskino.containers.planning import PlannerConfig as PlannerConfig
from bayeskino.containers.planning import PlanningProblem as PlanningProblem
from bayeskino.containers.planning import PlanStatus as PlanStatus
from bayeskino.containers.planning import SampleSpace as SampleSpace
from bayeskino.containers.planning import SearchTree as SearchTree
from bayeskino.containers.planning import TaskPlan as TaskPlan
from bayeskino.containers.primitives import CNMPConfig as CNMPConfig
from bayeskino.containers.primitives import PrimitiveInstance as PrimitiveInstance
from bayeskino.containers.primitives import PrimitiveLibrary as PrimitiveLibrary
from bayeskino.containers.primitives import PrimitivePrediction as PrimitivePrediction
from bayeskino.containers.primitives import Variant as Variant
from bayeskino.containers.robot import Obstacle as Obstacle
from bayeskino.containers.robot import RobotSpec as RobotSpec
from bayeskino.containers.robot import Scene as Scene
from bayeskino.containers.sim import SimConfig as SimConfig
from bayeskino.containers.sim import SimResult as SimResult
from bayeskino.containers.timing import JointTrajectory as JointTrajectory

__all__ = [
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
    "TaskSetup",
    "TrialResults",
    "Variant",
]
