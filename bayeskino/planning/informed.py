"""Informed node choice and SELECT_CHILD (beyond the paper): bias Algorithm 1 toward the goal.

``PlannerConfig.node_selection = "informed"`` weights pool nodes by
``exp(-node_bias (d_goal / d_goal(root) + h / h_max))``, with h the fewest HSMM transitions from
the node's state to a finishing state, and tilts SELECT_CHILD's PMF by
``exp(-bias (d_child / d_goal(root) + h_child / h_max))`` (d_child: end-effector distance of the
candidate's endpoint; one batched ``ee_position`` call per node). The support — which
transitions the state machine allows — is unchanged. With ``require_visits``, a node whose path
has not met a demand yet is as far as the way to the nearest state of that demand and on from
it to a finishing state.

Cost per iteration (issue 21): a node's tilt factors ``exp(-bias (d_child / d0 + h_child / h_max))``
over all its candidate columns are computed once, the first time the node is drawn (one
``ee_position`` batch, one ``exp``); a visit multiplies them in. The h part depends only on the
column's state and on which demands the node's path still misses, so it is one (V,) table per
such set. The loop takes a new undeformed child's goal distance from the parent's batch
(:meth:`Informed.distances`) instead of calling ``ee_position`` again. Every value is the same
float operation on the same operands as in the former per-visit code, which
``PlannerConfig.legacy_loop`` still runs (``legacy``): the same draws, the same plans
(``tests/planning/test_sampling.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bayeskino.containers import SampleSpace
from bayeskino.planning.algorithm1 import GoalTest
from bayeskino.planning.nodes import Pool, Tree

__all__ = ["Informed", "hops_to"]


def hops_to(space: SampleSpace, table: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(K,) fewest transitions of the (K, V) ``table`` from each state to a state of the (K,) mask ``targets``.

    K + 1 where no target can be reached.
    """
    k = space.states.size
    adj = np.zeros((k, k), bool)
    for i in range(k):
        adj[i, np.unique(space.variant_state[table[i] > 0])] = True
    hops = np.full(k, k + 1)
    frontier = np.flatnonzero(targets)
    hops[frontier] = 0
    h = 0
    while frontier.size:
        h += 1
        prev = np.flatnonzero(adj[:, frontier].any(axis=1) & (hops > h))
        hops[prev] = h
        frontier = prev
    return hops


