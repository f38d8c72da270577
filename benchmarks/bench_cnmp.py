"""CNMP library stage: time and held-out quality, before (a git revision) vs after (this tree).

Each measurement runs in a fresh subprocess (``--worker``) so the two code versions never
share a process; "before" imports ``bayeskino`` from ``git archive REV`` unpacked in a temp
folder, "after" from this working tree. Runs alternate before/after ``--repeat`` times, so
both see the same machine load (``/proc/loadavg`` is printed with every row).

Per run:

- ``build_library`` of the three bartender slices with the default ``CNMPConfig`` and 20
  variants, seeds as the pipeline derives them (``SeedSequence(seed)``, entry 2, + slice
  index). Segmentation: the ground-truth phase labels by default, or the HSMM posteriors of a
  pipeline run folder with ``--stages runs/default/stages`` (the newest file per slice).
  Torch threads are left at torch's default, as in ``bayeskino run`` (``--threads N`` sets them).
- Leave-one-demonstration-out ``cross_validate`` of every slice (ground-truth segmentation,
  default config): pooled held-out RMSE of the mean (rad), calibrated coverage of the 90/95 %
  intervals, raw 90 % coverage, largest endpoint error. Both versions run it on one torch
  thread (the figures do not depend on it; the old code's run time would).

Usage: ``python benchmarks/bench_cnmp.py [--before REV] [--repeat N] [--stages DIR] [--no-cv]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SLICES = ("pick", "place", "reset")


def _loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except OSError:  # pragma: no cover - not Linux
        return "?"


def _newest(stages: Path, slice_name: str) -> Path:
    files = sorted(stages.glob(f"hsmm-{slice_name}-*.npz"), key=lambda p: p.stat().st_mtime)
    if not files:
        raise SystemExit(f"no hsmm-{slice_name}-*.npz in {stages}; run `bayeskino run` first or drop --stages.")
    return files[-1]


def worker(args: argparse.Namespace) -> None:
    """Measure one code version; print one JSON line."""
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import numpy as np
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    import warnings

    from bayeskino.containers.primitives import CNMPConfig
    from bayeskino.demos import make_bartender_demos
    from bayeskino.primitives import build_library, cross_validate, extract, posterior_from_labels
    from bayeskino.primitives.train import coverage

    warnings.simplefilter("ignore")
    config = CNMPConfig()
    import bayeskino

    out: dict[str, object] = {"load_start": _loadavg(), "code": str(Path(bayeskino.__file__).parent)}
    if args.stages:
        from bayeskino.containers.demos import DemoSet
        from bayeskino.containers.hsmm import HSMMPosterior
        from bayeskino.io import load

        stages = Path(args.stages)
        demo_files = sorted(stages.glob("demos-*.npz"), key=lambda p: p.stat().st_mtime)
        demos = load(demo_files[-1], DemoSet)
        posts = {s: load(_newest(stages, s), HSMMPosterior) for s in SLICES}
    else:
        demos = make_bartender_demos(5, seed=0)
        posts = {s: posterior_from_labels(demos, s) for s in SLICES}
    seeds = np.random.SeedSequence(args.seed).generate_state(8)
    lib_t, types, cal, steps = {}, {}, {}, {}
    for i, s in enumerate(SLICES):
        t0 = time.perf_counter()
        lib = build_library(demos, posts[s], config, seed=int(seeds[2]) + i, num_variants=20, on_few="drop")
        lib_t[s] = time.perf_counter() - t0
        types[s] = len(lib.states)
        cal[s] = float(lib.variance_scale[0])
        steps[s] = lib.calibration.get("steps_run", config.steps)  # absent before early stopping
    out.update(library_s=lib_t, types=types, variance_scale=cal, steps_run=steps, load_lib=_loadavg())
    if not args.no_cv:
        torch.set_num_threads(1)  # both versions: quality does not depend on it, run time does
        gt = make_bartender_demos(5, seed=0)
        zs, zr, err, cv_t, end = [], [], [], 0.0, 0.0
        for s in SLICES:
            t0 = time.perf_counter()
            cv = cross_validate(extract(gt, posterior_from_labels(gt, s)), config, seed=args.seed)
            cv_t += time.perf_counter() - t0
            zs.append(cv.z())
            zr.append(cv.z(calibrated=False))
            err.extend((h.target - h.mean).ravel() for h in cv.held_out)
            end = max(end, max(cv.endpoint_error(k) for k in cv.states))
        cal_cov = coverage(np.concatenate(zs))
        raw_cov = coverage(np.concatenate(zr))
        out.update(
            cv_s=cv_t,
            rmse=float(np.sqrt(np.mean(np.concatenate(err) ** 2))),
            cal90=cal_cov[0.9],
            cal95=cal_cov[0.95],
            raw90=raw_cov[0.9],
            endpoint=end,
            load_end=_loadavg(),
        )
    print("RESULT " + json.dumps(out), flush=True)


def _run(label: str, pythonpath: Path, args: argparse.Namespace) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--seed", str(args.seed)]
    cmd += ["--threads", str(args.threads)] if args.threads else []
    cmd += ["--stages", str(Path(args.stages).resolve())] if args.stages else []
    cmd += ["--no-cv"] if args.no_cv else []
    env = dict(os.environ, PYTHONPATH=str(pythonpath), JAX_PLATFORMS="cpu")
    env.pop("OMP_NUM_THREADS", None)  # as a plain `bayeskino run` sees it
    t0 = time.perf_counter()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=pythonpath, check=False)
    line = [x for x in res.stdout.splitlines() if x.startswith("RESULT ")]
    if res.returncode or not line:
        raise SystemExit(f"{label} worker failed:\n{res.stderr[-3000:]}")
    out = json.loads(line[0][len("RESULT ") :])
    out["wall_s"] = time.perf_counter() - t0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", default="c9b12cd", help="git revision of the 'before' code")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--stages", default="", help="a run's stages folder: use its demos and HSMM posteriors")
    ap.add_argument("--no-cv", action="store_true", help="skip the held-out cross-validation")
    ap.add_argument("--only", choices=("before", "after", "both"), default="both")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp)
        if args.only != "after":
            git = ["git", "archive", args.before, "bayeskino"]
            archive = subprocess.run(git, cwd=ROOT, capture_output=True, check=True)
            subprocess.run(["tar", "-x", "-C", str(old)], input=archive.stdout, check=True)
        versions = {"before": old, "after": ROOT}
        labels = ["before", "after"] if args.only == "both" else [args.only]
        for _ in range(args.repeat):
            for label in labels:
                rows.append((label, _run(label, versions[label], args)))
                print(label, json.dumps(rows[-1][1]), flush=True)
    head = f"{'code':7} {'load':>5} {'pick':>6} {'place':>6} {'reset':>6} {'lib s':>6} {'types':>8} {'steps':>11}"
    if not args.no_cv:
        head += f" {'cv s':>6} {'rmse':>7} {'cal90':>6} {'cal95':>6} {'raw90':>6} {'endpt':>8}"
    seg = args.stages or "ground truth"
    print(f"\nseed {args.seed}, segmentation: {seg}, torch threads {args.threads or 'default'}")
    print(head)
    for label, r in rows:
        lt = r["library_s"]
        line = f"{label:7} {r['load_start']:>5} " + " ".join(f"{lt[s]:6.1f}" for s in SLICES)
        line += f" {sum(lt.values()):6.1f} {'/'.join(str(r['types'][s]) for s in SLICES):>8}"
        line += f" {'/'.join(str(int(r.get('steps_run', {}).get(s, 0))) for s in SLICES):>11}"
        if not args.no_cv:
            line += f" {r['cv_s']:6.1f} {r['rmse']:7.4f} {r['cal90']:6.3f} {r['cal95']:6.3f} {r['raw90']:6.3f}"
            line += f" {r['endpoint']:8.1e}"
        print(line)


if __name__ == "__main__":
    main()
