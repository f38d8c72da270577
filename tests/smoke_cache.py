"""Where the quick pipeline run of the smoke tests lives (shared with the notebooks and figure scripts)."""

from __future__ import annotations

import os
from pathlib import Path

#: The quick run's folder; its stage artifacts are in ``SMOKE_DIR / "stages"``. The notebooks
#: (``notebooks/04_planning.py``, ``05_evaluation.py``) and ``paper_figures/_common.py`` use the
#: same place, so CI computes the quick stages once.
SMOKE_DIR = (
    Path(os.environ.get("BAYESKINO_SMOKE_CACHE", Path(__file__).resolve().parents[1] / "runs" / "ci-smoke")) / "quick"
)
