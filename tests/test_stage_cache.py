"""The stage cache is keyed by the code that computes each stage: an edit of a stage's source
invalidates exactly that stage and the ones after it; the run says what it reused and from which code.

Everything here is cheap: keys are computed before any stage runs, and the cache is exercised
with a tiny DemoSet, so no HSMM is fitted and no CNMP trained.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bayeskino.containers import Demonstration, DemoSet
from bayeskino.errors import ConfigError
from bayeskino.pipeline import (
    STAGE_SOURCES,
    PipelineConfig,
    StageRecord,
    cache_key,
    stage_code_hashes,
    stage_keys,
)
from bayeskino.stage_cache import StageCache

PACKAGE = Path(__file__).resolve().parents[1] / "bayeskino"
ALL = {"demos", "hsmm-pick", "hsmm-place", "hsmm-reset", "library-pick", "library-place", "library-reset", "trials"}
AFTER_HSMM = ALL - {"demos"}
AFTER_LIBRARY = {"library-pick", "library-place", "library-reset", "trials"}


@pytest.fixture
def package_copy(tmp_path: Path) -> Path:
    """A copy of the bayeskino source to edit (the imported package is not touched)."""
    dst = tmp_path / "bayeskino"
    shutil.copytree(PACKAGE, dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def _edit(root: Path, rel: str) -> None:
    path = root / rel
    path.write_bytes(path.read_bytes() + b"\n# an edit\n")


def _changed(before: dict[str, str], after: dict[str, str]) -> set[str]:
    assert before.keys() == after.keys()
    return {k for k in before if before[k] != after[k]}


def test_every_stage_key_carries_the_run_seed() -> None:
    # catches: a run seed that does not reach a stage (its key, and with it the seed the stage is
    # computed with, would be the same under another run seed, and the cache would serve it)
    cfg = PipelineConfig.quick()
    a, b = stage_keys(cfg, seed=0), stage_keys(cfg, seed=1)
    assert all(a[k] != b[k] for k in a), {k for k in a if a[k] == b[k]}


def test_the_copy_gives_the_same_keys_as_the_package(package_copy: Path) -> None:
    # catches: a key that hashes absolute paths or file times (then no two clones share a cache)
    cfg = PipelineConfig.quick()
    assert stage_keys(cfg, seed=0, source_root=package_copy) == stage_keys(cfg, seed=0)
    assert set(stage_keys(cfg, seed=0)) == ALL


@pytest.mark.parametrize(
    ("rel", "expected"),
    [
        ("demos/synthetic.py", ALL),
        ("kinematics/fk.py", ALL),  # the demos' FK; the trials' too
        ("interfaces.py", {"trials"}),  # densify: the planner's and the validity checker's checkpoints
        ("hsmm/gibbs.py", AFTER_HSMM),
        ("hsmm/messages.py", AFTER_HSMM),
        ("containers/hsmm.py", AFTER_HSMM),  # the posterior container the fit writes
        ("primitives/cnmp.py", AFTER_LIBRARY),
        ("containers/primitives.py", AFTER_LIBRARY),
        ("planning/tree.py", {"trials"}),
        ("evaluation/trial.py", {"trials"}),
        ("robot/collision.py", {"trials"}),
        ("viz/hsmm.py", set()),  # draws results, computes none
        ("report.py", set()),
        ("cli/run.py", set()),
    ],
)
def test_an_edit_invalidates_exactly_its_stage_and_the_ones_after(package_copy: Path, rel: str, expected) -> None:
    # catches: keys without code (nothing changes: stale fits are served), one hash of the whole
    # package (everything changes), downstream keys that do not chain the upstream key (an edit
    # of the sampler would reuse libraries trained on the old fits), a stage list missing its module
    cfg = PipelineConfig.quick()
    before = stage_keys(cfg, seed=0, source_root=package_copy)
    _edit(package_copy, rel)
    assert _changed(before, stage_keys(cfg, seed=0, source_root=package_copy)) == expected


def test_truth_segmentation_and_given_demos_do_not_depend_on_the_code_they_skip(package_copy: Path) -> None:
    # catches: the ground-truth runs recomputed on an edit of the sampler they do not run, and given
    # demonstrations keyed by the synthetic generator's code
    truth = dataclasses.replace(PipelineConfig.quick(), segmentation="truth")
    before = stage_keys(truth, seed=0, source_root=package_copy)
    assert not any(k.startswith("hsmm") for k in before)
    _edit(package_copy, "hsmm/gibbs.py")
    assert _changed(before, stage_keys(truth, seed=0, source_root=package_copy)) == set()
    _edit(package_copy, "primitives/ground_truth.py")  # the truth "posterior" is the library stage's code
    assert _changed(before, stage_keys(truth, seed=0, source_root=package_copy)) == AFTER_LIBRARY

    given = stage_keys(PipelineConfig.quick(), seed=0, demos_hash="abc", source_root=package_copy)
    assert "demos" not in given
    _edit(package_copy, "demos/synthetic.py")
    again = stage_keys(PipelineConfig.quick(), seed=0, demos_hash="abc", source_root=package_copy)
    assert again == given
    assert stage_keys(PipelineConfig.quick(), seed=0, demos_hash="abd")["hsmm-pick"] != given["hsmm-pick"]


def test_cache_key_of_the_figure_scripts_follows_the_code(package_copy: Path) -> None:
    # catches: a figure cache (paper_figures/_cache) that keeps serving fits of older code
    key = cache_key(("demos", "hsmm"), "fig2", 0, source_root=package_copy)
    assert key == cache_key(("demos", "hsmm"), "fig2", 0)
    assert key != cache_key(("demos", "hsmm"), "fig2", 1, source_root=package_copy)
    _edit(package_copy, "primitives/cnmp.py")
    assert cache_key(("demos", "hsmm"), "fig2", 0, source_root=package_copy) == key
    _edit(package_copy, "hsmm/fit.py")
    assert cache_key(("demos", "hsmm"), "fig2", 0, source_root=package_copy) != key


def test_a_moved_module_is_refused_not_silently_unhashed(package_copy: Path) -> None:
    # catches: a module of STAGE_SOURCES moved elsewhere (e.g. timing.py into a package) and left
    # out of the hash without anyone noticing
    (package_copy / "timing.py").rename(package_copy / "timing_moved.py")
    with pytest.raises(ConfigError, match=r"timing\.py"):
        stage_code_hashes(package_copy)


# --- the stage lists cover what the stages import -------------------------------------------------

#: Re-export hubs (their own code computes nothing) and modules left out of every list on purpose
#: (STAGE_SOURCES' comment says why).
HUBS = {"bayeskino", "bayeskino.containers"}
EXEMPT = {"bayeskino.errors", "bayeskino.io", "bayeskino.interfaces"}
#: The modules whose functions each stage calls (bayeskino/pipeline.py).
ENTRY_POINTS = {
    "demos": ["bayeskino.demos.synthetic"],
    "hsmm": ["bayeskino.hsmm.fit"],
    "library": ["bayeskino.primitives.library", "bayeskino.primitives.ground_truth"],
    "trials": ["bayeskino.evaluation.run", "bayeskino.planning.sample_space", "bayeskino.demos.task",
               "bayeskino.scenes", "bayeskino.containers.robot"],
}  # fmt: skip


def _file(module: str) -> Path | None:
    p = PACKAGE.joinpath(*module.split(".")[1:])
    if (p / "__init__.py").is_file():
        return p / "__init__.py"
    return p.with_suffix(".py") if p.with_suffix(".py").is_file() else None


def _from(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    parts = module.split(".") if is_package else module.split(".")[:-1]
    parts = parts[: len(parts) - (node.level - 1)]
    return ".".join(parts + ([node.module] if node.module else []))


def _resolve(module: str, name: str) -> str:
    """The module that ``from module import name`` takes code from (through the re-export hubs)."""
    if _file(f"{module}.{name}"):
        return f"{module}.{name}"
    if module in HUBS:
        for node in ast.walk(ast.parse(_file(module).read_text())):
            if isinstance(node, ast.ImportFrom) and any((a.asname or a.name) == name for a in node.names):
                return _resolve(_from(node, module, True), name)
    return module


def _imports(module: str) -> set[str]:
    path = _file(module)
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):  # lazy imports inside functions too
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "bayeskino"}
        elif isinstance(node, ast.ImportFrom):
            src = _from(node, module, path.name == "__init__.py")
            if src.split(".")[0] == "bayeskino":
                out |= {_resolve(src, a.name) for a in node.names}
    return out - HUBS


def _closure(roots: list[str]) -> set[str]:
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        m = todo.pop()
        if m not in seen and _file(m) is not None:
            seen.add(m)
            todo += _imports(m)
    return seen


@pytest.mark.parametrize("stage", sorted(STAGE_SOURCES))
def test_stage_sources_cover_every_module_the_stage_imports(stage: str) -> None:
    # catches: a stage that starts to import a module (say the demos generator calling a new
    # kinematics module) whose edits would not invalidate the cached stage
    declared = set()
    for entry in STAGE_SOURCES[stage]:
        path = PACKAGE / entry
        files = path.rglob("*.py") if entry.endswith("/") else [path]
        declared |= {"bayeskino." + ".".join(f.relative_to(PACKAGE).with_suffix("").parts) for f in files}
    declared = {m.removesuffix(".__init__") for m in declared}
    missing = _closure(ENTRY_POINTS[stage]) - declared - EXEMPT
    assert not missing, f"STAGE_SOURCES[{stage!r}] lacks {sorted(missing)}"


# --- the cache and the report ---------------------------------------------------------------------


def _tiny_demos() -> DemoSet:
    t = np.arange(30) * 0.02
    q = np.tile(np.linspace(0, 0.5, 30)[:, None], (1, 7))
    demo = Demonstration(t, q, np.gradient(q, t, axis=0), demo_id="d")
    return DemoSet((demo, demo), tuple(f"joint_{i + 1}" for i in range(7)))


def test_the_cache_records_which_code_computed_a_stage(tmp_path: Path) -> None:
    # catches: a reused stage reported as computed (or the reverse), a provenance file that is not
    # written, a reuse that hides the code hash it came from, force that still reuses
    code = stage_code_hashes()
    calls = []

    def compute() -> DemoSet:
        calls.append(1)
        return _tiny_demos()

    first = StageCache(tmp_path, force=False, code=code)
    first.get("demos", "k1", compute, DemoSet)
    rec = first.records["demos"]
    assert not rec.reused and rec.code_hash == code["demos"] and rec.key == "k1"
    meta = json.loads((tmp_path / "demos-k1.json").read_text())
    assert meta["code_hash"] == code["demos"] and meta["computed_at"] == rec.computed_at

    second = StageCache(tmp_path, force=False, code=code)
    second.get("demos", "k1", compute, DemoSet)
    assert len(calls) == 1 and second.reused == ["demos"]
    assert second.records["demos"] == dataclasses.replace(rec, reused=True)

    fresh = StageCache(tmp_path, force=True, code=code)
    fresh.get("demos", "k1", compute, DemoSet)
    assert len(calls) == 2 and fresh.reused == [] and not fresh.records["demos"].reused


def test_the_report_says_per_stage_reused_or_computed_and_from_which_code(tmp_path: Path) -> None:
    # catches: a report that drops the provenance or mixes up the two lists
    from bayeskino.report import write_report

    stages = {
        "demos": StageRecord("demos", "aaaa", True, "c0de0001", "0.1.0", "2024-01-02T03:04:05Z"),
        "trials": StageRecord("trials", "bbbb", False, "c0de0002", "0.1.0", "2024-05-06T07:08:09Z"),
    }
    result = SimpleNamespace(
        run_dir=tmp_path, posteriors={}, libraries={}, trials=None, timings={"demos": 0.1, "trials": 2.0, "total": 3.0},
        reused=("demos",), stages=stages, demos=None,
    )  # fmt: skip
    report = write_report(result, PipelineConfig(), seed=0, figures=False)
    assert report["stages"]["demos"] == {"status": "reused", "key": "aaaa", "code_hash": "c0de0001",
                                         "version": "0.1.0", "computed_at": "2024-01-02T03:04:05Z"}  # fmt: skip
    assert report["stages"]["trials"]["status"] == "computed"
    md = (tmp_path / "report.md").read_text()
    assert "| demos | 0.1 | reused (computed 2024-01-02T03:04:05Z) | `c0de0001` | 0.1.0 |" in md
    assert "| trials | 2.0 | computed | `c0de0002` | 0.1.0 |" in md
    assert "| total | 3.0 | — | — | — |" in md

    from bayeskino.cli.run import stages_line

    line = stages_line(result)
    assert line.startswith("stages: reused demos (code c0de0001, bayeskino 0.1.0); computed trials (code c0de0002")
    assert "--fresh" in line


@pytest.mark.parametrize("flag", ["--fresh", "--force", None])
def test_fresh_recomputes_every_stage(monkeypatch, tmp_path: Path, flag) -> None:
    # catches: --fresh parsed but not passed on as force=True (or --force lost on the way)
    from typer.testing import CliRunner

    from bayeskino import pipeline
    from bayeskino.cli._app import app

    seen = {}

    def fake_run(demos, config, *, seed, out_dir, force, scenes):
        seen["force"] = force
        assert scenes is None  # no --scenes: the candidate-obstacle protocol
        return SimpleNamespace(trials=None, posteriors={}, stages={}, run_dir=tmp_path, timings={"total": 1.0})

    monkeypatch.setattr(pipeline, "run", fake_run)
    res = CliRunner().invoke(app, ["run", "--quick", "--out", str(tmp_path), *([flag] if flag else [])])
    assert res.exit_code == 0, res.output
    assert seen["force"] is (flag is not None)
    assert "stages: none cached" in res.output
