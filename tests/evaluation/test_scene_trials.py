"""The user's own scenes: reading a folder, the checks before planning, the trial draws."""

from __future__ import annotations

import numpy as np
import pytest

from bayeskino.containers import Obstacle, Scene, TaskSetup
from bayeskino.demos.task import bartender_task
from bayeskino.errors import GoalCoveredError, InvalidStartError, SceneFileError, StartInCollisionError
from bayeskino.evaluation.scene_trials import (
    check_scene,
    check_scenes,
    load_scene_dir,
    read_scenes,
    scene_trial_draws,
)
from bayeskino.kinematics import fk, gen3_spec
from bayeskino.scenes import bartender_table


@pytest.fixture(scope="module")
def task() -> TaskSetup:
    spec = gen3_spec()
    geo = bartender_task(spec)
    goals = {"pick": geo.goals["bottle"], "place": geo.goals["tray"], "reset": geo.goals["rest"]}
    return TaskSetup(spec, geo.rest_q, goals, Scene((), bartender_table(), "bartender"))


def _check(scene: Scene, task: TaskSetup, clearance: float = 0.03) -> None:
    check_scene(scene, task.spec, start_q=task.start_q, goals=task.goals, margin=0.01, goal_clearance=clearance)


def test_a_folder_is_read_in_file_order_and_unnamed_scenes_take_the_file_name(tmp_path) -> None:
    (tmp_path / "b.toml").write_text(
        'name = "shelf"\n[[obstacles]]\nkind = "sphere"\ncenter = [0.5, 0, 0.6]\nradius = 0.05\n'
    )
    (tmp_path / "a.json").write_text('{"obstacles": []}')
    (tmp_path / "notes.txt").write_text("not a scene")
    scenes, files = load_scene_dir(tmp_path)
    assert [s.name for s in scenes] == ["a", "shelf"]
    assert [f.rsplit("/", 1)[-1] for f in files] == ["a.json", "b.toml"]
    assert scenes[1].obstacles[0].kind == "sphere" and scenes[0].table is not None
    one, _ = load_scene_dir(tmp_path / "b.toml")
    assert len(one) == 1


@pytest.mark.parametrize(
    ("files", "match"),
    [
        ({}, "no scene files"),
        ({"x.toml": "obstacles = [{kind = 'cone'}]"}, r"x\.toml.*unknown kind 'cone'"),
        ({"x.json": '{"obstacles": ['}, r"x\.json: malformed"),
        ({"x.json": '{"name": "s"}', "y.json": '{"name": "s"}'}, "several scene files are named"),
    ],
)
def test_bad_folders_and_files_are_refused_with_the_file_named(tmp_path, files, match) -> None:
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    with pytest.raises(SceneFileError, match=match):
        load_scene_dir(tmp_path)


def test_a_missing_folder_and_non_scene_values_are_refused(tmp_path) -> None:
    with pytest.raises(SceneFileError, match="no such scene folder"):
        read_scenes(tmp_path / "nope")
    with pytest.raises(ValueError, match="non-empty sequence of Scene"):
        read_scenes([])


def test_a_start_in_collision_names_the_obstacle_and_its_depth(task) -> None:
    elbow = fk(task.spec, task.start_q[None])[0, 4, :3, 3]  # a point on the arm at the start posture
    scene = Scene((Obstacle.sphere(elbow, 0.04, "vase"),), bartender_table(), "blocked")
    with pytest.raises(StartInCollisionError, match=r"scene 'blocked'.*sphere 'vase' \(arm clearance -0\.\d+ m"):
        _check(scene, task)
    # it is also the planner's error class, so callers that catch that keep working
    assert issubclass(StartInCollisionError, InvalidStartError)


def test_an_obstacle_near_the_start_within_the_margin_is_in_collision_for_the_planner(task) -> None:
    from bayeskino.robot import CollisionChecker

    elbow = fk(task.spec, task.start_q[None])[0, 4, :3, 3]
    probe = Obstacle.sphere(elbow + np.array([0.0, 0.0, 0.3]), 0.02, "probe")
    d = float(CollisionChecker(task.spec, Scene((probe,)), self_collision=False).clearance(task.start_q[None])[0])
    assert d > 0.02  # a free sphere, then moved to 5 mm from the arm: inside the 10 mm margin
    direction = np.array([0.0, 0.0, 1.0])
    near = Obstacle.sphere(probe.position - (d - 0.005) * direction, 0.02, "near")
    dn = float(CollisionChecker(task.spec, Scene((near,)), self_collision=False).clearance(task.start_q[None])[0])
    assert 0 < dn < 0.01
    with pytest.raises(StartInCollisionError, match=r"needs at least 0\.010 m"):
        _check(Scene((near,)), task)
    _check(Scene((probe,)), task)


