"""bayeskino's planner: Algorithm 1 with the strategies a :class:`PlannerConfig` selects.

:func:`plan` checks the query, turns the configuration into the strategies of
:func:`bayeskino.planning.algorithm1.grow` (the paper's loop; its module docstring lists the
choices the pseudo-code leaves open) and turns the grown tree into a :class:`Plan`. With the
default configuration every strategy is the paper's (:meth:`Strategies.paper
<bayeskino.planning.strategies.Strategies.paper>`). The options, all off by default, and the
strategy each selects:

* ``node_selection="informed"``: goal-biased node choice and SELECT_CHILD tilt
  (:class:`~bayeskino.planning.informed.Informed`);
* ``goal_completion``, ``perturbations``: deformed candidates at line 10
  (:class:`~bayeskino.planning.extend.Deformation`);
* ``repair`` (and the ``repair_*`` settings): collision repair of colliding candidates
  (:class:`~bayeskino.planning.extend.CollisionRepair`);
* ``postprocess="shortcut"``: drop detours after the search (:class:`~bayeskino.planning.shortcut.Shortcut`);
* ``require_visits``: the goal test also demands the states every demonstration visits, the
  shake (:class:`~bayeskino.planning.algorithm1.GoalTest`'s ``demands``);
* ``batch_children``: B children per extension, one ``is_valid`` call
  (:class:`~bayeskino.planning.algorithm1.TreeLimits`);
* ``draws``: one posterior draw of T per tree or per extension
  (:class:`~bayeskino.planning.algorithm1.ChildPMF`). A per-tree plan records its table r
  (``Plan.draw``) and the posterior draw behind it (``Plan.posterior_draw``, from
  ``SampleSpace.draw_index``), so that the timing gives it the durations of the same draw;
* ``chance_epsilon < 1``: a primitive is accepted only when its collision probability under the
  calibrated-σ deviation model is ≤ ε (:class:`~bayeskino.planning.chance.ChanceConstraint`).

Same seed, same plan: all randomness comes from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from bayeskino.containers import (
    Plan,
    PlannerConfig,
    PlanningProblem,
    PlanStatus,
    PrimitiveLibrary,
    SampleSpace,
    SearchTree,
)
from bayeskino.errors import ConfigError, GoalUnreachableError, InvalidStartError, SampleSpaceError, ValidationError
from bayeskino.interfaces import ClearanceFn, EndEffectorFn, MotionValidator, StateValidityChecker
from bayeskino.planning.algorithm1 import ChildPMF, GoalTest, TreeLimits, grow
from bayeskino.planning.chance import ChanceConstraint, std_table
from bayeskino.planning.deform import bump_basis
from bayeskino.planning.extend import CollisionRepair, Deformation, EndpointModel
from bayeskino.planning.informed import Informed
from bayeskino.planning.motions import path_length, variant_table
from bayeskino.planning.nodes import Tree
from bayeskino.planning.sample_space import path_log_prob
from bayeskino.planning.sampling import variant_checks
from bayeskino.planning.shortcut import Shortcut
from bayeskino.planning.strategies import Strategies
from bayeskino.planning.termination import Termination, from_config

__all__ = ["plan"]


def _demands(space: SampleSpace, config: PlannerConfig) -> tuple[int, ...]:
    """``require_visits`` as bit masks of state indices: the path must visit one state of each.

    Every state of ``visited_states`` is a demand of its own; the ``visit_any`` group is one.
    """
    if not config.require_visits:
        return ()
    demands = tuple(1 << int(k) for k in np.flatnonzero(np.isin(space.states, space.visited_states)))
    group = sum(1 << int(k) for k in np.flatnonzero(np.isin(space.states, space.visit_any)))
    if space.visit_any.size and not group:
        raise SampleSpaceError(
            f"visit_any {space.visit_any.tolist()} names no state of the sample space {space.states.tolist()}."
        )
    return demands + ((group,) if group else ())


def _start_distribution(space: SampleSpace, problem: PlanningProblem) -> np.ndarray:
    """(K,) π over the states, or a point mass on ``problem.start_state``."""
    if problem.start_state is None:
        return space.p_start.copy()
    hit = np.flatnonzero(space.states == problem.start_state)
    if hit.size == 0:
        raise SampleSpaceError(
            f"start_state {problem.start_state} is not a state of the sample space {space.states.tolist()}."
        )
    p_start = np.zeros(space.states.size)
    p_start[hit[0]] = 1.0
    return p_start


def _check_problem(
    problem: PlanningProblem, library: PrimitiveLibrary, is_valid: StateValidityChecker, ee_position: EndEffectorFn
) -> np.ndarray:
    """Check the query's start and goal; return the (3,) end-effector position of the start, m."""
    q0 = problem.start_q
    if q0.size != library.num_joints:
        raise ValidationError(
            f"start_q has {q0.size} joints but the library's primitives have {library.num_joints}; "
            "use a start configuration of the library's robot."
        )
    if problem.q_min is not None and problem.q_max is not None:
        bad = np.flatnonzero((q0 < problem.q_min) | (q0 > problem.q_max))
        if bad.size:
            j = int(bad[0])
            raise InvalidStartError(
                f"start configuration outside the joint limits at joint {j}: q={q0[j]:.4f} rad not in "
                f"[{problem.q_min[j]:.4f}, {problem.q_max[j]:.4f}]; move the start inside the limits."
            )
    if not bool(np.asarray(is_valid(q0[None]))[0]):
        raise InvalidStartError(
            "start configuration is invalid (in collision or outside the joint limits); move the obstacle or "
            "start elsewhere."
        )
    if problem.reach is not None:
        c = np.zeros(3) if problem.reach_center is None else problem.reach_center
        dist = float(np.linalg.norm(problem.goal_position - c))
        if dist > problem.reach + problem.goal_tolerance:
            raise GoalUnreachableError(
                f"goal {problem.goal_position.round(3).tolist()} is {dist:.3f} m from the workspace centre, beyond "
                f"the reach {problem.reach:.3f} m; put the goal inside the workspace."
            )
    ee0 = np.asarray(ee_position(q0[None]), float)
    if ee0.shape != (1, 3) or not np.all(np.isfinite(ee0)):
        raise ValidationError(f"ee_position must return (B, 3) finite positions, got shape {ee0.shape}.")
    return ee0[0]


