"""Synthetic bartender demonstrations with ground-truth phases.

A stand-in for the paper's five ~30 s Perception Neuron recordings of a person picking a
bottle from the table, shaking it, placing it on a tray and returning to rest, already
mapped onto the Kinova Gen3 (see :mod:`bayeskino.demos.task` for the workcell).

How one demonstration is made:

1. **Keyposes** (task-space targets for the tool frame) are drawn around the nominal task
   geometry: the bottle and tray move by up to ``target_jitter`` (default 3 cm), the shaking
   pose and the via points by similar amounts. :func:`bayeskino.kinematics.ik` turns them into
   joint angles, warm-started from the nominal keypose chain (rest -> ... -> retreat, each
   solved from the previous one), so all demonstrations stay in one IK branch.
2. **Motion** between keyposes is a superposition of minimum-jerk submovements in joint
   space (:mod:`bayeskino.demos.motion`): bell-shaped speed profiles; the reach and the carry
   go through a via point with overlapping submovements (a curved, indirect path), and
   consecutive phases partly overlap as human movements do. Every submovement is slow enough
   to stay below 65 % (45 % when two overlap) of the Gen3 velocity limits.
3. **Shake**: an oscillation of ``shake_hz`` (default 2.3-3.7 Hz) for ``shake_seconds``
   (default 3-5 s), mostly in the elbow (joint_4) and wrist (joint_6), with some shoulder
   (joint_2); the amplitude is set by a peak joint speed of 45-60 % of the velocity limit,
   which gives 0.03-0.06 rad at the elbow (a Gen3 cannot shake as hard as a person).
4. **Timing** of every phase varies by up to ``timing_jitter`` (default ±15 %).
5. **Sensor**: slow postural sway (0.1-0.5 Hz, ~2 mrad), white noise on the angles
   (``noise_q``) and on the velocities (``noise_qd``). Velocities are the exact derivative of
   the noise-free signal plus their own noise, as an IMU suit's gyroscopes would give.

Phases (:data:`PHASE_NAMES`; the last "rest" reuses label 0):

=========  ======================================================  ===============
phase      what happens                                             nominal length
=========  ======================================================  ===============
rest       hold the rest posture                                    2.6 s
reach      rest -> above the bottle, through a raised via point     ~3.0 s
grasp      slow descent onto the bottle neck, hold while closing    2.0 s
lift       lift the bottle straight up                              1.5 s
to_shake   bring the bottle to the shaking pose                     2.3 s
shake      2-4 Hz oscillation, elbow and wrist                      3-5 s
carry      shaking pose -> above the tray along an outward arc      ~3.0 s
place      lower onto the tray, hold while opening                  2.2 s
retreat    lift the gripper up and back from the tray               1.4 s
reset      back to the rest posture                                 2.8 s
rest       hold the rest posture                                    2.2 s
=========  ======================================================  ===============

Slices (:data:`SLICE_PHASES`): ``pick`` = rest, reach, grasp (ends holding the bottle);
``place`` = lift, to_shake, shake, carry, place (ends with the bottle on the tray);
``reset`` = retreat, reset, rest. Goals are the tool positions at the last sample of each
slice (noise-free FK), in the robot base frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeskino.containers.demos import SLICE_NAMES, Demonstration, DemoSet, TaskGeometry
from bayeskino.containers.robot import RobotSpec
from bayeskino.demos.motion import MIN_JERK_PEAK_SPEED, Shake, Submovement, shake_offset, superpose
from bayeskino.demos.task import GRASP_HEIGHT, bartender_task, tool_pose
from bayeskino.errors import ConfigError, IKError
from bayeskino.kinematics import ee_pose, fk, gen3_spec, ik

__all__ = ["KEYPOSE_NAMES", "PHASE_NAMES", "SLICE_PHASES", "make_bartender_demos"]

#: Ground-truth phase names; a demonstration visits 0, 1, ..., 9, 0.
PHASE_NAMES: tuple[str, ...] = (
    "rest",
    "reach",
    "grasp",
    "lift",
    "to_shake",
    "shake",
    "carry",
    "place",
    "retreat",
    "reset",
)
#: The order in which a demonstration visits the phases (indices into PHASE_NAMES).
PHASE_SEQUENCE: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 0)
#: Phases of each task slice.
SLICE_PHASES: dict[str, tuple[str, ...]] = {
    "pick": ("rest", "reach", "grasp"),
    "place": ("lift", "to_shake", "shake", "carry", "place"),
    "reset": ("retreat", "reset", "rest"),
}
#: Task-space keyposes, in the order the motion visits them (after the rest posture).
KEYPOSE_NAMES: tuple[str, ...] = (
    "reach_via",
    "pregrasp",
    "grasp",
    "lift",
    "shake",
    "carry_via",
    "above_tray",
    "place",
    "retreat",
)
#: Which joints shake and how much (relative): shoulder joint_2, elbow joint_4, wrist joint_6.
_SHAKE_WEIGHTS = np.array([0.0, 0.3, 0.0, 1.0, 0.08, 0.8, 0.05])
_SHAKE_LAGS = np.array([0.0, -0.2, 0.0, 0.0, 0.5, 0.35, 0.0])
_SPEED_SINGLE = 0.65  # largest share of qd_max a lone submovement may use
_SPEED_OVERLAP = 0.45  # ... and each of two overlapping ones
_CLEARANCE = 0.01  # m, least distance of the arm's capsules (and the carried bottle) to the table


@dataclass(frozen=True, slots=True)
class _Targets:
    """Tool-frame targets of one demonstration (or of the nominal task)."""

    poses: np.ndarray  # (K, 4, 4) in KEYPOSE_NAMES order


def _targets(task: TaskGeometry, rest_tool: np.ndarray, rng: np.random.Generator | None, jitter: float) -> _Targets:
    """Keypose targets around the nominal geometry; ``rng=None`` gives the nominal ones."""

    def u(scale: float, size: int = 3) -> np.ndarray:
        return np.zeros(size) if rng is None else rng.uniform(-scale, scale, size)

    flat = np.array([1.0, 1.0, 0.0])
    up = np.array([0.0, 0.0, 1.0])
    bottle = task.bottle_base + u(jitter) * flat
    tray = task.tray_base + u(jitter) * flat
    grasp_h = GRASP_HEIGHT + u(0.01, 1)[0]
    grasp = bottle + grasp_h * up
    pregrasp = grasp + (0.10 + u(0.02, 1)[0]) * up
    reach_via = 0.5 * (rest_tool + pregrasp) + 0.09 * up + u(0.04)
    lift = grasp + (0.16 + u(0.02, 1)[0]) * up
    shake = task.shake + u(jitter)
    place = tray + (task.tray_size[2] + grasp_h) * up
    above = place + (0.10 + u(0.02, 1)[0]) * up
    mid = 0.5 * (shake + above)
    outward = np.array([mid[0], mid[1], 0.0]) / np.hypot(mid[0], mid[1])
    carry_via = mid + 0.10 * outward + 0.06 * up + u(0.03)
    tray_dir = np.array([place[0], place[1], 0.0]) / np.hypot(place[0], place[1])
    retreat = place + (0.14 + u(0.02, 1)[0]) * up - (0.06 + u(0.02, 1)[0]) * tray_dir
    down = np.pi / 2
    shake_pitch = np.deg2rad(70.0) + u(np.deg2rad(5.0), 1)[0]
    spec_ = [
        (reach_via, np.deg2rad(80.0)),
        (pregrasp, down),
        (grasp, down),
        (lift, down),
        (shake, shake_pitch),
        (carry_via, np.deg2rad(80.0)),
        (above, down),
        (place, down),
        (retreat, down),
    ]
    poses = []
    for i, (p, pitch) in enumerate(spec_):
        az = u(np.deg2rad(4.0), 1)[0] if KEYPOSE_NAMES[i] == "shake" else np.arctan2(p[1], p[0])
        poses.append(tool_pose(p, az, pitch))
    return _Targets(np.stack(poses))


def _nominal_keyposes(spec: RobotSpec, task: TaskGeometry, rest_tool: np.ndarray) -> np.ndarray:
    """(K, J) nominal keyposes, each solved warm-started from the previous one."""
    targets = _targets(task, rest_tool, None, 0.0).poses
    out = []
    q_prev = np.asarray(task.rest_q, float)
    for k, pose in enumerate(targets):
        res = ik(spec, pose, seed=k, q_init=q_prev, restarts=0, branch="nearest")
        if not res.all_succeeded:
            res = ik(spec, pose, seed=k, q_init=q_prev, restarts=16, branch="nearest")
        if not res.all_succeeded:
            raise IKError(
                f"nominal keypose {KEYPOSE_NAMES[k]!r} of the bartender task is not reachable; check the task."
            )
        q_prev = res.q[0]
        out.append(q_prev)
    return np.stack(out)


def _solve_keyposes(spec: RobotSpec, targets: np.ndarray, nominal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, K, J) keyposes of N demonstrations' (N, K, 4, 4) targets, in the nominal IK branch."""
    n, k = targets.shape[:2]
    q_init = np.broadcast_to(nominal, (n, k, nominal.shape[1])).reshape(n * k, -1)
    flat = targets.reshape(n * k, 4, 4)
    res = ik(spec, flat, seed=rng, q_init=q_init, restarts=0, branch="nearest")
    q, ok = np.array(res.q), np.array(res.success)
    if not ok.all():
        # Continuation: walk the target from the nominal keypose to the perturbed one in small
        # steps, warm-starting each step from the last, so the solution cannot change branch.
        bad = np.flatnonzero(~ok)
        nominal_pos = ee_pose(spec, q_init[bad])[:, :3, 3]
        q_walk = q_init[bad].copy()
        for alpha in (0.25, 0.5, 0.75, 1.0):
            step = flat[bad].copy()
            step[:, :3, 3] = (1 - alpha) * nominal_pos + alpha * flat[bad, :3, 3]
            walk = ik(spec, step, seed=rng, q_init=q_walk, restarts=0, branch="nearest")
            q_walk = np.array(walk.q)
        q[bad], ok[bad] = q_walk, walk.success
    far = np.max(np.abs(q - q_init), axis=1) > 0.8  # jumped to another IK branch
    if not ok.all() or far.any():
        i = int(np.flatnonzero(~ok | far)[0])
        raise IKError(
            f"keypose {KEYPOSE_NAMES[i % k]!r} of demonstration {i // k} has no IK solution near the nominal "
            "posture; reduce target_jitter."
        )
    lo, hi = spec.q_min + 0.05, spec.q_max - 0.05
    if np.any((q < lo) | (q > hi)):
        i = int(np.flatnonzero(np.any((q < lo) | (q > hi), axis=1))[0])
        raise IKError(
            f"keypose {KEYPOSE_NAMES[i % k]!r} of demonstration {i // k} lies within 0.05 rad of a joint limit; "
            "reduce target_jitter."
        )
    return q.reshape(n, k, -1)


