"""Demonstration containers (numpy only)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from bayeskino.containers._validate import FrozenDict, check, frozen_array, frozen_mapping
from bayeskino.errors import ValidationError

__all__ = ["SLICE_GOALS", "SLICE_NAMES", "DemoSet", "Demonstration", "TaskGeometry"]

#: The bartender task's slices, in order, as the paper fits them (one HSMM each).
SLICE_NAMES: tuple[str, ...] = ("pick", "place", "reset")
#: The goal point at the end of each slice.
SLICE_GOALS: Mapping[str, str] = FrozenDict({"pick": "bottle", "place": "tray", "reset": "rest"})


@dataclass(frozen=True, slots=True, eq=False)
class TaskGeometry:
    """Nominal geometry of the bartender task in the robot base frame (table top at z = 0).

    Attributes:
        rest_q: (J,) rest joint posture the task starts and ends in, rad.
        goals: goal name (``"bottle"``, ``"tray"``, ``"rest"``, the values of
            :data:`SLICE_GOALS`) -> (3,) nominal tool-frame (TCP) position at the end of the
            slice that reaches it, m.
        bottle_base: (3,) centre of the bottle's bottom face, m.
        tray_base: (3,) centre of the tray's bottom face, m.
        shake: (3,) nominal tool position of the shaking pose, m.
        bottle_size: (2,) bottle radius and height, m.
        tray_size: (3,) tray edge lengths, m.
        name: free label.
    """

    rest_q: np.ndarray
    goals: Mapping[str, np.ndarray]
    bottle_base: np.ndarray
    tray_base: np.ndarray
    shake: np.ndarray
    bottle_size: np.ndarray
    tray_size: np.ndarray
    name: str = "bartender"

    def __post_init__(self) -> None:
        frozen_array(self, "rest_q", self.rest_q, ndim=1)
        goals = {str(k): np.asarray(v, float) for k, v in dict(self.goals).items()}
        for k, v in goals.items():
            check(v.shape == (3,) and bool(np.all(np.isfinite(v))), self, f"goal {k!r} must be 3 finite numbers.")
        frozen_mapping(self, "goals", goals)
        for n in ("bottle_base", "tray_base", "shake"):
            frozen_array(self, n, getattr(self, n), shape=(3,))
        check(bool(np.all(frozen_array(self, "bottle_size", self.bottle_size, shape=(2,)) > 0)), self, "sizes > 0.")
        check(bool(np.all(frozen_array(self, "tray_size", self.tray_size, shape=(3,)) > 0)), self, "sizes > 0.")


@dataclass(frozen=True, slots=True, eq=False)
class Demonstration:
    """One recorded demonstration in joint space.

    Attributes:
        t: (T,) time stamps, s, strictly increasing.
        q: (T, J) joint angles, rad.
        qd: (T, J) joint velocities, rad/s.
        phase: (T,) int ground-truth phase labels (index into ``DemoSet.phase_names``) or None.
        demo_id: free identifier.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    phase: np.ndarray | None = None
    demo_id: str = ""

    def __post_init__(self) -> None:
        t = frozen_array(self, "t", self.t, ndim=1)
        check(t.size >= 2, self, f"{self.demo_id!r}: needs at least 2 samples, got {t.size}.")
        check(bool(np.all(np.diff(t) > 0)), self, f"{self.demo_id!r}: time stamps must be strictly increasing.")
        q = frozen_array(self, "q", self.q, ndim=2)
        check(q.shape[0] == t.size, self, f"{self.demo_id!r}: q has {q.shape[0]} rows but t has {t.size}.")
        frozen_array(self, "qd", self.qd, shape=q.shape)
        if self.phase is not None:
            p = frozen_array(self, "phase", self.phase, shape=(t.size,), dtype=np.int64)
            check(bool(np.all(p >= 0)), self, "phase labels must be non-negative.")

    @property
    def num_samples(self) -> int:
        """Number of samples T."""
        return int(self.t.size)

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return int(self.q.shape[1])

    @property
    def dt(self) -> float:
        """Median sample period, s."""
        return float(np.median(np.diff(self.t)))


