"""Timing: HSMM durations → a timed joint trajectory at a control rate, with kinodynamic limits.

:func:`time_plan` gives every primitive of a plan a duration from the HSMM posterior of its
state's duration distribution (the options below), lays the plan's waypoints (each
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

Which durations (``durations=``, :func:`plan_durations`):

* ``"draw"`` (the evaluation's default, ``EvaluationConfig.durations``): a plan carries the
  posterior draw whose transition matrix its tree used (``Plan.posterior_draw``), and each of
  its primitives gets a duration sampled from d | θ of that same draw, truncated to 1..D_max as
  the model is. The sampler's θ already conditions on the right-censored last segment of every
  sequence (imputed from p(d | d >= observed) every sweep) and on the truncation (an MH
  correction), so nothing more is done to them here. Fallback (:func:`duration_draw`): a plan
  without a draw, a state empty in the draw, or a draw that segments the state otherwise than
  the reference segments the primitive was learnt from (:func:`segments_agree`, one-to-one
  IoU > 1/sqrt 2) gets the reference-conditional predictive instead, so that a draw that
  merges two reference segments never plays a primitive twice as slow (the shake stays in band).
* ``"mean"`` (the default of :func:`time_plan`): the point estimate, the posterior predictive
  mean given the reference segmentation (:func:`duration_mean`).
* ``"sample"``: one draw of that reference-conditional predictive per primitive.

The reference-conditional posterior (:func:`reference_rate_posterior`, Poisson) treats a
right-censored reference segment as "d >= observed" and truncates at D_max, as the sampler does.

Duration parameterisations (in samples, times ``posterior.dt`` seconds; :func:`duration_pmf`):

* ``poisson`` (rate,): d = 1 + Poisson(rate), mean 1 + rate;
* ``negbin`` (r, p): d = 1 + NB with pmf ∝ p^k (1 − p)^r over k = d − 1, mean 1 + r p / (1 − p)
  (numpy's ``negative_binomial(r, 1 − p)``);
* ``geometric`` (p_stay,): P(d) = (1 − p) p^(d−1), mean 1 / (1 − p).

All three are truncated to 1..D_max (``config.max_duration``) and renormalised when sampled.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence

import numpy as np
import scipy.special
from scipy.interpolate import CubicSpline
from scipy.special import gammaln

from bayeskino.containers import HSMMPosterior, JointTrajectory, Plan, RobotSpec, TaskPlan
from bayeskino.errors import ConfigError, TimingError

__all__ = [
    "AGREEMENT_IOU",
    "duration_draw",
    "duration_mean",
    "duration_pmf",
    "duration_sample",
    "limit_ratio",
    "plan_durations",
    "reference_rate_posterior",
    "segments_agree",
    "time_plan",
    "time_segments",
]


#: A draw's segments of a state are the reference's when matched one-to-one with IoU above this:
#: 1/sqrt(2) is the geometric midpoint between one segment (IoU 1) and a merge of two equal
#: halves or a half (IoU 1/2), so a draw segment counts as "the same segment" only when it is
#: closer, on a log scale, to the reference segment than to a merge or a split of it.
AGREEMENT_IOU: float = 2.0**-0.5

#: Points of the log-spaced grid over the Poisson rate of the reference-conditional posterior.
_GRID_POINTS = 4000


def duration_pmf(family: str, params: np.ndarray, d_max: int) -> np.ndarray:
    """Duration pmf of one state truncated to 1..D_max and renormalised, as the HSMM uses it.

    The numpy twin of :func:`bayeskino.hsmm.durations.duration_tables`.

    Args:
        family: ``"poisson"`` (params ``(rate,)``, ``d - 1 ~ Poisson(rate)``), ``"negbin"``
            (``(r, p)``, ``d - 1 ~ NegBin`` with pmf ∝ p^k (1 - p)^r) or ``"geometric"``
            (``(s,)``, P(d) ∝ (1 - s) s^(d - 1)).
        params: (P,) one state's duration parameters of one draw, or (G, P) for G of them.
        d_max: D_max, samples.

    Returns:
        (D_max,) (or (G, D_max)) P(d) for d = 1..D_max, each row summing to 1.
    """
    th = np.atleast_2d(np.asarray(params, float))
    k = np.arange(d_max, dtype=float)[None, :]  # d - 1
    if family == "poisson":
        lam = np.maximum(th[:, :1], 1e-300)
        logp = k * np.log(lam) - lam - gammaln(k + 1.0)
    elif family == "negbin":
        r, p = th[:, :1], np.clip(th[:, 1:2], 1e-300, 1.0 - 1e-16)
        logp = gammaln(k + r) - gammaln(r) - gammaln(k + 1.0) + k * np.log(p) + r * np.log1p(-p)
    elif family == "geometric":
        sp = np.clip(th[:, :1], 1e-300, 1.0 - 1e-16)
        logp = k * np.log(sp) + np.log1p(-sp)
    else:
        raise ConfigError(f"unknown duration family {family!r}; expected poisson, negbin or geometric.")
    logp = logp - logp.max(axis=1, keepdims=True)
    pmf = np.exp(logp)
    pmf /= pmf.sum(axis=1, keepdims=True)
    return pmf[0] if np.ndim(params) == 1 else pmf


def _check_given(given: str) -> None:
    if given not in ("reference", "draws"):
        raise ConfigError(f"given must be 'reference' or 'draws', got {given!r}.")


def reference_rate_posterior(posterior: HSMMPosterior, state: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Posterior of the Poisson rate of ``state`` given its reference segments, on a grid.

    The same target as the sampler's duration update given a segmentation
    (:meth:`bayeskino.hsmm.durations.ExplicitDuration.gibbs_update`): the Gamma(
    ``config.duration_shape``, ``config.duration_rate``) prior, the durations d of the state's
    complete reference segments, each right-censored reference segment (the one that ends its
    sequence, with ``config.censored``) as an observation "d >= its observed length" (the
    sampler imputes it from p(d | d >= observed)), and the truncation of the pmf to 1..D_max
    (each segment's likelihood divided by the truncated mass, as the sampler's MH correction
    does). One-dimensional, so it is computed exactly on a log-spaced grid of
    ``_GRID_POINTS`` rates from 1e-3 to 4 D_max (relative spacing 0.3 %).

    Returns:
        (rates (G,), weights (G,) summing to 1), or None when the family is not Poisson or the
        state has no reference segment.
    """
    if posterior.duration_family != "poisson":
        return None
    seqlen = [r.size for r in posterior.reference_states]
    segs = [g for g in posterior.reference if g.state == state]
    if not segs:
        return None
    cfg = posterior.config
    d_max = cfg.max_duration
    d = np.array([min(g.stop - g.start, d_max) for g in segs], float)
    cens = np.array([cfg.censored and g.stop >= seqlen[g.demo] for g in segs], bool)
    lam = np.geomspace(1e-3, 4.0 * d_max, _GRID_POINTS)
    a, b = cfg.duration_shape, cfg.duration_rate
    log_w = a * np.log(lam) - b * lam  # Gamma prior x the Jacobian lam of the log grid
    k = d[~cens] - 1.0
    log_w += np.sum(k) * np.log(lam) - k.size * lam - float(np.sum(gammaln(k + 1.0)))
    for c in d[cens]:  # P(d >= c) under the untruncated pmf, less the mass beyond D_max
        upper = scipy.special.pdtrc(c - 2.0, lam) if c >= 2 else np.ones_like(lam)
        log_w += np.log(np.maximum(upper - scipy.special.pdtrc(d_max - 1.0, lam), 1e-300))
    log_w -= d.size * np.log(np.maximum(scipy.special.pdtr(d_max - 1.0, lam), 1e-300))  # truncated mass
    w = np.exp(log_w - log_w.max())
    return lam, w / w.sum()


