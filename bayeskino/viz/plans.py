"""Fig. 6: demonstrated (green) and generated (blue) end-effector paths among obstacles (red).

Takes plain arrays (the figure script computes end-effector paths with the robot's FK), so this
module needs only matplotlib and numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from bayeskino.errors import ValidationError

__all__ = ["PlanPanel", "plot_plan_grid", "plot_plans"]

DEMO_COLOR = "tab:green"
PLAN_COLOR = "tab:blue"
OBSTACLE_COLOR = "tab:red"


@dataclass(frozen=True)
class PlanPanel:
    """One panel of Fig. 6.

    Attributes:
        plan_paths: generated end-effector paths, each (T, 3) m (one per slice, or one overall).
        demo_paths: demonstrated end-effector paths, each (T, 3) m.
        spheres: (S, 4) obstacle spheres as (x, y, z, radius), m.
        meshes: other obstacles (boxes, meshes) as world-frame triangle meshes: one
            ``(vertices (V, 3) m, faces (F, 3) int)`` pair each.
        goals: (G, 3) goal points, m (pick, shake, place, reset...).
        title: panel title.
        plan_label: legend label of the generated paths (e.g. ``"generated (bayeskino)"``).
    """

    plan_paths: Sequence[np.ndarray]
    demo_paths: Sequence[np.ndarray] = ()
    spheres: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    meshes: Sequence[tuple[np.ndarray, np.ndarray]] = ()
    goals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    title: str = ""
    plan_label: str = "generated"


def _check_path(p: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(p, float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
        raise ValidationError(f"{what} must be (T, 3) positions in m, got shape {a.shape}.")
    return a


def _sphere(ax: Axes, centre: np.ndarray, radius: float, n: int = 14) -> None:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2 + 1))
    x = centre[0] + radius * np.cos(u) * np.sin(v)
    y = centre[1] + radius * np.sin(u) * np.sin(v)
    z = centre[2] + radius * np.cos(v)
    ax.plot_surface(x, y, z, color=OBSTACLE_COLOR, alpha=0.45, linewidth=0, shade=True)  # type: ignore[attr-defined]


def plot_plans(ax: Axes, panel: PlanPanel) -> Axes:
    """Draw one panel into a 3-D axes (``projection="3d"``).

    Args:
        ax: a 3-D matplotlib axes.
        panel: paths, obstacles and goals.

    Returns:
        ``ax``.
    """
    for i, p in enumerate(panel.demo_paths):
        a = _check_path(p, f"demo_paths[{i}]")
        ax.plot(
            a[:, 0], a[:, 1], a[:, 2], color=DEMO_COLOR, lw=1.0, alpha=0.7, label="demonstrated" if i == 0 else None
        )
    for i, p in enumerate(panel.plan_paths):
        a = _check_path(p, f"plan_paths[{i}]")
        ax.plot(a[:, 0], a[:, 1], a[:, 2], color=PLAN_COLOR, lw=1.6, label=panel.plan_label if i == 0 else None)
    spheres = np.asarray(panel.spheres, float).reshape(-1, 4)
    for s in spheres:
        _sphere(ax, s[:3], float(s[3]))
    mesh_points = []
    for i, (v, f) in enumerate(panel.meshes):
        v, f = np.asarray(v, float), np.asarray(f, np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or (f.size and f.max() >= len(v)):
            raise ValidationError(f"meshes[{i}] must be (V, 3) vertices and (F, 3) vertex indices.")
        ax.add_collection3d(  # type: ignore[attr-defined]
            Poly3DCollection(v[f], facecolor=OBSTACLE_COLOR, alpha=0.35, edgecolor="none")
        )
        mesh_points.append(v)
    goals = np.asarray(panel.goals, float).reshape(-1, 3)
    if goals.size:
        ax.scatter(goals[:, 0], goals[:, 1], goals[:, 2], marker="x", s=60, color="k", label="goals")  # type: ignore[misc]
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")  # type: ignore[attr-defined]
    if panel.title:
        ax.set_title(panel.title)
    pts = [np.asarray(p, float) for p in (*panel.demo_paths, *panel.plan_paths)] + [goals]
    if spheres.size:
        pts.append(np.concatenate([spheres[:, :3] - spheres[:, 3:], spheres[:, :3] + spheres[:, 3:]]))
    pts += mesh_points
    allp = np.concatenate([p for p in pts if p.size])
    lo, hi = allp.min(0), allp.max(0)
    c, r = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)  # type: ignore[attr-defined]
    return ax


def plot_plan_grid(
    panels: Sequence[PlanPanel], *, ncols: int = 2, panel_size: float = 4.0, title: str = "", caption: str = ""
) -> Figure:
    """Fig. 6: a grid of 3-D panels (four scenes with two obstacles each in the paper).

    Args:
        panels: one :class:`PlanPanel` per scene.
        ncols: panels per row.
        panel_size: inches per panel.
        title: figure title above the panels (e.g. which method drew the paths).
        caption: a note below the panels (e.g. which trials were left out, and why).

    Returns:
        The matplotlib figure (the first panel carries the legend).
    """
    if not panels:
        raise ValidationError("plot_plan_grid needs at least one panel.")
    nrows = int(np.ceil(len(panels) / ncols))
    fig = plt.figure(figsize=(panel_size * ncols, panel_size * nrows))
    for i, panel in enumerate(panels):
        ax = fig.add_subplot(nrows, ncols, i + 1, projection="3d")
        plot_plans(ax, panel)
        if i == 0:
            ax.legend(loc="upper left", fontsize=8)
    top = 1.0 - (0.35 if title else 0.0) / fig.get_figheight()
    bottom = (0.1 + 0.18 * (caption.count("\n") + 1)) / fig.get_figheight() if caption else 0.0
    fig.tight_layout(rect=(0.0, bottom, 1.0, top))
    if title:
        fig.suptitle(title, fontsize=10, y=1.0 - 0.05 / fig.get_figheight(), va="top")
    if caption:
        fig.text(0.01, 0.05 / fig.get_figheight(), caption, fontsize=8, ha="left", va="bottom", wrap=True)
    return fig
