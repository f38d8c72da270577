"""``bayeskino train``: build the primitive library of one task slice from demos + HSMM posterior."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import typer

from bayeskino.cli._app import app
from bayeskino.cli._usage import load_demo_set, usage_error

#: Configuration fields -> the ``bayeskino train`` options that set them (for error messages).
TRAIN_OPTIONS = {"num_variants": "--num-variants", "steps": "--steps", "num_phase": "--num-phase", "score": "--score"}


@app.command("train")
def train_command(
    posterior: Path = typer.Option(
        ..., "--posterior", help="HSMMPosterior artifact of one task slice (bayeskino fit)."
    ),
    demos: Path = typer.Option(..., "--demos", help="DemoSet artifact the posterior was fitted on."),
    out: Path = typer.Option(..., "--out", "-o", help="PrimitiveLibrary artifact to write (.npz)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the split, the training and the endpoint sampling."),
    num_variants: int = typer.Option(20, "--num-variants", help="n_e, generated variants per primitive type."),
    score: str = typer.Option("softmax", "--score", help="Score rule: softmax (default) or inverse (paper's 1/L)."),
    steps: int | None = typer.Option(None, "--steps", help="Training steps per type (default CNMPConfig's)."),
    num_phase: int | None = typer.Option(None, "--num-phase", help="Points of the common phase grid."),
    drop_few: bool = typer.Option(False, "--drop-few", help="Drop types with too few instances instead of failing."),
) -> None:
    """Extract, align and learn the primitives of one slice; write its PrimitiveLibrary."""
    import torch
    from rich.console import Console
    from rich.table import Table

    from bayeskino.containers import CNMPConfig, HSMMPosterior
    from bayeskino.errors import BayeskinoError
    from bayeskino.io import load, save
    from bayeskino.primitives import build_library

    torch.set_num_threads(1)
    console = Console(stderr=True)
    try:
        post = load(posterior, HSMMPosterior)
        demo_set = load_demo_set(demos, command="train")
        cfg = CNMPConfig()
        if steps is not None:
            cfg = replace(cfg, steps=steps)
        if num_phase is not None:
            cfg = replace(cfg, num_phase=num_phase)
        lib = build_library(
            demo_set,
            post,
            cfg,
            seed=seed,
            num_variants=num_variants,
            score=score,
            on_few="drop" if drop_few else "raise",
            progress=True,
        )
        save(lib, out)
    except BayeskinoError as exc:
        raise usage_error(exc, TRAIN_OPTIONS) from None
    table = Table(title=f"{out}: slice {lib.slice_name!r}, {len(lib.states)} primitive types, n_e = {num_variants}")
    for col in ("state", "name", "instances", "duration (s)", "cal. cov 90 %", "cal. cov 95 %", "var. scale"):
        table.add_column(col, justify="right")
    # HSMM states are anonymous; only a ground-truth posterior's states are phase labels
    names = demo_set.phase_names if post.diagnostics.get("ground_truth") else ()
    for i, s in enumerate(lib.states):
        c = lib.calibration
        table.add_row(
            str(s),
            names[s] if s < len(names) else "-",
            str(int(lib.num_instances[i])) if lib.num_instances is not None else "-",
            f"{lib.mean_duration[i]:.2f}" if lib.mean_duration is not None else "-",
            f"{c.get(f'{s}/cal_cov90', float('nan')):.2f}",
            f"{c.get(f'{s}/cal_cov95', float('nan')):.2f}",
            f"{lib.variance_scale[i]:.2f}",
        )
    Console().print(table)
    if lib.dropped_states:
        console.print(f"[yellow]dropped (too few instances):[/yellow] {list(lib.dropped_states)}")
