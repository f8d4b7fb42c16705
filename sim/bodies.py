"""PyBullet body helpers shared by the robot and payload models, and the state readout type.

Every PyBullet call names its ``physicsClientId``; nothing here holds a global client.

PyBullet reports a body's *inertial* (centre-of-mass) frame; the helpers below convert to the
URDF frames the models document (a robot's position is its URDF base-frame origin).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pybullet as p

from bus.frames import (
    matrix_from_quaternion_xyzw,
    quaternion_conjugate_xyzw,
    yaw_from_quaternion_xyzw,
)
from bus.validation import finite_vector

# Load every model with its URDF inertias (PyBullet otherwise recomputes them from the collision
# shapes) and with true cylinders (otherwise meshed, which makes wheels roll on polygons).
URDF_LOAD_FLAGS = p.URDF_USE_INERTIA_FROM_FILE | p.URDF_USE_IMPLICIT_CYLINDER


@dataclass(frozen=True)
class BodyState:
    """Ground-truth state of one body, as a motion-capture system would report it.

    Attributes
    ----------
    name : str
        Body name in the world.
    time_s : float
        Simulation time of the sample [s].
    position_m : np.ndarray, shape (3,)
        URDF base-frame origin in the world frame (ENU) [m].
    quaternion_xyzw : np.ndarray, shape (4,)
        Base-frame orientation, body to world, ``[x, y, z, w]``.
    linear_velocity_mps : np.ndarray, shape (3,)
        Velocity of the base-frame origin in the world frame [m/s].
    angular_velocity_radps : np.ndarray, shape (3,)
        Angular velocity in the world frame [rad/s].
    joint_positions_rad : np.ndarray, shape (n_joints,)
        Actuated arm joints, base to tip (empty for a payload) [rad].
    joint_velocities_radps : np.ndarray, shape (n_joints,)
        Their rates [rad/s].
    """

    name: str
    time_s: float
    position_m: np.ndarray
    quaternion_xyzw: np.ndarray
    linear_velocity_mps: np.ndarray
    angular_velocity_radps: np.ndarray
    joint_positions_rad: np.ndarray
    joint_velocities_radps: np.ndarray

    @property
    def yaw_rad(self) -> float:
        """Heading of the body x axis about world z [rad]."""
        return yaw_from_quaternion_xyzw(self.quaternion_xyzw)

    @property
    def rotation_matrix(self) -> np.ndarray:
        """Body-to-world rotation matrix, shape (3, 3)."""
        return matrix_from_quaternion_xyzw(self.quaternion_xyzw)


class SimRobot(Protocol):
    """What the world needs from a robot model."""

    name: str
    client_id: int
    body_id: int

    def state(self, time_s: float) -> BodyState:
        """Ground-truth state stamped with ``time_s``."""
        ...

    def update_control(self, control_period_s: float) -> None:
        """Run the low-level controller once (at the control rate)."""
        ...

    def apply_physics_step(self) -> None:
        """Re-apply actuator forces before one physics step (PyBullet clears external forces)."""
        ...

    def end_effector_position_m(self) -> np.ndarray:
        """Grasp point of the arm in the world frame, shape (3,) [m]."""
        ...


class Grasper(Protocol):
    """A robot whose end effector can hold a payload."""

    name: str
    client_id: int
    body_id: int
    end_effector_link_index: int
    arm_link_indices: tuple[int, ...]
    """Links near the gripper that overlap a held payload (collisions with it are ignored)."""

    def end_effector_position_m(self) -> np.ndarray:
        """Grasp point of the arm in the world frame, shape (3,) [m]."""
        ...


def link_indices_by_name(client_id: int, body_id: int) -> dict[str, int]:
    """Map URDF link names to PyBullet link indices (the base link is -1)."""
    base_name = p.getBodyInfo(body_id, physicsClientId=client_id)[0].decode()
    indices = {base_name: -1}
    for joint_index in range(p.getNumJoints(body_id, physicsClientId=client_id)):
        info = p.getJointInfo(body_id, joint_index, physicsClientId=client_id)
        indices[info[12].decode()] = joint_index
    return indices


def joint_indices_by_name(client_id: int, body_id: int) -> dict[str, int]:
    """Map URDF joint names to PyBullet joint indices."""
    return {
        p.getJointInfo(body_id, joint_index, physicsClientId=client_id)[1].decode(): joint_index
        for joint_index in range(p.getNumJoints(body_id, physicsClientId=client_id))
    }


def com_frame_pose(client_id: int, body_id: int, link_index: int) -> tuple[np.ndarray, np.ndarray]:
    """World pose of a link's centre-of-mass frame (the frame constraints are expressed in).

    Returns
    -------
    position_m : np.ndarray, shape (3,)
    quaternion_xyzw : np.ndarray, shape (4,)
    """
    if link_index == -1:
        position, orientation = p.getBasePositionAndOrientation(body_id, physicsClientId=client_id)
    else:
        position, orientation = p.getLinkState(body_id, link_index, computeForwardKinematics=1,
                                               physicsClientId=client_id)[:2]
    return np.array(position), np.array(orientation)


def link_frame_position(client_id: int, body_id: int, link_index: int) -> np.ndarray:
    """World position of a link's URDF frame origin, shape (3,) [m]."""
    if link_index == -1:
        return base_frame_state(client_id, body_id)[0]
    state = p.getLinkState(body_id, link_index, computeForwardKinematics=1,
                           physicsClientId=client_id)
    return np.array(state[4])


