"""A PX4-like MAVLink vehicle on one UDP socket, backed by a simulated body.

The endpoint speaks the part of PX4's MAVLink interface that a MAVSDK offboard client uses
(:mod:`drivers.px4`), so the same driver flies this emulator, PX4 SITL and a real vehicle. It
owns no clock and no thread: the simulator calls :meth:`Px4Endpoint.step` once per control step
with the simulation time, and every rate, timeout and ``time_boot_ms`` is measured on that time,
so the vehicle behaves the same at any speed factor. Nothing here calls PyBullet; the body is
reached through the small :class:`~sim.px4_bodies.VehicleBody` protocol (the bodies are in
:mod:`sim.px4_bodies`, the ENU/FLU <-> NED/FRD conversions in :mod:`sim.px4_frames`). This
module holds the MAVLink side: modes, commands, set-points, parameters and telemetry.

What the vehicle does
---------------------
- HEARTBEAT (2 Hz, sysid ``system_id``, compid 1, ``MAV_AUTOPILOT_PX4``): ``base_mode`` has
  ``CUSTOM_MODE_ENABLED`` and, when armed, ``SAFETY_ARMED``; ``custom_mode = main << 16 |
  sub << 24`` with the PX4 modes POSCTL (3), AUTO (4; sub TAKEOFF 2, LOITER/HOLD 3, LAND 6) and
  OFFBOARD (6).
- Telemetry: LOCAL_POSITION_NED, ATTITUDE, ATTITUDE_QUATERNION (50 Hz), GLOBAL_POSITION_INT
  (10 Hz), EXTENDED_SYS_STATE (2 Hz), SYS_STATUS (1 Hz); AUTOPILOT_VERSION and HOME_POSITION on
  request; rates can be changed with SET_MESSAGE_INTERVAL.
- Every COMMAND_LONG / COMMAND_INT addressed to this vehicle gets a COMMAND_ACK addressed to its
  sender: arm/disarm (400; disarming in the air needs the force code), take-off (22, to
  ``MIS_TAKEOFF_ALT`` above home), land (21), DO_SET_MODE (176; OFFBOARD only with a set-point
  received within ``setpoint_fresh_s``, else DENIED), message requests (512, 520, 410), message
  intervals (511), reboot (246); anything else is UNSUPPORTED.
- SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED frame; position, velocity, acceleration and yaw as
  its ``type_mask`` says) is kept, and flown while in OFFBOARD.
- Offboard loss: set-points silent for longer than ``COM_OF_LOSS_T`` -> AUTO/HOLD where the
  vehicle is; after a further ``land_after_s`` -> AUTO/LAND. Landing descends at
  ``MPC_LAND_SPEED`` and disarms on touchdown. Armed on the ground without taking off for
  ``COM_DISARM_PRFLT`` -> disarmed.
- Parameters MIS_TAKEOFF_ALT, COM_OF_LOSS_T, MPC_LAND_SPEED, MPC_TKO_SPEED and COM_DISARM_PRFLT
  can be read and set (PARAM_REQUEST_READ / _LIST, PARAM_SET); PING and TIMESYNC are answered.

Bytes that do not parse, messages with impossible values and unreachable peers never raise out
of :meth:`Px4Endpoint.step`: they are counted in :attr:`Px4Endpoint.stats` and dropped.

A vehicle disarmed above the ground keeps hovering (the simulator spawns vehicles in the air,
where a real one would fall).

Use in the simulator
--------------------
One endpoint per PX4 robot, each on its own port, created after the world (with
:class:`sim.px4_bodies.HexacopterBody`)::

    endpoint = Px4Endpoint(robot_id, port, HexacopterBody(world.robots[robot_id]),
                           Px4EndpointSettings(ground_z_m=0.525))

and, every control step, ``endpoint.step(world.sim_time_s)`` right before
``world.step_control()``, in place of applying bus commands to that robot (the endpoint sets
the vehicle's position target itself). The arm is not on MAVLink: its joint targets still come
from the bus. ``close()`` at the end.
"""

from __future__ import annotations

import argparse
import logging
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from bus.frames import wrap_angle
from bus.validation import finite_number, positive_number
from sim.px4_bodies import PointMassBody, VehicleBody, VehicleKinematics
from sim.px4_frames import _quaternion_wxyz_from_matrix, ned_frd_rotation_from_enu_flu, swap_enu_ned

__all__ = [
    "PX4_MAIN_POSCTL",
    "PX4_MAIN_AUTO",
    "PX4_MAIN_OFFBOARD",
    "PX4_AUTO_TAKEOFF",
    "PX4_AUTO_LOITER",
    "PX4_AUTO_LAND",
    "ENDPOINT_MODES",
    "Px4EndpointSettings",
    "Px4Endpoint",
    "EndpointThread",
    "px4_custom_mode",
]

logger = logging.getLogger(__name__)

PX4_MAIN_POSCTL: Final = 3
PX4_MAIN_AUTO: Final = 4
PX4_MAIN_OFFBOARD: Final = 6
PX4_AUTO_TAKEOFF: Final = 2
PX4_AUTO_LOITER: Final = 3
PX4_AUTO_LAND: Final = 6

ENDPOINT_MODES: Final = ("udpout", "udpin")
"""``udpout``: send to the client's listening port (as PX4 SITL does); ``udpin``: listen."""

AUTOPILOT_COMPONENT_ID: Final = 1
FORCE_DISARM_MAGIC: Final = 21196
"""param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces it (PX4 and ArduPilot)."""

