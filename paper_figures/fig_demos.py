"""The bartender demonstrations: joint angles coloured by ground-truth phase, tool paths in 3-D.

Usage: ``python paper_figures/fig_demos.py --out DIR [--quick]``. Writes ``fig_demos.png``
(and ``fig_demos.pdf`` unless ``--quick``). Uses the demonstrations cached in
``paper_figures/_cache/demos.npz`` when that file exists, else generates them (seed 0).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib.pyplot as plt
import numpy as np

from bayeskino.containers.demos import DemoSet
from bayeskino.demos import make_bartender_demos
from bayeskino.kinematics import ee_pose, fk, gen3_spec
from bayeskino.viz.demos import plot_demos_figure

CACHE = Path(__file__).parent / "_cache" / "demos.npz"


def main(out_dir: str | os.PathLike[str], *, smoke: bool) -> list[Path]:
    """Render the figure into ``out_dir``; ``smoke`` writes a low-resolution PNG only."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demos = DemoSet.load(str(CACHE)) if CACHE.is_file() else make_bartender_demos(5, seed=0)
    spec = gen3_spec()
    paths = [ee_pose(spec, d.q)[:, :3, 3] for d in demos.demos]
    # Stick figures of the first demonstration's arm: at rest and grasping the bottle.
    d0 = demos.demos[0]
    picks = [0, int(np.flatnonzero(d0.phase == demos.phase_names.index("grasp"))[-1])]
    arms = list(fk(spec, d0.q[picks])[:, : spec.num_joints + 3, :3, 3])
    fig = plot_demos_figure(demos, paths, arms=arms)
    written = [out / "fig_demos.png"]
    fig.savefig(written[0], dpi=90 if smoke else 200, bbox_inches="tight")
    if not smoke:
        written.append(out / "fig_demos.pdf")
        fig.savefig(written[1], bbox_inches="tight")
    plt.close(fig)
    return written


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="paper_figures/out", help="output folder")
    parser.add_argument("--quick", action="store_true", help="smoke mode: low-resolution PNG only")
    args = parser.parse_args()
    for p in main(args.out, smoke=args.quick):
        print(p)
