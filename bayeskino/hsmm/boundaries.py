"""Boundary prior: segments of a movement tend to begin and end where the motion is slowest.

Kinematic segmentation has long cut demonstrations at minima of the speed (zero-velocity
crossings, Fod, Matarić & Jenkins 2002; the end points of minimum-jerk submovements, Flash &
Hogan 1985). The HSMM uses that knowledge softly. Every frame ``t`` of a sequence gets its
speed's rank ``u_t`` in (0, 1) among the frames of that sequence (``(rank - 1/2) / n``: 0 the
slowest frame, 1 the fastest); the rank at a segment boundary is modelled as drawn from
``Beta(1, b)``, piled near the slow frames, against the uniform ranks of all frames, so a
segment that starts at frame ``s >= 1`` multiplies the joint density by the likelihood ratio

    w_s = Beta(u_s; 1, b) / Uniform(u_s) = b (1 - u_s)^(b - 1).

At the slowest frame that is ``log b`` nats in favour of a cut; at the median speed
``log b - (b - 1) log 2``. ``b = 1`` is no prior at all. Ranks (not speeds) make the term free of
units and of the recording's speed scale, and the same for every data set.

The default ``b = 10`` (``HSMMConfig.boundary_concentration``) is fixed. With
``HSMMConfig.boundary_hyperprior`` (e.g. Gamma(2, 0.2), mean 10) ``b`` is resampled every sweep
from its conjugate Gamma conditional given the cuts (:func:`sample_concentration`); measured, that
is worse on smooth recordings (the cuts of an over-split early sweep lie at ordinary speeds and
pull ``b`` down, which admits more such cuts), so it is an option, not the default.

The speed (:func:`feature_speed`) is the Euclidean norm of the velocity features, each divided by
its standard deviation but **not centred** (:func:`scaled_speeds`: a velocity's zero is where the
motion stops; centred on its mean, a slice that moves mostly one way has its slowest "speed" in
the middle of a deceleration, not at rest), where the features are ``[positions, velocities]``
(``HSMMConfig.features == "q+qd"`` and an even count: the demonstrations' layout and that of
:func:`~bayeskino.hsmm.features.motion_features`), or a speed the caller passes per sequence;
features of another layout (an odd count) get no boundary prior unless the caller passes a speed.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import rankdata

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ValidationError

__all__ = [
    "boundary_log_weights",
    "feature_speed",
    "frame_rank_gaps",
    "log_rank_gaps",
    "sample_concentration",
    "scaled_speeds",
    "speed_ranks",
    "velocity_speed",
    "weights_from_gaps",
]


def velocity_speed(x: np.ndarray) -> np.ndarray:
    """(T,) norm of the second half of (T, 2J) standardised ``[positions, velocities]`` features."""
    x = np.asarray(x, np.float64)
    f = x.shape[1]
    if f % 2:
        raise ValueError(f"velocity_speed needs [positions, velocities] features (an even count), got {f}.")
    return np.linalg.norm(x[:, f // 2 :], axis=1)


def feature_speed(x: np.ndarray, layout: str = "q+qd") -> np.ndarray | None:
    """(T,) speed of one sequence of (T, F) standardised features, or None where the layout has no velocities.

    ``layout == "q+qd"`` with an even F: :func:`velocity_speed`; ``"qd"`` (velocities only): the
    features' norm. Other layouts (positions only, an odd F) give None: their frame differences
    peak at a jump between states instead of dipping at a movement's end, so no speed is
    guessed from them (pass one to the fit instead).
    """
    x = np.asarray(x, np.float64)
    if layout == "q+qd" and x.shape[1] % 2 == 0:
        return velocity_speed(x)
    if layout == "qd":
        return np.linalg.norm(x, axis=1)
    return None


def scaled_speeds(sequences: Sequence[np.ndarray], scale: np.ndarray, layout: str = "q+qd") -> list[np.ndarray] | None:
    """Per sequence, the (T_n,) :func:`feature_speed` of the features divided by ``scale``, uncentred.

    What :func:`~bayeskino.hsmm.fit_arrays` ranks by default: standardisation divides by each
    feature's standard deviation (so every joint's velocity weighs alike) but the speed must keep
    the velocities' own zero; the fit's centred features would put it at the velocities' mean.

    Args:
        sequences: N arrays (T_n, F) of unstandardised features (velocities in their own units).
        scale: (F,) per-feature standard deviations (ones for features given standardised).
        layout: ``HSMMConfig.features``.

    Returns:
        N arrays (T_n,), or None where the layout has no velocities (:func:`feature_speed`).
    """
    sc = np.asarray(scale, np.float64)
    out = [feature_speed(np.asarray(s, np.float64) / sc, layout) for s in sequences]
    if any(v is None for v in out):
        return None
    return out  # type: ignore[return-value]


def speed_ranks(speed: np.ndarray) -> np.ndarray:
    """(T,) mid-ranks ``(rank - 1/2) / T`` in (0, 1) of one sequence's (T,) speeds (ties share their mean rank)."""
    s = np.asarray(speed, np.float64)
    return (rankdata(s, method="average") - 0.5) / s.size


