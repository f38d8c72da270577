"""Fig. 7: snapshots of the simulated run, as a labelled panel grid (matplotlib only).

:func:`plot_snapshots` lays out images rendered by MuJoCo (``bayeskino.sim.render_frames``);
:func:`plot_capsule_snapshots` is the fallback without OpenGL: it draws the arm's collision
capsules (``bayeskino.sim.render.capsule_segments``) as thick 3-D lines with the scene's
obstacles; :func:`save_gif` writes an animation of rendered frames.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.errors import ValidationError

__all__ = ["FIG7_LABELS", "plot_capsule_snapshots", "plot_snapshots", "save_gif"]

#: The paper's panel captions for Fig. 7.
FIG7_LABELS: tuple[str, ...] = (
    "(a) initial posture",
    "(b) picking",
    "(c) shaking",
    "(d) shaking",
    "(e) shaking",
    "(f) placing",
)


def _grid(n: int, ncols: int) -> tuple[int, int]:
    ncols = max(1, min(ncols, n))
    return int(np.ceil(n / ncols)), ncols


def _check_labels(n: int, labels: Sequence[str] | None) -> Sequence[str]:
    if labels is None:
        return [f"({chr(ord('a') + i)})" for i in range(n)]
    if len(labels) != n:
        raise ValidationError(f"{len(labels)} labels for {n} snapshots; give one label per snapshot.")
    return labels


def plot_snapshots(
    images: np.ndarray,
    labels: Sequence[str] | None = None,
    *,
    times: Sequence[float] | None = None,
    ncols: int = 3,
    panel_width: float = 3.2,
    title: str | None = None,
) -> Figure:
    """A grid of rendered snapshots with captions, like the paper's Fig. 7.

    Args:
        images: (N, H, W, 3) uint8 RGB frames.
        labels: (N,) captions (default (a), (b), ...).
        times: (N,) times of the frames, s, appended to the captions.
        ncols: panels per row.
        panel_width: width of one panel, inches.
        title: figure title.

    Returns:
        The figure.
    """
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] not in (3, 4):
        raise ValidationError(f"images must be (N, H, W, 3), got {images.shape}.")
    n = images.shape[0]
    labels = _check_labels(n, labels)
    rows, cols = _grid(n, ncols)
    aspect = images.shape[1] / images.shape[2]
    fig, axes = plt.subplots(
        rows, cols, figsize=(panel_width * cols, panel_width * aspect * rows + 0.35 * rows), squeeze=False
    )
    for i, ax in enumerate(axes.ravel()):
        ax.set_axis_off()
        if i >= n:
            continue
        ax.imshow(images[i])
        caption = labels[i] if times is None else f"{labels[i]}, t = {times[i]:.1f} s"
        ax.set_title(caption, fontsize=9, y=-0.12)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(pad=0.4)
    return fig


def _draw_obstacle(ax: plt.Axes, o: Obstacle, color: str, alpha: float) -> None:
    if o.kind == "sphere":
        u, v = np.mgrid[0 : 2 * np.pi : 16j, 0 : np.pi : 9j]
        r = o.size[0]
        c = o.position
        ax.plot_wireframe(
            c[0] + r * np.cos(u) * np.sin(v),
            c[1] + r * np.sin(u) * np.sin(v),
            c[2] + r * np.cos(v),
            color=color,
            linewidth=0.5,
            alpha=alpha,
        )
    elif o.kind == "box":
        h = 0.5 * o.size
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        world = corners @ o.pose[:3, :3].T + o.pose[:3, 3]
        for i in range(8):
            for j in range(i + 1, 8):
                if np.sum(np.abs(corners[i] - corners[j]) > 1e-12) == 1:
                    ax.plot(*world[[i, j]].T, color=color, linewidth=0.8, alpha=alpha)
    else:
        world = o.world_vertices
        ax.scatter(*world.T, s=1, color=color, alpha=alpha)


def plot_capsule_snapshots(
    segments: np.ndarray,
    radii: np.ndarray,
    scene: Scene,
    labels: Sequence[str] | None = None,
    *,
    trails: Sequence[np.ndarray | None] | None = None,
    points: np.ndarray | None = None,
    times: Sequence[float] | None = None,
    ncols: int = 3,
    view: tuple[float, float] = (16.0, 30.0),
    title: str | None = None,
) -> Figure:
    """Renderer-free snapshots: the arm's capsules as thick lines in 3-D, with the obstacles.

    Args:
        segments: (N, C, 2, 3) capsule end points per snapshot, m.
        radii: (C,) capsule radii, m (line widths scale with them).
        scene: table and obstacles.
        labels: (N,) captions.
        trails: per snapshot, an optional (K, 3) end-effector path, m.
        points: (P, 3) goal points drawn as crosses (Fig. 6's markers), m.
        times: (N,) times of the snapshots, s.
        ncols: panels per row.
        view: (elevation, azimuth) of the 3-D axes, degrees (the default matches
            ``bayeskino.sim.render.CameraView``'s three-quarter view).
        title: figure title.

    Returns:
        The figure.
    """
    segments = np.asarray(segments, float)
    if segments.ndim != 4 or segments.shape[2:] != (2, 3):
        raise ValidationError(f"segments must be (N, C, 2, 3), got {segments.shape}.")
    n = segments.shape[0]
    labels = _check_labels(n, labels)
    rows, cols = _grid(n, ncols)
    fig = plt.figure(figsize=(3.3 * cols, 3.2 * rows))
    widths = 200.0 * np.asarray(radii, float)  # points; about the capsule's diameter at this scale
    for i in range(n):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        for o in scene.obstacles:
            _draw_obstacle(ax, o, "tab:red", 0.8)
        if scene.table is not None:
            t = scene.table
            h = 0.5 * t.size
            x0, x1, y0, y1 = t.position[0] - h[0], t.position[0] + h[0], t.position[1] - h[1], t.position[1] + h[1]
            z = t.position[2] + h[2]
            xx, yy = np.meshgrid([x0, x1], [y0, y1])
            ax.plot_surface(xx, yy, np.full_like(xx, z), color="tan", alpha=0.35, linewidth=0)
        for c in range(segments.shape[1]):
            a, b = segments[i, c]
            ax.plot(*np.stack([a, b]).T, color="0.55", linewidth=widths[c], solid_capstyle="round")
        if trails is not None and trails[i] is not None:
            ax.plot(*np.asarray(trails[i]).T, color="tab:blue", linewidth=1.2)
        if points is not None:
            ax.scatter(*np.asarray(points).T, marker="x", color="k", s=30)
        ax.set_xlim(-0.3, 0.9)
        ax.set_ylim(-0.6, 0.6)
        ax.set_zlim(0.0, 1.2)
        ax.set_box_aspect((1.2, 1.2, 1.2))
        ax.view_init(*view)
        ax.set_axis_off()
        caption = labels[i] if times is None else f"{labels[i]}, t = {times[i]:.1f} s"
        ax.set_title(caption, fontsize=9, y=-0.05)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(pad=0.3)
    return fig


def save_gif(images: np.ndarray, path: str | os.PathLike[str], *, fps: float = 10.0) -> Path:
    """Write frames as an animated GIF (through matplotlib's Pillow dependency).

    Args:
        images: (N, H, W, 3) uint8 frames.
        path: target ``.gif``.
        fps: frames per second.

    Returns:
        The path written.
    """
    from PIL import Image

    images = np.asarray(images)
    if images.ndim != 4 or images.shape[0] < 1:
        raise ValidationError(f"images must be (N, H, W, 3) with N >= 1, got {images.shape}.")
    path = Path(path)
    frames = [Image.fromarray(np.ascontiguousarray(im[..., :3])) for im in images]
    tmp = path.with_name(f".{path.name}.tmp")
    frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0)
    os.replace(tmp, path)
    return path
