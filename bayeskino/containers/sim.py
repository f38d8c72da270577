"""Physics playback containers: the simulator settings and what a run recorded (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from bayeskino.containers._validate import check, frozen_array

__all__ = ["SimConfig", "SimResult"]


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Settings of a physics playback run.

    Attributes:
        timestep: physics step, s (1 kHz, the rate of the Gen3's low-level torque loop).
        controller: ``"computed_torque"`` (inverse dynamics of the nominal model plus PD on the
            error) or ``"pd_gravity"`` (PD plus gravity compensation, no feed-forward).
        bandwidth: closed-loop natural frequency of the PD part, rad/s; None picks 30 for
            computed torque and 60 for PD with gravity compensation. Computed torque uses
            ``kp = bandwidth**2``, ``kd = 2 * damping_ratio * bandwidth`` on accelerations; PD with
            gravity compensation scales them by each joint's effective inertia at the start.
        damping_ratio: closed-loop damping ratio of the PD part.
        joint_damping: viscous joint damping, N m s/rad, or None to keep the URDF's values.
        armature: reflected rotor inertia added to every joint, kg m^2.
        tool_mass: mass of the tool (default: the Robotiq 2F-85, 0.921 kg, fact sheet section 5),
            attached to the flange; 0 for a bare flange.
        tool_com: (3,) centre of mass of the tool in the flange frame, m.
        rms_tolerance: largest accepted RMS tracking error per joint, rad.
        max_tolerance: largest accepted instantaneous tracking error per joint, rad.
        velocity_margin: accepted factor over the URDF velocity limits (1 = exactly the limits).
    """

    timestep: float = 0.001
    controller: Literal["computed_torque", "pd_gravity"] = "computed_torque"
    bandwidth: float | None = None
    damping_ratio: float = 1.0
    joint_damping: float | None = None
    armature: float = 0.0
    tool_mass: float = 0.921
    tool_com: tuple[float, float, float] = (0.0, 0.0, 0.058)
    rms_tolerance: float = 0.02
    max_tolerance: float = 0.1
    velocity_margin: float = 1.0

    @property
    def gain(self) -> float:
        """The bandwidth in use, rad/s (the controller's default when ``bandwidth`` is None)."""
        if self.bandwidth is not None:
            return float(self.bandwidth)
        return 30.0 if self.controller == "computed_torque" else 60.0

    def __post_init__(self) -> None:
        check(0 < self.timestep <= 0.01, self, f"timestep must be in (0, 0.01] s, got {self.timestep}.")
        check(
            self.controller in ("computed_torque", "pd_gravity"),
            self,
            f"controller must be 'computed_torque' or 'pd_gravity', got {self.controller!r}.",
        )
        check(self.bandwidth is None or self.bandwidth > 0, self, "bandwidth must be positive (or None).")
        check(self.damping_ratio > 0, self, "damping_ratio must be positive.")
        check(self.gain < 0.5 / self.timestep, self, "bandwidth * timestep must stay below 0.5 for stability.")
        check(self.joint_damping is None or self.joint_damping >= 0, self, "joint_damping must be >= 0.")
        check(self.armature >= 0 and self.tool_mass >= 0, self, "armature and tool_mass must be >= 0.")
        check(len(self.tool_com) == 3, self, "tool_com must hold 3 numbers (m, flange frame).")
        object.__setattr__(self, "tool_com", tuple(float(v) for v in self.tool_com))
        check(self.rms_tolerance > 0 and self.max_tolerance > 0, self, "tolerances must be positive.")
        check(self.velocity_margin > 0, self, "velocity_margin must be positive.")


