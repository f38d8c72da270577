"""Planning benchmark: the bartender task in the evaluation scenes (two random obstacles each).

Prints, per slice and per task: median and 90th percentile planning time, iterations, tree
size, and validity checks per second; for Algorithm 1 (uniform) and the informed sampler.

Usage: ``python benchmarks/bench_planning.py [--scenes 20] [--seeds 1] [--quick]``. Stage
outputs (demos, posteriors, libraries, spaces) come from ``bayeskino.pipeline.run`` and are
cached in ``runs/bench`` (git-ignored) (the first run fits the HSMMs and trains the CNMPs).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

CACHE = Path(__file__).resolve().parents[1] / "runs"  # git-ignored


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()

    from rich.console import Console
    from rich.progress import track
    from rich.table import Table

    from bayeskino.containers import PlannerConfig, Scene
    from bayeskino.evaluation.protocol import trial_draws, trial_scene
    from bayeskino.planning import plan_task
    from bayeskino.robot import make_validity
    from bayeskino.scenes import bartender_table

    result = load_stages(args.quick)
    spec, slices, goals, start_q, candidates = task_inputs(result)
    draws = trial_draws(len(candidates), args.scenes, seed=2)
    base = Scene((), bartender_table(), "bartender")
    table = Table(title=f"bench_planning: bartender task, {args.scenes} scenes x {args.seeds} seeds, 2 obstacles each")
    for col in ("sampler", "slice", "success", "time median (s)", "time p90 (s)", "iterations (median)",
                "tree size (median)", "checks / s"):  # fmt: skip
        table.add_column(col, justify="right")
    for sampler in ("uniform", "informed"):
        cfg = PlannerConfig(node_selection=sampler, max_iterations=2000, time_limit_s=30.0)
        rows: dict[str, list[tuple[bool, float, int, int, int]]] = {s: [] for s in (*slices, "task")}
        jobs = [(i, k) for i in range(args.scenes) for k in range(args.seeds)]
        for i, k in track(jobs, description=f"{sampler}"):
            idx, pseed = draws[i]
            scene = trial_scene(base, candidates, idx)
            is_valid, check_motion, ee_position = make_validity(spec, scene, margin=0.01, step=cfg.waypoint_step)
            t0 = time.perf_counter()
            tp = plan_task(start_q, goals, result.spaces, result.libraries, is_valid=is_valid,
                           check_motion=check_motion, ee_position=ee_position, config=cfg, seed=pseed + k,
                           tolerance=0.05, slices=slices, q_min=spec.q_min, q_max=spec.q_max)  # fmt: skip
            wall = time.perf_counter() - t0
            for p in tp.plans:
                rows[p.slice_name].append((p.success, p.time_s, p.num_iterations, p.tree.size, p.num_state_checks))
            its = sum(p.num_iterations for p in tp.plans)
            size = sum(p.tree.size for p in tp.plans)
            checks = sum(p.num_state_checks for p in tp.plans)
            rows["task"].append((tp.success, wall, its, size, checks))
        for name, r in rows.items():
            if not r:
                continue
            a = np.array(r, float)
            table.add_row(sampler, name, f"{a[:, 0].mean():.0%} of {len(a)}", f"{np.median(a[:, 1]):.3f}",
                          f"{np.percentile(a[:, 1], 90):.3f}", f"{np.median(a[:, 2]):.0f}", f"{np.median(a[:, 3]):.0f}",
                          f"{a[:, 4].sum() / max(a[:, 1].sum(), 1e-9):,.0f}")  # fmt: skip
    Console().print(table)


if __name__ == "__main__":
    main()
