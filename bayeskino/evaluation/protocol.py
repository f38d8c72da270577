"""The evaluation protocol of the paper's section III.B, written down.

1. A fixed set of candidate obstacles (spheres) is made to interfere with the demonstrated
   motion: each candidate contains a point of some demonstration's end-effector path or of
   its arm (elbow, wrist) in the middle part of a task slice, so that it intersects the
   demonstrated trajectory; no candidate comes within ``goal_clearance`` of any goal point
   (bottle, tray, rest of every demonstration), none touches the table, none collides with
   the arm (with ``start_clearance``) at the start posture or at any demonstrated goal
   posture — so every goal stays reachable in a demonstrated posture — and candidates are
   spread out (centres at least ``min_separation`` apart). The candidates are spread as
   evenly over the three slices as the geometry admits (a slice whose path runs close to
   its goals admits fewer).
2. Each trial draws two different candidates at random (its own seed, derived from the
   evaluation seed and the trial index, so a trial's outcome does not depend on which
   worker runs it).
3. A trial succeeds when the whole task — pick, place, reset — reaches every goal within
   the tolerance, collision-free at every waypoint (re-checked densely at a finer step),
   ending each slice in a valid finishing state of its HSMM, with the shake present in the
   placing slice (a spectral peak in 2–4 Hz of the timed trajectory).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeskino.chain import fk
from bayeskino.containers.demos import DemoSet
from bayeskino.containers.robot import Obstacle, RobotSpec, Scene
from bayeskino.errors import ValidationError

__all__ = ["ObstacleProtocol", "make_candidate_obstacles", "trial_draws", "trial_scene"]


@dataclass(frozen=True, slots=True)
class ObstacleProtocol:
    """Settings of the candidate obstacles.

    Attributes:
        num_candidates: size of the fixed candidate set.
        radius: (min, max) sphere radius, m.
        goal_clearance: smallest distance from a sphere's surface to any goal point, m.
        min_separation: smallest distance between two candidate centres, m.
        start_clearance: smallest clearance of the start and goal postures, m.
        edge_fraction: share of each slice at its start and end where no anchor is taken.
        arm_fraction: share of candidates anchored on the arm (elbow / wrist) rather than the tool.
        slices: the slices to interfere with, candidates spread evenly over them.
    """

    num_candidates: int = 12
    radius: tuple[float, float] = (0.05, 0.08)
    goal_clearance: float = 0.03
    min_separation: float = 0.10
    start_clearance: float = 0.015
    edge_fraction: float = 0.2
    arm_fraction: float = 0.3
    slices: tuple[str, ...] = ("pick", "place", "reset")


def make_candidate_obstacles(
    demos: DemoSet,
    spec: RobotSpec,
    protocol: ObstacleProtocol,
    *,
    seed: int,
    is_free: object | None = None,
    max_tries: int = 20000,
) -> np.ndarray:
    """Draw the fixed candidate set of interfering spheres.

    Args:
        demos: the demonstrations (with slices and goals).
        spec: the robot (FK of the demonstrations).
        protocol: the settings.
        seed: seed of the draw.
        is_free: optional ``is_free(sphere (4,), q (B, J)) -> bool`` that says whether the arm
            at configurations ``q`` keeps ``start_clearance`` from the sphere; the evaluation
            passes one built on :class:`bayeskino.robot.CollisionChecker`.
        max_tries: give up after this many rejected draws.

    Returns:
        (M, 4) spheres as (x, y, z, radius), m.

    Raises:
        ValidationError: fewer than two candidates could be placed.
    """
    rng = np.random.default_rng(seed)
    ee = spec.ee_index
    elbow = spec.link_names.index("forearm_link") if "forearm_link" in spec.link_names else ee
    wrist = spec.link_names.index("spherical_wrist_2_link") if "spherical_wrist_2_link" in spec.link_names else ee
    frames = [fk(spec, d.q)[:, :, :3, 3] for d in demos.demos]
    goals = np.concatenate([np.asarray(v) for v in demos.goals.values()], axis=0) if demos.goals else np.zeros((0, 3))
    key_q = np.stack(
        [d.q[0] for d in demos.demos]
        + [d.q[rr[i][1] - 1] for rr in demos.slices.values() for i, d in enumerate(demos.demos)]
    )
    slices = [s for s in protocol.slices if s in demos.slices] or list(demos.slices)
    if not slices:
        raise ValidationError("the demonstrations have no task slices to place obstacles along.")
    out: list[np.ndarray] = []
    per_slice = {s: 0 for s in slices}
    tries = {s: 0 for s in slices}
    budget = max_tries // len(slices)
    while len(out) < protocol.num_candidates:
        open_slices = [s for s in slices if tries[s] < budget]
        if not open_slices:
            break
        # spread the candidates evenly over the slices that still admit some
        s = min(open_slices, key=lambda name: (per_slice[name], slices.index(name)))
        tries[s] += 1
        n = int(rng.integers(len(demos.demos)))
        a, b = demos.slices[s][n]
        lo = a + int(protocol.edge_fraction * (b - a))
        hi = b - int(protocol.edge_fraction * (b - a))
        if hi <= lo:
            continue
        t = int(rng.integers(lo, hi))
        link = ee if rng.random() >= protocol.arm_fraction else (elbow if rng.random() < 0.5 else wrist)
        anchor = frames[n][t, link]
        r = float(rng.uniform(*protocol.radius))
        offset = rng.normal(size=3)
        centre = anchor + offset / np.linalg.norm(offset) * rng.uniform(0.0, 0.5 * r)
        if centre[2] - r < 0.02:
            continue
        if goals.size and np.min(np.linalg.norm(goals - centre, axis=1)) < r + protocol.goal_clearance:
            continue
        if out and np.min(np.linalg.norm(np.array(out)[:, :3] - centre, axis=1)) < protocol.min_separation:
            continue
        sphere = np.array([*centre, r])
        if is_free is not None and not is_free(sphere, key_q):  # type: ignore[operator]
            continue
        out.append(sphere)
        per_slice[s] += 1
    if len(out) < 2:
        raise ValidationError(
            f"could place only {len(out)} candidate obstacles; relax ObstacleProtocol (goal_clearance, radius)."
        )
    return np.array(out)


def trial_draws(num_candidates: int, num_trials: int, *, seed: int, per_trial: int = 2) -> list[tuple[np.ndarray, int]]:
    """The obstacle indices and planner seed of every trial.

    Each trial's generator is ``SeedSequence([seed, trial])``, so the draws of trial i do not
    depend on how many trials run or where.

    Returns:
        One ``(indices (per_trial,), planner_seed)`` per trial.
    """
    if num_candidates < per_trial:
        raise ValidationError(f"need at least {per_trial} candidate obstacles, got {num_candidates}.")
    out = []
    for i in range(num_trials):
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        idx = np.sort(rng.choice(num_candidates, size=per_trial, replace=False))
        out.append((idx, int(rng.integers(2**31 - 1))))
    return out


def trial_scene(base: Scene, candidates: np.ndarray, indices: np.ndarray, *, name: str = "") -> Scene:
    """The scene of one trial: ``base`` (the table) plus the chosen candidate spheres."""
    extra = tuple(
        Obstacle.sphere(candidates[i, :3], float(candidates[i, 3]), name=f"obstacle{int(i)}") for i in indices
    )
    return base.with_obstacles(extra, name=name)
