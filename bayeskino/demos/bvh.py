"""BVH (Biovision Hierarchy) motion-capture files: reader, writer and skeleton kinematics.

numpy only. The reader keeps line numbers so that every malformed file raises
:class:`bayeskino.errors.BVHError` naming the line. Conventions (those of the BVH format as
Biovision, Blender and Axis Studio use it):

- A joint's channels are listed in the order they apply: ``CHANNELS 3 Yrotation Xrotation
  Zrotation`` (Axis Studio's order) means the local rotation ``R = Ry(y) Rx(x) Rz(z)``, angles in
  degrees; any order of the three axes is accepted.
- Position channels give the joint's local translation and *replace* the ``OFFSET`` components
  they name (``positions="replace"``, Blender's and Axis Studio's reading, where a skeleton
  exported "with displacement" repeats its offsets in the position channels); pass
  ``positions="add"`` for files whose position channels are displacements from the offset.
- Global pose of a joint: ``T_world_joint = T_world_parent @ Trans(t_local) @ Rot(R_local)``; the
  position of a joint is the translation part of that product. ``End Site`` entries become
  joints named ``<parent>_End`` without channels.
- BVH carries no unit. Axis Studio writes centimetres; ``units="auto"`` decides from the
  skeleton's size (a person is 1-2.5 m tall) and raises when the size fits no unit.
- Axis Studio (and other exporters) can write the rest pose as frame 0, usually a T-pose with
  every rotation zero; ``drop_tpose="auto"`` removes such a frame when the recording moves
  away from it at once.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from bayeskino.errors import BVHError

__all__ = [
    "UNIT_SCALE",
    "ArmChain",
    "ArmKeypoints",
    "BVHJoint",
    "BVHMotion",
    "arm_keypoints",
    "euler_from_matrix",
    "euler_to_matrix",
    "find_arm_chain",
    "format_bvh",
    "parse_bvh",
    "read_bvh",
    "write_bvh",
]

#: Metres per file unit for the names ``units`` accepts.
UNIT_SCALE: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {c.lower(): c for c in _CHANNELS}
_AXIS = {"X": 0, "Y": 1, "Z": 2}


# --------------------------------------------------------------------------------------------
# data types
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class BVHJoint:
    """One joint (or end site) of a BVH skeleton.

    Attributes:
        name: joint name as in the file (end sites: ``<parent>_End``).
        parent: index of the parent joint, -1 for the root.
        offset: (3,) offset from the parent in the parent's frame, file units.
        channels: channel names in file order (e.g. ``("Zrotation", "Xrotation", "Yrotation")``).
        channel_start: column of the joint's first channel in ``BVHMotion.motion``.
        end_site: True for an ``End Site``.
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    channel_start: int
    end_site: bool = False

    @property
    def rotation_order(self) -> str:
        """The rotation axes in channel order, e.g. ``"YXZ"`` ("" without rotation channels)."""
        return "".join(c[0] for c in self.channels if c.endswith("rotation"))


