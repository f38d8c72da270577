"""Helpers of the physics playback tests: a hand-made bartender-like motion, a numpy clearance."""

from __future__ import annotations

import numpy as np

from bayeskino.containers import JointTrajectory, RobotSpec
from bayeskino.kinematics import fk, gen3_spec

#: Home (fact sheet 4.3) and two bartender-like keyposes, rad.
HOME = np.array([0.0, 0.26179939, 3.14159265, -2.26892803, 0.0, 0.95993109, 1.57079633])
PICK = HOME + np.array([-0.7, 0.35, 0.0, 0.25, 0.0, -0.3, 0.0])
SHAKE = HOME + np.array([0.3, -0.25, 0.0, 0.45, 0.0, -0.2, 0.0])


def min_jerk(q0: np.ndarray, q1: np.ndarray, duration: float, rate: float = 100.0):
    """Minimum-jerk move q0 -> q1: (t, q, qd, qdd) sampled at ``rate`` Hz (exact derivatives)."""
    t = np.arange(round(duration * rate) + 1) / rate
    s = t / duration
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    ddp = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    dq = q1 - q0
    return t, q0 + p[:, None] * dq, dp[:, None] * dq, ddp[:, None] * dq


def bartender_motion(rate: float = 100.0) -> JointTrajectory:
    """Home -> pick -> shake (2 s of 1.5 Hz elbow/wrist oscillation) -> home, exact derivatives.

    Within the Gen3's velocity limits and well below the URDF's acceleration limits.
    """
    parts = [min_jerk(HOME, PICK, 2.0, rate), min_jerk(PICK, SHAKE, 2.0, rate)]
    ts = np.arange(round(2.0 * rate) + 1) / rate
    amp = np.array([0.0, 0.0, 0.0, 0.05, 0.0, 0.1, 0.0])
    w = 2 * np.pi * 1.5
    env = np.sin(np.pi * ts / 2.0) ** 2  # smooth on/off so velocity and acceleration start at 0
    denv = np.pi / 2.0 * np.sin(2 * np.pi * ts / 2.0)
    ddenv = np.pi**2 / 2.0 * np.cos(2 * np.pi * ts / 2.0)
    sw, cw = np.sin(w * ts), np.cos(w * ts)
    g, dg, ddg = env * sw, denv * sw + env * w * cw, ddenv * sw + 2 * denv * w * cw - env * w**2 * sw
    parts.append((ts, SHAKE + g[:, None] * amp, dg[:, None] * amp, ddg[:, None] * amp))
    parts.append(min_jerk(SHAKE, HOME, 2.0, rate))
    t_all, q_all, qd_all, qdd_all, offset = [], [], [], [], 0.0
    for i, (t, q, qd, qdd) in enumerate(parts):
        sl = slice(0 if i == 0 else 1, None)
        t_all.append(t[sl] + offset)
        q_all.append(q[sl])
        qd_all.append(qd[sl])
        qdd_all.append(qdd[sl])
        offset += t[-1]
    spec = gen3_spec()
    return JointTrajectory(
        np.concatenate(t_all),
        np.concatenate(q_all),
        np.concatenate(qd_all),
        np.concatenate(qdd_all),
        joint_names=spec.joint_names,
        segment_times=np.array([0.0, 2.0, 4.0, 6.0, 8.0]),
        segment_states=np.array([0, 1, 2, 3]),
    )


def sphere_clearance(spec: RobotSpec, q: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """(T,) smallest distance between the arm's capsules and a sphere, by numpy FK (the planner's view)."""
    frames = fk(spec, q)[:, spec.capsule_link]  # (T, C, 4, 4)
    a = np.einsum("tcij,cj->tci", frames[..., :3, :3], spec.capsule_a) + frames[..., :3, 3]
    b = np.einsum("tcij,cj->tci", frames[..., :3, :3], spec.capsule_b) + frames[..., :3, 3]
    ab = b - a
    s = np.clip(np.einsum("tci,tci->tc", center - a, ab) / np.maximum(np.einsum("tci,tci->tc", ab, ab), 1e-12), 0, 1)
    closest = a + s[..., None] * ab
    d = np.linalg.norm(center - closest, axis=-1) - spec.capsule_radius - radius
    return d.min(axis=1)
