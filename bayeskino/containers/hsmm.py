"""Segmentation containers: the HSMM configuration and posterior (numpy only)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from bayeskino.containers._validate import check, frozen_array, frozen_mapping
from bayeskino.errors import ConfigError

__all__ = ["HSMMConfig", "HSMMPosterior", "Segment"]


@dataclass(frozen=True, slots=True)
class HSMMConfig:
    """Hyperparameters and sampler settings of the sticky HDP-HSMM (weak limit).

    Hashable, so it can be a static argument of jitted functions.

    Attributes:
        max_states: weak-limit truncation L (potential states).
        duration: duration family; ``"geometric"`` with ``kappa > 0`` is the sticky HDP-HMM.
        max_duration: D_max, longest segment in samples. The default 300 holds a 6 s phase at 50 Hz and
            a 12 s one at 25 Hz (``motion_features``' rate); at 250 the built-in demos' shake (about
            245 samples with its blurred ends) was cut by the truncation (docs/segmenting.md).
        alpha, gamma: HDP concentrations (rows ~ Dir(alpha beta + kappa e_i), beta ~ Dir(gamma/L)).
        kappa: sticky self-transition bias (only meaningful for geometric durations).
        init_concentration: Dirichlet concentration of the initial-state distribution.
        emission: ``"full"`` or ``"diag"`` Gaussian covariance; ``"segmental"``: segmental-regression
            emissions (:mod:`bayeskino.hsmm.segmental`): every segment of state k follows the state's
            curve ``B_k phi(u)`` (Legendre polynomials of degree <= 5 in the segment's normalised
            phase u) with AR(1) residuals (coefficient 0.9) and a full covariance, under the AR
            emissions' MNIW prior (``ar_prior_precision``, ``ar_noise_scale``). Needs
            ``ar_order=0``, the Gibbs sampler and ``float64=True``; a sweep costs about 25 times the AR
            emissions' (1.5 s on the 5-demonstration place slice, CPU). Experimental: it does not
            reach the bartender / LASA accuracy goals (see benchmarks/hsmm_segment_score.py).
        segment_residual: residual model of ``emission="segmental"``: ``"ar1"`` (the fixed
            coefficient above) or ``"ar2"`` (:mod:`bayeskino.hsmm.segmental_ar2`: each state draws
            its own AR(2) residual coefficients from a grid of real and complex roots, so a state
            can carry an oscillation about its curve). Experimental.
        niw_kappa0, niw_nu0_extra: NIW prior strength; nu0 = F + niw_nu0_extra.
        niw_scale: prior mean covariance ``niw_scale * I`` (standardised units) when
            ``niw_nu0_extra > 1``, i.e. Psi0 = niw_scale (nu0 - F - 1) I; a large ``niw_nu0_extra``
            holds state covariances near it (broad states that span whole motions).
        duration_shape, duration_rate: Gamma prior on the Poisson / NB rate (prior mean
            shape / rate samples).
        nb_r_max: largest NB shape r considered by its discrete update (prior uniform on 1..nb_r_max).
        nb_prob_a, nb_prob_b: Beta prior of the NB success probability p (mean r p / (1 - p)).
        censored: the last segment of every sequence is right-censored.
        features: ``"q"``, ``"qd"`` or ``"q+qd"`` (standardised).
        velocity_weight: multiplies standardised velocities (``q+qd``), to weight position vs speed.
        num_chains, num_warmup, num_samples, thinning: MCMC layout.
        sampler: ``"gibbs"`` (default) or ``"nuts"`` (small data / cross-check).
        float64: run message passing in float64 (tests) instead of float32.
        min_length: shortest accepted sequence in samples.
        init_clusters: k-means clusters of the initial segmentation; 0 spreads chains over
            several sizes (L/4 .. L/2), which with the joint-density choice of the reference
            guards against one chain's local mode.
        init_changepoints: how many chains (the last ones) start from change points of the speed
            profile (:func:`bayeskino.hsmm.moves.changepoint_labels`) instead of k-means of the
            frames; the reference is chosen by joint density over all chains.
        chain_method: how the Gibbs chains run under ``numpyro.infer.MCMC``: ``"sequential"`` (one after
            another inside one compiled sweep, ``lax.map``), ``"vectorized"`` (batched, ``vmap``: the same
            labels, parameters to float32 rounding) or ``"parallel"`` (numpyro's ``pmap``, a device per
            chain: ``numpyro.set_host_device_count`` before JAX starts; else one chain after another).
        ar_order: 0 (default) for i.i.d. Gaussian emissions per state; p >= 1 for vector
            autoregressive emissions of order p (AR-HSMM): ``y_t = A_k [y_{t-1}; ...; y_{t-p}; 1] + e``,
            ``e ~ N(0, Sigma_k)``, matrix-normal-inverse-Wishart prior; the first p frames of every
            sequence are conditioned on (they carry no emission term). ``emission`` then sets a
            full or diagonal ``Sigma_k``.
        ar_prior_precision: lambda of the coefficient prior ``A_k | Sigma_k ~ MN(M0, Sigma_k,
            (lambda I)^{-1})``, M0 = identity on the first lag (a random walk), zero elsewhere. The
            prior sd of a coefficient is ``sqrt(Sigma / lambda)``: the default lambda =
            ``ar_noise_scale`` gives about one standardised unit at the prior noise level (a
            lambda of 1 with innovations of ~1e-3 would pin A to the random walk, so that states
            differ by their noise only and one state gets reused for unrelated movements).
        ar_structure: ``"full"`` (default): one vector AR over all features; ``"paired"``: features
            ``[positions (J); velocities (J)]`` (F = 2J, e.g. ``features="q+qd"``), each joint an affine
            AR of its own position and velocity with diagonal noise (2x2 blocks plus intercept per
            joint, see :mod:`bayeskino.hsmm.ar_paired`): a state is one damped movement to one goal.
            ``"located"``: the velocities as in ``"paired"``, the positions by a Gaussian location per
            state (Normal-inverse-gamma, the ``niw_*`` prior) instead of their AR, so that a state
            is a movement (or a hold) at a place. Both need ``ar_order >= 1``, the Gibbs sampler and
            ``emission="diag"``.
        alpha_prior, gamma_prior: Gamma(shape, rate) hyperpriors of alpha (with ``kappa > 0``: of
            alpha + kappa, Fox et al. 2011) and gamma; given, the concentrations are resampled every sweep
            (:mod:`bayeskino.hsmm.concentrations`) starting from ``alpha`` / ``gamma``; ``None`` keeps them
            fixed. Default Gamma(1, 1/4) for both (mean 4; pyhsmm's HDP-HSMM examples).
        kappa_prior: Beta(a, b) hyperprior of rho = kappa / (alpha + kappa) (sticky HMM, ``kappa > 0``).
        demo_offsets: a random offset ``b_n ~ N(0, offset_scale^2 I)`` per sequence added to every state
            mean (:mod:`bayeskino.hsmm.offsets`): the same phase recorded at another place or posture
            shares its state. Gaussian emissions and the Gibbs sampler only; ``None`` (default): on
            exactly there (:attr:`uses_offsets`).
        offset_scale: prior standard deviation of the offsets, standardised feature units (with
            ``offset_scale_prior``: the chains' starting value).
        offset_scale_prior: InvGamma(shape, scale) hyperprior of the offsets' variance ``s^2``; given,
            ``s^2`` is resampled every sweep from its conjugate conditional
            ``InvGamma(shape + N F / 2, scale + sum b^2 / 2)`` (:mod:`bayeskino.hsmm.offsets`), so the
            data say how far demonstrations differ; ``None`` keeps ``offset_scale`` fixed. Default
            InvGamma(1, 1): heavy-tailed, its median 1.44 near the former fixed ``s = 1``; with N
            sequences of F features the conditional's shape grows by N F / 2 (35 for five
            demonstrations of 14 features), so the data dominate it.
        coarsening: exponent ζ of the coarsened (power) likelihood, ``p(x_t | z_t, theta)^zeta`` per frame
            (Miller & Dunson 2019; :mod:`bayeskino.hsmm.coarsening`): 1 is the ordinary posterior;
            ``"auto"`` (default) sets ζ = min(1, 1 / tau) from the residual autocorrelation time tau of
            the unlabelled features (:func:`bayeskino.hsmm.coarsening.coarsening_exponent`) for Gaussian
            emissions, and ζ = 1 for AR and segmental emissions (no rule was validated for them); the
            fitted posterior's config holds the number used.
        boundary_prior: the boundary prior (:mod:`bayeskino.hsmm.boundaries`): a segment that starts
            at a frame whose speed has the rank ``u`` in its sequence weighs ``b (1 - u)^(b - 1)``
            (``Beta(1, b)`` ranks at the cuts against uniform ranks), so with ``b > 1`` cuts gather at
            the slow frames. The speed is that of the velocity features (``features="q+qd"`` layout,
            an even count; ``"qd"``) unless the fit is given speeds; other features get none.
            ``None``: on for frame emissions (segmental emissions score whole segments),
            :attr:`uses_boundary_prior`.
        boundary_concentration: ``b > 0`` (the fixed value, or the start of the resampled one). The
            default 10 says a cut's speed rank is ``Beta(1, 10)``, mean 1/11: cuts are expected among
            the slowest tenth of a recording's frames (docs/segmenting.md, "Boundary prior").
        boundary_hyperprior: Gamma(shape, rate) hyperprior of ``b``; given, ``b`` is resampled every
            sweep from its conjugate conditional given the cuts (and is a NUTS site); ``None``
            (default) keeps ``boundary_concentration`` (resampling measured worse: the over-split
            cuts of an early sweep pull ``b`` down, docs/segmenting.md).
        ar_noise_scale: prior mean of the innovation covariance ``Sigma_k`` is ``ar_noise_scale * I``
            (standardised units squared; nu0 = F + niw_nu0_extra as for the Gaussian emissions).
    """

    max_states: int = 20
    duration: Literal["poisson", "negbin", "geometric"] = "poisson"
    max_duration: int = 300
    alpha: float = 6.0
    gamma: float = 6.0
    kappa: float = 0.0
    init_concentration: float = 6.0
    emission: Literal["full", "diag", "segmental"] = "full"
    segment_residual: Literal["ar1", "ar2"] = "ar1"
    niw_kappa0: float = 0.25
    niw_nu0_extra: float = 2.0
    niw_scale: float = 1.0
    duration_shape: float = 2.0
    duration_rate: float = 0.04
    nb_r_max: int = 30
    nb_prob_a: float = 1.0
    nb_prob_b: float = 1.0
    censored: bool = True
    features: Literal["q", "qd", "q+qd"] = "q+qd"
    velocity_weight: float = 1.0
    num_chains: int = 4
    num_warmup: int = 100
    num_samples: int = 100
    thinning: int = 1
    sampler: Literal["gibbs", "nuts"] = "gibbs"
    float64: bool = False
    min_length: int = 4
    init_clusters: int = 0
    chain_method: Literal["sequential", "parallel", "vectorized"] = "sequential"
    ar_order: int = 0
    ar_prior_precision: float = 0.01
    ar_noise_scale: float = 0.01
    ar_structure: Literal["full", "paired", "located"] = "full"
    init_changepoints: int = 0
    coarsening: float | Literal["auto"] = "auto"
    alpha_prior: tuple[float, float] | None = (1.0, 0.25)
    gamma_prior: tuple[float, float] | None = (1.0, 0.25)
    kappa_prior: tuple[float, float] | None = None
    demo_offsets: bool | None = None
    offset_scale: float = 1.0
    offset_scale_prior: tuple[float, float] | None = (1.0, 1.0)
    boundary_prior: bool | None = None
    boundary_concentration: float = 10.0
    boundary_hyperprior: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.max_states < 2:
            raise ConfigError(f"HSMMConfig.max_states must be >= 2, got {self.max_states}.")
        if self.max_duration < 1:
            raise ConfigError(f"HSMMConfig.max_duration must be >= 1, got {self.max_duration}.")
        for n in (
            "alpha",
            "gamma",
            "init_concentration",
            "niw_kappa0",
            "duration_shape",
            "duration_rate",
            "nb_prob_a",
            "nb_prob_b",
            "velocity_weight",
            "niw_scale",
            "ar_prior_precision",
            "ar_noise_scale",
            "offset_scale",
        ):
            if not getattr(self, n) > 0:
                raise ConfigError(f"HSMMConfig.{n} must be > 0, got {getattr(self, n)}.")
        if self.kappa < 0:
            raise ConfigError(f"HSMMConfig.kappa must be >= 0, got {self.kappa}.")
        if self.niw_nu0_extra <= 0:
            raise ConfigError("HSMMConfig.niw_nu0_extra must be > 0 (nu0 > F - 1 + 1 keeps the mean finite).")
        if self.duration not in ("poisson", "negbin", "geometric"):
            raise ConfigError(f"HSMMConfig.duration must be poisson, negbin or geometric, got {self.duration!r}.")
        if self.emission not in ("full", "diag", "segmental"):
            raise ConfigError(f"HSMMConfig.emission must be full, diag or segmental, got {self.emission!r}.")
        if self.segment_residual not in ("ar1", "ar2"):
            raise ConfigError(f"HSMMConfig.segment_residual must be ar1 or ar2, got {self.segment_residual!r}.")
        if self.emission == "segmental" and (self.ar_order != 0 or self.sampler != "gibbs" or not self.float64):
            raise ConfigError(
                "HSMMConfig.emission='segmental' needs ar_order=0, sampler='gibbs' and float64=True (its segment "
                f"scores cancel in float32); got ar_order={self.ar_order}, sampler={self.sampler!r}, "
                f"float64={self.float64}."
            )
        if self.coarsening != "auto" and not (
            isinstance(self.coarsening, int | float) and 0 < float(self.coarsening) <= 1
        ):
            raise ConfigError(
                f"HSMMConfig.coarsening must be 'auto' or a number in (0, 1] (the power of the likelihood), "
                f"got {self.coarsening!r}."
            )
        if self.boundary_prior and self.emission == "segmental":
            raise ConfigError(
                "HSMMConfig.boundary_prior applies to frame emissions; segmental emissions score whole segments: "
                "set boundary_prior=False (or None)."
            )
        for n in ("alpha_prior", "gamma_prior", "kappa_prior", "boundary_hyperprior", "offset_scale_prior"):
            v = getattr(self, n)
            if v is not None and not (isinstance(v, tuple) and len(v) == 2 and all(float(x) > 0 for x in v)):
                pair = "(shape, scale)" if n == "offset_scale_prior" else "(shape, rate)"
                raise ConfigError(f"HSMMConfig.{n} must be None or a {pair} pair of positive numbers, got {v!r}.")
        if self.demo_offsets and not self._gaussian_gibbs:
            raise ConfigError(
                "HSMMConfig.demo_offsets works with Gaussian emissions and the Gibbs sampler (ar_order=0, emission "
                f"'full' or 'diag', sampler='gibbs'); got ar_order={self.ar_order}, emission={self.emission!r}, "
                f"sampler={self.sampler!r}. Leave demo_offsets=None to use them where they apply."
            )
        if self.kappa_prior is not None and self.kappa <= 0:
            raise ConfigError("HSMMConfig.kappa_prior needs kappa > 0 (the sticky HMM: duration='geometric').")
        if self.features not in ("q", "qd", "q+qd"):
            raise ConfigError(f"HSMMConfig.features must be q, qd or q+qd, got {self.features!r}.")
        if self.sampler not in ("gibbs", "nuts"):
            raise ConfigError(f"HSMMConfig.sampler must be gibbs or nuts, got {self.sampler!r}.")
        for n in ("num_chains", "num_samples", "thinning", "min_length"):
            if getattr(self, n) < 1:
                raise ConfigError(f"HSMMConfig.{n} must be >= 1, got {getattr(self, n)}.")
        if self.num_warmup < 0:
            raise ConfigError("HSMMConfig.num_warmup must be >= 0.")
        if self.nb_r_max < 1:
            raise ConfigError(f"HSMMConfig.nb_r_max must be >= 1, got {self.nb_r_max}.")
        if self.init_clusters < 0 or self.init_clusters > self.max_states:
            raise ConfigError(
                f"HSMMConfig.init_clusters must be in 0..max_states={self.max_states}, got {self.init_clusters}."
            )
        if not self.boundary_concentration > 0.0:
            raise ConfigError(f"HSMMConfig.boundary_concentration must be > 0, got {self.boundary_concentration}.")
        if not 0 <= self.init_changepoints <= self.num_chains:
            raise ConfigError(
                f"HSMMConfig.init_changepoints must be in 0..num_chains={self.num_chains}, "
                f"got {self.init_changepoints}."
            )
        if self.chain_method not in ("sequential", "parallel", "vectorized"):
            raise ConfigError(
                f"HSMMConfig.chain_method must be sequential, parallel or vectorized, got {self.chain_method!r}."
            )
        if self.ar_order < 0 or int(self.ar_order) != self.ar_order:
            raise ConfigError(
                f"HSMMConfig.ar_order must be an int >= 0 (0: Gaussian emissions, p: AR(p)), got {self.ar_order!r}."
            )
        if self.ar_structure not in ("full", "paired", "located"):
            raise ConfigError(f"HSMMConfig.ar_structure must be full, paired or located, got {self.ar_structure!r}.")
        if self.ar_structure != "full" and (self.ar_order < 1 or self.emission != "diag"):
            raise ConfigError(
                "HSMMConfig.ar_structure='paired' is a per-joint AR with diagonal noise: set ar_order >= 1 and "
                f"emission='diag' (got ar_order={self.ar_order}, emission={self.emission!r})."
            )
        if self.ar_order >= self.min_length:
            raise ConfigError(
                f"HSMMConfig.ar_order={self.ar_order} needs min_length > ar_order (got {self.min_length}): the first "
                "ar_order frames of a sequence carry no emission term; raise min_length or lower ar_order."
            )

    @property
    def _gaussian_gibbs(self) -> bool:
        return self.ar_order == 0 and self.emission != "segmental" and self.sampler == "gibbs"

    @property
    def uses_boundary_prior(self) -> bool:
        """Whether the fit weighs cuts by the boundary prior (``boundary_prior``, or by default the frame emissions)."""
        return self.emission != "segmental" if self.boundary_prior is None else bool(self.boundary_prior)

    @property
    def uses_offsets(self) -> bool:
        """Whether the fit has demonstration offsets (``demo_offsets``, or by default the Gaussian Gibbs fits)."""
        return self._gaussian_gibbs if self.demo_offsets is None else bool(self.demo_offsets)


@dataclass(frozen=True, slots=True)
class Segment:
    """One segment of the reference segmentation: samples ``[start, stop)`` of sequence ``demo``.

    ``start``/``stop`` index the *slice* sequence the HSMM was fitted on; add
    ``HSMMPosterior.offsets[demo]`` for the index in the full demonstration.
    """

    demo: int
    start: int
    stop: int
    state: int


@dataclass(frozen=True, slots=True, eq=False)
class HSMMPosterior:
    """Posterior draws of the HSMM of one task slice, relabelled to a reference segmentation.

    Layout ``(chain, draw, ...)`` = numpyro ``group_by_chain=True`` = arviz. K = max_states.

    Attributes:
        slice_name: the task slice ("pick", "place", "reset", or free for ``fit_arrays``).
        config: the fit's configuration.
        transition: (C, D, K, K) transition matrices, zero diagonal for HSMM durations, rows sum to 1.
        initial: (C, D, K) initial-state distributions.
        duration_family: "poisson", "negbin" or "geometric".
        duration_params: (C, D, K, P) duration parameters: poisson (rate,) of ``1 + Poisson``,
            negbin (r, p), geometric (p_stay,).
        emission_mean: (C, D, K, F) Gaussian means in standardised feature units.
        emission_cov: (C, D, K, F, F) covariances in standardised feature units.
        state_draws: per sequence, (C, D, T_n) int state labels.
        log_likelihood: (C, D, N) marginal log-likelihood of each sequence per draw.
        log_joint: (C, D) log joint density (for choosing the reference draw).
        reference: the reference segmentation, every segment of every sequence.
        reference_states: per sequence, (T_n,) int labels of the reference segmentation.
        used_states: (K_used,) labels occurring in the reference segmentation.
        feature_mean, feature_scale: (F,) standardisation applied before fitting.
        offsets: (N,) start sample of each fitted sequence in its demonstration.
        dt: sample period, s (durations in samples x dt = seconds).
        diagnostics: free scalar diagnostics (R-hat, time...).
        num_segments: (C, D, N) number of segments of each sequence per draw.
        sampler_state: the Gibbs sampler's last state per chain (arrays with a leading C axis),
            so that ``hsmm.fit_arrays(..., resume=posterior)`` continues the chains; empty for NUTS.
        relabelled: draws were permuted to the reference labels.
        concentration: (C, D, 3) the concentrations ``(alpha, gamma, kappa)`` of every draw (constant
            when the config fixes them); None for fits without them (NUTS, older artifacts).
        demo_offset: (C, D, N, F) demonstration offsets of every draw in standardised feature units
            (``config.demo_offsets``; the state means hold for ``x - offset``); None without them.
    """

    slice_name: str
    config: HSMMConfig
    transition: np.ndarray
    initial: np.ndarray
    duration_family: str
    duration_params: np.ndarray
    emission_mean: np.ndarray
    emission_cov: np.ndarray
    state_draws: tuple[np.ndarray, ...]
    log_likelihood: np.ndarray
    log_joint: np.ndarray
    reference: tuple[Segment, ...]
    reference_states: tuple[np.ndarray, ...]
    used_states: np.ndarray
    feature_mean: np.ndarray
    feature_scale: np.ndarray
    offsets: np.ndarray
    dt: float = 0.02
    diagnostics: Mapping[str, float] = field(default_factory=dict)
    num_segments: np.ndarray | None = None
    sampler_state: Mapping[str, np.ndarray] = field(default_factory=dict)
    relabelled: bool = True
    concentration: np.ndarray | None = None
    demo_offset: np.ndarray | None = None

    def __post_init__(self) -> None:
        tr = frozen_array(self, "transition", self.transition, ndim=4)
        c, d, k, _ = tr.shape
        check(tr.shape == (c, d, k, k), self, f"transition must be (C, D, K, K), got {tr.shape}.")
        check(bool(np.allclose(tr.sum(-1), 1.0, atol=1e-6)), self, "every transition row must sum to 1.")
        frozen_array(self, "initial", self.initial, shape=(c, d, k))
        check(self.duration_family in ("poisson", "negbin", "geometric"), self, "unknown duration_family.")
        frozen_array(self, "duration_params", self.duration_params, shape=(c, d, k, None))
        m = frozen_array(self, "emission_mean", self.emission_mean, shape=(c, d, k, None))
        f = m.shape[-1]
        frozen_array(self, "emission_cov", self.emission_cov, shape=(c, d, k, f, f))
        draws = []
        for s in self.state_draws:
            arr = np.array(s, dtype=np.int16 if k < 32000 else np.int32, copy=True)
            check(arr.ndim == 3 and arr.shape[:2] == (c, d), self, "state_draws must be (C, D, T_n) per sequence.")
            arr.setflags(write=False)
            draws.append(arr)
        object.__setattr__(self, "state_draws", tuple(draws))
        n = len(draws)
        frozen_array(self, "log_likelihood", self.log_likelihood, shape=(c, d, n), finite=False)
        frozen_array(self, "log_joint", self.log_joint, shape=(c, d), finite=False)
        object.__setattr__(
            self, "reference", tuple(Segment(*map(int, s)) if not isinstance(s, Segment) else s for s in self.reference)
        )
        refs = []
        for i, s in enumerate(self.reference_states):
            arr = np.array(s, dtype=np.int64, copy=True)
            check(arr.shape == (draws[i].shape[2],), self, "reference_states must match the sequence lengths.")
            arr.setflags(write=False)
            refs.append(arr)
        object.__setattr__(self, "reference_states", tuple(refs))
        frozen_array(self, "used_states", self.used_states, ndim=1, dtype=np.int64)
        frozen_array(self, "feature_mean", self.feature_mean, shape=(f,))
        frozen_array(self, "feature_scale", self.feature_scale, shape=(f,))
        frozen_array(self, "offsets", self.offsets, shape=(n,), dtype=np.int64)
        frozen_mapping(self, "diagnostics", self.diagnostics)
        if self.num_segments is not None:
            frozen_array(self, "num_segments", self.num_segments, shape=(c, d, n), dtype=np.int64)
        frozen_mapping(self, "sampler_state", self.sampler_state)
        if self.concentration is not None:
            frozen_array(self, "concentration", self.concentration, shape=(c, d, 3))
        if self.demo_offset is not None:
            frozen_array(self, "demo_offset", self.demo_offset, shape=(c, d, n, f))

    @property
    def num_states(self) -> int:
        """Weak-limit truncation K."""
        return int(self.transition.shape[-1])

    @property
    def num_sequences(self) -> int:
        """Number of fitted sequences N."""
        return len(self.state_draws)

    def flat(self, name: str) -> np.ndarray:
        """Field ``name`` with chain and draw merged: (C*D, ...)."""
        arr = getattr(self, name)
        return arr.reshape((-1, *arr.shape[2:]))

    def occupied(self) -> np.ndarray:
        """(C, D, K) bool: the state labels at least one frame in that draw (after relabelling).

        A state that is empty in a draw has its transition row, durations and emissions drawn
        from the prior in that draw: they are not posterior information about the state and
        must not be read as such (the sample space, the timing and the arviz summaries skip them).
        """
        return self.state_frames() > 0

    def state_frames(self) -> np.ndarray:
        """(C, D, K) frames labelled by each state in each draw (all sequences)."""
        c, d, k = self.initial.shape
        counts = np.zeros(c * d * k, np.int64)
        rows = np.arange(c * d)[:, None] * k
        for s in self.state_draws:
            lab = np.asarray(s, np.int64).reshape(c * d, -1)
            ok = lab >= 0
            counts += np.bincount((rows + np.where(ok, lab, 0))[ok], minlength=c * d * k)
        return counts.reshape(c, d, k)

    def duration_mean(self) -> np.ndarray:
        """(C, D, K) mean segment duration in samples (untruncated; multiply by ``dt`` for seconds)."""
        p = self.duration_params
        if self.duration_family == "poisson":
            return 1.0 + p[..., 0]
        if self.duration_family == "negbin":
            return 1.0 + p[..., 0] * p[..., 1] / (1.0 - p[..., 1])
        return 1.0 / (1.0 - p[..., 0])

    def sample_duration(self, params: np.ndarray, rng: np.random.Generator) -> int:
        """One segment duration in samples (>= 1, untruncated) given one state's duration parameters.

        The numpy twin of the model's duration families (:mod:`bayeskino.hsmm.durations`):
        Poisson ``d - 1 ~ Poisson(lam)``; negative binomial ``d - 1 ~ NegBin(r, p)`` with pmf
        proportional to ``p^k (1 - p)^r`` and mean ``r p / (1 - p)`` (numpy's success probability is
        ``1 - p``); geometric ``P(d) = (1 - s) s^(d - 1)`` with self-transition ``s``.

        Args:
            params: (P,) one state's ``duration_params`` (one draw), as in :attr:`duration_params`.
            rng: numpy generator.
        """
        th = np.asarray(params, float)
        if self.duration_family == "poisson":
            return int(1 + rng.poisson(th[0]))
        if self.duration_family == "negbin":
            return int(1 + rng.negative_binomial(th[0], 1.0 - th[1]))
        return int(rng.geometric(1.0 - th[0]))

    def complete_segments(self) -> tuple[Segment, ...]:
        """Reference segments whose whole duration is observed.

        With ``config.censored`` (the default) the segment that ends each sequence is cut off by
        the end of the recording and is left out; otherwise every reference segment.
        """
        if not self.config.censored:
            return self.reference
        return tuple(g for g in self.reference if g.stop < self.reference_states[g.demo].size)

    def start_states(self) -> np.ndarray:
        """(S,) states that begin some sequence in the reference segmentation (valid start set π)."""
        return np.unique([int(r[0]) for r in self.reference_states])

    def finishing_states(self) -> np.ndarray:
        """(F,) states that end some sequence in the reference segmentation (valid finishing states)."""
        return np.unique([int(r[-1]) for r in self.reference_states])
