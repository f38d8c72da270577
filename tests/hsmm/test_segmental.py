"""Exactness of the segmental-regression emissions (``HSMMConfig(emission="segmental")``).

References are brute-force numpy/scipy on tiny problems: segment scores are sums of per-frame
Gaussian densities with each segment's own regressors, the messages are checked against
enumeration of every segmentation (marginal likelihood and the sampled distribution), the
kernel's collapsed marginal against the matrix-normal-inverse-Wishart evidence of the stacked
segments, and a fit recovers planted segments of two curves that differ only in shape.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ConfigError
from tests.hsmm.conftest import mniw_evidence, tiny_model
from tests.hsmm.enumerate import enumerate_all, labels_of


def _runs(lab: np.ndarray) -> list[tuple[int, int, int]]:
    start = np.r_[0, np.flatnonzero(np.diff(lab)) + 1]
    return [(int(a), int(b), int(lab[a])) for a, b in zip(start, np.r_[start[1:], lab.size], strict=True)]


def _regressors(d: int, degree: int, rho: float) -> np.ndarray:
    """(d, K + 1) reference regressors phi(u_tau) - rho phi(u_{tau-1}) by numpy's Legendre module."""
    tau = np.arange(d, dtype=float)
    leg = np.polynomial.legendre.legvander
    return leg(2 * (tau + 0.5) / d - 1, degree) - rho * leg(2 * (tau - 0.5) / d - 1, degree)


def test_regressors_are_legendre_and_follow_label_runs(x64):
    import jax.numpy as jnp

    from bayeskino.hsmm import segmental as sg

    for d in (1, 4, 9):
        got = np.asarray(sg.segment_regressors(jnp.arange(d), jnp.full(d, d), 3, 0.7))
        np.testing.assert_allclose(got, _regressors(d, 3, 0.7), atol=1e-12)
    c = sg.legendre_monomials(4)
    u = np.linspace(0, 1, 7)
    np.testing.assert_allclose(np.vander(u, 5, increasing=True) @ c.T, np.polynomial.legendre.legvander(2 * u - 1, 4))
    labels = np.array([[0, 0, 0, 1, 1, 0, 2, 2, 2, 2], [1, 1, 1, 1, 1, 1, 0, 0, 0, 0]])
    lengths = np.array([10, 6])
    reg = np.asarray(sg.frame_regressors(jnp.asarray(labels), jnp.asarray(lengths), 2, 0.5))
    for i, n in enumerate(lengths):
        for a, b, _ in _runs(labels[i, :n]):
            np.testing.assert_allclose(reg[i, a:b], _regressors(b - a, 2, 0.5), atol=1e-12)
        assert np.all(reg[i, n:] == 0.0)


def test_segment_scores_are_sums_of_frame_densities(x64):
    import jax.numpy as jnp

    from bayeskino.hsmm import segmental as sg

    rng = np.random.default_rng(0)
    n_seq, t, f, num, d_max, degree, rho = 2, 8, 2, 3, 5, 3, 0.8
    y = rng.normal(size=(n_seq, t, f))
    lengths = np.array([8, 6])
    coef = rng.normal(size=(num, f, degree + 1))
    a = rng.normal(size=(num, f, f))
    cov = a @ a.transpose(0, 2, 1) + 0.3 * np.eye(f)
    yt = np.asarray(sg.quasi_differenced(jnp.asarray(y), rho))
    np.testing.assert_allclose(yt[:, 0], (1 - rho) * y[:, 0])
    np.testing.assert_allclose(yt[:, 1:], y[:, 1:] - rho * y[:, :-1])
    seg = np.asarray(
        sg.segment_log_likelihoods(
            jnp.asarray(yt), jnp.asarray(coef), jnp.asarray(cov), jnp.asarray(lengths), degree, rho, d_max
        )
    )
    for i in range(n_seq):
        for s in range(t):
            for d in range(1, d_max + 1):
                for k in range(num):
                    if s + d > lengths[i]:
                        assert seg[i, s, d - 1, k] == -np.inf
                        continue
                    mean = _regressors(d, degree, rho) @ coef[k].T
                    ref = multivariate_normal(np.zeros(f), cov[k]).logpdf(yt[i, s : s + d] - mean).sum()
                    assert seg[i, s, d - 1, k] == pytest.approx(ref, abs=1e-9)


