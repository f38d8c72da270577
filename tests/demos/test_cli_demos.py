"""``bayeskino --help`` and ``bayeskino demos --out FILE``."""

from __future__ import annotations

import numpy as np
from typer.testing import CliRunner

from bayeskino.cli._app import _register, app
from bayeskino.demos import make_bartender_demos, read_demos, write_csv

_register()
runner = CliRunner()


def test_help_lists_the_demos_command():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    assert "demos" in res.output
    res = runner.invoke(app, ["demos", "--help"])
    assert res.exit_code == 0 and "--out" in res.output


def test_demos_writes_a_loadable_demoset(tmp_path):
    out = tmp_path / "demos.npz"
    res = runner.invoke(app, ["demos", "--out", str(out), "--n", "2", "--seed", "3"])
    assert res.exit_code == 0, res.output
    ds = read_demos(out)
    ref = make_bartender_demos(2, seed=3)
    assert len(ds) == 2 and ds.slices == ref.slices
    np.testing.assert_array_equal(ds.demos[1].q, ref.demos[1].q)
    assert "bartender_01" in res.output


def test_demos_converts_recordings(tmp_path):
    ref = make_bartender_demos(2, seed=1)
    paths = [write_csv(d, tmp_path / f"r{i}.csv", joint_names=ref.joint_names) for i, d in enumerate(ref.demos)]
    out = tmp_path / "rec.npz"
    args = ["demos", "--out", str(out)] + [x for p in paths for x in ("--from", str(p))]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    ds = read_demos(out)
    assert [d.demo_id for d in ds.demos] == ["r0", "r1"]
    np.testing.assert_array_equal(ds.demos[0].q, ref.demos[0].q)


def test_bad_input_is_a_clean_error(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,a\n0,1\n")
    res = runner.invoke(app, ["demos", "--out", str(tmp_path / "x.npz"), "--from", str(bad)])
    assert res.exit_code == 2
    assert "wrong joint count" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["demos", "--out", str(tmp_path / "x.npz"), "--rate-hz", "3"])
    assert res.exit_code == 2 and "--rate-hz" in res.output
    assert not (tmp_path / "x.npz").exists()
