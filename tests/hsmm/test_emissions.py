"""The emission-family registry of the Gibbs kernel: each config gets its family, a new family plugs in."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers.hsmm import HSMMConfig


@pytest.mark.parametrize(
    ("kwargs", "family"),
    [
        ({}, "GaussianEmission"),
        ({"emission": "diag"}, "GaussianEmission"),
        ({"ar_order": 1}, "AREmission"),
        ({"ar_order": 2, "emission": "diag"}, "AREmission"),
        ({"ar_order": 1, "ar_structure": "paired", "emission": "diag"}, "PairedAREmission"),
        ({"ar_order": 1, "ar_structure": "located", "emission": "diag"}, "LocatedAREmission"),
        ({"emission": "segmental", "float64": True}, "SegmentalEmission"),
    ],
)
def test_each_config_gets_its_emission_family(kwargs, family):
    # Catches a registry order that lets a broader family shadow a narrower one (e.g. the full AR
    # taking the paired configs, or the Gaussian taking segmental ones).
    import jax.numpy as jnp

    from bayeskino.hsmm import emissions

    cfg = HSMMConfig(max_states=3, max_duration=10, coarsening=1.0, **kwargs)
    x = jnp.asarray(np.random.default_rng(0).normal(size=(1, 30, 4)), jnp.float32)
    model = emissions.emission_model(x, jnp.asarray([30], jnp.int32), cfg, zeta=1.0, offsets=False)
    assert type(model).__name__ == family


def test_a_registered_family_is_used_by_the_kernel(monkeypatch):
    # Catches a kernel that still switches on config names instead of asking the registry: a new
    # family registered first must supply the kernel's densities, statistics and evidence.
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm import emissions
    from bayeskino.hsmm.emissions.gaussian import GaussianEmission
    from bayeskino.hsmm.gibbs import HSMMGibbs

    class Shifted(GaussianEmission):
        name = "shifted"

        @classmethod
        def applies(cls, config: HSMMConfig) -> bool:
            return True

        def log_likelihoods(self, params):
            return super().log_likelihoods(params) - 1.0

        def collapsed(self, count, sx, sxx):
            return super().collapsed(count, sx, sxx) + 2.0

    monkeypatch.setattr(emissions, "EMISSIONS", (Shifted, *emissions.EMISSIONS))
    cfg = HSMMConfig(max_states=3, max_duration=10, coarsening=1.0)
    x = jnp.asarray(np.random.default_rng(0).normal(size=(1, 30, 2)), jnp.float32)
    kernel = HSMMGibbs(x, jnp.asarray([30]), cfg)
    assert isinstance(kernel.emission, Shifted)
    params = kernel._prior_params(jax.random.key(0))
    base = GaussianEmission(x, kernel.lengths, cfg, zeta=1.0, offsets=False)
    np.testing.assert_allclose(kernel.emission_log_likelihoods(params), base.log_likelihoods(params) - 1.0)
    stats = kernel._emission_stats(jnp.zeros((1, 30), jnp.int32))
    np.testing.assert_allclose(kernel._collapsed_emission(*stats), base.collapsed(*stats) + 2.0, rtol=1e-6)
