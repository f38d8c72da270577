"""The chance constraint against ε: success, planning time, and Monte Carlo collision frequency.

Plans the first N trials of a seed's evaluation (``bayeskino run --seed SEED``: its candidate
obstacles and trial draws) with the ``bayeskino`` method at each ε of ``--eps``
(``PlannerConfig.chance_epsilon``; 1 = the plain check). For every successful task plan it then
draws ``--samples`` executed trajectories from the deviation model of
:mod:`bayeskino.planning.chance` — per primitive one z ~ N(0, I_J), the primitive's rows
q_plan(s) + σ(s) ⊙ z, σ the calibrated σ of the variant it was made from — and checks every
point of every primitive's phase grid with the exact :class:`~bayeskino.robot.CollisionChecker`
(obstacles, table and self-collision, no margin). Reported per ε: successes, median planning
time, and the collision frequency of the sampled executions — per plan (any primitive of the
whole pick-place-reset task colliding) and per primitive (the quantity ε bounds) — as the mean
and the maximum over plans, with the Monte Carlo standard error sqrt(f (1 − f) / samples).

The stages are read from ``--stages`` (a ``bayeskino run`` stage folder: one demos, one hsmm and
one library artifact per slice; a library saved before ``Variant.std`` existed gets its σ from
its weights, :func:`bayeskino.primitives.with_variant_std`). Nothing is written.

Usage::

    python benchmarks/bench_chance.py --stages runs/chance0/stages --trials 30

Measured 2026-12-24 (2 shared cores): the table in docs/evaluation.md ("Chance constraint").
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np


def _one(folder: Path, stem: str) -> Path:
    hits = sorted(folder.glob(f"{stem}-*.npz"))
    if len(hits) != 1:
        raise SystemExit(f"{folder} must hold exactly one {stem}-*.npz, found {len(hits)}.")
    return hits[0]


def load_context(stages: Path, seed: int):
    """The evaluation context (the bayeskino method only) and trial draws of run ``seed`` from its stages."""
    from bayeskino import pipeline
    from bayeskino.cli.run import run_config
    from bayeskino.evaluation.protocol import trial_draws
    from bayeskino.io import load
    from bayeskino.primitives import with_variant_std

    config = run_config(name="chance", methods="bayeskino", figures=False)
    demos = load(_one(stages, "demos"))
    posteriors = {s: load(_one(stages, f"hsmm-{s}")) for s in config.slices}
    libraries = {s: with_variant_std(load(_one(stages, f"library-{s}"))) for s in config.slices}
    seeds = np.random.SeedSequence(seed).generate_state(8)
    spaces = {
        s: pipeline._build_space(posteriors[s], libraries[s], config, int(seeds[3]) + i)
        for i, s in enumerate(config.slices)
    }
    ctx, trials_seed = pipeline.evaluation_context(demos, posteriors, libraries, spaces, config, seed=seed)
    ctx = replace(ctx, methods=tuple(m for m in ctx.methods if m.name == "bayeskino"))
    return ctx, trial_draws(len(ctx.candidates), config.evaluation.num_trials, seed=trials_seed)


def sampled_collisions(ctx, scene, task, num: int, *, seed: int) -> np.ndarray:
    """(num, M) whether primitive m of the task collides in sampled execution n (exact checker)."""
    from bayeskino.robot import CollisionChecker

    checker = CollisionChecker(ctx.spec, scene)
    rng = np.random.default_rng(seed)
    cols = []
    for p in task.plans:
        lib = ctx.libraries[p.slice_name]
        for m, (state, variant) in enumerate(zip(p.states, p.variants, strict=True)):
            rows = p.q[p.segment_bounds[m] : p.segment_bounds[m + 1] + 1]  # (P, J)
            sd = lib.variants_of(int(state))[int(variant)].std
            z = rng.standard_normal((num, rows.shape[1]))
            q = (rows[None] + sd[None] * z[:, None, :]).reshape(-1, rows.shape[1])
            cols.append(checker.in_collision(q).reshape(num, -1).any(axis=1))
    return np.stack(cols, axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stages", type=Path, required=True, help="a bayeskino run stage folder")
    ap.add_argument("--seed", type=int, default=0, help="the run's seed (bayeskino run --seed)")
    ap.add_argument("--trials", type=int, default=30, help="the first N trials of the run")
    ap.add_argument("--samples", type=int, default=200, help="sampled executions per successful plan")
    ap.add_argument("--eps", type=str, default="1,0.2,0.05,0.01", help="comma-separated ε values")
    args = ap.parse_args()

    import bayeskino.evaluation.trial as trial
    from bayeskino.evaluation.protocol import trial_scene
    from bayeskino.planning.chance import ChanceConstraint

    ctx, draws = load_context(args.stages, args.seed)
    captured: list = []
    solve = trial.solve_with_fallback

    def capture(*a, **kw):  # keep the task plan the trial judges
        task = solve(*a, **kw)
        captured.append(task)
        return task

    trial.solve_with_fallback = capture
    stats = {"checked": 0, "certified": 0, "rejected": 0}
    check = ChanceConstraint.check

    def counted(self, *a, **kw):
        out = check(self, *a, **kw)
        stats["checked"] += 1
        stats["certified"] += int(out.certified)
        stats["rejected"] += int(not out.accepted)
        return out

    ChanceConstraint.check = counted
    n = min(args.trials, len(draws))
    lines = []
    for eps in (float(e) for e in args.eps.split(",")):
        method = ctx.methods[0]
        c = replace(ctx, methods=(replace(method, planner=replace(method.planner, chance_epsilon=eps)),))
        for k in stats:
            stats[k] = 0
        ok, times, plan_f, prim_f, mc_s = 0, [], [], [], 0.0
        for i in range(n):
            idx, s = draws[i]
            captured.clear()
            res = trial.run_trial(c, (i, idx, s))[0]
            times.append(res.time_s)
            if not res.success:
                continue
            ok += 1
            t0 = time.perf_counter()
            scene = trial_scene(ctx.base_scene, ctx.candidates, idx, name=f"trial{i}")
            hits = sampled_collisions(ctx, scene, captured[-1], args.samples, seed=1000 + i)
            mc_s += time.perf_counter() - t0
            plan_f.append(hits.any(axis=1).mean())
            prim_f.append(hits.mean(axis=0).max())
        plan_f, prim_f = np.array(plan_f), np.array(prim_f)

        def se(f: float) -> float:
            return float(np.sqrt(f * (1 - f) / args.samples))

        row = (
            f"| {eps:g} | {ok}/{n} | {np.median(times):.2f} | {np.mean(times):.2f} | "
            f"{plan_f.mean():.4f} ± {se(plan_f.mean()) / np.sqrt(max(len(plan_f), 1)):.4f} | "
            f"{plan_f.max():.3f} ± {se(plan_f.max()):.3f} | {prim_f.max():.3f} ± {se(prim_f.max()):.3f} | "
            f"{stats['checked']:,} | {stats['certified'] / max(stats['checked'], 1):.0%} | "
            f"{stats['rejected'] / max(stats['checked'], 1):.1%} |"
        )
        lines.append(row)
        print(row, f"(MC {mc_s:.0f} s)", flush=True)
    print(
        f"\nseed {args.seed}, first {n} trials, bayeskino method, {args.samples} sampled executions per successful plan"
    )
    print(
        "| ε | success | median planning s | mean planning s | plan collision freq. (mean ± SE) | "
        "plan freq. max ± SE | primitive freq. max ± SE | chance checks | certified | rejected |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
