"""Export timed joint trajectories for real robot drivers, and read them back (numpy only).

Formats (joint names as in the robot's URDF, ``joint_1`` ... ``joint_7`` for the Gen3, which is
what the Kinova ``ros2_kortex`` driver and its ``joint_trajectory_controller`` expect):

- ``ros-json``: the layout of ROS 2 ``trajectory_msgs/msg/JointTrajectory``::

      {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "base_link"},
       "joint_names": ["joint_1", ...],
       "points": [{"positions": [...], "velocities": [...], "accelerations": [...],
                   "effort": [], "time_from_start": {"sec": 0, "nanosec": 10000000}}, ...]}

  Times are whole nanoseconds (``builtin_interfaces/Duration``), so they round-trip to 0.5 ns;
  values are written with Python's shortest round-tripping float repr, so they round-trip
  exactly. Publish it with e.g. ``rosidl_runtime_py.set_message_fields(msg, data)``.
- ``csv``: one row per sample: ``time_from_start`` then ``<joint>_position``,
  ``<joint>_velocity``, ``<joint>_acceleration`` column blocks, 17 significant digits.
- ``npy``: one (T, 1 + 3 J) float64 array with the CSV's columns (joint names not stored).
- ``npz``: every field of the :class:`~bayeskino.containers.JointTrajectory` as named
  arrays (``t``, ``q``, ``qd``, ``qdd``, ``joint_names`` ...), readable by ``numpy.load``.

Every writer writes a temporary file next to the target and renames it (atomic).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from bayeskino.containers.timing import JointTrajectory
from bayeskino.errors import ArtifactError, ValidationError
from bayeskino.kinematics import gen3_spec

__all__ = [
    "FORMATS",
    "from_ros_dict",
    "load_trajectory",
    "read_csv",
    "read_npy",
    "read_npz",
    "read_ros_json",
    "save_trajectory",
    "to_ros_dict",
    "write_csv",
    "write_npy",
    "write_npz",
    "write_ros_json",
]

Format = Literal["ros-json", "csv", "npy", "npz"]
#: Format name -> file suffix.
FORMATS: dict[str, str] = {"ros-json": ".json", "csv": ".csv", "npy": ".npy", "npz": ".npz"}
_NS = 1_000_000_000


def _joint_names(traj: JointTrajectory, joint_names: Sequence[str] | None) -> tuple[str, ...]:
    names = tuple(joint_names) if joint_names is not None else tuple(traj.joint_names)
    j = traj.q.shape[1]
    if not names:
        if j == 7:
            return gen3_spec().joint_names
        raise ValidationError(
            f"the trajectory has no joint names and {j} joints; pass joint_names= (as in the robot's URDF)."
        )
    if len(names) != j:
        raise ValidationError(f"{len(names)} joint names for {j} joints; name every joint once.")
    if len(set(names)) != j:
        raise ValidationError(f"joint names must be unique, got {names}.")
    return names


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic_write(path: str | os.PathLike[str], write: Callable[[Any], None], *, binary: bool) -> Path:
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ArtifactError(f"cannot write {path}: folder {folder} does not exist; create it first.")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"newline": "", "encoding": "utf-8"})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _duration(seconds: float) -> dict[str, int]:
    total = round(seconds * _NS)
    return {"sec": total // _NS, "nanosec": total % _NS}


# --------------------------------------------------------------------------------------------
# ROS trajectory_msgs/JointTrajectory
# --------------------------------------------------------------------------------------------


def to_ros_dict(
    traj: JointTrajectory, *, joint_names: Sequence[str] | None = None, frame_id: str = "base_link"
) -> dict[str, Any]:
    """The trajectory as a ``trajectory_msgs/msg/JointTrajectory`` message in plain dicts and lists.

    Args:
        traj: the trajectory; its times must be >= 0 (``time_from_start``).
        joint_names: override the trajectory's joint names (default: its own, or the Gen3's
            for a 7-joint trajectory without names).
        frame_id: header frame.

    Returns:
        The message as a JSON-able dict (header stamp zero = "start now").
    """
    names = _joint_names(traj, joint_names)
    if traj.t[0] < 0:
        raise ValidationError(
            f"time_from_start cannot be negative (t[0] = {traj.t[0]}); shift the times to start at 0."
        )
    points = [
        {
            "positions": q.tolist(),
            "velocities": qd.tolist(),
            "accelerations": qdd.tolist(),
            "effort": [],
            "time_from_start": _duration(float(t)),
        }
        for t, q, qd, qdd in zip(traj.t, traj.q, traj.qd, traj.qdd, strict=True)
    ]
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id},
        "joint_names": list(names),
        "points": points,
    }


def from_ros_dict(message: dict[str, Any], *, source: str = "<dict>") -> JointTrajectory:
    """A :class:`JointTrajectory` from a ``trajectory_msgs/JointTrajectory`` dict.

    Points without velocities or accelerations (allowed by ROS) get zeros.

    Raises:
        ArtifactError: missing keys, ragged points, non-increasing times.
    """
    try:
        names = tuple(str(n) for n in message["joint_names"])
        points = message["points"]
        j = len(names)
        t = np.array(
            [int(p["time_from_start"]["sec"]) + int(p["time_from_start"]["nanosec"]) / _NS for p in points], float
        )

        def column(key: str, required: bool) -> np.ndarray:
            rows = []
            for i, p in enumerate(points):
                v = p.get(key, [])
                if not v and not required:
                    v = [0.0] * j
                if len(v) != j:
                    raise ArtifactError(f"{source}: points[{i}].{key} has {len(v)} values for {j} joints.")
                rows.append(v)
            return np.array(rows, float).reshape(len(points), j)

        q, qd, qdd = column("positions", True), column("velocities", False), column("accelerations", False)
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(
            f"{source}: not a trajectory_msgs/JointTrajectory ({type(exc).__name__}: {exc}); "
            "it needs joint_names and points with positions and time_from_start {sec, nanosec}."
        ) from exc
    try:
        return JointTrajectory(t, q, qd, qdd, joint_names=names)
    except ValidationError as exc:
        raise ArtifactError(f"{source}: {exc}") from exc


def write_ros_json(
    traj: JointTrajectory,
    path: str | os.PathLike[str],
    *,
    joint_names: Sequence[str] | None = None,
    frame_id: str = "base_link",
) -> Path:
    """Write the trajectory as ROS ``JointTrajectory`` JSON (see the module docstring).

    Returns:
        The path written.
    """
    text = json.dumps(to_ros_dict(traj, joint_names=joint_names, frame_id=frame_id))
    return _atomic_write(path, lambda fh: fh.write(text), binary=False)


def read_ros_json(path: str | os.PathLike[str]) -> JointTrajectory:
    """Read a trajectory written by :func:`write_ros_json` (or any such ROS message as JSON).

    Raises:
        ArtifactError: missing, malformed or not a trajectory message.
    """
    path = Path(path)
    try:
        message = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ArtifactError(f"{path}: no such file.") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ArtifactError(f"{path}: malformed JSON ({exc}).") from exc
    if not isinstance(message, dict):
        raise ArtifactError(f"{path}: the top level must be a JointTrajectory object.")
    return from_ros_dict(message, source=str(path))


# --------------------------------------------------------------------------------------------
# CSV and .npy (one table)
# --------------------------------------------------------------------------------------------


def _columns(names: Sequence[str]) -> list[str]:
    return (
        ["time_from_start"]
        + [f"{n}_position" for n in names]
        + [f"{n}_velocity" for n in names]
        + [f"{n}_acceleration" for n in names]
    )


def _table(traj: JointTrajectory) -> np.ndarray:
    return np.column_stack([traj.t, traj.q, traj.qd, traj.qdd])


def _from_table(table: np.ndarray, names: tuple[str, ...], source: str) -> JointTrajectory:
    if table.ndim != 2 or table.shape[1] < 4 or (table.shape[1] - 1) % 3:
        raise ArtifactError(f"{source}: expected columns t + 3 J (positions, velocities, accelerations).")
    j = (table.shape[1] - 1) // 3
    try:
        return JointTrajectory(
            table[:, 0], table[:, 1 : 1 + j], table[:, 1 + j : 1 + 2 * j], table[:, 1 + 2 * j :], joint_names=names
        )
    except ValidationError as exc:
        raise ArtifactError(f"{source}: {exc}") from exc


def write_csv(traj: JointTrajectory, path: str | os.PathLike[str], *, joint_names: Sequence[str] | None = None) -> Path:
    """Write the trajectory as CSV, one row per sample (see the module docstring).

    Returns:
        The path written.
    """
    header = _columns(_joint_names(traj, joint_names))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in _table(traj):
        writer.writerow([repr(float(v)) for v in row])
    text = buf.getvalue()
    return _atomic_write(path, lambda fh: fh.write(text), binary=False)


def read_csv(path: str | os.PathLike[str]) -> JointTrajectory:
    """Read a CSV written by :func:`write_csv`; joint names come from the header.

    Raises:
        ArtifactError: missing file, unexpected header, non-numeric cells.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError as exc:
        raise ArtifactError(f"{path}: no such file.") from exc
    if len(rows) < 3:
        raise ArtifactError(f"{path}: needs a header and at least 2 samples.")
    header = rows[0]
    j = (len(header) - 1) // 3
    names = tuple(h.removesuffix("_position") for h in header[1 : 1 + j])
    if header != _columns(names):
        raise ArtifactError(
            f"{path}: unexpected header {header[:3]}...; expected time_from_start, <joint>_position..., "
            "<joint>_velocity..., <joint>_acceleration... as written by bayeskino.export.write_csv."
        )
    try:
        table = np.array([[float(v) for v in r] for r in rows[1:] if r], float)
    except ValueError as exc:
        raise ArtifactError(f"{path}: non-numeric value ({exc}).") from exc
    if table.shape[1] != len(header):
        raise ArtifactError(f"{path}: rows have {table.shape[1]} cells, the header {len(header)}.")
    return _from_table(table, names, str(path))