@pytest.mark.parametrize("kind", ["sphere", "box"])
def test_an_obstacle_on_a_goal_is_refused_and_one_beyond_the_clearance_is_not(task, kind) -> None:
    tray = task.goals["place"]
    up = np.array([0.0, 0.0, 1.0])

    def obstacle(gap: float) -> Obstacle:  # its lowest point `gap` above the goal point
        if kind == "sphere":
            return Obstacle.sphere(tray + (gap + 0.04) * up, 0.04, "jug")
        return Obstacle.box(tray + (gap + 0.04) * up, np.array([0.08, 0.08, 0.08]), "jug")

    with pytest.raises(GoalCoveredError, match=rf"{kind} 'jug' covers the place goal: it is 0\.020 m from the goal"):
        _check(Scene((obstacle(0.02),)), task)
    with pytest.raises(GoalCoveredError, match="contains the goal point"):
        _check(Scene((obstacle(-0.01),)), task)  # reaches below the goal point
    _check(Scene((obstacle(0.035),)), task)


def test_check_scenes_names_the_file_of_the_bad_scene(task) -> None:
    good = Scene((), bartender_table(), "free")
    bad = Scene((Obstacle.sphere(task.goals["pick"], 0.02, "cup"),), bartender_table(), "cup on bottle")
    with pytest.raises(GoalCoveredError, match=r"scene 'cup on bottle' \(dir/two\.toml\).*pick \(bottle\) goal"):
        check_scenes((good, bad), task, margin=0.01, goal_clearance=0.03, sources=("dir/one.toml", "dir/two.toml"))


def test_trial_draws_are_scenes_times_seeds_and_each_seed_is_its_own() -> None:
    draws = scene_trial_draws(3, 4, seed=7)
    assert [(t, j) for t, j, _ in draws] == [(j * 4 + k, j) for j in range(3) for k in range(4)]
    assert len({s for _, _, s in draws}) == 12
    # adding scenes or seeds does not change the seeds of the trials already there
    more = scene_trial_draws(5, 6, seed=7)
    assert [s for t, j, s in more if j < 3 and t % 6 < 4] == [s for _, _, s in draws]
    assert [s for *_, s in scene_trial_draws(3, 4, seed=8)] != [s for *_, s in draws]
    with pytest.raises(ValueError, match="a scene and a seed"):
        scene_trial_draws(0, 4, seed=0)


def test_the_example_scenes_of_the_docs_load_and_pass_the_checks(task) -> None:
    from pathlib import Path

    folder = Path(__file__).resolve().parents[2] / "docs" / "example_scenes"
    scenes, files = read_scenes(folder)
    assert len(scenes) >= 2 and {o.kind for s in scenes for o in s.obstacles} >= {"box", "sphere"}
    check_scenes(scenes, task, margin=0.01, goal_clearance=0.03, sources=files)


def test_a_solid_mesh_around_a_goal_covers_it(task) -> None:
    import trimesh

    from bayeskino.scenes import obstacle_from_trimesh

    pose = np.eye(4)
    pose[:3, 3] = task.goals["place"]
    jug = obstacle_from_trimesh(trimesh.creation.cylinder(radius=0.05, height=0.12), pose, name="jug")
    with pytest.raises(GoalCoveredError, match="mesh 'jug' covers the place goal: it contains the goal point"):
        _check(Scene((jug,)), task)
    pose[:3, 3] = task.goals["place"] + np.array([0.0, 0.0, 0.06 + 0.01])  # its bottom 1 cm above: too close
    near = obstacle_from_trimesh(trimesh.creation.cylinder(radius=0.05, height=0.12), pose, name="jug")
    with pytest.raises(GoalCoveredError, match=r"it is 0\.010 m from the goal point"):
        _check(Scene((near,)), task)
