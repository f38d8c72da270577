"""Recordings in and out: CSV / NPZ / array loaders with validation and uniform resampling.

A recording is a time column plus one angle column per joint, optionally followed by one
velocity column per joint (velocities are derived from the angles when absent).

CSV: comma-separated, ``#`` starts a comment line, an optional header row. With a header,
the time column is the one named ``t``, ``time``, ``time_s`` or ``timestamp`` (else the
first column), angle columns are found by joint name (``joint_1`` ...) or else taken in
order, velocity columns are ``qd_<joint>`` / ``<joint>_qd`` / ``<joint>_vel`` or the J
columns after the angles, and an optional ``phase`` column holds integer labels::

    t,joint_1,joint_2,joint_3,joint_4,joint_5,joint_6,joint_7
    0.00,0.0,0.15,3.1416,-1.97,0.0,-1.02,1.5708
    0.02,...

NPZ: arrays ``t`` (T,), ``q`` (T, J), optionally ``qd`` (T, J) and ``phase`` (T,); or one
array ``data`` laid out like the CSV columns. In memory: a mapping with those keys, or a
(T, 1 + J [+ J]) array.

Every problem raises :class:`~bayeskino.errors.DemoFileError` carrying the file, the 0-based
data row and the column (name or index) where it was found.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bayeskino.containers.demos import Demonstration, DemoSet
from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import ArtifactError, ConfigError, DemoFileError
from bayeskino.io import load as _load_artifact
from bayeskino.io import save as _save_artifact
from bayeskino.kinematics import gen3_spec, wrap_continuous

__all__ = ["hermite_resample", "load_demos", "read_demos", "save_demos", "unwrap_angles", "write_csv"]

_TIME_NAMES = ("t", "time", "time_s", "timestamp")
Source = str | os.PathLike[str] | Mapping[str, Any] | np.ndarray


@dataclass(frozen=True, slots=True)
class _Raw:
    """One parsed recording before validation."""

    where: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None
    phase: np.ndarray | None
    columns: tuple[str, ...]  # name of each column of q (then of qd)
    lines: tuple[int, ...] | None = None  # 1-based file line of each data row (CSV), for messages


def _velocity_names(joint: str) -> tuple[str, ...]:
    return (f"qd_{joint}", f"{joint}_qd", f"{joint}_vel")


def _parse_csv(path: Path, joint_names: Sequence[str]) -> _Raw:
    where = str(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise DemoFileError(f"cannot read the recording ({exc}).", path=where) from exc
    lines = [(i + 1, ln.strip()) for i, ln in enumerate(text.splitlines())]
    lines = [(i, ln) for i, ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise DemoFileError("empty recording: no header and no data rows.", path=where)
    first = [c.strip() for c in lines[0][1].split(",")]
    header: list[str] | None = None
    try:
        [float(c) for c in first]
    except ValueError:
        header = first
        lines = lines[1:]
    if not lines:
        raise DemoFileError("empty recording: a header but no data rows.", path=where)
    width = len(header) if header is not None else len(lines[0][1].split(","))
    names = header if header is not None else [str(i) for i in range(width)]
    data = np.empty((len(lines), width))
    for r, (lineno, ln) in enumerate(lines):
        cells = ln.split(",")
        if len(cells) != width:
            raise DemoFileError(
                f"has {len(cells)} cells but the recording has {width} columns (line {lineno}); "
                "every row needs the same columns.",
                path=where,
                row=r,
            )
        for c, cell in enumerate(cells):
            try:
                data[r, c] = float(cell)
            except ValueError:
                raise DemoFileError(
                    f"{cell.strip()!r} is not a number (line {lineno}).", path=where, row=r, column=names[c]
                ) from None
    lower = [n.lower() for n in names]
    t_col = next((lower.index(n) for n in _TIME_NAMES if header is not None and n in lower), 0)
    phase_col = lower.index("phase") if header is not None and "phase" in lower else None
    rest = [c for c in range(width) if c not in (t_col, phase_col)]
    j = len(joint_names)
    if header is not None and all(n in names for n in joint_names):
        q_cols = [names.index(n) for n in joint_names]
        v_cols = []
        for n in joint_names:
            found = [names.index(v) for v in _velocity_names(n) if v in names]
            v_cols.append(found[0] if found else None)
        extra = [c for c in rest if c not in q_cols and c not in v_cols]
        if extra:
            raise DemoFileError(
                f"unexpected column {names[extra[0]]!r}; expected time, {j} joint columns {list(joint_names)}, "
                "optional velocities and phase.",
                path=where,
                column=names[extra[0]],
            )
        if any(v is not None for v in v_cols) and any(v is None for v in v_cols):
            missing = joint_names[v_cols.index(None)]
            raise DemoFileError(
                f"velocities are given for some joints but not for {missing!r}; give all or none.",
                path=where,
                column=f"qd_{missing}",
            )
        qd_cols = [int(v) for v in v_cols if v is not None]
    else:
        if len(rest) not in (j, 2 * j):
            raise DemoFileError(
                f"wrong joint count: {len(rest)} angle/velocity columns besides time, expected {j} joint angles "
                f"(or {2 * j} with velocities) for joints {list(joint_names)}.",
                path=where,
                column=names[rest[-1]] if rest else None,
            )
        q_cols, qd_cols = rest[:j], rest[j:]
    phase = None
    if phase_col is not None:
        phase = data[:, phase_col]
        bad = np.flatnonzero(~np.isfinite(phase) | (phase < 0) | (phase != np.round(phase)))
        if bad.size:
            raise DemoFileError(
                "phase labels must be non-negative integers.", path=where, row=int(bad[0]), column="phase"
            )
        phase = phase.astype(np.int64)
    return _Raw(
        where=where,
        t=data[:, t_col],
        q=data[:, q_cols],
        qd=data[:, qd_cols] if qd_cols else None,
        phase=phase,
        columns=tuple(names[c] for c in q_cols + qd_cols),
        lines=tuple(i for i, _ in lines),
    )


def _from_mapping(data: Mapping[str, Any], where: str, joint_names: Sequence[str]) -> _Raw:
    j = len(joint_names)
    if "data" in data and "q" not in data:
        arr = np.asarray(data["data"], dtype=float)
        return _from_table(arr, where, joint_names)
    t_key = next((k for k in _TIME_NAMES if k in data), None)
    if t_key is None or "q" not in data:
        raise DemoFileError(
            f"needs arrays 't' (T,) and 'q' (T, {j}) (optionally 'qd', 'phase'), or one 'data' table; "
            f"found {sorted(data)}.",
            path=where,
        )
    try:
        t = np.asarray(data[t_key], dtype=float).reshape(-1)
        q = np.asarray(data["q"], dtype=float)
        qd = None if data.get("qd") is None else np.asarray(data["qd"], dtype=float)
        phase = None if data.get("phase") is None else np.asarray(data["phase"])
    except (TypeError, ValueError) as exc:
        raise DemoFileError(f"arrays must be numeric ({exc}).", path=where) from exc
    if q.ndim == 1 and q.size == 0:
        q = q.reshape(0, j)
    if q.ndim != 2 or q.shape[1] != j:
        raise DemoFileError(
            f"wrong joint count: q has shape {q.shape}, expected (T, {j}) for joints {list(joint_names)}.",
            path=where,
            column="q",
        )
    if q.shape[0] != t.size:
        raise DemoFileError(f"q has {q.shape[0]} rows but t has {t.size}.", path=where, column="q")
    if qd is not None and qd.shape != q.shape:
        raise DemoFileError(f"qd has shape {qd.shape}, expected {q.shape} like q.", path=where, column="qd")
    if phase is not None:
        if phase.shape != t.shape or not np.issubdtype(phase.dtype, np.number):
            raise DemoFileError(f"phase must be {t.shape} integer labels.", path=where, column="phase")
        phase = phase.astype(np.int64)
    names = tuple(joint_names) + (tuple(f"qd_{n}" for n in joint_names) if qd is not None else ())
    return _Raw(where, t, q, qd, phase, names)


def _from_table(arr: np.ndarray, where: str, joint_names: Sequence[str]) -> _Raw:
    j = len(joint_names)
    if arr.ndim != 2:
        raise DemoFileError(f"a recording table must be 2-D (T, 1 + {j} [+ {j}]), got shape {arr.shape}.", path=where)
    if arr.shape[1] not in (1 + j, 1 + 2 * j):
        raise DemoFileError(
            f"wrong joint count: {arr.shape[1]} columns, expected time + {j} joint angles (+ {j} velocities) "
            f"= {1 + j} or {1 + 2 * j}.",
            path=where,
            column=arr.shape[1] - 1,
        )
    names = ("t", *joint_names) + (tuple(f"qd_{n}" for n in joint_names) if arr.shape[1] > 1 + j else ())
    return _Raw(where, arr[:, 0], arr[:, 1 : 1 + j], arr[:, 1 + j :] if arr.shape[1] > 1 + j else None, None, names[1:])


def _parse(source: Source, index: int, joint_names: Sequence[str]) -> _Raw:
    if isinstance(source, Mapping):
        return _from_mapping(source, f"<array {index}>", joint_names)
    if isinstance(source, np.ndarray):
        return _from_table(np.asarray(source, dtype=float), f"<array {index}>", joint_names)
    path = Path(source)
    if not path.is_file():
        raise DemoFileError("no such recording file.", path=str(path))
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _parse_csv(path, joint_names)
    if suffix == ".npz":
        try:
            # Open the file ourselves: np.load leaks its handle when the zip is corrupt.
            with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as npz:
                data = {k: npz[k] for k in npz.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise DemoFileError(
                f"cannot read the NPZ recording ({type(exc).__name__}: {exc}).", path=str(path)
            ) from exc
        if "__header__" in data:
            raise DemoFileError(
                "this is a saved bayeskino DemoSet, not a recording; read it with read_demos() or DemoSet.load().",
                path=str(path),
            )
        return _from_mapping(data, str(path), joint_names)
    raise DemoFileError(f"unknown recording type {suffix!r}; use .csv or .npz.", path=str(path))


def _validate(raw: _Raw, spec: RobotSpec | None, *, min_samples: int, limit_tol: float) -> None:
    where = raw.where

    def line(r: int) -> str:
        return "" if raw.lines is None else f" (line {raw.lines[r]})"

    if raw.t.size == 0:
        raise DemoFileError("empty recording: no data rows.", path=where)
    bad = np.flatnonzero(~np.isfinite(raw.t))
    if bad.size:
        r = int(bad[0])
        raise DemoFileError(
            f"time stamp is {raw.t[r]}{line(r)}; remove or repair the row.", path=where, row=r, column="t"
        )
    for arr, names in ((raw.q, raw.columns[: raw.q.shape[1]]), (raw.qd, raw.columns[raw.q.shape[1] :])):
        if arr is None:
            continue
        bad2 = np.argwhere(~np.isfinite(arr))
        if bad2.size:
            r, c = int(bad2[0, 0]), int(bad2[0, 1])
            raise DemoFileError(
                f"value is {arr[r, c]}{line(r)}; interpolate or drop missing samples before loading.",
                path=where,
                row=r,
                column=names[c],
            )
    dt = np.diff(raw.t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        r = int(bad[0]) + 1
        what = "duplicate time stamp" if dt[r - 1] == 0 else "time stamp goes backwards"
        raise DemoFileError(
            f"{what}: {raw.t[r]} after {raw.t[r - 1]}{line(r)}; time stamps must be strictly increasing.",
            path=where,
            row=r,
            column="t",
        )
    if raw.t.size < min_samples:
        raise DemoFileError(
            f"recording too short: {raw.t.size} samples, at least {min_samples} are needed.",
            path=where,
            row=raw.t.size - 1,
        )
    if spec is not None:
        lo, hi = spec.q_min - limit_tol, spec.q_max + limit_tol
        out = np.argwhere((raw.q < lo) | (raw.q > hi))
        if out.size:
            r, c = int(out[0, 0]), int(out[0, 1])
            raise DemoFileError(
                f"angle {raw.q[r, c]:.4f} rad is outside the joint limits [{spec.q_min[c]:.4f}, {spec.q_max[c]:.4f}] "
                f"of {spec.joint_names[c]}{line(r)}; check the joint order, the angle unit (angle_unit='deg'?) and "
                "the retargeting.",
                path=where,
                row=r,
                column=raw.columns[c],
            )


def hermite_resample(t: np.ndarray, q: np.ndarray, qd: np.ndarray, t_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite interpolation of positions with known velocities.

    Args:
        t: (T,) strictly increasing sample times, s.
        q: (T, J) positions.
        qd: (T, J) velocities (d q / d t).
        t_new: (M,) query times within [t[0], t[-1]], s.

    Returns:
        ``(q_new, qd_new)``: (M, J) interpolated positions and velocities (C1 continuous).
    """
    i = np.clip(np.searchsorted(t, t_new, side="right") - 1, 0, t.size - 2)
    h = (t[i + 1] - t[i])[:, None]
    s = ((t_new - t[i])[:, None] / h).clip(0.0, 1.0)
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    q_new = h00 * q[i] + h10 * h * qd[i] + h01 * q[i + 1] + h11 * h * qd[i + 1]
    d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
    qd_new = (d00 * q[i] + d01 * q[i + 1]) / h + d10 * qd[i] + d11 * qd[i + 1]
    return q_new, qd_new


