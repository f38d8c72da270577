"""Human-like joint motion: superposed minimum-jerk submovements and a shaking oscillation.

Human point-to-point arm movements have bell-shaped speed profiles that the minimum-jerk
model fits well (Flash & Hogan 1985); curved and via-point movements are well described as
a superposition of overlapping minimum-jerk submovements (Flash & Henis 1991). A trajectory
here is ``q(t) = q0 + sum_k delta_k s((t - start_k) / duration_k)`` with the minimum-jerk
profile ``s``, so positions and velocities are exact closed forms (no numerical derivative).
All functions are numpy only and vectorised over time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Shake", "Submovement", "min_jerk", "shake_offset", "superpose"]


def min_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The minimum-jerk profile ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` and its derivative.

    Args:
        tau: (...) normalised time; clipped to [0, 1] (0 before, 1 after the movement).

    Returns:
        ``(s, ds/dtau)``, both shaped like ``tau``; ``ds`` is 0 outside (0, 1).
    """
    x = np.clip(tau, 0.0, 1.0)
    s = x**3 * (10.0 - 15.0 * x + 6.0 * x**2)
    ds = 30.0 * x**2 * (1.0 - x) ** 2
    return s, ds


#: Peak of ``ds/dtau`` (at tau = 1/2): a movement of size delta over D seconds peaks at 1.875 delta / D.
MIN_JERK_PEAK_SPEED = 1.875


@dataclass(frozen=True, slots=True)
class Submovement:
    """One minimum-jerk submovement in joint space.

    Attributes:
        start: start time, s.
        duration: duration, s (> 0).
        delta: (J,) joint displacement, rad.
    """

    start: float
    duration: float
    delta: np.ndarray

    @property
    def stop(self) -> float:
        """End time, s."""
        return self.start + self.duration


def superpose(t: np.ndarray, q0: np.ndarray, subs: list[Submovement]) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of ``q0`` plus a sum of submovements.

    Args:
        t: (T,) time, s.
        q0: (J,) initial posture, rad.
        subs: the submovements (may overlap in time).

    Returns:
        ``(q, qd)``: (T, J) joint angles (rad) and exact velocities (rad/s).
    """
    q = np.broadcast_to(np.asarray(q0, float), (t.size, len(q0))).copy()
    qd = np.zeros_like(q)
    for m in subs:
        s, ds = min_jerk((t - m.start) / m.duration)
        q += s[:, None] * m.delta[None, :]
        qd += (ds / m.duration)[:, None] * m.delta[None, :]
    return q, qd


@dataclass(frozen=True, slots=True)
class Shake:
    """A shaking oscillation: ``A r(t) w_j sin(phi(t) + lag_j)`` on each joint j.

    The envelope ``r`` rises and falls with minimum-jerk ramps; the frequency wanders slowly
    by ``freq_wobble`` (relative) at ``wobble_hz``, as a person's shaking rhythm does.

    Attributes:
        start, duration: the oscillation window, s.
        freq_hz: mean frequency, Hz.
        amplitude: A, rad (scales ``weights``).
        weights: (J,) relative amplitude per joint.
        lags: (J,) phase lag per joint, rad.
        ramp: duration of the rise and of the fall of the envelope, s.
        freq_wobble: relative frequency modulation depth.
        wobble_hz: frequency of that modulation, Hz.
        phase0: initial phase, rad.
    """

    start: float
    duration: float
    freq_hz: float
    amplitude: float
    weights: np.ndarray
    lags: np.ndarray
    ramp: float = 0.35
    freq_wobble: float = 0.03
    wobble_hz: float = 0.4
    phase0: float = 0.0


def shake_offset(t: np.ndarray, shake: Shake) -> tuple[np.ndarray, np.ndarray]:
    """Joint offsets and velocities of a :class:`Shake`, zero outside its window.

    Args:
        t: (T,) time, s.
        shake: the oscillation.

    Returns:
        ``(dq, dqd)``: (T, J) offsets (rad) and exact velocities (rad/s).
    """
    u = t - shake.start
    up, dup = min_jerk(u / shake.ramp)
    down, ddown = min_jerk((shake.duration - u) / shake.ramp)
    env = up * down
    denv = dup / shake.ramp * down - up * ddown / shake.ramp
    w = 2.0 * np.pi * shake.wobble_hz
    f = shake.freq_hz * (1.0 + shake.freq_wobble * np.sin(w * u))
    # phi = 2 pi * integral of f from the window start.
    phi = shake.phase0 + 2.0 * np.pi * shake.freq_hz * (u + shake.freq_wobble * (1.0 - np.cos(w * u)) / w)
    arg = phi[:, None] + shake.lags[None, :]
    amp = shake.amplitude * shake.weights[None, :]
    dq = amp * env[:, None] * np.sin(arg)
    dqd = amp * (denv[:, None] * np.sin(arg) + env[:, None] * np.cos(arg) * (2.0 * np.pi * f)[:, None])
    inside = ((u >= 0) & (u <= shake.duration))[:, None]
    return np.where(inside, dq, 0.0), np.where(inside, dqd, 0.0)
