"""Scores of a segmentation against labels (numpy only): accuracy, purity, NMI, boundary F1.

These are the measures segmentation papers report, computed over all frames of all sequences:

* **accuracy**: fraction of frames labelled right after the optimal one-to-one matching of
  states to labels (Hungarian algorithm; 1 - Hamming distance in Fox et al. 2011). Extra states
  (more than there are labels) count as errors, so over-splitting costs accuracy.
* **purity**: each state takes its most frequent label (many states may share a label), the
  fraction of frames then labelled right. Over-splitting does not cost purity.
* **NMI**: mutual information of states and labels over the mean of their entropies (0: unrelated,
  1: the same partition up to names).
* **boundary precision / recall / F1**: a change of state within a sequence is a boundary; a
  found boundary is right when it lies within ``tolerance`` samples of a true one, each true one
  matched at most once (nearest first).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from bayeskino.errors import ValidationError
from bayeskino.hsmm.relabel import frame_accuracy

__all__ = ["SegmentationScores", "boundaries", "segmentation_scores"]


@dataclass(frozen=True, slots=True)
class SegmentationScores:
    """Scores of one segmentation against labels (see the module docstring).

    Attributes:
        accuracy: one-to-one matched frame accuracy, in [0, 1].
        purity: frame purity of the states, in [0, 1].
        nmi: normalised mutual information, in [0, 1].
        boundary_precision, boundary_recall, boundary_f1: boundary scores within ``tolerance``.
        tolerance: boundary tolerance, samples.
        num_states: distinct states used.
        num_labels: distinct labels.
        num_frames: frames scored.
    """

    accuracy: float
    purity: float
    nmi: float
    boundary_precision: float
    boundary_recall: float
    boundary_f1: float
    tolerance: int
    num_states: int
    num_labels: int
    num_frames: int

    def as_dict(self) -> dict[str, float | int]:
        """The scores as a plain dict (JSON-ready)."""
        return asdict(self)

    def line(self) -> str:
        """One human-readable line."""
        return (
            f"accuracy {self.accuracy:.3f}, purity {self.purity:.3f}, NMI {self.nmi:.3f}, boundary F1 "
            f"{self.boundary_f1:.3f} (P {self.boundary_precision:.3f}, R {self.boundary_recall:.3f}, "
            f"±{self.tolerance} samples), {self.num_states} states for {self.num_labels} labels"
        )


def boundaries(labels: np.ndarray) -> np.ndarray:
    """Sample indices ``t`` where ``labels[t] != labels[t - 1]`` (the first sample of each new segment)."""
    r = np.asarray(labels)
    return np.flatnonzero(r[1:] != r[:-1]) + 1


def _match_boundaries(found: np.ndarray, true: np.ndarray, tolerance: int) -> int:
    """Boundaries of ``found`` within ``tolerance`` of a distinct one of ``true`` (closest pairs first)."""
    if found.size == 0 or true.size == 0:
        return 0
    dist = np.abs(found[:, None] - true[None, :])
    pairs = np.argwhere(dist <= tolerance)
    order = np.argsort(dist[pairs[:, 0], pairs[:, 1]], kind="stable")
    used_f, used_t, hits = set(), set(), 0
    for i, j in pairs[order]:
        if i not in used_f and j not in used_t:
            used_f.add(int(i))
            used_t.add(int(j))
            hits += 1
    return hits


def _entropy(p: np.ndarray) -> float:
    p = p[p > 0]
    return float(-np.sum(p * np.log(p)))


def segmentation_scores(
    states: Sequence[np.ndarray], truth: Sequence[np.ndarray], *, tolerance: int | None = None
) -> SegmentationScores:
    """Score a segmentation against labels.

    Args:
        states: per sequence, (T_n,) int state labels (e.g. ``posterior.reference_states``).
        truth: per sequence, (T_n,) int labels (any label values).
        tolerance: boundary tolerance, samples; default 2 % of the mean sequence length, at least 1.

    Returns:
        :class:`SegmentationScores`.

    Raises:
        ValidationError: different numbers of sequences or of samples, or empty input.
    """
    if len(states) != len(truth) or len(states) == 0:
        raise ValidationError(
            f"segmentation_scores: {len(states)} state sequences but {len(truth)} label sequences; "
            "give one label sequence per state sequence."
        )
    a_list = [np.asarray(s, np.int64).ravel() for s in states]
    b_list = [np.asarray(t, np.int64).ravel() for t in truth]
    for n, (a, b) in enumerate(zip(a_list, b_list, strict=True)):
        if a.size != b.size:
            raise ValidationError(
                f"segmentation_scores: sequence {n} has {a.size} states but {b.size} labels; "
                "label every sample (resample the labels to the fitted rate)."
            )
    a = np.concatenate(a_list)
    b = np.concatenate(b_list)
    if a.size == 0:
        raise ValidationError("segmentation_scores: no samples to score.")
    tol = max(1, round(0.02 * a.size / len(a_list))) if tolerance is None else int(tolerance)
    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    table = np.zeros((ai.max() + 1, bi.max() + 1))
    np.add.at(table, (ai, bi), 1.0)
    n = float(a.size)
    purity = float(table.max(axis=1).sum() / n)
    pj = table / n
    pa, pb = pj.sum(1), pj.sum(0)
    nz = pj > 0
    mi = float(np.sum(pj[nz] * np.log(pj[nz] / (pa[:, None] * pb[None, :])[nz])))
    h = 0.5 * (_entropy(pa) + _entropy(pb))
    nmi = 1.0 if h == 0 else float(np.clip(mi / h, 0.0, 1.0))
    hits = found = true = 0
    for x, y in zip(a_list, b_list, strict=True):
        bf, bt = boundaries(x), boundaries(y)
        hits += _match_boundaries(bf, bt, tol)
        found += bf.size
        true += bt.size
    prec = hits / found if found else float(true == 0)
    rec = hits / true if true else float(found == 0)
    f1 = 2 * prec * rec / (prec + rec) if prec + rec > 0 else 0.0
    return SegmentationScores(
        accuracy=frame_accuracy(a_list, b_list),
        purity=purity,
        nmi=nmi,
        boundary_precision=float(prec),
        boundary_recall=float(rec),
        boundary_f1=float(f1),
        tolerance=tol,
        num_states=int(np.unique(a).size),
        num_labels=int(np.unique(b).size),
        num_frames=int(a.size),
    )
