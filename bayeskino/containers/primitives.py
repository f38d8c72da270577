"""Motion-primitive containers (numpy only)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from bayeskino.containers._validate import check, frozen_array, frozen_mapping
from bayeskino.errors import ConfigError

__all__ = ["CNMPConfig", "PrimitiveInstance", "PrimitiveLibrary", "Variant"]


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
    """

    state: int
    demo: int
    start: int
    stop: int
    phase: np.ndarray
    dq: np.ndarray
    q0: np.ndarray
    duration: float

    def __post_init__(self) -> None:
        p = frozen_array(self, "phase", self.phase, ndim=1)
        frozen_array(self, "dq", self.dq, shape=(p.size, None))
        frozen_array(self, "q0", self.q0, shape=(self.dq.shape[1],))
        check(self.duration > 0, self, "duration must be positive.")


@dataclass(frozen=True, slots=True)
class CNMPConfig:
    """Architecture and training settings of the CNMP (one network per primitive type).

    Attributes:
        encoder_widths: hidden widths of the encoder MLP over (phase, Δθ) observations.
        decoder_widths: hidden widths of the query network.
        latent_size: size of the aggregated representation r.
        sigma_floor: floor added to softplus σ, in scaled target units.
        num_extra_context: up to this many random context points besides the endpoint.
        num_targets: target points per training instance per step.
        batch_size: instances per step.
        steps: optimisation steps per type.
        lr: Adam learning rate.
        num_phase: points of the common phase grid.
        verification_fraction: share of instances held out as V_i (at least one when >= 3).
        min_instances: fewer instances than this is an error for a type.
        device: torch device.
    """

    encoder_widths: tuple[int, ...] = (64, 64)
    decoder_widths: tuple[int, ...] = (64, 64)
    latent_size: int = 64
    sigma_floor: float = 1e-3
    num_extra_context: int = 2
    num_targets: int = 32
    batch_size: int = 16
    steps: int = 1500
    lr: float = 3e-3
    num_phase: int = 100
    verification_fraction: float = 0.2
    min_instances: int = 2
    device: str = "cpu"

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
    """

    state: int
    index: int
    dq: np.ndarray
    endpoint: np.ndarray
    loss: float
    score: float

    def __post_init__(self) -> None:
        dq = frozen_array(self, "dq", self.dq, ndim=2)
        frozen_array(self, "endpoint", self.endpoint, shape=(dq.shape[1],))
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
        calibration: free scalar calibration report (coverage...).
        mean_duration: (K_m,) mean demonstrated duration of each type, s.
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
