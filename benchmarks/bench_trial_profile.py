"""Where a trial's time goes: the evaluation's ``bayeskino`` method, its time split by what it does.

Runs the trials of ``bayeskino run --seed SEED`` (the same demonstrations, HSMM fits, libraries,
candidate obstacles and trial draws; the stages are cached in ``runs/profile<SEED>``, git-ignored)
with timers around the planner's parts and prints one table: seconds and share of the trials'
wall time per part, and how often each ran. Each second is counted once, in the innermost timed
part (a validity check inside a collision repair counts as a validity check, not as repair), so
the shares add up to 100 %; "tree bookkeeping and the rest" is the time outside every timed part
(Algorithm 1's loop, node pools, SELECT_CHILD's PMF, stitching, the task driver).

Usage::

    python benchmarks/bench_trial_profile.py                 # seed 0, all 100 trials, one process
    python benchmarks/bench_trial_profile.py --seed 3 --trials 40

Measured 2026-12-24 (2 cores, idle machine): see the table in docs/performance.md.
"""

from __future__ import annotations

import argparse
import functools
import os
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")

CACHE = Path(__file__).resolve().parents[1] / "runs"  # git-ignored

#: part -> [exclusive seconds, calls]
TOTALS: dict[str, list[float]] = defaultdict(lambda: [0.0, 0])
_STACK: list[list[float]] = []  # per open part: [start, seconds spent in timed parts inside it]


def timed(part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` with its exclusive wall time (its own, less the timed parts it calls) added to ``part``."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        _STACK.append([time.perf_counter(), 0.0])
        try:
            return fn(*args, **kwargs)
        finally:
            start, inner = _STACK.pop()
            spent = time.perf_counter() - start
            TOTALS[part][0] += spent - inner
            TOTALS[part][1] += 1
            if _STACK:
                _STACK[-1][1] += spent

    for name in ("clearance", "checker", "task_points"):  # the attributes make_validity attaches
        if hasattr(fn, name):
            attr = getattr(fn, name)
            setattr(wrapper, name, timed(f"{part}: {name}", attr) if name != "checker" else attr)
    return wrapper


def instrument() -> None:
    """Wrap the planner's parts (class methods and the module functions the trial looks up at call time)."""
    import bayeskino.evaluation.trial as trial
    import bayeskino.robot as robot
    import bayeskino.timing as timing
    from bayeskino.planning.algorithm1 import GoalTest
    from bayeskino.planning.extend import CollisionRepair, Deformation
    from bayeskino.planning.informed import Informed
    from bayeskino.planning.shortcut import Shortcut

    make_validity = robot.make_validity

    def make_timed_validity(*args: Any, **kwargs: Any) -> Any:
        is_valid, check_motion, ee_position = make_validity(*args, **kwargs)
        return (
            timed("validity checks (collision + limits)", is_valid),
            timed("motion checks (densify, then validity)", check_motion),
            timed("end-effector FK", ee_position),
        )

    robot.make_validity = make_timed_validity
    Deformation.candidates = timed("candidates: variants + endpoint deformation", Deformation.candidates)
    CollisionRepair.__call__ = timed("collision repair (bump, null space)", CollisionRepair.__call__)
    Shortcut.__call__ = timed("shortcut post-processing", Shortcut.__call__)
    GoalTest.distance = timed("goal distances", GoalTest.distance)
    Informed.choose = timed("informed node choice", Informed.choose)
    Informed.__call__ = timed("informed child tilt", Informed.__call__)
    timing.time_plan = timed("timing (posterior durations, limits)", timing.time_plan)
    trial._first_collision_slice = timed("dense re-check of the plan (evaluation)", trial._first_collision_slice)
    trial.dtw_to_nearest = timed("DTW to the demonstrations (evaluation)", trial.dtw_to_nearest)
    trial._shake_metrics = timed("shake metrics (evaluation)", trial._shake_metrics)


def context(seed: int, methods: str = "bayeskino"):
    """The evaluation context and trial draws of ``bayeskino run --seed seed --methods methods``."""
    from bayeskino import pipeline
    from bayeskino.cli.run import run_config
    from bayeskino.evaluation.protocol import trial_draws

    config = run_config(name=f"profile{seed}", methods=methods, figures=False)
    result = pipeline.run(None, config, seed=seed, out_dir=CACHE / config.name, evaluate=False, progress=True)
    ctx, trials_seed = pipeline.evaluation_context(
        result.demos, result.posteriors, result.libraries, result.spaces, config, seed=seed
    )
    return ctx, trial_draws(len(ctx.candidates), config.evaluation.num_trials, seed=trials_seed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0, help="the run's seed (bayeskino run --seed)")
    ap.add_argument("--trials", type=int, default=100, help="the first N trials of the run")
    args = ap.parse_args()

    from rich.console import Console
    from rich.progress import track
    from rich.table import Table

    from bayeskino.evaluation.trial import run_trial

    ctx, draws = context(args.seed)
    instrument()
    results = []
    t0 = time.perf_counter()
    for i in track(range(min(args.trials, len(draws))), description="trials"):
        idx, s = draws[i]
        results += run_trial(ctx, (i, idx, s))
    wall = time.perf_counter() - t0
    timed_s = sum(v[0] for v in TOTALS.values())
    rows = [*sorted(TOTALS.items(), key=lambda kv: -kv[1][0]), ("tree bookkeeping and the rest", [wall - timed_s, 0])]
    ok = sum(r.success for r in results)
    table = Table(title=f"seed {args.seed}: {len(results)} trials of the bayeskino method, {ok} solved, {wall:.1f} s")
    for col in ("part", "s", "share", "calls"):
        table.add_column(col, justify="right" if col != "part" else "left")
    for part, (sec, calls) in rows:
        table.add_row(part, f"{sec:.2f}", f"{sec / wall:.1%}", f"{int(calls):,}" if calls else "")
    Console().print(table)
    plan_s = sum(r.time_s for r in results)
    its, checks = sum(r.iterations for r in results), sum(r.state_checks for r in results)
    print(f"planning {plan_s:.1f} s of {wall:.1f} s: {its:,} tree iterations ({its / plan_s:,.0f} per s), "
          f"{checks:,} configurations checked ({checks / plan_s:,.0f} per s)")  # fmt: skip


if __name__ == "__main__":
    main()
