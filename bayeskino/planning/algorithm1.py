"""Algorithm 1 of the paper: the random tree over primitive endpoints, with its extensions passed in.

:func:`grow` is the paper's loop, each pseudo-code line as a comment beside the code that
implements it. What the paper fixes is in the loop; what bayeskino varies is a strategy it is
handed (:class:`~bayeskino.planning.strategies.Strategies`): the node choice (line 7), a tilt
of SELECT_CHILD's PMF (line 9), the extension Δq = E(k, j) (line 10), a collision repair
(after line 11) and a post-processing of the found path (after line 28).
:meth:`Strategies.paper <bayeskino.planning.strategies.Strategies.paper>` holds the paper's
choices; the options of :class:`~bayeskino.containers.PlannerConfig` are other strategies,
wired by :func:`bayeskino.planning.plan`. The choices the pseudo-code leaves open:

* **Start.** The root is a virtual node at q0 whose "PMF" is π(k) P(j | k) (lines 1–2:
  k ~ U(π) over the valid start states, j ~ P(j | k) = Ŝ_{k,j}). The first iteration can only
  pick the root, so it draws exactly the paper's first primitive; the root then stays in the
  pool like any node (up to K children), so a tree whose first draw is blocked by an obstacle
  is not dead — the one deviation from the pseudo-code, needed because line 3 never checks the
  first primitive.
* **Node choice** (line 7) is uniform over the pool. A node leaves the pool when it has K
  children, sits at depth D, is in a dead-end state, or its PMF is exhausted (line 20). Nodes
  are removed as soon as they violate a limit rather than when next drawn; this only skips the
  iterations Algorithm 1 would spend discovering it, so the sequence of extensions has the
  same distribution.
* **SELECT_CHILD** (line 9) samples (k, j) from P(k, j | i = node state) *without
  replacement* per node (a rejected or accepted (k, j) is never drawn again from that node).
* **Extension** (lines 10–13): Δq = E(k, j) moves the node to q + E(k, j); the *whole*
  primitive q + dq(phase), at the check resolution of :func:`~bayeskino.planning.motions.checkpoints`,
  must pass ``check_motion`` (collision-free and within joint limits) — the text's rule, not
  only the pseudo-code's endpoint test.
* **Goal** (line 6): success when a new node's end effector (``ee_position`` of its end
  configuration) is within δ of the goal *and* its state is a valid finishing state of the
  slice (:class:`GoalTest`). The goal is tested at primitive ends only: stopping mid-primitive
  would cut its dynamics.
* **Stop** at success, when the termination condition fires (N_max iterations, time limit;
  status TIMEOUT), or when the pool is empty (the discrete space is exhausted; status
  GOAL_UNREACHABLE). A failed search still returns the path to the node nearest the goal.
* **Chance constraint** (bayeskino's ``chance_epsilon`` < 1): a candidate that passes line 11
  must also have a collision probability ≤ ε under the deviation model of
  :mod:`~bayeskino.planning.chance` (``Strategies.chance``); with ε = 1 nothing more is checked.
* **Batching.** With ``batch_children = B > 1`` one extension draws up to B children (without
  replacement) and checks all their waypoints in a single ``is_valid`` call.

Same seed, same tree: every random choice comes from the one generator handed to :func:`grow`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeskino.containers import PlanStatus, SampleSpace
from bayeskino.interfaces import EndEffectorFn, MotionValidator, StateValidityChecker
from bayeskino.planning.motions import checkpoints
from bayeskino.planning.nodes import Pool, Tree
from bayeskino.planning.sampling import CheckpointCache, choice_without_replacement
from bayeskino.planning.strategies import ChanceCheck, ChildTilt, Repair, Strategies
from bayeskino.planning.termination import Progress, Termination

__all__ = ["ChildPMF", "GoalTest", "Growth", "TreeLimits", "grow", "visits_ok"]


def visits_ok(visits: int, demands: tuple[int, ...]) -> bool:
    """Whether a path's visited-state bits meet every demand (share a bit with each of its masks)."""
    return all(visits & m for m in demands)


