# %% [markdown]
# # 02 — HSMM segmentation with arviz diagnostics
#
# One sticky HDP-HSMM (weak limit, 20 potential states, explicit durations) per task slice,
# fitted by a blocked Gibbs sampler written as a NumPyro `MCMCKernel`; posterior draws are
# relabelled to a reference segmentation, so transition matrices, durations and primitive
# types downstream are comparable across draws.

# %%
import os

SMOKE = os.environ.get("BAYESKINO_SMOKE") == "1"
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# %%
import numpy as np

from bayeskino import hsmm
from bayeskino.containers import HSMMConfig
from bayeskino.demos import make_bartender_demos

demos = make_bartender_demos(5, seed=0)
config = HSMMConfig(num_chains=2, num_warmup=20 if SMOKE else 100, num_samples=20 if SMOKE else 100)
post = hsmm.fit(demos, config, key=0, slice_name="place")
print(f"used states {post.used_states.tolist()} ({len(post.used_states)} of {post.num_states})")
print({k: round(float(v), 3) for k, v in post.diagnostics.items()})

# %% [markdown]
# Against the ground-truth phases of the synthetic demonstrations (frame accuracy after an
# optimal one-to-one matching of labels):

# %%
a, b = zip(*demos.slices["place"], strict=True)
truth = [d.phase[s:e] for d, s, e in zip(demos.demos, a, b, strict=True)]
print("frame accuracy:", round(hsmm.frame_accuracy(post.reference_states, truth), 3))

# %% [markdown]
# Fig. 2 of the paper: joint angles of every demonstration, background coloured by the
# inferred state, the ground truth as a strip below.

# %%
from bayeskino.viz.hsmm import plot_state_sequences

fig = plot_state_sequences(
    post,
    [d.t[s:e] for d, s, e in zip(demos.demos, a, b, strict=True)],
    [d.q[s:e] for d, s, e in zip(demos.demos, a, b, strict=True)],
    truth=truth,
    title="placing slice",
)

# %% [markdown]
# Diagnostics with arviz: R-hat and bulk/tail ESS of label-invariant quantities (the
# log-likelihood, the number of segments) and of relabelled ones (duration means,
# transition probabilities); trace and rank plots.

# %%
idata = hsmm.to_inference_data(post)
table = hsmm.summary(post)
table.head(12)

# %%
import arviz as az

scalars = [v for v in ("log_likelihood", "num_segments", "num_used_states") if v in idata.posterior]
az.plot_trace(idata, var_names=scalars, compact=False)
az.plot_rank(idata, var_names=scalars)

# %% [markdown]
# Posterior predictive durations of each used state (in seconds), which the timing stage uses:

# %%
mean_d = post.duration_mean()[:, :, post.used_states].reshape(-1, len(post.used_states)) * post.dt
for s, m in zip(post.used_states, mean_d.T, strict=True):
    print(
        f"state {s:2d}: mean duration {m.mean():5.2f} s "
        f"(94 % interval {np.quantile(m, 0.03):.2f}–{np.quantile(m, 0.97):.2f})"
    )
