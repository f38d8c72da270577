"""The strategies :func:`bayeskino.planning.algorithm1.grow` is handed, and the paper's own.

Each protocol is one place where bayeskino goes beyond the pseudo-code: the node choice
(line 7), a tilt of SELECT_CHILD's PMF (line 9), the extension Δq = E(k, j) (line 10), a
collision repair (after line 11), a chance constraint on the accepted primitives (after line 11)
and a post-processing of the found path (after line 28). :meth:`Strategies.paper` is
Algorithm 1 as published: :class:`UniformNodes` and :class:`Variants`, no tilt, no repair, no
chance constraint, no post-processing. bayeskino's strategies live in
:mod:`~bayeskino.planning.informed`, :mod:`~bayeskino.planning.extend` and
:mod:`~bayeskino.planning.shortcut`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from bayeskino.planning.nodes import Pool, Tree

__all__ = [
    "ChanceCheck",
    "ChildTilt",
    "Extension",
    "NodeChoice",
    "PostProcess",
    "Repair",
    "RepairResult",
    "Strategies",
    "UniformNodes",
    "Variants",
]


class NodeChoice(Protocol):
    """Line 7, parentN = U(G): a node's pool weight and the draw from the pool."""

    def weight(self, dist: float, kidx: int, visits: int) -> float:
        """Pool weight of a node at ``dist`` m from the goal, in state index ``kidx``, with path ``visits``."""
        ...

    def choose(self, pool: Pool, rng: np.random.Generator) -> int:
        """The node to extend."""
        ...


class ChildTilt(Protocol):
    """A reweighting of line 9's PMF (same support) before SELECT_CHILD draws from it."""

    def __call__(self, tree: Tree, node: int, pmf: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(V,) new weights from ``w`` = ``pmf`` × columns not drawn yet (never modified in place)."""
        ...

    def distances(self, node: int) -> np.ndarray | None:
        """(V,) goal distances of the node's undeformed candidate endpoints, m, when the tilt has them, else None.

        The loop takes a new child's goal distance from them instead of calling ``ee_position``
        again; they must equal ``GoalTest.distance`` of those endpoints bit for bit.
        """
        ...


class Extension(Protocol):
    """Line 10, Δq = E(k, j): the candidate primitives of drawn columns, and which valid ones to keep."""

    def candidates(
        self, cols: np.ndarray, q_par: np.ndarray, rng: np.random.Generator
    ) -> tuple[list[int], list[np.ndarray | None], list[np.ndarray]]:
        """Per candidate: its column, its endpoint offset (J,) or None, its trajectory dq (P, J) rad.

        Offset None means the trajectory is the column's variant itself, undeformed (the loop
        then reuses the variant's check points, :class:`~bayeskino.planning.sampling.CheckpointCache`).
        """
        ...

    def keep(self, dist: np.ndarray, room: int) -> np.ndarray:
        """Indices (in adding order) of the valid candidates at (n,) goal distances to add; ``room`` = K − children."""
        ...


#: ``(candidate index, repaired trajectory or None when the repair failed, its endpoint offset,
#: configurations checked)``.
RepairResult = tuple[int, np.ndarray | None, np.ndarray | None, int]


class Repair(Protocol):
    """After line 11: bend colliding candidates around the obstacle."""

    def __call__(
        self,
        q_par: np.ndarray,
        cand_cols: list[int],
        cand_offs: list[np.ndarray | None],
        trajs: list[np.ndarray],
        seg_flags: list[np.ndarray],
        ok: list[bool],
    ) -> list[RepairResult]:
        """Repairs tried for the candidates (``seg_flags``: per-checkpoint validity, ``ok``: all valid)."""
        ...


class ChanceCheck(Protocol):
    """After line 11: ``(q_par (J,), column, dq (P, J)) -> bool``, the primitive meets P(collision) ≤ ε."""

    def __call__(self, q_par: np.ndarray, col: int, traj: np.ndarray) -> bool:
        """Whether the (already collision-free) primitive q_par + traj is accepted."""
        ...


#: After line 28: ``(tree, path) -> (new path, motion checks spent)``; may add nodes to the tree.
PostProcess = Callable[[Tree, list[int]], tuple[list[int], int]]


class UniformNodes:
    """The paper's line 7: every pool node equally likely."""

    def weight(self, dist: float, kidx: int, visits: int) -> float:
        """1 for every node."""
        return 1.0

    def choose(self, pool: Pool, rng: np.random.Generator) -> int:
        """A uniform draw from the pool."""
        return pool.choose(rng, weighted=False)


@dataclass(frozen=True)
class Variants:
    """The paper's line 10: Δq is the library variant itself; every valid one is kept.

    Attributes:
        dq: (V, P, J) the variants' trajectories, rad (:func:`~bayeskino.planning.motions.variant_table`).
    """

    dq: np.ndarray

    def candidates(
        self, cols: np.ndarray, q_par: np.ndarray, rng: np.random.Generator
    ) -> tuple[list[int], list[np.ndarray | None], list[np.ndarray]]:
        """One candidate per drawn column, undeformed."""
        return [int(c) for c in cols], [None] * len(cols), [self.dq[c] for c in cols]

    def keep(self, dist: np.ndarray, room: int) -> np.ndarray:
        """All of them, in drawing order."""
        return np.arange(dist.size)


@dataclass(frozen=True)
class Strategies:
    """What :func:`grow` is handed beyond the paper's loop (:meth:`paper`: Algorithm 1 itself)."""

    node_choice: NodeChoice
    extension: Extension
    child_tilt: ChildTilt | None = None
    repair: Repair | None = None
    postprocess: PostProcess | None = None
    chance: ChanceCheck | None = None

    @classmethod
    def paper(cls, dq: np.ndarray) -> Strategies:
        """Algorithm 1 as published: uniform node choice, the variants as they are, nothing else."""
        return cls(node_choice=UniformNodes(), extension=Variants(dq))
