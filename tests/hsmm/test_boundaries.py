"""The boundary prior (:mod:`bayeskino.hsmm.boundaries`): exact messages, FFBS, Viterbi, scores, weights."""

from __future__ import annotations

import dataclasses
import importlib

import numpy as np
import pytest
from scipy.special import logsumexp

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ConfigError
from tests.hsmm.conftest import tiny_model
from tests.hsmm.enumerate import enumerate_all, labels_of
from tests.hsmm.test_ffbs_stats import ALPHA, _chi2_pvalue

CASES = [(t, num, d, c) for t, num, d in [(5, 2, 2), (6, 3, 3), (7, 2, 4)] for c in (True, False)]


def _model(t: int, num: int, d_max: int, seed: int):
    rng = np.random.default_rng(seed)
    args = tiny_model(rng, t, num, d_max)
    boundary = rng.normal(size=t) * 2.0  # strong, signed weights: a term applied at the wrong frame shows
    return args, boundary


@pytest.mark.parametrize(("t", "num", "d_max", "censored"), CASES)
def test_filter_with_boundaries_equals_enumeration(x64, t, num, d_max, censored):
    import jax.numpy as jnp

    from bayeskino.hsmm.messages import hsmm_filter, hsmm_log_likelihood

    args, boundary = _model(t, num, d_max, seed=t * 10 + num + d_max)
    _, lj = enumerate_all(*args, censored=censored, boundary=boundary)
    jargs = [jnp.asarray(a) for a in args]
    got = float(hsmm_filter(*jargs, censored=censored, log_boundary=jnp.asarray(boundary)).log_likelihood)
    assert abs(got - logsumexp(lj)) < 1e-10
    # and the boundary term matters: without it the likelihood is another number
    _, lj0 = enumerate_all(*args, censored=censored)
    assert abs(logsumexp(lj0) - logsumexp(lj)) > 1e-3
    ll = float(hsmm_log_likelihood(*jargs, censored=censored, log_boundary=jnp.asarray(boundary)))
    assert abs(ll - got) < 1e-12


def test_padded_batch_with_boundaries(x64):
    """Sequences of different lengths in one padded batch, each with its own weights, equal each alone."""
    import jax.numpy as jnp

    from bayeskino.hsmm.messages import hsmm_filter

    t = 7
    args, _ = _model(t, 3, 3, seed=5)
    rng = np.random.default_rng(6)
    lengths = [t, 5, 3]
    noise = 40.0 * rng.normal(size=(len(lengths), *args[4].shape))  # padding: must be ignored
    ll = np.stack([np.where(np.arange(t)[:, None] < n, args[4], z) for n, z in zip(lengths, noise)])
    bound = rng.normal(size=(3, t)) * 2.0
    got = hsmm_filter(
        *[jnp.asarray(a) for a in args[:4]],
        jnp.asarray(ll),
        length=jnp.asarray(lengths),
        log_boundary=jnp.asarray(bound),
    )
    for i, n in enumerate(lengths):
        _, lj = enumerate_all(*args[:4], args[4][:n], boundary=bound[i, :n])
        assert abs(float(got.log_likelihood[i]) - logsumexp(lj)) < 1e-10


@pytest.mark.parametrize(("t", "num", "d_max", "censored"), CASES[:4])
def test_viterbi_with_boundaries_is_the_enumerated_argmax(x64, t, num, d_max, censored):
    import jax.numpy as jnp

    from bayeskino.hsmm.messages import hsmm_viterbi

    args, boundary = _model(t, num, d_max, seed=100 + t + num)
    segs, lj = enumerate_all(*args, censored=censored, boundary=boundary)
    smp, score = hsmm_viterbi(*[jnp.asarray(a) for a in args], censored=censored, log_boundary=jnp.asarray(boundary))
    assert abs(float(score) - lj.max()) < 1e-10
    assert tuple(np.asarray(smp.states)) == labels_of(*segs[int(np.argmax(lj))])


