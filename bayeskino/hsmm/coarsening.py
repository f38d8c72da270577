"""The coarsened (power) likelihood of the HSMM and the rule that sets its exponent from the data.

Why: the HSMM's emission models treat the frames of a state as independent given the state,
but a recorded motion at 50-100 Hz is smooth, so neighbouring frames repeat nearly the same
information. Every frame nevertheless adds a full emission log density, so the data term
outweighs the prior on the number of states by about the autocorrelation length and the
sampler buys a better fit with more states: every smooth movement is cut into pieces. The
coarsened posterior of Miller & Dunson (2019, "Robust Bayesian inference via coarsening",
JASA 114(527)) raises the likelihood to a power ζ in (0, 1],

    p_ζ(z, θ | x) ∝ p(z, θ) ∏_t p(x_t | z_t, θ)^ζ,

which for exponential-family emissions is exact conjugate inference with every frame's
sufficient statistics weighted by ζ (the sampler's messages use ζ × log density). With
ζ = n_eff / n, n_eff the number of effectively independent frames, the emission evidence
counts each independent piece of information once.

The rule (:func:`coarsening_exponent`, from the unlabelled features only): cluster all frames
with k-means (k = max(10, L / 2): L / 2 is the largest clustering that starts the sampler's chains,
and at least 10 so that a small L does not leave whole states in the residuals); the residuals of
the frames about their cluster means are what a state's i.i.d. emission model has to explain.
Their integrated autocorrelation time τ (Geyer's initial monotone sequence estimator, per
feature, pooled over the sequences; the median over the features) says how many consecutive
frames carry one independent residual; ζ = min(1, 1 / τ). Data that are independent given their
state (the anchor data drawn from the model itself) get τ ≈ 1-2 and keep nearly the full
likelihood; smooth demonstrations get τ ≈ 10-40.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ValidationError

__all__ = [
    "CoarseningEstimate",
    "coarsening_exponent",
    "integrated_autocorrelation_time",
    "rule_kmeans_labels",
    "resolve_coarsening",
    "rule_clusters",
]


@dataclass(frozen=True, slots=True)
class CoarseningEstimate:
    """The exponent of the coarsened likelihood and what it was computed from.

    Attributes:
        zeta: ζ = min(1, 1 / tau).
        tau: pooled integrated autocorrelation time of the residuals, frames (median over features).
        feature_tau: (F,) per-feature integrated autocorrelation times (NaN for constant features).
        num_clusters: k of the k-means clustering the residuals are taken about.
    """

    zeta: float
    tau: float
    feature_tau: np.ndarray
    num_clusters: int


def integrated_autocorrelation_time(sequences: Sequence[np.ndarray]) -> float:
    """Integrated autocorrelation time of one scalar signal recorded as several sequences.

    ``tau = 1 + 2 sum_k rho_k`` with Geyer's initial monotone sequence estimator (pairs of
    autocorrelations summed while positive and made non-increasing), each sequence's
    autocorrelation from its own mean-removed autocovariance, pooled as
    ``sum_n T_n / sum_n (T_n / tau_n)`` (the frames over the effectively independent frames).

    Args:
        sequences: N arrays (T_n,).

    Returns:
        tau > 0 (about 1 for white noise, larger for smooth signals); NaN when every sequence
        is constant.
    """
    frames, effective = 0.0, 0.0
    for s in sequences:
        x = np.asarray(s, np.float64).ravel()
        t = x.size
        if t < 4:
            continue
        x = x - x.mean()
        var = float(np.dot(x, x)) / t
        if not var > 1e-24:
            continue
        size = 1 << int(2 * t - 1).bit_length()
        f = np.fft.rfft(x, size)
        acov = np.fft.irfft(f * np.conj(f), size)[:t] / t
        rho = acov / acov[0]
        m = (t // 2) * 2
        pairs = rho[0:m:2] + rho[1:m:2]  # Gamma_k = rho_2k + rho_2k+1
        # initial positive sequence, then the monotone bound
        stop = np.flatnonzero(pairs <= 0)
        pairs = pairs[: stop[0]] if stop.size else pairs
        pairs = np.minimum.accumulate(pairs) if pairs.size else pairs
        tau = max(-1.0 + 2.0 * float(pairs.sum()), 1.0 / t)
        frames += t
        effective += t / tau
    return frames / effective if effective > 0 else float("nan")


def rule_kmeans_labels(x: np.ndarray, k: int, *, seed: int, iterations: int = 25) -> np.ndarray:
    """The rule's own k-means++ then Lloyd iterations: (M, F) points -> (M,) labels in 0..k-1 (numpy).

    Kept, instead of :func:`bayeskino.hsmm.moves.kmeans_labels` (``scipy.cluster.vq.kmeans2``),
    because ζ depends on which local optimum one seed's k-means finds and the rule was validated
    (docs/segmenting.md, the default configuration's numbers) with this clustering. Measured with
    the rule's k = 10, seed 0: kmeans2 moves ζ on the anchor data from 0.594 / 0.633 / 0.496
    (seeds 0 / 1 / 2) to 0.592 / 0.564 / 0.523 (-11 % on seed 1) and on the real recordings from
    0.064 / 0.053 to 0.062 / 0.049 (fender wiping / peeling). Neither clustering is better: over
    k-means seeds 0-4 anchor seed 1 gives ζ 0.56-0.63 with either, so swapping the clustering
    would move every fit's ζ without making the rule more right. Subsamples 4000 points for the
    k-means++ seeding.
    """
    rng = np.random.default_rng(seed)
    m = x.shape[0]
    sub = x if m <= 4000 else x[rng.choice(m, 4000, replace=False)]
    centres = sub[rng.integers(sub.shape[0])][None]
    for _ in range(1, k):
        d2 = ((sub[:, None, :] - centres[None]) ** 2).sum(-1).min(1)
        p = d2 / d2.sum() if d2.sum() > 0 else None
        centres = np.vstack([centres, sub[rng.choice(sub.shape[0], p=p)]])
    for _ in range(iterations):
        lab = ((x[:, None, :] - centres[None]) ** 2).sum(-1).argmin(1)
        for j in range(k):
            if np.any(lab == j):
                centres[j] = x[lab == j].mean(0)
    return ((x[:, None, :] - centres[None]) ** 2).sum(-1).argmin(1)


def coarsening_exponent(
    sequences: Sequence[np.ndarray], num_clusters: int, *, seed: int = 0, whiten: bool = False
) -> CoarseningEstimate:
    """ζ of the coarsened likelihood from the residual autocorrelation of k-means clusters.

    Args:
        sequences: N arrays (T_n, F) of standardised features.
        num_clusters: k of the k-means clustering (the fit uses max(10, L / 2)).
        seed: k-means seed (:func:`rule_kmeans_labels`).
        whiten: decorrelate each cluster's residuals by its covariance first (the score of a
            Gaussian mean, Sigma^-1 (x - mu)). Measured as an alternative: it gives tau 4-10 on the
            bartender slices (zeta 0.1-0.25) and 4-10 states with accuracy 0.65-0.86, against 3-5
            states and 0.81-0.94 for the default (docs/segmenting.md).

    Returns:
        :class:`CoarseningEstimate`.

    Raises:
        ValidationError: no sequences, or sequences of different feature counts.
    """
    seqs = [np.asarray(s, np.float64) for s in sequences]
    if not seqs or any(s.ndim != 2 or s.shape[1] != seqs[0].shape[1] for s in seqs):
        raise ValidationError("coarsening_exponent: give one or more (T_n, F) arrays with the same F.")
    flat = np.concatenate(seqs)
    k = int(max(1, min(num_clusters, flat.shape[0])))
    labels = rule_kmeans_labels(flat, k, seed=seed)
    f = flat.shape[1]
    resid = np.zeros_like(flat)
    for j in range(k):
        sel = labels == j
        if not np.any(sel):
            continue
        r = flat[sel] - flat[sel].mean(0)
        if whiten and sel.sum() > f:
            # the score of a Gaussian state's mean is Sigma^-1 (x - mu): decorrelate the residuals
            cov = np.cov(r.T) + 1e-6 * np.eye(f)
            r = np.linalg.solve(np.linalg.cholesky(cov), r.T).T
        resid[sel] = r
    parts = np.split(resid, np.cumsum([s.shape[0] for s in seqs])[:-1])
    feature_tau = np.array([integrated_autocorrelation_time([p[:, f] for p in parts]) for f in range(flat.shape[1])])
    finite = feature_tau[np.isfinite(feature_tau)]
    tau = float(np.median(finite)) if finite.size else 1.0
    return CoarseningEstimate(zeta=float(min(1.0, 1.0 / tau)), tau=tau, feature_tau=feature_tau, num_clusters=k)


def rule_clusters(max_states: int) -> int:
    """The number of clusters of the rule's k-means: ``max(10, L // 2)``.

    Fewer clusters than states leave whole state means in the residuals, which are then constant
    over every segment and read as a long autocorrelation: the planted 3-state test data, i.i.d.
    given the state, gave τ = 14 with k = 2 and τ ≈ 1 with k = 3-10.
    """
    return max(10, max_states // 2)


def resolve_coarsening(
    config: HSMMConfig, sequences: Sequence[np.ndarray]
) -> tuple[HSMMConfig, CoarseningEstimate | None]:
    """The config with ``coarsening="auto"`` replaced by the number the rule gives on ``sequences``.

    Args:
        config: HSMM settings; a numeric ``coarsening`` is returned unchanged.
        sequences: per sequence, (T_n, F) features as the sampler sees them (standardised).

    Returns:
        ``(config, estimate)``: the estimate of :func:`coarsening_exponent` (k-means with
        :data:`rule_clusters` clusters, seed 0), or None where no rule applies: a numeric
        ``coarsening``, or AR / segmental emissions (no rule was validated for them: ζ = 1).
    """
    if config.coarsening != "auto":
        return config, None
    if config.ar_order > 0 or config.emission == "segmental":
        return dataclasses.replace(config, coarsening=1.0), None
    est = coarsening_exponent(sequences, rule_clusters(config.max_states), seed=0)
    return dataclasses.replace(config, coarsening=est.zeta), est
