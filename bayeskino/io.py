"""Atomic save and load of any bayeskino container.

An artifact is one ``.npz`` file: every array of the container (recursively through nested
containers, tuples and mappings) is a member, and the member ``__header__`` holds a JSON
header with the format name, the schema version, the container type and the structure that
says where each array goes. Writing goes to a temporary file in the same folder, is flushed
to disk and then renamed over the target, so a crash never leaves a half-written artifact
under the final name. A truncated, corrupt or other-version file raises
:class:`~bayeskino.errors.ArtifactError`.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import importlib
import json
import math
import os
import tempfile
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bayeskino.errors import ArtifactError

__all__ = ["SCHEMA_VERSION", "content_hash", "load", "save", "to_bytes_header"]

#: Version of the artifact layout. Bump when a container's fields change incompatibly.
SCHEMA_VERSION = 1
_FORMAT = "bayeskino-artifact"
_HEADER = "__header__"


def _encode(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    if value is None:
        return {"t": "none"}
    if isinstance(value, enum.Enum):
        cls = type(value)
        return {"t": "enum", "c": f"{cls.__module__}:{cls.__qualname__}", "v": value.value}
    if isinstance(value, bool | np.bool_):
        return {"t": "py", "v": bool(value)}
    if isinstance(value, int | np.integer):
        return {"t": "py", "v": int(value)}
    if isinstance(value, float | np.floating):
        v = float(value)
        return {"t": "float", "v": repr(v)} if not math.isfinite(v) else {"t": "py", "v": v}
    if isinstance(value, str):
        return {"t": "py", "v": value}
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            raise ArtifactError("cannot save object arrays; convert them to numeric arrays first.")
        key = f"a{len(arrays)}"
        arrays[key] = np.ascontiguousarray(value)
        return {"t": "arr", "k": key}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls = type(value)
        fields = {f.name: _encode(getattr(value, f.name), arrays) for f in dataclasses.fields(value) if f.init}
        return {"t": "dc", "c": f"{cls.__module__}:{cls.__qualname__}", "f": fields}
    if isinstance(value, tuple | list):
        return {"t": "tuple" if isinstance(value, tuple) else "list", "v": [_encode(v, arrays) for v in value]}
    if isinstance(value, Mapping):
        keys = list(value.keys())
        if not all(isinstance(k, str | int) for k in keys):
            raise ArtifactError("mapping keys must be str or int to be saved.")
        return {"t": "map", "k": keys, "v": [_encode(value[k], arrays) for k in keys]}
    raise ArtifactError(f"cannot save a value of type {type(value).__name__}; containers hold numpy and scalars.")


def _resolve(qualname: str) -> Any:
    module, _, name = qualname.partition(":")
    if not module.startswith("bayeskino"):
        raise ArtifactError(f"artifact refers to type {qualname!r} outside bayeskino; refusing to load it.")
    try:
        obj: Any = importlib.import_module(module)
        for part in name.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise ArtifactError(
            f"artifact refers to unknown type {qualname!r}; was it written by another version?"
        ) from exc
    return obj


def _decode(node: Any, arrays: Mapping[str, np.ndarray]) -> Any:
    t = node["t"]
    if t == "none":
        return None
    if t == "py":
        return node["v"]
    if t == "float":
        return float(node["v"])
    if t == "arr":
        return arrays[node["k"]]
    if t == "enum":
        return _resolve(node["c"])(node["v"])
    if t == "tuple":
        return tuple(_decode(v, arrays) for v in node["v"])
    if t == "list":
        return [_decode(v, arrays) for v in node["v"]]
    if t == "map":
        return {k: _decode(v, arrays) for k, v in zip(node["k"], node["v"], strict=True)}
    if t == "dc":
        cls = _resolve(node["c"])
        return cls(**{k: _decode(v, arrays) for k, v in node["f"].items()})
    raise ArtifactError(f"unknown node type {t!r} in artifact header.")


def to_bytes_header(obj: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Encode ``obj`` into (JSON-able header, arrays) without writing anything."""
    arrays: dict[str, np.ndarray] = {}
    root = _encode(obj, arrays)
    header = {
        "format": _FORMAT,
        "schema_version": SCHEMA_VERSION,
        "type": type(obj).__qualname__,
        "root": root,
    }
    return header, arrays


def content_hash(obj: Any) -> str:
    """SHA-256 hex digest of a container's content (structure and array bytes).

    Equal containers hash equal; used by the pipeline to cache stages by their inputs.
    """
    header, arrays = to_bytes_header(obj)
    h = hashlib.sha256(json.dumps(header, sort_keys=True).encode())
    for k in sorted(arrays):
        a = arrays[k]
        h.update(f"{k}{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save(obj: Any, path: str | os.PathLike[str]) -> Path:
    """Save a container atomically as ``.npz`` (arrays + JSON header).

    Args:
        obj: any bayeskino container (frozen dataclass of arrays, scalars, nested containers).
        path: target file; its folder must exist and be writable.

    Returns:
        The path written.

    Raises:
        ArtifactError: the value cannot be saved or the folder is not writable.
    """
    path = Path(path)
    header, arrays = to_bytes_header(obj)
    blob = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ArtifactError(f"cannot save to {path}: folder {folder} does not exist; create it first.")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise ArtifactError(f"cannot save to {path}: folder {folder} is not writable ({exc}).") from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **{_HEADER: blob}, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError):
            raise ArtifactError(f"cannot save to {path}: {exc}; nothing was written.") from exc
        raise
    return path


def load(path: str | os.PathLike[str], expected_type: type | None = None) -> Any:
    """Load a container saved by :func:`save`.

    Args:
        path: the ``.npz`` artifact.
        expected_type: if given, raise unless the loaded value is an instance of it.

    Raises:
        ArtifactError: missing, truncated, corrupt, not a bayeskino artifact, another schema
            version, or not of ``expected_type``.
    """
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: no such artifact; run the stage that writes it first.")
    try:
        # Open the file ourselves: np.load leaks its handle when the zip is corrupt.
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as npz:
            if _HEADER not in npz.files:
                raise ArtifactError(
                    f"{path}: not a bayeskino artifact (no header); was it written by bayeskino.io.save?"
                )
            header = json.loads(npz[_HEADER].tobytes().decode("utf-8"))
            if not isinstance(header, dict) or header.get("format") != _FORMAT:
                fmt = header.get("format") if isinstance(header, dict) else type(header).__name__
                raise ArtifactError(f"{path}: not a bayeskino artifact (format {fmt!r}).")
            version = header.get("schema_version")
            if version != SCHEMA_VERSION:
                raise ArtifactError(
                    f"{path}: schema version {version} but this bayeskino reads version {SCHEMA_VERSION}; "
                    "re-create the artifact with this version (e.g. rerun with --force)."
                )
            arrays = {k: npz[k] for k in npz.files if k != _HEADER}
    except ArtifactError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, OSError, KeyError, UnicodeDecodeError) as exc:
        raise ArtifactError(
            f"{path}: truncated or corrupt artifact ({type(exc).__name__}: {exc}); delete and re-create it."
        ) from exc
    try:
        obj = _decode(header["root"], arrays)
    except ArtifactError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        # Fields or arrays that do not fit the container: another version or a damaged header.
        raise ArtifactError(
            f"{path}: the artifact does not fit its container type ({type(exc).__name__}: {exc}); "
            "was it written by another bayeskino version? Re-create it."
        ) from exc
    if expected_type is not None and not isinstance(obj, expected_type):
        raise ArtifactError(f"{path}: holds a {type(obj).__name__}, expected {expected_type.__name__}.")
    return obj
