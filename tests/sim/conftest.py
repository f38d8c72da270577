"""Fixtures for the physics playback tests: the Gen3, the bartender table, a hand-made motion."""

from __future__ import annotations

import os

# MuJoCo reads its OpenGL backend when first imported; headless rendering needs EGL (or OSMesa).
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
from _sim_motion import bartender_motion

from bayeskino.containers import JointTrajectory, RobotSpec, Scene
from bayeskino.kinematics import gen3_spec
from bayeskino.scenes import bartender_table


@pytest.fixture(scope="session")
def spec() -> RobotSpec:
    return gen3_spec()


@pytest.fixture(scope="session")
def table_scene() -> Scene:
    return Scene((), bartender_table(), "table only")


@pytest.fixture(scope="session")
def motion() -> JointTrajectory:
    return bartender_motion()
