"""The bartender task in the toy world: three chained slices, and the shake is always kept."""

from __future__ import annotations

import numpy as np
import pytest
from _toys import (
    PLACE_DURATIONS,
    PLACE_REF,
    PLACE_T,
    PLACE_TYPES,
    REACH_REF,
    REACH_T,
    REACH_TYPES,
    SHAKE,
    CircleWorld,
    ee_position,
    fcl_contact,
    make_library,
    make_posterior,
    toy_spec,
)
from _toys import REACH_Q0 as Q0

from bayeskino.containers import PlannerConfig
from bayeskino.errors import PlanningError
from bayeskino.interfaces import densify
from bayeskino.planning import build_sample_space, plan_task
from bayeskino.timing import time_plan

OBST = np.array([[0.9, -0.3, 0.1], [-0.5, 0.5, 0.1]])
CFG = PlannerConfig(max_iterations=600, time_limit_s=None, waypoint_step=0.05, node_selection="informed")


@pytest.fixture(scope="module")
def task():
    post = {
        "pick": make_posterior("pick", REACH_T, REACH_REF, seed=0),
        "place": make_posterior("place", PLACE_T, PLACE_REF, durations=PLACE_DURATIONS, seed=1),
        "reset": make_posterior("reset", REACH_T, REACH_REF, seed=2),
    }
    reset_types = {k: {"mean": -v["mean"], "std": v["std"]} for k, v in REACH_TYPES.items()}
    libs = {
        "pick": make_library("pick", REACH_TYPES, seed=1),
        "place": make_library("place", PLACE_TYPES, seed=2),
        "reset": make_library("reset", reset_types, seed=3),
    }
    spaces = {s: build_sample_space(post[s], libs[s], seed=0) for s in post}
    goals = {"pick": np.array([0.3, 1.0, 0.0]), "place": np.array([-0.2, 0.9, 0.0]), "reset": ee_position(Q0[None])[0]}
    return post, libs, spaces, goals


def _run(task, seed, **kw):
    _post, libs, spaces, goals = task
    w = CircleWorld(OBST)
    return plan_task(Q0, goals, spaces, libs, is_valid=w.is_valid, check_motion=w.check_motion,
                     ee_position=ee_position, config=CFG, seed=seed, tolerance=0.08, **kw)  # fmt: skip


def test_three_slices_chained_and_sound(task):
    results = [_run(task, s) for s in range(20)]
    rate = np.mean([r.success for r in results])
    assert rate >= 0.8  # measured 95 % of 20 seeds
    for r in results:
        if not r.success:
            assert not r.plans[-1].success  # stopped at the failing slice
            continue
        assert [p.slice_name for p in r.plans] == ["pick", "place", "reset"]
        for a, b in zip(r.plans[:-1], r.plans[1:], strict=True):
            np.testing.assert_array_equal(b.q[0], a.q[-1])  # each slice starts where the last ended
        for p, g in zip(r.plans, task[3].values(), strict=True):
            assert np.linalg.norm(ee_position(p.q[-1:])[0] - g) <= 0.08
        assert not fcl_contact(densify(r.q, 0.01), OBST)


def test_every_placing_plan_shakes_at_2_to_4_hz(task):
    post = task[0]
    spec = toy_spec(3)
    n_ok = 0
    for s in range(12):
        r = _run(task, 100 + s, slices=("place",), attempts=2)
        p = r.plans[0]
        if not p.success:
            continue
        n_ok += 1
        assert SHAKE in p.states
        traj = time_plan(p, post["place"], spec, given="draws")  # the toy posterior sets its durations by draws
        assert traj.limits_ok
        m = int(np.flatnonzero(traj.segment_states == SHAKE)[0])
        assert traj.segment_scale[m] == pytest.approx(1.0, abs=0.01)  # the shake was not slowed
        sel = (traj.t >= traj.segment_times[m]) & (traj.t <= traj.segment_times[m + 1])
        x = traj.q[sel, 2]
        x = x - np.polyval(np.polyfit(traj.t[sel], x, 5), traj.t[sel])  # remove the slow drift
        spec_f = np.abs(np.fft.rfft(x, n=4096))
        freqs = np.fft.rfftfreq(4096, d=1.0 / traj.rate_hz)
        assert 2.0 <= freqs[np.argmax(spec_f)] <= 4.0
    assert n_ok >= 10


