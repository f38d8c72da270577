"""Posterior durations (issue 19): leave-one-demonstration-out coverage and the shake's frequency.

Part (a), coverage. For each demonstration n of the built-in demos (5) and each task slice, the
HSMM (``PipelineConfig().hsmm``) is fitted to the other four (15 fits). The held-out
demonstration's segments are its segments in the full five-demonstration fit (the pipeline's
own reference segmentation, the one the primitives are cut from): the LOO posterior never saw
them, and no ground truth is used. Their labels are mapped to the LOO fit's labels by the
four shared demonstrations (frame overlap of the two reference segmentations, one-to-one by
``scipy.optimize.linear_sum_assignment``). A state that the LOO fit segments otherwise on the
shared demonstrations (split or merged: not one-to-one with IoU > 1/sqrt 2, the timing's own
agreement rule) is listed as "segmented otherwise" and left out of the coverage: its durations
are those of other segments, so the comparison would test the segmentation, not the durations.
A held-out segment is covered when its duration lies in the central 90 % interval of its
state's posterior predictive duration:

* ``draw``: what ``time_plan(durations="draw")`` samples for a plan of a random draw r, the
  mixture over the draws of p(d | θ_r) truncated to 1..D_max, with the reference-conditional
  predictive for the draws that segment the state otherwise (``timing.segments_agree``);
* ``draws``: the plain mixture over the draws in which the state labels frames;
* ``ref``: the reference-conditional predictive (``durations="sample"``; the censoring-aware
  refit).

The segment that ends a slice is right-censored under the model (``HSMMConfig.censored``): its
observed length is a lower bound, so it is reported apart: ``in`` (inside the interval) and
``ok`` (not contradicted: observed length <= the 95 % quantile).

Part (b), the shake. For seeds 0 and 2 (the cached full runs), every variant of the placing
slice's shaking state(s) is timed alone with a duration from every posterior draw (the
``draw`` rule, and the draws without the agreement rule), and its spectral peak (1 Hz
high-pass, as the trials measure it) is tabulated against the 2-4 Hz band.

Part (c), the trials: ``--trials LABEL=FILE ...`` tabulates saved ``trials-*.npz`` of runs of
the same seed (e.g. ``bayeskino run --seed 0 --methods bayeskino`` with ``--durations draw`` and
``--durations mean``): success, the shake's presence and peak frequency, the task's duration.

Usage: ``python benchmarks/bench_durations.py --stages0 DIR [--stages2 DIR] [--skip-loo]
[--trials LABEL=FILE ...]``, DIR a run's ``stages`` folder (e.g. a copy of
``runs/all0/stages``); the LOO fits take about 30-60 s each on this machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import os
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np
from scipy.optimize import linear_sum_assignment

from bayeskino.containers import DemoSet, HSMMPosterior
from bayeskino.io import load
from bayeskino.timing import duration_pmf, reference_rate_posterior, segments_agree

SLICES = ("pick", "place", "reset")


def _load_stage(stages: str, pattern: str) -> object:
    files = sorted(glob.glob(os.path.join(stages, f"{pattern}-*.npz")), key=os.path.getmtime)
    if not files:
        raise SystemExit(f"no {pattern} artifact in {stages}")
    return load(files[-1])  # the newest (a folder may hold several versions)


def drop_demo(demos: DemoSet, n: int) -> DemoSet:
    """The demonstrations without demonstration ``n`` (slices, goals, ground truth likewise)."""
    keep = [i for i in range(len(demos.demos)) if i != n]
    num = len(demos.demos)

    def sub(v: np.ndarray) -> np.ndarray:
        v = np.asarray(v)
        return v[keep] if v.ndim >= 1 and v.shape[0] == num else v

    return dataclasses.replace(
        demos,
        demos=tuple(demos.demos[i] for i in keep),
        slices={s: tuple(r[i] for i in keep) for s, r in demos.slices.items()},
        goals={k: sub(v) for k, v in demos.goals.items()},
        ground_truth={k: sub(v) for k, v in demos.ground_truth.items()},
    )


def predictive_pmfs(post: HSMMPosterior, state: int) -> dict[str, np.ndarray]:
    """(D_max,) predictive pmfs of ``state``'s duration in samples: ``draw``, ``draws``, ``ref``."""
    d_max = post.config.max_duration
    theta = post.flat("duration_params")[:, state]
    occ = post.occupied().reshape(theta.shape[0], -1)[:, state]
    if not occ.any():
        occ = np.ones_like(occ)
    pmfs = duration_pmf(post.duration_family, theta, d_max)  # (C*D, D_max)
    ref = reference_rate_posterior(post, state)
    if ref is not None:
        lam, w = ref
        keep = w > 1e-12 * w.max()
        ref_pmf = (w[keep] / w[keep].sum()) @ duration_pmf("poisson", lam[keep, None], d_max)
    else:
        ref_pmf = pmfs[occ].mean(0)
    agree = np.array([bool(o) and segments_agree(post, r, state) for r, o in enumerate(occ)])
    draw = np.where(agree[:, None], pmfs, ref_pmf[None, :]).mean(0)
    return {"draw": draw, "draws": pmfs[occ].mean(0), "ref": ref_pmf, "agree": np.array([agree.mean()])}


