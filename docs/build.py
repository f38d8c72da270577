"""Build the documentation: execute any notebook not yet executed (smoke mode), then MkDocs strict.

``tests/test_notebooks.py`` writes executed notebooks to ``docs/tutorials/``; this script only
executes the ones missing there, so CI executes each notebook once.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    """Execute missing tutorials and run ``mkdocs build --strict``; returns its exit code."""
    import jupytext
    import nbclient
    import nbformat

    out = ROOT / "docs" / "tutorials"
    out.mkdir(parents=True, exist_ok=True)
    os.environ.update(BAYESKINO_SMOKE="1", JAX_PLATFORMS="cpu", MPLBACKEND="Agg")
    for src in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py")):
        target = out / f"{src.stem}.ipynb"
        if target.is_file() and target.stat().st_mtime >= src.stat().st_mtime:
            continue
        print(f"executing {src.name}", flush=True)
        nb = jupytext.read(src)
        nbclient.NotebookClient(
            nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
        ).execute()
        nbformat.write(nb, target)
    return subprocess.call(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(ROOT / "site")], cwd=ROOT
    )


if __name__ == "__main__":
    raise SystemExit(main())
