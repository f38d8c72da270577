"""The paper's result table: success over 100 trials with two random obstacles (paper: 91 %).

Usage: ``python paper_figures/table_success_rate.py --out DIR [--quick]``. Writes
``table_success_rate.md`` (every method in the same trials: success with its 95 % Wilson
interval, planning times, the shake and DTW metrics, failures) and the same success rates as a
bar chart, ``fig_success_rate.png``. Full size runs the default 100-trial evaluation.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _common import pipeline_result


def main(out_dir: str | os.PathLike[str], *, smoke: bool) -> list[Path]:
    """Write the table (``table_success_rate.md``) and its chart (``fig_success_rate.png``) into ``out_dir``."""
    from bayeskino.figures import figure_success
    from bayeskino.report import trial_table_markdown

    result = pipeline_result(smoke=smoke, trials=100)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / "table_success_rate.md"
    md.write_text(trial_table_markdown(result.trials) + "\n")
    return [md, *figure_success(result.trials, out, dpi=80 if smoke else 200)]


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="paper_figures/out", help="output folder")
    ap.add_argument("--quick", action="store_true", help="smoke mode: quick pipeline, 3 trials")
    a = ap.parse_args()
    for p in main(a.out, smoke=a.quick):
        print(p)
