"""The run report's tables and files, on hand-made trial results and posteriors with known values."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from bayeskino.containers import TrialResult, TrialResults
from bayeskino.containers._validate import FrozenDict
from bayeskino.report import (
    convergence_table_markdown,
    convergence_warnings,
    hsmm_convergence,
    method_summary,
    obstacle_summary,
    obstacle_table_markdown,
    rhat_threshold,
    strict_json,
    write_report,
)


def _results() -> TrialResults:
    """4 trials x 2 methods over 3 candidates; candidate 2 is never drawn."""
    pairs = [(0, 1), (0, 1), (1, 0), (0, 1)]
    planner_ok = [True, False, True, True]
    replay_ok = [False, False, False, True]
    rows = []
    for t, (pair, a, b) in enumerate(zip(pairs, planner_ok, replay_ok, strict=True)):
        for m, ok in (("bayeskino", a), ("replay", b)):
            rows.append(TrialResult(t, m, t, np.array(pair), ok, "" if ok else "place:timeout", 1.0, np.ones(3)))
    spheres = np.array([[0.4, 0.1, 0.5, 0.05], [0.3, -0.2, 0.6, 0.04], [0.1, 0.0, 0.9, 0.06]])
    return TrialResults(tuple(rows), ("bayeskino", "replay"), 4, 0, spheres)


def test_obstacle_summary_counts_the_trials_that_used_each_candidate() -> None:
    rows = obstacle_summary(_results())
    assert [r["trials"] for r in rows] == [4, 4, 0]
    assert rows[0]["methods"]["bayeskino"] == {"successes": 3, "rate": 0.75}
    assert rows[0]["methods"]["replay"] == {"successes": 1, "rate": 0.25}
    assert np.isnan(rows[2]["methods"]["bayeskino"]["rate"])
    assert rows[1]["centre"] == [0.3, -0.2, 0.6] and rows[1]["radius"] == pytest.approx(0.04)
    # consistent with the per-method summary: every trial used candidate 0
    assert method_summary(_results())["bayeskino"]["successes"] == rows[0]["methods"]["bayeskino"]["successes"]


def test_obstacle_table_has_one_row_per_candidate() -> None:
    lines = obstacle_table_markdown(_results()).splitlines()
    assert lines[0].count("success") == 2 and len(lines) == 2 + 3
    assert "| 0 | (0.40, 0.10, 0.50) | 0.050 | 4 | 3/4 (75 %) | 1/4 (25 %) |" == lines[2]
    assert lines[4].endswith("| 0 | — | — |")
    only = obstacle_table_markdown(_results(), methods=("replay",)).splitlines()
    assert only[0].count("success") == 1


# --- strict report.json and the HSMM convergence table (issue 23, items 2 and 3) -----------------


def _strict_loads(text: str):
    def refuse(name):
        raise AssertionError(f"bare {name} in report.json")

    return json.loads(text, parse_constant=refuse)


def _posterior(rhat_ll: float, rhat_seg: float, *, ess: float = 150.0, zeta: float = 1.0, tau: float | None = None):
    """An object with the HSMMPosterior fields the report reads."""
    diag = FrozenDict(
        {
            "rhat_log_likelihood": rhat_ll,
            "rhat_num_segments": rhat_seg,
            "ess_log_likelihood": ess,
            "ess_num_segments": float("nan"),
            "num_used_states": 3.0,
            "time_s": np.float32(1.5),
            **({} if tau is None else {"coarsening_tau": tau}),
        }
    )
    config = SimpleNamespace(num_chains=2, num_warmup=100, num_samples=100, coarsening=zeta)
    return SimpleNamespace(used_states=np.array([0, 2, 5]), diagnostics=diag, config=config)


def _posteriors() -> dict:
    return {
        "pick": _posterior(1.01, 1.0),
        "place": _posterior(50.8, float("inf"), ess=1.0, zeta=0.25, tau=4.0),
        "reset": _posterior(float("nan"), float("nan")),
    }


def test_convergence_verdicts_use_the_fits_threshold() -> None:
    from bayeskino.hsmm.fit import RHAT_THRESHOLD

    assert rhat_threshold() == RHAT_THRESHOLD == 1.1
    conv = hsmm_convergence(_posteriors())
    assert [c["verdict"] for c in conv.values()] == ["converged", "chains disagree", "too few draws to tell"]
    assert conv["place"]["coarsening"] == 0.25 and conv["place"]["coarsening_tau"] == 4.0
    assert conv["pick"]["coarsening_tau"] is None and conv["pick"]["num_used_states"] == 3
    # just above the threshold disagrees, at it does not
    edge = hsmm_convergence({"a": _posterior(1.1, 1.0), "b": _posterior(1.0, 1.1001)})
    assert edge["a"]["verdict"] == "converged" and edge["b"]["verdict"] == "chains disagree"
    lines = convergence_warnings(_posteriors())
    assert len(lines) == 1 and "'place'" in lines[0] and "50.80" in lines[0] and "∞" in lines[0]
    table = convergence_table_markdown(_posteriors()).splitlines()
    assert len(table) == 2 + 3
    assert table[3] == "| place | 3 | 2 × (100 + 100) | 50.80 | ∞ | 1 / — | 0.25 | **chains disagree** |"


def test_strict_json_nests_mappings_and_nulls_non_finite_numbers() -> None:
    from bayeskino.containers import PlannerConfig

    obj = {
        "diag": FrozenDict({"a": np.float32(1.5), "b": float("inf"), "c": FrozenDict({"d": np.nan})}),
        "arr": np.array([1.0, np.nan]),
        "cfg": PlannerConfig(),
        "t": (np.int64(3), np.bool_(True)),
    }
    out = strict_json(obj)
    assert out["diag"] == {"a": 1.5, "b": None, "c": {"d": None}}
    assert out["arr"] == [1.0, None] and out["t"] == [3, True]
    assert isinstance(out["cfg"], dict) and out["cfg"]["max_iterations"] == PlannerConfig().max_iterations
    json.dumps(out, allow_nan=False)  # raises on any NaN / inf left


def test_report_json_is_strict_and_report_md_shows_convergence(tmp_path) -> None:
    from bayeskino.pipeline import PipelineConfig

    posts = _posteriors()
    libs = {
        s: SimpleNamespace(states=(0, 2), variants=(1, 2, 3), calibration=FrozenDict({"0/cal_cov90": np.nan}))
        for s in posts
    }
    trials = _results()
    result = SimpleNamespace(
        run_dir=tmp_path, posteriors=posts, libraries=libs, trials=trials, timings={"trials": 2.0, "total": 3.0},
        reused=("hsmm-pick",), demos=None,
    )  # fmt: skip
    returned = write_report(result, PipelineConfig(), seed=0, figures=False)
    text = (tmp_path / "report.json").read_text()
    report = _strict_loads(text)
    assert report == returned
    place = report["slices"]["place"]
    assert isinstance(place["hsmm_diagnostics"], dict) and isinstance(place["calibration"], dict)
    assert place["hsmm_diagnostics"]["rhat_log_likelihood"] == 50.8
    assert place["hsmm_diagnostics"]["rhat_num_segments"] is None  # inf
    assert place["calibration"] == {"0/cal_cov90": None}
    assert report["hsmm_convergence"]["rhat_threshold"] == 1.1
    assert report["hsmm_convergence"]["slices"]["place"]["verdict"] == "chains disagree"
    assert isinstance(report["config"]["planner"], dict)
    assert report["trials"]["methods"]["bayeskino"]["successes"] == 3
    md = (tmp_path / "report.md").read_text()
    assert "## HSMM convergence" in md and "**chains disagree**" in md
    assert "**Warning: the HSMM fit of place has not converged**" in md
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporary files
