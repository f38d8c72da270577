"""`bayeskino run --scenes DIR` and `pipeline.evaluate_scenes`: trials in the user's own scenes."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from smoke_cache import SMOKE_DIR
from test_pipeline import quick_config
from typer.testing import CliRunner

from bayeskino.errors import GoalCoveredError, SceneFileError, StartInCollisionError
from bayeskino.io import load, save

pytestmark = pytest.mark.xdist_group("pipeline")  # reuses the quick stages of tests/test_pipeline.py

SEEDS = 2


def _write_scenes(folder: Path, task) -> Path:
    """An empty workcell and one with a box, a sphere and a mesh well away from the start and the goals."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    trimesh.creation.cylinder(radius=0.04, height=0.16).export(folder / "jug.stl")
    (folder / "a_free.toml").write_text('name = "free"\n')
    high = np.asarray(task.goals["place"]) + np.array([0.1, 0.05, 0.35])
    (folder / "b_clutter.json").write_text(
        json.dumps(
            {
                "name": "clutter",
                "obstacles": [
                    {"kind": "box", "name": "crate", "center": [0.75, -0.45, 0.1], "extents": [0.1, 0.1, 0.2]},
                    {"kind": "sphere", "name": "lamp", "center": high.tolist(), "radius": 0.04},
                    {"kind": "mesh", "name": "jug", "file": "jug.stl", "position": [0.2, -0.5, 0.08]},
                ],
            }
        )
    )
    return folder


@pytest.fixture(scope="module")
def quick_stages():
    from bayeskino.pipeline import run

    return run(None, quick_config(), seed=0, out_dir=SMOKE_DIR, progress=False, cache_dir=SMOKE_DIR / "stages",
               evaluate=False)  # fmt: skip


@pytest.mark.slow
def test_your_own_scenes_through_the_public_api(quick_stages, tmp_path: Path) -> None:
    from bayeskino.pipeline import evaluate_scenes

    assert quick_stages.task is not None and set(quick_stages.task.goals) == {"pick", "place", "reset"}
    folder = _write_scenes(tmp_path / "scenes", quick_stages.task)
    kw = dict(seeds_per_scene=SEEDS, methods=("bayeskino", "replay"), executor="inline", progress=False)
    trials = evaluate_scenes(quick_stages, folder, **kw)
    assert trials.in_scenes and [s.name for s in trials.scenes] == ["free", "clutter"]
    assert trials.num_trials == 2 * SEEDS and len(trials.results) == 2 * 2 * SEEDS
    assert trials.candidate_obstacles.shape == (0, 4)
    assert sorted(r.scene for r in trials.of("replay")) == [0] * SEEDS + [1] * SEEDS
    # the demonstrations are collision-free in the workcell, so the replay solves the free scene
    assert all(r.success for r in trials.of("replay") if r.scene == 0)
    # same seed, same trials; the results round-trip through an artifact with their scenes
    again = evaluate_scenes(quick_stages, folder, **kw)
    assert [(r.method, r.success, r.failure, r.iterations) for r in again.results] == [
        (r.method, r.success, r.failure, r.iterations) for r in trials.results
    ]
    save(trials, tmp_path / "t.npz")
    back = load(tmp_path / "t.npz")
    assert [s.name for s in back.scenes] == ["free", "clutter"] and back.results[-1].scene == 1
    assert [o.kind for o in back.scenes[1].obstacles] == ["box", "sphere", "mesh"]


@pytest.mark.slow
def test_run_with_scenes_writes_the_scene_table_and_figures(quick_stages, tmp_path: Path) -> None:
    from bayeskino.pipeline import run

    out = tmp_path / "run"
    shutil.copytree(SMOKE_DIR / "stages", out / "stages", ignore=shutil.ignore_patterns("trials-*"))
    cfg = quick_config()
    cfg = dataclasses.replace(cfg, evaluation=dataclasses.replace(cfg.evaluation, seeds_per_scene=SEEDS))
    folder = _write_scenes(tmp_path / "scenes", quick_stages.task)
    result = run(None, cfg, seed=0, out_dir=out, progress=False, scenes=folder)
    assert result.trials is not None and result.trials.num_trials == 2 * SEEDS
    md = (out / "report.md").read_text()
    assert f"{2 * SEEDS} trials: 2 given scenes × {SEEDS} planner seeds" in md
    assert "## Scenes" in md and "| free | none | 2 |" in md and "| clutter | box ×1, sphere ×1, mesh ×1 | 2 |" in md
    assert "## Obstacles" not in md and "the paper reports 91 %" not in md
    report = json.loads((out / "report.json").read_text())
    assert [s["name"] for s in report["trials"]["scenes"]] == ["free", "clutter"]
    assert (out / "figures" / "fig6_plans.png").stat().st_size > 5000
    # the scene trials are cached under a key of their own: the candidate trials are not served
    rerun = run(None, cfg, seed=0, out_dir=out, progress=False, scenes=folder)
    assert "trials" in rerun.reused and rerun.trials.in_scenes
    plain = run(None, cfg, seed=0, out_dir=out, progress=False)
    assert "trials" not in plain.reused and not plain.trials.in_scenes


@pytest.mark.parametrize(
    ("where", "error", "match"),
    [
        ("start", StartInCollisionError, r"start posture is in collision with sphere 'vase'"),
        ("goal", GoalCoveredError, r"sphere 'jug' covers the place \(tray\) goal"),
    ],
)
def test_bad_scenes_are_refused_before_any_fit(quick_stages, tmp_path: Path, monkeypatch, where, error, match) -> None:
    from bayeskino import pipeline
    from bayeskino.kinematics import fk

    def no_fit(*args, **kwargs):
        raise AssertionError("a stage ran before the scenes were checked")

    monkeypatch.setattr(pipeline, "_fit_hsmm", no_fit)
    monkeypatch.setattr(pipeline, "_build_library", no_fit)
    task = quick_stages.task
    if where == "start":
        centre, name = fk(task.spec, task.start_q[None])[0, 4, :3, 3], "vase"
    else:
        centre, name = np.asarray(task.goals["place"]) + np.array([0.0, 0.0, 0.04]), "jug"
    folder = tmp_path / "scenes"
    folder.mkdir()
    (folder / "bad.toml").write_text(
        f'[[obstacles]]\nkind = "sphere"\nname = "{name}"\ncenter = {list(map(float, centre))}\nradius = 0.035\n'
    )
    with pytest.raises(error, match=rf"scene 'bad' \(.*bad\.toml\): .*{match}"):
        pipeline.run(None, quick_config(), seed=0, out_dir=tmp_path / "r", progress=False, scenes=folder)


def test_a_malformed_scene_file_is_refused_before_any_folder_is_made(tmp_path: Path) -> None:
    from bayeskino.cli._app import _register, app

    _register()
    folder = tmp_path / "scenes"
    folder.mkdir()
    (folder / "bad.toml").write_text("[[obstacles]]\nkind = 'sphere'\ncenter = [0, 0]\nradius = 0.1\n")
    out = tmp_path / "r"
    res = CliRunner().invoke(app, ["run", "--quick", "--scenes", str(folder), "--out", str(out)])
    assert res.exit_code == 2
    assert "bad.toml: obstacles[0]: 'center' must be 3 finite numbers" in res.output
    assert not out.exists()
    with pytest.raises(SceneFileError, match="no such scene folder"):
        from bayeskino.pipeline import run

        run(None, quick_config(), seed=0, out_dir=out, progress=False, scenes=tmp_path / "nope")
    assert not out.exists()
