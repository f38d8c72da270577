# %% [markdown]
# # 03 — CNMP motion primitives and their calibration
#
# Every HSMM state type becomes a conditional neural movement primitive (Pyro): the
# instances of a type are cut from the reference segmentation as Δθ(t) = θ(t) − θ(start),
# aligned by DTW, and a CNP predicts the residual over a minimum-jerk interpolation to a
# conditioned endpoint, so the mean starts at 0 and ends exactly at the endpoint. Sampled
# endpoints give variants with a loss (eq. 1) and a score.

# %%
import os

SMOKE = os.environ.get("BAYESKINO_SMOKE") == "1"

# %%
import numpy as np
import torch

torch.set_num_threads(1)

from bayeskino.containers import CNMPConfig
from bayeskino.demos import make_bartender_demos
from bayeskino.primitives import build_library, posterior_from_labels, predict

demos = make_bartender_demos(5, seed=0)
# the ground-truth segmentation stands in for an HSMM posterior here (notebook 02 fits one)
post = posterior_from_labels(demos, "place")
config = CNMPConfig(steps=200 if SMOKE else 600)
lib = build_library(demos, post, config, seed=0, num_variants=10 if SMOKE else 20)
print("types:", lib.states, "variants per type:", len(lib.variants_of(lib.states[0])))

# %% [markdown]
# Conditioning works: each variant's mean starts at 0 and ends at its sampled endpoint.

# %%
for s in lib.states:
    v = lib.variants_of(s)[0]
    print(
        f"type {s}: start {np.abs(v.dq[0]).max():.1e} rad, endpoint error {np.abs(v.dq[-1] - v.endpoint).max():.1e} rad"
    )

# %% [markdown]
# Smoothing: the network's mean carries sample-to-sample jitter that no demonstration has, and
# jitter is large in acceleration. Each type's variants are smoothed by a cubic Savitzky-Golay
# window as wide as its demonstrated frequency band allows: the slow movements get the widest
# window, the shake (many cycles per segment) a narrow one.

# %%
{int(s): int(lib.calibration[f"{s}/smooth_window"]) for s in lib.states}

# %% [markdown]
# Calibration: held-out coverage of the central intervals before and after the post-hoc
# variance scale fitted on the verification set V_i.

# %%
{k: round(float(v), 3) for k, v in lib.calibration.items() if "_cov" in k}

# %% [markdown]
# Scores: the default rule is a softmax of −L/τ over the variants of a type, τ the standard
# deviation of the type's losses (the spread rule: the best variant about e^4 times as likely as
# the worst, whatever the units); the paper's S = 1/L is the option `score="inverse"`, which
# refuses L ≤ 0. Each type's scores sum to 1.

# %%
for s in lib.states:
    sc = np.array([v.score for v in lib.variants_of(s)])
    print(
        f"type {s}: scores sum {sc.sum():.3f}, max {sc.max():.3f}, "
        f"losses {np.round([v.loss for v in lib.variants_of(s)][:3], 1)}"
    )

# %% [markdown]
# Predicting from a saved library needs no training: the weights are numpy arrays.

# %%
shake = max(lib.states, key=lambda s: np.abs(np.diff(lib.variants_of(s)[0].dq, axis=0)).sum())
pred = predict(lib, shake, lib.variants_of(shake)[0].endpoint)
print("predicted mean", pred.mean.shape, "std", pred.std.shape)

# %%
import matplotlib.pyplot as plt

fig, ax = plt.subplots(figsize=(7, 3))
for v in lib.variants_of(shake)[:5]:
    ax.plot(lib.phase, v.dq[:, 3], lw=1)
ax.set_xlabel("phase")
ax.set_ylabel("Δθ joint 4 (rad)")
ax.set_title(f"type {shake}: variants of the most oscillating type")
