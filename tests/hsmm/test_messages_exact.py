"""Message passing vs brute-force enumeration of every segmentation (float64, 1e-10)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp

from tests.hsmm.conftest import tiny_model
from tests.hsmm.enumerate import enumerate_all, labels_of

CASES = [(t, num, d, c) for t, num, d in [(5, 2, 2), (6, 3, 3), (7, 3, 4), (7, 2, 4)] for c in (True, False)]


def _jnp(args):
    import jax.numpy as jnp

    return [jnp.asarray(a) for a in args]


@pytest.mark.parametrize(("t", "num", "d_max", "censored"), CASES)
def test_filter_equals_enumeration(x64, t, num, d_max, censored):
    from bayeskino.hsmm.messages import hsmm_filter

    rng = np.random.default_rng(t * 100 + num * 10 + d_max + censored)
    args = tiny_model(rng, t, num, d_max)
    _, lj = enumerate_all(*args, censored=censored)
    exact = logsumexp(lj)
    got = float(hsmm_filter(*_jnp(args), censored=censored).log_likelihood)
    assert abs(got - exact) < 1e-10


@pytest.mark.parametrize(("t", "num", "d_max", "censored"), CASES[:4])
def test_batched_padded_filter(x64, t, num, d_max, censored):
    """A batch of sequences of different lengths, padded, equals each one alone."""
    import jax.numpy as jnp

    from bayeskino.hsmm.messages import hsmm_filter

    rng = np.random.default_rng(7)
    args = tiny_model(rng, t, num, d_max)
    ll = args[4]
    lengths = [t, t - 2, 3]
    batch = np.stack([np.where(np.arange(t)[:, None] < n, ll, rng.normal(size=ll.shape) * 50) for n in lengths])
    got = hsmm_filter(*_jnp(args[:4]), jnp.asarray(batch), length=jnp.asarray(lengths), censored=censored)
    for i, n in enumerate(lengths):
        _, lj = enumerate_all(*args[:4], ll[:n], censored=censored)
        assert abs(float(got.log_likelihood[i]) - logsumexp(lj)) < 1e-10


@pytest.mark.parametrize(("t", "num", "d_max", "censored"), CASES)
def test_backward_messages(x64, t, num, d_max, censored):
    """beta_start[0] gives the likelihood; forward x backward gives every boundary marginal."""
    from bayeskino.hsmm.messages import hsmm_backward, hsmm_filter

    rng = np.random.default_rng(3 + t + num + d_max)
    args = tiny_model(rng, t, num, d_max)
    segs, lj = enumerate_all(*args, censored=censored)
    total = logsumexp(lj)
    bwd = hsmm_backward(*_jnp(args), censored=censored)
    assert abs(float(logsumexp(args[0] + np.asarray(bwd.log_beta_start[0]))) - total) < 1e-10
    fwd = hsmm_filter(*_jnp(args), censored=censored)
    for e in range(1, t):
        with_boundary = [v for (d, _), v in zip(segs, lj) if e in np.cumsum(d)[:-1]]
        exact = logsumexp(with_boundary) if with_boundary else -np.inf
        a = np.asarray(fwd.log_end[e - 1]) + float(fwd.offset[e])
        got = logsumexp(a + np.asarray(bwd.log_beta_end[e]))
        assert abs(got - exact) < 1e-10, e


@pytest.mark.parametrize(("t", "num", "d_max", "censored"), CASES)
def test_viterbi_equals_enumerated_argmax(x64, t, num, d_max, censored):
    from bayeskino.hsmm.messages import hsmm_viterbi

    rng = np.random.default_rng(11 * t + num + d_max)
    args = tiny_model(rng, t, num, d_max)
    segs, lj = enumerate_all(*args, censored=censored)
    best = int(np.argmax(lj))
    smp, value = hsmm_viterbi(*_jnp(args), censored=censored)
    assert abs(float(value) - lj[best]) < 1e-10
    assert tuple(int(v) for v in np.asarray(smp.states)) == labels_of(*segs[best])
    assert int(smp.num_segments) == len(segs[best][0])


def _hmm_forward(log_pi, log_p, ll):
    alpha = log_pi + ll[0]
    for t in range(1, ll.shape[0]):
        alpha = logsumexp(alpha[:, None] + log_p, axis=0) + ll[t]
    return logsumexp(alpha)


@pytest.mark.parametrize("seed", range(4))
def test_geometric_durations_reduce_to_hmm(x64, seed):
    """Geometric durations p_i = P_ii and rows P_ij / (1 - P_ii): the HSMM is the plain HMM."""
    from bayeskino.hsmm.messages import hsmm_filter

    rng = np.random.default_rng(seed)
    t, num = 30, 3
    p = rng.dirichlet(np.ones(num), size=num) + np.eye(num) * rng.uniform(0.5, 3.0, size=num)
    p /= p.sum(1, keepdims=True)
    pi = rng.dirichlet(np.ones(num))
    ll = rng.normal(size=(t, num))
    d = np.arange(1, t + 1)
    stay = np.diag(p)
    log_dur = (d[None] - 1) * np.log(stay)[:, None] + np.log1p(-stay)[:, None]
    log_surv = (d[None] - 1) * np.log(stay)[:, None]
    a = p / (1.0 - stay[:, None])
    np.fill_diagonal(a, 0.0)
    with np.errstate(divide="ignore"):
        log_a = np.log(a)
    got = float(hsmm_filter(*_jnp([np.log(pi), log_a, log_dur, log_surv, ll]), censored=True).log_likelihood)
    assert abs(got - _hmm_forward(np.log(pi), np.log(p), ll)) < 1e-10


def test_float32_close_to_float64_on_long_sequence():
    """float32 (default) stays within 1e-3 relative of float64 at T=1500, D=250, L=20."""
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.messages import hsmm_filter

    rng = np.random.default_rng(0)
    t, num, d_max = 1500, 20, 250
    args = tiny_model(rng, t, num, d_max)
    ll = rng.normal(size=(t, num)) * 5.0 - 20.0
    f32 = float(hsmm_filter(*[jnp.asarray(a, jnp.float32) for a in (*args[:4], ll)]).log_likelihood)
    with jax.enable_x64(True):
        f64 = float(hsmm_filter(*[jnp.asarray(a, jnp.float64) for a in (*args[:4], ll)]).log_likelihood)
    assert jax.numpy.isfinite(f32)
    assert abs(f32 - f64) < 1e-5 * abs(f64) + 0.05
