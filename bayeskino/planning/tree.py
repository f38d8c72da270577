"""Algorithm 1: a random tree over primitive endpoints in the discrete sample space.

:func:`plan` follows the paper's Algorithm 1, with the choices it leaves open made explicit:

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
  primitive q + dq(phase), densified so that consecutive waypoints differ by at most
  ``config.waypoint_step`` rad in every joint, must pass ``check_motion`` (collision-free and
  within joint limits) — the text's rule, not only the pseudo-code's endpoint test. Grid
  points of the primitive closer together than that resolution are not all checked
  (:func:`checkpoints`).
* **Goal** (line 6): success when a new node's end effector (``ee_position`` of its end
  configuration) is within δ of the goal *and* its state is a valid finishing state of the
  slice (with ``config.require_visits``, also: its path visits every state of
  ``space.visited_states`` and one of ``space.visit_any``, e.g. the shake). The goal is tested at primitive ends
  only: stopping mid-primitive would cut its dynamics.
* **Stop** at success, when the termination condition fires (N_max iterations, time limit;
  status TIMEOUT), or when the pool is empty (the discrete space is exhausted; status
  GOAL_UNREACHABLE). A failed plan still returns the path to the node nearest the goal.
* **Batching.** With ``config.batch_children = B > 1`` one extension draws up to B children
  (without replacement) and checks all their waypoints in a single ``is_valid`` call.
* **Posterior draws of T**: one per tree or one per extension, ``config.draws`` (see
  :mod:`bayeskino.planning.sample_space`).

Beyond the paper (both off by default): ``config.node_selection = "informed"`` weights pool
nodes by ``exp(-node_bias (d_goal / d_goal(root) + h / h_max))``, with h the fewest HSMM transitions from
the node's state to a finishing state, and tilts SELECT_CHILD's PMF by
``exp(-bias (d_child / d_goal(root) + h_child / h_max))`` (d_child: end-effector distance of the
candidate's endpoint; one batched ``ee_position`` call per extension). The support — which
transitions the state machine allows — is unchanged. ``config.postprocess = "shortcut"`` removes runs of
primitives whose removal the state machine allows and that shorten the joint-space path length
while the shifted rest stays collision-free and still ends at the goal in a finishing state —
every remaining primitive is kept whole, so its dynamics are untouched.

Same seed, same plan: all randomness comes from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bayeskino.containers import (
    Plan,
    PlannerConfig,
    PlanningProblem,
    PlanStatus,
    PrimitiveLibrary,
    SampleSpace,
    SearchTree,
)
from bayeskino.errors import ConfigError, GoalUnreachableError, InvalidStartError, SampleSpaceError, ValidationError
from bayeskino.interfaces import ClearanceFn, EndEffectorFn, MotionValidator, StateValidityChecker
from bayeskino.planning.deform import (
    bump_basis,
    complete_to_goal,
    deform,
    mahalanobis,
    min_jerk_blend,
    nullspace_repair,
    repair,
    sample_offsets,
)
from bayeskino.planning.sample_space import path_log_prob
from bayeskino.planning.termination import Progress, Termination, from_config

__all__ = ["checkpoints", "densify", "path_length", "plan", "variant_table"]


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """Insert linearly interpolated waypoints so no joint moves more than ``step`` between rows.

    Args:
        path: (P, J) joint waypoints, rad.
        step: largest allowed per-joint change between consecutive rows, rad.

    Returns:
        (T, J) with T ≥ P; the original rows are kept, in order.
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


def checkpoints(path: np.ndarray, step: float) -> np.ndarray:
    """The configurations a motion check of ``path`` tests, at resolution ``step``.

    A primitive's phase grid is usually much finer than the check resolution (200 points for a
    motion of a few tenths of a radian), so checking every grid point repeats work. Grid points
    are kept where the path's cumulative max-norm length crosses a multiple of ``step`` / 4
    (the first and last always), then :func:`densify` fills any gap wider than ``step`` / 2:
    every dropped grid point lies within ``step`` / 4 (max-norm, rad) of a kept one and
    consecutive checked configurations differ by at most ``step`` / 2 — twice as fine as
    :func:`densify` of the grid guarantees, because the grid's extra points used to make the
    checks finer than ``step`` in practice and a safety margin sized for that should still hold.

    Args:
        path: (P, J) joint waypoints, rad.
        step: check resolution, rad (> 0).

    Returns:
        (T, J) the configurations to check, first and last row of ``path`` included.
    """
    path = np.asarray(path, float)
    if path.shape[0] < 3:
        return densify(path, 0.5 * step)
    c = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(path, axis=0)).max(axis=1))])
    b = np.floor(c / (0.25 * step))
    keep = np.empty(c.size, bool)
    keep[0] = keep[-1] = True
    keep[1:-1] = b[1:-1] != b[:-2]
    return densify(path[keep], 0.5 * step)


