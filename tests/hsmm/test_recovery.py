"""Recovery of known segmentations: the anchor data (seed 1 trapped the classical sampler) and the
bartender demonstrations' ground-truth phases."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from smoke_cache import SMOKE_DIR

from bayeskino.containers.hsmm import HSMMConfig

#: The anchor data sets, shipped with the tests (copies of ../shared/data/hsmm_anchor; PROVENANCE.md there).
ANCHOR = Path(__file__).resolve().parents[1] / "data" / "hsmm_anchor"


def _anchor_fit(seed: int):
    from bayeskino import hsmm

    data = np.load(ANCHOR / f"anchor_seed{seed}.npz")  # a missing file fails the test: it ships with the tests
    cfg = HSMMConfig(max_states=20, max_duration=250, num_chains=4, num_warmup=60, num_samples=40)
    post = hsmm.fit_arrays(list(data["X"]), cfg, key=seed)
    return data, post


@pytest.mark.slow
def test_anchor_seed1_recovered():
    """L=20, D_max=250, 4 chains x 100 sweeps (the benchmark runs 200 sweeps on all seeds)."""
    from bayeskino import hsmm

    data, post = _anchor_fit(1)
    acc = hsmm.frame_accuracy(list(post.reference_states), list(data["z"]))
    assert acc >= 0.99, acc
    assert post.used_states.size >= 8  # 8 true states; at 100 sweeps the reference may keep 1-2 tiny extras
    np.testing.assert_allclose(post.transition.sum(-1), 1.0, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 2])
def test_anchor_seeds_0_2_recovered(seed):
    """Seed 0 kept 7 or 9 states from its k-means starts without the warm-up split-merge moves
    (accuracy 0.968); with them every chain should find the 8 true states."""
    from bayeskino import hsmm

    data, post = _anchor_fit(seed)
    acc = hsmm.frame_accuracy(list(post.reference_states), list(data["z"]))
    assert acc >= 0.99, acc
    assert 8 <= post.used_states.size <= 9, post.used_states.size
    assert post.diagnostics["split_merge_merges"] + post.diagnostics["split_merge_splits"] > 0


@pytest.fixture(scope="module")
def bartender_fits(tmp_path_factory):
    """The quick pipeline's fits of the built-in demos (1 chain, 30 + 20 sweeps per slice)."""
    from bayeskino.pipeline import PipelineConfig, run

    out = tmp_path_factory.mktemp("quick")
    res = run(None, PipelineConfig.quick("quick"), seed=0, out_dir=out, evaluate=False, progress=False,
              cache_dir=SMOKE_DIR / "stages")  # fmt: skip
    return res.demos, dict(res.posteriors)


def _truth(demos, name):
    return [d.phase[a:b] for d, (a, b) in zip(demos.demos, demos.slices[name], strict=True)]


@pytest.mark.slow
@pytest.mark.xdist_group("pipeline")
def test_bartender_states_and_shake(bartender_fits):
    """3-12 used states per slice; the shake frames are covered by states (almost) only the shake uses."""
    demos, fits = bartender_fits
    for post in fits.values():
        assert 3 <= post.used_states.size <= 12
    ref = np.concatenate(fits["place"].reference_states)
    truth = np.concatenate(_truth(demos, "place"))
    shake = truth == demos.phase_names.index("shake")
    states, counts = np.unique(ref[shake], return_counts=True)
    main = states[counts >= 0.2 * shake.sum()]
    assert main.size >= 1
    for s in main:
        # purity: measured 0.87 and 0.88 (the rest are to_shake / carry frames at the blurred phase boundaries)
        assert np.mean(shake[ref == s]) >= 0.85, (s, np.mean(shake[ref == s]))