def unwrap_angles(q: np.ndarray, spec: RobotSpec) -> np.ndarray:
    """Joint angles as one continuous path: (T, J) recorded angles, rad -> (T, J), rad.

    Continuous joints (``spec.continuous``) are unwrapped along time (a step of more than pi is a
    wrap of the recorder's angle range, not a motion; the first sample is put in (-pi, pi]); a
    limited joint whose limits lie within [-pi, pi] reads an angle in (pi, 2 pi) as that angle less
    2 pi (recorders such as Kinova's Kortex report every joint in [0, 360) degrees); other angles
    out of its range are left for the limit check. Angles already in range are returned unchanged,
    bit for bit.
    """
    q = np.array(q, dtype=np.float64)
    if q.shape[0] == 0:
        return q
    cont = np.asarray(spec.continuous, bool)
    q[:, cont] = np.unwrap(q[:, cont], axis=0)
    first = q[0]
    outside = cont & ~((-np.pi < first) & (first <= np.pi))
    q += np.where(outside, wrap_continuous(spec, first) - first, 0.0)  # whole turns, only where needed
    # limited joints: only (pi, 2 pi); anything else out of range stays for the limit check (angles in
    # degrees read as radians, a wrong joint order)
    limited = ~cont & (spec.q_min >= -np.pi) & (spec.q_max <= np.pi)
    return np.where(limited & (q > np.pi) & (q < 2 * np.pi), q - 2 * np.pi, q)