@dataclass(frozen=True, slots=True, eq=False)
class BVHMotion:
    """A parsed BVH file: skeleton, frame time and the raw channel values.

    Attributes:
        joints: the joints in file (depth-first) order; a parent precedes its children.
        frame_time: sample period, s.
        motion: (F, C) channel values per frame in file units and degrees.
        scale: metres per file unit (0.01 for centimetres).
        source: file path or ``"<string>"``.
        dropped_tpose: True when a leading rest/T-pose frame was removed.
        positions_mode: ``"replace"`` or ``"add"`` (see the module docstring).
    """

    joints: tuple[BVHJoint, ...]
    frame_time: float
    motion: np.ndarray
    scale: float
    source: str = "<string>"
    dropped_tpose: bool = False
    positions_mode: Literal["replace", "add"] = "replace"

    @property
    def num_frames(self) -> int:
        """Number of frames F."""
        return int(self.motion.shape[0])

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of all joints, end sites included, in file order."""
        return tuple(j.name for j in self.joints)

    @property
    def t(self) -> np.ndarray:
        """(F,) time stamps from 0, s."""
        return np.arange(self.num_frames) * self.frame_time

    def index(self, name: str) -> int:
        """Index of joint ``name``.

        Raises:
            BVHError: no such joint.
        """
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise BVHError(f"no joint named {name!r}; the skeleton has {list(self.joint_names)}.", path=self.source)

    def global_transforms(self) -> np.ndarray:
        """World poses of every joint by forward kinematics of the skeleton.

        Returns:
            (F, N, 4, 4) world-from-joint transforms, translations in metres.
        """
        return skeleton_fk(self.joints, self.motion, scale=self.scale, positions=self.positions_mode)

    def positions(self) -> np.ndarray:
        """World positions of every joint.

        Returns:
            (F, N, 3) positions, m.
        """
        return self.global_transforms()[..., :3, 3]


# --------------------------------------------------------------------------------------------
# rotations
# --------------------------------------------------------------------------------------------


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((*np.shape(angle), 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def _check_order(order: str) -> str:
    order = order.upper()
    if len(order) != 3 or sorted(order) != ["X", "Y", "Z"]:
        raise BVHError(f"rotation order must be a permutation of 'XYZ', got {order!r}.")
    return order


def euler_to_matrix(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices from BVH Euler angles, ``R = R_order[0] R_order[1] R_order[2]``.

    Intrinsic rotations, as ``scipy.spatial.transform.Rotation.from_euler(order, angles,
    degrees=True)`` (tested equal to 1e-12), written out by hand because the BVH reader calls
    it for every joint of every frame and scipy is slower at those batch sizes
    (``benchmarks/bench_rotations.py``, one thread: 51 vs 183 µs for 100 frames, 2.9 vs
    11.3 ms for 10,000).

    Args:
        angles_deg: (..., 3) angles in degrees, in the order of ``order``.
        order: the three axes in channel order, e.g. ``"YXZ"``.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    order = _check_order(order)
    a = np.deg2rad(np.asarray(angles_deg, dtype=float))
    r = _axis_rotation(_AXIS[order[0]], a[..., 0])
    r = r @ _axis_rotation(_AXIS[order[1]], a[..., 1])
    return r @ _axis_rotation(_AXIS[order[2]], a[..., 2])


def euler_from_matrix(rot: np.ndarray, order: str) -> np.ndarray:
    """BVH Euler angles of rotation matrices (inverse of :func:`euler_to_matrix`).

    ``scipy.spatial.transform.Rotation.as_euler`` with the intrinsic sequence ``order``. The
    middle angle lies in [-90°, 90°]; at the gimbal lock (middle angle within 1e-7 rad of
    ±90°) only the sum or difference of the other two is defined and the last angle is set
    to 0.

    Args:
        rot: (..., 3, 3) rotation matrices.
        order: the three axes in channel order, e.g. ``"YXZ"``.

    Returns:
        (..., 3) angles in degrees, in the order of ``order``.
    """
    order = _check_order(order)
    r = np.asarray(rot, dtype=float)
    with warnings.catch_warnings():
        # scipy warns at the gimbal lock; the docstring states the convention instead.
        warnings.filterwarnings("ignore", message="Gimbal lock", category=UserWarning)
        angles = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_euler(order, degrees=True)
    return angles.reshape(*r.shape[:-2], 3)


# --------------------------------------------------------------------------------------------
# parsing
# --------------------------------------------------------------------------------------------


class _Lines:
    """Non-empty lines with their 1-based numbers and a cursor."""

    def __init__(self, text: str, source: str) -> None:
        self.items = [(n + 1, ln.strip()) for n, ln in enumerate(text.splitlines()) if ln.strip()]
        self.pos = 0
        self.source = source
        self.last_line = len(text.splitlines())

    def peek(self) -> tuple[int, str] | None:
        return self.items[self.pos] if self.pos < len(self.items) else None

    def next(self, what: str) -> tuple[int, str]:
        item = self.peek()
        if item is None:
            raise BVHError(f"file ends early: expected {what}.", path=self.source, line=self.last_line)
        self.pos += 1
        return item

    def error(self, line: int, message: str) -> BVHError:
        return BVHError(message, path=self.source, line=line)


def _floats(lines: _Lines, line: int, tokens: Sequence[str], n: int, what: str) -> np.ndarray:
    if len(tokens) != n:
        raise lines.error(line, f"{what} needs {n} numbers, got {len(tokens)}: {' '.join(tokens)!r}.")
    try:
        v = np.array([float(x) for x in tokens])
    except ValueError as exc:
        raise lines.error(line, f"{what}: cannot read numbers from {' '.join(tokens)!r}.") from exc
    if not np.all(np.isfinite(v)):
        raise lines.error(line, f"{what} holds NaN or inf.")
    return v


def _parse_joint(
    lines: _Lines, name: str, parent: int, joints: list[BVHJoint], n_channels: int, *, end_site: bool
) -> int:
    """Parse one ``{ ... }`` block; returns the running channel count."""
    ln, tok = lines.next("'{'")
    if tok != "{":
        raise lines.error(ln, f"expected '{{' after joint {name!r}, got {tok!r}.")
    ln, tok = lines.next(f"OFFSET of {name!r}")
    parts = tok.split()
    if parts[0].upper() != "OFFSET":
        raise lines.error(ln, f"joint {name!r}: expected OFFSET, got {tok!r}.")
    offset = _floats(lines, ln, parts[1:], 3, f"OFFSET of {name!r}")
    channels: tuple[str, ...] = ()
    if not end_site:
        ln, tok = lines.next(f"CHANNELS of {name!r}")
        parts = tok.split()
        if parts[0].upper() != "CHANNELS":
            raise lines.error(ln, f"joint {name!r}: expected CHANNELS, got {tok!r}.")
        if len(parts) < 2 or not parts[1].isdigit():
            raise lines.error(ln, f"joint {name!r}: CHANNELS must be followed by a count, got {tok!r}.")
        count, names = int(parts[1]), parts[2:]
        if count != len(names):
            raise lines.error(
                ln, f"joint {name!r}: CHANNELS says {count} channels but names {len(names)} ({' '.join(names)})."
            )
        chans = []
        for c in names:
            if c.lower() not in _CHANNEL_LOOKUP:
                raise lines.error(ln, f"joint {name!r}: unknown channel {c!r}; expected one of {list(_CHANNELS)}.")
            chans.append(_CHANNEL_LOOKUP[c.lower()])
        if len(set(chans)) != len(chans):
            raise lines.error(ln, f"joint {name!r}: a channel is repeated in {' '.join(names)}.")
        if sum(c.endswith("rotation") for c in chans) not in (0, 3):
            raise lines.error(ln, f"joint {name!r}: needs all three rotation channels or none, got {' '.join(names)}.")
        channels = tuple(chans)
    index = len(joints)
    joints.append(BVHJoint(name, parent, offset, channels, n_channels, end_site))
    n_channels += len(channels)
    while True:
        ln, tok = lines.next(f"'}}' closing {name!r}")
        if tok == "}":
            return n_channels
        parts = tok.split()
        key = parts[0].upper()
        if end_site:
            raise lines.error(ln, f"End Site of {joints[parent].name!r}: expected '}}', got {tok!r}.")
        if key == "JOINT":
            if len(parts) < 2:
                raise lines.error(ln, "JOINT needs a name.")
            n_channels = _parse_joint(lines, " ".join(parts[1:]), index, joints, n_channels, end_site=False)
        elif key == "END" and len(parts) >= 2 and parts[1].upper() == "SITE":
            n_channels = _parse_joint(lines, f"{name}_End", index, joints, n_channels, end_site=True)
        else:
            raise lines.error(ln, f"inside joint {name!r}: expected JOINT, End Site or '}}', got {tok!r}.")


def parse_bvh(
    text: str,
    *,
    source: str = "<string>",
    units: Literal["auto", "m", "cm", "mm", "in"] = "auto",
    drop_tpose: bool | Literal["auto"] = "auto",
    positions: Literal["replace", "add"] = "replace",
) -> BVHMotion:
    """Parse the text of a BVH file.

    Args:
        text: the file contents.
        source: name used in error messages.
        units: file unit, or ``"auto"`` to infer it from the skeleton size.
        drop_tpose: drop frame 0 if it is a rest pose (``"auto"``: only when every rotation
            channel of frame 0 is within 1e-3° of zero and frame 1 is more than 5° away from it
            in some channel); ``True`` drops frame 0 unconditionally, ``False`` never.
        positions: how position channels combine with OFFSET (module docstring).

    Returns:
        The parsed motion.

    Raises:
        BVHError: malformed file (missing HIERARCHY or MOTION section, wrong channel count,
            a frame with the wrong number of values, fewer frames than declared, ...), with
            the 1-based line number; or a unit that cannot be inferred.
    """
    if positions not in ("replace", "add"):
        raise BVHError(f"positions must be 'replace' or 'add', got {positions!r}.", path=source)
    if units != "auto" and units not in UNIT_SCALE:
        raise BVHError(f"units must be 'auto' or one of {sorted(UNIT_SCALE)}, got {units!r}.", path=source)
    lines = _Lines(text, source)
    ln, tok = lines.next("HIERARCHY")
    if tok.upper() != "HIERARCHY":
        raise lines.error(ln, f"a BVH file starts with HIERARCHY, got {tok!r}.")
    ln, tok = lines.next("ROOT")
    parts = tok.split()
    if parts[0].upper() != "ROOT" or len(parts) < 2:
        raise lines.error(ln, f"expected 'ROOT <name>', got {tok!r}.")
    joints: list[BVHJoint] = []
    n_channels = _parse_joint(lines, " ".join(parts[1:]), -1, joints, 0, end_site=False)

    item = lines.peek()
    if item is None:
        raise BVHError(
            "no MOTION section after the hierarchy; the file is cut short.", path=source, line=lines.last_line
        )
    ln, tok = lines.next("MOTION")
    if tok.split()[0].upper() == "ROOT":
        raise lines.error(ln, "only one ROOT is supported; split multi-skeleton files.")
    if tok.upper() != "MOTION":
        raise lines.error(ln, f"expected the MOTION section, got {tok!r}.")
    ln, tok = lines.next("'Frames: <n>'")
    m = re.fullmatch(r"frames\s*:\s*(\d+)", tok, flags=re.IGNORECASE)
    if m is None:
        raise lines.error(ln, f"expected 'Frames: <count>', got {tok!r}.")
    n_frames = int(m.group(1))
    ln, tok = lines.next("'Frame Time: <seconds>'")
    m = re.fullmatch(r"frame\s+time\s*:\s*(\S+)", tok, flags=re.IGNORECASE)
    if m is None:
        raise lines.error(ln, f"expected 'Frame Time: <seconds>', got {tok!r}.")
    try:
        frame_time = float(m.group(1))
    except ValueError as exc:
        raise lines.error(ln, f"Frame Time {m.group(1)!r} is not a number.") from exc
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise lines.error(ln, f"Frame Time must be positive, got {frame_time}.")
    header_line = ln

    rows = lines.items[lines.pos :]
    if len(rows) < n_frames:
        last = rows[-1][0] if rows else header_line
        raise BVHError(
            f"truncated: 'Frames: {n_frames}' declared but only {len(rows)} frame lines follow; "
            "the export was cut short - re-export, or fix the Frames count.",
            path=source,
            line=last,
        )
    if len(rows) > n_frames:
        raise lines.error(
            rows[n_frames][0], f"more frame lines than 'Frames: {n_frames}' declares ({len(rows)} found)."
        )
    tokens: list[str] = []
    for ln, row in rows:
        vals = row.split()
        if len(vals) != n_channels:
            raise lines.error(
                ln,
                f"frame has {len(vals)} values but the hierarchy declares {n_channels} channels "
                "(a truncated line, or a CHANNELS count that does not match the exporter).",
            )
        tokens.extend(vals)
    try:
        motion = np.array(tokens, dtype=float).reshape(n_frames, n_channels)
    except ValueError:
        for ln, row in rows:
            try:
                [float(v) for v in row.split()]
            except ValueError as exc:
                raise lines.error(ln, f"frame holds a value that is not a number: {exc}.") from exc
        raise
    if not np.all(np.isfinite(motion)):
        bad = int(np.argwhere(~np.isfinite(motion))[0, 0])
        raise lines.error(rows[bad][0], "frame holds NaN or inf.")
    if n_frames < 1:
        raise BVHError("the file has no frames.", path=source, line=header_line)

    joints_t = tuple(joints)
    scale = UNIT_SCALE[units] if units != "auto" else _infer_scale(joints_t, source)
    dropped = False
    if drop_tpose is True or (drop_tpose == "auto" and _is_leading_tpose(joints_t, motion)):
        if n_frames < 2:
            raise BVHError("cannot drop the T-pose frame of a one-frame file.", path=source)
        motion = motion[1:]
        dropped = True
    motion.setflags(write=False)
    return BVHMotion(joints_t, frame_time, motion, scale, source, dropped, positions)


def read_bvh(
    path: str | os.PathLike[str],
    *,
    units: Literal["auto", "m", "cm", "mm", "in"] = "auto",
    drop_tpose: bool | Literal["auto"] = "auto",
    positions: Literal["replace", "add"] = "replace",
) -> BVHMotion:
    """Read a BVH file (see :func:`parse_bvh` for the arguments).

    Raises:
        BVHError: the file is missing or malformed.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8-sig") as fh:
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise BVHError(f"cannot read the file ({exc}).", path=path) from exc
    return parse_bvh(text, source=path, units=units, drop_tpose=drop_tpose, positions=positions)


