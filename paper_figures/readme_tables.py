"""The README's *Where it stands* tables, printed as Markdown from runs' ``report.json``.

Usage::

    python paper_figures/readme_tables.py [runs/default/report.json]
    python paper_figures/readme_tables.py --seeds runs/seed0/report.json runs/seed1/report.json ...

The first form prints the method table of one run (method, success, 95 % Wilson interval,
shake kept), with the report's method names, and a line with the main method's failures and the
run's times; ``--seeds`` prints one row per run (seed, main method's success and interval, the
two Algorithm 1 variants, run time). Paste the output into README.md, so that its numbers are
the report's.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

#: What each of the default methods is (bayeskino.evaluation.default_methods), for the table.
DESCRIPTIONS = {
    "bayeskino": "Algorithm 1 + informed choice, goal completion, endpoint perturbations, collision repair with a "
    "null-space fallback, 8 restarts in the same iteration budget, backtracking to the previous slice, shake "
    "required",
    "algorithm1": "Algorithm 1 as described (every waypoint checked)",
    "algorithm1_published": "Algorithm 1 as printed (endpoint checks, then a dense re-check)",
    "replay": "replay of the nearest demonstration",
    "rrtconnect": "OMPL RRTConnect between the demonstrated goal configurations",
}


#: The two Algorithm 1 variants of the per-seed table.
ALGORITHM1 = ("algorithm1", "algorithm1_published")


def _reject_constant(name: str) -> None:
    raise ValueError(f"not strict JSON: bare {name}")


def load_report(path: str | Path) -> dict[str, Any]:
    """Read a run's ``report.json`` (strict JSON: a bare NaN or Infinity is refused)."""
    report = json.loads(Path(path).read_text(), parse_constant=_reject_constant)
    if "trials" not in report:
        raise SystemExit(f"{path}: the run has no trials (run `bayeskino run` without skipping the evaluation).")
    return report


def _pct(x: float | None) -> str:
    """A percentage with one decimal; 0 and 100 plain, as the README writes them."""
    if x is None:
        return "—"
    v = 100.0 * x
    return f"{v:.0f}" if round(v, 1) in (0.0, 100.0) else f"{v:.1f}"


def _wilson(m: Mapping[str, Any]) -> str:
    lo, hi = m["wilson95"]
    return f"{_pct(lo)}–{_pct(hi)} %"


def method_table(report: Mapping[str, Any]) -> str:
    """The method table of one run: ``| method | success | 95 % Wilson | shake kept |``."""
    lines = ["| method | success | 95 % Wilson | shake kept |", "|---|---|---|---|"]
    for name, m in report["trials"]["methods"].items():
        label = f"`{name}`" + (f": {DESCRIPTIONS[name]}" if name in DESCRIPTIONS else "")
        shake = "—" if m.get("shake_present") is None else f"{100 * m['shake_present']:.0f} %"
        lines.append(f"| {label} | {m['successes']}/{m['trials']} | {_wilson(m)} | {shake} |")
    return "\n".join(lines)


def _seconds(x: float | None) -> str:
    return "—" if x is None else f"{x:,.0f} s"


def run_note(report: Mapping[str, Any]) -> str:
    """One line: the main method's failures by cause, the trials' and the run's wall time."""
    head, m = next(iter(report["trials"]["methods"].items()))
    fails = ", ".join(f"`{k}` ×{v}" for k, v in sorted(m["failures"].items(), key=lambda kv: (-kv[1], kv[0])))
    t = report.get("timings_s", {})
    fits = "HSMM fits reused" if _fits_reused(report) else "HSMM fits included"
    return (
        f"Seed {report['seed']}: {head} failures {fails or 'none'}; trials {_seconds(t.get('trials'))}, "
        f"run {_seconds(t.get('total'))} ({fits})."
    )


def _fits_reused(report: Mapping[str, Any]) -> bool:
    return any(s.startswith("hsmm-") for s in report.get("reused_stages", []))


def seeds_table(reports: Sequence[Mapping[str, Any]]) -> str:
    """One row per run: ``| --seed | <main method> | 95 % Wilson | algorithm1 / algorithm1_published | run |``."""
    head = next(iter(reports[0]["trials"]["methods"]))
    lines = [
        f"| `--seed` | {head} | 95 % Wilson | `algorithm1` / `algorithm1_published` | run |",
        "|---|---|---|---|---|",
    ]
    for rep in sorted(reports, key=lambda r: r["seed"]):
        methods = rep["trials"]["methods"]
        if head not in methods:
            raise SystemExit(f"seed {rep['seed']}: the report has no method {head!r}; compare runs of one method set.")
        m = methods[head]
        a1 = " / ".join(str(methods[k]["successes"]) if k in methods else "—" for k in ALGORITHM1)
        run = _seconds(rep.get("timings_s", {}).get("total")) + ("" if _fits_reused(rep) else ", HSMM fits included")
        lines.append(f"| {rep['seed']} | {m['successes']}/{m['trials']} | {_wilson(m)} | {a1} | {run} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> str:
    """Print (and return) the tables for the given ``report.json`` files."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reports", nargs="*", default=["runs/default/report.json"], help="report.json file(s)")
    ap.add_argument("--seeds", action="store_true", help="one row per report (the per-seed table)")
    a = ap.parse_args(argv)
    reports = [load_report(p) for p in a.reports]
    if a.seeds:
        text = seeds_table(reports)
    else:
        if len(reports) != 1:
            raise SystemExit("give one report.json, or --seeds for several.")
        text = method_table(reports[0]) + "\n\n" + run_note(reports[0])
    print(text)
    return text


if __name__ == "__main__":
    main(sys.argv[1:])
