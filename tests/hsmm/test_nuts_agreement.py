"""Gibbs and NUTS (states summed out by the forward filter) agree within 4 Monte Carlo SEs."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers.hsmm import HSMMConfig


def _mean_mcse(x: np.ndarray) -> tuple[float, float]:
    from numpyro.diagnostics import effective_sample_size

    ess = float(effective_sample_size(np.asarray(x, float)))
    return float(np.mean(x)), float(np.std(x) / np.sqrt(max(ess, 1.0)))


@pytest.mark.slow
@pytest.mark.statistical
# max_duration 12 against segments of 6-9 keeps NUTS fast; the truncation is part of the model both samplers share
@pytest.mark.filterwarnings("ignore::bayeskino.errors.HSMMDurationWarning")
def test_gibbs_and_nuts_agree():
    from bayeskino import hsmm

    rng = np.random.default_rng(3)
    seqs = []
    for _ in range(2):
        z = np.repeat([0, 1, 0, 1], [9, 7, 8, 6])
        seqs.append((np.array([-1.0, 1.0])[z] + 0.6 * rng.normal(size=z.size))[:, None])
    base = dict(
        max_states=2,
        max_duration=12,
        emission="diag",
        duration_shape=3.0,
        duration_rate=0.4,
        alpha=2.0,
        gamma=2.0,
        init_concentration=2.0,
        float64=True,
        demo_offsets=False,  # NUTS has no offsets; coarsening (the rule's ζ) and concentrations as the default
    )
    gibbs = hsmm.fit_arrays(
        seqs, HSMMConfig(**base, num_chains=1, num_warmup=100, num_samples=2000), key=0, standardise=False
    )
    nuts = hsmm.fit_arrays(
        seqs,
        HSMMConfig(**base, num_chains=1, num_warmup=250, num_samples=500, sampler="nuts"),
        key=1,
        standardise=False,
    )
    for name in ("log_likelihood", "num_segments"):
        g = getattr(gibbs, name).sum(-1)
        n = getattr(nuts, name).sum(-1)
        gm, gse = _mean_mcse(g)
        nm, nse = _mean_mcse(n)
        assert abs(gm - nm) < 4.0 * np.hypot(gse, nse), (name, gm, gse, nm, nse)
