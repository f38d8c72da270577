"""Reference signals: resampled positions, time scaling, the physics-grid interpolation, and a
demonstration of the bartender task played on the simulated arm."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from bayeskino.containers import JointTrajectory
from bayeskino.errors import ValidationError
from bayeskino.sim import scale_time, simulate, trajectory_from_positions
from bayeskino.sim.reference import reference_on_grid


def test_interpolation_recovers_exact_derivatives():
    t = np.linspace(0.0, 2.0, 101)  # 50 Hz
    coef = np.array([0.3, -0.2, 0.05, 0.01])
    q = np.stack([np.polyval(coef * (j + 1), t) for j in range(3)], axis=1)
    tr = trajectory_from_positions(t, q, rate_hz=100.0, smooth=False)
    assert tr.t.size == 201 and tr.t[-1] == pytest.approx(2.0)
    d1, d2 = np.polyder(coef), np.polyder(coef, 2)
    for j in range(3):
        np.testing.assert_allclose(tr.q[:, j], np.polyval(coef * (j + 1), tr.t), atol=1e-12)
        np.testing.assert_allclose(tr.qd[:, j], np.polyval(d1 * (j + 1), tr.t), atol=1e-10)
        np.testing.assert_allclose(tr.qdd[:, j], np.polyval(d2 * (j + 1), tr.t), atol=1e-8)


def test_smoothing_removes_noise_from_accelerations(rng):
    t = np.arange(0, 6.0, 0.02)
    w = 2 * np.pi * 0.5
    clean = np.sin(w * t)[:, None] * np.ones(2)
    noisy = clean + rng.normal(scale=0.0015, size=clean.shape)  # the demos' sensor noise level
    raw = trajectory_from_positions(t, noisy, smooth=False)
    smooth = trajectory_from_positions(t, noisy)
    true_qdd = -(w**2) * np.sin(w * smooth.t)[:, None]
    inner = slice(20, -20)  # the ends of any smoothing spline are less constrained
    rms_raw = np.sqrt(np.mean((raw.qdd - true_qdd)[inner] ** 2))
    rms_smooth = np.sqrt(np.mean((smooth.qdd - true_qdd)[inner] ** 2))
    assert rms_smooth < 0.05 * w**2 and rms_raw > 10 * rms_smooth, (rms_smooth, rms_raw)
    assert np.abs(smooth.q - np.sin(w * smooth.t)[:, None]).max() < 0.004


def test_time_scale_and_scale_time_agree():
    t = np.linspace(0.0, 1.0, 51)
    q = np.stack([t**3, np.sin(t)], axis=1)
    slow = trajectory_from_positions(t, q, time_scale=2.0, smooth=False)
    base = trajectory_from_positions(t, q, smooth=False)
    scaled = scale_time(base, 2.0)
    assert slow.duration == pytest.approx(2.0) and scaled.duration == pytest.approx(2.0)
    np.testing.assert_allclose(scaled.qd, base.qd / 2.0)
    np.testing.assert_allclose(scaled.qdd, base.qdd / 4.0)
    np.testing.assert_allclose(slow.qd[::2], scaled.qd[::1][: slow.qd[::2].shape[0]], atol=1e-9)
    assert scale_time(base, 0.5).limits_ok is False and scaled.time_scale == 2.0
    with pytest.raises(ValidationError):
        scale_time(base, 0.0)
    with pytest.raises(ValidationError, match="6 samples"):
        trajectory_from_positions(t[:4], q[:4])


def test_reference_on_grid_passes_through_the_samples(motion):
    times, q, qd, qdd = reference_on_grid(motion, 0.001)
    assert times.size == round(motion.duration / 0.001) + 1
    idx = np.round(motion.t / 0.001).astype(int)
    np.testing.assert_allclose(q[idx], motion.q, atol=1e-12)
    np.testing.assert_allclose(qd[idx], motion.qd, atol=1e-9)
    np.testing.assert_allclose(qdd[idx], motion.qdd, atol=1e-9)


@pytest.fixture(scope="module")
def demo_traj(spec) -> JointTrajectory:
    from bayeskino.demos import make_bartender_demos

    demos = make_bartender_demos(n=1, seed=3)
    d = demos.demos[0]
    return trajectory_from_positions(d.t, d.q, rate_hz=100.0, joint_names=demos.joint_names)


def test_a_demonstration_tracks_within_limits(demo_traj, table_scene, spec):
    r = simulate(demo_traj, table_scene, spec)
    assert demo_traj.duration > 20.0  # the whole task: pick, shake, place, reset
    assert np.all(r.tracking_rms < 0.02) and r.torque_ok and r.collision_free, r.summary()
    assert np.all(r.peak_torque <= spec.effort_max)


def test_a_demonstration_five_times_faster_violates(demo_traj, table_scene, spec):
    r = simulate(scale_time(demo_traj, 0.2), table_scene, spec)
    assert not (r.torque_ok and r.tracking_ok), r.summary()
    assert r.torque_ratio.max() > 1.5


def test_a_trajectory_timed_by_the_timing_stage_tracks(table_scene, spec):
    """Phase segments of a demonstration on 20-point phase grids (what primitives look like),
    timed by bayeskino.timing within the Gen3 limits, then played: tracks, within torque limits;
    five times faster it does not."""
    from bayeskino.demos import make_bartender_demos
    from bayeskino.timing import time_segments

    d = make_bartender_demos(n=1, seed=3).demos[0]
    smooth = trajectory_from_positions(d.t, d.q, rate_hz=50.0)
    starts = np.r_[0, np.flatnonzero(np.diff(d.phase)) + 1]
    bounds = np.minimum(np.r_[starts, d.t.size - 1], smooth.t.size - 1)
    segments, durations = [], []
    for a, b in itertools.pairwise(bounds):
        seg = smooth.q[np.linspace(a, b, 20).round().astype(int)].copy()
        if segments:
            seg[0] = segments[-1][-1]
        segments.append(seg)
        durations.append(smooth.t[b] - smooth.t[a])
    timed = time_segments(segments, np.array(durations), spec)
    assert timed.limits_ok and len(segments) == 11
    r = simulate(timed, table_scene, spec)
    assert np.all(r.tracking_rms < 0.02) and r.torque_ok and r.velocity_ok and r.collision_free, r.summary()
    fast = simulate(scale_time(timed, 0.2), table_scene, spec)
    assert not (fast.torque_ok and fast.tracking_ok), fast.summary()
