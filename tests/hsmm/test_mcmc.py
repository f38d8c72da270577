"""``numpyro.infer.MCMC`` drives the Gibbs kernel (issue 20, item 2).

The kernel's ``sample`` against its private sweep, ``postprocess_fn``'s summary sites, the MCMC fit
against the former block driver (bit-identical draws for the same key), ``get_samples`` /
``get_extra_fields`` shapes, ``print_summary``, and the chain methods.
"""

from __future__ import annotations

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import HSMMConvergenceWarning, HSMMDurationWarning
from tests.hsmm.conftest import SMALL, planted

#: the model and data of tests/hsmm/test_fit.py (conftest.SMALL: one warm-up split-merge move), so that
#: their fit (conftest.small_fit, key 0) is also the MCMC fit the other drivers are compared with
TINY = SMALL


def _data(seed: int = 0, n: int = 2, seg: int = 20) -> list[np.ndarray]:
    """Sequences of 3 planted states (one-hot means, noise 0.3)."""
    return planted(np.random.default_rng(seed), n, seg)[0]


def _kernel(config: HSMMConfig = TINY, **kw):
    from bayeskino.hsmm.gibbs import HSMMGibbs

    xs = _data()
    x = np.stack(xs)
    x = (x - x.reshape(-1, 3).mean(0)) / x.reshape(-1, 3).std(0)
    return HSMMGibbs(jnp.asarray(x, jnp.float32), jnp.full((len(xs),), xs[0].shape[0]), config, **kw), x


def _fit(config: HSMMConfig, **kw):
    from bayeskino import hsmm

    with warnings.catch_warnings():  # segments of 20 samples > max_duration 12; 6 draws: R-hat noise
        warnings.simplefilter("ignore", HSMMDurationWarning)
        warnings.simplefilter("ignore", HSMMConvergenceWarning)
        return hsmm.fit_arrays(_data(), config, key=0, **kw)


def _same(a, b) -> None:
    """Two posteriors hold the same draws, bit for bit."""
    for name in ("transition", "initial", "duration_params", "emission_mean", "emission_cov", "log_likelihood",
                 "log_joint", "num_segments"):  # fmt: skip
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for x, y in zip(a.state_draws, b.state_draws, strict=True):
        np.testing.assert_array_equal(x, y)
    assert a.sampler_state.keys() == b.sampler_state.keys()
    for k in a.sampler_state:
        np.testing.assert_array_equal(a.sampler_state[k], b.sampler_state[k], err_msg=k)


