"""Which emission model makes the true segmentation the best one? Collapsed scores, no sampler.

Run: ``python benchmarks/hsmm_segment_score.py --seed 0 --model ar1 --model seg:5:0.9`` (bartender
slices of ``make_bartender_demos(5, seed)``) or ``--lasa`` (three LASA shapes chained, as
``tests/test_lasa.py``); ``--fit`` also fits the AR(1) HSMM (as ``hsmm_truth_score.py``) and scores
its reference segmentation.

For every slice it scores the ground-truth labelling and alternatives built from it -- each phase
split at the midpoint of its segments (``split<k>``), each phase of a group of demonstrations
moved to a state of its own (``demos<k>:<group>``), each pair of phases merged (``merge<jk>``) --
by the collapsed emission marginal (conjugate MNIW, exact) plus the structure score of
:meth:`bayeskino.hsmm.moves.SplitMerge.structure_score`, and prints ``truth - alternative`` for the
worst alternative (and the AR fit's reference): all positive means the model prefers the truth.

Models (``--model``, repeatable; prior ``ar_prior_precision`` / ``ar_noise_scale`` via ``--lam``,
``--psi``):

- ``ar1``: the AR(1) emissions of ``HSMMConfig(ar_order=1)`` (random-walk prior mean).
- ``seg:K:RHO[:OMEGA:R]``: segmental regression, ``y_t - rho y_{t-1} = B_k x_{d,tau} + e`` with
  Legendre polynomials of degree <= K in the normalised segment phase (as
  ``HSMMConfig(emission="segmental")``, K = 5, rho = 0.9 there); with OMEGA > 0 each segment
  also gets random coefficients ``b ~ MN(0, OMEGA I, Sigma_k)`` on its first R regressors
  (offset, slope), integrated out (segment rows whitened by ``I + OMEGA X_r X_r^T``).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
from scipy.linalg import solve_triangular
from scipy.special import multigammaln

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm.gibbs import HSMMGibbs
from bayeskino.hsmm.moves import SplitMerge


def _runs(lab: np.ndarray) -> list[tuple[int, int, int]]:
    start = np.r_[0, np.flatnonzero(np.diff(lab)) + 1]
    return [(int(a), int(b), int(lab[a])) for a, b in zip(start, np.r_[start[1:], lab.size], strict=True)]


def _design(x: np.ndarray, a: int, b: int, model: tuple) -> tuple[np.ndarray, np.ndarray, float]:
    """(X, Y, log|R|) of the segment [a, b) of sequence x under ``model``."""
    if model[0] == "ar1":
        a0 = max(a, 1)  # the first frame of a sequence is conditioned on
        return np.column_stack([x[a0 - 1 : b - 1], np.ones(b - a0)]), x[a0:b] - x[a0 - 1 : b - 1], 0.0
    _, degree, rho, omega, r = model
    d = b - a
    tau = np.arange(-1, d, dtype=float)
    phi = np.polynomial.legendre.legvander(2 * (tau + 0.5) / d - 1, degree)
    xr = phi[1:] - rho * phi[:-1]
    y = x[a:b] - rho * np.vstack([x[max(a - 1, 0)][None], x[a : b - 1]])
    if omega <= 0:
        return xr, y, 0.0
    chol = np.linalg.cholesky(np.eye(d) + omega * xr[:, :r] @ xr[:, :r].T)
    return (
        solve_triangular(chol, xr, lower=True),
        solve_triangular(chol, y, lower=True),
        2.0 * float(np.log(np.diag(chol)).sum()),
    )


def _mniw_evidence(xr: np.ndarray, y: np.ndarray, lam: float, nu0: float, psi_s: float) -> float:
    """log p(Y | X) under Sigma ~ IW(nu0, psi_s I), B | Sigma ~ MN(0, Sigma, (lam I)^{-1})."""
    n, p = xr.shape
    f = y.shape[1]
    k = lam * np.eye(p) + xr.T @ xr
    xy = xr.T @ y
    psi = psi_s * np.eye(f) + y.T @ y - xy.T @ np.linalg.solve(k, xy)
    nun = nu0 + n
    return float(
        -0.5 * n * f * math.log(math.pi)
        + 0.5 * f * (p * math.log(lam) - np.linalg.slogdet(k)[1])
        + 0.5 * nu0 * f * math.log(psi_s)
        - 0.5 * nun * np.linalg.slogdet(psi)[1]
        + multigammaln(0.5 * nun, f)
        - multigammaln(0.5 * nu0, f)
    )


def emission_score(xs: list[np.ndarray], labels: list[np.ndarray], model: tuple, lam: float, psi: float) -> float:
    """Collapsed emission log marginal (nats) of per-sequence labels under ``model``."""
    f = xs[0].shape[1]
    nu0 = f + HSMMConfig().niw_nu0_extra
    psi_s = psi * (nu0 - f - 1.0)
    per: dict[int, list] = {}
    total = 0.0
    for x, lab in zip(xs, labels, strict=True):
        for a, b, k in _runs(lab):
            if model[0] == "ar1" and b <= max(a, 1):
                continue
            xr, y, logdet_r = _design(x, a, b, model)
            total -= 0.5 * f * logdet_r
            per.setdefault(k, []).append((xr, y))
    for parts in per.values():
        total += _mniw_evidence(np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts]), lam, nu0, psi_s)
    return total


def alternatives(truth: list[np.ndarray]) -> dict[str, list[np.ndarray]]:
    """Labellings near the truth: splits, demonstration-group splits and merges of phases."""
    ids = np.unique(np.concatenate(truth))
    new = int(ids.max()) + 1
    out = {}
    for k in ids:
        lab = []
        for t in truth:
            t = t.copy()
            for a, b, s in _runs(t):
                if s == k:
                    t[(a + b) // 2 : b] = new
            lab.append(t)
        out[f"split{k}"] = lab
        for r in range(1, len(truth) // 2 + 1):
            for grp in itertools.combinations(range(len(truth)), r):
                name = f"demos{k}:{''.join(map(str, grp))}"
                out[name] = [np.where(t == k, new, t) if i in grp else t for i, t in enumerate(truth)]
    for j, k in itertools.combinations(ids, 2):
        out[f"merge{j}{k}"] = [np.where(t == k, j, t) for t in truth]
    return out


def _parse(spec: str) -> tuple:
    if spec == "ar1":
        return ("ar1",)
    parts = spec.split(":")
    if parts[0] != "seg" or len(parts) not in (3, 5):
        raise SystemExit(f"--model {spec!r}: use ar1 or seg:K:RHO[:OMEGA:R]")
    omega, r = (float(parts[3]), int(parts[4])) if len(parts) == 5 else (0.0, 0)
    return ("seg", int(parts[1]), float(parts[2]), omega, r)


def _jobs(args: argparse.Namespace) -> list[tuple[str, list, list, HSMMConfig, dict]]:
    if args.lasa:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from test_lasa import SHAPES, chained_sequences

        feats, labels = chained_sequences(SHAPES[:3])
        fit = dict(max_states=8, max_duration=120, num_chains=1, num_warmup=60, num_samples=30)
        return [("lasa", feats, labels, HSMMConfig(ar_order=1, **fit), {"key": 0})]
    from bayeskino.demos import make_bartender_demos
    from bayeskino.hsmm.fit import demo_features

    demos = make_bartender_demos(5, seed=args.seed)
    out = []
    for i, name in enumerate(demos.slices):
        feats, _, _ = demo_features(demos, HSMMConfig(), name)
        truth = [d.phase[a:b] for d, (a, b) in zip(demos.demos, demos.slices[name], strict=True)]
        out.append(
            (name, feats, truth, HSMMConfig(ar_order=1, num_chains=2, num_warmup=60, num_samples=20), {"key": i})
        )
    return out


def _report(
    name: str, feats: list, truth: list, cfg: HSMMConfig, kw: dict, models: list, args: argparse.Namespace
) -> str:
    """One slice's line: truth - worst alternative (and - the AR fit's reference) per model."""
    allx = np.concatenate(feats)
    sd = np.where(allx.std(0) > 1e-9, allx.std(0), 1.0)
    xs = [(f - allx.mean(0)) / sd for f in feats]
    ids = np.unique(np.concatenate(truth))
    truth = [np.searchsorted(ids, t) for t in truth]
    lengths = np.array([x.shape[0] for x in xs])
    pad = np.zeros((len(xs), lengths.max(), xs[0].shape[1]))
    for i, x in enumerate(xs):
        pad[i, : x.shape[0]] = x
    scorer = SplitMerge(HSMMGibbs(jnp.asarray(pad, jnp.float32), jnp.asarray(lengths), cfg))
    alts = alternatives(truth)
    if args.fit:
        from bayeskino import hsmm

        alts["REF"] = [np.asarray(r) for r in hsmm.fit_arrays(feats, cfg, split_merge=True, **kw).reference_states]

    def score(lab: list[np.ndarray], model: tuple, lam: float) -> float:
        if any(b - a > cfg.max_duration for t in lab for a, b, _ in _runs(t)):
            return -math.inf  # a segment longer than D_max is impossible
        padded = np.zeros((len(lab), lengths.max()), np.int32)
        for i, t in enumerate(lab):
            padded[i, : t.size] = t
        return emission_score(xs, lab, model, lam, args.psi) + scorer.structure_score(padded)

    line = f"{name:6s}"
    for model in models:
        lam = cfg.ar_prior_precision if model[0] == "ar1" else args.lam
        s_true = score(truth, model, lam)
        diffs = {k: s_true - score(v, model, lam) for k, v in alts.items()}
        worst = min((v, k) for k, v in diffs.items() if k != "REF")
        ref = f" ref {diffs['REF']:+8.1f}" if "REF" in diffs else ""
        line += f" | {':'.join(map(str, model))}:{ref} worst {worst[0]:+8.1f} ({worst[1]})"
    return line


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="bartender demo seed")
    ap.add_argument("--lasa", action="store_true")
    ap.add_argument("--model", action="append", default=[], help="ar1 or seg:K:RHO[:OMEGA:R]")
    ap.add_argument("--lam", type=float, default=0.001, help="coefficient prior precision (segmental models)")
    ap.add_argument("--psi", type=float, default=0.01, help="prior mean noise variance")
    ap.add_argument("--fit", action="store_true", help="also score the AR(1) fit's reference segmentation")
    args = ap.parse_args()
    models = [_parse(m) for m in args.model or ["ar1", "seg:5:0.9"]]
    for job in _jobs(args):
        print(_report(*job, models, args), flush=True)


if __name__ == "__main__":
    main()
