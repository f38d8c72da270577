"""Serial-chain kinematics in pure numpy: URDF parsing, batched FK, Jacobian and IK.

This module sits below the stages (the numpy-only :mod:`bayeskino.demos` uses it to turn
task-space keyposes into joint angles). It is also the "compiled fast path" of
:class:`bayeskino.robot.Robot`: the vectorised product of transforms here is tested equal to
pytorch-kinematics to 1e-9.

Frames: ``fk`` returns every frame of ``RobotSpec.link_names`` in the robot base frame:
the base (identity), the child link of each joint, then the fixed frames after the last joint
(for the Gen3: ``end_effector_link`` = tool flange, ``tool_frame`` = gripper TCP 0.12 m beyond).
"""

from __future__ import annotations

import functools
import importlib.resources
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import RobotError, ValidationError

__all__ = [
    "IKResult",
    "ee_pose",
    "fk",
    "fk_columns",
    "gen3_spec",
    "ik",
    "jacobian",
    "parse_urdf",
    "pose_error",
    "quaternion_to_rotation",
    "rotation_to_quaternion",
    "rpy_to_rotation",
    "sample_configurations",
    "wrap_continuous",
]

_BAYESKINO_NS = "https://bayeskino.invalid/urdf"


# --------------------------------------------------------------------------------------------
# small rotation helpers
# --------------------------------------------------------------------------------------------


