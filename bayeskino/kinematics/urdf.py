"""URDF into a numpy-only :class:`~bayeskino.containers.RobotSpec`; the shipped arms.

Reading a URDF has two parts here:

1. the kinematic tree (links, joints with type, origin, axis and limits) as a
   :class:`URDFTree`. :func:`read_tree` reads it with the standard library's ElementTree, so the
   numpy-only stages (demos, planning, timing) get a robot without torch. The robot layer
   reads the same tree with ROS's maintained ``urdf_parser_py`` (the copy pytorch-kinematics
   ships, :func:`bayeskino.robot.read_urdf`), whose package imports torch, and checks on every
   :class:`~bayeskino.robot.Robot` build that both readers agree;
2. :func:`spec_from_tree`: the serial chain from the root to the end-effector link, its checks,
   and bayeskino's two URDF extensions, which no URDF parser reads: collision capsules and
   acceleration limits (see :func:`parse_urdf`). Both readers go through it, so they raise the
   same errors.

Serial chains only: revolute and continuous joints, then fixed tool frames.
"""

from __future__ import annotations

import functools
import importlib.resources
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import RobotError, ValidationError
from bayeskino.kinematics.rotations import rpy_to_rotation

__all__ = [
    "SHIPPED_ROBOTS",
    "URDFJoint",
    "URDFTree",
    "gen3_spec",
    "panda_spec",
    "parse_urdf",
    "read_tree",
    "serial_chain",
    "shipped_spec",
    "shipped_urdf",
    "spec_from_tree",
]

_BAYESKINO_NS = "https://bayeskino.invalid/urdf"
#: Joint types a chain may hold (actuated ones, then fixed tool frames).
_SUPPORTED = ("revolute", "continuous", "fixed")

#: The URDFs shipped in ``bayeskino/assets``: name -> (file, end-effector link).
SHIPPED_ROBOTS: dict[str, tuple[str, str]] = {
    "gen3": ("gen3.urdf", "tool_frame"),
    "panda": ("panda.urdf", "panda_hand_tcp"),
}