def plan(
    problem: PlanningProblem,
    space: SampleSpace,
    library: PrimitiveLibrary,
    *,
    is_valid: StateValidityChecker,
    check_motion: MotionValidator,
    ee_position: EndEffectorFn,
    config: PlannerConfig,
    seed: int,
    termination: Termination | None = None,
    clearance: ClearanceFn | None = None,
    chance_clearance: ClearanceFn | None = None,
) -> Plan:
    """Plan one task slice with Algorithm 1 and the strategies ``config`` selects (module docstring).

    Args:
        problem: start configuration q0 (J,), goal point (3,) m, tolerance δ m, optional start
            state (else drawn from π), optional joint limits / reach for input checks.
        space: the slice's sample space (:func:`~bayeskino.planning.build_sample_space`).
        library: the slice's primitive library (the same one the space was built from).
        is_valid: ``(B, J) -> (B,)`` collision-free and within limits.
        check_motion: ``(T, J) -> bool`` for a densified primitive.
        ee_position: ``(B, J) -> (B, 3)`` end-effector positions, m.
        config: K, D, N_max, time limit, waypoint step and the options.
        seed: seed of every random choice (same seed, same plan).
        termination: stop rule; default ``max_iterations(N_max) | time_limit``.
        clearance: ``(B, J) -> (B,)`` signed obstacle clearance beyond the margin, m, for
            ``config.repair``; default ``is_valid.clearance`` when ``is_valid`` has one
            (:func:`bayeskino.robot.make_validity` attaches it).
        chance_clearance: ``(B, J) -> (B,)`` clearance of the chance constraint
            (``config.chance_epsilon < 1``), m; its ``lever_arms`` attribute ((J,) m), when it has
            one, enables the certificate of :mod:`~bayeskino.planning.chance`. Default
            ``is_valid.chance_clearance`` (``make_validity`` attaches one with a 0.5 m cap), else
            the repair's clearance.

    Returns:
        A :class:`Plan`: status, path of (type, variant), stitched joint path q (T, J), the tree,
        counts. Nothing is written into ``problem``.

    Raises:
        InvalidStartError: start in collision or outside the joint limits.
        GoalUnreachableError: goal outside the workspace ball.
        SampleSpaceError: space and library disagree, or an unknown start state.
        ConfigError: ``config.repair`` (or ``config.chance_epsilon < 1``) without a clearance
            callable; ``chance_epsilon < 1`` with variants that have no ``std``.
    """
    t_start = time.perf_counter()
    if config.repair:
        clearance = clearance if clearance is not None else getattr(is_valid, "clearance", None)
        if clearance is None:
            raise ConfigError(
                "PlannerConfig.repair needs a clearance callable: pass clearance=... to plan(), or build the "
                "callables with bayeskino.robot.make_validity (it attaches is_valid.clearance)."
            )
    # (V, P, J); the loop's check points of the undeformed variants, shared by the queries of this slice
    dq, cache = (
        (variant_table(space, library), None)
        if config.legacy_loop
        else variant_checks(space, library, config.waypoint_step)
    )
    chance = None
    if config.chance_epsilon < 1.0:
        chance_clearance = next(
            (c for c in (chance_clearance, getattr(is_valid, "chance_clearance", None), clearance,
                         getattr(is_valid, "clearance", None)) if c is not None),
            None,
        )  # fmt: skip
        if chance_clearance is None:
            raise ConfigError(
                "PlannerConfig.chance_epsilon < 1 needs a clearance callable: pass chance_clearance=... to plan(), or "
                "build the callables with bayeskino.robot.make_validity (it attaches is_valid.chance_clearance)."
            )
        arms = getattr(chance_clearance, "lever_arms", None)
        chance = ChanceConstraint(
            std=std_table(space, library), epsilon=config.chance_epsilon, clearance=chance_clearance,
            step=config.waypoint_step, samples=config.chance_samples, confidence=config.chance_confidence,
            rng=np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0]),
            lever_arms=None if arms is None else np.asarray(arms, float),
        )  # fmt: skip
    ee0 = _check_problem(problem, library, is_valid, ee_position)
    stop = from_config(config) if termination is None else termination
    rng = np.random.default_rng(seed)
    goal = GoalTest(
        position=problem.goal_position,
        tolerance=problem.goal_tolerance,
        ee_position=ee_position,
        finishing=np.isin(space.states, space.finishing_states),
        demands=_demands(space, config),
    )
    draw = int(rng.integers(space.num_draws)) if config.draws == "per_tree" else -1
    p_start = _start_distribution(space, problem)
    select_child = ChildPMF.of(space, p_start, draw)
    d_root = float(np.linalg.norm(ee0 - problem.goal_position))

    strategies = _strategies(
        config, space, library, dq, goal, select_child, p_start=p_start, d_root=d_root, is_valid=is_valid,
        check_motion=check_motion, clearance=clearance, chance=chance,
    )  # fmt: skip
    limits = TreeLimits(
        config.max_children, config.max_depth, config.waypoint_step, config.batch_children, config.legacy_loop
    )
    g = grow(
        problem.start_q, d_root, space=space, select_child=select_child, goal=goal, limits=limits,
        strategies=strategies, is_valid=is_valid, check_motion=check_motion, stop=stop, rng=rng, start_time=t_start,
        checkpoint_cache=cache,
    )  # fmt: skip
    return _make_plan(
        g.tree, g.nodes, dq, space, draw, g.status, g.num_state_checks, g.num_motion_checks, g.num_iterations,
        t_start, problem,
    )  # fmt: skip


