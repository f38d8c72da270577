"""Fig. 5: generated variants of four primitive types in the workspace, demonstrations in cyan.

Usage: ``python paper_figures/fig5_primitives.py --out DIR [--smoke]``. The libraries are built
from the ground-truth segmentation of the synthetic demos (so the figure shows the primitives
stage alone) and cached in ``paper_figures/_cache/fig5`` (git-ignored; keyed by the settings and
the code, :func:`bayeskino.pipeline.cache_key`). End-effector paths are
the tool-frame positions by FK (:mod:`bayeskino.kinematics`), each variant started at the mean start
posture of its type's instances.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np

CACHE = Path(__file__).parent / "_cache" / "fig5"
#: (title, slice, ground-truth phase) of the four panels, as in the paper.
PANELS = (
    ("picking (reach)", "pick", "reach"),
    ("shaking", "place", "shake"),
    ("placing (carry to the tray)", "place", "carry"),
    ("resetting", "reset", "reset"),
)


def main(out_dir: str | os.PathLike[str], *, smoke: bool) -> list[Path]:
    """Render the figure into ``out_dir``; ``smoke`` trains tiny networks and writes a PNG only."""
    from dataclasses import replace

    import torch

    from bayeskino.containers import CNMPConfig, PrimitiveLibrary
    from bayeskino.demos import make_bartender_demos
    from bayeskino.io import content_hash, load, save
    from bayeskino.kinematics import ee_pose, gen3_spec
    from bayeskino.pipeline import cache_key
    from bayeskino.primitives import build_library, extract, posterior_from_labels
    from bayeskino.viz.primitives import PrimitivePanel, plot_primitives

    torch.set_num_threads(1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demos = make_bartender_demos(5, seed=0)
    spec = gen3_spec()
    config = replace(CNMPConfig(), steps=20, num_phase=60) if smoke else CNMPConfig()
    cache = CACHE / ("smoke" if smoke else "full")
    cache.mkdir(parents=True, exist_ok=True)
    libraries: dict[str, PrimitiveLibrary] = {}
    demos_hash = content_hash(demos)
    for sl in sorted({p[1] for p in PANELS}):
        # keyed like the pipeline's stages: an edit of the CNMP code trains the libraries anew
        path = cache / f"library_{sl}-{cache_key(('library',), 'fig5', demos_hash, sl, config, 0)}.npz"
        if path.is_file():
            libraries[sl] = load(path, PrimitiveLibrary)
        else:
            post = posterior_from_labels(demos, sl)
            libraries[sl] = build_library(demos, post, config, seed=0, progress=not smoke)
            save(libraries[sl], path)
    panels = []
    for title, sl, phase in PANELS:
        state = demos.phase_names.index(phase)
        lib = libraries[sl]
        inst = [i for i in extract(demos, posterior_from_labels(demos, sl)) if i.state == state]
        q0 = np.mean([i.q0 for i in inst], axis=0)
        variants = lib.variants_of(state)
        panels.append(
            PrimitivePanel(
                title=title,
                variant_paths=[ee_pose(spec, q0 + v.dq)[:, :3, 3] for v in variants],
                instance_paths=[ee_pose(spec, i.q0 + i.dq)[:, :3, 3] for i in inst],
                scores=np.array([v.score for v in variants]),
            )
        )
    fig = plot_primitives(panels)
    written = []
    for ext in ("png",) if smoke else ("png", "pdf"):
        p = out / f"fig5_primitives.{ext}"
        fig.savefig(p, dpi=150)
        written.append(p)
    return written


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="paper_figures/out")
    ap.add_argument("--smoke", action="store_true")
    a = ap.parse_args()
    for p in main(a.out, smoke=a.smoke):
        print(p)
