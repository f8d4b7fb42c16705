"""A MobileSim-like robot endpoint: one simulated Pioneer speaking ARIA/P2OS over TCP.

The endpoint plays the robot's firmware for a host (ARIA, p2os, :mod:`drivers.pioneer`): a TCP
server on ``host:port`` (MobileSim's convention is 8101 for the first robot; give each robot
its own port) that accepts one client at a time. It is driven by the simulation loop: call
:meth:`PioneerEndpoint.step` with the sim time once per control step, before the physics. It
never blocks: it accepts a pending client, reads what has arrived, answers, and moves the
body.

Protocol (the frames and SIP layout are those of :mod:`bus.aria`)
-----------------------------------------------------------------
- Handshake: SYNC0, SYNC1, SYNC2 are echoed in order (the SYNC2 echo carries
  ``name\\0Pioneer\\0p3dx\\0``); out of order, the sequence starts again. Then ``OPEN`` opens the
  connection: SIPs every ``sip_period_s`` (100 ms) of sim time, motors off until ``ENABLE 1``.
- Commands when open: ``PULSE``, ``CLOSE`` (back to the handshake), ``ENABLE`` 0/1, ``VEL``
  [mm/s], ``RVEL`` [deg/s], ``VEL2`` (right wheel in the low byte, left in the high byte, units
  of Vel2Divisor), ``STOP`` (decelerate to rest), ``ESTOP`` (stop at once), ``SETA``/``SETRA``
  (acceleration [mm/s^2] / [deg/s^2]; negative sets the deceleration), ``SETV``/``SETRV``
  (speed caps, at most MaxVelocity/MaxRVelocity), ``SETO`` (odometry reset to zero here).
- The commanded speeds are ramped to their targets under the acceleration limits and capped
  by the speed caps; each step the ramped twist goes to the body (:meth:`GroundBody.set_velocity`).
- Watchdog: when the host has sent nothing for ``watchdog_s`` of sim time the targets are set
  to zero (the robot decelerates to rest); the next motion command moves it again. A client
  that closes the connection also stops the robot.
- SIPs carry the body's pose in the odometry frame O (the body's pose at construction, or
  ``odometry_origin``; reset by ``SETO``) with the 15-bit x/y wrap, the wheel speeds of the
  body's measured twist, the motors flag and the stall flags the body reports.

Malformed input (garbage, bad checksums, truncated frames, oversized counts, commands without
their argument, unknown commands) never raises; it is counted in :attr:`PioneerEndpoint.stats`.

This module imports nothing from ``drivers``, ``agents`` or ``planner``: the shared wire contract
is :mod:`bus.aria`.
"""

from __future__ import annotations

import collections
import errno
import logging
import math
import socket
import threading
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

from bus import aria
from bus.frames import wrap_angle, yaw_from_quaternion_xyzw
from bus.validation import finite_number, finite_vector, non_negative_number, positive_number
from sim.bodies import base_frame_state
from sim.pioneer import PioneerArm, wheel_speeds_from_twist

__all__ = [
    "MOBILESIM_PORT",
    "GroundBody",
    "UnicycleBody",
    "PioneerBody",
    "MotionLimits",
    "PioneerEndpoint",
]

MOBILESIM_PORT = 8101
"""MobileSim's robot port (ARIA ``ArRobotConnector``); the default of :class:`PioneerEndpoint`."""

logger = logging.getLogger(__name__)

_RECV_CHUNK = 4096
_TX_BUFFER_LIMIT = 8192  # bytes queued for a slow client before SIPs are dropped


class GroundBody(Protocol):
    """What the endpoint needs from a differential-drive body (world frame W, SI units)."""

    def pose(self) -> tuple[float, float, float]:
        """``(x [m], y [m], yaw [rad])`` of the base frame in W."""
        ...

    def velocities(self) -> tuple[float, float]:
        """Measured ``(v [m/s], omega [rad/s])``: forward speed and turn rate about z."""
        ...

    def set_velocity(self, v_m_s: float, omega_rad_s: float) -> None:
        """Command a body twist (held until the next call)."""
        ...

    def stalled(self) -> tuple[bool, bool]:
        """``(left, right)``: whether each wheel is stalled (driven but blocked)."""
        ...