def _rest_positions(joints: Sequence[BVHJoint]) -> np.ndarray:
    pos = np.zeros((len(joints), 3))
    for i, j in enumerate(joints):
        pos[i] = j.offset if j.parent < 0 else pos[j.parent] + j.offset
    return pos


def _infer_scale(joints: Sequence[BVHJoint], source: str) -> float:
    """Metres per file unit from the rest skeleton's largest extent (a person: 0.5-3 m).

    The origin counts as a point: a root OFFSET is usually the hips' height above the floor.
    """
    pos = np.vstack([np.zeros((1, 3)), _rest_positions(joints)])
    extent = float(np.max(np.ptp(pos, axis=0)))
    for unit in ("m", "cm", "mm"):
        size = extent * UNIT_SCALE[unit]
        if 0.5 <= size <= 3.0:
            return UNIT_SCALE[unit]
    raise BVHError(
        f"cannot infer the unit: the rest skeleton spans {extent:g} file units, which is no human size "
        "in m, cm or mm; pass units='m', 'cm', 'mm' or 'in'.",
        path=source,
    )


def _rotation_columns(joints: Sequence[BVHJoint]) -> np.ndarray:
    cols = [j.channel_start + k for j in joints for k, c in enumerate(j.channels) if c.endswith("rotation")]
    return np.array(cols, dtype=np.int64)


