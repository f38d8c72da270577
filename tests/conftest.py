"""Test configuration: CPU JAX, one torch thread, seeded fixtures."""

from __future__ import annotations

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
# XLA's compiles dominate the JAX tests' time on a 2-core CI machine: one persistent compilation
# cache for every test process and the notebook kernels they start (they inherit the environment).
# (LLVM's --xla_backend_optimization_level=0 halves the compiles but gives NaN gradients in the
# NumPyro HSMM marginal on jax 0.10 / CPU: not used.)
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".pytest_cache", "jax")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
# LLVM's expensive optimisation passes off: XLA's CPU compiles of the Gibbs sweep take about 30 % less
# (test_mcmc's private-sweep test, cold cache: 61 -> 42 s); the numerics are unchanged (no fast-math),
# every test passes with it. Appended to a user's own XLA_FLAGS, never replacing them.
os.environ["XLA_FLAGS"] = " ".join(
    dict.fromkeys([*os.environ.get("XLA_FLAGS", "").split(), "--xla_llvm_disable_expensive_passes=true"])
)
# MuJoCo picks its OpenGL backend when it is first imported: use EGL (Mesa's software
# renderer, headless) where libEGL exists, so every test process renders the same way.
import ctypes.util

if ctypes.util.find_library("EGL"):
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np
import pytest


def pytest_configure(config: pytest.Config) -> None:
    try:  # only if torch is already importable; never import it for numpy-only tests' sake
        import importlib.util

        if importlib.util.find_spec("torch") is not None:
            import torch

            torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded numpy generator."""
    return np.random.default_rng(12345)
