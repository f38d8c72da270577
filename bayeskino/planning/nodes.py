"""The growing search tree of Algorithm 1 and its sampling pool G (Python lists, frozen at the end)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Pool", "Tree"]


@dataclass
class Tree:
    """The growing search tree (Python lists; frozen into a SearchTree at the end).

    Per node: end configuration ``q`` (J,) rad, ``parent``, sample-space column ``col``, state
    index ``kidx`` (-1 and -1 at the root), ``depth``, number of ``children``, end-effector
    distance ``dist`` to the goal (m), its primitive ``traj`` (P, J) when it differs from the
    library's variant (deformed or repaired, else None), its endpoint ``offset`` (J,) or None,
    and ``visits``: bit k set when the path to the node visits state index k. ``remaining``
    holds each extended node's (V,) columns not drawn yet.
    """

    q: list[np.ndarray] = field(default_factory=list)
    parent: list[int] = field(default_factory=list)
    col: list[int] = field(default_factory=list)
    kidx: list[int] = field(default_factory=list)
    depth: list[int] = field(default_factory=list)
    children: list[int] = field(default_factory=list)
    dist: list[float] = field(default_factory=list)
    remaining: dict[int, np.ndarray] = field(default_factory=dict)
    traj: list[np.ndarray | None] = field(default_factory=list)
    offset: list[np.ndarray | None] = field(default_factory=list)
    visits: list[int] = field(default_factory=list)

    def add(
        self,
        q: np.ndarray,
        parent: int,
        col: int,
        kidx: int,
        depth: int,
        dist: float,
        traj: np.ndarray | None = None,
        offset: np.ndarray | None = None,
    ) -> int:
        """Append a node (``parent`` -1 for the root) and return its index."""
        self.visits.append((self.visits[parent] if parent >= 0 else 0) | (1 << kidx if kidx >= 0 else 0))
        self.traj.append(traj)
        self.offset.append(offset)
        self.q.append(q)
        self.parent.append(parent)
        self.col.append(col)
        self.kidx.append(kidx)
        self.depth.append(depth)
        self.children.append(0)
        self.dist.append(dist)
        return len(self.q) - 1

    def path(self, node: int) -> list[int]:
        """The nodes from the root's first child down to ``node`` (the root itself excluded)."""
        out = []
        while node > 0:
            out.append(node)
            node = self.parent[node]
        return out[::-1]

    def trajectory(self, node: int, dq: np.ndarray) -> np.ndarray:
        """(P, J) the (possibly deformed) primitive that produced ``node``; ``dq`` the (V, P, J) variants."""
        t = self.traj[node]
        return dq[self.col[node]] if t is None else t


class Pool:
    """The sampling pool G with O(1) removal and a weight per node.

    The weights live in a growing numpy array in the items' order, and so do their running sums
    (``numpy.cumsum``'s sequential sums, extended on every add and recomputed from the first
    changed item after a removal), so a weighted draw costs one ``searchsorted`` instead of a
    ``cumsum`` over the pool: the same sums of the same values in the same order, the same draws.
    """

    def __init__(self) -> None:
        self.items: list[int] = []
        self._w = np.empty(64)
        self._c = np.empty(64)  # running sums of _w, valid for the first _valid items
        self._valid = 0
        self.pos: dict[int, int] = {}

    def __len__(self) -> int:
        return len(self.items)

    @property
    def weights(self) -> np.ndarray:
        """(n,) the items' weights, in the items' order (a view)."""
        return self._w[: len(self.items)]

    def add(self, node: int, weight: float = 1.0) -> None:
        """Put ``node`` in the pool with a selection weight."""
        n = len(self.items)
        if n == self._w.size:
            self._w = np.concatenate([self._w, np.empty(n)])
            self._c = np.concatenate([self._c, np.empty(n)])
        self.pos[node] = n
        self.items.append(node)
        self._w[n] = weight
        if self._valid == n:  # extend the running sums: cumsum's next term
            self._c[n] = self._w[n] if n == 0 else self._c[n - 1] + self._w[n]
            self._valid = n + 1

    def remove(self, node: int) -> None:
        """Take ``node`` out of the pool (no-op when it is not there)."""
        i = self.pos.pop(node, None)
        if i is None:
            return
        last = self.items.pop()
        if i < len(self.items):
            self.items[i] = last
            self._w[i] = self._w[len(self.items)]
            self.pos[last] = i
        self._valid = min(self._valid, i)

    def cumulative(self) -> np.ndarray:
        """(n,) ``numpy.cumsum(self.weights)`` (a view, bit for bit), brought up to date first."""
        n, v = len(self.items), self._valid
        if v < n:
            if v == 0:
                np.cumsum(self._w[:n], out=self._c[:n])
            else:  # cumsum from the last valid sum: [c[v-1], w[v], ..., w[n-1]] accumulated
                seg = self._w[v - 1 : n].copy()
                seg[0] = self._c[v - 1]
                self._c[v - 1 : n] = np.cumsum(seg)
            self._valid = n
        return self._c[:n]

    def choose(self, rng: np.random.Generator, weighted: bool) -> int:
        """A node drawn uniformly (one ``rng.integers``) or by weight (one ``rng.random``)."""
        if not weighted:
            return self.items[int(rng.integers(len(self.items)))]
        c = self.cumulative()
        i = int(c.searchsorted(rng.random() * c[-1], side="right"))
        return self.items[min(max(i, 0), len(self.items) - 1)]
