"""HSMM sampler diagnostics: trace and rank plots of label-invariant and relabelled quantities.

Usage: ``python paper_figures/fig_hsmm_diagnostics.py --out DIR [--quick] [--anchor SEED]``.
Fits the anchor data set (``../shared/data/hsmm_anchor``) when ``--anchor`` is given, else the
bartender ``place`` slice; writes ``fig_hsmm_diagnostics.png`` and prints the arviz summary.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import matplotlib.pyplot as plt
import numpy as np

from bayeskino.containers.hsmm import HSMMConfig

ANCHOR = Path(__file__).resolve().parents[2] / "shared" / "data" / "hsmm_anchor"


def main(out_dir: str | os.PathLike[str], *, smoke: bool, anchor: int | None = None) -> list[Path]:
    """Fit, then draw trace + rank plots; returns the written paths."""
    from bayeskino import hsmm
    from bayeskino.hsmm.arviz import posterior_variables
    from bayeskino.viz.hsmm import plot_trace_rank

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
    variables, _, _ = posterior_variables(post)
    scalars = {k: v for k, v in variables.items() if v.ndim == 2}
    dm = variables["duration_mean"]
    for j in range(min(3, dm.shape[-1])):
        scalars[f"duration_mean[{post.used_states[j]}]"] = dm[..., j]
    fig = plot_trace_rank(scalars)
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