def path_length(q: np.ndarray) -> float:
    """Joint-space length Σ ||q[t+1] − q[t]||₂ of a (T, J) path, rad."""
    q = np.asarray(q, float)
    return float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum()) if q.shape[0] > 1 else 0.0


def variant_table(space: SampleSpace, library: PrimitiveLibrary) -> np.ndarray:
    """(V, P, J) the trajectory dq of every column of the sample space, in column order.

    Raises:
        SampleSpaceError: the space and the library disagree on types, variants or grids.
    """
    if tuple(int(s) for s in space.states) != tuple(library.states):
        raise SampleSpaceError(
            f"sample space states {space.states.tolist()} differ from library states {list(library.states)}; "
            "build the space from this library."
        )
    lookup = {(v.state, v.index): v for v in library.variants}
    rows = []
    for c in range(space.variant_state.size):
        key = (int(space.states[space.variant_state[c]]), int(space.variant_index[c]))
        if key not in lookup:
            raise SampleSpaceError(f"sample space column {c} refers to variant {key} missing from the library.")
        rows.append(lookup[key].dq)
    shapes = {r.shape for r in rows}
    if len(shapes) != 1:
        raise SampleSpaceError(f"all variants must share one phase grid and joint count, got shapes {sorted(shapes)}.")
    return np.stack(rows)


def _column_scores(space: SampleSpace) -> np.ndarray:
    """(V,) P(j | k) of every column (its rank within the type indexes ``p_variant``)."""
    out = np.zeros(space.variant_state.size)
    for k in range(space.states.size):
        cols = np.flatnonzero(space.variant_state == k)
        out[cols] = space.p_variant[k, : cols.size]
    return out


def _hops_to_finish(space: SampleSpace, table: np.ndarray) -> np.ndarray:
    """(K,) fewest transitions from each state to a finishing state (K+1 if none), from (K, V)."""
    return _hops_to(space, table, np.isin(space.states, space.finishing_states))


