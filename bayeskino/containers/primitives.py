"""Motion-primitive containers (numpy only)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from bayeskino.containers._validate import check, frozen_array, frozen_mapping
from bayeskino.errors import ConfigError

__all__ = ["CNMPConfig", "PrimitiveInstance", "PrimitiveLibrary", "PrimitivePrediction", "Variant"]


@dataclass(frozen=True, slots=True)
class PrimitiveInstance:
    """One segment cut from a demonstration: Δθ since the segment start.

    Attributes:
        state: HSMM state (primitive type) label.
        demo: index of the demonstration in the DemoSet.
        start, stop: half-open sample range in the demonstration.
        phase: (T_k,) normalised phase in [0, 1] (after alignment: a common grid).
        dq: (T_k, J) Δθ(t) = θ(t) − θ(start), rad.
        q0: (J,) θ(start), rad.
        duration: segment duration, s.
        warp: (T_k,) after DTW alignment, the instance's own (uniform) normalised phase at each
            point of the common grid ``phase``; None before alignment.
    """

    state: int
    demo: int
    start: int
    stop: int
    phase: np.ndarray
    dq: np.ndarray
    q0: np.ndarray
    duration: float
    warp: np.ndarray | None = None

    def __post_init__(self) -> None:
        p = frozen_array(self, "phase", self.phase, ndim=1)
        check(p.size >= 2, self, f"needs at least 2 samples, got {p.size}.")
        frozen_array(self, "dq", self.dq, shape=(p.size, None))
        frozen_array(self, "q0", self.q0, shape=(self.dq.shape[1],))
        check(self.duration > 0, self, "duration must be positive.")
        if self.warp is not None:
            frozen_array(self, "warp", self.warp, shape=(p.size,))

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return int(self.dq.shape[1])

    @property
    def endpoint(self) -> np.ndarray:
        """(J,) Δθ at the end of the segment, rad."""
        return self.dq[-1]


@dataclass(frozen=True, slots=True)
class CNMPConfig:
    """Architecture and training settings of the CNMP (one network per primitive type).

    Attributes:
        encoder_widths: hidden widths of the encoder MLP over (phase, Δθ) observations.
        decoder_widths: hidden widths of the query network.
        latent_size: size of the aggregated representation r.
        sigma_floor: floor added to softplus σ, in scaled target units (per-joint residual
            standard deviations), so a value of 0.05 is 5 % of the residual spread.
        num_extra_context: up to this many random context points besides the start and the
            endpoint (which are always observed, as at test time).
        context_noise: standard deviation of Gaussian noise added to the encoder's observed
            Δθ during training, in scaled units (0 turns it off); discourages memorising
            the few training instances by their exact endpoint.
        num_targets: target points per training instance per step.
        batch_size: instances per step.
        steps: optimisation steps per type.
        lr: Adam learning rate.
        num_phase: points of the common phase grid.
        smooth_window: the widest cubic Savitzky-Golay window, as a fraction of ``num_phase``,
            applied to each variant's mean before it is stored (0: off). The network's mean
            carries sample-to-sample jitter that no demonstration has; its second difference put
            a shaking variant of demos seed 2 at 1.45x the Gen3's acceleration limit, so the
            timing slowed its shake from 2.7 to 1.9 Hz and 73 of 100 trials lost it. Each type
            gets the widest window up to this one that keeps its demonstrated frequency band
            (:func:`bayeskino.primitives.smoothing.smoothing_window`): a slow reach the whole
            window, a shake with few grid points per cycle a narrow one or none. The default,
            0.075 (15 of 200 points), took the first 24 trials of seed 2 to 24/24; on seed 0
            it gave 96/100 against 98/100 without (two more timeouts, within the ±2.4 standard
            error of the difference); 0.1 gave 22/24 on the first 24 trials of both seeds.
        smooth_tolerance: the largest amplitude loss the smoothing may cause inside a type's
            demonstrated band, in (0, 1).
        verification_fraction: share of instances held out as V_i (at least one when >= 3).
        min_instances: fewer instances than this is an error for a type.
        device: torch device.
        weight_decay: Adam L2 weight decay.
        eval_every: steps between verification checks; the weights with the best
            verification NLL are kept per type (the original CNMP's model selection).
        dtw_window: Sakoe-Chiba band of the DTW alignment as a fraction of ``num_phase``.
        calibration: ``"pooled"`` (one variance scale per library, fitted on all V_i),
            ``"per_type"`` or ``"none"``.
        phase_features: K, Fourier frequencies [sin 2πkt, cos 2πkt] of the phase input
            (0: the scalar phase, as in the original CNMP).
        window_power: p of the residual window w(t) = 1 − |1 − 2t|^p that pins the mean to
            0 at t = 0 and to the endpoint at t = 1.
        patience: stop training once no network with verification data has improved its
            verification NLL for this many evaluations (0: always run all ``steps``); the
            kept weights are the best ones either way, so ``steps`` is an upper bound.
    """

    encoder_widths: tuple[int, ...] = (64, 64)
    decoder_widths: tuple[int, ...] = (64, 64)
    latent_size: int = 64
    sigma_floor: float = 0.1
    num_extra_context: int = 2
    num_targets: int = 32
    batch_size: int = 16
    steps: int = 600
    lr: float = 3e-3
    num_phase: int = 200
    verification_fraction: float = 0.2
    min_instances: int = 2
    device: str = "cpu"
    context_noise: float = 0.1
    weight_decay: float = 0.0
    eval_every: int = 100
    dtw_window: float = 0.2
    calibration: Literal["pooled", "per_type", "none"] = "pooled"
    window_power: float = 4.0
    phase_features: int = 16
    patience: int = 1
    smooth_window: float = 0.075
    smooth_tolerance: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "encoder_widths", tuple(int(w) for w in self.encoder_widths))
        object.__setattr__(self, "decoder_widths", tuple(int(w) for w in self.decoder_widths))
        if self.sigma_floor < 0:
            raise ConfigError("CNMPConfig.sigma_floor must be >= 0.")
        for n in ("latent_size", "num_targets", "batch_size", "steps", "num_phase", "min_instances"):
            if getattr(self, n) < 1:
                raise ConfigError(f"CNMPConfig.{n} must be >= 1, got {getattr(self, n)}.")
        if not 0 <= self.verification_fraction < 1:
            raise ConfigError("CNMPConfig.verification_fraction must be in [0, 1).")
        if not self.lr > 0:
            raise ConfigError("CNMPConfig.lr must be > 0.")
        if not 0.0 <= self.smooth_window < 1.0:
            raise ConfigError(f"CNMPConfig.smooth_window must be in [0, 1), got {self.smooth_window}.")
        if not 0.0 < self.smooth_tolerance < 1.0:
            raise ConfigError(f"CNMPConfig.smooth_tolerance must be in (0, 1), got {self.smooth_tolerance}.")
        if self.num_phase < 3:
            raise ConfigError(f"CNMPConfig.num_phase must be >= 3, got {self.num_phase}.")
        if self.min_instances < 2:
            raise ConfigError(
                f"CNMPConfig.min_instances must be >= 2 (an endpoint distribution needs two), got {self.min_instances}."
            )
        if self.num_extra_context < 0 or self.context_noise < 0 or self.weight_decay < 0:
            raise ConfigError("CNMPConfig.num_extra_context, context_noise and weight_decay must be >= 0.")
        if self.eval_every < 1:
            raise ConfigError(f"CNMPConfig.eval_every must be >= 1, got {self.eval_every}.")
        if self.patience < 0:
            raise ConfigError(f"CNMPConfig.patience must be >= 0 (0 turns early stopping off), got {self.patience}.")
        if not 0 < self.dtw_window <= 1:
            raise ConfigError(f"CNMPConfig.dtw_window must be in (0, 1], got {self.dtw_window}.")
        if self.calibration not in ("pooled", "per_type", "none"):
            raise ConfigError(
                f"CNMPConfig.calibration must be 'pooled', 'per_type' or 'none', got {self.calibration!r}."
            )
        if self.phase_features < 0:
            raise ConfigError(f"CNMPConfig.phase_features must be >= 0, got {self.phase_features}.")
        if not self.window_power >= 1:
            raise ConfigError(f"CNMPConfig.window_power must be >= 1, got {self.window_power}.")


@dataclass(frozen=True, slots=True)
class Variant:
    """A generated primitive: the CNMP mean conditioned on a sampled endpoint.

    Attributes:
        state: primitive type (HSMM state).
        index: variant index j within the type.
        dq: (P, J) Δθ over the common phase grid, rad; dq[0] = 0, dq[-1] = endpoint.
        endpoint: (J,) sampled endpoint E(k, j), rad.
        loss: L_{k,j} of eq. (1) (see ``primitives.variants`` for what it measures).
        score: normalised score Ŝ_{k,j}; the scores of one type sum to 1.
        std: (P, J) the CNMP's calibrated predictive standard deviation of Δθ along the variant
            (conditioned on its endpoint; the library's ``variance_scale`` applied), rad, > 0;
            None in libraries built before it was stored
            (:func:`bayeskino.primitives.with_variant_std` fills it in from the weights). The
            planner's chance constraint (``PlannerConfig.chance_epsilon``) reads it as the model
            of how the executed primitive deviates from ``dq``.
    """

    state: int
    index: int
    dq: np.ndarray
    endpoint: np.ndarray
    loss: float
    score: float
    std: np.ndarray | None = None

    def __post_init__(self) -> None:
        dq = frozen_array(self, "dq", self.dq, ndim=2)
        frozen_array(self, "endpoint", self.endpoint, shape=(dq.shape[1],))
        if self.std is not None:
            sd = frozen_array(self, "std", self.std, shape=dq.shape)
            check(bool(np.all(sd > 0)), self, "std must be > 0 everywhere (a predictive σ).")
        check(np.isfinite(self.loss), self, "loss must be finite.")
        check(0 <= self.score <= 1 + 1e-9, self, "score must be a normalised probability.")


@dataclass(frozen=True, slots=True, eq=False)
class PrimitiveLibrary:
    """Everything the planner needs about the primitives of one task slice.

    Attributes:
        slice_name: task slice the types belong to.
        config: CNMP configuration.
        states: (K_m,) primitive types (HSMM states) in the library.
        weights: ``"<state>/<param>"`` -> numpy array; rebuilds every network without training.
        phase: (P,) common phase grid in [0, 1].
        target_scale: (K_m, J) per-joint scaling of residual targets per type.
        variance_scale: (K_m,) post-hoc calibration factor on σ² per type.
        endpoint_mean: (K_m, J) mean endpoint Δθ per type, rad.
        endpoint_cov: (K_m, J, J) endpoint covariance per type (shrunk), rad².
        variants: all variants, ``num_variants`` per type in ``states`` order.
        score_rule: name of the score rule used.
        calibration: free scalar calibration report: ``"<state>/raw_cov90"``,
            ``"<state>/cal_cov90"`` ... (coverage of central intervals on V_i before and after
            the variance scale), ``"<state>/n_train"``, ``"<state>/n_verify"``,
            ``"<state>/smooth_window"`` (the Savitzky-Golay window its variants got, points; 0: none).
        mean_duration: (K_m,) mean demonstrated duration of each type, s.
        obs_scale: (K_m, J) per-joint scaling of the encoder's observed Δθ per type.
        duration_std: (K_m,) standard deviation of the demonstrated durations, s.
        num_instances: (K_m,) number of extracted instances per type.
        dropped_states: types that had too few instances and were left out (reported).
    """

    slice_name: str
    config: CNMPConfig
    states: tuple[int, ...]
    weights: Mapping[str, np.ndarray]
    phase: np.ndarray
    target_scale: np.ndarray
    variance_scale: np.ndarray
    endpoint_mean: np.ndarray
    endpoint_cov: np.ndarray
    variants: tuple[Variant, ...]
    score_rule: Literal["softmax", "inverse"] | str = "softmax"
    calibration: Mapping[str, float] = field(default_factory=dict)
    mean_duration: np.ndarray | None = None
    obs_scale: np.ndarray | None = None
    duration_std: np.ndarray | None = None
    num_instances: np.ndarray | None = None
    dropped_states: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        states = tuple(int(s) for s in self.states)
        object.__setattr__(self, "states", states)
        k = len(states)
        check(k >= 1, self, "a library needs at least one primitive type.")
        frozen_mapping(self, "weights", self.weights)
        frozen_array(self, "phase", self.phase, ndim=1)
        ts = frozen_array(self, "target_scale", self.target_scale, shape=(k, None))
        j = ts.shape[1]
        frozen_array(self, "variance_scale", self.variance_scale, shape=(k,))
        frozen_array(self, "endpoint_mean", self.endpoint_mean, shape=(k, j))
        frozen_array(self, "endpoint_cov", self.endpoint_cov, shape=(k, j, j))
        object.__setattr__(self, "variants", tuple(self.variants))
        for v in self.variants:
            check(v.state in states, self, f"variant of unknown state {v.state}.")
        frozen_mapping(self, "calibration", self.calibration)
        if self.mean_duration is not None:
            frozen_array(self, "mean_duration", self.mean_duration, shape=(k,))
        if self.obs_scale is not None:
            frozen_array(self, "obs_scale", self.obs_scale, shape=(k, j))
        if self.duration_std is not None:
            frozen_array(self, "duration_std", self.duration_std, shape=(k,))
        if self.num_instances is not None:
            frozen_array(self, "num_instances", self.num_instances, shape=(k,), dtype=np.int64)
        object.__setattr__(self, "dropped_states", tuple(int(s) for s in self.dropped_states))
        for s in states:
            group = [v for v in self.variants if v.state == s]
            if group:
                total = float(sum(v.score for v in group))
                check(abs(total - 1.0) < 1e-6, self, f"the scores of state {s} sum to {total}, not 1.")

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return int(self.target_scale.shape[1])

    def variants_of(self, state: int) -> tuple[Variant, ...]:
        """The variants of one primitive type, in index order."""
        return tuple(sorted((v for v in self.variants if v.state == state), key=lambda v: v.index))

    def endpoints(self) -> np.ndarray:
        """E as (K_m, n_e, J): the endpoint of every variant, types in ``states`` order."""
        return np.stack([np.stack([v.endpoint for v in self.variants_of(s)]) for s in self.states])

    def scores(self) -> np.ndarray:
        """Ŝ as (K_m, n_e): the normalised score of every variant; each row sums to 1."""
        return np.array([[v.score for v in self.variants_of(s)] for s in self.states])

    def losses(self) -> np.ndarray:
        """L as (K_m, n_e): the eq. (1) loss of every variant."""
        return np.array([[v.loss for v in self.variants_of(s)] for s in self.states])

    def trajectories(self) -> np.ndarray:
        """(K_m, n_e, P, J): the Δθ of every variant over the common phase grid, rad."""
        return np.stack([np.stack([v.dq for v in self.variants_of(s)]) for s in self.states])

    def state_index(self, state: int) -> int:
        """Row of ``state`` in the per-type arrays; raises if the library has no such type."""
        try:
            return self.states.index(int(state))
        except ValueError:
            from bayeskino.errors import ValidationError

            raise ValidationError(
                f"PrimitiveLibrary ({self.slice_name!r}) has no primitive type {state}; it has {list(self.states)}."
            ) from None


@dataclass(frozen=True, slots=True, eq=False)
class PrimitivePrediction:
    """The CNMP's predictive distribution of one primitive over the common phase grid.

    Attributes:
        state: primitive type.
        phase: (P,) phase grid in [0, 1].
        mean: (P, J) predictive mean of Δθ, rad; mean[0] = 0 and mean[-1] = the endpoint.
        std: (P, J) predictive standard deviation of Δθ (calibrated unless asked otherwise), rad.
    """

    state: int
    phase: np.ndarray
    mean: np.ndarray
    std: np.ndarray

    def __post_init__(self) -> None:
        p = frozen_array(self, "phase", self.phase, ndim=1)
        m = frozen_array(self, "mean", self.mean, shape=(p.size, None))
        frozen_array(self, "std", self.std, shape=m.shape)
