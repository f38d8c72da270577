"""Timing: HSMM durations → a timed joint trajectory at a control rate, with kinodynamic limits.

:func:`time_plan` gives every primitive of a plan a duration from the posterior predictive of
its state's duration distribution (by default given the reference segmentation, whose segments
the primitives were learnt from; see :func:`duration_mean`), lays the plan's waypoints (each
primitive on its phase grid) on that time line and interpolates them with a clamped cubic
spline (scipy ``CubicSpline``): positions, velocities and accelerations are continuous
everywhere (C2), across primitive and slice joins included, and the arm starts and ends at
rest. Near interior joins the waypoints within a short blend window (``blend_s``) are left out
of the fit, so a velocity mismatch between two primitives is smoothed over the window instead
of a single grid step.

The Gen3's joint velocity and acceleration limits (``RobotSpec.qd_max``/``qdd_max``) are then
checked at every sample. A segment that exceeds them is slowed by the factor
``max(|qd| / qd_max, sqrt(|qdd| / qdd_max))`` (velocities scale with 1/s, accelerations with
1/s²), repeated until every sample is within the limits; the factors are reported per segment
(``segment_scale``) and overall (``time_scale`` = final / posterior duration). Only offending
segments are slowed, so the shake keeps its frequency unless it itself exceeds a limit.

Duration parameterisations (in samples, times ``posterior.dt`` seconds):

* ``poisson`` (rate,): d = 1 + Poisson(rate), mean 1 + rate;
* ``negbin`` (r, p): d = 1 + NB(r, p) with numpy's convention (failures before the r-th
  success, success probability p), mean 1 + r (1 − p) / p;
* ``geometric`` (p_stay,): P(d) = (1 − p) p^(d−1), mean 1 / (1 − p).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.interpolate import CubicSpline

from bayeskino.containers import HSMMPosterior, JointTrajectory, Plan, RobotSpec, TaskPlan
from bayeskino.errors import ConfigError, TimingError

__all__ = ["duration_mean", "duration_sample", "limit_ratio", "time_plan", "time_segments"]


def _reference_rate(posterior: HSMMPosterior, state: int, given: str) -> tuple[float, float] | None:
    """Gamma (shape, rate) posterior of the Poisson rate given the reference segments of ``state``.

    ``given`` is checked here for both callers; ``"draws"`` returns None.

    The prior is the model's (``config.duration_shape``, ``config.duration_rate``); the data
    are the durations d of the state's complete reference segments
    (:meth:`HSMMPosterior.complete_segments`: a right-censored segment that ends its sequence is
    left out), as d - 1 counts. None when the family is not Poisson or the state has no complete
    segment.
    """
    if given not in ("reference", "draws"):
        raise ConfigError(f"given must be 'reference' or 'draws', got {given!r}.")
    if given == "draws" or posterior.duration_family != "poisson":
        return None
    d = np.array([g.stop - g.start for g in posterior.complete_segments() if g.state == state])
    if d.size == 0:
        return None
    cfg = posterior.config
    return cfg.duration_shape + float(np.sum(d - 1)), cfg.duration_rate + d.size


def _draws_with_frames(posterior: HSMMPosterior, state: int) -> np.ndarray:
    """(C*D,) mask of the draws in which ``state`` labels frames; all draws where it labels none.

    A draw in which a state is empty holds durations drawn from the prior: they say nothing about
    the state's segments and are skipped. A state empty in every draw has the prior as its
    posterior, so all draws (prior draws) are used.
    """
    occupied = posterior.occupied().reshape(-1, posterior.num_states)[:, state]
    return occupied if occupied.any() else np.ones_like(occupied)


def duration_mean(posterior: HSMMPosterior, state: int, *, given: str = "reference") -> float:
    """Posterior predictive mean duration of ``state``, s.

    Args:
        posterior: the slice's HSMM posterior; ``duration_params`` (C, D, K, P).
        state: HSMM state label.
        given: ``"reference"`` (default): for Poisson durations, the conjugate posterior given the
            state's segments in the reference segmentation, the segments its primitive was learnt
            from: ``1 + (a + sum(d - 1)) / (b + n)`` samples under the Gamma(a, b) prior (other
            families, or a state without a complete reference segment: as ``"draws"``).
            ``"draws"``: E_draws[E[d | θ]] over the sampler's draws in which the state labels
            frames (all draws, the prior, for a state that labels none). They differ when the
            draws segment a state otherwise than the reference: on demos seed 2 the draws' state 9
            is often one 4.3 s shake and the reference splits it in two 2.2 s halves, so
            ``"draws"`` gave 2.99 s, played the 2.2 s shake primitive 1.4x slow and moved its 2.7 Hz peak below 2 Hz.

    Returns:
        Mean duration in seconds.
    """
    if not 0 <= state < posterior.num_states:
        raise TimingError(f"state {state} is not a state of the {posterior.num_states}-state posterior.")
    ref = _reference_rate(posterior, state, given)
    if ref is not None:
        return (1.0 + ref[0] / ref[1]) * posterior.dt
    m = float(np.mean(posterior.duration_mean()[..., state].reshape(-1)[_draws_with_frames(posterior, state)]))
    if not np.isfinite(m) or m <= 0:
        raise TimingError(f"state {state}: the duration posterior has no finite positive mean ({m}).")
    return m * posterior.dt


def duration_sample(
    posterior: HSMMPosterior, state: int, *, rng: np.random.Generator, given: str = "reference"
) -> float:
    """One draw from the posterior predictive duration of ``state`` (θ from the posterior, then d | θ), s.

    ``given`` as in :func:`duration_mean`: θ from the reference-conditional Gamma posterior
    (Poisson), else from a random sampler draw.
    """
    ref = _reference_rate(posterior, state, given)
    if ref is not None:
        th = np.array([rng.gamma(ref[0], 1.0 / ref[1])])  # a Poisson rate
    else:
        # draws in which the state is empty hold prior-drawn durations: skip them
        params = posterior.flat("duration_params")[:, state][_draws_with_frames(posterior, state)]
        th = params[int(rng.integers(params.shape[0]))]
    return float(posterior.sample_duration(th, rng)) * posterior.dt


def limit_ratio(qd: np.ndarray, qdd: np.ndarray, qd_max: np.ndarray, qdd_max: np.ndarray) -> float:
    """Slow-down factor needed for (T, J) velocities/accelerations to meet the (J,) limits (≥ 0).

    A value ≤ 1 means the limits hold; stretching time by the value makes them hold (velocity
    scales with 1/s, acceleration with 1/s²).
    """
    if qd.size == 0:
        return 0.0
    rv = float(np.max(np.abs(qd) / qd_max))
    ra = float(np.max(np.abs(qdd) / qdd_max))
    return max(rv, np.sqrt(ra))


def _spline(segments: Sequence[np.ndarray], durations: np.ndarray, blend_s: float) -> tuple[CubicSpline, np.ndarray]:
    knots_t, knots_q = [0.0], [segments[0][0]]
    seg_t = np.concatenate([[0.0], np.cumsum(durations)])
    for m, seg in enumerate(segments):
        p = seg.shape[0]
        tau = seg_t[m] + durations[m] * np.linspace(0.0, 1.0, p)
        keep = np.ones(p, bool)
        keep[0] = False  # the join row belongs to the previous segment
        w_in = min(blend_s, 0.25 * durations[m])
        if m > 0:
            keep &= ~((tau > seg_t[m]) & (tau < seg_t[m] + w_in))
        if m < len(segments) - 1:
            keep &= ~((tau < seg_t[m + 1]) & (tau > seg_t[m + 1] - w_in))
        keep[-1] = True
        knots_t.extend(tau[keep])
        knots_q.extend(seg[keep])
    t = np.asarray(knots_t)
    q = np.asarray(knots_q)
    return CubicSpline(t, q, axis=0, bc_type="clamped"), seg_t


def time_segments(
    segments: Sequence[np.ndarray],
    durations: np.ndarray,
    spec: RobotSpec,
    *,
    states: np.ndarray | None = None,
    rate_hz: float = 100.0,
    blend_s: float = 0.1,
    max_rounds: int = 30,
) -> JointTrajectory:
    """Time a chain of joint-space segments (each on a uniform phase grid) and enforce the limits.

    Args:
        segments: M arrays (P_m, J), rad; segment m+1 starts where segment m ends (join rows
            equal).
        durations: (M,) posterior durations, s.
        spec: robot with ``qd_max``/``qdd_max`` (J,).
        states: (M,) primitive type of each segment (reported only).
        rate_hz: control rate, Hz.
        blend_s: half-width of the blend window at interior joins, s.
        max_rounds: slow-down rounds before a global stretch.

    Returns:
        The :class:`JointTrajectory`; ``limits_ok`` is True when every sample meets the limits.

    Raises:
        TimingError: empty input, joint-count mismatch, non-positive durations, broken joins.
    """
    if len(segments) == 0:
        raise TimingError("nothing to time: the plan has no primitives (was planning successful?).")
    durations = np.asarray(durations, float)
    if durations.shape != (len(segments),) or not np.all(np.isfinite(durations)) or np.any(durations <= 0):
        raise TimingError(f"need one positive duration per segment, got {durations}.")
    if not rate_hz > 0:
        raise ConfigError(f"rate_hz must be > 0, got {rate_hz}.")
    j = spec.num_joints
    for m, s in enumerate(segments):
        if s.ndim != 2 or s.shape[1] != j or s.shape[0] < 2:
            raise TimingError(f"segment {m} has shape {s.shape}; expected (P >= 2, {j}) for robot {spec.name!r}.")
        if m > 0 and not np.allclose(s[0], segments[m - 1][-1], atol=1e-9):
            raise TimingError(f"segment {m} does not start where segment {m - 1} ends; the path is not continuous.")
    base = durations.copy()
    scale = np.ones(len(segments))
    vmax, amax = spec.qd_max, spec.qdd_max
    ok = False
    for _ in range(max_rounds):
        dur = base * scale
        n = int(np.ceil(dur.sum() * rate_hz - 1e-9))
        dur = dur * (n / (rate_hz * dur.sum()))  # end exactly on a sample (stretches by < 1 / rate)
        spline, seg_t = _spline(segments, dur, blend_s)
        t = np.arange(n + 1) / rate_hz
        t[-1] = seg_t[-1]
        qd, qdd = spline(t, 1), spline(t, 2)
        seg_of = np.clip(np.searchsorted(seg_t, t, side="right") - 1, 0, len(segments) - 1)
        ratios = np.array([limit_ratio(qd[seg_of == m], qdd[seg_of == m], vmax, amax) for m in range(len(segments))])
        if np.all(ratios <= 1.0):
            ok = True
            break
        scale = np.where(ratios > 1.0, scale * ratios * 1.02, scale)
    if not ok:  # joins couple neighbouring segments; a global stretch always converges
        for _ in range(max_rounds):
            r = limit_ratio(qd, qdd, vmax, amax)
            if r <= 1.0:
                ok = True
                break
            scale = scale * r * 1.02
            dur = base * scale
            n = int(np.ceil(dur.sum() * rate_hz - 1e-9))
            dur = dur * (n / (rate_hz * dur.sum()))
            spline, seg_t = _spline(segments, dur, blend_s)
            t = np.arange(n + 1) / rate_hz
            t[-1] = seg_t[-1]
            qd, qdd = spline(t, 1), spline(t, 2)
    q = spline(t)
    final = np.diff(seg_t)
    return JointTrajectory(
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        joint_names=spec.joint_names,
        limits_ok=bool(limit_ratio(qd, qdd, vmax, amax) <= 1.0),
        time_scale=float(final.sum() / base.sum()),
        segment_times=seg_t,
        segment_states=np.zeros(len(segments), int) if states is None else np.asarray(states, int),
        segment_scale=final / base,
        rate_hz=rate_hz,
        qd_max=vmax,
        qdd_max=amax,
    )


def time_plan(
    plan: Plan | TaskPlan,
    posterior: HSMMPosterior | Mapping[str, HSMMPosterior],
    spec: RobotSpec,
    *,
    rate_hz: float = 100.0,
    durations: str = "mean",
    seed: int | None = None,
    blend_s: float = 0.1,
    given: str = "reference",
) -> JointTrajectory:
    """Turn a plan (or a whole task plan) into a timed trajectory within the robot's limits.

    Each primitive's duration comes from the posterior predictive of its state's duration
    distribution (see the module docstring): its mean (``durations="mean"``, deterministic,
    the default) or one random draw per primitive (``durations="sample"``, needs ``seed``).

    Args:
        plan: a :class:`Plan` (one slice) or a :class:`TaskPlan` (slices chained in order).
        posterior: the slice's posterior, or ``{slice_name: posterior}`` for a task plan.
        spec: robot spec with the joint limits and names.
        rate_hz: control rate, Hz (default 100).
        durations: ``"mean"`` or ``"sample"``.
        seed: seed for ``durations="sample"``; ignored for ``"mean"``.
        blend_s: half-width of the join blend window, s.
        given: which duration posterior, ``"reference"`` (given the reference segmentation the
            primitives were learnt from) or ``"draws"``; see :func:`duration_mean`.

    Returns:
        :class:`JointTrajectory` sampled at ``rate_hz`` with t, q, qd, qdd, the per-segment
        slow-down factors and ``limits_ok``.

    Raises:
        TimingError: an empty or failed plan, a state unknown to the posterior, a missing
            posterior for a slice.
        ConfigError: bad ``durations`` / ``seed``.
    """
    if durations not in ("mean", "sample"):
        raise ConfigError(f"durations must be 'mean' or 'sample', got {durations!r}.")
    if durations == "sample" and seed is None:
        raise ConfigError("durations='sample' draws at random; pass an explicit seed.")
    rng = np.random.default_rng(seed) if durations == "sample" else None
    plans = plan.plans if isinstance(plan, TaskPlan) else (plan,)
    segs: list[np.ndarray] = []
    durs: list[float] = []
    states: list[int] = []
    for p in plans:
        if p.nodes.size == 0:
            raise TimingError(f"plan of slice {p.slice_name!r} has no primitives (status {p.status.value}).")
        if isinstance(posterior, HSMMPosterior):
            post = posterior
        else:
            if p.slice_name not in posterior:
                raise TimingError(f"no posterior for slice {p.slice_name!r}; got {sorted(posterior)}.")
            post = posterior[p.slice_name]
        b = p.segment_bounds
        for m, s in enumerate(p.states):
            segs.append(p.q[b[m] : b[m + 1] + 1])
            states.append(int(s))
            if rng is None:
                durs.append(duration_mean(post, int(s), given=given))
            else:
                durs.append(duration_sample(post, int(s), rng=rng, given=given))
    return time_segments(segs, np.asarray(durs), spec, states=np.asarray(states), rate_hz=rate_hz, blend_s=blend_s)
