"""``bayeskino run``'s options map onto the pipeline configuration; bad ones fail before any work."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from bayeskino.cli._app import app
from bayeskino.cli.run import run_config
from bayeskino.errors import ConfigError
from bayeskino.pipeline import PipelineConfig


def test_options_reach_the_config() -> None:
    cfg = run_config(name="x", trials=7, executor="inline", methods="replay, bayeskino", iterations=4000, figures=False)
    assert cfg.name == "x" and cfg.figures is False
    assert cfg.evaluation.num_trials == 7 and cfg.evaluation.executor == "inline"
    assert cfg.evaluation.methods == ("replay", "bayeskino")
    assert cfg.planner.max_iterations == 4000
    default = PipelineConfig()
    plain = run_config()
    assert plain.planner == default.planner and plain.evaluation == default.evaluation and plain.hsmm == default.hsmm
    assert run_config(quick=True).hsmm == PipelineConfig.quick("quick").hsmm


def test_the_bayeskino_method_spends_the_iterations_in_its_restarts() -> None:
    from bayeskino.evaluation import default_methods

    cfg = run_config(iterations=4000)
    spec = {m.name: m for m in default_methods(cfg.planner)}
    assert spec["bayeskino"].planner.max_iterations * spec["bayeskino"].attempts == 4000
    assert spec["algorithm1"].planner.max_iterations == 4000


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"methods": " , "}, "names no method"), ({"methods": "bayeskino,rrt"}, "unknown method"),
     ({"iterations": 0}, "max_iterations must be >= 1")],
)  # fmt: skip
def test_bad_options_are_refused(kwargs, match) -> None:
    with pytest.raises(ConfigError, match=match):
        run_config(**kwargs)


def test_command_line_reports_a_bad_method_and_exits_2(tmp_path) -> None:
    res = CliRunner().invoke(app, ["run", "--methods", "nope", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2
    assert "unknown method" in res.output
    assert not (tmp_path / "r").exists()  # refused before any stage ran
