"""Informed node choice and SELECT_CHILD (beyond the paper): bias Algorithm 1 toward the goal.

``PlannerConfig.node_selection = "informed"`` weights pool nodes by
``exp(-node_bias (d_goal / d_goal(root) + h / h_max))``, with h the fewest HSMM transitions from
the node's state to a finishing state, and tilts SELECT_CHILD's PMF by
``exp(-bias (d_child / d_goal(root) + h_child / h_max))`` (d_child: end-effector distance of the
candidate's endpoint; one batched ``ee_position`` call per node). The support — which
transitions the state machine allows — is unchanged. With ``require_visits``, a node whose path
has not met a demand yet is as far as the way to the nearest state of that demand and on from
it to a finishing state.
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

    Build with :meth:`build`. Keeps a per-node cache of candidate end distances, so use one
    instance per query.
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
    ee_cache: dict[int, np.ndarray] = field(default_factory=dict)  # node -> (V,) candidate end distances, m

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
    ) -> Informed:
        """The heuristic of a query: ``table`` (K, V) the tree's transitions, ``p_start`` (K,) its start states."""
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
            node_bias, child_bias, per_tree,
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
        h = self.root_hops if kidx < 0 else float(self.hops_of(np.array([kidx]), visits)[0])
        return float(np.exp(-self.node_bias * (dist / self.d0 + min(h, self.h_max) / self.h_max)))

    def choose(self, pool: Pool, rng: np.random.Generator) -> int:
        """A draw from the pool by weight."""
        return pool.choose(rng, weighted=True)

    def __call__(self, tree: Tree, node: int, pmf: np.ndarray, w: np.ndarray) -> np.ndarray:
        """SELECT_CHILD's weights ``w`` tilted by ``exp(-child_bias (d_child / d0 + h_child / h_max))``."""
        cand = np.flatnonzero(w > 0)
        d_all = self.ee_cache.get(node)
        if d_all is None:  # a node's candidate endpoints never change: one ee call per node
            n_cols = pmf.size
            support = np.flatnonzero(pmf > 0) if self.per_tree or tree.kidx[node] < 0 else np.arange(n_cols)
            d_all = np.full(n_cols, np.inf)
            d_all[support] = self.goal.distance(tree.q[node] + self.dq[support, -1])
            self.ee_cache[node] = d_all
        d_c = d_all[cand]
        h_c = np.minimum(self.hops_of(self.space.variant_state[cand], tree.visits[node]), self.h_max) / self.h_max
        w = w.copy()
        w[cand] *= np.exp(-self.child_bias * (d_c / self.d0 + h_c))
        return w
