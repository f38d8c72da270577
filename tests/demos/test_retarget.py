"""Retargeting: known Gen3 motion recovered through a written BVH file, noise, limits, frames."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers import DemoSet
from bayeskino.demos.bvh import ArmKeypoints, arm_keypoints, read_bvh, write_bvh
from bayeskino.demos.retarget import (
    RetargetConfig,
    default_mounting,
    retarget,
    retarget_demoset,
    robot_keypoints,
    robot_segment_lengths,
    robot_shoulder,
)
from bayeskino.demos.synthetic_bvh import human_arm_bvh
from bayeskino.errors import ConfigError, ValidationError
from bayeskino.kinematics import gen3_spec

SPEC = gen3_spec()
QA = np.array([0.3, -0.8, 1.2, 1.5, 2.6, 1.0, 2.5])
AMPLITUDE = np.array([0.4, 0.3, -0.5, 0.4, 1.2, 0.5, 2.0])


def gen3_motion(n: int = 120, dt: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """A smooth Gen3 path away from singularities; q5 and q7 cross +-pi."""
    t = np.arange(n) * dt
    return t, QA + np.outer(np.sin(np.pi * t / (n * dt)), AMPLITUDE)


def near(q: np.ndarray) -> tuple[float, ...]:
    """A tie-break posture 0.3 rad from the truth (the aliased branches are >= pi away)."""
    return tuple(q + 0.3)


def bvh_keypoints(tmp_path, q, t, **kw) -> ArmKeypoints:
    joints, motion = human_arm_bvh(q, **kw)
    path = tmp_path / "arm.bvh"
    write_bvh(path, joints, motion, float(t[1] - t[0]))
    m = read_bvh(path)
    assert m.scale == 0.01 and m.dropped_tpose and m.num_frames == len(t)
    return arm_keypoints(m, "right")


def test_robot_geometry_matches_the_fact_sheet() -> None:
    np.testing.assert_allclose(robot_shoulder(SPEC), [0.0, 0.0, 0.28481], atol=1e-9)
    kp = robot_keypoints(SPEC, np.array([[0.3, -0.8, 1.2, 1.5, -0.6, 1.0, 0.4]]))[0]
    # specs/kinova_gen3.md 4.3, pose qA: elbow (forearm_link) and wrist centre (spherical_wrist_2_link).
    np.testing.assert_allclose(kp[0], [-0.296464, 0.076990, 0.573694], atol=2e-6)
    np.testing.assert_allclose(kp[1], [-0.327119, -0.221933, 0.666271], atol=2e-6)
    # specs 8: upper arm 0.42076 m plus the 11.75 / 6.375 mm lateral offsets; forearm J4 -> J6 origin.
    lengths = robot_segment_lengths(SPEC)
    assert 0.42079 < lengths[0] < 0.42115
    assert lengths[1] == pytest.approx(np.hypot(0.31436, 0.00655), abs=2e-4)
    assert lengths[2] == pytest.approx(0.10593 + 0.061525 + 0.12, abs=1e-4)


def test_point_jacobian_matches_finite_differences(rng: np.random.Generator) -> None:
    from bayeskino.demos.retarget import _point_links, _points_and_jacobians

    links, offsets = _point_links(SPEC, RetargetConfig())
    q = rng.uniform(-1.5, 1.5, size=(3, 7))
    _, jac = _points_and_jacobians(SPEC, q, links, offsets)
    eps = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = eps
        fd = (robot_keypoints(SPEC, q + dq) - robot_keypoints(SPEC, q - dq)) / (2 * eps)
        np.testing.assert_allclose(jac[..., j], fd, atol=1e-7)


def test_known_gen3_motion_recovered_through_a_bvh_file(tmp_path) -> None:
    """Human arm (own lengths, cm, YXZ, T-pose frame, turning hips) made from Gen3 angles."""
    t, q = gen3_motion()
    yaw = 0.6 * np.sin(2 * np.pi * t / t[-1])
    kp = bvh_keypoints(tmp_path, q, t, human_lengths=(0.31, 0.25, 0.085), hips_yaw=yaw)
    res = retarget(kp, RetargetConfig(q_preferred=near(q[0])), seed=0)
    assert res.q.shape == q.shape and res.joint_names == SPEC.joint_names
    np.testing.assert_allclose(res.human_lengths, [0.31, 0.25, 0.085], atol=1e-6)
    err = np.abs(res.q - q)
    assert err.max() < 0.01, err.max(axis=0)
    assert res.residuals.shape == (len(t), 4)
    assert res.residuals.max() < 1e-3  # m: only the Gen3's sub-mm departure from an exact SRS arm
    # The continuous joints left (-pi, pi] without a jump.
    assert res.q[:, 4].max() > np.pi + 0.5 and res.q[:, 6].max() > np.pi + 1.0
    # The person turning does not move the robot in the torso frame; in the world frame J1 follows
    # (J1 turns about -z, the person about +Y = robot +z).
    world = retarget(kp, RetargetConfig(q_preferred=near(q[0]), frame="world"), seed=0)
    np.testing.assert_allclose(world.q[:, 0] - q[:, 0], -yaw, atol=0.01)


def test_first_frame_tie_break_picks_the_aliased_wrist(tmp_path) -> None:
    """The key points cannot tell (q5, q6, q7) from (q5 + pi, -q6, q7 + pi); q_preferred decides."""
    t, q = gen3_motion(40)
    kp = bvh_keypoints(tmp_path, q, t)
    res = retarget(kp, RetargetConfig(q_preferred=tuple(np.zeros(7))), seed=1)
    alias = q.copy()
    alias[:, 4] -= np.pi
    alias[:, 5] *= -1
    alias[:, 6] -= np.pi
    assert np.abs(res.q - alias).max() < 0.01
    assert res.residuals.max() < 1e-3


def _smooth_noise(rng: np.random.Generator, n: int, sd: float, corr: int = 5) -> np.ndarray:
    kern = np.exp(-0.5 * (np.arange(-3 * corr, 3 * corr + 1) / corr) ** 2)
    white = rng.normal(size=(n + kern.size - 1, 3))
    x = np.stack([np.convolve(white[:, c], kern, mode="valid") for c in range(3)], axis=1)
    return x / x.std() * sd + rng.normal(0, 0.0005, size=(n, 3))


def test_noisy_recording_gives_smooth_paths_without_jumps(tmp_path) -> None:
    """3 mm correlated noise (+0.5 mm jitter) on every marker-like point, 100 Hz."""
    t, q = gen3_motion(200, 0.01)
    kp = bvh_keypoints(tmp_path, q, t)
    rng = np.random.default_rng(3)
    n = len(t)
    index = kp.palm + 0.03 * kp.palm_lateral + _smooth_noise(rng, n, 0.003)
    pinky = kp.palm - 0.03 * kp.palm_lateral + _smooth_noise(rng, n, 0.003)
    lateral = (index - pinky) / np.linalg.norm(index - pinky, axis=1, keepdims=True)
    noisy = ArmKeypoints(
        t=kp.t,
        shoulder=kp.shoulder + _smooth_noise(rng, n, 0.003),
        elbow=kp.elbow + _smooth_noise(rng, n, 0.003),
        wrist=kp.wrist + _smooth_noise(rng, n, 0.003),
        palm=kp.palm + _smooth_noise(rng, n, 0.003),
        palm_lateral=lateral,
        torso_rotation=kp.torso_rotation,
    )
    res = retarget(noisy, RetargetConfig(q_preferred=near(q[0]), smoothing=0.03), seed=0)
    true_step = np.abs(np.diff(q, axis=0)).max(axis=0)
    step = np.abs(np.diff(res.q, axis=0)).max(axis=0)
    assert np.all(step < 3 * true_step + 0.02), (step, true_step)
    err = res.q - q
    assert np.abs(err).max() < 0.5  # no 2 pi (or pi) slip anywhere, continuous joints included
    rms = np.sqrt(np.mean(err**2, axis=0))
    # Shoulder and elbow: 3 mm on 0.3-0.4 m levers; the wrist's roll rests on knuckles 6 cm apart.
    assert rms[:4].max() < 0.04 and rms[4:].max() < 0.12, rms


def test_joint_limits_hold_when_the_human_bends_further() -> None:
    """A human elbow bent past the Gen3's J4 limit (2.57 rad) is clipped, with a residual."""
    t, q = gen3_motion(30)
    q = q.copy()
    q[:, 3] = np.linspace(2.3, 2.9, len(t))
    spec_free = gen3_spec()
    import dataclasses

    wide = dataclasses.replace(spec_free, q_min=spec_free.q_min * 2, q_max=spec_free.q_max * 2)
    joints, motion = human_arm_bvh(q, spec=wide)
    from bayeskino.demos.bvh import BVHMotion

    m = BVHMotion(joints, 0.02, motion[1:], 0.01)
    res = retarget(arm_keypoints(m), RetargetConfig(q_preferred=near(q[0])), seed=0)
    assert np.all(np.abs(res.q[:, 3]) <= SPEC.q_max[3] + 1e-12)
    assert res.q[-1, 3] == pytest.approx(SPEC.q_max[3])
    assert res.residuals[-1, 1] > 0.01 and res.residuals[0, :3].max() < 1e-3


