"""The paper's figures computed from stage outputs (used by ``bayeskino run`` and ``paper_figures/``).

Each ``figure_*`` function takes containers, does the computation a figure needs (forward
kinematics, re-planning a trial with its own seed) and calls the matplotlib code of
:mod:`bayeskino.viz`. The scripts in ``paper_figures/`` are thin wrappers around them.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bayeskino.containers.demos import DemoSet
from bayeskino.containers.evaluation import TrialResults

__all__ = ["figure_demos", "figure_plans", "figure_success", "plans_caption", "write_run_figures"]


def _save(fig: Any, out_dir: Path, stem: str, *, dpi: int, pdf: bool) -> list[Path]:
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png"]
    fig.savefig(paths[0], dpi=dpi, bbox_inches="tight")
    if pdf:
        paths.append(out_dir / f"{stem}.pdf")
        fig.savefig(paths[1], bbox_inches="tight")
    plt.close(fig)
    return paths


def figure_demos(demos: DemoSet, out_dir: str | os.PathLike[str], *, dpi: int = 150, pdf: bool = False) -> list[Path]:
    """Demonstrations: joint angles coloured by phase, tool paths in 3-D (Fig. 3 style)."""
    from bayeskino.kinematics import ee_pose, fk, gen3_spec
    from bayeskino.viz.demos import plot_demos_figure

    spec = gen3_spec()
    paths = [ee_pose(spec, d.q)[:, :3, 3] for d in demos.demos]
    arms = []
    d0 = demos.demos[0]
    if d0.phase is not None and "grasp" in demos.phase_names:
        picks = [0, int(np.flatnonzero(d0.phase == demos.phase_names.index("grasp"))[-1])]
        arms = list(fk(spec, d0.q[picks])[:, : spec.num_joints + 3, :3, 3])
    fig = plot_demos_figure(demos, paths, arms=arms)
    return _save(fig, Path(out_dir), "fig_demos", dpi=dpi, pdf=pdf)


def figure_plans(
    demos: DemoSet,
    spaces: Mapping[str, Any],
    libraries: Mapping[str, Any],
    trials: TrialResults,
    planner: Any,
    out_dir: str | os.PathLike[str],
    *,
    method: str = "bayeskino",
    num_panels: int = 4,
    dpi: int = 150,
    pdf: bool = False,
    posteriors: Mapping[str, Any] | None = None,
    trajectory_out: str | os.PathLike[str] | None = None,
    shake_route: str = "strongest_then_any",
) -> list[Path]:
    """Fig. 6: the first successful trials, re-planned with their own seeds, beside the demonstrations.

    The figure's title names the method that drew the paths; its caption says which trials were
    drawn and which failed trials before them were skipped (when no trial succeeded, the first
    ones are drawn and marked failed).

    Args:
        demos: the demonstrations (green paths).
        spaces, libraries: per slice, as the pipeline built them; with ``posteriors`` the
            placing slice gets the trials' shake requirement (``shake_route``, see
            :func:`bayeskino.evaluation.run.shake_requirements`), so the re-plan is the trial's.
        trials: the evaluation (scenes, seeds, which trials succeeded).
        planner: the base :class:`~bayeskino.containers.PlannerConfig` of the run.
        out_dir: output folder.
        method: the method whose plans are drawn (blue paths).
        num_panels: scenes drawn (the paper: 4).
        dpi, pdf: output resolution; also write a PDF.
        shake_route: the evaluation's ``EvaluationConfig.shake_route``.
        posteriors: per slice (needed to re-plan as the trials did); with ``trajectory_out``,
            the plan of panel (b) (or (a)) is timed and saved there (a JointTrajectory artifact)
            with its six Fig. 7 snapshot times in ``<stem>_times.npy``: initial posture, during
            picking, three during shaking, during placing.
    """
    from bayeskino.demos.task import bartender_task
    from bayeskino.evaluation.protocol import trial_scene
    from bayeskino.evaluation.run import default_methods, shake_requirements
    from bayeskino.evaluation.scene_trials import task_setup
    from bayeskino.evaluation.trial import solve_with_fallback, task_solver
    from bayeskino.kinematics import ee_pose
    from bayeskino.viz.plans import PlanPanel, plot_plan_grid

    slices = tuple(spaces)
    task = task_setup(demos, slices)
    spec, goals, start_q = task.spec, dict(task.goals), task.start_q
    geometry = bartender_task(spec)
    named = {k: np.mean(np.asarray(v), axis=0) for k, v in demos.goals.items()} or dict(geometry.goals)
    crosses = np.stack([named["bottle"], geometry.shake, named["tray"], named["rest"]])
    demo_paths = [ee_pose(spec, d.q)[:, :3, 3] for d in demos.demos]
    spec_m = next(m for m in default_methods(planner) if m.name == method)
    tol = float(trials.config.get("tolerance", 0.05))
    margin = float(trials.config.get("margin", 0.01))
    check_step = float(trials.config.get("check_step", spec_m.planner.waypoint_step))
    fallback, shake_states = None, ()
    if posteriors is not None and "place" in posteriors:
        spaces, fallback, shake_states, _ = shake_requirements(demos, posteriors, spaces, shake_route)
    rows = trials.of(method)
    if trials.in_scenes:  # one panel per scene: its first success, else its first trial
        by_scene = [[r for r in rows if r.scene == j] for j in range(len(trials.scenes))]
        chosen = [next((r for r in rs if r.success), rs[0]) for rs in by_scene if rs][:num_panels]
    else:
        chosen = [r for r in rows if r.success][:num_panels] or list(rows[:num_panels])
    panels = []
    plans = []
    for k, r in enumerate(chosen):
        if r.scene >= 0:
            scene = trials.scenes[r.scene]
            label = f"scene {scene.name!r}, trial {r.trial}"
        else:
            scene = trial_scene(task.base_scene, trials.candidate_obstacles, r.obstacles)
            label = f"trial {r.trial}"
        spheres, meshes = _panel_obstacles(scene)
        solve, ee_position = task_solver(
            spec_m, spec, scene, start_q=start_q, goals=goals, libraries=libraries, tolerance=tol,
            margin=margin, check_step=check_step, slices=slices, seed=r.seed,
        )  # fmt: skip
        tp = solve_with_fallback(solve, spaces, fallback if spec_m.planner.require_visits else None)
        plans.append(tp)
        panels.append(
            PlanPanel(
                [ee_position(p.q) for p in tp.plans],
                demo_paths,
                spheres=spheres,
                meshes=meshes,
                goals=crosses,
                title=f"({'abcdefgh'[k]}) {label}" + ("" if tp.success else " (failed)"),
                plan_label=f"generated ({method})",
            )
        )
    title = f"Tool paths planned by the {method!r} method (blue), demonstrations (green), obstacles (red)"
    if trials.in_scenes:
        caption = (
            f"Panels: one trial per scene (its first success, else its first trial), re-planned with its seed; "
            f"{sum(not r.success for r in rows)} of {len(rows)} {method!r} trials failed in all."
        )
    else:
        caption = plans_caption(rows, [r.trial for r in chosen], method)
    fig = plot_plan_grid(panels, title=title, caption=caption)
    written = _save(fig, Path(out_dir), "fig6_plans", dpi=dpi, pdf=pdf)
    good = [tp for tp in plans if tp.success]
    if trajectory_out is not None and posteriors is not None and good:
        _save_fig7_trajectory(good[1] if len(good) > 1 else good[0], posteriors, shake_states, Path(trajectory_out))
    return written


def _panel_obstacles(scene: Any) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """A scene's obstacles (not the table) for Fig. 6: (S, 4) spheres, and boxes and meshes as world triangles."""
    from itertools import product

    spheres, meshes = [], []
    # a box's 8 corners (bit i of the index: the sign along axis i) and its 12 triangles
    corners = np.array(list(product((-0.5, 0.5), repeat=3)))[:, ::-1]
    box_faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                          [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])  # fmt: skip
    for o in scene.obstacles:
        rot, pos = np.asarray(o.pose)[:3, :3], np.asarray(o.pose)[:3, 3]
        if o.kind == "sphere":
            spheres.append([*pos, float(o.size[0])])
        elif o.kind == "box":
            meshes.append(((corners * np.asarray(o.size)) @ rot.T + pos, box_faces))
        else:
            meshes.append((o.world_vertices, np.asarray(o.faces, np.int64)))
    return np.array(spheres, float).reshape(-1, 4), meshes