def rpy_to_rotation(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll/pitch/yaw to a rotation matrix, R = Rz(yaw) Ry(pitch) Rx(roll).

    Args:
        rpy: (..., 3) angles in rad.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    rpy = np.asarray(rpy, dtype=float)
    cr, cp, cy = np.cos(rpy[..., 0]), np.cos(rpy[..., 1]), np.cos(rpy[..., 2])
    sr, sp, sy = np.sin(rpy[..., 0]), np.sin(rpy[..., 1]), np.sin(rpy[..., 2])
    # Exact zeros for the quarter and half turns URDFs are full of (cos(pi/2) = 6e-17 otherwise).
    cr, cp, cy, sr, sp, sy = (np.where(np.abs(v) < 1e-15, 0.0, v) for v in (cr, cp, cy, sr, sp, sy))
    out = np.empty((*rpy.shape[:-1], 3, 3))
    out[..., 0, 0] = cy * cp
    out[..., 0, 1] = cy * sp * sr - sy * cr
    out[..., 0, 2] = cy * sp * cr + sy * sr
    out[..., 1, 0] = sy * cp
    out[..., 1, 1] = sy * sp * sr + cy * cr
    out[..., 1, 2] = sy * sp * cr - cy * sr
    out[..., 2, 0] = -sp
    out[..., 2, 1] = cp * sr
    out[..., 2, 2] = cp * cr
    return out


def rotation_to_quaternion(rot: np.ndarray) -> np.ndarray:
    """Rotation matrices to unit quaternions (w, x, y, z) with w >= 0.

    Args:
        rot: (..., 3, 3) rotation matrices.

    Returns:
        (..., 4) quaternions.
    """
    r = np.asarray(rot, dtype=float)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    # Shepperd's method: build all four candidates, keep the numerically largest.
    cand = np.stack(
        [
            np.stack([1 + m00 + m11 + m22, r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0],
                      r[..., 1, 0] - r[..., 0, 1]], -1),
            np.stack([r[..., 2, 1] - r[..., 1, 2], 1 + m00 - m11 - m22, r[..., 0, 1] + r[..., 1, 0],
                      r[..., 0, 2] + r[..., 2, 0]], -1),
            np.stack([r[..., 0, 2] - r[..., 2, 0], r[..., 0, 1] + r[..., 1, 0], 1 - m00 + m11 - m22,
                      r[..., 1, 2] + r[..., 2, 1]], -1),
            np.stack([r[..., 1, 0] - r[..., 0, 1], r[..., 0, 2] + r[..., 2, 0], r[..., 1, 2] + r[..., 2, 1],
                      1 - m00 - m11 + m22], -1),
        ],
        -2,
    )  # fmt: skip
    diag = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, k[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quaternion_to_rotation(quat: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) to rotation matrices.

    Args:
        quat: (..., 4) quaternions (normalised here).

    Returns:
        (..., 3, 3) rotation matrices.
    """
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def _transform(xyz: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rpy_to_rotation(rpy)
    t[:3, 3] = xyz
    return t


# --------------------------------------------------------------------------------------------
# URDF parsing
# --------------------------------------------------------------------------------------------


def _floats(text: str | None, n: int, where: str, default: str) -> np.ndarray:
    raw = (text if text is not None else default).split()
    try:
        v = np.array([float(x) for x in raw])
    except ValueError as exc:
        raise RobotError(f"{where}: expected {n} numbers, got {text!r}.") from exc
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise RobotError(f"{where}: expected {n} finite numbers, got {text!r}.")
    return v


def _origin(el: ET.Element | None, where: str) -> np.ndarray:
    if el is None:
        return np.eye(4)
    return _transform(
        _floats(el.get("xyz"), 3, f"{where} xyz", "0 0 0"), _floats(el.get("rpy"), 3, f"{where} rpy", "0 0 0")
    )


def _link_capsules(link: ET.Element) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Capsules of one link: ``capsule_cap_a``/``capsule_cap_b`` spheres, else a ``capsule`` cylinder."""
    name = link.get("name")
    by_name: dict[str, ET.Element] = {}
    for col in link.findall("collision"):
        cname = col.get("name", "")
        for role in ("capsule_cap_a", "capsule_cap_b", "capsule"):
            # "capsule" or "<link>_capsule" (MuJoCo wants geom names unique across links).
            if cname == role or cname.endswith("_" + role):
                by_name[role] = col
                break
    if "capsule_cap_a" in by_name and "capsule_cap_b" in by_name:
        ends = []
        for key in ("capsule_cap_a", "capsule_cap_b"):
            col = by_name[key]
            sph = col.find("geometry/sphere")
            if sph is None:
                raise RobotError(f"link {name!r}: collision {key!r} must hold a <sphere>.")
            ends.append((_origin(col.find("origin"), f"link {name} {key}")[:3, 3], float(sph.get("radius", "nan"))))
        (a, ra), (b, rb) = ends
        if not (ra > 0 and np.isclose(ra, rb)):
            raise RobotError(f"link {name!r}: capsule caps need the same positive radius, got {ra} and {rb}.")
        return [(a, b, ra)]
    if "capsule" in by_name:
        col = by_name["capsule"]
        cyl = col.find("geometry/cylinder")
        if cyl is None:
            raise RobotError(f"link {name!r}: collision 'capsule' must hold a <cylinder> (or add the two caps).")
        t = _origin(col.find("origin"), f"link {name} capsule")
        half = 0.5 * float(cyl.get("length", "nan"))
        r = float(cyl.get("radius", "nan"))
        if not (half >= 0 and r > 0):
            raise RobotError(f"link {name!r}: capsule cylinder needs a length >= 0 and radius > 0.")
        return [(t[:3, 3] - half * t[:3, 2], t[:3, 3] + half * t[:3, 2], r)]
    return []


def parse_urdf(text: str, *, ee_link: str = "tool_frame", default_acceleration: float | None = None) -> RobotSpec:
    """Parse a serial-chain URDF into a numpy-only :class:`RobotSpec`.

    The chain runs from the root link to ``ee_link``: revolute and continuous joints are the
    actuated joints; fixed joints are allowed only after the last actuated joint (tool frames).
    Continuous joints get ``q_min = -inf``, ``q_max = inf`` and ``continuous = True``.
    Collision capsules come from ``<collision>`` elements named ``capsule_cap_a`` and
    ``capsule_cap_b`` (spheres at the segment ends) or, failing those, ``capsule`` (a cylinder
    whose axis is the segment); a ``<link>_`` prefix on these names is allowed. Acceleration limits come from a
    ``<bayeskino:acceleration value=...>`` child of each joint (namespace
    ``https://bayeskino.invalid/urdf``), else from ``default_acceleration``.

    Args:
        text: the URDF XML text.
        ee_link: name of the end-effector frame (the last frame of the chain).
        default_acceleration: acceleration limit (rad/s^2) for joints without one, or None to
            require one on every joint.

    Returns:
        The parsed robot.

    Raises:
        RobotError: malformed XML, a branching or broken chain, an unsupported joint type, a
            missing limit.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotError(f"URDF is not valid XML ({exc}); check the file.") from exc
    if root.tag != "robot":
        raise RobotError(f"URDF root element must be <robot>, got <{root.tag}>.")
    links = {el.get("name"): el for el in root.findall("link")}
    joints = root.findall("joint")
    child_of: dict[str, ET.Element] = {}
    for j in joints:
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise RobotError(f"joint {j.get('name')!r} needs <parent link=...> and <child link=...>.")
        child_of[child.get("link", "")] = j
    if ee_link not in links:
        raise RobotError(f"ee_link {ee_link!r} is not a link of the URDF; links are {sorted(links)}.")
    # Walk from the end effector back to the root: a serial chain has exactly one path.
    path: list[ET.Element] = []
    cur = ee_link
    while cur in child_of:
        j = child_of[cur]
        path.append(j)
        cur = j.find("parent").get("link", "")  # type: ignore[union-attr]
        if len(path) > len(joints):
            raise RobotError("URDF joints form a loop; a serial chain is required.")
    base = cur
    path.reverse()
    kinds = [j.get("type") for j in path]
    for j, kind in zip(path, kinds):
        if kind not in ("revolute", "continuous", "fixed"):
            raise RobotError(f"joint {j.get('name')!r}: type {kind!r} is not supported (revolute, continuous, fixed).")
    actuated = [i for i, k in enumerate(kinds) if k != "fixed"]
    if not actuated:
        raise RobotError("the chain to ee_link has no revolute or continuous joint.")
    if actuated != list(range(len(actuated))):
        raise RobotError("fixed joints are supported only after the last actuated joint (tool frames).")

    joint_names, link_names = [], [base]
    origins, axes, q_min, q_max, cont, qd, qdd, eff = [], [], [], [], [], [], [], []
    fixed = []
    for j, kind in zip(path, kinds):
        jname = j.get("name", "")
        link_names.append(j.find("child").get("link", ""))  # type: ignore[union-attr]
        org = _origin(j.find("origin"), f"joint {jname} origin")
        if kind == "fixed":
            fixed.append(org)
            continue
        joint_names.append(jname)
        origins.append(org)
        ax_el = j.find("axis")
        axis = _floats(None if ax_el is None else ax_el.get("xyz"), 3, f"joint {jname} axis", "1 0 0")
        if np.linalg.norm(axis) < 1e-12:
            raise RobotError(f"joint {jname!r}: axis must be non-zero.")
        axes.append(axis / np.linalg.norm(axis))
        lim = j.find("limit")
        if lim is None or lim.get("velocity") is None or lim.get("effort") is None:
            raise RobotError(f"joint {jname!r}: needs <limit velocity=... effort=...>.")
        qd.append(float(lim.get("velocity", "nan")))
        eff.append(float(lim.get("effort", "nan")))
        if kind == "continuous":
            q_min.append(-np.inf)
            q_max.append(np.inf)
            cont.append(True)
        else:
            if lim.get("lower") is None or lim.get("upper") is None:
                raise RobotError(f"revolute joint {jname!r}: needs lower and upper limits.")
            q_min.append(float(lim.get("lower", "nan")))
            q_max.append(float(lim.get("upper", "nan")))
            cont.append(False)
        acc = j.find(f"{{{_BAYESKINO_NS}}}acceleration")
        if acc is not None:
            qdd.append(float(acc.get("value", "nan")))
        elif default_acceleration is not None:
            qdd.append(float(default_acceleration))
        else:
            raise RobotError(
                f"joint {jname!r}: no <bayeskino:acceleration value=...> element; add one or pass default_acceleration."
            )

    cap_link, cap_a, cap_b, cap_r = [], [], [], []
    for li, lname in enumerate(link_names):
        if lname not in links:
            raise RobotError(f"link {lname!r} is used by a joint but not declared.")
        for a, b, r in _link_capsules(links[lname]):
            cap_link.append(li)
            cap_a.append(a)
            cap_b.append(b)
            cap_r.append(r)
    try:
        return RobotSpec(
            name=root.get("name", ""),
            urdf=text,
            joint_names=tuple(joint_names),
            link_names=tuple(link_names),
            joint_origins=np.array(origins),
            fixed_origins=np.array(fixed).reshape(len(fixed), 4, 4),
            q_min=np.array(q_min),
            q_max=np.array(q_max),
            continuous=np.array(cont),
            qd_max=np.array(qd),
            qdd_max=np.array(qdd),
            effort_max=np.array(eff),
            capsule_link=np.array(cap_link, dtype=np.int64),
            capsule_a=np.array(cap_a).reshape(-1, 3),
            capsule_b=np.array(cap_b).reshape(-1, 3),
            capsule_radius=np.array(cap_r),
            ee_link=ee_link,
            joint_axes=np.array(axes),
        )
    except ValidationError as exc:
        raise RobotError(f"URDF gives an invalid robot: {exc}") from exc


@functools.cache
def gen3_spec() -> RobotSpec:
    """The shipped Kinova Gen3 7-DoF with a Robotiq 2F-85-sized tool frame (cached).

    End effector: ``tool_frame``, 0.12 m beyond the flange along its +z.
    """
    text = importlib.resources.files("bayeskino").joinpath("assets/gen3.urdf").read_text()
    return parse_urdf(text, ee_link="tool_frame")


# --------------------------------------------------------------------------------------------
# forward kinematics and Jacobian
# --------------------------------------------------------------------------------------------


def _as_batch(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != spec.num_joints:
        raise ValidationError(f"q must have shape (B, {spec.num_joints}), got {q.shape}; use q[None] for one pose.")
    return q


@functools.cache
def _axis_kind(spec: RobotSpec) -> tuple[int, ...]:
    """Per joint: +1 axis +z, -1 axis -z, 0 general axis (Rodrigues)."""
    out = []
    for a in spec.joint_axes:
        out.append(1 if np.allclose(a, [0, 0, 1]) else -1 if np.allclose(a, [0, 0, -1]) else 0)
    return tuple(out)


def _lincomb(coef: np.ndarray, cols: list[np.ndarray]) -> np.ndarray | float:
    """sum_m coef[m] * cols[m], skipping zero coefficients (URDF rotations are mostly signed permutations)."""
    out: np.ndarray | float = 0.0
    for m in range(3):
        cm = coef[m]
        if cm == 0.0:
            continue
        term = cols[m] if cm == 1.0 else -cols[m] if cm == -1.0 else cm * cols[m]
        out = term if isinstance(out, float) else out + term
    return out


def fk_columns(
    spec: RobotSpec, q: np.ndarray, *, component_first: bool = False
) -> list[tuple[list[np.ndarray], np.ndarray]]:
    """FK as columns: the fast kernel behind :func:`fk`, without assembling 4x4 matrices.

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.
        component_first: return (3, B) arrays (x, y, z rows contiguous) instead of (B, 3);
            the batched collision kernels work in that layout.

    Returns:
        Per frame of ``spec.link_names``: ``([x, y, z], p)``, the rotation's columns and the
        origin, each (B, 3) in the base frame ((3, B) with ``component_first``).
    """
    q = _as_batch(spec, q)
    b, nj = q.shape
    kinds = _axis_kind(spec)
    # Computed in the (3, B) layout: every arithmetic step then runs on contiguous rows.
    c, s = np.cos(q.T), np.sin(q.T)  # (J, B)
    cols = [np.zeros((3, b)) for _ in range(3)]
    for k in range(3):
        cols[k][k] = 1.0
    pos = np.zeros((3, b))
    frames = [(cols, pos)]

    def step(cols: list[np.ndarray], pos: np.ndarray, origin: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        # A rotation has no zero column, so every new column is an array.
        new_cols = [_lincomb(origin[:3, k], cols) for k in range(3)]
        dp = _lincomb(origin[:3, 3], cols)
        return new_cols, (pos if isinstance(dp, float) else pos + dp)  # type: ignore[return-value]

    for j in range(nj):
        cols, pos = step(cols, pos, spec.joint_origins[j])
        if kinds[j] != 0:
            # Right-multiplying by Rz(q) mixes only the first two columns.
            cj, sj = c[j], kinds[j] * s[j]
            x, y = cols[0], cols[1]
            cols = [x * cj + y * sj, y * cj - x * sj, cols[2]]
        else:
            r = _axis_angle(spec.joint_axes[j], c[j], s[j])  # (B, 3, 3)
            cols = [sum(r[:, m, k] * cols[m] for m in range(3)) for k in range(3)]
        frames.append((cols, pos))
    for k in range(len(spec.link_names) - nj - 1):
        cols, pos = step(cols, pos, spec.fixed_origins[k])
        frames.append((cols, pos))
    if component_first:
        return frames
    return [([col.T for col in cols], pos.T) for cols, pos in frames]


def fk(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Forward kinematics of every frame in ``spec.link_names``, vectorised over the batch.

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.

    Returns:
        (B, L, 4, 4) base-from-link transforms, m.
    """
    q = _as_batch(spec, q)
    frames = fk_columns(spec, q, component_first=True)
    out = np.zeros((q.shape[0], len(frames), 4, 4))
    for li, (cols, pos) in enumerate(frames):
        for k in range(3):
            out[:, li, :3, k] = cols[k].T
        out[:, li, :3, 3] = pos.T
    out[:, :, 3, 3] = 1.0
    return out


def _axis_angle(axis: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + s[:, None, None] * k + (1 - c)[:, None, None] * (k @ k)


def ee_pose(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Pose of the end-effector frame ``spec.ee_link``.

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.

    Returns:
        (B, 4, 4) base-from-tool transforms, m.
    """
    return fk(spec, q)[:, spec.ee_index]


def _jacobian_from_frames(spec: RobotSpec, frames: np.ndarray, ee_index: int) -> np.ndarray:
    p_ee = frames[:, ee_index, :3, 3]
    joint_frames = frames[:, 1 : spec.num_joints + 1]  # child link of each joint
    w = np.einsum("bjik,jk->bji", joint_frames[:, :, :3, :3], spec.joint_axes)  # (B,J,3)
    v = np.cross(w, p_ee[:, None, :] - joint_frames[:, :, :3, 3])
    return np.concatenate([v, w], axis=2).transpose(0, 2, 1)


def jacobian(spec: RobotSpec, q: np.ndarray, *, link: str | None = None) -> np.ndarray:
    """Geometric Jacobian of a frame's origin, expressed in the base frame.

    Args:
        spec: the robot.
        q: (B, J) joint angles, rad.
        link: frame name (default ``spec.ee_link``).

    Returns:
        (B, 6, J): rows 0-2 linear velocity (m/rad), rows 3-5 angular velocity (rad/rad).
    """
    idx = spec.ee_index if link is None else spec.link_names.index(link)
    return _jacobian_from_frames(spec, fk(spec, q), idx)


def wrap_continuous(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Wrap the continuous joints of ``q`` (..., J) into (-pi, pi]; other joints unchanged."""
    q = np.array(q, dtype=float)
    w = np.pi - np.mod(np.pi - q, 2 * np.pi)
    return np.where(spec.continuous, w, q)


def sample_configurations(spec: RobotSpec, n: int, *, seed: int | np.random.Generator) -> np.ndarray:
    """Uniform random configurations within the joint limits (continuous joints in [-pi, pi)).

    Args:
        spec: the robot.
        n: number of configurations.
        seed: seed or generator.

    Returns:
        (n, J) joint angles, rad.
    """
    rng = np.random.default_rng(seed)
    lo, hi = spec.sampling_bounds()
    return rng.uniform(lo, hi, size=(n, spec.num_joints))


# --------------------------------------------------------------------------------------------
# inverse kinematics
# --------------------------------------------------------------------------------------------


def pose_error(current: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and rotation error vectors from ``current`` to ``target`` poses.

    Args:
        current: (B, 4, 4) poses.
        target: (B, 4, 4) poses.

    Returns:
        ``(dp, dw)``: (B, 3) position difference target - current (m) and (B, 3) rotation
        vector (axis times angle, rad, base frame) of ``R_target R_current^T``.
    """
    dp = target[:, :3, 3] - current[:, :3, 3]
    r = target[:, :3, :3] @ np.swapaxes(current[:, :3, :3], 1, 2)
    v = 0.5 * np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1)
    sin = np.linalg.norm(v, axis=1)
    cos = 0.5 * (np.trace(r, axis1=1, axis2=2) - 1.0)
    angle = np.arctan2(sin, cos)
    scale = np.where(sin > 1e-9, angle / np.maximum(sin, 1e-300), 1.0)
    dw = v * scale[:, None]
    # Near a half turn v vanishes: take the axis from the symmetric part instead.
    near_pi = (sin < 1e-4) & (cos < 0)
    if np.any(near_pi):
        rs = r[near_pi]
        d = np.clip((np.diagonal(rs, axis1=1, axis2=2) + 1.0) / 2.0, 0.0, None)
        ax = np.sqrt(d)
        k = np.argmax(d, axis=1)
        ref = rs[np.arange(len(rs)), k]  # row k, whose signs fix the other components
        ax = np.where(np.sign(ref + rs[np.arange(len(rs)), :, k]) < 0, -ax, ax)
        ax /= np.linalg.norm(ax, axis=1, keepdims=True)
        dw[near_pi] = ax * angle[near_pi, None]
    return dp, dw


@dataclass(frozen=True, slots=True, eq=False)
class IKResult:
    """Result of :func:`ik` for a batch of target poses.

    Attributes:
        q: (B, J) joint angles, rad (the best attempt also where ``success`` is False).
        success: (B,) bool, both tolerances met and joint limits respected.
        position_error: (B,) achieved position error, m.
        rotation_error: (B,) achieved rotation error, rad (0 for position-only IK).
    """

    q: np.ndarray
    success: np.ndarray
    position_error: np.ndarray
    rotation_error: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q", "success", "position_error", "rotation_error"):
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def all_succeeded(self) -> bool:
        """True when every target was solved."""
        return bool(np.all(self.success))


_STALL = 25


def _dls_solve(
    spec: RobotSpec,
    target: np.ndarray,
    q: np.ndarray,
    group: np.ndarray,
    *,
    position_only: bool,
    rot_weight: float,
    damping: float,
    max_iterations: int,
    max_step: float,
    pos_tol: float,
    rot_tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Damped least squares from starts ``q`` (N, J) towards ``target`` (N, 4, 4).

    Starts sharing a ``group`` id (N,) solve the same target: the whole group stops at the
    iteration in which one of its starts reaches the tolerances. A start also stops when its
    error has not improved by 1 % over ``_STALL`` iterations (stuck at a limit or a local
    minimum). Returns the final ``q`` and the position and rotation errors of each start.
    """
    lo, hi = spec.q_min, spec.q_max
    ee = spec.ee_index
    n = q.shape[0]
    active = np.ones(n, dtype=bool)
    pos_err = np.full(n, np.inf)
    rot_err = np.full(n, np.inf)
    best_cost = np.full(n, np.inf)
    since_best = np.zeros(n, dtype=np.int64)
    rows = slice(0, 3) if position_only else slice(0, 6)
    w = np.array([1.0, 1.0, 1.0, rot_weight, rot_weight, rot_weight])[rows]
    # Converge well inside the tolerance (Gauss-Newton takes one or two more steps for it).
    inner_p, inner_r = 0.1 * pos_tol, 0.1 * rot_tol
    for it in range(max_iterations + 1):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        frames = fk(spec, q[idx])
        dp, dw = pose_error(frames[:, ee], target[idx])
        pe = np.linalg.norm(dp, axis=1)
        re = np.zeros(idx.size) if position_only else np.linalg.norm(dw, axis=1)
        pos_err[idx], rot_err[idx] = pe, re
        solved = (pe <= inner_p) & (re <= inner_r)
        cost = pe / pos_tol + re / max(rot_tol, 1e-12)
        improved = cost < 0.99 * best_cost[idx]
        best_cost[idx] = np.where(improved, cost, best_cost[idx])
        since_best[idx] = np.where(improved, 0, since_best[idx] + 1)
        stalled = since_best[idx] > _STALL
        if np.any(solved):
            active[np.isin(group, group[idx[solved]])] = False
        active[idx[stalled]] = False
        if it == max_iterations:
            break
        keep = active[idx]
        idx, frames, dp, dw = idx[keep], frames[keep], dp[keep], dw[keep]
        if idx.size == 0:
            break
        jac = _jacobian_from_frames(spec, frames, ee)[:, rows] * w[None, :, None]
        err = np.concatenate([dp, dw], axis=1)[:, rows] * w[None]
        # Damping grows with the error: Gauss-Newton near the goal, gradient-like far from it.
        lam2 = (damping**2) * (1.0 + np.sum(err**2, axis=1))
        jjt = jac @ np.swapaxes(jac, 1, 2) + lam2[:, None, None] * np.eye(jac.shape[1])
        dq = np.einsum("bji,bj->bi", jac, np.linalg.solve(jjt, err[..., None])[..., 0])
        norm = np.linalg.norm(dq, axis=1, keepdims=True)
        dq *= np.minimum(1.0, max_step / np.maximum(norm, 1e-300))
        q[idx] = np.clip(q[idx] + dq, lo, hi)
    return q, pos_err, rot_err


def ik(
    spec: RobotSpec,
    target_pose: np.ndarray,
    *,
    seed: int | np.random.Generator,
    q_init: np.ndarray | None = None,
    restarts: int = 8,
    pos_tol: float = 1e-3,
    rot_tol: float = np.deg2rad(0.5),
    position_only: bool = False,
    rot_weight: float = 0.5,
    damping: float = 0.05,
    max_iterations: int = 150,
    max_step: float = 0.5,
    branch: str = "wrap",
) -> IKResult:
    """Inverse kinematics of ``spec.ee_link`` by damped least squares with random restarts.

    All starts (the warm start ``q_init`` if given, then uniform random configurations within
    the limits) run as one vectorised batch; revolute joints are clipped to their limits at
    every step. Of the starts that meet both tolerances, the one closest to ``q_init`` (or
    the first) is returned; targets that no start reaches get ``success = False`` and the
    closest attempt.

    Args:
        spec: the robot.
        target_pose: (4, 4) or (B, 4, 4) base-from-tool target poses, m.
        seed: seed or generator for the random restarts.
        q_init: (J,) or (B, J) warm start, rad, or None.
        restarts: number of random starts per target (besides ``q_init``).
        pos_tol: position tolerance, m.
        rot_tol: rotation tolerance, rad.
        position_only: ignore the target orientation.
        rot_weight: weight of rotation error (rad) relative to position error (m) in the steps.
        damping: damping factor lambda of the least squares.
        max_iterations: iterations per start.
        max_step: largest joint step per iteration (norm, rad).
        branch: ``"wrap"`` puts continuous joints in (-pi, pi]; ``"nearest"`` puts them on
            the 2 pi branch nearest ``q_init`` (needs ``q_init``; keeps paths short).

    Returns:
        An :class:`IKResult` with (B,) arrays (B = 1 for a single (4, 4) target).

    Raises:
        ValidationError: malformed target or warm start.
    """
    target = np.asarray(target_pose, dtype=float)
    if target.shape == (4, 4):
        target = target[None]
    if target.ndim != 3 or target.shape[1:] != (4, 4) or not np.all(np.isfinite(target)):
        raise ValidationError(f"target_pose must be a finite (4, 4) or (B, 4, 4) array, got shape {target.shape}.")
    if branch not in ("wrap", "nearest"):
        raise ValidationError(f"branch must be 'wrap' or 'nearest', got {branch!r}.")
    if branch == "nearest" and q_init is None:
        raise ValidationError("branch='nearest' needs q_init.")
    if restarts < 0:
        raise ValidationError(f"restarts must be >= 0, got {restarts}.")
    b, nj = target.shape[0], spec.num_joints
    rng = np.random.default_rng(seed)
    kw = dict(
        position_only=position_only,
        rot_weight=rot_weight,
        damping=damping,
        max_iterations=max_iterations,
        max_step=max_step,
        pos_tol=pos_tol,
        rot_tol=rot_tol,
    )
    q_best = np.zeros((b, nj))
    pe_best = np.full(b, np.inf)
    re_best = np.full(b, np.inf)
    q0 = None
    if q_init is not None:
        q0 = np.asarray(q_init, dtype=float)
        q0 = np.broadcast_to(q0, (b, nj)) if q0.shape == (nj,) else q0
        if q0.shape != (b, nj) or not np.all(np.isfinite(q0)):
            raise ValidationError(f"q_init must be a finite ({nj},) or ({b}, {nj}) array, got {np.shape(q_init)}.")
        # Phase 1: the warm start alone; it usually converges in a few steps near q_init.
        q_best, pe_best, re_best = _dls_solve(
            spec, target.copy(), np.clip(q0, spec.q_min, spec.q_max), np.arange(b), **kw
        )
    elif restarts == 0:
        raise ValidationError("no starts: give q_init or restarts >= 1.")
    ok = (pe_best <= pos_tol) & (re_best <= rot_tol)
    todo = np.flatnonzero(~ok)
    if todo.size and restarts > 0:
        # Phase 2: random restarts for the unsolved targets; a target stops at its first success.
        starts = sample_configurations(spec, todo.size * restarts, seed=rng)
        group = np.repeat(todo, restarts)
        q_r, pe_r, re_r = _dls_solve(spec, target[group], starts, group, **kw)
        ok_r = (pe_r <= pos_tol) & (re_r <= rot_tol)
        if q0 is not None:
            d = q_r - q0[group]
            rank = np.sum(np.where(spec.continuous, wrap_continuous(spec, d), d) ** 2, axis=1)
        else:
            rank = np.zeros(group.size)
        cost = pe_r / pos_tol + re_r / max(rot_tol, 1e-12)
        # Successes first (nearest q_init), then failures by their error.
        score = np.where(ok_r, rank, 1e6 + cost).reshape(todo.size, restarts)
        pick = todo.size and np.argmin(score, axis=1) + np.arange(todo.size) * restarts
        better = ok_r[pick] | (cost[pick] < pe_best[todo] / pos_tol + re_best[todo] / max(rot_tol, 1e-12))
        sel = todo[better]
        q_best[sel], pe_best[sel], re_best[sel] = q_r[pick][better], pe_r[pick][better], re_r[pick][better]
    if branch == "nearest":
        assert q0 is not None
        q_best = np.where(spec.continuous, q0 + wrap_continuous(spec, q_best - q0), q_best)
    else:
        q_best = wrap_continuous(spec, q_best)
    ok = (pe_best <= pos_tol) & (re_best <= rot_tol)
    return IKResult(q=q_best, success=ok, position_error=pe_best, rotation_error=re_best)