def segments_agree(posterior: HSMMPosterior, draw: int, state: int) -> bool:
    """Whether posterior draw ``draw`` segments ``state`` as the reference does.

    The draw's segments of the state (all sequences) must match the reference's one to one,
    each pair in the same sequence with an intersection over union above
    :data:`AGREEMENT_IOU`. The primitive of a state was learnt from its reference segments, so
    a draw's duration parameters describe the primitive's motion only when they were drawn
    given the same segments: a draw that merges a reference segment with its neighbour (one
    4.3 s shake where the reference has two 2.2 s halves) would play the primitive twice as
    slow. No labels are involved, only the two segmentations.

    Args:
        posterior: the slice's posterior.
        draw: flat draw index into the C·D draws.
        state: HSMM state label.
    """
    c, dd = posterior.transition.shape[:2]
    ref = [(g.demo, g.start, g.stop) for g in posterior.reference if g.state == state]
    seg: list[tuple[int, int, int]] = []
    for n, lab in enumerate(posterior.state_draws):
        x = np.concatenate([[0], (lab.reshape(c * dd, -1)[draw] == state).astype(np.int8), [0]])
        dx = np.diff(x)
        seg += [(n, int(a), int(e)) for a, e in zip(np.flatnonzero(dx == 1), np.flatnonzero(dx == -1), strict=True)]
    if len(seg) != len(ref):
        return False
    for n, a, e in ref:
        best = 0.0
        for m, x0, x1 in seg:
            if m == n:
                best = max(best, max(0, min(e, x1) - max(a, x0)) / (max(e, x1) - min(a, x0)))
        if best <= AGREEMENT_IOU:
            return False
    return True


