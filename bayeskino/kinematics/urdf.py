"""URDF parsing into a numpy-only :class:`~bayeskino.containers.RobotSpec`; the shipped Gen3.

Serial chains only: revolute and continuous joints, then fixed tool frames. Collision capsules
and acceleration limits come from bayeskino's own URDF conventions (see :func:`parse_urdf`).
"""

from __future__ import annotations

import functools
import importlib.resources
import xml.etree.ElementTree as ET

import numpy as np

from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import RobotError, ValidationError
from bayeskino.kinematics.rotations import rpy_to_rotation

__all__ = ["gen3_spec", "parse_urdf"]

_BAYESKINO_NS = "https://bayeskino.invalid/urdf"


def _transform(xyz: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rpy_to_rotation(rpy)
    t[:3, 3] = xyz
    return t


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
