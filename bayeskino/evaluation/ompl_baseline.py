"""OMPL RRTConnect in joint space: the geometric baseline of the evaluation.

OMPL seeds one global generator per process (``ou.RNG.setSeed`` works once, before any
sampler exists, and refuses 0). The first call in a process seeds it with the trial's seed;
later calls in the same process continue that stream, so RRTConnect results are
reproducible run to run with the inline executor but may differ between executors. The
bayeskino planners carry their own seeds and are identical under every executor.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bayeskino.containers.robot import RobotSpec

__all__ = ["rrtconnect"]

_SEEDED = False


def rrtconnect(
    spec: RobotSpec,
    is_valid: Callable[[np.ndarray], np.ndarray],
    start: np.ndarray,
    goal: np.ndarray,
    *,
    step: float,
    time_limit_s: float,
    seed: int,
    simplify: bool = True,
) -> np.ndarray | None:
    """Plan a joint-space path from ``start`` to ``goal`` with OMPL's RRTConnect.

    Motions are validated by densifying each edge to ``step`` rad and checking all points in
    one batched ``is_valid`` call (an ``ob.MotionValidator`` subclass).

    Args:
        spec: the robot (joint bounds; continuous joints are bounded to ±2π here).
        is_valid: ``(B, J) -> (B,)`` validity of configurations.
        start, goal: (J,) configurations, rad.
        step: edge densification step, rad.
        time_limit_s: solve time, s.
        seed: seeds OMPL's global generator on the first call in this process.
        simplify: shortcut the path (then re-interpolated).

    Returns:
        (T, J) waypoints from start to goal, or None when no exact solution was found.
    """
    global _SEEDED
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    from bayeskino.interfaces import densify

    ou.setLogLevel(ou.LOG_ERROR)
    if not _SEEDED:
        ou.RNG.setSeed(int(seed) % (2**31 - 2) + 1)
        _SEEDED = True
    j = spec.num_joints
    lo = np.where(spec.continuous, -2 * np.pi, spec.q_min)
    hi = np.where(spec.continuous, 2 * np.pi, spec.q_max)
    space = ob.RealVectorStateSpace(j)
    bounds = ob.RealVectorBounds(j)
    for i in range(j):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def to_np(s: object) -> np.ndarray:
        return np.array([s[i] for i in range(j)])  # type: ignore[index]

    class Checker(ob.StateValidityChecker):
        def isValid(self, s: object) -> bool:
            return bool(is_valid(to_np(s)[None])[0])

    class Motion(ob.MotionValidator):
        def checkMotion(self, s1: object, s2: object) -> bool:
            path = densify(np.stack([to_np(s1), to_np(s2)]), step)
            return bool(np.all(is_valid(path)))

    si.setStateValidityChecker(Checker(si))
    si.setMotionValidator(Motion(si))
    si.setup()
    s0, s1 = space.allocState(), space.allocState()
    for i in range(j):
        s0[i] = float(start[i])
        s1[i] = float(goal[i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(s0, s1)
    planner = og.RRTConnect(si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    status = planner.solve(float(time_limit_s))
    if str(status) != "Exact solution":
        return None
    path = pdef.getSolutionPath()
    if simplify:
        og.PathSimplifier(si).simplifyMax(path)
    states = np.array([to_np(path.getState(k)) for k in range(path.getStateCount())])
    return densify(states, step)
