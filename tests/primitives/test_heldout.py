"""Leave-one-demonstration-out checks on the synthetic bartender demos (all three slices).

One batched cross-validation run per slice (5 folds × its types) serves two checks:
calibrated coverage of the 90/95 % intervals, generalisation beyond the straight line on the
non-straight types. A cheap toy check that a held-out demonstration leaks into neither its fold's
training nor its calibration.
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


def test_a_heldout_demonstration_reaches_neither_its_fold_s_training_nor_its_calibration():
    """Changing the held-out demonstration's shape (not its endpoint) leaves its own fold's prediction unchanged.

    The mean ends at the held-out endpoint by construction (e·s(t) + window·residual), so checking
    that end proves nothing; what can go wrong is leakage. Bugs it catches: the held-out
    demonstration in its fold's training set, DTW reference or verification set, and a
    calibration pooled over all folds instead of per fold (each would move the fold's mean or σ).
    The other folds, which do train on the changed demonstration, must move.
    """
    import dataclasses

    from primitives_helpers import FAST, toy_instances

    config = dataclasses.replace(FAST, steps=40, eval_every=10)
    inst = toy_instances(5, seed=4, state=0) + toy_instances(5, seed=5, state=1)
    bump = (4.0 * inst[0].phase * (1.0 - inst[0].phase))[:, None]  # exactly 0 at both ends
    bumped = [dataclasses.replace(i, dq=i.dq + 0.5 * bump) if i.demo == 0 else i for i in inst]
    a = cross_validate(inst, config, seed=0, progress=False)
    b = cross_validate(bumped, config, seed=0, progress=False)
    assert [(h.demo, h.state) for h in a.held_out] == [(h.demo, h.state) for h in b.held_out]
    for ha, hb in zip(a.held_out, b.held_out, strict=True):
        if ha.demo == 0:
            np.testing.assert_allclose(hb.mean, ha.mean, rtol=0, atol=1e-12)
            np.testing.assert_allclose(hb.std_cal, ha.std_cal, rtol=0, atol=1e-12)
            np.testing.assert_allclose(
                hb.target_uniform - ha.target_uniform, np.broadcast_to(0.5 * bump, ha.target_uniform.shape), atol=1e-12
            )  # it did change
        else:
            assert np.abs(hb.mean - ha.mean).max() > 1e-3, (ha.demo, ha.state)
