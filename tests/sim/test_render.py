"""Snapshots: offscreen MuJoCo frames (when OpenGL is present) and the matplotlib fallback."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from _sim_motion import HOME, PICK

from bayeskino.containers import Obstacle, Scene
from bayeskino.errors import SimulationError, ValidationError
from bayeskino.kinematics import fk
from bayeskino.scenes import bartender_table
from bayeskino.sim.render import CameraView, Decoration, capsule_segments, render_frames
from bayeskino.viz.snapshots import FIG7_LABELS, plot_capsule_snapshots, plot_snapshots, save_gif


def _red(img: np.ndarray) -> int:
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(np.sum((r > 150) & (g < 80) & (b < 80)))


def _green(img: np.ndarray) -> int:
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(np.sum((g > 100) & (r < 60) & (b < 90)))


@pytest.fixture(scope="module")
def frames(spec):
    ball = Obstacle.sphere(np.array([0.45, 0.3, 0.5]), 0.08, "ball")
    scenes = (Scene((ball,), bartender_table()), Scene((), bartender_table()))
    bottle = Decoration("cylinder", (0.5, -0.22, 0.12), (0.035, 0.12, 0.0))
    try:
        with_ball = render_frames(
            spec, scenes[0], np.stack([HOME, PICK]), width=160, height=120, decorations=[[bottle], []]
        )
        without = render_frames(spec, scenes[1], HOME[None], width=160, height=120)
    except SimulationError as exc:
        pytest.skip(f"no offscreen OpenGL on this machine: {exc}")
    return with_ball, without


def test_rendered_frames_show_the_scene(frames):
    with_ball, without = frames
    assert with_ball.shape == (2, 120, 160, 3) and with_ball.dtype == np.uint8
    assert _red(with_ball[0]) > 30 and _red(without[0]) == 0  # the red obstacle, only where it is
    assert _green(with_ball[0]) > 20 and _green(with_ball[1]) == 0  # the bottle decoration of frame 0 only
    moved = np.abs(with_ball[0].astype(int) - with_ball[1].astype(int)).sum(axis=-1) > 30
    assert moved.mean() > 0.01  # the arm moved between the two postures


def test_render_rejects_bad_shapes(spec, table_scene):
    with pytest.raises(ValidationError, match="q must be"):
        render_frames(spec, table_scene, np.zeros((2, 6)))
    with pytest.raises(ValidationError, match="trails"):
        render_frames(spec, table_scene, np.zeros((2, 7)), trails=[None])


def test_capsule_segments_match_numpy_fk(spec):
    q = np.stack([HOME, PICK, np.zeros(7)])
    seg = capsule_segments(spec, q)
    frames_ = fk(spec, q)[:, spec.capsule_link]
    a = np.einsum("ncij,cj->nci", frames_[..., :3, :3], spec.capsule_a) + frames_[..., :3, 3]
    b = np.einsum("ncij,cj->nci", frames_[..., :3, :3], spec.capsule_b) + frames_[..., :3, 3]
    np.testing.assert_allclose(seg[:, :, 0], a, atol=1e-9)
    np.testing.assert_allclose(seg[:, :, 1], b, atol=1e-9)


def test_fallback_and_panel_figures(spec, tmp_path):
    q = np.stack([HOME, PICK] * 3)
    seg = capsule_segments(spec, q)
    scene = Scene((Obstacle.sphere(np.array([0.45, 0.3, 0.5]), 0.08),), bartender_table())
    fig = plot_capsule_snapshots(seg, spec.capsule_radius, scene, FIG7_LABELS, trails=[None, seg[:2, -1, 1]] * 3)
    axes = fig.get_axes()
    assert len(axes) == 6 and axes[5].get_title().startswith("(f) placing")
    # One thick line per capsule per panel (plus the ball's wireframe and the trail).
    assert sum(len(line.get_xdata()) == 2 for line in axes[0].get_lines()) == spec.capsule_link.size
    plt.close(fig)
    images = np.zeros((6, 30, 40, 3), np.uint8)
    fig = plot_snapshots(images, FIG7_LABELS, times=np.arange(6.0))
    assert [ax.get_title() for ax in fig.get_axes()][2] == "(c) shaking, t = 2.0 s"
    plt.close(fig)
    with pytest.raises(ValidationError, match="labels"):
        plot_snapshots(images, FIG7_LABELS[:3])
    images[:, :, :, 0] = np.arange(6)[:, None, None] * 40
    path = save_gif(images, tmp_path / "run.gif", fps=5)
    from PIL import Image

    with Image.open(path) as gif:
        assert gif.n_frames == 6


def test_camera_view_defaults_look_at_the_workcell():
    view = CameraView()
    assert -90 < view.elevation < 0 and 1.0 < view.distance < 3.0
