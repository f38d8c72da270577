"""Retargeting a recorded human arm to the Kinova Gen3 by multi-point inverse kinematics.

numpy only (kinematics from :mod:`bayeskino.kinematics`). Following the paper (section III), the
human arm is modelled with the Gen3's structure: a spherical shoulder, an elbow, a spherical
wrist. The recording's key points are mapped onto the robot in four steps:

1. **Human frame.** Each frame's key points are taken relative to the shoulder centre and, with
   ``frame="torso"``, un-rotated by the torso's rotation, so the person walking or turning
   does not move the robot.
2. **Mounting.** A rigid transform ``mounting`` (robot base from human frame) places the
   shoulder at the robot's shoulder centre (the J1/J2 intersection, 0.28481 m above the
   Gen3 base) and turns the recording's axes into the robot's: by default the BVH convention
   (Y up, the person facing +Z, their left +X) goes to the robot's (Z up, forward +X, left +Y).
3. **Scaling.** Segment by segment, the human directions are kept and the lengths are replaced
   by the Gen3's: shoulder → elbow (``forearm_link`` origin, on the J4 axis), elbow → wrist
   centre (``spherical_wrist_2_link`` origin, on the J6 axis), wrist → palm (the tool frame);
   the palm's lateral direction puts one more point at ``side_offset`` from the tool frame
   along ``side_axis``, which fixes the hand's roll (J7).
4. **IK.** Frame by frame, a weighted damped least-squares (Levenberg-Marquardt) over the
   elbow, wrist, palm and palm-side points, warm-started from the previous frame with a
   smoothness penalty ``mu |q - q_prev|^2``, revolute joints kept within their limits. The
   continuous joints are never wrapped after the first frame, so their paths are unwrapped.
   The first frame is solved from many starts; of the near-best solutions the one nearest
   ``q_preferred`` is kept (the key points cannot tell the Gen3's aliased branches apart,
   e.g. ``(q1 + pi, -q2, q3 + pi)``).

The per-frame distance between every robot key point and its target is reported.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from bayeskino.containers.demos import Demonstration, DemoSet
from bayeskino.containers.robot import RobotSpec
from bayeskino.demos.bvh import ArmKeypoints
from bayeskino.errors import ConfigError, ValidationError
from bayeskino.kinematics import fk, gen3_spec, sample_configurations, wrap_continuous

__all__ = [
    "KEYPOINT_NAMES",
    "RetargetConfig",
    "RetargetResult",
    "default_mounting",
    "demos_from_bvh",
    "robot_keypoints",
    "robot_segment_lengths",
    "robot_shoulder",
    "retarget",
    "retarget_demoset",
    "scaled_targets",
]

#: Names of the IK key points, in the order of ``RetargetResult.residuals``.
KEYPOINT_NAMES: tuple[str, ...] = ("elbow", "wrist", "palm", "palm_side")


@dataclass(frozen=True, slots=True, eq=False)
class RetargetConfig:
    """Settings of :func:`retarget`.

    Attributes:
        mounting: (4, 4) robot base from human frame, or None for :func:`default_mounting`
            (the recording's up axis to robot +z, its forward axis to robot +x, the shoulder
            at :func:`robot_shoulder`).
        frame: ``"torso"`` (key points relative to the moving torso) or ``"world"`` (relative
            to the shoulder position only).
        weights: (4,) weights of the elbow, wrist, palm and palm-side residuals.
        smoothness: mu of the penalty ``mu |q - q_prev|^2``, m^2/rad^2 (1e-5: a 0.01 rad
            step costs as much as 0.03 mm of key-point residual). It holds the joints the key
            points do not observe (singular postures, the hand's roll without a palm-side
            point) and lags observed ones by about ``mu / (lever arm^2)`` times their
            per-frame step; filter noise with ``smoothing`` instead.
        damping: initial Levenberg-Marquardt damping, m^2/rad^2.
        max_iterations: LM iterations per frame (the first frame: per start).
        step_tolerance: stop when the joint step is below this, rad.
        max_step: largest joint step per iteration (norm), rad.
        restarts: random starts for the first frame (besides ``q_preferred``).
        q_preferred: (J,) tie-break posture for the first frame, rad (None: all zeros).
        side_offset: distance of the palm-side point from the tool frame, m.
        side_axis: (3,) tool-frame axis that the human pinky-to-index direction maps to.
        elbow_link, wrist_link, palm_link: robot frames of the elbow, wrist and palm points
            (None: ``spec.ee_link`` for the palm).
        lengths: (3,) robot segment lengths shoulder-elbow, elbow-wrist, wrist-palm, m, or
            None for :func:`robot_segment_lengths`.
        smoothing: standard deviation of a zero-phase Gaussian filter over time applied to
            the segment directions before IK, s (0 = none; about 0.03 s suits IMU suits).
    """

    mounting: np.ndarray | None = None
    frame: Literal["torso", "world"] = "torso"
    weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    smoothness: float = 1e-5
    damping: float = 1e-4
    max_iterations: int = 40
    step_tolerance: float = 1e-6
    max_step: float = 0.5
    restarts: int = 24
    q_preferred: tuple[float, ...] | None = None
    side_offset: float = 0.05
    side_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    elbow_link: str = "forearm_link"
    wrist_link: str = "spherical_wrist_2_link"
    palm_link: str | None = None
    lengths: tuple[float, float, float] | None = None
    smoothing: float = 0.0

    def __post_init__(self) -> None:
        if self.mounting is not None:
            m = np.array(self.mounting, dtype=float)
            if m.shape != (4, 4) or not np.all(np.isfinite(m)):
                raise ConfigError(f"RetargetConfig.mounting must be a finite (4, 4) transform, got {m.shape}.")
            r = m[:3, :3]
            if not (np.allclose(r.T @ r, np.eye(3), atol=1e-6) and np.linalg.det(r) > 0):
                raise ConfigError("RetargetConfig.mounting: the rotation part must be a proper rotation.")
            m.setflags(write=False)
            object.__setattr__(self, "mounting", m)
        if self.frame not in ("torso", "world"):
            raise ConfigError(f"RetargetConfig.frame must be 'torso' or 'world', got {self.frame!r}.")
        w = tuple(float(x) for x in self.weights)
        if len(w) != 4 or min(w) < 0 or max(w[:3]) <= 0:
            raise ConfigError("RetargetConfig.weights: four non-negative weights, elbow/wrist/palm not all zero.")
        object.__setattr__(self, "weights", w)
        for n in ("smoothness", "damping", "smoothing"):
            if not getattr(self, n) >= 0:
                raise ConfigError(f"RetargetConfig.{n} must be >= 0.")
        if self.max_iterations < 1 or self.restarts < 0:
            raise ConfigError("RetargetConfig: max_iterations >= 1 and restarts >= 0 required.")
        if not (self.step_tolerance > 0 and self.max_step > 0 and self.side_offset > 0):
            raise ConfigError("RetargetConfig: step_tolerance, max_step and side_offset must be > 0.")
        axis = np.asarray(self.side_axis, dtype=float)
        if axis.shape != (3,) or np.linalg.norm(axis) < 1e-9:
            raise ConfigError("RetargetConfig.side_axis must be a non-zero 3-vector.")
        object.__setattr__(self, "side_axis", tuple(axis / np.linalg.norm(axis)))
        if self.lengths is not None:
            ln = tuple(float(x) for x in self.lengths)
            if len(ln) != 3 or min(ln) <= 0:
                raise ConfigError("RetargetConfig.lengths must be three positive lengths, m.")
            object.__setattr__(self, "lengths", ln)


@dataclass(frozen=True, slots=True, eq=False)
class RetargetResult:
    """Joint angles retargeted from one recording.

    Attributes:
        t: (F,) time stamps, s.
        q: (F, J) joint angles, rad (continuous joints unwrapped).
        qd: (F, J) joint velocities by central differences, rad/s.
        targets: (F, 4, 3) robot key-point targets (elbow, wrist, palm, palm side), base frame, m.
        residuals: (F, 4) distance of each robot key point from its target, m (the palm-side
            entry is NaN when the recording has no lateral palm direction).
        keypoint_names: names of the key points, ``KEYPOINT_NAMES``.
        lengths: (3,) robot segment lengths used, m.
        human_lengths: (3,) median human segment lengths shoulder-elbow, elbow-wrist,
            wrist-palm, m.
        iterations: (F,) LM iterations used per frame.
        joint_names: (J,) robot joint names.
        source: where the key points came from.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    targets: np.ndarray
    residuals: np.ndarray
    keypoint_names: tuple[str, ...]
    lengths: np.ndarray
    human_lengths: np.ndarray
    iterations: np.ndarray
    joint_names: tuple[str, ...]
    source: str = ""

    def to_demonstration(self, demo_id: str | None = None) -> Demonstration:
        """The result as a :class:`~bayeskino.containers.Demonstration` (no phase labels)."""
        return Demonstration(t=self.t, q=self.q, qd=self.qd, demo_id=self.source if demo_id is None else demo_id)


