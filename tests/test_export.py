"""Trajectory export: every format round-trips; the ROS JSON matches trajectory_msgs/JointTrajectory."""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np
import pytest

from bayeskino.containers import JointTrajectory
from bayeskino.errors import ArtifactError, ValidationError
from bayeskino.export import (
    FORMATS,
    from_ros_dict,
    load_trajectory,
    read_npy,
    save_trajectory,
    to_ros_dict,
    write_ros_json,
)
from bayeskino.kinematics import gen3_spec

# JSON Schema (draft 2020-12 subset) of ROS 2 trajectory_msgs/msg/JointTrajectory as JSON:
# std_msgs/Header header, string[] joint_names, JointTrajectoryPoint[] points, each point with
# float64[] positions/velocities/accelerations/effort and builtin_interfaces/Duration
# time_from_start (int32 sec, uint32 nanosec < 1e9).
_FLOATS = {"type": "array", "items": {"type": "number"}}
_TIME = {
    "type": "object",
    "required": ["sec", "nanosec"],
    "additionalProperties": False,
    "properties": {
        "sec": {"type": "integer", "minimum": -(2**31), "maximum": 2**31 - 1},
        "nanosec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}
ROS_JOINT_TRAJECTORY_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["header", "joint_names", "points"],
    "additionalProperties": False,
    "properties": {
        "header": {
            "type": "object",
            "required": ["stamp", "frame_id"],
            "additionalProperties": False,
            "properties": {"stamp": _TIME, "frame_id": {"type": "string"}},
        },
        "joint_names": {"type": "array", "items": {"type": "string"}, "minItems": 1},
        "points": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["positions", "velocities", "accelerations", "effort", "time_from_start"],
                "additionalProperties": False,
                "properties": {
                    "positions": _FLOATS,
                    "velocities": _FLOATS,
                    "accelerations": _FLOATS,
                    "effort": _FLOATS,
                    "time_from_start": {
                        **_TIME,
                        "properties": {**_TIME["properties"], "sec": {"type": "integer", "minimum": 0}},
                    },
                },
            },
        },
    },
}


def validate(instance: Any, schema: dict[str, Any], where: str = "$") -> list[str]:
    """A small JSON-Schema validator (type, required, properties, additionalProperties, items,
    minItems, minimum, maximum): returns the list of violations."""
    errors: list[str] = []
    kind = schema.get("type")
    checks = {
        "object": lambda v: isinstance(v, dict),
        "array": lambda v: isinstance(v, list),
        "string": lambda v: isinstance(v, str),
        "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
        "number": lambda v: isinstance(v, int | float) and not isinstance(v, bool),
    }
    if kind is not None and not checks[kind](instance):
        return [f"{where}: expected {kind}, got {type(instance).__name__}"]
    if kind == "object":
        for key in schema.get("required", []):
            if key not in instance:
                errors.append(f"{where}: missing {key!r}")
        props = schema.get("properties", {})
        for key, value in instance.items():
            if key in props:
                errors += validate(value, props[key], f"{where}.{key}")
            elif schema.get("additionalProperties", True) is False:
                errors.append(f"{where}: unexpected {key!r}")
    if kind == "array":
        if len(instance) < schema.get("minItems", 0):
            errors.append(f"{where}: fewer than {schema['minItems']} items")
        if "items" in schema:
            for i, v in enumerate(instance):
                errors += validate(v, schema["items"], f"{where}[{i}]")
    if kind in ("integer", "number"):
        if "minimum" in schema and instance < schema["minimum"]:
            errors.append(f"{where}: {instance} < {schema['minimum']}")
        if "maximum" in schema and instance > schema["maximum"]:
            errors.append(f"{where}: {instance} > {schema['maximum']}")
    return errors


@pytest.fixture
def traj(rng) -> JointTrajectory:
    t = np.arange(251) / 100.0  # 2.5 s at 100 Hz: times like 0.29 that are inexact in binary
    q = rng.normal(size=(t.size, 7)) * np.array([1, 1, 3, 1, 3, 1, 3])
    return JointTrajectory(
        t,
        q,
        rng.normal(size=q.shape),
        rng.normal(size=q.shape) * 1e-7,
        joint_names=gen3_spec().joint_names,
        segment_times=np.array([0.0, 1.2, 2.5]),
        segment_states=np.array([3, 5]),
        limits_ok=False,
        time_scale=1.25,
    )


