"""Synthetic BVH recordings: a person whose right arm moves like the Gen3 at given joint angles.

numpy only. :func:`human_arm_bvh` is the inverse of :func:`bayeskino.demos.retarget.retarget`:
it writes the skeleton and channel values of a motion-capture recording from a Gen3 joint
path, so that tests and examples can check the BVH reader and the retargeting against a known
answer (the synthetic bartender demonstrations of :mod:`bayeskino.demos.synthetic` turned into
recordings).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from bayeskino.containers.robot import RobotSpec
from bayeskino.demos.bvh import UNIT_SCALE, BVHJoint, euler_from_matrix
from bayeskino.demos.retarget import RetargetConfig, default_mounting, robot_keypoints
from bayeskino.kinematics import gen3_spec

__all__ = ["human_arm_bvh"]

#: Rest (T-pose) knuckle offsets in the right hand's frame, as fractions (along -x: of the
#: hand length; across +z: metres): index, middle, ring, pinky.
_KNUCKLES = ((-1.0, 0.03), (-1.0, 0.01), (-1.0, -0.01), (-1.0, -0.03))


def _two_vector_rotation(
    a_rest: np.ndarray, a_world: np.ndarray, r_rest: np.ndarray, r_world: np.ndarray
) -> np.ndarray:
    """(F, 3, 3) rotations taking ``a_rest`` to ``a_world`` (F, 3) and ``r_rest`` towards ``r_world``."""

    def basis(a: np.ndarray, r: np.ndarray) -> np.ndarray:
        a = a / np.linalg.norm(a, axis=-1, keepdims=True)
        u = r - np.sum(r * a, axis=-1, keepdims=True) * a
        u = u / np.linalg.norm(u, axis=-1, keepdims=True)
        return np.stack([a, u, np.cross(a, u)], axis=-1)

    f = a_world.shape[0]
    rest = basis(np.broadcast_to(a_rest, (f, 3)), np.broadcast_to(r_rest, (f, 3)))
    return basis(a_world, r_world) @ np.swapaxes(rest, -1, -2)


def human_arm_bvh(
    q: np.ndarray,
    *,
    human_lengths: tuple[float, float, float] = (0.30, 0.26, 0.09),
    config: RetargetConfig | None = None,
    hips_yaw: np.ndarray | None = None,
    units: Literal["m", "cm", "mm"] = "cm",
    tpose_frame: bool = True,
    spec: RobotSpec | None = None,
) -> tuple[tuple, np.ndarray]:
    """A BVH skeleton and motion of a person whose right arm moves like the Gen3 at ``q``.

    The inverse of :func:`~bayeskino.demos.retarget.retarget`, for tests and examples: an Axis-Studio-like skeleton
    (root with 6 channels, every other joint ``Yrotation Xrotation Zrotation``, a T-pose rest
    with the right arm along -X and the palm down) whose upper arm, forearm and hand point, in
    the human frame, along the Gen3's shoulder-elbow, elbow-wrist and wrist-palm directions
    (mapped back through ``config.mounting``), with the person's own segment lengths; the
    knuckles' pinky-to-index direction follows the robot's palm-side point. The spine is
    straight; the hips may turn about the vertical (``hips_yaw``), turning the whole body.

    Args:
        q: (F, J) Gen3 joint angles, rad.
        human_lengths: upper arm, forearm and wrist-to-knuckles lengths, m.
        config: mounting and palm-side definition (default
            :class:`~bayeskino.demos.retarget.RetargetConfig`; its
            ``frame`` must be ``"torso"`` when ``hips_yaw`` is given).
        hips_yaw: (F,) rotation of the hips about +Y, rad, or None.
        units: unit of the written offsets and positions.
        tpose_frame: prepend a rest-pose frame (every rotation zero), as exporters do.
        spec: the robot (default the Gen3).

    Returns:
        ``(joints, motion)`` for :func:`bayeskino.demos.bvh.format_bvh` /
        :func:`~bayeskino.demos.bvh.write_bvh`: the skeleton (``BVHJoint`` tuple) and the
        (F [+1], C) channel values in ``units`` and degrees.
    """
    config = RetargetConfig() if config is None else config
    spec = gen3_spec() if spec is None else spec
    q = np.asarray(q, dtype=float)
    f = q.shape[0]
    mount = default_mounting(spec) if config.mounting is None else np.asarray(config.mounting)
    kp = robot_keypoints(spec, q, config)
    s_r = mount[:3, 3]
    to_h = mount[:3, :3].T  # robot-base directions -> human frame

    def hdir(v: np.ndarray) -> np.ndarray:
        v = v @ to_h.T
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    d_up, d_fore, d_hand = hdir(kp[:, 0] - s_r), hdir(kp[:, 1] - kp[:, 0]), hdir(kp[:, 2] - kp[:, 1])
    lateral = hdir(kp[:, 3] - kp[:, 2])
    yaw = np.zeros(f) if hips_yaw is None else np.asarray(hips_yaw, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    r_hips = np.zeros((f, 3, 3))
    r_hips[:, 0, 0], r_hips[:, 0, 2], r_hips[:, 1, 1], r_hips[:, 2, 0], r_hips[:, 2, 2] = c, s, 1.0, -s, c

    k = 1.0 / UNIT_SCALE[units]
    rot = ("Yrotation", "Xrotation", "Zrotation")
    root = ("Xposition", "Yposition", "Zposition", *rot)
    # name, parent, offset (m), channels
    spec_rows: list[tuple[str, int, tuple[float, float, float], tuple[str, ...]]] = [
        ("Hips", -1, (0.0, 1.0, 0.0), root),
        ("RightUpLeg", 0, (-0.09, 0.0, 0.0), rot),
        ("RightLeg", 1, (0.0, -0.45, 0.0), rot),
        ("RightFoot", 2, (0.0, -0.45, 0.0), rot),
        ("LeftUpLeg", 0, (0.09, 0.0, 0.0), rot),
        ("LeftLeg", 4, (0.0, -0.45, 0.0), rot),
        ("LeftFoot", 5, (0.0, -0.45, 0.0), rot),
        ("Spine", 0, (0.0, 0.1, 0.0), rot),
        ("Spine1", 7, (0.0, 0.15, 0.0), rot),
        ("Spine2", 8, (0.0, 0.15, 0.0), rot),
        ("Neck", 9, (0.0, 0.12, 0.0), rot),
        ("Head", 10, (0.0, 0.1, 0.0), rot),
        ("LeftShoulder", 9, (0.03, 0.08, 0.0), rot),
        ("LeftArm", 12, (0.15, 0.0, 0.0), rot),
        ("LeftForeArm", 13, (human_lengths[0], 0.0, 0.0), rot),
        ("LeftHand", 14, (human_lengths[1], 0.0, 0.0), rot),
        ("RightShoulder", 9, (-0.03, 0.08, 0.0), rot),
        ("RightArm", 16, (-0.15, 0.0, 0.0), rot),
        ("RightForeArm", 17, (-human_lengths[0], 0.0, 0.0), rot),
        ("RightHand", 18, (-human_lengths[1], 0.0, 0.0), rot),
    ]
    for name, (along, across) in zip(("Index1", "Middle1", "Ring1", "Pinky1"), _KNUCKLES, strict=True):
        spec_rows.append((f"RightHand{name}", 19, (along * human_lengths[2], 0.0, across), rot))
    joints: list = []
    col = 0
    ends = {"Head", "RightFoot", "LeftFoot", "LeftHand"} | {
        f"RightHand{n}" for n in ("Index1", "Middle1", "Ring1", "Pinky1")
    }
    # Depth-first order with end sites right after their joints' subtrees.
    children: dict[int, list[int]] = {i: [] for i in range(len(spec_rows))}
    for i, row in enumerate(spec_rows):
        if row[1] >= 0:
            children[row[1]].append(i)
    new_index: dict[int, int] = {}

    def visit(i: int) -> None:
        nonlocal col
        name, parent, off, chans = spec_rows[i]
        new_index[i] = len(joints)
        joints.append(BVHJoint(name, -1 if parent < 0 else new_index[parent], np.array(off) * k, chans, col))
        col += len(chans)
        for ch in children[i]:
            visit(ch)
        if name in ends:
            tip = (0.0, 0.05, 0.0) if name == "Head" else (0.0, 0.0, 0.08) if "Foot" in name else (0.02, 0.0, 0.0)
            tip = (-tip[0], tip[1], tip[2]) if name.startswith("RightHand") else tip
            joints.append(BVHJoint(f"{name}_End", new_index[i], np.array(tip) * k, (), col, True))

    visit(0)
    # Rotations of the right arm's bones in the torso (= human) frame; the torso turns with the hips.
    g_arm = _two_vector_rotation(np.array([-1.0, 0, 0]), d_up, np.array([0, 1.0, 0]), np.cross(d_up, d_fore))
    g_fore = _two_vector_rotation(np.array([-1.0, 0, 0]), d_fore, np.array([0, 0, 1.0]), lateral)
    g_hand = _two_vector_rotation(np.array([-1.0, 0, 0]), d_hand, np.array([0, 0, 1.0]), lateral)
    # The parents (RightShoulder, the spine) do not rotate relative to the hips.
    local_arm = g_arm
    local_fore = np.swapaxes(g_arm, 1, 2) @ g_fore
    local_hand = np.swapaxes(g_fore, 1, 2) @ g_hand
    motion = np.zeros((f, col))
    motion[:, 0:3] = np.array([0.0, 1.0, 0.0]) * k
    motion[:, 3:6] = euler_from_matrix(r_hips, "YXZ")
    for name, local in (("RightArm", local_arm), ("RightForeArm", local_fore), ("RightHand", local_hand)):
        j = next(jt for jt in joints if jt.name == name)
        motion[:, j.channel_start : j.channel_start + 3] = euler_from_matrix(local, "YXZ")
    if tpose_frame:
        rest = np.zeros((1, col))
        rest[0, 0:3] = motion[0, 0:3]
        motion = np.concatenate([rest, motion])
    return tuple(joints), motion
