"""numba, when it is installed: the decorator of the compiled kernels and the kernel choice.

The compiled kernels (:mod:`bayeskino.robot.kernels`) are plain Python functions decorated with
:func:`njit`. Without numba the decorator returns them unchanged (they still run, slowly, as
Python), and :func:`resolve_kernel` picks the numpy kernels instead, so nothing breaks.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

from bayeskino.errors import ConfigError

try:  # numba is a dependency; the numpy kernels remain the fallback where it cannot be installed
    import numba
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None

__all__ = ["HAVE_NUMBA", "KERNELS", "njit", "resolve_kernel"]

#: Whether numba could be imported.
HAVE_NUMBA = numba is not None

#: The kernel names :func:`resolve_kernel` accepts.
KERNELS = ("compiled", "numpy")

_F = TypeVar("_F", bound=Callable[..., Any])


def njit(fn: _F | None = None, *, inline: bool = False) -> Any:
    """``numba.njit(cache=True, error_model="numpy")`` where numba is installed, else ``fn`` itself.

    ``cache=True`` writes the machine code next to the module (``__pycache__``), so only the
    first process on a machine pays the compilation; ``error_model="numpy"`` makes a division
    by zero give inf or nan, as numpy does, instead of raising. ``inline=True`` (as
    ``@njit(inline=True)``) inlines the function into its callers at numba's level: the small
    helpers of the per-configuration loops then cost no call (no tuple of arrays passed, no
    reference counts).
    """

    def wrap(f: _F) -> _F:
        if numba is None:  # pragma: no cover - exercised only without numba
            return f
        opts = {"inline": "always"} if inline else {}
        return numba.njit(cache=True, nogil=True, error_model="numpy", **opts)(f)  # type: ignore[no-any-return]

    return wrap if fn is None else wrap(fn)


def resolve_kernel(kernel: str | None) -> str:
    """The validity kernel to use: ``kernel``, else ``$BAYESKINO_KERNEL``, else "compiled" when numba is there.

    Args:
        kernel: ``"compiled"`` (numba, per-configuration loops with early exits), ``"numpy"``
            (the vectorised numpy kernels) or None for the default.

    Returns:
        ``"compiled"`` or ``"numpy"`` (``"compiled"`` asked for without numba gives ``"numpy"``).

    Raises:
        ConfigError: an unknown kernel name.
    """
    name = kernel if kernel is not None else os.environ.get("BAYESKINO_KERNEL", "compiled")
    if name not in KERNELS:
        raise ConfigError(f"kernel must be one of {KERNELS} (argument or $BAYESKINO_KERNEL), got {name!r}.")
    return name if HAVE_NUMBA else "numpy"