def _assert_same(a: JointTrajectory, b: JointTrajectory, *, t_atol: float = 0.0) -> None:
    np.testing.assert_allclose(b.t, a.t, rtol=0, atol=t_atol)
    for name in ("q", "qd", "qdd"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
    assert b.joint_names == a.joint_names


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_every_format_round_trips(traj, tmp_path, fmt):
    path = save_trajectory(traj, tmp_path / f"traj{FORMATS[fmt]}")
    names = traj.joint_names if fmt == "npy" else ()
    back = load_trajectory(path, joint_names=names)
    # Positions, velocities and accelerations bit-exact; ROS times are whole nanoseconds.
    _assert_same(traj, back, t_atol=5e-10 if fmt == "ros-json" else 0.0)
    assert not list(tmp_path.glob(".*tmp"))  # the atomic write left no temporary file
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_npz_keeps_every_field(traj, tmp_path):
    back = load_trajectory(save_trajectory(traj, tmp_path / "t.npz"))
    np.testing.assert_array_equal(back.segment_times, traj.segment_times)
    np.testing.assert_array_equal(back.segment_states, traj.segment_states)
    assert back.limits_ok is False and back.time_scale == 1.25
    with np.load(tmp_path / "t.npz", allow_pickle=False) as npz:  # readable without bayeskino
        assert npz["q"].shape == (251, 7) and list(npz["joint_names"]) == list(traj.joint_names)


def test_ros_json_validates_against_the_message_schema(traj, tmp_path):
    path = write_ros_json(traj, tmp_path / "t.json")
    message = json.loads(path.read_text())
    assert validate(message, ROS_JOINT_TRAJECTORY_SCHEMA) == []
    assert message["joint_names"] == [f"joint_{i}" for i in range(1, 8)]  # as in the Gen3 URDF
    p = message["points"][29]
    assert p["time_from_start"] == {"sec": 0, "nanosec": 290_000_000}
    assert message["points"][-1]["time_from_start"] == {"sec": 2, "nanosec": 500_000_000}
    assert len(p["positions"]) == len(p["velocities"]) == len(p["accelerations"]) == 7
    assert message["header"]["frame_id"] == "base_link"


def test_the_validator_catches_what_it_should(traj):
    message = to_ros_dict(traj)
    assert validate(message, ROS_JOINT_TRAJECTORY_SCHEMA) == []
    bad = json.loads(json.dumps(message))
    bad["points"][3]["time_from_start"]["nanosec"] = 1_000_000_000
    bad["points"][4]["positions"][0] = "1.0"
    del bad["points"][5]["effort"]
    bad["extra"] = 1
    errors = validate(bad, ROS_JOINT_TRAJECTORY_SCHEMA)
    assert len(errors) == 4, errors


def test_ros_json_also_passes_jsonschema(traj):
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(to_ros_dict(traj), ROS_JOINT_TRAJECTORY_SCHEMA)


def test_ros_points_without_velocities_get_zeros(traj):
    message = to_ros_dict(traj)
    for p in message["points"]:
        p["velocities"], p["accelerations"] = [], []
    back = from_ros_dict(message)
    np.testing.assert_array_equal(back.q, traj.q)
    assert not back.qd.any() and not back.qdd.any()


def test_unnamed_seven_joint_trajectory_gets_gen3_names(tmp_path):
    t = np.linspace(0, 1, 5)
    z = np.zeros((5, 7))
    back = load_trajectory(save_trajectory(JointTrajectory(t, z, z, z), tmp_path / "a.csv"))
    assert back.joint_names == gen3_spec().joint_names


def test_bad_input_raises_helpful_errors(traj, tmp_path):
    with pytest.raises(ValidationError, match="format"):
        save_trajectory(traj, tmp_path / "t.txt")
    with pytest.raises(ValidationError, match="joint names"):
        save_trajectory(traj, tmp_path / "t.csv", joint_names=("a", "b"))
    t = np.linspace(0, 1, 5)
    z = np.zeros((5, 3))
    with pytest.raises(ValidationError, match="joint_names="):
        save_trajectory(JointTrajectory(t, z, z, z), tmp_path / "t.csv")
    (tmp_path / "broken.json").write_text('{"joint_names": ["a"], "points": [{"positions": [1]}]}')
    with pytest.raises(ArtifactError, match="time_from_start"):
        load_trajectory(tmp_path / "broken.json")
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n3,4\n")
    with pytest.raises(ArtifactError, match="header"):
        load_trajectory(tmp_path / "bad.csv")
    with pytest.raises(ArtifactError, match="no such file"):
        load_trajectory(tmp_path / "missing.npz")
    np.save(tmp_path / "odd.npy", np.zeros((4, 5)))
    with pytest.raises(ArtifactError, match="columns"):
        read_npy(tmp_path / "odd.npy")


def _cli(*args: str):
    from typer.testing import CliRunner

    import bayeskino.cli.export  # noqa: F401  (registers the command)
    from bayeskino.cli import app

    return CliRunner().invoke(app, ["export", *args])


@pytest.mark.parametrize("fmt", ["ros-json", "csv", "npz"])
def test_cli_exports_a_saved_trajectory(traj, tmp_path, fmt):
    from bayeskino.io import save

    src = save(traj, tmp_path / "traj.npz")
    out = tmp_path / f"out{FORMATS[fmt]}"
    result = _cli("--plan", str(src), "--format", fmt, "--out", str(out))
    assert result.exit_code == 0, result.output
    assert "251 points" in result.output
    _assert_same(traj, load_trajectory(out), t_atol=5e-10)
    if fmt == "ros-json":
        assert validate(json.loads(out.read_text()), ROS_JOINT_TRAJECTORY_SCHEMA) == []


def test_cli_converts_between_formats_and_refuses_untimed_plans(traj, tmp_path):
    from bayeskino.containers import Plan, PlanStatus, SearchTree
    from bayeskino.io import save

    csv_path = save_trajectory(traj, tmp_path / "a.csv")
    result = _cli("--plan", str(csv_path), "--format", "ros-json", "--out", str(tmp_path / "a.json"))
    assert result.exit_code == 0, result.output
    _assert_same(traj, load_trajectory(tmp_path / "a.json"), t_atol=5e-10)

    q = traj.q[:5]
    tree = SearchTree(np.array([-1, 0]), np.array([0, 1]), np.array([0, 0]), q[[0, -1]], np.array([0, 1]))
    plan = Plan(
        PlanStatus.EXACT, np.array([1]), np.array([1]), np.array([0]), q, np.array([0, 4]), 0.0, tree, 1, 1, 0.1
    )
    plan_path = save(plan, tmp_path / "plan.npz")
    result = _cli("--plan", str(plan_path), "--out", str(tmp_path / "p.json"))
    assert result.exit_code == 2 and "--posterior" in result.output
    result = _cli("--plan", str(plan_path), "--format", "xml", "--out", str(tmp_path / "p.xml"))
    assert result.exit_code != 0 and "unknown format" in result.output