def plans_caption(rows: Sequence[Any], drawn: Sequence[int], method: str) -> str:
    """Fig. 6's caption: which trials the panels show and which failed trials were skipped.

    Args:
        rows: the method's :class:`~bayeskino.containers.TrialResult` rows, in trial order.
        drawn: the trial indices drawn, in panel order.
        method: the method's name.

    Returns:
        e.g. ``"Panels: trials 0, 1, 3, 4 of 100 (the first successful ones), re-planned with each
        trial's seed. Skipped: failed trial 2; 3 of 100 'bayeskino' trials failed in all."``
    """
    failed = [r.trial for r in rows if not r.success]
    shown = ", ".join(str(t) for t in drawn)
    if not drawn:
        return f"No {method!r} trial to draw."
    last = max(drawn)
    all_failed = all(t in failed for t in drawn)
    which = "the first ones; no trial succeeded" if all_failed else "the first successful ones"
    plural = "s" if len(drawn) > 1 else ""
    text = f"Panels: trial{plural} {shown} of {len(rows)} ({which}), re-planned with each trial's seed."
    skipped = [t for t in failed if t < last and t not in drawn]
    if skipped:
        listed = ", ".join(str(t) for t in skipped[:12]) + (", ..." if len(skipped) > 12 else "")
        text += f" Skipped: failed trial{'s' if len(skipped) > 1 else ''} {listed}."
    text += f" {len(failed)} of {len(rows)} {method!r} trials failed in all."
    return text


