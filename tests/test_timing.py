"""Timing: posterior durations, 100 Hz, C0/C1 across joins, Gen3 limits after time scaling."""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np
import pytest
from planning._toys import make_posterior, toy_spec

from bayeskino.containers import Plan, PlanStatus, SearchTree, TaskPlan
from bayeskino.errors import ConfigError, TimingError
from bayeskino.timing import (
    AGREEMENT_IOU,
    duration_draw,
    duration_mean,
    duration_pmf,
    duration_sample,
    plan_durations,
    segments_agree,
    time_plan,
)

GEN3_QD = np.array([1.3963] * 4 + [1.2218] * 3)
GEN3_QDD = np.array([4.94] * 4 + [9.5] * 3)


def _plan(segments, states, slice_name="place"):
    """A Plan whose path is the given segments (each (P, J), chained), with a trivial tree."""
    q = [segments[0][:1]]
    bounds = [0]
    for s in segments:
        q.append(s[1:])
        bounds.append(bounds[-1] + s.shape[0] - 1)
    m, j = len(segments), segments[0].shape[1]
    tree = SearchTree(np.arange(-1, m), np.r_[-1, states], np.zeros(m + 1, int), np.zeros((m + 1, j)),
                      np.arange(m + 1))  # fmt: skip
    return Plan(PlanStatus.EXACT, np.arange(1, m + 1), np.asarray(states), np.zeros(m, int), np.concatenate(q),
                np.array(bounds), 0.0, tree, 0, 0, 0.0, slice_name=slice_name)  # fmt: skip


def _linear_segments(rng, j, m=4, p=30, scale=0.6):
    """Straight constant-speed segments: velocity jumps at every join before smoothing."""
    pts = np.cumsum(np.r_[np.zeros((1, j)), scale * rng.standard_normal((m, j))], axis=0)
    tau = np.linspace(0, 1, p)[:, None]
    return [pts[i] + tau * (pts[i + 1] - pts[i]) for i in range(m)]


def _posterior(durations_samples, k=5):
    t = np.ones((k, k)) - np.eye(k)
    return make_posterior("place", t / t.sum(1, keepdims=True), [[0, 1, 2]],
                          durations=dict(enumerate(durations_samples)), seed=0)  # fmt: skip


def test_duration_is_posterior_predictive_mean():
    post = _posterior([40.0, 80.0, 20.0, 50.0, 50.0])
    rate = post.flat("duration_params")[:, 1, 0]
    assert duration_mean(post, 1, given="draws") == pytest.approx((1 + rate.mean()) * post.dt)
    assert duration_mean(post, 1, given="draws") == pytest.approx(80 * 0.02, rel=0.03)


def test_reference_duration_is_the_conjugate_posterior_of_the_reference_segments():
    """Poisson rate ~ Gamma(a, b): given the reference's complete segments, E[d] = 1 + (a + sum(d - 1)) / (b + n)."""
    post = _posterior([40.0, 80.0, 20.0, 50.0, 50.0])  # the toy reference: states 0, 1, 2 of 3 samples each
    a, b = post.config.duration_shape, post.config.duration_rate
    assert [(g.state, g.stop - g.start) for g in post.reference] == [(0, 3), (1, 3), (2, 3)]
    # rates near 2 samples: the truncation at D_max (the default 300) changes nothing at this tolerance
    assert duration_mean(post, 1) == pytest.approx((1 + (a + 2) / (b + 1)) * post.dt, rel=1e-4)
    # state 3 has no reference segment: the draws decide
    assert duration_mean(post, 3) == pytest.approx(duration_mean(post, 3, given="draws"))
    rng = np.random.default_rng(0)
    draws = [duration_sample(post, 1, rng=rng) for _ in range(4000)]
    assert np.mean(draws) == pytest.approx(duration_mean(post, 1), rel=0.05)
    with pytest.raises(ConfigError, match="given"):
        duration_mean(post, 1, given="posterior")
    # a model fitted without censoring observed the last segment whole: it counts
    uncensored = dataclasses.replace(post, config=dataclasses.replace(post.config, censored=False))
    assert uncensored.complete_segments() == post.reference
    assert duration_mean(uncensored, 2) == pytest.approx((1 + (a + 2) / (b + 1)) * post.dt, rel=1e-4)