@dataclass(frozen=True, slots=True, eq=False)
class SimResult:
    """What one physics playback recorded, at the sample times of the played trajectory.

    Attributes:
        t: (T,) sample times, s.
        q: (T, J) simulated joint positions, rad.
        qd: (T, J) simulated joint velocities, rad/s.
        q_ref: (T, J) reference positions (the trajectory), rad.
        torque: (T, J) torque applied by the actuators (after saturation), N m.
        torque_command: (T, J) torque the controller asked for (before saturation), N m.
        ee_path: (T, 3) simulated end-effector position in the base frame, m.
        ee_path_ref: (T, 3) end-effector position of the reference, m.
        tracking_rms: (J,) RMS of ``q_ref - q`` over the run, rad.
        tracking_max: (J,) largest ``|q_ref - q|``, rad.
        peak_torque: (J,) largest commanded ``|torque|`` over every physics step, N m.
        peak_velocity: (J,) largest simulated ``|qd|`` over every physics step, rad/s.
        saturation: (J,) fraction of physics steps at which the command exceeded the limit.
        effort_max: (J,) actuator torque limits, N m.
        qd_max: (J,) velocity limits, rad/s.
        contact_time: (N,) time of each arm–obstacle contact, s (one row per step, link, obstacle).
        contact_link: (N,) index into ``link_names`` of the touching arm link.
        contact_obstacle: (N,) index into ``obstacle_names`` of the touched obstacle.
        contact_depth: (N,) penetration depth, m (positive = overlap).
        contact_force: (N,) normal contact force, N.
        contact_position: (N, 3) contact point in the base frame, m.
        joint_names: (J,) joint names.
        link_names: link names that ``contact_link`` indexes.
        obstacle_names: obstacle names that ``contact_obstacle`` indexes (the table last, if any).
        controller: the controller used.
        timestep: physics step, s.
        rms_tolerance: accepted RMS tracking error, rad.
        max_tolerance: accepted instantaneous tracking error, rad.
        velocity_margin: accepted factor over ``qd_max``.
        wall_time: wall-clock time of the run, s.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    torque: np.ndarray
    torque_command: np.ndarray
    ee_path: np.ndarray
    ee_path_ref: np.ndarray
    tracking_rms: np.ndarray
    tracking_max: np.ndarray
    peak_torque: np.ndarray
    peak_velocity: np.ndarray
    saturation: np.ndarray
    effort_max: np.ndarray
    qd_max: np.ndarray
    contact_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    contact_link: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    contact_obstacle: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    contact_depth: np.ndarray = field(default_factory=lambda: np.zeros(0))
    contact_force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    contact_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    joint_names: tuple[str, ...] = ()
    link_names: tuple[str, ...] = ()
    obstacle_names: tuple[str, ...] = ()
    controller: str = "computed_torque"
    timestep: float = 0.001
    rms_tolerance: float = 0.02
    max_tolerance: float = 0.1
    velocity_margin: float = 1.0
    wall_time: float = float("nan")

    def __post_init__(self) -> None:
        t = frozen_array(self, "t", self.t, ndim=1)
        q = frozen_array(self, "q", self.q, shape=(t.size, None))
        j = q.shape[1]
        for name in ("qd", "q_ref", "torque", "torque_command"):
            frozen_array(self, name, getattr(self, name), shape=(t.size, j))
        for name in ("ee_path", "ee_path_ref"):
            frozen_array(self, name, getattr(self, name), shape=(t.size, 3))
        for name in ("tracking_rms", "tracking_max", "peak_torque", "peak_velocity", "saturation"):
            frozen_array(self, name, getattr(self, name), shape=(j,))
        frozen_array(self, "effort_max", self.effort_max, shape=(j,))
        frozen_array(self, "qd_max", self.qd_max, shape=(j,))
        n = frozen_array(self, "contact_time", self.contact_time, ndim=1).size
        frozen_array(self, "contact_link", self.contact_link, shape=(n,), dtype=np.int64)
        frozen_array(self, "contact_obstacle", self.contact_obstacle, shape=(n,), dtype=np.int64)
        frozen_array(self, "contact_depth", self.contact_depth, shape=(n,))
        frozen_array(self, "contact_force", self.contact_force, shape=(n,))
        frozen_array(self, "contact_position", np.reshape(self.contact_position, (n, 3)), shape=(n, 3))
        for name in ("joint_names", "link_names", "obstacle_names"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        check(len(self.joint_names) in (0, j), self, "joint_names must name every joint.")
        if n:
            check(int(self.contact_link.max()) < len(self.link_names), self, "contact_link exceeds link_names.")
            check(
                int(self.contact_obstacle.max()) < len(self.obstacle_names),
                self,
                "contact_obstacle exceeds obstacle_names.",
            )

    @property
    def duration(self) -> float:
        """Simulated time, s."""
        return float(self.t[-1] - self.t[0])

    @property
    def tracking_ok(self) -> bool:
        """Every joint's RMS and largest tracking error lie within the tolerances."""
        return bool(np.all(self.tracking_rms < self.rms_tolerance) and np.all(self.tracking_max < self.max_tolerance))

    @property
    def torque_ok(self) -> bool:
        """No commanded torque exceeded the actuator limits at any physics step."""
        return bool(np.all(self.peak_torque <= self.effort_max))

    @property
    def velocity_ok(self) -> bool:
        """No simulated joint speed exceeded ``velocity_margin`` times the velocity limits."""
        return bool(np.all(self.peak_velocity <= self.velocity_margin * self.qd_max))

    @property
    def collision_free(self) -> bool:
        """No arm link touched an obstacle (or the table)."""
        return self.contact_time.size == 0

    @property
    def ok(self) -> bool:
        """The run tracked, within torque and velocity limits, without contact."""
        return self.tracking_ok and self.torque_ok and self.velocity_ok and self.collision_free

    @property
    def torque_ratio(self) -> np.ndarray:
        """(J,) peak commanded torque over the limit (> 1 means the limit was exceeded)."""
        return self.peak_torque / self.effort_max

    def contact_pairs(self) -> tuple[tuple[str, str], ...]:
        """The distinct (link, obstacle) name pairs that touched, in order of first contact."""
        seen: dict[tuple[str, str], None] = {}
        for li, oi in zip(self.contact_link, self.contact_obstacle, strict=True):
            seen.setdefault((self.link_names[int(li)], self.obstacle_names[int(oi)]), None)
        return tuple(seen)

    def summary(self) -> str:
        """A few lines saying whether the run tracked, within limits and without contact."""
        worst = int(np.argmax(self.torque_ratio))
        lines = [
            f"simulated {self.duration:.2f} s with {self.controller} at {1 / self.timestep:.0f} Hz",
            f"tracking RMS max {self.tracking_rms.max():.4f} rad (tol {self.rms_tolerance}), "
            f"max error {self.tracking_max.max():.4f} rad (tol {self.max_tolerance}): "
            f"{'ok' if self.tracking_ok else 'VIOLATED'}",
            f"peak torque {self.peak_torque[worst]:.2f} / {self.effort_max[worst]:.0f} N m on joint {worst + 1}: "
            f"{'ok' if self.torque_ok else 'VIOLATED'}",
            f"peak speed ratio {np.max(self.peak_velocity / self.qd_max):.2f}: "
            f"{'ok' if self.velocity_ok else 'VIOLATED'}",
            "contacts: none"
            if self.collision_free
            else "contacts: " + ", ".join(f"{a}-{b}" for a, b in self.contact_pairs()),
        ]
        return "\n".join(lines)
