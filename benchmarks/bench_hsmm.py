"""HSMM Gibbs benchmark on the anchor data (5 x 1500 x 14, L=20, D_max=250; see shared/data/hsmm_anchor).

Prints, per seed: compile time, the median wall and process-CPU seconds per sweep of one chain
(jitted ``HSMMGibbs.sample``, blocking, 20 sweeps after 30 warm-up sweeps), the wall time of a full fit (4 chains
x 200 sweeps: 100 warm-up with split-merge moves in its first 70 %, then 100 collected draws),
the seconds per chain-sweep of that fit (compile and moves included), the seconds spent in the
split-merge moves and how many merges / splits they accepted, bulk ESS per second of the summed
log-likelihood, and the frame accuracy (after optimal one-to-one matching) of the reference
segmentation and of each chain's last draw. The classical implementation (pyhsmm) took
1.81-2.71 s per iteration on this machine.

Idle machine (2026-12-13, seed 0, load average 1.0): 0.057 s per sweep wall median (CPU 0.068 s),
32x pyhsmm's 1.81 s, compile 7.6 s, fit 63 s (moves 8.7 s, 13 merges / 5 splits), accuracy 0.9997,
8 states, ESS/s 6.33, R-hat 1.00.

Loaded (2026-12-13, seed 0, load average 7-9 on the 2 cores: every wall time is inflated,
the CPU time much less): one sweep 0.141 s wall median, 0.069 s CPU (the sweep before the
backtrack and forward rework: 0.14-0.17 s wall, 0.115-0.119 s CPU, timed in the same session at
load 7; the new one 0.079-0.084 s wall, 0.055-0.058 s CPU in that comparison), compile 54 s under
that load; accuracy 0.9997 (chains 0.9992-0.9997, 8 states), fit 146 s of which 24.8 s in the
split-merge moves (13 merges / 5 splits), ESS/s 2.74. Earlier full run (before the rework, load
3-5): reference accuracy 0.9997 / 0.9999 / 0.9996 on seeds 0 / 1 / 2, fit wall 141 / 189 / 162 s.

Usage: ``python benchmarks/bench_hsmm.py [--seeds 0 1 2] [--sweeps 200] [--chains 4] [--no-split-merge]``;
``--compare-drivers R`` instead times R alternating fits of numpyro's ``MCMC`` (the default driver
since issue 20) and the former block driver (``fit_arrays(..., driver="blocks")``) in one process
and prints a table with the medians.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

ANCHOR = Path(__file__).resolve().parents[2] / "shared" / "data" / "hsmm_anchor"
CLASSICAL_S_PER_ITER = {0: 1.81, 1: 1.92, 2: 1.85}
CLASSICAL_ACC = {0: 0.9997, 1: 0.8189, 2: 0.9989}


def sweep_timing(x: np.ndarray, config, repeats: int = 20) -> tuple[float, float, float]:
    """(compile s, median wall s, median process CPU s) of one jitted ``HSMMGibbs.sample`` step of one chain.

    ``sample`` is what ``numpyro.infer.MCMC`` calls per iteration (the sweep plus the warm-up
    bookkeeping). The CPU time is what the sweep itself costs when other jobs share the cores (the
    wall time then also counts the time the process waits for a core).
    """
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.fit import kmeans_labels
    from bayeskino.hsmm.gibbs import HSMMGibbs

    xs = (x - x.reshape(-1, x.shape[-1]).mean(0)) / x.reshape(-1, x.shape[-1]).std(0)
    kernel = HSMMGibbs(jnp.asarray(xs, jnp.float32), jnp.full((x.shape[0],), x.shape[1]), config, split_merge=False)
    labels = kmeans_labels(xs.reshape(-1, xs.shape[-1]), config.max_states // 2, seed=0).reshape(x.shape[:2])
    state = kernel.init(jax.random.key(0), 0, jnp.asarray(labels), (), {})
    sweep = jax.jit(lambda s: kernel.sample(s, (), {}))
    t0 = time.perf_counter()
    state = jax.block_until_ready(sweep(state))
    compile_s = time.perf_counter() - t0
    for _ in range(30):  # past the first sweeps, whose many short segments make the backtrack long
        state = sweep(state)
    jax.block_until_ready(state)
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        state = jax.block_until_ready(sweep(state))
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return compile_s, float(np.median(times)), float(np.median(cpu))


def compare_drivers(seed: int, config, repeats: int, console: object) -> None:
    """Fit wall time of numpyro's MCMC driver vs the former block driver, alternating, in this one process.

    Both fit the anchor data of ``seed`` with ``config`` and the same key (their draws are the same,
    checked here too); the runs alternate (blocks, mcmc, blocks, mcmc, ...) so that a change of the
    machine's load hits both. Prints each run and the medians.
    """
    from rich.table import Table

    from bayeskino import hsmm

    data = np.load(ANCHOR / f"anchor_seed{seed}.npz")
    walls: dict[str, list[float]] = {"blocks": [], "mcmc": []}
    posts = {}
    table = Table(
        title=f"fit wall s, seed {seed}, {config.num_chains} chains x {config.num_warmup} + {config.num_samples}"
    )
    for col in ("repeat", "driver", "fit wall s", "moves s", "load"):
        table.add_column(col, justify="right")
    for r in range(repeats):
        for driver in ("blocks", "mcmc"):
            t0 = time.perf_counter()
            posts[driver] = hsmm.fit_arrays(list(data["X"]), config, key=seed, driver=driver)
            walls[driver].append(time.perf_counter() - t0)
            d = posts[driver].diagnostics
            table.add_row(str(r), driver, f"{walls[driver][-1]:.1f}", f"{d.get('split_merge_s', 0.0):.1f}",
                          f"{os.getloadavg()[0]:.1f}")  # fmt: skip
    same = all(np.array_equal(a, b) for a, b in zip(posts["blocks"].state_draws, posts["mcmc"].state_draws))
    same &= np.array_equal(posts["blocks"].emission_cov, posts["mcmc"].emission_cov)
    med = {k: float(np.median(v)) for k, v in walls.items()}
    table.add_row("median", "blocks", f"{med['blocks']:.1f}", "", "")
    table.add_row("median", "mcmc", f"{med['mcmc']:.1f}", "", "")
    console.print(table)
    console.print(
        f"mcmc / blocks fit time: {med['mcmc'] / med['blocks']:.3f} (medians of {repeats}); "
        f"identical draws: {bool(same)}"
    )


def main() -> None:
    from rich.console import Console
    from rich.table import Table

    from bayeskino import hsmm
    from bayeskino.containers.hsmm import HSMMConfig

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--sweeps", type=int, default=200)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--no-split-merge", action="store_true", help="fit without the warm-up split-merge moves")
    ap.add_argument(
        "--compare-drivers", type=int, default=0, metavar="R",
        help="only time R alternating fits of numpyro's MCMC driver and the former block driver (first seed)",
    )  # fmt: skip
    a = ap.parse_args()
    console = Console(width=240)
    cfg = HSMMConfig(
        max_states=20, max_duration=250, num_chains=a.chains, num_warmup=a.sweeps // 2, num_samples=a.sweeps // 2
    )
    if a.compare_drivers:
        compare_drivers(a.seeds[0], cfg, a.compare_drivers, console)
        return
    table = Table(
        title=f"HSMM Gibbs on the anchor data (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
    )
    for col in (
        "seed", "compile s", "s / sweep (1 chain)", "CPU s / sweep", "speed-up vs pyhsmm", "fit wall s",
        "fit s / chain-sweep", "moves s", "merges / splits", "ESS/s loglik", "R-hat loglik", "accuracy",
        "per-chain accuracy",
        "pyhsmm accuracy", "states used",
    ):  # fmt: skip
        table.add_column(col, justify="right")
    for seed in a.seeds:
        data = np.load(ANCHOR / f"anchor_seed{seed}.npz")
        load_sweep = os.getloadavg()[0]
        compile_s, per_sweep, cpu_sweep = sweep_timing(data["X"], cfg)
        t0 = time.perf_counter()
        post = hsmm.fit_arrays(list(data["X"]), cfg, key=seed, split_merge=not a.no_split_merge)
        wall = time.perf_counter() - t0
        acc = hsmm.frame_accuracy(list(post.reference_states), list(data["z"]))
        chain_acc = [
            hsmm.frame_accuracy([s[ci, -1] for s in post.state_draws], list(data["z"])) for ci in range(a.chains)
        ]
        d = post.diagnostics
        table.add_row(
            str(seed),
            f"{compile_s:.1f}",
            f"{per_sweep:.3f}",
            f"{cpu_sweep:.3f}",
            f"{CLASSICAL_S_PER_ITER[seed] / per_sweep:.0f}x",
            f"{wall:.0f}",
            f"{wall / (a.chains * a.sweeps):.3f}",
            f"{d.get('split_merge_s', 0.0):.1f}",
            f"{d.get('split_merge_merges', 0):.0f} / {d.get('split_merge_splits', 0):.0f}",
            f"{d['ess_log_likelihood'] / wall:.2f}",
            f"{d['rhat_log_likelihood']:.2f}",
            f"{acc:.4f}",
            " ".join(f"{v:.3f}" for v in chain_acc),
            f"{CLASSICAL_ACC[seed]:.4f}",
            str(post.used_states.size),
        )
        console.print(
            f"seed {seed}: accuracy {acc:.4f} (chains {' '.join(f'{v:.4f}' for v in chain_acc)}), "
            f"{per_sweep:.3f} s/sweep (1 chain; CPU {cpu_sweep:.3f} s, load {load_sweep:.1f}), "
            f"compile {compile_s:.1f} s, fit {wall:.0f} s, "
            f"moves {d.get('split_merge_s', 0.0):.1f} s, ESS/s {d['ess_log_likelihood'] / wall:.2f}, "
            f"load {os.getloadavg()[0]:.1f}"
        )
    console.print(table)


if __name__ == "__main__":
    main()
