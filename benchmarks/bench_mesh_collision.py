"""Mesh obstacles: the numpy capsule-mesh kernels vs python-fcl, and vs the same shelf as analytic boxes.

Run: ``python benchmarks/bench_mesh_collision.py [--n 5000]`` (about a minute on one core).
Scenes (no table, no self pairs, so only the obstacle differs): a shelf of five boxes as one
mesh (60 triangles) and as five analytic boxes; a revolved jug (640 triangles, 0.54 m tall).
Configurations are uniform within the Gen3's limits; FK is included in every column.
``clearance`` is the exact one (:meth:`CollisionChecker.clearance`); ``make_clearance`` the
planner's repair clearance (exact within 5 cm). FCL's clearance is per capsule-obstacle pair.
"""

# ruff: noqa: E402  (BLAS thread variables must be set before numpy is imported)
from __future__ import annotations

import argparse
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np
import trimesh
from rich.console import Console
from rich.table import Table

from bayeskino import kinematics
from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.robot import CollisionChecker, FCLCollisionChecker
from bayeskino.robot.validity import make_clearance

SHELF = [((-0.24, 0.0, 0.35), (0.02, 0.25, 0.7)), ((0.24, 0.0, 0.35), (0.02, 0.25, 0.7)),
         ((0.0, 0.0, 0.01), (0.46, 0.25, 0.02)), ((0.0, 0.0, 0.35), (0.46, 0.25, 0.02)),
         ((0.0, 0.0, 0.69), (0.46, 0.25, 0.02))]  # fmt: skip
JUG = np.array([[0, 0], [0.07, 0], [0.08, 0.12], [0.05, 0.2], [0.03, 0.24], [0.03, 0.27], [0.02, 0.27],
                [0.02, 0.24], [0.04, 0.2], [0.07, 0.12], [0.06, 0.01], [0, 0.01]])  # fmt: skip


def scenes() -> dict[str, Scene]:
    """The three scenes of the table."""
    pose = np.eye(4)
    pose[:3, :3] = kinematics.rpy_to_rotation(np.array([0.0, 0.0, np.pi / 2]))
    pose[:3, 3] = [0.0, 0.5, 0.0]
    parts = []
    boxes = []
    for c, e in SHELF:
        b = trimesh.creation.box(extents=e)
        b.apply_translation(c)
        parts.append(b)
        local = np.eye(4)
        local[:3, 3] = c
        boxes.append(Obstacle("box", pose @ local, np.array(e, float)))
    shelf = trimesh.util.concatenate(parts)
    jug = trimesh.creation.revolve(JUG * 2.0, sections=32)
    jug_pose = np.eye(4)
    jug_pose[:3, 3] = [0.45, -0.25, 0.0]
    return {
        "shelf as 5 boxes": Scene(tuple(boxes)),
        "shelf as a mesh (60 tri)": Scene((Obstacle.mesh(shelf.vertices, shelf.faces, pose),)),
        "jug mesh (640 tri)": Scene((Obstacle.mesh(jug.vertices, jug.faces, jug_pose),)),
    }


def per_config_us(fn, q: np.ndarray) -> float:
    """Best of 3 wall times of ``fn(q)``, microseconds per configuration."""
    fn(q[:50])
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        fn(q)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / len(q)


def main(n: int) -> None:
    """Print the timing table for ``n`` configurations."""
    spec = kinematics.gen3_spec()
    q = kinematics.sample_configurations(spec, n, seed=0)
    table = Table(title=f"Gen3 vs mesh obstacles, µs per configuration ({n} configurations, 1 thread)")
    for col in ("scene", "in collision", "in_collision", "FCL in_collision", "clearance", "make_clearance",
                "FCL clearance"):  # fmt: skip
        table.add_column(col, justify="right")
    for name, scene in scenes().items():
        fast = CollisionChecker(spec, scene, self_collision=False)
        oracle = FCLCollisionChecker(spec, scene, self_collision=False)
        repair = make_clearance(spec, scene)
        hit = fast.in_collision(q)
        agree = np.mean(hit == oracle.in_collision(q))
        small = q[: max(50, n // 10)]
        table.add_row(
            name,
            f"{hit.mean():.0%} (FCL agrees {agree:.2%})",
            f"{per_config_us(fast.in_collision, q):.1f}",
            f"{per_config_us(oracle.in_collision, small):.1f}",
            f"{per_config_us(fast.clearance, small):.1f}",
            f"{per_config_us(repair, small):.1f}",
            f"{per_config_us(oracle.clearance, small):.1f}",
        )
    Console(width=160).print(table)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=5000, help="configurations")
    main(parser.parse_args().n)