class UnicycleBody:
    """A pure-Python kinematic unicycle (no physics), for tests.

    It moves exactly at the commanded twist when :meth:`advance` is called, except while
    :meth:`set_stalled` blocks a wheel: then it stands still and reports the stall. Thread-safe.

    Parameters
    ----------
    x_m, y_m, yaw_rad : float
        Initial pose in W [m, m, rad].
    """

    def __init__(self, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0) -> None:
        self._lock = threading.Lock()
        self._pose = (finite_number(x_m, "x_m"), finite_number(y_m, "y_m"),
                      finite_number(yaw_rad, "yaw_rad"))
        self._command = (0.0, 0.0)
        self._stall = (False, False)

    def pose(self) -> tuple[float, float, float]:
        """``(x, y, yaw)`` in W [m, m, rad]."""
        with self._lock:
            return self._pose

    def velocities(self) -> tuple[float, float]:
        """``(v, omega)`` [m/s, rad/s]: the command, or zero while a wheel is stalled."""
        with self._lock:
            return (0.0, 0.0) if any(self._stall) else self._command

    @property
    def command(self) -> tuple[float, float]:
        """The last commanded ``(v, omega)`` [m/s, rad/s]."""
        with self._lock:
            return self._command

    def set_velocity(self, v_m_s: float, omega_rad_s: float) -> None:
        """Command ``(v [m/s], omega [rad/s])``."""
        v = finite_number(v_m_s, "UnicycleBody.set_velocity v_m_s")
        omega = finite_number(omega_rad_s, "UnicycleBody.set_velocity omega_rad_s")
        with self._lock:
            self._command = (v, omega)

    def stalled(self) -> tuple[bool, bool]:
        """``(left, right)`` stall flags set by :meth:`set_stalled`."""
        with self._lock:
            return self._stall

    def set_stalled(self, left: bool, right: bool) -> None:
        """Block (or free) the wheels, as an obstacle pushing back would."""
        with self._lock:
            self._stall = (bool(left), bool(right))

    def advance(self, dt_s: float) -> None:
        """Integrate the twist over ``dt_s`` [s] exactly (an arc of constant curvature)."""
        dt_s = non_negative_number(dt_s, "UnicycleBody.advance dt_s")
        with self._lock:
            if any(self._stall):
                return
            v, omega = self._command
            x, y, yaw = self._pose
            turn = omega * dt_s
            if abs(turn) < 1e-9:
                x += v * dt_s * math.cos(yaw + 0.5 * turn)
                y += v * dt_s * math.sin(yaw + 0.5 * turn)
            else:
                radius = v / omega
                x += radius * (math.sin(yaw + turn) - math.sin(yaw))
                y -= radius * (math.cos(yaw + turn) - math.cos(yaw))
            self._pose = (x, y, wrap_angle(yaw + turn))


