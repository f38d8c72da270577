"""The robot as a pytorch-kinematics chain, numpy in and numpy out."""

from __future__ import annotations

import numpy as np
import torch

from bayeskino import kinematics as npkin
from bayeskino.containers.robot import RobotSpec
from bayeskino.errors import RobotError, ValidationError
from bayeskino.kinematics import IKResult
from bayeskino.robot.description import build_chain, check_same_kinematics, read_tree_pk

__all__ = ["Robot", "load_robot"]


class Robot:
    """A serial arm: its :class:`RobotSpec` plus a pytorch-kinematics chain built from its URDF.

    The URDF (``spec.urdf``) is read again by ``urdf_parser_py``, the parser pytorch-kinematics
    ships, which must read the same chain as the spec's numpy reader
    (:func:`~bayeskino.robot.description.check_same_kinematics`); the chain is then built in
    float64 with pytorch-kinematics' public constructors
    (:func:`~bayeskino.robot.description.build_chain`). ``fk`` runs pytorch-kinematics;
    ``fk_fast`` runs the vectorised numpy kernel of :mod:`bayeskino.kinematics` (tested equal
    to 1e-9 on both shipped arms), which the collision checker and the planner's validity
    callables use. IK is the numpy damped least squares of :func:`bayeskino.kinematics.ik`.
    """

    def __init__(self, spec: RobotSpec, *, device: str = "cpu") -> None:
        """Build the chain of ``spec`` on ``device`` (see :func:`load_robot`).

        Raises:
            RobotError: ``urdf_parser_py`` cannot read ``spec.urdf``, or reads another chain
                than ``spec`` holds.
        """
        self.spec = spec
        self.device = torch.device(device)
        tree = read_tree_pk(spec.urdf)
        # The extensions (capsules, accelerations) come from the reader both share; compare the chain only.
        check_same_kinematics(
            spec, npkin.spec_from_tree(tree, spec.urdf, ee_link=spec.ee_link, default_acceleration=1.0)
        )
        chain = build_chain(tree, spec.link_names[-1], device=self.device)
        if tuple(chain.get_joint_parameter_names()) != spec.joint_names:
            raise RobotError(f"pk joint order {chain.get_joint_parameter_names()} differs from {spec.joint_names}.")
        self._frame_index = chain.get_frame_indices(*spec.link_names)
        self.chain = chain

    @classmethod
    def gen3(cls, *, device: str = "cpu") -> Robot:
        """The shipped Kinova Gen3 (``tool_frame`` = Robotiq 2F-85 TCP as end effector)."""
        return cls(npkin.gen3_spec(), device=device)

    @classmethod
    def panda(cls, *, device: str = "cpu") -> Robot:
        """The shipped Franka Emika Panda (``panda_hand_tcp`` = Franka Hand TCP as end effector)."""
        return cls(npkin.panda_spec(), device=device)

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


def load_robot(spec: RobotSpec | str, *, device: str = "cpu") -> Robot:
    """Build a :class:`Robot` (pytorch-kinematics chain) on ``device``.

    Args:
        spec: a :class:`RobotSpec` (e.g. from :func:`bayeskino.kinematics.parse_urdf` or
            :func:`bayeskino.robot.read_urdf`), or the name of a shipped robot, ``"gen3"`` or
            ``"panda"``.
        device: torch device of the chain.

    Returns:
        The robot.

    Raises:
        RobotError: an unknown robot name, or a URDF that pytorch-kinematics' parser reads
            differently (see :class:`Robot`).
    """
    return Robot(npkin.shipped_spec(spec) if isinstance(spec, str) else spec, device=device)
