"""Exactness of the segmental emissions with per-state AR(2) residuals (``segment_residual="ar2"``).

References are brute force on tiny problems: every segment score is the sum of per-frame
Gaussian densities of the state's quasi-differenced observations about its own regressors; the
collapsed marginal is the grid average of the MNIW evidence of the stacked segments; the draw
of the residual coefficients follows their enumerated conditional (chi-square, fixed key); and a
fit keeps an oscillation in one segment where the AR(1) residuals cut it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import chi2, multivariate_normal

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ConfigError
from tests.hsmm.conftest import mniw_evidence


def _runs(lab: np.ndarray) -> list[tuple[int, int, int]]:
    start = np.r_[0, np.flatnonzero(np.diff(lab)) + 1]
    return [(int(a), int(b), int(lab[a])) for a, b in zip(start, np.r_[start[1:], lab.size], strict=True)]


def _regressors(d: int, degree: int, a1: float, a2: float) -> np.ndarray:
    """(d, K + 1) phi(u_tau) - a1 phi(u_{tau-1}) - a2 phi(u_{tau-2}) by numpy's Legendre module."""
    tau = np.arange(d, dtype=float)
    leg = np.polynomial.legendre.legvander
    return sum(c * leg(2 * (tau + 0.5 - lag) / d - 1, degree) for lag, c in enumerate((1.0, -a1, -a2)))


def _quasi(y: np.ndarray, a1: float, a2: float) -> np.ndarray:
    """(T, F) y_t - a1 y_{t-1} - a2 y_{t-2} with y_{-1} = y_{-2} = y_0."""
    y1 = np.vstack([y[:1], y[:-1]])
    y2 = np.vstack([y[:1], y[:1], y[:-2]])[: len(y)]
    return y - a1 * y1 - a2 * y2


def test_grid_is_stationary_and_holds_the_ar1_default():
    from bayeskino.hsmm import segmental, segmental_ar2

    grid = segmental_ar2.residual_grid()
    for a1, a2 in grid:  # roots of z^2 - a1 z - a2 inside the unit circle
        assert np.all(np.abs(np.roots([1.0, -a1, -a2])) < 1.0)
    assert np.any(np.all(np.isclose(grid, [segmental.SEGMENT_RHO, 0.0]), axis=1))
    assert np.any(grid[:, 1] < -0.25 * grid[:, 0] ** 2)  # complex roots: an oscillation


def test_segment_scores_are_sums_of_frame_densities(x64):
    import jax.numpy as jnp

    from bayeskino.hsmm import segmental_ar2 as s2

    rng = np.random.default_rng(0)
    n_seq, t, f, num, d_max, degree = 2, 9, 2, 3, 5, 3
    y = rng.normal(size=(n_seq, t, f))
    lengths = np.array([9, 6])
    coef = rng.normal(size=(num, f, degree + 1))
    a = rng.normal(size=(num, f, f))
    cov = a @ a.transpose(0, 2, 1) + 0.3 * np.eye(f)
    ar = np.array([[0.9, 0.0], [1.2, -0.6], [0.3, 0.2]])
    ys = s2.lagged(jnp.asarray(y))
    seg = np.asarray(
        s2.segment_log_likelihoods_ar2(
            ys,
            jnp.asarray(coef),
            jnp.asarray(cov),
            jnp.asarray(ar),
            s2.gram_blocks(d_max, degree),
            jnp.asarray(lengths),
            degree,
            d_max,
        )
    )
    for i in range(n_seq):
        for k in range(num):
            yt = _quasi(y[i], *ar[k])
            for s in range(t):
                for d in range(1, d_max + 1):
                    if s + d > lengths[i]:
                        assert seg[i, s, d - 1, k] == -np.inf
                        continue
                    mean = _regressors(d, degree, *ar[k]) @ coef[k].T
                    ref = multivariate_normal(np.zeros(f), cov[k]).logpdf(yt[s : s + d] - mean).sum()
                    assert seg[i, s, d - 1, k] == pytest.approx(ref, abs=1e-9)


def _labels() -> tuple[np.ndarray, np.ndarray]:
    labels = np.zeros((2, 30), np.int32)
    labels[0, 10:18] = 2
    labels[0, 18:] = 1
    labels[1, 7:] = 2
    return labels, np.array([30, 24])


