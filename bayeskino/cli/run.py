"""``bayeskino run``: the whole pipeline on the built-in (or given) demonstrations."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from bayeskino.cli._app import app
from bayeskino.cli._usage import load_demo_set, usage_error
from bayeskino.errors import BayeskinoError, ConfigError

if TYPE_CHECKING:
    from bayeskino.pipeline import PipelineConfig, PipelineResult

#: Configuration fields -> the ``bayeskino run`` options that set them (for error messages).
RUN_OPTIONS = {
    "max_iterations": "--iterations",
    "num_trials": "--trials",
    "methods": "--methods",
    "executor": "--executor",
    "segmentation": "--segmentation",
    "seeds_per_scene": "--seeds-per-scene",
    "durations": "--durations",
}


def run_config(
    *,
    name: str = "default",
    quick: bool = False,
    trials: int | None = None,
    executor: str = "local",
    methods: str | None = None,
    iterations: int | None = None,
    figures: bool = True,
    segmentation: str = "hsmm",
    seeds_per_scene: int | None = None,
    durations: str | None = None,
) -> PipelineConfig:
    """The :class:`~bayeskino.pipeline.PipelineConfig` that ``bayeskino run``'s options describe.

    Args:
        name: run name (``quick`` profile: ``"quick"`` unless named).
        quick: the small profile of :meth:`PipelineConfig.quick`.
        trials: evaluation trials, or None for the profile's.
        executor: trial executor (``local``, ``local:N``, ``inline``, ``dask://HOST:PORT``).
        methods: comma-separated method names (``bayeskino,replay``), or None for all.
        iterations: N_max per slice of the tree planners (``bayeskino`` spends it in its
            restarts), or None for the profile's.
        figures: draw the figures.
        segmentation: ``hsmm`` (fit one HSMM per slice) or ``truth`` (the demonstrations' ground-truth
            phases, to measure what the segmentation costs the planner).
        seeds_per_scene: planner seeds per scene of ``--scenes``, or None for the profile's.
        durations: how the trials time a plan (``draw``, ``mean`` or ``sample``;
            ``EvaluationConfig.durations``), or None for the profile's.

    Raises:
        ConfigError: an empty method list, an unknown method, ``iterations < 1``, ``seeds_per_scene < 1``,
            an unknown ``durations``.
    """
    from bayeskino import pipeline

    config = pipeline.PipelineConfig.quick(name if name != "default" else "quick") if quick else None
    config = config or pipeline.PipelineConfig(name=name)
    evaluation = dataclasses.replace(config.evaluation, executor=executor)
    if trials is not None:
        evaluation = dataclasses.replace(evaluation, num_trials=trials)
    if seeds_per_scene is not None:
        evaluation = dataclasses.replace(evaluation, seeds_per_scene=seeds_per_scene)
    if durations is not None:
        evaluation = dataclasses.replace(evaluation, durations=durations)  # EvaluationConfig refuses unknown ones
    if methods is not None:
        names = tuple(m.strip() for m in methods.split(",") if m.strip())
        if not names:
            raise ConfigError("--methods names no method; give e.g. 'bayeskino,replay' or leave it out for all.")
        evaluation = dataclasses.replace(evaluation, methods=names)  # EvaluationConfig refuses unknown names
    planner = config.planner
    if iterations is not None:
        planner = dataclasses.replace(planner, max_iterations=iterations)  # PlannerConfig refuses < 1
    return dataclasses.replace(
        config, evaluation=evaluation, planner=planner, figures=figures, segmentation=segmentation
    )


def stages_line(result: PipelineResult) -> str:
    """The run's one line on its cached stages: which were reused, and from which code.

    ``stages: reused demos, hsmm-pick (code 1a2b..., bayeskino 0.1.0); computed library-pick (...)``;
    ``--fresh`` recomputes the reused ones.
    """
    groups: dict[bool, dict[tuple[str, str], list[str]]] = {True: {}, False: {}}
    for label, rec in result.stages.items():
        groups[rec.reused].setdefault((rec.code_hash, rec.version), []).append(label)
    parts = []
    for reused, word in ((True, "reused"), (False, "computed")):
        for (code, version), labels in groups[reused].items():
            parts.append(f"{word} {', '.join(labels)} (code {code}, bayeskino {version})")
    tail = " (--fresh recomputes them)" if groups[True] else ""
    return f"stages: {'; '.join(parts) or 'none cached'}{tail}"


@app.command("run")
def run_command(
    demos: Path | None = typer.Option(
        None,
        "--demos",
        help="Saved DemoSet (.npz written by `bayeskino demos`; convert recordings with `bayeskino demos --from`); "
        "default: the built-in demos.",
    ),
    out: Path | None = typer.Option(None, "--out", help="Run folder (default runs/<name>)."),
    name: str = typer.Option("default", "--name", help="Run name."),
    seed: int = typer.Option(0, "--seed", help="Seed of the whole run."),
    quick: bool = typer.Option(False, "--quick", help="Small profile that finishes in about a minute."),
    fresh: bool = typer.Option(
        False, "--fresh", help="Recompute every stage instead of reusing the cached ones of an earlier run."
    ),
    force: bool = typer.Option(False, "--force", help="Same as --fresh."),
    trials: int | None = typer.Option(None, "--trials", help="Number of evaluation trials (default 100)."),
    executor: str = typer.Option("local", "--executor", help="local, local:N, inline or dask://HOST:PORT."),
    methods: str | None = typer.Option(
        None, "--methods", help="Comma-separated methods to evaluate, e.g. bayeskino,replay (default: all)."
    ),
    iterations: int | None = typer.Option(
        None, "--iterations", help="N_max per slice of the tree planners (default 2000; bayeskino: 8 restarts)."
    ),
    no_figures: bool = typer.Option(False, "--no-figures", help="Skip the figures."),
    segmentation: str = typer.Option(
        "hsmm", "--segmentation", help="hsmm (fit one HSMM per slice) or truth (the demos' ground-truth phases)."
    ),
    scenes: Path | None = typer.Option(
        None,
        "--scenes",
        help="Folder of scene files (*.json, *.toml: spheres, boxes, meshes) to evaluate every method in, "
        "instead of the random candidate obstacles; trials = scenes x --seeds-per-scene.",
    ),
    seeds_per_scene: int | None = typer.Option(
        None, "--seeds-per-scene", help="Planner seeds per scene of --scenes (default 5)."
    ),
    durations: str | None = typer.Option(
        None,
        "--durations",
        help="How the trials time a plan: draw (durations of the plan's own posterior draw, default), "
        "mean (the point estimate) or sample (the reference predictive).",
    ),
) -> None:
    """Demonstrations → HSMM per slice → CNMP libraries → sample spaces → trials → report."""
    from bayeskino import pipeline
    from bayeskino.report import convergence_warnings

    try:
        config = run_config(
            name=name, quick=quick, trials=trials, executor=executor, methods=methods, iterations=iterations,
            figures=not no_figures, segmentation=segmentation, seeds_per_scene=seeds_per_scene, durations=durations,
        )  # fmt: skip
        demo_set = load_demo_set(demos, command="run") if demos is not None else None
        result = pipeline.run(demo_set, config, seed=seed, out_dir=out, force=fresh or force, scenes=scenes)
    except BayeskinoError as exc:
        raise usage_error(exc, RUN_OPTIONS) from None
    if result.trials is not None:
        head = result.trials.methods[0]
        rate, lo, hi = result.trials.success_rate(head)
        where = f" in {len(result.trials.scenes)} scenes" if result.trials.in_scenes else ""
        typer.echo(
            f"{head}: success {100 * rate:.1f} % over {result.trials.num_trials} trials{where} "
            f"(95 % Wilson {100 * lo:.1f}-{100 * hi:.1f} %)"
        )
    for line in convergence_warnings(result.posteriors):
        typer.echo(f"warning: {line}")
    typer.echo(stages_line(result))
    typer.echo(f"report: {result.run_dir / 'report.md'}  (total {result.timings.get('total', float('nan')):.0f} s)")