class PioneerBody:
    """:class:`GroundBody` adapter of a PyBullet :class:`sim.pioneer.PioneerArm`.

    A wheel counts as stalled when its target speed has been at least ``min_target_radps`` for
    the last ``stall_queries`` calls of :meth:`stalled` (the endpoint asks once per SIP, so 5
    is 0.5 s) and the ground speed at that wheel in the driven direction (from the base's
    measured twist, a reading against that direction counted as zero), averaged over those
    calls, is below ``stall_ratio`` of the average target surface speed. A real robot's
    firmware sees the motor current; in simulation a blocked wheel may just as well spin in
    place.

    Why a reading against the driven direction counts as zero, and why 0.5 s: after a hard stop
    (the tracks plan ends at 1 m/s; :data:`sim.endpoints.SIMULATED_PIONEER_LIMITS` decelerate
    at 20 m/s^2) the chassis pitches forward by up to 25 degrees and falls back about 0.6 s
    later, the base's twist swinging by up to 0.5 m/s either way, while the host often commands
    a small correction (17 to 100 mm/s). A signed average over 0.3 s let one such reading
    outweigh the rest and reported a stall of a wheel turning freely.

    Parameters
    ----------
    robot : sim.pioneer.PioneerArm
        The simulated robot (its base only; the arm is commanded elsewhere).
    stall_ratio : float
        Fraction of the target surface speed below which a wheel is blocked.
    min_target_radps : float
        Smallest target wheel speed that can stall [rad/s].
    stall_queries : int
        Readings (SIPs) the average is taken over; the wheel must have been driven for all.
    """

    def __init__(self, robot: PioneerArm, stall_ratio: float = 0.25,
                 min_target_radps: float = 0.5, stall_queries: int = 5) -> None:
        if not 0.0 < stall_ratio < 1.0:
            raise ValueError(f"stall_ratio: must be in (0, 1), got {stall_ratio}")
        if not min_target_radps > 0.0:
            raise ValueError(f"min_target_radps: must be > 0, got {min_target_radps}")
        if stall_queries < 1:
            raise ValueError(f"stall_queries: must be >= 1, got {stall_queries}")
        self.robot = robot
        self.stall_ratio = float(stall_ratio)
        self.min_target_radps = float(min_target_radps)
        self.stall_queries = int(stall_queries)
        self._history = (collections.deque(maxlen=self.stall_queries),
                         collections.deque(maxlen=self.stall_queries))
        self._max_wheel_radps = min(joint.velocity_limit_radps
                                    for joint in robot.properties.wheel_joints)

    def _base(self) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        position, quaternion, velocity, angular = base_frame_state(self.robot.client_id,
                                                                   self.robot.body_id)
        return position, yaw_from_quaternion_xyzw(quaternion), velocity, angular

    def pose(self) -> tuple[float, float, float]:
        """Base-frame ``(x, y, yaw)`` in W [m, m, rad]."""
        position, yaw, _, _ = self._base()
        return float(position[0]), float(position[1]), yaw

    def velocities(self) -> tuple[float, float]:
        """Measured ``(v, omega)``: base velocity along the heading, turn rate about z."""
        _, yaw, velocity, angular = self._base()
        forward = float(velocity[0] * math.cos(yaw) + velocity[1] * math.sin(yaw))
        return forward, float(angular[2])

    def set_velocity(self, v_m_s: float, omega_rad_s: float) -> None:
        """Hand the twist to the robot's base controller (clipped to its URDF limits there)."""
        self.robot.set_velocity_command(v_m_s, omega_rad_s)

    def stall_history(self, wheel: int) -> list[tuple[float, float]]:
        """The readings behind wheel ``wheel``'s (0 left, 1 right) stall flag, oldest first:
        ``(ground speed in the driven direction [m/s], signed; target surface speed [m/s])``."""
        return list(self._history[wheel])

    def stalled(self) -> tuple[bool, bool]:
        """``(left, right)`` stall flags: wheels driven but their ground points not moving."""
        properties = self.robot.properties
        targets = wheel_speeds_from_twist(*self.robot.velocity_command,
                                          properties.wheel_radius_m, properties.axle_length_m,
                                          self._max_wheel_radps)
        v, omega = self.velocities()
        half_track = 0.5 * properties.axle_length_m
        ground_speeds = (v - omega * half_track, v + omega * half_track)
        flags = []
        for wheel in range(2):
            target = float(targets[wheel])
            history = self._history[wheel]
            if abs(target) < self.min_target_radps:
                history.clear()
                flags.append(False)
                continue
            # Ground speed in the direction the wheel is driven, against the surface speed it
            # is driven at. Averaged: a robot pushing a wall rocks back and forth. A reading
            # against the driven direction counts as standing still (see the class docstring).
            history.append((math.copysign(1.0, target) * ground_speeds[wheel],
                            abs(target) * properties.wheel_radius_m))
            moved = sum(max(0.0, ground) for ground, _ in history)
            driven = sum(surface for _, surface in history)
            flags.append(len(history) == self.stall_queries and moved < self.stall_ratio * driven)
        return flags[0], flags[1]


