"""Planning: the discrete sample space P(k, j | i), Algorithm 1 and the multi-goal bartender task.

numpy only; never imports :mod:`bayeskino.robot` — the world comes in as the three callables
of :mod:`bayeskino.interfaces`.
"""

from bayeskino.planning.motions import path_length as path_length
from bayeskino.planning.sample_space import build_sample_space as build_sample_space
from bayeskino.planning.sample_space import default_p_min as default_p_min
from bayeskino.planning.sample_space import path_log_prob as path_log_prob
from bayeskino.planning.sample_space import required_states as required_states
from bayeskino.planning.task import plan_task as plan_task
from bayeskino.planning.termination import Progress as Progress
from bayeskino.planning.termination import Termination as Termination
from bayeskino.planning.termination import all_of as all_of
from bayeskino.planning.termination import any_of as any_of
from bayeskino.planning.termination import max_iterations as max_iterations
from bayeskino.planning.termination import time_limit as time_limit
from bayeskino.planning.tree import plan as plan

__all__ = [
    "Progress",
    "Termination",
    "all_of",
    "any_of",
    "build_sample_space",
    "default_p_min",
    "max_iterations",
    "path_length",
    "path_log_prob",
    "plan",
    "plan_task",
    "required_states",
    "time_limit",
]
