"""Fig. 2: joint angles of each demonstration over time, background coloured by the inferred state.

Usage: ``python paper_figures/fig2_state_sequences.py --out DIR [--quick]``. One panel file per
task slice (``fig2_<slice>.png``, plus PDF unless ``--quick``), with the ground-truth phases as a
strip along the bottom. Fits the HSMM here (or loads ``_cache/hsmm_<slice>-<key>.npz``, keyed by
the data, the settings and the sampler's code, when present); ``--quick`` draws the quick
pipeline run's fits instead (shared with the tests' smoke run).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).parent))

import matplotlib.pyplot as plt
from _common import CACHE, cached_path, pipeline_result

from bayeskino.containers.hsmm import HSMMConfig, HSMMPosterior
from bayeskino.demos import make_bartender_demos
from bayeskino.io import load, save
from bayeskino.viz.hsmm import plot_state_sequences


def posterior_for(demos, name: str, *, seed: int = 0) -> HSMMPosterior:
    """The default HSMM fit of one slice of ``demos`` (cached in ``_cache/hsmm_<slice>-<key>.npz``)."""
    from bayeskino import hsmm
    from bayeskino.io import content_hash

    path = cached_path(f"hsmm_{name}", ("hsmm",), content_hash(demos), HSMMConfig(), seed)
    if path.is_file():
        return load(path, HSMMPosterior)
    post = hsmm.fit(demos, HSMMConfig(), key=seed, slice_name=name)
    CACHE.mkdir(exist_ok=True)
    save(post, path)
    return post


def main(out_dir: str | os.PathLike[str], *, smoke: bool) -> list[Path]:
    """Render one state-sequence figure per slice into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if smoke:
        quick = pipeline_result(smoke=True)
        demos, posteriors = quick.demos, quick.posteriors
    else:
        demos, posteriors = make_bartender_demos(5, seed=0), None
    written = []
    for name in demos.slices:
        post = posteriors[name] if posteriors is not None else posterior_for(demos, name)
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
    ap.add_argument("--quick", action="store_true", help="smoke mode: the quick pipeline's fits, PNG only")
    a = ap.parse_args()
    for p in main(a.out, smoke=a.quick):
        print(p)