def _strategies(
    config: PlannerConfig,
    space: SampleSpace,
    library: PrimitiveLibrary,
    dq: np.ndarray,
    goal: GoalTest,
    select_child: ChildPMF,
    *,
    p_start: np.ndarray,
    d_root: float,
    is_valid: StateValidityChecker,
    check_motion: MotionValidator,
    clearance: ClearanceFn | None,
    chance: ChanceConstraint | None = None,
) -> Strategies:
    """The strategies ``config`` selects: the paper's (:meth:`Strategies.paper`) where an option is off."""
    out = replace(Strategies.paper(dq), chance=chance)
    deforming = config.goal_completion or config.perturbations > 0
    ends = EndpointModel.from_library(library) if deforming or config.repair else None
    if config.node_selection == "informed":
        informed = Informed.build(
            space, dq, goal, table=select_child.table(), p_start=p_start, d_root=d_root,
            node_bias=config.node_bias, child_bias=config.informed_bias, per_tree=select_child.draw >= 0,
            legacy=config.legacy_loop,
        )  # fmt: skip
        out = replace(out, node_choice=informed, child_tilt=informed)
    if deforming:
        out = replace(out, extension=Deformation(dq, space.variant_state, ends, goal, config))
    if config.repair:
        bumps = bump_basis(library.phase, config.repair_bumps)
        out = replace(out, repair=CollisionRepair(space, ends, bumps, clearance, is_valid, goal, config))
    if config.postprocess == "shortcut":
        shortcut = Shortcut(
            dq, space.variant_state, select_child, goal, check_motion, config.waypoint_step, config.shortcut_rounds,
            chance,
        )  # fmt: skip
        out = replace(out, postprocess=shortcut)
    return out


