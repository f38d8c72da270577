"""Termination conditions for the planner, as values (OMPL's PlannerTerminationCondition idea).

A condition is a callable of the planner's :class:`Progress` that returns True when planning
must stop. They compose with :func:`any_of` / :func:`all_of`::

    stop = any_of(max_iterations(5000), time_limit(2.0))
    plan(problem, space, library, ..., termination=stop)

Iteration limits keep a plan reproducible (same seed, same plan); a wall-clock limit only
changes the result when it fires first.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from bayeskino.containers import PlannerConfig
from bayeskino.errors import ConfigError

__all__ = ["Progress", "Termination", "all_of", "any_of", "from_config", "max_iterations", "time_limit"]


@dataclass(slots=True)
class Progress:
    """What a termination condition may look at; updated by the planner every iteration.

    Attributes:
        iterations: iterations of the main loop done so far.
        tree_size: nodes in the tree.
        start_time: ``time.perf_counter()`` when planning began, s.
    """

    iterations: int = 0
    tree_size: int = 1
    start_time: float = field(default_factory=time.perf_counter)

    @property
    def elapsed_s(self) -> float:
        """Wall time since the start, s."""
        return time.perf_counter() - self.start_time


@dataclass(frozen=True, slots=True)
class Termination:
    """A named stop rule: ``cond(progress) -> True`` to stop.

    Attributes:
        cond: the rule.
        name: readable description (reported when it fires).
        timed: whether the rule reads the wall clock (then the status is TIMEOUT by time).
    """

    cond: Callable[[Progress], bool]
    name: str
    timed: bool = False

    def __call__(self, progress: Progress) -> bool:
        """True when planning must stop."""
        return bool(self.cond(progress))


def max_iterations(n: int) -> Termination:
    """Stop after ``n`` iterations of the main loop (Algorithm 1's N_max)."""
    if n < 1:
        raise ConfigError(f"max_iterations needs n >= 1, got {n}.")
    return Termination(lambda p: p.iterations >= n, f"max_iterations({n})")


def time_limit(seconds: float) -> Termination:
    """Stop once ``seconds`` of wall time have passed."""
    if not seconds > 0:
        raise ConfigError(f"time_limit needs seconds > 0, got {seconds}.")
    return Termination(lambda p: p.elapsed_s >= seconds, f"time_limit({seconds:g} s)", timed=True)


def any_of(*conds: Termination) -> Termination:
    """Stop when any of ``conds`` says stop (OMPL plannerOrTerminationCondition)."""
    if not conds:
        raise ConfigError("any_of needs at least one condition.")
    return Termination(
        lambda p: any(c(p) for c in conds), " | ".join(c.name for c in conds), any(c.timed for c in conds)
    )


def all_of(*conds: Termination) -> Termination:
    """Stop when all of ``conds`` say stop (OMPL plannerAndTerminationCondition)."""
    if not conds:
        raise ConfigError("all_of needs at least one condition.")
    return Termination(
        lambda p: all(c(p) for c in conds), " & ".join(c.name for c in conds), any(c.timed for c in conds)
    )


def from_config(config: PlannerConfig) -> Termination:
    """``max_iterations(config.max_iterations)``, or-ed with ``time_limit`` when one is set."""
    it = max_iterations(config.max_iterations)
    return it if config.time_limit_s is None else any_of(it, time_limit(config.time_limit_s))
