"""Fig. 6: four scenes with two obstacles each — demonstrated (green) and generated (blue) tool paths.

Usage: ``python paper_figures/fig6_plans.py --out DIR [--quick]``. Obstacles are red spheres,
goal points (pick, shake, place, reset) crosses, as in the paper. The scenes are the first
successful evaluation trials of the pipeline run (``_common.pipeline_result``), re-planned
with their own seeds. Also saves the timed plan of panel (b) for Fig. 7
(``_cache/fig7_trajectory.npz``).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _common import CACHE, pipeline_result


def main(out_dir: str | os.PathLike[str], *, smoke: bool) -> list[Path]:
    """Render the figure into ``out_dir``; ``smoke`` uses the quick pipeline and a PNG only."""
    from bayeskino.figures import figure_plans

    result = pipeline_result(smoke=smoke)
    return figure_plans(
        result.demos, result.spaces, result.libraries, result.trials, result.config.planner, out_dir,
        dpi=80 if smoke else 200, pdf=not smoke, posteriors=result.posteriors,
        trajectory_out=CACHE / "fig7_trajectory.npz", shake_route=result.config.evaluation.shake_route,
    )  # fmt: skip


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="paper_figures/out", help="output folder")
    ap.add_argument("--quick", action="store_true", help="smoke mode: quick pipeline, low-resolution PNG")
    a = ap.parse_args()
    for p in main(a.out, smoke=a.quick):
        print(p)