def _is_leading_tpose(joints: Sequence[BVHJoint], motion: np.ndarray) -> bool:
    if motion.shape[0] < 2:
        return False
    cols = _rotation_columns(joints)
    if cols.size == 0:
        return False
    first, second = motion[0, cols], motion[1, cols]
    return bool(np.all(np.abs(first) <= 1e-3) and np.max(np.abs(second - first)) > 5.0)


# --------------------------------------------------------------------------------------------
# skeleton forward kinematics
# --------------------------------------------------------------------------------------------


def skeleton_fk(
    joints: Sequence[BVHJoint],
    motion: np.ndarray,
    *,
    scale: float = 1.0,
    positions: Literal["replace", "add"] = "replace",
) -> np.ndarray:
    """World poses of every joint of a BVH skeleton, vectorised over frames.

    Args:
        joints: the skeleton (parents before children).
        motion: (F, C) channel values, file units and degrees.
        scale: metres per file unit.
        positions: how position channels combine with OFFSET (module docstring).

    Returns:
        (F, N, 4, 4) world-from-joint transforms, m.
    """
    motion = np.asarray(motion, dtype=float)
    f = motion.shape[0]
    out = np.zeros((f, len(joints), 4, 4))
    out[..., 3, 3] = 1.0
    for i, j in enumerate(joints):
        t = np.broadcast_to(j.offset, (f, 3)).copy()
        for k, c in enumerate(j.channels):
            if c.endswith("position"):
                axis = _AXIS[c[0]]
                v = motion[:, j.channel_start + k]
                t[:, axis] = v if positions == "replace" else t[:, axis] + v
        order = j.rotation_order
        if order:
            cols = [j.channel_start + k for k, c in enumerate(j.channels) if c.endswith("rotation")]
            r_local = euler_to_matrix(motion[:, cols], order)
        else:
            r_local = np.broadcast_to(np.eye(3), (f, 3, 3))
        t = t * scale
        if j.parent < 0:
            out[:, i, :3, :3] = r_local
            out[:, i, :3, 3] = t
        else:
            rp, pp = out[:, j.parent, :3, :3], out[:, j.parent, :3, 3]
            out[:, i, :3, :3] = rp @ r_local
            out[:, i, :3, 3] = pp + np.einsum("fij,fj->fi", rp, t)
    return out


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------


