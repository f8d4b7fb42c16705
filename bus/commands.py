"""Command layouts: the set-points an agent sends, as :class:`bus.schema.Command` messages.

Set-points travel as :class:`bus.schema.Command` (``kind`` and a flat ``values`` vector). Their
layouts are fixed here, once, for every driver:

========  =========================================  ==========================================
robot     kind and ``values``                        maps onto
========  =========================================  ==========================================
aerial    ``"position"``: ``[x, y, z, yaw, vx, vy,   MAVSDK
          vz, ax, ay, az, eta_1, eta_2]`` (world     ``set_position_velocity_acceleration_ned``
          frame W, ENU, m, rad, m/s, m/s^2; arm      (ENU -> NED: ``n = y, e = x, d = -z``,
          joint targets relative to a level body)    ``yaw_ned = pi/2 - yaw``); the arm
                                                     servos separately (``"arm"``)
ground    ``"velocity"``: ``[v, omega]`` (forward    ARIA ``VEL`` [mm/s] and ``RVEL``
          speed of the axle midpoint [m/s], turn     [deg/s] (re-sent every 500 ms)
          rate about world z [rad/s])
any       ``"hold"``: ``[x, y, z, yaw]``, the pose   aerial: hover there; ground: stop
          latched when holding began (W, m, rad)     (``VEL 0``, ``RVEL 0``)
any       ``"arm"``: arm joint position targets      not MAVLink or ARIA: the arm's own bus
          [rad], aerial ``[eta_1, eta_2]``           (``arm_link``; e.g. Dynamixel servos); in
          (relative to a level body), ground         simulation a ``Command`` to the sim, which
          ``[q_1, q_2, q_3, q_4]`` (the Pioneer      sets the arm's servo targets and leaves the
          arm's servos)                              base alone
========  =========================================  ==========================================

Every command is stamped with the simulation (or mocap) time of the state it was computed from,
so a simulator running in lockstep knows which control step it answers. ``"arm"`` commands never
answer a lockstep step: they only move the arm.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from bus import schema
from bus.validation import finite_number, finite_vector

__all__ = [
    "AERIAL_POSITION_LENGTH",
    "GROUND_VELOCITY_LENGTH",
    "HOLD_LENGTH",
    "ARM_LENGTHS",
    "AerialSetpoint",
    "GroundSetpoint",
    "HoldSetpoint",
    "ArmSetpoint",
    "Setpoint",
    "aerial_command",
    "ground_command",
    "hold_command",
    "arm_command",
    "parse_command",
]

AERIAL_POSITION_LENGTH: Final = 12
GROUND_VELOCITY_LENGTH: Final = 2
HOLD_LENGTH: Final = 4
ARM_LENGTHS: Final = (2, 4)
"""Joint counts of an ``"arm"`` command: the aerial 2-joint arm, the Pioneer's 4-joint arm."""


@dataclass(frozen=True)
class AerialSetpoint:
    """Position set-point of an aerial robot, world frame W (ENU).

    Attributes
    ----------
    position_m : ndarray, shape (3,)
        Target base position [m].
    yaw_rad : float
        Target heading [rad].
    velocity_m_s : ndarray, shape (3,)
        Feed-forward velocity [m/s].
    acceleration_m_s2 : ndarray, shape (3,)
        Feed-forward acceleration [m/s^2].
    arm_joints_rad : ndarray, shape (2,)
        Arm joint targets relative to a level body [rad].
    """

    position_m: np.ndarray
    yaw_rad: float
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    arm_joints_rad: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m",
                           finite_vector(self.position_m, 3, "AerialSetpoint.position_m"))
        object.__setattr__(self, "velocity_m_s",
                           finite_vector(self.velocity_m_s, 3, "AerialSetpoint.velocity_m_s"))
        object.__setattr__(self, "acceleration_m_s2",
                           finite_vector(self.acceleration_m_s2, 3,
                                          "AerialSetpoint.acceleration_m_s2"))
        object.__setattr__(self, "arm_joints_rad",
                           finite_vector(self.arm_joints_rad, 2, "AerialSetpoint.arm_joints_rad"))
        object.__setattr__(self, "yaw_rad", finite_number(self.yaw_rad, "AerialSetpoint.yaw_rad"))


@dataclass(frozen=True)
class GroundSetpoint:
    """Body-twist set-point of a differential-drive base.

    Attributes
    ----------
    linear_m_s : float
        Forward speed of the axle midpoint [m/s].
    angular_rad_s : float
        Turn rate about world z [rad/s].
    """

    linear_m_s: float
    angular_rad_s: float

    def __post_init__(self) -> None:
        for name in ("linear_m_s", "angular_rad_s"):
            object.__setattr__(self, name,
                               finite_number(getattr(self, name), f"GroundSetpoint.{name}"))


