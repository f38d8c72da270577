"""Where a cold HSMM fit's time goes: XLA compiles by program, against the whole fit.

Run: ``python benchmarks/bench_fit_compile.py [--chains 4 --warmup 60 --samples 40]`` (about a
minute; no persistent compilation cache, so every compile is paid as on a fresh machine). It fits
the shipped anchor data set (``tests/data/hsmm_anchor/anchor_seed1.npz``: 5 sequences of 1,500
frames, 14 features, L = 20, D_max = 250) once and prints, per compiled program, how many times it
was compiled and the seconds spent, from JAX's own compile log (``jax_log_compiles``).

Measured on the 2-core machine (4 chains x (60 + 40) sweeps): 230 s for the fit before the
chains started inside the compiled sweep (about 400 small programs compiled by an eager,
per-chain start, 106 s of XLA compiles), 51 s after (3 programs above 0.25 s: the sweep block
20-22 s, the chains' prior start 3.5 s; 25 s of compiles in all).
"""

# ruff: noqa: E402  (thread variables must be set before numpy / JAX are imported)
from __future__ import annotations

import argparse
import collections
import logging
import os
import re
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)  # cold: every compile counted

import jax
import numpy as np
from rich.console import Console
from rich.table import Table

ANCHOR = Path(__file__).resolve().parents[1] / "tests" / "data" / "hsmm_anchor" / "anchor_seed1.npz"
_FINISHED = re.compile(r"Finished XLA compilation of (.+) in ([0-9.eE+-]+) sec")


class _CompileLog(logging.Handler):
    """Collects (program, seconds) from JAX's compile log records."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[tuple[str, float]] = []

    def emit(self, record: logging.LogRecord) -> None:
        """Keep the program name and seconds of a finished compile."""
        m = _FINISHED.search(record.getMessage())
        if m:
            self.records.append((m.group(1), float(m.group(2))))


def main() -> None:
    """Fit the anchor data once from cold and print the compile table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chains", type=int, default=4)
    parser.add_argument("--warmup", type=int, default=60)
    parser.add_argument("--samples", type=int, default=40)
    args = parser.parse_args()

    from bayeskino import hsmm
    from bayeskino.containers.hsmm import HSMMConfig

    handler = _CompileLog()
    logging.getLogger("jax").addHandler(handler)
    jax.config.update("jax_log_compiles", True)
    data = np.load(ANCHOR)
    cfg = HSMMConfig(
        max_states=20, max_duration=250, num_chains=args.chains, num_warmup=args.warmup, num_samples=args.samples
    )
    t0 = time.perf_counter()
    post = hsmm.fit_arrays(list(data["X"]), cfg, key=1)
    total = time.perf_counter() - t0
    jax.config.update("jax_log_compiles", False)

    count: collections.Counter[str] = collections.Counter()
    secs: collections.Counter[str] = collections.Counter()
    for name, s in handler.records:
        count[name] += 1
        secs[name] += s
    table = Table(title=f"cold fit: {args.chains} chains x ({args.warmup} + {args.samples}) sweeps, anchor seed 1")
    for col in ("program", "compiles", "seconds"):
        table.add_column(col, justify="left" if col == "program" else "right")
    for name, s in secs.most_common(8):
        table.add_row(name, str(count[name]), f"{s:.1f}")
    rest = sum(secs.values()) - sum(s for _, s in secs.most_common(8))
    table.add_row("(others)", str(sum(count.values()) - sum(count[n] for n, _ in secs.most_common(8))), f"{rest:.1f}")
    table.add_row("all compiles", str(sum(count.values())), f"{sum(secs.values()):.1f}")
    table.add_row("whole fit", "", f"{total:.1f}")
    Console().print(table)
    acc = hsmm.frame_accuracy(list(post.reference_states), list(data["z"]))
    print(f"accuracy {acc:.4f}, {post.used_states.size} states")


if __name__ == "__main__":
    main()
