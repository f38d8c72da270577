"""An :class:`HSMMPosterior` built from ground-truth phase labels (numpy only).

Lets the primitives stage (its tests, benchmark and figures) run on the known segmentation of
the synthetic demonstrations, independently of the HSMM's inference: one "draw" (C = D = 1)
whose state sequence is the label sequence restricted to a task slice.
"""

from __future__ import annotations

import itertools

import numpy as np

from bayeskino.containers.demos import DemoSet
from bayeskino.containers.hsmm import HSMMConfig, HSMMPosterior, Segment
from bayeskino.errors import ValidationError

__all__ = ["posterior_from_labels", "segments_from_labels"]


def segments_from_labels(labels: np.ndarray, demo: int) -> list[Segment]:
    """Runs of equal labels as segments ``[start, stop)`` of sequence ``demo``.

    Args:
        labels: (T,) int labels.
        demo: the sequence index to store in the segments.

    Returns:
        The segments in time order.
    """
    labels = np.asarray(labels, np.int64)
    if labels.ndim != 1 or labels.size == 0:
        raise ValidationError(f"segments_from_labels: labels must be a non-empty 1-D array, got {labels.shape}.")
    cuts = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], cuts])
    stops = np.concatenate([cuts, [labels.size]])
    return [Segment(demo, int(a), int(b), int(labels[a])) for a, b in zip(starts, stops, strict=True)]


def posterior_from_labels(demos: DemoSet, slice_name: str, *, dt: float | None = None) -> HSMMPosterior:
    """A one-draw HSMM posterior whose reference segmentation is the ground-truth phases of a slice.

    States are the phase labels themselves (K = number of phase names). The transition matrix
    holds the empirical segment-to-segment frequencies (zero diagonal; a state never left
    moves uniformly), durations are Poisson with the mean observed segment length, and the
    emission fields are placeholders (zeros / identity) since nothing downstream of the
    primitives stage reads them.

    Args:
        demos: labelled demonstrations with a slice ``slice_name``.
        slice_name: the task slice.
        dt: sample period, s (default: the first demo's).

    Raises:
        ValidationError: no labels, or no such slice.
    """
    if slice_name not in demos.slices:
        raise ValidationError(
            f"posterior_from_labels: the DemoSet has no slice {slice_name!r}; it has {sorted(demos.slices)}."
        )
    if any(d.phase is None for d in demos.demos):
        raise ValidationError("posterior_from_labels: every demonstration needs ground-truth phase labels.")
    k = max(len(demos.phase_names), max(int(d.phase.max()) for d in demos.demos) + 1)  # type: ignore[union-attr]
    k = max(k, 2)
    labels, segments, offsets = [], [], []
    for n, (d, (a, b)) in enumerate(zip(demos.demos, demos.slices[slice_name], strict=True)):
        lab = np.asarray(d.phase[a:b], np.int64)  # type: ignore[index]
        labels.append(lab)
        segments.extend(segments_from_labels(lab, n))
        offsets.append(a)
    counts = np.zeros((k, k))
    lengths = np.zeros(k)
    occurrences = np.zeros(k)
    initial = np.zeros(k)
    for n in range(len(demos)):
        segs = [s for s in segments if s.demo == n]
        initial[segs[0].state] += 1
        for s, t in itertools.pairwise(segs):
            counts[s.state, t.state] += 1
        for s in segs:
            lengths[s.state] += s.stop - s.start
            occurrences[s.state] += 1
    trans = np.where(counts.sum(1, keepdims=True) > 0, counts, 1.0 - np.eye(k))
    trans = trans / trans.sum(1, keepdims=True)
    rate = np.where(occurrences > 0, lengths / np.maximum(occurrences, 1) - 1.0, 1.0)
    f = demos.num_joints
    used = np.unique(np.concatenate(labels))
    return HSMMPosterior(
        slice_name=slice_name,
        config=HSMMConfig(max_states=k),
        transition=trans[None, None],
        initial=(initial / initial.sum())[None, None],
        duration_family="poisson",
        duration_params=np.maximum(rate, 1e-3)[None, None, :, None],
        emission_mean=np.zeros((1, 1, k, f)),
        emission_cov=np.broadcast_to(np.eye(f), (1, 1, k, f, f)).copy(),
        state_draws=tuple(lab[None, None] for lab in labels),
        log_likelihood=np.zeros((1, 1, len(labels))),
        log_joint=np.zeros((1, 1)),
        reference=tuple(segments),
        reference_states=tuple(labels),
        used_states=used,
        feature_mean=np.zeros(f),
        feature_scale=np.ones(f),
        offsets=np.array(offsets),
        dt=float(demos.demos[0].dt if dt is None else dt),
        diagnostics={"ground_truth": 1.0},
    )
