"""FFBS draws against the exact posterior over segmentations (chi-square goodness of fit)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import chi2

from tests.hsmm.conftest import tiny_model
from tests.hsmm.enumerate import enumerate_all, labels_of

#: False-alarm rate of each goodness-of-fit test (the draws are seeded, so it is fixed anyway).
ALPHA = 1e-3


def _chi2_pvalue(counts: np.ndarray, probs: np.ndarray) -> float:
    """Pearson chi-square with bins of expected count < 5 pooled into one."""
    n = counts.sum()
    exp = probs * n
    big = exp >= 5
    obs = np.r_[counts[big], counts[~big].sum()]
    ex = np.r_[exp[big], exp[~big].sum()]
    keep = ex > 0
    stat = ((obs[keep] - ex[keep]) ** 2 / ex[keep]).sum()
    return float(chi2.sf(stat, keep.sum() - 1))


@pytest.mark.statistical
@pytest.mark.parametrize(("t", "num", "d_max", "censored"), [(6, 2, 3, True), (7, 3, 4, True), (6, 3, 4, False)])
def test_ffbs_matches_exact_posterior(x64, t, num, d_max, censored):
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.messages import hsmm_sample

    rng = np.random.default_rng(t + num + d_max)
    args = tiny_model(rng, t, num, d_max)
    args = (*args[:4], args[4] * 0.5)
    segs, lj = enumerate_all(*args, censored=censored)
    probs = np.exp(lj - logsumexp(lj))
    index = {labels_of(*s): i for i, s in enumerate(segs)}
    jargs = [jnp.asarray(a) for a in args]
    draw = jax.jit(jax.vmap(lambda k: hsmm_sample(k, *jargs, censored=censored)[0].states))
    n = 20_000
    states = np.asarray(draw(jax.random.split(jax.random.key(0), n)))
    counts = np.zeros(len(segs))
    for row in map(tuple, states):
        counts[index[row]] += 1
    assert _chi2_pvalue(counts, probs) > ALPHA
    # and the segment bookkeeping agrees with the labels
    smp, _ = hsmm_sample(jax.random.key(1), *jargs, censored=censored)
    lab = np.concatenate([[s] * d for s, d in zip(np.asarray(smp.seg_state), np.asarray(smp.seg_length)) if d > 0])
    assert np.array_equal(lab, np.asarray(smp.states))


@pytest.mark.statistical
@pytest.mark.parametrize("n", [20, 250])
def test_backtrack_choice_matches_probabilities(n):
    """The backtrack's categorical draw (one level for short, two levels for long vectors) against its pmf."""
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.messages import _sample_choice

    rng = np.random.default_rng(n)
    logits = rng.normal(size=n) * 2.0
    logits[rng.choice(n, n // 5, replace=False)] = -np.inf
    logits[-1] = -np.inf  # a zero-mass last entry must never be drawn, even at u -> 1
    probs = np.exp(logits - logits.max())
    probs /= probs.sum()
    choose = jax.jit(jax.vmap(lambda v: _sample_choice(v, jnp.asarray(logits, jnp.float32))))
    u = jax.random.uniform(jax.random.key(0), (50_000,))
    counts = np.bincount(np.asarray(choose(u)), minlength=n)
    assert counts[probs == 0].sum() == 0
    assert _chi2_pvalue(counts, probs) > ALPHA
    edges = np.asarray(choose(jnp.asarray([0.0, np.nextafter(np.float32(1.0), np.float32(0.0))], jnp.float32)))
    assert np.all(probs[edges] > 0)