def write_npy(traj: JointTrajectory, path: str | os.PathLike[str]) -> Path:
    """Write the (T, 1 + 3 J) table ``[t, q, qd, qdd]`` as a ``.npy`` file (joint names are not stored).

    Returns:
        The path written.
    """
    table = _table(traj)
    return _atomic_write(path, lambda fh: np.save(fh, table, allow_pickle=False), binary=True)


def read_npy(path: str | os.PathLike[str], *, joint_names: Sequence[str] = ()) -> JointTrajectory:
    """Read a table written by :func:`write_npy`.

    Args:
        path: the ``.npy`` file.
        joint_names: names to attach (the file holds none).

    Raises:
        ArtifactError: missing or malformed file.
    """
    path = Path(path)
    try:
        table = np.load(path, allow_pickle=False)
    except FileNotFoundError as exc:
        raise ArtifactError(f"{path}: no such file.") from exc
    except ValueError as exc:
        raise ArtifactError(f"{path}: not a numeric .npy file ({exc}).") from exc
    return _from_table(np.asarray(table, float), tuple(joint_names), str(path))


# --------------------------------------------------------------------------------------------
# .npz (every field)
# --------------------------------------------------------------------------------------------


def write_npz(traj: JointTrajectory, path: str | os.PathLike[str], *, joint_names: Sequence[str] | None = None) -> Path:
    """Write every field of the trajectory as named arrays of a plain ``.npz``.

    Returns:
        The path written.
    """
    names = _joint_names(traj, joint_names)
    arrays: dict[str, np.ndarray] = {}
    for f in dataclasses.fields(traj):
        value = getattr(traj, f.name)
        if f.name == "joint_names":
            value = np.array(names, dtype=str)
        arrays[f.name] = np.asarray(value)
    return _atomic_write(path, lambda fh: np.savez(fh, **arrays), binary=True)


