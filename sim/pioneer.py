"""Pioneer-3-DX-sized differential-drive base with a 4-DoF arm, as a PyBullet model.

Base control: a body twist ``(v, omega)`` (forward speed, turn rate) is turned into wheel speed
targets by the differential-drive kinematics and tracked by the wheels' velocity motors
(torque-limited by the URDF effort). Arm control: joint position targets for the servos.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p

from bus.frames import quaternion_xyzw_from_yaw
from bus.models import PIONEER_ARM_URDF, model_path
from bus.properties import PioneerProperties
from bus.validation import finite_number, finite_vector
from sim.bodies import (
    URDF_LOAD_FLAGS,
    ArmedRobotMixin,
    joint_indices_by_name,
    link_indices_by_name,
)

# Servo gains of PyBullet's position motors for the arm joints (constraint-based, unitless).
ARM_POSITION_GAIN = 0.3
ARM_VELOCITY_GAIN = 1.0


def wheel_speeds_from_twist(
    linear_mps: float,
    angular_radps: float,
    wheel_radius_m: float,
    axle_length_m: float,
    max_wheel_speed_radps: float,
) -> np.ndarray:
    """Differential-drive inverse kinematics.

    ``w_left = (v - omega b / 2) / r``, ``w_right = (v + omega b / 2) / r``; if either exceeds
    ``max_wheel_speed_radps`` both are scaled down together, which keeps the path curvature.

    Parameters
    ----------
    linear_mps : float
        Forward speed of the axle midpoint [m/s].
    angular_radps : float
        Turn rate about world z [rad/s].
    wheel_radius_m, axle_length_m : float
        ``r`` and ``b`` [m].
    max_wheel_speed_radps : float
        Wheel speed limit [rad/s].

    Returns
    -------
    np.ndarray, shape (2,)
        ``[w_left, w_right]`` [rad/s], positive rolls the robot forward.
    """
    half_track = 0.5 * axle_length_m
    speeds = np.array([linear_mps - angular_radps * half_track,
                       linear_mps + angular_radps * half_track]) / wheel_radius_m
    largest = np.max(np.abs(speeds))
    if largest > max_wheel_speed_radps:
        speeds *= max_wheel_speed_radps / largest
    return speeds


class PioneerArm(ArmedRobotMixin):
    """A differential-drive base with a 4-DoF arm in a PyBullet world.

    Control interface, called at the control rate: :meth:`set_velocity_command` (forward speed
    and turn rate, clipped to the URDF limits), :meth:`set_arm_targets` (joint position targets).
    :meth:`update_control` sends the wheel speed targets; the motors hold them between calls.

    Parameters
    ----------
    client_id : int
        PyBullet physics client.
    name : str
        Robot name.
    position_xy_m : array-like, shape (2,)
        Initial position of the base frame (ground point below the axle midpoint) [m].
    yaw_rad : float
        Initial heading [rad].
    arm_joint_positions_rad : array-like, shape (4,)
        Initial arm joint angles, also the initial arm targets [rad].
    urdf_path : Path, optional
        Model file; defaults to ``bus/models/pioneer_arm.urdf``.
    """

    ARM_JOINT_NAMES = ("arm_joint_1", "arm_joint_2", "arm_joint_3", "arm_joint_4")
    WHEEL_JOINT_NAMES = ("left_wheel_joint", "right_wheel_joint")

    def __init__(
        self,
        client_id: int,
        name: str,
        position_xy_m: np.ndarray,
        yaw_rad: float = 0.0,
        arm_joint_positions_rad: np.ndarray = (0.0, 0.0, 0.0, 0.0),
        urdf_path: Path | None = None,
    ) -> None:
        position_xy = finite_vector(position_xy_m, 2, "position_xy_m")
        yaw_rad = finite_number(yaw_rad, "yaw_rad")
        self.client_id = client_id
        self.name = name
        self.urdf_path = Path(urdf_path) if urdf_path is not None else model_path(
            PIONEER_ARM_URDF)
        self.properties = PioneerProperties.from_urdf(self.urdf_path)
        arm_start = self._checked_arm_targets(arm_joint_positions_rad)
        self.body_id = p.loadURDF(
            str(self.urdf_path),
            basePosition=[position_xy[0], position_xy[1], 0.0],
            baseOrientation=quaternion_xyzw_from_yaw(yaw_rad).tolist(),
            flags=URDF_LOAD_FLAGS,
            physicsClientId=client_id,
        )
        joints = joint_indices_by_name(client_id, self.body_id)
        links = link_indices_by_name(client_id, self.body_id)
        self.arm_joint_indices = [joints[joint_name] for joint_name in self.ARM_JOINT_NAMES]
        self.wheel_joint_indices = [joints[joint_name] for joint_name in self.WHEEL_JOINT_NAMES]
        self.end_effector_link_index = links["end_effector"]
        self.arm_link_indices = (links["arm_link_3"], links["arm_link_4"],
                                 self.end_effector_link_index)
        for joint_index, angle in zip(self.arm_joint_indices, arm_start, strict=True):
            p.resetJointState(self.body_id, joint_index, float(angle), physicsClientId=client_id)
        self._arm_targets = arm_start
        self._linear_mps = 0.0
        self._angular_radps = 0.0
        self._max_wheel_speed_radps = min(j.velocity_limit_radps
                                          for j in self.properties.wheel_joints)
        self._command_arm()
        self.update_control(0.0)

    @property
    def velocity_command(self) -> tuple[float, float]:
        """The held ``(v [m/s], omega [rad/s])`` after clipping."""
        return self._linear_mps, self._angular_radps

    def set_velocity_command(self, linear_mps: float, angular_radps: float) -> None:
        """Forward speed and turn rate of the base, clipped to the URDF's speed limits."""
        linear = finite_number(linear_mps, "linear_mps")
        angular = finite_number(angular_radps, "angular_radps")
        limit_v = self.properties.max_linear_speed_mps
        limit_w = self.properties.max_angular_speed_radps
        self._linear_mps = float(np.clip(linear, -limit_v, limit_v))
        self._angular_radps = float(np.clip(angular, -limit_w, limit_w))

    def set_arm_targets(self, joint_positions_rad: np.ndarray) -> None:
        """Joint position targets of the arm servos, shape (4,) [rad], within the URDF limits."""
        self._arm_targets = self._checked_arm_targets(joint_positions_rad)
        self._command_arm()

    def update_control(self, control_period_s: float) -> None:
        """Send the wheel speed targets of the held twist to the wheel motors."""
        del control_period_s  # the wheel motors are velocity servos: no state to integrate
        speeds = wheel_speeds_from_twist(
            self._linear_mps,
            self._angular_radps,
            self.properties.wheel_radius_m,
            self.properties.axle_length_m,
            self._max_wheel_speed_radps,
        )
        p.setJointMotorControlArray(
            self.body_id,
            self.wheel_joint_indices,
            p.VELOCITY_CONTROL,
            targetVelocities=speeds.tolist(),
            forces=[joint.effort_limit for joint in self.properties.wheel_joints],
            physicsClientId=self.client_id,
        )

    def apply_physics_step(self) -> None:
        """Nothing to re-apply: PyBullet's motors keep their targets between steps."""

    def wheel_speeds_radps(self) -> np.ndarray:
        """Measured ``[left, right]`` wheel speeds, shape (2,) [rad/s]."""
        states = p.getJointStates(self.body_id, self.wheel_joint_indices,
                                  physicsClientId=self.client_id)
        return np.array([state[1] for state in states])

    def _command_arm(self) -> None:
        p.setJointMotorControlArray(
            self.body_id,
            self.arm_joint_indices,
            p.POSITION_CONTROL,
            targetPositions=self._arm_targets.tolist(),
            forces=[joint.effort_limit for joint in self.properties.arm_joints],
            positionGains=[ARM_POSITION_GAIN] * len(self.arm_joint_indices),
            velocityGains=[ARM_VELOCITY_GAIN] * len(self.arm_joint_indices),
            physicsClientId=self.client_id,
        )
