"""Timing: posterior durations, 100 Hz, C0/C1 across joins, Gen3 limits after time scaling."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from planning._toys import make_posterior, toy_spec

from bayeskino.containers import Plan, PlanStatus, SearchTree, TaskPlan
from bayeskino.errors import ConfigError, TimingError
from bayeskino.timing import duration_mean, duration_sample, time_plan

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
    assert duration_mean(post, 1) == pytest.approx((1 + (a + 2) / (b + 1)) * post.dt)
    # state 2's only segment ends its sequence (right-censored), state 3 has none: the draws decide
    assert duration_mean(post, 2) == pytest.approx(duration_mean(post, 2, given="draws"))
    assert duration_mean(post, 3) == pytest.approx(duration_mean(post, 3, given="draws"))
    rng = np.random.default_rng(0)
    draws = [duration_sample(post, 1, rng=rng) for _ in range(4000)]
    assert np.mean(draws) == pytest.approx(duration_mean(post, 1), rel=0.05)
    with pytest.raises(ConfigError, match="given"):
        duration_mean(post, 1, given="posterior")
    # a model fitted without censoring observed the last segment whole: it counts
    uncensored = dataclasses.replace(post, config=dataclasses.replace(post.config, censored=False))
    assert uncensored.complete_segments() == post.reference
    assert duration_mean(uncensored, 2) == pytest.approx((1 + (a + 2) / (b + 1)) * post.dt)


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
