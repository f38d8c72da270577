"""Cutting recordings into the bartender task slices at their goal points (numpy only).

The paper (section III.B) segments each demonstration "based on the significant goal points of
the demonstration, i.e., the bottle position and the tray position" into three slices:
picking, placing and resetting. Synthetic demonstrations carry their slices; recordings
(:func:`~bayeskino.demos.load_demos`, :func:`~bayeskino.demos.retarget.demos_from_bvh`) do
not. :func:`slice_by_goals` finds them from the tool path (forward kinematics of ``q``):

1. **Tool path and speed.** ``p = FK(q)`` (tool frame, robot base frame) and the tool speed
   ``|J_v(q) qd|``, smoothed by a centred moving average of ``smoothing`` seconds. The speed
   comes from the recorded joint velocities through the Jacobian rather than from
   differentiated positions: at 50 Hz with 1.5 mrad angle noise, differentiated positions give
   ~0.04 m/s of noise at a standstill, ``J qd`` ~0.01 m/s.
2. **Approaches and stops.** An approach to a goal point is a run of samples within
   ``capture_radius`` of it (leaving the sphere for under 0.5 s and coming back does not end
   it: noise at the surface). A *stop* is a run of at least ``min_stop`` seconds with the
   smoothed speed below ``stop_speed`` (blips shorter than half a stop are bridged; an
   oscillation such as the shake, whose speed only touches zero at its turning points, is not).
3. **The bottle cut.** The first approach to the bottle with at least ``min_stop`` of a stop
   inside the sphere (a pause that only grazes it, e.g. above the bottle, is skipped); of its
   stops, the one nearest the bottle and any others within 2 cm of that, the pick slice ends
   where the tool leaves the last. So the hold while the gripper closes belongs to picking, as
   in the synthetic demonstrations (their pick slice ends where the lift begins); the cut lags
   that boundary by the time the departing tool takes to exceed ``stop_speed`` (0.08-0.25 s on
   the synthetic demonstrations, ``benchmarks/bench_slicing.py``). When no approach contains
   a stop, the first approach's nearest sample is the last of the slice.
4. **The tray cut.** The same, among the samples after the bottle cut; the place slice ends
   where the tool leaves the tray. Reset is the rest of the demonstration.

The new ``DemoSet.goals`` hold the tool positions actually reached: ``"bottle"`` and
``"tray"`` at the last sample of the pick and place slices, ``"rest"`` at the last sample.

:func:`guess_goals` proposes the two goal points when none are known: the two longest stops of
each demonstration that touch neither its start nor its end (the rest postures), in time
order, pooled over the demonstrations by their median.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from bayeskino.containers.demos import SLICE_NAMES, Demonstration, DemoSet
from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import (
    ConfigError,
    GoalMissedError,
    MissingGoalError,
    SliceOrderError,
    SliceTooShortError,
    SlicingError,
)
from bayeskino.kinematics import ee_pose, gen3_spec, jacobian

__all__ = ["CUT_GOALS", "GoalCut", "find_goal_cuts", "guess_goals", "slice_by_goals", "tool_path"]

#: Goal points that :func:`slice_by_goals` needs, in the order the task reaches them.
CUT_GOALS: tuple[str, str] = ("bottle", "tray")
#: Stops whose nearest approach is within this of the nearest stop's are at the goal too, m.
_SAME_PLACE = 0.02
#: Leaving the capture sphere for less than this and coming back is one approach, s.
_REENTRY = 0.5


@dataclass(frozen=True, slots=True)
class GoalCut:
    """Where one demonstration is cut, and how well it reached its goal points.

    Attributes:
        demo_id: the demonstration.
        pick_stop: end (exclusive) of the pick slice, a sample index.
        place_stop: end (exclusive) of the place slice; reset is ``[place_stop, T)``.
        bottle_distance: distance of the tool from the bottle point at the last pick sample, m.
        tray_distance: distance of the tool from the tray point at the last place sample, m.
        bottle_stopped: the tool stopped at the bottle (False: cut at the nearest pass).
        tray_stopped: the tool stopped at the tray.
    """

    demo_id: str
    pick_stop: int
    place_stop: int
    bottle_distance: float
    tray_distance: float
    bottle_stopped: bool
    tray_stopped: bool


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ``(start, stop)`` of every run of True in a (T,) bool mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def _stops(speed: np.ndarray, stop_speed: float, n_stop: int) -> list[tuple[int, int]]:
    """Runs of at least ``n_stop`` samples below ``stop_speed``, bridging blips.

    A blip is a run above ``stop_speed`` shorter than half a stop whose neighbours are slow runs
    of at least half a stop each, or the ends of the recording (retargeting and numerical
    differences often spike on the first and last frames). An oscillation, whose speed only
    touches zero at its turning points, is not bridged.
    """
    slow = speed <= stop_speed
    half = max(1, n_stop // 2)
    runs = _runs(slow)
    ends = {b: b - a for a, b in runs}
    starts = {a: b - a for a, b in runs}
    for a, b in _runs(~slow):
        left = a == 0 or ends.get(a, 0) >= half
        right = b == slow.size or starts.get(b, 0) >= half
        if b - a < half and left and right:
            slow[a:b] = True
    return [(a, b) for a, b in _runs(slow) if b - a >= n_stop]


def _moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average of a (T,) signal over ``width`` samples (shorter windows at the ends).

    ``scipy.ndimage.uniform_filter1d`` with zeros outside, divided by the same filter of ones: each
    output is the mean of the samples its window covers.
    """
    from scipy.ndimage import uniform_filter1d

    width = min(width, x.size - 1 + x.size % 2)  # odd and no longer than x
    if width <= 1:
        return x
    x = np.asarray(x, float)
    return uniform_filter1d(x, width, mode="constant") / uniform_filter1d(np.ones_like(x), width, mode="constant")


