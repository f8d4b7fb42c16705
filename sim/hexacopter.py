"""Hexacopter with a 2-DoF arm: rotor mixer, cascaded position controller, PyBullet model.

The vehicle is a body-wrench model: the controller asks for a collective thrust ``T`` and a body
torque ``tau``; the mixer turns that wrench into six rotor thrusts ``f`` (clipped to the rotor's
range), and every physics step each rotor's thrust is applied as an external force along the body
z axis at the rotor's position, plus the rotors' summed drag torque about body z.

Mixer (body frame, rotor ``i`` at ``(x_i, y_i)``, spin direction ``s_i``, ``c = km / kf``)::

    [T, tau_x, tau_y, tau_z]^T = M f,   M = [[1 ...], [y_i ...], [-x_i ...], [-s_i c ...]]

and the allocation is the least-norm inverse ``f = pinv(M) [T, tau]^T``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as p

from bus.frames import (
    matrix_from_quaternion_xyzw,
    quaternion_xyzw_from_yaw,
    vee,
)
from bus.models import HEXACOPTER_ARM_URDF, model_path
from bus.properties import STANDARD_GRAVITY_MPS2, HexacopterProperties
from bus.validation import finite_number, finite_vector, positive_number
from sim.bodies import (
    URDF_LOAD_FLAGS,
    ArmedRobotMixin,
    base_frame_state,
    joint_indices_by_name,
    link_indices_by_name,
)

# Servo gains of PyBullet's position motors for the arm joints (constraint-based, unitless).
ARM_POSITION_GAIN = 0.3
ARM_VELOCITY_GAIN = 1.0
# Friction torque of an unpowered arm joint [N m].
PASSIVE_JOINT_FRICTION_NM = 0.05


def rotor_mixer_matrix(
    rotor_positions_m: np.ndarray, spin_directions: tuple[int, ...], torque_per_thrust_m: float
) -> np.ndarray:
    """Map rotor thrusts to the body wrench.

    Parameters
    ----------
    rotor_positions_m : np.ndarray, shape (n_rotors, 3)
        Rotor centres in the body frame [m].
    spin_directions : tuple of int, length n_rotors
        +1 counter-clockwise seen from above, -1 clockwise.
    torque_per_thrust_m : float
        Drag torque per newton of thrust, ``km / kf`` [m].

    Returns
    -------
    np.ndarray, shape (4, n_rotors)
        ``M`` with ``[T, tau_x, tau_y, tau_z] = M @ f`` (body frame, N and N m).
    """
    positions = np.asarray(rotor_positions_m, dtype=float)
    directions = np.asarray(spin_directions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3 or len(directions) != len(positions):
        raise ValueError("rotor_positions_m: must be (n, 3) with one spin direction per rotor")
    return np.vstack(
        [
            np.ones(len(positions)),
            positions[:, 1],
            -positions[:, 0],
            -directions * torque_per_thrust_m,
        ]
    )


def allocate_rotor_thrusts(
    wrench: np.ndarray, mixer_pseudo_inverse: np.ndarray, max_thrust_per_rotor_n: float
) -> np.ndarray:
    """Rotor thrusts for a body wrench, yaw given up first when the rotors saturate.

    ``f_0 = pinv(M) [T, tau_x, tau_y, 0]`` and ``f_z = pinv(M) [0, 0, 0, tau_z]``; the result
    is ``clip(f_0 + lambda f_z, 0, f_max)`` with the largest ``lambda`` in ``[0, 1]`` that keeps
    ``f_0 + lambda f_z`` within ``[0, f_max]`` (when ``f_0`` itself is inside). Yaw authority
    is small (drag torque), and spending thrust on it would lift or drop the vehicle.

    Parameters
    ----------
    wrench : np.ndarray, shape (4,)
        ``[T, tau_x, tau_y, tau_z]`` in the body frame [N, N m].
    mixer_pseudo_inverse : np.ndarray, shape (n_rotors, 4)
        ``pinv(M)`` of :func:`rotor_mixer_matrix`.
    max_thrust_per_rotor_n : float
        Upper thrust bound of one rotor [N].

    Returns
    -------
    np.ndarray, shape (n_rotors,)
        Rotor thrusts [N].
    """
    wrench = np.asarray(wrench, dtype=float)
    without_yaw = mixer_pseudo_inverse[:, :3] @ wrench[:3]
    yaw_part = mixer_pseudo_inverse[:, 3] * wrench[3]
    scale = 1.0
    for base, extra in zip(without_yaw, yaw_part, strict=True):
        if extra > 1e-12:
            scale = min(scale, max(max_thrust_per_rotor_n - base, 0.0) / extra)
        elif extra < -1e-12:
            scale = min(scale, max(base, 0.0) / -extra)
    return np.clip(without_yaw + scale * yaw_part, 0.0, max_thrust_per_rotor_n)


@dataclass(frozen=True)
class HexacopterGains:
    """Gains of the cascaded position/attitude controller.

    The translational gains act on accelerations (``a = kp e_p + kd e_v + ki int e_p``, so
    ``kp`` is in 1/s^2, ``kd`` in 1/s, ``ki`` in 1/s^3); the attitude gains are angular
    accelerations per radian / per rad/s and are multiplied by the vehicle's inertia.

    Attributes
    ----------
    position_kp : np.ndarray, shape (3,)
    velocity_kd : np.ndarray, shape (3,)
    position_ki : np.ndarray, shape (3,)
    integral_limit_m_s : float
        Bound of each component of the position-error integral [m s].
    integral_zone_m : float
        The integral only accumulates on axes whose position error is below this [m], so a
        long move does not wind it up (it is there to take up unmodelled payload weight).
    attitude_kp : np.ndarray, shape (3,)
        Roll, pitch, yaw [1/s^2].
    rate_kd : np.ndarray, shape (3,)
        Roll, pitch, yaw rate [1/s].
    max_horizontal_accel_mps2 : float
        Bound of the commanded horizontal acceleration [m/s^2].
    max_vertical_accel_mps2 : float
        Bound of the commanded vertical acceleration, both ways [m/s^2].
    """

    position_kp: np.ndarray = field(default_factory=lambda: np.array([4.0, 4.0, 8.0]))
    velocity_kd: np.ndarray = field(default_factory=lambda: np.array([3.5, 3.5, 5.0]))
    position_ki: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.5, 2.0]))
    integral_limit_m_s: float = 2.0
    integral_zone_m: float = 0.15
    attitude_kp: np.ndarray = field(default_factory=lambda: np.array([400.0, 400.0, 30.0]))
    rate_kd: np.ndarray = field(default_factory=lambda: np.array([40.0, 40.0, 8.0]))
    max_horizontal_accel_mps2: float = 5.0
    max_vertical_accel_mps2: float = 5.0

    def __post_init__(self) -> None:
        for name in ("position_kp", "velocity_kd", "position_ki", "attitude_kp", "rate_kd"):
            value = finite_vector(getattr(self, name), 3, f"HexacopterGains.{name}")
            if np.any(value < 0.0):
                raise ValueError(f"HexacopterGains.{name}: must be >= 0, got {value}")
            object.__setattr__(self, name, value)
        for name in ("integral_limit_m_s", "integral_zone_m", "max_horizontal_accel_mps2",
                     "max_vertical_accel_mps2"):
            positive_number(getattr(self, name), f"HexacopterGains.{name}")


@dataclass(frozen=True)
class HexacopterSetpoint:
    """Reference of the position controller, world frame (ENU).

    Attributes
    ----------
    position_m : np.ndarray or None, shape (3,)
        Target position [m]; ``None`` flies on velocity alone (no position or integral term).
    velocity_mps : np.ndarray, shape (3,)
        Target velocity (feed-forward when a position is given) [m/s].
    acceleration_mps2 : np.ndarray, shape (3,)
        Feed-forward acceleration [m/s^2].
    yaw_rad : float
        Target heading [rad].
    """

    position_m: np.ndarray | None
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    yaw_rad: float


class CascadedPositionController:
    """Position PID -> desired thrust vector -> geometric attitude PD (Lee et al. 2010).

    Outer loop, world frame:
    ``a_cmd = kp (p_ref - p) + kd (v_ref - v) + ki int (p_ref - p) dt + a_ff`` (bounded; the
    integral runs only on axes within ``integral_zone_m`` of the target), and
    the force ``F = m_total (a_cmd + g e_z)``, its tilt bounded by ``max_tilt_rad``.
    Inner loop: desired axes ``b3 = F / |F|``, ``b2 = b3 x [cos psi, sin psi, 0]`` (normalized),
    ``b1 = b2 x b3``; thrust ``T = F . R e_z``; attitude error
    ``e_R = vee(R_d^T R - R^T R_d) / 2``; torque ``tau = -J (k_R e_R + k_w w_b) + w_b x J w_b``.

    Parameters
    ----------
    gains : HexacopterGains
    vehicle_mass_kg : float
        Mass of the vehicle with its arm [kg].
    inertia_kgm2 : np.ndarray, shape (3, 3)
        Inertia about the centre of mass in body axes [kg m^2].
    max_tilt_rad : float
        Largest tilt of the thrust axis from vertical [rad].
    gravity_mps2 : float
        Gravity magnitude [m/s^2].
    """

    def __init__(
        self,
        gains: HexacopterGains,
        vehicle_mass_kg: float,
        inertia_kgm2: np.ndarray,
        max_tilt_rad: float,
        gravity_mps2: float,
    ) -> None:
        positive_number(vehicle_mass_kg, "vehicle_mass_kg")
        inertia = np.asarray(inertia_kgm2, dtype=float)
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
            raise ValueError("inertia_kgm2: must be a finite (3, 3) matrix")
        if not 0.0 < max_tilt_rad < 0.5 * np.pi:
            raise ValueError(f"max_tilt_rad: must be in (0, pi/2), got {max_tilt_rad}")
        self.gains = gains
        self.vehicle_mass_kg = float(vehicle_mass_kg)
        self.inertia_kgm2 = inertia
        self.max_tilt_rad = float(max_tilt_rad)
        self.gravity_mps2 = float(gravity_mps2)
        self._position_error_integral = np.zeros(3)

    def reset(self) -> None:
        """Forget the integral term."""
        self._position_error_integral = np.zeros(3)

    def thrust_vector(
        self,
        setpoint: HexacopterSetpoint,
        position_m: np.ndarray,
        velocity_mps: np.ndarray,
        control_period_s: float,
        payload_mass_kg: float = 0.0,
    ) -> np.ndarray:
        """Outer (position) loop: the force the rotors should produce, world frame.

        Parameters
        ----------
        setpoint : HexacopterSetpoint
        position_m, velocity_mps : np.ndarray, shape (3,)
            Measured state, world frame.
        control_period_s : float
            Time since the previous call [s] (integrator step).
        payload_mass_kg : float
            Extra mass the vehicle is known to carry (feed-forward) [kg].

        Returns
        -------
        np.ndarray, shape (3,)
            ``F`` [N], with ``F_z > 0`` and its tilt within ``max_tilt_rad``.
        """
        gains = self.gains
        velocity_error = setpoint.velocity_mps - np.asarray(velocity_mps, dtype=float)
        acceleration = gains.velocity_kd * velocity_error + setpoint.acceleration_mps2
        if setpoint.position_m is not None:
            position_error = setpoint.position_m - np.asarray(position_m, dtype=float)
            integrating = np.abs(position_error) < gains.integral_zone_m
            self._position_error_integral = np.clip(
                self._position_error_integral + integrating * position_error * control_period_s,
                -gains.integral_limit_m_s,
                gains.integral_limit_m_s,
            )
            acceleration = (
                acceleration
                + gains.position_kp * position_error
                + gains.position_ki * self._position_error_integral
            )
        horizontal_norm = np.linalg.norm(acceleration[:2])
        if horizontal_norm > gains.max_horizontal_accel_mps2:
            acceleration[:2] *= gains.max_horizontal_accel_mps2 / horizontal_norm
        acceleration[2] = np.clip(acceleration[2], -gains.max_vertical_accel_mps2,
                                  gains.max_vertical_accel_mps2)

        total_mass = self.vehicle_mass_kg + payload_mass_kg
        force = total_mass * (acceleration + np.array([0.0, 0.0, self.gravity_mps2]))
        # Keep the thrust axis within the tilt bound (and never upside down).
        force[2] = max(force[2], 0.1 * total_mass * self.gravity_mps2)
        horizontal_force = np.linalg.norm(force[:2])
        max_horizontal_force = force[2] * np.tan(self.max_tilt_rad)
        if horizontal_force > max_horizontal_force:
            force[:2] *= max_horizontal_force / horizontal_force
        return force

    def attitude_wrench(
        self,
        thrust_vector_n: np.ndarray,
        yaw_rad: float,
        rotation_matrix: np.ndarray,
        angular_velocity_world_radps: np.ndarray,
    ) -> np.ndarray:
        """Inner (attitude) loop: the body wrench that turns the thrust axis onto ``F``.

        Parameters
        ----------
        thrust_vector_n : np.ndarray, shape (3,)
            ``F`` from :meth:`thrust_vector`, world frame [N].
        yaw_rad : float
            Target heading [rad].
        rotation_matrix : np.ndarray, shape (3, 3)
            Measured body-to-world rotation.
        angular_velocity_world_radps : np.ndarray, shape (3,)
            Measured angular velocity, world frame.

        Returns
        -------
        np.ndarray, shape (4,)
            ``[T, tau_x, tau_y, tau_z]``, body frame [N, N m]; ``T >= 0``.
        """
        gains = self.gains
        force = np.asarray(thrust_vector_n, dtype=float)
        body_z_desired = force / np.linalg.norm(force)
        heading = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
        body_y_desired = np.cross(body_z_desired, heading)
        body_y_desired /= np.linalg.norm(body_y_desired)
        body_x_desired = np.cross(body_y_desired, body_z_desired)
        rotation_desired = np.column_stack([body_x_desired, body_y_desired, body_z_desired])

        rotation = np.asarray(rotation_matrix, dtype=float)
        thrust = max(float(force @ rotation[:, 2]), 0.0)
        attitude_error = 0.5 * vee(rotation_desired.T @ rotation - rotation.T @ rotation_desired)
        body_rate = rotation.T @ np.asarray(angular_velocity_world_radps, dtype=float)
        torque = (
            -self.inertia_kgm2 @ (gains.attitude_kp * attitude_error + gains.rate_kd * body_rate)
            + np.cross(body_rate, self.inertia_kgm2 @ body_rate)
        )
        return np.concatenate([[thrust], torque])


def composite_inertia(client_id: int, body_id: int) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia of a whole multibody in its current configuration.

    ``J = sum_k R_k diag(I_k) R_k^T + m_k (|d_k|^2 1 - d_k d_k^T)`` with ``d_k`` the offset of
    link ``k``'s centre of mass from the composite one, all in base-frame axes.

    Returns
    -------
    mass_kg : float
    center_of_mass_m : np.ndarray, shape (3,)
        In the base frame.
    inertia_kgm2 : np.ndarray, shape (3, 3)
        About the composite centre of mass, base-frame axes.
    """
    base_position, base_orientation, _, _ = base_frame_state(client_id, body_id)
    base_rotation = matrix_from_quaternion_xyzw(base_orientation)
    masses, centers, inertias = [], [], []
    for link_index in range(-1, p.getNumJoints(body_id, physicsClientId=client_id)):
        info = p.getDynamicsInfo(body_id, link_index, physicsClientId=client_id)
        if link_index == -1:
            com_position, com_orientation = p.getBasePositionAndOrientation(
                body_id, physicsClientId=client_id
            )
        else:
            com_position, com_orientation = p.getLinkState(
                body_id, link_index, computeForwardKinematics=1, physicsClientId=client_id
            )[:2]
        link_rotation = base_rotation.T @ matrix_from_quaternion_xyzw(np.array(com_orientation))
        masses.append(info[0])
        centers.append(base_rotation.T @ (np.array(com_position) - base_position))
        inertias.append(link_rotation @ np.diag(info[2]) @ link_rotation.T)
    mass = float(np.sum(masses))
    center = np.sum([m * c for m, c in zip(masses, centers, strict=True)], axis=0) / mass
    inertia = np.zeros((3, 3))
    for link_mass, link_center, link_inertia in zip(masses, centers, inertias, strict=True):
        offset = link_center - center
        inertia += link_inertia + link_mass * (offset @ offset * np.eye(3) - np.outer(offset,
                                                                                    offset))
    return mass, center, inertia