def test_mounting_rotation_about_vertical_turns_joint_1() -> None:
    _, q = gen3_motion(30)
    joints, motion = human_arm_bvh(q)
    from bayeskino.demos.bvh import BVHMotion

    kp = arm_keypoints(BVHMotion(joints, 0.02, motion[1:], 0.01))
    base = retarget(kp, RetargetConfig(q_preferred=near(q[0])), seed=0)
    m = default_mounting()
    c, s = np.cos(0.3), np.sin(0.3)
    m[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ m[:3, :3]
    turned = retarget(kp, RetargetConfig(mounting=m, q_preferred=near(q[0])), seed=0)
    np.testing.assert_allclose(turned.q[:, 0] - base.q[:, 0], -0.3, atol=2e-3)
    np.testing.assert_allclose(turned.q[:, 1:], base.q[:, 1:], atol=2e-3)


def test_demoset_from_recordings_round_trips(tmp_path) -> None:
    t, q = gen3_motion(40)
    kp = bvh_keypoints(tmp_path, q, t)
    demos, results = retarget_demoset([kp, kp], RetargetConfig(q_preferred=near(q[0])), seed=0, demo_ids=["a", "b"])
    assert isinstance(demos, DemoSet) and len(demos) == 2 and demos.joint_names == SPEC.joint_names
    np.testing.assert_allclose(demos.demos[0].q, results[0].q)
    np.testing.assert_allclose(demos.demos[1].t, t)
    # qd is the central difference of q.
    qr = results[0].q
    np.testing.assert_allclose(demos.demos[0].qd[1:-1], (qr[2:] - qr[:-2]) / (2 * 0.02), atol=1e-9)
    demos.save(str(tmp_path / "d.npz"))
    back = DemoSet.load(str(tmp_path / "d.npz"))
    np.testing.assert_array_equal(back.demos[1].q, demos.demos[1].q)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ConfigError, match="proper rotation"):
        RetargetConfig(mounting=np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ConfigError, match="frame"):
        RetargetConfig(frame="body")  # type: ignore[arg-type]
    t = np.arange(5) * 0.1
    pts = np.zeros((5, 3))
    down = np.array([0.0, -1.0, 0.0])
    eye = np.tile(np.eye(3), (5, 1, 1))
    kp = ArmKeypoints(t, pts, pts + 0.3 * down, pts + 0.55 * down, np.full((5, 3), np.nan), None, eye)
    with pytest.raises(ValidationError, match="palm"):
        retarget(kp, seed=0)
    kp = ArmKeypoints(t, pts, pts, pts + 0.55 * down, pts + 0.6 * down, None, eye)
    with pytest.raises(ValidationError, match="upper arm segment has zero length"):
        retarget(kp, seed=0)
    with pytest.raises(ValidationError, match="at least one"):
        retarget_demoset([], seed=0)


