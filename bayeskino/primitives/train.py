"""Training (Pyro ELBO), prediction and calibration of the CNMPs; the one numpy <-> torch converter.

Everything outside this module speaks numpy: aligned :class:`PrimitiveInstance` values go in,
a :class:`TrainedCNMP` handle (opaque outside the package) comes out, and predictions come
back as numpy arrays in radians.

Training follows cnmp.md: one network per key (a primitive type, or a type within a
cross-validation fold), all trained in one batched loop. A step draws, for every network,
``batch_size`` of its instances; each gets the test-time conditioning set, the start (t=0, 0)
and the endpoint (t=1, Δθ_end), plus 0..``num_extra_context`` random observations, and
``num_targets`` random phase points as targets. Targets are the residual over the
minimum-jerk interpolant, scaled per joint. The loss is eq. (1), the Gaussian negative
log-likelihood: Pyro's ``Trace_ELBO`` of the model with an empty guide (maximum likelihood,
what SVI would step), minimised by one torch Adam over the stacked weights. Every
``eval_every`` steps the verification NLL of each network is measured and its best weights
are kept (the original CNMP keeps its best model on validation data); training stops once no
network with verification data has improved for ``patience`` evaluations. On the bartender
slices the verification NLL is lowest after 25-200 steps and then grows by orders of
magnitude (σ shrinks onto the three or four training instances), so the default (one
evaluation, 100 steps, of patience) stops after 200-300 of the 600 steps with the same
held-out figures. Training runs on one torch thread.

Calibration: on verification data the z-scores (Δθ − μ)/σ of interior phase points are
pooled and a variance scale c is fitted so that the central 90 and 95 % intervals of the
scaled σ·√c cover as nominal (least squares over the coverage errors, grid search); raw and
calibrated coverage of the 50, 90 and 95 % intervals are reported.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Callable, Hashable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np
import pyro
import torch
from pyro.infer import Trace_ELBO
from scipy.stats import norm

from bayeskino.containers.primitives import CNMPConfig, PrimitiveInstance
from bayeskino.errors import InsufficientDataError, ValidationError
from bayeskino.primitives.cnmp import CNMP, guide, model, predictive

__all__ = [
    "FIT_LEVELS",
    "LEVELS",
    "TrainedCNMP",
    "calibrate",
    "coverage",
    "fit_variance_scale",
    "predict_arrays",
    "split_verification",
    "to_numpy",
    "to_torch",
    "train",
    "z_scores",
]

#: Central-interval levels reported by calibration.
LEVELS: tuple[float, ...] = (0.5, 0.9, 0.95)
#: Levels the variance scale is fitted to: the tails a planner's safety margin would use. The
#: held-out errors are heavier-tailed than Gaussian (a whole instance deviates at once), so a
#: scale that also matched the 50 % interval would under-cover the 90/95 % ones.
FIT_LEVELS: tuple[float, ...] = (0.9, 0.95)
_DTYPE = torch.float32
_SCALE_FLOOR = 1e-3  # rad: per-joint scales never go below this (a joint that does not move)
_COUNTER = itertools.count()


def to_torch(a: np.ndarray | Sequence[float] | float) -> torch.Tensor:
    """Numpy -> torch (float32, CPU): the only entry point of arrays into torch."""
    return torch.as_tensor(np.asarray(a, dtype=np.float32))


def to_numpy(t: torch.Tensor) -> np.ndarray:
    """Torch -> numpy (float64): the only exit of tensors from torch."""
    return t.detach().cpu().numpy().astype(np.float64)


def _min_jerk_np(phase: np.ndarray) -> np.ndarray:
    return phase**3 * (10.0 - 15.0 * phase + 6.0 * phase**2)


def _residual(dq: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Δθ minus the minimum-jerk line from 0 to its own endpoint; (..., P, J)."""
    return dq - dq[..., -1:, :] * _min_jerk_np(phase)[:, None]


