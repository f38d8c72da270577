"""``bayeskino fit --labels``: the fit's segmentation scores printed, and bad label files refused."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from bayeskino.cli._app import _register, app
from bayeskino.demos import make_bartender_demos

_register()
runner = CliRunner()
FAST = ["--chains", "1", "--warmup", "6", "--samples", "4", "--slice", "reset"]
#: one worker: every test fits the same data with FAST (no warm-up moves, so no host callback), so the
#: first fit's compiled sweep serves the others from the persistent compilation cache instead of two
#: workers compiling it at once
pytestmark = pytest.mark.xdist_group("cli_fit")


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("fit")
    demos = make_bartender_demos(2, seed=4)
    path = d / "demos.npz"
    demos.save(str(path))
    return demos, path


def test_fit_prints_scores_against_the_demos_own_labels(demo_file, tmp_path):
    _, path = demo_file
    out = str(tmp_path / "p.npz")
    res = runner.invoke(app, ["fit", "--demos", str(path), "--out", out, *FAST, "--labels", "demos"])
    assert res.exit_code == 0, res.output
    assert "segmentation scores" in res.output and "boundary F1" in res.output
    row = next(line for line in res.output.splitlines() if "reset" in line and "/" in line.split("│")[-2])
    cells = [c.strip() for c in row.split("│") if c.strip()]
    accuracy = float(cells[1])
    assert 0.0 < accuracy <= 1.0
    assert cells[-1].endswith("/ 3")  # retreat, reset, rest


def test_fit_reads_labels_from_an_npz_and_refuses_a_wrong_one(demo_file, tmp_path):
    demos, path = demo_file
    good = tmp_path / "labels.npz"
    np.savez(good, z0=demos.demos[0].phase, z1=demos.demos[1].phase)
    out = str(tmp_path / "p.npz")
    res = runner.invoke(app, ["fit", "--demos", str(path), "--out", out, *FAST, "--labels", str(good)])
    assert res.exit_code == 0, res.output
    assert "segmentation scores" in res.output
    short = tmp_path / "short.npz"
    np.savez(short, z0=demos.demos[0].phase[:-3], z1=demos.demos[1].phase)
    out = str(tmp_path / "q.npz")
    res = runner.invoke(app, ["fit", "--demos", str(path), "--out", out, *FAST, "--labels", str(short)])
    assert res.exit_code != 0
    assert "must hold" in res.output and "integer labels (demonstration 0)" in res.output
    assert not (tmp_path / "q.npz").exists()


def test_fit_options_default_to_the_configs_defaults():
    """The options' literal defaults (the CLI does not import the containers at start-up) equal HSMMConfig's."""
    import inspect

    from bayeskino.cli.fit import fit_command
    from bayeskino.containers.hsmm import HSMMConfig

    params = inspect.signature(fit_command).parameters
    cfg = HSMMConfig()
    for option, field in (("chains", "num_chains"), ("warmup", "num_warmup"), ("samples", "num_samples"),
                          ("max_states", "max_states"), ("max_duration", "max_duration")):  # fmt: skip
        assert params[option].default.default == getattr(cfg, field), (option, field)
