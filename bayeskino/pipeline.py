"""The whole pipeline, the one place that calls the stages in order.

``demos → one HSMM per task slice → primitive extraction + CNMP training → libraries →
sample spaces → the evaluation trials → a report``. Every stage's output is saved through
:mod:`bayeskino.io` in the run folder under a name that carries a hash of the stage's inputs
and configuration and of the code that computes it (:data:`STAGE_SOURCES`: the package version
and a hash of the stage's source files; an upstream stage's key chains into the keys downstream);
rerunning with the same folder reuses finished stages whose code is unchanged, ``force=True``
(``bayeskino run --fresh``) recomputes them. Next to each artifact a ``.json`` file records the
code it came from, and the report says per stage whether it was reused or computed. Artifacts are
written atomically, so an interrupted run leaves only complete artifacts behind and a rerun picks
up where it stopped.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from bayeskino.containers.demos import SLICE_NAMES, DemoSet
from bayeskino.containers.evaluation import TaskSetup, TrialResults
from bayeskino.containers.hsmm import HSMMConfig, HSMMPosterior
from bayeskino.containers.planning import PlannerConfig, SampleSpace
from bayeskino.containers.primitives import CNMPConfig, PrimitiveLibrary
from bayeskino.containers.robot import Scene
from bayeskino.errors import ConfigError
from bayeskino.evaluation.run import EvaluationConfig
from bayeskino.evaluation.scene_trials import check_scenes, read_scenes, task_setup
from bayeskino.evaluation.trial import EvalContext
from bayeskino.io import content_hash
from bayeskino.stage_cache import (
    STAGE_LIBRARIES,
    STAGE_SOURCES,
    StageCache,
    StageRecord,
    cache_key,
    check_writable,
    stage_code_hashes,
)
from bayeskino.stage_cache import stage_key as _key

__all__ = [
    "STAGE_LIBRARIES",
    "STAGE_SOURCES",
    "PipelineConfig",
    "PipelineResult",
    "StageRecord",
    "cache_key",
    "evaluate_scenes",
    "evaluation_context",
    "run",
    "stage_code_hashes",
    "stage_keys",
]


def stage_keys(
    config: PipelineConfig,
    *,
    seed: int,
    demos_hash: str | None = None,
    source_root: str | os.PathLike[str] | None = None,
) -> dict[str, str]:
    """The cache key of every stage that :func:`run` caches, before anything is computed.

    Each key hashes the stage's configuration and seed, its code (:func:`stage_code_hashes`) and
    the key of the stage it reads, so an edit of one stage's code changes the keys of that stage
    and of every stage after it, and of no stage before it.

    Args:
        config: the run's configuration.
        seed: the run's seed.
        demos_hash: :func:`bayeskino.io.content_hash` of given demonstrations, or None for the
            built-in ones (then the ``demos`` stage is cached too).
        source_root: as in :func:`stage_code_hashes`.

    Returns:
        Stage label (``demos``, ``hsmm-<slice>``, ``library-<slice>``, ``trials``) -> 16 hex digits;
        no ``hsmm-*`` with ``segmentation="truth"``, no ``demos`` with given demonstrations.
    """
    code = stage_code_hashes(source_root)
    seeds = np.random.SeedSequence(seed).generate_state(8)
    keys: dict[str, str] = {}
    if demos_hash is None:
        keys["demos"] = demos_ref = _key("demos", config.num_demos, seed, code["demos"])
    else:
        demos_ref = demos_hash
    post_refs = []
    for i, s in enumerate(config.slices):
        if config.segmentation == "truth":  # the labels' posterior is made by the library stage's code
            post_refs.append(_key("truth", demos_ref, s))
        else:
            keys[f"hsmm-{s}"] = _key("hsmm", demos_ref, s, config.hsmm, int(seeds[1]) + i, code["hsmm"])
            post_refs.append(keys[f"hsmm-{s}"])
    for i, s in enumerate(config.slices):
        keys[f"library-{s}"] = _key(
            "library", demos_ref, post_refs[i], config.cnmp, config.num_variants, config.score, "on_few=drop",
            int(seeds[2]) + i, code["library"],
        )  # fmt: skip
    from bayeskino.evaluation.run import default_methods

    # The method table is part of the key: a changed planner option recomputes the trials.
    keys["trials"] = _key(
        "trials", demos_ref, post_refs, [keys[f"library-{s}"] for s in config.slices], config.planner,
        dataclasses.replace(config.evaluation, executor="any"), int(seeds[5]), config.p_min, config.num_draws,
        int(seeds[3]), default_methods(config.planner), code["trials"],
    )  # fmt: skip
    return keys


@dataclass(frozen=True, slots=True)
class PipelineConfig:
    """Settings of every stage of ``bayeskino run``.

    Attributes:
        name: run name (the default run folder is ``runs/<name>``).
        num_demos: built-in synthetic demonstrations when no demos are given.
        slices: task slices to fit and plan, in order.
        hsmm: HSMM settings (one fit per slice).
        cnmp: CNMP settings.
        num_variants: n_e, generated variants per primitive type.
        score: variant score rule, ``"softmax"`` or ``"inverse"`` (the paper's 1/L).
        p_min: sample-space pruning threshold (None: the default scaled by n_m·n_e).
        num_draws: posterior draws of T kept in each sample space.
        planner: Algorithm 1 settings.
        evaluation: the trials.
        figures: write the paper's figures into the run folder.
        segmentation: ``"hsmm"`` (default): one HSMM fit per slice; ``"truth"``: the demonstrations'
            ground-truth phases as the segmentation (:func:`bayeskino.primitives.posterior_from_labels`,
            one draw, no HSMM), to measure what the segmentation costs the planner.
    """

    name: str = "default"
    num_demos: int = 5
    slices: tuple[str, ...] = SLICE_NAMES
    hsmm: HSMMConfig = field(default_factory=lambda: HSMMConfig(num_chains=2, num_warmup=100, num_samples=100))
    cnmp: CNMPConfig = field(default_factory=CNMPConfig)
    num_variants: int = 20
    score: str = "softmax"
    p_min: float | None = None
    num_draws: int = 32
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    figures: bool = True
    segmentation: str = "hsmm"

    def __post_init__(self) -> None:
        if self.segmentation not in ("hsmm", "truth"):
            raise ConfigError(f"PipelineConfig.segmentation must be 'hsmm' or 'truth', got {self.segmentation!r}.")
        if self.num_demos < 2:
            raise ConfigError("PipelineConfig.num_demos must be >= 2 (types need several instances).")
        if self.num_variants < 1:
            raise ConfigError("PipelineConfig.num_variants must be >= 1.")

    @staticmethod
    def quick(name: str = "quick") -> PipelineConfig:
        """A profile that runs end to end in about a minute (smoke tests, CI)."""
        return PipelineConfig(
            name=name,
            hsmm=HSMMConfig(num_chains=1, num_warmup=30, num_samples=20),
            cnmp=CNMPConfig(steps=300),
            num_variants=10,
            num_draws=8,
            planner=PlannerConfig(max_iterations=400),
            evaluation=EvaluationConfig(num_trials=6, methods=("bayeskino", "replay")),
        )


@dataclass(frozen=True, slots=True, eq=False)
class PipelineResult:
    """Everything ``run`` produced.

    Attributes:
        demos: the demonstrations.
        posteriors, libraries, spaces: per slice.
        trials: the evaluation (None when no trials ran).
        run_dir: the run folder.
        timings: stage name -> wall time, s.
        reused: stage artifacts that were loaded instead of computed.
        config: the configuration of the run.
        stages: per cached stage, whether it was reused and from which code (:class:`StageRecord`).
        task: the robot, start posture, slice goals and workcell the trials plan from
            (:func:`task_setup`), so a script can plan in its own scenes (:func:`evaluate_scenes`).
    """

    demos: DemoSet
    posteriors: Mapping[str, HSMMPosterior]
    libraries: Mapping[str, PrimitiveLibrary]
    spaces: Mapping[str, SampleSpace]
    trials: TrialResults | None
    run_dir: Path
    timings: Mapping[str, float]
    reused: tuple[str, ...] = ()
    config: PipelineConfig | None = None
    stages: Mapping[str, StageRecord] = field(default_factory=dict)
    task: TaskSetup | None = None


class _PlainProgress:
    """The part of ``rich.progress.Progress`` the pipeline uses, as plain lines for output that is no terminal.

    A log file or a cluster job's output gets ``trials 20/100, 312 s (failed so far: bayeskino 3)``:
    a line when a task has advanced by a tenth of its total since the last line, when ``interval_s``
    have passed since it (checked as work finishes), and when it completes.
    """

    def __init__(
        self, stream: TextIO, *, interval_s: float = 60.0, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.stream = stream
        self.interval_s = interval_s
        self.clock = clock
        self.tasks: list[dict[str, Any]] = []

    def __enter__(self) -> _PlainProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_task(self, description: str, *, total: int, **fields: Any) -> int:
        now = self.clock()
        self.tasks.append({"description": description, "total": total, "completed": 0, "start": now,
                           "printed": 0, "printed_at": now, "detail": fields.get("detail", "")})  # fmt: skip
        return len(self.tasks) - 1

    def advance(self, task: int, advance: int = 1) -> None:
        self.update(task, completed=self.tasks[task]["completed"] + advance)

    def update(self, task: int, *, completed: int | None = None, **fields: Any) -> None:
        t = self.tasks[task]
        t.update({k: v for k, v in fields.items() if k in ("description", "detail")})
        if completed is not None:
            t["completed"] = completed
        now, n, total = self.clock(), t["completed"], t["total"]
        step = max(1, total // 10)
        due = n >= total or n - t["printed"] >= step or now - t["printed_at"] >= self.interval_s
        if n == t["printed"] or not due:
            return
        t["printed"], t["printed_at"] = n, now
        detail = f" ({t['detail']})" if t["detail"] else ""
        print(f"{t['description']} {n}/{total}, {now - t['start']:.0f} s{detail}", file=self.stream, flush=True)


def _progress(enabled: bool, stream: TextIO | None = None) -> Any:
    """Progress bars (rich) on a terminal or in Jupyter; plain lines otherwise; nothing unless ``enabled``."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(file=stream) if stream is not None else Console()
    if enabled and not (console.is_terminal or console.is_jupyter):
        return _PlainProgress(console.file)
    return Progress(
        TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(), TextColumn("{task.fields[detail]}"), console=console, disable=not enabled,
        transient=False,
    )  # fmt: skip


def _failures(failed: Counter[str]) -> str:
    """``failed so far: bayeskino 3, replay 20`` (methods in order of their first failure), or ''."""
    return "failed so far: " + ", ".join(f"{m} {k}" for m, k in failed.items()) if failed else ""


def run(
    demos: DemoSet | None,
    config: PipelineConfig,
    *,
    seed: int,
    out_dir: str | os.PathLike[str] | None = None,
    force: bool = False,
    progress: bool = True,
    evaluate: bool = True,
    cache_dir: str | os.PathLike[str] | None = None,
    scenes: Sequence[Scene] | str | os.PathLike[str] | None = None,
) -> PipelineResult:
    """Run every stage of bayeskino on a set of demonstrations.

    Args:
        demos: the demonstrations (with task slices), or None for the built-in synthetic
            bartender demonstrations (``config.num_demos`` of them, seeded by ``seed``).
        config: the settings of every stage.
        seed: the run's seed; each stage derives its own from it.
        out_dir: run folder (default ``runs/<config.name>``).
        force: recompute every stage even when its artifact exists (``bayeskino run --fresh``).
        progress: show progress bars.
        evaluate: run the evaluation trials and write the report.
        cache_dir: folder of the stage artifacts (default ``<run folder>/stages``); runs that
            share it share their finished stages.
        scenes: run the trials in these scenes (or the scene files of this folder, see
            :func:`bayeskino.evaluation.scene_trials.load_scene_dir`) instead of the
            candidate-obstacle protocol: every scene with ``config.evaluation.seeds_per_scene``
            planner seeds. The scenes are checked before any stage runs.

    Returns:
        The :class:`PipelineResult`; the run folder holds every artifact, the figures,
        ``report.md`` and ``report.json``.

    Raises:
        ArtifactError: the run folder is not writable.
        ValidationError: demonstrations without the configured task slices.
        SceneFileError: a malformed scene file, or a scene that puts the start posture in
            collision (:class:`~bayeskino.errors.StartInCollisionError`) or covers a goal
            (:class:`~bayeskino.errors.GoalCoveredError`).
    """
    from bayeskino import demos as demos_stage
    from bayeskino.kinematics import gen3_spec

    spec = gen3_spec()
    if demos is not None:  # refuse unusable demonstrations before any folder is made
        _check_demos(demos, config, spec)
    scene_set = read_scenes(scenes) if scenes is not None else None  # and malformed scene files
    run_dir = Path(out_dir) if out_dir is not None else Path("runs") / config.name
    check_writable(run_dir)
    stage_dir = Path(cache_dir) if cache_dir is not None else run_dir / "stages"
    if cache_dir is not None:
        check_writable(stage_dir)
    keys = stage_keys(config, seed=seed, demos_hash=content_hash(demos) if demos is not None else None)
    stages = StageCache(stage_dir, force=force, code=stage_code_hashes())
    seeds = np.random.SeedSequence(seed).generate_state(8)
    t_start = time.perf_counter()
    if demos is None:
        demos = stages.get(
            "demos",
            keys["demos"],
            lambda: demos_stage.make_bartender_demos(config.num_demos, seed=int(seeds[0])),
            DemoSet,
        )
        _check_demos(demos, config, spec)
    task_set = task_setup(demos, config.slices)
    if scene_set is not None:  # a start in collision or a covered goal: before any fit
        check_scenes(
            scene_set[0], task_set, margin=config.evaluation.margin,
            goal_clearance=config.evaluation.protocol.goal_clearance, sources=scene_set[1],
        )  # fmt: skip
    posteriors: dict[str, HSMMPosterior] = {}
    libraries: dict[str, PrimitiveLibrary] = {}
    spaces: dict[str, SampleSpace] = {}
    with _progress(progress) as bar:
        task = bar.add_task("HSMM per slice", total=len(config.slices), detail="")
        for i, s in enumerate(config.slices):
            if config.segmentation == "truth":
                posteriors[s] = _truth_posterior(demos, s)
                bar.advance(task)
                continue
            posteriors[s] = stages.get(
                f"hsmm-{s}",
                keys[f"hsmm-{s}"],
                lambda s=s, i=i: _fit_hsmm(demos, config.hsmm, s, int(seeds[1]) + i),
                HSMMPosterior,
            )
            bar.advance(task)
        task = bar.add_task("CNMP libraries", total=len(config.slices), detail="")
        for i, s in enumerate(config.slices):
            libraries[s] = stages.get(
                f"library-{s}",
                keys[f"library-{s}"],
                lambda s=s, i=i: _build_library(demos, posteriors[s], config, int(seeds[2]) + i),
                PrimitiveLibrary,
            )
            bar.advance(task)
        task = bar.add_task("sample spaces", total=len(config.slices), detail="")
        for i, s in enumerate(config.slices):
            spaces[s] = _build_space(posteriors[s], libraries[s], config, int(seeds[3]) + i)
            bar.advance(task)
    timings = dict(stages.timings)
    trials = None
    if evaluate:
        from bayeskino.evaluation.run import run_trials
        from bayeskino.evaluation.scene_trials import run_scene_trials, scenes_hash

        t0 = time.perf_counter()
        ctx, trials_seed = evaluation_context(
            demos, posteriors, libraries, spaces, config, seed=seed, scenes=scene_set[0] if scene_set else ()
        )
        failed: Counter[str] = Counter()
        per_scene = config.evaluation.seeds_per_scene
        total = len(ctx.scenes) * per_scene if ctx.scenes else config.evaluation.num_trials
        with _progress(progress) as bar:
            task = bar.add_task("trials", total=total, detail="")
            kwargs: dict[str, Any] = dict(
                seed=trials_seed,
                progress=lambda n: bar.update(task, completed=n, detail=_failures(failed)),
                on_trial=lambda rows: failed.update(r.method for r in rows if not r.success),
            )
            if ctx.scenes:
                trials = stages.get(
                    "trials", _key("scene-trials", keys["trials"], scenes_hash(ctx.scenes)),
                    lambda: run_scene_trials(ctx, config.evaluation, seeds_per_scene=per_scene, **kwargs),
                    TrialResults,
                )  # fmt: skip
            else:
                trials = stages.get(
                    "trials", keys["trials"], lambda: run_trials(ctx, config.evaluation, **kwargs), TrialResults
                )
        timings["trials"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    result = PipelineResult(
        demos=demos,
        posteriors=posteriors,
        libraries=libraries,
        spaces=spaces,
        trials=trials,
        run_dir=run_dir,
        timings=timings,
        reused=tuple(stages.reused),
        config=config,
        stages=dict(stages.records),
        task=task_set,
    )
    if evaluate:
        from bayeskino.report import write_report

        write_report(result, config, seed=seed, figures=config.figures)
    return result


def evaluation_context(
    demos: DemoSet,
    posteriors: Mapping[str, HSMMPosterior],
    libraries: Mapping[str, PrimitiveLibrary],
    spaces: Mapping[str, SampleSpace],
    config: PipelineConfig,
    *,
    seed: int,
    scenes: Sequence[Scene] = (),
) -> tuple[EvalContext, int]:
    """The evaluation's context and trial seed of :func:`run` with ``seed``, from its stages' outputs.

    The bartender table as the base scene, the demonstrations' mean goals and start posture
    (:func:`~bayeskino.evaluation.scene_trials.task_setup`), the candidate obstacles (none with
    ``scenes``) and the trial seed derived from ``seed`` as :func:`run` derives them, so a script
    that re-runs or instruments a run's trials (``benchmarks/bench_trial_profile.py``) gets
    exactly its trials.

    Returns:
        ``(EvalContext, seed of run_trials)``.
    """
    from bayeskino.evaluation.run import make_context

    task = task_setup(demos, tuple(spaces))
    seeds = np.random.SeedSequence(seed).generate_state(8)
    ctx = make_context(
        demos, task.spec, task.base_scene, posteriors, libraries, spaces, config.evaluation, config.planner,
        start_q=task.start_q, goals=task.goals, seed=int(seeds[4]), scenes=scenes,
    )  # fmt: skip
    return ctx, int(seeds[5])


def evaluate_scenes(
    result: PipelineResult,
    scenes: Sequence[Scene] | str | os.PathLike[str],
    *,
    seed: int = 0,
    seeds_per_scene: int | None = None,
    methods: Sequence[str] | None = None,
    executor: str | None = None,
    progress: bool = True,
) -> TrialResults:
    """Evaluate every method of a finished run in your own scenes: trials = scenes × seeds.

    Needs only the :class:`PipelineResult` (``run(..., evaluate=False)`` is enough): its
    demonstrations, posteriors, libraries, sample spaces and configuration. The scenes are
    checked first (see :func:`run`'s ``scenes``).

    Args:
        result: a finished :func:`run`.
        scenes: scenes, or a folder of scene files (``*.json``, ``*.toml``; or one file).
        seed: the evaluation seed (the trials' planner seeds derive from it as in :func:`run`).
        seeds_per_scene: planner seeds per scene (default ``config.evaluation.seeds_per_scene``).
        methods: the methods to run (default: the run's).
        executor: ``local``, ``local:N``, ``inline`` or ``dask://HOST:PORT`` (default: the run's).
        progress: show a progress bar.

    Returns:
        :class:`~bayeskino.containers.TrialResults` with ``scenes`` set (``report.trial_table_markdown``
        and ``report.scene_table_markdown`` tabulate it).

    Raises:
        SceneFileError: a malformed scene file, a start in collision, a covered goal.
        ConfigError: an unknown method name or ``seeds_per_scene < 1``.
    """
    from bayeskino.evaluation.scene_trials import run_scene_trials

    config = result.config or PipelineConfig()
    evaluation = config.evaluation
    if methods is not None:
        evaluation = dataclasses.replace(evaluation, methods=tuple(methods))
    if seeds_per_scene is not None:
        evaluation = dataclasses.replace(evaluation, seeds_per_scene=int(seeds_per_scene))
    config = dataclasses.replace(config, evaluation=evaluation)
    task = result.task or task_setup(result.demos, tuple(result.spaces))
    loaded, sources = read_scenes(scenes)
    check_scenes(
        loaded, task, margin=evaluation.margin, goal_clearance=evaluation.protocol.goal_clearance, sources=sources
    )
    ctx, trials_seed = evaluation_context(
        result.demos, result.posteriors, result.libraries, result.spaces, config, seed=seed, scenes=loaded
    )
    with _progress(progress) as bar:
        bar_task = bar.add_task("trials", total=len(loaded) * evaluation.seeds_per_scene, detail="")
        return run_scene_trials(
            ctx, evaluation, seeds_per_scene=evaluation.seeds_per_scene, seed=trials_seed, executor=executor,
            progress=lambda n: bar.update(bar_task, completed=n),
        )  # fmt: skip


def _check_demos(demos: DemoSet, config: PipelineConfig, spec: Any) -> None:
    """Raise :class:`ValidationError` unless ``demos`` fit the arm and have the configured slices."""
    from bayeskino.errors import ValidationError

    if demos.num_joints != spec.num_joints:
        raise ValidationError(
            f"the demonstrations have {demos.num_joints} joints but the {spec.name} has {spec.num_joints}; "
            "record all joints of the arm (joint_1 ... joint_7)."
        )
    missing = [s for s in config.slices if s not in demos.slices]
    if missing:
        raise ValidationError(
            f"the demonstrations have no slice(s) {missing}; they have {sorted(demos.slices)}. Cut them into "
            "pick/place/reset at the bottle and tray points with bayeskino.demos.slice_by_goals (command "
            "line: `bayeskino demos --from REC.csv --slice-by-goals --out demos.npz`, or --bottle/--tray X,Y,Z "
            "for other goal points), give each recording its slice ranges, or choose PipelineConfig.slices."
        )


def _truth_posterior(demos: DemoSet, slice_name: str) -> HSMMPosterior:
    from bayeskino import primitives

    return primitives.posterior_from_labels(demos, slice_name)


def _fit_hsmm(demos: DemoSet, config: HSMMConfig, slice_name: str, seed: int) -> HSMMPosterior:
    from bayeskino import hsmm

    return hsmm.fit(demos, config, key=seed, slice_name=slice_name)


def _build_library(demos: DemoSet, posterior: HSMMPosterior, config: PipelineConfig, seed: int) -> PrimitiveLibrary:
    from bayeskino import primitives

    return primitives.build_library(
        demos, posterior, config.cnmp, seed=seed, num_variants=config.num_variants, score=config.score, on_few="drop"
    )


def _build_space(posterior: HSMMPosterior, library: PrimitiveLibrary, config: PipelineConfig, seed: int) -> SampleSpace:
    from bayeskino.planning import build_sample_space

    return build_sample_space(posterior, library, p_min=config.p_min, num_draws=config.num_draws, seed=seed)