@dataclass(eq=False)
class TrainedCNMP:
    """Handle on trained CNMPs, one per key (opaque outside ``bayeskino.primitives``).

    Attributes:
        net: the batched torch module (model axis = ``keys``).
        keys: the key of each network (a state, or ``(fold, state)``).
        config: the training configuration.
        phase: (P,) the common phase grid.
        obs_scale: (M, J) per-joint scale of the encoder's observed Δθ, rad.
        target_scale: (M, J) per-joint scale of the residual targets, rad.
        variance_scale: (M,) calibration factor c on σ² (1 before calibration).
        history: (steps run,) training loss (negative ELBO) per step.
        report: calibration report, ``"<key>/raw_cov90"`` ... -> value.
    """

    net: CNMP
    keys: tuple[Hashable, ...]
    config: CNMPConfig
    phase: np.ndarray
    obs_scale: np.ndarray
    target_scale: np.ndarray
    variance_scale: np.ndarray
    history: np.ndarray = field(default_factory=lambda: np.zeros(0))
    report: dict[str, float] = field(default_factory=dict)

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return int(self.obs_scale.shape[1])

    def index(self, key: Hashable) -> int:
        """Model index of ``key``."""
        try:
            return self.keys.index(key)
        except ValueError:
            raise ValidationError(f"no CNMP was trained for {key!r}; trained keys are {list(self.keys)}.") from None

    def weights(self, key: Hashable) -> dict[str, np.ndarray]:
        """The parameters of one network as float32 numpy arrays (model axis removed)."""
        m = self.index(key)
        return {n: p.detach()[m].cpu().numpy().copy() for n, p in self.net.named_parameters()}


def from_weights(
    weights: Sequence[Mapping[str, np.ndarray]],
    *,
    keys: Sequence[Hashable],
    config: CNMPConfig,
    phase: np.ndarray,
    obs_scale: np.ndarray,
    target_scale: np.ndarray,
    variance_scale: np.ndarray,
) -> TrainedCNMP:
    """Rebuild a :class:`TrainedCNMP` from per-network numpy weights (no training).

    Args:
        weights: per key, parameter name -> array as returned by :meth:`TrainedCNMP.weights`.
        keys, config, phase, obs_scale, target_scale, variance_scale: as the attributes of
            :class:`TrainedCNMP`.

    Raises:
        ValidationError: a missing or mis-shaped parameter.
    """
    m, j = np.shape(obs_scale)
    net = CNMP(
        m,
        j,
        config.encoder_widths,
        config.decoder_widths,
        config.latent_size,
        phase_features=config.phase_features,
        generator=torch.Generator(),
    )
    with torch.no_grad():
        for name, p in net.named_parameters():
            try:
                stacked = np.stack([np.asarray(w[name], dtype=np.float32) for w in weights])
            except KeyError:
                raise ValidationError(
                    f"weights lack parameter {name!r}; was the library saved by this version?"
                ) from None
            if stacked.shape != tuple(p.shape):
                raise ValidationError(
                    f"weight {name!r} has shape {stacked.shape[1:]}, the network expects {tuple(p.shape[1:])}; "
                    "the library's config does not match its weights."
                )
            p.copy_(torch.from_numpy(stacked))
    return TrainedCNMP(
        net=net,
        keys=tuple(keys),
        config=config,
        phase=np.asarray(phase, float),
        obs_scale=np.asarray(obs_scale, float),
        target_scale=np.asarray(target_scale, float),
        variance_scale=np.asarray(variance_scale, float),
    )


def split_verification(
    instances: Sequence[PrimitiveInstance], fraction: float, *, seed: int
) -> tuple[tuple[PrimitiveInstance, ...], tuple[PrimitiveInstance, ...]]:
    """Split one type's instances M_i into the training set Y_i and the verification set V_i.

    V_i gets round(fraction·n) instances, at least one when n >= 3, and Y_i keeps at least two;
    with n = 2 (or fraction 0) V_i is empty. V_i ∪ Y_i = M_i.

    Args:
        instances: the type's instances.
        fraction: share for V_i.
        seed: seed of the random split.

    Returns:
        (Y_i, V_i), each in input order.
    """
    n = len(instances)
    n_v = 0 if fraction <= 0 or n < 3 else min(max(1, round(fraction * n)), n - 2)
    pick = set(np.random.default_rng(seed).permutation(n)[:n_v].tolist())
    y = tuple(x for i, x in enumerate(instances) if i not in pick)
    v = tuple(x for i, x in enumerate(instances) if i in pick)
    return y, v