def _agreeing_draws(posterior: HSMMPosterior, state: int) -> np.ndarray:
    """(C*D,) mask of the draws whose segments of ``state`` agree with the reference; else as below."""
    occ = _draws_with_frames(posterior, state)
    agree = np.array([bool(o) and segments_agree(posterior, r, state) for r, o in enumerate(occ)])
    return agree if agree.any() else occ


def _draws_with_frames(posterior: HSMMPosterior, state: int) -> np.ndarray:
    """(C*D,) mask of the draws in which ``state`` labels frames; all draws where it labels none.

    A draw in which a state is empty holds durations drawn from the prior: they say nothing about
    the state's segments and are skipped. A state empty in every draw has the prior as its
    posterior, so all draws (prior draws) are used.
    """
    occupied = posterior.occupied().reshape(-1, posterior.num_states)[:, state]
    return occupied if occupied.any() else np.ones_like(occupied)


def _check_state(posterior: HSMMPosterior, state: int) -> None:
    if not 0 <= state < posterior.num_states:
        raise TimingError(f"state {state} is not a state of the {posterior.num_states}-state posterior.")


def duration_mean(posterior: HSMMPosterior, state: int, *, given: str = "reference") -> float:
    """Posterior predictive mean duration of ``state``, s.

    Args:
        posterior: the slice's HSMM posterior; ``duration_params`` (C, D, K, P).
        state: HSMM state label.
        given: ``"reference"`` (default): for Poisson durations, the posterior of the rate given
            the state's segments in the reference segmentation, the segments its primitive was
            learnt from (:func:`reference_rate_posterior`: a right-censored segment counts as
            "d >= observed", the pmf truncated to 1..D_max, as the sampler does), and the mean of
            the truncated pmf under it; other families, or a state without reference segments:
            as ``"draws"``. ``"draws"``: E_draws[E[d | θ]] (untruncated) over the sampler's
            draws in which the state labels frames (all draws, the prior, for a state that
            labels none). They differ when the draws segment a state otherwise than the
            reference: on demos seed 2 (an earlier fit) the draws' state 9 was often one 4.3 s
            shake and the reference split it in two 2.2 s halves, so ``"draws"`` gave 2.99 s,
            played the 2.2 s shake primitive 1.4x slow and moved its 2.7 Hz peak below 2 Hz
            (``durations="draw"`` of :func:`time_plan` guards against this with
            :func:`segments_agree`).

    Returns:
        Mean duration in seconds.
    """
    _check_state(posterior, state)
    _check_given(given)
    ref = reference_rate_posterior(posterior, state) if given == "reference" else None
    if ref is not None:
        lam, w = ref
        keep = w > 1e-12 * w.max()
        pmf = duration_pmf("poisson", lam[keep, None], posterior.config.max_duration)
        d = np.arange(1, pmf.shape[1] + 1)
        return float(np.sum(w[keep] * (pmf @ d)) / np.sum(w[keep])) * posterior.dt
    m = float(np.mean(posterior.duration_mean()[..., state].reshape(-1)[_draws_with_frames(posterior, state)]))
    if not np.isfinite(m) or m <= 0:
        raise TimingError(f"state {state}: the duration posterior has no finite positive mean ({m}).")
    return m * posterior.dt


def _sample_from(posterior: HSMMPosterior, params: np.ndarray, rng: np.random.Generator) -> float:
    """One duration d ~ p(d | θ) truncated to 1..D_max, s."""
    pmf = duration_pmf(posterior.duration_family, params, posterior.config.max_duration)
    return float(1 + rng.choice(pmf.size, p=pmf)) * posterior.dt


