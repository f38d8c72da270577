"""The synthetic bartender demonstrations: determinism, limits, phases, shake spectrum, slices, goals."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers.demos import SLICE_GOALS, SLICE_NAMES
from bayeskino.demos import (
    PHASE_NAMES,
    PHASE_SEQUENCE,
    REST_Q,
    SLICE_PHASES,
    bartender_task,
    make_bartender_demos,
)
from bayeskino.errors import ConfigError
from bayeskino.kinematics import ee_pose, fk, gen3_spec

SPEC = gen3_spec()
SHAKE = PHASE_NAMES.index("shake")


@pytest.fixture(scope="module")
def demos():
    return make_bartender_demos(5, seed=0)


@pytest.fixture(scope="module")
def many():
    """30 demonstrations over 6 seeds, for the limit checks."""
    return [make_bartender_demos(5, seed=s) for s in range(1, 7)]


def _arrays(ds):
    out = []
    for d in ds.demos:
        out += [d.t, d.q, d.qd, d.phase]
    out += [ds.goals[k] for k in sorted(ds.goals)] + [ds.ground_truth[k] for k in sorted(ds.ground_truth)]
    return out


def test_same_seed_gives_identical_arrays(demos):
    again = make_bartender_demos(5, seed=0)
    for a, b in zip(_arrays(demos), _arrays(again), strict=True):
        np.testing.assert_array_equal(a, b)
    assert again.slices == demos.slices


def test_different_seeds_differ(demos):
    other = make_bartender_demos(5, seed=1)
    for a, b in zip(demos.demos, other.demos, strict=True):
        assert a.num_samples != b.num_samples or not np.allclose(a.q, b.q)
    assert not np.allclose(demos.goals["bottle"], other.goals["bottle"])
    # ... and the demonstrations of one set differ from each other.
    assert len({d.num_samples for d in demos.demos}) > 1
    assert np.ptp(demos.ground_truth["shake_hz"]) > 0.1


def test_demo_k_does_not_depend_on_n(demos):
    few = make_bartender_demos(2, seed=0)
    for a, b in zip(few.demos, demos.demos[:2], strict=False):
        np.testing.assert_array_equal(a.q, b.q)


def test_every_sample_within_joint_and_velocity_limits(many):
    worst_q, worst_v = np.inf, 0.0
    for ds in many:
        for d in ds.demos:
            assert np.all(d.q >= SPEC.q_min) and np.all(d.q <= SPEC.q_max)
            worst_q = min(worst_q, float(np.min(np.minimum(d.q - SPEC.q_min, SPEC.q_max - d.q))))
            worst_v = max(worst_v, float(np.max(np.abs(d.qd) / SPEC.qd_max)))
    assert worst_q > 0.05  # revolute joints keep a margin to their limits
    assert worst_v < 0.9  # and velocities stay below 90 % of the Gen3 limits
    assert worst_v > 0.3  # ... while the shake still uses a good part of them


def test_arm_and_carried_bottle_stay_clear_of_the_table(many):
    for ds in many:
        assert np.all(ds.ground_truth["min_table_clearance"] >= 0.01)
        for d in ds.demos:
            # Independent check with the link frame origins: everything past the shoulder is above the table.
            z = fk(SPEC, d.q[::5])[:, 2:, 2, 3]
            assert z.min() > 0.05


def test_velocities_are_consistent_with_angles(demos):
    for d in demos.demos:
        # Integrating the velocities reproduces the angles up to the noise (no drift, no sign error).
        integral = d.q[0] + np.concatenate([np.zeros((1, 7)), np.cumsum(0.5 * (d.qd[1:] + d.qd[:-1]) * d.dt, 0)])
        assert np.max(np.abs(integral - d.q)) < 0.03
        # Finite differences of the angles agree with the velocities where the arm moves.
        fd = np.gradient(d.q, d.t, axis=0)
        kernel = np.ones(9) / 9
        fd_s = np.stack([np.convolve(fd[:, j], kernel, "same") for j in range(7)], 1)
        qd_s = np.stack([np.convolve(d.qd[:, j], kernel, "same") for j in range(7)], 1)
        inner = slice(10, -10)
        rel = np.linalg.norm(fd_s[inner] - qd_s[inner]) / np.linalg.norm(qd_s[inner])
        assert rel < 0.1


def _band_fraction(x, rate, band=(2.0, 4.0)):
    """Share of the (mean-removed, Hann-windowed) power of x (T, J) in the band, and the peak frequency."""
    x = (x - x.mean(0)) * np.hanning(len(x))[:, None]
    p = (np.abs(np.fft.rfft(x, axis=0)) ** 2).sum(1)
    f = np.fft.rfftfreq(len(x), 1.0 / rate)
    inb = (f >= band[0]) & (f <= band[1])
    return p[inb].sum() / p[1:].sum(), f[np.argmax(p[1:]) + 1]


def test_shake_phase_has_a_2_to_4_hz_peak_that_other_phases_lack(demos):
    rate = demos.rate_hz
    for n, d in enumerate(demos.demos):
        bounds = np.flatnonzero(np.diff(d.phase)) + 1
        starts, stops = np.r_[0, bounds], np.r_[bounds, d.num_samples]
        for a, b in zip(starts, stops, strict=True):
            frac, peak = _band_fraction(d.qd[a:b], rate)
            if d.phase[a] == SHAKE:
                assert frac > 0.7, (n, frac)
                assert 2.0 <= peak <= 4.0
                assert abs(peak - demos.ground_truth["shake_hz"][n]) < 0.3
            else:
                assert frac < 0.2, (n, PHASE_NAMES[d.phase[a]], frac)


def test_shake_parameters_in_range(demos):
    gt = demos.ground_truth
    assert np.all((gt["shake_hz"] >= 2.3) & (gt["shake_hz"] <= 3.7))
    dur = gt["shake_stop"] - gt["shake_start"]
    assert np.all((dur >= 3.0) & (dur <= 5.0))
    assert np.all((gt["shake_amplitude"] > 0.02) & (gt["shake_amplitude"] < 0.08))
    for n, d in enumerate(demos.demos):
        s = d.phase == SHAKE
        np.testing.assert_allclose(d.t[s][[0, -1]], [gt["shake_start"][n], gt["shake_stop"][n]], atol=1.5 * d.dt)
        # Mostly elbow (joint_4) and wrist (joint_6): they carry most of the oscillation power.
        power = np.var(d.qd[s], axis=0)
        assert (power[3] + power[5]) / power.sum() > 0.8


def test_phases_follow_the_sequence_and_slices_tile_each_demo(demos):
    for n, d in enumerate(demos.demos):
        change = np.r_[0, np.flatnonzero(np.diff(d.phase)) + 1]
        assert tuple(d.phase[change]) == PHASE_SEQUENCE
        cover = np.zeros(d.num_samples, int)
        prev_stop = 0
        for name in SLICE_NAMES:
            a, b = demos.slices[name][n]
            assert a == prev_stop  # contiguous, in task order
            cover[a:b] += 1
            prev_stop = b
            names = {PHASE_NAMES[p] for p in d.phase[a:b]}
            assert names == set(SLICE_PHASES[name])
        assert prev_stop == d.num_samples
        assert np.all(cover == 1)
    assert set(demos.slice_phases("place")[0]) == {PHASE_NAMES.index(p) for p in SLICE_PHASES["place"]}


def test_phases_are_kinematically_distinct(demos):
    for d in demos.demos:
        speed = np.linalg.norm(d.qd, axis=1)
        mean = {PHASE_NAMES[k]: speed[d.phase == k].mean() for k in range(len(PHASE_NAMES))}
        assert mean["rest"] < 0.08  # holding still (noise and sway only)
        for moving in ("reach", "to_shake", "carry", "reset"):
            assert mean[moving] > 3 * mean["rest"]


def test_phase_durations_vary_within_the_timing_jitter(demos):
    bounds = demos.ground_truth["phase_bounds"]  # (N, 12)
    durs = np.diff(bounds, axis=1)
    assert np.all(durs > 0.8)
    assert np.all(np.std(durs, axis=0) > 0)
    total = bounds[:, -1]
    assert np.all((total > 22.0) & (total < 34.0))  # "about 30 s"
    for n, d in enumerate(demos.demos):
        assert abs(d.t[-1] - total[n]) < d.dt


def test_goals_are_the_tool_positions_at_the_slice_ends(demos):
    task = bartender_task()
    for name in SLICE_NAMES:
        goal = demos.goals[SLICE_GOALS[name]]
        assert goal.shape == (5, 3)
        for n, d in enumerate(demos.demos):
            stop = demos.slices[name][n][1]
            tool = ee_pose(SPEC, d.q[stop - 1][None])[0, :3, 3]
            assert np.linalg.norm(tool - goal[n]) < 0.01  # noisy angles vs the noise-free goal
        # Demonstrations vary the goal by a few cm around the nominal task geometry.
        spread = np.linalg.norm(goal - task.goals[SLICE_GOALS[name]], axis=1)
        assert np.all(spread < 0.06)
    assert np.all(np.abs(demos.goals["bottle"][:, 2] - 0.19) < 0.015)
    assert np.all(np.abs(demos.goals["tray"][:, 2] - 0.205) < 0.015)


def test_bottle_is_grasped_from_above_and_tray_is_left_of_the_bottle(demos):
    for n, d in enumerate(demos.demos):
        _, b = demos.slices["pick"][n]
        tool_z = ee_pose(SPEC, d.q[b - 1][None])[0, :3, 2]
        assert tool_z[2] < -0.95  # gripper pointing down at the grasp
    assert np.all(demos.goals["bottle"][:, 1] < 0) and np.all(demos.goals["tray"][:, 1] > 0)


def test_keyposes_stay_in_one_ik_branch(demos):
    keys = demos.ground_truth["keyposes"]  # (N, 11, J)
    assert np.max(np.abs(np.diff(keys, axis=1))) < 1.6
    assert np.max(np.abs(keys - keys.mean(0))) < 0.5  # same branch in every demonstration


def test_task_geometry_matches_fk():
    task = bartender_task()
    np.testing.assert_allclose(task.rest_q, REST_Q)
    np.testing.assert_allclose(task.goals["rest"], ee_pose(SPEC, REST_Q[None])[0, :3, 3], atol=1e-12)
    assert set(task.goals) == set(SLICE_GOALS.values())


def test_sampling_rate_is_configurable():
    fast = make_bartender_demos(2, seed=3, rate_hz=100.0)
    slow = make_bartender_demos(2, seed=3, rate_hz=20.0)
    assert fast.demos[0].dt == pytest.approx(0.01)
    assert slow.demos[0].dt == pytest.approx(0.05)
    np.testing.assert_array_equal(fast.ground_truth["phase_bounds"], slow.ground_truth["phase_bounds"])
    assert fast.demos[0].num_samples == pytest.approx(5 * slow.demos[0].num_samples, abs=5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n": 0}, "n must be"),
        ({"rate_hz": 5.0}, "rate_hz"),
        ({"target_jitter": 0.2}, "target_jitter"),
        ({"timing_jitter": 0.7}, "timing_jitter"),
        ({"shake_hz": (4.0, 3.0)}, "shake_hz"),
        ({"shake_seconds": (0.5, 1.0)}, "shake_seconds"),
        ({"noise_q": -1.0}, "noise"),
    ],
)
def test_bad_arguments_raise_config_error(kwargs, match):
    args = {"n": 1, **kwargs}
    with pytest.raises(ConfigError, match=match):
        make_bartender_demos(args.pop("n"), seed=0, **args)
