"""URDFs through urdf_parser_py (pytorch-kinematics' parser) against the numpy reader; the Panda.

Both readers must give the same RobotSpec and the same errors; numpy FK must equal the
float64 pytorch-kinematics chain to 1e-9 on both shipped arms (pk's own
``build_serial_chain_from_urdf`` is 1.7e-7 m off, from its float32 offsets); the Panda's
FK must equal an independent modified-DH implementation of Franka's published table.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pytorch_kinematics")

from bayeskino import kinematics
from bayeskino.errors import RobotError
from bayeskino.kinematics.urdf import shipped_urdf
from bayeskino.robot import Robot, load_robot, panda_spec, read_urdf
from bayeskino.robot.description import check_same_kinematics, read_tree_pk

ARMS = {"gen3": "tool_frame", "panda": "panda_hand_tcp"}
READERS = {"numpy": kinematics.parse_urdf, "urdf_parser_py": read_urdf}

# Franka's modified-DH table (FCI docs): (a, d, alpha) of joints 1-7 and the flange, Craig's
# convention T_i = Rx(alpha_i) Tx(a_i) Rz(theta_i) Tz(d_i).
PANDA_DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
    (0.0, 0.107, 0.0),  # flange, theta = 0
]


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x, y, z):
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def panda_dh_frames(q):
    """(8, 4, 4) base-from-frame transforms of joints 1-7 and the flange, Craig's modified DH."""
    t = np.eye(4)
    out = []
    for (a, d, alpha), theta in zip(PANDA_DH, [*q, 0.0], strict=True):
        t = t @ _rx(alpha) @ _trans(a, 0, 0) @ _rz(theta) @ _trans(0, 0, d)
        out.append(t)
    return np.stack(out)


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in ARMS}


