"""Emission families of the Gibbs kernel, one module each, and their registry.

:data:`EMISSIONS` lists the families in the order they are tried; :func:`emission_model` builds
the first whose ``applies(config)`` holds. A new family is one new module with an
:class:`~bayeskino.hsmm.emissions.base.AbstractEmission` subclass plus one entry here.
"""

from __future__ import annotations

import jax

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ConfigError
from bayeskino.hsmm.emissions.ar import AREmission
from bayeskino.hsmm.emissions.base import AbstractEmission
from bayeskino.hsmm.emissions.gaussian import GaussianEmission
from bayeskino.hsmm.emissions.paired import LocatedAREmission, PairedAREmission
from bayeskino.hsmm.emissions.segmental import SegmentalEmission
from bayeskino.hsmm.emissions.segmental_ar2 import SegmentalAR2Emission

__all__ = [
    "EMISSIONS",
    "AREmission",
    "AbstractEmission",
    "GaussianEmission",
    "LocatedAREmission",
    "PairedAREmission",
    "SegmentalAR2Emission",
    "SegmentalEmission",
    "emission_model",
]

#: The registered families, tried in order.
EMISSIONS: tuple[type[AbstractEmission], ...] = (
    SegmentalAR2Emission,
    SegmentalEmission,
    PairedAREmission,
    LocatedAREmission,
    AREmission,
    GaussianEmission,
)


def emission_model(
    x: jax.Array, lengths: jax.Array, config: HSMMConfig, *, zeta: float, offsets: bool
) -> AbstractEmission:
    """The emission family ``config`` asks for, built on (N, T, F) ``x`` and (N,) ``lengths``.

    Raises:
        ConfigError: no registered family applies to ``config``.
    """
    for cls in EMISSIONS:
        if cls.applies(config):
            return cls(x, lengths, config, zeta=zeta, offsets=offsets)
    raise ConfigError(
        f"no emission family for emission={config.emission!r}, ar_order={config.ar_order}, "
        f"ar_structure={config.ar_structure!r}; registered: {', '.join(c.name for c in EMISSIONS)}."
    )
