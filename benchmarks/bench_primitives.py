"""Primitives benchmark: held-out generalisation of the CNMP vs two baselines, and training time.

Leave one demonstration out on the synthetic bartender demos (ground-truth segmentation, so
the HSMM's errors do not enter): for every type, the CNMP, the minimum-jerk straight line and
a ProMP (movement_primitives) are all conditioned on the held-out instance's real start and
end and compared with it, in the same run on the same aligned data. Reports per type the RMSE
against the DTW-aligned target (primary: the primitives live on the common phase; timing is
the HSMM's job) and against the uniformly time-normalised target, the largest endpoint error,
and the CNMP's raw and calibrated coverage. Then times ``build_library`` for all types of
every slice with the default configuration (the figure the issue asks to be < 2 minutes).

ProMP: 20 Gaussian basis functions per joint, ridge weights per instance, the weight
covariance given the documented prior Σ_w + λ·I with λ = 1e-2 · mean(diag Σ_w) + 1e-8 (with 4
training instances rank(Σ_w) <= 3 of 140, baselines.md §2.3), conditioned at t = 0 and t = 1
with y_cov = 1e-8·I.

Usage: ``python benchmarks/bench_primitives.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np


def min_jerk(t):
    return t**3 * (10 - 15 * t + 6 * t**2)


def promp_predict(train, endpoint, phase, n_weights=20):
    from movement_primitives.promp import ProMP

    j = endpoint.size
    promp = ProMP(n_dims=j, n_weights_per_dim=n_weights)
    w = np.stack([promp.weights(phase.copy(), inst.dq.copy(), lmbda=1e-6) for inst in train])
    mean = w.mean(0)
    cov = np.cov(w, rowvar=False) if len(w) > 1 else np.zeros((w.shape[1], w.shape[1]))
    lam = 1e-2 * float(np.mean(np.diag(cov))) + 1e-8
    promp.from_weight_distribution(mean, cov + lam * np.eye(cov.shape[0]))
    eps = 1e-8 * np.eye(j)
    cond = promp.condition_position(np.zeros(j), y_cov=eps, t=0.0, t_max=1.0)
    cond = cond.condition_position(endpoint, y_cov=eps, t=1.0, t_max=1.0)
    return cond.mean_trajectory(phase.copy())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="few steps (a smoke run, numbers not meaningful)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from rich.console import Console
    from rich.table import Table

    from bayeskino.containers.primitives import CNMPConfig
    from bayeskino.demos import make_bartender_demos
    from bayeskino.primitives import build_library, cross_validate, extract, posterior_from_labels

    config = CNMPConfig()
    if args.quick:
        config = replace(config, steps=30)
    demos = make_bartender_demos(5, seed=args.seed)
    names = demos.phase_names
    console = Console(width=220)
    table = Table(title=f"held-out (leave one demo out), 5 synthetic demos; CNMP {config.steps} steps")
    for col in (
        "slice",
        "type",
        "n",
        "CNMP rmse",
        "line rmse",
        "ProMP rmse",
        "CNMP rmse (uniform t)",
        "line (uniform t)",
        "ProMP endpoint",
        "CNMP endpoint",
        "raw cov 90/95",
        "cal cov 50/90/95",
    ):
        table.add_column(col, justify="right")
    cv_time = {}
    for sl in demos.slices:
        inst = extract(demos, posterior_from_labels(demos, sl))
        t0 = time.perf_counter()
        cv = cross_validate(inst, config, seed=args.seed, progress=True)
        cv_time[sl] = time.perf_counter() - t0
        t = cv.phase
        for s in cv.states:
            hs = cv.of(s)
            line = [h.target[-1] * min_jerk(t)[:, None] for h in hs]
            pro = [promp_predict(cv.train_sets[(h.demo, s)], h.target[-1], t) for h in hs]

            def rmse(preds, uniform=False, hs=hs):
                err = [((h.target_uniform if uniform else h.target) - p).ravel() for h, p in zip(hs, preds)]
                return float(np.sqrt(np.mean(np.concatenate(err) ** 2)))

            pro_end = max(float(np.abs(p[-1] - h.target[-1]).max()) for h, p in zip(hs, pro))
            r, c = cv.coverage(s, calibrated=False), cv.coverage(s)
            table.add_row(
                sl,
                names[s],
                str(len(hs)),
                f"{cv.rmse(s):.4f}",
                f"{rmse(line):.4f}",
                f"{rmse(pro):.4f}",
                f"{cv.rmse(s, uniform=True):.4f}",
                f"{rmse(line, True):.4f}",
                f"{pro_end:.1e}",
                f"{cv.endpoint_error(s):.1e}",
                f"{r[0.9]:.2f}/{r[0.95]:.2f}",
                f"{c[0.5]:.2f}/{c[0.9]:.2f}/{c[0.95]:.2f}",
            )
    console.print(table)

    timing = Table(title="training time, default CNMPConfig (torch 1 thread)")
    for col in ("slice", "types", "build_library (s)", "LOO cross-validation (s)"):
        timing.add_column(col, justify="right")
    total = 0.0
    for sl in demos.slices:
        t0 = time.perf_counter()
        lib = build_library(demos, posterior_from_labels(demos, sl), config, seed=args.seed, progress=True)
        dt = time.perf_counter() - t0
        total += dt
        timing.add_row(sl, str(len(lib.states)), f"{dt:.1f}", f"{cv_time[sl]:.1f}")
    timing.add_row("all", "", f"{total:.1f}", f"{sum(cv_time.values()):.1f}")
    console.print(timing)


if __name__ == "__main__":
    main()