def _check_group(key: Hashable, group: Sequence[PrimitiveInstance], phase: np.ndarray | None, j: int | None) -> None:
    if len(group) == 0:
        raise InsufficientDataError(f"no training instances for {key!r}; every type needs at least one.")
    for inst in group:
        if phase is not None and (inst.phase.shape != phase.shape or not np.allclose(inst.phase, phase)):
            raise ValidationError(
                f"{key!r}: instances are not on the common phase grid of {phase.size} points; "
                "align them first (primitives.align)."
            )
        if j is not None and inst.num_joints != j:
            raise ValidationError(
                f"{key!r}: instance with {inst.num_joints} joints, expected {j}; mismatched joint counts."
            )
        if not np.all(np.isfinite(inst.dq)):
            raise ValidationError(f"{key!r}: an instance contains NaN or inf; clean the demonstrations.")


def _stack(groups: Sequence[Sequence[PrimitiveInstance]], p: int, j: int) -> tuple[np.ndarray, np.ndarray]:
    n_max = max(1, max(len(g) for g in groups))
    out = np.zeros((len(groups), n_max, p, j))
    counts = np.zeros(len(groups), np.int64)
    for m, g in enumerate(groups):
        for i, inst in enumerate(g):
            out[m, i] = inst.dq
        counts[m] = len(g)
    return out, counts


