"""``bayeskino export``: a timed trajectory (or a plan, timed on the way) to a robot-driver file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from bayeskino.cli._app import app
from bayeskino.cli._usage import usage_error
from bayeskino.errors import ArtifactError, BayeskinoError, ValidationError

__all__ = ["export_command", "load_timed"]

_CONVERTIBLE = {".json": "ros-json", ".csv": "csv", ".npy": "npy"}


def load_timed(plan_path: Path, posterior_path: Path | None = None, *, rate_hz: float = 100.0) -> Any:
    """Load a :class:`JointTrajectory` from ``plan_path``, timing a saved Plan/TaskPlan if needed.

    Args:
        plan_path: a bayeskino artifact holding a ``JointTrajectory``, ``Plan`` or ``TaskPlan``,
            or an exported trajectory (``.json``, ``.csv``, ``.npy``, plain ``.npz``).
        posterior_path: artifact with the ``HSMMPosterior`` (or ``{slice: posterior}`` for a task
            plan) whose durations time a plan; required for plans.
        rate_hz: control rate when timing a plan, Hz.

    Returns:
        The timed trajectory.

    Raises:
        ArtifactError: unreadable file, or a container that is not a trajectory or plan.
        ValidationError: a plan without a posterior.
        BayeskinoError: the timing failed.
    """
    from bayeskino.containers import JointTrajectory, Plan, TaskPlan
    from bayeskino.export import load_trajectory, read_npz
    from bayeskino.io import load

    suffix = plan_path.suffix.lower()
    if suffix in _CONVERTIBLE:
        return load_trajectory(plan_path, _CONVERTIBLE[suffix])  # type: ignore[arg-type]
    try:
        obj = load(plan_path)
    except ArtifactError as exc:
        if "not a bayeskino artifact" not in str(exc):
            raise
        return read_npz(plan_path)
    if isinstance(obj, JointTrajectory):
        return obj
    if isinstance(obj, Plan | TaskPlan):
        if posterior_path is None:
            raise ValidationError(
                f"{plan_path} holds a {type(obj).__name__}, which has no timing yet; pass --posterior FILE "
                "(the HSMM posterior artifact whose durations time it), or export a timed JointTrajectory."
            )
        try:
            from bayeskino.kinematics import gen3_spec
            from bayeskino.timing import time_plan
        except ImportError as exc:
            raise BayeskinoError(f"timing a plan needs bayeskino.timing ({exc}); export a JointTrajectory.") from exc
        return time_plan(obj, load(posterior_path), gen3_spec(), rate_hz=rate_hz)
    raise ArtifactError(f"{plan_path} holds a {type(obj).__name__}; expected a JointTrajectory, Plan or TaskPlan.")


@app.command("export")
def export_command(
    plan: Annotated[Path, typer.Option("--plan", help="Saved JointTrajectory (or Plan / TaskPlan) artifact.")],
    out: Annotated[Path, typer.Option("--out", help="File to write.")],
    format: Annotated[str, typer.Option("--format", help="ros-json | csv | npz | npy.")] = "ros-json",
    posterior: Annotated[
        Path | None, typer.Option("--posterior", help="HSMM posterior artifact, to time a plan.")
    ] = None,
    rate_hz: Annotated[float, typer.Option("--rate-hz", help="Control rate when timing a plan, Hz.")] = 100.0,
) -> None:
    """Write a timed trajectory as ROS trajectory_msgs/JointTrajectory JSON, CSV or NumPy."""
    from bayeskino.export import FORMATS, save_trajectory

    if format not in FORMATS:
        raise typer.BadParameter(f"unknown format {format!r}; use one of {', '.join(FORMATS)}.", param_hint="--format")
    if not plan.is_file():
        raise typer.BadParameter(f"{plan}: no such file.", param_hint="--plan")
    try:
        traj = load_timed(plan, posterior, rate_hz=rate_hz)
        written = save_trajectory(traj, out, format)  # type: ignore[arg-type]
    except BayeskinoError as exc:
        raise usage_error(exc, {"rate_hz": "--rate-hz"}) from None
    typer.echo(f"wrote {written}: {traj.t.size} points, {traj.q.shape[1]} joints, {traj.duration:.2f} s ({format})")
