"""The chance constraint on a primitive's collision probability (``PlannerConfig.chance_epsilon``).

**Deviation model.** The executed primitive is

    q(s) = q_par + dq(s) + σ(s) ⊙ z,    z ~ N(0, I_J), one z for the whole primitive,

with dq the planned Δθ and σ (P, J) the CNMP's calibrated predictive standard deviation of the
variant (``Variant.std``; the library's ``variance_scale`` is in it): the deviation is fully
correlated in phase (the primitive is off by the same number of standard deviations all along),
and the z of different primitives are independent. A primitive deformed by the planner (goal
completion, perturbation, repair) keeps the σ of the variant it was made from.

**Chance constraint.** A primitive that passes the plain check is accepted when
P(collision) ≤ ε, collision meaning an obstacle clearance below zero (``ClearanceFn``: obstacles
and table beyond the margin; self-collision and joint limits stay the plain check's business)
at one of the check points of :func:`~bayeskino.planning.motions.checkpoints`. The decision:

1. *Certificate* (no sampling). With r_ε² the χ²_J quantile at 1 − ε, the ball ‖z‖ ≤ r_ε holds
   1 − ε of the mass. A joint change δ moves every point of the arm by at most Σ_j R_j |δ_j|
   (R_j the lever arm of joint j: the farthest any capsule point beyond it can be from its axis,
   ``clearance.lever_arms``), so the clearance changes by at most ‖R ⊙ σ(s)‖ ‖z‖. When every
   check point has c(q(s)) ≥ r_ε ‖R ⊙ σ(s)‖, no z in the ball collides and P(collision) ≤ ε —
   exactly, not to first order (a capped clearance is a lower bound, which keeps it valid).
2. *Monte Carlo* otherwise: n = max(``chance_samples``, ⌈ln(1/α)/ε⌉) draws of z, the clearance
   of every check point of each drawn path; with k of them colliding the primitive is accepted
   when the one-sided binomial test rejects P ≥ ε at level α = 1 − ``chance_confidence``,
   i.e. Binom(k; n, ε) ≤ α (the Clopper–Pearson upper bound of P is ≤ ε). The n above is the
   smallest with which k = 0 can pass. Two shortcuts leave the decision unchanged: a drawn path
   is evaluated only at the check points its ‖z‖ could bring into contact (the same Lipschitz
   bound), and the draws stop once the collisions exceed the threshold.

ε = 1 turns it off (the planner then builds no :class:`ChanceConstraint`: the plain check's
decisions exactly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bayeskino.containers import PrimitiveLibrary, SampleSpace
from bayeskino.errors import ConfigError
from bayeskino.interfaces import ClearanceFn

__all__ = [
    "ChanceConstraint",
    "Chance",
    "binomial_threshold",
    "checkpoints_with",
    "chi2_quantile",
    "std_table",
]


#: Draws per batch of the sequential Monte Carlo test.
_BATCH = 16


def _chi2_cdf(x: float, dof: int) -> float:
    """P(χ²_dof ≤ x): the regularised lower incomplete gamma P(dof/2, x/2) by its series."""
    if x <= 0:
        return 0.0
    a, y = 0.5 * dof, 0.5 * x
    term = total = 1.0 / a
    n = 0
    while abs(term) > 1e-17 * abs(total) and n < 10_000:
        n += 1
        term *= y / (a + n)
        total += term
    return min(1.0, math.exp(a * math.log(y) - y - math.lgamma(a)) * total)


def chi2_quantile(p: float, dof: int) -> float:
    """The χ² quantile: x with P(χ²_dof ≤ x) = p (bisection to 1e-12 relative).

    Args:
        p: probability in [0, 1).
        dof: degrees of freedom >= 1.

    Returns:
        x >= 0 (0 for p = 0).
    """
    if not 0.0 <= p < 1.0 or dof < 1:
        raise ConfigError(f"chi2_quantile needs 0 <= p < 1 and dof >= 1, got p={p}, dof={dof}.")
    if p == 0.0:
        return 0.0
    lo, hi = 0.0, max(1.0, 2.0 * dof)
    while _chi2_cdf(hi, dof) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _chi2_cdf(mid, dof) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


def binomial_threshold(n: int, epsilon: float, alpha: float) -> int:
    """The largest k with P(K ≤ k) ≤ α for K ~ Binom(n, ε) (-1 when even k = 0 is too likely).

    ``k ≤ threshold`` is the one-sided binomial test rejecting P ≥ ε at level α, the same as the
    Clopper–Pearson upper confidence bound (level 1 − α) of P from k of n being ≤ ε.
    """
    log_e, log_f = math.log(epsilon), math.log1p(-epsilon)
    cdf, k = 0.0, -1
    for i in range(n + 1):
        cdf += math.exp(math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) + i * log_e + (n - i) * log_f)
        if cdf > alpha:
            break
        k = i
    return k


def checkpoints_with(path: np.ndarray, aux: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~bayeskino.planning.motions.checkpoints` of ``path``, and ``aux`` interpolated the same way.

    Args:
        path: (P, J) joint waypoints, rad.
        aux: (P, K) a quantity along the same rows (σ, rad).
        step: check resolution, rad.

    Returns:
        ``(q (T, J), a (T, K))``: ``q`` equal to ``checkpoints(path, step)``, ``a`` linearly
        interpolated between the same rows with the same weights.
    """
    path = np.asarray(path, float)
    aux = np.asarray(aux, float)
    if path.shape[0] < 3:
        keep = np.ones(path.shape[0], bool)
    else:
        c = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(path, axis=0)).max(axis=1))])
        b = np.floor(c / (0.25 * step))
        keep = np.empty(c.size, bool)
        keep[0] = keep[-1] = True
        keep[1:-1] = b[1:-1] != b[:-2]
    p, a = path[keep], aux[keep]
    if p.shape[0] < 2:
        return p, a
    d = np.abs(np.diff(p, axis=0)).max(axis=1)
    n = np.maximum(1, np.ceil(d / (0.5 * step) - 1e-12).astype(np.int64))
    seg = np.repeat(np.arange(n.size), n)
    frac = (np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    q = np.concatenate([p[seg] + frac[:, None] * (p[seg + 1] - p[seg]), p[-1:]], axis=0)
    s = np.concatenate([a[seg] + frac[:, None] * (a[seg + 1] - a[seg]), a[-1:]], axis=0)
    return q, s


def std_table(space: SampleSpace, library: PrimitiveLibrary) -> np.ndarray:
    """(V, P, J) ``Variant.std`` of every column of the sample space, in column order, rad.

    Raises:
        ConfigError: a variant has no σ (a library saved before it was stored).
    """
    lookup = {(v.state, v.index): v for v in library.variants}
    rows = []
    for c in range(space.variant_state.size):
        v = lookup[(int(space.states[space.variant_state[c]]), int(space.variant_index[c]))]
        if v.std is None:
            raise ConfigError(
                f"PlannerConfig.chance_epsilon < 1 needs each variant's σ, but variant ({v.state}, {v.index}) of the "
                f"{library.slice_name!r} library has none; fill it in with bayeskino.primitives.with_variant_std."
            )
        rows.append(v.std)
    return np.stack(rows)


@dataclass(frozen=True)
class Chance:
    """The outcome of one chance check.

    Attributes:
        accepted: the primitive meets P(collision) ≤ ε.
        certified: decided by the certificate (no sampling).
        samples: z drawn (0 when certified).
        collisions: drawn paths that collided.
        evaluations: configurations passed to the clearance.
    """

    accepted: bool
    certified: bool
    samples: int
    collisions: int
    evaluations: int


@dataclass
class ChanceConstraint:
    """P(collision) ≤ ε for a primitive under the deviation model of the module docstring.

    Attributes:
        std: (V, P, J) σ of every column (:func:`std_table`), rad.
        epsilon: ε in (0, 1).
        clearance: ``(B, J) -> (B,)`` signed obstacle clearance, m.
        step: check resolution, rad (the planner's ``waypoint_step``).
        samples: least number of Monte Carlo draws.
        confidence: 1 − α of the Monte Carlo decision.
        rng: the generator of the draws (the planner's seed; not the tree's stream).
        lever_arms: (J,) R_j, m, or None (no certificate: always sample).
    """

    std: np.ndarray
    epsilon: float
    clearance: ClearanceFn
    step: float
    samples: int
    confidence: float
    rng: np.random.Generator
    lever_arms: np.ndarray | None = None
    radius: float = field(init=False)
    num_samples: int = field(init=False)
    threshold: int = field(init=False)
    stats: dict[str, int] = field(init=False)

    def __post_init__(self) -> None:
        if not 0.0 < self.epsilon < 1.0:
            raise ConfigError(f"ChanceConstraint.epsilon must be in (0, 1), got {self.epsilon}.")
        alpha = 1.0 - self.confidence
        self.radius = math.sqrt(chi2_quantile(1.0 - self.epsilon, int(self.std.shape[-1])))
        self.num_samples = max(int(self.samples), math.ceil(math.log(1.0 / alpha) / self.epsilon))
        self.threshold = binomial_threshold(self.num_samples, self.epsilon, alpha)
        self.stats = {"checked": 0, "certified": 0, "sampled": 0, "rejected": 0, "evaluations": 0}

    def check(self, q_par: np.ndarray, col: int, traj: np.ndarray) -> Chance:
        """The chance check of the primitive ``q_par + traj`` ((J,), (P, J) rad) of column ``col``."""
        q, sd = checkpoints_with(q_par + traj, self.std[col], self.step)
        c = np.asarray(self.clearance(q), float)
        evals = q.shape[0]
        # ‖R ⊙ σ(s)‖: how far the clearance can fall per unit ‖z‖ (inf without lever arms: no pruning)
        slope = np.full(q.shape[0], np.inf) if self.lever_arms is None else np.linalg.norm(sd * self.lever_arms, axis=1)
        if self.lever_arms is not None and np.all(c >= self.radius * slope):
            out = Chance(True, True, 0, 0, evals)
        else:
            # sequential draws in batches; a drawn path is only evaluated at the check points its
            # ‖z‖ could bring into contact (c(s) < ‖R ⊙ σ(s)‖ ‖z‖), and sampling stops as soon as the
            # collisions exceed the threshold: both leave the decision unchanged
            k = drawn_n = 0
            while drawn_n < self.num_samples and k <= self.threshold:
                b = min(_BATCH, self.num_samples - drawn_n)
                z = self.rng.standard_normal((b, q.shape[1]))
                near = c[None, :] < slope[None, :] * np.linalg.norm(z, axis=1)[:, None]  # (b, T)
                ni, ti = np.nonzero(near)
                if ni.size:
                    cd = np.asarray(self.clearance(q[ti] + sd[ti] * z[ni]), float)
                    k += int(np.unique(ni[cd < 0]).size)
                    evals += ni.size
                drawn_n += b
            out = Chance(k <= self.threshold, False, drawn_n, k, evals)
        st = self.stats
        st["checked"] += 1
        st["certified"] += int(out.certified)
        st["sampled"] += int(not out.certified)
        st["rejected"] += int(not out.accepted)
        st["evaluations"] += out.evaluations
        return out

    def __call__(self, q_par: np.ndarray, col: int, traj: np.ndarray) -> bool:
        """Whether the primitive ``q_par + traj`` of column ``col`` meets the constraint."""
        return self.check(q_par, col, traj).accepted