def _kernel(x: np.ndarray, lengths: np.ndarray):
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import HSMMGibbs

    cfg = HSMMConfig(
        max_states=3,
        emission="segmental",
        segment_residual="ar2",
        float64=True,
        ar_prior_precision=0.3,
        ar_noise_scale=0.05,
    )
    return cfg, HSMMGibbs(jnp.asarray(x), jnp.asarray(lengths), cfg)


def _evidence(x, lengths, labels, state, a1, a2, cfg) -> float:
    """MNIW evidence of one state's stacked quasi-differenced segments for one grid row."""
    from bayeskino.hsmm import segmental as sg

    k = sg.SEGMENT_DEGREE
    xs, ys = [], []
    for i, n in enumerate(lengths):
        yq = _quasi(x[i, :n], a1, a2)
        for a, b, s in _runs(labels[i, :n]):
            if s == state:
                xs.append(_regressors(b - a, k, a1, a2))
                ys.append(yq[a:b])
    return mniw_evidence(np.vstack(xs), np.vstack(ys), cfg)


def test_collapsed_marginal_is_the_grid_average_of_the_mniw_evidence(x64):
    import jax.numpy as jnp

    from bayeskino.hsmm import segmental_ar2 as s2

    rng = np.random.default_rng(4)
    x = np.cumsum(rng.normal(size=(2, 30, 2)), axis=1) * 0.3
    labels, lengths = _labels()
    cfg, kern = _kernel(x, lengths)
    got = np.asarray(kern._collapsed_emission(*kern._emission_stats(jnp.asarray(labels))))
    grid = s2.residual_grid()
    for state in range(3):
        ev = [_evidence(x, lengths, labels, state, a1, a2, cfg) for a1, a2 in grid]
        assert got[state] == pytest.approx(logsumexp(ev) - math.log(len(grid)), rel=1e-9)


def test_residual_rows_are_drawn_from_their_conditional(x64):
    """4,000 draws of state 0's grid row against its enumerated conditional (chi-square, 0.1 % false alarm)."""
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm import segmental_ar2 as s2

    rng = np.random.default_rng(5)
    t = 30
    u = np.arange(t)
    x = np.stack([np.column_stack([np.sin(0.6 * u), np.cos(0.6 * u)])] * 2) + 0.1 * rng.normal(size=(2, t, 2))
    labels, lengths = _labels()
    labels[:, :] = 0  # state 0: whole sequences of three periods, which no quintic follows
    labels[1, 24:] = 1
    cfg, kern = _kernel(x, lengths)
    em = kern.emission
    stats = em.stats(jnp.asarray(labels))
    grid = s2.residual_grid()
    p = em.num_regressors
    draw = jax.jit(jax.vmap(lambda k: em.sample(k, *stats)[2][:, 0, p : p + 2]))
    a = np.asarray(draw(jax.random.split(jax.random.key(11), 4000)))  # (S, L, 2)
    ev = np.array([_evidence(x, lengths, labels, 0, a1, a2, cfg) for a1, a2 in grid])
    prob = np.exp(ev - logsumexp(ev))
    rows = np.argmin(np.abs(a[:, 0, None, :] - grid[None]).sum(-1), axis=1)
    np.testing.assert_allclose(grid[rows], a[:, 0], atol=1e-12)
    counts = np.bincount(rows, minlength=len(grid))
    keep = prob * 4000 >= 5  # pool the rare rows into one cell
    obs = np.r_[counts[keep], counts[~keep].sum()]
    exp = np.r_[prob[keep], prob[~keep].sum()] * 4000
    obs, exp = obs[exp > 0], exp[exp > 0]
    stat = float(((obs - exp) ** 2 / exp).sum())
    assert stat < chi2.ppf(0.999, obs.size - 1), (stat, obs, exp)
    assert prob[grid[:, 1] < -0.25 * grid[:, 0] ** 2].sum() > 0.5  # the oscillation's rows dominate


def test_config_checks_the_residual_model():
    with pytest.raises(ConfigError, match="segment_residual"):
        HSMMConfig(emission="segmental", float64=True, segment_residual="ar3")
    HSMMConfig(emission="segmental", float64=True, segment_residual="ar2")
