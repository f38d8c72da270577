"""fit_arrays: bad input, the D_max warning, relabelling, resume, containers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bayeskino.containers.hsmm import HSMMConfig, HSMMPosterior
from bayeskino.errors import (
    ConfigError,
    HSMMDurationWarning,
    InsufficientDataError,
    ValidationError,
)
from tests.hsmm.conftest import SMALL

#: one worker: the session-scoped small_fit of conftest.py (shared with test_mcmc.py) is then computed once, not
#: once per xdist worker
pytestmark = pytest.mark.xdist_group("hsmm_fit")


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"max_states": 1}, ConfigError),
        ({"max_duration": 0}, ConfigError),
        ({"alpha": 0.0}, ConfigError),
        ({"gamma": -1.0}, ConfigError),
        ({"duration_rate": 0.0}, ConfigError),
        ({"niw_kappa0": 0.0}, ConfigError),
        ({"kappa": -0.5}, ConfigError),
        ({"duration": "weibull"}, ConfigError),
    ],
)
def test_bad_config(kwargs, error):
    with pytest.raises(error):
        HSMMConfig(**kwargs)


def test_bad_sequences():
    from bayeskino import hsmm

    rng = np.random.default_rng(1)
    good = rng.normal(size=(30, 3))
    bad_nan = good.copy()
    bad_nan[5, 1] = np.nan
    with pytest.raises(ValidationError, match="NaN"):
        hsmm.fit_arrays([good, bad_nan], SMALL, key=0)
    with pytest.raises(ValidationError, match="features"):
        hsmm.fit_arrays([good, rng.normal(size=(30, 4))], SMALL, key=0)
    with pytest.raises(InsufficientDataError, match="min_length"):
        hsmm.fit_arrays([good, good[:2]], SMALL, key=0)
    with pytest.raises(InsufficientDataError):
        hsmm.fit_arrays([], SMALL, key=0)
    with pytest.raises(ValidationError, match=r"\(T, F\)"):
        hsmm.fit_arrays([good[:, 0]], SMALL, key=0)
    with pytest.raises(ValidationError, match="key"):
        hsmm.fit_arrays([good], SMALL, key="seed")


def test_posterior_layout_and_invariants(small_fit):
    seqs, _labels, post = small_fit
    c, d = SMALL.num_chains, SMALL.num_samples
    k = SMALL.max_states
    assert isinstance(post, HSMMPosterior)
    assert post.transition.shape == (c, d, k, k)
    np.testing.assert_allclose(post.transition.sum(-1), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.diagonal(post.transition, axis1=2, axis2=3), 0.0, atol=1e-6)
    assert [s.shape for s in post.state_draws] == [(c, d, x.shape[0]) for x in seqs]
    assert post.log_likelihood.shape == (c, d, len(seqs))
    # reference: renumbered by first appearance
    assert int(post.reference_states[0][0]) == 0
    assert set(post.finishing_states()) <= set(post.used_states)
    assert set(post.start_states()) <= set(post.used_states)


def test_reference_segments_recover_the_planted_change_points(small_fit):
    """The reference's segments start at every planted change point, and each planted state is one reference state.

    Segments of 20 samples and D_max = 12 make the fit bridge each planted segment with a
    one-frame state, so the check is on the planted boundaries and the majority labels, not on
    the number of segments. Bugs it catches: segments cut one frame off (``np.diff`` without
    the +1), the reference taken from a poor draw, and sequences renumbered separately (the same
    planted state then gets different reference labels in the two sequences).
    """
    _seqs, labels, post = small_fit
    mapping: dict[int, set[int]] = {}
    for n, z in enumerate(labels):
        starts = {s.start for s in post.reference if s.demo == n}
        planted_starts = set(np.flatnonzero(np.diff(z)) + 1)
        assert planted_starts <= starts, (n, sorted(planted_starts), sorted(starts))
        r = post.reference_states[n]
        for state in np.unique(z):
            values, counts = np.unique(r[z == state], return_counts=True)
            assert counts.max() >= 0.85 * counts.sum(), (n, state, values, counts)
            mapping.setdefault(int(state), set()).add(int(values[np.argmax(counts)]))
    assert all(len(v) == 1 for v in mapping.values()), mapping  # the same label in every sequence
    assert len({next(iter(v)) for v in mapping.values()}) == 3, mapping  # and three different ones


def test_relabelled_draws_agree_with_reference(small_fit):
    """After relabelling, the draws' labels agree with the reference on most frames, in every chain."""
    # catches: a chain (or a draw) left unpermuted by the relabelling: its labels then agree with the
    # reference at about chance (1/3 here). With D_max = 12 < 20 every planted segment is bridged by
    # another state for a few frames, and chains place their bridges differently: a correctly
    # relabelled chain agrees at 0.80-1.0 (medians 0.82 and 0.95 in one run, 0.9+ in others), so
    # the bounds sit between that and chance, on each chain's median and on the share of draws
    _, _, post = small_fit
    ref = np.concatenate(post.reference_states)
    labels = np.concatenate(post.state_draws, axis=-1)  # (C, D, frames of all sequences)
    agree = np.mean(labels == ref, axis=-1)  # (C, D)
    assert np.all(np.median(agree, axis=1) > 0.7), agree
    assert np.mean(agree > 0.65) >= 0.9, agree


