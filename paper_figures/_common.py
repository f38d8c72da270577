"""Shared set-up of the figure scripts: the pipeline run whose outputs the figures draw."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

CACHE = Path(__file__).parent / "_cache"
#: The quick run shared with the tests and notebooks in smoke mode (stage artifacts only).
SMOKE_CACHE = Path(os.environ.get("BAYESKINO_SMOKE_CACHE", Path(__file__).parents[1] / "runs" / "ci-smoke"))


def cached_path(name: str, stages: tuple[str, ...], *parts: Any, folder: Path = CACHE) -> Path:
    """Where a figure script caches a computation: ``folder / f"{name}-{key}.npz"``.

    The key (:func:`bayeskino.pipeline.cache_key`) hashes ``parts`` (settings, seeds) and the code of
    ``stages`` (``"demos"``, ``"hsmm"``, ``"library"``), as the pipeline's stage keys do, so an edit
    of the sampler or the CNMP makes the scripts recompute instead of drawing older code's results.
    """
    from bayeskino.pipeline import cache_key

    return folder / f"{name}-{cache_key(stages, name, *parts)}.npz"


def pipeline_result(*, smoke: bool, trials: int = 20) -> Any:
    """The pipeline run of the figures: the quick profile in smoke mode, the default otherwise.

    Args:
        smoke: quick profile (3 trials), stages shared with the test suite's smoke run.
        trials: evaluation trials of the full-size run (enough to find four successes).
    """
    from bayeskino.pipeline import PipelineConfig, run

    if smoke:
        cfg = PipelineConfig.quick("quick")
        cfg = dataclasses.replace(
            cfg, evaluation=dataclasses.replace(cfg.evaluation, num_trials=3, executor="inline"), figures=False
        )
        return run(None, cfg, seed=0, out_dir=CACHE / "quick", cache_dir=SMOKE_CACHE / "quick" / "stages",
                   progress=False)  # fmt: skip
    cfg = PipelineConfig(name="figures", figures=False)
    cfg = dataclasses.replace(cfg, evaluation=dataclasses.replace(cfg.evaluation, num_trials=trials))
    return run(None, cfg, seed=0, out_dir=CACHE / "figures")
