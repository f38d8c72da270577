"""The stage cache of ``bayeskino run``: which code each stage runs, the keys, the artifacts on disk.

Every stage's output is saved through :mod:`bayeskino.io` under a name that carries a hash of the
stage's inputs and configuration and of the code that computes it (:data:`STAGE_SOURCES`: the
package version and a hash of the stage's source files; :data:`STAGE_LIBRARIES`: the framework
versions). :class:`StageCache` loads a finished stage or computes and saves it atomically, with a
provenance file beside it (:class:`StageRecord`). :mod:`bayeskino.pipeline` decides the keys of its
stages (``stage_keys``) and calls the cache.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from bayeskino.errors import ArtifactError, ConfigError
from bayeskino.io import load, save
from bayeskino.report import _config_json

__all__ = [
    "STAGE_LIBRARIES",
    "STAGE_SOURCES",
    "StageCache",
    "StageRecord",
    "cache_key",
    "check_writable",
    "read_meta",
    "stage_code_hashes",
    "stage_key",
]

T = TypeVar("T")

#: The bayeskino source each cached stage's computation reads, relative to the package folder
#: (a folder stands for every ``.py`` file under it). A stage's key hashes these files and the
#: package version, so an edit of any of them recomputes that stage, and the stages after it
#: through their keys, which contain the upstream stage's key. Every list is the stage's own
#: package(s), the containers it reads and writes, and what they import (``tests/test_stage_cache.py``
#: checks that the lists cover the stages' static imports). Left out of every list:
#: ``errors.py``, ``interfaces.py`` (messages and protocols; its one computation, ``densify``, is
#: in the trials' list), ``io.py`` (an artifact
#: whose format changed fails to load and is recomputed) and ``report.py``, ``figures.py``,
#: ``viz/``, ``cli/`` (they read the stages' results, never write them). ``pipeline.py`` passes
#: the hsmm and library stages only arguments that are in their keys, so it is in the trials'
#: list alone (the trials' set-up, goals and start posture, is computed here).
STAGE_SOURCES: dict[str, tuple[str, ...]] = {
    # the built-in synthetic demonstrations: the generator, the arm (FK/IK for the task points)
    "demos": (
        "demos/", "kinematics/", "assets/gen3.urdf",
        "containers/demos.py", "containers/robot.py", "containers/_validate.py",
    ),
    # one HSMM fit per slice: the sampler, the slice arrays it reads, the posterior it writes
    "hsmm": ("hsmm/", "containers/demos.py", "containers/hsmm.py", "containers/_validate.py"),
    # instances, CNMP training, variants and scores (and the ground-truth segmentation of --segmentation truth)
    "library": (
        "primitives/", "containers/demos.py", "containers/hsmm.py", "containers/primitives.py",
        "containers/_validate.py",
    ),
    # sample spaces, Algorithm 1 and the baselines, collision checking, timing, the trials
    "trials": (
        "evaluation/", "planning/", "robot/", "timing.py", "scenes.py", "kinematics/", "assets/gen3.urdf",
        "demos/task.py", "containers/", "pipeline.py", "interfaces.py",
    ),
}  # fmt: skip

#: The third-party distributions whose versions key each stage as well (a JAX or torch upgrade
#: changes the random streams and the floating-point results as surely as an edit does).
STAGE_LIBRARIES: dict[str, tuple[str, ...]] = {
    "demos": ("numpy", "scipy"),
    "hsmm": ("numpy", "jax", "jaxlib", "numpyro"),
    "library": ("numpy", "torch", "pyro-ppl"),
    "trials": ("numpy", "scipy", "torch", "pytorch-kinematics"),
}


def _package_root() -> Path:
    return Path(__file__).resolve().parent


def _source_files(stage: str, root: Path) -> list[Path]:
    """The files of ``STAGE_SOURCES[stage]`` under ``root``, sorted; a missing entry raises ConfigError."""
    files: set[Path] = set()
    for entry in STAGE_SOURCES[stage]:
        path = root / entry
        if entry.endswith("/") and path.is_dir():
            files.update(p for p in path.rglob("*.py") if "__pycache__" not in p.parts)
        elif path.is_file():
            files.add(path)
        else:
            raise ConfigError(
                f"STAGE_SOURCES[{stage!r}] names {entry!r}, which is not in {root}; a module moved: update the "
                "list in bayeskino/stage_cache.py so that the stage cache sees edits of it."
            )
    return sorted(files)


def _library_versions(stage: str) -> dict[str, str]:
    import importlib.metadata as md

    out = {}
    for name in STAGE_LIBRARIES[stage]:
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "not installed"
    return out


def stage_code_hashes(source_root: str | os.PathLike[str] | None = None) -> dict[str, str]:
    """Per cached stage, a hash of the code that computes it.

    Args:
        source_root: the ``bayeskino`` package folder to read (default: the imported package's);
            tests point it at an edited copy.

    Returns:
        Stage kind (``demos``, ``hsmm``, ``library``, ``trials``) -> 16 hex digits: SHA-256 of the
        package version, the versions of :data:`STAGE_LIBRARIES` and the paths and bytes of the
        files of :data:`STAGE_SOURCES`.

    Raises:
        ConfigError: a file of :data:`STAGE_SOURCES` does not exist under ``source_root``.
    """
    from bayeskino import __version__

    root = Path(source_root) if source_root is not None else _package_root()
    out = {}
    for stage in STAGE_SOURCES:
        h = hashlib.sha256(f"bayeskino {__version__}\n".encode())
        h.update(json.dumps(_library_versions(stage), sort_keys=True).encode())
        for path in _source_files(stage, root):
            h.update(b"\0" + path.relative_to(root).as_posix().encode() + b"\0")
            h.update(path.read_bytes())
        out[stage] = h.hexdigest()[:16]
    return out


def cache_key(stages: tuple[str, ...], *parts: Any, source_root: str | os.PathLike[str] | None = None) -> str:
    """A cache key for a computation outside :func:`run` (figure scripts, notebooks) done by stages' code.

    Args:
        stages: the stage kinds whose code the computation runs (keys of :data:`STAGE_SOURCES`).
        parts: its inputs and settings (configs, seeds, content hashes), hashed as in the stage keys.
        source_root: as in :func:`stage_code_hashes`.

    Returns:
        16 hex digits that change with ``parts``, the package version and the stages' source.
    """
    code = stage_code_hashes(source_root)
    return stage_key("cache", [code[s] for s in stages], *parts)


@dataclass(frozen=True, slots=True)
class StageRecord:
    """Where one cached stage's artifact came from (the report's *Stages* table).

    Attributes:
        label: the stage (``demos``, ``hsmm-<slice>``, ``library-<slice>``, ``trials``).
        key: its cache key (:func:`bayeskino.pipeline.stage_keys`); the artifact is ``<label>-<key>.npz``.
        reused: loaded from the cache (True) or computed by this run (False).
        code_hash: :func:`stage_code_hashes` of the code that computed it.
        version: the bayeskino version that computed it.
        computed_at: when it was computed (ISO 8601, UTC); ``"unknown"`` for an artifact
            whose provenance file is missing.
    """

    label: str
    key: str
    reused: bool
    code_hash: str
    version: str
    computed_at: str


def stage_key(*parts: Any) -> str:
    """16 hex digits of SHA-256 over the JSON of ``parts`` (configs as their fields): a stage's cache key."""
    return hashlib.sha256(json.dumps(_config_json(list(parts)), sort_keys=True, default=str).encode()).hexdigest()[:16]