def test_censored_reference_segment_counts_as_at_least_its_length():
    """State 2's only segment (3 samples) ends its sequence: the posterior is Gamma(a, b) x P(d >= 3 | rate) / Z(rate).

    Oracle: the predictive mean by adaptive quadrature over the rate (scipy.integrate.quad), with
    the truncated pmf summed exactly over 1..D_max; the grid posterior must agree to 1e-4.
    """
    from scipy import integrate, stats

    post = _posterior([40.0, 80.0, 20.0, 50.0, 50.0])
    a, b, d_max = post.config.duration_shape, post.config.duration_rate, post.config.max_duration
    k = np.arange(d_max)

    def weight(lam: float) -> float:
        z = stats.poisson.cdf(d_max - 1, lam)
        return stats.gamma.pdf(lam, a, scale=1 / b) * (z - stats.poisson.cdf(1, lam)) / z

    def mean_d(lam: float) -> float:
        pmf = stats.poisson.pmf(k, lam)
        return float(np.sum((k + 1) * pmf) / pmf.sum())

    num = integrate.quad(lambda x: weight(x) * mean_d(x), 0, 4 * d_max, limit=200, points=[50, 250])[0]
    den = integrate.quad(weight, 0, 4 * d_max, limit=200, points=[50, 250])[0]
    assert duration_mean(post, 2) == pytest.approx(num / den * post.dt, rel=1e-4)
    # far above the 3 observed samples (the prior mean is 1 + a / b = 51) and above the complete-data refit
    assert duration_mean(post, 2) > 40 * post.dt > duration_mean(post, 1)


def test_negbin_durations_follow_the_model_parameterisation():
    """The HSMM's d - 1 ~ NegBin(r, p) has pmf ∝ p^k (1 - p)^r: timing's mean and draws must use it.

    Reference: the mean of that pmf summed over k (no library parameterisation involved); the
    draws' mean within 4 standard errors of it (4000 draws, seed 0).
    """
    from scipy.special import gammaln

    post = _posterior([40.0, 80.0, 20.0, 50.0, 50.0])
    c, d, k, _ = post.duration_params.shape
    r = np.full((c, d, k, 1), 3.0)
    p = np.linspace(0.80, 0.90, c * d * k).reshape(c, d, k, 1)
    post = dataclasses.replace(post, duration_family="negbin", duration_params=np.concatenate([r, p], axis=-1))
    kk = np.arange(4000.0)

    def pmf_mean(rr: float, pp: float) -> float:
        logp = gammaln(kk + rr) - gammaln(rr) - gammaln(kk + 1.0) + kk * np.log(pp) + rr * np.log1p(-pp)
        return 1.0 + float(np.sum(kk * np.exp(logp)))

    exact = np.mean([pmf_mean(3.0, pp) for pp in p[:, :, 1, 0].ravel()])
    assert duration_mean(post, 1, given="draws") == pytest.approx(exact * post.dt, rel=1e-6)
    rng = np.random.default_rng(0)
    draws = np.array([duration_sample(post, 1, rng=rng, given="draws") for _ in range(4000)]) / post.dt
    assert abs(draws.mean() - exact) < 4.0 * draws.std() / np.sqrt(draws.size), (draws.mean(), exact)


def test_geometric_durations_follow_the_model_parameterisation():
    """Geometric durations P(d) = (1 - s) s^(d - 1), d >= 1, with self-transition s: mean 1 / (1 - s).

    The draws' frequencies of d = 1, 2, 3 within 4 standard errors of the pmf (4000 draws, seed 0).
    """
    post = _posterior([40.0, 80.0, 20.0, 50.0, 50.0])
    c, d, k, _ = post.duration_params.shape
    s = np.full((c, d, k, 1), 0.7)
    post = dataclasses.replace(post, duration_family="geometric", duration_params=s)
    assert duration_mean(post, 1, given="draws") == pytest.approx(post.dt / 0.3, rel=1e-12)
    rng = np.random.default_rng(0)
    draws = np.rint(np.array([duration_sample(post, 1, rng=rng, given="draws") for _ in range(4000)]) / post.dt)
    assert draws.min() >= 1
    for n in (1, 2, 3):
        pmf = 0.3 * 0.7 ** (n - 1)
        assert abs(np.mean(draws == n) - pmf) < 4.0 * np.sqrt(pmf * (1 - pmf) / draws.size), n