def duration_sample(
    posterior: HSMMPosterior, state: int, *, rng: np.random.Generator, given: str = "reference"
) -> float:
    """One draw from the posterior predictive duration of ``state`` (θ from the posterior, then d | θ), s.

    ``given`` as in :func:`duration_mean`: θ from the reference-conditional posterior
    (:func:`reference_rate_posterior`, Poisson; for other families a random draw among those
    whose segments of the state agree with the reference, :func:`segments_agree`, or all
    occupied draws when none does), else (``"draws"``) from a random sampler draw in which the
    state labels frames. d | θ is truncated to 1..D_max as in the model.
    """
    _check_state(posterior, state)
    _check_given(given)
    ref = reference_rate_posterior(posterior, state) if given == "reference" else None
    if ref is not None:
        lam, w = ref
        i = int(rng.choice(lam.size, p=w))
        step = np.log(lam[1] / lam[0])
        th = np.array([lam[i] * np.exp(step * (rng.random() - 0.5))])  # uniform within the log cell
    else:
        # draws in which the state is empty hold prior-drawn durations: skip them
        mask = _agreeing_draws(posterior, state) if given == "reference" else _draws_with_frames(posterior, state)
        params = posterior.flat("duration_params")[:, state][mask]
        th = params[int(rng.integers(params.shape[0]))]
    return _sample_from(posterior, th, rng)


def duration_draw(posterior: HSMMPosterior, state: int, draw: int, *, rng: np.random.Generator) -> tuple[float, bool]:
    """One duration of ``state`` from posterior draw ``draw``: d ~ p(d | θ_draw) on 1..D_max, s.

    The fallback rule: when ``draw`` is -1 (a plan without a posterior draw), or the state
    labels no frame in that draw (its θ is then a prior draw), or the draw segments the state
    otherwise than the reference the primitive was learnt from (:func:`segments_agree`), the
    duration comes from the reference-conditional predictive instead
    (:func:`duration_sample` with ``given="reference"``).

    Args:
        posterior: the slice's posterior.
        state: HSMM state label.
        draw: flat posterior draw (``Plan.posterior_draw``), or -1.
        rng: numpy generator.

    Returns:
        (duration in s, True when it came from the draw, False for the fallback).

    Raises:
        TimingError: a state or draw outside the posterior.
    """
    _check_state(posterior, state)
    c, dd = posterior.transition.shape[:2]
    if not -1 <= draw < c * dd:
        raise TimingError(
            f"posterior draw {draw} is not one of the {c * dd} draws of the {posterior.slice_name!r} posterior; "
            "time the plan with the posterior its sample space was built from."
        )
    if draw >= 0 and posterior.occupied().reshape(c * dd, -1)[draw, state] and segments_agree(posterior, draw, state):
        return _sample_from(posterior, posterior.flat("duration_params")[draw, state], rng), True
    return duration_sample(posterior, state, rng=rng, given="reference"), False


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


_DURATIONS = ("draw", "mean", "sample")


def _slice_rng(seed: int, slice_name: str) -> np.random.Generator:
    """The generator of one slice's durations: depends on (seed, slice name) only.

    So timing a slice alone (the trials' shake check) gives it the durations it has in the
    whole task timed with the same seed.
    """
    return np.random.default_rng([int(seed), zlib.crc32(slice_name.encode())])


