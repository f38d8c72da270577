"""The primitive library of one task slice: build it, rebuild its networks, predict with it.

:func:`build_library` runs the whole stage: extraction, DTW alignment, the Y_i / V_i split,
batched CNMP training, calibration on V_i, the endpoint distributions, and ``n_e`` generated
variants per type with loss and score, smoothed with a window that keeps the type's
demonstrated frequency band (:mod:`bayeskino.primitives.smoothing`). The library stores the
network weights as numpy, so :func:`load_network` rebuilds the trained networks from a saved
library without training, and :func:`predict` gives identical predictions before and after a
save/load round trip.

What the library promises about regeneration: :func:`regenerate_variants` recomputes the stored
variants from the saved weights **to float32 rounding**, within :data:`REGENERATION_ATOL` rad
plus :data:`REGENERATION_RTOL` relative, not bit for bit. The variants were predicted in one
batch of every type; a regeneration predicts in batches of other shapes, and torch's CPU kernels
pick their blocking (and so the order of float32 sums) by shape and by the machine's vector
width, so the last bits differ between batch layouts and between machines (measured: 4e-9 rad).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import replace
from typing import Literal

import numpy as np

from bayeskino.containers.demos import DemoSet
from bayeskino.containers.hsmm import HSMMPosterior
from bayeskino.containers.primitives import CNMPConfig, PrimitiveInstance, PrimitiveLibrary, PrimitivePrediction
from bayeskino.errors import ConfigError, ValidationError
from bayeskino.primitives.instances import align, by_state, check_instances, extract
from bayeskino.primitives.smoothing import smooth_paths, smoothing_window
from bayeskino.primitives.train import (
    TrainedCNMP,
    calibrate,
    from_weights,
    predict_arrays,
    split_verification,
    train,
)
from bayeskino.primitives.variants import (
    AbstractScore,
    endpoint_distribution,
    make_variants,
    sample_endpoints,
    score_rule,
)

__all__ = [
    "REGENERATION_ATOL",
    "REGENERATION_RTOL",
    "build_library",
    "build_library_from_instances",
    "load_network",
    "predict",
    "regenerate_variants",
    "variant_stds",
    "with_variant_std",
]

#: Absolute tolerance (rad) within which :func:`regenerate_variants` reproduces stored variants:
#: about ten float32 ulps of a 1 rad path, far below any physical effect (1e-6 rad at the tool
#: of a 1 m arm is a micrometre).
REGENERATION_ATOL = 1e-6
#: Relative tolerance of the same promise (float32 epsilon is 1.2e-7).
REGENERATION_RTOL = 1e-5


def build_library(
    demos: DemoSet,
    posterior: HSMMPosterior,
    config: CNMPConfig | None = None,
    *,
    seed: int,
    num_variants: int = 20,
    score: str | AbstractScore = "softmax",
    temperature: float | None = None,
    on_few: Literal["raise", "drop"] = "raise",
    progress: bool | None = None,
    endpoint_spread: float = 1.0,
) -> PrimitiveLibrary:
    """Build the primitive library of the posterior's task slice.

    Args:
        demos: the demonstrations the HSMM was fitted on.
        posterior: the HSMM posterior of one slice (its reference segmentation is used).
        config: CNMP settings (default ``CNMPConfig()``).
        seed: seeds the split, the training and the endpoint sampling.
        num_variants: n_e, variants per type (the paper uses 20).
        score: ``"softmax"`` (default), ``"inverse"`` (the paper's 1/L) or a rule instance.
        temperature: τ of the softmax rule (default: the standard deviation of each type's losses, see
            :mod:`.variants`).
        on_few: what to do with types with fewer than ``config.min_instances`` instances:
            ``"raise"`` or ``"drop"`` (with a warning; listed in ``dropped_states``).
        progress: show a progress bar (default: only on a terminal).
        endpoint_spread: endpoints are drawn from N(μ_i, s² Σ_i) with s = ``endpoint_spread``;
            1 is the paper's N(μ_i, σ_i). A wider draw gives the planner variants that reach
            further from the demonstrated endpoints (to get around obstacles); the score still
            ranks them by how familiar the CNMP finds them.

    Returns:
        The library.

    Raises:
        InsufficientDataError: too few instances of some type (with ``on_few="raise"``).
        ConfigError: num_variants < 1, an unknown score rule.
        ScoreError: the inverse rule met a loss <= 0.
    """
    config = config or CNMPConfig()
    if num_variants < 1:
        raise ConfigError(f"num_variants (n_e) must be >= 1, got {num_variants}.")
    raw = extract(demos, posterior, min_instances=config.min_instances, on_few=on_few)
    kept = {i.state for i in raw}
    dropped = tuple(sorted({s.state for s in posterior.reference} - kept))
    return build_library_from_instances(
        raw,
        config,
        slice_name=posterior.slice_name,
        seed=seed,
        num_variants=num_variants,
        score=score,
        temperature=temperature,
        dropped_states=dropped,
        progress=progress,
        endpoint_spread=endpoint_spread,
    )


def build_library_from_instances(
    instances: Sequence[PrimitiveInstance],
    config: CNMPConfig | None = None,
    *,
    slice_name: str,
    seed: int,
    num_variants: int = 20,
    score: str | AbstractScore = "softmax",
    temperature: float | None = None,
    dropped_states: Sequence[int] = (),
    progress: bool | None = None,
    endpoint_spread: float = 1.0,
) -> PrimitiveLibrary:
    """:func:`build_library` from already extracted (raw, unaligned) instances.

    Args:
        instances: raw instances of the slice, several types.
        config, seed, num_variants, score, temperature, progress, endpoint_spread: as
            :func:`build_library`.
        slice_name: the task slice.
        dropped_states: types left out upstream, recorded in the library.

    Returns:
        The library.
    """
    config = config or CNMPConfig()
    if num_variants < 1:
        raise ConfigError(f"num_variants (n_e) must be >= 1, got {num_variants}.")
    if not endpoint_spread > 0:
        raise ConfigError(f"endpoint_spread must be > 0, got {endpoint_spread}.")
    rule = score_rule(score, temperature=temperature)
    check_instances(instances, min_instances=config.min_instances)
    aligned, _ = align(instances, num_phase=config.num_phase, window=config.dtw_window)
    groups = by_state(aligned)
    states = tuple(groups)
    rng = np.random.default_rng(seed)
    split_seeds = rng.integers(0, 2**31, len(states))
    y, v = {}, {}
    for s, sd in zip(states, split_seeds, strict=True):
        y[s], v[s] = split_verification(groups[s], config.verification_fraction, seed=int(sd))
    trained = train(y, config, seed=int(rng.integers(0, 2**31)), verification=v, progress=progress)
    trained = calibrate(trained, v)

    endpoint_mean, endpoint_cov, sampled, report = [], [], [], dict(trained.report)
    for s in states:
        ends = np.stack([i.dq[-1] for i in groups[s]])
        mu, cov, lam = endpoint_distribution(ends)
        endpoint_mean.append(mu)
        endpoint_cov.append(cov)
        report[f"{s}/shrinkage"] = lam
        report[f"{s}/n_train"] = float(len(y[s]))
        sampled.append(sample_endpoints(mu, endpoint_spread**2 * cov, num_variants, seed=rng))
    # all types' variants in one batched prediction (the networks evaluate every model at once)
    index = np.repeat(np.arange(len(states)), num_variants)
    mean, std = predict_arrays(trained, index, [np.array([[1.0, *ei]]) for e in sampled for ei in e])
    variants = []
    widest = round(config.smooth_window * config.num_phase) | 1 if config.smooth_window > 0 else 0
    raw = by_state(instances)  # the band is measured at each instance's own uniform rate, before alignment
    for m, s in enumerate(states):
        rows = slice(m * num_variants, (m + 1) * num_variants)
        window = smoothing_window(raw[s], config.num_phase, max_window=widest, tolerance=config.smooth_tolerance)
        report[f"{s}/smooth_window"] = float(window)
        variants.extend(make_variants(s, mean[rows], std[rows], sampled[m], rule, smooth=window))
    weights = {f"{s}/{n}": w for s in states for n, w in trained.weights(s).items()}
    durations = [np.array([i.duration for i in groups[s]]) for s in states]
    return PrimitiveLibrary(
        slice_name=slice_name,
        config=config,
        states=states,
        weights=weights,
        phase=trained.phase,
        target_scale=trained.target_scale,
        variance_scale=trained.variance_scale,
        endpoint_mean=np.stack(endpoint_mean),
        endpoint_cov=np.stack(endpoint_cov),
        variants=tuple(variants),
        score_rule=rule.name,
        calibration=report,
        mean_duration=np.array([d.mean() for d in durations]),
        obs_scale=trained.obs_scale,
        duration_std=np.array([d.std(ddof=1) if d.size > 1 else 0.0 for d in durations]),
        num_instances=np.array([len(groups[s]) for s in states]),
        dropped_states=tuple(dropped_states),
    )


def load_network(library: PrimitiveLibrary) -> TrainedCNMP:
    """Rebuild the trained networks of a library from its numpy weights (no training).

    Args:
        library: a library (e.g. loaded with :func:`bayeskino.io.load`).

    Returns:
        The networks, keyed by state, calibrated as in the library.

    Raises:
        ValidationError: the library has no observation scale or its weights do not match its config.
    """
    if library.obs_scale is None:
        raise ValidationError("the library has no obs_scale; rebuild it with this version of build_library.")
    per_state = []
    for s in library.states:
        prefix = f"{s}/"
        per_state.append({k[len(prefix) :]: w for k, w in library.weights.items() if k.startswith(prefix)})
    return from_weights(
        per_state,
        keys=library.states,
        config=library.config,
        phase=library.phase,
        obs_scale=library.obs_scale,
        target_scale=library.target_scale,
        variance_scale=library.variance_scale,
    )


_CACHE: OrderedDict[int, tuple[PrimitiveLibrary, TrainedCNMP]] = OrderedDict()


def _network(library: PrimitiveLibrary) -> TrainedCNMP:
    hit = _CACHE.get(id(library))
    if hit is not None and hit[0] is library:
        _CACHE.move_to_end(id(library))
        return hit[1]
    net = load_network(library)
    _CACHE[id(library)] = (library, net)
    while len(_CACHE) > 4:
        _CACHE.popitem(last=False)
    return net


def predict(
    library: PrimitiveLibrary,
    state: int,
    context: np.ndarray,
    *,
    phase: np.ndarray | None = None,
    calibrated: bool = True,
) -> PrimitivePrediction:
    """The CNMP's prediction of one primitive type, conditioned on an endpoint (and more).

    Args:
        library: the library.
        state: primitive type.
        context: (J,) the endpoint Δθ, or (N, 1 + J) observations (phase, Δθ) of which exactly
            one is at phase 1 (the endpoint); the start (0, 0) is always observed.
        phase: (Q,) phases to predict at (default the library's grid).
        calibrated: use the calibrated σ.

    Returns:
        The predictive mean and σ of Δθ, rad: the network's own, so a stored variant is this mean
        after :func:`~bayeskino.primitives.smoothing.smooth_paths` with the type's window
        (``library.calibration["<state>/smooth_window"]``).

    Raises:
        ValidationError: unknown state, malformed context.
    """
    net = _network(library)
    m = library.state_index(state)
    c = np.asarray(context, float)
    if c.ndim == 1:
        if c.shape != (library.num_joints,):
            raise ValidationError(
                f"predict: an endpoint context must have shape ({library.num_joints},), got {c.shape}."
            )
        c = np.concatenate([[1.0], c])[None, :]
    mean, std = predict_arrays(net, [m], [c], query=phase, calibrated=calibrated)
    q = library.phase if phase is None else np.asarray(phase, float).reshape(-1)
    return PrimitivePrediction(state=int(state), phase=q, mean=mean[0], std=std[0])


def regenerate_variants(library: PrimitiveLibrary, state: int) -> np.ndarray:
    """Recompute the stored variants of one type from the library's weights (no training).

    Each variant is predicted from its endpoint alone (one batch of this type's variants) and
    smoothed with the type's window, as :func:`build_library` made it.

    Args:
        library: the library (e.g. loaded with :func:`bayeskino.io.load`).
        state: primitive type.

    Returns:
        (n_e, P, J) Δθ, rad, equal to the stored ``variants_of(state)[j].dq`` within
        :data:`REGENERATION_ATOL` + :data:`REGENERATION_RTOL` × |dq| (float32 rounding; see the
        module docstring for why not bit for bit).

    Raises:
        ValidationError: the library has no such type.
    """
    m = library.state_index(state)
    variants = library.variants_of(state)
    net = _network(library)
    contexts = [np.concatenate([[1.0], v.endpoint])[None, :] for v in variants]
    mean, _ = predict_arrays(net, [m] * len(variants), contexts)
    window = int(library.calibration.get(f"{state}/smooth_window", 0))
    return smooth_paths(mean, window) if window else mean


def variant_stds(library: PrimitiveLibrary, state: int) -> np.ndarray:
    """The calibrated predictive σ of the stored variants of one type, from the library's weights.

    Each variant's σ is the CNMP's, conditioned on the start and the variant's endpoint, with the
    library's calibration (``variance_scale``) applied — what :func:`build_library` stores as
    ``Variant.std`` (to float32 rounding, as :func:`regenerate_variants`).

    Args:
        library: the library.
        state: primitive type.

    Returns:
        (n_e, P, J) σ of Δθ, rad, > 0.

    Raises:
        ValidationError: the library has no such type.
    """
    m = library.state_index(state)
    variants = library.variants_of(state)
    contexts = [np.concatenate([[1.0], v.endpoint])[None, :] for v in variants]
    _, std = predict_arrays(_network(library), [m] * len(variants), contexts)
    return std


def with_variant_std(library: PrimitiveLibrary) -> PrimitiveLibrary:
    """The library with every variant's ``std`` filled in (:func:`variant_stds`); kept where present.

    Libraries saved before ``Variant.std`` existed load with ``std=None``; this recomputes it
    from their weights (no training), so the planner's chance constraint can use them.

    Args:
        library: the library.

    Returns:
        A new library whose variants all carry their σ (the same library when they already do).
    """
    if all(v.std is not None for v in library.variants):
        return library
    stds = {s: variant_stds(library, s) for s in library.states if any(v.std is None for v in library.variants_of(s))}
    rows = {s: [u.index for u in library.variants_of(s)] for s in stds}  # variant index -> row of variant_stds
    variants = tuple(
        v if v.std is not None else replace(v, std=stds[v.state][rows[v.state].index(v.index)])
        for v in library.variants
    )
    return replace(library, variants=variants)