@dataclass(frozen=True)
class ChildPMF:
    """Line 5, SELECT_CHILD = PMF(P(k, j | i)): the PMF over the (V,) columns of a node's state.

    Attributes:
        start: (V,) the root's PMF π(k) P(j | k) (lines 1–2).
        p_next: (R, K, V) P(k, j | i) per posterior draw of T.
        draw: the tree's draw, or -1 for a fresh draw at every extension.
    """

    start: np.ndarray
    p_next: np.ndarray
    draw: int

    @classmethod
    def of(cls, space: SampleSpace, p_start: np.ndarray, draw: int) -> ChildPMF:
        """The PMFs of a sample space: ``p_start`` (K,) the start states π, ``draw`` as above."""
        score = np.zeros(space.variant_state.size)  # (V,) P(j | k) of every column
        for k in range(space.states.size):
            cols = np.flatnonzero(space.variant_state == k)
            score[cols] = space.p_variant[k, : cols.size]
        return cls(start=p_start[space.variant_state] * score, p_next=space.p_next, draw=draw)

    def __call__(self, kidx: int, rng: np.random.Generator) -> np.ndarray:
        """(V,) the PMF of a node in state index ``kidx`` (-1: the root); draws T when ``draw`` is -1."""
        if kidx < 0:
            return self.start
        return self.p_next[self.draw if self.draw >= 0 else int(rng.integers(self.p_next.shape[0])), kidx]

    def table(self) -> np.ndarray:
        """(K, V) the tree's table: its draw, or the mean over the draws with a draw per extension."""
        return self.p_next[self.draw] if self.draw >= 0 else self.p_next.mean(0)


@dataclass(frozen=True)
class GoalTest:
    """Line 6's ``|currentN.q − q_goal| ≤ δ`` through forward kinematics, and the finishing state.

    Attributes:
        position: (3,) goal point, m.
        tolerance: δ, m.
        ee_position: ``(B, J) -> (B, 3)`` end-effector positions, m.
        finishing: (K,) bool, the valid finishing states (by state index).
        demands: bit masks of state indices; the path must visit a state of each (empty: the
            paper; bayeskino's ``require_visits``).
    """

    position: np.ndarray
    tolerance: float
    ee_position: EndEffectorFn
    finishing: np.ndarray
    demands: tuple[int, ...] = ()

    def distance(self, q: np.ndarray) -> np.ndarray:
        """(B,) end-effector distance to the goal of (B, J) configurations, m."""
        d = np.asarray(self.ee_position(q), float) - self.position
        return np.sqrt(np.add.reduce(d * d, axis=1))  # np.linalg.norm(d, axis=1)'s own sum, without its checks

    def reached(self, dist: float, kidx: int, visits: int) -> bool:
        """Whether a node at ``dist`` m in state index ``kidx`` with path ``visits`` is a goal node."""
        return dist <= self.tolerance and bool(self.finishing[kidx]) and visits_ok(visits, self.demands)


@dataclass(frozen=True)
class TreeLimits:
    """K, D and the check resolution of Algorithm 1, the children drawn per extension, and the loop's variant.

    ``legacy``: recompute every candidate's check points and draw with ``Generator.choice``
    (``PlannerConfig.legacy_loop``); else cached check points and
    :func:`~bayeskino.planning.sampling.choice_without_replacement` (same draws).
    """

    max_children: int
    max_depth: int
    waypoint_step: float
    batch_children: int = 1
    legacy: bool = False


@dataclass(frozen=True)
class Growth:
    """The outcome of :func:`grow`: the tree, the path to its goal (or nearest) node, the counts."""

    tree: Tree
    nodes: list[int]
    status: PlanStatus
    num_iterations: int
    num_state_checks: int
    num_motion_checks: int