@pytest.mark.slow
@pytest.mark.xdist_group("pipeline")
@pytest.mark.xfail(
    strict=True,
    reason="goal 0.95 not met. Accelerations as features or a smoothed speed for the boundary prior (2026-12-25, "
    "sixth session; 2 chains x (100 + 100), seed 0) give pick / place / reset 0.959 / 0.911 / 0.638 and 0.958 / "
    "0.937 / 0.954: neither reaches 0.95 on every slice (docs/segmenting.md). "
    "With max_duration 300 as the library default (2026-12-25, fifth session; this "
    "fixture already used it) 2 chains x (100 + 100) on demo seeds 0-2 give pick 0.96-0.98, place 0.93-0.94, reset "
    "0.94-0.95: the cuts sit 3-15 frames off the labelled onsets and stops of the minimum-jerk movements, whose "
    "first and last frames look like rest (docs/segmenting.md, 'what is still wrong'); up to 10 moves per warm-up "
    "call give this fixture place 0.826 (4 states). "
    "With the warm-up's transfer moves and slowest-cut split proposal (2026-12-25, fourth "
    "session) this fixture is unchanged (pick 0.968 / place 0.814 (6 states) / reset 0.935: its one chain gets two "
    "move calls); 2 chains x (100 + 100) on seed 0's placing slice, keys 0-2: 0.938 / 0.944 / 0.823 (before: 0.938 / "
    "0.693 / 0.761). With the offsets' variance learnt (InvGamma(1, 1), 2026-12-25, third session) this "
    "fixture gives pick 0.968 / place 0.814 (6 states) / reset 0.935; 2 chains x (100 + 100) on demo seeds 0-2: "
    "pick 0.96-0.98, place 0.93-0.94 (5 states each), reset 0.93-0.95. "
    "With the boundary prior ranking uncentred speeds (2026-12-25, second session) this "
    "fixture gives pick 0.968 / place 0.817 (7 states) / reset 0.930; 2 chains x (100 + 100) on demo seeds 0-2: "
    "pick 0.96-0.98, place 0.84 / 0.93 / 0.94 (seed 0: lift and to_shake one state, keys 0-1 and 4 chains alike), "
    "reset 0.93-0.95. With the boundary prior on centred speeds (2026-12-25, first session): this fixture pick 0.93; "
    "2 chains: pick 0.93-0.94, place 0.91-0.92, reset 0.885-0.90 (cuts at the speed minima, 13-20 frames from the "
    "labels). Before "
    "it, the default since issue 18 (coarsened likelihood with the autocorrelation rule, "
    "demonstration offsets, resampled concentrations, split-merge): this fixture (the quick pipeline, 1 chain x "
    "(30 + 20) sweeps) 0.67/0.79/0.79 on pick/place/reset with 9/6/4 states (0.80/0.78/0.75 with 4/7/4 under the "
    "random streams before the sampler's start moved into the compiled sweep; before the default: 0.58/0.66/0.47 "
    "with 8/10/9); 2 chains x (100 + 100) on demo seeds 0-4: pick 0.93-0.94 (3 states), place 0.75-0.91 (4-5), "
    "reset 0.84-0.92 (3), docs/segmenting.md. Placing mixes the carry and the move to the tray; the rest state "
    "absorbs the slow end of the reset movement. Earlier, before the coarsening: full AR(1) emissions "
    "(ar_order=1) with the split-merge warm-up, re-measured: pick 0.95/0.97/0.71, place 0.72/0.70/0.68, reset "
    "0.72/0.55/0.76 (seeds 0/1/2), 2-5 states, the shake its own state. By the collapsed joint density "
    "(benchmarks/hsmm_truth_score.py) the ground truth loses to the fit on 8 of 9 slices (truth - fit: pick "
    "-90/-108/-229, place +484/-431/-501, reset -313/-359/-374 nats): the AR model's optimum merges holds at "
    "different places (rest with grasp, rest with retreat) and consecutive movements (lift, to_shake, carry), "
    "a model limit no sampler change fixes; only seed-0 place is a sampler miss. Change-point starts "
    "(init_changepoints=1) find the denser 2-state pick on seed 0 (0.71). Per-joint AR (ar_structure='paired') "
    "0.72/0.51/0.76, with a Gaussian location of the positions ('located') 0.62/0.39/0.61 (seed 0). "
    "Segmental-regression emissions (emission='segmental', float64=True, ar_prior_precision=0.001; a quintic "
    "curve in each segment's normalised phase with AR(1) residuals): seed 0 pick/place/reset 0.62/0.48/0.46, "
    "5/12/4 states, truth 651/2521/1130 nats below the fit: they give groups of demonstrations states of their "
    "own (benchmarks/hsmm_segment_score.py; with per-segment random offsets/slopes, scored but not built, the "
    "truth is still only -94..+233 nats from its best alternative). "
    "Issue 3",
)
def test_bartender_phase_accuracy(bartender_fits):
    from bayeskino import hsmm

    demos, fits = bartender_fits
    for name, post in fits.items():
        assert hsmm.frame_accuracy(list(post.reference_states), _truth(demos, name)) >= 0.95, name