def _min_duration(delta: np.ndarray, qd_max: np.ndarray, share: float) -> float:
    """Shortest minimum-jerk duration (s) keeping the peak speed of ``delta`` under share * qd_max."""
    return float(MIN_JERK_PEAK_SPEED * np.max(np.abs(delta) / (share * qd_max)))


@dataclass(frozen=True, slots=True)
class _Schedule:
    subs: list[Submovement]
    shake: Shake
    bounds: np.ndarray  # (len(PHASE_SEQUENCE) + 1,) phase start times, the last is the end, s


def _schedule(
    rng: np.random.Generator,
    rest_q: np.ndarray,
    end_q: np.ndarray,
    keys: np.ndarray,
    qd_max: np.ndarray,
    *,
    timing_jitter: float,
    shake_hz: tuple[float, float],
    shake_seconds: tuple[float, float],
) -> _Schedule:
    """Lay the submovements, the shake and the phase boundaries of one demonstration on a time line."""
    kq = dict(zip(KEYPOSE_NAMES, keys, strict=True))

    def f() -> float:
        return float(rng.uniform(1.0 - timing_jitter, 1.0 + timing_jitter))

    subs: list[Submovement] = []
    bounds = [0.0]

    def single(q_from: np.ndarray, q_to: np.ndarray, nominal: float, start: float) -> float:
        d = q_to - q_from
        dur = max(nominal * f(), _min_duration(d, qd_max, _SPEED_SINGLE))
        subs.append(Submovement(start, dur, d))
        return start + dur

    def via(q_from: np.ndarray, q_via: np.ndarray, q_to: np.ndarray, nominal: float, start: float) -> float:
        d1, d2 = q_via - q_from, q_to - q_via
        s = f()
        dur1 = max(nominal * s, _min_duration(d1, qd_max, _SPEED_OVERLAP))
        dur2 = max(nominal * s * rng.uniform(0.9, 1.1), _min_duration(d2, qd_max, _SPEED_OVERLAP))
        start2 = start + dur1 * rng.uniform(0.5, 0.65)  # the second submovement starts before the first ends
        subs.append(Submovement(start, dur1, d1))
        subs.append(Submovement(start2, dur2, d2))
        return max(start + dur1, start2 + dur2)

    t = 2.6 * f()  # rest
    bounds.append(t)
    t = via(rest_q, kq["reach_via"], kq["pregrasp"], 1.9, t)  # reach
    bounds.append(t)
    t = single(kq["pregrasp"], kq["grasp"], 1.3, t) + 0.7 * f()  # grasp: descend, close the gripper
    bounds.append(t)
    lift_start = t
    t = single(kq["grasp"], kq["lift"], 1.5, t)  # lift
    t -= rng.uniform(0.0, 0.15) * (t - lift_start)  # to_shake starts while the lift ends
    bounds.append(t)
    t = single(kq["lift"], kq["shake"], 2.3, t) + rng.uniform(0.05, 0.25)  # to_shake, a short settle
    bounds.append(t)
    freq = float(rng.uniform(*shake_hz))
    dur = float(rng.uniform(*shake_seconds))
    share = float(rng.uniform(0.45, 0.6))
    nz = _SHAKE_WEIGHTS > 0
    amp = share * float(np.min(qd_max[nz] / _SHAKE_WEIGHTS[nz])) / (2.0 * np.pi * freq * (1.0 + 0.03))
    shake = Shake(
        start=t,
        duration=dur,
        freq_hz=freq,
        amplitude=amp,
        weights=_SHAKE_WEIGHTS * rng.uniform(0.85, 1.0, _SHAKE_WEIGHTS.size),
        lags=_SHAKE_LAGS,
        phase0=float(rng.uniform(0, 2 * np.pi)),
    )
    t += dur
    bounds.append(t)
    t = via(kq["shake"], kq["carry_via"], kq["above_tray"], 1.8, t)  # carry
    bounds.append(t)
    t = single(kq["above_tray"], kq["place"], 1.5, t) + 0.7 * f()  # place: lower, open the gripper
    bounds.append(t)
    retreat_start = t
    t = single(kq["place"], kq["retreat"], 1.4, t)  # retreat
    t -= rng.uniform(0.0, 0.15) * (t - retreat_start)
    bounds.append(t)
    t = single(kq["retreat"], end_q, 2.8, t)  # reset
    bounds.append(t)
    t += 2.2 * f()  # rest
    bounds.append(t)
    return _Schedule(subs, shake, np.array(bounds))


