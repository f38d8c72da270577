"""Is a segmentation failure the model's or the sampler's? Collapsed score of the truth vs the fit.

Run: ``python benchmarks/hsmm_truth_score.py --seed 0 --ar-order 1`` (bartender slices) or
``--lasa`` (three LASA shapes chained, as ``tests/test_lasa.py``); ``--set key=value`` overrides
any :class:`HSMMConfig` field (e.g. ``--set ar_structure=paired --set emission=diag``; segmental
emissions: ``--ar-order 0 --set emission=segmental --set float64=True``).

For each slice it fits the HSMM (``fit_arrays`` with the split-merge warm-up), reports the frame
accuracy after one-to-one matching, and scores both the reference segmentation and the
ground-truth labelling by the approximately collapsed joint density of
:meth:`bayeskino.hsmm.moves.SplitMerge.score` (emission marginals exact, structure terms with
plugged-in global weights). ``truth - found > 0``: the sampler missed a better mode (an
inference problem: more chains, other starts, moves); ``< 0``: the model prefers the wrong
segmentation (no sampler fixes it). Also prints the confusion matrix (true phase x state).
"""

from __future__ import annotations

import argparse
import ast
import importlib
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from bayeskino import hsmm
from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.hsmm.gibbs import HSMMGibbs
from bayeskino.hsmm.moves import SplitMerge


def _scaled(seqs: list[np.ndarray], cfg: HSMMConfig, num_joints: int | None) -> list[np.ndarray]:
    """Standardise (T_n, F) sequences over all of them; weight the velocities as ``hsmm.fit`` does.

    ``num_joints``: J of ``[q (J); qd (J)]`` features, or None for features without that layout
    (LASA), which are only standardised.
    """
    allx = np.concatenate(seqs)
    mu, sd = allx.mean(0), allx.std(0)
    sd = np.where(sd > 1e-9, sd, 1.0)
    out = [(s - mu) / sd for s in seqs]
    if num_joints is not None and cfg.features == "q+qd" and cfg.velocity_weight != 1.0:
        for s in out:
            s[:, num_joints:] *= cfg.velocity_weight
    return out


def _padded(seqs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Zero-pad already scaled (T_n, F) sequences to (N, T_max, F); returns it and the (N,) lengths."""
    lengths = np.array([s.shape[0] for s in seqs])
    x = np.zeros((len(seqs), lengths.max(), seqs[0].shape[1]))
    for i, s in enumerate(seqs):
        x[i, : s.shape[0]] = s
    return x, lengths


def _pad(labels: list[np.ndarray], lengths: np.ndarray) -> np.ndarray:
    out = np.zeros((len(labels), lengths.max()), np.int32)
    for i, lab in enumerate(labels):
        out[i, : lab.size] = lab
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="bartender demo seed (LASA: the fit key)")
    ap.add_argument("--ar-order", type=int, default=1)
    ap.add_argument("--lasa", action="store_true")
    ap.add_argument("--set", action="append", default=[], help="HSMMConfig field=value")
    args = ap.parse_args()
    extra = {
        k: ast.literal_eval(v) if v[:1].isdigit() or v[:1] in "-[(" or v in ("True", "False") else v
        for k, v in (s.split("=") for s in args.set)
    }
    # The data must follow the overridden config (features, velocity_weight), not the defaults.
    if args.lasa:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from test_lasa import SHAPES, chained_sequences

        feats, labels = chained_sequences(SHAPES[:3])
        base = dict(max_states=8, max_duration=120, num_chains=1, num_warmup=60, num_samples=30)
        cfg = HSMMConfig(**{**base, "ar_order": args.ar_order, **extra})
        jobs = [("lasa", _scaled(feats, cfg, None), labels, args.seed)]
    else:
        from bayeskino.demos import make_bartender_demos

        demo_features = importlib.import_module("bayeskino.hsmm.fit").demo_features
        base = dict(num_chains=2, num_warmup=60, num_samples=20)
        demos = make_bartender_demos(5, seed=args.seed)
        cfg = HSMMConfig(**{**base, "ar_order": args.ar_order, **extra})
        jobs = []
        for i, name in enumerate(demos.slices):
            feats, _, _ = demo_features(demos, cfg, name)
            feats = _scaled(feats, cfg, demos.num_joints)
            truth = [d.phase[a:b] for d, (a, b) in zip(demos.demos, demos.slices[name], strict=True)]
            jobs.append((name, feats, truth, i))
    print(f"features={cfg.features} velocity_weight={cfg.velocity_weight} ar_order={cfg.ar_order}", flush=True)
    for name, feats, truth, key in jobs:
        post = hsmm.fit_arrays(feats, cfg, key=key, split_merge=True, standardise=False)
        x, lengths = _padded(feats)
        scorer = SplitMerge(HSMMGibbs(jnp.asarray(x, jnp.float32), jnp.asarray(lengths), cfg))
        ids = np.unique(np.concatenate(truth))
        true_lab = [np.searchsorted(ids, t) for t in truth]
        s_true = scorer.score(_pad(true_lab, lengths))
        s_found = scorer.score(_pad(list(post.reference_states), lengths))
        acc = hsmm.frame_accuracy(list(post.reference_states), truth)
        ref = np.concatenate(post.reference_states)
        conf = np.zeros((ids.size, ref.max() + 1), int)
        np.add.at(conf, (np.concatenate(true_lab), ref), 1)
        print(
            f"{name}: accuracy {acc:.3f}, {post.used_states.size} states, truth - found {s_true - s_found:+.1f} nats",
            flush=True,
        )
        print(conf, flush=True)


if __name__ == "__main__":
    main()