@pytest.mark.parametrize("fast", [False, True])
def test_limits_hold_after_scaling_and_joins_are_c0_c1(rng, fast):
    segs = _linear_segments(rng, 7)
    durations = [8.0, 6.0, 10.0, 7.0, 50.0] if fast else [400.0, 400.0, 400.0, 400.0, 50.0]
    post = _posterior(durations)
    spec = toy_spec(7)
    np.testing.assert_allclose(spec.qd_max, GEN3_QD)
    np.testing.assert_allclose(spec.qdd_max, GEN3_QDD)
    traj = time_plan(_plan(segs, [0, 1, 2, 3]), post, spec, given="draws")
    dt = np.diff(traj.t)
    np.testing.assert_allclose(dt[:-1], 0.01, atol=1e-12)  # 100 Hz (the last step lands on the end)
    assert traj.limits_ok
    assert np.all(np.abs(traj.qd) <= GEN3_QD * (1 + 1e-9))
    assert np.all(np.abs(traj.qdd) <= GEN3_QDD * (1 + 1e-9))
    if fast:
        assert traj.time_scale > 1.5 and np.all(traj.segment_scale >= 1.0) and traj.segment_scale.max() > 1.5
    else:
        assert traj.time_scale == pytest.approx(1.0, abs=1e-3)
        np.testing.assert_allclose(traj.segment_scale, 1.0, atol=1e-3)
    # C0: no position jumps anywhere, and the joins are passed exactly
    assert np.all(np.abs(np.diff(traj.q, axis=0)) <= GEN3_QD * dt[:, None] * (1 + 1e-6) + 1e-12)
    for m in range(1, 4):
        tj = traj.segment_times[m]
        i = int(np.argmin(np.abs(traj.t - tj)))
        assert np.max(np.abs(traj.q[i] - segs[m][0])) <= GEN3_QD.max() * 0.01
    # C1: velocity changes per sample are bounded by the acceleration limit (no jumps at joins)
    dv = np.abs(np.diff(traj.qd, axis=0))
    assert np.all(dv <= GEN3_QDD * dt[:, None] * 1.01 + 1e-9)
    # starts and ends at rest
    np.testing.assert_allclose(traj.qd[[0, -1]], 0.0, atol=1e-9)
    np.testing.assert_allclose(traj.q[[0, -1]], [segs[0][0], segs[-1][-1]], atol=1e-9)


def test_unscaled_duration_equals_posterior_sum(rng):
    segs = _linear_segments(rng, 7, scale=0.05)
    post = _posterior([100.0, 150.0, 100.0, 200.0, 50.0])
    traj = time_plan(_plan(segs, [0, 1, 2, 3]), post, toy_spec(7), given="draws")
    expect = sum(duration_mean(post, s, given="draws") for s in (0, 1, 2, 3))
    assert traj.duration == pytest.approx(expect, abs=0.011)


def test_sampled_durations_need_a_seed_and_are_reproducible(rng):
    segs = _linear_segments(rng, 7, scale=0.05)
    post = _posterior([100.0, 150.0, 100.0, 200.0, 50.0])
    plan = _plan(segs, [0, 1, 2, 3])
    with pytest.raises(ConfigError, match="seed"):
        time_plan(plan, post, toy_spec(7), durations="sample")
    a = time_plan(plan, post, toy_spec(7), durations="sample", seed=1)
    b = time_plan(plan, post, toy_spec(7), durations="sample", seed=1)
    c = time_plan(plan, post, toy_spec(7), durations="sample", seed=2)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.t.size != c.t.size or not np.array_equal(a.q, c.q)


def test_task_plan_is_timed_as_one_continuous_trajectory(rng):
    segs = _linear_segments(rng, 7, m=4, scale=0.3)
    p1 = _plan(segs[:2], [0, 1], "pick")
    p2 = _plan(segs[2:], [2, 3], "place")
    post = {"pick": _posterior([50.0] * 5), "place": _posterior([60.0] * 5)}
    traj = time_plan(TaskPlan((p1, p2), ("pick", "place")), post, toy_spec(7))
    assert traj.segment_times.size == 5 and traj.limits_ok
    assert np.all(np.abs(np.diff(traj.qd, axis=0)) <= GEN3_QDD * 0.01 * 1.01 + 1e-9)
    with pytest.raises(TimingError, match="no posterior for slice 'place'"):
        time_plan(TaskPlan((p1, p2), ("pick", "place")), {"pick": post["pick"]}, toy_spec(7))


