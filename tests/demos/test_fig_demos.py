"""paper_figures/fig_demos.py renders in smoke mode."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")
SCRIPT = Path(__file__).parents[2] / "paper_figures" / "fig_demos.py"


def test_fig_demos_smoke(tmp_path):
    spec = importlib.util.spec_from_file_location("fig_demos", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    written = mod.main(tmp_path, smoke=True)
    assert [p.name for p in written] == ["fig_demos.png"]
    assert written[0].stat().st_size > 20_000  # a real picture, not an empty canvas
