"""Extensions beyond the paper's line 10: deformed candidates and the collision repair.

* :class:`Deformation` (``goal_completion``, ``perturbations``): besides each drawn variant, the
  same primitive with its endpoint moved — onto the goal (least Mahalanobis move, for a
  finishing-state type) or by local Gaussian perturbations — deformed as dq(s) + m(s) δ with
  m the minimum-jerk blend, so its learnt residual (its dynamics) is kept; the endpoint must
  stay within ``max_mahalanobis`` of the type's endpoint Gaussian. A node keeps the K valid
  candidates nearest the goal.
* :class:`CollisionRepair` (``repair``): a drawn column none of whose candidates is valid is
  bent around the obstacle (:func:`~bayeskino.planning.deform.repair`), and where that fails
  moved in the null space of the tool (:func:`~bayeskino.planning.deform.nullspace_repair`),
  then re-checked densely.

The maths lives in :mod:`bayeskino.planning.deform`; these are the strategies
:func:`bayeskino.planning.algorithm1.grow` is handed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bayeskino.containers import PlannerConfig, PrimitiveLibrary, SampleSpace
from bayeskino.interfaces import ClearanceFn, StateValidityChecker
from bayeskino.planning.algorithm1 import GoalTest
from bayeskino.planning.deform import (
    complete_to_goal,
    deform,
    mahalanobis,
    min_jerk_blend,
    nullspace_repair,
    repair,
    sample_offsets,
)
from bayeskino.planning.motions import checkpoints
from bayeskino.planning.strategies import RepairResult

__all__ = ["CollisionRepair", "Deformation", "EndpointModel"]


@dataclass(frozen=True)
class EndpointModel:
    """Each type's endpoint Gaussian and the blend that moves a primitive's end.

    Attributes:
        mu: (K, J) endpoint means, rad.
        cov: (K, J, J) endpoint covariances, rad².
        prec: (K, J, J) their inverses (with a relative 1e-12 jitter).
        blend: (P,) minimum-jerk blend m(s) on the library's phase grid.
    """

    mu: np.ndarray
    cov: np.ndarray
    prec: np.ndarray
    blend: np.ndarray

    @classmethod
    def from_library(cls, library: PrimitiveLibrary) -> EndpointModel:
        """The endpoint model of a primitive library."""
        cov = np.asarray(library.endpoint_cov, float)
        mu = np.asarray(library.endpoint_mean, float)
        jit = 1e-12 * np.maximum(np.trace(cov, axis1=1, axis2=2), 1e-12)[:, None, None] * np.eye(cov.shape[-1])
        return cls(mu=mu, cov=cov, prec=np.linalg.inv(cov + jit), blend=min_jerk_blend(library.phase))

    def bound(self, k: int, e0: np.ndarray, radius: float) -> Callable[[np.ndarray], np.ndarray]:
        """δ -> t δ with the largest t in [0, 1] that keeps e0 + t δ within Mahalanobis ``radius`` of type k."""
        d0, p = e0 - self.mu[k], self.prec[k]
        c0 = float(d0 @ p @ d0) - radius**2

        def project(delta: np.ndarray) -> np.ndarray:
            a, b = float(delta @ p @ delta), float(d0 @ p @ delta)
            if a <= 0 or a + 2 * b + c0 <= 0:
                return delta
            if c0 >= 0:  # the undeformed end is already at (or beyond) the bound: it may not move
                return np.zeros_like(delta)
            t = (-b + np.sqrt(max(b * b - a * c0, 0.0))) / a
            return float(np.clip(t, 0.0, 1.0)) * delta

        return project


@dataclass(frozen=True)
class Deformation:
    """Line 10 with deformed endpoints: the variant plus goal-completed and perturbed copies.

    Attributes:
        dq: (V, P, J) the variants, rad.
        variant_state: (V,) column -> state index.
        ends: the endpoint model.
        goal: the goal test (its position, δ, ``ee_position`` and finishing states).
        config: ``goal_completion``, ``perturbations``, ``perturbation_scale``, ``max_mahalanobis``.
    """

    dq: np.ndarray
    variant_state: np.ndarray
    ends: EndpointModel
    goal: GoalTest
    config: PlannerConfig

    def candidates(
        self, cols: np.ndarray, q_par: np.ndarray, rng: np.random.Generator
    ) -> tuple[list[int], list[np.ndarray | None], list[np.ndarray]]:
        """Per drawn column: the variant (offset None), then its accepted deformations."""
        cfg, ends = self.config, self.ends
        hit_tol = min(1e-3, 0.1 * self.goal.tolerance)
        out_c: list[int] = []
        out_o: list[np.ndarray | None] = []
        for c in cols:
            k, e = int(self.variant_state[c]), self.dq[c, -1]
            offs = np.zeros((1, e.size))
            if cfg.perturbations:
                extra = sample_offsets(ends.cov[k], cfg.perturbations, scale=cfg.perturbation_scale, rng=rng)
                offs = np.concatenate([offs, extra])
            if cfg.goal_completion and self.goal.finishing[k]:
                d_goal, res = complete_to_goal(q_par + e + offs, self.goal.position, ends.cov[k], self.goal.ee_position)
                offs = np.concatenate([offs, (offs + d_goal)[res <= hit_tol]])
            keep = np.ones(offs.shape[0], bool)
            keep[1:] = mahalanobis(e + offs[1:], ends.mu[k], ends.prec[k]) <= cfg.max_mahalanobis
            out_c += [int(c)] * int(keep.sum())
            out_o += [None] + [o for o in offs[1:][keep[1:]]]
        trajs = [
            self.dq[c] if o is None else deform(self.dq[c], o, ends.blend) for c, o in zip(out_c, out_o, strict=True)
        ]
        return out_c, out_o, trajs

    def keep(self, dist: np.ndarray, room: int) -> np.ndarray:
        """A node keeps at most K children: the ones nearest the goal."""
        return np.argsort(dist, kind="stable")[: max(0, room)]


@dataclass(frozen=True)
class CollisionRepair:
    """Collision repair of the drawn columns none of whose candidates was valid.

    Per such column (at most ``config.repair_per_extension`` of them, in drawing order) the
    candidate with the fewest colliding waypoints is bent by
    :func:`~bayeskino.planning.deform.repair` — an interior bump, and with
    ``config.repair_endpoint`` an endpoint offset within the type's Mahalanobis bound (the
    end effector held where it was when that end already reached the goal) — and re-checked
    densely with ``is_valid``. Without ``repair_endpoint`` only candidates whose end is valid
    are tried (a bump cannot move the end). Where that fails and ``config.repair_nullspace`` is
    on, the primitive is moved in the null space of the tool task instead.

    Attributes:
        space: the sample space (column -> state index).
        ends: the endpoint model.
        bumps: (B, P) the bump basis (:func:`~bayeskino.planning.deform.bump_basis`).
        clearance: ``(B, J) -> (B,)`` signed obstacle clearance, m.
        is_valid: ``(B, J) -> (B,)`` the validity checker of the re-check.
        goal: the goal test (position, δ, ``ee_position``).
        config: the ``repair_*`` and ``nullspace_max_offset`` settings, ``max_mahalanobis``
            and ``waypoint_step``.
    """

    space: SampleSpace
    ends: EndpointModel
    bumps: np.ndarray
    clearance: ClearanceFn
    is_valid: StateValidityChecker
    goal: GoalTest
    config: PlannerConfig

    def _recheck(self, q: np.ndarray) -> tuple[bool, int]:
        """A proposed repair checked at the planner's resolution: (valid, configurations checked)."""
        dense = checkpoints(q, self.config.waypoint_step)
        return bool(np.all(np.asarray(self.is_valid(dense), bool))), int(dense.shape[0])

    def __call__(
        self,
        q_par: np.ndarray,
        cand_cols: list[int],
        cand_offs: list[np.ndarray | None],
        trajs: list[np.ndarray],
        seg_flags: list[np.ndarray],
        ok: list[bool],
    ) -> list[RepairResult]:
        """Per repair tried: candidate index, repaired trajectory (None: failed), endpoint offset, checks."""
        config, ends, endpoint = self.config, self.ends, self.config.repair_endpoint
        ee_position, goal, tol = self.goal.ee_position, self.goal.position, self.goal.tolerance
        out: list[RepairResult] = []
        seen: set[int] = set()
        for c in cand_cols:
            if c in seen:
                continue
            seen.add(c)
            idx = [i for i, cc in enumerate(cand_cols) if cc == c]
            if any(ok[i] for i in idx):
                continue
            viable = [i for i in idx if endpoint or seg_flags[i][-1]]
            if not viable:
                continue
            i = min(viable, key=lambda v: (int(np.count_nonzero(~seg_flags[v])), v))
            k = int(self.space.variant_state[c])
            off0 = np.zeros(q_par.size) if cand_offs[i] is None else np.asarray(cand_offs[i], float)
            e0 = trajs[i][-1]
            hold = None
            if endpoint:
                ee_end = np.asarray(ee_position((q_par + e0)[None]), float)[0]
                hold = ee_end if float(np.linalg.norm(ee_end - goal)) <= tol else None
            res = repair(
                q_par + trajs[i],
                self.bumps,
                self.clearance,
                target=config.repair_clearance,
                max_offset=config.repair_max_offset,
                steps=config.repair_steps,
                blend=ends.blend if endpoint else None,
                cov=ends.cov[k] if endpoint else None,
                bound_end=ends.bound(k, e0, config.max_mahalanobis) if endpoint else None,
                ee_position=ee_position,
                ee_hold=hold,
            )
            valid = False
            n_checked = 0
            t_new: np.ndarray | None = None
            new_off = cand_offs[i]
            if res is not None:
                coef, delta = res
                t_new = trajs[i] + self.bumps.T @ coef + ends.blend[:, None] * delta
                if hold is not None and float(np.linalg.norm(ee_position((q_par + t_new[-1])[None])[0] - goal)) > tol:
                    t_new = None  # the repair lost the goal
                if t_new is not None:
                    valid, n = self._recheck(q_par + t_new)
                    n_checked += n
                new_off = off0 + delta if np.any(delta) or cand_offs[i] is not None else None
            if not valid and config.repair_nullspace != "off":
                # the tool's path is fine, the arm is in the way: move the elbow, keep the tool
                task = (
                    getattr(ee_position, "task_points", ee_position)
                    if config.repair_nullspace == "pose"
                    else ee_position
                )
                q_ns = nullspace_repair(
                    q_par + trajs[i],
                    self.bumps,
                    ends.blend,
                    self.clearance,
                    task,
                    target=config.repair_clearance,
                    max_offset=config.nullspace_max_offset,
                )
                if q_ns is not None:
                    ok_ns, n = self._recheck(q_ns)
                    n_checked += n
                    if ok_ns:
                        valid, t_new = True, q_ns - q_par
                        new_off = off0 + (t_new[-1] - trajs[i][-1])
            if res is None and not valid and config.repair_nullspace == "off":
                continue
            out.append((i, t_new if valid else None, new_off, n_checked))
            if len(out) >= config.repair_per_extension:
                break
        return out
