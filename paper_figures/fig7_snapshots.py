"""Fig. 7: six snapshots of the bartender task played on the simulated Gen3 (MuJoCo).

Usage: ``python paper_figures/fig7_snapshots.py --out DIR [--quick] [--gif] [--fallback]``.
Writes ``fig7_snapshots.png`` (and ``.pdf`` unless ``--quick``), optionally ``fig7_run.gif``.

The paper's panels: (a) initial posture, (b) during picking, (c)-(e) during shaking, (f) during
placing. The trajectory is ``paper_figures/_cache/fig7_trajectory.npz`` (a saved, timed
JointTrajectory, e.g. the pipeline's plan of the Fig. 6(b) scene) when it exists, with its
snapshot times in ``fig7_trajectory_times.npy`` beside it; otherwise a demonstration of the bartender
task (seed 0, demo 1) resampled to 100 Hz, with the snapshot times from its phase labels.

Offscreen rendering needs OpenGL: the script tries ``MUJOCO_GL`` = (already set), ``egl``,
``osmesa`` in subprocesses and uses the first that renders (Debian packages: ``libegl1`` and
``libgl1-mesa-dri`` for EGL with Mesa's software renderer, ``libosmesa6`` for OSMesa). With
none, or with ``--fallback``, it draws the arm's collision capsules with matplotlib instead.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np

CACHE = Path(__file__).parent / "_cache"
_PROBE = (
    "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\".1\"/></worldbody></mujoco>');"
    "r = mujoco.Renderer(m, 16, 16); d = mujoco.MjData(m); r.update_scene(d); assert r.render().shape == (16, 16, 3)"
)


def probe_gl() -> str | None:
    """The first MUJOCO_GL backend that renders offscreen here (tried in subprocesses), or None."""
    candidates = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else []
    candidates += [b for b in ("egl", "osmesa") if b not in candidates]
    for backend in candidates:
        env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
        try:
            ok = (
                subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=60).returncode == 0
            )
        except subprocess.TimeoutExpired:
            ok = False
        if ok:
            return backend
    return None


def _phase_window(phase: np.ndarray, index: int) -> tuple[int, int]:
    """First contiguous run [start, stop) of a phase label."""
    idx = np.flatnonzero(phase == index)
    stop = idx[0] + int(np.argmax(np.diff(np.append(idx, idx[-1] + 2)) > 1)) + 1
    return int(idx[0]), int(stop)


def demo_trajectory():
    """The bartender demonstration, timed at 100 Hz, its snapshot times and its task geometry."""
    from bayeskino.containers.demos import DemoSet
    from bayeskino.demos import bartender_task, make_bartender_demos
    from bayeskino.sim import trajectory_from_positions

    cached = CACHE / "demos.npz"
    demos = DemoSet.load(str(cached)) if cached.is_file() else make_bartender_demos(5, seed=0)
    d = demos.demos[1]
    t = d.t - d.t[0]
    names = demos.phase_names

    def at(phase: str, frac: float) -> float:
        a, b = _phase_window(d.phase, names.index(phase))
        return float(t[a] + frac * (t[b - 1] - t[a]))

    # Three shaking panels at the extremes of the most oscillating joint: up, down, up again.
    a, b = _phase_window(d.phase, names.index("shake"))
    qs = d.q[a:b] - d.q[a:b].mean(axis=0)
    j = int(np.argmax(qs.std(axis=0)))
    thirds = np.array_split(np.arange(b - a), 3)
    picks = [thirds[0][np.argmax(qs[thirds[0], j])], thirds[1][np.argmin(qs[thirds[1], j])]]
    picks.append(thirds[2][np.argmax(qs[thirds[2], j])])
    shake_times = [float(t[a + k]) for k in picks]
    times = np.array([0.0, at("grasp", 0.5), *shake_times, at("place", 0.5)])
    events = {"grasped": at("grasp", 1.0), "released": at("place", 1.0)}
    traj = trajectory_from_positions(d.t, d.q, rate_hz=100.0, joint_names=demos.joint_names)
    return traj, times, bartender_task(), events


def bottle_and_tray(spec, t: np.ndarray, q: np.ndarray, frames: np.ndarray, task, events) -> list[list]:
    """Per frame: the bottle (on the table, in the gripper, then on the tray) and the tray.

    Args:
        spec: the robot.
        t: (T,) times of the whole run, s.
        q: (T, J) joint positions of the whole run, rad.
        frames: (N,) sample indices of the frames.
        task: the task geometry (bottle and tray).
        events: times at which the bottle is grasped and released, s.
    """
    from bayeskino.kinematics import ee_pose
    from bayeskino.sim.render import Decoration

    radius, height = (float(v) for v in task.bottle_size)
    start = np.asarray(task.bottle_base, float) + np.array([0, 0, height / 2])
    i_grasp, i_release = np.searchsorted(t, [events["grasped"], events["released"]]).clip(0, t.size - 1)
    grasp = ee_pose(spec, q[[i_grasp]])[0]
    offset = grasp[:3, :3].T @ (start - grasp[:3, 3])  # bottle centre in the tool frame while held
    tray = Decoration(
        "box",
        tuple(np.asarray(task.tray_base) + np.array([0, 0, task.tray_size[2] / 2])),
        tuple(np.asarray(task.tray_size) / 2),
        (0.25, 0.3, 0.75, 1.0),
    )
    out = []
    for i in frames:
        if i < i_grasp:
            center, rot = start, np.eye(3)
        else:
            hold = ee_pose(spec, q[[min(i, i_release)]])[0]
            rot = hold[:3, :3] @ grasp[:3, :3].T
            center = hold[:3, :3] @ offset + hold[:3, 3]
        bottle = Decoration(
            "cylinder", tuple(center), (radius, height / 2, 0.0), (0.1, 0.55, 0.2, 1.0), tuple(rot.ravel())
        )
        out.append([tray, bottle])
    return out


def main(out_dir: str | os.PathLike[str], *, smoke: bool, gif: bool = False, fallback: bool = False) -> list[Path]:
    """Simulate, snapshot and lay out Fig. 7 into ``out_dir``; ``smoke`` renders small, PNG only."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    backend = None if fallback else probe_gl()
    if backend is not None:
        os.environ["MUJOCO_GL"] = backend
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)

    import matplotlib.pyplot as plt

    from bayeskino.containers import Obstacle, Scene
    from bayeskino.io import load
    from bayeskino.kinematics import gen3_spec
    from bayeskino.scenes import bartender_table
    from bayeskino.sim import simulate
    from bayeskino.sim.render import CameraView, capsule_segments, render_frames
    from bayeskino.viz.snapshots import FIG7_LABELS, plot_capsule_snapshots, plot_snapshots, save_gif

    spec = gen3_spec()
    cached = CACHE / "fig7_trajectory.npz"
    if cached.is_file() and (CACHE / "fig7_trajectory_times.npy").is_file():
        traj, times, task, events = load(cached), np.load(CACHE / "fig7_trajectory_times.npy"), None, None
    else:
        traj, times, task, events = demo_trajectory()
    # Two obstacles of the Fig. 6(b) kind, placed clear of the played path.
    scene = Scene(
        (
            Obstacle.sphere(np.array([0.62, 0.05, 0.25]), 0.06, "obstacle 1"),
            Obstacle.sphere(np.array([0.25, -0.5, 0.45]), 0.06, "obstacle 2"),
        ),
        bartender_table(),
        "fig7",
    )
    result = simulate(traj, scene, spec, progress=not smoke)
    print(result.summary())
    idx = np.searchsorted(result.t, times).clip(0, result.t.size - 1)
    trails = [result.ee_path[: i + 1 : 5] for i in idx]
    written = []
    if backend is not None:
        try:  # the backend rendered in a fresh process; this one may have imported MuJoCo with another
            from bayeskino.sim.render import render_frames as _probe_render

            _probe_render(spec, scene, result.q[:1], width=16, height=16)
        except Exception as exc:
            print(f"offscreen rendering failed here ({type(exc).__name__}); drawing the capsules instead")
            backend = None
    if backend is not None:
        w, h = (400, 300) if smoke else (800, 600)
        decos = bottle_and_tray(spec, result.t, result.q, idx, task, events) if task is not None else None
        view = CameraView(lookat=(0.3, 0.0, 0.38), distance=1.65, azimuth=210.0, elevation=-16.0)
        images = render_frames(
            spec, scene, result.q[idx], camera=view, width=w, height=h, trails=trails, decorations=decos
        )
        fig = plot_snapshots(images, FIG7_LABELS, times=result.t[idx], panel_width=2.6 if smoke else 3.4)
        if gif:
            step = max(1, round(0.2 / float(np.median(np.diff(result.t)))))
            sel = np.arange(0, result.t.size, step * (3 if smoke else 1))
            all_decos = bottle_and_tray(spec, result.t, result.q, sel, task, events) if task is not None else None
            frames = render_frames(
                spec, scene, result.q[sel], width=320, height=240, camera=view, decorations=all_decos
            )
            written.append(save_gif(frames, out / "fig7_run.gif", fps=5.0 if smoke else 15.0))
    else:
        print("no offscreen OpenGL here: drawing the capsules with matplotlib instead")
        segs = capsule_segments(spec, result.q[idx])
        fig = plot_capsule_snapshots(segs, spec.capsule_radius, scene, FIG7_LABELS, trails=trails, times=result.t[idx])
    png = out / "fig7_snapshots.png"
    fig.savefig(png, dpi=100 if smoke else 200, bbox_inches="tight")
    written.insert(0, png)
    if not smoke:
        written.append(out / "fig7_snapshots.pdf")
        fig.savefig(written[-1], bbox_inches="tight")
    plt.close(fig)
    return written


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="paper_figures/out", help="output folder")
    parser.add_argument("--quick", action="store_true", help="smoke mode: small images, PNG only")
    parser.add_argument("--gif", action="store_true", help="also write an animated GIF of the run")
    parser.add_argument("--fallback", action="store_true", help="draw with matplotlib even if OpenGL works")
    args = parser.parse_args()
    for p in main(args.out, smoke=args.quick, gif=args.gif, fallback=args.fallback):
        print(p)
