"""Import hygiene: `import bayeskino` loads only numpy; the layer contracts hold."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

HEAVY = ("jax", "jaxlib", "numpyro", "torch", "pyro", "pytorch_kinematics", "arviz", "mujoco", "matplotlib", "trimesh")


@pytest.mark.parametrize(
    "module",
    [
        "bayeskino",
        "bayeskino.demos",
        "bayeskino.planning",
        "bayeskino.timing",
        "bayeskino.kinematics",
        "bayeskino.scenes",
    ],
)
def test_numpy_only_modules_load_no_framework(module: str) -> None:
    code = (
        f"import sys, importlib; importlib.import_module({module!r}); "
        f"heavy = [m for m in {HEAVY!r} if m in sys.modules]; print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{module} imported {out.stdout.strip()}"


def test_import_linter_contracts() -> None:
    exe = shutil.which("lint-imports")
    if exe is None:
        pytest.skip("import-linter not installed")
    out = subprocess.run([exe], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
