"""Greedy split-merge-transfer moves of an HSMM labelling, applied between Gibbs blocks in warm-up only.

The blocked Gibbs sampler moves the segmentation one FFBS draw at a time given the parameters,
so a chain rarely changes its number of states: two true states merged into one (or one split
in two) by the k-means start stay that way for hundreds of sweeps. :class:`SplitMerge` scores
labellings by an approximately collapsed joint density and greedily applies the best merge of
two states, split of one state or transfer between two while the score rises:

* emissions: the exact NIW (NIG) marginal ``HSMMGibbs._collapsed_emission`` of each state's
  frames (statistics from ``HSMMGibbs._emission_stats``, so any emission model of the kernel
  with additive statistics works);
* durations: the duration family's conjugate marginal of the complete segments
  (``collapsed_log_marginal``: Gamma-Poisson; Beta-NegBin
  averaged over the ``r`` grid; Beta(1, 1)-geometric); a segment longer than D_max makes the
  labelling impossible, otherwise the truncation and the censored last segments are ignored;
* transitions and initial states: Dirichlet-multinomial marginals of the segment-to-segment
  counts with the global weights ``beta`` plugged in at their smoothed entry frequencies, plus a
  Dirichlet-multinomial of approximate table counts under ``Dir(gamma / L)`` (the price of a
  state).

The moves are merges of two states, splits of one into a free state and **transfers** of part of
one state into another used state (a boundary in the wrong place between two movements: the end
of one labelled as the start of the next, which a merge or a split mends only by first lowering
the score). The parts come from three split proposals: 2-means of the state's frames (smoothed
within each segment), 2-means of its segments' mean features and, with the boundary prior's
speeds, every segment cut at its slowest interior frame (a state that holds two consecutive
movements; neither 2-means sees the order in time). The moves are greedy and not reversible, so they are a warm-up
heuristic only: :func:`bayeskino.hsmm.fit.fit_arrays` applies them before the last part of the
warm-up and never while draws are collected, so the collected chain is the exact Gibbs sampler.
"""

from __future__ import annotations

import inspect
import itertools
import math
import warnings
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import gammaln

__all__ = ["MoveResult", "SplitMerge", "changepoint_labels", "kmeans_labels"]


def kmeans_labels(x: np.ndarray, k: int, *, seed: int, iterations: int = 25) -> np.ndarray:
    """k-means++ then Lloyd iterations (``scipy.cluster.vq.kmeans2``): (M, F) points -> (M,) labels in 0..k-1.

    Every point takes its nearest final centre; a cluster left empty keeps its previous centre.
    """
    from scipy.cluster.vq import kmeans2, vq

    x = np.asarray(x, np.float64)
    with warnings.catch_warnings():  # "One of the clusters is empty": kept, as documented above
        warnings.filterwarnings("ignore", message="One of the clusters is empty", category=UserWarning)
        centres, _ = kmeans2(x, k, iter=iterations, minit="++", seed=seed)
    return vq(x, centres, check_finite=False)[0].astype(np.int64)


