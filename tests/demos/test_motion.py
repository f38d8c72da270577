"""Minimum-jerk submovements and the shake: closed forms checked against finite differences."""

from __future__ import annotations

import numpy as np

from bayeskino.demos.motion import MIN_JERK_PEAK_SPEED, Shake, Submovement, min_jerk, shake_offset, superpose


def test_min_jerk_profile():
    tau = np.linspace(-0.5, 1.5, 2001)
    s, ds = min_jerk(tau)
    assert np.all(s[tau <= 0] == 0) and np.all(s[tau >= 1] == 1)
    assert np.all(np.diff(s) >= 0)  # monotone: no overshoot
    np.testing.assert_allclose(min_jerk(np.array([0.5]))[0], 0.5)
    assert np.max(ds) == MIN_JERK_PEAK_SPEED == 1.875
    inner = (tau > 0) & (tau < 1)
    # Bell-shaped speed: rises to the middle, then falls, symmetric.
    mid = np.argmax(ds)
    assert abs(tau[mid] - 0.5) < 1e-3
    assert np.all(np.diff(ds[inner][: np.sum(tau[inner] < 0.5)]) > 0)
    np.testing.assert_allclose(ds[inner], ds[inner][::-1], atol=1e-9)


def test_superposed_velocity_is_the_derivative():
    t = np.linspace(0, 3, 3001)
    subs = [Submovement(0.2, 1.0, np.array([1.0, -0.5])), Submovement(0.8, 1.5, np.array([-0.3, 0.7]))]
    q, qd = superpose(t, np.array([0.1, 0.2]), subs)
    np.testing.assert_allclose(q[0], [0.1, 0.2])
    np.testing.assert_allclose(q[-1], [0.1 + 1.0 - 0.3, 0.2 - 0.5 + 0.7])
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], atol=1e-4)


def test_shake_velocity_is_the_derivative_and_vanishes_outside():
    t = np.linspace(0, 6, 60001)
    sh = Shake(start=1.0, duration=4.0, freq_hz=3.0, amplitude=0.04, weights=np.array([1.0, 0.5]),
               lags=np.array([0.0, 0.3]), phase0=0.7)  # fmt: skip
    dq, dqd = shake_offset(t, sh)
    np.testing.assert_allclose(np.gradient(dq, t, axis=0)[1:-1], dqd[1:-1], atol=2e-3)
    outside = (t < 1.0) | (t > 5.0)
    assert np.all(dq[outside] == 0) and np.all(dqd[outside] == 0)
    assert np.max(np.abs(dq[:, 0])) <= 0.04 + 1e-12
    # About 3 oscillations per second: count the zero crossings of the velocity in the steady part.
    steady = (t > 1.5) & (t < 4.5)
    crossings = np.sum(np.diff(np.sign(dqd[steady, 0])) != 0)
    assert abs(crossings / 2 / 3.0 - 3.0) < 0.2
