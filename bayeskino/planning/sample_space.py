"""The discrete sample space P(k, j | i) = Ŝ_{k,j} T(i, k) of one task slice (paper eq. 3).

How posterior draws of T are used
---------------------------------
:func:`build_sample_space` keeps R posterior draws of the (relabelled) transition matrix, so
the table ``p_next`` is (R, K, V). The planner (:func:`bayeskino.planning.plan`) uses them in
one of two ways, chosen by ``PlannerConfig.draws``:

* ``"per_tree"`` (default): one draw r is picked at random per tree and every extension of
  that tree uses P_r. A plan is then a plan under *one* plausible state machine, so the path
  obeys a single coherent set of transitions (a path never mixes an edge only draw a allows with
  one only draw b allows), and repeated plans (trials, seeds) integrate over the posterior —
  posterior sampling in the Thompson sense. This is why it is the default.
* ``"per_extension"``: a fresh draw at every extension. One step then follows the posterior
  predictive transition E_r[P_r], the marginal a point estimate would approximate, at the price
  of paths that no single draw supports.

Pruning ("particle filtering")
------------------------------
Every entry ≤ P_min is zeroed and the row renormalised, per draw. The default
``P_min = 0.1 / (n_m n_e)`` is a tenth of the uniform probability of a row with n_m n_e
entries, so it scales with the number of types and variants as the paper asks. Such a P_min
can never empty a row (a row summing to 1 over V entries has one entry ≥ 1/V).

Empty rows: a state that has *no* successor with primitives before pruning (all of T(i, ·)
lies on states without a library entry) is a **dead end** — flagged in
``SampleSpace.dead_end`` and never extended by the planner, which is the right reading of an
absorbing final state. A row that pruning empties (it had mass, and every entry ≤ P_min) is a
mis-set threshold and raises :class:`~bayeskino.errors.SampleSpaceError` naming the state and
its largest entry.
"""

from __future__ import annotations

import itertools

import numpy as np

from bayeskino.containers import HSMMPosterior, PrimitiveLibrary, SampleSpace
from bayeskino.errors import SampleSpaceError

__all__ = ["DEFAULT_P_MIN_FACTOR", "build_sample_space", "default_p_min", "path_log_prob", "required_states"]

#: P_min = DEFAULT_P_MIN_FACTOR / (n_m n_e) unless given.
DEFAULT_P_MIN_FACTOR = 0.1


def default_p_min(num_types: int, num_variants: int) -> float:
    """The default pruning threshold ``0.1 / (n_m n_e)``: a tenth of a uniform row's entry.

    Args:
        num_types: n_m, primitive types in the slice.
        num_variants: n_e, variants per type (or the mean count).

    Returns:
        P_min, a probability.
    """
    return DEFAULT_P_MIN_FACTOR / float(num_types * num_variants)