@dataclass(frozen=True, slots=True)
class URDFJoint:
    """One ``<joint>`` of a URDF as a parser read it (no bayeskino extension).

    Attributes:
        name: joint name.
        kind: URDF type (``revolute``, ``continuous``, ``prismatic``, ``fixed``, ...).
        parent, child: link names.
        xyz: (3,) origin translation, m (URDF default 0).
        rpy: (3,) origin roll/pitch/yaw, rad (URDF default 0).
        axis: (3,) joint axis in the child frame (URDF default ``1 0 0``).
        lower, upper: position limits, rad, or None when the parser saw none.
        velocity, effort: velocity (rad/s) and effort (N m) limits, or None without ``<limit>``.
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    effort: float | None = None


@dataclass(frozen=True, slots=True)
class URDFTree:
    """The kinematic tree of a URDF: robot name, declared links, joints in file order."""

    name: str
    links: tuple[str, ...]
    joints: tuple[URDFJoint, ...]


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


def _vec3(text: str | None, where: str, default: str) -> tuple[float, float, float]:
    a, b, c = _floats(text, 3, where, default)
    return float(a), float(b), float(c)


def _origin(el: ET.Element | None, where: str) -> np.ndarray:
    if el is None:
        return np.eye(4)
    return _transform(
        _floats(el.get("xyz"), 3, f"{where} xyz", "0 0 0"), _floats(el.get("rpy"), 3, f"{where} rpy", "0 0 0")
    )


def _number(text: str | None, where: str) -> float | None:
    if text is None:
        return None
    try:
        return float(text)
    except ValueError as exc:
        raise RobotError(f"{where}: expected a number, got {text!r}.") from exc


def _xml_root(text: str) -> ET.Element:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotError(f"URDF is not valid XML ({exc}); check the file.") from exc
    if root.tag != "robot":
        raise RobotError(f"URDF root element must be <robot>, got <{root.tag}>.")
    return root


def read_tree(text: str) -> URDFTree:
    """Read the kinematic tree of a URDF with the standard library (numpy layers, no torch).

    Args:
        text: the URDF XML text.

    Returns:
        The links and joints as written (URDF defaults filled in).

    Raises:
        RobotError: malformed XML, a joint without parent or child, non-numeric values.
    """
    root = _xml_root(text)
    joints = []
    for j in root.findall("joint"):
        name = j.get("name", "")
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None or parent.get("link") is None or child.get("link") is None:
            raise RobotError(f"joint {name!r} needs <parent link=...> and <child link=...>.")
        org, ax, lim = j.find("origin"), j.find("axis"), j.find("limit")
        joints.append(
            URDFJoint(
                name=name,
                kind=j.get("type", ""),
                parent=parent.get("link", ""),
                child=child.get("link", ""),
                xyz=_vec3(None if org is None else org.get("xyz"), f"joint {name} origin xyz", "0 0 0"),
                rpy=_vec3(None if org is None else org.get("rpy"), f"joint {name} origin rpy", "0 0 0"),
                axis=_vec3(None if ax is None else ax.get("xyz"), f"joint {name} axis", "1 0 0"),
                lower=None if lim is None else _number(lim.get("lower"), f"joint {name} lower"),
                upper=None if lim is None else _number(lim.get("upper"), f"joint {name} upper"),
                velocity=None if lim is None else _number(lim.get("velocity"), f"joint {name} velocity"),
                effort=None if lim is None else _number(lim.get("effort"), f"joint {name} effort"),
            )
        )
    return URDFTree(root.get("name", ""), tuple(el.get("name", "") for el in root.findall("link")), tuple(joints))


def serial_chain(tree: URDFTree, ee_link: str) -> tuple[str, list[URDFJoint]]:
    """The root link and the joints from it to ``ee_link``, checked to be a supported serial chain.

    Args:
        tree: the kinematic tree (from either reader).
        ee_link: the end-effector link, the last frame of the chain.

    Returns:
        ``(base_link, joints)``: the root of the chain and its joints in order, actuated joints
        first, then fixed frames.

    Raises:
        RobotError: unknown ``ee_link``, a link with two parent joints or a loop (not a tree),
            a joint to an undeclared link, an unsupported joint type, no actuated joint, a
            fixed joint between actuated ones.
    """
    links = set(tree.links)
    if ee_link not in links:
        raise RobotError(f"ee_link {ee_link!r} is not a link of the URDF; links are {sorted(links)}.")
    child_of: dict[str, URDFJoint] = {}
    for j in tree.joints:
        for link in (j.parent, j.child):
            if link not in links:
                raise RobotError(f"joint {j.name!r} uses link {link!r}, which the URDF does not declare.")
        if j.child in child_of:
            raise RobotError(
                f"link {j.child!r} is the child of joints {child_of[j.child].name!r} and {j.name!r}: "
                "a URDF must be a tree, and bayeskino needs a serial chain to ee_link."
            )
        child_of[j.child] = j
    # Walk from the end effector back to the root: in a tree there is exactly one path.
    path: list[URDFJoint] = []
    cur = ee_link
    while cur in child_of:
        path.append(child_of[cur])
        cur = child_of[cur].parent
        if len(path) > len(tree.joints):
            raise RobotError("URDF joints form a loop; a serial chain is required.")
    path.reverse()
    for j in path:
        if j.kind not in _SUPPORTED:
            raise RobotError(
                f"joint {j.name!r}: type {j.kind!r} is not supported (revolute, continuous, fixed); "
                "bayeskino models serial arms of revolute joints with fixed tool frames."
            )
    kinds = [j.kind for j in path]
    actuated = [i for i, k in enumerate(kinds) if k != "fixed"]
    if not actuated:
        raise RobotError(f"the chain to ee_link {ee_link!r} has no revolute or continuous joint.")
    if actuated != list(range(len(actuated))):
        raise RobotError("fixed joints are supported only after the last actuated joint (tool frames).")
    return cur, path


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
            radius = _number(sph.get("radius", "nan"), f"link {name} {key} radius")
            ends.append((_origin(col.find("origin"), f"link {name} {key}")[:3, 3], float(radius)))  # type: ignore[arg-type]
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
        half = 0.5 * float(_number(cyl.get("length", "nan"), f"link {name} capsule length"))  # type: ignore[arg-type]
        r = float(_number(cyl.get("radius", "nan"), f"link {name} capsule radius"))  # type: ignore[arg-type]
        if not (half >= 0 and r > 0):
            raise RobotError(f"link {name!r}: capsule cylinder needs a length >= 0 and radius > 0.")
        return [(t[:3, 3] - half * t[:3, 2], t[:3, 3] + half * t[:3, 2], r)]
    return []


def _extensions(text: str) -> tuple[dict[str, ET.Element], dict[str, float]]:
    """The bayeskino URDF extensions: link elements (for their capsules), joint acceleration limits."""
    root = _xml_root(text)
    links = {el.get("name", ""): el for el in root.findall("link")}
    acc: dict[str, float] = {}
    for j in root.findall("joint"):
        el = j.find(f"{{{_BAYESKINO_NS}}}acceleration")
        if el is not None:
            value = _number(el.get("value"), f"joint {j.get('name')} bayeskino:acceleration value")
            if value is None:
                raise RobotError(f"joint {j.get('name')!r}: <bayeskino:acceleration> needs value=...")
            acc[j.get("name", "")] = value
    return links, acc


def spec_from_tree(
    tree: URDFTree, text: str, *, ee_link: str = "tool_frame", default_acceleration: float | None = None
) -> RobotSpec:
    """Build the :class:`RobotSpec` of the chain to ``ee_link`` from a kinematic tree.

    Args:
        tree: the kinematic tree, read by :func:`read_tree` or by
            :func:`bayeskino.robot.read_urdf`'s ``urdf_parser_py`` reader.
        text: the URDF text it was read from (kept in the spec; the extensions are read from it).
        ee_link: name of the end-effector frame (the last frame of the chain).
        default_acceleration: acceleration limit (rad/s^2) for joints without one, or None to
            require one on every joint.

    Returns:
        The robot.

    Raises:
        RobotError: see :func:`serial_chain`; also a missing or bad limit, a zero axis, a bad
            capsule.
    """
    base, path = serial_chain(tree, ee_link)
    link_xml, acc = _extensions(text)
    joint_names, link_names = [], [base]
    origins, axes, q_min, q_max, cont, qd, qdd, eff = [], [], [], [], [], [], [], []
    fixed = []
    for j in path:
        link_names.append(j.child)
        org = _transform(np.array(j.xyz), np.array(j.rpy))
        if j.kind == "fixed":
            fixed.append(org)
            continue
        joint_names.append(j.name)
        origins.append(org)
        axis = np.array(j.axis, dtype=float)
        if not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-12:
            raise RobotError(f"joint {j.name!r}: axis must be a finite non-zero vector, got {j.axis}.")
        axes.append(axis / np.linalg.norm(axis))
        if j.velocity is None or j.effort is None:
            raise RobotError(f"joint {j.name!r}: needs <limit velocity=... effort=...>.")
        qd.append(j.velocity)
        eff.append(j.effort)
        if j.kind == "continuous":
            q_min.append(-np.inf)
            q_max.append(np.inf)
            cont.append(True)
        else:
            # urdf_parser_py reads a missing lower/upper as 0 (the URDF default): both mean "none".
            if j.lower is None or j.upper is None or not j.lower < j.upper:
                raise RobotError(
                    f"revolute joint {j.name!r}: needs lower and upper limits with lower < upper "
                    f"(got {j.lower}, {j.upper}); use type='continuous' for a joint without limits."
                )
            q_min.append(j.lower)
            q_max.append(j.upper)
            cont.append(False)
        if j.name in acc:
            qdd.append(acc[j.name])
        elif default_acceleration is not None:
            qdd.append(float(default_acceleration))
        else:
            raise RobotError(
                f"joint {j.name!r}: no <bayeskino:acceleration value=...> element; "
                "add one or pass default_acceleration."
            )

    cap_link, cap_a, cap_b, cap_r = [], [], [], []
    for li, lname in enumerate(link_names):
        for a, b, r in _link_capsules(link_xml[lname]) if lname in link_xml else []:
            cap_link.append(li)
            cap_a.append(a)
            cap_b.append(b)
            cap_r.append(r)
    try:
        return RobotSpec(
            name=tree.name,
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


def parse_urdf(text: str, *, ee_link: str = "tool_frame", default_acceleration: float | None = None) -> RobotSpec:
    """Parse a serial-chain URDF into a numpy-only :class:`RobotSpec` (no torch needed).

    The chain runs from the root link to ``ee_link``: revolute and continuous joints are the
    actuated joints; fixed joints are allowed only after the last actuated joint (tool frames);
    links and joints off that chain are ignored. Continuous joints get ``q_min = -inf``,
    ``q_max = inf`` and ``continuous = True``. Collision capsules come from ``<collision>``
    elements named ``capsule_cap_a`` and ``capsule_cap_b`` (spheres at the segment ends) or,
    failing those, ``capsule`` (a cylinder whose axis is the segment); a ``<link>_`` prefix on
    these names is allowed. Acceleration limits come from a ``<bayeskino:acceleration value=...>``
    child of each joint (namespace ``https://bayeskino.invalid/urdf``), else from
    ``default_acceleration``.

    This is :func:`read_tree` then :func:`spec_from_tree`; :func:`bayeskino.robot.read_urdf`
    is the same with ``urdf_parser_py`` reading the tree.

    Args:
        text: the URDF XML text.
        ee_link: name of the end-effector frame (the last frame of the chain).
        default_acceleration: acceleration limit (rad/s^2) for joints without one, or None to
            require one on every joint.

    Returns:
        The parsed robot.

    Raises:
        RobotError: malformed XML, a broken or non-serial chain, an unsupported joint type, a
            missing limit.
    """
    return spec_from_tree(read_tree(text), text, ee_link=ee_link, default_acceleration=default_acceleration)


def shipped_urdf(name: str) -> str:
    """The text of a URDF shipped in ``bayeskino/assets`` (a key of :data:`SHIPPED_ROBOTS`)."""
    if name not in SHIPPED_ROBOTS:
        raise RobotError(f"no shipped robot {name!r}; shipped are {sorted(SHIPPED_ROBOTS)}.")
    return importlib.resources.files("bayeskino").joinpath("assets", SHIPPED_ROBOTS[name][0]).read_text()


@functools.cache
def shipped_spec(name: str) -> RobotSpec:
    """The :class:`RobotSpec` of a shipped robot, ``"gen3"`` or ``"panda"`` (cached)."""
    return parse_urdf(shipped_urdf(name), ee_link=SHIPPED_ROBOTS[name][1])


def gen3_spec() -> RobotSpec:
    """The shipped Kinova Gen3 7-DoF with a Robotiq 2F-85-sized tool frame (cached).

    End effector: ``tool_frame``, 0.12 m beyond the flange along its +z.
    """
    return shipped_spec("gen3")


def panda_spec() -> RobotSpec:
    """The shipped Franka Emika Panda 7-DoF with the Franka Hand (cached).

    Written from Franka's published modified-DH table (``bayeskino/assets/panda.urdf``).
    End effector: ``panda_hand_tcp``, the hand's tool centre point 0.1034 m beyond the flange,
    turned -45 degrees about it.
    """
    return shipped_spec("panda")
