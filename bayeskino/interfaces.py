"""Numpy-typed callables that connect the planner to a world (OMPL's validity-checker split).

The planner never imports :mod:`bayeskino.robot`; it receives three plain callables that
satisfy these protocols (and, for the collision-repair option, a fourth: the clearance).
:func:`bayeskino.robot.make_validity` builds them for the Kinova Gen3 and a
:class:`~bayeskino.containers.Scene` (the clearance as ``is_valid.clearance``); tests build
them for pure-numpy toy worlds.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = ["ClearanceFn", "EndEffectorFn", "MotionValidator", "StateValidityChecker"]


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