def plan_durations(
    plan: Plan | TaskPlan,
    posterior: HSMMPosterior | Mapping[str, HSMMPosterior],
    *,
    durations: str = "mean",
    seed: int | None = None,
    given: str = "reference",
) -> tuple[np.ndarray, np.ndarray]:
    """The duration of every primitive of a plan (or task plan), before the limit checks.

    Args:
        plan: a :class:`Plan` or :class:`TaskPlan`.
        posterior: the slice's posterior, or ``{slice_name: posterior}``.
        durations: ``"draw"``: each primitive's duration sampled from d | θ of the plan's
            posterior draw (``Plan.posterior_draw``, the draw whose T the tree planned with),
            truncated to 1..D_max; the fallback rule of :func:`duration_draw` for a plan without
            a draw and for states the draw segments otherwise than the reference. ``"mean"``:
            the posterior predictive mean (:func:`duration_mean`, deterministic). ``"sample"``:
            one draw of the predictive per primitive (:func:`duration_sample`).
        seed: needed by ``"draw"`` and ``"sample"``; one generator per slice from (seed, slice
            name), so a slice timed alone gets the durations it has in its task.
        given: the predictive of ``"mean"`` and ``"sample"``, ``"reference"`` or ``"draws"``
            (see :func:`duration_mean`); the fallback of ``"draw"`` is always given the reference.

    Returns:
        ((M,) durations in s, (M,) bool: from the plan's posterior draw), M the primitives of
        all plans in order.

    Raises:
        TimingError: an empty plan, a missing posterior, a state or draw outside the posterior.
        ConfigError: bad ``durations`` / ``given`` / missing ``seed``.
    """
    if durations not in _DURATIONS:
        raise ConfigError(f"durations must be one of {_DURATIONS}, got {durations!r}.")
    _check_given(given)
    if durations != "mean" and seed is None:
        raise ConfigError(f"durations={durations!r} draws at random; pass an explicit seed.")
    plans = plan.plans if isinstance(plan, TaskPlan) else (plan,)
    out: list[float] = []
    from_draw: list[bool] = []
    for p in plans:
        if p.nodes.size == 0:
            raise TimingError(f"plan of slice {p.slice_name!r} has no primitives (status {p.status.value}).")
        if isinstance(posterior, HSMMPosterior):
            post = posterior
        else:
            if p.slice_name not in posterior:
                raise TimingError(f"no posterior for slice {p.slice_name!r}; got {sorted(posterior)}.")
            post = posterior[p.slice_name]
        rng = None if durations == "mean" else _slice_rng(int(seed), p.slice_name)  # type: ignore[arg-type]
        for s in p.states:
            if durations == "mean":
                out.append(duration_mean(post, int(s), given=given))
                from_draw.append(False)
            elif durations == "sample":
                out.append(duration_sample(post, int(s), rng=rng, given=given))  # type: ignore[arg-type]
                from_draw.append(False)
            else:
                d, ok = duration_draw(post, int(s), int(p.posterior_draw), rng=rng)  # type: ignore[arg-type]
                out.append(d)
                from_draw.append(ok)
    return np.asarray(out, float), np.asarray(from_draw, bool)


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

    Each primitive's duration comes from the HSMM posterior (:func:`plan_durations`):
    ``durations="draw"`` samples it from the duration distribution of the plan's own posterior
    draw (the draw whose transition matrix the tree planned with; the evaluation's default),
    ``"mean"`` (the default here, deterministic) takes the posterior predictive mean given the
    reference segmentation, ``"sample"`` one draw of that predictive per primitive.

    Args:
        plan: a :class:`Plan` (one slice) or a :class:`TaskPlan` (slices chained in order).
        posterior: the slice's posterior, or ``{slice_name: posterior}`` for a task plan.
        spec: robot spec with the joint limits and names.
        rate_hz: control rate, Hz (default 100).
        durations: ``"mean"``, ``"sample"`` or ``"draw"``.
        seed: seed for ``"sample"`` and ``"draw"``; ignored for ``"mean"``.
        blend_s: half-width of the join blend window, s.
        given: which duration posterior, ``"reference"`` (given the reference segmentation the
            primitives were learnt from) or ``"draws"``; see :func:`duration_mean`.

    Returns:
        :class:`JointTrajectory` sampled at ``rate_hz`` with t, q, qd, qdd, the per-segment
        slow-down factors and ``limits_ok``.

    Raises:
        TimingError: an empty or failed plan, a state unknown to the posterior, a missing
            posterior for a slice, a posterior draw outside the posterior.
        ConfigError: bad ``durations`` / ``seed``.
    """
    durs, _ = plan_durations(plan, posterior, durations=durations, seed=seed, given=given)
    plans = plan.plans if isinstance(plan, TaskPlan) else (plan,)
    segs: list[np.ndarray] = []
    states: list[int] = []
    for p in plans:
        b = p.segment_bounds
        for m, s in enumerate(p.states):
            segs.append(p.q[b[m] : b[m + 1] + 1])
            states.append(int(s))
    return time_segments(segs, durs, spec, states=np.asarray(states), rate_hz=rate_hz, blend_s=blend_s)
