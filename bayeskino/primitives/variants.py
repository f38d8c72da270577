"""Endpoint distributions, generated variants, their eq. (1) loss and the score rules.

Paper II.C–D: per primitive type the observed endpoints get a normal distribution
N(μ_i, Σ_i); ``n_e`` endpoints are sampled from it, and each variant is the CNMP mean
conditioned on the start (0) and that endpoint. Its loss is eq. (1),

    L_{k,j} = −log P(y(t)_q | μ_q, σ_q) = Σ_t Σ_dof [ ½ ((y − μ)/σ)² + log σ + ½ log 2π ],

and its score is a normalised, monotone function of L over the variants j of type k.

**What eq. (1) measures at the mean.** The variant's trajectory *is* the mean, y = μ, so the
data term vanishes and L = Σ_t Σ_dof (log σ_q + ½ log 2π): the model's own predicted
log-uncertainty along the generated motion, i.e. how familiar the endpoint looks to the
network (low σ near the demonstrated endpoints, high σ far from them). It is not a measure of
fit to any data, and it is not bounded below (L → −∞ as σ → 0; with σ < 1/√(2π) ≈ 0.4 rad
every term is negative, which is the common case). We evaluate it with the *calibrated*
σ in radians over the whole common phase grid; at t = 0 and t = 1 σ is the floor, the same
for every variant of a type, so only the interior discriminates. :func:`gaussian_nll` scores
any other y (a held-out demonstration, a sample) with the same formula.

Score rules (the normalisation runs over the variants of a type, so each type's scores sum to
1 and P(k, j | i) = Ŝ_{k,j} T(i, k) is a PMF — the paper's eq. (2) writes the sum over i):

- ``"softmax"`` (default): Ŝ_j = softmax(−L_j/τ). The default τ is the standard deviation of
  the type's losses (the *spread rule*), so Ŝ_j ∝ exp(−z_j) with z_j the variant's loss in
  standard deviations above the type's best: scale-free (the same spread of scores whatever the
  number P·J of scored values or the units of σ), the best variant of a type about e^(range/sd) ≈
  e^4 times as likely as the worst. The earlier default τ = P·J (Ŝ_j ∝ exp(−mean per-point
  NLL)) left the scores of the built-in demonstrations within ±19 % of uniform (losses spread by
  10-130 nats against τ ≈ 1,400), so the paper's score hardly steered the planner; pass
  ``temperature=P·J`` for it. A type whose losses are all equal gets uniform scores. Well
  defined for any real L.
- ``"inverse"``: the paper's S_j = 1/L_j, normalised; raises :class:`ScoreError` when any
  L ≤ 0 (continuous densities make that usual).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, final

import numpy as np

from bayeskino.containers.primitives import Variant
from bayeskino.errors import ConfigError, InsufficientDataError, ScoreError, ValidationError
from bayeskino.primitives.smoothing import smooth_paths

__all__ = [
    "AbstractScore",
    "InverseScore",
    "SoftmaxScore",
    "endpoint_distribution",
    "gaussian_nll",
    "make_variants",
    "sample_endpoints",
    "score_rule",
    "variant_loss",
]


def endpoint_distribution(endpoints: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """N(μ_i, Σ_i) of one type's observed endpoints, the covariance shrunk towards its diagonal.

    The shrinkage intensity λ is Schäfer & Strimmer's (2005, target "D": diagonal, unequal
    variances) estimate for the correlations; with fewer than 4 endpoints it is 1 (diagonal).
    With many endpoints λ → 0 and Σ_i is the full sample covariance.

    Args:
        endpoints: (n, J) observed endpoints Δθ_end, rad; n >= 2.

    Returns:
        mean (J,), covariance (J, J) (rad²), and λ in [0, 1].

    Raises:
        InsufficientDataError: fewer than 2 endpoints.
        ValidationError: NaN, wrong rank.
    """
    x = np.asarray(endpoints, float)
    if x.ndim != 2:
        raise ValidationError(f"endpoint_distribution: endpoints must be (n, J), got {x.shape}.")
    if not np.all(np.isfinite(x)):
        raise ValidationError("endpoint_distribution: endpoints contain NaN or inf.")
    n, j = x.shape
    if n < 2:
        raise InsufficientDataError(f"endpoint_distribution: needs at least 2 endpoints, got {n}.")
    mean = x.mean(0)
    var = x.var(0, ddof=1)
    sd = np.sqrt(var)
    safe = sd > 1e-12
    xs = np.where(safe, (x - mean) / np.where(safe, sd, 1.0), 0.0)
    w = xs[:, :, None] * xs[:, None, :]  # (n, J, J)
    r = n / (n - 1.0) * w.mean(0)
    var_r = n / (n - 1.0) ** 3 * ((w - w.mean(0)) ** 2).sum(0)
    off = ~np.eye(j, dtype=bool)
    denom = float((r[off] ** 2).sum())
    lam = 1.0 if n < 4 or denom <= 0 else float(np.clip(var_r[off].sum() / denom, 0.0, 1.0))
    corr = np.where(off, (1.0 - lam) * r, 1.0)
    var = np.maximum(var, 1e-10)  # a joint that ends at the same angle every time: keep Σ PD
    cov = corr * np.sqrt(var)[:, None] * np.sqrt(var)[None, :]
    return mean, 0.5 * (cov + cov.T), lam


def sample_endpoints(mean: np.ndarray, cov: np.ndarray, num: int, *, seed: int | np.random.Generator) -> np.ndarray:
    """Draw ``num`` endpoints E(k, ·) from N(mean, cov).

    Args:
        mean: (J,) rad.
        cov: (J, J) rad².
        num: n_e >= 1.
        seed: seed or numpy generator.

    Returns:
        (num, J) endpoints, rad.

    Raises:
        ConfigError: num < 1.
    """
    if int(num) < 1:
        raise ConfigError(f"the number of variants n_e must be >= 1, got {num}.")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return rng.multivariate_normal(np.asarray(mean, float), np.asarray(cov, float), size=int(num), method="eigh")


def gaussian_nll(y: np.ndarray, mean: np.ndarray, std: np.ndarray) -> float:
    """Eq. (1): −log Π N(y | μ, σ) summed over all phase points and joints.

    Args:
        y, mean, std: (P, J) arrays (rad); std > 0.

    Returns:
        The negative log-likelihood (nats).
    """
    y, mean, std = (np.asarray(a, float) for a in (y, mean, std))
    if np.any(std <= 0):
        raise ValidationError("gaussian_nll: std must be > 0 everywhere.")
    z = (y - mean) / std
    return float(np.sum(0.5 * z**2 + np.log(std) + 0.5 * math.log(2 * math.pi)))


def variant_loss(std: np.ndarray) -> float:
    """Eq. (1) evaluated at the mean (y = μ): Σ (log σ + ½ log 2π), the predicted log-uncertainty.

    Args:
        std: (P, J) predictive σ of the variant, rad.

    Returns:
        L_{k,j}.
    """
    std = np.asarray(std, float)
    return gaussian_nll(np.zeros_like(std), np.zeros_like(std), std)


class AbstractScore(abc.ABC):
    """A rule turning the losses of one type's variants into normalised scores (sum 1).

    Subclasses are final; add a new rule by subclassing this and registering its ``name``.
    """

    name: ClassVar[str]

    @abc.abstractmethod
    def raw(self, losses: np.ndarray) -> np.ndarray:
        """Unnormalised, non-negative scores S_j of the variants (higher = better)."""

    def __call__(self, losses: np.ndarray | Sequence[float]) -> np.ndarray:
        """Normalised scores Ŝ_j = S_j / Σ_j S_j of one type's variants.

        Args:
            losses: (n_e,) losses L_{k,j}, finite.

        Returns:
            (n_e,) scores summing to 1.

        Raises:
            ScoreError: empty or non-finite losses, or losses this rule cannot score.
        """
        losses = np.asarray(losses, float).reshape(-1)
        if losses.size == 0:
            raise ScoreError(f"{self.name} score: no losses given (a type needs n_e >= 1 variants).")
        if not np.all(np.isfinite(losses)):
            raise ScoreError(f"{self.name} score: losses must be finite, got {losses}.")
        s = self.raw(losses)
        total = s.sum()
        if not (np.isfinite(total) and total > 0):
            raise ScoreError(f"{self.name} score: the scores do not normalise (sum {total}).")
        return s / total


@final
@dataclass(frozen=True)
class SoftmaxScore(AbstractScore):
    """Ŝ_j = softmax(−L_j / τ) over the variants of a type.

    Attributes:
        temperature: τ > 0; None (default): the spread rule, τ = the standard deviation of the
            losses scored together (see the module docstring).
    """

    temperature: float | None = None
    name: ClassVar[str] = "softmax"

    def __post_init__(self) -> None:
        if self.temperature is not None and not self.temperature > 0:
            raise ConfigError(f"SoftmaxScore.temperature must be > 0, got {self.temperature}.")

    def raw(self, losses: np.ndarray) -> np.ndarray:
        """exp(−(L − min L)/τ) (shifted for numerical stability)."""
        tau = float(losses.std()) if self.temperature is None else float(self.temperature)
        if not tau > 0:  # equal losses (or one variant): nothing to prefer
            return np.ones_like(losses)
        return np.exp(-(losses - losses.min()) / tau)


@final
@dataclass(frozen=True)
class InverseScore(AbstractScore):
    """The paper's S_j = 1 / L_j; refuses L <= 0."""

    name: ClassVar[str] = "inverse"

    def raw(self, losses: np.ndarray) -> np.ndarray:
        """1 / L; raises :class:`ScoreError` on L <= 0."""
        if np.any(losses <= 0):
            bad = float(losses[losses <= 0][0])
            raise ScoreError(
                f"inverse score S = 1/L needs L > 0, but a variant has L = {bad:.4g} <= 0 (a Gaussian NLL of a "
                "continuous density is negative once σ < 1/sqrt(2π)); use score='softmax' instead."
            )
        return 1.0 / losses


