"""The run report: ``report.md`` for people, ``report.json`` for machines, and the figures."""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
import platform
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bayeskino.containers.evaluation import TrialResults

__all__ = [
    "convergence_table_markdown",
    "convergence_warnings",
    "hsmm_convergence",
    "method_summary",
    "obstacle_summary",
    "obstacle_table_markdown",
    "rhat_threshold",
    "scene_summary",
    "scene_table_markdown",
    "strict_json",
    "trial_table_markdown",
    "write_report",
]


def _config_json(obj: Any) -> Any:
    # The pipeline hashes this form into its stage keys (non-finite floats as "inf"/"nan" strings);
    # changing it would recompute every cached stage. report.json is written with strict_json.
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _config_json(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [_config_json(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return repr(obj)
    return obj


def strict_json(obj: Any) -> Any:
    """``obj`` as plain JSON values: nested dicts and lists, non-finite floats as None.

    Dataclasses become dicts of their fields, mappings dicts with str keys, tuples, lists and
    numpy arrays lists, numpy scalars Python scalars, enums their values, paths strings; NaN and
    ±inf become None (JSON has no such numbers). Other objects are written as ``str(obj)``.

    Args:
        obj: a report value (configs, containers' diagnostics mappings, summaries).

    Returns:
        A value that ``json.dumps(..., allow_nan=False)`` accepts.
    """
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, enum.Enum):
        return strict_json(obj.value)
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: strict_json(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): strict_json(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return strict_json(obj.tolist())
    if isinstance(obj, tuple | list):
        return [strict_json(v) for v in obj]
    if hasattr(obj, "__array__"):  # e.g. a framework array that slipped through
        return strict_json(np.asarray(obj).tolist())
    return str(obj)


def rhat_threshold() -> float:
    """Split R-hat above which an HSMM fit counts as unconverged (:data:`bayeskino.hsmm.fit.RHAT_THRESHOLD`)."""
    from bayeskino.hsmm.fit import RHAT_THRESHOLD  # the fit warns at the same number

    return float(RHAT_THRESHOLD)


def _verdict(rhats: list[float], threshold: float) -> str:
    if any(r > threshold for r in rhats):  # inf (constant chains that differ) included
        return "chains disagree"
    if all(math.isfinite(r) for r in rhats):
        return "converged"
    return "too few draws to tell"


def hsmm_convergence(posteriors: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Per slice, the HSMM fit's convergence diagnostics and a verdict against :func:`rhat_threshold`.

    Args:
        posteriors: slice name -> :class:`~bayeskino.containers.HSMMPosterior`.

    Returns:
        Per slice: ``num_used_states``, ``num_chains``, ``num_warmup``, ``num_samples`` (per chain),
        ``rhat_log_likelihood``, ``rhat_num_segments`` (split R-hat; NaN: too few draws, inf:
        constant chains that differ), ``ess_log_likelihood``, ``ess_num_segments`` (bulk ESS, draws),
        ``coarsening`` (ζ, the likelihood exponent used; 1 = the ordinary posterior),
        ``coarsening_tau`` (when ζ was set from the data's autocorrelation time, else None) and
        ``verdict``: ``"converged"``, ``"chains disagree"`` (an R-hat above the threshold) or
        ``"too few draws to tell"``.
    """
    threshold = rhat_threshold()
    out: dict[str, dict[str, Any]] = {}
    for s, post in posteriors.items():
        d, cfg = post.diagnostics, post.config
        nan = float("nan")
        rhats = [float(d.get("rhat_log_likelihood", nan)), float(d.get("rhat_num_segments", nan))]
        out[s] = {
            "num_used_states": len(post.used_states),
            "num_chains": int(cfg.num_chains),
            "num_warmup": int(cfg.num_warmup),
            "num_samples": int(cfg.num_samples),
            "rhat_log_likelihood": rhats[0],
            "rhat_num_segments": rhats[1],
            "ess_log_likelihood": float(d.get("ess_log_likelihood", nan)),
            "ess_num_segments": float(d.get("ess_num_segments", nan)),
            "coarsening": cfg.coarsening if isinstance(cfg.coarsening, str) else float(cfg.coarsening),
            "coarsening_tau": float(d["coarsening_tau"]) if "coarsening_tau" in d else None,
            "verdict": _verdict(rhats, threshold),
        }
    return out


def _rhat(x: float) -> str:
    return "∞" if x == math.inf else _fmt(x, ".2f")


def convergence_table_markdown(posteriors: Mapping[str, Any]) -> str:
    """The HSMM convergence table (one row per slice) as Markdown; see :func:`hsmm_convergence`."""
    lines = [
        "| slice | states used | chains × (warm-up + kept) | R-hat log-lik | R-hat #segments "
        "| ESS log-lik / #segments | ζ | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s, c in hsmm_convergence(posteriors).items():
        zeta = c["coarsening"] if isinstance(c["coarsening"], str) else f"{c['coarsening']:.3g}"
        lines.append(
            f"| {s} | {c['num_used_states']} | {c['num_chains']} × ({c['num_warmup']} + {c['num_samples']}) "
            f"| {_rhat(c['rhat_log_likelihood'])} | {_rhat(c['rhat_num_segments'])} "
            f"| {_fmt(c['ess_log_likelihood'], '.0f')} / {_fmt(c['ess_num_segments'], '.0f')} | {zeta} "
            f"| {'**' + c['verdict'] + '**' if c['verdict'] == 'chains disagree' else c['verdict']} |"
        )
    return "\n".join(lines)


def convergence_warnings(posteriors: Mapping[str, Any]) -> list[str]:
    """One line per slice whose HSMM chains disagree (split R-hat above :func:`rhat_threshold`).

    Args:
        posteriors: slice name -> :class:`~bayeskino.containers.HSMMPosterior`.

    Returns:
        The warning lines (empty when every fit converged or cannot be judged).
    """
    threshold = rhat_threshold()
    lines = []
    for s, c in hsmm_convergence(posteriors).items():
        if c["verdict"] != "chains disagree":
            continue
        lines.append(
            f"the HSMM fit of slice {s!r} has not converged: split R-hat {_rhat(c['rhat_log_likelihood'])} "
            f"(log-likelihood), {_rhat(c['rhat_num_segments'])} (number of segments) > {threshold:g}, "
            f"ESS {_fmt(c['ess_log_likelihood'], '.0f')} draws; its chains disagree, and the downstream stages "
            "use the draw of highest joint density. Run more chains or warm-up sweeps "
            "(docs/getting-started.md, 'HSMM convergence')."
        )
    return lines


def versions() -> dict[str, str]:
    """Versions of Python and of the libraries the run used (for report.json)."""
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for name in ("bayeskino", "numpy", "scipy", "jax", "numpyro", "torch", "pyro-ppl", "pytorch-kinematics", "mujoco"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _finite(values: list[float]) -> np.ndarray:
    a = np.asarray(values, float)
    return a[np.isfinite(a)]


def _median(values: list[float]) -> float:
    a = _finite(values)
    return float(np.median(a)) if a.size else float("nan")


def method_summary(trials: TrialResults) -> dict[str, dict[str, Any]]:
    """Per method: success rate with its 95 % Wilson interval, failure causes, times, dynamics metrics."""
    out: dict[str, dict[str, Any]] = {}
    for m in trials.methods:
        rs = trials.of(m)
        rate, lo, hi = trials.success_rate(m)
        times = _finite([r.time_s for r in rs])
        ok = [r for r in rs if r.success]
        out[m] = {
            "trials": len(rs),
            "successes": len(ok),
            "success_rate": rate,
            "wilson95": [lo, hi],
            "failures": dict(Counter(r.failure for r in rs if not r.success)),
            "time_median_s": float(np.median(times)) if times.size else float("nan"),
            "time_p90_s": float(np.percentile(times, 90)) if times.size else float("nan"),
            "shake_present": float(np.mean([r.shake_present for r in rs])),
            "shake_peak_hz_median": _median([r.shake_peak_hz for r in rs]),
            "shake_amplitude_ratio_median": _median([r.shake_amplitude_ratio for r in ok]),
            "dtw_to_demo_median_m": _median([r.dtw_to_demo for r in ok]),
        }
    return out


def _fmt(x: float, spec: str = ".3f") -> str:
    return "—" if not np.isfinite(x) else format(x, spec)


def trial_table_markdown(trials: TrialResults) -> str:
    """The comparison table (one row per method) as Markdown."""
    summary = method_summary(trials)
    lines = [
        "| method | success | 95 % Wilson | median / p90 planning time (s) | shake kept | shake peak (Hz) "
        "| DTW to demo (m) | main failures |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m, s in summary.items():
        fails = ", ".join(f"{k} ×{v}" for k, v in sorted(s["failures"].items(), key=lambda kv: -kv[1])[:3]) or "—"
        lines.append(
            f"| {m} | {s['successes']}/{s['trials']} ({100 * s['success_rate']:.0f} %) "
            f"| [{100 * s['wilson95'][0]:.1f}, {100 * s['wilson95'][1]:.1f}] % "
            f"| {_fmt(s['time_median_s'], '.2f')} / {_fmt(s['time_p90_s'], '.2f')} "
            f"| {100 * s['shake_present']:.0f} % | {_fmt(s['shake_peak_hz_median'], '.2f')} "
            f"| {_fmt(s['dtw_to_demo_median_m'])} | {fails} |"
        )
    return "\n".join(lines)


def obstacle_summary(trials: TrialResults) -> list[dict[str, Any]]:
    """Per candidate obstacle: where it is and how each method fared in the trials that used it.

    Every trial draws two candidates, so a candidate's success rate is marginal over its partners.
    A candidate on which the replayed demonstrations collide blocks the demonstrated motion;
    one on which the planner too fails mostly marks where the learnt motions run out of detours.

    Returns:
        One dict per candidate, in index order: ``index``, ``centre`` (3,) m, ``radius`` m,
        ``trials`` (how many used it), and per method ``{"successes": k, "rate": k / trials}``
        under ``methods`` (rate NaN for an unused candidate).
    """
    out: list[dict[str, Any]] = []
    by_method = {m: trials.of(m) for m in trials.methods}
    for i, sphere in enumerate(np.asarray(trials.candidate_obstacles, float)):
        used = {m: [r for r in rs if i in r.obstacles] for m, rs in by_method.items()}
        n = len(used[trials.methods[0]]) if trials.methods else 0
        methods = {}
        for m, rs in used.items():
            k = sum(r.success for r in rs)
            methods[m] = {"successes": k, "rate": k / len(rs) if rs else float("nan")}
        out.append(
            {"index": i, "centre": sphere[:3].tolist(), "radius": float(sphere[3]), "trials": n, "methods": methods}
        )
    return out


def obstacle_table_markdown(trials: TrialResults, methods: tuple[str, ...] | None = None) -> str:
    """Success by candidate obstacle, one row per candidate, as Markdown.

    Args:
        trials: the evaluation's results.
        methods: the methods to show; default the first method and ``replay`` (when run).
    """
    if methods is None:
        methods = tuple(dict.fromkeys(m for m in (trials.methods[0], "replay") if m in trials.methods))
    lines = [
        "| candidate | centre (m) | radius (m) | trials | " + " | ".join(f"{m} success" for m in methods) + " |",
        "|---|---|---|---|" + "---|" * len(methods),
    ]
    for row in obstacle_summary(trials):
        cells = []
        for m in methods:
            k, rate = row["methods"][m]["successes"], row["methods"][m]["rate"]
            cells.append("—" if not row["trials"] else f"{k}/{row['trials']} ({100 * rate:.0f} %)")
        x, y, z = row["centre"]
        lines.append(
            f"| {row['index']} | ({x:.2f}, {y:.2f}, {z:.2f}) | {row['radius']:.3f} | {row['trials']} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)


def scene_summary(trials: TrialResults) -> list[dict[str, Any]]:
    """Per given scene (``bayeskino run --scenes``): its obstacles and how each method fared in its trials.

    Returns:
        One dict per scene, in order: ``index``, ``name``, ``obstacles`` (count per kind, the
        table not counted), ``trials`` (its seeds), and per method ``{"successes": k, "rate": k /
        trials, "failures": {cause: count}}`` under ``methods``.
    """
    out: list[dict[str, Any]] = []
    by_method = {m: trials.of(m) for m in trials.methods}
    for j, scene in enumerate(trials.scenes):
        methods = {}
        for m, rs in by_method.items():
            mine = [r for r in rs if r.scene == j]
            k = sum(r.success for r in mine)
            methods[m] = {
                "successes": k,
                "rate": k / len(mine) if mine else float("nan"),
                "failures": dict(Counter(r.failure for r in mine if not r.success)),
            }
        n = sum(r.scene == j for r in by_method[trials.methods[0]]) if trials.methods else 0
        kinds = dict(Counter(o.kind for o in scene.obstacles))
        out.append({"index": j, "name": scene.name, "obstacles": kinds, "trials": n, "methods": methods})
    return out


def scene_table_markdown(trials: TrialResults, methods: tuple[str, ...] | None = None) -> str:
    """Success by given scene, one row per scene, as Markdown (``methods``: default all)."""
    methods = tuple(trials.methods) if methods is None else methods
    lines = [
        "| scene | obstacles | seeds | " + " | ".join(f"{m} success" for m in methods) + " |",
        "|---|---|---|" + "---|" * len(methods),
    ]
    for row in scene_summary(trials):
        cells = []
        for m in methods:
            r = row["methods"][m]
            top = max(r["failures"].items(), key=lambda kv: kv[1])[0] if r["failures"] else ""
            cells.append(f"{r['successes']}/{row['trials']}" + (f" ({top})" if top else ""))
        kinds = ", ".join(f"{k} ×{v}" for k, v in row["obstacles"].items())
        lines.append(f"| {row['name']} | {kinds or 'none'} | {row['trials']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _stage_json(record: Any) -> dict[str, Any]:
    """A :class:`bayeskino.pipeline.StageRecord` as report.json's entry: ``status`` reused/computed and its fields."""
    out = {"status": "reused" if record.reused else "computed"}
    out.update(
        {f.name: getattr(record, f.name) for f in dataclasses.fields(record) if f.name not in ("label", "reused")}
    )
    return out


def _stages_intro() -> str:
    return (
        "A stage is reused from the cache when its inputs, settings and code (the bayeskino version and a hash "
        "of the source files it depends on, `bayeskino.pipeline.STAGE_SOURCES`) are those of an earlier run; "
        "`bayeskino run --fresh` recomputes every stage."
    )


def _stage_cells(record: Any) -> str:
    """The artifact / code hash / version cells of one row of the *Stages* table (dashes: not cached)."""
    if record is None:
        return "— | — | —"
    status = f"reused (computed {record.computed_at})" if record.reused else "computed"
    return f"{status} | `{record.code_hash}` | {record.version}"


def write_report(result: Any, config: Any, *, seed: int, figures: bool = True) -> dict[str, Any]:
    """Write ``report.md``, ``report.json`` and (optionally) the figures into ``result.run_dir``.

    Args:
        result: a :class:`bayeskino.pipeline.PipelineResult`.
        config: its :class:`bayeskino.pipeline.PipelineConfig`.
        seed: the run's seed.
        figures: also draw the figures (``figures/*.png``).

    Returns:
        The content of ``report.json``.
    """
    run_dir = Path(result.run_dir)
    slices: dict[str, Any] = {}
    for s, post in result.posteriors.items():
        lib = result.libraries[s]
        slices[s] = {
            "used_states": [int(x) for x in post.used_states],
            "num_used_states": len(post.used_states),
            "library_types": list(lib.states),
            "num_variants": len(lib.variants),
            "hsmm_diagnostics": dict(post.diagnostics),
            "calibration": dict(lib.calibration),
        }
    convergence = hsmm_convergence(result.posteriors)
    report: dict[str, Any] = {
        "name": config.name,
        "seed": seed,
        "config": config,
        "versions": versions(),
        "timings_s": dict(result.timings),
        "reused_stages": list(result.reused),
        # per cached stage: reused or computed, its key, and the code (hash, version) that computed it
        "stages": {label: _stage_json(r) for label, r in getattr(result, "stages", {}).items()},
        "slices": slices,
        "hsmm_convergence": {"rhat_threshold": rhat_threshold(), "slices": convergence},
    }
    fig_paths: list[str] = []
    if figures:
        from bayeskino.figures import write_run_figures

        fig_paths = [str(p.relative_to(run_dir)) for p in write_run_figures(result, run_dir / "figures", seed=seed)]
    report["figures"] = fig_paths
    md = [f"# bayeskino run `{config.name}`", ""]
    unconverged = [s for s, c in convergence.items() if c["verdict"] == "chains disagree"]
    if unconverged:
        md += [
            f"**Warning: the HSMM fit of {', '.join(unconverged)} has not converged** (split R-hat above "
            f"{rhat_threshold():g}; *HSMM convergence* below).",
            "",
        ]
    if result.trials is not None:
        summary = method_summary(result.trials)
        report["trials"] = {
            "num_trials": result.trials.num_trials,
            "seed": result.trials.seed,
            "methods": summary,
            "candidate_obstacles": result.trials.candidate_obstacles.tolist(),
            "obstacles": obstacle_summary(result.trials),
            "scenes": scene_summary(result.trials),
            "per_trial": [
                {
                    "trial": r.trial,
                    "method": r.method,
                    "obstacles": r.obstacles.tolist(),
                    "scene": r.scene,
                    "success": r.success,
                    "failure": r.failure,
                    "time_s": r.time_s,
                }
                for r in result.trials.results
            ],
        }
        head = result.trials.methods[0]
        s = summary[head]
        md += [
            f"**Success rate ({head}): {s['successes']}/{s['trials']} = {100 * s['success_rate']:.1f} %** "
            f"(95 % Wilson interval {100 * s['wilson95'][0]:.1f}–{100 * s['wilson95'][1]:.1f} %"
            + ("; the paper reports 91 % over 100 runs)." if not result.trials.in_scenes else ")."),
            "",
        ]
        if result.trials.in_scenes:
            per = result.trials.config.get("seeds_per_scene", "?")
            md += [
                f"{result.trials.num_trials} trials: {len(result.trials.scenes)} given scenes × {per} planner seeds "
                "(`bayeskino run --scenes`).",
                "",
                trial_table_markdown(result.trials),
                "",
                "## Scenes",
                "",
                "Successes per scene out of its seeds (in brackets the most frequent failure).",
                "",
                scene_table_markdown(result.trials),
                "",
            ]
        else:
            md += [
                f"{result.trials.num_trials} trials, two random obstacles each out of "
                f"{len(result.trials.candidate_obstacles)} candidates made to interfere with the demonstrations "
                "(protocol: docs/evaluation.md).",
                "",
                trial_table_markdown(result.trials),
                "",
                "## Obstacles",
                "",
                "Success in the trials that used each candidate (each trial uses two, so a rate is marginal over "
                "the partner). Where the replay fails, the candidate blocks the demonstrated motion.",
                "",
                obstacle_table_markdown(result.trials),
                "",
            ]
    md += [
        "## HSMM convergence",
        "",
        f"Split R-hat over the chains (above {rhat_threshold():g} the chains disagree: they have not mixed, or "
        "the posterior has several modes; ∞: constant chains that differ) and bulk ESS of the log-likelihood "
        "and of the number of segments; ζ is the likelihood exponent (1: the ordinary posterior). The stages "
        "downstream use the draw of highest joint density. What to do about a disagreement: "
        "docs/getting-started.md, *HSMM convergence*.",
        "",
        convergence_table_markdown(result.posteriors),
        "",
    ]
    md += ["## Stages", "", _stages_intro(), "", "| stage | time (s) | artifact | code hash | bayeskino |",
           "|---|---|---|---|---|"]  # fmt: skip
    records = getattr(result, "stages", {})
    md += [f"| {k} | {v:.1f} | {_stage_cells(records.get(k))} |" for k, v in result.timings.items()]
    md += ["", "## Slices", "", "| slice | used HSMM states | primitive types | variants |", "|---|---|---|---|"]
    md += [
        f"| {s} | {v['num_used_states']} | {len(v['library_types'])} | {v['num_variants']} |" for s, v in slices.items()
    ]
    if fig_paths:
        md += ["", "## Figures", ""] + [f"![{p}]({p})" for p in fig_paths]
    md += ["", f"Reused stages: {', '.join(result.reused) or 'none'}.", ""]  # details: the Stages table
    report = strict_json(report)
    _atomic_write(run_dir / "report.json", json.dumps(report, indent=2, allow_nan=False))
    _atomic_write(run_dir / "report.md", "\n".join(md))
    return report
