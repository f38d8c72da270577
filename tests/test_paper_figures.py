"""Every script in paper_figures/ runs in smoke mode and writes a non-empty image."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted([*(ROOT / "paper_figures").glob("fig*.py"), *(ROOT / "paper_figures").glob("table_*.py")])
#: Scripts that draw from the quick pipeline run share its stages with tests/test_pipeline.py.
PIPELINE_SCRIPTS = ("fig2_state_sequences", "fig6_plans", "table_success_rate")
PARAMS = [
    pytest.param(p, id=p.stem, marks=[pytest.mark.xdist_group("pipeline")] if p.stem in PIPELINE_SCRIPTS else [])
    for p in SCRIPTS
]


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"paper_figures_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_figure_of_the_paper_has_a_script() -> None:
    names = {p.stem for p in SCRIPTS}
    assert {"fig_demos", "fig2_state_sequences", "fig5_primitives", "fig6_plans", "fig7_snapshots"} <= names
    assert "table_success_rate" in names
    readme = (ROOT / "paper_figures" / "README.md").read_text()
    assert all(n in readme for n in names)


@pytest.mark.slow
@pytest.mark.parametrize("path", PARAMS)
# smoke fits run 10-20 sweeps: their duration laws are still broad enough to reach max_duration
@pytest.mark.filterwarnings("ignore::bayeskino.errors.HSMMDurationWarning")
def test_figure_script_runs_in_smoke_mode(path: Path, tmp_path: Path) -> None:
    written = _load(path).main(tmp_path, smoke=True)
    images = [Path(p) for p in written if str(p).endswith(".png")]
    assert images, f"{path.name} wrote no PNG"
    for img in images:
        assert img.is_file() and img.stat().st_size > 5_000, img