def _to_demo(raw: _Raw, rate_hz: float, demo_id: str) -> Demonstration:
    t = raw.t - raw.t[0]
    q = raw.q
    qd = np.gradient(q, t, axis=0) if raw.qd is None else raw.qd
    period = 1.0 / rate_hz
    uniform = np.allclose(np.diff(t), period, rtol=1e-6, atol=1e-9)
    phase = raw.phase
    if not uniform:
        t_new = np.arange(int(np.floor(t[-1] * rate_hz + 1e-9)) + 1) * period
        q, qd = hermite_resample(t, q, qd, t_new)
        if phase is not None:
            phase = phase[np.clip(np.searchsorted(t, t_new + 1e-12, side="right") - 1, 0, t.size - 1)]
        t = t_new
    if t.size < 2:
        raise DemoFileError(
            f"recording too short: {t[-1]:.3f} s is less than one sample at {rate_hz} Hz.", path=raw.where
        )
    return Demonstration(t=t, q=q, qd=qd, phase=phase, demo_id=demo_id)


def load_demos(
    sources: Source | Sequence[Source],
    *,
    joint_names: Sequence[str] | None = None,
    rate_hz: float | None = None,
    spec: RobotSpec | None = None,
    angle_unit: str = "rad",
    min_samples: int = 10,
    check_limits: bool = True,
    limit_tolerance: float = 1e-6,
    phase_names: Sequence[str] = (),
) -> DemoSet:
    """Load recordings into a validated, uniformly sampled :class:`DemoSet`.

    Time stamps are shifted to start at 0. With ``check_limits`` the angles are read as one
    continuous path of ``spec``'s joints (:func:`unwrap_angles`: no 2 pi jumps in continuous joints,
    limited joints recorded in [0, 360) degrees read in (-180, 180]); with ``check_limits=False``
    (angles of another robot) they are kept as recorded. Missing velocities are derived from the angles
    (second-order finite differences on the recorded time stamps). Recordings whose time
    stamps are not uniform at ``rate_hz`` are resampled by cubic Hermite interpolation
    (positions and velocities stay consistent); phase labels take the last recorded label.

    Args:
        sources: a path (``.csv`` / ``.npz``), a mapping of arrays, a (T, 1 + J [+ J]) array,
            or a sequence of these (one demonstration each).
        joint_names: (J,) joint names (default: the robot's, ``joint_1`` ... ``joint_7``).
        rate_hz: sampling rate of the result, Hz (default: the median rate of the recordings).
        spec: robot whose joint limits are checked (default :func:`bayeskino.kinematics.gen3_spec`).
        angle_unit: ``"rad"`` or ``"deg"`` (angles and velocities are converted to rad).
        min_samples: fewest samples a recording may have.
        check_limits: reject angles outside the joint limits of ``spec`` (and unwrap them first, above).
        limit_tolerance: slack on the joint limits, rad.
        phase_names: names of the phase labels, if the recordings carry some.

    Returns:
        The demonstrations (no slices or goals: recordings do not carry them).

    Raises:
        DemoFileError: a missing, unreadable or malformed recording: NaN/inf, wrong joint count,
            non-increasing or duplicate time stamps, empty or too short, angles outside the joint
            limits; the message names the file, row and column.
        ConfigError: an invalid argument.
    """
    if angle_unit not in ("rad", "deg"):
        raise ConfigError(f"angle_unit must be 'rad' or 'deg', got {angle_unit!r}.")
    if rate_hz is not None and not rate_hz > 0:
        raise ConfigError(f"rate_hz must be positive, got {rate_hz}.")
    if min_samples < 2:
        raise ConfigError(f"min_samples must be >= 2, got {min_samples}.")
    spec = gen3_spec() if spec is None else spec
    names = tuple(spec.joint_names if joint_names is None else joint_names)
    if check_limits and len(names) != spec.num_joints:
        raise ConfigError(
            f"{len(names)} joint names but the robot has {spec.num_joints} joints; pass a matching spec "
            "or check_limits=False."
        )
    if isinstance(sources, str | os.PathLike | Mapping | np.ndarray):
        items: list[Source] = [sources]
    else:
        items = list(sources)
    if not items:
        raise ConfigError("no recordings given.")
    scale = np.pi / 180.0 if angle_unit == "deg" else 1.0
    limit_spec = spec if check_limits else None
    raws = []
    for k, src in enumerate(items):
        raw = _parse(src, k, names)
        if scale != 1.0:
            qd = None if raw.qd is None else raw.qd * scale
            raw = _Raw(raw.where, raw.t, raw.q * scale, qd, raw.phase, raw.columns, raw.lines)
        # with the limits checked the angles are the spec's robot's; non-finite ones the validator names
        if limit_spec is not None and np.all(np.isfinite(raw.q)):
            raw = dataclasses.replace(raw, q=unwrap_angles(raw.q, spec))
        _validate(raw, limit_spec, min_samples=min_samples, limit_tol=limit_tolerance)
        raws.append(raw)
    rate = (
        float(rate_hz) if rate_hz is not None else float(1.0 / np.median(np.concatenate([np.diff(r.t) for r in raws])))
    )
    demos = []
    for k, raw in enumerate(raws):
        demo_id = Path(raw.where).stem if not raw.where.startswith("<") else f"demo_{k:02d}"
        demos.append(_to_demo(raw, rate, demo_id))
    return DemoSet(demos=tuple(demos), joint_names=names, phase_names=tuple(phase_names), robot=spec.name)


