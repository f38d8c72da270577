"""Fig. 6 drawing with hand-made paths: the right artists in the right colours."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

import matplotlib.pyplot as plt
from matplotlib.colors import to_rgba

from bayeskino.errors import ValidationError
from bayeskino.viz.plans import PlanPanel, plot_plan_grid


def test_four_panels_with_paths_obstacles_and_goals(tmp_path):
    t = np.linspace(0, 1, 50)[:, None]
    demo = np.hstack([t, np.sin(3 * t), 0.3 + 0 * t])
    gen = demo + 0.05
    panels = [
        PlanPanel(
            [gen],
            [demo, demo + 0.01],
            spheres=np.array([[0.5, 0.5, 0.3, 0.05], [0.2, 0.4, 0.3, 0.04]]),
            goals=np.array([[1.0, np.sin(3.0), 0.3]]),
            title=f"scene {i}",
        )
        for i in range(4)
    ]
    fig = plot_plan_grid(panels)
    assert len(fig.axes) == 4
    ax = fig.axes[0]
    colours = [to_rgba(line.get_color()) for line in ax.get_lines()]
    assert colours.count(to_rgba("tab:green")) == 2 and colours.count(to_rgba("tab:blue")) == 1
    assert len(ax.collections) >= 3  # two spheres + the goal crosses
    assert ax.get_title() == "scene 0"
    fig.savefig(tmp_path / "f.png", dpi=40)
    assert (tmp_path / "f.png").stat().st_size > 1000
    plt.close(fig)


def test_bad_paths_are_rejected():
    with pytest.raises(ValidationError, match=r"\(T, 3\)"):
        plot_plan_grid([PlanPanel([np.zeros((5, 2))])])
    with pytest.raises(ValidationError, match="at least one panel"):
        plot_plan_grid([])


def test_the_grid_names_the_method_and_notes_skipped_trials():
    t = np.linspace(0, 1, 20)[:, None]
    path = np.hstack([t, t, t])
    panel = PlanPanel([path], [path + 0.1], plan_label="generated (bayeskino)")
    fig = plot_plan_grid([panel], title="planned by 'bayeskino'", caption="Skipped: failed trial 2.")
    assert fig._suptitle is not None and fig._suptitle.get_text() == "planned by 'bayeskino'"
    assert "Skipped: failed trial 2." in [x.get_text() for x in fig.texts]
    labels = [h.get_label() for h in fig.axes[0].get_legend().get_lines()]
    assert "generated (bayeskino)" in [txt.get_text() for txt in fig.axes[0].get_legend().get_texts()], labels
    plt.close(fig)
