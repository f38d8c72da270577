# %% [markdown]
# # 05 — Reproducing the paper's evaluation
#
# The paper tests its planner 100 times, each time with two obstacles drawn from a set made
# to interfere with the demonstrated trajectory, and reports 91 % success. bayeskino writes
# the protocol down (see the docs' *Evaluation protocol*) and runs baselines in the same
# trials with the same checkers. `bayeskino run` does all of this; here the same through the
# Python API, small in smoke mode.

# %%
import dataclasses
import os

SMOKE = os.environ.get("BAYESKINO_SMOKE") == "1"
OUT = os.environ.get("BAYESKINO_NOTEBOOK_OUT", "runs/notebooks")
# stage artifacts shared by every smoke run (the tests, the notebooks and the figure scripts)
CACHE = os.environ.get("BAYESKINO_SMOKE_CACHE", "runs/ci-smoke") + "/quick/stages" if SMOKE else None

# %%
from bayeskino.pipeline import PipelineConfig, run

config = PipelineConfig.quick("quick") if SMOKE else PipelineConfig(name="nb05")
if SMOKE:
    config = dataclasses.replace(
        config, evaluation=dataclasses.replace(config.evaluation, num_trials=3, executor="inline"), figures=False
    )
result = run(None, config, seed=0, out_dir=f"{OUT}/nb05", progress=False, cache_dir=CACHE)
trials = result.trials

# %% [markdown]
# The comparison table: success with its 95 % Wilson interval, planning time, whether the
# shake survived, and the DTW distance of the planned end-effector path to the nearest
# demonstration.

# %%
from IPython.display import Markdown

from bayeskino.report import trial_table_markdown

Markdown(trial_table_markdown(trials))

# %% [markdown]
# The candidate obstacles and which pair each trial drew:

# %%
import numpy as np

print(np.round(trials.candidate_obstacles, 3))
print([r.obstacles.tolist() for r in trials.of(trials.methods[0])])

# %% [markdown]
# Failures by slice and cause:

# %%
from collections import Counter

for m in trials.methods:
    print(m, dict(Counter(r.failure for r in trials.of(m) if not r.success)))

# %% [markdown]
# The same seed gives the same per-trial outcomes, whatever executor runs the trials
# (`executor="local"`, `"inline"` or `"dask://HOST:PORT"`); the report of the run is in
# `report.md` / `report.json` of the run folder.

# %%
print((result.run_dir / "report.md").read_text()[:1500])