@pytest.mark.statistical
@pytest.mark.parametrize(("t", "num", "d_max", "censored"), [(6, 2, 3, True), (7, 3, 3, False)])
def test_ffbs_with_boundaries_matches_the_exact_posterior(x64, t, num, d_max, censored):
    """Chi-square of 20,000 FFBS draws against the enumerated posterior with boundary weights (ALPHA 1e-3)."""
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.messages import hsmm_sample

    args, boundary = _model(t, num, d_max, seed=7 * t + num)
    args = (*args[:4], args[4] * 0.5)
    segs, lj = enumerate_all(*args, censored=censored, boundary=boundary)
    probs = np.exp(lj - logsumexp(lj))
    index = {labels_of(*s): i for i, s in enumerate(segs)}
    jargs = [jnp.asarray(a) for a in args]
    lb = jnp.asarray(boundary)
    draw = jax.jit(jax.vmap(lambda k: hsmm_sample(k, *jargs, censored=censored, log_boundary=lb)[0].states))
    states = np.asarray(draw(jax.random.split(jax.random.key(0), 20_000)))
    counts = np.zeros(len(segs))
    for row in map(tuple, states):
        counts[index[row]] += 1
    assert _chi2_pvalue(counts, probs) > ALPHA
    # the posterior without the weights is rejected by the same draws (the test has power)
    _, lj0 = enumerate_all(*args, censored=censored)
    assert _chi2_pvalue(counts, np.exp(lj0 - logsumexp(lj0))) < ALPHA


def test_speed_ranks_and_weights():
    from bayeskino.hsmm.boundaries import boundary_log_weights, log_rank_gaps, speed_ranks, velocity_speed

    s = np.array([3.0, 1.0, 2.0, 2.0, 5.0])
    np.testing.assert_allclose(speed_ranks(s), (np.array([3.0, 0.0, 1.5, 1.5, 4.0]) + 0.5) / 5)
    np.testing.assert_allclose(speed_ranks(10.0 * s + 4.0), speed_ranks(s))  # ranks: free of units
    w = boundary_log_weights([s, s[:3]], 6, 10.0)
    assert w.shape == (2, 6) and np.all(w[1, 3:] == 0.0)
    assert w[0, 1] == pytest.approx(np.log(10.0) + 9.0 * np.log1p(-0.1))  # the slowest frame
    assert np.argmax(w[0]) == 1 and np.argmin(w[0]) == 4
    np.testing.assert_array_equal(boundary_log_weights([s], 5, 1.0), 0.0)  # b = 1: no prior
    np.testing.assert_allclose(log_rank_gaps([s], 6)[0, :5], np.log1p(-speed_ranks(s)))
    x = np.array([[0.0, 0.0, 3.0, 4.0], [1.0, 1.0, 0.0, 0.0]])
    np.testing.assert_allclose(velocity_speed(x), [5.0, 0.0])
    with pytest.raises(ValueError, match="even"):
        velocity_speed(np.zeros((3, 3)))


def test_structure_score_adds_the_boundary_weight_of_every_cut():
    """SplitMerge's collapsed structure score with the prior minus without it = the weights at the cuts."""
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import HSMMGibbs
    from bayeskino.hsmm.moves import SplitMerge

    rng = np.random.default_rng(0)
    x = rng.normal(size=(2, 12, 4))
    lengths = np.array([12, 9])
    cfg = HSMMConfig(
        max_states=4,
        max_duration=8,
        num_chains=1,
        emission="diag",
        coarsening=1.0,
        boundary_prior=False,
        boundary_concentration=6.0,
    )
    labels = np.zeros((2, 12), np.int32)
    labels[0, 4:9], labels[0, 9:] = 1, 2
    labels[1, 3:] = 3
    speed = [rng.uniform(size=12), rng.uniform(size=9)]
    with_b = HSMMGibbs(jnp.asarray(x), jnp.asarray(lengths), dataclasses.replace(cfg, boundary_prior=True), speed=speed)
    without = HSMMGibbs(jnp.asarray(x), jnp.asarray(lengths), cfg)
    lb = np.asarray(with_b.log_boundary, np.float64)
    expected = lb[0, 4] + lb[0, 9] + lb[1, 3]
    mover = SplitMerge(with_b)
    got = mover.structure_score(labels) - SplitMerge(without).structure_score(labels)
    assert got == pytest.approx(expected, abs=1e-6)  # float32 kernel arrays
    # a chain's own b (the resampled one) is what improve() scores with
    mover.boundary = 2.0
    gaps = np.asarray(with_b.rank_gaps, np.float64)
    again = mover.structure_score(labels) - SplitMerge(without).structure_score(labels)
    assert again == pytest.approx(3 * np.log(2.0) + gaps[0, 4] + gaps[0, 9] + gaps[1, 3], abs=1e-6)


