"""The whole pipeline, the one place that calls the stages in order.

``demos → one HSMM per task slice → primitive extraction + CNMP training → libraries →
sample spaces → the evaluation trials → a report``. Every stage's output is saved through
:mod:`bayeskino.io` in the run folder under a name that carries a hash of the stage's inputs
and configuration; rerunning with the same folder reuses finished stages, ``force=True``
recomputes them. Artifacts are written atomically, so an interrupted run leaves only complete
artifacts behind and a rerun picks up where it stopped.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO, TypeVar

import numpy as np

from bayeskino.containers.demos import SLICE_NAMES, DemoSet
from bayeskino.containers.evaluation import TrialResults
from bayeskino.containers.hsmm import HSMMConfig, HSMMPosterior
from bayeskino.containers.planning import PlannerConfig, SampleSpace
from bayeskino.containers.primitives import CNMPConfig, PrimitiveLibrary
from bayeskino.errors import ArtifactError, ConfigError
from bayeskino.evaluation.run import EvaluationConfig
from bayeskino.io import content_hash, load, save
from bayeskino.report import _config_json

__all__ = ["PipelineConfig", "PipelineResult", "run"]

T = TypeVar("T")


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
    # max_duration 300 = 6 s at the built-in demos' 50 Hz: at 250 the placing slice's longest state
    # (about 4.6 s) put 5 % of its duration law beyond D_max and the fit warned
    hsmm: HSMMConfig = field(
        default_factory=lambda: HSMMConfig(num_chains=2, num_warmup=100, num_samples=100, max_duration=300)
    )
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
            hsmm=HSMMConfig(num_chains=1, num_warmup=30, num_samples=20, max_duration=300),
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


def _key(*parts: Any) -> str:
    return hashlib.sha256(json.dumps(_config_json(list(parts)), sort_keys=True, default=str).encode()).hexdigest()[:16]


class _Stages:
    """Cache of stage artifacts in ``run_dir/stages`` keyed by input hashes."""

    def __init__(self, stage_dir: Path, *, force: bool) -> None:
        self.dir = stage_dir
        self.dir.mkdir(parents=True, exist_ok=True)
        self.force = force
        self.reused: list[str] = []
        self.timings: dict[str, float] = {}

    def get(self, label: str, key: str, compute: Callable[[], T], expected: type) -> T:
        path = self.dir / f"{label}-{key}.npz"
        t0 = time.perf_counter()
        if path.exists() and not self.force:
            try:
                obj = load(path, expected_type=expected)
                self.reused.append(label)
                self.timings[label] = self.timings.get(label, 0.0) + time.perf_counter() - t0
                return obj
            except ArtifactError:
                path.unlink(missing_ok=True)  # corrupt or stale: recompute
        obj = compute()
        save(obj, path)
        self.timings[label] = self.timings.get(label, 0.0) + time.perf_counter() - t0
        return obj


def _check_writable(run_dir: Path) -> None:
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        probe = run_dir / ".write-probe"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise ArtifactError(f"run folder {run_dir} is not writable ({exc}); choose another with --out DIR.") from exc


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
) -> PipelineResult:
    """Run every stage of bayeskino on a set of demonstrations.

    Args:
        demos: the demonstrations (with task slices), or None for the built-in synthetic
            bartender demonstrations (``config.num_demos`` of them, seeded by ``seed``).
        config: the settings of every stage.
        seed: the run's seed; each stage derives its own from it.
        out_dir: run folder (default ``runs/<config.name>``).
        force: recompute every stage even when its artifact exists.
        progress: show progress bars.
        evaluate: run the evaluation trials and write the report.
        cache_dir: folder of the stage artifacts (default ``<run folder>/stages``); runs that
            share it share their finished stages.

    Returns:
        The :class:`PipelineResult`; the run folder holds every artifact, the figures,
        ``report.md`` and ``report.json``.

    Raises:
        ArtifactError: the run folder is not writable.
        ValidationError: demonstrations without the configured task slices.
    """
    from bayeskino import demos as demos_stage
    from bayeskino.kinematics import gen3_spec

    spec = gen3_spec()
    if demos is not None:  # refuse unusable demonstrations before any folder is made
        _check_demos(demos, config, spec)
    run_dir = Path(out_dir) if out_dir is not None else Path("runs") / config.name
    _check_writable(run_dir)
    stage_dir = Path(cache_dir) if cache_dir is not None else run_dir / "stages"
    if cache_dir is not None:
        _check_writable(stage_dir)
    stages = _Stages(stage_dir, force=force)
    seeds = np.random.SeedSequence(seed).generate_state(8)
    t_start = time.perf_counter()
    if demos is None:
        demos = stages.get(
            "demos",
            _key("demos", config.num_demos, seed),
            lambda: demos_stage.make_bartender_demos(config.num_demos, seed=int(seeds[0])),
            DemoSet,
        )
        _check_demos(demos, config, spec)
    demos_hash = content_hash(demos)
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
                _key("hsmm", demos_hash, s, config.hsmm, int(seeds[1]) + i),
                lambda s=s, i=i: _fit_hsmm(demos, config.hsmm, s, int(seeds[1]) + i),
                HSMMPosterior,
            )
            bar.advance(task)
        task = bar.add_task("CNMP libraries", total=len(config.slices), detail="")
        for i, s in enumerate(config.slices):
            post_hash = content_hash(posteriors[s])
            libraries[s] = stages.get(
                f"library-{s}",
                _key(
                    "library", demos_hash, post_hash, config.cnmp, config.num_variants, config.score, int(seeds[2]) + i
                ),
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
        from bayeskino.containers.robot import Scene
        from bayeskino.demos.task import bartender_task, mean_start_posture
        from bayeskino.evaluation.run import default_methods, make_context, run_trials
        from bayeskino.scenes import bartender_table

        geometry = bartender_task(spec)
        goals = {k: np.mean(np.asarray(v), axis=0) for k, v in demos.goals.items()} or dict(geometry.goals)
        start_q = mean_start_posture(demos, spec.continuous)
        t0 = time.perf_counter()
        ctx = make_context(
            demos, spec, Scene((), bartender_table(), "bartender"), posteriors, libraries, spaces,
            config.evaluation, config.planner, start_q=start_q, goals=goals, seed=int(seeds[4]),
        )  # fmt: skip
        key = _key("trials", demos_hash, [content_hash(x) for x in (*posteriors.values(), *libraries.values())],
                   config.planner, dataclasses.replace(config.evaluation, executor="any"), int(seeds[5]),
                   config.p_min, config.num_draws, default_methods(config.planner))  # fmt: skip
        # The method table is part of the key: a changed planner option recomputes the trials.
        failed: Counter[str] = Counter()
        with _progress(progress) as bar:
            task = bar.add_task("trials", total=config.evaluation.num_trials, detail="")
            trials = stages.get(
                "trials",
                key,
                lambda: run_trials(
                    ctx, config.evaluation, seed=int(seeds[5]),
                    progress=lambda n: bar.update(task, completed=n, detail=_failures(failed)),
                    on_trial=lambda rows: failed.update(r.method for r in rows if not r.success),
                ),
                TrialResults,
            )  # fmt: skip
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
    )
    if evaluate:
        from bayeskino.report import write_report

        write_report(result, config, seed=seed, figures=config.figures)
    return result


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
