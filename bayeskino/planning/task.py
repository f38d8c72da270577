"""The multi-goal bartender task: pick → place (with the shake) → reset, chained.

Each slice has its own sample space and library (one HSMM per slice, as in the paper) and its
own goal point; slice s starts at the configuration where slice s − 1 ended, so the joint path
is continuous across slices. The task succeeds when all three slices succeed; planning stops
at the first slice that fails (its failed plan is kept for diagnosis).

Why the placing plan always shakes: the planner only accepts a plan whose last primitive is in
a valid finishing state of the slice (a state seen at the end of the placing demonstrations),
and each step follows a non-zero entry of the pruned P(k, j | i). When the HSMM has learnt
lift → … → shake → … → place and P_min prunes the small posterior mass on edges that bypass
the shake, every path from a start state to a finishing state passes through the shaking state
(:func:`~bayeskino.planning.sample_space.required_states` computes these states), so every
successful placing plan contains a shaking primitive — whole, with its dynamics.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from bayeskino.containers import SLICE_NAMES, PlannerConfig, PlanningProblem, PrimitiveLibrary, SampleSpace, TaskPlan
from bayeskino.errors import PlanningError
from bayeskino.interfaces import ClearanceFn, EndEffectorFn, MotionValidator, StateValidityChecker
from bayeskino.planning.termination import Termination
from bayeskino.planning.tree import plan

__all__ = ["plan_task"]


def plan_task(
    start_q: np.ndarray,
    goals: Mapping[str, np.ndarray],
    spaces: Mapping[str, SampleSpace],
    libraries: Mapping[str, PrimitiveLibrary],
    *,
    is_valid: StateValidityChecker,
    check_motion: MotionValidator,
    ee_position: EndEffectorFn,
    config: PlannerConfig,
    seed: int,
    tolerance: float | Mapping[str, float] = 0.05,
    slices: Sequence[str] = SLICE_NAMES,
    termination: Termination | None = None,
    q_min: np.ndarray | None = None,
    q_max: np.ndarray | None = None,
    reach: float | None = None,
    attempts: int = 1,
    clearance: ClearanceFn | None = None,
    alternate: PlannerConfig | None = None,
    backtrack: int = 0,
) -> TaskPlan:
    """Plan the slices in order, each from where the previous one ended.

    Args:
        start_q: (J,) start configuration of the first slice, rad (the rest posture).
        goals: slice name -> (3,) goal point of that slice, m (pick: bottle, place: tray,
            reset: rest; see ``bayeskino.containers.SLICE_GOALS``).
        spaces: slice name -> its sample space.
        libraries: slice name -> its primitive library.
        is_valid, check_motion, ee_position: the world's callables (``bayeskino.interfaces``).
        config: planner settings, shared by the slices.
        seed: seed of the task; each slice (and attempt) gets an independent child seed.
        tolerance: δ in m, one for all slices or per slice.
        slices: slice names in task order.
        termination: stop rule per slice (default from ``config``).
        q_min, q_max: (J,) joint limits for the start checks, rad, or None.
        reach: workspace radius for the goal checks, m, or None.
        attempts: tries per slice with fresh seeds before the task fails (1 = the paper).
        clearance: obstacle clearance for ``config.repair`` (default ``is_valid.clearance``).
        alternate: a second planner setting; attempts then alternate between ``config``
            (attempts 1, 3, …) and ``alternate`` (2, 4, …) — e.g. restarts without and with
            collision repair, so each gets its share of a slice's attempts.
        backtrack: how many times a slice that fails all its attempts may send the planner
            back to re-plan the slice before it with fresh seeds (0 = the paper: stop at the
            first failing slice). A slice ends wherever its last primitive ends — the goal point
            fixes the tool, not the arm — and the next slice's primitives, joint-space motions
            learnt from the demonstrated postures, may not reach their goal from a posture far
            from those (a placing plan that ended 1.6 rad away in one joint left the reset
            unsolvable even without obstacles).

    Returns:
        :class:`TaskPlan` with one plan per slice planned (the last one failed if the task did).

    Raises:
        PlanningError: a slice without goal, space or library; ``attempts < 1``.
        InvalidStartError, GoalUnreachableError: from the first slice's checks.
    """
    if attempts < 1:
        raise PlanningError(f"attempts must be >= 1, got {attempts}.")
    if backtrack < 0:
        raise PlanningError(f"backtrack must be >= 0, got {backtrack}.")
    for s in slices:
        for what, m in (("goal", goals), ("sample space", spaces), ("library", libraries)):
            if s not in m:
                raise PlanningError(f"slice {s!r} has no {what}; provide one for each of {list(slices)}.")
    seeds = np.random.SeedSequence(seed).spawn(len(slices))
    plans: list = []
    furthest: list = []  # the failed attempt that got furthest, reported when the task fails
    left = backtrack
    i = 0
    while i < len(slices):
        s = slices[i]
        tol = tolerance[s] if isinstance(tolerance, Mapping) else float(tolerance)
        q = np.asarray(start_q, float) if i == 0 else plans[i - 1].q[-1]
        problem = PlanningProblem(
            start_q=q, goal_position=np.asarray(goals[s], float), goal_tolerance=tol, name=s,
            q_min=q_min, q_max=q_max, reach=reach,
        )  # fmt: skip
        result = None
        # spawn() continues the slice's seed stream, so a re-planned slice gets fresh seeds
        for a, child in enumerate(seeds[i].spawn(attempts)):
            result = plan(
                problem, spaces[s], libraries[s],
                is_valid=is_valid, check_motion=check_motion, ee_position=ee_position,
                config=config if alternate is None or a % 2 == 0 else alternate,
                seed=int(child.generate_state(1)[0]), termination=termination, clearance=clearance,
            )  # fmt: skip
            if result.success:
                break
        assert result is not None
        del plans[i:]
        plans.append(result)
        if result.success:
            i += 1
            continue
        if len(plans) > len(furthest):
            furthest = list(plans)
        if left > 0 and i > 0:
            # the previous slice may have ended where this one cannot start from: re-plan it
            left -= 1
            i -= 1
            continue
        plans = furthest
        break
    return TaskPlan(plans=tuple(plans), slice_names=tuple(slices))
