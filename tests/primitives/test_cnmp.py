"""The CNMP module, its Pyro model, training and conditioning."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pyro
import pytest
import torch
from primitives_helpers import FAST, min_jerk, toy_instances

from bayeskino.containers.primitives import CNMPConfig
from bayeskino.errors import ValidationError
from bayeskino.primitives.cnmp import CNMP, guide, model, phase_encoding, residual_window
from bayeskino.primitives.train import predict_arrays, train


def test_shapes_and_positive_sigma():
    net = CNMP(3, 7, (16,), (16,), 8, phase_features=2, generator=torch.Generator().manual_seed(0))
    obs = torch.randn(3, 4, 5, 8)
    mask = torch.ones(3, 4, 5)
    mask[:, :, 3:] = 0
    mu, sig = net(obs, mask, torch.rand(3, 4, 11))
    assert mu.shape == sig.shape == (3, 4, 11, 7)
    assert torch.all(sig > 0)
    # padding is ignored: changing masked observations changes nothing
    obs2 = obs.clone()
    obs2[:, :, 3:] = 100.0
    q = torch.rand(3, 4, 11)
    torch.testing.assert_close(net(obs2, mask, q)[0], net(obs, mask, q)[0])
    # models are independent: model 0's output does not depend on model 1's input
    obs3 = obs.clone()
    obs3[1] += 1.0
    torch.testing.assert_close(net(obs3, mask, q)[0][0], net(obs, mask, q)[0][0])
    assert phase_encoding(torch.rand(5), 3).shape == (5, 7)
    w = residual_window(torch.tensor([0.0, 0.5, 1.0]), 4.0)
    torch.testing.assert_close(w, torch.tensor([0.0, 1.0, 0.0]))


def test_grid_indexed_queries_match_phase_queries():
    """Training's split first layer on a grid gives the plain forward pass (float32 rounding)."""
    net = CNMP(3, 4, (16,), (16, 16), 8, phase_features=5, generator=torch.Generator().manual_seed(1))
    grid = torch.linspace(0, 1, 50)
    idx = torch.randint(0, 50, (3, 6, 9), generator=torch.Generator().manual_seed(2))
    obs, mask = torch.randn(3, 6, 4, 5), torch.ones(3, 6, 4)
    mu_a, sd_a = net(obs, mask, grid[idx])
    mu_b, sd_b = net(obs, mask, idx, grid=grid)
    torch.testing.assert_close(mu_b, mu_a, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(sd_b, sd_a, rtol=1e-5, atol=1e-6)
    # gradients flow to the same weights
    (mu_b.sum() + sd_b.sum()).backward()
    assert all(p.grad is not None and torch.any(p.grad != 0) for p in net.parameters())


def test_pyro_model_registers_module_and_observes():
    net = CNMP(2, 3, (8,), (8,), 8, generator=torch.Generator().manual_seed(0))
    args = (net, torch.zeros(2, 4, 2, 4), torch.ones(2, 4, 2), torch.rand(2, 4, 6), torch.zeros(2, 4, 6, 3))
    tr = pyro.poutine.trace(model).get_trace(*args, sigma_floor=0.01, window_power=4.0, name="t")
    site = tr.nodes["y"]
    assert site["is_observed"] and site["fn"].event_shape == (3,)
    assert site["fn"].batch_shape == (2, 4, 6)
    assert any(k.startswith("t$$$encoder") for k in tr.nodes if tr.nodes[k]["type"] == "param")
    gtr = pyro.poutine.trace(guide).get_trace(*args, sigma_floor=0.01, window_power=4.0, name="t")
    assert [n for n in gtr.nodes if gtr.nodes[n]["type"] == "sample"] == []
    pyro.clear_param_store()


@pytest.fixture(scope="module")
def toy_model():
    inst = toy_instances(8, seed=1, joints=3)
    return train({0: inst[:6]}, FAST, seed=0, verification={0: inst[6:]}), inst


def test_the_window_not_the_pin_makes_the_ends_exact_for_any_network():
    """Off the pinned grid ends the mean starts at 0 and ends at the endpoint whatever the weights.

    ``predict_arrays`` overwrites the grid's first and last points with 0 and the endpoint, so a
    trained model checked there proves nothing. Here an (almost) untrained network with inflated
    weights carries a large residual in the middle, and the queries 1e-6 from the ends are not
    pinned: only s(t) and the window w(t) can bring the mean to its ends. Bugs it catches: a window
    not 0 at t = 1 (e.g. 1 - |1 - t|^p), a minimum-jerk profile with s(1) != 1 (a wrong
    coefficient), the endpoint read from the wrong context row or unscaled by obs/target scale.
    """
    inst = toy_instances(8, seed=1, joints=3)
    trained = train({0: inst[:6]}, replace(FAST, steps=2, eval_every=1), seed=0)
    with torch.no_grad():
        for p in trained.net.parameters():
            p.mul_(3.0)
    ends = np.random.default_rng(3).uniform(-1, 1, (10, 3))
    ctx = [np.array([[0.5, *(0.3 - e)], [1.0, *e]]) for e in ends]  # the endpoint is not the first row
    q = np.array([1e-6, 0.5, 1 - 1e-6])
    mean, std = predict_arrays(trained, [0] * 10, ctx, query=q)
    residual = np.abs(mean[:, 1] - ends * min_jerk(0.5)).max()
    assert residual > 0.05  # the network does contribute in the middle
    assert np.abs(mean[:, 0]).max() < 1e-4 * residual
    assert np.abs(mean[:, -1] - ends).max() < 1e-4 * residual
    assert np.all(std > 0)


def test_learns_the_shape_beyond_the_line(toy_model):
    trained, _inst = toy_model
    test = toy_instances(10, seed=99, joints=3)
    mean, _ = predict_arrays(trained, [0] * 10, [np.array([[1.0, *i.dq[-1]]]) for i in test])
    y = np.stack([i.dq for i in test])
    line = np.stack([i.dq[-1] * min_jerk(i.phase)[:, None] for i in test])
    rmse = np.sqrt(np.mean((y - mean) ** 2))
    rmse_line = np.sqrt(np.mean((y - line) ** 2))
    assert rmse < 0.5 * rmse_line, (rmse, rmse_line)


def test_same_seed_same_weights():
    inst = toy_instances(4, seed=2, joints=2)
    cfg = replace(FAST, steps=20)
    a = train({0: inst}, cfg, seed=5)
    b = train({0: inst}, cfg, seed=5)
    c = train({0: inst}, cfg, seed=6)
    wa, wb, wc = a.weights(0), b.weights(0), c.weights(0)
    assert all(np.array_equal(wa[k], wb[k]) for k in wa)
    assert not all(np.array_equal(wa[k], wc[k]) for k in wa)
    assert len(pyro.get_param_store().keys()) == 0  # training leaves Pyro's global store clean


def test_early_stop_keeps_the_weights_of_the_full_run_up_to_the_stop():
    """With patience, training stops once verification NLL stalls; the result is the same as
    training for that many steps without early stopping (same seed, same batch stream)."""
    inst = toy_instances(8, seed=4, joints=2)
    groups, verify = {0: inst[:3], 1: inst[3:6]}, {0: inst[6:7], 1: inst[7:]}
    cfg = replace(FAST, steps=1000, eval_every=20, patience=2)
    early = train(groups, cfg, seed=3, verification=verify)
    run = int(early.report["steps_run"])
    assert run < 1000 and early.history.shape == (run,)
    assert max(early.report["0/best_step"], early.report["1/best_step"]) == run - 2 * 20
    full = train(groups, replace(cfg, steps=run, patience=0), seed=3, verification=verify)
    wa, wb = early.weights(1), full.weights(1)
    assert all(np.array_equal(wa[k], wb[k]) for k in wa)
    with pytest.raises(Exception, match="patience"):
        replace(cfg, patience=-1)


def test_training_runs_on_one_thread_and_restores_the_count():
    inst = toy_instances(3, seed=2, joints=2)
    old = torch.get_num_threads()
    seen = []
    hook = torch.nn.modules.module.register_module_forward_hook(lambda *_: seen.append(torch.get_num_threads()))
    try:
        torch.set_num_threads(2)
        train({0: inst}, replace(FAST, steps=3), seed=0)
        assert torch.get_num_threads() == 2
    finally:
        hook.remove()
        torch.set_num_threads(old)
    assert seen and set(seen) == {1}


def test_train_rejects_bad_input():
    inst = toy_instances(3, seed=0, joints=2)
    with pytest.raises(ValidationError, match="num_phase"):
        train({0: inst}, replace(FAST, num_phase=50), seed=0)
    other = toy_instances(3, seed=0, joints=3, state=1)
    with pytest.raises(ValidationError, match="mismatched joint counts"):
        train({0: inst, 1: other}, FAST, seed=0)
    with pytest.raises(ValidationError, match="common phase grid"):
        train({0: inst + toy_instances(1, seed=0, joints=2, num_phase=59)}, replace(FAST, num_phase=60), seed=0)


def test_predict_rejects_bad_context(toy_model):
    trained, _ = toy_model
    with pytest.raises(ValidationError, match="exactly one observation at phase 1"):
        predict_arrays(trained, [0], [np.array([[0.5, 0.1, 0.1, 0.1]])])
    with pytest.raises(ValidationError, match="1 \\+ J"):
        predict_arrays(trained, [0], [np.array([[1.0, 0.1]])])
    with pytest.raises(ValidationError, match="NaN"):
        predict_arrays(trained, [0], [np.array([[1.0, np.nan, 0, 0]])])


def test_config_validation():
    from bayeskino.errors import ConfigError

    for bad in ({"min_instances": 1}, {"sigma_floor": -1.0}, {"calibration": "x"}, {"num_phase": 2}):
        with pytest.raises(ConfigError):
            CNMPConfig(**bad)
