"""Physics playback of timed joint trajectories on the Gen3 in MuJoCo (the only MuJoCo user).

The stand-in for the paper's ROS Gazebo run: :func:`simulate` loads the arm from the
planner's URDF text, adds the scene, tracks the trajectory with a torque controller and
returns a :class:`~bayeskino.containers.SimResult`; :func:`render_frames` draws snapshots
offscreen (EGL or OSMesa).
"""

from bayeskino.sim.model import SimModel as SimModel
from bayeskino.sim.model import build_model as build_model
from bayeskino.sim.playback import body_positions as body_positions
from bayeskino.sim.playback import simulate as simulate
from bayeskino.sim.reference import scale_time as scale_time
from bayeskino.sim.reference import trajectory_from_positions as trajectory_from_positions
from bayeskino.sim.render import CameraView as CameraView
from bayeskino.sim.render import Decoration as Decoration
from bayeskino.sim.render import capsule_segments as capsule_segments
from bayeskino.sim.render import render_frames as render_frames

__all__ = [
    "CameraView",
    "Decoration",
    "SimModel",
    "body_positions",
    "build_model",
    "capsule_segments",
    "render_frames",
    "scale_time",
    "simulate",
    "trajectory_from_positions",
]
