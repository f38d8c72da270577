"""Exceptions raised by bayeskino.

Every exception derives from :class:`BayeskinoError`. Messages say what was wrong *and* how to
fix it. Subclasses also derive from the closest built-in (``ValueError``, ``OSError``...) so
callers that catch built-ins keep working.
"""

from __future__ import annotations

__all__ = [
    "ArtifactError",
    "BVHError",
    "BayeskinoError",
    "ConfigError",
    "DemoFileError",
    "GoalCoveredError",
    "GoalMissedError",
    "GoalUnreachableError",
    "HSMMDurationWarning",
    "HSMMError",
    "IKError",
    "InsufficientDataError",
    "InsufficientDataWarning",
    "InvalidStartError",
    "MissingGoalError",
    "PlanningError",
    "RobotError",
    "SampleSpaceError",
    "SceneFileError",
    "ScoreError",
    "SimulationError",
    "SliceOrderError",
    "SliceTooShortError",
    "StartInCollisionError",
    "SlicingError",
    "TimingError",
    "ValidationError",
]


class BayeskinoError(Exception):
    """Base class of every error raised on purpose by bayeskino."""


class ValidationError(BayeskinoError, ValueError):
    """An argument or container field has the wrong shape, dtype or value."""


class ConfigError(ValidationError):
    """A configuration value is out of its allowed range."""


class DemoFileError(ValidationError):
    """A demonstration recording is malformed.

    Attributes:
        path: the file (or ``"<array>"`` for in-memory input).
        row: 0-based data row of the problem, or ``None``.
        column: column name or index of the problem, or ``None``.
    """

    def __init__(
        self, message: str, *, path: str = "<array>", row: int | None = None, column: str | int | None = None
    ) -> None:
        where = f"{path}"
        if row is not None:
            where += f", row {row}"
        if column is not None:
            where += f", column {column}"
        super().__init__(f"{where}: {message}")
        self.path = path
        self.row = row
        self.column = column


class BVHError(ValidationError):
    """A BVH motion-capture file is malformed (carries the 1-based line number)."""

    def __init__(self, message: str, *, path: str = "<string>", line: int | None = None) -> None:
        where = path if line is None else f"{path}:{line}"
        super().__init__(f"{where}: {message}")
        self.path = path
        self.line = line


class ArtifactError(BayeskinoError, OSError):
    """A saved artifact is missing, truncated, corrupt, of another schema version or type."""


class InsufficientDataError(ValidationError):
    """Too little data for the requested fit (too few instances, too short sequences...)."""


class InsufficientDataWarning(UserWarning):
    """Data were dropped because there was too little of it (e.g. a primitive type with one instance)."""


class HSMMError(BayeskinoError):
    """The HSMM model or its inference failed in a way the input explains."""


class HSMMDurationWarning(UserWarning):
    """Posterior segment durations pile up at ``max_duration`` (the truncation cuts real segments)."""


class HSMMConvergenceWarning(UserWarning):
    """The HSMM's chains disagree (split R-hat above the threshold): unmixed chains or several modes."""


class RobotError(ValidationError):
    """A robot description (URDF, spec) is invalid or inconsistent."""


class IKError(BayeskinoError):
    """Inverse kinematics found no solution within tolerance."""


class ScoreError(ValidationError):
    """A score rule cannot be applied to the given losses (e.g. 1/L with L <= 0)."""


class SampleSpaceError(ValidationError):
    """The discrete sample space P(k, j | i) is ill-defined (e.g. a row pruned empty)."""


class PlanningError(BayeskinoError):
    """A planning problem is ill-posed."""


class InvalidStartError(PlanningError, ValidationError):
    """The start configuration is in collision or outside the joint limits."""


class GoalUnreachableError(PlanningError, ValidationError):
    """The goal lies outside the robot's workspace or inside an obstacle."""


class SceneFileError(ValidationError):
    """A scene file is empty or malformed."""


class StartInCollisionError(InvalidStartError, SceneFileError):
    """A given scene puts the task's start posture in collision (found before any planning)."""


class GoalCoveredError(GoalUnreachableError, SceneFileError):
    """An obstacle of a given scene covers one of the task's goal points (found before any planning)."""


class TimingError(ValidationError):
    """A trajectory cannot be timed (bad durations, limits)."""


class SimulationError(BayeskinoError):
    """The physics simulation could not be set up or run."""


class SlicingError(ValidationError):
    """Demonstrations cannot be cut into task slices at their goal points."""


class MissingGoalError(SlicingError):
    """A goal point needed to cut the demonstrations into task slices was not given."""


class GoalMissedError(SlicingError):
    """A demonstration never comes within the capture radius of a goal point.

    Attributes:
        demo_id: the demonstration.
        goal: the goal's name (``"bottle"``, ``"tray"``).
        distance: the demonstration's closest approach to the goal point, m.
    """

    def __init__(self, message: str, *, demo_id: str = "", goal: str = "", distance: float = float("nan")) -> None:
        super().__init__(message)
        self.demo_id = demo_id
        self.goal = goal
        self.distance = distance


class SliceOrderError(SlicingError):
    """A demonstration reaches its goal points in the wrong order (e.g. the tray before the bottle)."""


class SliceTooShortError(SlicingError):
    """Cutting a demonstration at its goal points would leave a slice shorter than the minimum."""
