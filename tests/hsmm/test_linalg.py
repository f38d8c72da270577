"""The per-matrix LAPACK wrappers: same values as the batched calls, and the AR(2) sampler no longer hangs."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest


def test_wrappers_equal_the_batched_calls() -> None:
    import jax
    import jax.numpy as jnp

    from bayeskino.hsmm import _linalg

    rng = np.random.default_rng(0)
    a = rng.normal(size=(2, 3, 5, 9))
    spd = jnp.asarray(a @ np.swapaxes(a, -1, -2) / 9 + np.eye(5), jnp.float32)  # (2, 3, 5, 5)
    b = jnp.asarray(rng.normal(size=(3, 5, 4)), jnp.float32)  # broadcasts over the leading 2
    chol = _linalg.cholesky(spd)
    np.testing.assert_allclose(chol, jnp.linalg.cholesky(spd), rtol=1e-5, atol=1e-6)
    for trans in (0, 1):
        got = _linalg.solve_triangular(chol, b, lower=True, trans=trans)
        want = jax.scipy.linalg.solve_triangular(chol, jnp.broadcast_to(b, (2, 3, 5, 4)), lower=True, trans=trans)
        assert got.shape == (2, 3, 5, 4)
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(_linalg.solve(spd, b), jnp.linalg.solve(spd, b[None]), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(_linalg.cholesky(spd[0, 0]), jnp.linalg.cholesky(spd[0, 0]), rtol=1e-6)


@pytest.mark.slow
def test_ar2_sampler_with_two_chains_finishes() -> None:
    """jaxlib 0.10's batched LAPACK kernels deadlocked this fit (2 cores: all pool threads idle, forever).

    Run in a subprocess with a time limit, so that a hang fails the test instead of stalling CI;
    it takes ~25 s (compile) when it works.
    """
    code = textwrap.dedent(
        """
        import numpy as np
        from bayeskino import hsmm
        from bayeskino.containers import HSMMConfig
        rng = np.random.default_rng(0)
        seqs = [np.cumsum(rng.normal(size=(200, 14)), 0) * 0.1 for _ in range(3)]
        cfg = HSMMConfig(max_states=20, max_duration=50, num_chains=2, num_warmup=5, num_samples=5, ar_order=2)
        post = hsmm.fit_arrays(seqs, cfg, key=0)
        print("states", post.used_states.size)
        """
    )
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    try:
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        pytest.fail("the AR(2) fit did not finish in 300 s: the batched-LAPACK deadlock of jaxlib 0.10 is back")
    assert out.returncode == 0, out.stderr[-2000:]
    assert "states" in out.stdout
