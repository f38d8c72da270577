"""The whole pipeline on the built-in demonstrations (quick profile), its cache and its bad inputs."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from smoke_cache import SMOKE_DIR

from bayeskino.containers import Demonstration, DemoSet
from bayeskino.errors import ArtifactError, ValidationError
from bayeskino.io import load

NUM_TRIALS = 3
pytestmark = pytest.mark.xdist_group("pipeline")  # one worker computes the quick stages, the others reuse them


def quick_config():
    from bayeskino.pipeline import PipelineConfig

    cfg = PipelineConfig.quick("quick")
    return dataclasses.replace(
        cfg, evaluation=dataclasses.replace(cfg.evaluation, num_trials=NUM_TRIALS, executor="inline")
    )


@pytest.fixture(scope="module")
def quick_run():
    from bayeskino.pipeline import run

    return run(None, quick_config(), seed=0, out_dir=SMOKE_DIR, progress=False, cache_dir=SMOKE_DIR / "stages")


@pytest.mark.slow
def test_quick_pipeline_writes_report_and_figures(quick_run) -> None:
    report = json.loads((SMOKE_DIR / "report.json").read_text())
    assert report["trials"]["num_trials"] == NUM_TRIALS
    assert set(report["slices"]) == {"pick", "place", "reset"}
    for s in report["slices"].values():
        assert s["num_used_states"] >= 2
    assert {"hsmm-pick", "library-place", "trials", "total"} <= set(report["timings_s"])
    assert report["versions"]["numpy"] == np.__version__
    md = (SMOKE_DIR / "report.md").read_text()
    assert "Success rate" in md and f"{NUM_TRIALS} trials" in md
    for rel in report["figures"]:
        path = SMOKE_DIR / rel
        assert path.is_file() and path.stat().st_size > 5000, rel
    # every stage artifact in the folder loads
    for path in (SMOKE_DIR / "stages").glob("*.npz"):
        load(path)


@pytest.mark.slow
def test_a_fresh_run_with_the_same_seed_reproduces_every_stage(quick_run, tmp_path: Path) -> None:
    """Reproducibility: a run from an empty stage folder, same seed, same numbers in every stage.

    The reference is the module's quick run, computed in this session or stored under stage keys
    that hash this very code (``bayeskino.pipeline.STAGE_SOURCES``), so either way the fresh run
    recomputes what another computation produced. (Comparing a rerun that reloads the first run's
    artifacts with that run proves only that the cache reloads.) Bugs it catches: an unseeded random
    stream in any stage (numpy's global state, torch's default generator, a time- or id-based key),
    state left behind by an earlier run in the process (a consumed global generator). That the run
    seed reaches each stage is checked where it is cheap: the stage keys carry their seeds
    (tests/test_stage_cache.py) and each stage's own tests draw differently under another key (a
    third pipeline run here cost 150 s of the suite's critical path).
    """
    from bayeskino.pipeline import run

    cfg = dataclasses.replace(quick_config(), figures=False)
    a = quick_run
    folder = tmp_path / "b"
    b = run(None, cfg, seed=0, out_dir=folder, progress=False, cache_dir=folder / "stages")
    assert b.reused == ()
    for sl in ("pick", "place", "reset"):
        pa, pb = a.posteriors[sl], b.posteriors[sl]
        for da, db in zip(pa.state_draws, pb.state_draws, strict=True):
            np.testing.assert_array_equal(da, db)
        np.testing.assert_array_equal(pa.transition, pb.transition)
        np.testing.assert_array_equal(a.libraries[sl].endpoints(), b.libraries[sl].endpoints())
        for va, vb in zip(a.libraries[sl].variants, b.libraries[sl].variants, strict=True):
            np.testing.assert_array_equal(va.dq, vb.dq)
        np.testing.assert_array_equal(a.spaces[sl].p_next, b.spaces[sl].p_next)
    outcome = [(r.trial, r.method, r.success, r.failure, r.tree_size) for r in a.trials.results]
    assert outcome == [(r.trial, r.method, r.success, r.failure, r.tree_size) for r in b.trials.results]


@pytest.mark.slow
def test_same_seed_same_outcomes_with_local_processes_and_dask(quick_run) -> None:
    distributed = pytest.importorskip("distributed")
    from bayeskino.containers import Scene
    from bayeskino.demos.task import mean_start_posture
    from bayeskino.evaluation import EvaluationConfig, make_context, run_trials
    from bayeskino.kinematics import gen3_spec
    from bayeskino.scenes import bartender_table

    cfg = EvaluationConfig(num_trials=2, methods=("bayeskino", "replay"), executor="inline")
    demos = quick_run.demos
    spec = gen3_spec()
    goals = {k: v.mean(axis=0) for k, v in demos.goals.items()}
    ctx = make_context(
        demos, spec, Scene((), bartender_table()), quick_run.posteriors, quick_run.libraries, quick_run.spaces,
        cfg, quick_run.config.planner, start_q=mean_start_posture(demos, spec.continuous), goals=goals, seed=5,
    )  # fmt: skip

    def outcomes(executor: str) -> list[tuple[int, str, bool, str, int, float | None]]:
        tr = run_trials(ctx, cfg, seed=11, executor=executor)  # durations="draw": seeded by the trial's seed
        return [
            (r.trial, r.method, r.success, r.failure, r.tree_size, r.duration_s if np.isfinite(r.duration_s) else None)
            for r in tr.results
        ]

    inline = outcomes("inline")
    assert outcomes("local:2") == inline
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=":0"
    ) as cluster:
        assert outcomes(cluster.scheduler_address.replace("tcp://", "dask://")) == inline


def _demo_set(num_joints: int) -> DemoSet:
    t = np.arange(60) * 0.02
    q = np.tile(np.linspace(0, 0.5, 60)[:, None], (1, num_joints))
    demo = Demonstration(t, q, np.gradient(q, t, axis=0), demo_id="d")
    names = tuple(f"joint_{i + 1}" for i in range(num_joints))
    return DemoSet((demo, demo), names, slices={"pick": ((0, 20), (0, 20)), "place": ((20, 40),) * 2,
                                                "reset": ((40, 60),) * 2})  # fmt: skip


def test_wrong_joint_count_is_refused(tmp_path: Path) -> None:
    from bayeskino.pipeline import run

    with pytest.raises(ValidationError, match="6 joints"):
        run(_demo_set(6), quick_config(), seed=0, out_dir=tmp_path / "run", progress=False)
    # and through the command line
    path = tmp_path / "six.npz"
    _demo_set(6).save(str(path))
    out = subprocess.run(
        [sys.executable, "-m", "bayeskino.cli", "run", "--quick", "--demos", str(path), "--out", str(tmp_path / "r")],
        capture_output=True, text=True, env={**os.environ, "JAX_PLATFORMS": "cpu"},
    )  # fmt: skip
    assert out.returncode == 2
    assert "6 joints" in out.stderr


def test_unwritable_run_folder_is_refused(tmp_path: Path) -> None:
    from bayeskino.pipeline import run

    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    with pytest.raises(ArtifactError, match="not writable"):
        run(None, quick_config(), seed=0, out_dir=blocker / "run", progress=False)


@pytest.mark.slow
def test_interrupted_run_resumes(quick_run, tmp_path: Path) -> None:
    from bayeskino.pipeline import run

    out = tmp_path / "run"
    (out / "stages").mkdir(parents=True)
    for p in (SMOKE_DIR / "stages").glob("*.npz"):
        if p.name.startswith(("demos", "hsmm")):
            shutil.copy(p, out / "stages" / p.name)
    cmd = [sys.executable, "-m", "bayeskino.cli", "run", "--quick", "--trials", str(NUM_TRIALS),
           "--executor", "inline", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ})
    try:
        deadline = time.time() + 300
        while time.time() < deadline and not list((out / "stages").glob("library-pick-*.npz")):
            time.sleep(0.1)
        assert list((out / "stages").glob("library-pick-*.npz")), "the run never finished its first library"
    finally:
        proc.send_signal(signal.SIGKILL)  # killed while it trains the next library
        proc.wait()
    for p in (out / "stages").glob("*.npz"):  # no half-written artifact under a final name
        load(p)
    result = run(None, quick_config(), seed=0, out_dir=out, progress=False, evaluate=False)
    assert {"demos", "hsmm-pick", "hsmm-place", "hsmm-reset", "library-pick"} <= set(result.reused)


@pytest.mark.slow
def test_corrupt_artifact_is_recomputed_not_read(quick_run, tmp_path: Path) -> None:
    from bayeskino.pipeline import run

    out = tmp_path / "run"
    shutil.copytree(SMOKE_DIR / "stages", out / "stages")
    # Corrupt every reset library in the copy: a cache used across config changes holds stale
    # artifacts under other keys, and the one this run needs must be among the victims.
    victims = sorted((out / "stages").glob("library-reset-*.npz"))
    for victim in victims:
        victim.write_bytes(victim.read_bytes()[:300])  # what a crash of a non-atomic writer would leave
        with pytest.raises(ArtifactError):
            load(victim)
    result = run(None, quick_config(), seed=0, out_dir=out, progress=False, evaluate=False)
    assert "library-reset" not in result.reused and "library-pick" in result.reused
    rewritten = [v for v in victims if v.stat().st_size > 300]
    assert len(rewritten) == 1  # the run's own artifact, rewritten whole
    load(rewritten[0])
    assert result.libraries["reset"].states == quick_run.libraries["reset"].states
