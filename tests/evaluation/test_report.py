"""The run report's tables, on hand-made trial results with known counts."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers import TrialResult, TrialResults
from bayeskino.report import method_summary, obstacle_summary, obstacle_table_markdown


def _results() -> TrialResults:
    """4 trials x 2 methods over 3 candidates; candidate 2 is never drawn."""
    pairs = [(0, 1), (0, 1), (1, 0), (0, 1)]
    planner_ok = [True, False, True, True]
    replay_ok = [False, False, False, True]
    rows = []
    for t, (pair, a, b) in enumerate(zip(pairs, planner_ok, replay_ok, strict=True)):
        for m, ok in (("bayeskino", a), ("replay", b)):
            rows.append(TrialResult(t, m, t, np.array(pair), ok, "" if ok else "place:timeout", 1.0, np.ones(3)))
    spheres = np.array([[0.4, 0.1, 0.5, 0.05], [0.3, -0.2, 0.6, 0.04], [0.1, 0.0, 0.9, 0.06]])
    return TrialResults(tuple(rows), ("bayeskino", "replay"), 4, 0, spheres)


def test_obstacle_summary_counts_the_trials_that_used_each_candidate() -> None:
    rows = obstacle_summary(_results())
    assert [r["trials"] for r in rows] == [4, 4, 0]
    assert rows[0]["methods"]["bayeskino"] == {"successes": 3, "rate": 0.75}
    assert rows[0]["methods"]["replay"] == {"successes": 1, "rate": 0.25}
    assert np.isnan(rows[2]["methods"]["bayeskino"]["rate"])
    assert rows[1]["centre"] == [0.3, -0.2, 0.6] and rows[1]["radius"] == pytest.approx(0.04)
    # consistent with the per-method summary: every trial used candidate 0
    assert method_summary(_results())["bayeskino"]["successes"] == rows[0]["methods"]["bayeskino"]["successes"]


def test_obstacle_table_has_one_row_per_candidate() -> None:
    lines = obstacle_table_markdown(_results()).splitlines()
    assert lines[0].count("success") == 2 and len(lines) == 2 + 3
    assert "| 0 | (0.40, 0.10, 0.50) | 0.050 | 4 | 3/4 (75 %) | 1/4 (25 %) |" == lines[2]
    assert lines[4].endswith("| 0 | — | — |")
    only = obstacle_table_markdown(_results(), methods=("replay",)).splitlines()
    assert only[0].count("success") == 1