def save_demos(demos: DemoSet, path: str | os.PathLike[str]) -> Path:
    """Save a :class:`DemoSet` atomically as a bayeskino artifact (``.npz``); see :mod:`bayeskino.io`."""
    return _save_artifact(demos, path)


def read_demos(path: str | os.PathLike[str]) -> DemoSet:
    """Read a :class:`DemoSet` written by :func:`save_demos`.

    Raises:
        ArtifactError: missing, truncated, corrupt, other-version file, or not a DemoSet.
    """
    obj = _load_artifact(path)
    if not isinstance(obj, DemoSet):
        raise ArtifactError(f"{path}: holds a {type(obj).__name__}, not a DemoSet.")
    return obj


def write_csv(
    demo: Demonstration,
    path: str | os.PathLike[str],
    *,
    joint_names: Sequence[str],
    velocities: bool = True,
    phase: bool = True,
) -> Path:
    """Write one demonstration as a CSV recording (atomically) that :func:`load_demos` reads back.

    Args:
        demo: the demonstration.
        path: target ``.csv`` file.
        joint_names: (J,) column names of the angles.
        velocities: also write ``qd_<joint>`` columns.
        phase: also write the ``phase`` column (when the demonstration has labels).

    Returns:
        The path written.
    """
    path = Path(path)
    cols = ["t", *joint_names]
    blocks = [demo.t[:, None], demo.q]
    if velocities:
        cols += [f"qd_{n}" for n in joint_names]
        blocks.append(demo.qd)
    if phase and demo.phase is not None:
        cols.append("phase")
        blocks.append(demo.phase[:, None].astype(float))
    table = np.concatenate(blocks, axis=1)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent if str(path.parent) else ".")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(",".join(cols) + "\n")
            for row in table:
                fh.write(",".join(repr(float(x)) for x in row[:-1]) + "," + _cell(row[-1], cols[-1] == "phase") + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _cell(x: float, integer: bool) -> str:
    return str(int(x)) if integer else repr(float(x))