def changepoint_labels(
    sequences: list[np.ndarray], k: int, *, seed: int, window: int = 9, min_gap: int = 20
) -> list[np.ndarray]:
    """Initial labels from change points of the speed profile, segments clustered by k-means.

    A movement primitive starts and ends where the motion slows down, so every sequence is cut
    at the deepest local minima of its smoothed frame-to-frame speed ``|x_t - x_{t-1}|`` (at
    least ``min_gap`` samples apart and from the ends); the segments' mean features are then
    clustered into ``k`` groups (a hold cut into pieces gets one label from its location), and
    every frame takes its segment's cluster.

    Args:
        sequences: N arrays (T_n, F) of standardised features.
        k: clusters (states) at most.
        seed: k-means seed.
        window: moving-average width of the speed, samples.
        min_gap: shortest segment, samples.

    Returns:
        N int arrays (T_n,) of labels in 0..k-1.
    """
    bounds, feats = [], []
    for x in sequences:
        t = x.shape[0]
        speed = np.linalg.norm(np.diff(x, axis=0), axis=1)
        speed = np.r_[speed[:1], speed]
        w = max(1, min(window, t))
        smooth = np.convolve(speed, np.ones(w) / w, mode="same")
        cuts: list[int] = []
        for c in np.argsort(smooth, kind="stable"):
            if min_gap <= c <= t - min_gap and all(abs(c - o) >= min_gap for o in cuts):
                lo, hi = max(0, c - min_gap // 2), min(t, c + min_gap // 2 + 1)
                if smooth[c] <= smooth[lo:hi].min():
                    cuts.append(int(c))
        edges = np.r_[0, np.sort(np.asarray(cuts, np.int64)), t]
        bounds.append(edges)
        feats.extend(x[a:b].mean(0) for a, b in itertools.pairwise(edges))
    feats_arr = np.asarray(feats)
    lab = kmeans_labels(feats_arr, min(k, feats_arr.shape[0]), seed=seed)
    out, i = [], 0
    for x, edges in zip(sequences, bounds, strict=True):
        r = np.empty(x.shape[0], np.int64)
        for a, b in itertools.pairwise(edges):
            r[a:b] = lab[i]
            i += 1
        out.append(r)
    return out


@dataclass(frozen=True)
class MoveResult:
    """Outcome of :meth:`SplitMerge.improve`.

    Attributes:
        labels: (N, T) int32 labels after the accepted moves (padding unchanged).
        merges: accepted merges.
        splits: accepted splits.
        gain: total rise of the score, nats.
        transfers: accepted transfers (part of a state moved into another used state).
    """

    labels: np.ndarray
    merges: int
    splits: int
    gain: float
    transfers: int = 0


class SplitMerge:
    """Scores labellings and applies greedy merge/split moves (see the module docstring).

    Args:
        kernel: the :class:`~bayeskino.hsmm.gibbs.HSMMGibbs` kernel of the fit (data, config,
            emission statistics and their collapsed marginal).
        min_frames: smallest state (frames) a split may create.
        transfers: also propose moving part of a state into another used state.
    """

    def __init__(self, kernel: object, *, min_frames: int = 10, transfers: bool = True) -> None:
        self.kernel = kernel
        self.config = kernel.config
        self.num = self.config.max_states
        self.min_frames = int(min_frames)
        self.lengths = np.asarray(kernel.lengths)
        gaps = getattr(kernel, "rank_gaps", None)
        #: (N, T) log(1 - u) of the frames' speed ranks (the boundary prior), or None
        self._gaps = None if gaps is None else np.asarray(gaps, np.float64)
        #: concentration b of the boundary prior that the scores use (the chain's, set by :meth:`improve`)
        self.boundary = float(self.config.boundary_concentration)
        x = np.asarray(kernel.x, np.float64)
        self._xflat = np.concatenate([x[i, : self.lengths[i]] for i in range(self.lengths.size)])
        self._seq_flat = np.repeat(np.arange(self.lengths.size), self.lengths)
        self._gap_flat = None if self._gaps is None else self._flat(self._gaps)
        num = self.num
        self._pairs = np.array([(i, j) for i in range(num) for j in range(i + 1, num)], np.int64).reshape(-1, 2)
        self._ordered = np.array([(i, j) for i in range(num) for j in range(num) if i != j], np.int64).reshape(-1, 2)
        self._ordered_index = np.full((num, num), -1, np.int64)
        self._ordered_index[self._ordered[:, 0], self._ordered[:, 1]] = np.arange(self._ordered.shape[0])
        self.transfers = bool(transfers)

        # The kernel's collapsed marginal takes the statistics tuple (or, in older kernels, its parts).
        sig = list(inspect.signature(kernel._collapsed_emission).parameters.values())
        whole = len(sig) == 1 and sig[0].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD

        def collapsed(stats: tuple) -> jax.Array:
            return kernel._collapsed_emission(stats) if whole else kernel._collapsed_emission(*stats)

        def pair_fn(stats: tuple, i: jax.Array, j: jax.Array) -> jax.Array:
            return collapsed(tuple(a[i] + a[j] for a in stats))

        self._stats = jax.jit(kernel._emission_stats)
        #: (N, F) demonstration offsets the statistics are taken about (``config.demo_offsets``), or None
        self.offset = None
        # Statistics in a plain tuple add over frames, so a merge's statistics are the sum of two
        # rows; a structured result (e.g. posterior factors of an autoregressive emission) is
        # recomputed from the merged labels instead.
        probe = jax.eval_shape(self._stats, jnp.zeros(kernel.x.shape[:2], jnp.int32), None)
        self.additive = type(probe) is tuple
        self._score = jax.jit(collapsed)
        self._pair = jax.jit(pair_fn)

    # ------------------------------------------------------------------ scores
    def emission_scores(self, labels: np.ndarray) -> tuple[tuple, np.ndarray]:
        """Per-state statistics and (L,) collapsed emission log marginals of (N, T) labels."""
        stats = self._stats(jnp.asarray(labels, jnp.int32), self.offset)
        return stats, np.asarray(self._score(stats), np.float64)

    def segments(self, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Run-length encoding of (N, T) labels: (S,) sequence index, state and length of every segment."""
        seq, state, length = [], [], []
        for i, n in enumerate(self.lengths):
            r = labels[i, :n]
            starts = np.r_[0, np.flatnonzero(np.diff(r)) + 1]
            seq.append(np.full(starts.size, i))
            state.append(r[starts])
            length.append(np.diff(np.r_[starts, n]))
        return np.concatenate(seq), np.concatenate(state).astype(np.int64), np.concatenate(length)

    def structure_score(self, labels: np.ndarray) -> float:
        """Collapsed log density of the durations, transitions and initial states of (N, T) labels."""
        return self.segment_score(*self.segments(labels))

    def segment_score(self, seq: np.ndarray, state: np.ndarray, length: np.ndarray) -> float:
        """:meth:`structure_score` of run-length encoded labels (see :meth:`segments`)."""
        cfg, num = self.config, self.num
        if length.max() > cfg.max_duration:  # a segment longer than D_max has probability zero
            return -math.inf
        first = np.r_[True, seq[1:] != seq[:-1]]
        last = np.r_[first[1:], True]
        trans = np.zeros((num, num))
        np.add.at(trans, (state[:-1][~first[1:]], state[1:][~first[1:]]), 1.0)
        init = np.bincount(state[first], minlength=num).astype(float)
        ok = ~last if cfg.censored else np.ones_like(last)
        lp = self._duration_marginal(state[ok], length[ok] - 1.0)
        if self._gaps is not None:  # the boundary prior at every segment start but a sequence's first
            start = np.cumsum(length) - length
            start = start - np.repeat(start[first], np.diff(np.r_[np.flatnonzero(first), seq.size]))
            b = self.boundary
            lp += float(np.sum(math.log(b) + (b - 1.0) * self._gaps[seq[~first], start[~first]]))
        # Transitions: rows without the diagonal, Dir(alpha beta_j), j != i.
        entries = np.bincount(state, minlength=num).astype(float)
        beta = (entries + cfg.gamma / num) / (entries.sum() + cfg.gamma)
        a = cfg.alpha * beta
        n_row = trans.sum(1)
        a_row = cfg.alpha * (1.0 - beta)
        lp += float(np.sum((gammaln(a_row) - gammaln(a_row + n_row))[n_row > 0]))
        lp += float(np.sum(np.where(trans > 0, gammaln(a[None] + trans) - gammaln(a[None]), 0.0)))
        # Approximate table counts (distinct predecessors, or an initial visit) under Dir(gamma / L).
        m = (trans > 0).sum(0) + (init > 0)
        g = cfg.gamma / num
        lp += float(gammaln(cfg.gamma) - gammaln(cfg.gamma + m.sum()) + np.sum(gammaln(g + m) - gammaln(g)))
        c0 = cfg.init_concentration / num
        lp += float(
            gammaln(cfg.init_concentration)
            - gammaln(cfg.init_concentration + init.sum())
            + np.sum(gammaln(c0 + init) - gammaln(c0))
        )
        return lp

    @staticmethod
    def merged_segments(
        seq: np.ndarray, state: np.ndarray, length: np.ndarray, keep: int, gone: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Run-length encoding after relabelling state ``gone`` as ``keep`` (adjacent runs join)."""
        st = np.where(state == gone, keep, state)
        start = np.flatnonzero(np.r_[True, (seq[1:] != seq[:-1]) | (st[1:] != st[:-1])])
        return seq[start], st[start], np.add.reduceat(length, start)

    def _duration_marginal(self, s: np.ndarray, k: np.ndarray) -> float:
        """Summed conjugate marginal of complete durations ``k = d - 1`` of states ``s`` (the family's)."""
        used = np.bincount(s, minlength=self.num) > 0
        per = self.kernel.family.collapsed_log_marginal(s, k, self.num, self.config)
        return float(np.sum(per[used]))

    def score(self, labels: np.ndarray) -> float:
        """Approximately collapsed log joint density of (N, T) labels (nats)."""
        _, em = self.emission_scores(labels)
        return float(em.sum()) + self.structure_score(labels)

    # ------------------------------------------------------------------ proposals
    def _flat(self, labels: np.ndarray) -> np.ndarray:
        return np.concatenate([labels[i, :n] for i, n in enumerate(self.lengths)])

    def _unflat(self, flat: np.ndarray, like: np.ndarray) -> np.ndarray:
        out = like.copy()
        offs = np.r_[0, np.cumsum(self.lengths)]
        for i, n in enumerate(self.lengths):
            out[i, :n] = flat[offs[i] : offs[i + 1]]
        return out

    def _split_proposals(self, flat: np.ndarray, state: int, rng: np.random.Generator) -> list[np.ndarray]:
        """Boolean masks (over the frames of ``state``) of the part to move to a new state."""
        x = self._xflat
        idx = np.flatnonzero(flat == state)
        if idx.size < 2 * self.min_frames:
            return []
        out = []
        lab = kmeans_labels(x[idx], 2, seed=int(rng.integers(2**31 - 1)), iterations=10).astype(float)
        # Smooth within each run of the state so the split does not shatter segments.
        run = np.r_[0, np.cumsum(np.diff(idx) != 1)]
        sm = np.empty_like(lab)
        for r in np.unique(run):
            sel = run == r
            v = lab[sel]
            w = min(7, v.size)
            sm[sel] = np.convolve(v, np.ones(w) / w, mode="same") > 0.5 if v.size > 2 else v > 0.5
        out.append(sm.astype(bool))
        if run[-1] >= 1:
            means = np.stack([x[idx[run == r]].mean(0) for r in range(run[-1] + 1)])
            seg = kmeans_labels(means, 2, seed=int(rng.integers(2**31 - 1)), iterations=10).astype(bool)
            out.append(seg[run])
        if self._gap_flat is not None:
            out.append(self._slowest_cuts(idx))
        return [m for m in out if self.min_frames <= m.sum() <= idx.size - self.min_frames]

    def _slowest_cuts(self, idx: np.ndarray) -> np.ndarray:
        """Mask over a state's frames ``idx``: every segment cut at its slowest interior frame, the later parts.

        A state that holds two consecutive movements has a speed dip inside each of its segments
        where one movement ends and the next begins (the boundary prior's premise); neither
        2-means split sees that order in time. Segments shorter than ``2 * min_frames`` stay whole.
        """
        seq = self._seq_flat[idx]
        cut = np.r_[0, np.flatnonzero((np.diff(idx) != 1) | (np.diff(seq) != 0)) + 1, idx.size]
        mask = np.zeros(idx.size, bool)
        m = self.min_frames
        for a, b in itertools.pairwise(cut):
            if b - a < 2 * m:
                continue
            inner = self._gap_flat[idx[a + m : b - m + 1]]  # log(1 - u): largest at the slowest frame
            mask[a + m + int(np.argmax(inner)) : b] = True
        return mask

    def improve(
        self,
        labels: np.ndarray,
        rng: np.random.Generator,
        *,
        max_moves: int = 3,
        offset: object = None,
        boundary: float | None = None,
    ) -> MoveResult:
        """Greedily apply the best-scoring merge, split or transfer while it raises :meth:`score`.

        Args:
            labels: (N, T) int labels (padding beyond each length is ignored and kept).
            rng: numpy generator (the k-means seeds of the split proposals).
            max_moves: most moves accepted in this call.
            offset: (N, F) the chain's demonstration offsets (``config.demo_offsets``), or None.
            boundary: the chain's boundary-prior concentration ``b`` (default the config's).

        Returns:
            :class:`MoveResult` with the new labels.
        """
        labels = np.asarray(labels, np.int32).copy()
        self.offset = offset
        self.boundary = float(self.config.boundary_concentration if boundary is None else boundary)
        merges = splits = transfers = 0
        gain = 0.0
        for _ in range(max_moves):
            stats, em = self.emission_scores(labels)
            segs = self.segments(labels)
            struct = self.segment_score(*segs)
            base = float(em.sum()) + struct
            flat = self._flat(labels)
            used = np.flatnonzero(np.bincount(flat, minlength=self.num) > 0)
            best, best_labels, kind = 0.0, None, ""
            # Merges: emission term from summed statistics, structure term from the joined runs.
            if used.size > 1:
                pairs = self._pairs[np.isin(self._pairs, used).all(1)]
                if self.additive:
                    first, second = jnp.asarray(self._pairs[:, 0]), jnp.asarray(self._pairs[:, 1])
                    merged = np.asarray(self._pair(stats, first, second), np.float64)
                    index = {(int(i), int(j)): p for p, (i, j) in enumerate(self._pairs)}
                for i, j in pairs:
                    d = self.segment_score(*self.merged_segments(*segs, int(i), int(j))) - struct
                    if self.additive:
                        d += float(merged[index[int(i), int(j)]]) - em[i] - em[j]
                    else:
                        d = self.score(np.where(labels == j, i, labels).astype(np.int32)) - base
                    if d > best:
                        best, kind, best_labels = d, "merge", np.where(labels == j, i, labels).astype(np.int32)
            props = self._proposals(flat, used, rng)
            parts = None  # the moved parts' scores, shared by splits and transfers; only if either is tried
            free = np.setdiff1d(np.arange(self.num), used)
            if free.size:
                u = int(free[0])
                parts = self._parts(labels, flat, props, stats)
                for cand, d in self._split_candidates(labels, flat, u, em, base, parts):
                    if d > best:
                        best, kind, best_labels = d, "split", cand
            if self.transfers and best_labels is None:  # only where no merge or split raises the score
                if parts is None:
                    parts = self._parts(labels, flat, props, stats)
                for cand, d in self._transfer_candidates(labels, flat, used, props, stats, em, base, parts):
                    if d > best:
                        best, kind, best_labels = d, "transfer", cand
            if best_labels is None:
                break
            labels = best_labels
            gain += best
            merges += kind == "merge"
            splits += kind == "split"
            transfers += kind == "transfer"
        return MoveResult(labels, merges, splits, gain, transfers)

    def _proposals(self, flat: np.ndarray, used: np.ndarray, rng: np.random.Generator) -> dict[int, list[np.ndarray]]:
        """Frame indices (into ``flat``) of the part to move, per used state and split proposal."""
        props: dict[int, list[np.ndarray]] = {}
        for s in used:
            sel = np.flatnonzero(flat == s)
            props[int(s)] = [sel[m] for m in self._split_proposals(flat, int(s), rng)]
        return props

    def _parts(self, labels: np.ndarray, flat: np.ndarray, props: dict[int, list[np.ndarray]], stats: tuple) -> list:
        """Per proposal kind: ``(todo, scored)``, ``todo`` the part to move of every state that has one.

        ``scored`` (additive statistics only, else None): statistics and collapsed emission scores of
        every state's moved part and of its rest, ``(part_stats, rest_stats, em_part, em_rest)``, from one
        labelling of all states' parts at once (the states' frames are disjoint).
        """
        out = []
        for kind in range(max((len(p) for p in props.values()), default=0)):
            todo = {s: p[kind] for s, p in props.items() if len(p) > kind}
            if not todo:
                continue
            scored = None
            if self.additive:
                part = np.full(flat.size, self.num, np.int32)  # label L: frames in no moved part (no state's)
                for s, idx in todo.items():
                    part[idx] = s
                part_stats = self._stats(jnp.asarray(self._unflat(part, labels), jnp.int32), self.offset)
                rest_stats = tuple(a - b for a, b in zip(stats, part_stats, strict=True))
                em_part = np.asarray(self._score(part_stats), np.float64)
                with np.errstate(invalid="ignore"):
                    em_rest = np.asarray(self._score(rest_stats), np.float64)
                scored = (part_stats, rest_stats, em_part, em_rest)
            out.append((todo, scored))
        return out

    def _added(self, stats: tuple, moved: tuple) -> np.ndarray:
        """(L (L - 1),) collapsed emission scores of ordered pairs (s, t): state t plus row s of ``moved``."""
        src, dst = self._ordered[:, 0], self._ordered[:, 1]
        return np.asarray(self._score(tuple(a[dst] + b[src] for a, b in zip(stats, moved, strict=True))), np.float64)

    def _transfer_candidates(
        self,
        labels: np.ndarray,
        flat: np.ndarray,
        used: np.ndarray,
        props: dict[int, list[np.ndarray]],
        stats: tuple,
        em: np.ndarray,
        base: float,
        parts: list | None = None,
    ) -> list[tuple[np.ndarray, float]]:
        """(labels, score gain) of moving either part of a split proposal of a state into another used state.

        A merge moves a whole state and a split a part into a free state; a transfer moves a part
        into an existing one. It mends a boundary that sits in the wrong place between two states
        (the end of one movement labelled as the start of the next), which neither a merge nor a
        split can without first lowering the score.
        """
        if used.size < 2:
            return []
        if parts is None:
            parts = self._parts(labels, flat, props, stats)
        out = []
        for todo, scored in parts:
            if self.additive:
                part_stats, rest_stats, em_part, em_rest = scored
                # every ordered (source, target) pair at once: the source's part (or rest) added to the target
                into = {"part": self._added(stats, part_stats), "rest": self._added(stats, rest_stats)}
            for s, idx in todo.items():
                rest = np.setdiff1d(np.flatnonzero(flat == s), idx, assume_unique=True)
                for t in used:
                    if t == s:
                        continue
                    for which, moved in (("part", idx), ("rest", rest)):
                        cf = flat.copy()
                        cf[moved] = t
                        cand = self._unflat(cf, labels)
                        if self.additive:
                            p = self._ordered_index[s, t]
                            kept = em_rest[s] if which == "part" else em_part[s]
                            d = kept + into[which][p] - em[s] - em[t] + self.structure_score(cand) - (base - em.sum())
                        else:
                            d = self.score(cand) - base
                        if np.isfinite(d):
                            out.append((cand, float(d)))
        return out

    def _split_candidates(
        self,
        labels: np.ndarray,
        flat: np.ndarray,
        u: int,
        em: np.ndarray,
        base: float,
        parts: list,
    ) -> list[tuple[np.ndarray, float]]:
        """(labels, score gain) of every split proposal of every used state, the new state ``u``.

        ``parts``: :meth:`_parts` of the proposals (:meth:`_proposals`).
        """
        out = []
        for todo, scored in parts:
            if self.additive:
                _, _, em_part, em_rest = scored
            for s, idx in todo.items():
                cf = flat.copy()
                cf[idx] = u
                cand = self._unflat(cf, labels)
                if self.additive:
                    d = em_part[s] + em_rest[s] - em[s] + self.structure_score(cand) - (base - em.sum())
                else:
                    d = self.score(cand) - base
                if np.isfinite(d):
                    out.append((cand, float(d)))
        return out
