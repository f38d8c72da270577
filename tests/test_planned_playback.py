"""End to end: a trajectory planned by Algorithm 1 and timed from the HSMM durations, played on
the simulated Gen3 (issue 7's "a planned trajectory tracks"), in a free and an obstacle scene."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("torch")


@pytest.fixture(scope="module")
def stages():
    import torch

    torch.set_num_threads(1)
    from bayeskino.containers import CNMPConfig
    from bayeskino.demos import make_bartender_demos
    from bayeskino.planning import build_sample_space
    from bayeskino.primitives import build_library, posterior_from_labels

    demos = make_bartender_demos(5, seed=0)
    posts = {s: posterior_from_labels(demos, s) for s in ("pick", "place", "reset")}
    libs = {s: build_library(demos, posts[s], CNMPConfig(steps=200), seed=1, num_variants=10) for s in posts}
    spaces = {s: build_sample_space(posts[s], libs[s], num_draws=None, seed=0) for s in posts}
    return demos, posts, libs, spaces


def _plan(stages, scene, seed):
    from bayeskino.containers import SLICE_GOALS, PlannerConfig
    from bayeskino.kinematics import gen3_spec
    from bayeskino.planning import plan_task
    from bayeskino.robot import make_validity

    demos, _posts, libs, spaces = stages
    spec = gen3_spec()
    goals = {s: demos.goals[SLICE_GOALS[s]].mean(axis=0) for s in spaces}
    start = np.mean([d.q[0] for d in demos.demos], axis=0)
    is_valid, check_motion, ee = make_validity(spec, scene, margin=0.01, step=0.02)
    task = plan_task(start, goals, spaces, libs, is_valid=is_valid, check_motion=check_motion, ee_position=ee,
                     config=PlannerConfig(), seed=seed, tolerance=0.05, attempts=3)  # fmt: skip
    return spec, task


@pytest.mark.slow
@pytest.mark.parametrize("with_obstacle", [False, True])
def test_planned_trajectory_tracks_without_contact(stages, with_obstacle: bool) -> None:
    from bayeskino.containers import Obstacle, Scene
    from bayeskino.scenes import bartender_table
    from bayeskino.sim import scale_time, simulate
    from bayeskino.timing import time_plan

    extra = (Obstacle.sphere(np.array([0.05, -0.45, 0.35]), 0.08, "beside"),) if with_obstacle else ()
    scene = Scene(extra, bartender_table(), "test")
    spec, task = _plan(stages, scene, seed=0)
    assert task.success
    traj = time_plan(task, stages[1], spec)
    assert traj.limits_ok
    res = simulate(traj, scene, spec)
    assert np.all(res.tracking_rms < 0.02), res.tracking_rms
    assert res.torque_ok, res.peak_torque
    assert res.collision_free, res.summary()
    if not with_obstacle:
        fast = simulate(scale_time(traj, 0.2), scene, spec)
        assert not (fast.torque_ok and fast.tracking_ok)
