"""bayeskino.io: atomic save/load of any container, and clear errors for bad artifacts."""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np
import pytest

from bayeskino import io
from bayeskino.containers import (
    HSMMConfig,
    JointTrajectory,
    Obstacle,
    PlanningProblem,
    PlanStatus,
    Scene,
    SearchTree,
)
from bayeskino.containers.demos import Demonstration, DemoSet, TaskGeometry
from bayeskino.containers.planning import Plan, TaskPlan
from bayeskino.errors import ArtifactError
from bayeskino.kinematics import gen3_spec


def _demoset():
    t = np.arange(6) * 0.1
    q = np.outer(t, np.arange(1, 8)) * 0.1
    d = Demonstration(t, q, np.gradient(q, t, axis=0), phase=np.array([0, 0, 1, 1, 2, 2]), demo_id="a")
    task = TaskGeometry(
        rest_q=np.zeros(7),
        goals={"bottle": np.ones(3), "tray": np.zeros(3), "rest": np.ones(3)},
        bottle_base=np.zeros(3),
        tray_base=np.zeros(3),
        shake=np.ones(3),
        bottle_size=np.array([0.03, 0.2]),
        tray_size=np.array([0.2, 0.2, 0.01]),
    )
    return DemoSet(
        demos=(d, d),
        joint_names=tuple(f"j{i}" for i in range(7)),
        slices={"pick": ((0, 2), (0, 3)), "place": ((2, 6), (3, 6))},
        phase_names=("x", "y", "z"),
        goals={"bottle": np.ones((2, 3))},
        ground_truth={"shake_hz": np.array([2.5, 3.5])},
        task=task,
    )


def _plan():
    tree = SearchTree(
        parent=np.array([-1, 0]),
        state=np.array([0, 1]),
        variant=np.array([0, 2]),
        q_end=np.zeros((2, 3)),
        depth=np.array([0, 1]),
    )
    plan = Plan(
        status=PlanStatus.EXACT,
        nodes=np.array([0, 1]),
        states=np.array([0, 1]),
        variants=np.array([0, 2]),
        q=np.zeros((5, 3)),
        segment_bounds=np.array([0, 2, 5]),
        log_prob=-1.5,
        tree=tree,
        num_state_checks=10,
        num_iterations=3,
        time_s=0.01,
        goal_distance=float("inf"),
    )
    return TaskPlan(plans=(plan, plan), slice_names=("pick", "place"))


def _assert_equal(a, b):
    """Deep equality of containers (arrays by value, enums, nested tuples / mappings)."""
    import dataclasses

    if dataclasses.is_dataclass(a):
        assert type(a) is type(b)
        for f in dataclasses.fields(a):
            _assert_equal(getattr(a, f.name), getattr(b, f.name))
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    elif isinstance(a, tuple | list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_equal(x, y)
    elif isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            _assert_equal(a[k], b[k])
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b)
    else:
        assert a == b


@pytest.mark.parametrize(
    "make",
    [
        _demoset,
        _plan,
        gen3_spec,
        lambda: HSMMConfig(max_states=7, duration="negbin"),
        lambda: Scene((Obstacle.sphere(np.array([0.3, 0.1, 0.2]), 0.05, "s"),), Obstacle.box(np.zeros(3), np.ones(3))),
        lambda: PlanningProblem(np.zeros(7), np.ones(3), scene=Scene()),
        lambda: JointTrajectory(np.arange(3.0), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), ("a", "b")),
    ],
    ids=["DemoSet", "TaskPlan", "RobotSpec", "HSMMConfig", "Scene", "PlanningProblem", "JointTrajectory"],
)
def test_round_trip_of_nested_containers(tmp_path, make):
    obj = make()
    path = io.save(obj, tmp_path / "x.npz")
    back = io.load(path, expected_type=type(obj))
    _assert_equal(obj, back)
    assert io.content_hash(obj) == io.content_hash(back)


def test_loaded_arrays_are_read_only(tmp_path):
    back = io.load(io.save(_demoset(), tmp_path / "d.npz"))
    with pytest.raises(ValueError, match="read-only"):
        back.demos[0].q[0, 0] = 1.0
    with pytest.raises(TypeError):
        back.goals["new"] = np.zeros((2, 3))


def test_content_hash_changes_with_content():
    a, b = _demoset(), _demoset()
    assert io.content_hash(a) == io.content_hash(b)
    c = HSMMConfig(max_states=7)
    assert io.content_hash(c) != io.content_hash(HSMMConfig(max_states=8))


def test_wrong_expected_type(tmp_path):
    path = io.save(HSMMConfig(), tmp_path / "c.npz")
    with pytest.raises(ArtifactError, match="expected DemoSet"):
        io.load(path, expected_type=DemoSet)


