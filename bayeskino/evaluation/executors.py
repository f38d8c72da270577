"""Executors that run independent trials: inline, local processes, or a Dask cluster.

Every executor maps ``fn(context, task)`` over tasks and returns the results in task order.
Results do not depend on the executor: each task carries its own seed, and the workers run
with one BLAS/torch thread.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from bayeskino.errors import ConfigError

__all__ = ["map_tasks", "parse_executor"]

T = TypeVar("T")
R = TypeVar("R")

_CONTEXT: Any = None


_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _init_worker(context: Any) -> None:
    global _CONTEXT
    # the one-thread variables are already in the environment: _single_threaded_children set them
    # before the spawn, when BLAS reads them (here, after unpickling numpy, would be too late)
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    if "torch" in sys.modules:  # only when unpickling the context brought it in: importing it costs seconds
        sys.modules["torch"].set_num_threads(1)
    _CONTEXT = context


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Spawned workers inherit the environment at start: one BLAS/OpenMP thread each (one worker per core)."""
    saved = {v: os.environ.get(v) for v in _ONE_THREAD}
    os.environ.update({v: "1" for v in _ONE_THREAD})
    try:
        yield
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


def _call(fn: Callable[[Any, Any], Any], task: Any) -> Any:
    return fn(_CONTEXT, task)


def parse_executor(spec: str) -> tuple[str, str | int | None]:
    """Parse an executor spec: ``"inline"``, ``"local"``, ``"local:N"`` or ``"dask://HOST:PORT"``.

    Returns:
        (kind, argument): ("inline", None), ("local", workers or None), ("dask", address).

    Raises:
        ConfigError: for any other spec.
    """
    if spec == "inline":
        return "inline", None
    if spec == "local":
        return "local", None
    if spec.startswith("local:"):
        try:
            n = int(spec.split(":", 1)[1])
        except ValueError as exc:
            raise ConfigError(f"executor {spec!r}: 'local:N' needs an integer N.") from exc
        if n < 1:
            raise ConfigError(f"executor {spec!r}: N must be >= 1.")
        return "local", n
    if spec.startswith("dask://"):
        return "dask", "tcp://" + spec[len("dask://") :]
    raise ConfigError(f"unknown executor {spec!r}; use 'inline', 'local', 'local:N' or 'dask://HOST:PORT'.")


def map_tasks(
    fn: Callable[[Any, T], R],
    context: Any,
    tasks: Sequence[T],
    *,
    executor: str = "local",
    progress: Callable[[int], None] | None = None,
    on_result: Callable[[R], None] | None = None,
) -> list[R]:
    """Run ``fn(context, task)`` for every task and return the results in task order.

    Args:
        fn: a module-level (picklable) function.
        context: read-only data shared by all tasks; sent once per worker.
        tasks: the task descriptions (picklable).
        executor: see :func:`parse_executor`.
        progress: called with the number of finished tasks after each one.
        on_result: called with each task's result as it finishes (in completion order), before
            ``progress``.
    """
    kind, arg = parse_executor(executor)
    results: list[Any] = [None] * len(tasks)
    if kind == "inline" or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            results[i] = fn(context, task)
            if on_result:
                on_result(results[i])
            if progress:
                progress(i + 1)
        return results
    if kind == "local":
        workers = int(arg) if arg else max(1, min(len(tasks), os.cpu_count() or 1))
        # spawn, not fork: JAX and torch run threads, and forking a threaded process can deadlock
        ctx = multiprocessing.get_context("spawn")
        pool_args = {"max_workers": workers, "mp_context": ctx, "initializer": _init_worker, "initargs": (context,)}
        with _single_threaded_children(), ProcessPoolExecutor(**pool_args) as pool:
            futures = {pool.submit(_call, fn, t): i for i, t in enumerate(tasks)}
            from concurrent.futures import as_completed

            for done, fut in enumerate(as_completed(futures), start=1):
                results[futures[fut]] = fut.result()
                if on_result:
                    on_result(results[futures[fut]])
                if progress:
                    progress(done)
        return results
    from distributed import Client
    from distributed import as_completed as dask_completed

    with Client(str(arg)) as client:
        ctx = client.scatter(context, broadcast=True)
        futures = [client.submit(fn, ctx, t, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        for done, (fut, value) in enumerate(dask_completed(futures, with_results=True), start=1):
            results[index[fut.key]] = value
            if on_result:
                on_result(value)
            if progress:
                progress(done)
    return results