@dataclass(frozen=True)
class HoldSetpoint:
    """Hold still at a latched pose: aerial robots hover there, ground robots stop.

    Attributes
    ----------
    position_m : ndarray, shape (3,)
        Pose latched when holding began, world frame W [m].
    yaw_rad : float
        Heading latched with it [rad].
    """

    position_m: np.ndarray
    yaw_rad: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m",
                           finite_vector(self.position_m, 3, "HoldSetpoint.position_m"))
        object.__setattr__(self, "yaw_rad", finite_number(self.yaw_rad, "HoldSetpoint.yaw_rad"))


@dataclass(frozen=True)
class ArmSetpoint:
    """Joint position targets of a robot's arm; the base is left alone.

    Attributes
    ----------
    joints_rad : ndarray, shape (2,) or (4,)
        Aerial: ``[eta_1, eta_2]`` relative to a level body; ground: the Pioneer arm's four
        servo targets [rad].
    """

    joints_rad: np.ndarray

    def __post_init__(self) -> None:
        joints = np.asarray(self.joints_rad, dtype=float)
        if joints.ndim != 1 or joints.shape[0] not in ARM_LENGTHS:
            raise ValueError(f"ArmSetpoint.joints_rad: must have shape (2,) or (4,), "
                             f"got {joints.shape}")
        object.__setattr__(self, "joints_rad",
                           finite_vector(joints, joints.shape[0], "ArmSetpoint.joints_rad"))


Setpoint = AerialSetpoint | GroundSetpoint | HoldSetpoint | ArmSetpoint


def aerial_command(stamp: float, robot_id: str, setpoint: AerialSetpoint) -> schema.Command:
    """The ``"position"`` command of an aerial set-point (layout in the module docstring)."""
    values = np.concatenate([setpoint.position_m, [setpoint.yaw_rad], setpoint.velocity_m_s,
                             setpoint.acceleration_m_s2, setpoint.arm_joints_rad])
    return schema.Command(stamp, robot_id, "position", values)


def ground_command(stamp: float, robot_id: str, setpoint: GroundSetpoint) -> schema.Command:
    """The ``"velocity"`` command ``[v, omega]`` of a ground set-point."""
    return schema.Command(stamp, robot_id, "velocity",
                          np.array([setpoint.linear_m_s, setpoint.angular_rad_s]))


def hold_command(stamp: float, robot_id: str, setpoint: HoldSetpoint) -> schema.Command:
    """The ``"hold"`` command ``[x, y, z, yaw]`` of a latched pose."""
    return schema.Command(stamp, robot_id, "hold",
                          np.concatenate([setpoint.position_m, [setpoint.yaw_rad]]))


def arm_command(stamp: float, robot_id: str, joints_rad: Sequence[float] | np.ndarray
                ) -> schema.Command:
    """The ``"arm"`` command of arm joint targets (shape (2,) or (4,) [rad]).

    Raises
    ------
    ValueError
        Another number of joints, or a value that is not finite.
    """
    return schema.Command(stamp, robot_id, "arm", ArmSetpoint(joints_rad).joints_rad)


def parse_command(command: schema.Command) -> Setpoint:
    """The set-point a command carries, checking its layout.

    Parameters
    ----------
    command : bus.schema.Command
        ``"position"`` (aerial, 12 values), ``"velocity"`` (ground, 2 values), ``"hold"``
        (4 values) or ``"arm"`` (2 or 4 values).

    Returns
    -------
    AerialSetpoint or GroundSetpoint or HoldSetpoint or ArmSetpoint

    Raises
    ------
    ValueError
        If the values are not a vector of the kind's length (``"Command.values: must have 2
        values for kind 'velocity', got 3"``; ``got shape (...)`` when not a vector).
    """
    values = np.asarray(command.values, dtype=float)
    got = values.shape[0] if values.ndim == 1 else f"shape {values.shape}"
    if command.kind == "arm":
        if values.shape not in ((2,), (4,)):
            raise ValueError(f"Command.values: must have 2 (aerial) or 4 (ground) joint values "
                             f"for kind 'arm', got {got}")
        return ArmSetpoint(values)
    expected = {"position": AERIAL_POSITION_LENGTH, "velocity": GROUND_VELOCITY_LENGTH,
                "hold": HOLD_LENGTH}[command.kind]
    if values.shape != (expected,):
        raise ValueError(
            f"Command.values: must have {expected} values for kind {command.kind!r}, got {got}"
        )
    if command.kind == "position":
        return AerialSetpoint(values[:3], values[3], values[4:7], values[7:10], values[10:12])
    if command.kind == "velocity":
        return GroundSetpoint(values[0], values[1])
    return HoldSetpoint(values[:3], values[3])
