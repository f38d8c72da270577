"""Timed trajectory container (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bayeskino.containers._validate import check, frozen_array

__all__ = ["JointTrajectory"]


@dataclass(frozen=True, slots=True, eq=False)
class JointTrajectory:
    """A timed joint trajectory at a fixed control rate.

    Attributes:
        t: (T,) time, s, from 0.
        q: (T, J) positions, rad.
        qd: (T, J) velocities, rad/s.
        qdd: (T, J) accelerations, rad/s^2.
        joint_names: (J,) as in the URDF.
        limits_ok: velocity and acceleration limits hold everywhere.
        time_scale: factor by which the posterior durations were stretched (1 = unchanged).
        segment_times: (M + 1,) start time of each primitive, s (the last is the end).
        segment_states: (M,) primitive type of each segment.
        segment_scale: (M,) factor by which each segment's posterior duration was stretched to
            respect the limits (1 = unchanged).
        rate_hz: control rate of the samples, Hz.
        qd_max, qdd_max: (J,) the limits that were checked, rad/s and rad/s^2 (empty if unknown).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    joint_names: tuple[str, ...] = ()
    limits_ok: bool = True
    time_scale: float = 1.0
    segment_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    segment_states: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    segment_scale: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rate_hz: float = 100.0
    qd_max: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qdd_max: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        t = frozen_array(self, "t", self.t, ndim=1)
        check(t.size >= 2 and bool(np.all(np.diff(t) > 0)), self, "t must be strictly increasing.")
        q = frozen_array(self, "q", self.q, shape=(t.size, None))
        frozen_array(self, "qd", self.qd, shape=q.shape)
        frozen_array(self, "qdd", self.qdd, shape=q.shape)
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        check(len(self.joint_names) in (0, q.shape[1]), self, "joint_names must name every joint.")
        frozen_array(self, "segment_times", self.segment_times, ndim=1)
        frozen_array(self, "segment_states", self.segment_states, ndim=1, dtype=np.int64)
        frozen_array(self, "segment_scale", self.segment_scale, ndim=1)
        frozen_array(self, "qd_max", self.qd_max, ndim=1)
        frozen_array(self, "qdd_max", self.qdd_max, ndim=1)

    @property
    def duration(self) -> float:
        """Total duration, s."""
        return float(self.t[-1] - self.t[0])
