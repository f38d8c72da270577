"""Reference signals: a timed trajectory on the physics grid, and sampled positions made timed."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from scipy.interpolate import BSpline, CubicHermiteSpline, make_interp_spline, splrep

from bayeskino.containers.timing import JointTrajectory
from bayeskino.errors import ValidationError

__all__ = ["reference_on_grid", "scale_time", "trajectory_from_positions"]


def reference_on_grid(traj: JointTrajectory, timestep: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Interpolate a trajectory onto the physics grid ``t0 + k * timestep``.

    Positions use the cubic Hermite spline through the samples' positions and velocities
    (C1, and exact at the samples); velocities are its derivative; accelerations are linear
    between the samples' accelerations, so the feed-forward term is the trajectory's own.

    Args:
        traj: the trajectory, T samples.
        timestep: physics step, s.

    Returns:
        ``(times (S,), q (S, J), qd (S, J), qdd (S, J))`` with ``S = round(duration / timestep) + 1``.
    """
    steps = round(traj.duration / timestep)
    times = traj.t[0] + timestep * np.arange(steps + 1)
    times[-1] = min(times[-1], traj.t[-1])
    spline = CubicHermiteSpline(traj.t, traj.q, traj.qd, axis=0)
    qdd = np.stack([np.interp(times, traj.t, traj.qdd[:, j]) for j in range(traj.q.shape[1])], axis=1)
    return times, spline(times), spline(times, 1), qdd


def _noise_level(y: np.ndarray) -> float:
    """Robust white-noise standard deviation of a sampled signal (4th differences, MAD)."""
    d4 = np.diff(y, 4)
    # Var of the 4th difference of white noise = 70 sigma^2; 0.6745 = MAD of a unit Gaussian.
    return float(np.median(np.abs(d4 - np.median(d4))) / 0.6745 / np.sqrt(70.0))


def trajectory_from_positions(
    t: np.ndarray,
    q: np.ndarray,
    *,
    rate_hz: float = 100.0,
    joint_names: Sequence[str] = (),
    time_scale: float = 1.0,
    smooth: bool = True,
) -> JointTrajectory:
    """A timed trajectory from sampled positions (e.g. a 50 Hz demonstration), resampled.

    With ``smooth`` (the default, for recordings with sensor noise) each joint gets a quintic
    smoothing spline (FITPACK ``splrep`` with ``s = T sigma^2``), where the noise level sigma is
    estimated from the median absolute 4th difference of the samples (robust to the motion
    itself, which barely shows in 4th differences at 50 Hz); the noise then no longer shows
    up amplified in the accelerations. Without it a quintic interpolating spline (not-a-knot
    ends) passes exactly through the samples, right for noise-free input.
    Positions, velocities and accelerations are then sampled on a uniform grid at
    ``rate_hz``. ``time_scale`` stretches time: 0.2 plays the motion five times faster.

    Args:
        t: (T,) sample times, s, strictly increasing.
        q: (T, J) positions, rad.
        rate_hz: output sample rate, Hz.
        joint_names: (J,) names, or empty.
        time_scale: factor applied to the durations (> 0).
        smooth: fit a smoothing spline (True) or interpolate (False).

    Returns:
        The trajectory, starting at t = 0.

    Raises:
        ValidationError: fewer than 6 samples, non-increasing time, bad rate or scale.
    """
    t = np.asarray(t, float)
    q = np.asarray(q, float)
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.size:
        raise ValidationError(f"t must be (T,) and q (T, J) with the same T, got {t.shape} and {q.shape}.")
    if t.size < 6 or not np.all(np.diff(t) > 0):
        raise ValidationError("need at least 6 samples with strictly increasing times to fit a spline.")
    if not (rate_hz > 0 and time_scale > 0):
        raise ValidationError(f"rate_hz and time_scale must be positive, got {rate_hz} and {time_scale}.")
    ts = (t - t[0]) * time_scale
    n = int(np.floor(ts[-1] * rate_hz + 1e-9)) + 1
    grid = np.arange(n) / rate_hz
    if smooth:
        splines = [
            BSpline(*splrep(ts, q[:, j], k=5, s=ts.size * _noise_level(q[:, j]) ** 2)) for j in range(q.shape[1])
        ]
        out = [np.stack([s(grid, k) for s in splines], axis=1) for k in range(3)]
    else:
        spline = make_interp_spline(ts, q, k=5, axis=0)
        out = [spline(grid, k) for k in range(3)]
    return JointTrajectory(
        t=grid,
        q=out[0],
        qd=out[1],
        qdd=out[2],
        joint_names=tuple(joint_names),
        time_scale=time_scale,
    )


def scale_time(traj: JointTrajectory, factor: float) -> JointTrajectory:
    """The same path played with every duration multiplied by ``factor``.

    ``factor = 0.2`` is five times faster: velocities grow by 1/0.2, accelerations by 1/0.2².

    Args:
        traj: the trajectory.
        factor: duration factor (> 0).

    Returns:
        The rescaled trajectory (``time_scale`` multiplied by ``factor``; ``limits_ok`` kept
        when slower, False when faster since the limits were not re-checked).
    """
    if not factor > 0:
        raise ValidationError(f"factor must be positive, got {factor}.")
    changes: dict[str, object] = {
        "t": traj.t * factor,
        "qd": traj.qd / factor,
        "qdd": traj.qdd / factor**2,
        "limits_ok": traj.limits_ok if factor >= 1 else False,
        "time_scale": traj.time_scale * factor,
        "segment_times": traj.segment_times * factor,
    }
    if hasattr(traj, "rate_hz"):
        changes["rate_hz"] = traj.rate_hz / factor
    return dataclasses.replace(traj, **changes)
