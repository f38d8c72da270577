"""paper_figures/readme_tables.py prints the README's tables from hand-made report.json files (issue 23.6)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "paper_figures" / "readme_tables.py"


@pytest.fixture(scope="module")
def tables():
    spec = importlib.util.spec_from_file_location("readme_tables", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _method(successes: int, lo: float, hi: float, shake: float | None, failures: dict | None = None) -> dict:
    return {"trials": 100, "successes": successes, "success_rate": successes / 100, "wilson95": [lo, hi],
            "failures": failures or {}, "shake_present": shake}  # fmt: skip


def _report(seed: int, bayeskino: int, total: float, *, reused: tuple = ()) -> dict:
    return {
        "seed": seed,
        "timings_s": {"trials": total - 15.0, "total": total},
        "reused_stages": list(reused),
        "trials": {
            "methods": {
                "bayeskino": _method(bayeskino, 0.915, 0.99, 0.97, {"pick:timeout": 3}),
                "algorithm1": _method(12, 0.07, 0.198, 0.12),
                "algorithm1_published": _method(11, 0.063, 0.186, 0.11),
                "replay": _method(0, 0.0, 0.037, None),
            }
        },
    }


def test_method_table_uses_the_reports_names_and_numbers(tables, tmp_path, capsys) -> None:
    path = tmp_path / "report.json"
    path.write_text(json.dumps(_report(0, 97, 1570.4, reused=("demos",))))
    text = tables.main([str(path)])
    assert capsys.readouterr().out.strip() == text
    lines = text.splitlines()
    assert lines[0] == "| method | success | 95 % Wilson | shake kept |"
    assert lines[2].startswith("| `bayeskino`: Algorithm 1 + informed choice") and lines[2].endswith(
        "| 97/100 | 91.5–99.0 % | 97 % |"
    )
    assert (
        lines[3] == "| `algorithm1`: Algorithm 1 as described (every waypoint checked) | 12/100 | 7.0–19.8 % | 12 % |"
    )
    assert lines[5] == "| `replay`: replay of the nearest demonstration | 0/100 | 0–3.7 % | — |"
    assert lines[-1] == (
        "Seed 0: bayeskino failures `pick:timeout` ×3; trials 1,555 s, run 1,570 s (HSMM fits included)."
    )


def test_seeds_table_has_one_row_per_run_in_seed_order(tables, tmp_path) -> None:
    paths = []
    for seed, ok, total, reused in ((1, 98, 710.0, ("hsmm-pick",)), (0, 97, 455.0, ())):
        p = tmp_path / f"s{seed}.json"
        p.write_text(json.dumps(_report(seed, ok, total, reused=reused)))
        paths.append(str(p))
    lines = tables.main(["--seeds", *paths]).splitlines()
    assert lines[0] == "| `--seed` | bayeskino | 95 % Wilson | `algorithm1` / `algorithm1_published` | run |"
    assert lines[2] == "| 0 | 97/100 | 91.5–99.0 % | 12 / 11 | 455 s, HSMM fits included |"
    assert lines[3] == "| 1 | 98/100 | 91.5–99.0 % | 12 / 11 | 710 s |"


def test_a_report_with_bare_nan_is_refused(tables, tmp_path) -> None:
    path = tmp_path / "report.json"
    path.write_text('{"seed": 0, "trials": {"methods": {}}, "x": NaN}')
    with pytest.raises(ValueError, match="bare NaN"):
        tables.load_report(path)