# --------------------------------------------------------------------------------------------
# robot side
# --------------------------------------------------------------------------------------------


def _link_index(spec: RobotSpec, name: str) -> int:
    if name not in spec.link_names:
        raise ConfigError(f"link {name!r} is not a frame of robot {spec.name!r}; frames are {spec.link_names}.")
    return spec.link_names.index(name)


@functools.cache
def robot_shoulder(spec: RobotSpec) -> np.ndarray:
    """The robot's shoulder centre: the point of the J1 axis nearest the J2 axis, at q = 0.

    Args:
        spec: the robot (Gen3-like: J1 and J2 intersect).

    Returns:
        (3,) base-frame position, m (Gen3: (0, 0, 0.28481)).
    """
    frames = fk(spec, np.zeros((1, spec.num_joints)))[0]
    o1, a1 = frames[1, :3, 3], frames[1, :3, :3] @ spec.joint_axes[0]
    o2, a2 = frames[2, :3, 3], frames[2, :3, :3] @ spec.joint_axes[1]
    # Closest point of line 1 to line 2.
    w0 = o1 - o2
    b, d, e = a1 @ a2, a1 @ w0, a2 @ w0
    den = 1.0 - b * b
    s = 0.0 if den < 1e-12 else (b * e - d) / den
    out = o1 + s * a1
    out.setflags(write=False)
    return out


