"""The run's figures: the success-rate chart keeps its legend off the bars; Fig. 6's caption (issue 23.7)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

import matplotlib.pyplot as plt
from matplotlib.patches import Rectangle

from bayeskino.containers import TrialResult, TrialResults
from bayeskino.figures import figure_success, plans_caption
from bayeskino.viz.success import plot_success_rates


def _rows(failed: set[int], n: int = 10) -> list[TrialResult]:
    return [
        TrialResult(i, "bayeskino", i, np.array([0, 1]), i not in failed, "pick:timeout" if i in failed else "", 1.0,
                    np.ones(3))
        for i in range(n)
    ]  # fmt: skip


def test_success_chart_legend_covers_no_bar():
    methods = ["bayeskino", "algorithm1", "algorithm1_published", "replay", "rrtconnect"]
    rates = [0.97, 0.12, 0.11, 0.0, 0.0]
    fig = plot_success_rates(methods, rates, [(0.92, 0.99), (0.07, 0.2), (0.06, 0.19), (0, 0.04), (0, 0.04)],
                             num_trials=100)  # fmt: skip
    ax = fig.axes[0]
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    bars = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert len(bars) == len(methods)
    for bar in bars:
        assert not legend.overlaps(bar.get_window_extent())
    assert "Success rate per method" in ax.get_title()
    assert [t.get_text() for t in ax.get_xticklabels()] == methods
    plt.close(fig)


def test_figure_success_writes_an_honest_file_name(tmp_path):
    rows = _rows({2}, 4) + [
        TrialResult(i, "replay", i, np.array([0, 1]), False, "x", 1.0, np.ones(3)) for i in range(4)
    ]
    trials = TrialResults(tuple(rows), ("bayeskino", "replay"), 4, 0, np.zeros((2, 4)))
    (path,) = figure_success(trials, tmp_path, dpi=40)
    assert path.name == "fig_success_rate.png" and path.stat().st_size > 1000


def test_plans_caption_lists_the_failed_trials_skipped():
    text = plans_caption(_rows({2, 5}), [0, 1, 3, 4], "bayeskino")
    assert "trials 0, 1, 3, 4 of 10 (the first successful ones)" in text
    assert "Skipped: failed trial 2." in text  # trial 5 lies after the last panel: not skipped
    assert "2 of 10 'bayeskino' trials failed in all." in text
    none_ok = plans_caption(_rows(set(range(10))), [0, 1], "replay")
    assert "no trial succeeded" in none_ok and "Skipped" not in none_ok
    assert "trials 0, 1 of 10" in none_ok
