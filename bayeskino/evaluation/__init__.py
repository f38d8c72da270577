"""The paper's 100-trial evaluation: candidate obstacles, trials, baselines, executors, metrics.

Orchestration that calls several stages (planning, timing, robot); the pipeline calls it.
"""

from bayeskino.evaluation.executors import map_tasks as map_tasks
from bayeskino.evaluation.executors import parse_executor as parse_executor
from bayeskino.evaluation.metrics import band_amplitude as band_amplitude
from bayeskino.evaluation.metrics import band_power_ratio as band_power_ratio
from bayeskino.evaluation.metrics import dtw_to_nearest as dtw_to_nearest
from bayeskino.evaluation.metrics import spectral_peak as spectral_peak
from bayeskino.evaluation.protocol import ObstacleProtocol as ObstacleProtocol
from bayeskino.evaluation.protocol import make_candidate_obstacles as make_candidate_obstacles
from bayeskino.evaluation.protocol import trial_draws as trial_draws
from bayeskino.evaluation.protocol import trial_scene as trial_scene
from bayeskino.evaluation.run import EvaluationConfig as EvaluationConfig
from bayeskino.evaluation.run import default_methods as default_methods
from bayeskino.evaluation.run import find_shake_states as find_shake_states
from bayeskino.evaluation.run import make_context as make_context
from bayeskino.evaluation.run import run_trials as run_trials
from bayeskino.evaluation.scene_trials import check_scene as check_scene
from bayeskino.evaluation.scene_trials import load_scene_dir as load_scene_dir
from bayeskino.evaluation.scene_trials import run_scene_trials as run_scene_trials
from bayeskino.evaluation.trial import EvalContext as EvalContext
from bayeskino.evaluation.trial import MethodSpec as MethodSpec
from bayeskino.evaluation.trial import run_trial as run_trial

__all__ = [
    "EvalContext",
    "EvaluationConfig",
    "MethodSpec",
    "ObstacleProtocol",
    "band_amplitude",
    "band_power_ratio",
    "check_scene",
    "default_methods",
    "dtw_to_nearest",
    "find_shake_states",
    "load_scene_dir",
    "make_candidate_obstacles",
    "make_context",
    "map_tasks",
    "parse_executor",
    "run_scene_trials",
    "run_trial",
    "run_trials",
    "spectral_peak",
    "trial_draws",
    "trial_scene",
]