def format_bvh(joints: Sequence[BVHJoint], motion: np.ndarray, frame_time: float) -> str:
    """The text of a BVH file for a skeleton and its channel values.

    Args:
        joints: the skeleton in depth-first order (as :class:`BVHMotion` holds it); end sites
            must have no channels; joints may come in any order with parents first.
        motion: (F, C) channel values in file units and degrees, each joint's channels in
            columns ``channel_start ...`` (written in the file's depth-first order).
        frame_time: sample period, s.

    Returns:
        The file text (numbers with 10 significant digits).
    """
    motion = np.asarray(motion, dtype=float)
    children: dict[int, list[int]] = {i: [] for i in range(len(joints))}
    for i, j in enumerate(joints):
        if j.parent >= 0:
            children[j.parent].append(i)
    out = ["HIERARCHY"]
    cols: list[int] = []  # motion columns in the order the file declares the channels

    def emit(i: int, depth: int) -> None:
        j, pad = joints[i], "  " * depth
        cols.extend(range(j.channel_start, j.channel_start + len(j.channels)))
        if j.end_site:
            out.append(f"{pad}End Site")
        else:
            out.append(f"{pad}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
        out.append(pad + "{")
        out.append(f"{pad}  OFFSET " + " ".join(f"{v:.10g}" for v in j.offset))
        if not j.end_site:
            out.append(f"{pad}  CHANNELS {len(j.channels)}" + "".join(f" {c}" for c in j.channels))
        for c in children[i]:
            emit(c, depth + 1)
        out.append(pad + "}")

    roots = [i for i, j in enumerate(joints) if j.parent < 0]
    if len(roots) != 1:
        raise BVHError(f"a skeleton needs exactly one root, got {len(roots)}.")
    emit(roots[0], 0)
    out += ["MOTION", f"Frames: {motion.shape[0]}", f"Frame Time: {frame_time:.10g}"]
    if motion.ndim != 2 or motion.shape[1] != len(cols) or sorted(cols) != list(range(len(cols))):
        raise BVHError(
            f"motion must have shape (F, {len(cols)}) with each joint's channels at its channel_start, "
            f"got {motion.shape}."
        )
    out += [" ".join(f"{v:.10g}" for v in row) for row in motion[:, cols]]
    return "\n".join(out) + "\n"


def write_bvh(path: str | os.PathLike[str], joints: Sequence[BVHJoint], motion: np.ndarray, frame_time: float) -> None:
    """Write a BVH file atomically (temporary file + rename); arguments as :func:`format_bvh`."""
    path = os.fspath(path)
    text = format_bvh(joints, motion, frame_time)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, path)


