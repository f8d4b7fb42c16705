"""The Pioneer 3-DX driver: ground set-points as ARIA ``VEL``/``RVEL`` packets, SIPs back.

The driver is the host side of the ARIA/P2OS protocol (frames, SIP layout and units in
:mod:`bus.aria`). It talks to a real robot on a serial port or to a TCP endpoint: MobileSim, a
serial-to-TCP bridge, or the stack's own simulated robot (:mod:`sim.pioneer_endpoint`).

Life cycle
----------
1. ``PioneerDriver(robot_id, url, settings)``: nothing is opened yet.
2. :meth:`PioneerDriver.start`: connect, handshake (SYNC0, SYNC1, SYNC2, each echo checked; a
   wrong echo is answered with ``CLOSE`` and the handshake starts over, a bounded number of
   times), read the robot's name, class and subclass from the SYNC2 echo, then ``OPEN``,
   ``PULSE``, ``ENABLE 1``; wait for the first SIP. A reader thread then parses every SIP into
   the latest pose and twist, and a keep-alive thread re-sends the set-point.
3. :meth:`PioneerDriver.send` (from :class:`drivers.base.Driver`): ``"velocity"`` ``[v, omega]``
   becomes ``VEL`` [mm/s] and ``RVEL`` [deg/s], rounded and clamped to the robot's MaxVelocity
   and MaxRVelocity; ``"hold"`` becomes ``VEL 0``, ``RVEL 0``. A changed set-point is sent at
   once if the last one went out at least ``min_send_interval_s`` ago (one robot cycle, so a
   9600 baud serial line is not flooded at the agent's control rate), else by the keep-alive
   thread; an unchanged one is re-sent every ``resend_s`` (500 ms, like ARIA), and ``PULSE`` is
   sent at that period before the first set-point. The robot's own watchdog stops it when the
   host falls silent.
4. :meth:`PioneerDriver.finish` (or :meth:`close`): ``VEL 0``, ``RVEL 0``, ``CLOSE``, threads
   joined, link closed. Idempotent.

State and events
----------------
:meth:`PioneerDriver.latest_state` turns the newest SIP into a :class:`bus.schema.RobotState`
in the world frame W: the odometry frame O the robot reports in (where it was when powered on)
is placed in W by ``PioneerSettings.origin_pose``. The x/y counters are unwrapped
(:class:`bus.aria.OdometryUnwrapper`), z is 0, the orientation is the yaw quaternion, the
velocity is ``v`` along the heading and ``omega`` about z (from the SIP's rotvel if it sends one,
otherwise from the wheel speeds).

:meth:`PioneerDriver.pop_events` returns dicts ``{"kind", "reason", "robot_id"}``:

- ``link_lost``: no SIP for ``sip_timeout_s`` (or the connection closed, or a write failed);
  :meth:`latest_state` returns ``None`` until SIPs come back (``link_restored``);
- ``stall``: a wheel reports a stall. The driver sends ``VEL 0``, ``RVEL 0`` at once and keeps the
  robot stopped while the stall lasts and for ``fault_hold_s`` after it; then the agent's
  set-point applies again;
- ``motors_disabled``: the robot reports its motors off after they were on (motor button,
  e-stop, ``ENABLE 0``), or they did not come on after ``ENABLE 1``. The driver sends the stop
  and keeps sending it until the robot reports the motors on again, and for ``fault_hold_s``
  after that. It never re-enables the motors by itself (:meth:`PioneerDriver.enable_motors`
  does, on request).

The arm
-------
A Pioneer's arm is not part of the ARIA base protocol, and ground set-points carry no arm
joints. ``arm_link`` is where a real arm driver (e.g. Dynamixel servos on their own bus) plugs
in: a callable ``arm_link(stamp_s, joints_rad)`` that :meth:`PioneerDriver.send_arm` forwards
joint targets (shape (n,), rad) to. Without one, :meth:`send_arm` raises
:class:`drivers.base.DriverUnavailable`; in simulation the arm's joint targets go to the sim
over the bus instead.

This module imports :mod:`bus`, :mod:`drivers.base`, ``socket`` and (for serial ports, lazily)
pyserial; nothing of ``sim``, ``agents`` or ``planner``.
"""

from __future__ import annotations

import collections
import logging
import math
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any, Final
from urllib.parse import parse_qs, urlsplit

import numpy as np