def test_config_checks():
    with pytest.raises(ConfigError, match="boundary_concentration"):
        HSMMConfig(boundary_concentration=0.0)
    with pytest.raises(ConfigError, match="boundary_hyperprior"):
        HSMMConfig(boundary_hyperprior=(2.0, -1.0))
    with pytest.raises(ConfigError, match="segmental"):
        HSMMConfig(emission="segmental", float64=True, boundary_prior=True)
    assert not HSMMConfig(emission="segmental", float64=True, boundary_prior=None).uses_boundary_prior
    assert HSMMConfig(boundary_prior=None).uses_boundary_prior


def test_log_joint_adds_the_boundary_weights_at_the_cuts():
    """The kernel's reference score of a given labelling: with the prior minus without = the weights at its cuts."""
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import HSMMGibbs

    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.normal(size=(2, 12, 4)), jnp.float32)
    lengths = jnp.asarray([12, 9])
    cfg = HSMMConfig(max_states=4, max_duration=8, num_chains=1, emission="diag", coarsening=1.0, boundary_prior=False)
    labels = np.zeros((2, 12), np.int32)
    labels[0, 5:], labels[1, 2:6], labels[1, 6:] = 2, 1, 3
    speed = [rng.uniform(size=12), rng.uniform(size=9)]
    scores = []
    for c in (cfg, dataclasses.replace(cfg, boundary_prior=True, boundary_concentration=4.0)):
        kernel = HSMMGibbs(x, lengths, c, speed=speed)
        state = kernel.start_state(jax.random.key(0))
        new = jax.jit(lambda s, g, k=kernel: k._sweep_impl(s, g, True))(state, jnp.asarray(labels))
        scores.append(float(new.draw.log_joint))
        lb = kernel.log_boundary
    lb = np.asarray(lb, np.float64)
    assert scores[1] - scores[0] == pytest.approx(lb[0, 5] + lb[1, 2] + lb[1, 6], abs=1e-4)


@pytest.mark.statistical
def test_concentration_draws_follow_the_conjugate_gamma():
    """b's draws given fixed cuts: mean and variance of Gamma(a + m, r - sum log(1 - u)) (20,000 draws, 4 s.e.)."""
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.boundaries import log_rank_gaps, sample_concentration

    rng = np.random.default_rng(3)
    gaps = jnp.asarray(log_rank_gaps([rng.uniform(size=30), rng.uniform(size=25)], 30))
    starts = jnp.asarray([[0, 7, 19, 0], [0, 4, 11, 20]])
    cut = jnp.asarray([[False, True, True, False], [False, True, True, True]])
    a, r = 2.0, 0.5
    keys = jax.random.split(jax.random.key(0), 20_000)
    draws = np.asarray(jax.vmap(lambda k: sample_concentration(k, gaps, starts, cut, (a, r)))(keys))
    g = np.asarray(gaps)
    shape = a + 5
    rate = r - (g[0, 7] + g[0, 19] + g[1, 4] + g[1, 11] + g[1, 20])
    mean, var = shape / rate, shape / rate**2
    assert abs(draws.mean() - mean) < 4 * np.sqrt(var / draws.size)
    assert abs(draws.var() / var - 1) < 4 * np.sqrt(2 / draws.size) * 1.5


def test_resampled_concentration_finds_the_speed_marks_boundaries():
    """Sequences cut at their slowest frames give a large b; the same cuts at random speeds give b near 1."""
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm.gibbs import HSMMGibbs

    rng = np.random.default_rng(4)
    n, t = 4, 60
    labels = np.repeat(np.arange(3), 20)[None].repeat(n, 0).astype(np.int32)
    x = jnp.asarray(np.eye(3)[labels] * 4.0 + 0.3 * rng.normal(size=(n, t, 3)), jnp.float32)
    slow = [np.abs(np.arange(t) % 20 - 0.0) + rng.uniform(size=t) for _ in range(n)]  # minima at the cuts 20, 40
    flat = [rng.uniform(size=t) for _ in range(n)]
    cfg = HSMMConfig(
        max_states=4,
        max_duration=30,
        num_chains=1,
        emission="diag",
        coarsening=1.0,
        boundary_prior=True,
        boundary_hyperprior=(2.0, 0.2),
    )
    means = []
    for speed in (slow, flat):
        kernel = HSMMGibbs(x, jnp.full((n,), t), cfg, speed=speed)
        state = kernel.start_state(jax.random.key(0))
        step = jax.jit(lambda s, g, k=kernel: k._sweep_impl(s, g, True))
        bs = []
        for i in range(200):
            state = step(state._replace(rng_key=jax.random.key(i)), jnp.asarray(labels))
            bs.append(float(state.params.boundary))
        means.append(np.mean(bs))
    assert means[0] > 8.0 and means[1] < 3.0


