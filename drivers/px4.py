"""The PX4 driver: an agent's aerial set-points as MAVSDK offboard set-points.

:class:`Px4Driver` flies one PX4 vehicle (SITL, a real one, or the emulator of
:mod:`sim.px4_endpoint`) through the MAVSDK 4.x sync API. :meth:`Px4Driver.start` connects,
waits for a local position estimate, arms, takes off when on the ground and starts offboard;
:meth:`Px4Driver.send` then turns each ``"position"`` command into
``set_position_velocity_acceleration_ned`` and each ``"hold"`` into a position set-point at the
latched pose; :meth:`Px4Driver.finish` stops offboard, lands and waits for the disarm.

Frames
------
The stack's world frame W is ENU with FLU bodies; PX4's local frame is NED (same origin) with
FRD bodies. Positions, velocities and accelerations swap as ``[n, e, d] = [y, x, -z]`` (its own
inverse); headings as ``yaw_ned = pi/2 - yaw_enu`` (MAVSDK takes degrees). Attitudes: with
``T`` the ENU<->NED axis swap (a rotation by pi about ``(1, 1, 0)/sqrt(2)``) and
``F = diag(1, -1, -1)`` the FLU<->FRD flip (a rotation by pi about x),
``R_ned_frd = T R_enu_flu F`` and, both being their own inverses, ``R_enu_flu = T R_ned_frd F``;
:func:`swap_attitude_frames` does this on quaternions. MAVSDK's body rates are FRD; the world
ENU angular velocity is ``R_enu_flu F w_frd``.

Threads
-------
MAVSDK calls the telemetry callbacks on its own thread; they only store what arrived (under a
lock) and append events, and never call MAVSDK (a blocking call inside a callback deadlocks
MAVSDK). Blocking calls (arm, offboard start, land) are made only from :meth:`start` and
:meth:`finish`; :meth:`send` stores a set-point in MAVSDK, which sends it at once and repeats
it at 20 Hz, so it is cheap enough for a 100 Hz loop.

Failsafes and events
--------------------
Telemetry silent for ``telemetry_timeout_s`` (wall time) makes :attr:`Px4Driver.link_ok` False
and records a ``link_lost`` event; the vehicle leaving OFFBOARD by itself (its own offboard-loss
failsafe, a reboot, a pilot) records ``offboard_lost``; an unexpected disarm ``disarmed``; a
refused request ``refused`` with MAVSDK's result. :meth:`Px4Driver.hold_then_land` is the
stale-trajectory failsafe: hold the latched pose, land after ``hold_then_land_s``. Events are
dicts with ``kind``, ``reason``, ``robot_id`` and ``wall_time_s``; :meth:`Px4Driver.pop_events`
hands them to the agent to report on the bus.
"""

from __future__ import annotations