def _in_collision(
    q_par: np.ndarray,
    cand_cols: list[int],
    cand_offs: list[np.ndarray | None],
    trajs: list[np.ndarray],
    step: float,
    is_valid: StateValidityChecker,
    check_motion: MotionValidator,
    repair: Repair | None,
    chance: ChanceCheck | None = None,
    cache: CheckpointCache | None = None,
) -> tuple[list[bool], list[bool], int, int]:
    """Line 11 for the candidates from ``q_par`` (J,): which are valid, which were repaired, the check counts.

    One candidate and no repair: ``check_motion`` of its checkpoints (the paper's test). Else one
    ``is_valid`` call over every candidate's checkpoints, and the repair of the failed ones
    (``trajs`` and ``cand_offs`` are updated in place where a repair succeeds). With a chance
    constraint, a valid (or repaired) candidate must also pass it. With a ``cache``, an
    undeformed candidate (offset None: its column's variant) takes its cached check points.

    Returns:
        ``(ok, repaired, motion checks, state checks)``.
    """
    if cache is None:
        paths = [checkpoints(q_par + t, step) for t in trajs]
    else:
        paths = [
            cache(q_par, c, t) if o is None else checkpoints(q_par + t, step)
            for c, o, t in zip(cand_cols, cand_offs, trajs, strict=True)
        ]
    n_motion, n_state = len(paths), sum(p.shape[0] for p in paths)
    repaired = [False] * len(paths)
    if not paths:  # the extension offered nothing to check
        return [], repaired, 0, 0
    if len(paths) == 1 and repair is None:
        ok1 = bool(check_motion(paths[0]))
        if ok1 and chance is not None:
            ok1 = bool(chance(q_par, cand_cols[0], trajs[0]))
        return [ok1], repaired, n_motion, n_state
    flags = np.asarray(is_valid(np.concatenate(paths, axis=0)), bool)
    seg_flags = np.split(flags, np.cumsum([p.shape[0] for p in paths])[:-1])
    ok = [bool(f.all()) for f in seg_flags]
    if repair is not None and not all(ok):
        for i, t_new, off_new, n_checked in repair(q_par, cand_cols, cand_offs, trajs, seg_flags, ok):
            n_motion += 1
            n_state += n_checked
            if t_new is not None:
                trajs[i], ok[i], repaired[i] = t_new, True, True
                cand_offs[i] = off_new
    if chance is not None:
        ok = [o and bool(chance(q_par, cand_cols[i], trajs[i])) for i, o in enumerate(ok)]
    return ok, repaired, n_motion, n_state


def _child_distances(
    goal: GoalTest,
    q_new: np.ndarray,
    good: list[int],
    cand_cols: list[int],
    cand_offs: list[np.ndarray | None],
    repaired: list[bool],
    tilt: ChildTilt | None,
    node: int,
) -> np.ndarray:
    """(n,) goal distances of the valid candidates' ends ``q_new`` (n, J), m.

    An undeformed, unrepaired candidate's distance comes from the tilt's batch of the node's
    candidate ends when it has one (:meth:`ChildTilt.distances
    <bayeskino.planning.strategies.ChildTilt.distances>`: the same configuration, the same
    value); the others are ``goal.distance`` of their ends.
    """
    known = tilt.distances(node) if tilt is not None else None
    if known is None:
        return goal.distance(q_new)
    dist = known[[cand_cols[i] for i in good]]
    fresh = [m for m, i in enumerate(good) if cand_offs[i] is not None or repaired[i]]
    if fresh:
        dist[fresh] = goal.distance(q_new[fresh])
    return dist


