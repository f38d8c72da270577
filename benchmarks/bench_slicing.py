"""Slicing synthetic demonstrations at the nominal goal points: cut lag vs the true boundaries, time.

Prints one row per sampling rate: the lag of the recovered pick/place boundaries behind the
generator's (min / mean / max, s), the largest distance between the tool at the cut and the
true goal (mm), and the time of ``find_goal_cuts`` per demonstration (ms).

    python benchmarks/bench_slicing.py [--seeds 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bayeskino.containers import DemoSet
from bayeskino.demos import bartender_task, make_bartender_demos
from bayeskino.demos.slicing import find_goal_cuts
from bayeskino.errors import ConfigError, IKError
from bayeskino.kinematics import ee_pose, gen3_spec


def main(seeds: int) -> None:
    spec, goals = gen3_spec(), bartender_task().goals
    print(f"{'rate Hz':>8} {'cuts':>5} {'lag min s':>10} {'mean s':>7} {'max s':>6} {'goal err mm':>12} {'ms/demo':>8}")
    for rate in (20.0, 50.0, 100.0):
        lags, errs, elapsed, n, skipped = [], [], 0.0, 0, 0
        for seed in range(seeds):
            try:
                truth = make_bartender_demos(6, seed=100 + seed, rate_hz=rate)
            except (IKError, ConfigError):  # the generator refuses a few seeds' keyposes
                skipped += 1
                continue
            bare = DemoSet(demos=truth.demos, joint_names=truth.joint_names)
            t0 = time.perf_counter()
            cuts = find_goal_cuts(bare, goals)
            elapsed += time.perf_counter() - t0
            n += len(cuts)
            for i, (c, d) in enumerate(zip(cuts, truth.demos, strict=True)):
                for stop, name, goal in ((c.pick_stop, "pick", "bottle"), (c.place_stop, "place", "tray")):
                    lags.append((stop - truth.slices[name][i][1]) * d.dt)
                    tool = ee_pose(spec, d.q[stop - 1 : stop])[0, :3, 3]
                    errs.append(np.linalg.norm(tool - truth.goals[goal][i]))
        print(
            f"{rate:8.0f} {len(lags):5d} {min(lags):10.3f} {np.mean(lags):7.3f} {max(lags):6.3f} "
            f"{1e3 * max(errs):12.1f} {1e3 * elapsed / n:8.1f}" + (f"  ({skipped} seeds skipped)" if skipped else "")
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    main(parser.parse_args().seeds)
