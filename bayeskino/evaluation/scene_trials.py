"""Trials in the user's own scenes (``bayeskino run --scenes DIR``): trials = scenes × seeds.

The candidate-obstacle protocol of :mod:`bayeskino.evaluation.protocol` draws two spheres per
trial; here every scene file of a folder (spheres, boxes, meshes: the format of
:mod:`bayeskino.scenes`) is planned in with several planner seeds, by every method of the
comparison. Each scene is checked before any planning: a malformed file, a start posture in
collision or an obstacle on a goal point is the scene's fault, not the planner's, and raises a
specific error naming the file, the obstacle and how far it is off.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from bayeskino.containers.demos import SLICE_GOALS, SLICE_NAMES, DemoSet
from bayeskino.containers.evaluation import TaskSetup, TrialResult, TrialResults
from bayeskino.containers.robot import RobotSpec, Scene
from bayeskino.errors import GoalCoveredError, SceneFileError, StartInCollisionError, ValidationError
from bayeskino.evaluation.executors import map_tasks
from bayeskino.evaluation.run import EvaluationConfig, trials_config
from bayeskino.evaluation.trial import EvalContext, run_scene_trial

__all__ = [
    "SCENE_SUFFIXES",
    "check_scene",
    "check_scenes",
    "load_scene_dir",
    "read_scenes",
    "run_scene_trials",
    "scene_trial_draws",
    "scenes_hash",
    "task_setup",
]

#: The file types :func:`load_scene_dir` reads as scenes.
SCENE_SUFFIXES = (".json", ".toml")


def load_scene_dir(path: str | os.PathLike[str]) -> tuple[tuple[Scene, ...], tuple[str, ...]]:
    """Read every scene file (``*.json``, ``*.toml``) of a folder, in file-name order, or one file.

    A scene without a ``name`` is named after its file (its stem).

    Args:
        path: a folder of scene files, or one scene file.

    Returns:
        (scenes, their file paths as strings).

    Raises:
        SceneFileError: no such folder or file, a folder without scene files, or a malformed file
            (the message names the file).
    """
    from dataclasses import replace

    from bayeskino.scenes import load_scene

    path = Path(path)
    if path.is_file():
        files = [path]
    elif path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in SCENE_SUFFIXES and p.is_file())
        if not files:
            raise SceneFileError(
                f"{path}: no scene files (*.json, *.toml) in this folder; write one per scene "
                "(format: docs/getting-started.md, 'Your own scenes')."
            )
    else:
        raise SceneFileError(f"{path}: no such scene folder or file.")
    scenes = []
    for f in files:
        scene = load_scene(f)
        scenes.append(scene if scene.name else replace(scene, name=f.stem))
    names = [s.name for s in scenes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SceneFileError(f"{path}: several scene files are named {dup}; give each scene its own 'name'.")
    return tuple(scenes), tuple(str(f) for f in files)


def _point_distance(obstacle: object, point: np.ndarray) -> float:
    """Distance from ``point`` to the obstacle's surface, m, or -inf when the point is inside it.

    FCL gives the distance to a sphere, a box or a mesh's triangles; a point inside a closed
    (solid) mesh is found by its winding number.
    """
    import fcl

    from bayeskino.robot.fcl_check import obstacle_object
    from bayeskino.robot.meshes import TriangleMesh, points_inside

    if getattr(obstacle, "kind", "") == "mesh":
        mesh = TriangleMesh.from_obstacle(obstacle)  # type: ignore[arg-type]
        if bool(points_inside(np.asarray(point, float)[None], mesh)[0]):
            return float("-inf")

    tiny = 1e-7  # FCL measures between shapes: the point as a sphere of 0.1 µm
    probe = fcl.CollisionObject(fcl.Sphere(tiny), fcl.Transform(np.eye(3), np.asarray(point, float)))
    obj = obstacle_object(obstacle)  # type: ignore[arg-type]
    if fcl.collide(probe, obj, fcl.CollisionRequest(), fcl.CollisionResult()):
        return float("-inf")
    return float(fcl.distance(probe, obj, fcl.DistanceRequest(), fcl.DistanceResult())) + tiny


def check_scene(
    scene: Scene,
    spec: RobotSpec,
    *,
    start_q: np.ndarray,
    goals: Mapping[str, np.ndarray],
    margin: float,
    goal_clearance: float,
    source: str = "",
) -> None:
    """Refuse a scene that no planner could solve, before any planning.

    Args:
        scene: the scene (obstacles and table).
        spec: the robot.
        start_q: (J,) start posture of the task, rad.
        goals: goal name (e.g. ``"pick (bottle)"``) -> (3,) goal point of the tool, m.
        margin: the planner's collision margin, m: a start closer than this to an obstacle is
            in collision for the planner.
        goal_clearance: no obstacle may come within this distance of a goal point, m (the
            candidate-obstacle protocol's ``goal_clearance``).
        source: the scene's file, for the messages.

    Raises:
        StartInCollisionError: the start posture is closer than ``margin`` to an obstacle or the
            table (the message names the obstacle and the distance).
        GoalCoveredError: an obstacle comes within ``goal_clearance`` of a goal point.
    """
    from bayeskino.robot import CollisionChecker

    where = f"scene {scene.name!r}" + (f" ({source})" if source else "")
    q = np.asarray(start_q, float).reshape(1, -1)
    for o in scene.all_obstacles:
        alone = Scene((), o) if o is scene.table else Scene((o,))  # the table spares the base
        d = float(CollisionChecker(spec, alone, self_collision=False).clearance(q)[0])
        if d < margin:
            raise StartInCollisionError(
                f"{where}: the task's start posture is in collision with {o.kind} {o.name!r} (arm clearance "
                f"{d:+.3f} m, the planner needs at least {margin:.3f} m); move or shrink the obstacle."
            )
    for goal, point in goals.items():
        for o in scene.obstacles:
            d = _point_distance(o, np.asarray(point, float))
            if d < goal_clearance:
                at = ", ".join(f"{x:.3f}" for x in np.asarray(point, float))
                how = "contains the goal point" if d == float("-inf") else f"is {d:.3f} m from the goal point"
                raise GoalCoveredError(
                    f"{where}: {o.kind} {o.name!r} covers the {goal} goal: it {how} ({at}) m, which must stay "
                    f"{goal_clearance:.3f} m clear; move the obstacle off the goal."
                )


def task_setup(demos: DemoSet, slices: Sequence[str] = SLICE_NAMES) -> TaskSetup:
    """The task the trials plan: the Gen3, the demonstrations' mean start posture and goals, the table.

    Args:
        demos: the demonstrations (their recorded goal points; without them the bartender task's
            nominal goals).
        slices: the task slices whose goals to keep.

    Returns:
        A :class:`~bayeskino.containers.TaskSetup` (goals per slice).
    """
    from bayeskino.demos.task import bartender_task, mean_start_posture
    from bayeskino.kinematics import gen3_spec
    from bayeskino.scenes import bartender_table

    spec = gen3_spec()
    named = {k: np.mean(np.asarray(v), axis=0) for k, v in demos.goals.items()} or dict(bartender_task(spec).goals)
    goals = {s: named[s] if s in named else named[SLICE_GOALS[s]] for s in slices}
    return TaskSetup(spec, mean_start_posture(demos, spec.continuous), goals, Scene((), bartender_table(), "bartender"))


def read_scenes(scenes: Sequence[Scene] | str | os.PathLike[str]) -> tuple[tuple[Scene, ...], tuple[str, ...]]:
    """Scenes given as values or as a folder (or file) of scene files, with where each came from.

    Returns:
        (scenes, their files: "" for scenes given as values).

    Raises:
        SceneFileError: see :func:`load_scene_dir`.
        ValidationError: an empty sequence or values that are not scenes.
    """
    if isinstance(scenes, str | os.PathLike):
        return load_scene_dir(scenes)
    loaded = tuple(scenes)
    if not loaded or not all(isinstance(sc, Scene) for sc in loaded):
        raise ValidationError("scenes must be a non-empty sequence of Scene values, or a folder of scene files.")
    return loaded, ("",) * len(loaded)


def check_scenes(
    scenes: Sequence[Scene], task: TaskSetup, *, margin: float, goal_clearance: float, sources: Sequence[str] = ()
) -> None:
    """:func:`check_scene` on every scene against the task's robot, start posture and goals.

    Args:
        scenes: the scenes.
        task: the task they are planned in.
        margin, goal_clearance: as in :func:`check_scene`, m.
        sources: the scenes' files (for the messages), or () when they have none.

    Raises:
        StartInCollisionError, GoalCoveredError: from :func:`check_scene`, for the first bad scene.
    """
    goal_names = {f"{s} ({SLICE_GOALS.get(s, s)})": g for s, g in task.goals.items()}
    for i, sc in enumerate(scenes):
        check_scene(
            sc, task.spec, start_q=task.start_q, goals=goal_names, margin=margin, goal_clearance=goal_clearance,
            source=sources[i] if i < len(sources) else "",
        )  # fmt: skip


def scene_trial_draws(num_scenes: int, seeds_per_scene: int, *, seed: int) -> list[tuple[int, int, int]]:
    """The trials of a scene evaluation: every scene with ``seeds_per_scene`` planner seeds.

    Trial ``i = scene * seeds_per_scene + k``; its planner seed comes from
    ``SeedSequence([seed, scene, k])``, so it does not depend on the other scenes or on the
    worker that runs it.

    Returns:
        One ``(trial, scene index, planner seed)`` per trial, in trial order.

    Raises:
        ValidationError: no scene or ``seeds_per_scene < 1``.
    """
    if num_scenes < 1 or seeds_per_scene < 1:
        raise ValidationError(f"need a scene and a seed per scene at least, got {num_scenes} and {seeds_per_scene}.")
    out = []
    for j in range(num_scenes):
        for k in range(seeds_per_scene):
            rng = np.random.default_rng(np.random.SeedSequence([seed, j, k]))
            out.append((j * seeds_per_scene + k, j, int(rng.integers(2**31 - 1))))
    return out


def scenes_hash(scenes: Sequence[Scene]) -> str:
    """A content hash of the scenes (the stage cache's key of a scene evaluation)."""
    from bayeskino.io import content_hash

    return content_hash(tuple(scenes))


def run_scene_trials(
    ctx: EvalContext,
    config: EvaluationConfig,
    *,
    seeds_per_scene: int,
    seed: int,
    executor: str | None = None,
    progress: Callable[[int], None] | None = None,
    on_trial: Callable[[list[TrialResult]], None] | None = None,
) -> TrialResults:
    """Run every method in every scene of ``ctx.scenes`` with ``seeds_per_scene`` seeds, in parallel.

    Args:
        ctx: an evaluation context with ``scenes`` (:func:`bayeskino.evaluation.run.make_context`
            with ``scenes``).
        config: evaluation settings (its ``num_trials`` and ``protocol`` are not used).
        seeds_per_scene: planner seeds per scene.
        seed: the evaluation seed (:func:`scene_trial_draws`).
        executor: overrides ``config.executor`` (``"local"``, ``"local:N"``, ``"inline"``,
            ``"dask://HOST:PORT"``).
        progress: called with the number of finished trials.
        on_trial: called with each finished trial's results (one per method).

    Returns:
        :class:`TrialResults` with ``scenes`` set and no candidate obstacles; ``num_trials`` is
        scenes × seeds.
    """
    if not ctx.scenes:
        raise ValidationError("run_scene_trials: the evaluation context has no scenes; build it with scenes=...")
    tasks = scene_trial_draws(len(ctx.scenes), seeds_per_scene, seed=seed)
    per_trial = map_tasks(
        run_scene_trial, ctx, tasks, executor=executor or config.executor, progress=progress, on_result=on_trial
    )
    return TrialResults(
        results=tuple(r for rs in per_trial for r in rs),
        methods=tuple(m.name for m in ctx.methods),
        num_trials=len(tasks),
        seed=int(seed),
        candidate_obstacles=np.zeros((0, 4)),
        config={**trials_config(ctx, config), "seeds_per_scene": int(seeds_per_scene)},
        scenes=ctx.scenes,
    )
