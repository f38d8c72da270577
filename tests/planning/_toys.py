"""Hand-made posteriors, libraries and a pure-numpy planar-arm world for the planning tests.

The world: a planar arm of three links (lengths ``LINKS``) at the origin among circles; the
end effector is the tip, padded with z = 0. A link is a thin capsule of radius ``LINK_RADIUS``.
"""

from __future__ import annotations

import numpy as np

from bayeskino.containers import (
    CNMPConfig,
    HSMMConfig,
    HSMMPosterior,
    PrimitiveLibrary,
    RobotSpec,
    Segment,
    Variant,
)

LINKS = np.array([0.5, 0.4, 0.3])
LINK_RADIUS = 0.01
Q_LIM = np.array([np.pi, 2.6, 2.6])


def fk_points(q: np.ndarray) -> np.ndarray:
    """(B, 4, 2) joint positions (base, elbow, wrist, tip) of the planar arm."""
    q = np.atleast_2d(q)
    ang = np.cumsum(q, axis=1)
    steps = LINKS[None, :, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    pts = np.concatenate([np.zeros((q.shape[0], 1, 2)), np.cumsum(steps, axis=1)], axis=1)
    return pts


def ee_position(q: np.ndarray) -> np.ndarray:
    pts = fk_points(q)[:, -1]
    return np.concatenate([pts, np.zeros((pts.shape[0], 1))], axis=1)


class CircleWorld:
    """is_valid / check_motion for circles (cx, cy, r); counts calls."""

    def __init__(self, circles: np.ndarray) -> None:
        self.circles = np.asarray(circles, float).reshape(-1, 3)
        self.calls = 0

    def is_valid(self, q: np.ndarray) -> np.ndarray:
        self.calls += 1
        q = np.atleast_2d(q)
        ok = np.all(np.abs(q) <= Q_LIM, axis=1)
        if self.circles.size == 0:
            return ok
        pts = fk_points(q)
        a, b = pts[:, :-1, None, :], pts[:, 1:, None, :]  # (B, 3, 1, 2)
        c = self.circles[None, None, :, :2]
        ab = b - a
        t = np.clip(np.sum((c - a) * ab, -1) / np.sum(ab * ab, -1), 0, 1)
        d = np.linalg.norm(a + t[..., None] * ab - c, axis=-1)  # (B, 3, C)
        return ok & np.all(d > self.circles[None, None, :, 2] + LINK_RADIUS, axis=(1, 2))

    def check_motion(self, q: np.ndarray) -> bool:
        return bool(np.all(self.is_valid(q)))

    def clearance(self, q: np.ndarray) -> np.ndarray:
        """(B,) signed distance of the link capsules to the nearest circle, m (inf without circles)."""
        q = np.atleast_2d(q)
        if self.circles.size == 0:
            return np.full(q.shape[0], np.inf)
        pts = fk_points(q)
        a, b = pts[:, :-1, None, :], pts[:, 1:, None, :]
        c = self.circles[None, None, :, :2]
        ab = b - a
        t = np.clip(np.sum((c - a) * ab, -1) / np.sum(ab * ab, -1), 0, 1)
        d = np.linalg.norm(a + t[..., None] * ab - c, axis=-1) - self.circles[None, None, :, 2] - LINK_RADIUS
        return d.min(axis=(1, 2))


def fcl_contact(q_dense: np.ndarray, circles: np.ndarray) -> bool:
    """Independent re-check with python-fcl: links as capsules, circles as tall cylinders."""
    import fcl

    circles = np.asarray(circles, float).reshape(-1, 3)
    obs = [fcl.CollisionObject(fcl.Cylinder(r, 1.0), fcl.Transform(np.array([x, y, 0.0]))) for x, y, r in circles]
    if not obs:
        return False
    manager = fcl.DynamicAABBTreeCollisionManager()
    manager.registerObjects(obs)
    manager.setup()
    pts = fk_points(q_dense)
    for row in pts:
        for i in range(3):
            a, b = row[i], row[i + 1]
            mid = np.r_[(a + b) / 2, 0.0]
            d = b - a
            length = float(np.linalg.norm(d))
            ang = np.arctan2(d[1], d[0])
            # capsule axis is z; rotate z onto the link direction (about y by 90°, then about z)
            ry = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float)
            rz = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
            link = fcl.CollisionObject(fcl.Capsule(LINK_RADIUS, length), fcl.Transform(rz @ ry, mid))
            req = fcl.CollisionRequest()
            data = fcl.CollisionData(request=req)
            manager.collide(link, data, fcl.defaultCollisionCallback)
            if data.result.is_collision:
                return True
    return False


