"""``bayeskino plan`` on hand-made artifacts: a run that succeeds, and inputs that must fail."""

from __future__ import annotations

import numpy as np
import pytest
from _toys import make_library, make_posterior

pytest.importorskip("typer")
from typer.testing import CliRunner

from bayeskino.cli._app import _register, app
from bayeskino.io import save

T = np.zeros((4, 4))
T[0, 1] = T[1, 2] = T[2, 1] = 1.0
TYPES = {
    0: {"mean": np.array([0.0, 0.05, 0, 0.05, 0, 0.05, 0]), "std": 0.02},
    1: {"mean": np.array([0.05, 0.0, 0, 0.0, 0, 0.0, 0]), "std": 0.02},
    2: {"mean": np.array([-0.05, 0.0, 0, 0.0, 0, 0.0, 0]), "std": 0.02},
}


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    save(make_library("pick", TYPES, n_e=5, num_phase=10, seed=0), str(d / "lib.npz"))
    save(make_posterior("pick", T, [[0, 1, 2], [0, 1, 2, 1, 2]], seed=0), str(d / "post.npz"))
    (d / "free.toml").write_text("obstacles = []\n")
    (d / "empty.toml").write_text("")
    return d


def _invoke(args):
    _register()
    return CliRunner().invoke(app, ["plan", *args])


def test_plan_command_writes_a_task_plan(artifacts):
    pytest.importorskip("bayeskino.robot")
    from bayeskino.demos.task import REST_Q
    from bayeskino.kinematics import ee_pose, gen3_spec

    d = artifacts
    goal = ee_pose(gen3_spec(), (REST_Q + np.array([0, 0.05, 0, 0.05, 0, 0.05, 0]))[None])[0, :3, 3]
    res = _invoke(
        [
            "--library",
            str(d / "lib.npz"),
            "--posterior",
            str(d / "post.npz"),
            "--scene",
            str(d / "free.toml"),
            "--out",
            str(d / "plan.npz"),
            "--goal",
            "pick=" + ",".join(map(str, goal)),
            "--tolerance",
            "0.06",
            "--max-iterations",
            "300",
            "--untimed",
        ]
    )
    assert res.exit_code == 0, res.output
    from bayeskino.io import load

    tp = load(str(d / "plan.npz"))
    assert tp.success and tp.slice_names == ("pick",)


@pytest.mark.parametrize(
    ("scene", "posterior", "match"),
    [("empty.toml", "post.npz", "empty"), ("free.toml", "lib.npz", "expected an HSMM posterior")],
)
def test_plan_command_names_bad_input(artifacts, scene, posterior, match):
    d = artifacts
    res = _invoke(
        [
            "--library",
            str(d / "lib.npz"),
            "--posterior",
            str(d / posterior),
            "--scene",
            str(d / scene),
            "--out",
            str(d / "x.npz"),
        ]
    )
    assert res.exit_code == 2
    assert match in " ".join(res.output.split())