@dataclass(frozen=True)
class Informed:
    """The informed node choice and the informed tilt of SELECT_CHILD (one object: they share h).

    Build with :meth:`build`. Keeps per-node caches of candidate end distances and tilt factors,
    so use one instance per query.
    """

    space: SampleSpace
    dq: np.ndarray  # (V, P, J) variants, rad
    goal: GoalTest
    hops: np.ndarray  # (K,) float, h to a finishing state
    via: tuple[np.ndarray, ...]  # per demand: (K,) h through the demand's nearest state
    inside: tuple[np.ndarray, ...]  # per demand: (K,) bool, the demand's states
    root_hops: float
    h_max: float
    d0: float  # root's goal distance, m (≥ 1e-9)
    node_bias: float
    child_bias: float
    per_tree: bool
    legacy: bool = False  # the per-visit tilt of before issue 21 (PlannerConfig.legacy_loop)
    ee_cache: dict[int, np.ndarray] = field(default_factory=dict)  # node -> (V,) candidate end distances, m
    tilt_cache: dict[int, np.ndarray] = field(default_factory=dict)  # node -> (V,) tilt factors (0 off support)
    state_h: dict[int, np.ndarray] = field(default_factory=dict)  # unmet demands (bits) -> (K,) h per state
    column_h: dict[int, np.ndarray] = field(default_factory=dict)  # unmet demands (bits) -> (V,) min(h, h_max) / h_max

    @classmethod
    def build(
        cls,
        space: SampleSpace,
        dq: np.ndarray,
        goal: GoalTest,
        *,
        table: np.ndarray,
        p_start: np.ndarray,
        d_root: float,
        node_bias: float,
        child_bias: float,
        per_tree: bool,
        legacy: bool = False,
    ) -> Informed:
        """The heuristic of a query: ``table`` (K, V) the tree's transitions, ``p_start`` (K,) its start states.

        ``legacy``: recompute the tilt at every visit, as before issue 21 (the same values).
        """
        n_states = space.states.size
        hops = hops_to(space, table, goal.finishing).astype(float)
        members = [[r for r in range(n_states) if m >> r & 1] for m in goal.demands]
        via_state = {
            r: hops_to(space, table, np.arange(n_states) == r).astype(float) + hops[r] for rs in members for r in rs
        }
        via = [np.min([via_state[r] for r in rs], axis=0) for rs in members]
        inside = [np.isin(np.arange(n_states), rs) for rs in members]
        root_hops = float(hops[p_start > 0].min() + 1)
        if via:
            root_hops = max(root_hops, max(float(v[p_start > 0].min() + 1) for v in via))
        finite = np.concatenate([hops[hops <= n_states], *[v[v <= 2 * n_states] for v in via]])
        h_max = max(1.0, float(finite.max(initial=0.0)) + 1)
        return cls(
            space, dq, goal, hops, tuple(via), tuple(inside), root_hops, h_max, max(d_root, 1e-9),
            node_bias, child_bias, per_tree, legacy,
        )  # fmt: skip

    def hops_of(self, ks: np.ndarray, visits: int) -> np.ndarray:
        """(n,) the heuristic h of children of state indices ``ks`` under a parent with ``visits``."""
        h = self.hops[ks]
        for m, v, ins in zip(self.goal.demands, self.via, self.inside, strict=True):
            if not visits & m:
                h = np.maximum(h, np.where(ins[ks], self.hops[ks], v[ks]))
        return h

    def weight(self, dist: float, kidx: int, visits: int) -> float:
        """Pool weight ``exp(-node_bias (dist / d0 + h / h_max))`` of a node (``kidx`` -1: the root)."""
        if kidx < 0:
            h = self.root_hops
        elif self.legacy:
            h = float(self.hops_of(np.array([kidx]), visits)[0])
        else:
            h = float(self._state_hops(visits)[kidx])
        return float(np.exp(-self.node_bias * (dist / self.d0 + min(h, self.h_max) / self.h_max)))

    def choose(self, pool: Pool, rng: np.random.Generator) -> int:
        """A draw from the pool by weight."""
        return pool.choose(rng, weighted=True)

    def __call__(self, tree: Tree, node: int, pmf: np.ndarray, w: np.ndarray) -> np.ndarray:
        """SELECT_CHILD's weights ``w`` tilted by ``exp(-child_bias (d_child / d0 + h_child / h_max))``."""
        if self.legacy:
            return self._tilt_per_visit(tree, node, pmf, w)
        f = self.tilt_cache.get(node)
        if f is None:
            f = self._factors(tree, node, pmf)
        return w * f

    def distances(self, node: int) -> np.ndarray | None:
        """(V,) goal distances of the node's undeformed candidate endpoints, m (inf off its support), once drawn.

        None before the node's first tilt, and always with ``legacy``.
        """
        return None if self.legacy else self.ee_cache.get(node)

    def _support_distances(self, tree: Tree, node: int, pmf: np.ndarray) -> np.ndarray:
        """(V,) the node's candidate end distances, m, cached per node (one ``ee_position`` batch).

        Computed on its PMF's support (every column with a draw of T per extension), inf elsewhere.
        """
        d_all = self.ee_cache.get(node)
        if d_all is None:  # a node's candidate endpoints never change: one ee call per node
            d_all = self._distances_on(tree, node, self._support(tree, node, pmf))
        return d_all

    def _support(self, tree: Tree, node: int, pmf: np.ndarray) -> np.ndarray:
        """The columns whose end distances a node needs: its PMF's support, or all with a draw per extension."""
        return np.flatnonzero(pmf > 0) if self.per_tree or tree.kidx[node] < 0 else np.arange(pmf.size)

    def _distances_on(self, tree: Tree, node: int, support: np.ndarray) -> np.ndarray:
        """(V,) the node's end distances on ``support`` (inf elsewhere), m, stored in ``ee_cache``."""
        d_all = np.full(self.dq.shape[0], np.inf)
        d_all[support] = self.goal.distance(tree.q[node] + self.dq[support, -1])
        self.ee_cache[node] = d_all
        return d_all

    def _unmet(self, visits: int) -> int:
        """Bit i set when a path with ``visits`` has not met demand i yet."""
        return sum(1 << i for i, m in enumerate(self.goal.demands) if not visits & m)

    def _state_hops(self, visits: int) -> np.ndarray:
        """(K,) :meth:`hops_of` every state index under ``visits``, cached per set of unmet demands."""
        unmet = self._unmet(visits)
        h = self.state_h.get(unmet)
        if h is None:
            h = self.state_h[unmet] = self.hops_of(np.arange(self.hops.size), visits)
        return h

    def _h_term(self, visits: int) -> np.ndarray:
        """(V,) ``min(h_child, h_max) / h_max`` of every column under a parent whose path has ``visits``."""
        unmet = self._unmet(visits)
        h = self.column_h.get(unmet)
        if h is None:
            h = np.minimum(self.hops_of(self.space.variant_state, visits), self.h_max) / self.h_max
            self.column_h[unmet] = h
        return h

    def _factors(self, tree: Tree, node: int, pmf: np.ndarray) -> np.ndarray:
        """(V,) the node's tilt factors on its support (0 elsewhere), computed once per node."""
        support = self._support(tree, node, pmf)
        d = self._distances_on(tree, node, support)[support]
        f = np.zeros(pmf.size)
        f[support] = np.exp(-self.child_bias * (d / self.d0 + self._h_term(tree.visits[node])[support]))
        self.tilt_cache[node] = f
        return f

    def _tilt_per_visit(self, tree: Tree, node: int, pmf: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The tilt as computed before issue 21: the candidates' factors at every visit."""
        cand = np.flatnonzero(w > 0)
        d_all = self._support_distances(tree, node, pmf)
        d_c = d_all[cand]
        h_c = np.minimum(self.hops_of(self.space.variant_state[cand], tree.visits[node]), self.h_max) / self.h_max
        w = w.copy()
        w[cand] *= np.exp(-self.child_bias * (d_c / self.d0 + h_c))
        return w