def grow(
    q0: np.ndarray,
    d_root: float,
    *,
    space: SampleSpace,
    select_child: ChildPMF,
    goal: GoalTest,
    limits: TreeLimits,
    strategies: Strategies,
    is_valid: StateValidityChecker,
    check_motion: MotionValidator,
    stop: Termination,
    rng: np.random.Generator,
    start_time: float,
    checkpoint_cache: CheckpointCache | None = None,
) -> Growth:
    """Run Algorithm 1 from q0 (J,) rad, ``d_root`` m from the goal, until a goal node or a stop.

    ``space`` gives each column's state (``variant_state``) and the dead ends; ``stop`` sees the
    iterations and the tree size (``start_time``: ``time.perf_counter()`` at the start of the
    query). The start must have been checked already (it counts as one state check).
    ``checkpoint_cache``: the undeformed variants' check points to reuse (a cache of the
    strategies' variant table at ``limits.waypoint_step``; default a fresh one).

    Returns:
        The tree, the path (node indices, root excluded) to the goal node — or, when none was
        found, to the node nearest the goal —, the status and the counts.
    """
    max_k, max_d = limits.max_children, limits.max_depth
    nodes, ext, tilt, repair = strategies.node_choice, strategies.extension, strategies.child_tilt, strategies.repair
    tree = Tree()
    tree.add(q0.copy(), -1, -1, -1, 0, d_root)  # 1–3: node = N.init(q0, k, j), its PMF π(k) P(j|k)
    pool = Pool()
    pool.add(0, nodes.weight(d_root, -1, 0))  # 4: G.init(node)
    progress = Progress(start_time=start_time)
    if limits.legacy:
        cache = None
    elif checkpoint_cache is not None and checkpoint_cache.step == limits.waypoint_step:
        cache = checkpoint_cache
    else:
        cache = CheckpointCache(limits.waypoint_step)
    n_state_checks, n_motion_checks, n_iter = 1, 0, 0
    found = -1
    status = PlanStatus.TIMEOUT

    while True:  # 6: while N_max > n & |currentN.q − q_goal| > δ (the goal half: `found` below)
        progress.iterations, progress.tree_size = n_iter, len(tree.q)
        if stop(progress):
            status = PlanStatus.TIMEOUT
            break
        if len(pool) == 0:  # the discrete space is exhausted (the pseudo-code would loop forever)
            status = PlanStatus.GOAL_UNREACHABLE
            break
        n_iter += 1  # 22: n = n + 1
        node = nodes.choose(pool, rng)  # 7: parentN = U(G)
        pmf = select_child(tree.kidx[node], rng)  # 5: SELECT_CHILD = PMF(P(k, j | i = parentN.state))
        rem = tree.remaining.get(node)
        if rem is None:
            rem = np.ones(pmf.size, bool)
            tree.remaining[node] = rem
        w = pmf * rem
        if tilt is not None and w.any():
            w = tilt(tree, node, pmf, w)
        total = w.sum()
        if total <= 0:  # 20: G.remove(parentN) — nothing left to draw from it
            pool.remove(node)
            continue
        # 8: children < K and depth < D hold for every pool node (line 17 and line 20 keep G so)
        nz = int(np.count_nonzero(w))
        b = int(min(limits.batch_children, max_k - tree.children[node], nz))
        # 9: k, j = SELECT_CHILD(...), without replacement
        if limits.legacy:
            cols = rng.choice(pmf.size, size=b, replace=False, p=w / total)
        else:
            cols = choice_without_replacement(rng, w / total, b)
        rem[cols] = False
        q_par = tree.q[node]
        cand_cols, cand_offs, trajs = ext.candidates(cols, q_par, rng)  # 10: Δq = E(k, j)
        # 11: IN_COLLISION(parentN.q + Δq), every waypoint of every candidate; then the repair, if any
        ok, repaired, n_motion, n_state = _in_collision(
            q_par, cand_cols, cand_offs, trajs, limits.waypoint_step, is_valid, check_motion, repair, strategies.chance,
            cache,
        )  # fmt: skip
        n_motion_checks += n_motion
        n_state_checks += n_state
        good = [i for i, o in enumerate(ok) if o]  # 12: else (collision-free)
        if good:
            ends = [q_par + trajs[i][-1] for i in good]
            q_new = ends[0][None] if len(ends) == 1 else np.stack(ends)
            dist = _child_distances(goal, q_new, good, cand_cols, cand_offs, repaired, tilt, node)
            order = ext.keep(dist, max_k - tree.children[node])
            good, q_new, dist = [good[i] for i in order], q_new[order], dist[order]
            for i, qn, dn in zip(good, q_new, dist, strict=True):
                c = cand_cols[i]
                ck = int(space.variant_state[c])
                traj = trajs[i] if cand_offs[i] is not None or repaired[i] else None
                # 13–15: currentN = N.init(parentN.q + Δq, k, j); depth = parentN.depth + 1; parent = parentN
                child = tree.add(qn, node, int(c), ck, tree.depth[node] + 1, float(dn), traj, cand_offs[i])
                tree.children[node] += 1  # 16: parentN.children.append(currentN)
                if goal.reached(float(dn), ck, tree.visits[child]):  # 6: |currentN.q − q_goal| ≤ δ, finishing
                    found = child
                    break
                if tree.depth[child] < max_d and not space.dead_end[ck]:  # 8's depth < D, checked on entry
                    pool.add(child, nodes.weight(float(dn), ck, tree.visits[child]))  # 17: G.append(currentN)
        if found >= 0:
            status = PlanStatus.EXACT
            break
        # w > 0 implies pmf * rem > 0 before the draw, and the draw took b of the nz such columns: with
        # nz > b some are left; without a tilt w is pmf * rem, so nz == b means none (a tilt may have
        # underflowed some to 0: then look)
        left = nz > b or (tilt is not None and bool(np.any(pmf * rem > 0)))
        if tree.children[node] >= max_k or not left:  # 19–20: else G.remove(parentN)
            pool.remove(node)

    end = found if found >= 0 else int(np.argmin(tree.dist))
    path = tree.path(end)  # 24–28: θ(t) = currentN and its parents up to the root
    if found >= 0 and strategies.postprocess is not None:
        path, extra = strategies.postprocess(tree, path)
        n_motion_checks += extra
    return Growth(tree, path, status, n_iter, n_state_checks, n_motion_checks)
