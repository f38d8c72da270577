"""The compiled validity kernels (numba) against the numpy kernels: the same verdicts, distances within 1e-12."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bayeskino import kinematics
from bayeskino.containers.robot import Obstacle, Scene
from bayeskino.errors import ConfigError
from bayeskino.interfaces import densify
from bayeskino.robot import _jit, geometry, kernels, make_validity
from bayeskino.robot.collision import CollisionChecker
from bayeskino.robot.validity import CHANCE_CAP, make_clearance
from bayeskino.scenes import bartender_table

pytestmark = pytest.mark.skipif(not _jit.HAVE_NUMBA, reason="numba is not installed: the numpy kernels are used")

HOME = np.array([0, 0.26179939, 3.14159265, -2.26892803, 0, 0.95993109, 1.57079633])


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _tilted_box(center, extents) -> Obstacle:
    box = Obstacle.box(np.asarray(center, float), np.asarray(extents, float))
    pose = box.pose.copy()
    pose[:3, :3] = _rot(np.array([1.0, 2.0, 2.0]) / 3.0, 0.7)
    return replace(box, pose=pose)


SCENES = {
    "table": Scene((), bartender_table(), "table"),
    "spheres+box": Scene(
        (
            Obstacle.sphere(np.array([0.45, 0.1, 0.3]), 0.1),
            Obstacle.sphere(np.array([0.3, -0.3, 0.55]), 0.08),
            Obstacle.box(np.array([0.5, 0.3, 0.2]), np.array([0.1, 0.2, 0.3])),
        ),
        bartender_table(),
        "spheres+box",
    ),
    "tilted box": Scene((_tilted_box([0.4, -0.2, 0.35], [0.3, 0.05, 0.25]),), bartender_table(), "tilted"),
    "no table": Scene((Obstacle.sphere(np.array([0.0, 0.4, 0.6]), 0.15),), None, "floating"),
}


@pytest.fixture(scope="module")
def spec():
    return kinematics.gen3_spec()


@pytest.fixture(scope="module")
def configs(spec):
    q = kinematics.sample_configurations(spec, 3000, seed=7)
    q[::97] = HOME  # a posture over the table, and some beyond the limits
    q[5::211, 1] = 2.5
    return q


def _pair(spec, scene, **kw):
    return make_validity(spec, scene, kernel="compiled", **kw), make_validity(spec, scene, kernel="numpy", **kw)


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("margin", [0.0, 0.02])
def test_is_valid_verdicts_equal_numpy(spec, configs, name, margin):
    (fast, _, _), (ref, _, _) = _pair(spec, SCENES[name], margin=margin)
    got, want = fast(configs), ref(configs)
    assert 0.05 < want.mean() < 0.95  # both verdicts occur
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_clearances_within_1e12_of_numpy(spec, configs, name):
    for cap in (0.05, CHANCE_CAP):
        fast = make_clearance(spec, SCENES[name], margin=0.01, cap=cap, kernel="compiled")
        ref = make_clearance(spec, SCENES[name], margin=0.01, cap=cap, kernel="numpy")
        got, want = fast(configs), ref(configs)
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        assert (want < 0).any() and (want > 0).any()


def test_end_effector_and_task_points_within_1e12(spec, configs):
    (_, _, fast), (_, _, ref) = _pair(spec, SCENES["table"])
    np.testing.assert_allclose(fast(configs), ref(configs), rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.task_points(configs), ref.task_points(configs), rtol=0, atol=1e-12)


def test_verdicts_at_the_margin_boundary(spec, configs):
    # margins a hair below and above each configuration's closest pair: the exact decision at the boundary
    scene = SCENES["spheres+box"]
    q = configs[:200]
    q = q[np.all((q >= spec.q_min) & (q <= spec.q_max), axis=1)]
    d = CollisionChecker(spec, scene).pair_distances(q)
    closest = np.min(np.concatenate([v.reshape(len(q), -1) for v in d.values()], axis=1), axis=1)
    free = q[closest > 1e-3]
    for i, qi in enumerate(free[:40]):
        for eps, collide in ((-1e-9, False), (1e-9, True)):
            margin = float(closest[closest > 1e-3][i] + eps)
            (fast, _, _), (ref, _, _) = _pair(spec, scene, margin=margin)
            assert fast(qi[None])[0] == ref(qi[None])[0] == (not collide)


def test_check_motion_equals_numpy_on_random_paths(spec):
    rng = np.random.default_rng(3)
    (_, fast, _), (_, ref, _) = _pair(spec, SCENES["spheres+box"])
    starts = kinematics.sample_configurations(spec, 300, seed=4)
    got, want = [], []
    for q0 in starts:
        path = q0 + np.cumsum(rng.normal(scale=0.02, size=(int(rng.integers(1, 40)), 7)), axis=0)
        got.append(fast(path))
        want.append(ref(path))
    assert 0.1 < np.mean(want) < 0.9
    assert got == want
    bad = HOME[None].repeat(3, 0)
    bad[1, 2] = np.inf
    assert not fast(bad) and not ref(bad)
    assert fast(HOME[None]) and fast(np.zeros((0, 7)))


def test_check_motion_checks_every_densified_configuration(spec):
    # a sphere met by one interpolated configuration only: check_motion must find it in any order
    start, end = HOME.copy(), HOME.copy()
    start[0], end[0] = -0.6, 0.6
    tool = kinematics.ee_pose(spec, HOME[None])[0, :3, 3]
    scene = Scene((Obstacle.sphere(tool, 0.01),), bartender_table())
    (valid, fast, _), (_, ref, _) = _pair(spec, scene)
    dense = densify(np.stack([start, end]), 0.02)
    flags = valid(dense)
    assert flags[0] and flags[-1] and not flags.all()
    assert not fast(np.stack([start, end])) and not ref(np.stack([start, end]))


def test_coarse_to_fine_is_a_permutation_starting_at_the_end():
    for n in (1, 2, 3, 7, 8, 9, 64, 100):
        order = kernels.coarse_to_fine(n)
        assert order[0] == n - 1
        np.testing.assert_array_equal(np.sort(order), np.arange(n))


def test_general_joint_axes_use_the_rodrigues_branch(spec, configs):
    axes = np.array(spec.joint_axes, float)
    axes[2] = [0.0, 0.6, 0.8]
    axes[5] = [1.0, 0.0, 0.0]
    tilted = replace(spec, joint_axes=axes)
    (fast, _, fee), (ref, _, ree) = _pair(tilted, SCENES["spheres+box"])
    np.testing.assert_array_equal(fast(configs), ref(configs))
    np.testing.assert_allclose(fee(configs), ree(configs), rtol=0, atol=1e-12)
    np.testing.assert_allclose(fee(configs), kinematics.fk(tilted, configs)[:, tilted.ee_index, :3, 3], atol=1e-12)


def test_segment_kernels_within_1e12_of_numpy():
    rng = np.random.default_rng(11)
    n = 4000
    p0, p1 = rng.normal(scale=0.6, size=(n, 3)), rng.normal(scale=0.6, size=(n, 3))
    p1[::5] = p0[::5] + 1e-14  # degenerate segments
    p1[1::7, 2] = p0[1::7, 2]  # parallel to a face
    half = rng.uniform(0.05, 0.5, size=(n, 3))
    want = geometry.segment_box_sdf(p0, p1, half)
    got = np.array([kernels.segment_box_sdf(p0[i], p1[i], half[i]) for i in range(n)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    hits = geometry.segment_hits_box(p0, p1, half)
    np.testing.assert_array_equal([kernels.segment_hits_box(p0[i], p1[i], half[i], 0.0) for i in range(n)], hits)
    # segment 0: p0[i] - p1[i]; segment 1: p1[500 + i] - p0[1000 + i]
    starts, ends = np.stack([p0[:500], p1[500:1000]], axis=1), np.stack([p1[:500], p0[1000:1500]], axis=1)
    want = geometry.segment_segment_distance(p0[:500], p1[:500], p1[500:1000], p0[1000:1500]) ** 2
    got = [kernels.segment_segment_distance2(starts[i], ends[i], 0, 1) for i in range(500)]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_mesh_scene_equals_numpy(spec, configs):
    trimesh = pytest.importorskip("trimesh")
    box = trimesh.creation.box(extents=[0.2, 0.3, 0.4])
    pose = np.eye(4)
    pose[:3, 3] = [0.45, 0.0, 0.3]
    scene = Scene((Obstacle.mesh(box.vertices, box.faces, pose, "box mesh"),), bartender_table(), "mesh")
    (fast, fm, _), (ref, rm, _) = _pair(spec, scene, margin=0.01)
    q = configs[:600]
    np.testing.assert_array_equal(fast(q), ref(q))
    assert 0.05 < ref(q).mean() < 0.95
    np.testing.assert_allclose(fast.clearance(q), ref.clearance(q), rtol=0, atol=1e-12)
    path = np.stack([HOME, HOME + 0.3])
    assert fm(path) == rm(path)


def test_kernel_choice(monkeypatch):
    assert _jit.resolve_kernel("numpy") == "numpy"
    assert _jit.resolve_kernel("compiled") == "compiled"
    monkeypatch.setenv("BAYESKINO_KERNEL", "numpy")
    assert _jit.resolve_kernel(None) == "numpy"
    monkeypatch.delenv("BAYESKINO_KERNEL")
    assert _jit.resolve_kernel(None) == "compiled"
    with pytest.raises(ConfigError):
        _jit.resolve_kernel("cuda")
    monkeypatch.setattr(_jit, "HAVE_NUMBA", False)
    assert _jit.resolve_kernel("compiled") == "numpy"  # the fallback without numba