def test_relabel_recovers_a_permutation():
    from bayeskino.hsmm.relabel import match_permutation

    rng = np.random.default_rng(5)
    ref = np.repeat(rng.integers(0, 6, size=30), 7)
    perm = rng.permutation(6)
    inv = np.argsort(perm)
    got = match_permutation(inv[ref], ref, 6)  # labels inv[ref] map back by got[old] = new
    assert np.array_equal(got[inv[ref]], ref)


def test_resume_continues_chains(small_fit, tmp_path):
    from bayeskino import hsmm
    from bayeskino.io import load, save

    seqs, _, post = small_fit
    path = save(post, tmp_path / "post.npz")
    loaded = load(path)
    assert loaded.sampler_state.keys() == post.sampler_state.keys()
    with pytest.warns(HSMMDurationWarning):
        more = hsmm.fit_arrays(seqs, SMALL, key=1, num_samples=5, resume=loaded)
    assert more.state_draws[0].shape[:2] == (SMALL.num_chains, 5)
    # continued from the saved state: the first new draw's parameters are the state's parameters
    np.testing.assert_allclose(
        np.sort(more.emission_mean[:, 0].ravel()),
        np.sort(np.asarray(post.sampler_state["params.mean"]).ravel() * 1.0),
        rtol=1e-5,
        atol=1e-5,
    )


def test_resume_needs_sampler_state(small_fit):
    from bayeskino import hsmm

    seqs, _, post = small_fit
    empty = dataclasses.replace(post, sampler_state={})
    with pytest.raises(ValidationError, match="sampler state"):
        hsmm.fit_arrays(seqs, SMALL, key=1, resume=empty)


def test_to_inference_data(small_fit):
    from bayeskino import hsmm

    _, _, post = small_fit
    idata = hsmm.to_inference_data(post)
    group = idata.posterior
    assert group["log_likelihood"].shape == (SMALL.num_chains, SMALL.num_samples)
    assert group["transition"].shape[2:] == (post.used_states.size, post.used_states.size)
    table = hsmm.summary(post)
    assert {"r_hat", "ess_bulk", "ess_tail"} <= set(table.columns)
    assert "log_likelihood" in table.index


def test_prior_predictive():
    """numpyro Predictive simulates states and data from the model; durations respect D_max."""
    import jax
    import jax.numpy as jnp
    from numpyro.infer import Predictive

    from bayeskino.hsmm.model import hsmm_model

    cfg = HSMMConfig(max_states=3, max_duration=5, emission="diag", duration_rate=0.5)
    lengths = jnp.array([30, 30])
    pred = Predictive(hsmm_model, num_samples=20)(jax.random.key(0), None, lengths, cfg, 2)
    states = np.asarray(pred["states"])
    assert states.shape == (20, 2, 30) and pred["x"].shape == (20, 2, 30, 2)
    for row in states.reshape(-1, 30):
        cut = np.r_[0, np.flatnonzero(np.diff(row)) + 1, 30]
        assert np.all(np.diff(cut)[:-1] <= cfg.max_duration)  # complete segments <= D_max
        assert np.all(row[cut[:-1][1:]] != row[cut[:-1][:-1]])  # no self-transitions


def test_unconverged_fit_warns_with_the_disagreeing_diagnostics(small_fit):
    """Split R-hat above 1.1 on log-likelihood or segment count warns; at or below it, or NaN, does not."""
    import warnings

    from bayeskino.errors import HSMMConvergenceWarning
    from bayeskino.hsmm.fit import RHAT_THRESHOLD, _warn_unconverged

    _, _, post = small_fit

    def with_rhat(ll: float, nseg: float) -> HSMMPosterior:
        diag = {**post.diagnostics, "rhat_log_likelihood": ll, "rhat_num_segments": nseg}
        return dataclasses.replace(post, diagnostics=diag)

    with pytest.warns(HSMMConvergenceWarning, match=r"log_likelihood 1\.50 > 1\.1.*chain"):
        _warn_unconverged(with_rhat(1.5, 1.0))
    with pytest.warns(HSMMConvergenceWarning, match=r"num_segments inf"):
        _warn_unconverged(with_rhat(1.0, float("inf")))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _warn_unconverged(with_rhat(RHAT_THRESHOLD, 1.0))
        _warn_unconverged(with_rhat(float("nan"), float("nan")))


def test_truncated_duration_mass_is_the_tail_beyond_max_duration(small_fit):
    """Poisson tail P(d - 1 >= D_max) by direct summation of the pmf; empty draws are skipped."""
    from scipy.stats import poisson

    from bayeskino.hsmm.fit import truncated_duration_mass

    _, _, post = small_fit
    lam = np.zeros_like(post.duration_params)
    lam[..., 0] = np.array([5.0, 11.0, 30.0, 0.0])  # per state, every draw
    shaped = dataclasses.replace(post, duration_params=lam)
    d_max = post.config.max_duration
    direct = 1.0 - np.array([poisson.pmf(np.arange(d_max), m).sum() for m in (5.0, 11.0, 30.0, 0.0)])
    occ = post.occupied().any(axis=(0, 1))
    np.testing.assert_allclose(truncated_duration_mass(shaped), np.where(occ, direct, 0.0), atol=1e-12)
