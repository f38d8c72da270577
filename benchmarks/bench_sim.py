"""Physics playback speed: simulated seconds per wall-clock second for the bartender task.

Run: ``python benchmarks/bench_sim.py [--demos 3] [--repeats 2]``. Plays bartender
demonstrations (synthetic, 50 Hz, resampled to 100 Hz; about 27 s each) on the simulated Gen3
in the bartender scene with two obstacles, for each controller and physics step, and prints
the best-of-repeats rate. Model compilation is timed separately (it is part of every
``simulate`` call and of the wall time below).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from bayeskino.containers import Obstacle, Scene, SimConfig
from bayeskino.demos import make_bartender_demos
from bayeskino.kinematics import gen3_spec
from bayeskino.scenes import bartender_table
from bayeskino.sim import build_model, simulate, trajectory_from_positions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--demos", type=int, default=3, help="demonstrations to play")
    parser.add_argument("--repeats", type=int, default=2, help="best of this many runs")
    args = parser.parse_args()
    spec = gen3_spec()
    demos = make_bartender_demos(n=max(args.demos, 1), seed=0)
    trajs = [trajectory_from_positions(d.t, d.q, joint_names=demos.joint_names) for d in demos.demos[: args.demos]]
    scene = Scene(
        (Obstacle.sphere(np.array([0.62, 0.05, 0.25]), 0.06), Obstacle.sphere(np.array([0.25, -0.5, 0.45]), 0.06)),
        bartender_table(),
    )
    t0 = time.perf_counter()
    for _ in range(10):
        build_model(spec, scene)
    compile_ms = (time.perf_counter() - t0) / 10 * 1e3

    table = Table(title=f"MuJoCo playback of the bartender task ({len(trajs)} demos, model build {compile_ms:.1f} ms)")
    for col in ("controller", "physics step", "simulated s", "wall s", "sim s / wall s", "max RMS err (rad)", "ok"):
        table.add_column(col, justify="right")
    for controller in ("computed_torque", "pd_gravity"):
        for step in (0.001, 0.002):
            cfg = SimConfig(controller=controller, timestep=step)
            sim_s = wall = 0.0
            rms, ok = 0.0, True
            for tr in trajs:
                best = np.inf
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    r = simulate(tr, scene, spec, config=cfg)
                    best = min(best, time.perf_counter() - t0)
                sim_s += r.duration
                wall += best
                rms = max(rms, float(r.tracking_rms.max()))
                ok &= r.ok
            table.add_row(
                controller,
                f"{step * 1e3:.0f} ms",
                f"{sim_s:.1f}",
                f"{wall:.2f}",
                f"{sim_s / wall:.1f}",
                f"{rms:.4f}",
                "yes" if ok else "no",
            )
    Console(width=120).print(table)


if __name__ == "__main__":
    main()
