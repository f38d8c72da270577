"""Hand-written rotation kernels vs scipy.spatial.transform.Rotation, per call, by batch size.

Run: ``python benchmarks/bench_rotations.py`` (one BLAS thread; about half a minute).
bayeskino keeps a hand-written kernel only where it sits in a hot path and scipy is slower
here: the BVH reader's ``euler_to_matrix`` (every joint of every frame, in ``skeleton_fk``)
and the IK's rotation error ``pose_error`` (every iteration of every start). The numbers
are quoted in those functions' docstrings.
"""

# ruff: noqa: E402  (BLAS thread variables must be set before numpy is imported)
from __future__ import annotations

import argparse
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np
from rich.console import Console
from rich.table import Table
from scipy.spatial.transform import Rotation

from bayeskino.demos.bvh import euler_to_matrix
from bayeskino.kinematics import pose_error, rpy_to_rotation


def per_call_us(fn, min_time: float) -> float:
    """Best of 5 mean times per call of ``fn()``, each timing repeated for >= min_time / 5 s, in µs."""
    fn()
    best = np.inf
    for _ in range(5):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < min_time / 5:
            fn()
            n += 1
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--min-time", type=float, default=0.5, help="seconds per measurement")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 8, 100, 10_000])
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    table = Table(title="rotation kernels: µs per call (hand-written / scipy Rotation)")
    for col in ("batch", "Euler YXZ -> matrix", "scipy", "pose_error", "scipy rotvec"):
        table.add_column(col, justify="right")
    for b in args.batches:
        angles = rng.uniform(-180, 180, (b, 3))
        cur = np.tile(np.eye(4), (b, 1, 1))
        tgt = cur.copy()
        tgt[:, :3, :3] = rpy_to_rotation(rng.uniform(-np.pi, np.pi, (b, 3)))
        tgt[:, :3, 3] = rng.normal(size=(b, 3))

        def scipy_error(cur=cur, tgt=tgt):
            r = tgt[:, :3, :3] @ np.swapaxes(cur[:, :3, :3], 1, 2)
            return tgt[:, :3, 3] - cur[:, :3, 3], Rotation.from_matrix(r).as_rotvec()

        cells = [
            per_call_us(lambda a=angles: euler_to_matrix(a, "YXZ"), args.min_time),
            per_call_us(lambda a=angles: Rotation.from_euler("YXZ", a, degrees=True).as_matrix(), args.min_time),
            per_call_us(lambda c=cur, t=tgt: pose_error(c, t), args.min_time),
            per_call_us(scipy_error, args.min_time),
        ]
        table.add_row(f"{b:,}", *(f"{c:,.1f}" for c in cells))
    Console().print(table)


if __name__ == "__main__":
    main()
