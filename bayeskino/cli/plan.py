"""``bayeskino plan``: plan the bartender task (or some of its slices) in a scene file."""

from __future__ import annotations

from pathlib import Path

import typer

from bayeskino.cli._app import app
from bayeskino.cli._usage import FAILED, usage_error

#: Configuration fields -> the ``bayeskino plan`` options that set them (for error messages).
PLAN_OPTIONS = {
    "max_iterations": "--max-iterations",
    "time_limit_s": "--time-limit",
    "tolerance": "--tolerance",
    "p_min": "--p-min",
    "start_q": "--start-q",
}


def _vector(text: str, n: int | None, what: str) -> list[float]:
    from bayeskino.errors import ValidationError

    try:
        vals = [float(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError as exc:
        raise ValidationError(f"{what}: {text!r} is not a comma-separated list of numbers.") from exc
    if n is not None and len(vals) != n:
        raise ValidationError(f"{what}: expected {n} numbers, got {len(vals)} in {text!r}.")
    return vals


def _by_slice(paths: list[Path], kind: type, what: str) -> dict:
    """Load artifacts (each a container or a tuple/mapping of them) and key them by slice name."""
    from bayeskino.errors import ArtifactError
    from bayeskino.io import load

    out: dict = {}
    for p in paths:
        obj = load(str(p))
        items = obj.values() if isinstance(obj, dict) else obj if isinstance(obj, tuple | list) else (obj,)
        for it in items:
            if not isinstance(it, kind):
                raise ArtifactError(f"{p}: holds a {type(it).__name__}, expected {what} ({kind.__name__}).")
            out[it.slice_name] = it
    return out


@app.command("plan")
def plan_command(
    library: list[Path] = typer.Option(..., "--library", help="PrimitiveLibrary artifact(s), one per slice (repeat)."),
    posterior: list[Path] = typer.Option(..., "--posterior", help="HSMMPosterior artifact(s), one per slice (repeat)."),
    scene: Path = typer.Option(..., "--scene", help="Scene file (.toml or .json) with the obstacles."),
    out: Path = typer.Option(..., "--out", "-o", help="Where to write the TaskPlan artifact (.npz)."),
    seed: int = typer.Option(0, "--seed", help="Planner seed (same seed, same plan)."),
    start_q: str = typer.Option("", "--start-q", help="Start posture, J comma-separated rad (default: rest)."),
    goal: list[str] = typer.Option(
        [], "--goal", help="Override a slice goal: SLICE=x,y,z in m (default: the bartender task geometry)."
    ),
    tolerance: float = typer.Option(0.05, "--tolerance", help="Goal tolerance δ, m."),
    max_iterations: int = typer.Option(2000, "--max-iterations", help="N_max per slice."),
    time_limit: float = typer.Option(30.0, "--time-limit", help="Wall-clock limit per slice, s."),
    informed: bool = typer.Option(False, "--informed", help="Informed node/child selection (beyond the paper)."),
    shortcut: bool = typer.Option(False, "--shortcut", help="Shortcut post-processing (beyond the paper)."),
    p_min: float = typer.Option(-1.0, "--p-min", help="Pruning threshold (negative: default 0.1/(n_m n_e))."),
    timed: bool = typer.Option(True, "--timed/--untimed", help="Also write the timed trajectory (<out>.traj.npz)."),
) -> None:
    """Plan pick → place → reset with Algorithm 1 and write the TaskPlan (and its timed trajectory)."""
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from bayeskino.containers import SLICE_GOALS, SLICE_NAMES, HSMMPosterior, PlannerConfig, PrimitiveLibrary
    from bayeskino.demos.task import bartender_task
    from bayeskino.errors import BayeskinoError, ValidationError
    from bayeskino.io import save
    from bayeskino.kinematics import gen3_spec
    from bayeskino.planning import build_sample_space, plan_task
    from bayeskino.robot import make_validity
    from bayeskino.scenes import load_scene
    from bayeskino.timing import time_plan

    console = Console(stderr=True)
    try:
        libs = _by_slice(library, PrimitiveLibrary, "a primitive library")
        posts = _by_slice(posterior, HSMMPosterior, "an HSMM posterior")
        slices = tuple(s for s in SLICE_NAMES if s in libs) + tuple(s for s in libs if s not in SLICE_NAMES)
        missing = [s for s in slices if s not in posts]
        if missing:
            raise ValidationError(f"no posterior for slice(s) {missing}; pass one --posterior per --library.")
        world = load_scene(scene)
        spec = gen3_spec()
        geometry = bartender_task(spec)
        q0 = np.array(_vector(start_q, spec.num_joints, "--start-q")) if start_q else geometry.rest_q
        goals = {s: geometry.goals[SLICE_GOALS[s]] for s in slices if s in SLICE_GOALS}
        for g in goal:
            name, _, vec = g.partition("=")
            if name not in slices:
                raise ValidationError(f"--goal {g!r}: unknown slice {name!r}; planned slices are {list(slices)}.")
            goals[name] = np.array(_vector(vec, 3, f"--goal {name}"))
        config = PlannerConfig(
            max_iterations=max_iterations,
            time_limit_s=time_limit,
            node_selection="informed" if informed else "uniform",
            postprocess="shortcut" if shortcut else "none",
        )
        spaces = {
            s: build_sample_space(posts[s], libs[s], p_min=None if p_min < 0 else p_min, seed=seed) for s in slices
        }
        is_valid, check_motion, ee_position = make_validity(spec, world, step=config.waypoint_step)
        with console.status(f"planning {' → '.join(slices)}"):
            result = plan_task(
                q0, goals, spaces, libs, is_valid=is_valid, check_motion=check_motion, ee_position=ee_position,
                config=config, seed=seed, tolerance=tolerance, slices=slices, q_min=spec.q_min, q_max=spec.q_max,
            )  # fmt: skip
        save(result, str(out))
        traj = None
        if timed and result.success:
            traj = time_plan(result, posts, spec)
            save(traj, str(out.with_suffix(".traj.npz")))
    except BayeskinoError as exc:
        raise usage_error(exc, PLAN_OPTIONS) from None
    table = Table(title=f"{out}: task {'succeeded' if result.success else 'failed'}")
    for col in ("slice", "status", "primitives", "iterations", "tree", "checks", "time (s)", "goal dist (m)"):
        table.add_column(col, justify="right")
    for p in result.plans:
        table.add_row(p.slice_name, p.status.value, str(p.nodes.size), str(p.num_iterations), str(p.tree.size),
                      str(p.num_state_checks), f"{p.time_s:.2f}", f"{p.goal_distance:.3f}")  # fmt: skip
    Console().print(table)
    if traj is not None:
        Console().print(
            f"timed: {traj.duration:.2f} s at {traj.rate_hz:g} Hz, limits ok: {traj.limits_ok}, "
            f"slowed by {traj.time_scale:.2f}x (worst segment {traj.segment_scale.max():.2f}x)"
        )
    if not result.success:  # the planner ran and found no plan: not a usage error
        raise typer.Exit(code=FAILED)
