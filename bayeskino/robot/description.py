"""Robot descriptions through pytorch-kinematics: ROS's ``urdf_parser_py`` reads, a float64 chain is built.

pytorch-kinematics ships a copy of ROS's maintained URDF parser (``urdf_parser_py``); it
reads the kinematic tree here (:func:`read_tree_pk`). :func:`read_urdf` turns that tree into a
:class:`~bayeskino.containers.RobotSpec` with the same chain checks and bayeskino extensions
(capsules, acceleration limits) as the numpy-only :func:`bayeskino.kinematics.parse_urdf`,
which reads the tree with ElementTree because the numpy stages must not import torch (the
parser's package does). :func:`check_same_kinematics` compares the two, and
:class:`~bayeskino.robot.Robot` runs it on every build.

:func:`build_chain` builds the pytorch-kinematics chain with the public constructors
(``Frame``, ``Link``, ``Joint``, ``Transform3d``, ``SerialChain``) in float64 from the parsed
origins, converted by pytorch-kinematics' own roll/pitch/yaw routine in float64.
``pk.build_serial_chain_from_urdf`` converts the origins in float32 (``cos(pi/2)`` is
-4.4e-8 there, 1.7e-7 m of error on the Gen3) and no public call rebuilds them exactly
afterwards (``chain.to(dtype=torch.float64)`` only casts the float32 values).
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytorch_kinematics as pk
import torch
from pytorch_kinematics.frame import Frame, Joint, Link
from pytorch_kinematics.transforms import Transform3d, quaternion_from_euler

from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import RobotError
from bayeskino.kinematics.urdf import URDFJoint, URDFTree, serial_chain, spec_from_tree

__all__ = ["build_chain", "check_same_kinematics", "read_tree_pk", "read_urdf"]


def read_tree_pk(text: str) -> URDFTree:
    """Read the kinematic tree of a URDF with ``urdf_parser_py`` (as shipped by pytorch-kinematics).

    Args:
        text: the URDF XML text.

    Returns:
        The links and joints (URDF defaults filled in: zero origin, axis ``1 0 0``).

    Raises:
        RobotError: the parser refused the file (malformed XML, an unknown joint type, a
            missing required attribute such as a joint's parent or a limit's velocity).
    """
    # The parser reports unknown elements and attributes (bayeskino's extensions, collision
    # names) on stderr; libraries stay quiet.
    with contextlib.redirect_stderr(io.StringIO()):
        try:
            robot = pk.URDF.from_xml_string(text.encode())
        except Exception as exc:  # lxml and the parser raise several bare kinds
            raise RobotError(f"urdf_parser_py cannot read the URDF: {exc}") from exc
    joints = []
    for j in robot.joints:
        origin, limit = j.origin, j.limit
        xyz = (0.0, 0.0, 0.0) if origin is None or origin.xyz is None else tuple(map(float, origin.xyz))
        rpy = (0.0, 0.0, 0.0) if origin is None or origin.rpy is None else tuple(map(float, origin.rpy))
        axis = (1.0, 0.0, 0.0) if j.axis is None else tuple(map(float, j.axis))
        joints.append(
            URDFJoint(
                name=j.name,
                kind=j.type,
                parent=j.parent,
                child=j.child,
                xyz=xyz,  # type: ignore[arg-type]
                rpy=rpy,  # type: ignore[arg-type]
                axis=axis,  # type: ignore[arg-type]
                lower=None if limit is None else limit.lower,
                upper=None if limit is None else limit.upper,
                velocity=None if limit is None else limit.velocity,
                effort=None if limit is None else limit.effort,
            )
        )
    return URDFTree(robot.name or "", tuple(link.name for link in robot.links), tuple(joints))


def read_urdf(text: str, *, ee_link: str = "tool_frame", default_acceleration: float | None = None) -> RobotSpec:
    """Parse a serial-chain URDF into a :class:`RobotSpec`, the tree read by ``urdf_parser_py``.

    The same rules, extensions and errors as :func:`bayeskino.kinematics.parse_urdf` (see
    there), and the same result for every URDF both parsers read alike (tested on the shipped
    arms).

    Args:
        text: the URDF XML text.
        ee_link: name of the end-effector frame (the last frame of the chain).
        default_acceleration: acceleration limit (rad/s^2) for joints without one, or None to
            require one on every joint.

    Returns:
        The parsed robot.

    Raises:
        RobotError: the parser refused the file, or the chain is not a supported serial arm.
    """
    return spec_from_tree(read_tree_pk(text), text, ee_link=ee_link, default_acceleration=default_acceleration)


#: RobotSpec fields that describe the kinematic chain and its limits (compared exactly, arrays
#: to 1e-12). The capsules and acceleration limits come from the extension reader both
#: parsers share.
_KINEMATIC_FIELDS = (
    "joint_names",
    "link_names",
    "joint_origins",
    "fixed_origins",
    "joint_axes",
    "q_min",
    "q_max",
    "continuous",
    "qd_max",
    "effort_max",
    "ee_link",
)


def check_same_kinematics(spec: RobotSpec, other: RobotSpec) -> None:
    """Raise unless two specs describe the same chain (names, origins, axes, limits).

    Args:
        spec, other: e.g. the numpy reader's and :func:`read_urdf`'s spec of one URDF.

    Raises:
        RobotError: naming the fields that differ.
    """
    bad = []
    for name in _KINEMATIC_FIELDS:
        a, b = getattr(spec, name), getattr(other, name)
        if isinstance(a, np.ndarray):
            # equal infinities (continuous joints) compare equal; finite entries to 1e-12
            same = a.shape == b.shape and bool(np.all((a == b) | np.isclose(a, b, rtol=0.0, atol=1e-12)))
        else:
            same = a == b
        if not same:
            bad.append(name)
    if bad:
        raise RobotError(
            f"the numpy URDF reader and urdf_parser_py read {spec.name!r} differently ({', '.join(bad)}); "
            "check the URDF for constructs one of them does not support."
        )


def _offset(j: URDFJoint) -> Transform3d:
    """The joint origin as a float64 Transform3d (pytorch-kinematics' rpy convention, sxyz)."""
    rpy = torch.tensor(j.rpy, dtype=torch.float64)
    return Transform3d(rot=quaternion_from_euler(rpy, "sxyz"), pos=j.xyz, dtype=torch.float64)


def build_chain(tree: URDFTree, ee_link: str, *, device: str | torch.device = "cpu") -> pk.SerialChain:
    """The float64 pytorch-kinematics chain from the root of ``tree`` to ``ee_link``.

    Built with the public ``Frame``/``Link``/``Joint``/``SerialChain`` constructors from the
    parsed origins (no private attribute is read or written), so the fixed offsets are exact
    to float64 rounding.

    Args:
        tree: the kinematic tree (:func:`read_tree_pk`).
        ee_link: the last frame of the chain.
        device: torch device of the chain.

    Returns:
        A serial chain whose frames are named after the links and whose joint parameters are
        the actuated joints in chain order.

    Raises:
        RobotError: see :func:`bayeskino.kinematics.urdf.serial_chain`.
    """
    base, path = serial_chain(tree, ee_link)
    f64 = torch.float64
    root = Frame(base, link=Link(base), joint=Joint(dtype=f64))
    parent = root
    for j in path:
        if j.kind == "fixed":
            joint = Joint(j.name, offset=_offset(j), joint_type="fixed", dtype=f64)
        else:
            limits = (j.lower, j.upper) if j.kind == "revolute" else (-np.inf, np.inf)
            joint = Joint(
                j.name,
                offset=_offset(j),
                joint_type="revolute",
                axis=j.axis,
                dtype=f64,
                limits=limits,
                velocity_limits=None if j.velocity is None else (-j.velocity, j.velocity),
                effort_limits=None if j.effort is None else (-j.effort, j.effort),
            )
        frame = Frame(j.child, link=Link(j.child), joint=joint)
        parent.add_child(frame)
        parent = frame
    chain = pk.SerialChain(pk.Chain(root, dtype=f64), ee_link, dtype=f64)
    return chain.to(dtype=f64, device=torch.device(device))
