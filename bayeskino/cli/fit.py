"""``bayeskino fit``: fit the HSMM of every task slice of a DemoSet, with progress and a summary."""

from __future__ import annotations

from pathlib import Path

import typer

from bayeskino.cli._app import app


@app.command("fit")
def fit_command(
    demos: Path = typer.Option(..., "--demos", help="DemoSet artifact (.npz) written by `bayeskino demos`."),
    out: Path = typer.Option(..., "--out", "-o", help="Output artifact: a mapping slice -> HSMMPosterior (.npz)."),
    slices: list[str] = typer.Option([], "--slice", help="Slice(s) to fit (repeatable); default all."),
    seed: int = typer.Option(0, "--seed", help="Random seed."),
    chains: int = typer.Option(4, "--chains", help="Number of chains."),
    warmup: int = typer.Option(100, "--warmup", help="Warm-up sweeps per chain."),
    samples: int = typer.Option(100, "--samples", help="Kept sweeps per chain."),
    max_states: int = typer.Option(20, "--max-states", help="Weak-limit truncation L."),
    max_duration: int = typer.Option(250, "--max-duration", help="Longest segment D_max, samples."),
    parallel: bool = typer.Option(False, "--parallel", help="Run chains on both CPU cores (pmap)."),
) -> None:
    """Fit one sticky HDP-HSMM per slice and print states used, R-hat and time per slice."""
    import dataclasses
    import os
    import time

    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    if parallel:
        import numpyro

        numpyro.set_host_device_count(2)  # before JAX starts its backend
    from rich.console import Console
    from rich.table import Table

    from bayeskino import hsmm
    from bayeskino.containers.demos import DemoSet
    from bayeskino.containers.hsmm import HSMMConfig
    from bayeskino.errors import BayeskinoError
    from bayeskino.io import save

    console = Console(stderr=True)
    try:
        ds = DemoSet.load(str(demos))
        names = slices or list(ds.slices)
        cfg = HSMMConfig(
            max_states=max_states,
            max_duration=max_duration,
            num_chains=chains,
            num_warmup=warmup,
            num_samples=samples,
            chain_method="parallel" if parallel else "sequential",
        )
        table = Table(title="HSMM fit")
        for col in ("slice", "states used", "R-hat loglik", "R-hat #segments", "ESS loglik", "time (s)"):
            table.add_column(col)
        posteriors = {}
        for i, name in enumerate(names):
            start = time.perf_counter()
            post = hsmm.fit(ds, dataclasses.replace(cfg), key=seed + i, slice_name=name, progress_bar=True)
            posteriors[name] = post
            d = post.diagnostics
            table.add_row(
                name,
                str(post.used_states.size),
                f"{d['rhat_log_likelihood']:.3f}",
                f"{d['rhat_num_segments']:.3f}",
                f"{d['ess_log_likelihood']:.0f}",
                f"{time.perf_counter() - start:.1f}",
            )
        save(posteriors, out)
    except BayeskinoError as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(code=1) from exc
    Console().print(table)
    console.print(f"wrote {out}")
