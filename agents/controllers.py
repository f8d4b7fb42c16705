"""Trajectory following: the trajectory buffer and the controllers an agent runs at its rate.

- :class:`TrajectoryBuffer`: the newest plan from the planner, sampled at any time by linear
  interpolation.
- :class:`GroundPIController`: the thesis's PI controller for a differential-drive base
  (thesis 2.3.2), on a control point ahead of the axle so that a unicycle can follow a position
  reference exactly (input-output linearization).
- :class:`AerialSetpointController`: position, velocity and heading set-points for an aerial
  robot whose autopilot closes the position loop (PX4 offboard, or the simulator's cascaded
  controller).

All positions are in the world frame W (z up), SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from bus import schema
from bus.validation import non_negative_number, positive_number
from drivers.base import AerialSetpoint, GroundSetpoint

__all__ = [
    "DesiredState",
    "TrajectoryBuffer",
    "GroundPIGains",
    "GroundPIController",
    "AerialSetpointController",
]

@dataclass(frozen=True)
class DesiredState:
    """The reference at one instant.

    Attributes
    ----------
    time_s : float
        Simulation time [s].
    positions : ndarray, shape (n,)
        Reference of each trajectory variable.
    velocities : ndarray, shape (n,)
        Their rates.
    accelerations : ndarray, shape (n,)
        Rates of the velocities: ``(v_{k+1} - v_k) / dt`` of the segment holding ``time_s``.
    finished : bool
        ``time_s`` is past the last sample (positions are the last sample, velocities zero).
    """

    time_s: float
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    finished: bool


class TrajectoryBuffer:
    """The newest trajectory of one robot.

    A trajectory supersedes the held one when its ``(stamp, plan_id)`` is larger (so a
    restarted planner, whose plan counter starts again at 0, still wins by its later stamp).

    Parameters
    ----------
    robot_id : str
        Trajectories for other robots are refused.
    """

    def __init__(self, robot_id: str) -> None:
        self.robot_id = robot_id
        self.trajectory: schema.Trajectory | None = None
        # the held trajectory's positions and velocities (as lists of floats up to
        # _LIST_ROWS_MAX_VALUES, else its arrays): the control cycle reads a plan of usual size
        # without a numpy call (each costs microseconds on a cycle whose caches went cold while
        # it waited for the next state)
        self._rows: tuple[Any, Any] | None = None

    def offer(self, trajectory: schema.Trajectory) -> bool:
        """Keep ``trajectory`` if it is for this robot and newer; returns whether it was kept.

        Raises
        ------
        ValueError
            If it is for another robot.
        """
        if trajectory.robot_id != self.robot_id:
            raise ValueError(
                f"trajectory for robot {trajectory.robot_id!r} sent to {self.robot_id!r}"
            )
        held = self.trajectory
        if held is not None and (trajectory.stamp, trajectory.plan_id) <= (held.stamp,
                                                                          held.plan_id):
            return False
        self.trajectory = trajectory
        positions, velocities = trajectory.positions, trajectory.velocities
        if positions.size <= _LIST_ROWS_MAX_VALUES:
            positions, velocities = positions.tolist(), velocities.tolist()
        self._rows = (positions, velocities)
        return True

    @property
    def end_time_s(self) -> float:
        """Time of the last sample [s] (``-inf`` without a trajectory)."""
        if self.trajectory is None:
            return -math.inf
        return self.trajectory.t0_s + self.trajectory.dt_s * (self.trajectory.positions.shape[0]
                                                              - 1)

    def _bracket(self, time_s: float) -> tuple[schema.Trajectory, int, float] | None:
        """The trajectory, the sample before ``time_s`` and the weight of the one after; None
        past the end, or for a plan of one sample (a point).

        Raises
        ------
        ValueError
            Without a trajectory.
        """
        trajectory = self.trajectory
        if trajectory is None:
            raise ValueError(f"robot {self.robot_id!r} has no trajectory yet")
        last = trajectory.positions.shape[0] - 1
        offset = (time_s - trajectory.t0_s) / trajectory.dt_s
        if offset >= last or last == 0:
            return None
        index = 0 if offset <= 0.0 else int(math.floor(offset))
        return trajectory, index, 0.0 if offset <= 0.0 else offset - index

    def sample(self, time_s: float) -> DesiredState:
        """The reference at ``time_s``, linearly interpolated between samples.

        Before the first sample the first one is returned; after the last one, the last position
        with zero velocity and ``finished=True``.

        Raises
        ------
        ValueError
            Without a trajectory.
        """
        bracket = self._bracket(time_s)
        if bracket is None:
            positions = self.trajectory.positions
            zeros = np.zeros(positions.shape[1])
            return DesiredState(time_s, positions[-1].copy(), zeros, zeros.copy(),
                                time_s > self.end_time_s + 1e-9)
        trajectory, index, weight = bracket
        positions, velocities = _mix(trajectory, index, weight)
        dt_s = trajectory.dt_s
        v0, v1 = trajectory.velocities[index].tolist(), trajectory.velocities[index + 1].tolist()
        return DesiredState(time_s, np.array(positions), np.array(velocities),
                            np.array([(b - a) / dt_s for a, b in zip(v0, v1, strict=True)]),
                            False)

    def rows(self, time_s: float) -> tuple[list[float], list[float]]:
        """Positions and velocities at ``time_s`` as plain floats: those of :meth:`sample`, bit
        for bit, without its arrays (the agent's control cycle needs no more); raises as it
        does."""
        bracket = self._bracket(time_s)
        positions, velocities = self._rows
        if bracket is None:  # past the end: the last position, at rest
            final = list(_row(positions[-1]))  # a copy: the caller may change it
            return final, [0.0] * len(final)
        _, index, weight = bracket
        return _mix_rows(_row(positions[index]), _row(positions[index + 1]),
                         _row(velocities[index]), _row(velocities[index + 1]), weight)


_LIST_ROWS_MAX_VALUES: Final = 100_000
"""A plan's positions are kept as lists of floats up to this many values (about 3 MB with its
velocities; a Python float takes four times an array's 8 bytes); larger ones are read from
their arrays."""


def _row(row: list[float] | np.ndarray) -> list[float]:
    """One sample as a list of floats (the cached list itself: read it, never change it)."""
    return row if row.__class__ is list else row.tolist()


def _mix(trajectory: schema.Trajectory, index: int, weight: float
         ) -> tuple[list[float], list[float]]:
    """Positions and velocities between samples ``index`` and ``index + 1`` (``weight`` of the
    second), in scalar arithmetic: the same IEEE operations, in the same order, as the row
    arithmetic of numpy, at a fraction of its call overhead."""
    positions, velocities = trajectory.positions, trajectory.velocities
    return _mix_rows(positions[index].tolist(), positions[index + 1].tolist(),
                     velocities[index].tolist(), velocities[index + 1].tolist(), weight)


def _mix_rows(p0: list[float], p1: list[float], v0: list[float], v1: list[float],
              weight: float) -> tuple[list[float], list[float]]:
    """:func:`_mix` on rows given as lists."""
    rest = 1.0 - weight
    return ([rest * a + weight * b for a, b in zip(p0, p1, strict=True)],
            [rest * a + weight * b for a, b in zip(v0, v1, strict=True)])


@dataclass(frozen=True)
class GroundPIGains:
    """Gains and limits of :class:`GroundPIController`.

    Attributes
    ----------
    kp_1_s : float
        Proportional gain on the control-point position error [1/s].
    ki_1_s2 : float
        Integral gain [1/s^2].
    integral_limit_m_s : float
        Bound of each component of the error integral [m s] (anti wind-up).
    lookahead_m : float
        Distance of the control point ahead of the axle midpoint [m], > 0.
    max_linear_m_s : float
        Forward speed limit [m/s].
    max_angular_rad_s : float
        Turn rate limit [rad/s].
    """

    kp_1_s: float = 2.0
    ki_1_s2: float = 0.5
    integral_limit_m_s: float = 0.2
    lookahead_m: float = 0.2
    max_linear_m_s: float = 1.2
    max_angular_rad_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("kp_1_s", "ki_1_s2", "integral_limit_m_s"):
            non_negative_number(getattr(self, name), f"GroundPIGains.{name}")
        for name in ("lookahead_m", "max_linear_m_s", "max_angular_rad_s"):
            positive_number(getattr(self, name), f"GroundPIGains.{name}")


class GroundPIController:
    """PI control of a differential-drive base on a point ahead of its axle.

    With the base at ``p`` heading ``theta`` and lookahead ``d``, the control point is
    ``c = p + d [cos theta, sin theta]`` and obeys ``c_dot = J(theta) [v, omega]`` with
    ``J = [[cos theta, -d sin theta], [sin theta, d cos theta]]`` (invertible for ``d > 0``).
    The reference point ``c_r`` is built the same way from the reference pose, and

    .. math::

        u = \\dot c_r + k_p e + k_i \\int e\\, dt, \\quad e = c_r - c, \\qquad
        [v, \\omega]^T = J(\\theta)^{-1} u,

    clipped to the speed limits (the integral is frozen while clipping, against wind-up).

    Parameters
    ----------
    gains : GroundPIGains
    """

    def __init__(self, gains: GroundPIGains | None = None) -> None:
        self.gains = gains if gains is not None else GroundPIGains()
        self._integral_xy = (0.0, 0.0)

    @property
    def _integral(self) -> np.ndarray:
        """The error integral [m s], as a 2-vector."""
        return np.array(self._integral_xy)

    def reset(self) -> None:
        """Forget the integral (on a new start after holding)."""
        self._integral_xy = (0.0, 0.0)

    def update(
        self,
        desired: DesiredState,
        position_m: np.ndarray,
        heading_rad: float,
        dt_s: float,
    ) -> GroundSetpoint:
        """One control step.

        Parameters
        ----------
        desired : DesiredState
            Reference ``[x, y, heading]`` and its rates.
        position_m : ndarray, shape (2,) or (3,)
            Measured base position in W (only x, y are used) [m].
        heading_rad : float
            Measured heading [rad].
        dt_s : float
            Time since the previous update [s], >= 0.

        Returns
        -------
        GroundSetpoint
        """
        x, y = (position_m[:2].tolist() if isinstance(position_m, np.ndarray)
                else [float(value) for value in position_m[:2]])
        return self.update_values(desired.positions[:3].tolist(),
                                  desired.velocities[:3].tolist(), x, y, heading_rad, dt_s)

    def update_values(self, reference: list[float], rates: list[float], x: float, y: float,
                      heading_rad: float, dt_s: float) -> GroundSetpoint:
        """:meth:`update` on plain floats: ``reference`` ``[x, y, heading]`` and ``rates``
        (their rates, as :meth:`TrajectoryBuffer.rows` gives them), the measured ``x``,
        ``y`` [m] and heading."""
        gains = self.gains
        d = gains.lookahead_m
        limit = gains.integral_limit_m_s
        # scalar arithmetic, operation for operation what the 2-vector form in the class
        # docstring computes (np.clip(x, lo, hi) is min(max(x, lo), hi) for finite x)
        x_r, y_r, heading_r = reference[:3]
        vx_r, vy_r, rate_r = rates[:3]
        cos_r, sin_r = math.cos(heading_r), math.sin(heading_r)
        point_r_x, point_r_y = x_r + d * cos_r, y_r + d * sin_r
        rate_r_x, rate_r_y = vx_r - d * rate_r * sin_r, vy_r + d * rate_r * cos_r
        cos_h, sin_h = math.cos(heading_rad), math.sin(heading_rad)
        error_x = point_r_x - (x + d * cos_h)
        error_y = point_r_y - (y + d * sin_h)
        step = max(dt_s, 0.0)
        integral_x, integral_y = self._integral_xy
        candidate_x = min(max(integral_x + error_x * step, -limit), limit)
        candidate_y = min(max(integral_y + error_y * step, -limit), limit)
        u_x = rate_r_x + gains.kp_1_s * error_x + gains.ki_1_s2 * candidate_x
        u_y = rate_r_y + gains.kp_1_s * error_y + gains.ki_1_s2 * candidate_y
        linear = cos_h * u_x + sin_h * u_y
        angular = (-sin_h * u_x + cos_h * u_y) / d
        saturated = abs(linear) > gains.max_linear_m_s or abs(angular) > gains.max_angular_rad_s
        if not saturated:
            self._integral_xy = (candidate_x, candidate_y)
        return GroundSetpoint(
            min(max(linear, -gains.max_linear_m_s), gains.max_linear_m_s),
            min(max(angular, -gains.max_angular_rad_s), gains.max_angular_rad_s),
        )


class AerialSetpointController:
    """Set-points for an aerial robot from its reference, sampled slightly ahead.

    The autopilot (PX4 offboard, or the simulator's cascaded controller) closes the position
    loop; the agent feeds it the reference position, heading, velocity and acceleration (both
    feed-forward) at ``t + lookahead_s`` and the arm joint targets. Without the acceleration
    feed-forward a position loop lags every acceleration of the reference.

    Parameters
    ----------
    lookahead_s : float
        How far ahead the reference is sampled [s], >= 0.
    """

    def __init__(self, lookahead_s: float = 0.0) -> None:
        self.lookahead_s = non_negative_number(lookahead_s, "lookahead_s")

    def update(self, buffer: TrajectoryBuffer, time_s: float) -> AerialSetpoint:
        """The set-point at ``time_s`` from the buffer's trajectory (variables
        :data:`AERIAL_STATE_NAMES`)."""
        desired = buffer.sample(time_s + self.lookahead_s)
        return AerialSetpoint(desired.positions[:3], desired.positions[3],
                              desired.velocities[:3], desired.accelerations[:3],
                              desired.positions[4:6])

    def update_values(self, buffer: TrajectoryBuffer, time_s: float) -> list[float]:
        """:meth:`update`'s set-point as the 12 values of an aerial ``"position"`` command
        (``[x, y, z, yaw, vx, vy, vz, ax, ay, az, eta1, eta2]``, bus.commands), bit for bit, in
        scalar arithmetic: the agent's control cycle without four array validations (the
        command's own validation still refuses a value that is not finite)."""
        sample_s = time_s + self.lookahead_s
        bracket = buffer._bracket(sample_s)
        if bracket is None:  # past the end (or a point): the last sample, at rest
            positions = buffer.trajectory.positions[-1].tolist()
            velocities = [0.0] * len(positions)
            accelerations = velocities
        else:
            trajectory, index, _ = bracket
            positions, velocities = _mix(*bracket)
            dt_s = trajectory.dt_s
            v0 = trajectory.velocities[index].tolist()
            v1 = trajectory.velocities[index + 1].tolist()
            accelerations = [(b - a) / dt_s for a, b in zip(v0[:3], v1[:3], strict=True)]
        return [*positions[:4], *velocities[:3], *accelerations[:3], *positions[4:6]]