def interval(pmf: np.ndarray, level: float = 0.9) -> tuple[int, int]:
    """Central ``level`` interval (samples, inclusive) of a pmf over 1..D_max."""
    cdf = np.cumsum(pmf)
    lo = int(np.searchsorted(cdf, (1 - level) / 2) + 1)
    hi = int(np.searchsorted(cdf, 1 - (1 - level) / 2) + 1)
    return lo, hi


def label_map(full: HSMMPosterior, loo: HSMMPosterior, held: int) -> dict[int, int]:
    """Full-fit label -> LOO-fit label, by frame overlap on the shared demonstrations."""
    shared = [i for i in range(full.num_sequences) if i != held]
    k = full.num_states
    overlap = np.zeros((k, k))
    for j, i in enumerate(shared):
        np.add.at(overlap, (full.reference_states[i], loo.reference_states[j]), 1.0)
    rows, cols = linear_sum_assignment(-overlap)
    return {int(a): int(b) for a, b in zip(rows, cols, strict=True) if overlap[a, b] > 0}


def same_segments(full: HSMMPosterior, a: int, loo: HSMMPosterior, b: int, held: int) -> bool:
    """Whether the LOO fit's reference segments of ``b`` are the full fit's of ``a`` on the shared demos.

    The rule of :func:`bayeskino.timing.segments_agree` (one-to-one, IoU > 1/sqrt 2), applied to
    the two reference segmentations: where the LOO fit splits or merges the state, its duration
    posterior is about other segments than the held-out one, and the comparison says nothing
    about calibration.
    """
    from bayeskino.timing import AGREEMENT_IOU

    shared = [i for i in range(full.num_sequences) if i != held]
    ref = [(shared.index(g.demo), g.start, g.stop) for g in full.reference if g.state == a and g.demo != held]
    got = [(g.demo, g.start, g.stop) for g in loo.reference if g.state == b]
    if len(ref) != len(got):
        return False
    for n, x0, x1 in ref:
        best = max(
            (max(0, min(x1, y1) - max(x0, y0)) / (max(x1, y1) - min(x0, y0)) for m, y0, y1 in got if m == n),
            default=0.0,
        )
        if best <= AGREEMENT_IOU:
            return False
    return True


