"""Leave-one-demonstration-out checks on the synthetic bartender demos (all three slices).

One batched cross-validation run per slice (5 folds × its types) serves three checks:
calibrated coverage of the 90/95 % intervals, generalisation beyond the straight line on the
non-straight types, and exact conditioning on held-out endpoints.
"""

from __future__ import annotations

import numpy as np
import pytest
from primitives_helpers import min_jerk

from bayeskino.containers.primitives import CNMPConfig
from bayeskino.primitives import cross_validate, extract, posterior_from_labels
from bayeskino.primitives.train import coverage

#: one worker: the module-scoped slice_cv fixture is then computed once, not once per xdist worker
pytestmark = pytest.mark.xdist_group("heldout")

CV_CONFIG = CNMPConfig(
    encoder_widths=(32, 32),
    decoder_widths=(32, 32),
    latent_size=32,
    num_phase=150,
    steps=400,
    batch_size=8,
    num_targets=16,
    phase_features=16,
    eval_every=100,
)


@pytest.fixture(scope="module")
def slice_cv(bartender):
    return {
        sl: cross_validate(extract(bartender, posterior_from_labels(bartender, sl)), CV_CONFIG, seed=0)
        for sl in ("pick", "place", "reset")
    }


@pytest.mark.statistical
def test_calibrated_heldout_coverage(slice_cv):
    """Calibrated held-out coverage of the 90 and 95 % intervals within ±5 points (fixed seed).

    Pooled over the 55 held-out instances of the 11 types (× 148 interior points × 7 joints).
    The z-scores are strongly correlated within an instance, so the tolerance is the issue's
    ±5 points, not a binomial one; over training seeds 0-2 the pooled values were
    0.895-0.903 (90 %) and 0.933-0.938 (95 %).
    """
    cal = coverage(np.concatenate([cv.z() for cv in slice_cv.values()]))
    raw = coverage(np.concatenate([cv.z(calibrated=False) for cv in slice_cv.values()]))
    assert abs(cal[0.9] - 0.9) <= 0.05, cal
    assert abs(cal[0.95] - 0.95) <= 0.05, cal
    assert raw[0.9] < cal[0.9]  # the raw few-demo model is overconfident; calibration widens


def test_beats_the_straight_line_on_nonstraight_types(slice_cv, bartender):
    names = bartender.phase_names
    # the shake, the indirect arc to the tray, the reach through a raised via point
    for sl, name in (("place", "shake"), ("place", "carry"), ("pick", "reach")):
        cv = slice_cv[sl]
        t = cv.phase
        s = names.index(name)
        hs = cv.of(s)
        line = np.sqrt(
            np.mean(np.concatenate([(h.target - h.target[-1] * min_jerk(t)[:, None]).ravel() for h in hs]) ** 2)
        )
        assert cv.rmse(s) < 0.8 * line, (name, cv.rmse(s), line)


def test_heldout_endpoint_exact(slice_cv):
    for cv in slice_cv.values():
        for s in cv.states:
            assert cv.endpoint_error(s) < 0.01
            assert all(np.all(h.mean[0] == 0) for h in cv.of(s))
