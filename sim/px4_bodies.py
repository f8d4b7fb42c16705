"""The simulated bodies a PX4-like endpoint (:mod:`sim.px4_endpoint`) flies.

The endpoint reaches its vehicle through the small :class:`VehicleBody` protocol, in the
simulator's world frame W (ENU, bodies FLU): :class:`HexacopterBody` adapts
:class:`sim.hexacopter.Hexacopter`, :class:`PointMassBody` needs nothing but numpy. Nothing here
calls PyBullet.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from bus.frames import quaternion_xyzw_from_yaw, wrap_angle
from bus.validation import finite_vector, non_negative_number, positive_number

if TYPE_CHECKING:
    from sim.hexacopter import Hexacopter

__all__ = ["VehicleKinematics", "VehicleBody", "PointMassBody", "HexacopterBody"]


class VehicleKinematics(NamedTuple):
    """State of the simulated vehicle, world frame W (ENU), body FLU.

    Attributes
    ----------
    position_m : np.ndarray, shape (3,)
        Base position [m].
    velocity_m_s : np.ndarray, shape (3,)
        Base velocity [m/s].
    quaternion_xyzw : np.ndarray, shape (4,)
        Rotation body -> W, ``[x, y, z, w]``.
    angular_velocity_rad_s : np.ndarray, shape (3,)
        Angular velocity in W [rad/s].
    """

    position_m: np.ndarray
    velocity_m_s: np.ndarray
    quaternion_xyzw: np.ndarray
    angular_velocity_rad_s: np.ndarray


class VehicleBody(Protocol):
    """What the endpoint needs from the simulated vehicle (world frame W, ENU)."""

    def state(self) -> VehicleKinematics:
        """The vehicle's state now."""
        ...

    def set_target(self, position_m: np.ndarray | None, velocity_m_s: np.ndarray,
                   acceleration_m_s2: np.ndarray, yaw_rad: float | None) -> None:
        """Fly to ``position_m`` (shape (3,) [m], or None: track ``velocity_m_s`` alone) with
        feed-forward velocity [m/s] and acceleration [m/s^2] (shape (3,)) at heading
        ``yaw_rad`` [rad] (None keeps the current target heading)."""
        ...

    def hold(self) -> None:
        """Hover (or stay on the ground) where the vehicle is now, at its current heading."""
        ...