from bus import aria, schema
from bus.frames import wrap_angle
from bus.validation import finite_numbers, positive_number
from drivers.base import (
    Driver,
    DriverError,
    DriverUnavailable,
    GroundSetpoint,
    parse_command,
)

__all__ = [
    "DEFAULT_TCP_PORT",
    "DEFAULT_BAUD",
    "EVENT_KINDS",
    "PioneerUrl",
    "parse_pioneer_url",
    "PioneerSettings",
    "PioneerStatus",
    "ArmLink",
    "PioneerDriver",
]

logger = logging.getLogger(__name__)

DEFAULT_TCP_PORT: Final = 8101
"""MobileSim's robot port, used when a ``tcp://`` URL names none."""
DEFAULT_BAUD: Final = 9600
"""The P3-DX controller's power-on baud rate, used when a ``serial://`` URL names none."""
EVENT_KINDS: Final = ("link_lost", "link_restored", "stall", "motors_disabled")

_READ_TIMEOUT_S: Final = 0.1  # longest a blocking read waits, so threads notice a stop
_KEEPER_PERIOD_S: Final = 0.02

ArmLink = Callable[[float, np.ndarray], None]
"""``arm_link(stamp_s, joints_rad)``: forwards arm joint targets, shape (n,) [rad]."""


@dataclass(frozen=True)
class PioneerUrl:
    """Where the robot is: ``tcp://HOST[:PORT]`` or ``serial://DEVICE[?baud=N]``.

    Attributes
    ----------
    kind : str
        ``"tcp"`` or ``"serial"``.
    host : str
        TCP host (empty for serial).
    port : int
        TCP port (0 for serial).
    device : str
        Serial device, e.g. ``/dev/ttyUSB0`` (empty for TCP).
    baud : int
        Serial baud rate (0 for TCP).
    """

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0


def parse_pioneer_url(url: str) -> PioneerUrl:
    """Check and split a robot URL.

    Parameters
    ----------
    url : str
        ``tcp://HOST[:PORT]`` (port 8101 if omitted) or ``serial:///dev/ttyUSB0[?baud=N]``
        (9600 baud if omitted; ``serial://COM3`` also works).

    Raises
    ------
    ValueError
        Naming ``url`` and what is wrong with it.
    """
    if not isinstance(url, str) or not url.strip():
        raise ValueError(f"url: must be a non-empty str like 'tcp://127.0.0.1:8101', got {url!r}")
    parts = urlsplit(url.strip())
    if parts.scheme == "tcp":
        if parts.query or parts.fragment or parts.path not in ("", "/") or parts.username:
            raise ValueError(f"url {url!r}: a tcp url is tcp://HOST[:PORT], nothing more")
        if not parts.hostname:
            raise ValueError(f"url {url!r} names no host (tcp://HOST[:PORT])")
        try:
            port = parts.port
        except ValueError:
            raise ValueError(f"url {url!r}: port: must be an integer in [1, 65535]") from None
        if port == 0:
            raise ValueError(f"url {url!r}: port: must be in [1, 65535], got 0")
        return PioneerUrl("tcp", host=parts.hostname,
                          port=DEFAULT_TCP_PORT if port is None else port)
    if parts.scheme == "serial":
        device = parts.netloc + parts.path
        if not device or device == "/":
            raise ValueError(f"url {url!r} names no device (serial:///dev/ttyUSB0?baud=9600)")
        if parts.fragment:
            raise ValueError(f"url {url!r}: a serial url takes no fragment")
        query = parse_qs(parts.query, keep_blank_values=True, strict_parsing=False)
        unknown = sorted(set(query) - {"baud"})
        if unknown or (parts.query and not query):
            raise ValueError(f"url {url!r}: the only serial option is baud, got {parts.query!r}")
        baud = DEFAULT_BAUD
        if "baud" in query:
            values = query["baud"]
            if len(values) != 1 or not values[0].isdigit() or int(values[0]) <= 0:
                raise ValueError(f"url {url!r}: baud: must be one positive integer, got {values}")
            baud = int(values[0])
        return PioneerUrl("serial", device=device, baud=baud)
    raise ValueError(f"url: must start with tcp:// or serial://, got {url!r}")


