"""The success-rate bar chart: success per method with its 95 % Wilson interval, the paper's 91 % line."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from bayeskino.errors import ValidationError

__all__ = ["plot_success_rates"]


def plot_success_rates(
    methods: Sequence[str],
    rates: Sequence[float],
    intervals: Sequence[tuple[float, float]],
    *,
    num_trials: int,
    reference: float | None = 0.91,
    setting: str = "two random obstacles each",
) -> Figure:
    """A bar per method (the first in blue), its 95 % interval as error bars, the legend beside the axes.

    Args:
        methods: (M,) method names, the first the one the run is about.
        rates: (M,) success rates in [0, 1].
        intervals: (M,) ``(low, high)`` interval ends in [0, 1].
        num_trials: trials per method (for the title).
        reference: a success rate to draw as a dashed line (the paper's 91 %), or None.
        setting: what the trials were, after the count in the title.

    Returns:
        The matplotlib figure; nothing is drawn over the bars but their own labels.
    """
    r = np.asarray(rates, float)
    iv = np.asarray(intervals, float).reshape(-1, 2)
    if not (len(methods) == r.size == iv.shape[0]) or r.size == 0:
        raise ValidationError(
            f"plot_success_rates needs one rate and one interval per method, got {len(methods)} methods, "
            f"{r.size} rates and {iv.shape[0]} intervals."
        )
    fig, ax = plt.subplots(figsize=(1.4 * r.size + 2.0, 3.4))
    x = np.arange(r.size)
    err = np.clip(np.stack([r - iv[:, 0], iv[:, 1] - r]), 0.0, None)
    ax.bar(x, 100 * r, color=["tab:blue"] + ["tab:gray"] * (r.size - 1), yerr=100 * err, capsize=4)
    for xi, ri, top in zip(x, r, np.maximum(r, iv[:, 1]), strict=True):  # above the error bar
        ax.annotate(f"{100 * ri:.0f} %", (xi, 100 * top), xytext=(0, 3), textcoords="offset points",
                    ha="center", va="bottom", fontsize=8)  # fmt: skip
    if reference is not None:
        ax.axhline(100 * reference, color="tab:red", ls="--", lw=1, label=f"paper: {100 * reference:.0f} %")
    ax.set_xticks(x, list(methods), rotation=20, ha="right")
    ax.set_ylabel("success over trials (%)")
    ax.set_ylim(0, 112)
    ax.set_title(f"Success rate per method: {num_trials} trials, {setting}\n(bars: 95 % Wilson intervals)")
    if reference is not None:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # beside the axes, not on a bar
    fig.tight_layout()
    return fig