def default_mounting(spec: RobotSpec | None = None) -> np.ndarray:
    """Default robot-base-from-human transform: BVH axes (Y up, facing +Z) to robot axes.

    Human +Z (forward) -> robot +x, human +X (the person's left) -> robot +y, human +Y (up) ->
    robot +z; the origin (the human shoulder) at :func:`robot_shoulder`.

    Args:
        spec: the robot (default the Gen3).

    Returns:
        (4, 4) transform.
    """
    spec = gen3_spec() if spec is None else spec
    m = np.eye(4)
    m[:3, :3] = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    m[:3, 3] = robot_shoulder(spec)
    return m


def _point_links(spec: RobotSpec, config: RetargetConfig) -> tuple[np.ndarray, np.ndarray]:
    """Link index (4,) and link-frame offset (4, 3) of each robot key point."""
    palm = spec.ee_link if config.palm_link is None else config.palm_link
    links = np.array([_link_index(spec, n) for n in (config.elbow_link, config.wrist_link, palm, palm)])
    offsets = np.zeros((4, 3))
    offsets[3] = config.side_offset * np.asarray(config.side_axis)
    return links, offsets


def robot_keypoints(spec: RobotSpec, q: np.ndarray, config: RetargetConfig | None = None) -> np.ndarray:
    """Robot key points (elbow, wrist, palm, palm side) by forward kinematics.

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.
        config: key-point definition (default :class:`RetargetConfig`).

    Returns:
        (B, 4, 3) base-frame positions, m.
    """
    config = RetargetConfig() if config is None else config
    links, offsets = _point_links(spec, config)
    frames = fk(spec, q)[:, links]
    return np.einsum("bkij,kj->bki", frames[..., :3, :3], offsets) + frames[..., :3, 3]