@dataclass(frozen=True)
class PioneerSettings:
    """Timing and placement of a :class:`PioneerDriver`.

    Attributes
    ----------
    sip_timeout_s : float
        Wall time without a SIP after which the link counts as lost [s] (10 SIP periods).
    resend_s : float
        Period at which the set-point (or ``PULSE``) is re-sent [s] (ARIA: 500 ms); keep it
        well under the robot's watchdog (about 2 s).
    min_send_interval_s : float
        Least wall time between two motion sends of a changed set-point [s] (one cycle).
    connect_timeout_s : float
        Longest wait for the TCP connection, and for the first SIP after ``OPEN`` [s].
    sync_timeout_s : float
        Longest wait for each SYNC echo [s].
    handshake_attempts : int
        SYNC0-SYNC2 sequences tried before :meth:`PioneerDriver.start` gives up.
    resync_drain_s : float
        After a wrong echo and ``CLOSE``: wall time for which the input is read and dropped [s].
    enable_timeout_s : float
        Longest wait, in :meth:`PioneerDriver.start`, for a SIP reporting the motors on [s].
    fault_hold_s : float
        After a stall clears, or the motors come back on, the robot stays stopped this long
        [s].
    origin_pose : tuple of float
        ``(x [m], y [m], yaw [rad])`` of the robot's odometry frame O in the world frame W:
        its pose when its odometry was zeroed (power-on), e.g. the spawn pose in simulation.
    params : bus.aria.RobotParams
        Conversion factors and speed limits (P3-DX by default).
    """

    sip_timeout_s: float = 1.0
    resend_s: float = 0.5
    min_send_interval_s: float = 0.1
    connect_timeout_s: float = 5.0
    sync_timeout_s: float = 1.0
    handshake_attempts: int = 4
    resync_drain_s: float = 0.3
    enable_timeout_s: float = 1.0
    fault_hold_s: float = 1.0
    origin_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    params: aria.RobotParams = aria.P3DX

    def __post_init__(self) -> None:
        for item in fields(self):
            if item.name in ("origin_pose", "params", "handshake_attempts"):
                continue
            object.__setattr__(self, item.name, positive_number(getattr(self, item.name),
                                                                f"PioneerSettings.{item.name}"))
        attempts = self.handshake_attempts
        if isinstance(attempts, bool) or not isinstance(attempts, int) or attempts < 1:
            raise ValueError(f"PioneerSettings.handshake_attempts: must be an int >= 1, "
                             f"got {attempts!r}")
        origin = self.origin_pose
        if not isinstance(origin, list | tuple) or len(origin) != 3:
            raise ValueError(f"PioneerSettings.origin_pose: must be three finite numbers "
                             f"(x [m], y [m], yaw [rad]), got {origin!r}")
        object.__setattr__(self, "origin_pose",
                           finite_numbers(origin, "PioneerSettings.origin_pose"))
        if not isinstance(self.params, aria.RobotParams):
            raise ValueError(f"PioneerSettings.params: must be a bus.aria.RobotParams, "
                             f"got {type(self.params).__name__}")


@dataclass(frozen=True)
class PioneerStatus:
    """The robot as its newest SIP reports it, in the world frame W.

    Attributes
    ----------
    wall_time_s : float
        ``time.monotonic()`` when the SIP arrived [s].
    x_m, y_m, yaw_rad : float
        Base pose in W [m, m, rad].
    v_m_s, omega_rad_s : float
        Forward speed [m/s] and turn rate about z [rad/s].
    battery_v : float
        Battery voltage [V].
    left_stall, right_stall : bool
        Wheel stall flags.
    motors_enabled, estop : bool
        Motors on; e-stop engaged.
    sip_count : int
        SIPs received since :meth:`PioneerDriver.start`.
    """

    wall_time_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    v_m_s: float
    omega_rad_s: float
    battery_v: float
    left_stall: bool
    right_stall: bool
    motors_enabled: bool
    estop: bool
    sip_count: int


# ------------------------------------------------------------------------------- links
class _TcpLink:
    """A TCP connection; :meth:`read` returns ``b""`` on timeout and ``None`` at the end."""

    def __init__(self, host: str, port: int, timeout_s: float) -> None:
        self._socket = socket.create_connection((host, port), timeout=timeout_s)
        self._socket.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._socket.settimeout(_READ_TIMEOUT_S)

    def write(self, data: bytes) -> None:
        self._socket.sendall(data)

    def read(self) -> bytes | None:
        try:
            data = self._socket.recv(4096)
        except TimeoutError:
            return b""
        return data or None

    def close(self) -> None:
        try:
            self._socket.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._socket.close()


