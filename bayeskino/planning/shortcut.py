"""Shortcut post-processing (beyond the paper, ``PlannerConfig.postprocess = "shortcut"``).

Removes runs of primitives whose removal the state machine allows and that shorten the
joint-space path length while the shifted rest stays collision-free and still ends at the goal
in a finishing state — every remaining primitive is kept whole, so its dynamics are untouched.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeskino.interfaces import MotionValidator
from bayeskino.planning.algorithm1 import ChildPMF, GoalTest, visits_ok
from bayeskino.planning.motions import checkpoints, path_length
from bayeskino.planning.nodes import Tree
from bayeskino.planning.strategies import ChanceCheck

__all__ = ["Shortcut"]


@dataclass(frozen=True)
class Shortcut:
    """Drop runs of primitives when the state machine allows it and the path gets shorter.

    Removing primitives a..b-1 shifts every later primitive by the removed displacement; the
    shifted rest is re-checked in full and must still end within δ in a finishing state (and
    meet the goal's visit demands). New (shifted) primitives are added to the tree as a branch,
    so the plan stays a tree path.

    Attributes:
        dq: (V, P, J) the variants, rad.
        variant_state: (V,) column -> state index.
        select_child: the tree's PMFs (its start PMF and transition table say what may follow what).
        goal: the goal test.
        check_motion: ``(T, J) -> bool`` for the shifted primitives.
        waypoint_step: check resolution, rad.
        rounds: most shortcuts accepted.
        chance: the chance constraint every shifted primitive must meet too, or None.
    """

    dq: np.ndarray
    variant_state: np.ndarray
    select_child: ChildPMF
    goal: GoalTest
    check_motion: MotionValidator
    waypoint_step: float
    rounds: int
    chance: ChanceCheck | None = None

    def __call__(self, tree: Tree, nodes: list[int]) -> tuple[list[int], int]:
        """``(shortened path, motion checks spent)`` for the path ``nodes`` (root excluded) of ``tree``."""
        vs, goal = self.variant_state, self.goal
        table = self.select_child.table()
        start = self.select_child.start
        checks = 0

        def allowed(prev_col: int, nxt_col: int) -> bool:
            if prev_col < 0:
                return start[nxt_col] > 0
            return table[vs[prev_col], nxt_col] > 0

        for _ in range(self.rounds):
            improved = False
            cols = [tree.col[n] for n in nodes]
            trajs = [tree.trajectory(n, self.dq) for n in nodes]
            lengths = [path_length(t) for t in trajs]
            m = len(cols)
            for span in range(m - 1, 0, -1):
                for a in range(0, m - span + 1):
                    b = a + span
                    new = cols[:a] + cols[b:]
                    if not new or sum(lengths[:a]) + sum(lengths[b:]) >= sum(lengths):
                        continue
                    prev = cols[a - 1] if a > 0 else -1
                    if b < m and not allowed(prev, cols[b]):
                        continue
                    if b == m and not goal.finishing[vs[new[-1]]]:
                        continue
                    if goal.demands:
                        mask = 0
                        for c_new in new:
                            mask |= 1 << int(vs[c_new])
                        if not visits_ok(mask, goal.demands):
                            continue
                    q = tree.q[nodes[a - 1]] if a > 0 else tree.q[0]
                    ok, qs = True, []
                    for n_old, t in zip(nodes[b:], trajs[b:], strict=True):
                        checks += 1
                        if not bool(self.check_motion(checkpoints(q + t, self.waypoint_step))) or (
                            self.chance is not None and not self.chance(q, tree.col[n_old], t)
                        ):
                            ok = False
                            break
                        q = q + t[-1]
                        qs.append(q)
                    if not ok:
                        continue
                    d_end = float(np.linalg.norm(np.asarray(goal.ee_position(q[None]), float)[0] - goal.position))
                    if d_end > goal.tolerance:
                        continue
                    parent = nodes[a - 1] if a > 0 else 0
                    new_nodes = nodes[:a]
                    dists = goal.distance(np.stack(qs)) if qs else []
                    for n_old, qn, dn in zip(nodes[b:], qs, dists, strict=True):
                        c = tree.col[n_old]
                        ck = int(vs[c])
                        parent = tree.add(
                            qn, parent, c, ck, tree.depth[parent] + 1, float(dn), tree.traj[n_old], tree.offset[n_old]
                        )
                        tree.children[tree.parent[parent]] += 1
                        new_nodes.append(parent)
                    nodes = new_nodes
                    improved = True
                    break
                if improved:
                    break
            if not improved:
                break
        return nodes, checks
