"""bayeskino.interfaces.densify: the one resolution rule of the planner's checks and make_validity's check_motion."""

from __future__ import annotations

import numpy as np

from bayeskino.interfaces import densify


def test_rounding_noise_adds_no_sub_step():
    # catches: the robot/validity.py copy this replaced — ceil(d / step) without the 1e-12 guard
    # gives 0.1 + 0.2 = 0.30000000000000004 four sub-steps of 0.1 instead of three
    q = np.array([[0.0, 0.0], [0.1 + 0.2, 0.1]])
    d = densify(q, 0.1)
    assert d.shape == (4, 2)
    np.testing.assert_allclose(d[:, 0], [0.0, 0.1, 0.2, 0.3], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(d[[0, -1]], q)


def test_step_bound_and_waypoints_kept(rng):
    # catches: too few sub-steps (a step above the resolution) or interpolation that drops or
    # moves a waypoint; the fewest sub-steps that meet the bound are used (no overshoot)
    q = rng.uniform(-1, 1, (6, 7))
    for step in (0.02, 0.13):
        d = densify(q, step)
        assert np.abs(np.diff(d, axis=0)).max() <= step * (1 + 1e-12)
        rows = [int(np.flatnonzero(np.all(d == w, axis=1))[0]) for w in q]
        assert rows == sorted(rows) and rows[0] == 0 and rows[-1] == len(d) - 1
        need = np.ceil(np.abs(np.diff(q, axis=0)).max(axis=1) / step).astype(int)
        np.testing.assert_array_equal(np.diff(rows), need)


def test_short_paths_unchanged():
    # catches: a one-row path duplicated or emptied
    one = np.array([[0.3, -0.2]])
    np.testing.assert_array_equal(densify(one, 0.01), one)
    assert densify(np.zeros((0, 2)), 0.01).shape == (0, 2)
