"""Loader of the real kinesthetic recordings with hand-labelled phases (``../shared/data/real_segmentation``).

The files are not shipped with the repository (their licence is the source's, see the README
there); CI has them at ``../shared``. :func:`load` skips the calling test with the reason when
they are absent. Every recording is prepared as the docs tell a user to prepare theirs:
:func:`bayeskino.hsmm.features.motion_features` (resampled to 25 Hz, velocities appended).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

#: Where the recordings live: ``BAYESKINO_REAL_DATA`` or ``<repo>/../shared/data/real_segmentation``.
REAL_DIR = Path(
    os.environ.get("BAYESKINO_REAL_DATA", Path(__file__).resolve().parents[2] / "shared" / "data" / "real_segmentation")
)


def load(name: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Features and labels of one recording set.

    Args:
        name: ``"fender_wiping"`` (3 demonstrations, 7 KUKA joint angles) or ``"peeling"`` (2
            bimanual demonstrations, 26 end-effector and force/torque signals).

    Returns:
        ``(features, labels)``: per demonstration (T_n, 2F) ``[signals, velocities]`` at 25 Hz and
        the (T_n,) hand-made labels at the same samples.
    """
    from bayeskino.hsmm.features import motion_features

    path = REAL_DIR / f"{name}.npz"
    if not path.is_file():
        pytest.skip(f"real recordings not found at {path} (they live in ../shared, not in the repository)")
    data = np.load(path)
    feats, labels = [], []
    if name == "fender_wiping":
        for i in range(3):
            f, z = motion_features(data[f"q{i}"], float(data[f"dt{i}"]), labels=data[f"z{i}"])
            feats.append(f)
            labels.append(z)
    elif name == "peeling":
        for i in range(2):
            f, z = motion_features(data[f"x{i}"], float(data["dt"]), labels=data[f"z{i}"])
            feats.append(f)
            labels.append(z)
    else:  # pragma: no cover - a typo in a test
        raise ValueError(f"unknown recording set {name!r}")
    return feats, labels
