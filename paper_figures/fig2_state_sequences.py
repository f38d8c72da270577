"""Fig. 2: joint angles of each demonstration over time, background coloured by the inferred state.

Usage: ``python paper_figures/fig2_state_sequences.py --out DIR [--quick]``. One panel file per
task slice (``fig2_<slice>.png``, plus PDF unless ``--quick``), with the ground-truth phases as a
strip along the bottom. Fits the HSMM here (or loads ``_cache/hsmm_<slice>.npz`` when present).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import matplotlib.pyplot as plt

from bayeskino.containers.hsmm import HSMMConfig, HSMMPosterior
from bayeskino.demos import make_bartender_demos
from bayeskino.io import load, save
from bayeskino.viz.hsmm import plot_state_sequences

CACHE = Path(__file__).parent / "_cache"


def posterior_for(demos, name: str, *, smoke: bool, seed: int = 0) -> HSMMPosterior:
    from bayeskino import hsmm

    path = CACHE / f"hsmm_{name}{'_smoke' if smoke else ''}.npz"
    if path.is_file():
        return load(path, HSMMPosterior)
    cfg = HSMMConfig()
    if smoke:
        cfg = dataclasses.replace(cfg, num_chains=1, num_warmup=20, num_samples=5)
    post = hsmm.fit(demos, cfg, key=seed, slice_name=name)
    CACHE.mkdir(exist_ok=True)
    save(post, path)
    return post


def main(out_dir: str | os.PathLike[str], *, smoke: bool) -> list[Path]:
    """Render one state-sequence figure per slice into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demos = make_bartender_demos(5, seed=0)
    written = []
    for name in demos.slices:
        post = posterior_for(demos, name, smoke=smoke)
        parts = demos.slice_arrays(name)
        truth = [d.phase[a:b] for d, (a, b) in zip(demos.demos, demos.slices[name])]
        fig = plot_state_sequences(post, [p[0] for p in parts], [p[1] for p in parts], truth=truth)
        for ext in ("png",) if smoke else ("png", "pdf"):
            path = out / f"fig2_{name}.{ext}"
            fig.savefig(path, dpi=80 if smoke else 200, bbox_inches="tight")
            written.append(path)
        plt.close(fig)
    return written


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="paper_figures/out")
    ap.add_argument("--quick", action="store_true", help="smoke mode: tiny fits, PNG only")
    a = ap.parse_args()
    for p in main(a.out, smoke=a.quick):
        print(p)
