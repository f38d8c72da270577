"""``bayeskino demos``: write the synthetic bartender demonstrations, or convert recordings."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from bayeskino.cli._app import app
from bayeskino.cli._usage import usage_error

#: Library argument names -> the ``bayeskino demos`` options that set them (for error messages).
DEMOS_OPTIONS = {"rate_hz": "--rate-hz", "angle_unit": "--angle-unit", "capture_radius": "--capture-radius"}


@app.command("demos")
def demos_command(
    out: Path = typer.Option(..., "--out", "-o", help="Artifact to write (.npz), read back with DemoSet.load."),
    n: int = typer.Option(5, "--n", "-n", help="Number of synthetic demonstrations."),
    seed: int = typer.Option(0, "--seed", help="Random seed of the synthetic demonstrations."),
    rate_hz: float = typer.Option(50.0, "--rate-hz", help="Sampling rate, Hz (recordings: resampled to it)."),
    recordings: list[Path] = typer.Option(
        [], "--from", help="Convert these CSV/NPZ recordings instead of generating (repeat the option)."
    ),
    angle_unit: str = typer.Option("rad", "--angle-unit", help="Unit of recorded angles: rad or deg."),
    from_bvh: list[Path] = typer.Option(
        [], "--from-bvh", help="Retarget the arm of these BVH motion-capture files to the Gen3 (repeatable)."
    ),
    arm: str = typer.Option("right", "--arm", help="Arm to retarget from BVH files: right or left."),
    bottle: str | None = typer.Option(
        None, "--bottle", help="Cut into pick/place/reset at this bottle point X,Y,Z (m, robot base frame)."
    ),
    tray: str | None = typer.Option(None, "--tray", help="... and this tray point X,Y,Z (m, robot base frame)."),
    slice_by_goals: bool = typer.Option(
        False, "--slice-by-goals", help="Cut at the nominal bartender bottle and tray points (or --bottle/--tray)."
    ),
    capture_radius: float = typer.Option(0.08, "--capture-radius", help="Goal capture radius for slicing, m."),
) -> None:
    """Write bartender demonstrations (synthetic by default) as a DemoSet artifact."""
    from rich.console import Console
    from rich.progress import track
    from rich.table import Table

    from bayeskino.demos import load_demos, make_bartender_demos, save_demos
    from bayeskino.errors import BayeskinoError

    console = Console(stderr=True)
    try:
        if from_bvh:
            from bayeskino.demos.retarget import demos_from_bvh

            if arm not in ("right", "left"):
                raise typer.BadParameter(f"--arm must be 'right' or 'left', got {arm!r}.")
            demos, results = demos_from_bvh(from_bvh, seed=seed, side=arm, rate_hz=rate_hz)  # type: ignore[arg-type]
            for path, res in zip(from_bvh, results, strict=True):
                worst = float(res.residuals[:, :3].max())
                console.print(
                    f"{path}: {res.q.shape[0]} frames retargeted, worst key-point residual {worst * 1000:.1f} mm"
                )
        elif recordings:
            files = list(track(recordings, description="reading", console=console, transient=True))
            demos = load_demos(files, rate_hz=rate_hz, angle_unit=angle_unit)
        else:
            with console.status(f"generating {n} demonstrations"):
                demos = make_bartender_demos(n, seed=seed, rate_hz=rate_hz)
        if slice_by_goals or bottle is not None or tray is not None:
            demos = _slice(demos, bottle, tray, capture_radius, console, nominal=slice_by_goals)
        save_demos(demos, out)
    except BayeskinoError as exc:
        raise usage_error(exc, DEMOS_OPTIONS) from None
    table = Table(title=f"{out} ({len(demos)} demonstrations, {demos.rate_hz:g} Hz)")
    for col in ("demo", "samples", "duration (s)", *demos.slices, "shake (Hz)"):
        table.add_column(col, justify="right")
    shake = demos.ground_truth.get("shake_hz")
    for i, d in enumerate(demos.demos):
        spans = [f"{d.t[b - 1] - d.t[a]:.1f} s" for a, b in (rr[i] for rr in demos.slices.values())]
        table.add_row(
            d.demo_id, str(d.num_samples), f"{d.t[-1]:.1f}", *spans, "-" if shake is None else f"{shake[i]:.2f}"
        )
    Console().print(table)


def _slice(demos: Any, bottle: str | None, tray: str | None, radius: float, console: Any, *, nominal: bool) -> Any:
    """Cut ``demos`` at the bottle and tray points (with ``nominal``, the task's where not given)."""
    import numpy as np

    from bayeskino.demos import bartender_task
    from bayeskino.demos.slicing import slice_by_goals

    points = {}
    for name, text in (("bottle", bottle), ("tray", tray)):
        if text is None:
            continue
        try:
            xyz = [float(x) for x in text.split(",")]
        except ValueError:
            xyz = []
        if len(xyz) != 3:
            raise typer.BadParameter(f"--{name} needs X,Y,Z (three numbers in m), got {text!r}.")
        points[name] = np.array(xyz)
    for name in ("bottle", "tray"):
        if name not in points and not nominal:
            raise typer.BadParameter(f"give --{name} too, or --slice-by-goals for the nominal {name} point.")
        points.setdefault(name, bartender_task().goals[name])
    sliced = slice_by_goals(demos, points, capture_radius=radius)
    for n, d in enumerate(sliced.demos):
        off = ", ".join(f"{g} {1000 * np.linalg.norm(sliced.goals[g][n] - points[g]):.0f} mm" for g in points)
        t1, t2 = d.t[sliced.slices["pick"][n][1]], d.t[sliced.slices["place"][n][1]]
        console.print(f"{d.demo_id}: cut at {t1:.2f} s, {t2:.2f} s ({off} off the points)")
    return sliced
