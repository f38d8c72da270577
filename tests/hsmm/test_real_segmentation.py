"""The default segmenter on real kinesthetic recordings with hand-labelled phases (../shared).

The recordings are prepared as docs/segmenting.md tells a user to prepare theirs
(``hsmm.features.motion_features``: 25 Hz, velocities appended) and fitted with the default
``HSMMConfig()`` (2 chains as in the pipeline). The published segmenters on recordings of this
kind reach 0.45-0.70 (sticky HDP-HMM, IBP-HMM) and up to 0.77 (ICSC-HMM).
"""

from __future__ import annotations

import pytest
from real_recordings import load

from bayeskino.containers.hsmm import HSMMConfig

#: the pipeline's chain layout; every other setting is the default
CONFIG = HSMMConfig(num_chains=2, num_warmup=100, num_samples=100)

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("real_recordings")]


def _fit(name: str):
    from bayeskino import hsmm

    feats, labels = load(name)
    post = hsmm.fit_arrays(feats, CONFIG, key=0, slice_name=name, dt=1 / 25)
    return post, hsmm.segmentation_scores(list(post.reference_states), labels)


def test_peeling_phases_found():
    """5 labelled actions of a bimanual peeling task (26 pose and force signals + velocities)."""
    post, scores = _fit("peeling")
    assert scores.accuracy >= 0.60, scores
    assert scores.num_states <= 10, scores
    assert post.config.coarsening < 0.2  # the rule coarsens these smooth 25 Hz signals


@pytest.mark.xfail(
    strict=True,
    reason="goal 0.80 with <= 6 states not met: with max_duration 300 (the default since 2026-12-25, fifth session) "
    "0.61 with 3 states (key 0, benchmarks/bench_segmentation.py); the default with the boundary prior "
    "(2026-12-25) gave 0.59 with 3 "
    "states (key 0, benchmarks/bench_segmentation.py; 0.67 at b = 20, not kept: anchor data fall to 0.991); before "
    "it 0.42 with 4 states (key 0, this test; keys 1-2 "
    "0.53 / 3 and 0.37 / 5, the chains disagreeing: R-hat 4-11; 0.53 / 4 at key 0 with the random streams before "
    "2026-12-21's sampler start; 0.22 with 20 before the coarsening). Demonstrations 1 and 2 wipe with other "
    "joint amplitudes at another posture, so in joint space "
    "their strokes share states only partly even with demonstration offsets, and demonstration 0 (one 19 s "
    "phase, label 3) is longer than max_duration = 300 samples (12 s): its truth is not a segmentation the "
    "HSMM can represent. Issue 18",
)
def test_fender_wiping_phases_found():
    """3 demonstrations of wiping a car fender, 7 KUKA joint angles + velocities."""
    _, scores = _fit("fender_wiping")
    assert scores.accuracy >= 0.80 and scores.num_states <= 6, scores