def test_missing_slice_input_is_an_error(task):
    _post, libs, spaces, goals = task
    w = CircleWorld(OBST)
    with pytest.raises(PlanningError, match="'reset' has no goal"):
        plan_task(Q0, {k: goals[k] for k in ("pick", "place")}, spaces, libs, is_valid=w.is_valid,
                  check_motion=w.check_motion, ee_position=ee_position, config=CFG, seed=0)  # fmt: skip


def test_task_seed_reproducible(task):
    a, b = _run(task, 5), _run(task, 5)
    np.testing.assert_array_equal(a.q, b.q)


def test_attempts_alternate_between_the_two_settings(task):
    import dataclasses

    one = dataclasses.replace(CFG, max_iterations=1)  # one iteration cannot reach the goal
    _post, libs, spaces, goals = task
    w = CircleWorld(OBST)

    def run(config, attempts, alternate):
        return plan_task(Q0, goals, spaces, libs, is_valid=w.is_valid, check_motion=w.check_motion,
                         ee_position=ee_position, config=config, seed=3, tolerance=0.08, slices=("pick",),
                         attempts=attempts, alternate=alternate)  # fmt: skip

    assert run(one, 1, CFG).plans[0].num_iterations == 1  # attempt 1: config
    two = run(one, 2, CFG)
    assert two.plans[0].num_iterations > 1  # attempt 2: alternate
    three = run(one, 3, dataclasses.replace(CFG, max_iterations=2))
    assert three.plans[0].num_iterations == 1 and not three.success  # attempt 3: config again


def test_backtrack_replans_the_previous_slice_when_the_next_cannot_start(monkeypatch):
    """A fake slice planner: pick ends at q = seed % 3, place succeeds only from q = 2, so without
    backtracking the task fails unless pick's first solution ends there; with ``backtrack`` pick
    is re-planned with fresh seeds, and a failed task reports the attempt that got furthest."""
    from types import SimpleNamespace

    import bayeskino.planning.task as task_mod

    calls = []

    def fake_plan(problem, space, library, *, seed, **kw):
        calls.append((problem.name, seed))
        if problem.name == "pick":
            return SimpleNamespace(success=True, q=np.full((2, 3), float(seed % 3)), slice_name="pick")
        return SimpleNamespace(success=bool(problem.start_q[0] == 2.0), q=problem.start_q[None], slice_name="place")

    monkeypatch.setattr(task_mod, "plan", fake_plan)
    args = (Q0, {"pick": np.zeros(3), "place": np.zeros(3)}, {"pick": 0, "place": 0}, {"pick": 0, "place": 0})
    kw = dict(is_valid=None, check_motion=None, ee_position=None, config=CFG, slices=("pick", "place"))
    outcomes = {}
    for bt in (0, 4):
        ok = 0
        for seed in range(30):
            calls.clear()
            tp = plan_task(*args, seed=seed, backtrack=bt, **kw)
            ok += tp.success
            assert len(tp.plans) == 2 and tp.plans[0].success  # reported: the attempt that reached place
            assert sum(c[0] == "pick" for c in calls) <= 1 + bt
            seeds = [c[1] for c in calls if c[0] == "pick"]
            assert len(set(seeds)) == len(seeds)  # every re-plan of pick has a fresh seed
        outcomes[bt] = ok
    # P(success) is 1/3 per pick solution: about 10/30 without, about 26/30 with 4 backtracks
    assert outcomes[0] <= 16 and outcomes[4] >= 22 and outcomes[4] > outcomes[0], outcomes
    with pytest.raises(PlanningError):
        plan_task(*args, seed=0, backtrack=-1, **kw)