@pytest.mark.parametrize("name", list(ARMS))
def test_both_readers_give_the_same_spec(name):
    text = shipped_urdf(name)
    a = kinematics.parse_urdf(text, ee_link=ARMS[name])
    b = read_urdf(text, ee_link=ARMS[name])
    check_same_kinematics(a, b)
    for field in ("joint_origins", "fixed_origins", "qdd_max", "capsule_link", "capsule_a", "capsule_b"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert a.name == b.name and a.urdf == b.urdf


@pytest.mark.parametrize("name", list(ARMS))
def test_numpy_fk_equals_pytorch_kinematics(robots, name, rng):
    robot = robots[name]
    q = kinematics.sample_configurations(robot.spec, 1000, seed=rng)
    q[:100] *= 3.0  # beyond the limits (and beyond +-pi) too: the FK does not care
    np.testing.assert_allclose(robot.fk(q), robot.fk_fast(q), rtol=0, atol=1e-9)


def test_float32_build_is_what_the_exact_chain_avoids(robots):
    """pk's own URDF build (float32 offsets) is measurably off; ours is not: the test above can fail."""
    import contextlib
    import io

    import pytorch_kinematics as pk
    import torch

    spec = robots["gen3"].spec
    with contextlib.redirect_stderr(io.StringIO()):  # the parser's notes on bayeskino's extensions
        chain = pk.build_serial_chain_from_urdf(spec.urdf.encode(), spec.ee_link).to(dtype=torch.float64)
    q = kinematics.sample_configurations(spec, 200, seed=0)
    frames = chain.forward_kinematics_tensor(torch.as_tensor(q))  # (frames, B, 4, 4)
    theirs = frames[chain.get_frame_indices(spec.ee_link)[0]].numpy()
    err = np.abs(theirs - robots["gen3"].ee_pose(q)).max()
    assert 1e-8 < err < 1e-5
    assert np.abs(robots["gen3"].fk(q)[:, -1] - robots["gen3"].ee_pose(q)).max() < 1e-12


def test_panda_fk_matches_the_published_dh_table(robots, rng):
    robot = robots["panda"]
    spec = robot.spec
    q = kinematics.sample_configurations(spec, 1000, seed=rng)
    want = np.stack([panda_dh_frames(qi) for qi in q])  # (B, 8, 4, 4): link1..link7, flange
    hand = _rz(-np.pi / 4) @ _trans(0, 0, 0.1034)  # Franka Hand TCP on the flange
    for frames in (kinematics.fk(spec, q), robot.fk(q)):
        np.testing.assert_allclose(frames[:, 1:9], want, rtol=0, atol=1e-9)
        np.testing.assert_allclose(frames[:, spec.ee_index], want[:, -1] @ hand, rtol=0, atol=1e-9)
    # known pose: the "ready" configuration puts the flange 0.307 m in front, 0.590 m up, pointing down
    ready = np.array([[0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]])
    flange = kinematics.fk(spec, ready)[0, spec.link_names.index("panda_link8")]
    np.testing.assert_allclose(flange[:3, 3], [0.30689, 0.0, 0.59028], atol=1e-5)
    np.testing.assert_allclose(flange[:3, 2], [0, 0, -1], atol=1e-12)


def test_panda_spec_contents():
    spec = panda_spec()
    assert spec.name == "franka_panda" and spec.num_joints == 7
    assert spec.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert spec.link_names[-3:] == ("panda_link8", "panda_hand", "panda_hand_tcp")
    assert spec.ee_link == "panda_hand_tcp"
    np.testing.assert_allclose(spec.q_min, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_allclose(spec.q_max, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    np.testing.assert_allclose(spec.qd_max, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(spec.qdd_max, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_allclose(spec.effort_max, [87] * 4 + [12] * 3)
    assert not spec.continuous.any()
    # one capsule per link but the bare flange frame, radii between 2.5 and 8.5 cm
    assert [spec.link_names[i] for i in spec.capsule_link] == [n for n in spec.link_names if n != "panda_link8"]
    assert np.all((spec.capsule_radius >= 0.025) & (spec.capsule_radius <= 0.085))
    assert panda_spec() is spec  # cached
    assert Robot.panda().spec is spec


def test_unknown_shipped_robot():
    with pytest.raises(RobotError, match="no shipped robot 'ur5'"):
        load_robot("ur5")


PLANAR = """<?xml version="1.0"?>
<robot name="planar2" xmlns:bayeskino="https://bayeskino.invalid/urdf">
  <link name="base"/>
  <link name="l1"/>
  <link name="l2"/>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/><bayeskino:acceleration value="2"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.5 0 0" rpy="0.1 0.2 0.3"/><axis xyz="0 1 1"/>
    <limit velocity="1" effort="1"/><bayeskino:acceleration value="2"/></joint>
  <joint name="tipj" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.3 0 0"/></joint>
</robot>
"""
# a second child of l1: the tree branches off the chain to "tip" (allowed, ignored)
BRANCH = PLANAR.replace(
    '<link name="tip"/>',
    '<link name="tip"/><link name="cam"/>'
    '<joint name="camj" type="fixed"><parent link="l1"/><child link="cam"/></joint>',
)


@pytest.mark.parametrize("reader", list(READERS))
def test_readers_agree_on_a_general_axis_chain(reader):
    spec = READERS[reader](PLANAR, ee_link="tip")
    check_same_kinematics(spec, kinematics.parse_urdf(PLANAR, ee_link="tip"))
    np.testing.assert_allclose(spec.joint_axes[1], [0, 2**-0.5, 2**-0.5])
    robot = Robot(spec)
    q = np.random.default_rng(0).uniform(-3, 3, (200, 2))
    np.testing.assert_allclose(robot.fk(q), robot.fk_fast(q), rtol=0, atol=1e-12)
    branched = READERS[reader](BRANCH, ee_link="tip")
    assert branched.link_names == spec.link_names


@pytest.mark.parametrize("reader", list(READERS))
@pytest.mark.parametrize(
    ("text", "ee_link", "match"),
    [
        ("<robot><link", "tip", "not valid XML|cannot read"),
        (PLANAR, "gripper", "ee_link 'gripper' is not a link"),
        (PLANAR.replace('type="revolute"', 'type="prismatic"'), "tip", "type 'prismatic' is not supported"),
        (PLANAR.replace('type="revolute"', 'type="floating"'), "tip", "type 'floating' is not supported"),
        (PLANAR.replace('<limit lower="-3" upper="3"', "<limit"), "tip", "needs lower and upper limits"),
        (PLANAR.replace('<child link="l2"/>', '<child link="l1"/>'), "tip", "child of joints 'j1' and 'j2'"),
        (
            PLANAR.replace('<parent link="l2"/><child link="tip"/>', '<parent link="l9"/><child link="tip"/>'),
            "tip",
            "link 'l9', which the URDF does not declare",
        ),
        (
            PLANAR.replace(
                '<joint name="j1" type="revolute"><parent link="base"/>',
                '<joint name="j1" type="revolute"><parent link="tip"/>',
            ),
            "tip",
            "loop",
        ),
        (PLANAR.replace('type="revolute"', 'type="fixed"'), "tip", "only after the last actuated joint"),
        (PLANAR, "base", "has no revolute or continuous joint"),
        (
            PLANAR.replace(
                '<bayeskino:acceleration value="2"/></joint>\n  <joint name="j2"', '</joint>\n  <joint name="j2"'
            ),
            "tip",
            "no <bayeskino:acceleration",
        ),
    ],
)
def test_bad_urdfs_raise_robot_errors(reader, text, ee_link, match):
    with pytest.raises(RobotError, match=match):
        READERS[reader](text, ee_link=ee_link)


def test_numpy_reader_messages_for_what_urdf_parser_py_refuses_itself():
    # urdf_parser_py refuses these in its own words; the numpy reader says what to fix
    no_velocity = PLANAR.replace('<limit lower="-3" upper="3" velocity="1"', '<limit lower="-3" upper="3"')
    with pytest.raises(RobotError, match="needs <limit velocity"):
        kinematics.parse_urdf(no_velocity, ee_link="tip")
    with pytest.raises(RobotError, match="urdf_parser_py cannot read"):
        read_urdf(no_velocity, ee_link="tip")
    with pytest.raises(RobotError, match="root element"):
        kinematics.parse_urdf("<robt/>", ee_link="tip")
    assert read_tree_pk("<robt/>").joints == ()  # urdf_parser_py reads any root tag ...
    with pytest.raises(RobotError, match="ee_link 'tip' is not a link"):  # ... and finds no chain in it
        read_urdf("<robt/>", ee_link="tip")


def test_robot_refuses_a_spec_whose_urdf_reads_differently():
    spec = kinematics.parse_urdf(PLANAR, ee_link="tip")
    moved = dataclasses.replace(spec, urdf=PLANAR.replace('xyz="0.5 0 0"', 'xyz="0.6 0 0"'))
    with pytest.raises(RobotError, match=r"differently \(joint_origins\)"):
        Robot(moved)