def test_bad_timing_input(rng):
    post = _posterior([50.0] * 5)
    segs = _linear_segments(rng, 7)
    with pytest.raises(TimingError, match=r"joints|shape"):
        time_plan(_plan([s[:, :3] for s in segs], [0, 1, 2, 3]), post, toy_spec(7))
    empty = _plan(segs[:1], [0])
    empty = Plan(PlanStatus.TIMEOUT, np.zeros(0, int), np.zeros(0, int), np.zeros(0, int), segs[0][:1],
                 np.zeros(1, int), 0.0, empty.tree, 0, 0, 0.0)  # fmt: skip
    with pytest.raises(TimingError, match="no primitives"):
        time_plan(empty, post, toy_spec(7))
    with pytest.raises(TimingError, match="state 9"):
        time_plan(_plan(segs[:1], [9]), post, toy_spec(7))


# --- posterior durations of the plan's own draw (durations="draw") --------------------------------

DRAW = 13  # flat draw (chain 1, draw 3) of the toy posterior's 2 x 10 draws


def _draw_posterior(d_max=250):
    """Toy posterior whose flat draw DRAW has state 1's rate 15 (samples) and every other draw 60."""
    post = _posterior([40.0, 60.0, 20.0, 50.0, 50.0])
    dp = np.array(post.duration_params)
    dp.reshape(-1, *dp.shape[2:])[DRAW, 1, 0] = 15.0
    return dataclasses.replace(post, duration_params=dp, config=dataclasses.replace(post.config, max_duration=d_max))


def _with_posterior_draw(plan, r):
    return dataclasses.replace(plan, draw=0 if r >= 0 else -1, posterior_draw=r)


def _chi2_pvalue(samples, pmf):
    """Chi-square p-value of integer samples 1..D against pmf (D,), tail bins pooled to expected >= 5."""
    from scipy import stats

    counts = np.bincount(samples - 1, minlength=pmf.size)[: pmf.size]
    exp = pmf * samples.size
    obs_b, exp_b, o, e = [], [], 0.0, 0.0
    for ci, ei in zip(counts, exp, strict=True):
        o, e = o + ci, e + ei
        if e >= 5:
            obs_b.append(o)
            exp_b.append(e)
            o, e = 0.0, 0.0
    obs_b[-1] += o
    exp_b[-1] += e
    return stats.chisquare(obs_b, exp_b).pvalue


def test_draw_durations_follow_the_plans_draw_truncated_to_d_max():
    """d ~ p(d | θ_r) on 1..D_max: 4000 draws (seed 0) vs 1 + Poisson(15) truncated at D_max = 20, chi-square.

    The oracle is scipy's Poisson pmf cut at D_max and renormalised (P(d > 20) = 0.10 untruncated,
    so an untruncated sampler fails). A correct sampler fails the p > 1e-3 check with probability
    1e-3; the seed is fixed. Power: the same draws against the other draws' θ (rate 60) fail.
    """
    from scipy import stats

    post = _draw_posterior(d_max=20)
    rng = np.random.default_rng(0)
    out = [duration_draw(post, 1, DRAW, rng=rng) for _ in range(4000)]
    assert all(ok for _, ok in out)
    d = np.rint(np.array([x for x, _ in out]) / post.dt).astype(int)
    assert d.min() >= 1 and d.max() <= 20
    pmf = stats.poisson.pmf(np.arange(20), 15.0)
    assert _chi2_pvalue(d, pmf / pmf.sum()) > 1e-3
    untruncated = stats.poisson.pmf(np.arange(20), 15.0)
    untruncated[-1] += stats.poisson.sf(19, 15.0)  # the untruncated tail piled on D_max
    assert _chi2_pvalue(d, untruncated) < 1e-6
    other = stats.poisson.pmf(np.arange(20), 60.0)
    assert _chi2_pvalue(d, other / other.sum()) < 1e-12
    np.testing.assert_allclose(duration_pmf("poisson", np.array([15.0]), 20), pmf / pmf.sum(), rtol=1e-10)