class StageCache:
    """Cache of stage artifacts in ``run_dir/stages`` keyed by :func:`bayeskino.pipeline.stage_keys`.

    Each artifact ``<label>-<key>.npz`` has a provenance file ``<label>-<key>.json`` beside it:
    the code hash and version that computed it, when, and in how many seconds.

    Args:
        stage_dir: the folder of the artifacts (made if missing).
        force: recompute every stage (``bayeskino run --fresh``).
        code: stage kind -> :func:`stage_code_hashes` of the running code.
    """

    def __init__(self, stage_dir: Path, *, force: bool, code: Mapping[str, str]) -> None:
        self.dir = stage_dir
        self.dir.mkdir(parents=True, exist_ok=True)
        self.force = force
        self.code = code
        self.reused: list[str] = []
        self.records: dict[str, StageRecord] = {}
        self.timings: dict[str, float] = {}

    def get(self, label: str, key: str, compute: Callable[[], T], expected: type) -> T:
        """The artifact ``<label>-<key>.npz``: loaded when present (unless ``force``), else computed and saved.

        Args:
            label: the stage label (its kind before the first ``-`` picks the code hash).
            key: the stage's cache key.
            compute: makes the artifact when it is not cached.
            expected: its type (a cached file of another type is recomputed).
        """
        from bayeskino import __version__

        path = self.dir / f"{label}-{key}.npz"
        meta_path = path.with_suffix(".json")
        code_hash = self.code[label.split("-")[0]]
        t0 = time.perf_counter()
        if path.exists() and not self.force:
            try:
                obj = load(path, expected_type=expected)
                self.reused.append(label)
                self.timings[label] = self.timings.get(label, 0.0) + time.perf_counter() - t0
                meta = read_meta(meta_path)
                self.records[label] = StageRecord(
                    label, key, True, str(meta.get("code_hash", code_hash)), str(meta.get("version", __version__)),
                    str(meta.get("computed_at", "unknown")),
                )  # fmt: skip
                return obj
            except ArtifactError:
                path.unlink(missing_ok=True)  # corrupt or stale: recompute
        obj = compute()
        save(obj, path)
        elapsed = time.perf_counter() - t0
        self.timings[label] = self.timings.get(label, 0.0) + elapsed
        stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        self.records[label] = StageRecord(label, key, False, code_hash, __version__, stamp)
        meta = {**dataclasses.asdict(self.records[label]), "compute_s": round(elapsed, 3)}
        del meta["reused"]
        tmp = meta_path.with_name(f".{meta_path.name}.tmp")
        tmp.write_text(json.dumps(meta, indent=1))
        os.replace(tmp, meta_path)
        return obj


def read_meta(path: Path) -> dict[str, Any]:
    """A stage artifact's provenance file, or {} when it is missing or unreadable."""
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def check_writable(run_dir: Path) -> None:
    """Make ``run_dir`` (and parents) and check that a file can be written there.

    Raises:
        ArtifactError: the folder cannot be made or written.
    """
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        probe = run_dir / ".write-probe"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise ArtifactError(f"run folder {run_dir} is not writable ({exc}); choose another with --out DIR.") from exc