@pytest.mark.parametrize("censored", [True, False])
def test_segment_messages_match_enumeration(x64, censored):
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.segmental import segment_sample

    rng = np.random.default_rng(1 + censored)
    t, num, d_max = 6, 2, 4
    log_pi, log_a, log_dur, log_surv, _ = tiny_model(rng, t, num, d_max, zero_diag=False)
    seg = rng.normal(size=(2, t, d_max, num)) * 2.0
    lengths = np.array([6, 4])
    for i, n in enumerate(lengths):  # segments past the end cannot happen
        for s in range(t):
            seg[i, s, max(n - s, 0) :] = -np.inf

    def sampler(key):
        return segment_sample(
            key, *map(jnp.asarray, (log_pi, log_a, log_dur, log_surv, seg)), jnp.asarray(lengths), censored=censored
        )

    smp, total = sampler(jax.random.key(0))
    draws = np.asarray(jax.jit(jax.vmap(lambda k: sampler(k)[0].states))(jax.random.split(jax.random.key(3), 4000)))
    for i, n in enumerate(lengths):
        # Enumeration with per-frame scores cannot express (s, d) scores: score each segment directly.
        segs, _ = enumerate_all(log_pi, log_a, log_dur, log_surv, np.zeros((n, num)), censored=censored)
        lj = []
        for durs, states in segs:
            lp, s = log_pi[states[0]], 0
            for k, (d, j) in enumerate(zip(durs, states, strict=True)):
                last = k == len(durs) - 1
                lp += seg[i, s, d - 1, j] + (log_surv[j, d - 1] if last and censored else log_dur[j, d - 1])
                lp += 0.0 if last else log_a[j, states[k + 1]]
                s += d
            lj.append(lp)
        lj = np.array(lj)
        assert float(total[i]) == pytest.approx(float(logsumexp(lj)), abs=1e-9)
        prob: Counter = Counter()
        for (durs, states), p in zip(segs, np.exp(lj - logsumexp(lj)), strict=True):
            prob[labels_of(durs, states)] += p
        freq = Counter(tuple(r[:n]) for r in draws[:, i])
        tv = 0.5 * sum(abs(freq.get(k, 0) / draws.shape[0] - p) for k, p in prob.items())
        assert tv < 0.05, tv  # 4000 draws of <= 2^6 labellings: sampling noise TV ~ 0.02
        assert np.all(draws[:, i, n:] == -1)
        assert int(smp.seg_length[i].sum()) == n


def test_collapsed_segmental_marginal_is_the_mniw_evidence_of_the_segments(x64):
    import jax.numpy as jnp

    from bayeskino.hsmm import segmental as sg
    from bayeskino.hsmm.gibbs import HSMMGibbs

    rng = np.random.default_rng(4)
    t, f = 30, 2
    x = np.cumsum(rng.normal(size=(2, t, f)), axis=1) * 0.3
    lengths = np.array([30, 24])
    cfg = HSMMConfig(max_states=3, emission="segmental", float64=True, ar_prior_precision=0.3, ar_noise_scale=0.05)
    kern = HSMMGibbs(jnp.asarray(x), jnp.asarray(lengths), cfg)
    labels = np.zeros((2, t), np.int32)
    labels[0, 10:18] = 2
    labels[0, 18:] = 1
    labels[1, 7:] = 2
    got = np.asarray(kern._collapsed_emission(*kern._emission_stats(jnp.asarray(labels))))
    k, rho = sg.SEGMENT_DEGREE, sg.SEGMENT_RHO
    for state in range(3):
        xs, ys = [], []
        for i, n in enumerate(lengths):
            prev = np.vstack([x[i, :1], x[i, : n - 1]])
            for a, b, s in _runs(labels[i, :n]):
                if s == state:
                    xs.append(_regressors(b - a, k, rho))
                    ys.append(x[i, a:b] - rho * prev[a:b])
        ref = mniw_evidence(np.vstack(xs), np.vstack(ys), cfg)
        assert got[state] == pytest.approx(ref, rel=1e-9)


@pytest.mark.slow
def test_segmental_fit_recovers_curves_that_differ_only_in_shape():
    """Two states with the same range and speed: a rise-and-fall and a fall-and-rise, varied durations."""
    from bayeskino import hsmm

    rng = np.random.default_rng(7)
    seqs, truth = [], []
    for _ in range(4):
        parts, lab = [], []
        for k in (0, 1, 0, 1):
            d = int(rng.integers(18, 30))
            u = (np.arange(d) + 0.5) / d
            bump = np.sin(np.pi * u) * (1 if k == 0 else -1)
            parts.append(np.column_stack([bump, np.cos(np.pi * u) * 0.5]) + 0.05 * rng.normal(size=(d, 2)))
            lab.append(np.full(d, k))
        seqs.append(np.vstack(parts))
        truth.append(np.concatenate(lab))
    cfg = HSMMConfig(
        max_states=4,
        max_duration=40,
        emission="segmental",
        float64=True,
        num_chains=1,
        num_warmup=20,
        num_samples=10,
        duration_rate=0.1,
    )
    post = hsmm.fit_arrays(seqs, cfg, key=0)
    # No fitted state mixes the two shapes (a model blind to shape scores purity ~0.5 here). Keys 0-4
    # measured: purity 0.97-1.0; some keys split a shape into two states (4 states, accuracy 0.83),
    # so the accuracy bound only rules out a lost shape
    ref = list(post.reference_states)
    assert hsmm.segmentation_scores(ref, truth).purity >= 0.95
    assert hsmm.frame_accuracy(ref, truth) >= 0.8


def test_segmental_config_needs_float64_and_no_ar():
    with pytest.raises(ConfigError, match="float64"):
        HSMMConfig(emission="segmental")
    with pytest.raises(ConfigError, match="ar_order"):
        HSMMConfig(emission="segmental", float64=True, ar_order=1)
    with pytest.raises(ConfigError, match="sampler"):
        HSMMConfig(emission="segmental", float64=True, sampler="nuts")
    HSMMConfig(emission="segmental", float64=True)