@dataclass
class PointMassBody:
    """A point mass with a heading: a PD position loop, bounded acceleration and speed.

    ``a = kp (p_t - p) + kd (v_t - v) + a_ff`` (no position term without a position target),
    its norm clipped to ``max_acceleration_m_s2``; the heading turns toward the target at most
    ``max_yaw_rate_rad_s``. The body cannot go below ``ground_z_m``. The attitude is level (only
    the heading is modelled). Advance it with :meth:`step`.

    Attributes
    ----------
    position_m : np.ndarray, shape (3,)
        Position, world frame W (ENU) [m].
    yaw_rad : float
        Heading [rad].
    ground_z_m : float
        Height of the ground [m].
    kp : float
        Position gain [1/s^2].
    kd : float
        Velocity gain [1/s].
    max_acceleration_m_s2 : float
    max_speed_m_s : float
    max_yaw_rate_rad_s : float
    """

    position_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = 0.0
    ground_z_m: float = 0.0
    kp: float = 16.0
    kd: float = 8.0
    max_acceleration_m_s2: float = 8.0
    max_speed_m_s: float = 5.0
    max_yaw_rate_rad_s: float = 2.0

    def __post_init__(self) -> None:
        self.position_m = finite_vector(self.position_m, 3, "PointMassBody.position_m")
        for name in ("kp", "kd", "max_acceleration_m_s2", "max_speed_m_s",
                     "max_yaw_rate_rad_s"):
            setattr(self, name, positive_number(getattr(self, name), f"PointMassBody.{name}"))
        self.position_m[2] = max(self.position_m[2], self.ground_z_m)
        self.velocity_m_s = np.zeros(3)
        self.yaw_rate_rad_s = 0.0
        self.target_position_m: np.ndarray | None = self.position_m.copy()
        self.target_velocity_m_s = np.zeros(3)
        self.target_acceleration_m_s2 = np.zeros(3)
        self.target_yaw_rad = float(self.yaw_rad)

    def state(self) -> VehicleKinematics:
        """The body's state (level attitude at its heading)."""
        return VehicleKinematics(self.position_m.copy(), self.velocity_m_s.copy(),
                                 quaternion_xyzw_from_yaw(self.yaw_rad),
                                 np.array([0.0, 0.0, self.yaw_rate_rad_s]))

    def set_target(self, position_m: np.ndarray | None, velocity_m_s: np.ndarray,
                   acceleration_m_s2: np.ndarray, yaw_rad: float | None) -> None:
        """Set the reference (see :class:`VehicleBody`)."""
        self.target_position_m = None if position_m is None else np.array(position_m, float)
        self.target_velocity_m_s = np.array(velocity_m_s, dtype=float)
        self.target_acceleration_m_s2 = np.array(acceleration_m_s2, dtype=float)
        if yaw_rad is not None:
            self.target_yaw_rad = float(yaw_rad)

    def hold(self) -> None:
        """Hold the current position and heading."""
        self.set_target(self.position_m, np.zeros(3), np.zeros(3), self.yaw_rad)

    def step(self, dt_s: float) -> None:
        """Advance by ``dt_s`` [s] (semi-implicit Euler)."""
        non_negative_number(dt_s, "dt_s")
        acceleration = (self.kd * (self.target_velocity_m_s - self.velocity_m_s)
                        + self.target_acceleration_m_s2)
        if self.target_position_m is not None:
            acceleration += self.kp * (self.target_position_m - self.position_m)
        norm = float(np.linalg.norm(acceleration))
        if norm > self.max_acceleration_m_s2:
            acceleration *= self.max_acceleration_m_s2 / norm
        self.velocity_m_s = self.velocity_m_s + acceleration * dt_s
        speed = float(np.linalg.norm(self.velocity_m_s))
        if speed > self.max_speed_m_s:
            self.velocity_m_s *= self.max_speed_m_s / speed
        self.position_m = self.position_m + self.velocity_m_s * dt_s
        if self.position_m[2] <= self.ground_z_m:
            self.position_m[2] = self.ground_z_m
            self.velocity_m_s[2] = max(self.velocity_m_s[2], 0.0)
        yaw_error = wrap_angle(self.target_yaw_rad - self.yaw_rad)
        max_turn = self.max_yaw_rate_rad_s * dt_s
        turn = min(max(yaw_error, -max_turn), max_turn)
        self.yaw_rate_rad_s = turn / dt_s if dt_s > 0.0 else 0.0
        self.yaw_rad = wrap_angle(self.yaw_rad + turn)


class HexacopterBody:
    """:class:`VehicleBody` of a :class:`sim.hexacopter.Hexacopter` (its position controller).

    Resting on the ground with its arm at ``(0, 0)`` the vehicle's base is about 0.525 m up
    (the arm hangs below it): use that as ``Px4EndpointSettings.ground_z_m``. Landing detects
    the touchdown by the vehicle no longer descending anyway.

    Parameters
    ----------
    hexacopter : sim.hexacopter.Hexacopter
        The simulated vehicle; the simulator keeps stepping it.
    """

    def __init__(self, hexacopter: Hexacopter) -> None:
        self.hexacopter = hexacopter

    def state(self) -> VehicleKinematics:
        """The vehicle's base-frame state, world frame (the stamp is not needed here)."""
        state = self.hexacopter.state(0.0)
        return VehicleKinematics(state.position_m, state.linear_velocity_mps,
                                 state.quaternion_xyzw, state.angular_velocity_radps)

    def set_target(self, position_m: np.ndarray | None, velocity_m_s: np.ndarray,
                   acceleration_m_s2: np.ndarray, yaw_rad: float | None) -> None:
        """Hand the reference to the cascaded position controller."""
        self.hexacopter.set_position_target(position_m, velocity_m_s, yaw_rad,
                                            acceleration_m_s2)

    def hold(self) -> None:
        """Hover where the vehicle is."""
        self.hexacopter.hold_position()
