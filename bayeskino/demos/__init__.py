"""Demonstrations: the synthetic bartender generator and loaders for real recordings (numpy only).

Public API:

- :func:`make_bartender_demos` -- synthetic demonstrations with ground-truth phases and slices;
- :func:`bartender_task` -- the nominal task geometry (rest posture, bottle, tray, goal points);
- :func:`load_demos` -- recordings from CSV / NPZ files or arrays, validated and resampled;
- :func:`save_demos` / :func:`read_demos` -- a :class:`~bayeskino.containers.DemoSet` to and from
  a bayeskino artifact (the same as ``DemoSet.save`` / ``DemoSet.load``);
- :func:`slice_by_goals` / :func:`guess_goals` -- cut real recordings into the pick / place /
  reset slices at their nearest approach to the bottle and the tray (the paper's section III.B);
- :func:`write_csv` -- one demonstration as a CSV recording that :func:`load_demos` reads back.
"""

from bayeskino.containers.demos import Demonstration as Demonstration
from bayeskino.containers.demos import DemoSet as DemoSet
from bayeskino.containers.demos import TaskGeometry as TaskGeometry
from bayeskino.demos.loaders import hermite_resample as hermite_resample
from bayeskino.demos.loaders import load_demos as load_demos
from bayeskino.demos.loaders import read_demos as read_demos
from bayeskino.demos.loaders import save_demos as save_demos
from bayeskino.demos.loaders import unwrap_angles as unwrap_angles
from bayeskino.demos.loaders import write_csv as write_csv
from bayeskino.demos.slicing import guess_goals as guess_goals
from bayeskino.demos.slicing import slice_by_goals as slice_by_goals
from bayeskino.demos.synthetic import KEYPOSE_NAMES as KEYPOSE_NAMES
from bayeskino.demos.synthetic import PHASE_NAMES as PHASE_NAMES
from bayeskino.demos.synthetic import PHASE_SEQUENCE as PHASE_SEQUENCE
from bayeskino.demos.synthetic import SLICE_PHASES as SLICE_PHASES
from bayeskino.demos.synthetic import make_bartender_demos as make_bartender_demos
from bayeskino.demos.task import REST_Q as REST_Q
from bayeskino.demos.task import bartender_task as bartender_task
from bayeskino.demos.task import tool_pose as tool_pose

__all__ = [
    "KEYPOSE_NAMES",
    "PHASE_NAMES",
    "PHASE_SEQUENCE",
    "REST_Q",
    "SLICE_PHASES",
    "DemoSet",
    "Demonstration",
    "TaskGeometry",
    "bartender_task",
    "hermite_resample",
    "load_demos",
    "guess_goals",
    "make_bartender_demos",
    "read_demos",
    "save_demos",
    "slice_by_goals",
    "tool_pose",
    "unwrap_angles",
    "write_csv",
]
