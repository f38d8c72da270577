"""Fixtures of the HSMM tests: tiny random models in float64 numpy."""

from __future__ import annotations

import numpy as np
import pytest


def tiny_model(rng: np.random.Generator, t: int, num_states: int, d_max: int, *, zero_diag: bool = True):
    """Random (log_pi, log_a, log_dur, log_surv, ll) for an HSMM; log_surv from the pmf."""
    a = rng.dirichlet(np.ones(num_states), size=num_states)
    if zero_diag:
        np.fill_diagonal(a, 0.0)
        a /= a.sum(1, keepdims=True)
    pi = rng.dirichlet(np.ones(num_states))
    dur = rng.dirichlet(np.ones(d_max), size=num_states)
    surv = np.cumsum(dur[:, ::-1], 1)[:, ::-1]
    ll = rng.normal(size=(t, num_states)) * 2.0
    with np.errstate(divide="ignore"):
        return np.log(pi), np.log(a), np.log(dur), np.log(surv), ll


@pytest.fixture
def x64():
    """Run the test body with JAX in float64."""
    import jax

    with jax.enable_x64(True):
        yield