def test_sample_is_one_private_sweep_with_the_same_key():
    kernel, x = _kernel()
    labels = (np.arange(x.shape[1]) // 20 % 3)[None].repeat(x.shape[0], 0)
    state = kernel.init(jax.random.key(5), 0, jnp.asarray(labels), (), {})
    assert bool(state.use_labels) and int(state.iteration) == 0
    step = jax.jit(lambda s: kernel.sample(s, (), {}))
    one = step(state)
    ref = jax.jit(lambda s: kernel._sweep_impl(s, s.labels, s.use_labels))(state)
    for a, b in zip(jax.tree.leaves((one.params, one.draw)), jax.tree.leaves((ref.params, ref.draw)), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(jax.random.key_data(one.rng_key), jax.random.key_data(ref.rng_key))
    assert int(one.iteration) == 1 and not bool(one.use_labels)
    # the first sweep took the starting labels instead of an FFBS draw
    np.testing.assert_array_equal(np.asarray(one.draw.states), labels)
    two = step(one)
    assert int(two.iteration) == 2 and not np.array_equal(np.asarray(two.draw.states), labels)


def test_postprocess_fn_gives_the_summary_sites_of_a_draw():
    from bayeskino.hsmm.gibbs import DRAW_FIELDS

    kernel, x = _kernel()
    state = kernel.init(jax.random.key(1), 0, jnp.zeros(x.shape[:2], jnp.int32), (), {})
    draw = state.draw._replace(
        states=jnp.asarray(np.r_[[0] * 10, [3] * 50][None].repeat(2, 0), jnp.int8),
        log_likelihood=jnp.asarray([-1.5, -2.0]),
        hyper=jnp.asarray([6.0, 5.0, 0.5]),
        offset_var=jnp.asarray(0.25),
    )
    sites = kernel.postprocess_fn((), {})(draw)
    # alpha, gamma and the offsets' variance have hyperpriors (resampled), kappa none (fixed at 0: no site)
    assert set(sites) == {"log_joint", "log_likelihood", "num_segments", "num_states", "alpha", "gamma", "offset_scale"}
    assert int(sites["num_states"]) == 2  # states 0 and 3 label frames
    np.testing.assert_array_equal(np.asarray(sites["log_likelihood"]), [-1.5, -2.0])
    assert (float(sites["alpha"]), float(sites["gamma"])) == (6.0, 5.0)
    assert float(sites["offset_scale"]) == 0.5  # the sd, the square root of the variance drawn
    assert kernel.default_fields == ("draw", *DRAW_FIELDS)


@pytest.fixture(scope="module")
def tiny_fit(small_fit):
    """The MCMC fit ``_fit(TINY)``: test_fit's (one compile of its sweep serves both files)."""
    return small_fit[2]


@pytest.mark.xdist_group("hsmm_fit")  # with test_fit.py, the other user of the shared fit: one worker computes it
def test_mcmc_fit_is_bit_identical_to_the_former_block_driver(tiny_fit):
    new = tiny_fit
    old = _fit(TINY, driver="blocks")
    assert new.diagnostics["split_merge_s"] > 0.0  # the warm-up move ran (inside the kernel)
    for kind in ("merges", "splits", "transfers"):
        assert new.diagnostics[f"split_merge_{kind}"] == old.diagnostics[f"split_merge_{kind}"]
    _same(new, old)


def test_mcmc_fit_with_thinning_and_one_chain_is_bit_identical_to_the_block_driver():
    cfg = dataclasses.replace(TINY, num_chains=1, thinning=2, num_warmup=12, num_samples=3)
    _same(_fit(cfg), _fit(cfg, driver="blocks"))


#: numpyro's run of the kernel below: 21 warm-up sweeps (one move in each chain), 4 draws (print_summary's minimum)
VEC_WARMUP, VEC_SAMPLES = 21, 4


def _chain_labels(t: int, n: int) -> np.ndarray:
    """(2, N, T) starting labels that differ between the two chains."""
    labels = np.zeros((2, n, t), np.int32)
    labels[0, :, t // 3 :] = 1
    labels[1, :, t // 2 :] = 2
    return labels


def _numpyro_run(kernel, x, method: str):
    from numpyro.infer import MCMC

    n, t, _ = x.shape
    mcmc = MCMC(kernel, num_warmup=VEC_WARMUP, num_samples=VEC_SAMPLES, num_chains=2, chain_method=method,
                progress_bar=False)  # fmt: skip
    mcmc.run(jax.random.split(jax.random.key(7), 2), init_params=_chain_labels(t, n))
    return mcmc


@pytest.fixture(scope="module")
def vectorized_run():
    """numpyro's ``"vectorized"`` run of a kernel whose chains seed their own moves, with that kernel and data.

    One compile of its program serves the shape test and the chain-method comparison.
    """
    kernel, x = _kernel(moves_seed=None)
    return kernel, x, _numpyro_run(kernel, x, "vectorized")


@pytest.mark.xdist_group("mcmc_vectorized")  # with the other user of vectorized_run: one worker computes it
def test_get_samples_by_chain_shapes_and_print_summary(vectorized_run, capsys):
    _, x, mcmc = vectorized_run
    n, t, _ = x.shape
    d = VEC_SAMPLES
    s = mcmc.get_samples(group_by_chain=True)
    assert {k: v.shape for k, v in s.items()} == {
        "log_joint": (2, d), "log_likelihood": (2, d, n), "num_segments": (2, d, n), "num_states": (2, d),
        "alpha": (2, d), "gamma": (2, d), "offset_scale": (2, d),
    }  # fmt: skip
    assert mcmc.get_samples()["log_joint"].shape == (2 * d,)
    extra = mcmc.get_extra_fields(group_by_chain=True)
    assert extra["draw.states"].shape == (2, d, n, t)
    assert extra["draw.transition"].shape == (2, d, 4, 4)
    assert extra["draw.cov"].shape == (2, d, 4, 3, 3)
    assert np.all(np.asarray(s["log_likelihood"]) == np.asarray(extra["draw.log_likelihood"]))
    assert np.all(np.asarray(mcmc.last_state.iteration) == VEC_WARMUP + VEC_SAMPLES)
    with warnings.catch_warnings():  # numpyro's ESS of a site constant over 4 draws divides by zero
        warnings.simplefilter("ignore", RuntimeWarning)
        mcmc.print_summary()
    out = capsys.readouterr().out
    assert "log_joint" in out and "num_states" in out and "r_hat" in out
    assert "states" not in out.replace("num_states", "")  # the (N, T) labels are not summarised


@pytest.mark.xdist_group("mcmc_vectorized")
def test_numpyro_chain_methods_agree_for_per_chain_move_seeds(vectorized_run):
    kernel, x, vec = vectorized_run
    seq = _numpyro_run(kernel, x, "sequential")
    (a, la), (b, lb) = ((m.get_extra_fields(group_by_chain=True), m.last_state) for m in (seq, vec))
    assert np.asarray(la.moves).shape == (2, 3) and np.asarray(lb.moves).shape == (2, 3)  # merges, splits, transfers
    # one chain per kernel call vs both chains in one: the same per-chain arithmetic, the same draws
    for k in a:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)
    np.testing.assert_array_equal(np.asarray(la.moves), np.asarray(lb.moves))


@pytest.mark.xdist_group("hsmm_fit")
def test_config_chain_method_vectorized_matches_sequential_to_float_tolerance(tiny_fit):
    seq = tiny_fit
    vec = _fit(dataclasses.replace(TINY, chain_method="vectorized"))
    # vmap batches the sweep's arithmetic: the same labels, parameters within float32 rounding
    for x, y in zip(seq.state_draws, vec.state_draws, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_allclose(vec.emission_cov, seq.emission_cov, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(vec.log_likelihood, seq.log_likelihood, rtol=1e-5, atol=1e-3)
