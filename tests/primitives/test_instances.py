"""Extraction from a segmentation, DTW alignment, bad input."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from bayeskino.containers.primitives import PrimitiveInstance
from bayeskino.errors import InsufficientDataError, InsufficientDataWarning, ValidationError
from bayeskino.primitives import posterior_from_labels
from bayeskino.primitives.instances import align, by_state, check_instances, dtw_time_map, extract, resample_uniform


def test_extract_ground_truth_phases(bartender):
    post = posterior_from_labels(bartender, "place")
    inst = extract(bartender, post)
    groups = by_state(inst)
    names = [bartender.phase_names[s] for s in groups]
    assert names == ["lift", "to_shake", "shake", "carry", "place"]
    assert all(len(g) == 5 for g in groups.values())
    for i in inst:
        demo = bartender.demos[i.demo]
        assert np.all(i.dq[0] == 0)
        np.testing.assert_allclose(i.q0 + i.dq, demo.q[i.start : i.stop], atol=1e-12)
        assert i.duration == pytest.approx(demo.t[i.stop - 1] - demo.t[i.start])
        # the label run covers [start, stop - 1); the extra last sample starts the next segment
        assert np.all(demo.phase[i.start : i.stop - 1] == i.state)
    # chaining: each primitive's endpoint is the next one's start
    by_demo = sorted(inst, key=lambda i: (i.demo, i.start))
    for a, b in itertools.pairwise(by_demo):
        if a.demo == b.demo:
            assert a.stop - 1 == b.start
            np.testing.assert_allclose(a.q0 + a.dq[-1], b.q0, atol=1e-12)


def test_too_few_instances_raise_or_drop(bartender):
    post = posterior_from_labels(bartender, "pick")
    with pytest.raises(InsufficientDataError, match="fewer than 6 instances"):
        extract(bartender, post, min_instances=6)
    # one demo only: every type has a single instance
    from bayeskino.containers.demos import DemoSet

    one = DemoSet(
        demos=bartender.demos[:1],
        joint_names=bartender.joint_names,
        slices={k: v[:1] for k, v in bartender.slices.items()},
        phase_names=bartender.phase_names,
    )
    with pytest.raises(InsufficientDataError, match="state 1 \\(1\\)"):
        extract(one, posterior_from_labels(one, "pick"))
    with pytest.warns(InsufficientDataWarning, match="dropped"):
        assert extract(one, posterior_from_labels(one, "pick"), on_few="drop") == ()


def test_posterior_mismatch_raises(bartender):
    post = posterior_from_labels(bartender, "pick")
    from bayeskino.containers.demos import DemoSet

    fewer = DemoSet(demos=bartender.demos[:3], joint_names=bartender.joint_names)
    with pytest.raises(ValidationError, match="3 demonstrations"):
        extract(fewer, post)


def _warp(u: np.ndarray, a: float) -> np.ndarray:
    """A monotone warp of [0, 1] onto itself (a in (-1, 1))."""
    return u + a * np.sin(np.pi * u) * u * (1 - u) * 2.5


def test_dtw_recovers_known_warp():
    p = 120
    u = np.linspace(0, 1, p)

    def x(s):
        return np.stack([np.sin(3 * np.pi * s), s**2 + 0.3 * np.sin(5 * np.pi * s), np.cos(2 * np.pi * s) - 1], 1)

    ref = x(u)
    for a in (-0.35, 0.2, 0.4):
        w = _warp(u, a)
        assert np.all(np.diff(w) > 0)
        warped = x(np.interp(u, w, u))  # the instance at its own time v is x(w^-1(v))
        tau = dtw_time_map(warped, ref, window=0.3)
        # tau(i): the instance phase at reference phase u_i, i.e. w(u_i)
        assert np.max(np.abs(tau - w)) < 0.03, np.max(np.abs(tau - w))
        assert tau[0] == 0 and tau[-1] == 1 and np.all(np.diff(tau) >= 0)
    # align() on instances of that warp brings them back onto the reference shape
    insts = [
        PrimitiveInstance(0, k, 0, p, u, x(np.interp(u, _warp(u, a), u)) - x(np.zeros(1)), np.zeros(3), 1.0)
        for k, a in enumerate((0.0, -0.3, 0.3))
    ]
    aligned, _refs = align(insts, num_phase=p, window=0.3, reference={0: ref - x(np.zeros(1))})
    before = max(np.abs(resample_uniform(i, p) - (ref - ref[0])).max() for i in insts[1:])
    after = max(np.abs(i.dq - (ref - ref[0])).max() for i in aligned[1:])
    assert after < 0.15 * before, (before, after)
    for raw, al in zip(insts, aligned):
        np.testing.assert_allclose(al.dq[[0, -1]], raw.dq[[0, -1]], atol=1e-12)  # endpoints exact


def test_bad_instances():
    t = np.linspace(0, 1, 10)
    with pytest.raises(ValidationError, match="NaN"):
        PrimitiveInstance(0, 0, 0, 10, t, np.full((10, 3), np.nan), np.zeros(3), 1.0)
    a = PrimitiveInstance(0, 0, 0, 10, t, np.zeros((10, 3)), np.zeros(3), 1.0)
    b = PrimitiveInstance(0, 1, 0, 10, t, np.zeros((10, 4)), np.zeros(4), 1.0)
    with pytest.raises(ValidationError, match="mismatched joint counts"):
        check_instances([a, b])
    with pytest.raises(ValidationError, match="mismatched joint counts"):
        align([a, b], num_phase=10)
    with pytest.raises(InsufficientDataError, match="state 0 \\(1\\)"):
        check_instances([a])
    with pytest.raises(InsufficientDataError):
        check_instances([])