def test_plan_timed_with_its_posterior_draw(rng):
    """A plan with posterior_draw r gets each primitive's duration from draw r's θ, reproducibly per slice."""
    post = _draw_posterior()
    segs = _linear_segments(rng, 7, scale=0.05)
    loose = dataclasses.replace(toy_spec(7), qd_max=np.full(7, 1e3), qdd_max=np.full(7, 1e6))  # no slowing
    plan = _with_posterior_draw(_plan(segs, [0, 1, 2, 1]), DRAW)
    durs, from_draw = plan_durations(plan, post, durations="draw", seed=5)
    assert from_draw.all()
    # exact: one generator per slice from (seed, slice name), d = 1 + choice(pmf of draw r's θ)
    g = np.random.default_rng([5, zlib.crc32(b"place")])
    theta = post.flat("duration_params")[DRAW]
    expect = [(1 + g.choice(250, p=duration_pmf("poisson", theta[s], 250))) * post.dt for s in (0, 1, 2, 1)]
    np.testing.assert_allclose(durs, expect, rtol=1e-12)
    assert durs[1] < 30 * post.dt and durs[3] < 30 * post.dt  # state 1 of draw r: rate 15, elsewhere 60
    traj = time_plan(plan, post, loose, durations="draw", seed=5)
    assert traj.time_scale < 1.0 + 0.01 / durs.sum() + 1e-9  # nothing slowed but the rounding to a sample
    np.testing.assert_allclose(np.diff(traj.segment_times), durs, atol=0.011)
    with pytest.raises(ConfigError, match="seed"):
        time_plan(plan, post, toy_spec(7), durations="draw")
    with pytest.raises(ConfigError, match="durations"):
        time_plan(plan, post, toy_spec(7), durations="posterior", seed=1)
    with pytest.raises(TimingError, match="posterior draw 20"):
        time_plan(_with_posterior_draw(plan, 20), post, toy_spec(7), durations="draw", seed=1)
    # a slice timed alone gets the durations it has in its task (the trials' shake check)
    pick = _with_posterior_draw(_plan(segs[:2], [0, 2], "pick"), 2)
    task = TaskPlan((pick, _with_posterior_draw(_plan(segs[1:], [1, 2, 1]), DRAW)), ("pick", "place"))
    both, _ = plan_durations(task, {"pick": post, "place": post}, durations="draw", seed=5)
    alone, _ = plan_durations(task.plans[1], post, durations="draw", seed=5)
    np.testing.assert_allclose(both[2:], alone, rtol=1e-12)


def test_draw_fallback_without_a_draw_or_when_the_draw_segments_otherwise(rng):
    """Fallback: the reference-conditional predictive for a plan without a draw, an empty state, a disagreeing draw."""
    post = _draw_posterior()
    segs = _linear_segments(rng, 7, scale=0.05)
    plan = _plan(segs, [0, 1, 2, 1])
    durs, from_draw = plan_durations(plan, post, durations="draw", seed=5)  # posterior_draw = -1
    assert not from_draw.any()
    g = np.random.default_rng([5, zlib.crc32(b"place")])
    expect = [duration_sample(post, s, rng=g, given="reference") for s in (0, 1, 2, 1)]
    np.testing.assert_allclose(durs, expect, rtol=1e-12)
    # draw r merges state 0's reference segment (frames 0-2) into state 1's (3-5): IoU 1/2 <= 1/sqrt(2)
    labels = [np.array(s) for s in post.state_draws]
    labels[0].reshape(-1, labels[0].shape[-1])[DRAW, :3] = 1
    merged = dataclasses.replace(post, state_draws=tuple(labels))
    assert segments_agree(post, DRAW, 1) and not segments_agree(merged, DRAW, 1)
    assert segments_agree(merged, DRAW - 1, 1) and segments_agree(merged, DRAW, 2)
    d, ok = duration_draw(merged, 1, DRAW, rng=np.random.default_rng(0))
    assert not ok and d == duration_sample(merged, 1, rng=np.random.default_rng(0), given="reference")
    _, ok0 = duration_draw(merged, 0, DRAW, rng=np.random.default_rng(0))  # state 0 empty in draw r
    _, ok2 = duration_draw(merged, 2, DRAW, rng=np.random.default_rng(0))
    assert not ok0 and ok2
    # a boundary shifted by one frame of three keeps state 1 (IoU 3/4) and loses state 0 (IoU 2/3)
    labels[0].reshape(-1, labels[0].shape[-1])[DRAW, :3] = [0, 0, 1]
    shifted = dataclasses.replace(post, state_draws=tuple(labels))
    assert segments_agree(shifted, DRAW, 1) and not segments_agree(shifted, DRAW, 0)
    assert AGREEMENT_IOU == pytest.approx(0.7071, abs=1e-4)