def min_jerk(p: int) -> np.ndarray:
    tau = np.linspace(0, 1, p)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def make_library(
    slice_name: str,
    types: dict[int, dict],
    *,
    n_e: int = 10,
    num_phase: int = 25,
    seed: int,
) -> PrimitiveLibrary:
    """Hand-made library. ``types[state] = {"mean": (J,), "std": float, "shake": (joint, amp, cycles)?}``."""
    rng = np.random.default_rng(seed)
    states = tuple(sorted(types))
    j = len(next(iter(types.values()))["mean"])
    s = min_jerk(num_phase)
    tau = np.linspace(0, 1, num_phase)
    variants = []
    for st in states:
        spec = types[st]
        ends = spec["mean"] + spec["std"] * rng.standard_normal((n_e, j))
        raw = rng.gamma(2.0, size=n_e)
        scores = raw / raw.sum()
        for i in range(n_e):
            dq = s[:, None] * ends[i][None, :]
            if "shake" in spec:
                jj, amp, cyc = spec["shake"]
                dq[:, jj] += amp * np.sin(2 * np.pi * cyc * tau) * np.sin(np.pi * tau) ** 2
            variants.append(Variant(st, i, dq, ends[i], loss=float(-np.log(scores[i])), score=float(scores[i])))
    k = len(states)
    return PrimitiveLibrary(
        slice_name=slice_name,
        config=CNMPConfig(num_phase=num_phase),
        states=states,
        weights={},
        phase=tau,
        target_scale=np.ones((k, j)),
        variance_scale=np.ones(k),
        endpoint_mean=np.stack([types[st]["mean"] for st in states]).astype(float),
        endpoint_cov=np.stack([np.eye(j) * types[st]["std"] ** 2 for st in states]),
        variants=tuple(variants),
    )


def make_posterior(
    slice_name: str,
    mean_transition: np.ndarray,
    reference: list[list[int]],
    *,
    durations: dict[int, float] | None = None,
    chains: int = 2,
    draws: int = 10,
    concentration: float = 2000.0,
    noise: float = 1e-3,
    dt: float = 0.02,
    seed: int,
) -> HSMMPosterior:
    """Hand-made relabelled posterior: Dirichlet draws around ``mean_transition`` (K, K).

    Every off-diagonal entry gets at least ``noise`` mass before the draw (what a real
    posterior leaves on edges the data never used); the diagonal is zero.
    ``reference`` lists each demo's state sequence (one sample per segment, enough for the
    start and finishing sets). ``durations[state]`` is the mean duration in samples (Poisson).
    """
    rng = np.random.default_rng(seed)
    k = mean_transition.shape[0]
    base = np.asarray(mean_transition, float) + noise
    np.fill_diagonal(base, 0.0)
    empty = base.sum(1) == 0
    base[empty] = 1.0 - np.eye(k)[empty]  # rows the data never leave: flat prior
    base /= base.sum(1, keepdims=True)
    tr = np.zeros((chains, draws, k, k))
    for c in range(chains):
        for d in range(draws):
            for i in range(k):
                row = np.zeros(k)
                off = np.arange(k) != i
                row[off] = rng.dirichlet(concentration * base[i, off] + 1e-3)
                tr[c, d, i] = row
    durations = durations or {}
    rate = np.array([max(durations.get(s, 50.0) - 1.0, 0.5) for s in range(k)])
    dp = np.tile(rate[None, None, :, None], (chains, draws, 1, 1)) * rng.uniform(0.97, 1.03, (chains, draws, k, 1))
    refs = [np.repeat(np.array(r, int), 3) for r in reference]
    segs = []
    for n, r in enumerate(reference):
        for i, st in enumerate(r):
            segs.append(Segment(n, 3 * i, 3 * i + 3, st))
    return HSMMPosterior(
        slice_name=slice_name,
        config=HSMMConfig(max_states=k),
        transition=tr,
        initial=np.full((chains, draws, k), 1.0 / k),
        duration_family="poisson",
        duration_params=dp,
        emission_mean=np.zeros((chains, draws, k, 1)),
        emission_cov=np.ones((chains, draws, k, 1, 1)),
        state_draws=tuple(np.tile(r[None, None], (chains, draws, 1)) for r in refs),
        log_likelihood=np.zeros((chains, draws, len(refs))),
        log_joint=np.zeros((chains, draws)),
        reference=tuple(segs),
        reference_states=tuple(refs),
        used_states=np.unique(np.concatenate(refs)),
        feature_mean=np.zeros(1),
        feature_scale=np.ones(1),
        offsets=np.zeros(len(refs), int),
        dt=dt,
    )