def _save_fig7_trajectory(task: Any, posteriors: Mapping[str, Any], shake_states: Sequence[int], path: Path) -> None:
    """Time a successful task plan and save it with its six Fig. 7 snapshot times.

    ``shake_states`` are the placing slice's shaking states (from ``shake_requirements``); the
    three shaking snapshots fall in the plan's first segment of one of them.
    """
    from bayeskino.io import save
    from bayeskino.kinematics import gen3_spec
    from bayeskino.timing import time_plan

    spec = gen3_spec()
    traj = time_plan(task, dict(posteriors), spec)
    counts = [p.nodes.size for p in task.plans]
    names = [p.slice_name for p in task.plans]
    starts = np.concatenate([[0], np.cumsum(counts)])
    seg_t = traj.segment_times

    def slice_window(name: str) -> tuple[float, float]:
        i = names.index(name)
        return float(seg_t[starts[i]]), float(seg_t[starts[i + 1]])

    pick = slice_window("pick") if "pick" in names else (0.0, traj.duration)
    place_a, place_b = slice_window("place") if "place" in names else (pick[1], traj.duration)
    shake = (place_a, place_b)
    if "place" in names and len(shake_states):
        i = names.index("place")
        local = np.flatnonzero(np.isin(task.plans[i].states, shake_states))
        if local.size:
            g = starts[i] + int(local[0])
            shake = (float(seg_t[g]), float(seg_t[g + 1]))
    # three shaking snapshots at the extremes of the most oscillating joint
    sel = (traj.t >= shake[0]) & (traj.t <= shake[1])
    idx = np.flatnonzero(sel)
    qs = traj.q[idx] - traj.q[idx].mean(axis=0)
    j = int(np.argmax(qs.std(axis=0)))
    thirds = np.array_split(np.arange(idx.size), 3)
    picks = [thirds[0][np.argmax(qs[thirds[0], j])], thirds[1][np.argmin(qs[thirds[1], j])],
             thirds[2][np.argmax(qs[thirds[2], j])]]  # fmt: skip
    times = np.array(
        [0.0, 0.5 * (pick[0] + pick[1]), *(traj.t[idx[p]] for p in picks), place_b - 0.25 * (place_b - place_a)]
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    save(traj, path)
    np.save(path.with_name(f"{path.stem}_times.npy"), times)


def figure_success(trials: TrialResults, out_dir: str | os.PathLike[str], *, dpi: int = 150) -> list[Path]:
    """The success rates as a bar chart (``fig_success_rate.png``): per method, with its 95 % Wilson interval."""
    from bayeskino.viz.success import plot_success_rates

    rates = [trials.success_rate(m) for m in trials.methods]
    setting = "two random obstacles each"
    if trials.in_scenes:
        setting = f"{len(trials.scenes)} given scenes × {trials.config.get('seeds_per_scene', '?')} seeds"
    fig = plot_success_rates(
        trials.methods, [v[0] for v in rates], [(v[1], v[2]) for v in rates], num_trials=trials.num_trials,
        reference=None if trials.in_scenes else 0.91, setting=setting,
    )  # fmt: skip
    return _save(fig, Path(out_dir), "fig_success_rate", dpi=dpi, pdf=False)


def write_run_figures(result: Any, out_dir: str | os.PathLike[str], *, seed: int) -> list[Path]:
    """Every figure of a pipeline run (``bayeskino run`` writes them into ``<run>/figures``)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    out = Path(out_dir)
    paths = figure_demos(result.demos, out)
    if result.trials is not None:
        planner = result.config.planner
        paths += figure_success(result.trials, out)
        paths += figure_plans(
            result.demos, result.spaces, result.libraries, result.trials, planner, out,
            posteriors=result.posteriors, shake_route=result.config.evaluation.shake_route,
        )  # fmt: skip
    return paths