@dataclass(frozen=True, slots=True, eq=False)
class DemoSet:
    """A set of demonstrations of one task, with its task slices and goal points.

    Attributes:
        demos: the demonstrations (same joint count).
        joint_names: (J,) joint names, as in the robot's URDF.
        slices: slice name -> one half-open ``(start, stop)`` sample range per demonstration.
            The slices of a demonstration tile it: every sample lies in exactly one slice.
        phase_names: names of the ground-truth phase labels (empty when unlabelled).
        goals: goal name -> (N, 3) goal point of each demonstration in the robot base frame, m.
        robot: robot name.
        ground_truth: free per-demonstration ground truth of a synthetic set, name -> array whose
            first axis is N (e.g. ``"shake_hz"`` (N,), ``"phase_bounds"`` (N, P + 1) s); empty
            for recordings.
        task: the nominal task geometry (rest posture, goal points, objects), or None.
    """

    demos: tuple[Demonstration, ...]
    joint_names: tuple[str, ...]
    slices: Mapping[str, tuple[tuple[int, int], ...]] = field(default_factory=dict)
    phase_names: tuple[str, ...] = ()
    goals: Mapping[str, np.ndarray] = field(default_factory=dict)
    robot: str = "kinova_gen3"
    ground_truth: Mapping[str, np.ndarray] = field(default_factory=dict)
    task: TaskGeometry | None = None

    def __post_init__(self) -> None:
        demos = tuple(self.demos)
        check(len(demos) >= 1, self, "needs at least one demonstration.")
        object.__setattr__(self, "demos", demos)
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "phase_names", tuple(self.phase_names))
        j = len(self.joint_names)
        for d in demos:
            check(isinstance(d, Demonstration), self, "demos must be Demonstration values.")
            check(d.num_joints == j, self, f"demo {d.demo_id!r} has {d.num_joints} joints, joint_names has {j}.")
            if d.phase is not None and self.phase_names:
                check(int(d.phase.max()) < len(self.phase_names), self, "a phase label exceeds phase_names.")
        slices: dict[str, tuple[tuple[int, int], ...]] = {}
        for name, ranges in dict(self.slices).items():
            rr = tuple((int(a), int(b)) for a, b in ranges)
            check(len(rr) == len(demos), self, f"slice {name!r} needs one range per demonstration.")
            for (a, b), d in zip(rr, demos, strict=True):
                check(
                    0 <= a < b <= d.num_samples, self, f"slice {name!r} range {(a, b)} is outside demo {d.demo_id!r}."
                )
            slices[name] = rr
        if slices:
            for n, d in enumerate(demos):
                cover = np.zeros(d.num_samples, int)
                for rr in slices.values():
                    cover[rr[n][0] : rr[n][1]] += 1
                if not np.all(cover == 1):
                    raise ValidationError(
                        f"DemoSet: the slices of demo {d.demo_id!r} must cover every sample exactly once."
                    )
        object.__setattr__(self, "slices", FrozenDict(slices))
        goals = {k: np.asarray(v, float) for k, v in dict(self.goals).items()}
        for k, v in goals.items():
            check(v.shape == (len(demos), 3), self, f"goal {k!r} must have shape ({len(demos)}, 3), got {v.shape}.")
            check(bool(np.all(np.isfinite(v))), self, f"goal {k!r} contains NaN or inf.")
        frozen_mapping(self, "goals", goals)
        truth = {str(k): np.asarray(v) for k, v in dict(self.ground_truth).items()}
        for k, v in truth.items():
            check(
                v.ndim >= 1 and v.shape[0] == len(demos),
                self,
                f"ground_truth {k!r} needs a first axis of {len(demos)}.",
            )
        frozen_mapping(self, "ground_truth", truth)
        check(self.task is None or isinstance(self.task, TaskGeometry), self, "task must be a TaskGeometry or None.")
        if self.task is not None:
            check(self.task.rest_q.size == j, self, f"task.rest_q has {self.task.rest_q.size} joints, not {j}.")

    def __len__(self) -> int:
        return len(self.demos)

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return len(self.joint_names)

    @property
    def rate_hz(self) -> float:
        """Median sampling rate over all demonstrations, Hz."""
        return float(1.0 / np.median(np.concatenate([np.diff(d.t) for d in self.demos])))

    def slice_phases(self, name: str) -> tuple[np.ndarray | None, ...]:
        """Per demonstration, the ground-truth phase labels restricted to slice ``name`` (or None)."""
        if name not in self.slices:
            raise ValidationError(f"DemoSet has no slice {name!r}; it has {sorted(self.slices)}.")
        return tuple(
            None if d.phase is None else d.phase[a:b] for d, (a, b) in zip(self.demos, self.slices[name], strict=True)
        )

    def slice_arrays(self, name: str) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
        """Per demonstration, ``(t, q, qd)`` restricted to slice ``name``."""
        if name not in self.slices:
            raise ValidationError(f"DemoSet has no slice {name!r}; it has {sorted(self.slices)}.")
        return tuple((d.t[a:b], d.q[a:b], d.qd[a:b]) for d, (a, b) in zip(self.demos, self.slices[name], strict=True))

    def save(self, path: str) -> None:
        """Save atomically to ``path`` (``.npz``) through :mod:`bayeskino.io`."""
        from bayeskino.io import save

        save(self, path)

    @staticmethod
    def load(path: str) -> DemoSet:
        """Load a DemoSet saved by :meth:`save`."""
        from bayeskino.io import load

        obj = load(path)
        if not isinstance(obj, DemoSet):
            from bayeskino.errors import ArtifactError

            raise ArtifactError(f"{path}: holds a {type(obj).__name__}, not a DemoSet.")
        return obj