class _SerialLink:
    """A serial port through pyserial; same contract as :class:`_TcpLink`."""

    def __init__(self, device: str, baud: int) -> None:
        try:
            import serial  # pyserial, only needed for real robots on a serial port
        except ImportError:
            raise DriverUnavailable("serial robot links need pyserial (pip install pyserial)") \
                from None
        self._errors: tuple[type[BaseException], ...] = (OSError, serial.SerialException)
        try:
            self._port = serial.Serial(device, baudrate=baud, timeout=_READ_TIMEOUT_S,
                                       write_timeout=1.0)
        except serial.SerialException as error:
            raise OSError(str(error)) from None

    def write(self, data: bytes) -> None:
        try:
            self._port.write(data)
        except self._errors as error:
            raise OSError(str(error)) from None

    def read(self) -> bytes | None:
        try:
            return self._port.read(max(1, self._port.in_waiting))
        except self._errors:
            return None  # unplugged: the same as a closed connection

    def close(self) -> None:
        self._port.close()


def _quaternion_from_yaw(yaw_rad: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(0.5 * yaw_rad), math.cos(0.5 * yaw_rad)])


# ------------------------------------------------------------------------------ driver
class PioneerDriver(Driver):
    """ARIA host for one Pioneer 3-DX base (see the module docstring for the protocol).

    Parameters
    ----------
    robot_id : str
        The robot (stamped into its states).
    url : str
        ``tcp://HOST[:PORT]`` (default port 8101, MobileSim's) or
        ``serial:///dev/ttyUSB0?baud=9600``; checked by :func:`parse_pioneer_url`.
    settings : PioneerSettings or mapping, optional
        Timing and the odometry origin; a mapping is passed to :class:`PioneerSettings`.
    arm_link : callable, optional
        ``arm_link(stamp_s, joints_rad)``: where an arm driver plugs in (:meth:`send_arm`).

    Attributes
    ----------
    robot_name, robot_class, robot_subclass : str
        From the SYNC2 echo (empty before :meth:`start`).
    stats : dict of str to int
        ``handshake_attempts``, ``resyncs``, ``sips``, ``sip_errors``, ``other_packets``,
        ``motion_sent``, ``pulses_sent``, ``write_errors``.
    """

    name = "pioneer"
    command_kinds = ("velocity", "hold")

    def __init__(
        self,
        robot_id: str,
        url: str = f"tcp://127.0.0.1:{DEFAULT_TCP_PORT}",
        settings: PioneerSettings | Mapping[str, Any] | None = None,
        arm_link: ArmLink | None = None,
    ) -> None:
        super().__init__(robot_id)
        self.url = url
        self.address = parse_pioneer_url(url)
        if settings is None:
            settings = PioneerSettings()
        elif isinstance(settings, Mapping):
            try:
                settings = PioneerSettings(**settings)
            except TypeError as error:
                raise ValueError(f"settings: {error}") from None
        elif not isinstance(settings, PioneerSettings):
            raise ValueError(f"settings: must be a PioneerSettings or a mapping, got "
                             f"{type(settings).__name__}")
        if arm_link is not None and not callable(arm_link):
            raise ValueError(f"arm_link: must be callable (stamp_s, joints_rad) -> None, got "
                             f"{type(arm_link).__name__}")
        self.settings = settings
        self.arm_link = arm_link
        self.robot_name = self.robot_class = self.robot_subclass = ""
        self.stats = {key: 0 for key in ("handshake_attempts", "resyncs", "sips", "sip_errors",
                                         "other_packets", "motion_sent", "pulses_sent",
                                         "write_errors")}
        self._link: _TcpLink | _SerialLink | None = None
        self._reader = aria.PacketReader()
        self._pending: collections.deque[aria.Packet] = collections.deque()
        self._unwrapper = aria.OdometryUnwrapper(settings.params)
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._write_lock = threading.Lock()
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []
        self._started = False
        self._finished = False
        # Guarded by _lock:
        self._status: PioneerStatus | None = None
        self._link_ok = False
        self._link_failed = ""
        self._last_sip_wall = 0.0
        self._events: list[dict[str, str]] = []
        self._setpoint: tuple[int, int] | None = None  # wire values (mm/s, deg/s)
        self._last_sent: tuple[int, int] | None = None
        self._last_motion_wall = -math.inf
        self._last_tx_wall = -math.inf
        self._stalled = False
        self._fault_until = -math.inf
        self._motors_seen_on = False
        self._motors_off = False

    # ------------------------------------------------------------------ life cycle
    def start(self) -> PioneerDriver:
        """Connect, handshake, open, enable the motors and wait for the first SIP.

        Returns
        -------
        PioneerDriver
            ``self``, so that ``PioneerDriver(...).start()`` reads as one step.

        Raises
        ------
        DriverError
            Closed driver, no connection, failed handshake or no SIP in
            ``connect_timeout_s``; everything opened is closed again.
        """
        if self._closed or self._finished:
            raise DriverError(f"pioneer driver of {self.robot_id!r} is closed")
        if self._started:
            return self
        settings = self.settings
        try:
            if self.address.kind == "tcp":
                self._link = _TcpLink(self.address.host, self.address.port,
                                      settings.connect_timeout_s)
            else:
                self._link = _SerialLink(self.address.device, self.address.baud)
        except OSError as error:
            raise DriverError(f"pioneer {self.robot_id!r}: cannot connect to {self.url}: "
                              f"{error}") from None
        try:
            self._handshake()
            self._write(aria.encode_packet(aria.OPEN) + aria.encode_packet(aria.PULSE)
                        + aria.encode_packet(aria.ENABLE, 1))
            with self._lock:
                self._last_sip_wall = time.monotonic()
                self._last_tx_wall = self._last_sip_wall
            self._started = True
            for target, label in ((self._read_loop, "reader"), (self._keep_alive, "keeper")):
                thread = threading.Thread(target=target, name=f"pioneer-{self.robot_id}-{label}",
                                          daemon=True)
                thread.start()
                self._threads.append(thread)
            with self._changed:
                if not self._changed.wait_for(lambda: self._status is not None,
                                              settings.connect_timeout_s):
                    raise DriverError(f"pioneer {self.robot_id!r}: no SIP from {self.url} "
                                      f"within {settings.connect_timeout_s} s after OPEN")
                if not self._changed.wait_for(lambda: self._motors_seen_on,
                                              settings.enable_timeout_s):
                    self._event("motors_disabled", "the motors did not come on after ENABLE 1 "
                                                   "(motor button or e-stop?)")
                    self._motors_off = True
        except BaseException:
            self.finish()
            raise
        logger.info("pioneer %s: connected to %s (%s, %s %s)", self.robot_id, self.url,
                    self.robot_name, self.robot_class, self.robot_subclass)
        return self

    def finish(self) -> None:
        """Stop the robot, ``CLOSE`` the connection, join the threads, close the link.

        Idempotent; errors on the way out are logged, not raised.
        """
        if self._finished:
            return
        self._finished = True
        self._stopping.set()
        if self._link is not None and self._started:
            try:
                self._write(aria.encode_packet(aria.VEL, 0) + aria.encode_packet(aria.RVEL, 0)
                            + aria.encode_packet(aria.CLOSE))
            except DriverError as error:
                logger.info("pioneer %s: could not send the final stop: %s", self.robot_id,
                            error)
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
        if self._link is not None:
            try:
                self._link.close()
            except OSError:
                pass

    def close(self) -> None:
        """:meth:`finish`, then mark the driver closed (idempotent)."""
        self.finish()
        super().close()

    # ------------------------------------------------------------------ read-outs
    @property
    def link_ok(self) -> bool:
        """Whether SIPs are arriving (the last within ``sip_timeout_s``)."""
        with self._lock:
            return self._link_ok

    @property
    def telemetry_age_s(self) -> float:
        """Wall time since the newest SIP arrived [s] (inf before the first); a state
        estimator extrapolates :meth:`latest_state` over it."""
        with self._lock:
            status = self._status
        return math.inf if status is None else time.monotonic() - status.wall_time_s

    @property
    def fault(self) -> str | None:
        """Why the driver keeps the robot stopped whatever the agent asks, or None: a wheel
        stall, the motors off, or the ``fault_hold_s`` after either (the set-point sent is then
        zero, see the module docstring)."""
        with self._lock:
            if self._stalled:
                return "a wheel stalled"
            if self._motors_off:
                return "the motors are off"
            left = self._fault_until - time.monotonic()
        return f"held {left:.1f} s more after a fault" if left > 0.0 else None

    def status(self) -> PioneerStatus | None:
        """The newest SIP's content in W, or ``None`` before the first."""
        with self._lock:
            return self._status

    def latest_state(self, now_s: float) -> schema.RobotState | None:
        """The newest SIP as a :class:`bus.schema.RobotState` stamped ``now_s``.

        Parameters
        ----------
        now_s : float
            Stamp for the state (the caller's clock, e.g. sim or mocap time) [s], >= 0.

        Returns
        -------
        bus.schema.RobotState or None
            Position ``(x, y, 0)`` in W [m], yaw quaternion, velocity ``v`` along the heading
            [m/s], angular velocity ``(0, 0, omega)`` [rad/s], no joints; ``None`` before the
            first SIP and while the link is lost.
        """
        with self._lock:
            status, link_ok = self._status, self._link_ok
        if status is None or not link_ok:
            return None
        cos_yaw, sin_yaw = math.cos(status.yaw_rad), math.sin(status.yaw_rad)
        return schema.RobotState(
            stamp=now_s,
            robot_id=self.robot_id,
            position_m=np.array([status.x_m, status.y_m, 0.0]),
            quaternion_xyzw=_quaternion_from_yaw(status.yaw_rad),
            velocity_m_s=np.array([status.v_m_s * cos_yaw, status.v_m_s * sin_yaw, 0.0]),
            angular_velocity_rad_s=np.array([0.0, 0.0, status.omega_rad_s]),
            joint_positions_rad=np.zeros(0),
        )

    def pop_events(self) -> list[dict[str, str]]:
        """Events since the last call, oldest first: dicts ``kind``, ``reason``, ``robot_id``."""
        with self._lock:
            events, self._events = self._events, []
        return events

    # ------------------------------------------------------------------ commands
    def _send(self, command: schema.Command) -> None:
        if not self._started or self._finished:
            raise DriverError(f"pioneer driver of {self.robot_id!r} is not started "
                              f"(call start() first)" if not self._started else
                              f"pioneer driver of {self.robot_id!r} is finished")
        setpoint = parse_command(command)
        if isinstance(setpoint, GroundSetpoint):
            wire = self._wire_values(setpoint.linear_m_s, setpoint.angular_rad_s)
        else:
            wire = (0, 0)  # hold: a ground robot stops where it is
        now = time.monotonic()
        with self._lock:
            if self._link_failed:
                raise DriverError(f"pioneer {self.robot_id!r}: link to {self.url} is down "
                                  f"({self._link_failed})")
            self._setpoint = wire
            due = (self._effective(now) != self._last_sent
                   and now - self._last_motion_wall >= self.settings.min_send_interval_s)
        if due:
            self._send_motion()

    def enable_motors(self) -> None:
        """Send ``ENABLE 1`` (an operator's decision after a ``motors_disabled`` event)."""
        self._require_running()
        self._write(aria.encode_packet(aria.ENABLE, 1))

    def send_arm(self, stamp_s: float, joints_rad: np.ndarray) -> None:
        """Forward arm joint targets to ``arm_link``.

        Parameters
        ----------
        stamp_s : float
            Time of the state the targets answer [s].
        joints_rad : array-like, shape (n,)
            Joint position targets [rad].

        Raises
        ------
        DriverUnavailable
            Without an ``arm_link`` (in simulation the arm targets go to the sim over the bus).
        ValueError
            If the targets are not a finite 1-D array.
        """
        if self.arm_link is None:
            raise DriverUnavailable(
                f"pioneer {self.robot_id!r} has no arm_link: pass arm_link=(stamp_s, joints_rad)"
                f" -> None for a real arm; in simulation arm targets go over the bus"
            )
        joints = np.asarray(joints_rad, dtype=float)
        if joints.ndim != 1 or not np.all(np.isfinite(joints)):
            raise ValueError(f"joints_rad: must be a finite 1-D array, got shape {joints.shape}")
        self.arm_link(float(stamp_s), joints)

    def _wire_values(self, linear_m_s: float, angular_rad_s: float) -> tuple[int, int]:
        params = self.settings.params
        vel = round(linear_m_s * 1000.0)
        rvel = round(math.degrees(angular_rad_s))
        return (max(-params.max_velocity_mm_s, min(params.max_velocity_mm_s, vel)),
                max(-params.max_rot_velocity_deg_s, min(params.max_rot_velocity_deg_s, rvel)))

    def _effective(self, now: float) -> tuple[int, int] | None:
        """The wire set-point after faults (call with ``_lock`` held)."""
        if self._setpoint is None:
            return None
        if self._stalled or self._motors_off or now < self._fault_until:
            return 0, 0
        return self._setpoint

    def _send_motion(self, stop: bool = False) -> None:
        """Send the effective set-point (or a stop) as VEL and RVEL."""
        now = time.monotonic()
        with self._lock:
            values = (0, 0) if stop else self._effective(now)
            if values is None:
                return
            self._last_sent = values
            self._last_motion_wall = now
        self._write(aria.encode_packet(aria.VEL, values[0])
                    + aria.encode_packet(aria.RVEL, values[1]))
        self.stats["motion_sent"] += 1

    def _require_running(self) -> None:
        if not self._started or self._finished:
            raise DriverError(f"pioneer driver of {self.robot_id!r} is not running")

    def _write(self, data: bytes) -> None:
        link = self._link
        if link is None:
            raise DriverError(f"pioneer {self.robot_id!r}: not connected")
        try:
            with self._write_lock:
                link.write(data)
        except OSError as error:
            self.stats["write_errors"] += 1
            reason = f"write to {self.url} failed: {error}"
            with self._lock:
                first = not self._link_failed
                self._link_failed = reason
                self._link_ok = False
                if first and self._started:
                    self._event("link_lost", reason)
            raise DriverError(f"pioneer {self.robot_id!r}: {reason}") from None
        with self._lock:
            self._last_tx_wall = time.monotonic()

    def _event(self, kind: str, reason: str) -> None:
        """Record an event (call with ``_lock`` held)."""
        self._events.append({"kind": kind, "reason": reason, "robot_id": self.robot_id})
        log = logger.info if kind == "link_restored" else logger.warning
        log("pioneer %s: %s: %s", self.robot_id, kind, reason)

    # ------------------------------------------------------------------ handshake
    def _next_packet(self, deadline: float) -> aria.Packet | None:
        while not self._pending:
            if time.monotonic() >= deadline:
                return None
            data = self._link.read()
            if data is None:
                raise DriverError(f"pioneer {self.robot_id!r}: {self.url} closed the "
                                  f"connection during the handshake")
            self._pending.extend(self._reader.feed(data))
        return self._pending.popleft()

    def _handshake(self) -> None:
        settings = self.settings
        reason = ""
        for _attempt in range(settings.handshake_attempts):
            self.stats["handshake_attempts"] += 1
            reply: aria.Packet | None = None
            for sync_id in (aria.SYNC0, aria.SYNC1, aria.SYNC2):
                self._write(aria.encode_packet(sync_id))
                reply = self._next_packet(time.monotonic() + settings.sync_timeout_s)
                if reply is None:
                    reason = f"no reply to SYNC{sync_id} within {settings.sync_timeout_s} s"
                    break
                if reply.command_id != sync_id:
                    # Out of step (or the robot is still open from an earlier host, sending
                    # SIPs): close it and start over, like ARIA.
                    reason = f"SYNC{sync_id} was answered by packet {reply.command_id:#04x}"
                    self._resync()
                    reply = None
                    break
            if reply is not None:
                self.robot_name, self.robot_class, self.robot_subclass = \
                    aria.decode_sync2_reply(reply)
                return
            logger.info("pioneer %s: handshake: %s; retrying", self.robot_id, reason)
        raise DriverError(f"pioneer {self.robot_id!r}: handshake with {self.url} failed after "
                          f"{settings.handshake_attempts} attempts: {reason}")

    def _resync(self) -> None:
        self.stats["resyncs"] += 1
        self._write(aria.encode_packet(aria.CLOSE))
        deadline = time.monotonic() + self.settings.resync_drain_s
        while time.monotonic() < deadline:
            if self._link.read() is None:
                break
        self._reader.reset()
        self._pending.clear()

    # ------------------------------------------------------------------ threads
    def _read_loop(self) -> None:
        for packet in self._pending:  # SIPs that came in with the handshake's last echo
            self._on_packet(packet)
        self._pending.clear()
        while not self._stopping.is_set():
            try:
                data = self._link.read()
            except OSError as error:
                data = None
                reason = f"read from {self.url} failed: {error}"
            else:
                reason = f"{self.url} closed the connection"
            if data is None:
                with self._lock:
                    if not self._link_failed and not self._stopping.is_set():
                        self._link_failed = reason
                        self._link_ok = False
                        self._event("link_lost", reason)
                    self._changed.notify_all()
                return
            for packet in self._reader.feed(data):
                self._on_packet(packet)

    def _on_packet(self, packet: aria.Packet) -> None:
        if packet.command_id not in aria.SIP_IDS:
            self.stats["other_packets"] += 1
            return
        try:
            sip = aria.decode_sip(packet)
        except aria.AriaError as error:
            self.stats["sip_errors"] += 1
            logger.debug("pioneer %s: bad SIP: %s", self.robot_id, error)
            return
        self._on_sip(sip)

    def _on_sip(self, sip: aria.Sip) -> None:
        params = self.settings.params
        now = time.monotonic()
        x_o, y_o = self._unwrapper.update(sip.x_raw, sip.y_raw)
        yaw_o = params.heading_rad(sip.theta_raw)
        origin_x, origin_y, origin_yaw = self.settings.origin_pose
        cos_o, sin_o = math.cos(origin_yaw), math.sin(origin_yaw)
        v, omega = params.twist(sip.left_vel_raw, sip.right_vel_raw, sip.rot_vel_raw)
        battery = sip.battery_dv if sip.battery_dv16 is None else sip.battery_dv16
        stop = False
        with self._lock:
            self.stats["sips"] += 1
            self._status = PioneerStatus(
                wall_time_s=now,
                x_m=origin_x + cos_o * x_o - sin_o * y_o,
                y_m=origin_y + sin_o * x_o + cos_o * y_o,
                yaw_rad=wrap_angle(origin_yaw + yaw_o),
                v_m_s=v,
                omega_rad_s=omega,
                battery_v=0.1 * battery,
                left_stall=sip.left_stall,
                right_stall=sip.right_stall,
                motors_enabled=sip.motors_enabled,
                estop=sip.estop,
                sip_count=self.stats["sips"],
            )
            self._last_sip_wall = now
            if not self._link_ok and self._status.sip_count > 1 and not self._link_failed:
                self._event("link_restored", "SIPs are arriving again")
            self._link_ok = not self._link_failed
            if sip.left_stall or sip.right_stall:
                if not self._stalled:
                    side = ("both wheels" if sip.left_stall and sip.right_stall
                            else "left wheel" if sip.left_stall else "right wheel")
                    self._event("stall", f"{side} stalled; robot stopped")
                    stop = True
                self._stalled = True
            elif self._stalled:
                self._stalled = False
                self._fault_until = now + self.settings.fault_hold_s
            if sip.motors_enabled:
                if self._motors_off:
                    self._fault_until = now + self.settings.fault_hold_s
                self._motors_seen_on = True
                self._motors_off = False
            elif self._motors_seen_on and not self._motors_off:
                cause = "e-stop engaged" if sip.estop else "motor button or ENABLE 0"
                self._event("motors_disabled", f"the robot reports its motors off ({cause}); "
                                               f"robot stopped")
                self._motors_off = True
                stop = True
            self._changed.notify_all()
        if stop:
            try:
                self._send_motion(stop=True)
            except DriverError:
                pass  # already reported as link_lost

    def _keep_alive(self) -> None:
        settings = self.settings
        while not self._stopping.wait(_KEEPER_PERIOD_S):
            now = time.monotonic()
            with self._lock:
                if self._link_ok and now - self._last_sip_wall > settings.sip_timeout_s:
                    self._link_ok = False
                    self._event("link_lost", f"no SIP for {now - self._last_sip_wall:.2f} s "
                                             f"(limit {settings.sip_timeout_s} s)")
                if self._link_failed:
                    return
                effective = self._effective(now)
                since_motion = now - self._last_motion_wall
                motion_due = effective is not None and (
                    since_motion >= settings.resend_s
                    or (effective != self._last_sent
                        and since_motion >= settings.min_send_interval_s))
                pulse_due = effective is None and now - self._last_tx_wall >= settings.resend_s
            try:
                if motion_due:
                    self._send_motion()
                elif pulse_due:
                    self._write(aria.encode_packet(aria.PULSE))
                    self.stats["pulses_sent"] += 1
            except DriverError:
                return  # reported as link_lost by _write
