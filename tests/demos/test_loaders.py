"""Recordings in and out: CSV / NPZ / arrays, resampling, and every malformed input with its error."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.demos import hermite_resample, load_demos, make_bartender_demos, read_demos, save_demos, write_csv
from bayeskino.errors import ArtifactError, ConfigError, DemoFileError, ValidationError
from bayeskino.kinematics import gen3_spec

SPEC = gen3_spec()
NAMES = SPEC.joint_names
REST = np.array([0.0, 0.15, np.pi, -1.97, 0.0, -1.02, np.pi / 2])


def _signal(t):
    """A smooth known recording: angles and exact velocities."""
    w = 2 * np.pi * np.array([0.3, 0.5, 0.2, 0.4, 0.6, 0.35, 0.25])
    q = REST + 0.3 * np.sin(w * t[:, None])
    qd = 0.3 * w * np.cos(w * t[:, None])
    return q, qd


def _csv(path, rows, header=("t", *NAMES)):
    lines = [",".join(header)] if header else []
    lines += [",".join(str(x) for x in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def table():
    t = np.arange(40) * 0.02
    q, _ = _signal(t)
    return np.column_stack([t, q])


def test_csv_round_trip_is_exact(tmp_path):
    ds = make_bartender_demos(1, seed=4)
    d = ds.demos[0]
    path = write_csv(d, tmp_path / "rec.csv", joint_names=NAMES)
    back = load_demos(path).demos[0]
    np.testing.assert_array_equal(back.t, d.t)
    np.testing.assert_array_equal(back.q, d.q)
    np.testing.assert_array_equal(back.qd, d.qd)
    np.testing.assert_array_equal(back.phase, d.phase)
    assert back.demo_id == "rec"


def test_npz_and_arrays_load_alike(tmp_path, table):
    t, q = table[:, 0], table[:, 1:]
    qd = np.gradient(q, t, axis=0)
    np.savez(tmp_path / "rec.npz", t=t, q=q, qd=qd)
    a = load_demos(tmp_path / "rec.npz").demos[0]
    b = load_demos({"t": t, "q": q, "qd": qd}).demos[0]
    c = load_demos(np.column_stack([t, q, qd])).demos[0]
    for x in (b, c):
        np.testing.assert_array_equal(x.q, a.q)
        np.testing.assert_array_equal(x.qd, a.qd)
    two = load_demos([tmp_path / "rec.npz", table])
    assert len(two) == 2 and two.joint_names == NAMES


def test_missing_velocities_are_derived(table):
    d = load_demos(table).demos[0]
    _, qd_true = _signal(table[:, 0])
    # Second-order differences: error O(h^2) inside, O(h) at the edges.
    assert np.max(np.abs(d.qd[1:-1] - qd_true[1:-1])) < 2e-3
    assert np.max(np.abs(d.qd - qd_true)) < 0.05


def test_nonuniform_time_stamps_are_resampled(rng):
    t = np.cumsum(rng.uniform(0.005, 0.015, 400))
    t -= t[0]
    q, qd = _signal(t)
    d = load_demos({"t": t, "q": q, "qd": qd}, rate_hz=50.0).demos[0]
    np.testing.assert_allclose(np.diff(d.t), 0.02)
    q_true, qd_true = _signal(d.t)
    assert np.max(np.abs(d.q - q_true)) < 1e-6  # Hermite interpolation with exact slopes: O(h^4)
    assert np.max(np.abs(d.qd - qd_true)) < 1e-3


def test_default_rate_is_the_median_recorded_rate(table):
    d = load_demos(table).demos[0]
    np.testing.assert_allclose(np.diff(d.t), 0.02)
    np.testing.assert_array_equal(d.q, table[:, 1:])  # already uniform: no resampling
    down = load_demos(table, rate_hz=25.0).demos[0]
    assert down.num_samples == 20
    np.testing.assert_allclose(down.q, table[::2, 1:], atol=1e-3)


def test_time_is_shifted_to_zero_and_degrees_are_converted(table):
    shifted = table.copy()
    shifted[:, 0] += 100.0
    deg = shifted.copy()
    deg[:, 1:] = np.rad2deg(deg[:, 1:])
    d = load_demos(deg, angle_unit="deg").demos[0]
    assert d.t[0] == 0.0
    np.testing.assert_allclose(d.q, table[:, 1:], atol=1e-12)


def test_hermite_resample_is_exact_for_cubics():
    t = np.array([0.0, 0.3, 1.0, 1.2])
    f = lambda x: 1 - 2 * x + 0.5 * x**3  # noqa: E731
    df = lambda x: -2 + 1.5 * x**2  # noqa: E731
    tn = np.linspace(0, 1.2, 17)
    q, qd = hermite_resample(t, f(t)[:, None], df(t)[:, None], tn)
    np.testing.assert_allclose(q[:, 0], f(tn), atol=1e-12)
    np.testing.assert_allclose(qd[:, 0], df(tn), atol=1e-12)


def test_demoset_save_load_round_trip(tmp_path):
    ds = make_bartender_demos(2, seed=5)
    save_demos(ds, tmp_path / "demos.npz")
    back = read_demos(tmp_path / "demos.npz")
    assert back.slices == ds.slices and back.phase_names == ds.phase_names
    np.testing.assert_array_equal(back.demos[1].q, ds.demos[1].q)
    np.testing.assert_array_equal(back.goals["tray"], ds.goals["tray"])
    np.testing.assert_array_equal(back.ground_truth["phase_bounds"], ds.ground_truth["phase_bounds"])
    np.testing.assert_array_equal(back.task.rest_q, ds.task.rest_q)
    with pytest.raises(DemoFileError, match="read_demos"):
        load_demos(tmp_path / "demos.npz")  # an artifact is not a recording


def test_read_demos_refuses_other_artifacts(tmp_path):
    from bayeskino.io import save

    save(SPEC, tmp_path / "spec.npz")
    with pytest.raises(ArtifactError, match="not a DemoSet"):
        read_demos(tmp_path / "spec.npz")


# ---------------------------------------------------------------------------------------------
# every malformed input gives a DemoFileError naming the file, the row and the column
# ---------------------------------------------------------------------------------------------


def _raises(source, match, *, row=None, column=None, **kw):
    with pytest.raises(DemoFileError, match=match) as info:
        load_demos(source, **kw)
    err = info.value
    assert isinstance(err, ValidationError)
    assert err.row == row and err.column == column, (err.row, err.column, str(err))
    if not isinstance(source, np.ndarray | dict):
        assert str(source) in str(err)  # the file is named
    return err


def test_nan_in_angles(tmp_path, table):
    table[5, 3] = np.nan  # column 3 = joint_3
    err = _raises(_csv(tmp_path / "nan.csv", table), "nan", row=5, column="joint_3")
    assert "line 7" in str(err)  # header + 1-based


def test_inf_in_velocities(table):
    qd = np.zeros_like(table[:, 1:])
    qd[8, 6] = np.inf
    _raises({"t": table[:, 0], "q": table[:, 1:], "qd": qd}, "inf", row=8, column="qd_joint_7")


def test_nan_time_stamp(tmp_path, table):
    table[2, 0] = np.nan
    _raises(_csv(tmp_path / "t.csv", table), "time stamp is nan", row=2, column="t")


def test_wrong_joint_count_csv(tmp_path, table):
    path = _csv(tmp_path / "six.csv", table[:, :7], header=("t", *NAMES[:6]))
    _raises(path, "wrong joint count", column="joint_6")


def test_wrong_joint_count_npz(tmp_path, table):
    np.savez(tmp_path / "six.npz", t=table[:, 0], q=table[:, 1:7])
    _raises(tmp_path / "six.npz", "wrong joint count", column="q")


def test_wrong_joint_count_array(table):
    _raises(table[:, :6], "wrong joint count", column=5)


def test_duplicate_time_stamp(tmp_path, table):
    table[7, 0] = table[6, 0]
    _raises(_csv(tmp_path / "dup.csv", table), "duplicate time stamp", row=7, column="t")


def test_time_going_backwards(tmp_path, table):
    table[12, 0] = table[10, 0]
    _raises(_csv(tmp_path / "back.csv", table), "goes backwards", row=12, column="t")


def test_empty_file(tmp_path):
    (tmp_path / "empty.csv").write_text("")
    _raises(tmp_path / "empty.csv", "empty recording")


def test_header_only(tmp_path):
    _csv(tmp_path / "header.csv", [])
    _raises(tmp_path / "header.csv", "empty recording")


def test_empty_array():
    _raises({"t": np.zeros(0), "q": np.zeros((0, 7))}, "empty recording")


def test_too_short(tmp_path, table):
    _raises(_csv(tmp_path / "short.csv", table[:5]), "too short", row=4)
    assert len(load_demos(table[:5], min_samples=5).demos[0].t) == 5


def test_angle_outside_joint_limits(tmp_path, table):
    table[3, 2] = 2.5  # joint_2 is limited to +-2.24 rad
    err = _raises(_csv(tmp_path / "limit.csv", table), "outside the joint limits", row=3, column="joint_2")
    assert "2.5000" in str(err)
    assert len(load_demos(table, check_limits=False)) == 1


def test_not_a_number(tmp_path, table):
    path = _csv(tmp_path / "text.csv", table)
    lines = path.read_text().splitlines()
    lines[4] = lines[4].replace(lines[4].split(",")[2], "abc", 1)
    path.write_text("\n".join(lines))
    _raises(path, "'abc' is not a number", row=3, column="joint_2")


def test_ragged_row(tmp_path, table):
    path = _csv(tmp_path / "ragged.csv", table)
    lines = path.read_text().splitlines()
    lines[9] += ",0.1"
    path.write_text("\n".join(lines))
    _raises(path, "has 9 cells", row=8)


def test_missing_file_and_unknown_type(tmp_path):
    _raises(tmp_path / "nope.csv", "no such recording")
    (tmp_path / "rec.txt").write_text("1,2,3")
    _raises(tmp_path / "rec.txt", "unknown recording type")


def test_corrupt_npz(tmp_path):
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 not a zip")
    _raises(tmp_path / "bad.npz", "cannot read")


def test_partial_velocity_columns(tmp_path, table):
    rows = np.column_stack([table, np.zeros(len(table))])
    path = _csv(tmp_path / "vel.csv", rows, header=("t", *NAMES, "qd_joint_1"))
    _raises(path, "velocities are given for some joints", column="qd_joint_2")


def test_comment_lines_and_named_columns_in_any_order(tmp_path, table):
    order = [0, 7, 6, 5, 4, 3, 2, 1]
    header = ["time"] + [NAMES[i - 1] for i in order[1:]]
    path = tmp_path / "named.csv"
    body = "\n".join(",".join(repr(float(x)) for x in r) for r in table[:, order])
    path.write_text("# exported by a mocap tool\n" + ",".join(header) + "\n" + body + "\n")
    d = load_demos(path).demos[0]
    np.testing.assert_array_equal(d.q, table[:, 1:])


def test_bad_arguments(table):
    with pytest.raises(ConfigError, match="angle_unit"):
        load_demos(table, angle_unit="grad")
    with pytest.raises(ConfigError, match="rate_hz"):
        load_demos(table, rate_hz=0.0)
    with pytest.raises(ConfigError, match="no recordings"):
        load_demos([])
    with pytest.raises(ConfigError, match="joint names"):
        load_demos(table, joint_names=["a", "b"])


def test_angles_in_0_360_degrees_and_wraps_of_continuous_joints_read_as_one_path(table):
    # catches: a Kortex export ([0, 360) degrees for every joint) refused as "outside the joint limits",
    # a continuous joint's wrap kept as a 2 pi jump (a huge derived velocity, an HSMM state of its own)
    from bayeskino.demos import unwrap_angles
    from bayeskino.kinematics import fk, wrap_continuous

    t, q = table[:, 0], table[:, 1:].copy()
    q[:, 0] = np.linspace(2.9, 3.4, t.size)  # joint_1 (continuous) turns through +-180 degrees
    q[:, 1] = np.linspace(-0.2, 0.2, t.size)  # joint_2 (limited) passes 0
    q[:, 4] = np.linspace(-0.3, 0.3, t.size)  # joint_5 (continuous) passes 0
    ref = load_demos(np.column_stack([t, q])).demos[0]
    wrapped = wrap_continuous(SPEC, q)  # a recorder reporting (-pi, pi]: joint_1 jumps by 2 pi
    kortex = np.degrees(np.mod(q, 2 * np.pi))  # every joint in [0, 360): joints 2 and 5 jump at 0
    for rec, unit in ((wrapped, "rad"), (kortex, "deg")):
        assert np.max(np.abs(np.diff(rec, axis=0))) > 6.0 * (1 if unit == "rad" else 180 / np.pi)
        got = load_demos(np.column_stack([t, rec]), angle_unit=unit).demos[0]
        assert np.max(np.abs(np.diff(got.q, axis=0))) < 0.05  # one continuous path
        turns = (got.q - ref.q) / (2 * np.pi)  # a continuous joint may differ by whole turns, a limited one not
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
        assert np.all(np.round(turns[:, ~SPEC.continuous]) == 0)
        np.testing.assert_allclose(fk(SPEC, got.q), fk(SPEC, ref.q), atol=1e-9)
        np.testing.assert_allclose(got.qd, ref.qd, atol=1e-6)  # derived velocities without the jump's spike
    # angles already in range are returned bit for bit
    np.testing.assert_array_equal(unwrap_angles(ref.q, SPEC), ref.q)
    # degrees read as radians are still refused, not wrapped into range
    with pytest.raises(DemoFileError, match="outside the joint limits"):
        load_demos(np.column_stack([t, np.degrees(q)]))
    # without the limit check (angles of another robot) the angles are kept as recorded
    other = load_demos(np.column_stack([t, wrapped]), check_limits=False).demos[0]
    np.testing.assert_array_equal(other.q, wrapped)
