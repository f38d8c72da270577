"""Fig. 6: four scenes with two obstacles each — demonstrated (green) and generated (blue) tool paths.

Usage: ``python paper_figures/fig6_plans.py --out DIR [--quick]``. Obstacles are red spheres,
goal points (pick, shake, place, reset) crosses, as in the paper. The stage outputs come from
``bayeskino.pipeline.run`` cached in ``paper_figures/_cache/fig6`` (the first run fits them).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import matplotlib.pyplot as plt
import numpy as np

from bayeskino.viz.plans import PlanPanel, plot_plan_grid

CACHE = Path(__file__).parent / "_cache"


def main(out_dir: str | os.PathLike[str], *, smoke: bool) -> list[Path]:
    """Render the figure into ``out_dir``; ``smoke`` uses the quick pipeline and a PNG only."""
    from bayeskino.chain import ee_pose, gen3_spec
    from bayeskino.containers import SLICE_GOALS, PlannerConfig, Scene
    from bayeskino.demos.task import bartender_task
    from bayeskino.evaluation.protocol import ObstacleProtocol, make_candidate_obstacles, trial_draws, trial_scene
    from bayeskino.pipeline import PipelineConfig, run
    from bayeskino.planning import plan_task
    from bayeskino.robot import make_validity
    from bayeskino.scenes import bartender_table

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = PipelineConfig.quick("fig6") if smoke else PipelineConfig(name="fig6")
    result = run(None, config, seed=0, out_dir=CACHE / config.name, evaluate=False, progress=not smoke)
    spec = gen3_spec()
    demos = result.demos
    geometry = bartender_task(spec)
    named = {k: np.mean(np.asarray(v), axis=0) for k, v in demos.goals.items()} or dict(geometry.goals)
    slices = tuple(result.spaces)
    goals = {s: named[SLICE_GOALS[s]] for s in slices}
    crosses = np.stack([named["bottle"], geometry.shake, named["tray"], named["rest"]])
    start_q = np.mean([d.q[0] for d in demos.demos], axis=0)
    demo_paths = [ee_pose(spec, d.q)[:, :3, 3] for d in demos.demos]
    candidates = make_candidate_obstacles(demos, spec, ObstacleProtocol(), seed=1)
    cfg = PlannerConfig(max_iterations=600 if smoke else 2000, time_limit_s=30.0)
    base = Scene((), bartender_table(), "bartender")
    panels = []
    for trial, (idx, pseed) in enumerate(trial_draws(len(candidates), 40, seed=3)):
        scene = trial_scene(base, candidates, idx)
        is_valid, check_motion, ee_position = make_validity(spec, scene, margin=0.01, step=cfg.waypoint_step)
        tp = plan_task(start_q, goals, result.spaces, result.libraries, is_valid=is_valid, check_motion=check_motion,
                       ee_position=ee_position, config=cfg, seed=pseed, tolerance=0.05, slices=slices)  # fmt: skip
        if not tp.success and not (smoke and trial >= 3):
            continue  # the paper shows successful runs; smoke mode draws whatever it has
        panels.append(
            PlanPanel(
                [ee_position(p.q) for p in tp.plans],
                demo_paths,
                spheres=candidates[idx],
                goals=crosses,
                title=f"({'abcd'[len(panels)]}) scene {trial}" + ("" if tp.success else " (failed)"),
            )
        )
        if len(panels) == 4:
            break
    fig = plot_plan_grid(panels)
    written = [out / "fig6_plans.png"]
    fig.savefig(written[0], dpi=80 if smoke else 200, bbox_inches="tight")
    if not smoke:
        written.append(out / "fig6_plans.pdf")
        fig.savefig(written[1], bbox_inches="tight")
    plt.close(fig)
    return written


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="paper_figures/out")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    for p in main(a.out, smoke=a.quick):
        print(p)
