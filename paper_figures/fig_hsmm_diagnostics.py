"""HSMM sampler diagnostics: trace and rank plots of label-invariant and relabelled quantities.

Usage: ``python paper_figures/fig_hsmm_diagnostics.py --out DIR [--quick] [--anchor SEED]``.
Fits the anchor data set (``../shared/data/hsmm_anchor``) when ``--anchor`` is given, else the
bartender ``place`` slice; writes ``fig_hsmm_diagnostics.png`` and prints the arviz summary.
The panels are arviz's: ``arviz.plot_trace`` (per-chain density and trace) and
``arviz.plot_rank`` (rank histograms per chain, Vehtari et al. 2021) of ``hsmm.to_inference_data``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import warnings
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import matplotlib.pyplot as plt
import numpy as np

from bayeskino.containers.hsmm import HSMMConfig

ANCHOR = Path(__file__).resolve().parents[2] / "shared" / "data" / "hsmm_anchor"


def plot_diagnostics(idata, var_names: list[str], coords: dict[str, list[int]]) -> plt.Figure:
    """Density and trace (arviz.plot_trace) beside rank histograms (arviz.plot_rank), one row per scalar.

    Args:
        idata: ``hsmm.to_inference_data(posterior)``.
        var_names: the variables to draw.
        coords: the coordinates to keep (e.g. ``{"state": [...]}`` for ``duration_mean``).

    Returns:
        The figure; uniform rank histograms in every chain indicate mixing.
    """
    import arviz as az

    post = idata.posterior[var_names].sel(coords)
    rows = sum(int(np.prod([post[v].sizes[d] for d in post[v].dims if d not in ("chain", "draw")])) for v in var_names)
    fig, axes = plt.subplots(rows, 3, figsize=(12, 1.9 * rows + 0.4), squeeze=False)
    with warnings.catch_warnings():
        # a constant quantity (the number of used states often is) has a zero-width histogram
        warnings.filterwarnings("ignore", message="(invalid value|divide by zero) encountered", category=RuntimeWarning)
        az.plot_trace(idata, var_names=var_names, coords=coords, compact=False, axes=axes[:, :2], show=False)
        az.plot_rank(idata, var_names=var_names, coords=coords, ax=axes[:, 2], show=False)
    fig.tight_layout()
    return fig


def main(out_dir: str | os.PathLike[str], *, smoke: bool, anchor: int | None = None) -> list[Path]:
    """Fit, then draw trace + rank plots; returns the written paths."""
    from bayeskino import hsmm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = HSMMConfig(num_chains=4, num_warmup=100, num_samples=100)
    if smoke:
        cfg = dataclasses.replace(cfg, num_chains=2, num_warmup=10, num_samples=10)
    if anchor is not None:
        data = np.load(ANCHOR / f"anchor_seed{anchor}.npz")
        post = hsmm.fit_arrays(list(data["X"]), cfg, key=anchor)
    else:
        from bayeskino.demos import make_bartender_demos

        post = hsmm.fit(make_bartender_demos(5, seed=0), cfg, key=0, slice_name="place")
    idata = hsmm.to_inference_data(post)
    scalars = [v for v in ("log_likelihood", "num_segments", "num_used_states") if v in idata.posterior]
    fig = plot_diagnostics(idata, [*scalars, "duration_mean"], {"state": post.used_states[:3].tolist()})
    path = out / "fig_hsmm_diagnostics.png"
    fig.savefig(path, dpi=80 if smoke else 150, bbox_inches="tight")
    plt.close(fig)
    print(hsmm.summary(post).to_string())
    return [path]


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="paper_figures/out")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--anchor", type=int, default=None)
    a = ap.parse_args()
    for p in main(a.out, smoke=a.quick, anchor=a.anchor):
        print(p)
