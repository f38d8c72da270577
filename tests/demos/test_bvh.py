"""BVH reader: exact positions on hand-computed skeletons, channel orders, units, T-pose, errors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bayeskino.demos.bvh import (
    BVHJoint,
    arm_keypoints,
    euler_from_matrix,
    euler_to_matrix,
    find_arm_chain,
    format_bvh,
    parse_bvh,
    read_bvh,
    write_bvh,
)
from bayeskino.errors import BVHError

ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]

# Root at (10, 20, 30) cm turned 90 deg about Z; a child 10 cm up; a YXZ grandchild turned
# Ry(90) Rx(90); an end site 5 cm along the grandchild's x.
TINY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    JOINT Arm
    {
      OFFSET 0 0 20
      CHANNELS 3 Yrotation Xrotation Zrotation
      End Site
      {
        OFFSET 5 0 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0083333
10 20 30 90 0 0 0 0 0 90 90 0
10 20 30 0 0 0 0 90 0 0 0 0
"""


def test_tiny_skeleton_exact_positions_in_metres() -> None:
    m = parse_bvh(TINY, units="cm", drop_tpose=False)
    assert m.joint_names == ("Hips", "Spine", "Arm", "Arm_End")
    assert m.frame_time == pytest.approx(0.0083333)
    assert m.joints[2].rotation_order == "YXZ"
    p = m.positions()
    # Frame 0 by hand: Rz(90) maps x->y, y->-x. Spine = (10,20,30) + Rz90 (0,10,0) = (0,20,30).
    # Arm = Spine + Rz90 (0,0,20) = (0,20,50). End = Arm + Rz90 Ry90 Rx90 (5,0,0):
    # Rx90 keeps x; Ry90 (5,0,0) = (0,0,-5); Rz90 keeps z -> (0,20,45).
    expect0 = np.array([[10, 20, 30], [0, 20, 30], [0, 20, 50], [0, 20, 45]]) * 0.01
    # Frame 1: only Spine turns, Xrotation 90 (YXZ order, middle channel): y -> z, z -> -y.
    # Spine = (10,30,30); Arm = Spine + Rx90 (0,0,20) = (10,10,30); End = Arm + Rx90 (5,0,0) = (15,10,30).
    expect1 = np.array([[10, 20, 30], [10, 30, 30], [10, 10, 30], [15, 10, 30]]) * 0.01
    np.testing.assert_allclose(p[0], expect0, atol=1e-12)
    np.testing.assert_allclose(p[1], expect1, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_every_rotation_order_matches_scipy_intrinsic(order: str, rng: np.random.Generator) -> None:
    angles = rng.uniform(-180, 180, size=(50, 3))
    ours = euler_to_matrix(angles, order)
    ref = Rotation.from_euler(order.upper(), angles, degrees=True).as_matrix()  # upper case = intrinsic
    np.testing.assert_allclose(ours, ref, atol=1e-12)
    back = euler_to_matrix(euler_from_matrix(ours, order), order)
    np.testing.assert_allclose(back, ours, atol=1e-12)
    # Gimbal lock (middle angle +-90): the matrix is still reproduced.
    angles[:, 1] = rng.choice([-90.0, 90.0], size=50)
    locked = euler_to_matrix(angles, order)
    np.testing.assert_allclose(euler_to_matrix(euler_from_matrix(locked, order), order), locked, atol=1e-9)


def _chain(order: str, pos_order: str = "XYZ") -> tuple[BVHJoint, ...]:
    rot = tuple(f"{a}rotation" for a in order)
    pos = tuple(f"{a}position" for a in pos_order)
    return (
        BVHJoint("Hips", -1, np.array([0.0, 90.0, 0.0]), pos + rot, 0),
        BVHJoint("Spine", 0, np.array([0.0, 12.0, 3.0]), rot, 6),
        BVHJoint("Arm", 1, np.array([-15.0, 4.0, 0.0]), rot, 9),
        BVHJoint("Arm_End", 2, np.array([-30.0, 0.0, 0.0]), (), 12, True),
    )


def test_channel_order_variants_give_the_same_positions(rng: np.random.Generator) -> None:
    """One motion written with every rotation order (and shuffled position channels) parses alike."""
    rots = Rotation.random(3 * 20, random_state=7).as_matrix().reshape(20, 3, 3, 3)
    root_pos = rng.uniform(-50, 50, size=(20, 3))
    ref = None
    for order, pos_order in zip(ORDERS, ["XYZ", "ZXY", "YZX", "XZY", "ZYX", "YXZ"], strict=True):
        cols = [root_pos[:, "XYZ".index(a)] for a in pos_order]
        motion = np.column_stack(cols + [euler_from_matrix(rots[:, k], order) for k in range(3)])
        text = format_bvh(_chain(order, pos_order), motion, 0.01)
        p = parse_bvh(text, units="cm", drop_tpose=False).positions()
        if ref is None:
            ref = p
            # Independent check of the end point: compose the global rotations directly.
            g = rots[:, 0] @ rots[:, 1]
            arm = root_pos + np.einsum("fij,j->fi", rots[:, 0], [0.0, 12.0, 3.0])
            arm = arm + np.einsum("fij,j->fi", g, [-15.0, 4.0, 0.0])
            end = arm + np.einsum("fij,j->fi", g @ rots[:, 2], [-30.0, 0.0, 0.0])
            np.testing.assert_allclose(p[:, 3], end * 0.01, atol=1e-9)
        np.testing.assert_allclose(p, ref, atol=1e-9)


def test_positions_add_mode_adds_offsets() -> None:
    text = TINY.replace("OFFSET 0 0 0", "OFFSET 1 1 1", 1)
    replaced = parse_bvh(text, units="cm", drop_tpose=False).positions()
    added = parse_bvh(text, units="cm", drop_tpose=False, positions="add").positions()
    np.testing.assert_allclose(added - replaced, 0.01, atol=1e-12)


def test_units_auto_and_explicit(tmp_path) -> None:
    joints = _chain("ZXY")
    motion = np.zeros((3, 12))
    motion[:, 1] = 90.0
    motion[1:, 9] = 30.0
    write_bvh(tmp_path / "a.bvh", joints, motion, 1 / 60)
    # Rest skeleton spans 90 + 12 + 4 = 106 file units (and 45 across): centimetres.
    m = read_bvh(tmp_path / "a.bvh")
    assert m.scale == 0.01
    assert read_bvh(tmp_path / "a.bvh", units="mm").scale == 0.001
    np.testing.assert_allclose(m.positions()[0, 1], [0.0, 1.02, 0.03], atol=1e-12)
    in_m = [BVHJoint(j.name, j.parent, j.offset / 100, j.channels, j.channel_start, j.end_site) for j in joints]
    motion_m = motion.copy()
    motion_m[:, :3] /= 100
    np.testing.assert_allclose(parse_bvh(format_bvh(in_m, motion_m, 0.01)).positions(), m.positions(), atol=1e-12)
    tiny = [BVHJoint(j.name, j.parent, j.offset / 1e4, j.channels, j.channel_start, j.end_site) for j in joints]
    with pytest.raises(BVHError, match="cannot infer the unit"):
        parse_bvh(format_bvh(tiny, motion, 0.01))


def test_leading_tpose_frame_detected_and_dropped() -> None:
    joints = _chain("YXZ")
    motion = np.zeros((4, 12))
    motion[:, 1] = 90.0
    motion[1:, 9:12] = [[20.0, -35.0, 10.0], [21.0, -35.0, 10.0], [22.0, -34.0, 10.0]]
    text = format_bvh(joints, motion, 0.01)
    m = parse_bvh(text)
    assert m.dropped_tpose and m.num_frames == 3
    np.testing.assert_array_equal(m.motion, motion[1:])
    kept = parse_bvh(text, drop_tpose=False)
    assert not kept.dropped_tpose and kept.num_frames == 4
    # A recording that starts at rest and moves slowly keeps its first frame.
    slow = motion.copy()
    slow[1:, 9:12] = [[0.5, 0.0, 0.0], [1.0, 0.0, 0.0], [1.5, 0.0, 0.0]]
    assert parse_bvh(format_bvh(joints, slow, 0.01)).num_frames == 4
    assert parse_bvh(format_bvh(joints, slow, 0.01), drop_tpose=True).num_frames == 3


def _line_of(text: str, needle: str) -> int:
    return next(n + 1 for n, ln in enumerate(text.splitlines()) if needle in ln)


@pytest.mark.parametrize(
    ("mutate", "needle", "match"),
    [
        (lambda t: t.split("MOTION")[0], None, "no MOTION section"),
        (lambda t: t.replace("CHANNELS 3 Yrotation Xrotation Zrotation", "CHANNELS 3 Yrotation Xrotation", 1),
         "CHANNELS 3 Yrotation Xrotation\n", "says 3 channels but names 2"),
        (lambda t: t.replace("10 20 30 0 0 0 0 90 0 0 0 0", "10 20 30 0 0 0 0 90 0 0 0"),
         "10 20 30 0 0 0 0 90 0 0 0\n", "has 11 values but the hierarchy declares 12"),
        (lambda t: t.replace("Frames: 2", "Frames: 5"), "10 20 30 0 0 0 0 90 0 0 0 0", "truncated"),
        (lambda t: t.replace("Zrotation Xrotation Yrotation", "Zrotation Xrotation Wrotation"),
         "Wrotation", "unknown channel"),
        (lambda t: t.replace("90 90 0\n", "90 abc 0\n"), "90 abc 0", "not a number"),
        (lambda t: t.replace("HIERARCHY", "HIERARCHIE"), "HIERARCHIE", "starts with HIERARCHY"),
        (lambda t: t.replace("Frame Time: 0.0083333", "Frame Time: -1"), "Frame Time", "must be positive"),
        (lambda t: t.replace("    OFFSET 0 10 0", "    OFFSET 0 10"), "OFFSET 0 10\n", "needs 3 numbers"),
        (lambda t: t.replace("      }\n    }\n  }\n}", "      }\n    }\n  }\n"), "MOTION", "inside joint"),
    ],
    ids=["no-motion", "channel-count", "frame-values", "truncated", "bad-channel", "nan-text", "no-hierarchy",
         "frame-time", "offset", "unclosed"],
)  # fmt: skip
def test_malformed_files_raise_with_line_number(mutate, needle, match) -> None:
    text = mutate(TINY)
    with pytest.raises(BVHError, match=match) as info:
        parse_bvh(text, source="bad.bvh", units="cm", drop_tpose=False)
    err = info.value
    assert err.path == "bad.bvh"
    assert err.line is not None
    want = len(text.splitlines()) if needle is None else _line_of(text, needle.rstrip("\n"))
    assert err.line == want
    assert f"bad.bvh:{want}:" in str(err)


def test_missing_file_raises(tmp_path) -> None:
    with pytest.raises(BVHError, match="cannot read"):
        read_bvh(tmp_path / "nope.bvh")


def _skeleton(names: dict[str, str], torso: str) -> tuple[BVHJoint, ...]:
    """Hips > Spine > <torso> > clavicle > upper arm > elbow > wrist > knuckles (right side)."""
    rot = ("Zrotation", "Xrotation", "Yrotation")
    rows = [
        ("Hips", -1, (0, 100, 0), ("Xposition", "Yposition", "Zposition", *rot)),
        ("Spine", 0, (0, 10, 0), rot),
        (torso, 1, (0, 30, 0), rot),
        ("Head", 2, (0, 30, 0), rot),
        (names["clavicle"], 2, (-3, 10, 0), rot),
        (names["arm"], 4, (-15, 0, 0), rot),
        (names["elbow"], 5, (-30, 0, 0), rot),
        (names["wrist"], 6, (-26, 0, 0), rot),
        (names["index"], 7, (-9, 0, 3), rot),
        (names["pinky"], 7, (-9, 0, -3), rot),
    ]
    out, col = [], 0
    for name, parent, off, ch in rows:
        out.append(BVHJoint(name, parent, np.array(off, float), ch, col))
        col += len(ch)
    return tuple(out)


@pytest.mark.parametrize(
    "names",
    [
        dict(clavicle="RightShoulder", arm="RightArm", elbow="RightForeArm", wrist="RightHand",
             index="RightHandIndex1", pinky="RightHandPinky1", torso="Spine2"),
        dict(clavicle="RightCollar", arm="RightUpArm", elbow="RightLowArm", wrist="RightWrist",
             index="RightIndex1", pinky="RightLittle1", torso="Spine3"),
        dict(clavicle="mixamorig:RightShoulder", arm="mixamorig:RightArm", elbow="mixamorig:RightForeArm",
             wrist="mixamorig:RightHand", index="mixamorig:RightHandIndex1", pinky="mixamorig:RightHandPinky1",
             torso="mixamorig:Spine2"),
        dict(clavicle="r_clavicle", arm="r_upper_arm", elbow="r_elbow", wrist="r_wrist",
             index="r_index1", pinky="r_pinky1", torso="Chest"),
    ],
    ids=["axis-studio", "collar-uparm", "mixamo", "snake-case"],
)  # fmt: skip
def test_arm_chain_found_by_name_variants(names: dict[str, str]) -> None:
    joints = _skeleton(names, names["torso"])
    motion = np.zeros((2, 3 + 3 * len(joints)))
    motion[:, 1] = 100.0
    motion[1, 6 + 3 * 5] = 90.0  # elbow (joint 6): Zrotation 90 (first channel) bends the forearm
    m = parse_bvh(format_bvh(joints, motion, 0.01), drop_tpose=False)
    chain = find_arm_chain(m, "right")
    assert [m.joint_names[i] for i in (chain.torso, chain.clavicle, chain.shoulder, chain.elbow, chain.wrist)] == [
        names["torso"], names["clavicle"], names["arm"], names["elbow"], names["wrist"]
    ]  # fmt: skip
    assert chain.finger_bases[0] == m.index(names["index"]) and chain.finger_bases[3] == m.index(names["pinky"])
    kp = arm_keypoints(m, "right")
    # Rest: shoulder at x = -18 cm, elbow -48, wrist -74, palm centre -83 (cm); y = 100+10+30+10.
    np.testing.assert_allclose(kp.shoulder[0], [-0.18, 1.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(kp.elbow[0], [-0.48, 1.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(kp.palm[0], [-0.83, 1.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(kp.palm_lateral[0], [0.0, 0.0, 1.0], atol=1e-12)
    # Frame 1: Rz(90) turns the forearm (-26, 0, 0) cm into (0, -26, 0) cm.
    np.testing.assert_allclose(kp.wrist[1] - kp.elbow[1], [0.0, -0.26, 0.0], atol=1e-12)
    with pytest.raises(BVHError, match="no left elbow"):
        find_arm_chain(m, "left")


def test_left_arm_is_found_beside_the_right() -> None:
    right = _skeleton(dict(clavicle="RightShoulder", arm="RightArm", elbow="RightForeArm", wrist="RightHand",
                           index="RightHandIndex1", pinky="RightHandPinky1"), "Spine2")  # fmt: skip
    n = len(right)
    left = [
        BVHJoint(j.name.replace("Right", "Left"), j.parent + n - 4 if j.parent >= 4 else 2,
                 j.offset * [-1, 1, 1], j.channels, 3 * n + 3 + 3 * k)
        for k, j in enumerate(right[4:])
    ]  # fmt: skip
    joints = tuple(right) + tuple(left)
    motion = np.zeros((1, 3 + 3 * len(joints)))
    m = parse_bvh(format_bvh(joints, motion, 0.01), units="cm", drop_tpose=False)
    lc, rc = find_arm_chain(m, "left"), find_arm_chain(m, "right")
    assert m.joint_names[lc.elbow] == "LeftForeArm" and m.joint_names[rc.elbow] == "RightForeArm"
    np.testing.assert_allclose(arm_keypoints(m, "left").wrist[0], [0.74, 0.5, 0.0], atol=1e-12)
