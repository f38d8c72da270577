"""Numpy-typed callables that connect the planner to a world (OMPL's validity-checker split).

The planner never imports :mod:`bayeskino.robot`; it receives three plain callables that
satisfy these protocols (and, for the collision-repair option, a fourth: the clearance).
:func:`bayeskino.robot.make_validity` builds them for the Kinova Gen3 and a
:class:`~bayeskino.containers.Scene` (the clearance as ``is_valid.clearance``); tests build
them for pure-numpy toy worlds.

:func:`densify` is the one resolution rule of a motion check: the planner's checkpoints and
``make_validity``'s ``check_motion`` both interpolate a joint path with it, so the two sides
of the split agree on what "every waypoint (densified)" means.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = ["ClearanceFn", "EndEffectorFn", "MotionValidator", "StateValidityChecker", "densify"]


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """Insert linearly interpolated waypoints so no joint moves more than ``step`` between rows.

    A segment whose largest joint change is ``n * step`` up to floating-point rounding (a
    relative 1e-12) gets ``n`` sub-steps, not ``n + 1``.

    Args:
        path: (P, J) joint waypoints, rad.
        step: largest allowed per-joint change between consecutive rows, rad (> 0).

    Returns:
        (T, J) with T ≥ P; the original rows are kept, in order (a path of fewer than two
        rows is returned as it is).
    """
    path = np.asarray(path, float)
    if path.shape[0] < 2:
        return path
    d = np.abs(np.diff(path, axis=0)).max(axis=1)
    n = np.maximum(1, np.ceil(d / step - 1e-12).astype(np.int64))  # sub-steps per segment
    seg = np.repeat(np.arange(n.size), n)
    frac = (np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    out = path[seg] + frac[:, None] * (path[seg + 1] - path[seg])
    return np.concatenate([out, path[-1:]], axis=0)


class StateValidityChecker(Protocol):
    """``is_valid(q (B, J) rad) -> (B,) bool``: collision-free and within joint limits."""

    def __call__(self, q: np.ndarray, /) -> np.ndarray:  # pragma: no cover - protocol
        """Return one boolean per configuration."""
        ...


class MotionValidator(Protocol):
    """``check_motion(q (T, J) rad) -> bool``: every waypoint (densified) is valid."""

    def __call__(self, q: np.ndarray, /) -> bool:  # pragma: no cover - protocol
        """Return True when the whole joint path is valid."""
        ...


class EndEffectorFn(Protocol):
    """``ee_position(q (B, J) rad) -> (B, 3) m``: tool-point position in the world frame."""

    def __call__(self, q: np.ndarray, /) -> np.ndarray:  # pragma: no cover - protocol
        """Return the end-effector (tool) positions."""
        ...


class ClearanceFn(Protocol):
    """``clearance(q (B, J) rad) -> (B,) m``: signed distance to the nearest obstacle beyond the margin.

    Positive where the configuration keeps the safety margin to every obstacle, negative
    inside it (penetration). It only has to be exact where it is small (a few cm); farther
    values may be a lower bound. It need not cover self-collision or the joint limits: the
    planner always re-checks a repaired primitive with the validity checker.
    """

    def __call__(self, q: np.ndarray, /) -> np.ndarray:  # pragma: no cover - protocol
        """Return one signed clearance per configuration."""
        ...
