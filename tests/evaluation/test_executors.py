"""Executors return the same results in task order, whatever runs them."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.errors import ConfigError
from bayeskino.evaluation.executors import map_tasks, parse_executor


def _draw(context: dict, task: int) -> float:
    rng = np.random.default_rng(np.random.SeedSequence([context["seed"], task]))
    return float(rng.normal()) * context["scale"]


def test_parse_executor() -> None:
    assert parse_executor("local") == ("local", None)
    assert parse_executor("local:3") == ("local", 3)
    assert parse_executor("inline") == ("inline", None)
    assert parse_executor("dask://127.0.0.1:8786") == ("dask", "tcp://127.0.0.1:8786")
    for bad in ("threads", "local:x", "local:0"):
        with pytest.raises(ConfigError):
            parse_executor(bad)


def test_inline_local_and_dask_agree() -> None:
    ctx = {"seed": 7, "scale": 2.0}
    tasks = list(range(12))
    inline = map_tasks(_draw, ctx, tasks, executor="inline")
    local = map_tasks(_draw, ctx, tasks, executor="local:2")
    assert inline == local
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=":0"
    ) as cl:
        address = cl.scheduler_address.replace("tcp://", "dask://")
        dask = map_tasks(_draw, ctx, tasks, executor=address)
    assert dask == inline
    # and the values are the seeded draws, not something executor-dependent
    assert inline[3] == pytest.approx(2.0 * np.random.default_rng(np.random.SeedSequence([7, 3])).normal())
