"""Do the variant scores steer the planner? Score spread per type and the share of picks from the top quarter.

For the run of ``bayeskino run --seed SEED`` (stages cached in ``runs/profile<SEED>``, as
``bench_trial_profile.py``) it prints, per slice and primitive type, the spread of the scores
n_e·Ŝ (1 = uniform; min / median / max) and, over the trials' plans of the ``bayeskino`` method
and of ``algorithm1``, the share of the primitives in the plans whose variant lies in the
top-scoring quarter of its type (25 % if the scores did not matter). ``--temperature T`` rescores
the libraries with a fixed softmax τ (e.g. the former default P·J) before planning, to compare.

Usage::

    python benchmarks/bench_scores.py --seed 0 --trials 100
    python benchmarks/bench_scores.py --seed 0 --temperature 1400   # the former τ = P·J (200 × 7)

Measured 2026-12-24: see docs/evaluation.md ("Scores that steer").
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def rescored(ctx, temperature: float):
    """``ctx`` with the variant scores replaced by softmax(−L/τ): P(k, j | i) = Ŝ_{k,j} T(i, k) rescaled.

    The posterior draws of T, the pruning and the libraries' trajectories are kept, so only the
    scores differ from the run's spaces.
    """
    from bayeskino.primitives.variants import SoftmaxScore

    rule = SoftmaxScore(temperature)

    def rebuild(space, lib):
        p_new = np.zeros_like(space.p_variant)
        for ki, k in enumerate(space.states):
            p_new[ki] = rule(np.array([v.loss for v in lib.variants_of(int(k))]))
        old = space.p_variant[space.variant_state, space.variant_index]
        ratio = p_new[space.variant_state, space.variant_index] / np.maximum(old, 1e-300)
        p_next = space.p_next * ratio
        total = p_next.sum(axis=-1, keepdims=True)
        p_next = np.divide(p_next, total, out=np.zeros_like(p_next), where=total > 0)
        return dataclasses.replace(space, p_next=p_next, p_variant=p_new)

    spaces = {s: rebuild(sp, ctx.libraries[s]) for s, sp in ctx.spaces.items()}
    fallback = None
    if ctx.fallback_spaces is not None:
        fallback = {s: rebuild(sp, ctx.libraries[s]) for s, sp in ctx.fallback_spaces.items()}
    return dataclasses.replace(ctx, spaces=spaces, fallback_spaces=fallback)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--temperature", type=float, default=None, help="fixed softmax τ (default: the libraries' scores)")
    args = ap.parse_args()

    from bench_trial_profile import context
    from rich.progress import track

    from bayeskino.evaluation.protocol import trial_scene
    from bayeskino.evaluation.trial import solve_with_fallback, task_solver

    ctx, draws = context(args.seed, methods="bayeskino,algorithm1")
    if args.temperature is not None:
        ctx = rescored(ctx, args.temperature)
    label = f"softmax τ = {args.temperature:g}" if args.temperature is not None else "as built"
    print(f"seed {args.seed}, scores: {label}")
    print("| slice | type | n_e·Ŝ min / median / max |")
    print("|---|---|---|")
    top: dict[tuple[str, int], set[int]] = {}
    for s, sp in ctx.spaces.items():
        for ki, k in enumerate(sp.states):
            p = sp.p_variant[ki] * sp.p_variant.shape[1]
            print(f"| {s} | {int(k)} | {p.min():.2f} / {np.median(p):.2f} / {p.max():.2f} |")
            top[(s, int(k))] = set(np.argsort(-p)[: max(1, p.size // 4)].tolist())
    for method in [m for m in ctx.methods if m.name in ("bayeskino", "algorithm1")]:
        picks, in_top, solved = 0, 0, 0
        for i in track(range(min(args.trials, len(draws))), description=method.name):
            idx, seed = draws[i]
            scene = trial_scene(ctx.base_scene, ctx.candidates, idx)
            solve, _ = task_solver(
                method, ctx.spec, scene, start_q=ctx.start_q, goals=ctx.goals, libraries=ctx.libraries,
                tolerance=ctx.tolerance, margin=ctx.margin, check_step=ctx.check_step, slices=ctx.slices, seed=seed,
            )  # fmt: skip
            fallback = ctx.fallback_spaces if method.planner.require_visits else None
            task = solve_with_fallback(solve, ctx.spaces, fallback)
            solved += bool(task.success)
            for plan in task.plans:
                for k, j in zip(plan.states, plan.variants, strict=True):
                    picks += 1
                    in_top += int(j) in top[(plan.slice_name, int(k))]
        print(f"{method.name}: {solved} tasks planned; {in_top}/{picks} primitives from the top-scoring quarter "
              f"of their type ({in_top / max(picks, 1):.1%}; 25 % if the scores did not matter)")  # fmt: skip


if __name__ == "__main__":
    main()
