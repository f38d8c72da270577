"""Planning benchmark: the bartender task in the evaluation scenes (two random obstacles each), before and after.

Runs every task twice, on the same scenes with the same seeds: "before", the numpy validity
kernels (``make_validity(kernel="numpy")``) and Algorithm 1's loop as it was before issue 21
(``PlannerConfig(legacy_loop=True)``); "after", the compiled kernels (numba,
``kernel="compiled"``) and the loop with cached check points. The two runs of a task alternate
(before first on even scenes, after first on odd ones) so that a change of the machine's load
hits both. Prints per sampler (Algorithm 1's uniform node choice and the informed one) and path:
success, median and 90th percentile planning time per task, iterations, tree iterations per
second, validity checks per second (configurations submitted to ``check_motion`` /
``is_valid``; the compiled ``check_motion`` stops at the first invalid one), the speed-up, and
how many tasks got the same plans on both paths (same slices, same joint paths, same
iterations). A second table splits the "after" runs by slice.

Usage: ``python benchmarks/bench_planning.py [--scenes 20] [--seeds 1] [--quick] [--paths before after]``.
Stage outputs (demos, posteriors, libraries, spaces) come from ``bayeskino.pipeline.run`` and are
cached in ``runs/bench`` (git-ignored) (the first run fits the HSMMs and trains the CNMPs).
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

CACHE = Path(__file__).resolve().parents[1] / "runs"  # git-ignored

#: path name -> (validity kernel, PlannerConfig.legacy_loop)
PATHS = {"before": ("numpy", True), "after": ("compiled", False)}


def load_stages(quick: bool, seed: int = 0):
    from bayeskino.pipeline import PipelineConfig, run

    config = PipelineConfig.quick("bench") if quick else PipelineConfig(name="bench")
    return run(None, config, seed=seed, out_dir=CACHE / config.name, evaluate=False, progress=True)


def task_inputs(result):
    """Start posture, slice goals (the run's ``PipelineResult.task``) and the evaluation scenes' candidate obstacles."""
    from bayeskino.evaluation.protocol import ObstacleProtocol, make_candidate_obstacles

    task = result.task
    slices = tuple(result.spaces)
    candidates = make_candidate_obstacles(result.demos, task.spec, ObstacleProtocol(), seed=1)
    return task.spec, slices, {s: task.goals[s] for s in slices}, task.start_q, candidates


@dataclass
class Runs:
    """One (sampler, path)'s results: per task (success, wall s, iterations, checks), per slice rows, the plans."""

    tasks: list[tuple[bool, float, int, int]] = field(default_factory=list)
    slices: dict[str, list[tuple[bool, float, int, int, int]]] = field(default_factory=dict)
    plans: list = field(default_factory=list)


def same_plans(a, b) -> bool:
    """Whether two TaskPlans hold the same slices, joint paths and iteration counts."""
    return len(a.plans) == len(b.plans) and all(
        p.success == q.success and p.num_iterations == q.num_iterations and np.array_equal(p.q, q.q)
        for p, q in zip(a.plans, b.plans, strict=True)
    )


def warm_up(spec, scene) -> float:
    """Load (or compile, in a fresh environment) the compiled kernels; returns the seconds it took."""
    from bayeskino.robot import make_validity

    t0 = time.perf_counter()
    is_valid, check_motion, ee_position = make_validity(spec, scene, margin=0.01, kernel="compiled")
    q = np.zeros((2, spec.num_joints))
    is_valid(q), check_motion(q), ee_position(q), ee_position.task_points(q), is_valid.clearance(q)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--paths", nargs="+", default=list(PATHS), choices=list(PATHS))
    args = ap.parse_args()

    from rich.console import Console
    from rich.progress import track
    from rich.table import Table

    from bayeskino.containers import PlannerConfig, Scene
    from bayeskino.evaluation.protocol import trial_draws, trial_scene
    from bayeskino.planning import plan_task
    from bayeskino.robot import make_validity
    from bayeskino.robot._jit import HAVE_NUMBA
    from bayeskino.scenes import bartender_table

    console = Console(width=200)
    result = load_stages(args.quick)
    spec, slices, goals, start_q, candidates = task_inputs(result)
    draws = trial_draws(len(candidates), args.scenes, seed=2)
    base = Scene((), bartender_table(), "bartender")
    if "after" in args.paths:
        if not HAVE_NUMBA:
            console.print("[red]numba is not installed: the 'after' path runs the numpy kernels.[/red]")
        console.print(f"compiled kernels loaded in {warm_up(spec, trial_scene(base, candidates, draws[0][0])):.1f} s")
    runs: dict[tuple[str, str], Runs] = {}
    for sampler in ("uniform", "informed"):
        jobs = [(i, k) for i in range(args.scenes) for k in range(args.seeds)]
        for i, k in track(jobs, description=sampler):
            idx, pseed = draws[i]
            scene = trial_scene(base, candidates, idx)
            order = args.paths if i % 2 == 0 else args.paths[::-1]
            for path in order:
                kernel, legacy = PATHS[path]
                cfg = PlannerConfig(node_selection=sampler, max_iterations=2000, time_limit_s=30.0, legacy_loop=legacy)
                is_valid, check_motion, ee_position = make_validity(
                    spec, scene, margin=0.01, step=cfg.waypoint_step, kernel=kernel
                )
                t0 = time.perf_counter()
                tp = plan_task(start_q, goals, result.spaces, result.libraries, is_valid=is_valid,
                               check_motion=check_motion, ee_position=ee_position, config=cfg, seed=pseed + k,
                               tolerance=0.05, slices=slices, q_min=spec.q_min, q_max=spec.q_max)  # fmt: skip
                wall = time.perf_counter() - t0
                r = runs.setdefault((sampler, path), Runs())
                for p in tp.plans:
                    r.slices.setdefault(p.slice_name, []).append(
                        (p.success, p.time_s, p.num_iterations, p.tree.size, p.num_state_checks)
                    )
                its = sum(p.num_iterations for p in tp.plans)
                checks = sum(p.num_state_checks for p in tp.plans)
                r.tasks.append((tp.success, wall, its, checks))
                r.plans.append(tp)

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    summary = Table(
        title=f"bench_planning: bartender task, {args.scenes} scenes x {args.seeds} seeds, 2 obstacles each "
        f"(1-min load average at the end: {load:.1f})"
    )
    for col in ("sampler", "path", "tasks solved", "time median (s)", "time p90 (s)", "iterations", "iterations / s",
                "checks / s", "speed-up (it/s)", "same plans"):  # fmt: skip
        summary.add_column(col, justify="right")
    for sampler in ("uniform", "informed"):
        rate = {}
        for path in args.paths:
            a = np.array(runs[(sampler, path)].tasks, float)
            total = a[:, 1].sum()
            rate[path] = a[:, 2].sum() / max(total, 1e-9)
            speed = f"{rate[path] / rate['before']:.1f}x" if "before" in rate and path != "before" else ""
            same = ""
            if path != "before" and "before" in args.paths:
                pairs = zip(runs[(sampler, "before")].plans, runs[(sampler, path)].plans, strict=True)
                same = f"{sum(same_plans(x, y) for x, y in pairs)} of {len(a)}"
            summary.add_row(sampler, path, f"{a[:, 0].sum():.0f} of {len(a)}", f"{np.median(a[:, 1]):.3f}",
                            f"{np.percentile(a[:, 1], 90):.3f}", f"{a[:, 2].sum():,.0f}", f"{rate[path]:,.0f}",
                            f"{a[:, 3].sum() / max(total, 1e-9):,.0f}", speed, same)  # fmt: skip
    console.print(summary)

    last = args.paths[-1]
    table = Table(title=f"bench_planning per slice ({last} path)")
    for col in ("sampler", "slice", "success", "time median (s)", "time p90 (s)", "iterations (median)",
                "tree size (median)", "iterations / s", "checks / s"):  # fmt: skip
        table.add_column(col, justify="right")
    for sampler in ("uniform", "informed"):
        for name, r in runs[(sampler, last)].slices.items():
            a = np.array(r, float)
            total = max(a[:, 1].sum(), 1e-9)
            table.add_row(sampler, name, f"{a[:, 0].mean():.0%} of {len(a)}", f"{np.median(a[:, 1]):.3f}",
                          f"{np.percentile(a[:, 1], 90):.3f}", f"{np.median(a[:, 2]):.0f}", f"{np.median(a[:, 3]):.0f}",
                          f"{a[:, 2].sum() / total:,.0f}", f"{a[:, 4].sum() / total:,.0f}")  # fmt: skip
    console.print(table)


if __name__ == "__main__":
    main()