def _hops_to(space: SampleSpace, table: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(K,) fewest transitions from each state to a state of the (K,) mask ``targets`` (K+1 if none)."""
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


@dataclass
class _Tree:
    """Growing tree (Python lists; frozen into a SearchTree at the end)."""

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
    visits: list[int] = field(default_factory=list)  # bit k set: the path to the node visits state k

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
        out = []
        while node > 0:
            out.append(node)
            node = self.parent[node]
        return out[::-1]


class _Pool:
    """The sampling pool G with O(1) removal and optional weights."""

    def __init__(self) -> None:
        self.items: list[int] = []
        self.weights: list[float] = []
        self.pos: dict[int, int] = {}

    def __len__(self) -> int:
        return len(self.items)

    def add(self, node: int, weight: float = 1.0) -> None:
        self.pos[node] = len(self.items)
        self.items.append(node)
        self.weights.append(weight)

    def remove(self, node: int) -> None:
        i = self.pos.pop(node, None)
        if i is None:
            return
        last, lw = self.items.pop(), self.weights.pop()
        if i < len(self.items):
            self.items[i], self.weights[i] = last, lw
            self.pos[last] = i

    def choose(self, rng: np.random.Generator, weighted: bool) -> int:
        if not weighted:
            return self.items[int(rng.integers(len(self.items)))]
        w = np.asarray(self.weights)
        c = np.cumsum(w)
        return self.items[int(np.searchsorted(c, rng.random() * c[-1], side="right").clip(0, len(w) - 1))]


def _check_problem(
    problem: PlanningProblem, library: PrimitiveLibrary, is_valid: StateValidityChecker, ee_position: EndEffectorFn
) -> np.ndarray:
    q0 = problem.start_q
    if q0.size != library.num_joints:
        raise ValidationError(
            f"start_q has {q0.size} joints but the library's primitives have {library.num_joints}; "
            "use a start configuration of the library's robot."
        )
    if problem.q_min is not None and problem.q_max is not None:
        bad = np.flatnonzero((q0 < problem.q_min) | (q0 > problem.q_max))
        if bad.size:
            j = int(bad[0])
            raise InvalidStartError(
                f"start configuration outside the joint limits at joint {j}: q={q0[j]:.4f} rad not in "
                f"[{problem.q_min[j]:.4f}, {problem.q_max[j]:.4f}]; move the start inside the limits."
            )
    if not bool(np.asarray(is_valid(q0[None]))[0]):
        raise InvalidStartError(
            "start configuration is invalid (in collision or outside the joint limits); move the obstacle or "
            "start elsewhere."
        )
    if problem.reach is not None:
        c = np.zeros(3) if problem.reach_center is None else problem.reach_center
        dist = float(np.linalg.norm(problem.goal_position - c))
        if dist > problem.reach + problem.goal_tolerance:
            raise GoalUnreachableError(
                f"goal {problem.goal_position.round(3).tolist()} is {dist:.3f} m from the workspace centre, beyond "
                f"the reach {problem.reach:.3f} m; put the goal inside the workspace."
            )
    ee0 = np.asarray(ee_position(q0[None]), float)
    if ee0.shape != (1, 3) or not np.all(np.isfinite(ee0)):
        raise ValidationError(f"ee_position must return (B, 3) finite positions, got shape {ee0.shape}.")
    return ee0[0]


def plan(
    problem: PlanningProblem,
    space: SampleSpace,
    library: PrimitiveLibrary,
    *,
    is_valid: StateValidityChecker,
    check_motion: MotionValidator,
    ee_position: EndEffectorFn,
    config: PlannerConfig,
    seed: int,
    termination: Termination | None = None,
    clearance: ClearanceFn | None = None,
) -> Plan:
    """Plan one task slice with Algorithm 1 (see the module docstring for every choice).

    Args:
        problem: start configuration q0 (J,), goal point (3,) m, tolerance δ m, optional start
            state (else drawn from π), optional joint limits / reach for input checks.
        space: the slice's sample space (:func:`~bayeskino.planning.build_sample_space`).
        library: the slice's primitive library (the same one the space was built from).
        is_valid: ``(B, J) -> (B,)`` collision-free and within limits.
        check_motion: ``(T, J) -> bool`` for a densified primitive.
        ee_position: ``(B, J) -> (B, 3)`` end-effector positions, m.
        config: K, D, N_max, time limit, waypoint step and the options.
        seed: seed of every random choice (same seed, same plan).
        termination: stop rule; default ``max_iterations(N_max) | time_limit``.
        clearance: ``(B, J) -> (B,)`` signed obstacle clearance beyond the margin, m, for
            ``config.repair``; default ``is_valid.clearance`` when ``is_valid`` has one
            (:func:`bayeskino.robot.make_validity` attaches it).

    Returns:
        A :class:`Plan`: status, path of (type, variant), stitched joint path q (T, J), the tree,
        counts. Nothing is written into ``problem``.

    Raises:
        InvalidStartError: start in collision or outside the joint limits.
        GoalUnreachableError: goal outside the workspace ball.
        SampleSpaceError: space and library disagree, or an unknown start state.
        ConfigError: ``config.repair`` without a clearance callable.
    """
    t_start = time.perf_counter()
    if config.repair:
        clearance = clearance if clearance is not None else getattr(is_valid, "clearance", None)
        if clearance is None:
            raise ConfigError(
                "PlannerConfig.repair needs a clearance callable: pass clearance=... to plan(), or build the "
                "callables with bayeskino.robot.make_validity (it attaches is_valid.clearance)."
            )
        bumps = bump_basis(library.phase, config.repair_bumps)
    dq = variant_table(space, library)  # (V, P, J)
    ee_goal0 = _check_problem(problem, library, is_valid, ee_position)
    stop = from_config(config) if termination is None else termination
    rng = np.random.default_rng(seed)
    goal, tol = problem.goal_position, problem.goal_tolerance
    n_states, n_cols = space.states.size, space.variant_state.size
    finishing = np.isin(space.states, space.finishing_states)
    # each demand is a bit mask of state indices of which the path must visit one: every state
    # of visited_states is a demand of its own, the visit_any group is one demand
    demands: tuple[int, ...] = ()
    if config.require_visits:
        demands = tuple(1 << int(k) for k in np.flatnonzero(np.isin(space.states, space.visited_states)))
        group = sum(1 << int(k) for k in np.flatnonzero(np.isin(space.states, space.visit_any)))
        if space.visit_any.size and not group:
            raise SampleSpaceError(
                f"visit_any {space.visit_any.tolist()} names no state of the sample space {space.states.tolist()}."
            )
        demands += (group,) if group else ()
    col_score = _column_scores(space)
    per_tree = config.draws == "per_tree"
    draw = int(rng.integers(space.num_draws)) if per_tree else -1
    mean_table = space.p_next.mean(0)

    p_start = space.p_start.copy()
    if problem.start_state is not None:
        hit = np.flatnonzero(space.states == problem.start_state)
        if hit.size == 0:
            raise SampleSpaceError(
                f"start_state {problem.start_state} is not a state of the sample space {space.states.tolist()}."
            )
        p_start = np.zeros(n_states)
        p_start[hit[0]] = 1.0
    start_pmf = p_start[space.variant_state] * col_score

    deforming = config.goal_completion or config.perturbations > 0
    if deforming or config.repair:
        blend = min_jerk_blend(library.phase)
        cov = np.asarray(library.endpoint_cov, float)
        mu = np.asarray(library.endpoint_mean, float)
        jit = 1e-12 * np.maximum(np.trace(cov, axis1=1, axis2=2), 1e-12)[:, None, None] * np.eye(cov.shape[-1])
        prec = np.linalg.inv(cov + jit)
        hit_tol = min(1e-3, 0.1 * tol)

    def candidates(cols: np.ndarray, q_par: np.ndarray) -> tuple[list[int], list[np.ndarray | None]]:
        """The candidate children of the drawn columns: the variants and their deformations."""
        if not deforming:
            return [int(c) for c in cols], [None] * len(cols)
        out_c: list[int] = []
        out_o: list[np.ndarray | None] = []
        for c in cols:
            k, e = int(space.variant_state[c]), dq[c, -1]
            offs = np.zeros((1, e.size))
            if config.perturbations:
                extra = sample_offsets(cov[k], config.perturbations, scale=config.perturbation_scale, rng=rng)
                offs = np.concatenate([offs, extra])
            if config.goal_completion and finishing[k]:
                d_goal, res = complete_to_goal(q_par + e + offs, goal, cov[k], ee_position)
                offs = np.concatenate([offs, (offs + d_goal)[res <= hit_tol]])
            keep = np.ones(offs.shape[0], bool)
            keep[1:] = mahalanobis(e + offs[1:], mu[k], prec[k]) <= config.max_mahalanobis
            out_c += [int(c)] * int(keep.sum())
            out_o += [None] + [o for o in offs[1:][keep[1:]]]
        return out_c, out_o

    informed = config.node_selection == "informed"
    if informed:
        table_h = space.p_next[draw] if per_tree else mean_table
        hops = _hops_to_finish(space, table_h).astype(float)
        # with require_visits, a node whose path has not met a demand yet is as far as the way
        # to the nearest state of that demand and on from it to a finishing state
        members = [[r for r in range(n_states) if m >> r & 1] for m in demands]
        via_state = {
            r: _hops_to(space, table_h, np.arange(n_states) == r).astype(float) + hops[r] for rs in members for r in rs
        }
        via = [np.min([via_state[r] for r in rs], axis=0) for rs in members]
        inside = [np.isin(np.arange(n_states), rs) for rs in members]
        root_hops = float(hops[p_start > 0].min() + 1)
        if via:
            root_hops = max(root_hops, max(float(v[p_start > 0].min() + 1) for v in via))
        finite = np.concatenate([hops[hops <= n_states], *[v[v <= 2 * n_states] for v in via]])
        h_max = max(1.0, float(finite.max(initial=0.0)) + 1)
        d0 = max(float(np.linalg.norm(ee_goal0 - goal)), 1e-9)

        def hops_of(ks: np.ndarray, visits: int) -> np.ndarray:
            """(n,) the heuristic h of children of states ``ks`` under a parent with ``visits``."""
            h = hops[ks]
            for m, v, ins in zip(demands, via, inside, strict=True):
                if not visits & m:
                    h = np.maximum(h, np.where(ins[ks], hops[ks], v[ks]))
            return h

        def weight(node_dist: float, kidx: int, visits: int = 0) -> float:
            h = root_hops if kidx < 0 else float(hops_of(np.array([kidx]), visits)[0])
            return float(np.exp(-config.node_bias * (node_dist / d0 + min(h, h_max) / h_max)))
    else:

        def weight(node_dist: float, kidx: int, visits: int = 0) -> float:
            return 1.0

    tree = _Tree()
    d_root = float(np.linalg.norm(ee_goal0 - goal))
    tree.add(problem.start_q.copy(), -1, -1, -1, 0, d_root)
    pool = _Pool()
    pool.add(0, weight(d_root, -1))
    progress = Progress(start_time=t_start)
    n_state_checks, n_motion_checks, n_iter = 1, 0, 0
    found = -1
    status = PlanStatus.TIMEOUT
    max_k, max_d = config.max_children, config.max_depth
    ee_cache: dict[int, np.ndarray] = {}  # informed selection: node -> (V,) candidate end distances to the goal

    while True:
        progress.iterations, progress.tree_size = n_iter, len(tree.q)
        if stop(progress):
            status = PlanStatus.TIMEOUT
            break
        if len(pool) == 0:
            status = PlanStatus.GOAL_UNREACHABLE
            break
        n_iter += 1
        node = pool.choose(rng, informed)
        kidx = tree.kidx[node]
        if kidx < 0:
            pmf = start_pmf
        else:
            pmf = space.p_next[draw if per_tree else int(rng.integers(space.num_draws)), kidx]
        rem = tree.remaining.get(node)
        if rem is None:
            rem = np.ones(n_cols, bool)
            tree.remaining[node] = rem
        w = pmf * rem
        if informed and w.any():
            # informed SELECT_CHILD: same support (the state machine), weights tilted toward
            # candidates whose endpoint is near the goal and whose state is near a finishing one
            cand = np.flatnonzero(w > 0)
            d_all = ee_cache.get(node)
            if d_all is None:  # a node's candidate endpoints never change: one ee call per node
                support = np.flatnonzero(pmf > 0) if per_tree or kidx < 0 else np.arange(n_cols)
                d_all = np.full(n_cols, np.inf)
                d_all[support] = np.linalg.norm(
                    np.asarray(ee_position(tree.q[node] + dq[support, -1]), float) - goal, axis=1
                )
                ee_cache[node] = d_all
            d_c = d_all[cand]
            h_c = np.minimum(hops_of(space.variant_state[cand], tree.visits[node]), h_max) / h_max
            w = w.copy()
            w[cand] *= np.exp(-config.informed_bias * (d_c / d0 + h_c))
        total = w.sum()
        if total <= 0:
            pool.remove(node)
            continue
        b = int(min(config.batch_children, max_k - tree.children[node], np.count_nonzero(w)))
        cols = rng.choice(n_cols, size=b, replace=False, p=w / total)  # SELECT_CHILD, without replacement
        rem[cols] = False
        q_par = tree.q[node]
        cand_cols, cand_offs = candidates(cols, q_par)
        trajs = [dq[c] if o is None else deform(dq[c], o, blend) for c, o in zip(cand_cols, cand_offs, strict=True)]
        paths = [checkpoints(q_par + t, config.waypoint_step) for t in trajs]
        n_motion_checks += len(paths)
        n_state_checks += sum(p.shape[0] for p in paths)
        repaired = [False] * len(paths)
        if len(paths) == 1 and not config.repair:
            ok = [bool(check_motion(paths[0]))]
        else:
            flags = np.asarray(is_valid(np.concatenate(paths, axis=0)), bool)
            splits = np.cumsum([p.shape[0] for p in paths])[:-1]
            seg_flags = np.split(flags, splits)
            ok = [bool(f.all()) for f in seg_flags]
            if config.repair and tree.children[node] < max_k and not all(ok):
                ends = _EndpointMetric(space, mu, prec, cov, blend, config.max_mahalanobis, config.repair_endpoint)
                done = _repair_candidates(
                    q_par, cand_cols, cand_offs, trajs, seg_flags, ok, bumps, clearance, is_valid, ee_position,
                    goal, tol, ends, config,
                )  # fmt: skip
                for i, t_new, off_new, n_checked in done:
                    n_motion_checks += 1
                    n_state_checks += n_checked
                    if t_new is not None:
                        trajs[i], ok[i], repaired[i] = t_new, True, True
                        cand_offs[i] = off_new
        good = [i for i, o in enumerate(ok) if o]
        if good:
            q_new = np.stack([q_par + trajs[i][-1] for i in good])
            dist = np.linalg.norm(np.asarray(ee_position(q_new), float) - goal, axis=1)
            if deforming:  # a node keeps at most K children: the ones nearest the goal
                order = np.argsort(dist, kind="stable")[: max(0, max_k - tree.children[node])]
                good, q_new, dist = [good[i] for i in order], q_new[order], dist[order]
            for i, qn, dn in zip(good, q_new, dist, strict=True):
                c = cand_cols[i]
                ck = int(space.variant_state[c])
                traj = trajs[i] if deforming or repaired[i] else None
                child = tree.add(qn, node, int(c), ck, tree.depth[node] + 1, float(dn), traj, cand_offs[i])
                tree.children[node] += 1
                if dn <= tol and finishing[ck] and _visits_ok(tree.visits[child], demands):
                    found = child
                    break
                if tree.depth[child] < max_d and not space.dead_end[ck]:
                    pool.add(child, weight(float(dn), ck, tree.visits[child]))
        if found >= 0:
            status = PlanStatus.EXACT
            break
        if tree.children[node] >= max_k or not np.any(pmf * rem > 0):
            pool.remove(node)

    end = found if found >= 0 else int(np.argmin(tree.dist))
    nodes = tree.path(end)
    if found >= 0 and config.postprocess == "shortcut":
        nodes, extra = _shortcut(
            tree,
            nodes,
            dq,
            space,
            draw,
            config,
            check_motion,
            ee_position,
            goal,
            tol,
            finishing,
            col_score,
            p_start,
            demands,
        )
        n_motion_checks += extra
    return _make_plan(tree, nodes, dq, space, draw, status, n_state_checks, n_motion_checks, n_iter, t_start, problem)


def _visits_ok(visits: int, demands: tuple[int, ...]) -> bool:
    """Whether a path's visited-state bits meet every demand (share a bit with each of its masks)."""
    return all(visits & m for m in demands)


@dataclass(frozen=True)
class _EndpointMetric:
    """The endpoint metric of every type and the Mahalanobis bound, for the collision repair."""

    space: SampleSpace
    mu: np.ndarray  # (K, J)
    prec: np.ndarray  # (K, J, J)
    cov: np.ndarray  # (K, J, J)
    blend: np.ndarray  # (P,)
    radius: float
    enabled: bool

    def bound(self, k: int, e0: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """δ -> t δ with the largest t in [0, 1] that keeps e0 + t δ within the bound of type k."""
        d0, p = e0 - self.mu[k], self.prec[k]
        c0 = float(d0 @ p @ d0) - self.radius**2

        def project(delta: np.ndarray) -> np.ndarray:
            a, b = float(delta @ p @ delta), float(d0 @ p @ delta)
            if a <= 0 or a + 2 * b + c0 <= 0:
                return delta
            if c0 >= 0:  # the undeformed end is already at (or beyond) the bound: it may not move
                return np.zeros_like(delta)
            t = (-b + np.sqrt(max(b * b - a * c0, 0.0))) / a
            return float(np.clip(t, 0.0, 1.0)) * delta

        return project


def _repair_candidates(
    q_par: np.ndarray,
    cand_cols: list[int],
    cand_offs: list[np.ndarray | None],
    trajs: list[np.ndarray],
    seg_flags: list[np.ndarray],
    ok: list[bool],
    bumps: np.ndarray,
    clearance: ClearanceFn,
    is_valid: StateValidityChecker,
    ee_position: EndEffectorFn,
    goal: np.ndarray,
    tol: float,
    ends: _EndpointMetric,
    config: PlannerConfig,
) -> list[tuple[int, np.ndarray | None, np.ndarray | None, int]]:
    """Collision repair of the drawn columns none of whose candidates was valid.

    Per such column (at most ``config.repair_per_extension`` of them, in drawing order) the
    candidate with the fewest colliding waypoints is bent by
    :func:`~bayeskino.planning.deform.repair` — an interior bump, and with
    ``config.repair_endpoint`` an endpoint offset within the type's Mahalanobis bound (the
    end effector held where it was when that end already reached the goal) — and re-checked
    densely with ``is_valid``. Without ``repair_endpoint`` only candidates whose end is valid
    are tried (a bump cannot move the end).

    Returns:
        ``(candidate index, repaired trajectory or None when the re-check failed, its
        endpoint offset, waypoints checked)`` per repair tried.
    """
    out: list[tuple[int, np.ndarray | None, np.ndarray | None, int]] = []
    seen: set[int] = set()

    def recheck(q: np.ndarray) -> tuple[bool, int]:
        """A proposed repair checked at the planner's resolution: (valid, configurations checked)."""
        dense = checkpoints(q, config.waypoint_step)
        return bool(np.all(np.asarray(is_valid(dense), bool))), int(dense.shape[0])

    for c in cand_cols:
        if c in seen:
            continue
        seen.add(c)
        idx = [i for i, cc in enumerate(cand_cols) if cc == c]
        if any(ok[i] for i in idx):
            continue
        viable = [i for i in idx if ends.enabled or seg_flags[i][-1]]
        if not viable:
            continue
        i = min(viable, key=lambda v: (int(np.count_nonzero(~seg_flags[v])), v))
        k = int(ends.space.variant_state[c])
        off0 = np.zeros(q_par.size) if cand_offs[i] is None else np.asarray(cand_offs[i], float)
        e0 = trajs[i][-1]
        hold = None
        if ends.enabled:
            ee_end = np.asarray(ee_position((q_par + e0)[None]), float)[0]
            hold = ee_end if float(np.linalg.norm(ee_end - goal)) <= tol else None
        res = repair(
            q_par + trajs[i],
            bumps,
            clearance,
            target=config.repair_clearance,
            max_offset=config.repair_max_offset,
            steps=config.repair_steps,
            blend=ends.blend if ends.enabled else None,
            cov=ends.cov[k] if ends.enabled else None,
            bound_end=ends.bound(k, e0) if ends.enabled else None,
            ee_position=ee_position,
            ee_hold=hold,
        )
        valid = False
        n_checked = 0
        t_new: np.ndarray | None = None
        new_off = cand_offs[i]
        if res is not None:
            coef, delta = res
            t_new = trajs[i] + bumps.T @ coef + ends.blend[:, None] * delta
            if hold is not None and float(np.linalg.norm(ee_position((q_par + t_new[-1])[None])[0] - goal)) > tol:
                t_new = None  # the repair lost the goal
            if t_new is not None:
                valid, n = recheck(q_par + t_new)
                n_checked += n
            new_off = off0 + delta if np.any(delta) or cand_offs[i] is not None else None
        if not valid and config.repair_nullspace != "off":
            # the tool's path is fine, the arm is in the way: move the elbow, keep the tool
            q_ns = nullspace_repair(
                q_par + trajs[i],
                bumps,
                ends.blend,
                clearance,
                getattr(ee_position, "task_points", ee_position) if config.repair_nullspace == "pose" else ee_position,
                target=config.repair_clearance,
                max_offset=config.nullspace_max_offset,
            )
            if q_ns is not None:
                ok_ns, n = recheck(q_ns)
                n_checked += n
                if ok_ns:
                    valid, t_new = True, q_ns - q_par
                    new_off = off0 + (t_new[-1] - trajs[i][-1])
        if res is None and not valid and config.repair_nullspace == "off":
            continue
        out.append((i, t_new if valid else None, new_off, n_checked))
        if len(out) >= config.repair_per_extension:
            break
    return out


def _traj(tree: _Tree, node: int, dq: np.ndarray) -> np.ndarray:
    """The (possibly deformed) primitive trajectory that produced ``node``."""
    t = tree.traj[node]
    return dq[tree.col[node]] if t is None else t


def _stitch(tree: _Tree, nodes: list[int], dq: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    parts, bounds, row = [q0[None]], [0], 0
    for n in nodes:
        parts.append(tree.q[tree.parent[n]] + _traj(tree, n, dq)[1:])
        row += dq.shape[1] - 1
        bounds.append(row)
    return np.concatenate(parts, axis=0), np.array(bounds if nodes else [0], np.int64)


def _make_plan(
    tree: _Tree,
    nodes: list[int],
    dq: np.ndarray,
    space: SampleSpace,
    draw: int,
    status: PlanStatus,
    n_state_checks: int,
    n_motion_checks: int,
    n_iter: int,
    t_start: float,
    problem: PlanningProblem,
) -> Plan:
    q, bounds = _stitch(tree, nodes, dq, problem.start_q)
    cols = np.array([tree.col[n] for n in nodes], np.int64)
    states = np.array([int(space.states[tree.kidx[n]]) for n in nodes], np.int64)
    variants = np.array([int(space.variant_index[c]) for c in cols], np.int64)
    kid = np.array(tree.kidx, np.int64)
    col = np.array(tree.col, np.int64)
    search = SearchTree(
        parent=np.array(tree.parent, np.int64),
        state=np.where(kid >= 0, space.states[np.maximum(kid, 0)], -1),
        variant=np.where(col >= 0, space.variant_index[np.maximum(col, 0)], -1),
        q_end=np.stack(tree.q),
        depth=np.array(tree.depth, np.int64),
    )
    end = nodes[-1] if nodes else 0
    offsets = np.zeros((len(nodes), dq.shape[2]))
    for m, n in enumerate(nodes):
        if tree.offset[n] is not None:
            offsets[m] = tree.offset[n]
    return Plan(
        status=status,
        nodes=np.array(nodes, np.int64),
        states=states,
        variants=variants,
        q=q,
        segment_bounds=bounds,
        log_prob=path_log_prob(space, cols, draw=None if draw < 0 else draw),
        tree=search,
        num_state_checks=int(n_state_checks),
        num_iterations=int(n_iter),
        time_s=time.perf_counter() - t_start,
        slice_name=space.slice_name,
        goal_distance=float(tree.dist[end]),
        draw=draw,
        num_motion_checks=int(n_motion_checks),
        cost=path_length(q),
        goal_position=problem.goal_position,
        endpoint_offsets=offsets,
    )


def _shortcut(
    tree: _Tree,
    nodes: list[int],
    dq: np.ndarray,
    space: SampleSpace,
    draw: int,
    config: PlannerConfig,
    check_motion: MotionValidator,
    ee_position: EndEffectorFn,
    goal: np.ndarray,
    tol: float,
    finishing: np.ndarray,
    col_score: np.ndarray,
    p_start: np.ndarray,
    demands: tuple[int, ...] = (),
) -> tuple[list[int], int]:
    """Drop runs of primitives when the state machine allows it and the path gets shorter.

    Removing primitives a..b-1 shifts every later primitive by the removed displacement; the
    shifted rest is re-checked in full and must still end within δ in a finishing state. New
    (shifted) primitives are added to the tree as a branch, so the plan stays a tree path.
    """
    table = space.p_next[draw] if draw >= 0 else space.p_next.mean(0)
    checks = 0

    def allowed(prev_col: int, nxt_col: int) -> bool:
        if prev_col < 0:
            return p_start[space.variant_state[nxt_col]] * col_score[nxt_col] > 0
        return table[space.variant_state[prev_col], nxt_col] > 0

    for _ in range(config.shortcut_rounds):
        improved = False
        cols = [tree.col[n] for n in nodes]
        trajs = [_traj(tree, n, dq) for n in nodes]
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
                if b == m and not finishing[space.variant_state[new[-1]]]:
                    continue
                if demands:
                    mask = 0
                    for c_new in new:
                        mask |= 1 << int(space.variant_state[c_new])
                    if not _visits_ok(mask, demands):
                        continue
                q = tree.q[nodes[a - 1]] if a > 0 else tree.q[0]
                ok, qs = True, []
                for t in trajs[b:]:
                    checks += 1
                    if not bool(check_motion(checkpoints(q + t, config.waypoint_step))):
                        ok = False
                        break
                    q = q + t[-1]
                    qs.append(q)
                if not ok:
                    continue
                d_end = float(np.linalg.norm(np.asarray(ee_position(q[None]), float)[0] - goal))
                if d_end > tol:
                    continue
                parent = nodes[a - 1] if a > 0 else 0
                new_nodes = nodes[:a]
                dists = np.linalg.norm(np.asarray(ee_position(np.stack(qs)), float) - goal, axis=1) if qs else []
                for n_old, qn, dn in zip(nodes[b:], qs, dists, strict=True):
                    c = tree.col[n_old]
                    ck = int(space.variant_state[c])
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
