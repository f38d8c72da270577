"""Segmentation accuracy of one HSMM configuration on every labelled data set (docs/segmenting.md).

For each data set it fits the HSMM with the same configuration (the default unless ``--set``
overrides a field) and prints one row: one-to-one frame accuracy of the reference segmentation
(:func:`bayeskino.hsmm.segmentation_scores`), used states, boundary F1, the split R-hat of the
log-likelihood and of the number of segments, the coarsening exponent ζ the rule chose, and the
wall time. The labels are used for scoring only.

Data sets (``--data``, repeatable; default all):

- ``bartender:<seed>:<slice>``: the built-in demos of ``bayeskino run --seed <seed>`` (the
  pipeline's demo seed), slices pick / place / reset; ``bartender`` = seeds 0-2, all slices.
- ``lasa``: three LASA handwriting shapes chained per drawing (Angle, CShape, GShape; 7
  sequences), positions and velocities, as ``tests/test_lasa.py`` (needs the ``lasa`` extra).
- ``fender`` / ``peeling``: the real kinesthetic recordings of ``../shared/data/real_segmentation``
  (``BAYESKINO_REAL_DATA`` overrides), prepared by :func:`bayeskino.hsmm.features.motion_features`
  (25 Hz, velocities appended) as a user would prepare theirs.
- ``anchor:<seed>``: the anchor data of ``../shared/data/hsmm_anchor`` (drawn from an HSMM).

Usage::

    python benchmarks/bench_segmentation.py                       # all, default config, 2 chains x (100 + 100)
    python benchmarks/bench_segmentation.py --data fender --set coarsening=1.0 --set demo_offsets=False
    python benchmarks/bench_segmentation.py --no-split-merge      # the fit without the warm-up moves

Measured 2026-12-21 (2 cores, the default config of that day, 2 chains x (100 + 100), key 0):
see the table in docs/segmenting.md.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import os
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
REAL = Path(os.environ.get("BAYESKINO_REAL_DATA", SHARED / "real_segmentation"))
SLICES = ("pick", "place", "reset")

Loader = Callable[[], tuple[list[np.ndarray], list[np.ndarray]]]


def real(name: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(features, labels) of a real recording set, 25 Hz positions + velocities."""
    from bayeskino.hsmm.features import motion_features

    data = np.load(REAL / f"{name}.npz")
    pairs = (
        [(data[f"q{i}"], float(data[f"dt{i}"]), data[f"z{i}"]) for i in range(3)]
        if name == "fender_wiping"
        else [(data[f"x{i}"], float(data["dt"]), data[f"z{i}"]) for i in range(2)]
    )
    out = [motion_features(x, dt, labels=z) for x, dt, z in pairs]
    return [f for f, _ in out], [z for _, z in out]


def lasa() -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Angle, CShape and GShape chained per drawing (``bench_lasa.chained_sequences``, stride 20)."""
    from bench_lasa import chained_sequences  # benchmarks/ is on sys.path when this script runs

    return chained_sequences(("Angle", "CShape", "GShape"))


def anchor(seed: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(sequences, labels) of the anchor data set of ``seed``."""
    data = np.load(SHARED / "hsmm_anchor" / f"anchor_seed{seed}.npz")
    return list(data["X"]), list(data["z"])


def bartender_demos(seed: int):
    """The built-in demos ``bayeskino run --seed seed`` segments (the pipeline's demo seed)."""
    from bayeskino.demos import make_bartender_demos
    from bayeskino.pipeline import PipelineConfig

    # as bayeskino.pipeline.run: the demos' seed is the first of the run seed's SeedSequence
    return make_bartender_demos(PipelineConfig().num_demos, seed=int(np.random.SeedSequence(seed).generate_state(8)[0]))


def expand(names: list[str]) -> list[str]:
    """Expand the shorthands ``bartender`` and ``anchor`` into their data sets."""
    out: list[str] = []
    for n in names:
        if n == "bartender":
            out += [f"bartender:{s}:{c}" for s in range(3) for c in SLICES]
        elif n == "anchor":
            out += [f"anchor:{s}" for s in range(3)]
        else:
            out.append(n)
    return out


