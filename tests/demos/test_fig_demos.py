"""paper_figures/fig_demos.py renders in smoke mode; joint labels that end together are spread apart."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
SCRIPT = Path(__file__).parents[2] / "paper_figures" / "fig_demos.py"


def test_fig_demos_smoke(tmp_path):
    spec = importlib.util.spec_from_file_location("fig_demos", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    written = mod.main(tmp_path, smoke=True)
    assert [p.name for p in written] == ["fig_demos.png"]
    assert written[0].stat().st_size > 20_000  # a real picture, not an empty canvas


def test_spread_labels_keeps_far_labels_and_spreads_close_ones_evenly():
    from bayeskino.viz.demos import spread_labels

    y = np.array([0.0, 0.01, 1.0, -0.005, 2.0])
    out = spread_labels(y, 0.1)
    np.testing.assert_array_equal(np.argsort(out), np.argsort(y))  # order kept
    assert np.diff(np.sort(out)).min() >= 0.1 - 1e-12
    assert out[2] == 1.0 and out[4] == 2.0  # far enough from the others: not moved
    np.testing.assert_allclose(out[[3, 0, 1]], np.array([-0.1, 0.0, 0.1]) + y[[3, 0, 1]].mean())  # even, about the mean
    np.testing.assert_array_equal(spread_labels(y, 0.0), y)
    np.testing.assert_allclose(spread_labels(np.zeros(3), 0.2), [-0.2, 0.0, 0.2], atol=1e-12)


def test_joint_labels_ending_together_do_not_overprint():
    import matplotlib.pyplot as plt

    from bayeskino.viz.demos import plot_joint_phases

    t = np.linspace(0.0, 10.0, 200)
    ends = np.array([0.0, 0.02, 3.0, -2.0, -0.01, 1.6, 1.5])  # J1, J2, J5 end within 0.03 rad of each other
    q = np.linspace(0.0, 1.0, t.size)[:, None] * ends[None, :]
    fig, ax = plt.subplots(figsize=(6.0, 1.5))
    plot_joint_phases(ax, t, q, None, joint_names=[f"joint_{j + 1}" for j in range(7)])
    fig.canvas.draw()
    boxes = {txt.get_text(): txt.get_window_extent() for txt in ax.texts}
    assert sorted(boxes) == [f"J{j + 1}" for j in range(7)]
    names = sorted(boxes)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert not boxes[a].overlaps(boxes[b]), (a, b)
    plt.close(fig)