# Reference of the geodetic fix reported in GLOBAL_POSITION_INT / HOME_POSITION: PX4 SITL's
# default home, so a ground station shows the vehicle somewhere sensible.
REFERENCE_LATITUDE_DEG: Final = 47.397742
REFERENCE_LONGITUDE_DEG: Final = 8.545594
REFERENCE_ALTITUDE_M: Final = 488.0
EARTH_RADIUS_M: Final = 6_378_137.0

# SET_POSITION_TARGET_LOCAL_NED type_mask bits (POSITION_TARGET_TYPEMASK).
_IGNORE_POSITION: Final = 0b111
_IGNORE_VELOCITY: Final = 0b111 << 3
_IGNORE_ACCELERATION: Final = 0b111 << 6
_IGNORE_YAW: Final = 1 << 10

# The sensors reported present, enabled and healthy in SYS_STATUS: what a ground station and
# MAVSDK's health check look for on a vehicle with a local (and global) position estimate.
_SENSORS_OK: Final = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)

_CAPABILITIES: Final = (
    mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
)


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """PX4's HEARTBEAT ``custom_mode`` of a main and sub mode: ``main << 16 | sub << 24``."""
    return (int(main_mode) & 0xFF) << 16 | (int(sub_mode) & 0xFF) << 24


# ---------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Px4EndpointSettings:
    """Settings of one emulated vehicle (times are simulation time).

    Attributes
    ----------
    mode : str
        ``"udpout"`` (send to the client's port, which the client listens on with
        ``udpin://``; PX4 SITL's way) or ``"udpin"`` (listen on the port; the client connects
        with ``udpout://``).
    host : str
        Address of the socket (listening) or of the client (sending); loopback by default.
    system_id : int
        MAVLink system id of the vehicle (its component id is always 1, the autopilot's).
    vehicle_type : str
        ``"hexarotor"`` or ``"quadrotor"`` (HEARTBEAT ``type``).
    takeoff_altitude_m : float
        Take-off height above home (PX4's MIS_TAKEOFF_ALT) [m].
    takeoff_speed_m_s, land_speed_m_s : float
        Climb and descent rates of AUTO take-off and landing (MPC_TKO_SPEED, MPC_LAND_SPEED).
    offboard_loss_timeout_s : float
        Set-point silence that ends OFFBOARD (PX4's COM_OF_LOSS_T) [s].
    land_after_s : float
        Time in the offboard-loss hold before the vehicle lands [s].
    setpoint_fresh_s : float
        A set-point at most this old lets DO_SET_MODE switch to OFFBOARD [s].
    preflight_disarm_s : float
        Armed on the ground without taking off for this long disarms (COM_DISARM_PRFLT) [s].
    ground_z_m : float
        World height of the body's base when it rests on the ground [m].
    landed_tolerance_m : float
        Within this height above ``ground_z_m`` the vehicle counts as on the ground [m].
    land_detect_s : float
        While landing, this long without vertical motion is a touchdown as well (the ground
        may be higher than ``ground_z_m``) [s].
    deny : frozenset of str
        Fault injection: requests the vehicle refuses with DENIED, from ``"arm"``,
        ``"takeoff"``, ``"land"``, ``"offboard"``, ``"hold"``.
    heartbeat_hz, position_hz, attitude_hz, global_position_hz, extended_state_hz, status_hz
        Telemetry rates [Hz, simulation time].
    """

    mode: str = "udpout"
    host: str = "127.0.0.1"
    system_id: int = 1
    vehicle_type: str = "hexarotor"
    takeoff_altitude_m: float = 2.5
    takeoff_speed_m_s: float = 1.5
    land_speed_m_s: float = 0.7
    offboard_loss_timeout_s: float = 1.0
    land_after_s: float = 5.0
    setpoint_fresh_s: float = 0.5
    preflight_disarm_s: float = 10.0
    ground_z_m: float = 0.0
    landed_tolerance_m: float = 0.1
    land_detect_s: float = 0.5
    deny: frozenset[str] = frozenset()
    heartbeat_hz: float = 2.0
    position_hz: float = 50.0
    attitude_hz: float = 50.0
    global_position_hz: float = 10.0
    extended_state_hz: float = 2.0
    status_hz: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in ENDPOINT_MODES:
            raise ValueError(f"Px4EndpointSettings.mode: must be one of {list(ENDPOINT_MODES)}, "
                             f"got {self.mode!r}")
        if self.vehicle_type not in ("hexarotor", "quadrotor"):
            raise ValueError("Px4EndpointSettings.vehicle_type: must be 'hexarotor' or "
                             f"'quadrotor', got {self.vehicle_type!r}")
        if isinstance(self.system_id, bool) or not isinstance(self.system_id, int) or not (
                1 <= self.system_id <= 254):
            raise ValueError(f"Px4EndpointSettings.system_id: must be an int in 1..254, "
                             f"got {self.system_id!r}")
        for name in ("takeoff_altitude_m", "takeoff_speed_m_s", "land_speed_m_s",
                     "offboard_loss_timeout_s", "land_after_s", "setpoint_fresh_s",
                     "preflight_disarm_s", "landed_tolerance_m", "land_detect_s",
                     "heartbeat_hz", "position_hz", "attitude_hz", "global_position_hz",
                     "extended_state_hz", "status_hz"):
            positive_number(getattr(self, name), f"Px4EndpointSettings.{name}")
        finite_number(self.ground_z_m, "Px4EndpointSettings.ground_z_m")
        unknown = set(self.deny) - {"arm", "takeoff", "land", "offboard", "hold"}
        if unknown:
            raise ValueError(f"Px4EndpointSettings.deny: unknown request(s) {sorted(unknown)}")
        object.__setattr__(self, "deny", frozenset(self.deny))


