"""Fig. 5: generated primitive variants in the workspace beside the extracted instances (cyan).

Takes plain arrays (the figure script computes the end-effector paths with FK), so this module
needs only matplotlib and numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from bayeskino.errors import ValidationError

__all__ = ["INSTANCE_COLOR", "PrimitivePanel", "plot_primitives"]

INSTANCE_COLOR = "cyan"
VARIANT_CMAP = "viridis"


@dataclass(frozen=True)
class PrimitivePanel:
    """One panel of Fig. 5: one primitive type.

    Attributes:
        title: panel title (e.g. "shaking").
        variant_paths: end-effector paths of the generated variants, each (P, 3), m.
        instance_paths: end-effector paths of the extracted instances, each (T, 3), m.
        scores: (len(variant_paths),) normalised scores, used to colour the variants (or None).
    """

    title: str
    variant_paths: Sequence[np.ndarray]
    instance_paths: Sequence[np.ndarray] = ()
    scores: np.ndarray | None = None


def _check(path: np.ndarray, what: str) -> np.ndarray:
    p = np.asarray(path, float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
        raise ValidationError(f"plot_primitives: {what} must be (T, 3) with T >= 2, got {p.shape}.")
    if not np.all(np.isfinite(p)):
        raise ValidationError(f"plot_primitives: {what} contains NaN or inf.")
    return p


def plot_primitives(panels: Sequence[PrimitivePanel], *, ncols: int = 2, size: float = 4.2) -> Figure:
    """Draw each primitive type's variants (coloured by score) and its instances (cyan) in 3-D.

    Args:
        panels: one per primitive type.
        ncols: panels per row.
        size: panel size, inches.

    Returns:
        The figure.

    Raises:
        ValidationError: no panels, or a path that is not (T, 3).
    """
    if not panels:
        raise ValidationError("plot_primitives: needs at least one panel.")
    nrows = int(np.ceil(len(panels) / ncols))
    fig = plt.figure(figsize=(size * ncols, size * nrows))
    cmap = plt.get_cmap(VARIANT_CMAP)
    for i, panel in enumerate(panels):
        ax = fig.add_subplot(nrows, ncols, i + 1, projection="3d")
        variants = [_check(p, f"{panel.title} variant {j}") for j, p in enumerate(panel.variant_paths)]
        scores = np.ones(len(variants)) if panel.scores is None else np.asarray(panel.scores, float)
        rank = (scores - scores.min()) / max(float(np.ptp(scores)), 1e-12)
        for p, r in zip(variants, rank, strict=True):
            ax.plot(*p.T, color=cmap(0.15 + 0.7 * r), lw=0.8, alpha=0.8)
        for j, p in enumerate(panel.instance_paths):
            p = _check(p, f"{panel.title} instance {j}")
            ax.plot(*p.T, color=INSTANCE_COLOR, lw=2.0, label="demonstrated" if j == 0 else None)
        allp = np.concatenate(variants + [np.asarray(p, float) for p in panel.instance_paths])
        centre, half = allp.mean(0), max(float(np.ptp(allp, 0).max()) / 2, 0.02) * 1.1
        ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half))
        ax.set(zlim=(centre[2] - half, centre[2] + half), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
        ax.set_title(panel.title)
        if panel.instance_paths:
            ax.legend(loc="upper left", fontsize="small")
    fig.tight_layout()
    return fig