class Hexacopter(ArmedRobotMixin):
    """A hexacopter with a 2-DoF arm in a PyBullet world.

    Control interface, called at the control rate: :meth:`set_position_target` (position,
    velocity and yaw set-point for the cascaded controller), :meth:`command_rotor_thrusts`
    (open-loop rotor thrusts), :meth:`set_arm_targets` (joint position targets of the arm's
    servos). :meth:`update_control` runs the position loop at the control rate and holds its
    thrust vector; :meth:`apply_physics_step` runs the attitude loop and the mixer before every
    physics step, as an autopilot runs its attitude loop faster than its position loop, and
    applies the rotor forces. The fast attitude loop matters when two vehicles hold one rigid
    bar: forces along the bar act on each vehicle below its centre of mass and pitch it, and a
    slow attitude loop lets the two vehicles push each other into oscillation.

    Arm tilt compensation (on by default): the vehicle pitches to accelerate, and the arm pitches
    with it. With a rigidly held bar that would tilt the bar and make the two vehicles fight
    over altitude, so before each physics step the servo target of joint 1 becomes
    ``eta_1 - theta``, with ``theta = asin(-R[2, 0])`` the body pitch: the arm targets are then
    angles relative to a level body. Roll cannot be compensated by pitch joints; instead the
    gripper turns on an unpowered roll bearing, so two vehicles holding one bar can roll
    differently (they must, to turn it).

    Parameters
    ----------
    client_id : int
        PyBullet physics client.
    name : str
        Robot name.
    position_m : array-like, shape (3,)
        Initial base-frame position, world frame [m].
    yaw_rad : float
        Initial heading [rad].
    arm_joint_positions_rad : array-like, shape (2,)
        Initial arm joint angles, also the initial arm targets [rad].
    gains : HexacopterGains, optional
    gravity_mps2 : float
        Gravity used by the controller's feed-forward [m/s^2].
    arm_tilt_compensation : bool
        Subtract the body pitch from the joint-1 target (see above).
    passive_arm_joints : tuple of int
        Arm joints (0 or 1) left unpowered, turning freely against a small friction torque;
        their targets are ignored. Two vehicles holding one rigid bar form a closed chain in
        which one of the four arm joints is fixed by the other three (thesis 2.2.2: eta_22
        follows from eta_11, eta_12, eta_21); powering all four makes the servos fight.
    urdf_path : Path, optional
        Model file; defaults to ``bus/models/hexacopter_arm.urdf``.
    """

    ARM_JOINT_NAMES = ("arm_joint_1", "arm_joint_2")

    def __init__(
        self,
        client_id: int,
        name: str,
        position_m: np.ndarray,
        yaw_rad: float = 0.0,
        arm_joint_positions_rad: np.ndarray = (0.0, 0.0),
        gains: HexacopterGains | None = None,
        gravity_mps2: float = STANDARD_GRAVITY_MPS2,
        arm_tilt_compensation: bool = True,
        passive_arm_joints: tuple[int, ...] = (),
        urdf_path: Path | None = None,
    ) -> None:
        position = finite_vector(position_m, 3, "position_m")
        yaw_rad = finite_number(yaw_rad, "yaw_rad")
        passive = tuple(int(index) for index in passive_arm_joints)
        if any(index not in range(len(self.ARM_JOINT_NAMES)) for index in passive):
            raise ValueError(f"passive_arm_joints: must hold arm joint numbers 0 or 1, got "
                             f"{passive_arm_joints!r}")
        self.client_id = client_id
        self.name = name
        self.urdf_path = Path(urdf_path) if urdf_path is not None else model_path(
            HEXACOPTER_ARM_URDF)
        self.properties = HexacopterProperties.from_urdf(self.urdf_path)
        arm_start = self._checked_arm_targets(arm_joint_positions_rad)
        self.body_id = p.loadURDF(
            str(self.urdf_path),
            basePosition=position.tolist(),
            baseOrientation=quaternion_xyzw_from_yaw(yaw_rad).tolist(),
            flags=URDF_LOAD_FLAGS,
            physicsClientId=client_id,
        )
        joints = joint_indices_by_name(client_id, self.body_id)
        links = link_indices_by_name(client_id, self.body_id)
        self.arm_joint_indices = [joints[joint_name] for joint_name in self.ARM_JOINT_NAMES]
        self.end_effector_link_index = links["end_effector"]
        self.arm_link_indices = (links["arm_link_1"], links["arm_link_2"],
                                 self.end_effector_link_index)
        self.wrist_roll_joint_index = joints["wrist_roll_joint"]
        p.setJointMotorControl2(self.body_id, self.wrist_roll_joint_index, p.VELOCITY_CONTROL,
                                targetVelocity=0.0, force=PASSIVE_JOINT_FRICTION_NM,
                                physicsClientId=client_id)
        for joint_index, angle in zip(self.arm_joint_indices, arm_start, strict=True):
            p.resetJointState(self.body_id, joint_index, float(angle), physicsClientId=client_id)
        self._arm_targets = arm_start
        self.arm_tilt_compensation = bool(arm_tilt_compensation)
        self.passive_arm_joints = passive
        self._body_pitch_rad = 0.0
        mass, _, inertia = composite_inertia(client_id, self.body_id)
        self.controller = CascadedPositionController(
            gains if gains is not None else HexacopterGains(),
            vehicle_mass_kg=mass,
            inertia_kgm2=inertia,
            max_tilt_rad=self.properties.max_tilt_rad,
            gravity_mps2=gravity_mps2,
        )
        mixer = rotor_mixer_matrix(self.properties.rotor_positions_m,
                                   self.properties.spin_directions,
                                   self.properties.torque_per_thrust_m)
        self.mixer_matrix = mixer
        self._mixer_pseudo_inverse = np.linalg.pinv(mixer)
        self._yaw_torque_per_thrust = mixer[3]
        self._rotor_thrusts = np.zeros(self.properties.rotor_count)
        self._open_loop_thrusts: np.ndarray | None = None
        # Hover until the first control step.
        self._thrust_vector = np.array([0.0, 0.0, mass * gravity_mps2])
        self.payload_mass_kg = 0.0
        self._setpoint = HexacopterSetpoint(position, np.zeros(3), np.zeros(3), float(yaw_rad))
        self._command_arm()

    @property
    def setpoint(self) -> HexacopterSetpoint:
        """The controller's current reference."""
        return self._setpoint

    @property
    def rotor_thrusts_n(self) -> np.ndarray:
        """Rotor thrusts of the last physics step, shape (6,) [N]."""
        return self._rotor_thrusts.copy()

    @property
    def rotor_speeds_radps(self) -> np.ndarray:
        """Rotor speeds of those thrusts, ``sqrt(f / kf)``, shape (6,) [rad/s]."""
        return np.sqrt(self._rotor_thrusts / self.properties.kf)

    def set_position_target(
        self,
        position_m: np.ndarray | None,
        velocity_mps: np.ndarray = (0.0, 0.0, 0.0),
        yaw_rad: float | None = None,
        acceleration_mps2: np.ndarray = (0.0, 0.0, 0.0),
    ) -> None:
        """Set the reference of the cascaded controller (and leave open-loop thrust mode).

        Parameters
        ----------
        position_m : array-like, shape (3,), or None
            Target position, world frame [m]; ``None`` tracks ``velocity_mps`` alone.
        velocity_mps : array-like, shape (3,)
            Target (feed-forward) velocity [m/s].
        yaw_rad : float, optional
            Target heading [rad]; keeps the previous one when omitted.
        acceleration_mps2 : array-like, shape (3,)
            Feed-forward acceleration [m/s^2].
        """
        position = None if position_m is None else finite_vector(position_m, 3, "position_m")
        yaw = self._setpoint.yaw_rad if yaw_rad is None else finite_number(yaw_rad, "yaw_rad")
        self._setpoint = HexacopterSetpoint(
            position,
            finite_vector(velocity_mps, 3, "velocity_mps"),
            finite_vector(acceleration_mps2, 3, "acceleration_mps2"),
            yaw,
        )
        self._open_loop_thrusts = None

    def hold_position(self) -> None:
        """Hover where the vehicle is now, at its current heading."""
        state = self.state(time_s=0.0)
        self.controller.reset()
        self.set_position_target(state.position_m, yaw_rad=state.yaw_rad)

    def command_rotor_thrusts(self, thrusts_n: np.ndarray) -> None:
        """Fly open loop on the given rotor thrusts until the next position target.

        Parameters
        ----------
        thrusts_n : array-like, shape (6,)
            Per-rotor thrusts, each in ``[0, max_thrust_per_rotor_n]`` [N].
        """
        thrusts = finite_vector(thrusts_n, self.properties.rotor_count, "thrusts_n")
        if np.any(thrusts < 0.0) or np.any(thrusts > self.properties.max_thrust_per_rotor_n):
            raise ValueError(
                f"thrusts_n: must lie in [0, {self.properties.max_thrust_per_rotor_n}] N, "
                f"got {thrusts}"
            )
        self._open_loop_thrusts = thrusts

    def set_arm_targets(self, joint_positions_rad: np.ndarray) -> None:
        """Joint position targets of the arm servos, shape (2,) [rad], within the URDF limits."""
        self._arm_targets = self._checked_arm_targets(joint_positions_rad)
        self._command_arm()

    def update_control(self, control_period_s: float) -> None:
        """Run the position loop once; hold its thrust vector for the control period."""
        if self._open_loop_thrusts is not None:
            return
        position, _, velocity, _ = base_frame_state(self.client_id, self.body_id)
        self._thrust_vector = self.controller.thrust_vector(
            self._setpoint, position, velocity, control_period_s,
            payload_mass_kg=self.payload_mass_kg,
        )

    def apply_physics_step(self) -> None:
        """Attitude loop and arm tilt compensation, then apply the rotor forces.

        Each rotor's thrust acts along body z at the rotor's position; the rotors' summed drag
        torque acts about body z.
        """
        position, orientation, _, angular_velocity = base_frame_state(self.client_id,
                                                                      self.body_id)
        rotation = matrix_from_quaternion_xyzw(orientation)
        if self.arm_tilt_compensation:
            self._body_pitch_rad = float(np.arcsin(np.clip(-rotation[2, 0], -1.0, 1.0)))
            self._command_arm()
        if self._open_loop_thrusts is not None:
            self._rotor_thrusts = self._open_loop_thrusts.copy()
        else:
            wrench = self.controller.attitude_wrench(self._thrust_vector, self._setpoint.yaw_rad,
                                                     rotation, angular_velocity)
            self._rotor_thrusts = allocate_rotor_thrusts(
                wrench, self._mixer_pseudo_inverse, self.properties.max_thrust_per_rotor_n
            )
        body_z = rotation[:, 2]
        for rotor_position, thrust in zip(self.properties.rotor_positions_m,
                                          self._rotor_thrusts, strict=True):
            p.applyExternalForce(
                self.body_id,
                -1,
                (thrust * body_z).tolist(),
                (position + rotation @ rotor_position).tolist(),
                p.WORLD_FRAME,
                physicsClientId=self.client_id,
            )
        yaw_torque = float(self._yaw_torque_per_thrust @ self._rotor_thrusts)
        p.applyExternalTorque(self.body_id, -1, (yaw_torque * body_z).tolist(), p.WORLD_FRAME,
                              physicsClientId=self.client_id)

    def _command_arm(self) -> None:
        targets = self._arm_targets.copy()
        if self.arm_tilt_compensation:
            first = self.properties.arm_joints[0]
            targets[0] = np.clip(targets[0] - self._body_pitch_rad, first.lower_rad,
                                 first.upper_rad)
        powered = [k for k in range(len(self.arm_joint_indices))
                   if k not in self.passive_arm_joints]
        p.setJointMotorControlArray(
            self.body_id,
            [self.arm_joint_indices[k] for k in powered],
            p.POSITION_CONTROL,
            targetPositions=[float(targets[k]) for k in powered],
            forces=[self.properties.arm_joints[k].effort_limit for k in powered],
            positionGains=[ARM_POSITION_GAIN] * len(powered),
            velocityGains=[ARM_VELOCITY_GAIN] * len(powered),
            physicsClientId=self.client_id,
        )
        if self.passive_arm_joints:
            # A zero-speed velocity motor with a tiny force limit is joint friction.
            p.setJointMotorControlArray(
                self.body_id,
                [self.arm_joint_indices[k] for k in self.passive_arm_joints],
                p.VELOCITY_CONTROL,
                targetVelocities=[0.0] * len(self.passive_arm_joints),
                forces=[PASSIVE_JOINT_FRICTION_NM] * len(self.passive_arm_joints),
                physicsClientId=self.client_id,
            )
