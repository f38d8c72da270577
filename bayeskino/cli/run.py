"""``bayeskino run``: the whole pipeline on the built-in (or given) demonstrations."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import typer

from bayeskino.cli._app import app
from bayeskino.errors import BayeskinoError


@app.command("run")
def run_command(
    demos: Path | None = typer.Option(None, "--demos", help="DemoSet file (.npz); default: built-in demos."),
    out: Path | None = typer.Option(None, "--out", help="Run folder (default runs/<name>)."),
    name: str = typer.Option("default", "--name", help="Run name."),
    seed: int = typer.Option(0, "--seed", help="Seed of the whole run."),
    quick: bool = typer.Option(False, "--quick", help="Small profile that finishes in about a minute."),
    force: bool = typer.Option(False, "--force", help="Recompute every stage."),
    trials: int | None = typer.Option(None, "--trials", help="Number of evaluation trials (default 100)."),
    executor: str = typer.Option("local", "--executor", help="local, local:N, inline or dask://HOST:PORT."),
    no_figures: bool = typer.Option(False, "--no-figures", help="Skip the figures."),
) -> None:
    """Demonstrations → HSMM per slice → CNMP libraries → sample spaces → trials → report."""
    from bayeskino import pipeline
    from bayeskino.containers.demos import DemoSet

    try:
        config = pipeline.PipelineConfig.quick(name if name != "default" else "quick") if quick else None
        config = config or pipeline.PipelineConfig(name=name)
        evaluation = dataclasses.replace(config.evaluation, executor=executor)
        if trials is not None:
            evaluation = dataclasses.replace(evaluation, num_trials=trials)
        config = dataclasses.replace(config, evaluation=evaluation, figures=not no_figures)
        demo_set = DemoSet.load(str(demos)) if demos is not None else None
        result = pipeline.run(demo_set, config, seed=seed, out_dir=out, force=force)
    except BayeskinoError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    if result.trials is not None:
        head = result.trials.methods[0]
        rate, lo, hi = result.trials.success_rate(head)
        typer.echo(
            f"{head}: success {100 * rate:.1f} % over {result.trials.num_trials} trials "
            f"(95 % Wilson {100 * lo:.1f}-{100 * hi:.1f} %)"
        )
    typer.echo(f"report: {result.run_dir / 'report.md'}  (total {result.timings.get('total', float('nan')):.0f} s)")
