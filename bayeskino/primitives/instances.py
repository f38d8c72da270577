"""Primitive instances: cutting the reference segmentation into Δθ pieces, and DTW alignment.

Extraction (paper II.B): every segment of the HSMM's reference segmentation becomes an
instance of its state's type, Δθ(t) = θ(t) − θ(start). The segment ``[start, stop)`` is cut
*with* the first sample of the next segment when there is one, so the endpoint of a primitive
is the start of the one after it and chaining the instances reproduces the demonstration.

Alignment: the instances of one type are first resampled uniformly to ``P`` points of a
normalised phase in [0, 1], then warped onto a common reference by dynamic time warping
(dtaidistance, C implementation, Sakoe-Chiba band). The reference is the DTW medoid of the
type (the instance with the smallest summed DTW distance to the others). DTW is computed on
per-instance, per-joint range-normalised Δθ ((Δθ − mid-range) / range: normalising before DTW
aligns the *shape*, so two reaches of different amplitude are not warped against each other;
unlike z-normalisation, the range does not change under a time warp), with each joint
weighted by its share of the type's motion so that still joints do not steer the warp by
their noise. The warping path is turned into a monotone time map (mean instance index per
reference index, pinned at both ends) and the instance is re-interpolated at it, so the
aligned Δθ keeps its exact start (0) and endpoint. Durations are kept on the instances; the
HSMM's duration posterior restores timing later.
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Literal

import numpy as np
from dtaidistance import dtw_ndim

from bayeskino.containers.demos import DemoSet
from bayeskino.containers.hsmm import HSMMPosterior
from bayeskino.containers.primitives import PrimitiveInstance
from bayeskino.errors import InsufficientDataError, InsufficientDataWarning, ValidationError

__all__ = [
    "align",
    "by_state",
    "check_instances",
    "dtw_reference",
    "dtw_time_map",
    "extract",
    "resample_uniform",
]


def extract(
    demos: DemoSet,
    posterior: HSMMPosterior,
    *,
    min_instances: int = 2,
    on_few: Literal["raise", "drop"] = "raise",
) -> tuple[PrimitiveInstance, ...]:
    """Cut every segment of the reference segmentation into a primitive instance.

    Args:
        demos: the demonstrations the posterior was fitted on.
        posterior: HSMM posterior of one task slice; its ``reference`` segments index the
            slice sequence, ``offsets[demo]`` is where that sequence starts in the demonstration.
        min_instances: a type with fewer instances than this is reported.
        on_few: ``"raise"`` an :class:`InsufficientDataError` naming the types, or ``"drop"``
            them with an :class:`InsufficientDataWarning`.

    Returns:
        The instances (raw, unaligned: ``phase`` is the uniform normalised time of the segment),
        ordered by state, then demonstration, then start.

    Raises:
        ValidationError: the posterior does not fit the demonstrations.
        InsufficientDataError: some type has fewer than ``min_instances`` instances.
    """
    if min_instances < 1:
        raise ValidationError(f"extract: min_instances must be >= 1, got {min_instances}.")
    if on_few not in ("raise", "drop"):
        raise ValidationError(f"extract: on_few must be 'raise' or 'drop', got {on_few!r}.")
    n = posterior.num_sequences
    if n != len(demos):
        raise ValidationError(
            f"extract: the posterior of slice {posterior.slice_name!r} has {n} sequences but the DemoSet has "
            f"{len(demos)} demonstrations; pass the demos the HSMM was fitted on."
        )
    if demos.slices and posterior.slice_name in demos.slices:
        for d, (a, b) in enumerate(demos.slices[posterior.slice_name]):
            if int(posterior.offsets[d]) != a or posterior.state_draws[d].shape[-1] != b - a:
                raise ValidationError(
                    f"extract: sequence {d} of the posterior ({posterior.state_draws[d].shape[-1]} samples from "
                    f"{int(posterior.offsets[d])}) does not match slice {posterior.slice_name!r} of the demo "
                    f"({a}..{b}); was the posterior fitted on these demos?"
                )
    out: list[PrimitiveInstance] = []
    for seg in posterior.reference:
        if not 0 <= seg.demo < n:
            raise ValidationError(f"extract: segment {seg} names sequence {seg.demo}, there are {n}.")
        demo = demos.demos[seg.demo]
        length = posterior.state_draws[seg.demo].shape[-1]
        if not 0 <= seg.start < seg.stop <= length:
            raise ValidationError(f"extract: segment {seg} lies outside its sequence of {length} samples.")
        a = int(posterior.offsets[seg.demo]) + seg.start
        b = int(posterior.offsets[seg.demo]) + seg.stop
        stop_incl = min(b + 1, demo.num_samples)  # with the next segment's first sample
        if stop_incl - a < 2:
            continue  # a single-sample segment at the very end carries no motion
        q = demo.q[a:stop_incl]
        out.append(
            PrimitiveInstance(
                state=seg.state,
                demo=seg.demo,
                start=a,
                stop=stop_incl,
                phase=np.linspace(0.0, 1.0, q.shape[0]),
                dq=q - q[0],
                q0=q[0],
                duration=float(demo.t[stop_incl - 1] - demo.t[a]),
            )
        )
    counts = defaultdict(int)
    for inst in out:
        counts[inst.state] += 1
    few = {s: c for s, c in sorted(counts.items()) if c < min_instances}
    if few:
        msg = (
            f"slice {posterior.slice_name!r}: primitive types with fewer than {min_instances} instances: "
            + ", ".join(f"state {s} ({c})" for s, c in few.items())
        )
        if on_few == "raise":
            raise InsufficientDataError(
                msg + ". Record more demonstrations, refit the HSMM with fewer states, or pass on_few='drop'."
            )
        warnings.warn(msg + "; they are dropped from the library.", InsufficientDataWarning, stacklevel=2)
        out = [i for i in out if i.state not in few]
    out.sort(key=lambda i: (i.state, i.demo, i.start))
    return tuple(out)


def by_state(instances: Sequence[PrimitiveInstance]) -> dict[int, tuple[PrimitiveInstance, ...]]:
    """Group instances by primitive type, states in increasing order."""
    groups: dict[int, list[PrimitiveInstance]] = defaultdict(list)
    for inst in instances:
        groups[inst.state].append(inst)
    return {s: tuple(groups[s]) for s in sorted(groups)}


def check_instances(instances: Sequence[PrimitiveInstance], *, min_instances: int = 2, what: str = "instances") -> int:
    """Validate a set of instances for training; returns the joint count J.

    Raises:
        InsufficientDataError: empty input, or a type with fewer than ``min_instances``.
        ValidationError: mixed joint counts or non-finite values.
    """
    if len(instances) == 0:
        raise InsufficientDataError(f"no {what} given; extract them from a segmentation first.")
    joints = {i.num_joints for i in instances}
    if len(joints) != 1:
        raise ValidationError(f"{what} have mismatched joint counts {sorted(joints)}; use one robot's joints.")
    for i in instances:
        if not (np.all(np.isfinite(i.dq)) and np.all(np.isfinite(i.q0))):
            raise ValidationError(f"{what}: state {i.state}, demo {i.demo} contains NaN or inf; clean the demo.")
    few = {s: len(g) for s, g in by_state(instances).items() if len(g) < min_instances}
    if few:
        raise InsufficientDataError(
            f"{what}: primitive types with fewer than {min_instances} instances: "
            + ", ".join(f"state {s} ({c})" for s, c in few.items())
            + "; drop them (extract(..., on_few='drop')) or collect more demonstrations."
        )
    return joints.pop()


def resample_uniform(instance: PrimitiveInstance, num_phase: int) -> np.ndarray:
    """Δθ of one instance resampled linearly to ``num_phase`` points of its own phase.

    Args:
        instance: the instance.
        num_phase: P.

    Returns:
        (P, J) Δθ, rad.
    """
    grid = np.linspace(0.0, 1.0, num_phase)
    return np.stack([np.interp(grid, instance.phase, instance.dq[:, j]) for j in range(instance.num_joints)], 1)


def _features(dq: np.ndarray, joint_weight: np.ndarray) -> np.ndarray:
    lo, hi = dq.min(0), dq.max(0)
    span = hi - lo
    span = np.maximum(span, 1e-3 * max(float(span.max()), 1e-12))
    return np.ascontiguousarray((dq - 0.5 * (lo + hi)) / span * joint_weight, dtype=np.double)


def _joint_weight(uniform: Sequence[np.ndarray]) -> np.ndarray:
    rms = np.sqrt(np.mean(np.concatenate(uniform, 0) ** 2, 0))
    return rms / max(float(rms.max()), 1e-12)


def _band(num_phase: int, window: float) -> int:
    return max(2, int(np.ceil(window * num_phase)))


def dtw_time_map(
    dq: np.ndarray, reference: np.ndarray, *, window: float, joint_weight: np.ndarray | None = None
) -> np.ndarray:
    """The phase of an instance at each point of a reference, from DTW.

    Args:
        dq: (P, J) the instance resampled uniformly to P points.
        reference: (P, J) the reference, same P.
        window: Sakoe-Chiba band as a fraction of P.
        joint_weight: (J,) feature weights (default all 1).

    Returns:
        (P,) non-decreasing instance phase in [0, 1] at each reference phase point; 0 and 1 at
        the ends.
    """
    if dq.shape != reference.shape:
        raise ValidationError(f"dtw_time_map: instance {dq.shape} and reference {reference.shape} must match.")
    p = dq.shape[0]
    w = np.ones(dq.shape[1]) if joint_weight is None else np.asarray(joint_weight, float)
    path = dtw_ndim.warping_path(_features(reference, w), _features(dq, w), window=_band(p, window), use_c=True)
    path = np.asarray(path)
    sums = np.bincount(path[:, 0], weights=path[:, 1], minlength=p)
    cnt = np.bincount(path[:, 0], minlength=p)
    tau = sums / np.maximum(cnt, 1)
    tau = np.maximum.accumulate(tau)
    tau[0], tau[-1] = 0.0, p - 1.0
    return tau / (p - 1.0)


def dtw_reference(instances: Sequence[PrimitiveInstance], *, num_phase: int, window: float) -> np.ndarray:
    """The DTW medoid of one type's instances, resampled uniformly.

    Args:
        instances: instances of one type (at least one).
        num_phase: P.
        window: Sakoe-Chiba band as a fraction of P.

    Returns:
        (P, J) Δθ of the medoid instance on a uniform grid.
    """
    uniform = [resample_uniform(i, num_phase) for i in instances]
    if len(uniform) <= 2:
        return uniform[0]
    w = _joint_weight(uniform)
    feats = [_features(u, w) for u in uniform]
    dist = dtw_ndim.distance_matrix(feats, window=_band(num_phase, window), use_c=True)
    dist = np.where(np.isfinite(dist), dist, 0.0)
    dist = np.maximum(dist, dist.T)
    return uniform[int(np.argmin(dist.sum(1)))]


def align(
    instances: Sequence[PrimitiveInstance],
    *,
    num_phase: int,
    window: float = 0.2,
    reference: Mapping[int, np.ndarray] | None = None,
) -> tuple[tuple[PrimitiveInstance, ...], dict[int, np.ndarray]]:
    """DTW-align the instances of every type onto a common phase grid of ``num_phase`` points.

    Args:
        instances: raw instances (any lengths), several types mixed.
        num_phase: P, points of the common grid.
        window: Sakoe-Chiba band as a fraction of P.
        reference: state -> (P, J) reference to align to (e.g. the training reference when
            aligning held-out instances); by default the DTW medoid of each type.

    Returns:
        The aligned instances (``phase`` the common grid, ``warp`` the instance's own phase at
        each grid point), in input order, and the reference of each type.

    Raises:
        ValidationError: mismatched joint counts, a reference of the wrong shape.
    """
    if num_phase < 3:
        raise ValidationError(f"align: num_phase must be >= 3, got {num_phase}.")
    if len(instances) == 0:
        return (), {}
    joints = {i.num_joints for i in instances}
    if len(joints) != 1:
        raise ValidationError(f"align: instances have mismatched joint counts {sorted(joints)}.")
    groups = by_state(instances)
    refs: dict[int, np.ndarray] = {}
    for s, group in groups.items():
        if reference is not None and s in reference:
            ref = np.asarray(reference[s], float)
            if ref.shape != (num_phase, group[0].num_joints):
                raise ValidationError(
                    f"align: reference of state {s} has shape {ref.shape}, expected {(num_phase, group[0].num_joints)}."
                )
            refs[s] = ref
        else:
            refs[s] = dtw_reference(group, num_phase=num_phase, window=window)
    grid = np.linspace(0.0, 1.0, num_phase)
    weights = {s: _joint_weight([resample_uniform(i, num_phase) for i in g] + [refs[s]]) for s, g in groups.items()}
    out = []
    for inst in instances:
        u = resample_uniform(inst, num_phase)
        warp = dtw_time_map(u, refs[inst.state], window=window, joint_weight=weights[inst.state])
        dq = np.stack([np.interp(warp, inst.phase, inst.dq[:, j]) for j in range(inst.num_joints)], 1)
        out.append(replace(inst, phase=grid, dq=dq, warp=warp))
    return tuple(out), refs
