"""Primitive motions as the planner checks and measures them: check points, path length, the variant table."""

from __future__ import annotations

import numpy as np

from bayeskino.containers import PrimitiveLibrary, SampleSpace
from bayeskino.errors import SampleSpaceError
from bayeskino.interfaces import densify

__all__ = ["checkpoints", "path_length", "variant_table"]


def checkpoints(path: np.ndarray, step: float) -> np.ndarray:
    """The configurations a motion check of ``path`` tests, at resolution ``step``.

    A primitive's phase grid is usually much finer than the check resolution (200 points for a
    motion of a few tenths of a radian), so checking every grid point repeats work. Grid points
    are kept where the path's cumulative max-norm length crosses a multiple of ``step`` / 4
    (the first and last always), then :func:`~bayeskino.interfaces.densify` fills any gap wider
    than ``step`` / 2: every dropped grid point lies within ``step`` / 4 (max-norm, rad) of a
    kept one and consecutive checked configurations differ by at most ``step`` / 2 — twice as
    fine as densifying the grid guarantees, because the grid's extra points used to make the
    checks finer than ``step`` in practice and a safety margin sized for that should still hold.

    Args:
        path: (P, J) joint waypoints, rad.
        step: check resolution, rad (> 0).

    Returns:
        (T, J) the configurations to check, first and last row of ``path`` included.
    """
    path = np.asarray(path, float)
    if path.shape[0] < 3:
        return densify(path, 0.5 * step)
    c = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(path, axis=0)).max(axis=1))])
    b = np.floor(c / (0.25 * step))
    keep = np.empty(c.size, bool)
    keep[0] = keep[-1] = True
    keep[1:-1] = b[1:-1] != b[:-2]
    return densify(path[keep], 0.5 * step)


def path_length(q: np.ndarray) -> float:
    """Joint-space length Σ ||q[t+1] − q[t]||₂ of a (T, J) path, rad."""
    q = np.asarray(q, float)
    return float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum()) if q.shape[0] > 1 else 0.0


def variant_table(space: SampleSpace, library: PrimitiveLibrary) -> np.ndarray:
    """(V, P, J) the trajectory dq of every column of the sample space, in column order.

    Raises:
        SampleSpaceError: the space and the library disagree on types, variants or grids.
    """
    if tuple(int(s) for s in space.states) != tuple(library.states):
        raise SampleSpaceError(
            f"sample space states {space.states.tolist()} differ from library states {list(library.states)}; "
            "build the space from this library."
        )
    lookup = {(v.state, v.index): v for v in library.variants}
    rows = []
    for c in range(space.variant_state.size):
        key = (int(space.states[space.variant_state[c]]), int(space.variant_index[c]))
        if key not in lookup:
            raise SampleSpaceError(f"sample space column {c} refers to variant {key} missing from the library.")
        rows.append(lookup[key].dq)
    shapes = {r.shape for r in rows}
    if len(shapes) != 1:
        raise SampleSpaceError(f"all variants must share one phase grid and joint count, got shapes {sorted(shapes)}.")
    return np.stack(rows)
