"""Where a tree iteration goes: bench_planning's tasks with timers around the loop's parts, µs per iteration.

Plans ``bench_planning.py``'s bartender tasks (the same stages, scenes and seeds) on one path
and one sampler, once to warm up and then ``--repeats`` times timed, and prints per part its
calls, µs per call and µs per tree iteration (the minimum over the repeats). Each microsecond is
counted once, in the innermost timed part (the goal distances inside the informed tilt's first
draw of a node count as goal distances), so the rows add up to the loop's total; "the loop
itself" is Algorithm 1's own code outside every timed part (PMF, ``remaining``, the
``Generator.choice`` of the legacy loop, tree and pool bookkeeping, termination). The timers add
about 0.5 µs per timed call.

Usage: ``python benchmarks/bench_tree_parts.py [--sampler informed] [--path after] [--scenes 20]``.
To time older code, run this file with that code's tree first on ``PYTHONPATH``.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

sys.path.insert(0, str(Path(__file__).resolve().parent))

#: (module, owner attribute or None for a module function, name, row label)
PARTS = [
    ("bayeskino.planning.tree", None, "grow", "the loop itself"),
    ("bayeskino.planning.algorithm1", None, "_in_collision", "motion check of the candidate"),
    ("bayeskino.planning.algorithm1", "GoalTest", "distance", "goal distances (FK)"),
    ("bayeskino.planning.algorithm1", None, "choice_without_replacement", "SELECT_CHILD's draw"),
    ("bayeskino.planning.informed", "Informed", "__call__", "SELECT_CHILD's tilt (per visit)"),
    ("bayeskino.planning.informed", "Informed", "_factors", "tilt factors (a node's first draw)"),
    ("bayeskino.planning.informed", "Informed", "choose", "node choice"),
    ("bayeskino.planning.strategies", "UniformNodes", "choose", "node choice"),
    ("bayeskino.planning.informed", "Informed", "weight", "pool weight of a new node"),
    ("bayeskino.planning.nodes", "Pool", "remove", "pool removal"),
]


def install_timers(own: dict[str, float], calls: dict[str, int]) -> None:
    """Wrap every part of :data:`PARTS` that the code on the path has, innermost-counted."""
    import importlib

    stack: list[float] = []

    def wrap(f, label):
        @functools.wraps(f)
        def timed(*a, **k):
            t0 = time.perf_counter()
            stack.append(0.0)
            try:
                return f(*a, **k)
            finally:
                dt = time.perf_counter() - t0
                own[label] += dt - stack.pop()
                calls[label] += 1
                if stack:
                    stack[-1] += dt

        return timed

    for mod_name, owner_name, name, label in PARTS:
        mod = importlib.import_module(mod_name)
        owner = mod if owner_name is None else getattr(mod, owner_name)
        if hasattr(owner, name):
            setattr(owner, name, wrap(getattr(owner, name), label))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sampler", default="informed", choices=["uniform", "informed"])
    ap.add_argument("--path", default="after", choices=["before", "after"])
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()

    import bench_planning as bp
    from rich.console import Console
    from rich.table import Table

    from bayeskino.containers import PlannerConfig, Scene
    from bayeskino.evaluation.protocol import trial_draws, trial_scene
    from bayeskino.planning import plan_task
    from bayeskino.robot import make_validity
    from bayeskino.scenes import bartender_table

    result = bp.load_stages(True)
    spec, slices, goals, start_q, candidates = bp.task_inputs(result)
    draws = trial_draws(len(candidates), args.scenes, seed=2)
    base = Scene((), bartender_table(), "bartender")
    kernel, legacy = bp.PATHS[args.path]
    if kernel == "compiled":
        bp.warm_up(spec, trial_scene(base, candidates, draws[0][0]))
    cfg = PlannerConfig(node_selection=args.sampler, max_iterations=2000, time_limit_s=30.0, legacy_loop=legacy)
    jobs = []
    for idx, pseed in draws:
        scene = trial_scene(base, candidates, idx)
        jobs.append((make_validity(spec, scene, margin=0.01, step=cfg.waypoint_step, kernel=kernel), pseed))

    own: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)
    install_timers(own, calls)

    def run() -> int:
        its = 0
        for (is_valid, check_motion, ee_position), pseed in jobs:
            tp = plan_task(start_q, goals, result.spaces, result.libraries, is_valid=is_valid,
                           check_motion=check_motion, ee_position=ee_position, config=cfg, seed=pseed,
                           tolerance=0.05, slices=slices, q_min=spec.q_min, q_max=spec.q_max)  # fmt: skip
            its += sum(p.num_iterations for p in tp.plans)
        return its

    run()  # warm-up
    best: dict[str, tuple[float, int]] = {}
    its = 0
    for _ in range(args.repeats):
        own.clear()
        calls.clear()
        its = run()
        total = sum(own.values())
        if "total" not in best or total < best["total"][0]:
            best = {k: (v, calls[k]) for k, v in own.items()} | {"total": (total, its)}

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    table = Table(
        title=f"bench_tree_parts: {args.sampler} sampler, {args.path} path, {args.scenes} scenes, {its:,} iterations "
        f"(1-min load average at the end: {load:.1f})"
    )
    for col in ("part", "calls", "µs / call", "µs / iteration"):
        table.add_column(col, justify="right")
    for label, (sec, n) in sorted(best.items(), key=lambda kv: -kv[1][0]):
        if label != "total":
            table.add_row(label, f"{n:,}", f"{1e6 * sec / max(n, 1):.1f}", f"{1e6 * sec / its:.1f}")
    table.add_row("all", "", "", f"{1e6 * best['total'][0] / its:.1f}")
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
