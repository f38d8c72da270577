"""Slicing recordings at their goal points: synthetic ground truth, retargeted BVH, errors, CLI.

Tolerance of the recovered boundaries. The synthetic pick slice ends where the lift begins,
after the gripper has held still at the bottle for ~0.7 s (the place slice likewise at the
tray). ``slice_by_goals`` cuts where the tool leaves that stop, i.e. where the smoothed tool
speed rises past ``stop_speed`` (0.03 m/s). A minimum-jerk lift (16 cm in ~1.5 s, peak
~0.2 m/s) needs ~0.1-0.2 s to get there, so the cut lands 0.08-0.25 s after the true boundary
(684 cuts at 20, 50 and 100 Hz, ``benchmarks/bench_slicing.py``), never before it: the whole
hold stays in the slice that reaches the goal. The tests allow 0 to 0.3 s (one 20 Hz sample of
slack) and check that the last sample of the slice is still in the hold (the grasp/place phase
or the start of the next, the tool within 6 mm of the true goal, 4.8 mm at worst measured:
~2 mm of sensor noise on the angles plus a few mm of lift).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bayeskino.containers import DemoSet
from bayeskino.demos import bartender_task, make_bartender_demos, write_csv
from bayeskino.demos.bvh import write_bvh
from bayeskino.demos.retarget import demos_from_bvh
from bayeskino.demos.slicing import _reach, find_goal_cuts, guess_goals, slice_by_goals
from bayeskino.demos.synthetic_bvh import human_arm_bvh
from bayeskino.errors import (
    ConfigError,
    GoalMissedError,
    MissingGoalError,
    SliceOrderError,
    SliceTooShortError,
    SlicingError,
)
from bayeskino.kinematics import ee_pose, gen3_spec

SPEC = gen3_spec()
GOALS = bartender_task().goals
MAX_LAG_S = 0.3
GOAL_TOL = 0.006


def strip(ds: DemoSet) -> DemoSet:
    """The demonstrations as a recording would give them: no slices, no goals."""
    return DemoSet(demos=ds.demos, joint_names=ds.joint_names, phase_names=ds.phase_names, ground_truth=ds.ground_truth)


@pytest.fixture(scope="module")
def truth() -> DemoSet:
    return make_bartender_demos(5, seed=0)


@pytest.fixture(scope="module")
def bvh(tmp_path_factory: pytest.TempPathFactory) -> tuple[DemoSet, DemoSet, list]:
    """Two synthetic demonstrations written as BVH recordings of a person and retargeted back."""
    truth = make_bartender_demos(2, seed=0, rate_hz=20.0)
    folder = tmp_path_factory.mktemp("bvh")
    paths = []
    for n, d in enumerate(truth.demos):
        joints, motion = human_arm_bvh(d.q, human_lengths=(0.29 + 0.01 * n, 0.25, 0.085))
        paths.append(folder / f"take{n + 1}.bvh")
        write_bvh(paths[-1], joints, motion, frame_time=d.dt)
    recorded, _ = demos_from_bvh(paths, seed=0, rate_hz=20.0)
    return truth, recorded, paths


def check_against_truth(sliced: DemoSet, truth: DemoSet) -> None:
    """Boundaries within the tolerance, cuts in the hold, goals = the tool at the cuts (same time base)."""
    grasp, place = truth.phase_names.index("grasp"), truth.phase_names.index("place")
    for n, (d, rec) in enumerate(zip(truth.demos, sliced.demos, strict=True)):
        for name, goal, hold in (("pick", "bottle", grasp), ("place", "tray", place)):
            stop, true_stop = sliced.slices[name][n][1], truth.slices[name][n][1]
            lag = (stop - true_stop) * d.dt
            assert 0 <= lag <= MAX_LAG_S + 1e-9, (d.demo_id, name, stop, true_stop)
            assert d.phase[stop - 1] in (hold, hold + 1)
            reached = ee_pose(SPEC, rec.q[stop - 1 : stop])[0, :3, 3]
            np.testing.assert_allclose(sliced.goals[goal][n], reached, atol=1e-12)
            assert np.linalg.norm(reached - truth.goals[goal][n]) < GOAL_TOL
        assert sliced.slices["reset"][n] == (sliced.slices["place"][n][1], d.num_samples)
        np.testing.assert_allclose(sliced.goals["rest"][n], ee_pose(SPEC, rec.q[-1:])[0, :3, 3], atol=1e-12)


@pytest.mark.parametrize("rate_hz", [20.0, 50.0])
def test_recovers_the_synthetic_slices_from_the_nominal_goal_points(rate_hz: float) -> None:
    truth = make_bartender_demos(5, seed=0, rate_hz=rate_hz)
    sliced = slice_by_goals(strip(truth), GOALS)
    check_against_truth(sliced, truth)
    assert list(sliced.slices) == ["pick", "place", "reset"]
    # Everything but slices and goals is kept.
    assert sliced.demos is not None and all(a is b for a, b in zip(sliced.demos, truth.demos, strict=True))
    assert sliced.phase_names == truth.phase_names
    np.testing.assert_array_equal(sliced.ground_truth["shake_hz"], truth.ground_truth["shake_hz"])


def test_per_demo_goal_points_and_existing_slices_are_replaced(truth: DemoSet) -> None:
    cuts = find_goal_cuts(truth, GOALS)
    own = find_goal_cuts(truth, {k: truth.goals[k] for k in ("bottle", "tray")})
    assert [(c.pick_stop, c.place_stop) for c in cuts] == [(c.pick_stop, c.place_stop) for c in own]
    assert all(c.bottle_stopped and c.tray_stopped for c in cuts)
    assert max(c.tray_distance for c in own) < GOAL_TOL  # the demos' own points are reached to the noise
    sliced = slice_by_goals(truth, GOALS)  # a set that has slices gets new ones
    assert sliced.task is truth.task and sliced.slices["pick"] != truth.slices["pick"]
    check_against_truth(sliced, truth)


def test_without_a_stop_the_cut_is_the_nearest_approach(truth: DemoSet) -> None:
    cuts = find_goal_cuts(truth, GOALS, stop_speed=1e-6)
    for n, (c, d) in enumerate(zip(cuts, truth.demos, strict=True)):
        assert not c.bottle_stopped and not c.tray_stopped
        p = ee_pose(SPEC, d.q)[:, :3, 3]
        dist = np.linalg.norm(p - GOALS["bottle"], axis=1)
        assert c.pick_stop - 1 == int(np.argmin(dist))  # the bottle is approached only once
        # The nominal point is a few cm off this demo's, so the nearest sample may be anywhere in
        # the hold or early in the lift (which rises 5 mm in its first ~0.3 s).
        assert d.phase[c.pick_stop - 1] in (2, 3)
        assert np.linalg.norm(p[c.pick_stop - 1] - truth.goals["bottle"][n]) < 0.01


def test_approach_rules_on_hand_made_distances() -> None:
    r, n = 0.08, 3
    # A pause that only grazes the sphere (2 samples inside), out for 3 samples, the visit with a hold.
    dist = np.array([0.2, 0.2, 0.079, 0.079, 0.2, 0.2, 0.2, 0.07, 0.03, 0.01, 0.01, 0.01, 0.05, 0.2])
    pause_and_hold = [(0, 4), (8, 12)]
    got = _reach(dist, pause_and_hold, 0, radius=r, n_stop=n, n_reentry=2)
    assert got is not None and got.stopped and got.stop == 12 and got.start == 7
    # Out of the sphere for one sample only: one approach; the cut ends the stop nearest the goal.
    dist2 = dist.copy()
    dist2[4:6] = 0.07
    got = _reach(dist2, [(1, 5), (8, 12)], 0, radius=r, n_stop=n, n_reentry=2)
    assert got is not None and got.start == 2 and got.stop == 12
    # Two stops at the goal (within 2 cm of each other): the tool leaves from the last one.
    got = _reach(np.full(12, 0.01), [(0, 4), (6, 10)], 0, radius=r, n_stop=n, n_reentry=2)
    assert got is not None and got.stop == 10
    # Search from sample lo on only.
    got = _reach(dist, pause_and_hold, 9, radius=r, n_stop=n, n_reentry=2)
    assert got is not None and got.start == 9 and got.stop == 12
    # No stop: the nearest sample of the first approach; nothing within the radius: None.
    got = _reach(dist, [], 0, radius=r, n_stop=n, n_reentry=2)
    assert got is not None and not got.stopped and got.stop == 3 and got.start == 2
    assert _reach(dist, [], 0, radius=0.005, n_stop=n, n_reentry=2) is None


def test_bad_goals_raise_specific_errors(truth: DemoSet) -> None:
    bare = strip(truth)
    with pytest.raises(MissingGoalError, match=r"\['tray'\]"):
        slice_by_goals(bare, {"bottle": GOALS["bottle"]})
    with pytest.raises(ConfigError, match="3 finite numbers"):
        slice_by_goals(bare, {"bottle": [0.5, 0.1], "tray": GOALS["tray"]})
    far = GOALS["bottle"] + np.array([0.0, 0.0, 0.45])
    with pytest.raises(GoalMissedError, match=r"bartender_00.*bottle") as info:
        slice_by_goals(bare, {"bottle": far, "tray": GOALS["tray"]})
    p = ee_pose(SPEC, truth.demos[0].q)[:, :3, 3]
    assert info.value.demo_id == "bartender_00" and info.value.goal == "bottle"
    assert info.value.distance == pytest.approx(np.linalg.norm(p - far, axis=1).min())
    assert f"closest {info.value.distance:.3f} m" in str(info.value)
    behind = np.array([-0.4, 0.0, 0.3])
    with pytest.raises(GoalMissedError, match=r"tray point.*after the bottle") as info:
        slice_by_goals(bare, {"bottle": GOALS["bottle"], "tray": behind})
    assert info.value.goal == "tray" and info.value.distance > 0.5
    with pytest.raises(SliceOrderError, match="swapped"):
        slice_by_goals(bare, {"bottle": GOALS["tray"], "tray": GOALS["bottle"]})
    with pytest.raises(ConfigError, match="capture_radius"):
        slice_by_goals(bare, GOALS, capture_radius=0.0)
    renamed = dataclasses.replace(bare, joint_names=tuple(f"j{i}" for i in range(7)))
    with pytest.raises(ConfigError, match="not robot"):
        slice_by_goals(renamed, GOALS)


def test_a_recording_that_ends_at_the_tray_has_no_reset_slice(truth: DemoSet) -> None:
    stop = truth.slices["place"][0][1]
    d = truth.demos[0]
    cut = dataclasses.replace(d, t=d.t[: stop + 15], q=d.q[: stop + 15], qd=d.qd[: stop + 15], phase=None)
    short = DemoSet(demos=(cut,), joint_names=truth.joint_names)
    with pytest.raises(SliceTooShortError, match="reset slice would have"):
        slice_by_goals(short, GOALS)
    assert slice_by_goals(short, GOALS, min_slice=0.0).slices["reset"][0][1] == stop + 15
    with pytest.raises(SliceTooShortError, match="pick slice"):
        slice_by_goals(strip(truth), GOALS, min_slice=20.0)


def test_guessed_goal_points_give_the_same_slices(truth: DemoSet) -> None:
    guess = guess_goals(strip(truth))
    for k in ("bottle", "tray"):
        assert np.linalg.norm(guess[k] - np.median(truth.goals[k], axis=0)) < 0.005
    a, b = slice_by_goals(strip(truth), guess), slice_by_goals(strip(truth), GOALS)
    assert a.slices == b.slices
    d = truth.demos[0]
    rest_only = DemoSet(demos=(dataclasses.replace(d, t=d.t[:150], q=d.q[:150], qd=d.qd[:150], phase=None),),
                        joint_names=truth.joint_names)  # fmt: skip
    with pytest.raises(SlicingError, match="need two"):
        guess_goals(rest_only)


def test_retargeted_bvh_recordings_are_sliced(bvh: tuple[DemoSet, DemoSet, list]) -> None:
    truth, recorded, _ = bvh
    assert not recorded.slices and not recorded.goals
    sliced = slice_by_goals(recorded, GOALS)
    # Same time base as the truth (20 Hz from t = 0), so the truth's phase labels apply sample by sample.
    assert all(r.num_samples == d.num_samples for r, d in zip(recorded.demos, truth.demos, strict=True))
    check_against_truth(sliced, truth)
    assert guess_goals(recorded).keys() == {"bottle", "tray"}


def test_cli_slices_converted_recordings(tmp_path, truth: DemoSet, bvh: tuple[DemoSet, DemoSet, list]) -> None:
    from typer.testing import CliRunner

    from bayeskino.cli._app import _register, app

    _register()
    runner = CliRunner()
    paths = [write_csv(d, tmp_path / f"r{i}.csv", joint_names=truth.joint_names) for i, d in enumerate(truth.demos[:2])]
    out = tmp_path / "rec.npz"
    point = ",".join(f"{x:.4f}" for x in GOALS["bottle"])
    tray = ",".join(f"{x:.4f}" for x in GOALS["tray"])
    args = ["demos", "--out", str(out), "--from", str(paths[0]), "--from", str(paths[1])]
    res = runner.invoke(app, [*args, "--bottle", point, "--tray", tray])
    assert res.exit_code == 0, res.output
    got = DemoSet.load(str(out))
    cuts = find_goal_cuts(truth, GOALS)[:2]
    assert got.slices["place"] == tuple((c.pick_stop, c.place_stop) for c in cuts)
    assert set(got.goals) == {"bottle", "tray", "rest"}
    res = runner.invoke(app, [*args, "--bottle", point])
    assert res.exit_code != 0 and "--tray" in res.output
    res = runner.invoke(app, [*args, "--bottle", "1,2", "--tray", tray])
    assert res.exit_code != 0 and "X,Y,Z" in res.output
    res = runner.invoke(app, [*args, "--bottle", point, "--tray", "-0.4,0,0.3"])
    assert res.exit_code == 2 and "never comes within" in res.output
    # A BVH recording with the nominal task geometry.
    b_out = tmp_path / "bvh.npz"
    res = runner.invoke(
        app, ["demos", "--from-bvh", str(bvh[2][0]), "--rate-hz", "20", "--slice-by-goals", "--out", str(b_out)]
    )
    assert res.exit_code == 0, res.output
    got = DemoSet.load(str(b_out))
    assert got.slices["pick"] == slice_by_goals(bvh[1], GOALS).slices["pick"][:1]
