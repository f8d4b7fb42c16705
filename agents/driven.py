"""The agent process with a robot-protocol driver (PX4 over MAVSDK, Pioneer over ARIA).

:class:`agents.node.AgentNode` answers each ground-truth state of the simulator with one
command (so a lockstep simulator waits for it). A robot reached through :mod:`drivers.px4` or
:mod:`drivers.pioneer` is different: its driver has its own telemetry and the robot its own
clock, so :class:`DrivenAgentNode` runs its own control loop, at ``control_hz`` of wall time,
on the driver's state. The decisions stay those of :class:`agents.agent.Agent`.

State and time
--------------
- The robot's state is the driver's telemetry (:meth:`~drivers.px4.Px4Driver.latest_state`:
  PX4's local position and attitude; the Pioneer's SIP odometry placed in W by the driver's
  ``origin_pose``), as on a real robot without motion capture. The ground-truth
  ``robot/<id>/state`` of the sim is not used (the planner still uses it); the telemetry carries
  no joint angles, which the agent's controllers do not need.
- The agent's time is the stack's clock: the newest ``sim/world/clock`` stamp (the sim's, or a
  mocap bridge's). Commands, the trajectory and the planner's heartbeats are all on that clock.
  While the clock is silent for longer than ``state_timeout_wall_s`` (sim or mocap gone), it is
  run on at wall-clock pace from its last stamp, so that the failsafes below still count down.
  A tick stamped before the newest one, or more than ``max_stamp_jump_s`` after it
  (:class:`agents.agent.AgentSettings`), is refused and counted (``stamp_jumps`` in the
  heartbeat's detail): the agent's time does not follow it (if the clock then goes silent, the
  wall clock runs it on as above).
- The telemetry is extrapolated to that time, over the wall time between its arrival and the
  clock tick's (times the clock's measured rate, sim seconds per wall second; at most
  ``MAX_PREDICTION_S``), as a state estimator would (:func:`predict_state`): a Pioneer's SIP is
  up to 100 ms old, which at 1 m/s is 10 cm. A ground robot is dead-reckoned with the slower
  of its measured and its commanded twist (:func:`ground_twist`), an aerial robot at its
  measured velocity.

Life cycle
----------
1. ``driver.start()`` (PX4: connect, arm, take off if landed, offboard; Pioneer: handshake,
   open, motors on), retried with a fresh driver every ``start_retry_wall_s`` until it works;
   heartbeats ``starting`` (``error`` after a failed attempt, with the reason).
2. The control loop: one :meth:`Agent.on_state` per tick, its command to the driver; the arm
   part of an aerial set-point goes to the sim as an ``"arm"`` command (``arm_link``: the arm
   is on neither MAVLink nor ARIA).
3. When the mission's status is terminal: ``driver.finish()`` (PX4: offboard stop, land, wait
   for the disarm; Pioneer: stop and close), then idle until stopped.
4. Stopped (SIGTERM) before that: ``driver.close()`` only. A PX4 vehicle's own offboard-loss
   failsafe then holds it (and lands it later); a Pioneer is stopped by the close.

Failsafes and events
--------------------
- Telemetry silent (the driver's ``link_ok`` False, no state): heartbeat ``stale`` with the
  reason, and the vehicle told to hold (PX4: :meth:`~drivers.px4.Px4Driver.hold_then_land`).
- Trajectory stale or planner gone once tracking has begun (the agent holds): PX4 holds the
  latched pose, then lands after ``hold_then_land_s`` (:class:`drivers.px4.Px4DriverSettings`);
  after that landing the agent sends nothing more (flying on needs a restart of the agent). A
  Pioneer stops (``"hold"``).
- The driver keeps the robot stopped whatever the agent asks (its ``fault``, e.g. a
  Pioneer's stall or motors off, and ``fault_hold_s`` after either): heartbeat ``holding`` with
  the reason, announced when it starts and when it ends; set-points go on (the driver zeroes
  them) and the dead reckoning takes the robot at rest.
- Driver events (``link_lost``, ``link_restored``, ``refused``, ``offboard_lost``,
  ``disarmed``, ``hold``, ``land``, ``stall``, ``motors_disabled``) are logged, counted in every
  heartbeat's ``detail["driver"]["events"]``, and each is announced at once by a heartbeat whose
  ``detail["driver_event"]`` is the event.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from agents.agent import Agent
from agents.node import offer_trajectory
from bus import keys, schema
from bus.node import Bus
from bus.reports import AgentDetail, DriverDetail, DriverEvent
from drivers.base import Driver, DriverError, arm_command, hold_command
from viz import Viz

__all__ = ["MAX_PREDICTION_S", "BusArmLink", "predict_state", "ground_twist",
           "DrivenAgentNode"]

logger = logging.getLogger(__name__)

MAX_PREDICTION_S = 0.25
"""Longest extrapolation of the telemetry [s, stack clock]; older telemetry is taken as is."""

_TERMINAL = ("succeeded", "failed", "aborted", "unsafe")
_FAILSAFE_REASONS = ("planner", "trajectory ended", "waiting for a trajectory planned after")
_FAILSAFE_LANDING = ("failsafe landing: the trajectory went stale (planner gone or late); restart "
                     "the agent to fly on")


class BusArmLink:
    """``arm_link(stamp_s, joints_rad)`` that sends arm joint targets to the sim as ``"arm"``
    commands on ``robot/<id>/command``.

    The sim holds the last target, so a command goes out only when the targets changed (by more
    than ``tolerance_rad``) or ``period_s`` of the agent's clock has passed.

    Parameters
    ----------
    bus : bus.node.Bus
    robot_id : str
    namespace : str
    period_s : float
        Re-send period of unchanged targets [s, stack clock].
    tolerance_rad : float
        Smallest change sent at once [rad].
    """

    def __init__(self, bus: Bus, robot_id: str, namespace: str = keys.DEFAULT_NAMESPACE,
                 period_s: float = 0.2, tolerance_rad: float = 1e-4) -> None:
        self.bus = bus
        self.robot_id = robot_id
        self.key = keys.robot_command(robot_id, namespace)
        self.period_s = float(period_s)
        self.tolerance_rad = float(tolerance_rad)
        self.sent = 0
        self._last: np.ndarray | None = None
        self._last_stamp = -math.inf
        self._lock = threading.Lock()

    def __call__(self, stamp_s: float, joints_rad: np.ndarray) -> None:
        joints = np.asarray(joints_rad, dtype=float)
        with self._lock:
            changed = self._last is None or self._last.shape != joints.shape or bool(
                np.max(np.abs(self._last - joints)) > self.tolerance_rad)
            if not changed and stamp_s - self._last_stamp < self.period_s - 1e-9:
                return
            self._last, self._last_stamp = joints.copy(), float(stamp_s)
            self.bus.publish(self.key, arm_command(max(float(stamp_s), 0.0), self.robot_id,
                                                   joints))
            self.sent += 1


def predict_state(state: schema.RobotState, age_s: float,
                  twist: tuple[float, float] | None = None) -> schema.RobotState:
    """The state ``age_s`` later: dead reckoning over the telemetry's age.

    Parameters
    ----------
    state : bus.schema.RobotState
        Telemetry, world frame W.
    age_s : float
        How far to extrapolate [s]; clipped to ``[0, MAX_PREDICTION_S]``.
    twist : tuple of float, optional
        A ground robot's ``(v [m/s], omega [rad/s])`` to dead-reckon with, along the unicycle's
        arc from the telemetry's heading (see :func:`ground_twist`). Without it the position
        moves at the measured velocity and the heading turns at the measured yaw rate.

    Returns
    -------
    bus.schema.RobotState
        Same stamp, robot, velocities and joints; position [m] and orientation extrapolated.
    """
    dt = min(max(float(age_s), 0.0), MAX_PREDICTION_S) if math.isfinite(age_s) else 0.0
    if dt == 0.0:
        return state
    x, y, z, w = (float(v) for v in state.quaternion_xyzw)
    if twist is not None:
        speed, omega_z = (float(v) for v in twist)
        heading = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        mean = heading + 0.5 * omega_z * dt  # the mean heading over the arc
        displacement = speed * dt * np.array([math.cos(mean), math.sin(mean), 0.0])
    else:
        omega_z = float(state.angular_velocity_rad_s[2])
        displacement = dt * np.asarray(state.velocity_m_s, dtype=float)
    # q' = R_z(turn) q: the world-frame heading increment applied on the left.
    half = 0.5 * omega_z * dt
    c, s = math.cos(half), math.sin(half)
    quaternion = np.array([c * x - s * y, c * y + s * x, c * z + s * w, c * w - s * z])
    return schema.RobotState(state.stamp, state.robot_id, state.position_m + displacement,
                             quaternion / np.linalg.norm(quaternion), state.velocity_m_s,
                             state.angular_velocity_rad_s, state.joint_positions_rad)


def _slower(measured: float, commanded: float) -> float:
    """The slower of two rates of the same sign; zero when they disagree in sign."""
    if measured * commanded <= 0.0:
        return 0.0
    return math.copysign(min(abs(measured), abs(commanded)), measured)


def ground_twist(state: schema.RobotState, commanded: tuple[float, float]) -> tuple[float, float]:
    """The twist a ground robot keeps over the telemetry's age, for :func:`predict_state`.

    Per component the slower of the measured and the commanded rate (zero if their signs
    differ): a robot slows down much faster than it speeds up (a stop is nearly at once, the
    firmware's deceleration is steep), so a stop or a turn just commanded shows before the
    telemetry has it, while a commanded speed-up, or a speed the robot cannot reach, never
    makes the estimate run ahead of the robot.

    Parameters
    ----------
    state : bus.schema.RobotState
        Telemetry; its velocity is along the heading.
    commanded : tuple of float
        The last ``(v [m/s], omega [rad/s])`` sent.

    Returns
    -------
    tuple of float
        ``(v [m/s], omega [rad/s])``.
    """
    x, y, z, w = (float(v) for v in state.quaternion_xyzw)
    heading = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    velocity = np.asarray(state.velocity_m_s, dtype=float)
    speed = float(velocity[0] * math.cos(heading) + velocity[1] * math.sin(heading))
    return (_slower(speed, commanded[0]),
            _slower(float(state.angular_velocity_rad_s[2]), commanded[1]))


def _run_blocking(call: Callable[[], Any], stop: threading.Event, tick: Callable[[], None],
                  tick_period_s: float = 0.5) -> tuple[bool, BaseException | None]:
    """Run a blocking driver call in a daemon thread; ``tick()`` every ``tick_period_s``.

    Returns
    -------
    done : bool
        False if ``stop`` was set first (the call is abandoned; its thread ends with the
        process).
    error : BaseException or None
        What the call raised.
    """
    outcome: dict[str, BaseException | None] = {"error": None}

    def target() -> None:
        try:
            call()
        except BaseException as error:  # noqa: BLE001 - handed to the caller
            outcome["error"] = error

    thread = threading.Thread(target=target, name="driver-call", daemon=True)
    thread.start()
    next_tick = time.monotonic() + tick_period_s
    while thread.is_alive():
        if stop.wait(0.02):
            return False, None
        if time.monotonic() >= next_tick:
            tick()
            next_tick += tick_period_s
    return True, outcome["error"]


class DrivenAgentNode:
    """Wire an :class:`Agent` and a robot-protocol driver to a bus (see the module docstring).

    Parameters
    ----------
    bus : bus.node.Bus
    agent : agents.agent.Agent
    make_driver : callable
        ``make_driver() -> Driver``: a new, unstarted driver for the agent's robot (called again
        after a failed start: a Pioneer driver cannot be started twice).
    namespace : str
        Key namespace.
    mission_id : str
        Whose ``mission/<id>/status`` ends the mission (then the driver finishes).
    viz : viz.Viz, optional
    state_timeout_wall_s : float
        Wall time without a clock tick after which the clock is run on by the wall clock [s].
    start_retry_wall_s : float
        Pause between two start attempts [s].
    """

    def __init__(
        self,
        bus: Bus,
        agent: Agent,
        make_driver: Callable[[], Driver],
        namespace: str = keys.DEFAULT_NAMESPACE,
        mission_id: str = "main",
        viz: Viz | None = None,
        state_timeout_wall_s: float = 2.0,
        start_retry_wall_s: float = 1.0,
    ) -> None:
        self.bus = bus
        self.agent = agent
        self.robot_id = agent.settings.robot_id
        self._make_driver = make_driver
        self.driver = self._new_driver()
        self.viz = viz if viz is not None else Viz.disabled()
        self.heartbeat_key = keys.robot_heartbeat(self.robot_id, namespace)
        self.state_timeout_wall_s = float(state_timeout_wall_s)
        self.start_retry_wall_s = float(start_retry_wall_s)
        self._lock = threading.Lock()  # the agent, the clock and the mission state
        self._clock_stamp = 0.0
        self._clock_wall = time.monotonic()
        self._clock_samples: deque[tuple[float, float]] = deque(maxlen=256)
        self._clock_rate = 1.0
        self._mission_state: str | None = None
        self._tracked = False
        self._twist = (0.0, 0.0)  # the ground robot's last commanded (v, omega)
        self._failsafe_landing = False
        self._link_reason = ""
        self._fault_reason = ""  # why the driver keeps the robot stopped (a stall), if it does
        self._status = "starting"
        self._reason = f"starting the {self.driver.name} driver"
        self._event_counts: dict[str, int] = {}
        self._last_event: DriverEvent | None = None
        self._viz_status = ""
        self._next_idle_heartbeat = 0.0
        self.commands_sent = 0
        self.driver_errors = 0
        self.start_attempts = 0
        self.finished = ""
        bus.subscribe(keys.robot_trajectory(self.robot_id, namespace), self._on_trajectory,
                      schema.Trajectory)
        bus.subscribe(keys.wildcard("planner", "heartbeat", namespace), self._on_planner,
                      schema.Heartbeat)
        bus.subscribe(keys.clock(namespace), self._on_clock, schema.Clock)
        bus.subscribe(keys.mission_status(mission_id, namespace), self._on_mission,
                      schema.MissionStatus)

    def _new_driver(self) -> Driver:
        driver = self._make_driver()
        if driver.robot_id != self.robot_id:
            raise ValueError(f"driver is for {driver.robot_id!r}, agent for {self.robot_id!r}")
        return driver

    # ------------------------------------------------------------ callbacks
    def _on_trajectory(self, trajectory: schema.Trajectory) -> None:
        offer_trajectory(self.agent, self._lock, self.viz, trajectory)

    def _on_planner(self, heartbeat: schema.Heartbeat) -> None:
        with self._lock:
            self.agent.on_planner_heartbeat(heartbeat)

    def _on_clock(self, clock: schema.Clock) -> None:
        wall = time.monotonic()
        with self._lock:
            # back, or too far ahead: refused and counted (a stamp jump), by the agent's own
            # check, which is the one a sim-driven agent applies to its states
            if not self.agent.accept_clock(clock.sim_time_s):
                jumps = self.agent.stamp_jumps
                if jumps == 1 or jumps % 1000 == 0:
                    logger.warning("%s: clock tick stamped %.3f s refused (%d so far): the "
                                   "last accepted one is %.3f s", self.robot_id,
                                   clock.sim_time_s, jumps, self._clock_stamp)
                return
            self._clock_stamp = max(self._clock_stamp, clock.sim_time_s)  # (within 1e-9)
            self._clock_wall = wall
            samples = self._clock_samples
            samples.append((wall, clock.sim_time_s))
            while len(samples) > 2 and wall - samples[0][0] > 1.0:
                samples.popleft()
            span_wall = wall - samples[0][0]
            if span_wall > 0.2:  # the clock's rate: sim seconds per wall second
                self._clock_rate = min(max((clock.sim_time_s - samples[0][1]) / span_wall, 0.0),
                                       100.0)

    def _on_mission(self, status: schema.MissionStatus) -> None:
        if status.state in _TERMINAL:
            with self._lock:
                if self._mission_state is None:
                    self._mission_state = status.state

    # ------------------------------------------------------------ clock and reports
    def now(self) -> float:
        """The agent's time [s]: the newest stack clock stamp, run on by the wall clock once
        the clock has been silent for longer than ``state_timeout_wall_s``."""
        with self._lock:
            silent = time.monotonic() - self._clock_wall
            return self._clock_stamp + max(silent - self.state_timeout_wall_s, 0.0)

    def telemetry_lag(self) -> float:
        """How far the telemetry is behind the agent's time [s, stack clock]: the wall time
        from its arrival to the newest clock tick's, times the clock's rate (0 if newer)."""
        age_wall = float(getattr(self.driver, "telemetry_age_s", 0.0))
        with self._lock:
            since_tick = time.monotonic() - self._clock_wall
            rate = self._clock_rate
        if not math.isfinite(age_wall):
            return 0.0
        return max(age_wall - since_tick, 0.0) * rate

    @property
    def clock_rate(self) -> float:
        """Measured rate of the stack clock [sim s per wall s] (1 until measured)."""
        with self._lock:
            return self._clock_rate

    def clock_silent(self) -> bool:
        """Whether the stack clock has been silent for longer than ``state_timeout_wall_s``."""
        with self._lock:
            return time.monotonic() - self._clock_wall > self.state_timeout_wall_s

    def driver_detail(self) -> DriverDetail:
        """What the heartbeats say about the driver (:class:`bus.reports.DriverDetail`)."""
        driver = self.driver
        flies = hasattr(driver, "flight_mode")
        return DriverDetail(
            name=driver.name, url=getattr(driver, "url", None),
            link_ok=bool(getattr(driver, "link_ok", False)),
            events=dict(self._event_counts),
            last_event=self._last_event,
            failsafe_landing=self._failsafe_landing, finished=self.finished or None,
            mode=driver.flight_mode if flies else None,
            armed=bool(driver.armed) if flies else None)

    def _heartbeat(self, now: float, status: str | None = None, reason: str | None = None,
                   driver_event: DriverEvent | None = None) -> None:
        with self._lock:
            base = self.agent.heartbeat(now, self.bus.dropped)
        try:
            detail = AgentDetail.from_json(base.detail)
        except schema.MessageError as error:  # a bug of the agent's; the heartbeat still goes
            logger.warning("%s: heartbeat detail: %s", self.robot_id, error)
            detail = AgentDetail(reason=self.agent.reason)
        status = status or (base.status if self.agent.status != "starting" else self._status)
        detail = replace(
            detail, reason=detail.reason if reason is None else reason,
            driver=self.driver_detail(),
            driver_event=driver_event)
        self.bus.publish(self.heartbeat_key, schema.Heartbeat(
            max(now, 0.0), self.robot_id, status, detail.to_json()))
        if status != self._viz_status:
            self._viz_status = status
            self.viz.set_time(max(now, 0.0))
            self.viz.text(f"{self.robot_id}: {status} ({detail.reason})",
                          entity=f"agents/{self.robot_id}/log",
                          level="INFO" if status == "ok" else "WARN")

    def _report_events(self, now: float) -> None:
        pop = getattr(self.driver, "pop_events", None)
        for event in (pop() if pop is not None else []):
            kind = str(event.get("kind", "unknown"))
            self._event_counts[kind] = self._event_counts.get(kind, 0) + 1
            self._last_event = DriverEvent(kind=kind, reason=str(event.get("reason", "")),
                                           stamp=round(now, 6))
            logger.warning("%s: driver event %s: %s", self.robot_id, kind,
                           event.get("reason", ""))
            status = "stale" if kind == "link_lost" else None
            self._heartbeat(now, status, driver_event=self._last_event)

    # ------------------------------------------------------------ sending
    def _refused(self, what: str, problem: DriverError) -> None:
        self.driver_errors += 1
        if self.driver_errors == 1 or self.driver_errors % 100 == 0:  # not 100 lines a second
            logger.warning("%s: %s refused (%d so far): %s", self.robot_id, what,
                           self.driver_errors, problem)

    def _send(self, command: schema.Command) -> bool:
        try:
            self.driver.send(command)
        except DriverError as problem:
            self._refused(f"{command.kind} set-point", problem)
            return False
        self.commands_sent += 1
        return True

    def _hold(self, now: float, pose_command: schema.Command | None) -> None:
        """Hold: PX4 holds the latched pose and lands after ``hold_then_land_s``; else stop."""
        self._twist = (0.0, 0.0)
        hold_then_land = getattr(self.driver, "hold_then_land", None)
        if hold_then_land is not None:
            try:
                if hold_then_land(now) == "landing" and not self._failsafe_landing:
                    self._failsafe_landing = True
                    logger.warning("%s: failsafe landing", self.robot_id)
                    self._heartbeat(now, "holding", _FAILSAFE_LANDING)
            except DriverError as problem:
                self._refused("hold", problem)
        elif pose_command is not None:
            self._send(pose_command)

    # ------------------------------------------------------------ the loop
    def _tick(self) -> None:
        now = self.now()
        self._report_events(now)
        if self._failsafe_landing:
            self._heartbeat_every(now, "holding", _FAILSAFE_LANDING)
            return
        state = self.driver.latest_state(now)
        if state is None:
            reason = f"no telemetry from the {self.driver.name} driver (link lost)"
            lost_now = reason != self._link_reason
            if lost_now:
                self._link_reason = reason
                self._heartbeat(now, "stale", reason)
            with self._lock:
                hold = self.agent.hold
            # PX4: hold the latched pose (and land if it lasts); a Pioneer is told to stop once,
            # its own watchdog stops it if that does not get through.
            if lost_now or hasattr(self.driver, "hold_then_land"):
                self._hold(now, None if hold is None else hold_command(now, self.robot_id, hold))
            return
        self._link_reason = ""
        age = self.telemetry_lag()
        with self._lock:
            twist = ground_twist(state, self._twist) if self.agent.kind == "ground" else None
            measured = (state.stamp - age, state.position_m.tolist())
            state = predict_state(state, age, twist)
            # stamped by its clock; the tracking error taken at the telemetry's own time
            step = self.agent.on_state(state, check_stamp=False, measured=measured)
            status, reason = self.agent.status, self.agent.reason
            error = self.agent.tracking_error_m
        silent = self.clock_silent()
        fault = getattr(self.driver, "fault", None)  # the driver stops the robot (a stall...)
        fault_reason = (f"the {self.driver.name} driver keeps the robot stopped: {fault}"
                        if fault is not None and status == "ok" else "")
        if fault_reason:
            status, reason = "holding", fault_reason  # set-points go on; the driver zeroes them
        announce = step.heartbeat is not None
        if fault_reason != self._fault_reason:  # announced when it starts and when it ends
            self._fault_reason = fault_reason
            announce = True
        if status == "ok" and not silent:
            self._tracked = True
            if step.arm is not None and hasattr(self.driver, "send_arm"):
                self.driver.send_arm(step.arm.stamp, step.arm.values)  # its own bus (arm_link)
            if self._send(step.command) and step.kind == "velocity":
                self._twist = (float(step.values[0]), float(step.values[1]))
        elif self._tracked and (silent or any(text in reason for text in _FAILSAFE_REASONS)):
            self._hold(now, step.command)
        else:
            self._send(step.command)  # before the mission: the agent's own hold
            self._twist = (0.0, 0.0)
        if announce:
            if silent:
                self._heartbeat(now, "stale", "the stack clock is silent (sim or mocap gone)")
            elif fault_reason:
                self._heartbeat(now, "holding", fault_reason)
            else:
                self._heartbeat(now)
        if self.viz.enabled:
            self.viz.set_time(now)
            self.viz.scalar(f"agents/{self.robot_id}/tracking_error_m", error)

    def _heartbeat_every(self, now: float, status: str, reason: str,
                         period_wall_s: float = 0.5) -> None:
        wall = time.monotonic()
        if wall >= self._next_idle_heartbeat:
            self._next_idle_heartbeat = wall + period_wall_s
            self._heartbeat(now, status, reason)

    def _start(self, stop: threading.Event) -> bool:
        """Start the driver, retrying with a fresh one; False if stopped first."""
        while not stop.is_set():
            self.start_attempts += 1
            url = getattr(self.driver, "url", "")
            self._status, self._reason = "starting", f"starting the {self.driver.name} driver " \
                                                     f"at {url}"
            self._heartbeat(self.now(), self._status, self._reason)
            done, error = _run_blocking(
                self.driver.start, stop,
                lambda: self._heartbeat(self.now(), self._status, self._reason))
            if not done:
                return False
            if error is None:
                logger.info("%s: %s driver started at %s", self.robot_id, self.driver.name, url)
                return True
            if not isinstance(error, DriverError | OSError):
                raise error
            self._report_events(self.now())
            self._status, self._reason = "error", f"driver start failed: {error}"
            logger.warning("%s: %s; retrying in %.1f s", self.robot_id, self._reason,
                           self.start_retry_wall_s)
            self._heartbeat(self.now(), self._status, self._reason)
            self.driver.close()
            if stop.wait(self.start_retry_wall_s):
                return False
            self.driver = self._new_driver()
        return False

    def _finish(self, stop: threading.Event, mission: str) -> None:
        reason = f"mission {mission}: finishing the {self.driver.name} driver"
        self._heartbeat(self.now(), "holding", reason)
        done, error = _run_blocking(self.driver.finish, stop,
                                    lambda: self._heartbeat(self.now(), "holding", reason))
        if not done:
            self.finished = "interrupted"
        elif error is not None:
            self.finished = f"failed: {error}"
            logger.warning("%s: driver finish failed: %s", self.robot_id, error)
        else:
            self.finished = "landed and disarmed" if self.driver.name == "px4" else "stopped"
            logger.info("%s: driver finished (%s)", self.robot_id, self.finished)
        self._report_events(self.now())
        self._heartbeat(self.now(), "holding", f"mission {mission}: driver {self.finished}")

    def run(self, stop: threading.Event) -> dict[str, Any]:
        """Start the driver, run the control loop until the mission ends, finish the driver,
        idle until ``stop``; returns a small report."""
        period = 1.0 / self.agent.settings.control_hz
        if self._start(stop):
            next_tick = time.monotonic()
            while not stop.is_set():
                with self._lock:
                    mission = self._mission_state
                if mission is not None:
                    self._finish(stop, mission)
                    break
                self._tick()
                next_tick += period
                delay = next_tick - time.monotonic()
                if delay < -period:
                    next_tick = time.monotonic()  # fell behind: no burst of catch-up ticks
                stop.wait(max(delay, 0.0))
        while not stop.is_set():
            self._heartbeat_every(self.now(), "holding" if self.finished else self._status,
                                  f"mission over: driver {self.finished}" if self.finished
                                  else self._reason)
            stop.wait(0.1)
        self._heartbeat(self.now(), "stopping", "stopped")
        self.driver.close()
        return {
            "robot": self.robot_id,
            "driver": self.driver.name,
            "status": self.agent.status,
            "commands_sent": self.commands_sent,
            "driver_errors": self.driver_errors,
            "driver_events": dict(self._event_counts),
            "start_attempts": self.start_attempts,
            "finished": self.finished or None,
            "rejected": self.agent.rejected,
            "dropped": self.bus.dropped,
            "max_tracking_error_m": (None if math.isinf(self.agent.max_tracking_error_m)
                                     else self.agent.max_tracking_error_m),
        }
