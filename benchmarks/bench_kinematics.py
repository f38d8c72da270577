"""FK and collision-check throughput on the Gen3: pytorch-kinematics vs numpy FK, FCL vs analytic (numpy and compiled).

Run: ``python benchmarks/bench_kinematics.py`` (torch with one thread; about a minute).
The scene is the bartender table plus two random spheres and a random box; configurations are
uniform within the joint limits. Collision figures include FK for every checker; "compiled" is
the numba kernel of :mod:`bayeskino.robot.kernels` (one configuration at a time, early exits;
the same verdicts as the numpy analytic checker).
"""

# ruff: noqa: E402  (BLAS thread variables must be set before numpy is imported)
from __future__ import annotations

import argparse
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy: BLAS threads only add contention on 2 cores

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from bayeskino import kinematics
from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.robot import CollisionChecker, FCLCollisionChecker, Robot
from bayeskino.robot.compiled import compiled_validity
from bayeskino.scenes import bartender_table


def rate(fn, q: np.ndarray, min_time: float) -> float:
    """Best-of-3 configurations per second of ``fn(q)``, each timing repeated for >= min_time / 3 s."""
    fn(q)  # warm-up
    best = 0.0
    for _ in range(3):
        n, t0 = 0, time.perf_counter()
        while True:
            fn(q)
            n += 1
            dt = time.perf_counter() - t0
            if dt >= min_time / 3:
                break
        best = max(best, n * len(q) / dt)
    return best


def scene(seed: int) -> Scene:
    rng = np.random.default_rng(seed)
    spheres = tuple(Obstacle.sphere(rng.uniform([0.2, -0.5, 0.1], [0.7, 0.5, 0.7]), 0.08) for _ in range(2))
    box = Obstacle.box(rng.uniform([0.2, -0.5, 0.1], [0.7, 0.5, 0.4]), np.array([0.1, 0.15, 0.2]))
    return Scene((*spheres, box), bartender_table(), name="bench")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--min-time", type=float, default=0.6, help="seconds per measurement")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 100, 1_000, 10_000])
    args = parser.parse_args()
    torch.set_num_threads(1)
    robot = Robot.gen3()
    spec = robot.spec
    sc = scene(0)
    fast, oracle = CollisionChecker(spec, sc), FCLCollisionChecker(spec, sc)
    compiled = compiled_validity(spec, fast, 0.02)[0]  # is_valid: limits (all within here) and collision
    q_all = kinematics.sample_configurations(spec, max(args.batches), seed=1)
    agree = np.mean(fast.in_collision(q_all[:2000]) == oracle.in_collision(q_all[:2000]))
    same = np.array_equal(compiled(q_all), ~fast.in_collision(q_all))

    table = Table(title="Gen3 kinematics and collision throughput (configurations / s, incl. FK)")
    for col in ("batch", "FK pk", "FK numpy", "numpy / pk", "coll. FCL", "coll. analytic", "analytic / FCL",
                "coll. compiled", "compiled / analytic"):  # fmt: skip
        table.add_column(col, justify="right")
    for b in args.batches:
        q = q_all[:b]
        fk_pk, fk_np = rate(robot.fk, q, args.min_time), rate(lambda x: kinematics.fk(spec, x), q, args.min_time)
        c_fcl, c_an = rate(oracle.in_collision, q, args.min_time), rate(fast.in_collision, q, args.min_time)
        c_jit = rate(compiled, q, args.min_time)
        table.add_row(
            f"{b:,}", f"{fk_pk:,.0f}", f"{fk_np:,.0f}", f"{fk_np / fk_pk:.1f}x", f"{c_fcl:,.0f}", f"{c_an:,.0f}",
            f"{c_an / c_fcl:.1f}x", f"{c_jit:,.0f}", f"{c_jit / c_an:.1f}x",
        )  # fmt: skip
    console = Console(width=200)
    console.print(table)
    console.print(
        f"scene: table + 2 spheres + 1 box; {np.mean(fast.in_collision(q_all)):.1%} of the configurations collide; "
        f"analytic and FCL verdicts agree on {agree:.2%} of 2,000; compiled and numpy analytic verdicts "
        f"{'are identical' if same else 'DIFFER'} on all {len(q_all):,}."
    )


if __name__ == "__main__":
    main()
