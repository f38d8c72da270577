"""``bayeskino fit``: fit the HSMM of every task slice of a DemoSet, with progress and a summary."""

from __future__ import annotations

from pathlib import Path

import typer

from bayeskino.cli._app import app
from bayeskino.cli._usage import load_demo_set, usage_error

#: Configuration fields -> the ``bayeskino fit`` options that set them (for error messages).
FIT_OPTIONS = {
    "max_states": "--max-states",
    "max_duration": "--max-duration",
    "num_chains": "--chains",
    "num_warmup": "--warmup",
    "num_samples": "--samples",
}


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
    max_duration: int = typer.Option(300, "--max-duration", help="Longest segment D_max, samples."),
    parallel: bool = typer.Option(False, "--parallel", help="Run chains on both CPU cores (pmap)."),
    labels: str | None = typer.Option(
        None,
        "--labels",
        help="Score the fits against labels: an .npz with one int array per demonstration (its full length, "
        "arrays in key order, e.g. z0, z1, ...), or 'demos' for the DemoSet's own phase labels.",
    ),
) -> None:
    """Fit one sticky HDP-HSMM per slice and print states used, R-hat and time per slice.

    With ``--labels`` also the segmentation scores of every slice's reference segmentation
    (accuracy after one-to-one matching, purity, NMI, boundary F1).
    """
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
    from bayeskino.containers.hsmm import HSMMConfig
    from bayeskino.errors import BayeskinoError
    from bayeskino.io import save

    console = Console(stderr=True)
    try:
        ds = load_demo_set(demos, command="fit")
        names = slices or list(ds.slices)
        truth = None if labels is None else _read_labels(labels, ds)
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
        scores = None
        if truth is not None:
            scores = Table(title="segmentation scores against the labels")
            for col in ("slice", "accuracy", "purity", "NMI", "boundary F1", "states / labels"):
                scores.add_column(col)
            for name, post in posteriors.items():
                ref = [z[a:b] for z, (a, b) in zip(truth, ds.slices[name], strict=True)]
                sc = hsmm.segmentation_scores(list(post.reference_states), ref)
                scores.add_row(
                    name,
                    f"{sc.accuracy:.3f}",
                    f"{sc.purity:.3f}",
                    f"{sc.nmi:.3f}",
                    f"{sc.boundary_f1:.3f} (±{sc.tolerance})",
                    f"{sc.num_states} / {sc.num_labels}",
                )
    except BayeskinoError as exc:
        raise usage_error(exc, FIT_OPTIONS) from None
    Console().print(table)
    if scores is not None:
        Console().print(scores)
    console.print(f"wrote {out}")


def _read_labels(source: str, demos: object) -> list:
    """Per demonstration, (T_n,) int labels from ``source`` (an .npz, or ``demos`` for their phase labels)."""
    import numpy as np

    from bayeskino.errors import ValidationError

    if source == "demos":
        missing = [i for i, d in enumerate(demos.demos) if d.phase is None]
        if missing:
            raise ValidationError(
                f"--labels demos: demonstrations {missing} have no phase labels; give an .npz of labels instead."
            )
        return [np.asarray(d.phase) for d in demos.demos]
    try:
        with np.load(source) as data:
            keys = sorted(data.files, key=lambda k: (len(k), k))
            arrays = [np.asarray(data[k]) for k in keys]
    except (OSError, ValueError) as exc:
        raise ValidationError(
            f"--labels {source}: cannot read it as an .npz of label arrays ({exc}); save one int array per "
            "demonstration with numpy.savez(path, z0=..., z1=...)."
        ) from None
    if len(arrays) != len(demos.demos):
        raise ValidationError(
            f"--labels {source}: {len(arrays)} label arrays for {len(demos.demos)} demonstrations; give one each."
        )
    for i, (z, d) in enumerate(zip(arrays, demos.demos, strict=True)):
        if z.shape != (d.t.size,) or not np.issubdtype(z.dtype, np.integer):
            raise ValidationError(
                f"--labels {source}: array {keys[i]!r} must hold {d.t.size} integer labels (demonstration {i}), "
                f"got shape {z.shape} and dtype {z.dtype}."
            )
    return arrays