def loo_coverage(demos: DemoSet, fulls: dict[str, HSMMPosterior], config: object, seed: int, cache: str | None) -> None:
    """Part (a): the 15 LOO fits (saved to / read from ``cache``) and the coverage table."""
    from bayeskino import hsmm
    from bayeskino.io import save

    rows = []
    for s in SLICES:
        full = fulls[s]
        for n in range(len(demos.demos)):
            t0 = time.perf_counter()
            path = os.path.join(cache, f"loo-{s}-{n}.npz") if cache else None
            if path and os.path.exists(path):
                loo = load(path)
            else:
                loo = hsmm.fit(drop_demo(demos, n), config, key=seed + 1000 * n, slice_name=s)
                if path:
                    os.makedirs(cache, exist_ok=True)
                    save(loo, path)
            fit_s = time.perf_counter() - t0
            mapping = label_map(full, loo, n)
            seq_len = full.reference_states[n].size
            for g in full.reference:
                if g.demo != n:
                    continue
                d = g.stop - g.start
                cens = bool(full.config.censored and g.stop >= seq_len)
                b = mapping.get(g.state)
                if b is None or not same_segments(full, g.state, loo, b, n):
                    rows.append((s, n, g.state, -1 if b is None else b, d, cens, None, fit_s))
                    continue
                pm = predictive_pmfs(loo, b)
                rows.append((s, n, g.state, b, d, cens, pm, fit_s))
            print(f"  fitted {s} without demo {n} in {fit_s:.0f} s", flush=True)

    kinds = ("draw", "draws", "ref")
    print("\nHeld-out segments (samples of 0.02 s): state full->LOO, duration, 90 % intervals")
    print("| slice | demo | state | LOO state | d | censored | draw 90 % | draws 90 % | ref 90 % | agreeing draws |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for s, n, a, b, d, cens, pm, _ in rows:
        if pm is None:
            why = "unmapped" if b < 0 else f"{b}: segmented otherwise"
            print(f"| {s} | {n} | {a} | {why} | {d} | {'yes' if cens else ''} | | | | |")
            continue
        iv = {k: interval(pm[k]) for k in kinds}
        print(
            f"| {s} | {n} | {a} | {b} | {d} | {'yes' if cens else ''} | "
            + " | ".join(f"[{iv[k][0]}, {iv[k][1]}]" for k in kinds)
            + f" | {pm['agree'][0]:.2f} |"
        )

    print("\nCoverage of the 90 % intervals (target 85-95 %), complete segments; censored apart")
    print("| slice | complete | draw | draws | ref | censored | draw in / ok | ref in / ok | segmented otherwise |")
    print("|---|---|---|---|---|---|---|---|---|")
    for s in (*SLICES, "pooled"):
        other = sum(r[6] is None for r in rows if s == "pooled" or r[0] == s)
        sel = [r for r in rows if r[6] is not None and (s == "pooled" or r[0] == s)]
        comp = [r for r in sel if not r[5]]
        cen = [r for r in sel if r[5]]

        def cov(rr: list, k: str) -> str:
            if not rr:
                return "—"
            hits = [interval(r[6][k])[0] <= r[4] <= interval(r[6][k])[1] for r in rr]
            return f"{100 * np.mean(hits):.0f} % ({sum(hits)}/{len(hits)})"

        def cen_cov(rr: list, k: str) -> str:
            if not rr:
                return "—"
            inside = sum(interval(r[6][k])[0] <= r[4] <= interval(r[6][k])[1] for r in rr)
            ok = sum(r[4] <= interval(r[6][k])[1] for r in rr)
            return f"{inside}/{len(rr)} / {ok}/{len(rr)}"

        print(
            f"| {s} | {len(comp)} | {cov(comp, 'draw')} | {cov(comp, 'draws')} | {cov(comp, 'ref')} | {len(cen)} | "
            f"{cen_cov(cen, 'draw')} | {cen_cov(cen, 'ref')} | {other} |"
        )


def shake_peaks(stages: str, label: str) -> None:
    """Part (b): spectral peaks of the shaking variants timed with every draw's duration."""
    from bayeskino.evaluation.metrics import SHAKE_BAND_HZ, SHAKE_HIGHPASS_HZ, spectral_peak
    from bayeskino.evaluation.run import find_shake_states

    demos = _load_stage(stages, "demos")
    post = _load_stage(stages, "hsmm-place")
    lib = _load_stage(stages, "library-place")
    states, _ = find_shake_states(demos, post)
    rate = 100.0
    for s in states:
        variants = lib.variants_of(s)
        theta = post.flat("duration_params")[:, s]
        occ = post.occupied().reshape(theta.shape[0], -1)[:, s]
        agree = np.array([bool(o) and segments_agree(post, r, s) for r, o in enumerate(occ)])
        ref = [g.stop - g.start for g in post.reference if g.state == s]
        means = post.duration_mean().reshape(-1, post.num_states)[:, s]
        lam, w = reference_rate_posterior(post, s) or (np.array([np.nan]), np.array([1.0]))
        ref_mean = 1 + float(np.sum(lam * w))
        rng = np.random.default_rng(0)
        out = {"draw": [], "draws": []}
        for r in np.flatnonzero(occ):
            pmf = duration_pmf(post.duration_family, theta[r], post.config.max_duration)
            d_draw = 1 + rng.choice(pmf.size, p=pmf)
            if agree[r]:
                d_rule = d_draw
            else:
                lam_i = lam[rng.choice(lam.size, p=w)]
                d_rule = 1 + rng.choice(pmf.size, p=duration_pmf("poisson", np.array([lam_i]), pmf.size))
            v = variants[int(rng.integers(len(variants)))]
            for k, d in (("draw", d_rule), ("draws", d_draw)):
                n = max(16, round(float(d) * post.dt * rate))
                grid = np.linspace(0, 1, v.dq.shape[0])
                q = np.stack([np.interp(np.linspace(0, 1, n), grid, v.dq[:, j]) for j in range(v.dq.shape[1])], 1)
                out[k].append(spectral_peak(q, rate, min_hz=SHAKE_HIGHPASS_HZ, highpass_hz=SHAKE_HIGHPASS_HZ))
        cells = []
        for k in ("draw", "draws"):
            pk = np.array(out[k])
            share = 100 * np.mean((pk >= SHAKE_BAND_HZ[0]) & (pk <= SHAKE_BAND_HZ[1]))
            cells.append(f"{np.percentile(pk, 5):.2f}-{np.percentile(pk, 95):.2f} ({share:.0f} %)")
        print(
            f"| {label} | {s} | {np.mean(ref):.0f} | {ref_mean:.0f} | {np.median(means[occ]):.0f} | "
            f"{agree[occ].mean():.2f} | " + " | ".join(cells) + " |"
        )


def trials_table(runs: list[str]) -> None:
    """Part (c): success, shake kept and shake peak of the bayeskino method of saved trial runs (LABEL=FILE)."""
    from bayeskino.evaluation.metrics import SHAKE_BAND_HZ

    print("\nTrials (method bayeskino): success, shake peak of the timed placing trajectory, task duration")
    print("| run | durations | success | shake kept | peak Hz min/med/max | in 2-4 Hz | median s |")
    print("|---|---|---|---|---|---|---|")
    for item in runs:
        label, _, path = item.partition("=")
        tr = load(path)
        rs = [r for r in tr.results if r.method == "bayeskino"]
        pk = np.array([r.shake_peak_hz for r in rs if np.isfinite(r.shake_peak_hz)])
        inband = np.mean((pk >= SHAKE_BAND_HZ[0]) & (pk <= SHAKE_BAND_HZ[1])) if pk.size else float("nan")
        dur = np.array([r.duration_s for r in rs if np.isfinite(r.duration_s)])
        print(
            f"| {label} | {tr.config.get('durations', 'mean (before issue 19)')} | "
            f"{sum(r.success for r in rs)}/{len(rs)} | {np.mean([r.shake_present for r in rs]):.0%} | "
            f"{pk.min():.2f} / {np.median(pk):.2f} / {pk.max():.2f} | {inband:.0%} ({pk.size}) | {np.median(dur):.1f} |"
        )


def main() -> None:
    """Print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stages0", required=True, help="stages folder of the seed-0 run")
    ap.add_argument("--stages2", default=None, help="stages folder of the seed-2 run (shake table only)")
    ap.add_argument("--skip-loo", action="store_true", help="only the shake table")
    ap.add_argument("--trials", nargs="*", default=[], help="LABEL=trials-*.npz of runs to compare")
    ap.add_argument("--loo-cache", default=None, help="folder to save / reuse the 15 LOO fits")
    args = ap.parse_args()
    if args.trials:
        trials_table(args.trials)
    print("Shake variants timed alone with each posterior draw's duration (peak, 5-95 % of draws; share in 2-4 Hz)")
    print("| demos | shake state | reference mean d | ref-refit mean d | draws' median mean d | agreeing draws | "
          "draw rule: peak Hz | draws, no rule: peak Hz |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    shake_peaks(args.stages0, "seed 0")
    if args.stages2:
        shake_peaks(args.stages2, "seed 2")
    if args.skip_loo:
        return
    from bayeskino.pipeline import PipelineConfig

    demos = _load_stage(args.stages0, "demos")
    fulls = {s: _load_stage(args.stages0, f"hsmm-{s}") for s in SLICES}
    loo_coverage(demos, fulls, PipelineConfig().hsmm, seed=0, cache=args.loo_cache)


if __name__ == "__main__":
    main()