# --------------------------------------------------------------------------------------------
# the arm chain
# --------------------------------------------------------------------------------------------

_SIDE_WORDS = {"right": ("right", "r"), "left": ("left", "l")}
# Names of each arm joint without the side word, normalised (lower case, no separators).
_CLAVICLE = ("shoulder", "collar", "clavicle", "clav")
_UPPER_ARM = ("arm", "uparm", "upperarm", "humerus", "shoulder")
_ELBOW = ("forearm", "lowarm", "lowerarm", "elbow", "radius")
_WRIST = ("hand", "wrist")
_FINGER_BASES = (("index1",), ("middle1",), ("ring1",), ("pinky1", "little1"))


def _normalise(name: str) -> str:
    # Drop namespaces ("mixamorig:RightArm", "Bip01 R UpperArm" keeps "r upperarm").
    name = name.rsplit(":", 1)[-1].rsplit("|", 1)[-1]
    name = name.lower()
    if name.startswith("bip01"):
        name = name[5:]
    return re.sub(r"[\s_\-.]", "", name)


def _strip_side(norm: str, side: str) -> str | None:
    """The name without its side word, or None when it is not on ``side``."""
    for word in sorted(_SIDE_WORDS[side], key=len, reverse=True):
        if norm.startswith(word) and len(norm) > len(word):
            return norm[len(word) :]
        if norm.endswith(word) and len(norm) > len(word):
            return norm[: -len(word)]
    return None