def toy_spec(num_joints: int = 3) -> RobotSpec:
    """A RobotSpec with Gen3-like limits (J1–J4 1.3963 rad/s, 4.94 rad/s²; J5–J7 1.2218, 9.5)."""
    j = num_joints
    big = np.arange(j) < (4 if j == 7 else j - 1)
    return RobotSpec(
        name=f"toy{j}",
        urdf="<robot name='toy'/>",
        joint_names=tuple(f"joint_{i + 1}" for i in range(j)),
        link_names=("base", *tuple(f"link_{i + 1}" for i in range(j))),
        joint_origins=np.tile(np.eye(4), (j, 1, 1)),
        fixed_origins=np.zeros((0, 4, 4)),
        q_min=-np.full(j, np.pi),
        q_max=np.full(j, np.pi),
        continuous=np.zeros(j, bool),
        qd_max=np.where(big, 1.3963, 1.2218),
        qdd_max=np.where(big, 4.94, 9.5),
        effort_max=np.full(j, 10.0),
        capsule_link=np.array([1]),
        capsule_a=np.zeros((1, 3)),
        capsule_b=np.array([[0.0, 0.0, 0.1]]),
        capsule_radius=np.array([0.05]),
        ee_link=f"link_{j}",
    )


# --- the two toy slices -------------------------------------------------------------------

#: A "reach" slice over labels 2, 5, 7 of an 8-state posterior: 2 -> {5, 7}, 5 <-> 7, 7 -> 2.
REACH_T = np.zeros((8, 8))
REACH_T[2, [5, 7]] = 0.5
REACH_T[5, [2, 7]] = [0.3, 0.7]
REACH_T[7, [2, 5]] = [0.5, 0.5]
REACH_REF = [[2, 5, 7], [2, 7, 5, 7], [2, 5, 7]]
REACH_TYPES = {
    2: {"mean": np.array([0.35, -0.2, 0.1]), "std": 0.15},
    5: {"mean": np.array([-0.15, 0.3, -0.2]), "std": 0.15},
    7: {"mean": np.array([0.1, 0.1, 0.3]), "std": 0.15},
}

#: A "place" slice whose middle type (4) is the shake: 1 -> 3 -> 4 -> 6 -> 8, loops 3 -> 1, 8 -> 6.
SHAKE = 4
PLACE_T = np.zeros((10, 10))
PLACE_T[1, 3] = 1.0
PLACE_T[3, [1, 4]] = [0.4, 0.6]
PLACE_T[4, 6] = 1.0
PLACE_T[6, 8] = 1.0
PLACE_T[8, 6] = 1.0
PLACE_REF = [[1, 3, 4, 6, 8], [1, 3, 1, 3, 4, 6, 8], [1, 3, 4, 6, 8, 6, 8]]
PLACE_TYPES = {
    1: {"mean": np.array([0.3, -0.1, 0.0]), "std": 0.12},
    3: {"mean": np.array([0.2, 0.2, -0.1]), "std": 0.12},
    4: {"mean": np.array([0.0, 0.0, 0.0]), "std": 0.01, "shake": (2, 0.015, 6)},
    6: {"mean": np.array([-0.2, 0.25, 0.1]), "std": 0.12},
    8: {"mean": np.array([0.1, -0.2, 0.2]), "std": 0.12},
}
#: shake: 6 cycles over a 2 s mean duration -> 3 Hz
PLACE_DURATIONS = {1: 60.0, 3: 60.0, 4: 100.0, 6: 60.0, 8: 60.0}


#: The reach tests' start posture (rad), goal point (m) and two circles off the direct route (x, y, r).
REACH_Q0 = np.array([0.0, 0.5, 0.5])
REACH_GOAL = np.array([0.3, 1.0, 0.0])
REACH_EASY = np.array([[0.9, -0.3, 0.1], [-0.5, 0.5, 0.1]])


def reach_space_and_library():
    """The planning tests' reach slice: the sample space of a toy posterior and library (seeds 0, 1, 0)."""
    from bayeskino.planning import build_sample_space

    post = make_posterior("pick", REACH_T, REACH_REF, seed=0)
    lib = make_library("pick", REACH_TYPES, seed=1)
    return build_sample_space(post, lib, seed=0), lib
