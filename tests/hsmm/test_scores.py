"""Segmentation scores on hand-made cases with known values."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.errors import ValidationError
from bayeskino.hsmm import segmentation_scores
from bayeskino.hsmm.scores import boundaries


def test_identical_partition_scores_one_under_any_names():
    truth = [np.array([0, 0, 0, 1, 1, 2, 2, 2]), np.array([2, 2, 1, 1, 1, 0])]
    states = [np.array([7, 7, 7, 3, 3, 5, 5, 5]), np.array([5, 5, 3, 3, 3, 7])]
    s = segmentation_scores(states, truth, tolerance=0)
    assert (s.accuracy, s.purity, s.boundary_f1) == (1.0, 1.0, 1.0)
    assert s.nmi == pytest.approx(1.0)
    assert (s.num_states, s.num_labels, s.num_frames) == (3, 3, 14)


def test_over_splitting_costs_accuracy_not_purity():
    truth = [np.array([0] * 6 + [1] * 6)]
    split = [np.array([0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3])]  # every phase cut in two
    s = segmentation_scores(split, truth, tolerance=0)
    assert s.purity == 1.0
    assert s.accuracy == pytest.approx(6 / 12)  # two of four states matched
    # boundaries: 3 found, 1 true, the middle one right
    assert s.boundary_precision == pytest.approx(1 / 3)
    assert s.boundary_recall == 1.0
    assert s.boundary_f1 == pytest.approx(0.5)
    # NMI: I(S; Z) = H(Z) = log 2, H(S) = log 4, normalised by their mean
    assert s.nmi == pytest.approx(np.log(2) / (0.5 * (np.log(2) + np.log(4))))


def test_boundary_tolerance_and_one_to_one_matching():
    truth = [np.array([0] * 10 + [1] * 10)]
    late = [np.array([0] * 12 + [1] * 8)]
    assert segmentation_scores(late, truth, tolerance=1).boundary_f1 == 0.0
    assert segmentation_scores(late, truth, tolerance=2).boundary_f1 == 1.0
    # two found boundaries near one true one: only one may match it
    double = [np.array([0] * 9 + [1] * 2 + [2] * 9)]
    s = segmentation_scores(double, truth, tolerance=2)
    assert s.boundary_precision == pytest.approx(0.5) and s.boundary_recall == 1.0
    np.testing.assert_array_equal(boundaries(double[0]), [9, 11])


def test_merging_costs_accuracy_and_purity():
    truth = [np.array([0] * 5 + [1] * 5 + [2] * 10)]
    merged = [np.array([0] * 10 + [1] * 10)]
    s = segmentation_scores(merged, truth, tolerance=0)
    assert s.accuracy == pytest.approx(15 / 20)
    assert s.purity == pytest.approx(15 / 20)
    assert s.boundary_precision == 1.0 and s.boundary_recall == pytest.approx(0.5)


def test_bad_input_names_the_problem():
    with pytest.raises(ValidationError, match="2 state sequences but 1 label"):
        segmentation_scores([np.zeros(3), np.zeros(3)], [np.zeros(3)])
    with pytest.raises(ValidationError, match="sequence 0 has 3 states but 4 labels"):
        segmentation_scores([np.zeros(3)], [np.zeros(4)])
