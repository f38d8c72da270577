"""Planning containers: sample space, problem, planner config, tree and plan (numpy only)."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from bayeskino.containers._validate import check, frozen_array
from bayeskino.containers.robot import Scene
from bayeskino.errors import ConfigError

__all__ = ["Plan", "PlanStatus", "PlannerConfig", "PlanningProblem", "SampleSpace", "SearchTree", "TaskPlan"]


@dataclass(frozen=True, slots=True, eq=False)
class SampleSpace:
    """The discrete sample space P(k, j | i) of one task slice.

    Flattened over (type k, variant j) into V = n_m * n_e columns. R posterior draws of T give
    R versions of the table (R = 1 for a point estimate).

    Attributes:
        slice_name: task slice.
        states: (K,) the state labels i (= primitive types k), in row/column order.
        variant_state: (V,) column -> index into ``states`` of its type k.
        variant_index: (V,) column -> variant index j within its type.
        p_next: (R, K, V) P(k, j | i) per posterior draw; every row sums to 1 (or is all zero
            for a state with no allowed successor, flagged in ``dead_end``).
        p_start: (K,) start-state distribution π over ``states``.
        p_variant: (K, n_e) P(j | k), the normalised scores.
        finishing_states: (F,) labels of the valid finishing states.
        p_min: the pruning threshold used.
        dead_end: (K,) bool, states whose pruned row is empty.
        visited_states: labels of the states that every demonstration of the slice visits in the
            reference segmentation (the shake, in the placing slice); a planner option can
            require a plan to visit them all.
        visit_any: labels of which a plan must visit at least one (empty: no such demand),
            under the same planner option — for a feature the HSMM split over several states
            (the shake of some demonstrations in one state, of the others in another).
        draw_index: (R,) the flat posterior draw (index into the C·D draws of
            ``HSMMPosterior.flat``) each table ``p_next[r]`` was built from, or None when unknown
            (a hand-made space, an artifact written before the field existed). The timing reads
            a plan's durations from the same draw (``timing.time_plan(durations="draw")``).
    """

    slice_name: str
    states: np.ndarray
    variant_state: np.ndarray
    variant_index: np.ndarray
    p_next: np.ndarray
    p_start: np.ndarray
    p_variant: np.ndarray
    finishing_states: np.ndarray
    p_min: float
    dead_end: np.ndarray
    visited_states: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    visit_any: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    draw_index: np.ndarray | None = None

    def __post_init__(self) -> None:
        s = frozen_array(self, "states", self.states, ndim=1, dtype=np.int64)
        k = s.size
        vs = frozen_array(self, "variant_state", self.variant_state, ndim=1, dtype=np.int64)
        v = vs.size
        frozen_array(self, "variant_index", self.variant_index, shape=(v,), dtype=np.int64)
        p = frozen_array(self, "p_next", self.p_next, shape=(None, k, v))
        frozen_array(self, "p_start", self.p_start, shape=(k,))
        frozen_array(self, "p_variant", self.p_variant, shape=(k, None))
        frozen_array(self, "finishing_states", self.finishing_states, ndim=1, dtype=np.int64)
        dead = frozen_array(self, "dead_end", self.dead_end, shape=(k,), dtype=bool)
        frozen_array(self, "visited_states", self.visited_states, ndim=1, dtype=np.int64)
        frozen_array(self, "visit_any", self.visit_any, ndim=1, dtype=np.int64)
        if self.draw_index is not None:
            di = frozen_array(self, "draw_index", self.draw_index, shape=(p.shape[0],), dtype=np.int64)
            check(bool(np.all(di >= 0)), self, "draw_index holds flat posterior draw indices (>= 0).")
        sums = p.sum(-1)
        ok = np.where(dead[None, :], np.isclose(sums, 0.0) | np.isclose(sums, 1.0), np.isclose(sums, 1.0))
        check(bool(np.all(ok)), self, "every row of p_next must sum to 1.")
        check(bool(np.isclose(self.p_start.sum(), 1.0)), self, "p_start must sum to 1.")
        check(bool(np.all(p >= 0)), self, "probabilities must be non-negative.")

    @property
    def num_draws(self) -> int:
        """Number R of posterior draws of the table."""
        return int(self.p_next.shape[0])


@dataclass(frozen=True, slots=True, eq=False)
class PlanningProblem:
    """One planning query: from a start configuration to a goal point.

    Attributes:
        start_q: (J,) start configuration, rad.
        goal_position: (3,) goal point of the end effector, m (2-D worlds may pad with 0).
        goal_tolerance: δ, m.
        start_state: HSMM state to start in, or None to draw it from π.
        scene: the scene (for the record and the figures; the planner uses the callables).
        name: free label.
        q_min, q_max: (J,) joint limits, rad, or None. When given, the planner names a start
            outside them (``InvalidStartError``) instead of reporting it as "invalid".
        reach: radius of the workspace around ``reach_center``, m, or None. A goal farther
            than ``reach + goal_tolerance`` raises ``GoalUnreachableError`` before planning.
        reach_center: (3,) centre of the workspace ball, m (the shoulder; default origin).
    """

    start_q: np.ndarray
    goal_position: np.ndarray
    goal_tolerance: float = 0.05
    start_state: int | None = None
    scene: Scene | None = None
    name: str = ""
    q_min: np.ndarray | None = None
    q_max: np.ndarray | None = None
    reach: float | None = None
    reach_center: np.ndarray | None = None

    def __post_init__(self) -> None:
        q = frozen_array(self, "start_q", self.start_q, ndim=1)
        frozen_array(self, "goal_position", self.goal_position, shape=(3,))
        check(self.goal_tolerance > 0, self, "goal_tolerance must be positive.")
        for n in ("q_min", "q_max"):
            if getattr(self, n) is not None:
                frozen_array(self, n, getattr(self, n), shape=q.shape, finite=False)
        if self.reach is not None:
            check(self.reach > 0, self, "reach must be positive (or None).")
        if self.reach_center is not None:
            frozen_array(self, "reach_center", self.reach_center, shape=(3,))


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """Settings of Algorithm 1 and its optional improvements.

    Attributes:
        max_children: K, most children of a node.
        max_depth: D, deepest node.
        max_iterations: N_max.
        time_limit_s: wall-clock limit, s (None: unlimited).
        waypoint_step: densification step of motion checks, rad (max-norm).
        node_selection: ``"uniform"`` (Algorithm 1) or ``"informed"`` (bias to goal progress).
        informed_bias: weight of goal progress in informed SELECT_CHILD (the tilt of the PMF).
        node_bias: weight of goal progress in informed node selection (node weights
            ``exp(-node_bias (d / d_root + h / h_max))``; 1 = the original weighting).
        draws: how posterior draws of T are used: ``"per_tree"`` (one draw per plan) or
            ``"per_extension"`` (a fresh draw at every extension).
        postprocess: ``"none"`` or ``"shortcut"`` (drop detours while keeping primitives).
        batch_children: candidate children of a node drawn (without replacement) and checked in
            one ``is_valid`` call per extension; 1 = Algorithm 1's one child per iteration
            through ``check_motion``.
        shortcut_rounds: most shortcuts accepted by the post-processing (``postprocess="shortcut"``).
        goal_completion: when a candidate child is of a finishing-state type, also try it with
            its endpoint moved by the least-Mahalanobis δ that puts the end effector on the
            goal (:func:`bayeskino.planning.deform.complete_to_goal`); the primitive is deformed
            as dq(s) + m(s) δ, m the minimum-jerk blend, so its residual (its dynamics) is kept.
        perturbations: per candidate child, this many extra copies with the endpoint moved by
            δ ~ N(0, perturbation_scale² Σ_k) (the variant as the centre of a local continuous
            family, deformed the same way); 0 = only the library's variants.
        perturbation_scale: s of the perturbations, in endpoint standard deviations.
        max_mahalanobis: r, a deformed endpoint e + δ must lie within Mahalanobis distance r of
            the type's endpoint mean under its endpoint covariance (what the CNMP supports);
            undeformed variants are always allowed.
        require_visits: a plan succeeds only when its path visits every state of
            ``SampleSpace.visited_states`` (the states all demonstrations of the slice went
            through) and at least one of ``SampleSpace.visit_any`` when that is not empty: the
            HSMM's transition posterior keeps prior mass on edges that bypass the shake, and
            this keeps the demonstrated task structure.
        repair: collision repair (beyond the paper): when every candidate of a drawn column
            collides, the one with a valid end and the fewest colliding waypoints is bent
            around the obstacle by a smooth bump Σ_i b_i(s) c_i that vanishes with zero
            velocity and acceleration at both ends (start, end and learnt residual — the
            shake — kept), c from a few Gauss–Newton steps on the obstacle clearance
            (:func:`bayeskino.planning.deform.repair`; needs a clearance callable), then
            re-checked densely.
        repair_bumps: number of bumps b_i (Bernstein polynomials peaking between s = 0.3 and
            0.7; 1 = the single window 64 s³(1 − s)³).
        repair_steps: most Gauss–Newton steps per repair.
        repair_max_offset: bound on a bump's peak joint displacement, rad: how far a repaired
            primitive may leave the learnt one.
        repair_clearance: clearance beyond the margin the repair aims for at every phase
            point, m.
        repair_per_extension: most columns repaired per extension.
        repair_endpoint: the repair may also move the primitive's endpoint (the endpoint
            deformation dq + m(s)·δ, within ``max_mahalanobis`` of the type's endpoint
            Gaussian, weighted by its covariance), so an obstacle at the end of a primitive
            can be avoided too; off: only the interior bends.
        repair_nullspace: when the repair above fails, bend the primitive in the null space
            of an end-effector task instead (:func:`bayeskino.planning.deform.nullspace_repair`):
            ``"off"``; ``"pose"`` keeps the tool's whole pose along the path (the arm's
            self-motion: the elbow moves; the task is ``ee_position.task_points``, which
            :func:`bayeskino.robot.make_validity` attaches, else the position); ``"position"``
            keeps the tool point's path and lets the tool tilt (four free directions on the
            7-joint arm: the wrist can swing around the tool point). Either way the tool's path
            and its dynamics, the shake included, are kept, the end point included.
        nullspace_max_offset: bound on the null-space repair's peak joint displacement, rad.
        chance_epsilon: ε of the chance constraint: a primitive is accepted only when its
            collision probability under the deviation model q(s) = q_plan(s) + σ(s) ⊙ z, one
            z ~ N(0, I_J) per primitive, σ the variant's calibrated predictive σ
            (``Variant.std``), is at most ε (:mod:`bayeskino.planning.chance`: a certificate
            through the arm's lever arms, else a Monte Carlo test). 1 (default): off, the plain
            check alone.
        chance_samples: least number of Monte Carlo draws of z per primitive the certificate
            cannot accept (more when ε is small: ⌈ln(1/α)/ε⌉).
        chance_confidence: 1 − α of the Monte Carlo decision: a primitive with k of n drawn
            paths colliding is accepted when Binom(k; n, ε) ≤ α.
        legacy_loop: run Algorithm 1's loop as before issue 21's speed-ups: every candidate's
            check points recomputed from ``q_par + dq`` and SELECT_CHILD drawn by
            ``Generator.choice`` (instead of a variant's cached check points offset by
            ``q_par``, equal up to rounding, and :func:`bayeskino.planning.sampling.choice_without_replacement`,
            the same draws). Kept for the before/after benchmark (``benchmarks/bench_planning.py``).
    """

    max_children: int = 10
    max_depth: int = 12
    max_iterations: int = 2000
    time_limit_s: float | None = 30.0
    waypoint_step: float = 0.02
    node_selection: str = "uniform"
    informed_bias: float = 4.0
    node_bias: float = 1.0
    draws: str = "per_tree"
    postprocess: str = "none"
    batch_children: int = 1
    shortcut_rounds: int = 2
    goal_completion: bool = False
    perturbations: int = 0
    perturbation_scale: float = 1.0
    max_mahalanobis: float = 3.0
    require_visits: bool = False
    repair: bool = False
    repair_bumps: int = 3
    repair_steps: int = 4
    repair_max_offset: float = 0.3
    repair_clearance: float = 0.01
    repair_per_extension: int = 1
    repair_endpoint: bool = True
    repair_nullspace: str = "off"
    nullspace_max_offset: float = 0.8
    chance_epsilon: float = 1.0
    chance_samples: int = 64
    chance_confidence: float = 0.95
    legacy_loop: bool = False

    def __post_init__(self) -> None:
        for n in (
            "max_children",
            "max_depth",
            "max_iterations",
            "batch_children",
            "shortcut_rounds",
            "repair_bumps",
            "repair_steps",
            "repair_per_extension",
        ):
            if getattr(self, n) < 1:
                raise ConfigError(f"PlannerConfig.{n} must be >= 1, got {getattr(self, n)}.")
        if not self.waypoint_step > 0:
            raise ConfigError("PlannerConfig.waypoint_step must be > 0.")
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise ConfigError("PlannerConfig.time_limit_s must be > 0 or None.")
        if self.node_selection not in ("uniform", "informed"):
            raise ConfigError("PlannerConfig.node_selection must be 'uniform' or 'informed'.")
        if self.draws not in ("per_tree", "per_extension"):
            raise ConfigError("PlannerConfig.draws must be 'per_tree' or 'per_extension'.")
        if self.postprocess not in ("none", "shortcut"):
            raise ConfigError("PlannerConfig.postprocess must be 'none' or 'shortcut'.")
        if self.perturbations < 0:
            raise ConfigError(f"PlannerConfig.perturbations must be >= 0, got {self.perturbations}.")
        if not self.node_bias >= 0:
            raise ConfigError(f"PlannerConfig.node_bias must be >= 0, got {self.node_bias}.")
        if not (self.perturbation_scale > 0 and self.max_mahalanobis > 0):
            raise ConfigError("PlannerConfig.perturbation_scale and max_mahalanobis must be > 0.")
        if self.repair_nullspace not in ("off", "pose", "position"):
            raise ConfigError(
                f"PlannerConfig.repair_nullspace must be 'off', 'pose' or 'position', got {self.repair_nullspace!r}."
            )
        if not (self.nullspace_max_offset > 0):
            raise ConfigError(f"PlannerConfig.nullspace_max_offset must be > 0 rad, got {self.nullspace_max_offset}.")
        if not 0.0 < self.chance_epsilon <= 1.0:
            raise ConfigError(f"PlannerConfig.chance_epsilon must be in (0, 1] (1: off), got {self.chance_epsilon}.")
        if self.chance_samples < 1 or not 0.0 < self.chance_confidence < 1.0:
            raise ConfigError(
                "PlannerConfig.chance_samples must be >= 1 and chance_confidence in (0, 1), got "
                f"{self.chance_samples} and {self.chance_confidence}."
            )
        if not (self.repair_max_offset > 0 and self.repair_clearance >= 0):
            raise ConfigError("PlannerConfig.repair_max_offset must be > 0 rad and repair_clearance >= 0 m.")


class PlanStatus(enum.Enum):
    """Outcome of a planning query (OMPL's PlannerStatus idea)."""

    EXACT = "exact"
    APPROXIMATE = "approximate"
    TIMEOUT = "timeout"
    INVALID_START = "invalid_start"
    GOAL_UNREACHABLE = "goal_unreachable"


@dataclass(frozen=True, slots=True, eq=False)
class SearchTree:
    """The random tree of Algorithm 1 (OMPL PlannerData), node 0 is the root.

    Attributes:
        parent: (N,) parent node index (-1 for the root).
        state: (N,) HSMM state of the primitive that produced the node.
        variant: (N,) variant index j of that primitive.
        q_end: (N, J) configuration at the node, rad.
        depth: (N,) depth in the tree.
    """

    parent: np.ndarray
    state: np.ndarray
    variant: np.ndarray
    q_end: np.ndarray
    depth: np.ndarray

    def __post_init__(self) -> None:
        p = frozen_array(self, "parent", self.parent, ndim=1, dtype=np.int64)
        n = p.size
        frozen_array(self, "state", self.state, shape=(n,), dtype=np.int64)
        frozen_array(self, "variant", self.variant, shape=(n,), dtype=np.int64)
        frozen_array(self, "q_end", self.q_end, shape=(n, None))
        frozen_array(self, "depth", self.depth, shape=(n,), dtype=np.int64)

    @property
    def size(self) -> int:
        """Number of nodes."""
        return int(self.parent.size)


@dataclass(frozen=True, slots=True, eq=False)
class Plan:
    """Result of one planning query, returned as a value.

    Attributes:
        status: outcome.
        nodes: (M,) tree nodes of the path, root first.
        states: (M,) state (primitive type) of each node's primitive.
        variants: (M,) variant index of each node's primitive.
        q: (T, J) stitched joint trajectory over all primitives (common phase grid each), rad;
            ``q[0]`` is the start configuration.
        segment_bounds: (M + 1,) row of ``q`` where each primitive starts; primitive m spans rows
            ``segment_bounds[m] .. segment_bounds[m + 1]`` inclusive (neighbours share the join
            row) and ``segment_bounds[M] = T - 1``.
        log_prob: log probability of the path under the sample space.
        tree: the search tree.
        num_state_checks: configurations passed to the validity checker.
        num_iterations: iterations of the main loop.
        time_s: planning wall time, s.
        slice_name: task slice.
        goal_distance: end-effector distance to the goal at the returned node, m.
        draw: index r of the sample space's table ``p_next[r]`` the tree used (-1 when it
            mixed draws).
        num_motion_checks: primitives (candidate extensions) checked.
        cost: joint-space path length of ``q``, rad (the post-processing objective).
        goal_position: (3,) the goal point, m.
        endpoint_offsets: (M, J) endpoint offset δ of each primitive of the path (zero for an
            undeformed variant; see ``PlannerConfig.goal_completion``), rad, or None.
        posterior_draw: the flat posterior draw (index into the C·D draws of the slice's
            ``HSMMPosterior.flat``) whose T the tree used, ``SampleSpace.draw_index[draw]``; -1
            when none (mixed draws, a space without ``draw_index``, an older artifact). The
            timing takes the plan's durations from the same draw.
    """

    status: PlanStatus
    nodes: np.ndarray
    states: np.ndarray
    variants: np.ndarray
    q: np.ndarray
    segment_bounds: np.ndarray
    log_prob: float
    tree: SearchTree
    num_state_checks: int
    num_iterations: int
    time_s: float
    slice_name: str = ""
    goal_distance: float = float("nan")
    draw: int = -1
    num_motion_checks: int = 0
    cost: float = float("nan")
    goal_position: np.ndarray | None = None
    endpoint_offsets: np.ndarray | None = None
    posterior_draw: int = -1

    def __post_init__(self) -> None:
        check(isinstance(self.status, PlanStatus), self, "status must be a PlanStatus.")
        check(self.posterior_draw >= -1, self, f"posterior_draw must be >= -1, got {self.posterior_draw}.")
        check(self.posterior_draw < 0 or self.draw >= 0, self, "a plan with a posterior_draw must have a draw r.")
        if self.goal_position is not None:
            frozen_array(self, "goal_position", self.goal_position, shape=(3,))
        nodes = frozen_array(self, "nodes", self.nodes, ndim=1, dtype=np.int64)
        m = nodes.size
        frozen_array(self, "states", self.states, shape=(m,), dtype=np.int64)
        frozen_array(self, "variants", self.variants, shape=(m,), dtype=np.int64)
        frozen_array(self, "q", self.q, ndim=2)
        frozen_array(self, "segment_bounds", self.segment_bounds, shape=(m + 1,), dtype=np.int64)
        if self.endpoint_offsets is not None:
            frozen_array(self, "endpoint_offsets", self.endpoint_offsets, shape=(m, None))

    @property
    def success(self) -> bool:
        """True for an exact solution."""
        return self.status is PlanStatus.EXACT


@dataclass(frozen=True, slots=True, eq=False)
class TaskPlan:
    """The multi-goal task: one plan per slice, chained.

    Attributes:
        plans: the slice plans in task order (fewer than the slices when one failed).
        slice_names: the task's slices in order.
    """

    plans: tuple[Plan, ...]
    slice_names: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "plans", tuple(self.plans))
        object.__setattr__(self, "slice_names", tuple(self.slice_names))

    @property
    def success(self) -> bool:
        """True when every slice was planned exactly."""
        return len(self.plans) == len(self.slice_names) and all(p.success for p in self.plans)

    @property
    def q(self) -> np.ndarray:
        """(T, J) the stitched joint path of all slices."""
        parts = [p.q if i == 0 else p.q[1:] for i, p in enumerate(self.plans)]
        return np.concatenate(parts, axis=0)