def _table_clearance(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """(T,) least height above the table top of the arm's collision capsules (links past the shoulder), m."""
    frames = fk(spec, q)[:, spec.capsule_link]  # (T, C, 4, 4)
    rot, pos = frames[..., :3, :3], frames[..., :3, 3]
    a = np.einsum("tcij,cj->tci", rot, spec.capsule_a) + pos
    b = np.einsum("tcij,cj->tci", rot, spec.capsule_b) + pos
    low = np.minimum(a[..., 2], b[..., 2]) - spec.capsule_radius
    mounted = spec.capsule_link <= 1  # base and shoulder stand on the table by design
    return low[:, ~mounted].min(axis=1)


def _one_demo(
    index: int,
    rng: np.random.Generator,
    spec: RobotSpec,
    task: TaskGeometry,
    keys: np.ndarray,
    rest_q: np.ndarray,
    end_q: np.ndarray,
    *,
    rate_hz: float,
    timing_jitter: float,
    shake_hz: tuple[float, float],
    shake_seconds: tuple[float, float],
    noise_q: float,
    noise_qd: float,
) -> tuple[Demonstration, dict[str, np.ndarray], tuple[int, int], np.ndarray]:
    sched = _schedule(
        rng,
        rest_q,
        end_q,
        keys,
        spec.qd_max,
        timing_jitter=timing_jitter,
        shake_hz=shake_hz,
        shake_seconds=shake_seconds,
    )
    n_samples = int(np.floor(sched.bounds[-1] * rate_hz + 1e-9)) + 1
    t = np.arange(n_samples) / rate_hz
    q, qd = superpose(t, rest_q, sched.subs)
    dq, dqd = shake_offset(t, sched.shake)
    q, qd = q + dq, qd + dqd
    # Postural sway: two slow sinusoids per joint.
    j = q.shape[1]
    amp = rng.uniform(0.5e-3, 2e-3, (2, j))
    freq = rng.uniform(0.1, 0.5, (2, j))
    ph = rng.uniform(0, 2 * np.pi, (2, j))
    arg = 2 * np.pi * freq[:, None, :] * t[None, :, None] + ph[:, None, :]
    q += np.sum(amp[:, None, :] * np.sin(arg), axis=0)
    qd += np.sum(amp[:, None, :] * 2 * np.pi * freq[:, None, :] * np.cos(arg), axis=0)
    smooth = q.copy()

    seq = np.array(PHASE_SEQUENCE)
    which = np.clip(np.searchsorted(sched.bounds, t, side="right") - 1, 0, seq.size - 1)
    phase = seq[which]
    # Slice boundaries: pick ends where "lift" begins, place ends where "retreat" begins.
    s1 = int(np.searchsorted(t, sched.bounds[PHASE_SEQUENCE.index(3)]))
    s2 = int(np.searchsorted(t, sched.bounds[PHASE_SEQUENCE.index(8)]))

    clear = _table_clearance(spec, smooth)
    tool = ee_pose(spec, smooth)
    # The carried bottle hangs GRASP_HEIGHT below the tool along its z axis (to_shake, shake, carry).
    holding = (which >= PHASE_SEQUENCE.index(4)) & (which <= PHASE_SEQUENCE.index(6))
    bottle_bottom = tool[:, 2, 3] + tool[:, 2, 2] * GRASP_HEIGHT
    worst = min(float(clear.min()), float(bottle_bottom[holding].min()) if holding.any() else np.inf)
    if worst < _CLEARANCE:
        raise ConfigError(
            f"synthetic demonstration {index} comes {worst:.3f} m from the table top; reduce target_jitter "
            "or move the task geometry up."
        )
    q = q + rng.normal(0.0, noise_q, q.shape)
    qd = qd + rng.normal(0.0, noise_qd, qd.shape)
    if np.any(np.abs(qd) > spec.qd_max) or np.any((q < spec.q_min) | (q > spec.q_max)):
        raise ConfigError(
            f"synthetic demonstration {index} leaves the joint or velocity limits; lower the noise or the jitter."
        )
    demo = Demonstration(t=t, q=q, qd=qd, phase=phase, demo_id=f"bartender_{index:02d}")
    truth = {
        "shake_hz": np.array(sched.shake.freq_hz),
        "shake_amplitude": np.array(sched.shake.amplitude * sched.shake.weights[3]),
        "shake_start": np.array(sched.shake.start),
        "shake_stop": np.array(sched.shake.start + sched.shake.duration),
        "phase_bounds": sched.bounds,
        "keyposes": np.concatenate([rest_q[None], keys, end_q[None]]),
        "min_table_clearance": np.array(worst),
    }
    goals = np.stack([tool[s1 - 1, :3, 3], tool[s2 - 1, :3, 3], tool[-1, :3, 3]])
    return demo, truth, (s1, s2), goals


def make_bartender_demos(
    n: int = 5,
    *,
    seed: int,
    rate_hz: float = 50.0,
    timing_jitter: float = 0.15,
    target_jitter: float = 0.03,
    shake_hz: tuple[float, float] = (2.3, 3.7),
    shake_seconds: tuple[float, float] = (3.0, 5.0),
    noise_q: float = 1.5e-3,
    noise_qd: float = 1e-2,
    spec: RobotSpec | None = None,
    task: TaskGeometry | None = None,
) -> DemoSet:
    """Synthetic bartender demonstrations on the Gen3 with ground-truth phases and slices.

    See the module docstring for how they are made. Demonstration ``k`` depends only on
    ``seed`` and ``k`` (not on ``n``), so a larger ``n`` extends a smaller set.

    Args:
        n: number of demonstrations.
        seed: random seed (keyword-only, no default).
        rate_hz: sampling rate, Hz (>= 10: the shake must stay below Nyquist).
        timing_jitter: relative variation of each phase's duration (0.15: ±15 %).
        target_jitter: variation of the bottle, tray and shaking positions, m (each axis).
        shake_hz: range of the shaking frequency, Hz.
        shake_seconds: range of the shaking duration, s.
        noise_q: standard deviation of the angle noise, rad.
        noise_qd: standard deviation of the velocity noise, rad/s.
        spec: the robot (default :func:`bayeskino.kinematics.gen3_spec`; a 7-joint Gen3-like arm).
        task: the task geometry (default :func:`bayeskino.demos.task.bartender_task`).

    Returns:
        A :class:`DemoSet` with ``phase_names`` = :data:`PHASE_NAMES`, slices ``pick``,
        ``place``, ``reset`` tiling every demonstration, goals ``bottle``, ``tray``, ``rest``
        (N, 3) m, the nominal ``task``, and ``ground_truth`` with per-demonstration
        ``shake_hz`` (N,), ``shake_amplitude`` (N,) rad at the elbow, ``shake_start`` and
        ``shake_stop`` (N,) s, ``phase_bounds`` (N, 12) s (start of each entry of
        ``PHASE_SEQUENCE``, then the end), ``keyposes`` (N, 11, J) rad (rest, the
        :data:`KEYPOSE_NAMES`, final rest) and ``min_table_clearance`` (N,) m.

    Raises:
        ConfigError: a parameter is out of range, or the variation it asks for drives the arm
            into the table or past its limits.
        IKError: a keypose has no IK solution near the nominal posture.
    """
    if n < 1:
        raise ConfigError(f"n must be >= 1, got {n}.")
    if not shake_hz[0] > 0 or shake_hz[1] < shake_hz[0]:
        raise ConfigError(f"shake_hz must be an increasing (low, high) pair of positive Hz, got {shake_hz}.")
    if not rate_hz >= max(10.0, 2.5 * shake_hz[1]):
        raise ConfigError(
            f"rate_hz must be >= {max(10.0, 2.5 * shake_hz[1]):.1f} Hz to resolve a {shake_hz[1]} Hz shake, "
            f"got {rate_hz}."
        )
    if not 0 <= timing_jitter < 0.5:
        raise ConfigError(f"timing_jitter must be in [0, 0.5), got {timing_jitter}.")
    if not 0 <= target_jitter <= 0.08:
        raise ConfigError(f"target_jitter must be in [0, 0.08] m, got {target_jitter}.")
    if not shake_seconds[0] >= 1.0 or shake_seconds[1] < shake_seconds[0]:
        raise ConfigError(f"shake_seconds must be an increasing pair >= 1 s, got {shake_seconds}.")
    if noise_q < 0 or noise_qd < 0:
        raise ConfigError("noise_q and noise_qd must be >= 0.")
    spec = gen3_spec() if spec is None else spec
    if spec.num_joints != 7:
        raise ConfigError(f"the bartender generator is written for a 7-joint arm, got {spec.num_joints}.")
    task = bartender_task(spec) if task is None else task

    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]
    rest_tool = ee_pose(spec, np.asarray(task.rest_q)[None])[0, :3, 3]
    nominal = _nominal_keyposes(spec, task, rest_tool)
    rest_qs = np.stack([task.rest_q + r.normal(0.0, 0.02, 7) for r in rngs])
    end_qs = np.stack([q + r.normal(0.0, 0.01, 7) for q, r in zip(rest_qs, rngs, strict=True)])
    rest_tools = ee_pose(spec, rest_qs)[:, :3, 3]
    targets = np.stack([_targets(task, rt, r, target_jitter).poses for rt, r in zip(rest_tools, rngs, strict=True)])
    keys = _solve_keyposes(spec, targets, nominal, np.random.default_rng(np.random.SeedSequence(seed).spawn(n + 1)[-1]))

    demos, truths, cuts, goals = [], [], [], []
    for i in range(n):
        d, tr, cut, g = _one_demo(
            i,
            rngs[i],
            spec,
            task,
            keys[i],
            rest_qs[i],
            end_qs[i],
            rate_hz=rate_hz,
            timing_jitter=timing_jitter,
            shake_hz=shake_hz,
            shake_seconds=shake_seconds,
            noise_q=noise_q,
            noise_qd=noise_qd,
        )
        demos.append(d)
        truths.append(tr)
        cuts.append(cut)
        goals.append(g)
    slices = {
        SLICE_NAMES[0]: tuple((0, s1) for s1, _ in cuts),
        SLICE_NAMES[1]: tuple((s1, s2) for s1, s2 in cuts),
        SLICE_NAMES[2]: tuple((s2, d.num_samples) for (_, s2), d in zip(cuts, demos, strict=True)),
    }
    g = np.stack(goals)  # (N, 3 slices, 3)
    return DemoSet(
        demos=tuple(demos),
        joint_names=spec.joint_names,
        slices=slices,
        phase_names=PHASE_NAMES,
        goals={"bottle": g[:, 0], "tray": g[:, 1], "rest": g[:, 2]},
        robot=spec.name,
        ground_truth={k: np.stack([tr[k] for tr in truths]) for k in truths[0]},
        task=task,
    )
