"""Small helpers used by every container's ``__post_init__`` (numpy only)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from bayeskino.errors import ValidationError


def frozen_array(
    obj: object,
    name: str,
    value: Any,
    *,
    ndim: int | None = None,
    shape: tuple[int | None, ...] | None = None,
    dtype: type | str = np.float64,
    finite: bool = True,
) -> np.ndarray:
    """Copy ``value`` to a read-only array of ``dtype``, check it and store it on ``obj``.

    Args:
        obj: the (frozen) dataclass instance being validated.
        name: field name, used in error messages and as the attribute to set.
        value: array-like input.
        ndim: required number of dimensions, or None.
        shape: required shape; ``None`` entries match any size.
        dtype: target dtype (float64 by default; int arrays become int64).
        finite: reject NaN and inf (floating arrays only).

    Returns:
        The stored read-only array.
    """
    cls = type(obj).__name__
    try:
        arr = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{cls}.{name}: cannot convert to a {np.dtype(dtype)} array ({exc}).") from exc
    if ndim is not None and arr.ndim != ndim:
        raise ValidationError(f"{cls}.{name}: expected {ndim} dimensions, got shape {arr.shape}.")
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)):
            want = tuple("*" if s is None else s for s in shape)
            raise ValidationError(f"{cls}.{name}: expected shape {want}, got {arr.shape}.")
    if finite and np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValidationError(
            f"{cls}.{name}: contains NaN or inf (first at index {tuple(int(i) for i in bad)}); "
            "clean or interpolate the data first."
        )
    arr.setflags(write=False)
    object.__setattr__(obj, name, arr)
    return arr


class FrozenDict(dict):
    """A read-only ``dict`` that still pickles (``MappingProxyType`` does not), for worker processes."""

    __slots__ = ()

    def _readonly(self, *args: object, **kwargs: object) -> None:
        raise TypeError("this mapping belongs to a frozen container and is read-only")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _readonly  # type: ignore[assignment]
    __ior__ = _readonly  # type: ignore[assignment]

    def __reduce__(self) -> tuple[type, tuple[dict]]:
        return (FrozenDict, (dict(self),))

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted(self.items(), key=lambda kv: str(kv[0]))))


def frozen_mapping(obj: object, name: str, value: Mapping[str, Any]) -> Mapping[str, Any]:
    """Store a read-only copy of a ``str``-keyed mapping on ``obj`` (arrays made read-only)."""
    out: dict[str, Any] = {}
    for k, v in dict(value).items():
        if not isinstance(k, str):
            raise ValidationError(f"{type(obj).__name__}.{name}: keys must be str, got {k!r}.")
        if isinstance(v, np.ndarray):
            v = np.array(v, copy=True)
            v.setflags(write=False)
        out[k] = v
    frozen = FrozenDict(out)
    object.__setattr__(obj, name, frozen)
    return frozen


def check(cond: bool, obj: object, message: str) -> None:
    """Raise :class:`ValidationError` prefixed with the container name when ``cond`` is false."""
    if not cond:
        raise ValidationError(f"{type(obj).__name__}: {message}")