# Messages whose rate SET_MESSAGE_INTERVAL may change, with the settings field of their
# default rate.
_STREAMS: Final = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: "heartbeat_hz",
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "position_hz",
    mavlink.MAVLINK_MSG_ID_ATTITUDE: "attitude_hz",
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: "attitude_hz",
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global_position_hz",
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: "extended_state_hz",
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: "status_hz",
}

# PX4 parameters the endpoint serves, with the settings field behind each.
_PARAMETERS: Final = {
    "MIS_TAKEOFF_ALT": "takeoff_altitude_m",
    "COM_OF_LOSS_T": "offboard_loss_timeout_s",
    "MPC_LAND_SPEED": "land_speed_m_s",
    "MPC_TKO_SPEED": "takeoff_speed_m_s",
    "COM_DISARM_PRFLT": "preflight_disarm_s",
}


class _DatagramWriter:
    """File-like sink for pymavlink's encoder: each message becomes one datagram."""

    def __init__(self, endpoint: Px4Endpoint) -> None:
        self._endpoint = endpoint

    def write(self, data: bytes) -> None:
        self._endpoint._send_datagram(bytes(data))


# ---------------------------------------------------------------------------- endpoint
class Px4Endpoint:
    """One emulated PX4 vehicle on one non-blocking UDP socket (see the module docstring).

    Single-threaded: :meth:`step`, :meth:`restart` and :meth:`close` must be called from one
    thread (the simulator's loop, or :class:`EndpointThread`).

    Parameters
    ----------
    robot_id : str
        The simulated robot (for logs and the vehicle's name).
    port : int
        UDP port: the client's listening port (``udpout``) or the port to listen on
        (``udpin``; 0 picks a free one, see :attr:`port`).
    body : VehicleBody
        The simulated vehicle.
    settings : Px4EndpointSettings, optional
    """

    def __init__(self, robot_id: str, port: int, body: VehicleBody,
                 settings: Px4EndpointSettings | None = None) -> None:
        if not isinstance(robot_id, str) or not robot_id:
            raise ValueError(f"robot_id: must be a non-empty str, got {robot_id!r}")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port: must be an int in 0..65535, got {port!r}")
        self.settings = settings if settings is not None else Px4EndpointSettings()
        if self.settings.mode == "udpout" and port == 0:
            raise ValueError("port: must name the client's listening port in mode 'udpout'")
        self.robot_id = robot_id
        self.body = body
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.setblocking(False)
        if self.settings.mode == "udpin":
            self._socket.bind((self.settings.host, port))
            self._peer: tuple[str, int] | None = None
        else:
            self._socket.bind((self.settings.host, 0))
            self._peer = (self.settings.host, port)
        self.port = self._socket.getsockname()[1] if self.settings.mode == "udpin" else port
        """The vehicle's UDP port (listening) or the client's (sending)."""
        self.stats: dict[str, Any] = {
            "datagrams": 0, "received": 0, "malformed": 0, "handler_errors": 0,
            "ignored": 0, "commands": {}, "acks": 0, "denied": 0, "unsupported": 0,
            "setpoints": 0, "setpoints_rejected": 0, "offboard_losses": 0, "sent": 0,
            "send_errors": 0, "restarts": 0,
        }
        self._closed = False
        self._boot(None)

    # ------------------------------------------------------------ state
    def _boot(self, now_s: float | None) -> None:
        """Power-on state: disarmed, AUTO/LOITER, no set-point, default parameters."""
        settings = self.settings
        self._mav = mavlink.MAVLink(_DatagramWriter(self), settings.system_id,
                                    AUTOPILOT_COMPONENT_ID)
        self._boot_s = now_s
        if now_s is not None or not hasattr(self, "_now_s"):
            self._now_s = 0.0 if now_s is None else float(now_s)
        self.armed = False
        self.main_mode = PX4_MAIN_AUTO
        self.sub_mode = PX4_AUTO_LOITER
        self.params = {name: float(getattr(settings, attr)) for name, attr in _PARAMETERS.items()}
        self._intervals = {msg_id: 1.0 / getattr(settings, attr)
                           for msg_id, attr in _STREAMS.items()}
        self._next_due: dict[int, float] = {}
        self._setpoint: dict[str, Any] | None = None
        self._setpoint_s = -math.inf
        self._failsafe_since: float | None = None
        self._armed_on_ground_since: float | None = None
        self._ramp_z: float | None = None
        self._still_since: float | None = None
        kinematics = self.body.state()
        self.home_enu_m = np.array(kinematics.position_m, dtype=float)
        self.landed = self._near_ground(kinematics)
        self.body.hold()

    def restart(self, now_s: float | None = None) -> None:
        """Reboot the vehicle: disarmed, AUTO/LOITER, set-point and parameters forgotten, and a
        new boot time (``now_s`` [s], or the time of the next :meth:`step`). The body is left
        where it is (it holds)."""
        self.stats["restarts"] += 1
        if self.settings.mode == "udpin":
            self._peer = None
        self._boot(now_s)
        logger.info("%s: vehicle restarted", self.robot_id)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT ``custom_mode`` of the current mode."""
        return px4_custom_mode(self.main_mode, self.sub_mode)

    @property
    def flight_mode(self) -> str:
        """``"offboard"``, ``"hold"``, ``"takeoff"``, ``"land"`` or ``"posctl"``."""
        if self.main_mode == PX4_MAIN_OFFBOARD:
            return "offboard"
        if self.main_mode == PX4_MAIN_POSCTL:
            return "posctl"
        return {PX4_AUTO_TAKEOFF: "takeoff", PX4_AUTO_LAND: "land"}.get(self.sub_mode, "hold")

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE of EXTENDED_SYS_STATE."""
        if self.landed:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.flight_mode == "takeoff":
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self.flight_mode == "land":
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    @property
    def time_boot_ms(self) -> int:
        """Simulation time since boot [ms] (MAVLink's uint32, wrapping)."""
        boot = self._now_s if self._boot_s is None else self._boot_s
        return int(max(self._now_s - boot, 0.0) * 1000.0) & 0xFFFFFFFF

    @property
    def setpoint_age_s(self) -> float:
        """Simulation time since the last accepted set-point [s] (inf before the first)."""
        return self._now_s - self._setpoint_s

    def _near_ground(self, kinematics: VehicleKinematics) -> bool:
        return bool(kinematics.position_m[2]
                    <= self.settings.ground_z_m + self.settings.landed_tolerance_m)

    def _set_mode(self, main_mode: int, sub_mode: int = 0) -> None:
        if (main_mode, sub_mode) != (self.main_mode, self.sub_mode):
            logger.info("%s: mode %s -> %s", self.robot_id, self.flight_mode,
                        _mode_name(main_mode, sub_mode))
        self.main_mode, self.sub_mode = main_mode, sub_mode
        self._ramp_z = None
        self._still_since = None
        if main_mode != PX4_MAIN_AUTO or sub_mode != PX4_AUTO_LOITER:
            self._failsafe_since = None

    def _enter_hold(self) -> None:
        self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER)
        self.body.hold()

    def _enter_land(self) -> None:
        self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND)
        self._land_xy = np.array(self.body.state().position_m[:2], dtype=float)

    def _enter_takeoff(self) -> None:
        self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF)
        kinematics = self.body.state()
        self._takeoff_xy = np.array(kinematics.position_m[:2], dtype=float)
        self._takeoff_z = self.home_enu_m[2] + self.params["MIS_TAKEOFF_ALT"]
        self._ramp_z = float(kinematics.position_m[2])
        self._armed_on_ground_since = None

    def _disarm(self, why: str) -> None:
        if self.armed:
            logger.info("%s: disarmed (%s)", self.robot_id, why)
        self.armed = False
        self._armed_on_ground_since = None
        self.body.hold()

    # ------------------------------------------------------------ stepping
    def step(self, now_s: float) -> None:
        """Run one control step at simulation time ``now_s`` [s].

        Reads every pending datagram and answers it, runs the mode logic (offboard loss,
        take-off, landing) and sends the telemetry that has come due. Never raises for
        anything the network brings.

        Raises
        ------
        ValueError
            If ``now_s`` is not finite.
        RuntimeError
            After :meth:`close`.
        """
        if self._closed:
            raise RuntimeError(f"px4 endpoint of {self.robot_id!r} is closed")
        now_s = float(now_s)
        if not math.isfinite(now_s):
            raise ValueError(f"now_s: must be finite, got {now_s!r}")
        dt = max(now_s - self._now_s, 0.0)
        self._now_s = now_s
        if self._boot_s is None:
            self._boot_s = now_s
        self._receive()
        self._update_modes(now_s, dt)
        self._send_due(now_s)

    def _update_modes(self, now: float, dt: float) -> None:
        kinematics = self.body.state()
        near_ground = self._near_ground(kinematics)
        if self.main_mode == PX4_MAIN_OFFBOARD and (
                now - self._setpoint_s > self.params["COM_OF_LOSS_T"]):
            # PX4's offboard-loss failsafe: hover where it is, land if nobody takes over.
            self.stats["offboard_losses"] += 1
            logger.warning("%s: offboard set-points lost for %.2f s; holding", self.robot_id,
                           now - self._setpoint_s)
            self._enter_hold()
            self._failsafe_since = now
        if self._failsafe_since is not None and now - self._failsafe_since >= (
                self.settings.land_after_s):
            logger.warning("%s: offboard not regained; landing", self.robot_id)
            self._enter_land()
        if self.flight_mode == "takeoff":
            self._ramp_z = min(self._ramp_z + self.params["MPC_TKO_SPEED"] * dt,
                               self._takeoff_z)
            climbing = self._ramp_z < self._takeoff_z
            self.body.set_target(np.array([*self._takeoff_xy, self._ramp_z]),
                                 np.array([0.0, 0.0, self.params["MPC_TKO_SPEED"] * climbing]),
                                 np.zeros(3), None)
            if abs(kinematics.position_m[2] - self._takeoff_z) < self.settings.landed_tolerance_m:
                self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER)
                self.body.set_target(np.array([*self._takeoff_xy, self._takeoff_z]),
                                     np.zeros(3), np.zeros(3), None)
        elif self.flight_mode == "land" and self.armed and not self.landed:
            self._step_landing(now, dt, kinematics, near_ground)
        if self.landed and not near_ground and self.armed and self.flight_mode != "land":
            self.landed = False
        if self.armed and self.landed and self.flight_mode != "takeoff":
            if self._armed_on_ground_since is None:
                self._armed_on_ground_since = now
            elif now - self._armed_on_ground_since >= self.params["COM_DISARM_PRFLT"]:
                self._disarm("armed on the ground without taking off")
        else:
            self._armed_on_ground_since = None

    def _step_landing(self, now: float, dt: float, kinematics: VehicleKinematics,
                      near_ground: bool) -> None:
        speed = self.params["MPC_LAND_SPEED"]
        if self._ramp_z is None:
            self._ramp_z = float(kinematics.position_m[2])
        # Lead the body by a little so it keeps descending, but never far below the ground.
        floor = self.settings.ground_z_m - 0.5
        self._ramp_z = max(self._ramp_z - speed * dt, floor)
        self.body.set_target(np.array([*self._land_xy, self._ramp_z]),
                             np.array([0.0, 0.0, -speed]), np.zeros(3), None)
        still = abs(float(kinematics.velocity_m_s[2])) < 0.1 * speed and (
            self._ramp_z < kinematics.position_m[2] - self.settings.landed_tolerance_m)
        if still:
            self._still_since = now if self._still_since is None else self._still_since
        else:
            self._still_since = None
        stalled = self._still_since is not None and (
            now - self._still_since >= self.settings.land_detect_s)
        if near_ground or stalled:
            self.landed = True
            self._disarm("landed")

    # ------------------------------------------------------------ receiving
    def _receive(self) -> None:
        while True:
            try:
                data, address = self._socket.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                # ICMP "port unreachable" from an earlier send surfaces here on Linux while
                # the client is not listening yet; the next read goes on.
                self.stats["send_errors"] += 1
                continue
            except OSError as error:
                self.stats["send_errors"] += 1
                logger.warning("%s: socket read failed: %s", self.robot_id, error)
                return
            self.stats["datagrams"] += 1
            if self.settings.mode == "udpin":
                self._peer = address
            self._handle_datagram(data)

    def _handle_datagram(self, data: bytes) -> None:
        # A fresh parser per datagram: a datagram holds whole messages, and garbage must not
        # leave half a frame in the parser to spoil the next one.
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        try:
            messages = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - pymavlink raises many kinds on hostile bytes
            self.stats["malformed"] += 1
            return
        bad = parser.buf_len() > 0
        for message in messages:
            if message.get_type() == "BAD_DATA":
                bad = True
                continue
            self.stats["received"] += 1
            try:
                self._handle_message(message)
            except Exception as error:  # noqa: BLE001 - a vehicle never dies of a message
                self.stats["handler_errors"] += 1
                logger.warning("%s: dropped %s: %s", self.robot_id, message.get_type(), error)
        if bad:
            self.stats["malformed"] += 1

    def _addressed_to_me(self, target_system: int, target_component: int) -> bool:
        return target_system in (0, self.settings.system_id) and target_component in (
            0, AUTOPILOT_COMPONENT_ID)

    def _handle_message(self, message: Any) -> None:
        kind = message.get_type()
        if kind == "COMMAND_LONG":
            params = [message.param1, message.param2, message.param3, message.param4,
                      message.param5, message.param6, message.param7]
            self._handle_command(message, message.command, params)
        elif kind == "COMMAND_INT":
            params = [message.param1, message.param2, message.param3, message.param4,
                      float(message.x), float(message.y), message.z]
            self._handle_command(message, message.command, params)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._handle_setpoint(message)
        elif kind == "SET_MODE":
            if message.target_system == self.settings.system_id:
                self._request_mode(message.base_mode, (message.custom_mode >> 16) & 0xFF,
                                   (message.custom_mode >> 24) & 0xFF)
        elif kind in ("PARAM_REQUEST_READ", "PARAM_REQUEST_LIST", "PARAM_SET"):
            self._handle_parameter(message)
        elif kind == "PING":
            if message.target_system == 0:
                self._mav.ping_send(message.time_usec, message.seq, message.get_srcSystem(),
                                    message.get_srcComponent())
        elif kind == "TIMESYNC":
            if message.tc1 == 0:
                self._mav.timesync_send(int(self._now_s * 1e9), message.ts1)

    # ------------------------------------------------------------ commands
    def _handle_command(self, message: Any, command: int, params: list[float]) -> None:
        if not self._addressed_to_me(message.target_system, message.target_component):
            self.stats["ignored"] += 1
            return
        commands = self.stats["commands"]
        commands[command] = commands.get(command, 0) + 1
        follow_up: Callable[[], None] | None = None
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._command_arm(params)
        elif command == mavlink.MAV_CMD_NAV_TAKEOFF:
            result = self._command_takeoff(params[6])
        elif command == mavlink.MAV_CMD_NAV_LAND:
            result = self._command_land()
        elif command == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._request_mode(params[0], params[1], params[2])
        elif command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            result, follow_up = self._command_request_message(params[0])
        elif command in (mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                         mavlink.MAV_CMD_GET_HOME_POSITION):
            result = mavlink.MAV_RESULT_ACCEPTED
            follow_up = (self._send_autopilot_version if command
                         == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
                         else self._send_home_position)
        elif command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._command_message_interval(params[0], params[1])
        elif command == mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN and params[0] == 1:
            result = mavlink.MAV_RESULT_ACCEPTED
            follow_up = self.restart
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        if result == mavlink.MAV_RESULT_DENIED:
            self.stats["denied"] += 1
        elif result == mavlink.MAV_RESULT_UNSUPPORTED:
            self.stats["unsupported"] += 1
        self._mav.command_ack_send(command, result, 0, 0, message.get_srcSystem(),
                                   message.get_srcComponent())
        self.stats["acks"] += 1
        if follow_up is not None:
            follow_up()

    def _command_arm(self, params: list[float]) -> int:
        if params[0] == 1.0:
            if "arm" in self.settings.deny:
                return mavlink.MAV_RESULT_DENIED
            if not self.armed:
                logger.info("%s: armed", self.robot_id)
                self.armed = True
                if self.landed:
                    # PX4 sets home where it arms on the ground.
                    self.home_enu_m = np.array(self.body.state().position_m, dtype=float)
                if self.main_mode == PX4_MAIN_OFFBOARD:
                    self._apply_setpoint()
            return mavlink.MAV_RESULT_ACCEPTED
        if params[0] == 0.0:
            if not self.landed and params[1] != FORCE_DISARM_MAGIC and self.armed:
                return mavlink.MAV_RESULT_DENIED
            self._disarm("commanded")
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_DENIED

    def _command_takeoff(self, altitude_amsl_m: float) -> int:
        if "takeoff" in self.settings.deny or not self.armed:
            return mavlink.MAV_RESULT_DENIED
        if math.isfinite(altitude_amsl_m):
            height = altitude_amsl_m - REFERENCE_ALTITUDE_M - self.home_enu_m[2]
            if height <= 0.0:
                return mavlink.MAV_RESULT_DENIED
            self.params["MIS_TAKEOFF_ALT"] = float(height)
        self._enter_takeoff()
        return mavlink.MAV_RESULT_ACCEPTED

    def _command_land(self) -> int:
        if "land" in self.settings.deny:
            return mavlink.MAV_RESULT_DENIED
        self._enter_land()
        if self.landed:
            self._disarm("land command on the ground")
        return mavlink.MAV_RESULT_ACCEPTED

    def _request_mode(self, base_mode: float, main_mode: float, sub_mode: float) -> int:
        """DO_SET_MODE / SET_MODE with PX4's custom main and sub modes."""
        if not all(math.isfinite(value) for value in (base_mode, main_mode, sub_mode)) or not (
                int(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return mavlink.MAV_RESULT_DENIED
        main, sub = int(main_mode), int(sub_mode)
        if main == PX4_MAIN_OFFBOARD:
            if "offboard" in self.settings.deny or (
                    self._now_s - self._setpoint_s > self.settings.setpoint_fresh_s):
                return mavlink.MAV_RESULT_DENIED
            self._set_mode(PX4_MAIN_OFFBOARD)
            self._apply_setpoint()
            return mavlink.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_LAND:
            return self._command_land()
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_TAKEOFF:
            return self._command_takeoff(math.nan)
        if (main == PX4_MAIN_AUTO and sub == PX4_AUTO_LOITER) or main == PX4_MAIN_POSCTL:
            if "hold" in self.settings.deny:
                return mavlink.MAV_RESULT_DENIED
            self._enter_hold()
            if main == PX4_MAIN_POSCTL:
                self._set_mode(PX4_MAIN_POSCTL)
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_UNSUPPORTED

    def _command_request_message(self, message_id: float) -> tuple[int, Callable[[], None] | None]:
        senders: dict[int, Callable[[], None]] = {
            mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._send_autopilot_version,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: self._send_home_position,
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self._send_heartbeat,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._send_extended_state,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: self._send_status,
        }
        sender = senders.get(int(message_id)) if math.isfinite(message_id) else None
        if sender is None:
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        return mavlink.MAV_RESULT_ACCEPTED, sender

    def _command_message_interval(self, message_id: float, interval_us: float) -> int:
        if not (math.isfinite(message_id) and math.isfinite(interval_us)):
            return mavlink.MAV_RESULT_DENIED
        message_id = int(message_id)
        if message_id not in _STREAMS:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if interval_us == 0:
            self._intervals[message_id] = 1.0 / getattr(self.settings, _STREAMS[message_id])
        elif interval_us < 0:
            self._intervals[message_id] = math.inf
        else:
            # PX4 caps stream rates; so does this (at the control rate it is stepped at).
            self._intervals[message_id] = max(interval_us * 1e-6, 1e-3)
        self._next_due.pop(message_id, None)
        return mavlink.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------ set-points
    def _handle_setpoint(self, message: Any) -> None:
        if message.target_system != self.settings.system_id:
            self.stats["ignored"] += 1
            return
        mask = int(message.type_mask)
        setpoint: dict[str, Any] = {"position": None, "velocity": np.zeros(3),
                                    "acceleration": np.zeros(3), "yaw": None}
        values = {
            "position": (_IGNORE_POSITION, (message.x, message.y, message.z)),
            "velocity": (_IGNORE_VELOCITY, (message.vx, message.vy, message.vz)),
            "acceleration": (_IGNORE_ACCELERATION, (message.afx, message.afy, message.afz)),
        }
        problem = None
        if message.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            problem = f"frame {message.coordinate_frame} (only LOCAL_NED is flown)"
        for name, (bits, ned) in values.items():
            if problem is None and mask & bits != bits:
                vector = np.array(ned, dtype=float)
                if (mask & bits) or not np.all(np.isfinite(vector)):
                    problem = f"{name}: must have all three axes, finite"
                else:
                    setpoint[name] = swap_enu_ned(vector)
        if problem is None and not mask & _IGNORE_YAW:
            if not math.isfinite(message.yaw):
                problem = "yaw: must be finite"
            else:
                setpoint["yaw"] = wrap_angle(0.5 * math.pi - message.yaw)
        if problem is None and setpoint["position"] is None and not (
                mask & _IGNORE_VELOCITY != _IGNORE_VELOCITY):
            problem = "neither position nor velocity given"
        if problem is not None:
            self.stats["setpoints_rejected"] += 1
            logger.debug("%s: set-point rejected: %s", self.robot_id, problem)
            return
        self.stats["setpoints"] += 1
        self._setpoint = setpoint
        self._setpoint_s = self._now_s
        if self.main_mode == PX4_MAIN_OFFBOARD:
            self._apply_setpoint()

    def _apply_setpoint(self) -> None:
        if self._setpoint is None or not self.armed:
            return  # a disarmed vehicle does not fly its set-points
        sp = self._setpoint
        self.body.set_target(sp["position"], sp["velocity"], sp["acceleration"], sp["yaw"])

    # ------------------------------------------------------------ parameters
    def _handle_parameter(self, message: Any) -> None:
        if not self._addressed_to_me(message.target_system, message.target_component):
            self.stats["ignored"] += 1
            return
        names = list(self.params)
        kind = message.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for name in names:
                self._send_parameter(name)
            return
        name = _param_name(message.param_id)
        if kind == "PARAM_REQUEST_READ" and message.param_index >= 0:
            if message.param_index >= len(names):
                return
            name = names[message.param_index]
        if name not in self.params:
            return  # PX4 stays silent about unknown parameters; the client times out
        if kind == "PARAM_SET":
            value = float(message.param_value)
            if not (math.isfinite(value) and value > 0.0):
                self._send_parameter(name)  # the unchanged value says "refused"
                return
            self.params[name] = value
        self._send_parameter(name)

    def _send_parameter(self, name: str) -> None:
        names = list(self.params)
        self._mav.param_value_send(name.encode(), self.params[name],
                                   mavlink.MAV_PARAM_TYPE_REAL32, len(names), names.index(name))

    # ------------------------------------------------------------ telemetry
    def _send_datagram(self, data: bytes) -> None:
        if self._peer is None:
            return
        try:
            self._socket.sendto(data, self._peer)
            self.stats["sent"] += 1
        except OSError:
            # Nobody listening yet (udpout before the client binds) or a full buffer: a
            # vehicle's telemetry is best effort.
            self.stats["send_errors"] += 1

    def _send_due(self, now: float) -> None:
        senders = {
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self._send_heartbeat,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._send_local_position,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: self._send_attitude,
            mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._send_attitude_quaternion,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._send_global_position,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._send_extended_state,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: self._send_status,
        }
        for message_id, sender in senders.items():
            interval = self._intervals[message_id]
            if not math.isfinite(interval):
                continue
            due = self._next_due.get(message_id, -math.inf)
            if now >= due - 1e-9:
                sender()
                following = due + interval
                if following <= now:
                    # No catch-up burst after a pause or a coarse step: a period from now.
                    following = now + interval
                self._next_due[message_id] = following

    def _send_heartbeat(self) -> None:
        base_mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base_mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        vehicle = (mavlink.MAV_TYPE_HEXAROTOR if self.settings.vehicle_type == "hexarotor"
                   else mavlink.MAV_TYPE_QUADROTOR)
        state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        self._mav.heartbeat_send(vehicle, mavlink.MAV_AUTOPILOT_PX4, base_mode,
                                 self.custom_mode, state)

    def _ned_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position [m], velocity [m/s] (NED), R_ned_frd and body FRD rates [rad/s]."""
        kinematics = self.body.state()
        rotation = ned_frd_rotation_from_enu_flu(kinematics.quaternion_xyzw)
        rates = rotation.T @ swap_enu_ned(kinematics.angular_velocity_rad_s)
        return (swap_enu_ned(kinematics.position_m),
                swap_enu_ned(kinematics.velocity_m_s), rotation, rates)

    def _send_local_position(self) -> None:
        position, velocity, _, _ = self._ned_state()
        self._mav.local_position_ned_send(self.time_boot_ms, *position, *velocity)

    def _send_attitude(self) -> None:
        _, _, rotation, rates = self._ned_state()
        roll = math.atan2(rotation[2, 1], rotation[2, 2])
        pitch = -math.asin(max(-1.0, min(1.0, rotation[2, 0])))
        yaw = math.atan2(rotation[1, 0], rotation[0, 0])
        self._mav.attitude_send(self.time_boot_ms, roll, pitch, yaw, *rates)

    def _send_attitude_quaternion(self) -> None:
        _, _, rotation, rates = self._ned_state()
        q = _quaternion_wxyz_from_matrix(rotation)
        self._mav.attitude_quaternion_send(self.time_boot_ms, *q, *rates)

    def _geodetic(self, position_ned: np.ndarray) -> tuple[int, int, int]:
        """Flat-earth latitude, longitude [1e-7 deg] and altitude AMSL [mm] of a NED point."""
        latitude = REFERENCE_LATITUDE_DEG + math.degrees(position_ned[0] / EARTH_RADIUS_M)
        longitude = REFERENCE_LONGITUDE_DEG + math.degrees(
            position_ned[1] / (EARTH_RADIUS_M * math.cos(math.radians(REFERENCE_LATITUDE_DEG))))
        altitude = REFERENCE_ALTITUDE_M - position_ned[2]
        return round(latitude * 1e7), round(longitude * 1e7), round(altitude * 1e3)

    def _send_global_position(self) -> None:
        position, velocity, rotation, _ = self._ned_state()
        latitude, longitude, altitude = self._geodetic(position)
        relative = round((-position[2] - self.home_enu_m[2]) * 1e3)  # above home [mm]
        heading = math.degrees(math.atan2(rotation[1, 0], rotation[0, 0])) % 360.0
        speeds = [int(np.clip(round(v * 100.0), -32768, 32767)) for v in velocity]
        self._mav.global_position_int_send(self.time_boot_ms, latitude, longitude, altitude,
                                           relative, *speeds, int(heading * 100.0) % 36000)

    def _send_home_position(self) -> None:
        home = swap_enu_ned(self.home_enu_m)
        latitude, longitude, altitude = self._geodetic(home)
        self._mav.home_position_send(latitude, longitude, altitude, *home, [1.0, 0.0, 0.0, 0.0],
                                     0.0, 0.0, 0.0, int(self._now_s * 1e6))

    def _send_extended_state(self) -> None:
        self._mav.extended_sys_state_send(mavlink.MAV_VTOL_STATE_UNDEFINED, self.landed_state)

    def _send_status(self) -> None:
        self._mav.sys_status_send(_SENSORS_OK, _SENSORS_OK, _SENSORS_OK, 100, 16_000, 500, 90,
                                  0, 0, 0, 0, 0, 0)

    def _send_autopilot_version(self) -> None:
        # Software version 1.15.0, type FIRMWARE_VERSION_TYPE_OFFICIAL (255), as PX4 encodes it.
        version = (1 << 24) | (15 << 16) | (0 << 8) | 255
        uid = 0x5044_4D50_0000_0000 | self.settings.system_id
        self._mav.autopilot_version_send(_CAPABILITIES, version, 0, 0, 0, bytes(8), bytes(8),
                                         bytes(8), 0, 0, uid)

    # ------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Close the socket (idempotent)."""
        if not self._closed:
            self._closed = True
            self._socket.close()

    def __enter__(self) -> Px4Endpoint:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def _param_name(param_id: Any) -> str:
    """A PARAM_* ``param_id`` as str (pymavlink hands over str or NUL-padded bytes)."""
    if isinstance(param_id, bytes | bytearray):
        param_id = param_id.decode("ascii", errors="replace")
    return str(param_id).split("\x00", 1)[0]


def _mode_name(main_mode: int, sub_mode: int) -> str:
    if main_mode == PX4_MAIN_OFFBOARD:
        return "offboard"
    if main_mode == PX4_MAIN_POSCTL:
        return "posctl"
    return {PX4_AUTO_TAKEOFF: "takeoff", PX4_AUTO_LAND: "land"}.get(sub_mode, "hold")


# ---------------------------------------------------------------------------- a loop
class EndpointThread:
    """Step an endpoint (and a body that needs stepping) in a thread, at wall-clock pace.

    For tests and for flying a :class:`PointMassBody` by hand; inside the simulator the sim's
    own loop calls :meth:`Px4Endpoint.step` instead. Simulation time is wall time since
    :meth:`start` times ``speed``; :meth:`pause` stops stepping (the link goes silent) while the
    clock runs on.

    Parameters
    ----------
    endpoint : Px4Endpoint
    advance : callable, optional
        ``advance(dt_s)``, called before each step (e.g. :meth:`PointMassBody.step`).
    rate_hz : float
        Steps per second of wall time.
    speed : float
        Simulation seconds per wall second.
    """

    def __init__(self, endpoint: Px4Endpoint, advance: Callable[[float], None] | None = None,
                 rate_hz: float = 100.0, speed: float = 1.0) -> None:
        positive_number(rate_hz, "rate_hz")
        positive_number(speed, "speed")
        self.endpoint = endpoint
        self.advance = advance
        self.period_s = 1.0 / rate_hz
        self.speed = float(speed)
        self.lock = threading.Lock()
        """Held while stepping: take it to touch the endpoint or body from another thread."""
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._running = threading.Event()
        self._running.set()
        self._thread = threading.Thread(target=self._run, name=f"px4-{endpoint.robot_id}",
                                        daemon=True)
        self._start_wall = 0.0
        self.sim_time_s = 0.0

    def now(self) -> float:
        """Simulation time now [s]."""
        return (time.monotonic() - self._start_wall) * self.speed

    def start(self) -> EndpointThread:
        """Start stepping; returns self."""
        self._start_wall = time.monotonic()
        self._thread.start()
        return self

    def pause(self) -> None:
        """Stop stepping until :meth:`resume` (the vehicle goes silent and deaf)."""
        self._running.clear()

    def resume(self) -> None:
        """Step again."""
        self._running.set()

    def call(self, function: Callable[[Px4Endpoint], Any]) -> Any:
        """Run ``function(endpoint)`` between two steps and return its result."""
        with self.lock:
            return function(self.endpoint)

    def stop(self) -> None:
        """Stop the thread and close the endpoint (idempotent); re-raises a stepping error."""
        self._stop.set()
        self._running.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.endpoint.close()
        if self.error is not None:
            error, self.error = self.error, None
            raise error

    def _run(self) -> None:
        next_wall = time.monotonic()
        last = 0.0
        while not self._stop.is_set():
            next_wall += self.period_s
            if self._running.is_set():
                now = self.now()
                try:
                    with self.lock:
                        if self.advance is not None:
                            self.advance(now - last)
                        self.endpoint.step(now)
                except BaseException as error:  # noqa: BLE001 - reported by stop()
                    self.error = error
                    return
                self.sim_time_s = last = now
            else:
                last = self.now()
            self._stop.wait(max(next_wall - time.monotonic(), 0.0))

    def __enter__(self) -> EndpointThread:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.stop()


def main(argv: list[str] | None = None) -> int:
    """Fly a point mass as a PX4-like vehicle, e.g. ``python -m sim.px4_endpoint 14540``."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("port", type=int, help="client's udpin port (or own port with --listen)")
    parser.add_argument("--listen", action="store_true", help="listen (client uses udpout)")
    parser.add_argument("--seconds", type=float, default=math.inf, help="run this long")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    body = PointMassBody()
    settings = Px4EndpointSettings(mode="udpin" if args.listen else "udpout")
    endpoint = Px4Endpoint("vehicle", args.port, body, settings)
    with EndpointThread(endpoint, body.step) as loop:
        try:
            while loop.now() < args.seconds:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