def tool_path(spec: RobotSpec, demo: Demonstration, *, smoothing: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions and smoothed tool speed of one demonstration.

    Args:
        spec: the robot the joint angles belong to.
        demo: the demonstration, ``q`` and ``qd`` (T, J).
        smoothing: width of the centred moving average over the speed, s (0: none).

    Returns:
        ``(p, speed)``: (T, 3) tool-frame positions in the robot base frame, m, and (T,) tool
        speed ``|J_v(q) qd|`` (the tool velocity averaged before taking its norm), m/s.
    """
    p = ee_pose(spec, demo.q)[:, :3, 3]
    v = np.einsum("tij,tj->ti", jacobian(spec, demo.q)[:, :3], demo.qd)
    width = 2 * round(0.5 * smoothing / demo.dt) + 1
    # Average the velocity vectors, not the speeds: the mean of noisy speeds stays biased up by
    # the noise, the mean of zero-mean velocity noise shrinks by sqrt(width).
    v = np.stack([_moving_average(v[:, k], width) for k in range(3)], axis=1)
    return p, np.linalg.norm(v, axis=1)


@dataclass(frozen=True, slots=True)
class _Reach:
    stop: int  # exclusive end of the slice that reaches the goal
    stopped: bool
    start: int  # first sample of the approach


def _reach(
    dist: np.ndarray, stops: list[tuple[int, int]], lo: int, *, radius: float, n_stop: int, n_reentry: int
) -> _Reach | None:
    """The first approach (from sample ``lo`` on) within ``radius`` with a stop, else the first approach.

    A stop counts when at least ``n_stop`` of its samples lie within the radius, so a stop that
    only touches the capture sphere (a pause above the goal) does not. Leaving the sphere for
    fewer than ``n_reentry`` samples does not end an approach (noise at its surface).
    """
    approaches: list[tuple[int, int]] = []
    for a, b in _runs(dist[lo:] <= radius):
        if approaches and a + lo - approaches[-1][1] < n_reentry:
            approaches[-1] = (approaches[-1][0], b + lo)  # left the sphere only briefly: the same approach
        else:
            approaches.append((a + lo, b + lo))
    for a, b in approaches:
        clipped = [(max(c, a), min(e, b)) for c, e in stops]
        inside = [(c, e) for c, e in clipped if e - c >= n_stop]
        if inside:
            near = [float(np.min(dist[c:e])) for c, e in inside]
            # The last stop at the goal (within _SAME_PLACE of the nearest one): the tool leaves from there.
            e = max(e for (_, e), m in zip(inside, near, strict=True) if m <= min(near) + _SAME_PLACE)
            return _Reach(stop=e, stopped=True, start=a)
    if approaches:
        a, b = approaches[0]
        return _Reach(stop=a + int(np.argmin(dist[a:b])) + 1, stopped=False, start=a)
    return None


def _goal_points(goals: Mapping[str, object], n: int) -> dict[str, np.ndarray]:
    missing = [g for g in CUT_GOALS if g not in goals]
    if missing:
        raise MissingGoalError(
            f"slicing needs the goal point(s) {missing}; got {sorted(goals)}. Give the tool position at the "
            "bottle grasp and on the tray in the robot base frame, m (the nominal ones: "
            "bayeskino.demos.bartender_task().goals; or guess them with bayeskino.demos.slicing.guess_goals)."
        )
    out = {}
    for g in CUT_GOALS:
        try:
            v = np.asarray(goals[g], dtype=float)
        except (TypeError, ValueError):
            v = np.full(1, np.nan)
        if v.shape == (3,):
            v = np.broadcast_to(v, (n, 3))
        if v.shape != (n, 3) or not np.all(np.isfinite(v)):
            raise ConfigError(f"goal {g!r} must be 3 finite numbers (or one row of 3 per demonstration, ({n}, 3)).")
        out[g] = v
    return out


def find_goal_cuts(
    demos: DemoSet,
    goals: Mapping[str, object],
    *,
    spec: RobotSpec | None = None,
    capture_radius: float = 0.08,
    stop_speed: float = 0.03,
    min_stop: float = 0.2,
    smoothing: float = 0.1,
    min_slice: float = 0.5,
) -> tuple[GoalCut, ...]:
    """Where each demonstration reaches the bottle and the tray (see the module docstring).

    Args:
        demos: the demonstrations; their ``joint_names`` must be ``spec``'s.
        goals: ``"bottle"`` and ``"tray"`` -> (3,) tool position in the robot base frame, m, or
            (N, 3), one per demonstration; other keys are ignored.
        spec: the robot (default :func:`bayeskino.kinematics.gen3_spec`).
        capture_radius: a goal counts as approached within this distance, m.
        stop_speed: the tool counts as stopped below this smoothed speed, m/s.
        min_stop: shortest stop, s.
        smoothing: width of the moving average over the tool speed, s.
        min_slice: shortest allowed slice, s.

    Returns:
        One :class:`GoalCut` per demonstration.

    Raises:
        MissingGoalError: ``goals`` lacks ``"bottle"`` or ``"tray"``.
        ConfigError: a goal is not 3 finite numbers, a setting is out of range, or the
            demonstrations' joints are not the robot's.
        GoalMissedError: a demonstration never comes within ``capture_radius`` of a goal.
        SliceOrderError: a demonstration reaches the tray before the bottle.
        SliceTooShortError: a slice would be shorter than ``min_slice``.
    """
    spec = gen3_spec() if spec is None else spec
    if tuple(demos.joint_names) != tuple(spec.joint_names):
        raise ConfigError(
            f"the demonstrations' joints {demos.joint_names} are not robot {spec.name!r}'s {spec.joint_names}; "
            "pass the robot the recordings were made for as spec."
        )
    for name, value in (("capture_radius", capture_radius), ("stop_speed", stop_speed)):
        if not value > 0:
            raise ConfigError(f"{name} must be > 0, got {value}.")
    for name, value in (("min_stop", min_stop), ("smoothing", smoothing), ("min_slice", min_slice)):
        if not value >= 0:
            raise ConfigError(f"{name} must be >= 0 s, got {value}.")
    points = _goal_points(goals, len(demos))
    cuts = []
    for n, d in enumerate(demos.demos):
        p, speed = tool_path(spec, d, smoothing=smoothing)
        n_stop = max(1, int(np.ceil(min_stop / d.dt - 1e-9)))
        n_reentry = int(np.ceil(_REENTRY / d.dt))
        stops = _stops(speed, stop_speed, n_stop)
        dist = {g: np.linalg.norm(p - points[g][n], axis=1) for g in CUT_GOALS}
        bottle = _reach(dist["bottle"], stops, 0, radius=capture_radius, n_stop=n_stop, n_reentry=n_reentry)
        if bottle is None:
            k = int(np.argmin(dist["bottle"]))
            raise GoalMissedError(
                f"demo {d.demo_id!r} never comes within {capture_radius:.3f} m of the bottle point "
                f"{np.round(points['bottle'][n], 3).tolist()} (closest {dist['bottle'][k]:.3f} m at "
                f"t = {d.t[k]:.2f} s); "
                "check the bottle point (robot base frame, m) or raise capture_radius.",
                demo_id=d.demo_id,
                goal="bottle",
                distance=float(dist["bottle"][k]),
            )
        tray = _reach(dist["tray"], stops, bottle.stop, radius=capture_radius, n_stop=n_stop, n_reentry=n_reentry)
        if tray is None:
            before = _runs(dist["tray"][: bottle.start] <= capture_radius)
            if before:
                raise SliceOrderError(
                    f"demo {d.demo_id!r} reaches the tray (t = {d.t[before[0][0]]:.2f} s) before the bottle "
                    f"(t = {d.t[bottle.start]:.2f} s) and never after it; are the bottle and tray points swapped, "
                    "or is it a recording of another task?"
                )
            after = dist["tray"][bottle.stop :]
            k = bottle.stop + int(np.argmin(after)) if after.size else int(np.argmin(dist["tray"]))
            raise GoalMissedError(
                f"demo {d.demo_id!r} never comes within {capture_radius:.3f} m of the tray point "
                f"{np.round(points['tray'][n], 3).tolist()} after the bottle (closest {dist['tray'][k]:.3f} m at "
                f"t = {d.t[k]:.2f} s); check the tray point (robot base frame, m) or raise capture_radius.",
                demo_id=d.demo_id,
                goal="tray",
                distance=float(dist["tray"][k]),
            )
        n_min = max(1, int(np.ceil(min_slice / d.dt - 1e-9)))
        bounds = (0, bottle.stop, tray.stop, d.num_samples)
        for name, a, b in zip(SLICE_NAMES, bounds[:-1], bounds[1:], strict=True):
            if b - a < n_min:
                raise SliceTooShortError(
                    f"demo {d.demo_id!r}: the {name} slice would have {b - a} samples ({(b - a) * d.dt:.2f} s), "
                    f"fewer than min_slice = {min_slice} s ({n_min} samples); does the recording start or end at "
                    "a goal point? Trim or re-record it, or lower min_slice."
                )
        cuts.append(
            GoalCut(
                demo_id=d.demo_id,
                pick_stop=bottle.stop,
                place_stop=tray.stop,
                bottle_distance=float(dist["bottle"][bottle.stop - 1]),
                tray_distance=float(dist["tray"][tray.stop - 1]),
                bottle_stopped=bottle.stopped,
                tray_stopped=tray.stopped,
            )
        )
    return tuple(cuts)


def slice_by_goals(
    demos: DemoSet,
    goals: Mapping[str, object],
    *,
    spec: RobotSpec | None = None,
    capture_radius: float = 0.08,
    stop_speed: float = 0.03,
    min_stop: float = 0.2,
    smoothing: float = 0.1,
    min_slice: float = 0.5,
) -> DemoSet:
    """Cut every demonstration into the pick, place and reset slices at the bottle and tray.

    See the module docstring for how the cuts are found, and :func:`find_goal_cuts` for the
    arguments (the same) and the errors.

    Args:
        demos: the demonstrations (existing slices and goals are replaced).
        goals: ``"bottle"`` and ``"tray"`` -> (3,) or (N, 3) tool position, robot base frame, m.
        spec: the robot (default :func:`bayeskino.kinematics.gen3_spec`).
        capture_radius: a goal counts as approached within this distance, m.
        stop_speed: the tool counts as stopped below this smoothed speed, m/s.
        min_stop: shortest stop, s.
        smoothing: width of the moving average over the tool speed, s.
        min_slice: shortest allowed slice, s.

    Returns:
        A copy of ``demos`` with ``slices`` ``pick`` ``[0, pick_stop)``, ``place``
        ``[pick_stop, place_stop)``, ``reset`` ``[place_stop, T)`` and ``goals`` ``"bottle"``,
        ``"tray"``, ``"rest"`` (N, 3): the tool positions at the last sample of each slice, m.
        Everything else (demonstrations, phase labels, ground truth, task) is kept.
    """
    spec = gen3_spec() if spec is None else spec
    cuts = find_goal_cuts(
        demos,
        goals,
        spec=spec,
        capture_radius=capture_radius,
        stop_speed=stop_speed,
        min_stop=min_stop,
        smoothing=smoothing,
        min_slice=min_slice,
    )
    slices = {
        "pick": tuple((0, c.pick_stop) for c in cuts),
        "place": tuple((c.pick_stop, c.place_stop) for c in cuts),
        "reset": tuple((c.place_stop, d.num_samples) for c, d in zip(cuts, demos.demos, strict=True)),
    }
    reached: dict[str, list[np.ndarray]] = {"bottle": [], "tray": [], "rest": []}
    for c, d in zip(cuts, demos.demos, strict=True):
        p = ee_pose(spec, d.q[[c.pick_stop - 1, c.place_stop - 1, -1]])[:, :3, 3]
        for name, row in zip(reached, p, strict=True):
            reached[name].append(row)
    return dataclasses.replace(demos, slices=slices, goals={k: np.stack(v) for k, v in reached.items()})


def guess_goals(
    demos: DemoSet,
    *,
    spec: RobotSpec | None = None,
    stop_speed: float = 0.03,
    min_stop: float = 0.3,
    smoothing: float = 0.1,
    max_spread: float = 0.08,
) -> dict[str, np.ndarray]:
    """Guess the bottle and tray points from where the demonstrations stop.

    In every demonstration, the stops (smoothed tool speed below ``stop_speed`` for at least
    ``min_stop``) that touch neither the first nor the last sample are found; the two longest,
    in time order, are the bottle and the tray, each at the stop's mean tool position. The
    guesses are pooled by their median over the demonstrations.

    Args:
        demos: the demonstrations (each with its rest postures at the start and end).
        spec: the robot (default :func:`bayeskino.kinematics.gen3_spec`).
        stop_speed: the tool counts as stopped below this smoothed speed, m/s.
        min_stop: shortest stop, s.
        smoothing: width of the moving average over the tool speed, s.
        max_spread: largest allowed distance of one demonstration's guess from the median, m.

    Returns:
        ``{"bottle": (3,), "tray": (3,)}`` tool positions in the robot base frame, m.

    Raises:
        SlicingError: a demonstration has fewer than two stops between its rest postures, or
            the demonstrations' guesses disagree by more than ``max_spread`` (give the points).
    """
    spec = gen3_spec() if spec is None else spec
    if tuple(demos.joint_names) != tuple(spec.joint_names):
        raise ConfigError(f"the demonstrations' joints {demos.joint_names} are not robot {spec.name!r}'s.")
    if not (stop_speed > 0 and min_stop >= 0 and smoothing >= 0 and max_spread > 0):
        raise ConfigError("stop_speed and max_spread must be > 0, min_stop and smoothing >= 0.")
    per_demo = []
    for d in demos.demos:
        p, speed = tool_path(spec, d, smoothing=smoothing)
        stops = _stops(speed, stop_speed, max(1, int(np.ceil(min_stop / d.dt - 1e-9))))
        inner = [(a, b) for a, b in stops if a > 0 and b < d.num_samples]
        if len(inner) < 2:
            raise SlicingError(
                f"demo {d.demo_id!r} has {len(inner)} stop(s) of >= {min_stop} s between its start and end, "
                "need two (the bottle and the tray); give the goal points instead, or change stop_speed / min_stop."
            )
        two = sorted(sorted(inner, key=lambda r: r[1] - r[0])[-2:])
        per_demo.append([p[a:b].mean(axis=0) for a, b in two])
    pts = np.array(per_demo)  # (N, 2, 3)
    med = np.median(pts, axis=0)
    spread = np.linalg.norm(pts - med, axis=2)  # (N, 2)
    if np.any(spread > max_spread):
        n, k = np.unravel_index(int(np.argmax(spread)), spread.shape)
        raise SlicingError(
            f"the guessed {CUT_GOALS[k]} point of demo {demos.demos[n].demo_id!r} lies {spread[n, k]:.3f} m from "
            f"the others' median (> max_spread = {max_spread} m); the demonstrations do not stop at the same "
            "places, so give the goal points instead."
        )
    return {"bottle": med[0], "tray": med[1]}