def _scores(library: PrimitiveLibrary) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Columns of the flattened (k, j) axis and Ŝ normalised over the variants of each type."""
    col_state, col_index, col_score = [], [], []
    for ki, s in enumerate(library.states):
        vs = library.variants_of(s)
        if not vs:
            raise SampleSpaceError(
                f"library type {s} of slice {library.slice_name!r} has no variants; rebuild the library "
                "with num_variants >= 1 or drop the type."
            )
        sc = np.array([v.score for v in vs], float)
        if not np.all(np.isfinite(sc)) or np.any(sc < 0) or sc.sum() <= 0:
            raise SampleSpaceError(f"library type {s}: variant scores must be non-negative with a positive sum.")
        # Normalise over the variants j of type k (the DESIGN fix of eq. 2's index slip).
        sc = sc / sc.sum()
        col_state += [ki] * len(vs)
        col_index += [v.index for v in vs]
        col_score += list(sc)
    return np.array(col_state, np.int64), np.array(col_index, np.int64), np.array(col_score, float)


def build_sample_space(
    posterior: HSMMPosterior,
    library: PrimitiveLibrary,
    *,
    p_min: float | None = None,
    num_draws: int | None = 32,
    seed: int,
) -> SampleSpace:
    """Build P(k, j | i) = Ŝ_{k,j} T(i, k) from posterior draws of T and the variant scores.

    The states of the space are the library's types (a state without primitives cannot be
    executed); T is restricted to them and each row renormalised before eq. (3). See the module
    docstring for how the R draws are used by the planner, the P_min default and empty rows.

    Args:
        posterior: relabelled HSMM posterior of the slice; ``transition`` (C, D, K, K).
        library: primitive library of the same slice; n_e variants per type.
        p_min: pruning threshold; entries ≤ p_min are zeroed and the row renormalised.
            ``None`` uses :func:`default_p_min`; ``0.0`` prunes only exact zeros.
        num_draws: R, posterior draws kept (drawn without replacement from the C·D draws in which
            every library type labels at least one frame: in the others a type's row is a prior
            draw, not posterior); ``None`` keeps all of those.
        seed: seed of the draw selection.

    Returns:
        The :class:`SampleSpace`, ``p_next`` (R, K, V), every row summing to 1 unless the state
        is a dead end; ``draw_index`` (R,) the flat posterior draw of each table (ascending).

    Raises:
        SampleSpaceError: unrelabelled posterior, a library state outside the posterior, no
            valid start or finishing state among the library types, a row emptied by pruning.
    """
    if not getattr(posterior, "relabelled", True):  # the container holds relabelled draws by contract
        raise SampleSpaceError(
            "the posterior is not relabelled; posterior samples permute state labels, relabel them to the "
            "reference segmentation (hsmm relabelling) before building the sample space."
        )
    states = np.array(library.states, np.int64)
    k_all = posterior.num_states
    if np.any(states < 0) or np.any(states >= k_all):
        raise SampleSpaceError(f"library states {states.tolist()} are not all labels of the {k_all}-state posterior.")
    col_state, col_index, col_score = _scores(library)
    n_m, v = states.size, col_state.size
    p_min = default_p_min(n_m, v / n_m) if p_min is None else float(p_min)
    if not 0.0 <= p_min < 1.0:
        raise SampleSpaceError(f"p_min must be in [0, 1), got {p_min}.")

    tr = posterior.flat("transition")  # (C*D, K, K)
    rng = np.random.default_rng(seed)
    if num_draws is not None and num_draws < 1:
        raise SampleSpaceError(f"num_draws must be >= 1 or None, got {num_draws}.")
    # A type empty in a draw has a prior-drawn row there: keep only draws that occupy every type.
    complete = np.flatnonzero(posterior.occupied().reshape(tr.shape[0], -1)[:, states].all(axis=1))
    if complete.size == 0:
        raise SampleSpaceError(
            f"no posterior draw labels frames with every primitive type {states.tolist()}; the types' transition "
            "rows would all be prior draws. Fit longer (more sweeps) or drop the rare types from the library."
        )
    if num_draws is None or num_draws >= complete.size:
        idx = complete
    else:
        idx = np.sort(rng.choice(complete, size=num_draws, replace=False))
    t = tr[idx][:, states][:, :, states]  # (R, n_m, n_m)
    mass = t.sum(-1)
    dead = np.all(mass <= 0, axis=0)
    t = np.divide(t, mass[..., None], out=np.zeros_like(t), where=mass[..., None] > 0)
    p = t[:, :, col_state] * col_score[None, None, :]  # (R, n_m, V)
    had_mass = p.sum(-1) > 0
    p = np.where(p <= p_min, 0.0, p)
    s = p.sum(-1)
    emptied = had_mass & (s <= 0)
    if np.any(emptied):
        r, i = map(int, np.argwhere(emptied)[0])
        raise SampleSpaceError(
            f"pruning with p_min={p_min:.3g} empties the row of state {int(states[i])} (posterior draw {int(idx[r])}): "
            f"its largest entry is {float((t[r, i, col_state] * col_score).max()):.3g}; lower p_min below that."
        )
    p = np.divide(p, s[..., None], out=np.zeros_like(p), where=s[..., None] > 0)
    dead_any = np.any(s <= 0, axis=0)
    if np.any(dead_any & ~dead):
        # a state with successors in some draws only: treat every draw's empty row as a dead end
        dead = dead_any

    start = np.intersect1d(posterior.start_states(), states)
    if start.size == 0:
        raise SampleSpaceError(
            f"none of the posterior's start states {posterior.start_states().tolist()} has primitives in the "
            f"library (types {states.tolist()}); the slice cannot be started."
        )
    p_start = np.isin(states, start).astype(float)
    p_start /= p_start.sum()  # Algorithm 1 line 1: k ~ U(π), uniform over the valid start set
    finishing = np.intersect1d(posterior.finishing_states(), states)
    if finishing.size == 0:
        raise SampleSpaceError(
            f"none of the posterior's finishing states {posterior.finishing_states().tolist()} has primitives "
            "in the library; no plan could ever end in a valid finishing state."
        )
    n_e = int(np.bincount(col_state, minlength=n_m).max())
    p_variant = np.zeros((n_m, n_e))
    for ki in range(n_m):
        sc = col_score[col_state == ki]  # rank r of a type's variants (index order) -> column r
        p_variant[ki, : sc.size] = sc
    return SampleSpace(
        slice_name=library.slice_name or posterior.slice_name,
        states=states,
        variant_state=col_state,
        variant_index=col_index,
        p_next=p,
        p_start=p_start,
        p_variant=p_variant,
        finishing_states=finishing,
        p_min=p_min,
        dead_end=dead,
        visited_states=_visited_by_every_sequence(posterior, states),
        draw_index=idx,
    )


def _visited_by_every_sequence(posterior: HSMMPosterior, states: np.ndarray) -> np.ndarray:
    """Labels among ``states`` that occur in every sequence of the reference segmentation."""
    common = set(int(s) for s in states)
    for ref in posterior.reference_states:
        common &= set(int(s) for s in np.unique(ref))
    return np.array(sorted(common), dtype=np.int64)


def path_log_prob(space: SampleSpace, columns: np.ndarray, *, draw: int | None = None) -> float:
    """Log probability of a primitive sequence under the sample space.

    The first primitive has probability π(k) P(j | k) (Algorithm 1 lines 1–2); each later one
    P(k, j | i) with i the type of the one before.

    Args:
        space: the sample space.
        columns: (M,) column indices into the flattened (k, j) axis, in path order.
        draw: posterior draw r, or None for the mean table over draws.

    Returns:
        log P of the path (``-inf`` if a step is impossible).
    """
    cols = np.asarray(columns, np.int64)
    if cols.size == 0:
        return 0.0
    table = space.p_next.mean(0) if draw is None else space.p_next[draw]
    k0 = space.variant_state[cols[0]]
    p0 = space.p_start[k0] * _variant_prob(space, int(cols[0]))
    with np.errstate(divide="ignore"):
        lp = float(np.log(p0))
        for a, b in itertools.pairwise(cols):
            lp += float(np.log(table[space.variant_state[a], b]))
    return lp


def _variant_prob(space: SampleSpace, col: int) -> float:
    """P(j | k) of one column."""
    k = int(space.variant_state[col])
    same = np.flatnonzero(space.variant_state == k)
    return float(space.p_variant[k, int(np.searchsorted(same, col))])


def required_states(space: SampleSpace, *, draw: int) -> np.ndarray:
    """States that every path from a start state to a finishing state must visit (draw r).

    A state s is required when removing it disconnects every start state from every finishing
    state in the graph of non-zero transitions of ``p_next[draw]`` (start and finishing states
    themselves count as visited). This is what makes the shake unavoidable in the placing slice:
    when the HSMM (after pruning) has no edge that bypasses the shaking state, every plan that
    ends in a finishing state contains it.

    Args:
        space: the sample space.
        draw: posterior draw r.

    Returns:
        (S,) labels of the required states, sorted.
    """
    k = space.states.size
    adj = np.zeros((k, k), bool)
    for i in range(k):
        adj[i, np.unique(space.variant_state[space.p_next[draw, i] > 0])] = True
    starts = np.flatnonzero(space.p_start > 0)
    fin = np.flatnonzero(np.isin(space.states, space.finishing_states))

    def reachable(blocked: int) -> bool:
        seen = np.zeros(k, bool)
        stack = [int(s) for s in starts if s != blocked]
        seen[stack] = True
        while stack:
            u = stack.pop()
            for w in np.flatnonzero(adj[u]):
                if w != blocked and not seen[w]:
                    seen[w] = True
                    stack.append(int(w))
        return bool(np.any(seen[fin]))

    if not reachable(-1):
        return np.zeros(0, np.int64)
    req = [int(space.states[s]) for s in range(k) if not reachable(s)]
    return np.array(sorted(req), np.int64)
