"""Every notebook executes in smoke mode (NumPyro's test_examples idiom).

The executed notebooks are written to ``docs/tutorials/`` (git-ignored), where the docs build
renders them with their outputs.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py"))
#: Notebooks that run the quick pipeline share its stage cache: run them in one xdist group.
PIPELINE_NOTEBOOKS = ("04_planning", "05_evaluation")
PARAMS = [
    pytest.param(p, id=p.stem, marks=[pytest.mark.xdist_group("pipeline")] if p.stem in PIPELINE_NOTEBOOKS else [])
    for p in NOTEBOOKS
]


@pytest.mark.slow
@pytest.mark.parametrize("path", PARAMS)
def test_notebook_runs_in_smoke_mode(path: Path, tmp_path: Path) -> None:
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    nb = jupytext.read(path)
    env_backup = dict(os.environ)
    os.environ.update(BAYESKINO_SMOKE="1", JAX_PLATFORMS="cpu", MPLBACKEND="Agg", BAYESKINO_NOTEBOOK_OUT=str(tmp_path))
    try:
        client = nbclient.NotebookClient(
            nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
        )
        client.execute()
    finally:
        os.environ.clear()
        os.environ.update(env_backup)
    out = ROOT / "docs" / "tutorials" / f"{path.stem}.ipynb"
    out.parent.mkdir(parents=True, exist_ok=True)
    import nbformat

    nbformat.write(nb, out)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    assert sum(c.cell_type == "code" for c in nb.cells) >= 3