def test_cli_demos_from_bvh(tmp_path) -> None:
    from typer.testing import CliRunner

    from bayeskino.cli._app import _register, app
    from bayeskino.demos import REST_Q

    _register()
    t = np.arange(60) * 0.01
    q = REST_Q + np.outer(np.sin(np.pi * t / t[-1]), [0.3, 0.2, 0.2, 0.3, 0.2, 0.2, 0.5])
    joints, motion = human_arm_bvh(q)
    write_bvh(tmp_path / "take1.bvh", joints, motion, 0.01)
    out = tmp_path / "demos.npz"
    result = CliRunner().invoke(
        app, ["demos", "--from-bvh", str(tmp_path / "take1.bvh"), "--out", str(out), "--rate-hz", "100"]
    )
    assert result.exit_code == 0, result.output
    demos = DemoSet.load(str(out))
    assert demos.demos[0].demo_id == "take1" and demos.joint_names == SPEC.joint_names
    # Default tie-break: the bartender rest posture, so the recording comes back on REST_Q's branch.
    np.testing.assert_allclose(demos.demos[0].q, q, atol=0.01)
    bad = CliRunner().invoke(app, ["demos", "--from-bvh", str(tmp_path / "missing.bvh"), "--out", str(out)])
    assert bad.exit_code == 2 and "cannot read" in bad.output