_RULES: dict[str, type[AbstractScore]] = {"softmax": SoftmaxScore, "inverse": InverseScore}


def score_rule(rule: str | AbstractScore, *, temperature: float | None = None) -> AbstractScore:
    """Look up a score rule by name (``"softmax"``, ``"inverse"``) or pass an instance through.

    Args:
        rule: a name or an :class:`AbstractScore`.
        temperature: τ of the softmax rule (ignored by the others).

    Raises:
        ConfigError: unknown name.
    """
    if isinstance(rule, AbstractScore):
        return rule
    if rule not in _RULES:
        raise ConfigError(f"unknown score rule {rule!r}; choose one of {sorted(_RULES)}.")
    return SoftmaxScore(temperature) if rule == "softmax" else _RULES[rule]()


def make_variants(
    state: int,
    means: np.ndarray,
    stds: np.ndarray,
    endpoints: np.ndarray,
    rule: AbstractScore,
    *,
    smooth: int = 0,
) -> tuple[Variant, ...]:
    """Variants of one type from their conditioned predictions, with loss and normalised score.

    Args:
        state: the primitive type.
        means: (n_e, P, J) CNMP means conditioned on each endpoint, rad.
        stds: (n_e, P, J) their (calibrated) σ, rad.
        endpoints: (n_e, J) the sampled endpoints, rad.
        rule: the score rule (a softmax rule without a temperature: the spread rule).
        smooth: Savitzky-Golay window (samples) applied to the means (:func:`smooth_paths`);
            0 keeps them as predicted.

    Returns:
        n_e variants in index order; their scores sum to 1; each stores its σ (``Variant.std``).
    """
    if smooth:
        means = smooth_paths(means, smooth)
    losses = np.array([variant_loss(s) for s in stds])
    scores = rule(losses)
    return tuple(
        Variant(
            state=int(state),
            index=j,
            dq=means[j],
            endpoint=endpoints[j],
            loss=float(losses[j]),
            score=float(scores[j]),
            std=stds[j],
        )
        for j in range(len(endpoints))
    )