@dataclass(frozen=True, slots=True)
class ArmChain:
    """Joint indices of one arm in a BVH skeleton.

    Attributes:
        side: ``"right"`` or ``"left"``.
        torso: the joint the arm hangs from (``Spine2``, ``Spine3``, ``Chest``...).
        clavicle: the clavicle joint (``RightShoulder``), or -1 when the skeleton has none.
        shoulder: the shoulder (glenohumeral) joint, start of the upper arm (``RightArm``).
        elbow: the elbow joint, start of the forearm (``RightForeArm``).
        wrist: the wrist joint, start of the hand (``RightHand``).
        finger_bases: indices of the index, middle, ring, pinky knuckles found (-1 if absent).
        hand_end: index of the hand's first child or end site (palm fallback), or -1.
    """

    side: str
    torso: int
    clavicle: int
    shoulder: int
    elbow: int
    wrist: int
    finger_bases: tuple[int, int, int, int]
    hand_end: int


def _descendants(joints: Sequence[BVHJoint], root: int) -> list[int]:
    out, frontier = [], [root]
    while frontier:
        k = frontier.pop()
        kids = [i for i, j in enumerate(joints) if j.parent == k]
        out += kids
        frontier += kids
    return sorted(out)


def find_arm_chain(motion: BVHMotion, side: Literal["right", "left"] = "right") -> ArmChain:
    """Find one arm's joints by name, accepting the usual naming variants.

    Recognised (case, separators and namespaces such as ``mixamorig:`` ignored, side word as
    prefix or suffix, ``R``/``L`` allowed): clavicle ``RightShoulder``/``RightCollar``/
    ``RightClavicle``; upper arm ``RightArm``/``RightUpArm``/``RightUpperArm``/``RightHumerus``
    (``RightShoulder`` when a collar joint exists); elbow ``RightForeArm``/``RightLowArm``/
    ``RightLowerArm``/``RightElbow``; wrist ``RightHand``/``RightWrist``. The torso joint is
    whatever the arm hangs from (``Spine2`` in Axis Studio, ``Spine3`` or ``Chest`` elsewhere).

    Args:
        motion: a parsed BVH file.
        side: which arm.

    Returns:
        The arm's joint indices.

    Raises:
        BVHError: no elbow or no wrist joint of that side, or a chain out of order.
    """
    if side not in _SIDE_WORDS:
        raise BVHError(f"side must be 'right' or 'left', got {side!r}.", path=motion.source)
    joints = motion.joints
    bare = {i: _strip_side(_normalise(j.name), side) for i, j in enumerate(joints) if not j.end_site}

    def find(words: Sequence[str], among: Sequence[int] | None = None) -> int:
        cand = [i for i, b in bare.items() if b in words and (among is None or i in among)]
        # Earliest word wins ("forearm" before "elbow"), then the joint closest to the root.
        cand.sort(key=lambda i: (words.index(bare[i]), i))  # type: ignore[arg-type]
        return cand[0] if cand else -1

    elbow = find(_ELBOW)
    if elbow < 0:
        names = [j.name for j in joints if not j.end_site]
        raise BVHError(
            f"no {side} elbow joint (one of {side.capitalize()}ForeArm/LowArm/LowerArm/Elbow) in the "
            f"skeleton; its joints are {names}. Rename the joints or pick the other side.",
            path=motion.source,
        )
    wrist = find(_WRIST, _descendants(joints, elbow))
    if wrist < 0:
        raise BVHError(
            f"no {side} wrist joint ({side.capitalize()}Hand/Wrist) below {joints[elbow].name!r}.",
            path=motion.source,
        )
    ancestors = []
    k = joints[elbow].parent
    while k >= 0:
        ancestors.append(k)
        k = joints[k].parent
    if not ancestors:
        raise BVHError(f"the elbow joint {joints[elbow].name!r} cannot be the root.", path=motion.source)
    # The upper-arm joint: by name among the ancestors, else the elbow's parent.
    shoulder = find(tuple(w for w in _UPPER_ARM if w != "shoulder"), ancestors)
    clavicle = -1
    if shoulder < 0:
        shoulder = ancestors[0]
    par = joints[shoulder].parent
    if par >= 0 and bare.get(par) in _CLAVICLE:
        clavicle = par
    torso = joints[clavicle if clavicle >= 0 else shoulder].parent
    if torso < 0:
        raise BVHError(f"the shoulder joint {joints[shoulder].name!r} hangs from nothing.", path=motion.source)
    below = _descendants(joints, wrist)

    def knuckle(words: Sequence[str]) -> int:
        cand = [i for i in below if bare.get(i) is not None and any(bare[i].endswith(w) for w in words)]  # type: ignore[union-attr]
        return min(cand) if cand else -1

    fingers = tuple(knuckle(w) for w in _FINGER_BASES)
    kids = [i for i, j in enumerate(joints) if j.parent == wrist]
    hand_end = kids[0] if kids else -1
    return ArmChain(side, torso, clavicle, shoulder, elbow, wrist, fingers, hand_end)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True, eq=False)
