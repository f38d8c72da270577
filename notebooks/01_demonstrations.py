# %% [markdown]
# # 01 — Demonstrations
#
# The paper's five 30-second Perception Neuron recordings of a bartending task are not public,
# so bayeskino ships a synthetic generator on the Kinova Gen3 at a table, with ground-truth
# phases, task slices (pick, place with the shake, reset) and goal points. Recordings of your
# own come in through `bayeskino.demos.load_demos` (CSV / NPZ) or the BVH importer.

# %%
import os

SMOKE = os.environ.get("BAYESKINO_SMOKE") == "1"
NUM_DEMOS = 3 if SMOKE else 5

# %%
import numpy as np

from bayeskino.demos import make_bartender_demos

demos = make_bartender_demos(NUM_DEMOS, seed=0)
print(len(demos), "demonstrations of", [round(d.t[-1], 1) for d in demos.demos], "s")
print("phases:", demos.phase_names)
print("slices of demo 0:", {k: v[0] for k, v in demos.slices.items()})
print("goals (m):", {k: np.round(v.mean(0), 3) for k, v in demos.goals.items()})

# %% [markdown]
# Each `Demonstration` holds time stamps `t (T,)`, joint angles `q (T, 7)`, velocities
# `qd (T, 7)` and ground-truth `phase (T,)` labels. The shake is a 2–4 Hz oscillation, mostly
# in the elbow and wrist joints; its spectrum shows it:

# %%
from bayeskino.evaluation import band_power_ratio, spectral_peak

d = demos.demos[0]
rate = 1 / d.dt
for name in ("carry", "shake"):
    k = demos.phase_names.index(name)
    q = d.q[d.phase == k]
    print(f"{name:6s} peak {spectral_peak(q, rate):4.2f} Hz, 2-4 Hz power share {band_power_ratio(q, rate):.2f}")

# %% [markdown]
# Joint angles over time, coloured by phase, and the end-effector paths in the workspace:

# %%
from bayeskino.kinematics import ee_pose, gen3_spec
from bayeskino.viz.demos import plot_demos_figure

spec = gen3_spec()
tool_paths = [ee_pose(spec, d.q)[:, :3, 3] for d in demos.demos]
fig = plot_demos_figure(demos, tool_paths, max_rows=2)

# %% [markdown]
# Saving and loading goes through `bayeskino.io` (atomic `.npz` with a JSON header); a CSV
# recording with a time column and seven joint columns loads with `load_demos`:

# %%
import tempfile
from pathlib import Path

from bayeskino.containers import DemoSet
from bayeskino.demos import load_demos

with tempfile.TemporaryDirectory() as tmp:
    demos.save(str(Path(tmp) / "demos.npz"))
    again = DemoSet.load(str(Path(tmp) / "demos.npz"))
    assert np.array_equal(again.demos[0].q, demos.demos[0].q)
    csv = Path(tmp) / "rec.csv"
    np.savetxt(csv, np.column_stack([d.t, d.q]), delimiter=",", header="t," + ",".join(demos.joint_names), comments="")
    loaded = load_demos([csv])
    print(loaded.demos[0].q.shape, "samples loaded from CSV")