def _conditioning(endpoints: np.ndarray, obs_scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start + endpoint observations (..., 2, 1 + J) and their mask, scaled."""
    shape = endpoints.shape[:-1]
    j = endpoints.shape[-1]
    obs = np.zeros((*shape, 2, 1 + j))
    obs[..., 1, 0] = 1.0
    obs[..., 1, 1:] = endpoints / obs_scale
    return obs, np.ones((*shape, 2))


@contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    """Run torch ops with ``n`` intra-op threads, restoring the previous count afterwards.

    The networks are tiny: with torch's default of one thread per core, the OpenMP threads of
    every small op wait on each other, and on a shared, loaded machine a step took several
    times longer than on one thread.
    """
    old = torch.get_num_threads()
    if old != n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if old != n:
            torch.set_num_threads(old)


def _progress(enabled: bool | None) -> bool:
    return bool(sys.stderr.isatty()) if enabled is None else bool(enabled)


def train(
    groups: Mapping[Hashable, Sequence[PrimitiveInstance]],
    config: CNMPConfig,
    *,
    seed: int,
    verification: Mapping[Hashable, Sequence[PrimitiveInstance]] | None = None,
    progress: bool | None = None,
) -> TrainedCNMP:
    """Train one CNMP per key, all in one batched loop on the Pyro model's ELBO.

    Args:
        groups: key -> aligned training instances Y (phase = the common grid of
            ``config.num_phase`` points); keys are states or ``(fold, state)`` pairs.
        config: architecture and optimisation settings.
        seed: seeds the weight initialisation and the batch draws.
        verification: key -> aligned verification instances V, used to keep each network's
            best weights (by verification NLL). Keys without V keep their last weights.
        progress: show a progress bar (default: only when stderr is a terminal).

    Returns:
        The trained networks (variance scale 1; see :func:`calibrate`).

    Raises:
        InsufficientDataError: a key without instances.
        ValidationError: unaligned instances, mismatched joint counts, NaN.
    """
    keys = tuple(groups)
    if not keys:
        raise InsufficientDataError("train: no primitive types given; extract instances first.")
    first = groups[keys[0]]
    _check_group(keys[0], first, None, None)
    phase = np.asarray(first[0].phase, float)
    j = first[0].num_joints
    if phase.size != config.num_phase:
        raise ValidationError(
            f"train: instances have {phase.size} phase points but config.num_phase is {config.num_phase}; "
            "align them with the same num_phase."
        )
    verification = dict(verification or {})
    for k in keys:
        _check_group(k, groups[k], phase, j)
        if verification.get(k):
            _check_group(k, verification[k], phase, j)
    m_count, p = len(keys), phase.size
    dq, counts = _stack([groups[k] for k in keys], p, j)
    valid = np.arange(dq.shape[1])[None, :] < counts[:, None]
    sq = (dq**2 * valid[..., None, None]).sum((1, 2)) / (counts[:, None] * p)
    obs_scale = np.maximum(np.sqrt(sq), _SCALE_FLOOR)
    res = _residual(dq, phase)
    rsq = (res**2 * valid[..., None, None]).sum((1, 2)) / (counts[:, None] * p)
    target_scale = np.maximum(np.sqrt(rsq), _SCALE_FLOOR)

    gen = torch.Generator().manual_seed(int(seed))
    net = CNMP(
        m_count,
        j,
        config.encoder_widths,
        config.decoder_widths,
        config.latent_size,
        phase_features=config.phase_features,
        generator=gen,
    )
    y_obs = to_torch(dq / obs_scale[:, None, None, :])
    y_res = to_torch(res / target_scale[:, None, None, :])
    phase_t = to_torch(phase)
    counts_t = torch.as_tensor(counts)

    v_dq, v_counts = _stack([verification.get(k, ()) for k in keys], p, j)
    has_v = v_counts > 0
    v_obs, v_mask = _conditioning(v_dq[:, :, -1, :], obs_scale[:, None, :])
    v_target = to_torch(_residual(v_dq, phase) / target_scale[:, None, None, :])
    v_valid = to_torch((np.arange(v_dq.shape[1])[None, :] < v_counts[:, None]).astype(float))
    interior = to_torch(((phase > 0) & (phase < 1)).astype(float))
    v_query = to_torch(np.broadcast_to(phase, (m_count, v_dq.shape[1], p)).copy())
    v_obs_t, v_mask_t = to_torch(v_obs), to_torch(v_mask)

    kw = {"sigma_floor": config.sigma_floor, "window_power": config.window_power}
    name = f"cnmp{next(_COUNTER)}"
    # The loss is Pyro's ELBO of the model (an empty guide: maximum likelihood); one torch Adam
    # over all stacked weights replaces SVI's one optimiser per parameter (same update).
    elbo = Trace_ELBO()
    model_kw = partial(model, **kw, name=name, grid=phase_t)
    guide_kw = partial(guide, **kw, name=name, grid=phase_t)
    optim = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay, foreach=True)
    b, q, c = config.batch_size, config.num_targets, 2 + config.num_extra_context
    ar_m = torch.arange(m_count)[:, None, None]
    best = {n: t.detach().clone() for n, t in net.named_parameters()}
    best_val = np.full(m_count, np.inf)
    best_step = np.zeros(m_count, np.int64)
    history = np.zeros(config.steps)
    steps_run, stale = config.steps, 0  # stale: evaluations since a network last improved

    def val_nll() -> np.ndarray:
        with torch.inference_mode():
            mean, std = predictive(net, v_obs_t, v_mask_t, v_query, **kw)
            nll = torch.distributions.Normal(mean, std).log_prob(v_target).neg().sum(-1)  # (M, V, P)
            nll = (nll * interior).sum(-1) * v_valid
            return to_numpy(nll.sum(-1) / v_valid.sum(-1).clamp_min(1.0))

    def keep_best(step: int) -> bool:
        v = val_nll()
        better = has_v & (v < best_val)
        take = torch.as_tensor(better | ~has_v)
        best_val[better] = v[better]
        best_step[better | ~has_v] = step + 1
        with torch.no_grad():
            for n, t in net.named_parameters():
                best[n][take] = t.detach()[take]
        return bool(better.any())

    from rich.progress import Progress

    try:
        with (
            _torch_threads(1),
            pyro.validation_enabled(False),
            Progress(disable=not _progress(progress), transient=True) as bar,
        ):
            task = bar.add_task(f"training {m_count} CNMP(s)", total=config.steps)
            mask = torch.ones(m_count, b, c)
            extra_slots = torch.arange(c - 2)
            for step in range(config.steps):
                inst = (torch.rand(m_count, b, generator=gen) * counts_t[:, None]).long()
                ctx = torch.randint(1, p - 1, (m_count, b, c), generator=gen)
                ctx[..., 0], ctx[..., 1] = 0, p - 1
                n_extra = torch.randint(0, config.num_extra_context + 1, (m_count, b, 1), generator=gen)
                mask[..., 2:] = (extra_slots < n_extra).float()
                obs_y = y_obs[ar_m, inst[..., None], ctx]
                if config.context_noise > 0:
                    obs_y = obs_y + config.context_noise * torch.randn(obs_y.shape, generator=gen)
                obs = torch.cat([phase_t[ctx].unsqueeze(-1), obs_y], -1)
                tgt = torch.randint(0, p, (m_count, b, q), generator=gen)
                target = y_res[ar_m, inst[..., None], tgt]
                loss = elbo.differentiable_loss(model_kw, guide_kw, net, obs, mask, tgt, target)
                optim.zero_grad(set_to_none=True)
                loss.backward()
                optim.step()
                history[step] = float(loss.detach())
                if (step + 1) % config.eval_every == 0 or step == config.steps - 1:
                    stale = 0 if keep_best(step) else stale + 1
                    # Early stop: the verification NLL of every network that has V data has
                    # not improved for `patience` evaluations (it overfits within ~100 steps).
                    if config.patience and has_v.any() and stale >= config.patience:
                        steps_run = step + 1
                        break
                bar.advance(task)
    finally:
        store = pyro.get_param_store()
        for k in [k for k in store.keys() if k.startswith(name + "$$$")]:
            del store[k]
    with torch.no_grad():
        for n, t in net.named_parameters():
            t.copy_(best[n])
    return TrainedCNMP(
        net=net,
        keys=keys,
        config=config,
        phase=phase,
        obs_scale=obs_scale,
        target_scale=target_scale,
        variance_scale=np.ones(m_count),
        history=history[:steps_run],
        report={"steps_run": float(steps_run)} | {f"{_label(k)}/best_step": float(b) for k, b in zip(keys, best_step)},
    )


def predict_arrays(
    trained: TrainedCNMP,
    model_index: Sequence[int] | np.ndarray,
    context: Sequence[np.ndarray],
    *,
    query: np.ndarray | None = None,
    calibrated: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Predictive mean and σ of Δθ for several conditioning sets at once.

    Args:
        trained: the networks.
        model_index: (n,) network of each conditioning set.
        context: n arrays (N_i, 1 + J) of observations (phase, Δθ in rad); each must contain
            exactly one observation at phase 1 (the endpoint). The start (0, 0) is added
            when absent.
        query: (Q,) phases to predict at (default: the common grid).
        calibrated: multiply σ by √(variance scale).

    Returns:
        mean (n, Q, J) and std (n, Q, J), rad. mean[:, 0] = 0 and mean[:, -1] = endpoint
        exactly when the query starts at 0 and ends at 1.

    Raises:
        ValidationError: a context without (or with several) endpoint observations, wrong
            joint count, NaN, a phase outside [0, 1].
    """
    idx = np.asarray(model_index, np.int64).reshape(-1)
    j = trained.num_joints
    if len(context) != idx.size:
        raise ValidationError(f"predict: {idx.size} model indices but {len(context)} contexts.")
    if np.any((idx < 0) | (idx >= len(trained.keys))):
        raise ValidationError(f"predict: model index out of range 0..{len(trained.keys) - 1}.")
    query = trained.phase if query is None else np.asarray(query, float).reshape(-1)
    if np.any((query < 0) | (query > 1)) or not np.all(np.isfinite(query)):
        raise ValidationError("predict: query phases must lie in [0, 1].")
    ctxs, ends = [], []
    for c in context:
        c = np.asarray(c, float)
        if c.ndim != 2 or c.shape[1] != 1 + j:
            raise ValidationError(f"predict: a context must be (N, 1 + J) = (N, {1 + j}), got {c.shape}.")
        if not np.all(np.isfinite(c)):
            raise ValidationError("predict: the context contains NaN or inf.")
        if np.any((c[:, 0] < 0) | (c[:, 0] > 1)):
            raise ValidationError("predict: context phases must lie in [0, 1].")
        at_end = np.isclose(c[:, 0], 1.0, atol=1e-9)
        if at_end.sum() != 1:
            raise ValidationError(
                f"predict: a context needs exactly one observation at phase 1 (the endpoint), got {int(at_end.sum())}."
            )
        if not np.any(np.isclose(c[:, 0], 0.0, atol=1e-9)):
            c = np.vstack([np.zeros((1, 1 + j)), c])
        ctxs.append(c)
        ends.append(c[np.isclose(c[:, 0], 1.0, atol=1e-9)][0, 1:])
    n = idx.size
    m_count = len(trained.keys)
    slots = np.zeros(n, np.int64)
    per = np.zeros(m_count, np.int64)
    for i, m in enumerate(idx):
        slots[i] = per[m]
        per[m] += 1
    b_max = max(1, int(per.max()) if n else 1)
    n_max = max((len(c) for c in ctxs), default=2)
    obs = np.zeros((m_count, b_max, n_max, 1 + j))
    mask = np.zeros((m_count, b_max, n_max))
    for i, (m, c) in enumerate(zip(idx, ctxs, strict=True)):
        obs[m, slots[i], : len(c), 0] = c[:, 0]
        obs[m, slots[i], : len(c), 1:] = c[:, 1:] / trained.obs_scale[m]
        mask[m, slots[i], : len(c)] = 1.0
    mask[mask.sum(-1) == 0, 0] = 1.0  # unused slots: avoid an empty mean (their output is discarded)
    qt = to_torch(np.broadcast_to(query, (m_count, b_max, query.size)).copy())
    with _torch_threads(1), torch.inference_mode():
        mu, sd = predictive(
            trained.net,
            to_torch(obs),
            to_torch(mask),
            qt,
            sigma_floor=trained.config.sigma_floor,
            window_power=trained.config.window_power,
        )
    mu, sd = to_numpy(mu)[idx, slots], to_numpy(sd)[idx, slots]
    scale = trained.target_scale[idx][:, None, :]
    s = _min_jerk_np(query)
    ends_a = np.stack(ends) if ends else np.zeros((0, j))
    mean = ends_a[:, None, :] * s[None, :, None] + scale * mu
    std = scale * sd
    if calibrated:
        std = std * np.sqrt(trained.variance_scale[idx])[:, None, None]
    if query.size and query[0] == 0.0:
        mean[:, 0] = 0.0  # exact, not 1e-8 float32 noise
    if query.size and query[-1] == 1.0:
        mean[:, -1] = ends_a
    return mean, std


def z_scores(
    trained: TrainedCNMP,
    instances: Mapping[Hashable, Sequence[PrimitiveInstance]],
    *,
    calibrated: bool = False,
) -> dict[Hashable, np.ndarray]:
    """Standardised errors (Δθ − μ)/σ of aligned instances conditioned on their start and end.

    Args:
        trained: the networks.
        instances: key -> aligned instances (on ``trained.phase``).
        calibrated: use the calibrated σ.

    Returns:
        key -> (n, P_interior, J) z-scores at the interior phase points (0 < t < 1).
    """
    interior = (trained.phase > 0) & (trained.phase < 1)
    out: dict[Hashable, np.ndarray] = {}
    for key, group in instances.items():
        if not group:
            continue
        m = trained.index(key)
        _check_group(key, group, trained.phase, trained.num_joints)
        ctx = [np.array([[1.0, *inst.dq[-1]]]) for inst in group]
        mean, std = predict_arrays(trained, [m] * len(group), ctx, calibrated=calibrated)
        y = np.stack([inst.dq for inst in group])
        out[key] = ((y - mean) / std)[:, interior]
    return out


def coverage(z: np.ndarray, levels: Sequence[float] = LEVELS) -> dict[float, float]:
    """Share of z-scores inside each central Gaussian interval.

    Args:
        z: z-scores, any shape.
        levels: nominal levels in (0, 1).

    Returns:
        level -> observed coverage (NaN for empty ``z``).
    """
    a = np.abs(np.asarray(z, float).reshape(-1))
    if a.size == 0:
        return {float(lv): math.nan for lv in levels}
    return {float(lv): float(np.mean(a <= norm.ppf(0.5 + lv / 2))) for lv in levels}


def fit_variance_scale(z: np.ndarray, levels: Sequence[float] = LEVELS) -> float:
    """Variance scale c minimising Σ_levels (coverage of σ·√c − level)² on verification z-scores.

    Args:
        z: z-scores (any shape) of verification data under the raw model.
        levels: the central-interval levels to match.

    Returns:
        c > 0 (1.0 for empty ``z``). Of several minimisers the median is taken.
    """
    a = np.sort(np.abs(np.asarray(z, float).reshape(-1)))
    if a.size == 0:
        return 1.0
    s_grid = np.exp(np.linspace(np.log(1e-2), np.log(1e2), 2001))
    err = np.zeros_like(s_grid)
    for lv in levels:
        cov = np.searchsorted(a, norm.ppf(0.5 + lv / 2) * s_grid, side="right") / a.size
        err += (cov - lv) ** 2
    best = s_grid[err <= err.min() + 1e-12]
    return float(np.median(best) ** 2)


def _label(key: Hashable) -> str:
    return "-".join(map(str, key)) if isinstance(key, tuple) else str(key)


def calibrate(
    trained: TrainedCNMP,
    verification: Mapping[Hashable, Sequence[PrimitiveInstance]],
    *,
    mode: str | None = None,
    group: Callable[[Hashable], Hashable] | None = None,
    levels: Sequence[float] = LEVELS,
    fit_levels: Sequence[float] = FIT_LEVELS,
) -> TrainedCNMP:
    """Fit the post-hoc variance scale on verification data and report coverage.

    Args:
        trained: the raw networks.
        verification: key -> aligned verification instances V_i (keys may be missing).
        mode: ``"pooled"`` (one scale per ``group`` of keys, fitted on all their V),
            ``"per_type"`` (one per key; keys without V fall back to their group's pooled
            scale) or ``"none"``; default ``trained.config.calibration``.
        group: key -> pooling group (default: all keys in one group). Cross-validation pools
            per fold so that no held-out instance enters its own fold's scale.
        levels: central-interval levels to report.
        fit_levels: central-interval levels the scale is fitted to.

    Returns:
        A copy with ``variance_scale`` set and ``report`` holding, per key,
        ``raw_cov<level>``, ``cal_cov<level>``, ``n_verify`` and ``variance_scale``.
    """
    mode = trained.config.calibration if mode is None else mode
    if mode not in ("pooled", "per_type", "none"):
        raise ValidationError(f"calibrate: mode must be 'pooled', 'per_type' or 'none', got {mode!r}.")
    group = group or (lambda _k: 0)
    z = z_scores(trained, verification)
    pooled: dict[Hashable, list[np.ndarray]] = {}
    for k in trained.keys:
        pooled.setdefault(group(k), [])
        if k in z:
            pooled[group(k)].append(z[k])
    group_scale = {
        g: fit_variance_scale(np.concatenate(v) if v else np.zeros(0), fit_levels) for g, v in pooled.items()
    }
    scale = np.ones(len(trained.keys))
    for m, k in enumerate(trained.keys):
        if mode == "pooled":
            scale[m] = group_scale[group(k)]
        elif mode == "per_type":
            scale[m] = fit_variance_scale(z[k], fit_levels) if k in z else group_scale[group(k)]
    report = dict(trained.report)
    for m, k in enumerate(trained.keys):
        lab = _label(k)
        report[f"{lab}/variance_scale"] = float(scale[m])
        report[f"{lab}/n_verify"] = float(len(verification.get(k, ())))
        zk = z.get(k, np.zeros(0))
        for lv, cv in coverage(zk, levels).items():
            report[f"{lab}/raw_cov{round(lv * 100)}"] = cv
        for lv, cv in coverage(zk / math.sqrt(scale[m]), levels).items():
            report[f"{lab}/cal_cov{round(lv * 100)}"] = cv
    return replace(trained, variance_scale=scale, report=report)
