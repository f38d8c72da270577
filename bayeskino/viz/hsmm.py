"""Figures of the segmentation: state sequences over joint angles (Fig. 2).

Functions take containers and numpy arrays only (no JAX, no arviz). Trace and rank plots of the
sampler are arviz's own (``arviz.plot_trace`` / ``arviz.plot_rank`` of ``hsmm.to_inference_data``;
see ``paper_figures/fig_hsmm_diagnostics.py``).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from bayeskino.containers.hsmm import HSMMPosterior

__all__ = ["plot_state_sequence", "plot_state_sequences", "state_colors"]


def state_colors(num_states: int) -> np.ndarray:
    """(K, 4) RGBA colours, one per state label (tab20)."""
    cmap = plt.get_cmap("tab20")
    return np.array([cmap(i % cmap.N) for i in range(num_states)])


def _bands(
    ax: Axes, t: np.ndarray, labels: np.ndarray, colors: np.ndarray, *, alpha: float, y0: float, y1: float
) -> None:
    cut = np.r_[0, np.flatnonzero(np.diff(labels)) + 1, labels.size]
    for a, b in itertools.pairwise(cut):
        t0 = t[a]
        t1 = t[b] if b < t.size else t[-1] + (t[-1] - t[-2])
        ax.axvspan(t0, t1, ymin=y0, ymax=y1, color=colors[int(labels[a]) % len(colors)], alpha=alpha, lw=0)


def plot_state_sequence(
    ax: Axes,
    t: np.ndarray,
    q: np.ndarray,
    states: np.ndarray,
    *,
    truth: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    truth_colors: np.ndarray | None = None,
) -> Axes:
    """Joint angles of one demonstration over time, background coloured by the inferred state.

    Args:
        ax: target axes.
        t: (T,) time, s.
        q: (T, J) joint angles, rad.
        states: (T,) inferred state labels.
        truth: optional (T,) ground-truth labels, drawn as a strip along the bottom.
        colors: (K, 4) state colours; truth_colors: colours of the truth labels.
    """
    colors = state_colors(int(states.max()) + 1) if colors is None else colors
    y0 = 0.1 if truth is not None else 0.0
    _bands(ax, t, states, colors, alpha=0.35, y0=y0, y1=1.0)
    if truth is not None:
        tc = plt.get_cmap("Set2")(np.arange(8)) if truth_colors is None else truth_colors
        _bands(ax, t, truth, tc, alpha=0.9, y0=0.0, y1=0.07)
    ax.plot(t, q, lw=0.9, color="k", alpha=0.8)
    ax.set_xlim(t[0], t[-1])
    ax.set_ylabel("q (rad)")
    return ax


def plot_state_sequences(
    posterior: HSMMPosterior,
    times: Sequence[np.ndarray],
    angles: Sequence[np.ndarray],
    *,
    truth: Sequence[np.ndarray] | None = None,
    title: str | None = None,
) -> Figure:
    """Fig. 2: one row per demonstration, joint angles over the reference segmentation.

    Args:
        posterior: fitted posterior (its ``reference_states`` colour the background).
        times: per demonstration, (T_n,) time of the fitted slice, s.
        angles: per demonstration, (T_n, J) joint angles of the slice, rad.
        truth: optional per demonstration (T_n,) ground-truth phase labels (bottom strip).
        title: figure title.
    """
    n = posterior.num_sequences
    colors = state_colors(posterior.num_states)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.6 * n + 0.6), sharex=False, squeeze=False)
    for i in range(n):
        plot_state_sequence(
            axes[i, 0],
            np.asarray(times[i]),
            np.asarray(angles[i]),
            posterior.reference_states[i],
            truth=None if truth is None else np.asarray(truth[i]),
            colors=colors,
        )
        axes[i, 0].set_title(f"demonstration {i}", fontsize=8, loc="left")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title or f"{posterior.slice_name}: {posterior.used_states.size} states", fontsize=10)
    fig.tight_layout()
    return fig