@dataclass(frozen=True)
class MotionLimits:
    """The firmware's motion parameters at power-on (changed by SETA/SETRA/SETV/SETRV).

    Typical P3-DX firmware values; a ``.p`` file's zeros mean "use the robot's flash".

    Attributes
    ----------
    trans_accel_mm_s2, trans_decel_mm_s2 : float
        Forward acceleration and deceleration [mm/s^2].
    rot_accel_deg_s2, rot_decel_deg_s2 : float
        Turn acceleration and deceleration [deg/s^2].
    trans_vel_max_mm_s : float
        Forward speed cap [mm/s] (at most the robot's MaxVelocity).
    rot_vel_max_deg_s : float
        Turn rate cap [deg/s] (at most MaxRVelocity).
    """

    trans_accel_mm_s2: float = 300.0
    trans_decel_mm_s2: float = 300.0
    rot_accel_deg_s2: float = 100.0
    rot_decel_deg_s2: float = 100.0
    trans_vel_max_mm_s: float = 2200.0
    rot_vel_max_deg_s: float = 500.0

    def __post_init__(self) -> None:
        for item in fields(self):
            object.__setattr__(self, item.name, positive_number(getattr(self, item.name),
                                                                f"MotionLimits.{item.name}"))


def _approach(current: float, target: float, accel: float, decel: float, dt_s: float) -> float:
    """One ramp step from ``current`` towards ``target``: ``accel`` while speeding up in the
    same direction, ``decel`` otherwise (slowing down, or heading back through zero)."""
    speeding_up = abs(target) > abs(current) and current * target >= 0.0
    step = (accel if speeding_up else decel) * dt_s
    if target > current:
        return min(target, current + step)
    return max(target, current - step)


def _int8(byte: int) -> int:
    return byte - 0x100 if byte >= 0x80 else byte


