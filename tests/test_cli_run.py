"""``bayeskino run``'s options map onto the pipeline configuration; bad ones fail before any work."""

from __future__ import annotations

import dataclasses

import pytest
from typer.testing import CliRunner

from bayeskino.cli._app import _register, app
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
    assert plain.segmentation == "hsmm" and run_config(segmentation="truth").segmentation == "truth"
    # the trials time plans with the durations of each plan's own posterior draw unless told otherwise
    assert plain.evaluation.durations == "draw" and run_config(durations="mean").evaluation.durations == "mean"
    with pytest.raises(ConfigError, match="durations"):
        run_config(durations="median")


def test_the_bayeskino_method_spends_the_iterations_in_its_restarts() -> None:
    from bayeskino.evaluation import default_methods

    cfg = run_config(iterations=4000)
    spec = {m.name: m for m in default_methods(cfg.planner)}
    assert spec["bayeskino"].planner.max_iterations * spec["bayeskino"].attempts == 4000
    assert spec["algorithm1"].planner.max_iterations == 4000


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"methods": " , "}, "names no method"), ({"methods": "bayeskino,rrt"}, "unknown method"),
     ({"iterations": 0}, "max_iterations must be >= 1"), ({"segmentation": "labels"}, "'hsmm' or 'truth'")],
)  # fmt: skip
def test_bad_options_are_refused(kwargs, match) -> None:
    with pytest.raises(ConfigError, match=match):
        run_config(**kwargs)


def test_command_line_reports_a_bad_method_and_exits_2(tmp_path) -> None:
    res = CliRunner().invoke(app, ["run", "--methods", "nope", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2
    assert "unknown method" in res.output
    assert not (tmp_path / "r").exists()  # refused before any stage ran


# --- issue 23, item 4: errors that name what the user typed, one exit code, no debris -----------

_register()


def _demos_file(tmp_path, **changes):
    from bayeskino.demos import make_bartender_demos, save_demos

    demos = dataclasses.replace(make_bartender_demos(2, seed=0), **changes)
    return save_demos(demos, tmp_path / "demos.npz")


def test_a_recording_given_to_run_demos_says_how_to_make_a_demoset(tmp_path) -> None:
    rec = tmp_path / "rec.csv"
    rec.write_text("t,joint_1\n0,0.1\n0.02,0.2\n")
    res = CliRunner().invoke(app, ["run", "--demos", str(rec), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2
    text = " ".join(res.output.split())
    assert "not a saved DemoSet" in text and f"bayeskino demos --from {rec} --out demos.npz" in text
    assert "delete" not in text and "Traceback" not in text
    assert rec.read_text().startswith("t,joint_1")  # the recording is untouched
    assert not (tmp_path / "r").exists()


def test_demos_without_slices_are_refused_before_any_folder_is_made(tmp_path) -> None:
    path = _demos_file(tmp_path, slices={})
    out = tmp_path / "r"
    res = CliRunner().invoke(app, ["run", "--demos", str(path), "--out", str(out)])
    assert res.exit_code == 2
    text = " ".join(res.output.split())
    assert "no slice(s) ['pick', 'place', 'reset']" in text and "bayeskino demos" in text
    assert "--slice-by-goals" in text
    assert not out.exists()  # neither the run folder nor an empty stages/


def test_messages_name_the_option_not_the_config_field(tmp_path) -> None:
    res = CliRunner().invoke(app, ["run", "--iterations", "0", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2
    assert "--iterations must be >= 1" in res.output and "PlannerConfig" not in res.output
    res = CliRunner().invoke(app, ["run", "--trials", "0", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "--trials must be >= 1" in res.output
    assert not (tmp_path / "r").exists()


def test_option_names_rewrite_fields_but_not_words() -> None:
    from bayeskino.cli._usage import in_option_names

    opts = {"max_iterations": "--iterations", "angle_unit": "--angle-unit", "methods": "--methods"}
    assert (
        in_option_names("PlannerConfig.max_iterations must be >= 1, got 0.", opts)
        == "--iterations must be >= 1, got 0."
    )
    assert (
        in_option_names("check the angle unit (angle_unit='deg'?)", opts)
        == "check the angle unit (--angle-unit 'deg'?)"
    )
    msg = "EvaluationConfig.methods: unknown method(s) ['x']; the methods are a, b."
    assert in_option_names(msg, opts) == "--methods: unknown method(s) ['x']; the methods are a, b."


def _usage_cases(tmp_path):
    """One bad invocation per subcommand and the text its message must hold."""
    rec = tmp_path / "rec.csv"
    rec.write_text("t,joint_1\n0,0.1\n0.02,0.2\n")
    demos = _demos_file(tmp_path)
    missing = str(tmp_path / "missing.npz")
    out = str(tmp_path / "out.npz")
    return {
        "demos": (["demos", "--out", out, "--rate-hz", "3"], "--rate-hz must be"),
        "demos-angle": (["demos", "--out", out, "--from", str(rec), "--angle-unit", "grad"], "--angle-unit must be"),
        "fit": (["fit", "--demos", str(rec), "--out", out], "bayeskino demos --from"),
        "train": (["train", "--posterior", missing, "--demos", str(demos), "--out", out], "no such artifact"),
        "plan": (["plan", "--library", missing, "--posterior", missing, "--scene", missing, "--out", out],
                 "no such artifact"),
        "export": (["export", "--plan", str(demos), "--out", str(tmp_path / "t.json")], "holds a DemoSet"),
        "run": (["run", "--methods", "bayeskino,rrt", "--out", str(tmp_path / "r")], "--methods: unknown method"),
    }  # fmt: skip


@pytest.mark.parametrize("case", ["demos", "demos-angle", "fit", "train", "plan", "export", "run"])
def test_every_subcommand_exits_2_on_a_usage_error(tmp_path, case) -> None:
    args, match = _usage_cases(tmp_path)[case]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    text = " ".join(res.output.split())
    assert text.startswith("error: ") and match in text, text
    assert "Traceback" not in text
    assert not (tmp_path / "out.npz").exists()


def test_help_shows_flags_without_a_value() -> None:
    res = CliRunner().invoke(app, ["run", "--help"])
    assert res.exit_code == 0
    lines = {ln.split()[1]: ln for ln in res.output.splitlines() if len(ln.split()) > 1 and ln.split()[1][:2] == "--"}
    for flag in ("--quick", "--force", "--no-figures", "--help"):
        assert "<" not in lines[flag], lines[flag]
    assert "<int>" in lines["--seed"] and "<bool>" not in res.output
    res = CliRunner().invoke(app, ["fit", "--help"])
    assert "<bool>" not in res.output and "--parallel" in res.output
    # the flags still parse as flags: --quick does not take --methods as its value
    res = CliRunner().invoke(app, ["run", "--quick", "--force", "--methods", "nope"])
    assert res.exit_code == 2 and "--methods: unknown method" in res.output