def robot_segment_lengths(spec: RobotSpec, config: RetargetConfig | None = None) -> np.ndarray:
    """The robot's shoulder-elbow, elbow-wrist and wrist-palm lengths.

    The Gen3 is not an exact spherical-shoulder arm (J1 and J3 are 11.75 mm apart), so its
    shoulder-elbow distance varies with q3 by 0.36 mm; the mean over a turn of q3 is used.

    Args:
        spec: the robot.
        config: key-point definition (default :class:`RetargetConfig`).

    Returns:
        (3,) lengths, m.
    """
    config = RetargetConfig() if config is None else config
    q = np.zeros((16, spec.num_joints))
    q[:, 2] = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    kp = robot_keypoints(spec, q, config)
    s = robot_shoulder(spec)
    return np.array(
        [
            np.linalg.norm(kp[:, 0] - s, axis=1).mean(),
            np.linalg.norm(kp[0, 1] - kp[0, 0]),
            np.linalg.norm(kp[0, 2] - kp[0, 1]),
        ]
    )


def _points_and_jacobians(
    spec: RobotSpec, q: np.ndarray, links: np.ndarray, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Key points (B, K, 3) and their position Jacobians (B, K, 3, J)."""
    frames = fk(spec, q)
    nj = spec.num_joints
    fl = frames[:, links]
    pts = np.einsum("bkij,kj->bki", fl[..., :3, :3], offsets) + fl[..., :3, 3]
    jf = frames[:, 1 : nj + 1]
    axes = np.einsum("bjik,jk->bji", jf[..., :3, :3], spec.joint_axes)  # (B, J, 3)
    lever = pts[:, :, None, :] - jf[:, None, :, :3, 3]  # (B, K, J, 3)
    jac = np.cross(axes[:, None], lever)  # (B, K, J, 3)
    # Joint j moves link l only when its child (index j + 1) is at or before l.
    moves = (np.arange(nj)[None, :] + 1) <= links[:, None]  # (K, J)
    jac = jac * moves[None, :, :, None]
    return pts, np.swapaxes(jac, 2, 3)


# --------------------------------------------------------------------------------------------
# human side
# --------------------------------------------------------------------------------------------


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        bad = int(np.flatnonzero(n[..., 0] < 1e-9)[0])
        raise ValidationError(f"key points: the {what} segment has zero length at frame {bad}; check the recording.")
    return v / n


def _gaussian_smooth(v: np.ndarray, t: np.ndarray, sigma: float) -> np.ndarray:
    """Zero-phase Gaussian smoothing along time of (F, ...) samples; ``sigma`` in seconds.

    ``scipy.ndimage.gaussian_filter1d`` with the kernel cut at ceil(3 sigma / dt) samples. The ends
    are padded by point reflection (2 v[0] - v[k]), which keeps linear trends unbiased there and
    which no ``scipy.ndimage`` boundary mode offers, so the padding is done here and the filter
    sees only padded samples.
    """
    from scipy.ndimage import gaussian_filter1d

    if sigma <= 0:
        return v
    dt = float(np.median(np.diff(t)))
    half = int(np.ceil(3 * sigma / dt))
    if half < 1:
        return v
    half = min(half, v.shape[0] - 1)
    padded = np.concatenate([2 * v[:1] - v[half:0:-1], v, 2 * v[-1:] - v[-2 : -half - 2 : -1]], axis=0)
    out = gaussian_filter1d(np.asarray(padded, float), sigma / dt, axis=0, radius=half, mode="nearest")
    return out[half : half + v.shape[0]]


def _check_keypoints(kp: ArmKeypoints) -> int:
    t = np.asarray(kp.t, dtype=float)
    f = t.size
    if t.ndim != 1 or f < 2 or not np.all(np.diff(t) > 0):
        raise ValidationError("ArmKeypoints.t must hold at least 2 strictly increasing time stamps.")
    for name in ("shoulder", "elbow", "wrist", "palm"):
        v = np.asarray(getattr(kp, name))
        if v.shape != (f, 3) or not np.all(np.isfinite(v)):
            raise ValidationError(f"ArmKeypoints.{name} must be a finite ({f}, 3) array, got shape {v.shape}.")
    r = np.asarray(kp.torso_rotation)
    if r.shape != (f, 3, 3) or not np.all(np.isfinite(r)):
        raise ValidationError(f"ArmKeypoints.torso_rotation must be a finite ({f}, 3, 3) array, got {r.shape}.")
    if kp.palm_lateral is not None and np.shape(kp.palm_lateral) != (f, 3):
        raise ValidationError(f"ArmKeypoints.palm_lateral must be ({f}, 3) or None.")
    return f


def scaled_targets(
    keypoints: ArmKeypoints, config: RetargetConfig, spec: RobotSpec | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Robot key-point targets from human key points (steps 1-3 of the module docstring).

    Args:
        keypoints: the recording's key points.
        config: mounting, frame, lengths and the palm-side definition.
        spec: the robot (default the Gen3).

    Returns:
        ``(targets, human_lengths)``: (F, 4, 3) base-frame targets (elbow, wrist, palm, palm
        side; the last NaN without a lateral direction), m, and the (3,) median human segment
        lengths, m.

    Raises:
        ValidationError: malformed key points, a zero-length segment.
    """
    spec = gen3_spec() if spec is None else spec
    f = _check_keypoints(keypoints)
    mount = default_mounting(spec) if config.mounting is None else np.asarray(config.mounting)
    if config.frame == "torso":
        r_h = np.asarray(keypoints.torso_rotation, dtype=float)
    else:
        r_h = np.broadcast_to(np.eye(3), (f, 3, 3))
    # Human frame -> robot base rotation, per frame: x_base = R_m R_h^T (x - s).
    rot = np.einsum("ij,fkj->fik", mount[:3, :3], r_h)

    def to_robot(v: np.ndarray) -> np.ndarray:
        return np.einsum("fij,fj->fi", rot, np.asarray(v, dtype=float))

    s, e, w, p = (np.asarray(getattr(keypoints, n), dtype=float) for n in ("shoulder", "elbow", "wrist", "palm"))
    t = np.asarray(keypoints.t, dtype=float)
    sigma = config.smoothing

    def direction(v: np.ndarray, what: str) -> np.ndarray:
        return _unit(_gaussian_smooth(to_robot(v), t, sigma), what)

    d_up, d_fore, d_hand = direction(e - s, "upper arm"), direction(w - e, "forearm"), direction(p - w, "hand")
    human = np.array([np.median(np.linalg.norm(b - a, axis=1)) for a, b in ((s, e), (e, w), (w, p))])
    lengths = robot_segment_lengths(spec, config) if config.lengths is None else np.asarray(config.lengths)
    out = np.full((f, 4, 3), np.nan)
    out[:, 0] = mount[:3, 3] + lengths[0] * d_up
    out[:, 1] = out[:, 0] + lengths[1] * d_fore
    out[:, 2] = out[:, 1] + lengths[2] * d_hand
    if keypoints.palm_lateral is not None:
        lat = _gaussian_smooth(to_robot(keypoints.palm_lateral), t, sigma)
        lat = lat - np.sum(lat * d_hand, axis=1, keepdims=True) * d_hand
        out[:, 3] = out[:, 2] + config.side_offset * _unit(lat, "palm lateral")
    return out, human


# --------------------------------------------------------------------------------------------
# IK
# --------------------------------------------------------------------------------------------


def _cost(
    pts: np.ndarray, target: np.ndarray, w: np.ndarray, q: np.ndarray, q_ref: np.ndarray, mu: float
) -> np.ndarray:
    err = target[None] - pts
    return np.einsum("k,bki,bki->b", w, err, err) + mu * np.sum((q - q_ref) ** 2, axis=1)


def _solve_frame(
    spec: RobotSpec,
    target: np.ndarray,
    q0: np.ndarray,
    q_ref: np.ndarray,
    w: np.ndarray,
    mu: float,
    links: np.ndarray,
    offsets: np.ndarray,
    config: RetargetConfig,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Levenberg-Marquardt for a batch of starts q0 (B, J) on one frame's targets (K, 3).

    Hand-written rather than ``scipy.optimize.least_squares`` because it is faster here and
    solves the same problem: ``benchmarks/bench_retarget.py`` (the 120-frame recording of
    ``tests/demos/test_retarget.py``, one thread, a loaded 2-core machine) retargets in
    0.51 s against 1.23 s for ``method="trf"`` with the joint limits as bounds and 0.89 s for
    ``method="lm"`` (which takes no bounds), with joint paths within 4e-9 rad of this one.
    The gap is the first frame, whose 25 starts run here as one batch (9 ms, scipy 200 ms
    start by start); a single warm-started frame takes 4.5 ms here, 6.2 (trf) and 5.2 ms (lm).

    Returns the final q (B, J), cost (B,) and the iterations used.
    """
    lo, hi = spec.q_min, spec.q_max
    q = np.clip(q0, lo, hi)
    b, nj = q.shape
    lam = np.full(b, config.damping)
    pts, jac = _points_and_jacobians(spec, q, links, offsets)
    cost = _cost(pts, target, w, q, q_ref, mu)
    active = np.ones(b, dtype=bool)
    it = 0
    for it in range(1, config.max_iterations + 1):  # noqa: B007 - the count is returned
        err = target[None] - pts
        jtj = np.einsum("k,bkij,bkil->bjl", w, jac, jac)
        g = np.einsum("k,bkij,bki->bj", w, jac, err) - mu * (q - q_ref)
        a = jtj + (mu + lam)[:, None, None] * np.eye(nj)
        dq = np.linalg.solve(a, g[..., None])[..., 0]
        norm = np.linalg.norm(dq, axis=1, keepdims=True)
        dq *= np.minimum(1.0, config.max_step / np.maximum(norm, 1e-300))
        q_new = np.clip(q + dq, lo, hi)
        pts_new, jac_new = _points_and_jacobians(spec, q_new, links, offsets)
        cost_new = _cost(pts_new, target, w, q_new, q_ref, mu)
        ok = (cost_new <= cost) & active
        q[ok], pts[ok], jac[ok], cost[ok] = q_new[ok], pts_new[ok], jac_new[ok], cost_new[ok]
        lam = np.where(ok, lam / 3.0, lam * 4.0)
        done = (ok & (np.linalg.norm(dq, axis=1) < config.step_tolerance)) | (lam > 1e6)
        active &= ~done
        if not np.any(active):
            break
    return q, cost, it


def retarget(
    keypoints: ArmKeypoints,
    config: RetargetConfig | None = None,
    *,
    seed: int | np.random.Generator,
    spec: RobotSpec | None = None,
    progress: bool = False,
) -> RetargetResult:
    """Gen3 joint angles from a recording's arm key points (module docstring).

    Args:
        keypoints: shoulder, elbow, wrist and palm positions over time (e.g. from
            :func:`bayeskino.demos.bvh.arm_keypoints`).
        config: retargeting settings (default :class:`RetargetConfig`).
        seed: seed of the first frame's random restarts.
        spec: the robot (default the Gen3).
        progress: show a progress bar over the frames.

    Returns:
        The joint path with its per-frame key-point residuals.

    Raises:
        ValidationError: malformed key points.
        ConfigError: a link of the config is not a robot frame.
    """
    config = RetargetConfig() if config is None else config
    spec = gen3_spec() if spec is None else spec
    targets, human = scaled_targets(keypoints, config, spec)
    links, offsets = _point_links(spec, config)
    w_all = np.asarray(config.weights)
    has_side = not np.isnan(targets[0, 3, 0])
    k = 4 if has_side else 3
    links, offsets, w = links[:k], offsets[:k], w_all[:k]
    f, nj = targets.shape[0], spec.num_joints
    q_pref = np.zeros(nj) if config.q_preferred is None else np.asarray(config.q_preferred, dtype=float)
    if q_pref.shape != (nj,):
        raise ConfigError(f"RetargetConfig.q_preferred must have {nj} values, got {q_pref.shape}.")

    # First frame: many starts, no smoothness; keep the near-best solution nearest q_pref.
    starts = np.concatenate([q_pref[None], sample_configurations(spec, config.restarts, seed=seed)])
    q_s, cost_s, _ = _solve_frame(spec, targets[0, :k], starts, starts.copy(), w, 0.0, links, offsets, config)
    near = cost_s <= cost_s.min() + 1e-8 + 1e-3 * cost_s.min()
    d = wrap_continuous(spec, q_s - q_pref)
    dist = np.where(near, np.sum(d**2, axis=1), np.inf)
    best = int(np.argmin(dist))
    q_first = np.where(spec.continuous, q_pref + d[best], q_s[best])

    q = np.empty((f, nj))
    iters = np.zeros(f, dtype=np.int64)
    q[0] = q_first
    frames = range(1, f)
    bar = None
    if progress:
        from rich.progress import track

        bar = track(frames, description="retargeting", total=f - 1)
    for i in bar if bar is not None else frames:
        prev = q[i - 1][None]
        sol, _, iters[i] = _solve_frame(
            spec, targets[i, :k], prev.copy(), prev, w, config.smoothness, links, offsets, config
        )
        # A continuous joint never jumps by more than pi between frames (the solver is local).
        q[i] = np.where(spec.continuous, q[i - 1] + wrap_continuous(spec, sol[0] - q[i - 1]), sol[0])
    pts = robot_keypoints(spec, q, config)
    res = np.linalg.norm(pts - targets, axis=2)
    t = np.asarray(keypoints.t, dtype=float)
    qd = np.gradient(q, t, axis=0)
    return RetargetResult(
        t=t,
        q=q,
        qd=qd,
        targets=targets,
        residuals=res,
        keypoint_names=KEYPOINT_NAMES,
        lengths=robot_segment_lengths(spec, config) if config.lengths is None else np.asarray(config.lengths),
        human_lengths=human,
        iterations=iters,
        joint_names=spec.joint_names,
        source=keypoints.source,
    )


def retarget_demoset(
    recordings: Sequence[ArmKeypoints],
    config: RetargetConfig | None = None,
    *,
    seed: int,
    spec: RobotSpec | None = None,
    demo_ids: Sequence[str] | None = None,
    slices: Mapping[str, Sequence[tuple[int, int]]] | None = None,
    progress: bool = False,
) -> tuple[DemoSet, tuple[RetargetResult, ...]]:
    """Retarget several recordings into one :class:`~bayeskino.containers.DemoSet`.

    Args:
        recordings: one key-point set per demonstration.
        config: retargeting settings (default :class:`RetargetConfig`).
        seed: base seed; recording ``n`` uses ``seed + n`` for its first-frame restarts.
        spec: the robot (default the Gen3).
        demo_ids: identifiers (default each recording's ``source``).
        slices: optional task slices, name -> one ``(start, stop)`` sample range per recording.
        progress: show a progress bar per recording.

    Returns:
        ``(demos, results)``: the DemoSet and the per-recording results with residuals.

    Raises:
        ValidationError: no recordings, or ``demo_ids`` of the wrong length.
    """
    if len(recordings) == 0:
        raise ValidationError("retarget_demoset needs at least one recording.")
    if demo_ids is not None and len(demo_ids) != len(recordings):
        raise ValidationError(f"demo_ids has {len(demo_ids)} names for {len(recordings)} recordings.")
    spec = gen3_spec() if spec is None else spec
    results = tuple(
        retarget(kp, config, seed=seed + n, spec=spec, progress=progress) for n, kp in enumerate(recordings)
    )
    ids = [r.source or f"recording_{n}" for n, r in enumerate(results)] if demo_ids is None else list(demo_ids)
    demos = tuple(r.to_demonstration(i) for r, i in zip(results, ids, strict=True))
    return DemoSet(demos=demos, joint_names=spec.joint_names, slices=dict(slices or {}), robot=spec.name), results


def demos_from_bvh(
    paths: Sequence[str | os.PathLike[str]],
    config: RetargetConfig | None = None,
    *,
    seed: int,
    side: Literal["right", "left"] = "right",
    units: Literal["auto", "m", "cm", "mm", "in"] = "auto",
    rate_hz: float | None = None,
    spec: RobotSpec | None = None,
    progress: bool = False,
) -> tuple[DemoSet, tuple[RetargetResult, ...]]:
    """BVH recordings -> retargeted Gen3 demonstrations (one per file).

    Each file is read (:func:`bayeskino.demos.bvh.read_bvh`, leading T-pose dropped), the
    arm's key points taken by skeleton FK, retargeted by :func:`retarget`, and optionally
    resampled to ``rate_hz`` by cubic Hermite interpolation.

    Args:
        paths: BVH files.
        config: retargeting settings (default: :class:`RetargetConfig` with the bartender's
            rest posture :data:`bayeskino.demos.task.REST_Q` as ``q_preferred``).
        seed: base seed of the first-frame restarts (file ``n`` uses ``seed + n``).
        side: which arm to retarget.
        units: the files' length unit, or ``"auto"``.
        rate_hz: sampling rate of the demonstrations, Hz (None: the files' own rate).
        spec: the robot (default the Gen3).
        progress: show progress bars.

    Returns:
        ``(demos, results)``: the DemoSet (ids = file stems, no slices) and the per-file
        retargeting results at the files' own rate, with their key-point residuals.

    Raises:
        BVHError: a missing or malformed file, an arm that is not found.
        ConfigError: a non-positive ``rate_hz``.
    """
    from bayeskino.demos.bvh import arm_keypoints, read_bvh
    from bayeskino.demos.loaders import hermite_resample

    if rate_hz is not None and not rate_hz > 0:
        raise ConfigError(f"rate_hz must be positive, got {rate_hz}.")
    if len(paths) == 0:
        raise ValidationError("demos_from_bvh needs at least one BVH file.")
    if config is None:
        from bayeskino.demos.task import REST_Q

        config = RetargetConfig(q_preferred=tuple(float(x) for x in REST_Q))
    spec = gen3_spec() if spec is None else spec
    results, demos = [], []
    for n, path in enumerate(paths):
        kp = arm_keypoints(read_bvh(path, units=units), side)
        res = retarget(kp, config, seed=seed + n, spec=spec, progress=progress)
        results.append(res)
        t, q, qd = res.t - res.t[0], res.q, res.qd
        if rate_hz is not None:
            t_new = np.arange(int(np.floor(t[-1] * rate_hz + 1e-9)) + 1) / rate_hz
            q, qd = hermite_resample(t, q, qd, t_new)
            t = t_new
        demos.append(Demonstration(t=t, q=q, qd=qd, demo_id=Path(os.fspath(path)).stem))
    return DemoSet(demos=tuple(demos), joint_names=spec.joint_names, robot=spec.name), tuple(results)
