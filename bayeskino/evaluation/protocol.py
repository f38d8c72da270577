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
   placing slice (after a 1 Hz high-pass, a spectral peak in 2–4 Hz of the timed
   trajectory, and a 2–4 Hz amplitude of at least half the demonstrated one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeskino.containers.demos import DemoSet
from bayeskino.containers.robot import Obstacle, RobotSpec, Scene
from bayeskino.errors import ValidationError
from bayeskino.kinematics import fk

__all__ = ["ObstacleProtocol", "make_candidate_obstacles", "sphere_arm_clearance", "trial_draws", "trial_scene"]


@dataclass(frozen=True, slots=True)
class ObstacleProtocol:
    """Settings of the candidate obstacles.

    Attributes:
        num_candidates: size of the fixed candidate set.
        radius: (min, max) sphere radius, m.
        depth: (min, max) penetration of the sphere into the demonstrated arm where it is
            placed, m: how strongly it interferes.
        min_penetration: a demonstration counts as blocked when the sphere penetrates its arm
            by at least this much somewhere in the slice, m.
        blocked_fraction: share of the demonstrations a candidate must block.
        max_blocked_fraction: share of the demonstrations a candidate may block at most (below
            1: some demonstration of the slice passes it, so the demonstrations themselves
            show a way around).
        goal_clearance: smallest distance from a sphere's surface to any goal point, m.
        min_separation: smallest distance between two candidate centres, m.
        start_clearance: smallest clearance of the start and demonstrated goal postures, m.
        edge_fraction: share of each slice at its start and end where no anchor is taken.
        tool_fraction: share of anchors on the gripper (the end-effector path) rather than
            on the wrist and forearm.
        slices: the slices to interfere with, candidates spread over them.
    """

    num_candidates: int = 12
    radius: tuple[float, float] = (0.04, 0.07)
    depth: tuple[float, float] = (0.005, 0.02)
    min_penetration: float = 0.005
    blocked_fraction: float = 0.2
    max_blocked_fraction: float = 0.8
    goal_clearance: float = 0.03
    min_separation: float = 0.10
    start_clearance: float = 0.015
    edge_fraction: float = 0.15
    tool_fraction: float = 0.6
    slices: tuple[str, ...] = ("pick", "place", "reset")


def _capsules_world(spec: RobotSpec, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Capsule segment end points in the world frame: (B, C, 3) each."""
    frames = fk(spec, q)[:, spec.capsule_link]
    rot, pos = frames[..., :3, :3], frames[..., :3, 3]
    a = np.einsum("bcij,cj->bci", rot, spec.capsule_a) + pos
    b = np.einsum("bcij,cj->bci", rot, spec.capsule_b) + pos
    return a, b


def sphere_arm_clearance(spec: RobotSpec, sphere: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Signed distance (m) between a sphere (x, y, z, r) and the arm's capsules, per configuration (B,)."""
    a, b = _capsules_world(spec, np.atleast_2d(q))
    c = np.asarray(sphere[:3], float)
    ab = b - a
    t = np.clip(np.einsum("bci,bci->bc", c - a, ab) / np.maximum(np.einsum("bci,bci->bc", ab, ab), 1e-12), 0, 1)
    d = np.linalg.norm(a + t[..., None] * ab - c, axis=-1) - spec.capsule_radius - sphere[3]
    return d.min(axis=1)


def make_candidate_obstacles(
    demos: DemoSet,
    spec: RobotSpec,
    protocol: ObstacleProtocol,
    *,
    seed: int,
    max_tries: int = 6000,
) -> np.ndarray:
    """Draw the fixed candidate set of interfering spheres (see the module docstring).

    Each candidate is placed against the arm of one demonstration at one instant in the
    middle of a slice — on the gripper (the end-effector path) or on the wrist or forearm —
    penetrating it by a depth drawn from ``protocol.depth``; it is kept when it blocks at
    least ``blocked_fraction`` of the demonstrations in that slice, leaves every goal point
    and every demonstrated start and goal posture clear, stays off the table and away from
    the other candidates.

    Args:
        demos: the demonstrations (with slices and goals).
        spec: the robot (FK and collision capsules).
        protocol: the settings.
        seed: seed of the draw.
        max_tries: give up after this many draws.

    Returns:
        (M, 4) spheres as (x, y, z, radius), m.

    Raises:
        ValidationError: fewer than two candidates could be placed.
    """
    rng = np.random.default_rng(seed)
    goals = np.concatenate([np.asarray(v) for v in demos.goals.values()], axis=0) if demos.goals else np.zeros((0, 3))
    key_q = np.stack(
        [d.q[0] for d in demos.demos]
        + [d.q[rr[i][1] - 1] for rr in demos.slices.values() for i, d in enumerate(demos.demos)]
    )
    slices = [s for s in protocol.slices if s in demos.slices] or list(demos.slices)
    if not slices:
        raise ValidationError("the demonstrations have no task slices to place obstacles along.")
    tool_caps = np.flatnonzero(spec.capsule_link >= spec.num_joints)  # capsules on the fixed tool frames
    arm_caps = np.flatnonzero((spec.capsule_link >= spec.num_joints - 3) & (spec.capsule_link < spec.num_joints))
    if tool_caps.size == 0:
        tool_caps = np.array([int(np.argmax(spec.capsule_link))])
    if arm_caps.size == 0:
        arm_caps = tool_caps
    caps = {
        s: [_capsules_world(spec, d.q[a:b]) for d, (a, b) in zip(demos.demos, demos.slices[s], strict=True)]
        for s in slices
    }
    need = int(np.ceil(protocol.blocked_fraction * len(demos.demos)))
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
        a_w, b_w = caps[s][n]
        length = a_w.shape[0]
        lo, hi = int(protocol.edge_fraction * length), length - int(protocol.edge_fraction * length)
        if hi <= lo:
            continue
        t = int(rng.integers(lo, hi))
        c = int(rng.choice(tool_caps if rng.random() < protocol.tool_fraction else arm_caps))
        axis_point = a_w[t, c] + rng.uniform() * (b_w[t, c] - a_w[t, c])
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        r = float(rng.uniform(*protocol.radius))
        depth = float(rng.uniform(*protocol.depth))
        centre = axis_point + direction * (spec.capsule_radius[c] + r - depth)
        sphere = np.array([*centre, r])
        if centre[2] - r < 0.02:
            continue
        if goals.size and np.min(np.linalg.norm(goals - centre, axis=1)) < r + protocol.goal_clearance:
            continue
        if out and np.min(np.linalg.norm(np.array(out)[:, :3] - centre, axis=1)) < protocol.min_separation:
            continue
        if np.min(sphere_arm_clearance(spec, sphere, key_q)) < protocol.start_clearance:
            continue
        blocked = 0
        for d, (a, b) in zip(demos.demos, demos.slices[s], strict=True):
            blocked += bool(np.min(sphere_arm_clearance(spec, sphere, d.q[a:b])) < -protocol.min_penetration)
        if blocked < need or blocked > protocol.max_blocked_fraction * len(demos.demos):
            continue
        out.append(sphere)
        per_slice[s] += 1
    if len(out) < 2:
        raise ValidationError(
            f"could place only {len(out)} candidate obstacles; relax ObstacleProtocol (depth, radius, goal_clearance)."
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