def read_npz(path: str | os.PathLike[str]) -> JointTrajectory:
    """Read a ``.npz`` written by :func:`write_npz` (fields this version does not know are ignored).

    Raises:
        ArtifactError: missing file or missing ``t``/``q``/``qd``/``qdd``.
    """
    path = Path(path)
    known = {f.name: f for f in dataclasses.fields(JointTrajectory)}
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files if k in known}
    except FileNotFoundError as exc:
        raise ArtifactError(f"{path}: no such file.") from exc
    except (ValueError, OSError) as exc:
        raise ArtifactError(f"{path}: not a readable .npz ({exc}).") from exc
    missing = {"t", "q", "qd", "qdd"} - set(data)
    if missing:
        raise ArtifactError(f"{path}: missing arrays {sorted(missing)}; was it written by bayeskino.export?")
    kwargs: dict[str, Any] = {}
    for k, v in data.items():
        if k == "joint_names":
            kwargs[k] = tuple(str(s) for s in v.tolist())
        elif v.ndim == 0:
            kwargs[k] = v.item()
        else:
            kwargs[k] = v
    try:
        return JointTrajectory(**kwargs)
    except ValidationError as exc:
        raise ArtifactError(f"{path}: {exc}") from exc


# --------------------------------------------------------------------------------------------
# dispatch
# --------------------------------------------------------------------------------------------


def _format_of(path: Path, fmt: str | None) -> str:
    if fmt is not None:
        if fmt not in FORMATS:
            raise ValidationError(f"unknown format {fmt!r}; use one of {sorted(FORMATS)}.")
        return fmt
    for name, suffix in FORMATS.items():
        if path.suffix.lower() == suffix:
            return name
    raise ValidationError(f"{path}: cannot tell the format from the suffix; use {sorted(FORMATS.values())} or format=.")


def save_trajectory(
    traj: JointTrajectory,
    path: str | os.PathLike[str],
    format: Format | None = None,
    *,
    joint_names: Sequence[str] | None = None,
) -> Path:
    """Write ``traj`` in ``format`` (default: from the suffix: .json, .csv, .npy, .npz).

    Returns:
        The path written.
    """
    path = Path(path)
    fmt = _format_of(path, format)
    if fmt == "ros-json":
        return write_ros_json(traj, path, joint_names=joint_names)
    if fmt == "csv":
        return write_csv(traj, path, joint_names=joint_names)
    if fmt == "npy":
        _joint_names(traj, joint_names)
        return write_npy(traj, path)
    return write_npz(traj, path, joint_names=joint_names)


def load_trajectory(
    path: str | os.PathLike[str], format: Format | None = None, *, joint_names: Sequence[str] = ()
) -> JointTrajectory:
    """Read a trajectory in any of the export formats (default: from the suffix).

    Args:
        path: the file.
        format: ``"ros-json"``, ``"csv"``, ``"npy"`` or ``"npz"``.
        joint_names: names for ``.npy`` files, which hold none.

    Raises:
        ArtifactError: missing or malformed file.
    """
    path = Path(path)
    fmt = _format_of(path, format)
    if fmt == "ros-json":
        return read_ros_json(path)
    if fmt == "csv":
        return read_csv(path)
    if fmt == "npy":
        return read_npy(path, joint_names=joint_names)
    return read_npz(path)
