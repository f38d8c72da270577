"""One trial of the evaluation: every method on the same scene with the same checkers."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from bayeskino.containers.evaluation import TrialResult
from bayeskino.containers.hsmm import HSMMPosterior
from bayeskino.containers.planning import PlannerConfig, SampleSpace, TaskPlan
from bayeskino.containers.primitives import PrimitiveLibrary
from bayeskino.containers.robot import RobotSpec, Scene
from bayeskino.errors import BayeskinoError
from bayeskino.evaluation.metrics import (
    SHAKE_BAND_HZ,
    SHAKE_HIGHPASS_HZ,
    SHAKE_WINDOW_S,
    band_amplitude,
    dtw_to_nearest,
    spectral_peak,
)
from bayeskino.evaluation.protocol import trial_scene
from bayeskino.interfaces import densify
from bayeskino.kinematics import fk

__all__ = ["EvalContext", "MethodSpec", "run_scene_trial", "run_trial", "solve_with_fallback", "task_solver"]


@dataclass(frozen=True, slots=True)
class MethodSpec:
    """A method of the comparison table.

    Attributes:
        name: label in the table.
        kind: ``"tree"`` (Algorithm 1 and its options), ``"replay"`` (nearest demonstration)
            or ``"rrtconnect"`` (OMPL, joint space between the demonstrated goal configurations).
        planner: planner settings for ``"tree"``.
        endpoint_only: check only each primitive's end configuration while planning, as the
            pseudo-code of Algorithm 1 does (the result is still re-checked densely).
        attempts: planning attempts per slice (fresh seeds) before the task fails.
        time_limit_s: time per slice for ``"rrtconnect"``, s.
        alternate: planner settings of every second attempt (``plan_task``'s ``alternate``),
            or None.
        backtrack: re-plans of the previous slice when a slice fails (``plan_task``'s
            ``backtrack``; 0 = the paper).
    """

    name: str
    kind: str = "tree"
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    endpoint_only: bool = False
    attempts: int = 1
    time_limit_s: float = 5.0
    alternate: PlannerConfig | None = None
    backtrack: int = 0


@dataclass(frozen=True, slots=True, eq=False)
class EvalContext:
    """Everything a worker needs to run trials (picklable, numpy + containers only).

    Attributes:
        spec: the robot.
        base_scene: the workcell without the trial obstacles (the table).
        candidates: (M, 4) candidate spheres (x, y, z, r), m.
        start_q: (J,) start posture, rad.
        goals: slice -> (3,) goal point, m.
        tolerance: goal tolerance δ, m.
        slices: task slices in order.
        posteriors, libraries, spaces: per slice.
        shake_states: the shaking types of the placing slice (empty when none): a plan's shake
            is looked for in its segments of these types.
        fallback_spaces: per slice, the spaces of a second try of a ``require_visits`` method
            whose task failed at or after the placing slice (any shaking type allowed; see
            ``EvaluationConfig.shake_route``), or None.
        shake_amplitude: demonstrated shake amplitude (2–4 Hz RMS of the joint angles, norm over
            joints, :func:`~bayeskino.evaluation.metrics.band_amplitude`), rad.
        demo_q: full demonstrated joint paths, (T_n, J) each.
        demo_slices: slice -> (start, stop) per demonstration.
        demo_rate_hz: demonstration sampling rate, Hz.
        methods: the methods of the table.
        margin: collision margin while planning, m.
        check_step: densification step while planning, rad.
        recheck_step: step of the independent dense re-check, rad.
        scenes: given scenes to run trials in (:func:`run_scene_trial`), or () for the
            candidate-obstacle protocol (:func:`run_trial`).
        durations: how tree plans are timed, ``"draw"``, ``"mean"`` or ``"sample"``
            (``EvaluationConfig.durations``; the random ones seeded by the trial's seed).
    """

    spec: RobotSpec
    base_scene: Scene
    candidates: np.ndarray
    start_q: np.ndarray
    goals: Mapping[str, np.ndarray]
    tolerance: float
    slices: tuple[str, ...]
    posteriors: Mapping[str, HSMMPosterior]
    libraries: Mapping[str, PrimitiveLibrary]
    spaces: Mapping[str, SampleSpace]
    shake_states: tuple[int, ...]
    shake_amplitude: float
    demo_q: tuple[np.ndarray, ...]
    demo_slices: Mapping[str, tuple[tuple[int, int], ...]]
    demo_rate_hz: float
    methods: tuple[MethodSpec, ...]
    margin: float = 0.0
    check_step: float = 0.02
    recheck_step: float = 0.005
    fallback_spaces: Mapping[str, SampleSpace] | None = None
    scenes: tuple[Scene, ...] = ()
    durations: str = "draw"

    @property
    def demo_ee(self) -> list[np.ndarray]:
        """End-effector paths of the demonstrations, (T_n, 3) each."""
        return [fk(self.spec, q)[:, self.spec.ee_index, :3, 3] for q in self.demo_q]


def _nearest_demo(ctx: EvalContext) -> int:
    """The demonstration whose slice-end tool positions are closest to the task goals."""
    ee = ctx.demo_ee
    cost = []
    for n, path in enumerate(ee):
        c = 0.0
        for s in ctx.slices:
            c += float(np.linalg.norm(path[ctx.demo_slices[s][n][1] - 1] - ctx.goals[s]))
        cost.append(c)
    return int(np.argmin(cost))


#: A shake is present when its 2–4 Hz amplitude is at least this share of the demonstrated one.
SHAKE_MIN_AMPLITUDE_RATIO: float = 0.5


def _shake_metrics(ctx: EvalContext, q: np.ndarray, rate_hz: float) -> tuple[bool, float, float]:
    """(present, peak frequency Hz, amplitude ratio) of a joint path sampled at ``rate_hz``.

    The shake is present when, above a 1 Hz high-pass (a slow bend of the primitive around an
    obstacle is not the shake's business), the spectral peak lies in the shake band, and the
    band's oscillation amplitude (RMS, best 1 s window) is at least half the demonstrated one
    (a path that merely wiggles is no shake).
    """
    if q.shape[0] < 16:
        return False, float("nan"), float("nan")
    peak = spectral_peak(q, rate_hz, min_hz=SHAKE_HIGHPASS_HZ, highpass_hz=SHAKE_HIGHPASS_HZ)
    amp = band_amplitude(q, rate_hz, SHAKE_BAND_HZ, window_s=SHAKE_WINDOW_S)
    ratio = amp / ctx.shake_amplitude if ctx.shake_amplitude > 0 else float("nan")
    present = SHAKE_BAND_HZ[0] <= peak <= SHAKE_BAND_HZ[1] and ratio >= SHAKE_MIN_AMPLITUDE_RATIO
    return bool(present), peak, ratio


def _recheck(ctx: EvalContext, scene: Scene, q: np.ndarray) -> bool:
    """Independent dense re-check (finer step, no margin): True when collision-free."""
    from bayeskino.robot import CollisionChecker

    dense = densify(q, ctx.recheck_step)
    lo, hi = ctx.spec.q_min, ctx.spec.q_max
    if np.any(dense < lo - 1e-9) or np.any(dense > hi + 1e-9):
        return False
    return not bool(np.any(CollisionChecker(ctx.spec, scene).in_collision(dense)))


def _first_collision_slice(ctx: EvalContext, scene: Scene, paths: Mapping[str, np.ndarray]) -> str:
    for s in ctx.slices:
        if s in paths and not _recheck(ctx, scene, paths[s]):
            return s
    return ""


def solve_with_fallback(
    solve: Callable[[Mapping[str, SampleSpace]], TaskPlan],
    spaces: Mapping[str, SampleSpace],
    fallback: Mapping[str, SampleSpace] | None,
) -> TaskPlan:
    """Plan a task in ``spaces``; if it fails at or after the placing slice, once more in ``fallback``.

    ``solve`` plans the whole task in the spaces it is given (same seed each time). The
    fallback only changes the placing slice (which shaking states it must visit), so a failure
    before that slice is not retried: it would repeat.
    """
    task = solve(spaces)
    if task.success or fallback is None or not task.plans:
        return task
    # the plans run up to the slice that failed: the fallback helps once the placing slice is reached
    return solve(fallback) if any(p.slice_name == "place" for p in task.plans) else task


def task_solver(
    method: MethodSpec,
    spec: RobotSpec,
    scene: Scene,
    *,
    start_q: np.ndarray,
    goals: Mapping[str, np.ndarray],
    libraries: Mapping[str, PrimitiveLibrary],
    tolerance: float,
    margin: float,
    check_step: float,
    slices: tuple[str, ...],
    seed: int,
) -> tuple[Callable[[Mapping[str, SampleSpace]], TaskPlan], Callable[[np.ndarray], np.ndarray]]:
    """The task planner of one tree method in one scene, as a trial runs it.

    Shared by the trials and the figures that re-plan them (Fig. 6), so a re-plan is the trial's.

    Args:
        method: a ``kind="tree"`` method (its planner, attempts, alternate, backtrack; with
            ``endpoint_only`` motions are checked at their end posture only).
        spec, scene: the robot and the trial's world.
        start_q: (J,) start posture, rad.
        goals: slice -> (3,) goal point, m.
        libraries: slice -> primitive library.
        tolerance: goal tolerance, m.
        margin: collision margin while planning, m.
        check_step: densification step of the motion checks, rad.
        slices: task slices in order.
        seed: the trial's planner seed.

    Returns:
        ``solve(spaces)`` (plans the whole task in the given sample spaces, same seed each call)
        and ``ee_position`` ((T, J) rad -> (T, 3) m, the tool point the goals refer to).
    """
    from bayeskino.planning import plan_task
    from bayeskino.robot import make_validity

    is_valid, check_motion, ee_position = make_validity(spec, scene, margin=margin, step=check_step)
    if method.endpoint_only:

        def check_motion(q: np.ndarray) -> bool:  # the pseudo-code's IN_COLLISION(parent.q + Δq)
            return bool(is_valid(np.asarray(q)[-1:])[0])

    def solve(spaces: Mapping[str, SampleSpace]) -> TaskPlan:
        return plan_task(
            start_q,
            goals,
            spaces,
            libraries,
            is_valid=is_valid,
            check_motion=check_motion,
            ee_position=ee_position,
            config=method.planner,
            seed=seed,
            tolerance=tolerance,
            slices=slices,
            q_min=spec.q_min,
            q_max=spec.q_max,
            attempts=method.attempts,
            alternate=method.alternate,
            backtrack=method.backtrack,
        )

    return solve, ee_position


def _run_tree(ctx: EvalContext, method: MethodSpec, scene: Scene, seed: int) -> dict:
    from bayeskino.timing import time_plan

    solve, _ = task_solver(
        method,
        ctx.spec,
        scene,
        start_q=ctx.start_q,
        goals=ctx.goals,
        libraries=ctx.libraries,
        tolerance=ctx.tolerance,
        margin=ctx.margin,
        check_step=ctx.check_step,
        slices=ctx.slices,
        seed=seed,
    )

    t0 = time.perf_counter()
    task = solve_with_fallback(solve, ctx.spaces, ctx.fallback_spaces if method.planner.require_visits else None)
    elapsed = time.perf_counter() - t0
    out: dict = {
        "time_s": elapsed,
        "slice_times": np.array([p.time_s for p in task.plans] + [np.nan] * (len(ctx.slices) - len(task.plans))),
        "iterations": int(sum(p.num_iterations for p in task.plans)),
        "tree_size": int(sum(p.tree.size for p in task.plans)),
        "state_checks": int(sum(p.num_state_checks for p in task.plans)),
    }
    if not task.success:
        failed = task.plans[-1] if task.plans else None
        name = failed.slice_name if failed is not None else ctx.slices[0]
        out["failure"] = f"{name}:{failed.status.value if failed is not None else 'not_planned'}"
        return out
    paths = {p.slice_name: p.q for p in task.plans}
    bad = _first_collision_slice(ctx, scene, paths)
    if bad:
        out["failure"] = f"{bad}:collision_on_recheck"
        return out
    for p in task.plans:
        if int(p.states[-1]) not in set(ctx.spaces[p.slice_name].finishing_states.tolist()):
            out["failure"] = f"{p.slice_name}:invalid_finishing_state"
            return out
    # the durations of each slice depend on (trial seed, slice name) only: the placing slice timed
    # alone below gets the durations it has in the task
    traj = time_plan(task, dict(ctx.posteriors), ctx.spec, durations=ctx.durations, seed=seed)
    out["duration_s"] = traj.duration
    ee = fk(ctx.spec, task.q)[:, ctx.spec.ee_index, :3, 3]
    out["dtw_to_demo"] = dtw_to_nearest(ee, ctx.demo_ee)[0]
    place = next((p for p in task.plans if p.slice_name == "place"), None)
    if place is not None and ctx.shake_states:
        ptraj = time_plan(place, ctx.posteriors["place"], ctx.spec, durations=ctx.durations, seed=seed)
        rate = 1.0 / float(np.median(np.diff(ptraj.t)))
        t_seg = ptraj.segment_times
        shakes = [
            _shake_metrics(ctx, ptraj.q[(ptraj.t >= t_seg[i]) & (ptraj.t <= t_seg[i + 1])], rate)
            for i in np.flatnonzero(np.isin(ptraj.segment_states, ctx.shake_states))
        ]
        if not shakes:
            out["failure"] = "place:no_shake"
            return out
        # the plan shakes if one of its shaking primitives does; report the strongest
        present, peak, ratio = max(shakes, key=lambda m: (m[0], np.nan_to_num(m[2], nan=-1.0)))
        out.update(shake_present=present, shake_peak_hz=peak, shake_amplitude_ratio=ratio)
        if not present:
            out["failure"] = "place:shake_lost"
            return out
    out["failure"] = ""
    return out


def _demo_paths(ctx: EvalContext, n: int) -> dict[str, np.ndarray]:
    q = ctx.demo_q[n]
    return {s: q[ctx.demo_slices[s][n][0] : ctx.demo_slices[s][n][1]] for s in ctx.slices}


def _run_replay(ctx: EvalContext, scene: Scene) -> dict:
    t0 = time.perf_counter()
    n = _nearest_demo(ctx)
    paths = _demo_paths(ctx, n)
    bad = _first_collision_slice(ctx, scene, paths)
    out: dict = {"time_s": time.perf_counter() - t0, "slice_times": np.zeros(len(ctx.slices))}
    full = np.concatenate([paths[s] for s in ctx.slices])
    out["duration_s"] = full.shape[0] / ctx.demo_rate_hz
    out["dtw_to_demo"] = 0.0
    if "place" in paths:
        present, peak, ratio = _shake_metrics(ctx, paths["place"], ctx.demo_rate_hz)
        out.update(shake_present=present, shake_peak_hz=peak, shake_amplitude_ratio=ratio)
    out["failure"] = f"{bad}:collision" if bad else ""
    return out


def _run_rrtconnect(ctx: EvalContext, method: MethodSpec, scene: Scene, seed: int) -> dict:
    from bayeskino.evaluation.ompl_baseline import rrtconnect
    from bayeskino.robot import make_validity

    is_valid, _, _ = make_validity(ctx.spec, scene, margin=ctx.margin, step=ctx.check_step)
    n = _nearest_demo(ctx)
    demo = _demo_paths(ctx, n)
    q = np.asarray(ctx.start_q, float)
    paths: dict[str, np.ndarray] = {}
    times = []
    out: dict = {}
    t_all = time.perf_counter()
    for s in ctx.slices:
        goal_q = demo[s][-1]
        t0 = time.perf_counter()
        path = rrtconnect(
            ctx.spec, is_valid, q, goal_q, step=ctx.check_step, time_limit_s=method.time_limit_s, seed=seed
        )
        times.append(time.perf_counter() - t0)
        if path is None:
            out.update(failure=f"{s}:timeout")
            break
        paths[s] = path
        q = path[-1]
    out["time_s"] = time.perf_counter() - t_all
    out["slice_times"] = np.array(times + [np.nan] * (len(ctx.slices) - len(times)))
    if "failure" in out:
        return out
    bad = _first_collision_slice(ctx, scene, paths)
    if bad:
        out["failure"] = f"{bad}:collision_on_recheck"
        return out
    # time the place path at the demonstrated duration of the slice, then look for the shake
    if "place" in paths:
        a, b = ctx.demo_slices["place"][n]
        dense = densify(paths["place"], 0.01)
        from bayeskino.evaluation.metrics import resample_path

        rate = ctx.demo_rate_hz
        timed = resample_path(dense, max(16, b - a))
        present, peak, ratio = _shake_metrics(ctx, timed, rate)
        out.update(shake_present=present, shake_peak_hz=peak, shake_amplitude_ratio=ratio)
    ee = fk(ctx.spec, np.concatenate([paths[s] for s in ctx.slices]))[:, ctx.spec.ee_index, :3, 3]
    out["dtw_to_demo"] = dtw_to_nearest(ee, ctx.demo_ee)[0]
    # RRTConnect reaches the goals but keeps no dynamics: without the shake the task fails
    out["failure"] = "" if out.get("shake_present", True) else "place:no_shake"
    return out


def run_trial(ctx: EvalContext, task: tuple[int, np.ndarray, int]) -> list[TrialResult]:
    """Run every method of ``ctx.methods`` on one trial of the candidate-obstacle protocol.

    Args:
        ctx: the shared evaluation context.
        task: ``(trial index, obstacle indices (2,), seed)``.

    Returns:
        One :class:`TrialResult` per method, in ``ctx.methods`` order.
    """
    trial, indices, seed = task
    scene = trial_scene(ctx.base_scene, ctx.candidates, indices, name=f"trial{trial}")
    return _run_methods(ctx, scene, trial=trial, seed=seed, obstacles=np.asarray(indices), scene_index=-1)


def run_scene_trial(ctx: EvalContext, task: tuple[int, int, int]) -> list[TrialResult]:
    """Run every method of ``ctx.methods`` in one of the given scenes ``ctx.scenes``.

    Args:
        ctx: the shared evaluation context (with ``scenes``).
        task: ``(trial index, scene index, seed)``.

    Returns:
        One :class:`TrialResult` per method, in ``ctx.methods`` order (``scene`` set, no
        candidate obstacles).
    """
    trial, index, seed = task
    return _run_methods(
        ctx, ctx.scenes[index], trial=trial, seed=seed, obstacles=np.zeros(0, np.int64), scene_index=int(index)
    )


def _run_methods(
    ctx: EvalContext, scene: Scene, *, trial: int, seed: int, obstacles: np.ndarray, scene_index: int
) -> list[TrialResult]:
    results = []
    for method in ctx.methods:
        try:
            if method.kind == "tree":
                out = _run_tree(ctx, method, scene, seed)
            elif method.kind == "replay":
                out = _run_replay(ctx, scene)
            elif method.kind == "rrtconnect":
                out = _run_rrtconnect(ctx, method, scene, seed)
            else:
                raise BayeskinoError(f"unknown method kind {method.kind!r}")
        except BayeskinoError as exc:  # an ill-posed trial counts as a failure with its reason
            out = {"failure": f"{ctx.slices[0]}:error:{type(exc).__name__}", "time_s": float("nan")}
            out["slice_times"] = np.full(len(ctx.slices), np.nan)
        results.append(
            TrialResult(
                trial=int(trial),
                method=method.name,
                seed=int(seed),
                obstacles=obstacles,
                success=out.get("failure", "") == "",
                failure=out.get("failure", ""),
                time_s=float(out.get("time_s", np.nan)),
                slice_times=np.asarray(out.get("slice_times", np.full(len(ctx.slices), np.nan)), float),
                iterations=int(out.get("iterations", 0)),
                tree_size=int(out.get("tree_size", 0)),
                state_checks=int(out.get("state_checks", 0)),
                shake_present=bool(out.get("shake_present", False)),
                shake_peak_hz=float(out.get("shake_peak_hz", np.nan)),
                shake_amplitude_ratio=float(out.get("shake_amplitude_ratio", np.nan)),
                dtw_to_demo=float(out.get("dtw_to_demo", np.nan)),
                duration_s=float(out.get("duration_s", np.nan)),
                scene=scene_index,
            )
        )
    return results