def log_rank_gaps(speeds: Sequence[np.ndarray], t_max: int) -> np.ndarray:
    """(N, T_max) ``log(1 - u_t)`` of every frame's speed rank ``u_t`` (:func:`speed_ranks`; 0 past the end)."""
    out = np.zeros((len(speeds), int(t_max)))
    for i, s in enumerate(speeds):
        u = speed_ranks(s)
        out[i, : u.size] = np.log1p(-u)
    return out


def boundary_log_weights(speeds: Sequence[np.ndarray], t_max: int, concentration: float) -> np.ndarray:
    """(N, T_max) log boundary weights ``log b + (b - 1) log(1 - u_t)`` of every frame (0 past a sequence's end).

    Args:
        speeds: N arrays (T_n,) of speeds (any units; only their ranks within a sequence count).
        t_max: padded length (>= every T_n).
        concentration: ``b > 0`` of the ``Beta(1, b)`` boundary ranks (1: no prior).

    Returns:
        (N, T_max) float64 array; column 0 (a sequence's first segment) is never read.
    """
    b = float(concentration)
    if not b > 0.0:
        raise ValueError(f"boundary concentration must be > 0, got {b}.")
    gaps = log_rank_gaps(speeds, t_max)
    valid = np.zeros_like(gaps, bool)
    for i, s in enumerate(speeds):
        valid[i, : len(s)] = True
    return np.where(valid, np.log(b) + (b - 1.0) * gaps, 0.0)


def weights_from_gaps(gaps: jax.Array, concentration: jax.Array) -> jax.Array:
    """(N, T) log weights ``log b + (b - 1) gaps`` for (N, T) :func:`log_rank_gaps` and a traced ``b``."""
    return jnp.log(concentration) + (concentration - 1.0) * gaps


def sample_concentration(
    key: jax.Array, gaps: jax.Array, starts: jax.Array, cut: jax.Array, hyperprior: tuple[float, float]
) -> jax.Array:
    """Draw ``b`` from its conjugate conditional given the cuts: Gamma(a + m, r - sum of their log(1 - u)).

    ``Beta(1, b)`` ranks at the m cuts have the likelihood ``prod_i b (1 - u_i)^(b - 1)``, which is
    ``b^m exp(b sum_i log(1 - u_i))`` up to a constant, so a Gamma(a, r) hyperprior stays Gamma.

    Args:
        key: PRNG key.
        gaps: (N, T) :func:`log_rank_gaps`.
        starts: (N, S) first frame of every segment slot.
        cut: (N, S) bool, the slot is a segment that starts at a boundary (a valid segment but a
            sequence's first).
        hyperprior: Gamma (shape, rate).

    Returns:
        () the drawn ``b``, in the dtype of ``gaps``.
    """
    at = jnp.take_along_axis(gaps, jnp.clip(starts, 0, gaps.shape[1] - 1), axis=1)
    m = jnp.sum(cut).astype(gaps.dtype)
    total = jnp.sum(jnp.where(cut, at, 0.0))
    shape, rate = hyperprior
    return jax.random.gamma(key, shape + m, dtype=gaps.dtype) / (rate - total)


def frame_rank_gaps(
    x: np.ndarray, lengths: np.ndarray, config: HSMMConfig, speed: Sequence[np.ndarray] | None = None
) -> np.ndarray | None:
    """The boundary prior's (N, T) :func:`log_rank_gaps` of a fit, or None without one.

    None where the config has no boundary prior, or where no ``speed`` is given and the features
    have no velocities to take it from (:func:`feature_speed`).

    Args:
        x: (N, T, F) padded standardised features (what the sampler sees).
        lengths: (N,) valid frames per sequence.
        config: the fit's settings (:attr:`~bayeskino.containers.hsmm.HSMMConfig.uses_boundary_prior`,
            ``features`` for the speed's layout).
        speed: N arrays (T_n,) of speeds to rank instead of :func:`feature_speed` of ``x``.

    Raises:
        ValidationError: ``speed`` of the wrong shapes or not finite.
    """
    if not config.uses_boundary_prior:
        return None
    xs, ls = np.asarray(x), np.asarray(lengths)
    if speed is None:
        speed = [feature_speed(xs[i, : ls[i]], config.features) for i in range(ls.size)]
        if any(v is None for v in speed):
            return None
    elif len(speed) != ls.size or any(np.shape(v) != (n,) for v, n in zip(speed, ls, strict=False)):
        got = [np.shape(v) for v in speed]
        raise ValidationError(f"speed: one (T_n,) array per sequence expected for lengths {ls.tolist()}, got {got}.")
    elif not all(np.all(np.isfinite(v)) for v in speed):
        raise ValidationError("speed contains NaN or inf; clean it or leave speed=None.")
    return log_rank_gaps(speed, xs.shape[1])