class PioneerEndpoint:
    """One simulated Pioneer behind a TCP port, speaking the robot side of ARIA.

    Parameters
    ----------
    body : GroundBody
        The body it moves and reports (:class:`PioneerBody`, :class:`UnicycleBody`).
    port : int
        TCP port; 0 picks a free one (read it back from :attr:`port`).
    host : str
        Interface to listen on (loopback by default).
    name, robot_class, subclass : str
        Strings of the SYNC2 echo.
    params : bus.aria.RobotParams
        Conversion factors and speed maxima.
    limits : MotionLimits
        Power-on acceleration limits and speed caps.
    watchdog_s : float
        Host silence after which the robot stops [s of sim time] (about 2 s on the firmware).
    sip_period_s : float
        SIP period [s of sim time] (100 ms on the firmware).
    odometry_origin : tuple of float, optional
        ``(x, y, yaw)`` of the odometry frame O in W; defaults to the body's pose now (like a
        robot powered on where it stands). A host places O in W with the same pose.
    battery_v : float
        Battery voltage reported [V].

    Attributes
    ----------
    stats : dict of str to int
        Counters: ``clients_accepted``, ``clients_refused``, ``clients_dropped``,
        ``rx_bytes``, ``tx_bytes``, ``packets``, ``bad_checksum``, ``bad_count``,
        ``garbage_bytes``, ``out_of_sequence``, ``ignored``, ``bad_args``,
        ``unknown_commands``, ``sips_sent``, ``sips_dropped``, ``watchdog_stops``, ``opens``,
        ``closes``.
    """

    def __init__(
        self,
        body: GroundBody,
        port: int = MOBILESIM_PORT,
        host: str = "127.0.0.1",
        *,
        name: str = "sim-pioneer",
        robot_class: str = "Pioneer",
        subclass: str = "p3dx",
        params: aria.RobotParams = aria.P3DX,
        limits: MotionLimits | None = None,
        watchdog_s: float = 2.0,
        sip_period_s: float = 0.1,
        odometry_origin: tuple[float, float, float] | None = None,
        battery_v: float = 12.5,
    ) -> None:
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port: must be an int in [0, 65535], got {port!r}")
        watchdog_s = positive_number(watchdog_s, "watchdog_s")
        sip_period_s = positive_number(sip_period_s, "sip_period_s")
        if not 0.0 <= finite_number(battery_v, "battery_v") <= 25.5:  # a uint8 of 0.1 V
            raise ValueError(f"battery_v: must be in [0, 25.5] V, got {battery_v!r}")
        self._sync2_reply = aria.encode_sync2_reply(name, robot_class, subclass)
        self.name = name
        self._stall_flags = (False, False)
        self.body = body
        self.params = params
        self.limits = limits if limits is not None else MotionLimits()
        self.watchdog_s = float(watchdog_s)
        self.sip_period_s = float(sip_period_s)
        self.battery_v = float(battery_v)
        origin = body.pose() if odometry_origin is None else odometry_origin
        self._origin = tuple(finite_vector(origin, 3, "odometry_origin (x, y, yaw)").tolist())
        self.stats = {key: 0 for key in (
            "clients_accepted", "clients_refused", "clients_dropped", "rx_bytes", "tx_bytes",
            "packets", "bad_checksum", "bad_count", "garbage_bytes", "out_of_sequence",
            "ignored", "bad_args", "unknown_commands", "sips_sent", "sips_dropped",
            "watchdog_stops", "opens", "closes")}
        self._lock = threading.RLock()
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._server.bind((host, port))
            self._server.listen(4)
            self._server.setblocking(False)
        except OSError:
            self._server.close()
            raise
        self.port: int = self._server.getsockname()[1]
        self.host = host
        self._client: socket.socket | None = None
        self._reader = aria.PacketReader()
        self._tx = bytearray()
        self._closed = False
        self._last_step_s: float | None = None
        self._reset_session()
        # Firmware settings that survive a reconnect (like the robot's RAM until power-off).
        self._accel = (self.limits.trans_accel_mm_s2, self.limits.trans_decel_mm_s2)
        self._rot_accel = (self.limits.rot_accel_deg_s2, self.limits.rot_decel_deg_s2)
        self._vel_max = min(self.limits.trans_vel_max_mm_s, float(params.max_velocity_mm_s))
        self._rot_vel_max = min(self.limits.rot_vel_max_deg_s,
                                float(params.max_rot_velocity_deg_s))

    # ------------------------------------------------------------------ read-outs
    @property
    def session(self) -> str:
        """Handshake state: ``"sync0"``, ``"sync1"``, ``"sync2"``, ``"ready"`` or ``"open"``."""
        return self._session

    @property
    def client_connected(self) -> bool:
        """Whether a host is connected."""
        return self._client is not None

    @property
    def motors_enabled(self) -> bool:
        """Motors on (ENABLE 1 and not switched off since)."""
        return self._motors

    @property
    def watchdog_tripped(self) -> bool:
        """Whether the host's silence has stopped the robot (until its next packet)."""
        return self._watchdog_tripped

    @property
    def targets(self) -> tuple[float, float]:
        """Target ``(v [m/s], omega [rad/s])`` from the host's commands."""
        return self._target_v / 1000.0, math.radians(self._target_w)

    @property
    def commanded(self) -> tuple[float, float]:
        """Ramped ``(v [m/s], omega [rad/s])`` last handed to the body."""
        return self._v / 1000.0, math.radians(self._w)

    def set_motors_enabled(self, enabled: bool) -> None:
        """The robot's motor button: switch the motors on or off from the robot side."""
        with self._lock:
            self._motors = bool(enabled)
            if not self._motors:
                self._stop(immediately=True)

    # ------------------------------------------------------------------ the sim loop
    def step(self, now_s: float) -> None:
        """Serve the host and move the body; call once per control step with the sim time.

        Parameters
        ----------
        now_s : float
            Simulation time [s], non-decreasing.
        """
        now_s = float(now_s)
        if not math.isfinite(now_s):
            raise ValueError(f"now_s: must be finite, got {now_s}")
        with self._lock:
            if self._closed:
                return
            dt = 0.0 if self._last_step_s is None else max(0.0, now_s - self._last_step_s)
            self._last_step_s = now_s
            # Read the current client first, so that one that just hung up is gone before a
            # new one asks to be accepted.
            if self._client is not None:
                self._receive(now_s)
            self._accept(now_s)
            self._check_watchdog(now_s)
            self._ramp(dt)
            self.body.set_velocity(self._v / 1000.0, math.radians(self._w))
            if self._session == "open" and now_s >= self._next_sip_s:
                self._queue(self._sip(now_s), sip=True)
                self._next_sip_s += self.sip_period_s
                if self._next_sip_s <= now_s:  # fell behind: no burst of stale SIPs
                    self._next_sip_s = now_s + self.sip_period_s
            self._flush()

    def close(self) -> None:
        """Stop the body and close the sockets (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._drop_client(count=False)
            self._server.close()
            self.body.set_velocity(0.0, 0.0)

    def __enter__(self) -> PioneerEndpoint:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ connection
    def _reset_session(self) -> None:
        self._session = "sync0"
        self._motors = False
        self._target_v = self._target_w = 0.0  # [mm/s], [deg/s]
        self._v = self._w = 0.0
        self._last_rx_s: float | None = None
        self._watchdog_tripped = False
        self._next_sip_s = 0.0

    def _client_dead(self, now_s: float) -> bool:
        return self._last_rx_s is None or now_s - self._last_rx_s > self.watchdog_s

    def _accept(self, now_s: float) -> None:
        while True:
            try:
                connection, _ = self._server.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self._client is not None and not self._client_dead(now_s):
                # One host at a time: a live session is not stolen.
                self.stats["clients_refused"] += 1
                connection.close()
                continue
            self._drop_client(count=self._client is not None)
            connection.setblocking(False)
            connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client = connection
            self._reader.reset()
            self._reset_session()
            self._last_rx_s = now_s
            self.stats["clients_accepted"] += 1

    def _drop_client(self, count: bool = True) -> None:
        if self._client is not None:
            try:
                self._client.close()
            except OSError:
                pass
            if count:
                self.stats["clients_dropped"] += 1
        self._client = None
        self._tx.clear()
        self._reset_session()

    def _receive(self, now_s: float) -> None:
        received = 0
        # Bounded per step so that a flood cannot stall the sim loop.
        while received < 16 * _RECV_CHUNK:
            try:
                data = self._client.recv(_RECV_CHUNK)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop_client()
                return
            if not data:
                self._drop_client()
                return
            received += len(data)
            self.stats["rx_bytes"] += len(data)
            self._last_rx_s = now_s
            self._watchdog_tripped = False
            packets = self._reader.feed(data)
            for key in ("packets", "bad_checksum", "bad_count", "garbage_bytes"):
                self.stats[key] = self._reader.stats[key]
            for packet in packets:
                self._handle(packet, now_s)
                if self._client is None:
                    return

    def _queue(self, frame: bytes, sip: bool = False) -> None:
        if self._client is None:
            return
        if len(self._tx) + len(frame) > _TX_BUFFER_LIMIT:
            if sip:
                self.stats["sips_dropped"] += 1
            return
        self._tx += frame
        if sip:
            self.stats["sips_sent"] += 1

    def _flush(self) -> None:
        while self._client is not None and self._tx:
            try:
                sent = self._client.send(self._tx)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as error:
                if error.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                    return
                self._drop_client()
                return
            self.stats["tx_bytes"] += sent
            del self._tx[:sent]

    # ------------------------------------------------------------------ protocol
    def _handle(self, packet: aria.Packet, now_s: float) -> None:
        if self._session != "open":
            self._handshake(packet.command_id, now_s)
            return
        handler = _COMMANDS.get(packet.command_id)
        if handler is None:
            self.stats["unknown_commands"] += 1
            return
        handler(self, packet)

    def _handshake(self, command_id: int, now_s: float) -> None:
        session = self._session
        if command_id == aria.SYNC0:  # in any state: a (re)start of the sequence
            self._queue(aria.encode_packet(aria.SYNC0))
            self._session = "sync1"
        elif command_id == aria.SYNC1 and session == "sync1":
            self._queue(aria.encode_packet(aria.SYNC1))
            self._session = "sync2"
        elif command_id == aria.SYNC2 and session == "sync2":
            self._queue(self._sync2_reply)
            self._session = "ready"
        elif command_id == aria.OPEN and session == "ready":
            self._session = "open"
            self._motors = False
            self._next_sip_s = now_s
            self.stats["opens"] += 1
        elif command_id == aria.CLOSE:
            self._session = "sync0"
        elif session == "ready":
            self.stats["ignored"] += 1
        else:
            self.stats["out_of_sequence"] += 1
            self._session = "sync0"

    def _int_arg(self, packet: aria.Packet) -> int | None:
        value = packet.int_arg()
        if value is None:
            self.stats["bad_args"] += 1
        return value

    def _acceleration_arg(self, packet: aria.Packet,
                          current: tuple[float, float]) -> tuple[float, float]:
        """``(accel, decel)`` after a SETA/SETRA: a positive value sets the acceleration, a
        negative one the deceleration; zero would stall the ramp and is refused."""
        value = self._int_arg(packet)
        if value is None:
            return current
        if value == 0:
            self.stats["bad_args"] += 1
            return current
        return (float(value), current[1]) if value > 0 else (current[0], float(-value))

    def _cmd_pulse(self, packet: aria.Packet) -> None:
        del packet  # any packet feeds the watchdog; nothing else to do

    def _cmd_close(self, packet: aria.Packet) -> None:
        del packet
        self.stats["closes"] += 1
        self._reset_session()

    def _cmd_enable(self, packet: aria.Packet) -> None:
        value = self._int_arg(packet)
        if value is not None:
            self.set_motors_enabled(value != 0)

    def _cmd_seta(self, packet: aria.Packet) -> None:
        self._accel = self._acceleration_arg(packet, self._accel)

    def _cmd_setra(self, packet: aria.Packet) -> None:
        self._rot_accel = self._acceleration_arg(packet, self._rot_accel)

    def _cmd_setv(self, packet: aria.Packet) -> None:
        value = self._int_arg(packet)
        if value is not None:
            self._vel_max = min(float(abs(value)), float(self.params.max_velocity_mm_s))

    def _cmd_setrv(self, packet: aria.Packet) -> None:
        value = self._int_arg(packet)
        if value is not None:
            self._rot_vel_max = min(float(abs(value)), float(self.params.max_rot_velocity_deg_s))

    def _cmd_seto(self, packet: aria.Packet) -> None:
        del packet
        self._origin = tuple(float(v) for v in self.body.pose())

    def _cmd_vel(self, packet: aria.Packet) -> None:
        value = self._int_arg(packet)
        if value is not None:
            self._target_v = float(value)

    def _cmd_rvel(self, packet: aria.Packet) -> None:
        value = self._int_arg(packet)
        if value is not None:
            self._target_w = float(value)

    def _cmd_vel2(self, packet: aria.Packet) -> None:
        value = self._int_arg(packet)
        if value is None:
            return
        raw = value & 0xFFFF  # the host packs (left << 8) + right into one signed int
        right = _int8(raw & 0xFF) * self.params.vel2_divisor_mm_s
        left = _int8(raw >> 8) * self.params.vel2_divisor_mm_s
        self._target_v = 0.5 * (left + right)
        self._target_w = math.degrees(0.5 * (right - left) * self.params.diff_conv_per_mm)

    def _cmd_stop(self, packet: aria.Packet) -> None:
        del packet
        self._stop(immediately=False)

    def _cmd_estop(self, packet: aria.Packet) -> None:
        del packet
        self._stop(immediately=True)

    def _stop(self, immediately: bool) -> None:
        self._target_v = self._target_w = 0.0
        if immediately:
            self._v = self._w = 0.0

    # ------------------------------------------------------------------ motion and SIPs
    def _check_watchdog(self, now_s: float) -> None:
        if self._session != "open" or self._watchdog_tripped or self._last_rx_s is None:
            return
        if now_s - self._last_rx_s > self.watchdog_s:
            self._watchdog_tripped = True
            self.stats["watchdog_stops"] += 1
            self._stop(immediately=False)

    def _ramp(self, dt_s: float) -> None:
        if self._session != "open" or not self._motors:
            self._target_v = self._target_w = 0.0
            self._v = self._w = 0.0
            return
        target_v = max(-self._vel_max, min(self._vel_max, self._target_v))
        target_w = max(-self._rot_vel_max, min(self._rot_vel_max, self._target_w))
        self._v = _approach(self._v, target_v, *self._accel, dt_s)
        self._w = _approach(self._w, target_w, *self._rot_accel, dt_s)

    def _log_stall_onset(self, now_s: float, flags: tuple[bool, bool]) -> None:
        """Log a wheel whose stall flag has just become true, with the readings behind it."""
        history = getattr(self.body, "stall_history", None)
        for wheel, (flag, was) in enumerate(zip(flags, self._stall_flags, strict=True)):
            if flag and not was:
                readings = history(wheel) if history is not None else []
                v, omega = self.commanded
                logger.warning(
                    "%s: %s wheel stalled at %.3f s (endpoint time); readings (ground, target "
                    "surface speed) %s m/s; ramped command v %.3f m/s, omega %.3f rad/s; host "
                    "targets v %.3f m/s, omega %.3f rad/s",
                    self.name, ("left", "right")[wheel], now_s,
                    [(round(ground, 3), round(surface, 3)) for ground, surface in readings],
                    v, omega, *self.targets)
        self._stall_flags = flags

    def _sip(self, now_s: float) -> bytes:
        x, y, yaw = self.body.pose()
        origin_x, origin_y, origin_yaw = self._origin
        cos_o, sin_o = math.cos(origin_yaw), math.sin(origin_yaw)
        dx, dy = x - origin_x, y - origin_y
        x_o, y_o = cos_o * dx + sin_o * dy, -sin_o * dx + cos_o * dy
        v, omega = self.body.velocities()
        left, right = self.params.wheel_speeds_raw(v, omega)
        left_stall, right_stall = self.body.stalled()
        self._log_stall_onset(now_s, (left_stall, right_stall))
        theta = self.params.heading_raw(yaw - origin_yaw)
        battery = round(self.battery_v * 10.0)
        rot_vel = max(-0x8000, min(0x7FFF, round(math.degrees(omega) * 10.0)))
        sip = aria.Sip(
            moving=left != 0 or right != 0,
            x_raw=self.params.position_raw(x_o),
            y_raw=self.params.position_raw(y_o),
            theta_raw=theta,
            left_vel_raw=left,
            right_vel_raw=right,
            battery_dv=min(battery, 0xFF),
            stall_bumpers=(0x0001 if left_stall else 0) | (0x0100 if right_stall else 0),
            control_raw=theta,
            flags=aria.FLAG_MOTORS_ON if self._motors else 0,
            analog_port=0, analog=0, digital_in=0, digital_out=0,
            battery_dv16=battery,
            charge_state=0,
            rot_vel_raw=rot_vel,
            fault_flags=0,
        )
        return aria.encode_sip(sip)


_COMMANDS = {
    aria.PULSE: PioneerEndpoint._cmd_pulse,
    aria.OPEN: PioneerEndpoint._cmd_pulse,  # already open: nothing to do
    aria.CLOSE: PioneerEndpoint._cmd_close,
    aria.ENABLE: PioneerEndpoint._cmd_enable,
    aria.SETA: PioneerEndpoint._cmd_seta,
    aria.SETV: PioneerEndpoint._cmd_setv,
    aria.SETO: PioneerEndpoint._cmd_seto,
    aria.SETRV: PioneerEndpoint._cmd_setrv,
    aria.VEL: PioneerEndpoint._cmd_vel,
    aria.RVEL: PioneerEndpoint._cmd_rvel,
    aria.SETRA: PioneerEndpoint._cmd_setra,
    aria.STOP: PioneerEndpoint._cmd_stop,
    aria.VEL2: PioneerEndpoint._cmd_vel2,
    aria.ESTOP: PioneerEndpoint._cmd_estop,
}
"""Command handlers of an open connection; other ids are counted as unknown."""
