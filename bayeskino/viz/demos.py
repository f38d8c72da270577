"""Figures of demonstrations: joint angles coloured by phase, tool paths in the workspace.

Functions take arrays and containers only; tool paths are computed by the caller (for
example with :func:`bayeskino.kinematics.ee_pose`), so this module needs no kinematics.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import offset_copy
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from bayeskino.containers.demos import DemoSet

__all__ = ["phase_colors", "plot_demos_figure", "plot_joint_phases", "plot_tool_paths", "spread_labels"]

_GOAL_STYLE = {"bottle": ("tab:red", "o"), "tray": ("tab:green", "s"), "rest": ("black", "^")}


def phase_colors(num_phases: int) -> np.ndarray:
    """(P, 4) RGBA colours, one per phase label (tab10, then tab20 for more than 10 phases)."""
    cmap = plt.get_cmap("tab10" if num_phases <= 10 else "tab20")
    return np.array([cmap(i % cmap.N) for i in range(num_phases)])


def _segments(x: np.ndarray) -> np.ndarray:
    """(T, D) points -> (T - 1, 2, D) consecutive segments."""
    return np.stack([x[:-1], x[1:]], axis=1)


def plot_joint_phases(
    ax: Axes,
    t: np.ndarray,
    q: np.ndarray,
    phase: np.ndarray | None,
    *,
    colors: np.ndarray | None = None,
    joint_names: Sequence[str] | None = None,
    linewidth: float = 1.4,
    label_size: float = 6.0,
) -> None:
    """Draw every joint angle over time, each segment coloured by its phase label.

    Args:
        ax: target axes.
        t: (T,) time, s.
        q: (T, J) joint angles, rad.
        phase: (T,) int phase labels, or None (all grey).
        colors: (P, 4) colour per phase label (default :func:`phase_colors`).
        joint_names: (J,) labels written at the right end of each line (``joint_3`` as ``J3``), spread
            apart vertically where lines end close together (:func:`spread_labels`).
        linewidth: line width, points.
        label_size: font size of the joint labels, points.
    """
    lab = np.zeros(t.size, int) if phase is None else np.asarray(phase)
    cols = phase_colors(int(lab.max()) + 1) if colors is None else colors
    seg_col = cols[lab[:-1]] if phase is not None else np.tile([0.4, 0.4, 0.4, 1.0], (t.size - 1, 1))
    for j in range(q.shape[1]):
        pts = np.column_stack([t, q[:, j]])
        ax.add_collection(LineCollection(_segments(pts), colors=seg_col, linewidths=linewidth))
    ax.set_xlim(t[0], t[-1])
    pad = 0.05 * (q.max() - q.min() + 1e-9)
    lo, hi = q.min() - pad, q.max() + pad
    ax.set_ylim(lo, hi)
    if joint_names is not None:
        # one label height in data units, so that labels of joints ending close together do not overprint
        fig = ax.get_figure()
        height_pt = ax.get_position().height * fig.get_figheight() * 72.0 if fig is not None else 100.0
        gap = label_size * 1.15 / max(height_pt, 1.0) * (hi - lo)
        text_y = spread_labels(q[-1], gap)
        shift = offset_copy(ax.transData, fig=fig, x=3.0, y=0.0, units="points")
        for j in range(q.shape[1]):
            ax.annotate(
                joint_names[j].replace("joint_", "J"),
                (t[-1], q[-1, j]),
                xytext=(t[-1], text_y[j]),
                textcoords=shift,
                fontsize=label_size,
                va="center",
                annotation_clip=False,
            )


def spread_labels(y: np.ndarray, min_gap: float) -> np.ndarray:
    """Label positions near ``y`` with neighbours at least ``min_gap`` apart, moved as little as possible.

    The least-squares positions under the gap constraints (isotonic regression of ``y - i * gap``
    in sorted order, by pool-adjacent-violators): labels that are already far enough apart stay
    where they are, and a cluster of close ones is spread evenly about its mean.

    Args:
        y: (N,) wanted positions (e.g. joint angles at the end of a line, rad).
        min_gap: smallest allowed distance between neighbouring labels, same units (>= 0).

    Returns:
        (N,) positions, in the order of ``y``; their sorted order is that of ``y``.
    """
    y = np.asarray(y, float)
    order = np.argsort(y, kind="stable")
    u = y[order] - min_gap * np.arange(y.size)
    # pool adjacent violators: blocks of (sum, count) with non-decreasing means
    sums: list[float] = []
    counts: list[int] = []
    for v in u:
        sums.append(float(v))
        counts.append(1)
        while len(sums) > 1 and sums[-2] / counts[-2] > sums[-1] / counts[-1]:
            s_last, c_last = sums.pop(), counts.pop()
            sums[-1] += s_last
            counts[-1] += c_last
    fitted = np.repeat([s / c for s, c in zip(sums, counts, strict=True)], counts)
    out = np.empty_like(y)
    out[order] = fitted + min_gap * np.arange(y.size)
    return out


def plot_tool_paths(
    ax: Axes,
    paths: Sequence[np.ndarray],
    phases: Sequence[np.ndarray | None] | None = None,
    *,
    colors: np.ndarray | None = None,
    goals: Mapping[str, np.ndarray] | None = None,
    bottle: tuple[np.ndarray, np.ndarray] | None = None,
    tray: tuple[np.ndarray, np.ndarray] | None = None,
    arms: Sequence[np.ndarray] = (),
) -> None:
    """Draw tool paths in a 3-D axes, coloured by phase, with goal points and objects.

    Args:
        ax: a 3-D axes (``projection="3d"``).
        paths: per demonstration, (T, 3) tool positions, m.
        phases: per demonstration, (T,) phase labels (None: one colour per demonstration).
        colors: (P, 4) colour per phase label.
        goals: goal name -> (N, 3) or (3,) points, m; drawn as markers (``bottle`` red circle,
            ``tray`` green square, ``rest`` black triangle).
        bottle: ``(base (3,), size (2,) radius and height)`` drawn as a vertical cylinder outline.
        tray: ``(base (3,), size (3,) edges)`` drawn as a rectangle on the table.
        arms: (L, 3) link-origin polylines of arm postures, drawn as grey stick figures.
    """
    if phases is not None and colors is None:
        colors = phase_colors(max(int(np.max(p)) for p in phases if p is not None) + 1)
    for n, path in enumerate(paths):
        lab = None if phases is None else phases[n]
        if lab is None:
            c: np.ndarray | str = plt.get_cmap("tab10")(n % 10)
            ax.plot(path[:, 0], path[:, 1], path[:, 2], color=c, lw=1.0)
        else:
            assert colors is not None
            ax.add_collection3d(Line3DCollection(_segments(path), colors=colors[np.asarray(lab)[:-1]], linewidths=1.0))
    for k, pts in enumerate(arms):
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color="0.55" if k else "0.25", lw=3.0 if k == 0 else 2.0, alpha=0.8)
        ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], color="0.35", s=6, depthshade=False)
    if bottle is not None:
        base, (r, h) = bottle
        a = np.linspace(0, 2 * np.pi, 40)
        for z in (0.0, h):
            ax.plot(base[0] + r * np.cos(a), base[1] + r * np.sin(a), np.full_like(a, base[2] + z), color="0.3", lw=0.8)
        for k in range(0, 40, 10):
            xk, yk = base[0] + r * np.cos(a[k]), base[1] + r * np.sin(a[k])
            ax.plot([xk, xk], [yk, yk], [base[2], base[2] + h], color="0.3", lw=0.8)
    if tray is not None:
        base, size = tray
        dx, dy = size[0] / 2, size[1] / 2
        xs = base[0] + np.array([-dx, dx, dx, -dx, -dx])
        ys = base[1] + np.array([-dy, -dy, dy, dy, -dy])
        ax.plot(xs, ys, np.full(5, base[2] + size[2]), color="0.3", lw=0.8)
    handles = []
    for name, pts in (goals or {}).items():
        col, mk = _GOAL_STYLE.get(name, ("tab:purple", "D"))
        p = np.atleast_2d(pts)
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], color=col, marker=mk, s=28, depthshade=False, edgecolors="white")
        handles.append(Line2D([], [], color=col, marker=mk, ls="", label=name))
    if handles:
        ax.legend(handles=handles, loc="upper left", fontsize=7, frameon=False)
    allp = np.concatenate([np.asarray(p) for p in paths] + [np.asarray(a) for a in arms] + [np.zeros((1, 3))])
    lo, hi = allp.min(0), allp.max(0)
    lo[2] = 0.0
    span = float((hi - lo).max()) / 2 + 0.02
    mid = (lo + hi) / 2
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(0.0, hi[2] + 0.02)
    ax.set_box_aspect((1.0, 1.0, (hi[2] + 0.02) / (2 * span)))
    ax.set_xlabel("x (m)", fontsize=7)
    ax.set_ylabel("y (m)", fontsize=7)
    ax.set_zlabel("z (m)", fontsize=7)
    ax.tick_params(labelsize=6)


def plot_demos_figure(
    demos: DemoSet,
    tool_paths: Sequence[np.ndarray],
    *,
    max_rows: int = 5,
    arms: Sequence[np.ndarray] = (),
    elev: float = 24.0,
    azim: float = -145.0,
) -> Figure:
    """The demonstrations at a glance: joint angles by phase (left), tool paths in 3-D (right).

    Args:
        demos: the demonstrations (phase labels and goals are used when present).
        tool_paths: per demonstration, (T, 3) tool positions in the robot base frame, m.
        max_rows: most demonstrations shown on the left.
        arms: (L, 3) link-origin polylines of arm postures to draw in the workspace.
        elev, azim: 3-D view angles, degrees.

    Returns:
        The matplotlib figure.
    """
    rows = min(len(demos), max_rows)
    names = demos.phase_names or ("unlabelled",)
    cols = phase_colors(len(names))
    fig = plt.figure(figsize=(14.0, 1.5 * rows + 0.8))
    grid = fig.add_gridspec(rows, 2, width_ratios=(1.0, 1.05), hspace=0.12, wspace=0.02, top=0.93)
    first = None
    for r in range(rows):
        d = demos.demos[r]
        ax = fig.add_subplot(grid[r, 0], sharex=first)
        first = first or ax
        plot_joint_phases(ax, d.t, d.q, d.phase, colors=cols, joint_names=demos.joint_names)
        ax.set_ylabel(f"{d.demo_id or r}\nq (rad)", fontsize=7)
        ax.tick_params(labelsize=6)
        for name, rr in demos.slices.items():
            a = rr[r][0]
            if a > 0:
                ax.axvline(d.t[a], color="0.2", lw=0.8, ls="--")
                ax.text(d.t[a], ax.get_ylim()[1], f" {name}", fontsize=6, va="top")
        if r < rows - 1:
            ax.tick_params(labelbottom=False)
    assert first is not None
    first.set_xlim(0, max(d.t[-1] for d in demos.demos[:rows]))
    fig.axes[rows - 1].set_xlabel("time (s)", fontsize=7)
    ax3 = fig.add_subplot(grid[:, 1], projection="3d")
    task = demos.task
    plot_tool_paths(
        ax3,
        tool_paths,
        [d.phase for d in demos.demos] if demos.phase_names else None,
        colors=cols,
        goals=dict(demos.goals) or None,
        bottle=None if task is None else (task.bottle_base, task.bottle_size),
        tray=None if task is None else (task.tray_base, task.tray_size),
        arms=arms,
    )
    ax3.view_init(elev=elev, azim=azim)
    handles = [Line2D([], [], color=cols[i], lw=2, label=n) for i, n in enumerate(names)]
    fig.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.985), ncol=len(names), fontsize=7, frameon=False
    )
    return fig
