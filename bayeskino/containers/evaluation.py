"""Evaluation containers: one trial's outcome and the table of all trials (numpy only)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from bayeskino.containers._validate import check, frozen_array, frozen_mapping
from bayeskino.containers.robot import RobotSpec, Scene
from bayeskino.errors import ValidationError

__all__ = ["TaskSetup", "TrialResult", "TrialResults", "wilson_interval"]


def wilson_interval(successes: int, n: int, *, confidence_level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, through ``scipy.stats.binomtest``.

    Args:
        successes: number of successes k.
        n: number of trials (> 0).
        confidence_level: two-sided level of the interval.

    Returns:
        (lower, upper) bounds in [0, 1].

    Raises:
        ValidationError: ``n <= 0`` or ``successes`` outside ``[0, n]``.
    """
    if n <= 0 or not 0 <= successes <= n:
        raise ValidationError(f"wilson_interval: needs 0 <= successes <= n and n > 0, got {successes}/{n}.")
    from scipy.stats import binomtest  # scipy.stats costs ~0.3 s: not at ``import bayeskino``

    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence_level, method="wilson")
    return float(ci.low), float(ci.high)


@dataclass(frozen=True, slots=True, eq=False)
class TaskSetup:
    """What a task is planned from: the robot, its start posture, the slices' goals and the workcell.

    Attributes:
        spec: the robot.
        start_q: (J,) start posture, rad.
        goals: slice name -> (3,) goal point of the tool at the end of the slice, m.
        base_scene: the workcell without trial obstacles (the table).
    """

    spec: RobotSpec
    start_q: np.ndarray
    goals: Mapping[str, np.ndarray]
    base_scene: Scene

    def __post_init__(self) -> None:
        check(isinstance(self.spec, RobotSpec), self, "spec must be a RobotSpec.")
        frozen_array(self, "start_q", self.start_q, shape=(self.spec.num_joints,))
        goals = {str(k): np.asarray(v, float) for k, v in dict(self.goals).items()}
        for k, v in goals.items():
            check(v.shape == (3,) and bool(np.all(np.isfinite(v))), self, f"goal {k!r} must be 3 finite numbers in m.")
        frozen_mapping(self, "goals", goals)
        check(isinstance(self.base_scene, Scene), self, "base_scene must be a Scene.")


@dataclass(frozen=True, slots=True)
class TrialResult:
    """Outcome of one method in one trial.

    Attributes:
        trial: trial index.
        method: method name (e.g. ``"bayeskino"``, ``"replay"``, ``"rrtconnect"``).
        seed: the trial's seed.
        obstacles: (2,) indices of the candidate obstacles used; (0,) in a trial of a given scene.
        success: the whole task succeeded.
        failure: ``""`` on success, else ``"<slice>:<cause>"``.
        time_s: planning wall time, s (all slices).
        slice_times: (S,) planning time per slice, s (NaN when not reached).
        iterations: planner iterations, all slices.
        tree_size: nodes in the trees, all slices.
        state_checks: configurations checked, all slices.
        shake_present: the placing trajectory has a 2–4 Hz spectral peak.
        shake_peak_hz: frequency of the strongest peak of the shake segment (NaN if none).
        shake_amplitude_ratio: shake amplitude relative to the demonstrations (NaN if none).
        dtw_to_demo: DTW distance of the end-effector path to the nearest demonstration, m per sample.
        duration_s: duration of the timed trajectory, s (NaN when not timed).
        scene: index into :attr:`TrialResults.scenes` of the trial's scene, or -1 in a trial of the
            candidate-obstacle protocol.
    """

    trial: int
    method: str
    seed: int
    obstacles: np.ndarray
    success: bool
    failure: str
    time_s: float
    slice_times: np.ndarray
    iterations: int = 0
    tree_size: int = 0
    state_checks: int = 0
    shake_present: bool = False
    shake_peak_hz: float = float("nan")
    shake_amplitude_ratio: float = float("nan")
    dtw_to_demo: float = float("nan")
    duration_s: float = float("nan")
    scene: int = -1

    def __post_init__(self) -> None:
        frozen_array(self, "obstacles", self.obstacles, ndim=1, dtype=np.int64)
        frozen_array(self, "slice_times", self.slice_times, ndim=1, finite=False)


@dataclass(frozen=True, slots=True, eq=False)
class TrialResults:
    """All trials of an evaluation run.

    Attributes:
        results: one TrialResult per (trial, method).
        methods: the methods in table order.
        num_trials: trials per method.
        seed: the evaluation's seed.
        candidate_obstacles: (M, 4) candidate spheres (x, y, z, radius), m; (0, 4) when the
            trials ran in given scenes.
        config: free scalar settings of the run.
        scenes: the given scenes the trials ran in (``TrialResult.scene`` indexes them), or ()
            for the candidate-obstacle protocol.
    """

    results: tuple[TrialResult, ...]
    methods: tuple[str, ...]
    num_trials: int
    seed: int
    candidate_obstacles: np.ndarray
    config: Mapping[str, float | int | str] = field(default_factory=dict)
    scenes: tuple[Scene, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "results", tuple(self.results))
        object.__setattr__(self, "methods", tuple(self.methods))
        object.__setattr__(self, "scenes", tuple(self.scenes))
        frozen_array(self, "candidate_obstacles", self.candidate_obstacles, shape=(None, 4))
        frozen_mapping(self, "config", self.config)
        for sc in self.scenes:
            check(isinstance(sc, Scene), self, f"scenes must be Scene values, got {type(sc).__name__}.")
        bad = [r.scene for r in self.results if not -1 <= r.scene < len(self.scenes)]
        check(not bad, self, f"TrialResult.scene {bad[:1]} does not index the {len(self.scenes)} scenes.")

    @property
    def in_scenes(self) -> bool:
        """The trials ran in given scenes (``bayeskino run --scenes``), not the candidate protocol."""
        return bool(self.scenes)

    def of(self, method: str) -> tuple[TrialResult, ...]:
        """The results of one method, in trial order."""
        return tuple(sorted((r for r in self.results if r.method == method), key=lambda r: r.trial))

    def success_rate(self, method: str) -> tuple[float, float, float]:
        """(rate, wilson_low, wilson_high) of one method."""
        rs = self.of(method)
        k = sum(r.success for r in rs)
        lo, hi = wilson_interval(k, len(rs))
        return k / len(rs), lo, hi