def base_frame_state(
    client_id: int, body_id: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State of the URDF base frame, corrected for the base link's inertial offset.

    With ``c`` the inertial-frame origin in the base frame and ``R`` the base orientation,
    ``p_base = p_com - R c`` and ``v_base = v_com + omega x (p_base - p_com)``.

    Returns
    -------
    position_m : np.ndarray, shape (3,)
    quaternion_xyzw : np.ndarray, shape (4,)
    linear_velocity_mps : np.ndarray, shape (3,)
    angular_velocity_radps : np.ndarray, shape (3,)
        All in the world frame.
    """
    com_position, com_orientation = p.getBasePositionAndOrientation(
        body_id, physicsClientId=client_id
    )
    com_velocity, angular_velocity = p.getBaseVelocity(body_id, physicsClientId=client_id)
    inertial_position, inertial_orientation = p.getDynamicsInfo(
        body_id, -1, physicsClientId=client_id
    )[3:5]
    # base orientation = com orientation * inverse(inertial orientation)
    base_position, base_orientation = p.multiplyTransforms(
        com_position,
        com_orientation,
        *p.invertTransform(inertial_position, inertial_orientation),
    )
    base_position = np.array(base_position)
    angular_velocity = np.array(angular_velocity)
    offset = base_position - np.array(com_position)
    linear_velocity = np.array(com_velocity) + np.cross(angular_velocity, offset)
    return base_position, np.array(base_orientation), linear_velocity, angular_velocity


def create_grasp_constraint(
    client_id: int,
    holder_body_id: int,
    holder_link_index: int,
    held_body_id: int,
    held_link_index: int,
    grasp_point_m: np.ndarray,
    joint_type: int,
    max_force_n: float,
) -> int:
    """Tie two links together at a world point, in their current relative pose.

    Both constraint frames are placed at ``grasp_point_m`` with world-aligned axes, expressed in
    each link's centre-of-mass frame, so creating the constraint moves nothing.

    Parameters
    ----------
    grasp_point_m : np.ndarray, shape (3,)
        The world point that the two links share [m].
    joint_type : int
        ``p.JOINT_FIXED`` (rigid grasp) or ``p.JOINT_POINT2POINT`` (pinch, rotation free).
    max_force_n : float
        Largest force the constraint may apply [N].

    Returns
    -------
    int
        PyBullet constraint id.
    """
    grasp_point = np.asarray(grasp_point_m, dtype=float)
    holder_position, holder_orientation = com_frame_pose(client_id, holder_body_id,
                                                         holder_link_index)
    held_position, held_orientation = com_frame_pose(client_id, held_body_id, held_link_index)
    holder_frame = matrix_from_quaternion_xyzw(holder_orientation).T @ (
        grasp_point - holder_position
    )
    held_frame = matrix_from_quaternion_xyzw(held_orientation).T @ (grasp_point - held_position)
    constraint_id = p.createConstraint(
        parentBodyUniqueId=holder_body_id,
        parentLinkIndex=holder_link_index,
        childBodyUniqueId=held_body_id,
        childLinkIndex=held_link_index,
        jointType=joint_type,
        jointAxis=[0.0, 0.0, 0.0],
        parentFramePosition=holder_frame.tolist(),
        childFramePosition=held_frame.tolist(),
        parentFrameOrientation=quaternion_conjugate_xyzw(holder_orientation).tolist(),
        childFrameOrientation=quaternion_conjugate_xyzw(held_orientation).tolist(),
        physicsClientId=client_id,
    )
    p.changeConstraint(constraint_id, maxForce=max_force_n, physicsClientId=client_id)
    return constraint_id


def set_collisions_between(
    client_id: int,
    body_a: int,
    links_a: list[int],
    body_b: int,
    links_b: list[int],
    enabled: bool,
) -> None:
    """Enable or disable collision checks between every pair of the listed links."""
    for link_a in links_a:
        for link_b in links_b:
            p.setCollisionFilterPair(body_a, body_b, link_a, link_b, int(enabled),
                                     physicsClientId=client_id)


def all_link_indices(client_id: int, body_id: int) -> list[int]:
    """Indices of every link of a body, base (-1) included."""
    return [-1, *range(p.getNumJoints(body_id, physicsClientId=client_id))]


class ArmedRobotMixin:
    """State readout and arm-target checks shared by the robot models that carry an arm.

    Expects ``name``, ``client_id``, ``body_id``, ``arm_joint_indices``,
    ``end_effector_link_index``, ``ARM_JOINT_NAMES`` and ``properties.arm_joints``.
    """

    name: str
    client_id: int
    body_id: int
    arm_joint_indices: list[int]
    end_effector_link_index: int
    ARM_JOINT_NAMES: tuple[str, ...]

    def state(self, time_s: float) -> BodyState:
        """Ground-truth state (base frame, world axes) stamped with ``time_s``."""
        position, orientation, velocity, angular_velocity = base_frame_state(self.client_id,
                                                                            self.body_id)
        joint_states = p.getJointStates(self.body_id, self.arm_joint_indices,
                                        physicsClientId=self.client_id)
        return BodyState(
            name=self.name,
            time_s=float(time_s),
            position_m=position,
            quaternion_xyzw=orientation,
            linear_velocity_mps=velocity,
            angular_velocity_radps=angular_velocity,
            joint_positions_rad=np.array([state[0] for state in joint_states]),
            joint_velocities_radps=np.array([state[1] for state in joint_states]),
        )

    def end_effector_position_m(self) -> np.ndarray:
        """Grasp point (gripper frame origin), world frame, shape (3,) [m]."""
        return link_frame_position(self.client_id, self.body_id, self.end_effector_link_index)

    def _checked_arm_targets(self, joint_positions_rad: np.ndarray) -> np.ndarray:
        targets = finite_vector(joint_positions_rad, len(self.ARM_JOINT_NAMES),
                                 "arm joint_positions_rad")
        for target, joint in zip(targets, self.properties.arm_joints, strict=True):
            if not joint.lower_rad <= target <= joint.upper_rad:
                raise ValueError(
                    f"{self.name}: target {target} rad of {joint.name} is outside "
                    f"[{joint.lower_rad}, {joint.upper_rad}]"
                )
        return targets
