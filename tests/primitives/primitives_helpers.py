"""Helpers shared by the primitives tests (imported by name: tests/ is not a package)."""

from __future__ import annotations

import numpy as np

from bayeskino.containers.primitives import CNMPConfig, PrimitiveInstance

#: Small, fast settings for tests (the defaults are for real use).
FAST = CNMPConfig(
    encoder_widths=(32, 32),
    decoder_widths=(32, 32),
    latent_size=32,
    num_phase=60,
    steps=300,
    batch_size=8,
    num_targets=16,
    phase_features=4,
    eval_every=25,
)


def min_jerk(t: np.ndarray) -> np.ndarray:
    return t**3 * (10 - 15 * t + 6 * t**2)


def toy_instances(
    n: int, *, seed: int, state: int = 0, num_phase: int = 60, joints: int = 3, bump: float = 0.3, spread: float = 0.05
) -> list[PrimitiveInstance]:
    """Instances Δθ = e·s(t) + b·sin(πt) with a common bump b₀ plus small per-instance variation.

    The best mean given the endpoint is e·s(t) + b₀ sin(πt), so a CNMP must beat the
    minimum-jerk line on it.
    """
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, num_phase)
    b0 = bump * np.linspace(1.0, -0.5, joints)
    out = []
    for i in range(n):
        e = rng.uniform(-0.8, 0.8, joints)
        b = b0 + rng.normal(0, spread, joints)
        dq = e * min_jerk(t)[:, None] + b * np.sin(np.pi * t)[:, None]
        out.append(
            PrimitiveInstance(
                state=state, demo=i, start=0, stop=num_phase, phase=t, dq=dq, q0=np.zeros(joints), duration=2.0
            )
        )
    return out