class ArmKeypoints:
    """Arm key points over time, the input of retargeting (any motion-capture source).

    Attributes:
        t: (F,) time stamps, s.
        shoulder: (F, 3) shoulder centre, m (world frame of the recording).
        elbow: (F, 3) elbow centre, m.
        wrist: (F, 3) wrist centre, m.
        palm: (F, 3) palm centre (mean of the knuckles), m.
        palm_lateral: (F, 3) unit vector across the palm (pinky to index knuckle), or None
            when the hand has fewer than two knuckles (the hand's roll is then unobserved).
        torso_rotation: (F, 3, 3) world-from-torso rotation relative to its rest pose.
        up_axis: index of the recording's vertical axis (1 = Y for BVH).
        source: where the points came from.
    """

    t: np.ndarray
    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    palm: np.ndarray
    palm_lateral: np.ndarray | None
    torso_rotation: np.ndarray
    up_axis: int = 1
    source: str = ""

    @property
    def num_frames(self) -> int:
        """Number of frames F."""
        return int(self.t.size)


def arm_keypoints(motion: BVHMotion, side: Literal["right", "left"] = "right") -> ArmKeypoints:
    """Shoulder, elbow, wrist and palm key points of one arm by skeleton FK.

    The palm centre is the mean of the knuckles found (index, middle, ring, pinky ``*1``
    joints); without knuckles it is the hand's first child or end site. The lateral palm
    direction runs from the pinky (else ring) knuckle to the index (else middle) knuckle.

    Args:
        motion: a parsed BVH file.
        side: which arm.

    Returns:
        The key points in metres, in the recording's world frame.

    Raises:
        BVHError: the arm is not found, or the hand has no child to put a palm point on.
    """
    chain = find_arm_chain(motion, side)
    frames = motion.global_transforms()
    pos = frames[..., :3, 3]
    knuckles = [i for i in chain.finger_bases if i >= 0]
    if knuckles:
        palm = pos[:, knuckles].mean(axis=1)
    elif chain.hand_end >= 0:
        palm = pos[:, chain.hand_end]
    else:
        raise BVHError(
            f"the hand {motion.joints[chain.wrist].name!r} has no finger joint or End Site to put the palm on.",
            path=motion.source,
        )
    index, middle, ring, pinky = chain.finger_bases
    a = index if index >= 0 else middle
    b = pinky if pinky >= 0 else ring
    lateral = None
    if a >= 0 and b >= 0 and a != b:
        v = pos[:, a] - pos[:, b]
        n = np.linalg.norm(v, axis=1, keepdims=True)
        if np.all(n > 1e-6):
            lateral = v / n
    r_torso = frames[:, chain.torso, :3, :3]
    return ArmKeypoints(
        t=motion.t,
        shoulder=pos[:, chain.shoulder],
        elbow=pos[:, chain.elbow],
        wrist=pos[:, chain.wrist],
        palm=palm,
        palm_lateral=lateral,
        torso_rotation=r_torso,
        up_axis=1,
        source=motion.source,
    )