import logging
import math
import re
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from mavsdk import ComponentType, Configuration, Mavsdk, MavsdkError, log_subscribe
from mavsdk.plugins.action import Action, ActionError, ActionResult
from mavsdk.plugins.offboard import (
    AccelerationNed,
    Offboard,
    OffboardError,
    OffboardResult,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry, TelemetryError
from scipy.spatial.transform import Rotation

from bus import schema
from bus.frames import wrap_angle
from bus.validation import positive_number
from drivers.base import AerialSetpoint, Driver, DriverError, HoldSetpoint, parse_command

__all__ = [
    "URL_SCHEMES",
    "Px4DriverSettings",
    "Px4Driver",
    "check_url",
    "swap_vector_frames",
    "swap_yaw_frames",
    "swap_attitude_frames",
    "world_angular_velocity",
]

logger = logging.getLogger(__name__)

URL_SCHEMES: Final = ("udpin", "udpout", "tcpin", "tcpout", "tcp", "serial",
                      "serial_flowcontrol")
"""MAVSDK connection URL schemes the driver accepts."""

_NETWORK_URL: Final = re.compile(r"^(?P<host>[^:/\s]*):(?P<port>\d+)$")
_SERIAL_URL: Final = re.compile(r"^(?P<device>[^\s]+):(?P<baud>\d+)$")

# T (ENU <-> NED) and F (FLU <-> FRD) as rotations; each is its own inverse.
_SWAP_ENU_NED: Final = Rotation.from_matrix([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLIP_FLU_FRD: Final = Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))

MAX_EVENTS: Final = 1000
"""Pending events kept; the oldest go first when nobody pops them."""

ArmLink = Callable[[float, np.ndarray], None]
"""``arm_link(stamp_s, joints_rad)``: where the arm part of an aerial set-point goes."""


def check_url(url: str) -> str:
    """Validate a MAVSDK connection URL and return it.

    Accepted: ``udpin://HOST:PORT`` (listen, as against PX4 SITL), ``udpout://HOST:PORT``,
    ``tcpin://``, ``tcpout://``, ``tcp://HOST:PORT`` and ``serial://DEVICE:BAUD`` (or
    ``serial_flowcontrol://``). A listening URL may leave HOST empty (all interfaces).

    Raises
    ------
    ValueError
        Naming what is wrong: not a str, unknown or deprecated scheme, bad host/port or
        device/baud rate.
    """
    if not isinstance(url, str):
        raise ValueError(f"url: must be a str, got {type(url).__name__}")
    scheme, separator, rest = url.partition("://")
    if not separator:
        raise ValueError(f"url: must look like 'udpin://127.0.0.1:14540', got {url!r}")
    if scheme == "udp":
        raise ValueError(f"url scheme 'udp://' is deprecated in MAVSDK (and 'udp://HOST:PORT' "
                         f"finds nothing); use udpin:// to listen or udpout:// to send, "
                         f"got {url!r}")
    if scheme not in URL_SCHEMES:
        raise ValueError(f"url scheme: must be one of {[s + '://' for s in URL_SCHEMES]}, "
                         f"got {url!r}")
    if scheme.startswith("serial"):
        match = _SERIAL_URL.match(rest)
        if match is None or int(match["baud"]) <= 0:
            raise ValueError(f"url {url!r}: a serial URL is {scheme}://DEVICE:BAUD, e.g. "
                             f"{scheme}:///dev/ttyUSB0:921600")
        return url
    match = _NETWORK_URL.match(rest)
    if match is None:
        raise ValueError(f"url {url!r}: expected {scheme}://HOST:PORT")
    if not 1 <= int(match["port"]) <= 65535:
        raise ValueError(f"url {url!r}: port: must be in 1..65535, got {match['port']}")
    if not match["host"] and scheme not in ("udpin", "tcpin"):
        raise ValueError(f"url {url!r}: {scheme}:// needs the host to send to")
    return url


def swap_vector_frames(vector: np.ndarray) -> np.ndarray:
    """A world vector in the other frame: ENU -> NED or NED -> ENU.

    Parameters
    ----------
    vector : array-like, shape (3,)
        Position [m], velocity [m/s] or acceleration [m/s^2].

    Returns
    -------
    np.ndarray, shape (3,)
        ``[v[1], v[0], -v[2]]`` (the swap is its own inverse).
    """
    v = np.asarray(vector, dtype=float)
    return np.array([v[1], v[0], -v[2]])


def swap_yaw_frames(yaw_rad: float) -> float:
    """A heading in the other frame, ENU <-> NED: ``pi/2 - yaw``, wrapped to [-pi, pi] [rad]."""
    return wrap_angle(0.5 * math.pi - float(yaw_rad))


def swap_attitude_frames(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """An attitude in the other frame pair: FLU-in-ENU <-> FRD-in-NED.

    Parameters
    ----------
    quaternion_xyzw : array-like, shape (4,)
        Rotation body -> world, ``[x, y, z, w]``, FLU -> ENU (or FRD -> NED).

    Returns
    -------
    np.ndarray, shape (4,)
        ``T R F`` as a unit quaternion ``[x, y, z, w]`` with ``w >= 0``: FRD -> NED (or
        FLU -> ENU).
    """
    rotation = _SWAP_ENU_NED * Rotation.from_quat(np.asarray(quaternion_xyzw, dtype=float))
    quaternion = (rotation * _FLIP_FLU_FRD).as_quat()
    return quaternion if quaternion[3] >= 0.0 else -quaternion


def world_angular_velocity(quaternion_xyzw: np.ndarray, rates_frd_rad_s: np.ndarray) -> np.ndarray:
    """World-frame (ENU) angular velocity from PX4's body rates.

    Parameters
    ----------
    quaternion_xyzw : array-like, shape (4,)
        Attitude FLU -> ENU, ``[x, y, z, w]``.
    rates_frd_rad_s : array-like, shape (3,)
        Roll, pitch and yaw rates about the FRD body axes [rad/s].

    Returns
    -------
    np.ndarray, shape (3,)
        ``R_enu_flu F w_frd`` [rad/s], world frame W.
    """
    rates_flu = np.asarray(rates_frd_rad_s, dtype=float) * np.array([1.0, -1.0, -1.0])
    return Rotation.from_quat(np.asarray(quaternion_xyzw, dtype=float)).apply(rates_flu)


@dataclass(frozen=True)
class Px4DriverSettings:
    """Settings of one PX4 driver (times in wall seconds unless said otherwise).

    Attributes
    ----------
    connect_timeout_s : float
        Longest wait for the autopilot's first heartbeat, and again for a local position
        estimate [s].
    telemetry_timeout_s : float
        Telemetry silent for longer than this is a lost link [s].
    takeoff_altitude_m : float
        Take-off height above home when :meth:`Px4Driver.start` finds the vehicle on the
        ground [m] (PX4's MIS_TAKEOFF_ALT).
    takeoff_timeout_s : float
        Longest wait for the vehicle to reach that height [s].
    hold_then_land_s : float
        Time :meth:`Px4Driver.hold_then_land` holds before it lands the vehicle [s, the
        caller's clock].
    land_timeout_s : float
        Longest wait in :meth:`Px4Driver.finish` for the disarm after landing [s].
    retries : int
        Attempts of a request that may safely be repeated (arm, take-off and land on TIMEOUT
        or BUSY; offboard start also on COMMAND_DENIED, after a fresh set-point).
    retry_pause_s : float
        Pause between two attempts [s].
    telemetry_rate_hz : float
        Rate asked of the vehicle for position and attitude telemetry [Hz].
    """

    connect_timeout_s: float = 10.0
    telemetry_timeout_s: float = 1.0
    takeoff_altitude_m: float = 2.5
    takeoff_timeout_s: float = 20.0
    hold_then_land_s: float = 5.0
    land_timeout_s: float = 30.0
    retries: int = 3
    retry_pause_s: float = 0.2
    telemetry_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        for name in ("connect_timeout_s", "telemetry_timeout_s", "takeoff_altitude_m",
                     "takeoff_timeout_s", "hold_then_land_s", "land_timeout_s",
                     "retry_pause_s", "telemetry_rate_hz"):
            positive_number(getattr(self, name), f"Px4DriverSettings.{name}")
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or (
                self.retries < 1):
            raise ValueError(f"Px4DriverSettings.retries: must be an int >= 1, "
                             f"got {self.retries!r}")


def _enum(kind: Any, value: Any) -> Any:
    """``kind(value)``, or ``kind.UNKNOWN`` for a value this MAVSDK build does not name."""
    try:
        return kind(value)
    except ValueError:
        return kind.UNKNOWN


def _forward_mavsdk_log(level: Any, message: str, _file: str | None, _line: int) -> bool:
    logger.debug("MAVSDK %s: %s", getattr(level, "name", level), message)
    return True  # suppress MAVSDK's default printing


_MAVSDK_LOG = {"installed": False, "lock": threading.Lock()}
"""MAVSDK has one log callback per process, so this is process state by nature: installed
once, never replaced (``log_subscribe`` drops its reference to the previous callback while the
library's threads may still call it: with several drivers in a process, re-installing it on
each start crashed one start in ten)."""


def _silence_mavsdk() -> None:
    """Route MAVSDK's own (coloured, chatty) log lines to this module's logger at DEBUG: the
    process's one MAVSDK log callback, installed by the first driver to start."""
    with _MAVSDK_LOG["lock"]:
        if not _MAVSDK_LOG["installed"]:
            log_subscribe(_forward_mavsdk_log)
            _MAVSDK_LOG["installed"] = True


class Px4Driver(Driver):
    """Fly one PX4 vehicle in offboard mode through MAVSDK (see the module docstring).

    Parameters
    ----------
    robot_id : str
        The robot this driver flies.
    url : str
        MAVSDK connection URL (:func:`check_url`), e.g. ``udpin://127.0.0.1:14540``.
    settings : Px4DriverSettings, optional
    arm_link : callable, optional
        ``arm_link(stamp_s, joints_rad)`` receives the arm joint targets (shape (2,) [rad])
        of every ``"position"`` set-point: the arm is not on MAVLink.
    clock : callable, optional
        Wall clock for the link watchdog [s] (default :func:`time.monotonic`).

    Raises
    ------
    ValueError
        Bad ``robot_id`` or ``url``.
    """

    name = "px4"
    command_kinds = ("position", "hold")

    def __init__(self, robot_id: str, url: str, settings: Px4DriverSettings | None = None,
                 arm_link: ArmLink | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(robot_id)
        self.url = check_url(url)
        self.settings = settings if settings is not None else Px4DriverSettings()
        self.arm_link = arm_link
        self._clock = clock
        self._lock = threading.Lock()  # guards telemetry and events; never held in MAVSDK calls
        self._send_lock = threading.Lock()  # one offboard set-point call at a time
        self._mavsdk: Mavsdk | None = None
        self._system: Any = None
        self._telemetry: Telemetry | None = None
        self._action: Action | None = None
        self._offboard: Offboard | None = None
        self._events: deque[dict[str, Any]] = deque(maxlen=MAX_EVENTS)
        self._position_velocity: Any = None
        self._quaternion: Any = None
        self._body_rates: Any = None
        self._last_telemetry_wall = -math.inf
        self._link_ok = False
        self._link_reported_lost = False
        self._armed = False
        self._flight_mode = FlightMode.UNKNOWN
        self._landed_state = LandedState.UNKNOWN
        self._offboard_expected = False
        self._finishing = False
        self._started = False
        self._latched: HoldSetpoint | None = None
        self._stale_since: float | None = None
        self._landing_requested = False
        self.sent = 0

    # ------------------------------------------------------------ status
    @property
    def link_ok(self) -> bool:
        """Whether telemetry arrived within ``telemetry_timeout_s``."""
        self._check_link()
        return self._link_ok

    @property
    def telemetry_age_s(self) -> float:
        """Wall time since the newest position or attitude telemetry arrived [s] (inf before
        the first); a state estimator extrapolates :meth:`latest_state` over it."""
        with self._lock:
            return self._clock() - self._last_telemetry_wall

    @property
    def armed(self) -> bool:
        """The vehicle's armed state, as its last heartbeat said."""
        return self._armed

    @property
    def flight_mode(self) -> str:
        """PX4 flight mode in lower case (``"offboard"``, ``"hold"``, ``"land"``, ...)."""
        return self._flight_mode.name.lower()

    @property
    def landed_state(self) -> str:
        """``"on_ground"``, ``"in_air"``, ``"taking_off"``, ``"landing"`` or ``"unknown"``."""
        return self._landed_state.name.lower()

    @property
    def started(self) -> bool:
        """Whether :meth:`start` completed (offboard was started)."""
        return self._started

    @property
    def events(self) -> list[dict[str, Any]]:
        """Failsafe and refusal events not popped yet (a copy)."""
        self._check_link()
        with self._lock:
            return list(self._events)

    def pop_events(self) -> list[dict[str, Any]]:
        """Return and forget the pending events (oldest first)."""
        self._check_link()
        with self._lock:
            events = list(self._events)
            self._events.clear()
        return events

    def _event(self, kind: str, reason: str) -> None:
        """Record an event (caller may hold no lock: takes ``_lock``)."""
        with self._lock:
            self._record(kind, reason)

    def _record(self, kind: str, reason: str) -> None:
        """Record an event with ``_lock`` held."""
        self._events.append({"kind": kind, "reason": reason, "robot_id": self.robot_id,
                             "wall_time_s": self._clock()})
        log = logger.info if kind in ("link_restored", "hold") else logger.warning
        log("%s: %s: %s", self.robot_id, kind, reason)

    def _check_link(self) -> None:
        with self._lock:
            if self._mavsdk is None:
                return
            age = self._clock() - self._last_telemetry_wall
            if self._link_ok and age > self.settings.telemetry_timeout_s:
                self._link_ok = False
                self._link_reported_lost = True
                self._record("link_lost", f"no telemetry for {age:.2f} s (timeout "
                                          f"{self.settings.telemetry_timeout_s:.2f} s)")

    # ------------------------------------------------------------ telemetry callbacks
    def _heard(self) -> None:
        """With ``_lock`` held: telemetry arrived now."""
        self._last_telemetry_wall = self._clock()
        if not self._link_ok:
            self._link_ok = True
            if self._link_reported_lost:
                self._link_reported_lost = False
                self._record("link_restored", "telemetry is back")

    def _on_position_velocity(self, data: Any, _user: Any) -> None:
        with self._lock:
            self._position_velocity = data
            self._heard()

    def _on_quaternion(self, data: Any, _user: Any) -> None:
        with self._lock:
            self._quaternion = data
            self._heard()

    def _on_body_rates(self, data: Any, _user: Any) -> None:
        with self._lock:
            self._body_rates = data

    def _on_armed(self, armed: bool, _user: Any) -> None:
        with self._lock:
            if self._armed and not armed and self._started and not self._finishing:
                self._record("disarmed", "the vehicle disarmed by itself (landed, failsafe "
                                         "or reboot)")
            self._armed = bool(armed)

    def _on_flight_mode(self, mode: Any, _user: Any) -> None:
        mode = _enum(FlightMode, mode)
        with self._lock:
            # Repeated on every heartbeat: act on changes only.
            if mode != self._flight_mode and self._offboard_expected and (
                    mode != FlightMode.OFFBOARD) and not self._finishing:
                self._offboard_expected = False
                self._record("offboard_lost", f"the vehicle left offboard for {mode.name}")
            self._flight_mode = mode

    def _on_landed_state(self, state: Any, _user: Any) -> None:
        state = _enum(LandedState, state)
        with self._lock:
            self._landed_state = state

    # ------------------------------------------------------------ state
    def latest_state(self, now_s: float) -> schema.RobotState | None:
        """The vehicle's newest telemetry as a world-frame (ENU) state.

        Parameters
        ----------
        now_s : float
            Stamp of the returned state [s, the agent's clock].

        Returns
        -------
        bus.schema.RobotState or None
            Position [m] and velocity [m/s] in W (ENU), attitude FLU -> ENU, angular velocity
            in W [rad/s], no joints (the arm is not on MAVLink); None before the first
            position and attitude, or while the link is lost.
        """
        self._check_link()
        with self._lock:
            position_velocity, quaternion = self._position_velocity, self._quaternion
            rates, link_ok = self._body_rates, self._link_ok
        if position_velocity is None or quaternion is None or not link_ok:
            return None
        position = position_velocity.position
        velocity = position_velocity.velocity
        attitude_ned = np.array([quaternion.x, quaternion.y, quaternion.z, quaternion.w])
        if not (np.all(np.isfinite(attitude_ned)) and np.linalg.norm(attitude_ned) > 0.5):
            return None
        attitude_enu = swap_attitude_frames(attitude_ned / np.linalg.norm(attitude_ned))
        omega = np.zeros(3)
        if rates is not None:
            omega_frd = np.array([rates.roll_rad_s, rates.pitch_rad_s, rates.yaw_rad_s])
            if np.all(np.isfinite(omega_frd)):
                omega = world_angular_velocity(attitude_enu, omega_frd)
        return schema.RobotState(
            stamp=max(float(now_s), 0.0),
            robot_id=self.robot_id,
            position_m=swap_vector_frames([position.north_m, position.east_m, position.down_m]),
            quaternion_xyzw=attitude_enu,
            velocity_m_s=swap_vector_frames([velocity.north_m_s, velocity.east_m_s,
                                             velocity.down_m_s]),
            angular_velocity_rad_s=omega,
        )

    def _telemetry_pose(self) -> HoldSetpoint | None:
        """The vehicle's current pose in W (ENU), from telemetry."""
        state = self.latest_state(0.0)
        if state is None:
            return None
        attitude = Rotation.from_quat(state.quaternion_xyzw).as_matrix()
        return HoldSetpoint(state.position_m, math.atan2(attitude[1, 0], attitude[0, 0]))

    # ------------------------------------------------------------ start
    def _require_open(self) -> None:
        if self._closed:
            raise DriverError(f"px4 driver of {self.robot_id!r} is closed")

    def _fail(self, step: str, reason: str) -> DriverError:
        self._event("refused", f"{step}: {reason}")
        return DriverError(f"px4 driver of {self.robot_id!r}: {step} failed: {reason}")

    def _connect(self) -> None:
        settings = self.settings
        _silence_mavsdk()
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            mavsdk.add_any_connection_with_handle(self.url)
        except MavsdkError as error:
            mavsdk.destroy()
            raise self._fail("connect", f"MAVSDK could not open {self.url}: {error}") from error
        system = mavsdk.first_autopilot(settings.connect_timeout_s)
        if system is None:
            mavsdk.destroy()  # a later start() begins afresh
            raise self._fail("connect", f"TIMEOUT: no autopilot heard on {self.url} within "
                                        f"{settings.connect_timeout_s:.1f} s")
        self._mavsdk = mavsdk
        self._system = system
        self._telemetry = Telemetry(system)
        self._action = Action(system)
        self._offboard = Offboard(system)
        telemetry = self._telemetry
        telemetry.subscribe_position_velocity_ned(self._on_position_velocity)
        telemetry.subscribe_attitude_quaternion(self._on_quaternion)
        telemetry.subscribe_attitude_angular_velocity_body(self._on_body_rates)
        telemetry.subscribe_armed(self._on_armed)
        telemetry.subscribe_flight_mode(self._on_flight_mode)
        telemetry.subscribe_landed_state(self._on_landed_state)
        for set_rate in (telemetry.set_rate_position_velocity_ned,
                         telemetry.set_rate_attitude_quaternion):
            try:
                set_rate(settings.telemetry_rate_hz)
            except TelemetryError as error:
                # The vehicle keeps its own rate; the link watchdog still works.
                logger.info("%s: telemetry rate not set: %s", self.robot_id, error.result.name)

    def _wait(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def _retry(self, step: str, call: Callable[[], Any], retry_on: tuple[Any, ...],
               before_retry: Callable[[], None] | None = None) -> None:
        """Run a MAVSDK request, repeating it on the results in ``retry_on``."""
        attempts = self.settings.retries
        for attempt in range(1, attempts + 1):
            try:
                call()
                return
            except (ActionError, OffboardError) as error:
                result = error.result
                if result not in retry_on or attempt == attempts:
                    tries = f" after {attempt} attempts" if attempt > 1 else ""
                    raise self._fail(step, f"{result.name}{tries}") from error
                logger.info("%s: %s: %s, retrying", self.robot_id, step, result.name)
                time.sleep(self.settings.retry_pause_s)
                if before_retry is not None:
                    before_retry()

    def start(self) -> None:
        """Connect, wait for a position estimate, arm, take off if landed, start offboard.

        Safe to call again (after a vehicle reboot, an offboard loss or a landing): an open
        connection is reused, and the sequence runs from the health check on.

        Raises
        ------
        DriverError
            Naming the step that failed (connect, health, arm, takeoff, setpoint, offboard
            start) and MAVSDK's result (``TIMEOUT``, ``COMMAND_DENIED``, ...); also recorded
            as a ``refused`` event.
        """
        self._require_open()
        settings = self.settings
        if self._mavsdk is None:
            self._connect()
        telemetry, action, offboard = self._telemetry, self._action, self._offboard
        assert telemetry is not None and action is not None and offboard is not None

        def estimated() -> bool:
            return telemetry.health().is_local_position_ok and self.latest_state(0.0) is not None

        if not self._wait(estimated, settings.connect_timeout_s):
            raise self._fail("health", f"TIMEOUT: no local position estimate within "
                                       f"{settings.connect_timeout_s:.1f} s")
        busy = (ActionResult.TIMEOUT, ActionResult.BUSY)
        if not self._armed:
            self._retry("arm", action.arm, busy)
            # The armed flag follows the next heartbeat, not the ACK.
            if not self._wait(lambda: self._armed, 2.0 + settings.telemetry_timeout_s):
                raise self._fail("arm", "TIMEOUT: the vehicle acknowledged but never "
                                        "reported armed")
        if self._on_ground():
            self._take_off()
        pose = self._telemetry_pose()
        if pose is None:
            raise self._fail("setpoint", "no telemetry to latch the current pose from")
        with self._lock:
            self._latched = pose
            self._stale_since = None
            self._landing_requested = False
        self._send_hold(pose)
        self._retry("offboard start", offboard.start,
                    (OffboardResult.COMMAND_DENIED, OffboardResult.TIMEOUT,
                     OffboardResult.BUSY, OffboardResult.NO_SETPOINT_SET),
                    before_retry=lambda: self._send_hold(pose))
        # As with arming, the mode shows in the next heartbeat; only from then on does a
        # mode other than OFFBOARD mean the vehicle left it.
        if not self._wait(lambda: self._flight_mode == FlightMode.OFFBOARD,
                          2.0 + settings.telemetry_timeout_s):
            raise self._fail("offboard start", f"TIMEOUT: the vehicle acknowledged but reports "
                                               f"{self._flight_mode.name}")
        with self._lock:
            self._offboard_expected = True
            self._started = True
        logger.info("%s: offboard started at %s", self.robot_id, np.round(pose.position_m, 3))

    def _on_ground(self) -> bool:
        if self._landed_state != LandedState.UNKNOWN:
            return self._landed_state == LandedState.ON_GROUND
        # No EXTENDED_SYS_STATE from this vehicle: fall back to the height above home.
        telemetry = self._telemetry
        assert telemetry is not None
        relative_altitude_m = telemetry.position().relative_altitude_m
        return not (math.isfinite(relative_altitude_m) and relative_altitude_m > 0.3)

    def _take_off(self) -> None:
        settings = self.settings
        action = self._action
        busy = (ActionResult.TIMEOUT, ActionResult.BUSY)
        self._retry("takeoff altitude",
                    lambda: action.set_takeoff_altitude(settings.takeoff_altitude_m), busy)
        start = self.latest_state(0.0)
        start_z = start.position_m[2] if start is not None else 0.0
        self._retry("takeoff", action.takeoff, busy)

        def airborne() -> bool:
            state = self.latest_state(0.0)
            climbed = state is not None and (
                state.position_m[2] - start_z >= 0.9 * settings.takeoff_altitude_m)
            return climbed or (self._landed_state == LandedState.IN_AIR
                               and self._flight_mode == FlightMode.HOLD)

        if not self._wait(airborne, settings.takeoff_timeout_s):
            raise self._fail("takeoff", f"TIMEOUT: not at {settings.takeoff_altitude_m:.2f} m "
                                        f"after {settings.takeoff_timeout_s:.1f} s")

    # ------------------------------------------------------------ set-points
    def _require_started(self) -> Offboard:
        self._require_open()
        if self._offboard is None or not self._started:
            raise DriverError(f"px4 driver of {self.robot_id!r} is not started: call start() "
                              "first")
        return self._offboard

    def _send_setpoint(self, position_enu: np.ndarray, yaw_enu: float, velocity_enu: np.ndarray,
                       acceleration_enu: np.ndarray) -> None:
        """One offboard set-point, converted ENU -> NED (yaw in degrees for MAVSDK)."""
        offboard = self._offboard
        assert offboard is not None
        n, e, d = swap_vector_frames(position_enu)
        vn, ve, vd = swap_vector_frames(velocity_enu)
        an, ae, ad = swap_vector_frames(acceleration_enu)
        yaw_deg = math.degrees(swap_yaw_frames(yaw_enu))
        try:
            with self._send_lock:
                offboard.set_position_velocity_acceleration_ned(
                    PositionNedYaw(n, e, d, yaw_deg), VelocityNedYaw(vn, ve, vd, yaw_deg),
                    AccelerationNed(an, ae, ad))
        except OffboardError as error:
            raise self._fail("setpoint", error.result.name) from error
        self.sent += 1

    def _send_hold(self, pose: HoldSetpoint) -> None:
        self._send_setpoint(pose.position_m, pose.yaw_rad, np.zeros(3), np.zeros(3))

    def _send(self, command: schema.Command) -> None:
        """``"position"``: position, velocity and acceleration set-point (arm joints to
        ``arm_link``); ``"hold"``: position set-point at the latched pose, zero velocity."""
        self._require_started()
        self._check_link()  # the watchdog runs whenever the driver is used
        setpoint = parse_command(command)
        if isinstance(setpoint, AerialSetpoint):
            with self._lock:
                self._stale_since = None
            self._send_setpoint(setpoint.position_m, setpoint.yaw_rad, setpoint.velocity_m_s,
                                setpoint.acceleration_m_s2)
            if self.arm_link is not None:
                try:
                    self.arm_link(command.stamp, setpoint.arm_joints_rad)
                except Exception as error:
                    raise DriverError(f"px4 driver of {self.robot_id!r}: arm link failed: "
                                      f"{error}") from error
        else:
            assert isinstance(setpoint, HoldSetpoint)
            self._send_hold(setpoint)

    def hold_then_land(self, now_s: float) -> str:
        """The stale-trajectory failsafe; call it every step while the trajectory is stale.

        The first call latches the vehicle's pose and records a ``hold`` event; every call
        sends a hold set-point there; once ``hold_then_land_s`` has passed since the first
        call the vehicle is told to land (once; a ``land`` event, or ``refused`` with the
        reason). A ``"position"`` command ends the stale period. After a landing, flying on
        needs :meth:`start` again.

        Parameters
        ----------
        now_s : float
            The caller's clock [s] (sim or mocap time).

        Returns
        -------
        str
            ``"holding"`` or ``"landing"``.

        Raises
        ------
        DriverError
            If the driver is not started or closed, or the hold set-point is refused.
        """
        self._require_started()
        action = self._action
        assert action is not None
        with self._lock:
            fresh = self._stale_since is None
            if fresh:
                self._stale_since = float(now_s)
        if fresh:
            pose = self._telemetry_pose() or self._latched
            with self._lock:
                self._latched = pose
                self._record("hold", "trajectory stale: holding the current pose")
        with self._lock:
            pose, stale_since = self._latched, self._stale_since
            land = not self._landing_requested and (
                float(now_s) - stale_since >= self.settings.hold_then_land_s)
            if land:
                self._landing_requested = True
                self._offboard_expected = False
            landing = self._landing_requested
        if land:
            self._event("land", f"trajectory stale for {now_s - stale_since:.2f} s: landing")
            action.land_async(self._on_land_result)
        if pose is not None and not landing:
            self._send_hold(pose)
        return "landing" if landing else "holding"

    def _on_land_result(self, result: Any, _user: Any) -> None:
        if result != ActionResult.SUCCESS:
            self._event("refused", f"land: {ActionResult(result).name}")

    # ------------------------------------------------------------ finish
    def finish(self) -> None:
        """Stop offboard (the vehicle holds), land, wait for the disarm, then :meth:`close`.

        Raises
        ------
        DriverError
            If landing was refused or the vehicle was still armed after ``land_timeout_s``
            (the driver is closed all the same).
        """
        if self._closed:
            return
        problem: DriverError | None = None
        try:
            if self._action is not None and self._offboard is not None:
                with self._lock:
                    self._finishing = True
                    self._offboard_expected = False
                problem = self._land_and_wait()
        finally:
            self.close()
        if problem is not None:
            raise problem

    def _land_and_wait(self) -> DriverError | None:
        action, offboard = self._action, self._offboard
        assert action is not None and offboard is not None
        try:
            offboard.stop()
        except OffboardError as error:
            # Landing from offboard works as well; say why the hold did not happen.
            self._event("refused", f"offboard stop: {error.result.name}")
        if not self._armed:
            return None
        try:
            self._retry("land", action.land, (ActionResult.TIMEOUT, ActionResult.BUSY))
        except DriverError as error:
            return error
        if not self._wait(lambda: not self._armed, self.settings.land_timeout_s):
            return self._fail("land", f"TIMEOUT: still armed {self.settings.land_timeout_s:.1f}"
                                      " s after the land command")
        return None

    def close(self) -> None:
        """Destroy the MAVSDK instance (idempotent). The vehicle's offboard-loss failsafe
        takes over if it was still in offboard."""
        with self._lock:
            mavsdk, self._mavsdk = self._mavsdk, None
            self._started = False
            self._offboard_expected = False
            self._link_ok = False
            self._telemetry = self._action = self._offboard = self._system = None
        if mavsdk is not None:
            mavsdk.destroy()
        super().close()