def _stitch(tree: Tree, nodes: list[int], dq: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, J) the joint path q0 -> the nodes' primitives, and the (M + 1,) rows where each primitive ends."""
    parts, bounds, row = [q0[None]], [0], 0
    for n in nodes:
        parts.append(tree.q[tree.parent[n]] + tree.trajectory(n, dq)[1:])
        row += dq.shape[1] - 1
        bounds.append(row)
    return np.concatenate(parts, axis=0), np.array(bounds if nodes else [0], np.int64)


def _make_plan(
    tree: Tree,
    nodes: list[int],
    dq: np.ndarray,
    space: SampleSpace,
    draw: int,
    status: PlanStatus,
    n_state_checks: int,
    n_motion_checks: int,
    n_iter: int,
    t_start: float,
    problem: PlanningProblem,
) -> Plan:
    """The :class:`Plan` of the path ``nodes`` of a grown tree."""
    q, bounds = _stitch(tree, nodes, dq, problem.start_q)
    cols = np.array([tree.col[n] for n in nodes], np.int64)
    states = np.array([int(space.states[tree.kidx[n]]) for n in nodes], np.int64)
    variants = np.array([int(space.variant_index[c]) for c in cols], np.int64)
    kid = np.array(tree.kidx, np.int64)
    col = np.array(tree.col, np.int64)
    search = SearchTree(
        parent=np.array(tree.parent, np.int64),
        state=np.where(kid >= 0, space.states[np.maximum(kid, 0)], -1),
        variant=np.where(col >= 0, space.variant_index[np.maximum(col, 0)], -1),
        q_end=np.stack(tree.q),
        depth=np.array(tree.depth, np.int64),
    )
    end = nodes[-1] if nodes else 0
    offsets = np.zeros((len(nodes), dq.shape[2]))
    for m, n in enumerate(nodes):
        if tree.offset[n] is not None:
            offsets[m] = tree.offset[n]
    return Plan(
        status=status,
        nodes=np.array(nodes, np.int64),
        states=states,
        variants=variants,
        q=q,
        segment_bounds=bounds,
        log_prob=path_log_prob(space, cols, draw=None if draw < 0 else draw),
        tree=search,
        num_state_checks=int(n_state_checks),
        num_iterations=int(n_iter),
        time_s=time.perf_counter() - t_start,
        slice_name=space.slice_name,
        goal_distance=float(tree.dist[end]),
        draw=draw,
        num_motion_checks=int(n_motion_checks),
        cost=path_length(q),
        goal_position=problem.goal_position,
        endpoint_offsets=offsets,
        posterior_draw=_posterior_draw(space, draw),
    )


def _posterior_draw(space: SampleSpace, draw: int) -> int:
    """The flat posterior draw of the space's table ``draw`` (-1 for mixed draws or an unknown index)."""
    if draw < 0 or space.draw_index is None:
        return -1
    return int(space.draw_index[draw])