def test_missing_file(tmp_path):
    with pytest.raises(ArtifactError, match="no such artifact"):
        io.load(tmp_path / "nope.npz")


@pytest.mark.parametrize("keep", [0.2, 0.5, 0.9])
def test_truncated_file(tmp_path, keep):
    path = io.save(_demoset(), tmp_path / "d.npz")
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ArtifactError, match="truncated or corrupt"):
        io.load(path)


def test_corrupt_bytes(tmp_path):
    path = io.save(_demoset(), tmp_path / "d.npz")
    data = bytearray(path.read_bytes())
    data[100:140] = b"\xff" * 40  # inside the first member
    path.write_bytes(bytes(data))
    with pytest.raises(ArtifactError):
        io.load(path)
    path.write_bytes(b"not a zip file at all")
    with pytest.raises(ArtifactError, match="truncated or corrupt"):
        io.load(path)


def _rewrite_header(path, edit):
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    header = json.loads(np.lib.format.read_array(__import__("io").BytesIO(members["__header__.npy"])).tobytes())
    header = edit(header)
    buf = __import__("io").BytesIO()
    np.lib.format.write_array(buf, np.frombuffer(json.dumps(header).encode(), dtype=np.uint8))
    members["__header__.npy"] = buf.getvalue()
    with zipfile.ZipFile(path, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)


def test_wrong_schema_version(tmp_path):
    path = io.save(_demoset(), tmp_path / "d.npz")
    _rewrite_header(path, lambda h: {**h, "schema_version": io.SCHEMA_VERSION + 1})
    with pytest.raises(ArtifactError, match="schema version"):
        io.load(path)


def test_not_a_bayeskino_artifact(tmp_path):
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(ArtifactError, match="no header"):
        io.load(tmp_path / "plain.npz")
    path = io.save(HSMMConfig(), tmp_path / "c.npz")
    _rewrite_header(path, lambda h: {**h, "format": "something-else"})
    with pytest.raises(ArtifactError, match="not a bayeskino artifact"):
        io.load(path)


def test_foreign_or_unknown_types_are_refused(tmp_path):
    path = io.save(HSMMConfig(), tmp_path / "c.npz")
    _rewrite_header(path, lambda h: {**h, "root": {**h["root"], "c": "os:system"}})
    with pytest.raises(ArtifactError, match="outside bayeskino"):
        io.load(path)
    _rewrite_header(path, lambda h: {**h, "root": {**h["root"], "c": "bayeskino.containers:NoSuchThing"}})
    with pytest.raises(ArtifactError, match="unknown type"):
        io.load(path)


def test_header_that_does_not_fit_the_container(tmp_path):
    """A header whose fields or arrays do not match (another version, hand-edited) is an ArtifactError."""
    path = io.save(_demoset(), tmp_path / "d.npz")
    _rewrite_header(path, lambda h: {**h, "root": {**h["root"], "f": {**h["root"]["f"], "bogus": {"t": "none"}}}})
    with pytest.raises(ArtifactError):
        io.load(path)
    path = io.save(_demoset(), tmp_path / "e.npz")
    _rewrite_header(path, lambda h: {**h, "root": {"t": "arr", "k": "a999"}})
    with pytest.raises(ArtifactError):
        io.load(path)


def test_unsaveable_values_raise_before_writing(tmp_path):
    from dataclasses import dataclass

    @dataclass
    class Holder:
        x: object

    for bad in (Holder(object()), Holder(np.array([object()], dtype=object)), Holder({(1, 2): 3})):
        with pytest.raises(ArtifactError):
            io.save(bad, tmp_path / "bad.npz")
    assert os.listdir(tmp_path) == []


def test_missing_folder(tmp_path):
    with pytest.raises(ArtifactError, match="does not exist"):
        io.save(HSMMConfig(), tmp_path / "no" / "such" / "c.npz")


def test_failed_write_leaves_nothing_and_keeps_the_old_file(tmp_path, monkeypatch):
    target = io.save(HSMMConfig(max_states=5), tmp_path / "c.npz")
    before = target.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises((OSError, ArtifactError), match="disk full"):
        io.save(HSMMConfig(max_states=9), target)
    assert sorted(os.listdir(tmp_path)) == ["c.npz"]  # no temp file left behind
    assert target.read_bytes() == before  # the old artifact is untouched
    assert io.load(target).max_states == 5


def test_interrupted_write_leaves_nothing(tmp_path, monkeypatch):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupt)
    with pytest.raises(KeyboardInterrupt):
        io.save(HSMMConfig(), tmp_path / "c.npz")
    assert os.listdir(tmp_path) == []


def test_save_onto_a_folder_is_an_artifact_error(tmp_path):
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(ArtifactError):
        io.save(HSMMConfig(), tmp_path / "d.npz")
    assert os.listdir(tmp_path) == ["d.npz"]
