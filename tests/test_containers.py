"""Containers: validation raises bayeskino.errors, arrays are read-only copies, dataclasses are frozen."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bayeskino.containers import (
    SLICE_GOALS,
    SLICE_NAMES,
    CNMPConfig,
    HSMMConfig,
    JointTrajectory,
    Obstacle,
    PlannerConfig,
    PlanningProblem,
    PlanStatus,
    PrimitiveInstance,
    Scene,
    SearchTree,
    Variant,
)
from bayeskino.containers.demos import Demonstration, DemoSet, TaskGeometry
from bayeskino.containers.planning import Plan
from bayeskino.errors import BayeskinoError, ConfigError, ValidationError
from bayeskino.kinematics import gen3_spec

J = 3


def _demo(n=6, demo_id="d", **kw):
    t = np.arange(n) * 0.1
    q = np.tile(np.arange(J, dtype=float), (n, 1)) + t[:, None]
    args = {"t": t, "q": q, "qd": np.ones((n, J)), "phase": np.zeros(n, int), "demo_id": demo_id, **kw}
    return Demonstration(**args)


def _set(**kw):
    args = {
        "demos": (_demo(), _demo(demo_id="e")),
        "joint_names": ("a", "b", "c"),
        "slices": {"pick": ((0, 2), (0, 3)), "place": ((2, 6), (3, 6))},
        "phase_names": ("rest",),
        "goals": {"bottle": np.zeros((2, 3))},
        **kw,
    }
    return DemoSet(**args)


def _task(**kw):
    args = {
        "rest_q": np.zeros(J),
        "goals": {"bottle": np.ones(3)},
        "bottle_base": np.zeros(3),
        "tray_base": np.zeros(3),
        "shake": np.zeros(3),
        "bottle_size": np.array([0.03, 0.2]),
        "tray_size": np.array([0.2, 0.2, 0.01]),
        **kw,
    }
    return TaskGeometry(**args)


# ---------------------------------------------------------------------------------------------
# demos
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"t": np.array([0.0, 0.1, 0.1, 0.3, 0.4, 0.5])}, "strictly increasing"),
        ({"t": np.array([0.0, 0.2, 0.1, 0.3, 0.4, 0.5])}, "strictly increasing"),
        ({"q": np.full((6, J), np.nan)}, "NaN or inf"),
        ({"q": np.zeros((5, J))}, "rows"),
        ({"qd": np.zeros((6, J + 1))}, "shape"),
        ({"qd": np.full((6, J), np.inf)}, "NaN or inf"),
        ({"phase": -np.ones(6, int)}, "non-negative"),
        ({"phase": np.zeros(5, int)}, "shape"),
        ({"t": np.zeros((6, 1))}, "dimensions"),
        ({"q": [["x"] * J] * 6}, "convert"),
    ],
)
def test_demonstration_validation(kw, match):
    with pytest.raises(ValidationError, match=match):
        _demo(**kw)


def test_demonstration_needs_two_samples():
    with pytest.raises(ValidationError, match="at least 2"):
        _demo(n=1)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"demos": ()}, "at least one"),
        ({"joint_names": ("a", "b")}, "joints"),
        ({"slices": {"pick": ((0, 2), (0, 3)), "place": ((3, 6), (3, 6))}}, "exactly once"),  # gap
        ({"slices": {"pick": ((0, 3), (0, 3)), "place": ((2, 6), (3, 6))}}, "exactly once"),  # overlap
        ({"slices": {"pick": ((0, 2),)}}, "one range per demonstration"),
        ({"slices": {"pick": ((0, 7), (0, 6))}}, "outside"),
        ({"slices": {"pick": ((2, 2), (0, 6))}}, "outside"),
        ({"goals": {"bottle": np.zeros((3, 3))}}, "shape"),
        ({"goals": {"bottle": np.full((2, 3), np.nan)}}, "NaN"),
        ({"phase_names": ()}, None),  # fine: unlabelled names skip the label check
        ({"ground_truth": {"x": np.zeros(3)}}, "first axis"),
        ({"task": "no"}, "TaskGeometry"),
    ],
)
def test_demoset_validation(kw, match):
    if match is None:
        _set(**kw)
        return
    with pytest.raises(ValidationError, match=match):
        _set(**kw)


def test_demoset_phase_labels_must_fit_names():
    with pytest.raises(ValidationError, match="exceeds phase_names"):
        _set(demos=(_demo(phase=np.array([0, 0, 1, 1, 2, 2])), _demo()))


def test_demoset_task_joint_count():
    with pytest.raises(ValidationError, match="joints"):
        _set(task=_task(rest_q=np.zeros(J + 1)))
    assert _set(task=_task()).task.rest_q.shape == (J,)


def test_task_geometry_validation():
    with pytest.raises(ValidationError, match="3 finite numbers"):
        _task(goals={"bottle": np.zeros(2)})
    with pytest.raises(ValidationError, match="> 0"):
        _task(bottle_size=np.array([0.0, 0.2]))
    with pytest.raises(ValidationError, match="shape"):
        _task(shake=np.zeros(4))


def test_demoset_accessors():
    ds = _set()
    assert len(ds) == 2 and ds.num_joints == J
    assert ds.rate_hz == pytest.approx(10.0)
    (t0, q0, qd0), (t1, _, _) = ds.slice_arrays("place")
    assert t0.size == 4 and t1.size == 3 and q0.shape == (4, J) and qd0.shape == (4, J)
    assert [p.size for p in ds.slice_phases("pick")] == [2, 3]
    with pytest.raises(ValidationError, match="no slice 'reset'"):
        ds.slice_arrays("reset")
    with pytest.raises(ValidationError, match="no slice"):
        ds.slice_phases("reset")


def test_slice_constants():
    assert SLICE_NAMES == ("pick", "place", "reset")
    assert dict(SLICE_GOALS) == {"pick": "bottle", "place": "tray", "reset": "rest"}


# ---------------------------------------------------------------------------------------------
# read-only, copied, frozen -- for a container of every stage
# ---------------------------------------------------------------------------------------------


def _instances():
    tree = SearchTree(np.array([-1, 0]), np.array([0, 1]), np.array([0, 0]), np.zeros((2, J)), np.array([0, 1]))
    return [
        _demo(),
        _set(ground_truth={"x": np.zeros(2)}, task=_task()),
        _task(),
        gen3_spec(),
        Obstacle.sphere(np.array([0.1, 0.2, 0.3]), 0.05),
        PlanningProblem(np.zeros(J), np.ones(3)),
        tree,
        Plan(
            PlanStatus.EXACT,
            np.array([0]),
            np.array([0]),
            np.array([0]),
            np.zeros((3, J)),
            np.array([0, 3]),
            0.0,
            tree,
            1,
            1,
            0.0,
        ),
        JointTrajectory(np.arange(3.0), np.zeros((3, J)), np.zeros((3, J)), np.zeros((3, J))),
        PrimitiveInstance(0, 0, 0, 4, np.linspace(0, 1, 4), np.zeros((4, J)), np.zeros(J), 0.4),
        Variant(0, 0, np.zeros((4, J)), np.zeros(J), 1.0, 0.5),
        Variant(0, 1, np.zeros((4, J)), np.zeros(J), 1.0, 0.5, std=np.full((4, J), 0.01)),
    ]


def _arrays_of(obj):
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray):
            yield f.name, v
        elif isinstance(v, tuple):
            for i, x in enumerate(v):
                if isinstance(x, np.ndarray):
                    yield f"{f.name}[{i}]", x
                elif dataclasses.is_dataclass(x):
                    yield from _arrays_of(x)
        elif hasattr(v, "items"):
            for k, x in v.items():
                if isinstance(x, np.ndarray):
                    yield f"{f.name}[{k!r}]", x
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            yield from _arrays_of(v)


@pytest.mark.parametrize("obj", _instances(), ids=lambda o: type(o).__name__)
def test_arrays_are_read_only_and_fields_frozen(obj):
    arrays = list(_arrays_of(obj))
    assert arrays
    for name, arr in arrays:
        assert not arr.flags.writeable, name
        if arr.size == 0:
            continue
        with pytest.raises(ValueError, match="read-only"):
            arr.flat[0] = arr.flat[0]
    first = dataclasses.fields(obj)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, first, None)


def test_inputs_are_copied():
    t = np.arange(4) * 0.1
    q = np.zeros((4, J))
    d = Demonstration(t, q, q)
    q[0, 0] = 5.0
    t[0] = -1.0
    assert d.q[0, 0] == 0.0 and d.t[0] == 0.0
    goals = {"bottle": np.zeros((1, 3))}
    ds = DemoSet((d,), ("a", "b", "c"), goals=goals)
    goals["bottle"][0, 0] = 9.0
    assert ds.goals["bottle"][0, 0] == 0.0


def test_mappings_are_read_only():
    ds = _set()
    for mapping in (ds.goals, ds.slices, ds.ground_truth):
        with pytest.raises(TypeError):
            mapping["x"] = 1  # type: ignore[index]
    import pickle

    back = pickle.loads(pickle.dumps(ds))  # worker processes need containers to pickle
    np.testing.assert_array_equal(back.demos[0].q, ds.demos[0].q)


# ---------------------------------------------------------------------------------------------
# other stages' validation (a sample of each)
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make",
    [
        lambda: HSMMConfig(max_states=1),
        lambda: HSMMConfig(duration="weibull"),
        lambda: HSMMConfig(kappa=-1.0),
        lambda: HSMMConfig(alpha=0.0),
        lambda: CNMPConfig(lr=0.0),
        lambda: CNMPConfig(verification_fraction=1.0),
        lambda: CNMPConfig(smooth_window=1.0),
        lambda: CNMPConfig(smooth_tolerance=0.0),
        lambda: CNMPConfig(smooth_tolerance=1.0),
        lambda: PlannerConfig(max_depth=0),
        lambda: PlannerConfig(node_selection="greedy"),
    ],
)
def test_configs_raise_config_error(make):
    with pytest.raises(ConfigError):
        make()


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Obstacle("cone", np.eye(4), np.ones(3)), "kind"),
        (lambda: Obstacle("box", np.zeros((4, 4)), np.ones(3)), "homogeneous"),
        (lambda: Obstacle.sphere(np.zeros(3), -0.1), "positive"),
        (lambda: Obstacle("mesh", np.eye(4), np.ones(3)), "vertices"),
        (lambda: Scene(obstacles=("not an obstacle",)), "Obstacle"),
        (lambda: PlanningProblem(np.zeros(J), np.ones(2)), "shape"),
        (lambda: PlanningProblem(np.zeros(J), np.ones(3), goal_tolerance=0.0), "positive"),
        (lambda: JointTrajectory(np.array([0.0, 0.0]), np.zeros((2, J)), np.zeros((2, J)), np.zeros((2, J))), "t"),
        (lambda: Variant(0, 0, np.zeros((4, J)), np.zeros(J), np.nan, 0.5), "finite"),
        (lambda: Variant(0, 0, np.zeros((4, J)), np.zeros(J), 1.0, 1.5), "probability"),
        (lambda: Variant(0, 0, np.zeros((4, J)), np.zeros(J), 1.0, 0.5, std=np.zeros((4, J))), "> 0"),
        (lambda: Variant(0, 0, np.zeros((4, J)), np.zeros(J), 1.0, 0.5, std=np.ones((3, J))), "shape"),
        (lambda: PrimitiveInstance(0, 0, 0, 4, np.linspace(0, 1, 4), np.zeros((4, J)), np.zeros(J), 0.0), "duration"),
    ],
)
def test_container_validation_raises_bayeskino_errors(make, match):
    with pytest.raises(BayeskinoError, match=match) as info:
        make()
    assert isinstance(info.value, ValidationError)


def test_robot_spec_limits_checked():
    spec = gen3_spec()
    fields = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}
    with pytest.raises(ValidationError, match="q_min must be below q_max"):
        type(spec)(**{**fields, "q_min": spec.q_max, "q_max": spec.q_min})
    with pytest.raises(ValidationError, match="positive"):
        type(spec)(**{**fields, "qd_max": -spec.qd_max})
    with pytest.raises(ValidationError, match="ee_link"):
        type(spec)(**{**fields, "ee_link": "nowhere"})