def fit_one(name: str, config, *, key: int, split_merge: bool):
    """Fit ``config`` on data set ``name``; returns (posterior, labels)."""
    from bayeskino import hsmm

    if name.startswith("bartender:"):
        _, seed, slc = name.split(":")
        demos = bartender_demos(int(seed))
        truth = [d.phase[a:b] for d, (a, b) in zip(demos.demos, demos.slices[slc], strict=True)]
        return hsmm.fit(demos, config, key=key, slice_name=slc, split_merge=split_merge), truth
    loaders: dict[str, Loader] = {
        "lasa": lasa,
        "fender": lambda: real("fender_wiping"),
        "peeling": lambda: real("peeling"),
    }
    if name.startswith("anchor:"):
        x, truth = anchor(int(name.split(":")[1]))
        dt = 1.0
    elif name in loaders:
        x, truth = loaders[name]()
        dt = 1 / 25 if name in ("fender", "peeling") else 1.0
    else:
        raise SystemExit(f"unknown data set {name!r}; see --help")
    return hsmm.fit_arrays(x, config, key=key, slice_name=name, dt=dt, split_merge=split_merge), truth


def confusion(ref: list[np.ndarray], truth: list[np.ndarray]) -> str:
    """Markdown table: frames of every labelled phase (rows) in every fitted state (columns), and the
    mean number of fitted segments that a phase's occurrence is cut into (1 = found whole)."""
    ph = np.concatenate([np.asarray(t) for t in truth])
    st = np.concatenate([np.asarray(r) for r in ref])
    phases, states = np.unique(ph), np.unique(st)
    cuts: dict = {p: [] for p in phases}
    for r, t in zip(ref, truth, strict=True):
        r, t = np.asarray(r), np.asarray(t)
        starts = np.r_[0, np.flatnonzero(t[1:] != t[:-1]) + 1]
        for a, b in zip(starts, np.r_[starts[1:], t.size], strict=True):
            cuts[t[a]].append(1 + int(np.count_nonzero(np.diff(r[a:b]))))
    head = "| phase \\ state | " + " | ".join(str(k) for k in states) + " | segments per occurrence |"
    rows = [head, "|" + "---|" * (states.size + 2)]
    for p in phases:
        counts = " | ".join(str(int(np.count_nonzero((ph == p) & (st == k)))) for k in states)
        rows.append(f"| {p} | {counts} | {np.mean(cuts[p]):.1f} |")
    return "\n".join(rows)


def parse_overrides(items: list[str]) -> dict:
    """``FIELD=VALUE`` strings -> HSMMConfig overrides (values as Python literals, else strings)."""
    out = {}
    for item in items:
        field, value = item.split("=", 1)
        try:
            out[field] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[field] = value
    return out


def main() -> None:
    import warnings

    from bayeskino import hsmm
    from bayeskino.containers.hsmm import HSMMConfig

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", action="append", help="data set (repeatable; default: all)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="HSMMConfig override")
    parser.add_argument("--chains", type=int, default=2)
    parser.add_argument("--warmup", type=int, default=100)
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--key", type=int, default=0)
    parser.add_argument("--no-split-merge", action="store_true")
    parser.add_argument("--confusion", action="store_true", help="also print each fit's phase x state table")
    args = parser.parse_args()
    overrides = parse_overrides(args.set)
    config = dataclasses.replace(
        HSMMConfig(num_chains=args.chains, num_warmup=args.warmup, num_samples=args.samples), **overrides
    )
    names = expand(args.data or ["bartender", "lasa", "fender", "peeling", "anchor"])
    print(f"config overrides: {overrides or 'none (the default)'}; {args.chains} chains x ({args.warmup} + "
          f"{args.samples}) sweeps, key {args.key}, split-merge {'off' if args.no_split_merge else 'on'}")  # fmt: skip
    print("| data | accuracy | states | boundary F1 | R-hat ll | R-hat segments | ζ | b | offset sd | fit s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the R-hat columns say what the convergence warning says
                post, truth = fit_one(name, config, key=args.key, split_merge=not args.no_split_merge)
        except (FileNotFoundError, ImportError) as err:
            print(f"| {name} | skipped: {err} |||||||||")
            continue
        s = hsmm.segmentation_scores(list(post.reference_states), truth)
        d = post.diagnostics
        print(f"| {name} | {s.accuracy:.3f} | {s.num_states} | {s.boundary_f1:.2f} | "
              f"{d.get('rhat_log_likelihood', np.nan):.2f} | {d.get('rhat_num_segments', np.nan):.2f} | "
              f"{float(post.config.coarsening):.3f} | {d.get('boundary_concentration', np.nan):.1f} | "
              f"{d.get('offset_scale', post.config.offset_scale if post.config.uses_offsets else np.nan):.2f} | "
              f"{time.perf_counter() - t0:.0f} |", flush=True)  # fmt: skip
        if args.confusion:
            print(f"\n{name}:\n{confusion(list(post.reference_states), truth)}\n", flush=True)


if __name__ == "__main__":
    main()
