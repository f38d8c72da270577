"""Retargeting's per-frame solve: the hand-written batched Levenberg-Marquardt vs scipy.optimize.least_squares.

Run: ``python benchmarks/bench_retarget.py`` (one BLAS thread; about a minute). The recording
is the one of ``tests/demos/test_retarget.py``: a 120-frame Gen3 path written as a BVH file by
:func:`bayeskino.demos.synthetic_bvh.human_arm_bvh` and read back. scipy solves one start at a
time: ``method="trf"`` with the joint limits as bounds (the same problem), ``method="lm"``
(MINPACK) without bounds, clipped afterwards (not the same problem at a limit). The numbers
are quoted in the docstring of ``bayeskino.demos.retarget._solve_frame``.
"""

# ruff: noqa: E402  (BLAS thread variables must be set before numpy is imported)
from __future__ import annotations

import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np
from rich.console import Console
from rich.table import Table
from scipy.optimize import least_squares

import bayeskino.demos.retarget as rt
from bayeskino.demos.bvh import arm_keypoints, format_bvh, parse_bvh
from bayeskino.demos.synthetic_bvh import human_arm_bvh
from bayeskino.kinematics import gen3_spec


def residuals(spec, target, q_ref, w, mu, links, offsets):
    """``fun`` and ``jac`` of one start's least-squares problem; both share one FK per point."""
    sw, smu, nj = np.sqrt(w)[:, None], np.sqrt(mu), spec.num_joints
    memo: dict = {}

    def fk(x):
        if memo.get("x") is None or not np.array_equal(memo["x"], x):
            memo["x"], memo["pj"] = x.copy(), rt._points_and_jacobians(spec, x[None], links, offsets)
        return memo["pj"]

    def fun(x):
        return np.concatenate([((target - fk(x)[0][0]) * sw).ravel(), smu * (x - q_ref)])

    def jac(x):
        return np.vstack([-(fk(x)[1][0] * sw[:, :, None]).reshape(-1, nj), smu * np.eye(nj)])

    return fun, jac


def scipy_solve_frame(method: str):
    """A drop-in for ``rt._solve_frame`` that runs least_squares start by start."""

    def solve(spec, target, q0, q_ref, w, mu, links, offsets, config):
        lo, hi = spec.q_min, spec.q_max
        qs, costs, nfev = [], [], 0
        for b in range(q0.shape[0]):
            fun, jac = residuals(spec, target, q_ref[b], w, mu, links, offsets)
            kw = dict(jac=jac, method=method, xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=config.max_iterations)
            if method == "trf":
                kw["bounds"] = (lo, hi)
            res = least_squares(fun, np.clip(q0[b], lo, hi), **kw)
            x = np.clip(res.x, lo, hi)
            qs.append(x)
            costs.append(np.sum(fun(x) ** 2))
            nfev = max(nfev, res.nfev)
        return np.array(qs), np.array(costs), nfev

    return solve


def best_of(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    spec = gen3_spec()
    n, dt = 120, 0.02
    t = np.arange(n) * dt
    truth = np.array([0.3, -0.8, 1.2, 1.5, 2.6, 1.0, 2.5]) + np.outer(
        np.sin(np.pi * t / (n * dt)), [0.4, 0.3, -0.5, 0.4, 1.2, 0.5, 2.0]
    )
    joints, motion = human_arm_bvh(truth)
    kp = arm_keypoints(parse_bvh(format_bvh(joints, motion, dt)), "right")
    cfg = rt.RetargetConfig(q_preferred=tuple(truth[0] + 0.3))
    targets, _ = rt.scaled_targets(kp, cfg, spec)
    links, offsets = rt._point_links(spec, cfg)
    w = np.asarray(cfg.weights)
    hand = rt._solve_frame
    solvers = {
        "hand-written LM (batched)": hand,
        "scipy trf": scipy_solve_frame("trf"),
        "scipy lm": scipy_solve_frame("lm"),
    }
    table = Table(title=f"retargeting {n} frames (ms; best of 3)")
    for col in (
        "solver",
        "whole retarget",
        "frame, 1 start",
        "first frame, 25 starts",
        "max |q - truth|",
        "max |q - hand|",
    ):
        table.add_column(col, justify="right")
    q_hand = rt.retarget(kp, cfg, seed=0).q
    rng = np.random.default_rng(0)
    try:
        for name, solve in solvers.items():
            rt._solve_frame = solve
            res = rt.retarget(kp, cfg, seed=0)
            whole = best_of(lambda: rt.retarget(kp, cfg, seed=0), 3)
            cells = [whole]
            for nb in (1, 1 + cfg.restarts):
                q0 = res.q[10] + 0.02 * rng.normal(size=(nb, spec.num_joints))

                def frames(q0=q0, solve=solve):
                    for i in range(11, 31):
                        solve(spec, targets[i], q0.copy(), q0.copy(), w, cfg.smoothness, links, offsets, cfg)

                cells.append(best_of(frames, 3) / 20)
            table.add_row(
                name,
                *(f"{1e3 * c:,.1f}" for c in cells),
                f"{np.abs(res.q - truth).max():.1e}",
                f"{np.abs(res.q - q_hand).max():.1e}",
            )
    finally:
        rt._solve_frame = hand
    Console(width=120).print(table)


if __name__ == "__main__":
    main()