def test_fit_arrays_checks_the_speeds_it_is_given():
    """A speed of the wrong length or with NaN is refused before any sampling, with the lengths in the message."""
    from bayeskino import hsmm
    from bayeskino.errors import ValidationError

    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(30, 4)), rng.normal(size=(25, 4))]
    cfg = HSMMConfig(max_states=3, max_duration=10, num_chains=1, num_warmup=2, num_samples=1, emission="diag")
    with pytest.raises(ValidationError, match=r"lengths \[30, 25\]"):
        hsmm.fit_arrays(seqs, cfg, key=0, speed=[np.ones(30), np.ones(24)])
    with pytest.raises(ValidationError, match="NaN"):
        hsmm.fit_arrays(seqs, cfg, key=0, speed=[np.ones(30), np.full(25, np.nan)])


class _Captured(Exception):
    pass


def _one_way_movement() -> list[np.ndarray]:
    """Two sequences (T, 2) of [position, velocity]: a minimum-jerk move one way, then rest at its end."""
    out = []
    for n, t_move in enumerate((60, 70)):
        tau = np.linspace(0.0, 1.0, t_move)
        q = np.r_[10 * tau**3 - 15 * tau**4 + 6 * tau**5, np.ones(40)]
        v = np.r_[30 * tau**2 * (1 - tau) ** 2, np.zeros(40)]
        out.append(np.column_stack([q, v + 1e-3 * np.random.default_rng(n).normal(size=v.size)]))
    return out


def test_scaled_speeds_keep_the_velocities_zero():
    """The default speed divides by the scale but is not centred: a one-way move's slowest frames are at rest."""
    from bayeskino.hsmm.boundaries import scaled_speeds, velocity_speed

    seqs = _one_way_movement()
    sd = np.concatenate(seqs).std(0)
    got = scaled_speeds(seqs, sd)
    for s, x in zip(got, seqs, strict=True):
        np.testing.assert_allclose(s, np.abs(x[:, 1]) / sd[1])
        assert np.all(s[-40:] < s[10:-45].min())  # every rest frame slower than the move's middle
        # centred on the mean velocity (what the fit's features are), the slowest frames would be mid-move
        centred = velocity_speed((x - np.concatenate(seqs).mean(0)) / sd)
        assert np.argmin(centred) < x.shape[0] - 40
    assert scaled_speeds(seqs, sd, "q") is None  # no velocities in the layout: no speed


@pytest.mark.parametrize("entry", ["fit_arrays", "fit"])
def test_fits_rank_uncentred_speeds(monkeypatch, entry):
    """fit_arrays and fit hand the sampler the uncentred scaled speed (fit's features arrive centred)."""
    from bayeskino import hsmm
    from bayeskino.containers.demos import Demonstration, DemoSet
    from bayeskino.hsmm.boundaries import scaled_speeds

    fit_module = importlib.import_module("bayeskino.hsmm.fit")  # the module (hsmm.fit is the function)

    seen = {}

    def capture(*args):
        seen["speed"] = args[-1]
        raise _Captured

    monkeypatch.setattr(fit_module, "_run_gibbs", capture)
    seqs = _one_way_movement()
    cfg = HSMMConfig(max_states=3, max_duration=20, num_chains=1, num_warmup=2, num_samples=1, emission="diag")
    with pytest.raises(_Captured):
        if entry == "fit_arrays":
            hsmm.fit_arrays(seqs, cfg, key=0)
        else:
            demos = [
                Demonstration(
                    t=0.02 * np.arange(len(x)), q=x[:, :1], qd=x[:, 1:], phase=np.zeros(len(x), int), demo_id=f"d{i}"
                )
                for i, x in enumerate(seqs)
            ]
            ds = DemoSet(demos=tuple(demos), joint_names=("j1",), slices={"all": tuple((0, len(x)) for x in seqs)})
            hsmm.fit(ds, cfg, key=0, slice_name="all")
    want = scaled_speeds(seqs, np.concatenate(seqs).std(0))
    for got, w in zip(seen["speed"], want, strict=True):
        np.testing.assert_allclose(got, w, rtol=1e-9)
