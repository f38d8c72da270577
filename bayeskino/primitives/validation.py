"""Leave-one-demonstration-out predictive checks of the CNMPs.

For every demonstration d: the instances of the *other* demonstrations are aligned (DTW
references chosen from them only), split into Y_i / V_i per type, used to train one network
per type, and calibrated on their V_i (one variance scale per fold, pooled over its types);
then every instance of d is aligned to the fold's reference, the network is conditioned on
its real start and end, and mean and σ (raw and calibrated) are compared with it. All folds ×
types are trained in one batched loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bayeskino.containers.primitives import CNMPConfig, PrimitiveInstance
from bayeskino.errors import InsufficientDataError
from bayeskino.primitives.instances import align, by_state, check_instances, dtw_reference, resample_uniform
from bayeskino.primitives.train import LEVELS, calibrate, coverage, predict_arrays, split_verification, train

__all__ = ["CrossValidation", "HeldOut", "cross_validate"]


@dataclass(frozen=True, eq=False)
class HeldOut:
    """One held-out instance and the fold model's prediction of it.

    Attributes:
        state, demo: its type and demonstration.
        target: (P, J) Δθ aligned to the fold's reference, rad.
        target_uniform: (P, J) Δθ resampled uniformly in its own time (no DTW), rad.
        mean: (P, J) CNMP mean conditioned on the real start and end, rad.
        std_raw, std_cal: (P, J) raw and calibrated σ, rad.
    """

    state: int
    demo: int
    target: np.ndarray
    target_uniform: np.ndarray
    mean: np.ndarray
    std_raw: np.ndarray
    std_cal: np.ndarray


@dataclass(frozen=True, eq=False)
class CrossValidation:
    """Result of :func:`cross_validate`.

    Attributes:
        phase: (P,) the common phase grid.
        held_out: every held-out instance with its prediction.
        train_sets: ``(demo, state)`` -> the fold's aligned training instances (Y ∪ V), for
            baselines fitted on the same data.
        variance_scale: ``(demo, state)`` -> the fold's calibration factor on σ².
    """

    phase: np.ndarray
    held_out: tuple[HeldOut, ...]
    train_sets: dict[tuple[int, int], tuple[PrimitiveInstance, ...]]
    variance_scale: dict[tuple[int, int], float]

    @property
    def states(self) -> tuple[int, ...]:
        """Types with at least one held-out instance."""
        return tuple(sorted({h.state for h in self.held_out}))

    def of(self, state: int | None = None) -> tuple[HeldOut, ...]:
        """The held-out records of one type (all when None)."""
        return tuple(h for h in self.held_out if state is None or h.state == state)

    def z(self, state: int | None = None, *, calibrated: bool = True) -> np.ndarray:
        """z-scores at the interior phase points, flattened."""
        inner = (self.phase > 0) & (self.phase < 1)
        zs = [((h.target - h.mean) / (h.std_cal if calibrated else h.std_raw))[inner] for h in self.of(state)]
        return np.concatenate([z.reshape(-1) for z in zs]) if zs else np.zeros(0)

    def coverage(
        self, state: int | None = None, *, calibrated: bool = True, levels: Sequence[float] = LEVELS
    ) -> dict[float, float]:
        """Coverage of the central intervals on held-out data (pooled over types when ``state`` is None)."""
        return coverage(self.z(state, calibrated=calibrated), levels)

    def rmse(self, state: int | None = None, *, uniform: bool = False) -> float:
        """Held-out RMSE of the CNMP mean, rad (against the aligned or the uniform target)."""
        hs = self.of(state)
        err = np.concatenate([((h.target_uniform if uniform else h.target) - h.mean).reshape(-1) for h in hs])
        return float(np.sqrt(np.mean(err**2)))

    def endpoint_error(self, state: int | None = None) -> float:
        """Largest absolute endpoint error of the CNMP mean over held-out instances and joints, rad."""
        return float(max(np.abs(h.target[-1] - h.mean[-1]).max() for h in self.of(state)))


def cross_validate(
    instances: Sequence[PrimitiveInstance],
    config: CNMPConfig,
    *,
    seed: int,
    progress: bool | None = None,
) -> CrossValidation:
    """Leave-one-demonstration-out check of the CNMP of every type.

    Args:
        instances: raw (unaligned) instances of several demonstrations and types.
        config: CNMP settings.
        seed: seeds the splits and the training.
        progress: show a progress bar (default: only on a terminal).

    Returns:
        The held-out predictions; see :class:`CrossValidation` for the summaries.

    Raises:
        InsufficientDataError: fewer than two demonstrations, or a type with < 2 instances.
    """
    check_instances(instances, min_instances=2)
    demos = sorted({i.demo for i in instances})
    if len(demos) < 2:
        raise InsufficientDataError("cross_validate needs instances from at least two demonstrations.")
    rng = np.random.default_rng(seed)
    groups: dict[tuple[int, int], tuple[PrimitiveInstance, ...]] = {}
    verify: dict[tuple[int, int], tuple[PrimitiveInstance, ...]] = {}
    train_sets: dict[tuple[int, int], tuple[PrimitiveInstance, ...]] = {}
    tests: dict[tuple[int, int], tuple[tuple[PrimitiveInstance, PrimitiveInstance], ...]] = {}
    for d in demos:
        rest = by_state([i for i in instances if i.demo != d])
        held = by_state([i for i in instances if i.demo == d])
        for s, test in held.items():
            if s not in rest:
                continue  # the type occurs only in this demonstration: nothing to train on
            ref = dtw_reference(rest[s], num_phase=config.num_phase, window=config.dtw_window)
            tr, _ = align(rest[s], num_phase=config.num_phase, window=config.dtw_window, reference={s: ref})
            te, _ = align(test, num_phase=config.num_phase, window=config.dtw_window, reference={s: ref})
            y, v = split_verification(tr, config.verification_fraction, seed=int(rng.integers(0, 2**31)))
            groups[(d, s)], verify[(d, s)], train_sets[(d, s)] = y, v, tr
            tests[(d, s)] = tuple(zip(test, te, strict=True))
    trained = train(groups, config, seed=int(rng.integers(0, 2**31)), verification=verify, progress=progress)
    trained = calibrate(trained, verify, group=lambda k: k[0])
    held_out = []
    for key, pairs in tests.items():
        m = trained.index(key)
        ctx = [np.array([[1.0, *a.dq[-1]]]) for _, a in pairs]
        mean, std_raw = predict_arrays(trained, [m] * len(pairs), ctx, calibrated=False)
        std_cal = std_raw * np.sqrt(trained.variance_scale[m])
        for i, (raw, al) in enumerate(pairs):
            uniform = resample_uniform(raw, config.num_phase)
            held_out.append(HeldOut(key[1], key[0], al.dq, uniform, mean[i], std_raw[i], std_cal[i]))
    scales = {k: float(trained.variance_scale[trained.index(k)]) for k in groups}
    return CrossValidation(trained.phase, tuple(held_out), train_sets, scales)
