"""The robot as a pytorch-kinematics chain, numpy in and numpy out."""

from __future__ import annotations

import contextlib
import io
import xml.etree.ElementTree as ET

import numpy as np
import pytorch_kinematics as pk
import torch

from bayeskino import kinematics as npkin
from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import RobotError, ValidationError
from bayeskino.kinematics import IKResult

__all__ = ["Robot", "load_robot"]


def _kinematic_urdf(spec: RobotSpec) -> str:
    """The URDF without collision elements and bayeskino extensions (pk needs only kinematics)."""
    root = ET.fromstring(spec.urdf)
    for link in root.iter("link"):
        for col in link.findall("collision"):
            link.remove(col)
    for joint in root.iter("joint"):
        for child in list(joint):
            if child.tag.startswith("{"):
                joint.remove(child)
    return ET.tostring(root, encoding="unicode")


class Robot:
    """A serial arm: its :class:`RobotSpec` plus a pytorch-kinematics chain built from its URDF.

    ``fk`` runs pytorch-kinematics (float64, exact fixed offsets); ``fk_fast`` runs the
    vectorised numpy kernel of :mod:`bayeskino.kinematics` (tested equal to 1e-9), which the
    collision checker and the planner's validity callables use. IK is the numpy damped least
    squares of :func:`bayeskino.kinematics.ik`.
    """

    def __init__(self, spec: RobotSpec, *, device: str = "cpu") -> None:
        """Build the chain of ``spec`` on ``device`` (see :func:`load_robot`)."""
        self.spec = spec
        self.device = torch.device(device)
        # pk's URDF parser writes to stderr about unknown attributes; keep libraries quiet.
        with contextlib.redirect_stderr(io.StringIO()):
            try:
                chain = pk.build_serial_chain_from_urdf(_kinematic_urdf(spec).encode(), spec.link_names[-1])
            except Exception as exc:  # pk raises bare exceptions of several kinds
                raise RobotError(f"pytorch-kinematics cannot build the chain of {spec.name!r}: {exc}") from exc
        chain = chain.to(dtype=torch.float64, device=self.device)
        if tuple(chain.get_joint_parameter_names()) != spec.joint_names:
            raise RobotError(f"pk joint order {chain.get_joint_parameter_names()} differs from {spec.joint_names}.")
        self._frame_index = torch.tensor([chain.frame_to_idx[n] for n in spec.link_names], device=self.device)
        self._exact_offsets(chain)
        self.chain = chain

    def _exact_offsets(self, chain: pk.SerialChain) -> None:
        """Replace pk's float32-built fixed offsets by the exact float64 ones of the spec.

        pk builds the offsets in float32 (cos(pi/2) = -4.4e-8 there), which costs 1.7e-7 m;
        after checking that both parsers read the same chain, use the exact values.
        """
        exact = chain._static_offsets.clone()
        nj = self.spec.num_joints
        for li, name in enumerate(self.spec.link_names):
            if li == 0:
                off = np.eye(4)
            elif li <= nj:
                off = self.spec.joint_origins[li - 1]
            else:
                off = self.spec.fixed_origins[li - nj - 1]
            exact[chain.frame_to_idx[name]] = torch.tensor(np.array(off), dtype=torch.float64)
        err = float((exact - chain._static_offsets).abs().max())
        if err > 1e-5:
            raise RobotError(f"pk and bayeskino.kinematics read different joint origins (max difference {err:.2e}).")
        axes = chain.axes.detach().cpu().numpy()
        if not np.allclose(axes, self.spec.joint_axes, atol=1e-6):
            raise RobotError("pk and bayeskino.kinematics read different joint axes.")
        chain._static_offsets = exact.to(self.device)

    @classmethod
    def gen3(cls, *, device: str = "cpu") -> Robot:
        """The shipped Kinova Gen3 (``tool_frame`` = Robotiq 2F-85 TCP as end effector)."""
        return cls(npkin.gen3_spec(), device=device)

    @property
    def num_joints(self) -> int:
        """Number of actuated joints J."""
        return self.spec.num_joints

    @property
    def link_names(self) -> tuple[str, ...]:
        """Names of the L frames that :meth:`fk` returns."""
        return self.spec.link_names

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.array(q, dtype=np.float64)  # a writable copy (torch refuses read-only arrays)
        if q.ndim != 2 or q.shape[1] != self.num_joints:
            raise ValidationError(f"q must have shape (B, {self.num_joints}), got {q.shape}; use q[None] for one pose.")
        if not np.all(np.isfinite(q)):
            raise ValidationError("q contains NaN or inf.")
        return q

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics of all link frames through pytorch-kinematics.

        Args:
            q: (B, J) joint angles, rad.

        Returns:
            (B, L, 4, 4) base-from-link transforms (float64), frames in ``link_names`` order.
        """
        q = self._check_q(q)
        with torch.no_grad():
            th = torch.as_tensor(q, dtype=torch.float64, device=self.device)
            frames = self.chain.forward_kinematics_tensor(th)  # (num_frames, B, 4, 4), frames first
            frames = frames.index_select(0, self._frame_index).transpose(0, 1)
        return frames.cpu().numpy()

    def fk_fast(self, q: np.ndarray) -> np.ndarray:
        """Same as :meth:`fk` with the vectorised numpy kernel (no torch): (B, J) -> (B, L, 4, 4)."""
        return npkin.fk(self.spec, self._check_q(q))

    def ee_pose(self, q: np.ndarray) -> np.ndarray:
        """End-effector (``spec.ee_link``) poses, (B, J) rad -> (B, 4, 4)."""
        return self.fk_fast(q)[:, self.spec.ee_index]

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """End-effector positions, (B, J) rad -> (B, 3) m."""
        return self.ee_pose(q)[:, :3, 3]

    def ee_orientation(self, q: np.ndarray) -> np.ndarray:
        """End-effector orientations as quaternions (w, x, y, z), w >= 0: (B, J) rad -> (B, 4)."""
        return npkin.rotation_to_quaternion(self.ee_pose(q)[:, :3, :3])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian of the end effector in the base frame, (B, J) -> (B, 6, J)."""
        return npkin.jacobian(self.spec, self._check_q(q))

    def ik(
        self,
        target_pose: np.ndarray | None = None,
        *,
        position: np.ndarray | None = None,
        orientation: np.ndarray | None = None,
        seed: int | np.random.Generator,
        q_init: np.ndarray | None = None,
        **options: float | int | str | bool,
    ) -> IKResult:
        """Inverse kinematics for a batch of end-effector targets.

        Give either ``target_pose`` or ``position`` (with an optional ``orientation``; without
        one the IK is position-only). Joint limits are respected; each target gets the warm
        start plus random restarts, and an unsolved target is reported with ``success=False``.

        Args:
            target_pose: (4, 4) or (B, 4, 4) base-from-tool poses, m.
            position: (3,) or (B, 3) tool positions, m.
            orientation: (4,) or (B, 4) quaternions (w, x, y, z), or None.
            seed: seed for the random restarts.
            q_init: (J,) or (B, J) warm start, rad.
            **options: passed on to :func:`bayeskino.kinematics.ik` (restarts, pos_tol, rot_tol, ...).

        Returns:
            An :class:`~bayeskino.kinematics.IKResult`.
        """
        if (target_pose is None) == (position is None):
            raise ValidationError("give exactly one of target_pose or position.")
        if target_pose is None:
            pos = np.atleast_2d(np.asarray(position, dtype=float))
            if pos.shape[1:] != (3,):
                raise ValidationError(f"position must be (3,) or (B, 3), got {np.shape(position)}.")
            target_pose = np.tile(np.eye(4), (pos.shape[0], 1, 1))
            target_pose[:, :3, 3] = pos
            if orientation is None:
                options["position_only"] = True
            else:
                quat = np.atleast_2d(np.asarray(orientation, dtype=float))
                if quat.shape[1:] != (4,) or quat.shape[0] not in (1, pos.shape[0]):
                    raise ValidationError(
                        f"orientation must be (4,) or (B, 4) quaternions, got {np.shape(orientation)}."
                    )
                target_pose[:, :3, :3] = npkin.quaternion_to_rotation(quat)
        elif orientation is not None:
            raise ValidationError("orientation goes with position, not with target_pose.")
        return npkin.ik(self.spec, target_pose, seed=seed, q_init=q_init, **options)  # type: ignore[arg-type]


def load_robot(spec: RobotSpec, *, device: str = "cpu") -> Robot:
    """Build a :class:`Robot` (pytorch-kinematics chain) for ``spec`` on ``device``."""
    return Robot(spec, device=device)
