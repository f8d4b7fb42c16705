"""What one robot's agent decides, as a pure state machine (no Zenoh, no clock of its own).

The agent runs on *sim time*: every ground-truth state it receives is stamped with the
simulation (or mocap) time, and every decision uses that stamp, never the wall clock. For each
state it returns exactly one set-point command (so a simulator in lockstep gets one answer per
control step), stamped with the state's time:

- ``ok``: tracking. A new set-point is computed at the control rate (``control_hz``); states in
  between are answered with the held set-point.
- ``holding``: the planner's heartbeat is stale (older than ``planner_timeout_s`` of sim time,
  or its status is not ``ok``), there is no trajectory yet, or the trajectory ended more than
  ``trajectory_timeout_s`` ago. The pose at the moment holding began is latched and held:
  aerial robots hover there, ground robots stop. Tracking resumes only on a trajectory planned
  *after* holding began, with the planner alive again (never back onto the stale plan).

A state whose stamp jumps (before the newest accepted state, or more than ``max_stamp_jump_s``
after it) is not believed: the agent's time stays, and the state is answered with a hold at
the last accepted pose, stamped with the state's time (status ``holding``, as for any other
doubt; tracking resumes as after any hold).

Heartbeats say which, and why, as compact JSON in their ``detail``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from agents.controllers import (
    AerialSetpointController,
    GroundPIController,
    GroundPIGains,
    TrajectoryBuffer,
)
from bus import schema
from bus.frames import yaw_from_quaternion_xyzw
from bus.reports import AgentDetail
from bus.robots import GROUND_STATE_NAMES, robot_kind_of
from bus.validation import positive_number
from drivers.base import HoldSetpoint, arm_command

__all__ = ["ROBOT_KINDS", "AgentSettings", "AgentStep", "Agent"]

ROBOT_KINDS = ("auto", "aerial", "ground")


@dataclass(frozen=True)
class AgentSettings:
    """Settings of one agent.

    Attributes
    ----------
    robot_id : str
        The robot (a valid key chunk).
    kind : str
        ``"aerial"``, ``"ground"`` or ``"auto"`` (from the trajectory's variable names).
    control_hz : float
        Rate of new set-points [Hz, sim time].
    planner_timeout_s : float
        The planner is stale when its newest heartbeat is older than this [s, sim time].
    trajectory_timeout_s : float
        Hold when the trajectory ended more than this ago [s, sim time].
    heartbeat_period_s : float
        Period of routine heartbeats [s, sim time] (status changes are sent at once).
    ground_gains : GroundPIGains
    aerial_lookahead_s : float
        See :class:`agents.controllers.AerialSetpointController`.
    max_future_s : float
        A trajectory or planner heartbeat stamped more than this ahead of the newest state is
        not believed [s, sim time]: the newest stamp wins, so one from the future (forged, or
        from a clock that jumped) would otherwise shut out every later plan.
    max_stamp_jump_s : float
        A state stamped before the newest accepted state, or more than this after it, is
        refused [s, sim time]: the agent's time does not follow it (else one forged or broken
        stamp would move the agent's clock, and with it what :attr:`max_future_s` lets in),
        the state is answered with a hold at the last accepted pose, and the refusal is
        counted (``stamp_jumps`` in the heartbeat's detail). Sim time advances one mocap
        period per state (0.01 s at 100 Hz; at most 1 s, since ``mocap_hz`` is a whole
        number of Hz), and not at all while the sim is paused or waits in lockstep, so the
        default 1.0 s never trips in a lockstep or real-time run: it would take 100 states
        in a row lost at 100 Hz. The first state is always accepted (an agent may start
        mid-run). A driven agent applies the same bound to the stack clock it follows
        (:class:`agents.driven.DrivenAgentNode`).
    """

    robot_id: str
    kind: str = "auto"
    control_hz: float = 100.0
    planner_timeout_s: float = 0.1
    trajectory_timeout_s: float = 1.0
    heartbeat_period_s: float = 0.1
    ground_gains: GroundPIGains = field(default_factory=GroundPIGains)
    aerial_lookahead_s: float = 0.0
    max_future_s: float = 1.0
    max_stamp_jump_s: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.robot_id, str) or not self.robot_id:
            raise ValueError(f"AgentSettings.robot_id: must be a non-empty str, "
                             f"got {self.robot_id!r}")
        if self.kind not in ROBOT_KINDS:
            raise ValueError(f"AgentSettings.kind: must be one of {list(ROBOT_KINDS)}, "
                             f"got {self.kind!r}")
        for name in ("control_hz", "planner_timeout_s", "trajectory_timeout_s",
                     "heartbeat_period_s", "max_future_s", "max_stamp_jump_s"):
            positive_number(getattr(self, name), f"AgentSettings.{name}")


@dataclass(eq=False)
class AgentStep:
    """The agent's answer to one state.

    The set-point is kept as plain floats (``kind``, ``values``): the node's flat path encodes
    them without building a message (:meth:`drivers.base.Driver.send_values`);
    :attr:`command` is the same set-point as a :class:`bus.schema.Command`.

    Attributes
    ----------
    stamp : float
        The state's time [s, sim time]: the command's stamp.
    robot_id : str
    kind : str
        ``"position"``, ``"velocity"`` or ``"hold"`` (layouts in :mod:`bus.commands`).
    values : list of float
        The set-point's values in that layout (the agent's own list: read it, never change
        it).
    heartbeat : bus.schema.Heartbeat or None
        A heartbeat to publish now (status change or routine), else None.
    arm : bus.schema.Command or None
        An ``"arm"`` command with the arm joint targets of a ground robot whose trajectory
        carries them (:data:`agents.controllers.GROUND_ARM_STATE_NAMES`), at the control rate
        while tracking; None otherwise (holding leaves the arm at its last target).
    """

    stamp: float
    robot_id: str
    kind: str
    values: list[float]
    heartbeat: schema.Heartbeat | None
    arm: schema.Command | None = None

    @functools.cached_property
    def command(self) -> schema.Command:
        """The set-point for the driver, stamped with the state's time (validated: a value
        that is not finite raises ``MessageError``); built on first use."""
        return schema.Command(self.stamp, self.robot_id, self.kind,
                              np.array(self.values, dtype=float))


class Agent:
    """Track the planner's trajectory for one robot; hold when anything goes stale.

    Parameters
    ----------
    settings : AgentSettings
    """

    def __init__(self, settings: AgentSettings) -> None:
        self.settings = settings
        self.buffer = TrajectoryBuffer(settings.robot_id)
        self.kind: str | None = None if settings.kind == "auto" else settings.kind
        self.ground = GroundPIController(settings.ground_gains)
        self.aerial = AerialSetpointController(settings.aerial_lookahead_s)
        self.status = "starting"
        self.reason = "no state yet"
        self.planner_stamp = -math.inf
        self.planner_status = ""
        self.hold: HoldSetpoint | None = None
        self._hold_values: list[float] = []  # the hold's command values [x, y, z, yaw]
        self.hold_since_s = -math.inf
        self.rejected = 0
        self.future_stamps = 0
        self.stamp_jumps = 0  # states (or clock ticks) refused for a jump in their stamps
        self.now_s = 0.0  # the newest state's stamp (sim time starts at 0)
        # the newest accepted state: (stamp [s], position [m], quaternion xyzw)
        self._last_state: tuple[float, Sequence[float], Sequence[float]] | None = None
        # the stamps a state may have to be accepted (any, before the first)
        self._stamp_low, self._stamp_high = -math.inf, math.inf
        self._clock_low, self._clock_high = -math.inf, math.inf  # the same, of the clock
        self._early: schema.Trajectory | None = None  # ahead of the states, offered later
        self.tracking_error_m = 0.0
        self.max_tracking_error_m = 0.0
        self._setpoint: tuple[str, list[float]] | None = None  # the held set-point
        self._arm_command: schema.Command | None = None
        self._last_control_s = -math.inf
        self._next_heartbeat_s = -math.inf

    # ------------------------------------------------------------ inputs
    def on_trajectory(self, trajectory: schema.Trajectory) -> bool:
        """Offer a trajectory; returns whether it is now the one tracked.

        A trajectory for another robot, or whose variables do not fit the robot kind, is
        refused and counted in :attr:`rejected` (never raises).
        """
        try:
            kind = robot_kind_of(trajectory.state_names)
        except ValueError:
            self.rejected += 1
            return False
        if trajectory.robot_id != self.settings.robot_id or (
                self.kind is not None and kind != self.kind):
            self.rejected += 1
            return False
        if self.kind is None:
            self.kind = kind
        if trajectory.stamp > self.now_s + self.settings.max_future_s:
            # from the future: kept aside and offered once the states catch up (a restarted
            # agent may see a plan before its first state); a forged one never catches up
            self.future_stamps += 1
            if self._early is None or trajectory.stamp >= self._early.stamp:
                self._early = trajectory
            return False
        return self.buffer.offer(trajectory)

    def on_planner_heartbeat(self, heartbeat: schema.Heartbeat) -> None:
        """Note the planner's liveness (the newest stamp wins, if it is not from the future)."""
        self.on_planner_status(heartbeat.stamp, heartbeat.status)

    def on_planner_status(self, stamp: float, status: str) -> None:
        """:meth:`on_planner_heartbeat` of a heartbeat's ``stamp`` [s, sim time] and
        ``status``."""
        if stamp > self.now_s + self.settings.max_future_s:
            self.future_stamps += 1
            return
        if stamp >= self.planner_stamp:
            self.planner_stamp = stamp
            self.planner_status = status

    def accept_clock(self, stamp: float) -> bool:
        """Whether a tick of the clock the agent follows (stamped ``stamp``) is believed: not
        before the newest accepted tick, not more than ``max_stamp_jump_s`` after it (the
        first is always accepted); a refusal is counted in :attr:`stamp_jumps`. For a node
        whose time is a clock rather than the states (:class:`agents.driven.DrivenAgentNode`).
        """
        if not self._clock_low <= stamp <= self._clock_high:
            self.stamp_jumps += 1
            return False
        self._clock_low = max(self._clock_low, stamp - 1e-9)
        self._clock_high = stamp + self.settings.max_stamp_jump_s + 1e-9
        return True

    # ------------------------------------------------------------ decision
    def planner_fresh(self, now_s: float) -> bool:
        """Whether the newest planner heartbeat is within ``planner_timeout_s`` of ``now_s``."""
        return now_s - self.planner_stamp <= self.settings.planner_timeout_s + 1e-9

    def _tracking_allowed(self, now_s: float) -> tuple[bool, str]:
        timeout = self.settings.planner_timeout_s
        if self.planner_stamp == -math.inf:
            return False, "waiting for the planner"
        if now_s - self.planner_stamp > timeout + 1e-9:
            return False, (f"planner heartbeat stale: last at {self.planner_stamp:.3f} s, "
                           f"now {now_s:.3f} s")
        if self.planner_status != "ok":
            return False, f"planner status {self.planner_status!r}"
        trajectory = self.buffer.trajectory
        if trajectory is None:
            return False, "no trajectory yet"
        if self.hold is not None and trajectory.stamp < self.hold_since_s:
            return False, "waiting for a trajectory planned after the hold"
        if now_s > self.buffer.end_time_s + self.settings.trajectory_timeout_s:
            return False, f"trajectory ended at {self.buffer.end_time_s:.3f} s"
        return True, "tracking"

    def on_state(self, state: schema.RobotState, dropped: int = 0,
                 check_stamp: bool = True,
                 measured: tuple[float, list[float]] | None = None) -> AgentStep:
        """Answer one ground-truth state with a set-point (and maybe a heartbeat).

        Parameters
        ----------
        state : bus.schema.RobotState
            Must be this robot's (others raise ``ValueError``).
        dropped : int
            Messages the node's bus dropped so far, reported in the heartbeat's detail.
        check_stamp : bool
            Refuse a state whose stamp jumps (see ``AgentSettings.max_stamp_jump_s``): it is
            answered with a hold and moves nothing. False for a node that stamps the states
            itself, with a clock it checks (:meth:`accept_clock`).
        measured : tuple of (float, list of float), optional
            ``(time [s], position [m, world frame W])`` of the telemetry that ``state`` was
            predicted from (a driven agent dead-reckons its telemetry over its age). The
            tracking error is taken there, against the reference at that time: the robot's
            deviation, not the prediction's error, which scheduling jitter inflates. Without
            it, ``state`` is the measurement.
        """
        if state.robot_id != self.settings.robot_id:
            raise ValueError(f"state of robot {state.robot_id!r} sent to agent "
                             f"{self.settings.robot_id!r}")
        return self.on_state_values(state.stamp, state.position_m.tolist(),
                                    state.quaternion_xyzw.tolist(), dropped, check_stamp,
                                    measured)

    def on_state_values(self, stamp: float, position_m: Sequence[float],
                        quaternion_xyzw: Sequence[float], dropped: int = 0,
                        check_stamp: bool = True,
                        measured: tuple[float, list[float]] | None = None) -> AgentStep:
        """:meth:`on_state` on this robot's state as plain floats: its ``stamp`` [s, sim
        time], ``position_m`` (3 floats, world frame W [m]) and ``quaternion_xyzw`` (4 floats,
        a unit quaternion), as a validated ``RobotState`` carries them (the node's flat path,
        :meth:`bus.node.Bus.subscribe_flat`: no array is built). Bit for bit the same answer.
        """
        now = stamp
        if check_stamp:
            if not self._stamp_low <= now <= self._stamp_high:
                return self._refuse(stamp, position_m, quaternion_xyzw, dropped)
            self._stamp_low = max(self._stamp_low, now - 1e-9)
            self._stamp_high = now + self.settings.max_stamp_jump_s + 1e-9
        self._last_state = (stamp, position_m, quaternion_xyzw)
        self.now_s = max(self.now_s, now)
        early = self._early
        if early is not None and early.stamp <= self.now_s + self.settings.max_future_s:
            self._early = None
            self.buffer.offer(early)
        yaw = yaw_from_quaternion_xyzw(quaternion_xyzw)
        allowed, reason = self._tracking_allowed(now)
        previous = self.status
        if not allowed:
            if self.hold is None:
                self._start_hold(position_m, yaw, now)
            kind, values = "hold", self._hold_values
            self.status = "holding"
            self._setpoint = None
        else:
            if self.hold is not None:
                self.hold = None
                self.ground.reset()
                self._last_control_s = -math.inf
            kind, values = self._track(position_m, yaw, now, measured)
            self.status = "ok"
        self.reason = reason
        heartbeat = None
        if self.status != previous or now >= self._next_heartbeat_s:
            heartbeat = self.heartbeat(now, dropped)
            self._next_heartbeat_s = now + self.settings.heartbeat_period_s
        arm, self._arm_command = self._arm_command, None
        return AgentStep(now, self.settings.robot_id, kind, values, heartbeat,
                         arm if self.status == "ok" else None)

    def _start_hold(self, position_m: Sequence[float], yaw: float, since_s: float) -> None:
        """Latch the pose to hold (validated: a value that is not finite raises)."""
        self.hold = HoldSetpoint(np.array(position_m, dtype=float), yaw)
        self.hold_since_s = since_s
        self._hold_values = [*self.hold.position_m.tolist(), self.hold.yaw_rad]

    def _refuse(self, stamp: float, position_m: Sequence[float],
                quaternion_xyzw: Sequence[float],
                dropped: int) -> AgentStep:
        """A state whose stamp jumped: hold at the newest accepted state's pose (answered at
        the state's stamp, which a lockstep sim waits for; a sim refuses a future one, and an
        old one loses to the newer commands); the agent's time stays where it was."""
        self.stamp_jumps += 1
        accepted = self._last_state
        last = accepted[0] if accepted is not None else self.now_s
        if self.hold is None:
            _, position, quaternion = (accepted if accepted is not None
                                       else (stamp, position_m, quaternion_xyzw))
            self._start_hold(position, yaw_from_quaternion_xyzw(quaternion), last)
        if stamp < last:
            self.reason = (f"state stamped {stamp:.3f} s refused: before the last "
                           f"accepted one ({last:.3f} s)")
        else:
            self.reason = (f"state stamped {stamp:.3f} s refused: more than "
                           f"{self.settings.max_stamp_jump_s:g} s after the last accepted one "
                           f"({last:.3f} s)")
        previous, self.status = self.status, "holding"
        self._setpoint = None
        self._arm_command = None
        heartbeat = None
        every = max(1, round(self.settings.heartbeat_period_s * self.settings.control_hz))
        if previous != "holding" or (self.stamp_jumps - 1) % every == 0:
            heartbeat = self.heartbeat(last, dropped)  # stamped with the agent's own time
        return AgentStep(stamp, self.settings.robot_id, "hold", self._hold_values, heartbeat)

    def _track(self, position_m: Sequence[float], yaw: float, now: float,
               measured: tuple[float, list[float]] | None = None
               ) -> tuple[str, list[float]]:
        positions, velocities = self.buffer.rows(now)  # sample()'s values, as floats
        count = 3 if self.kind == "aerial" else 2
        if measured is None:
            wanted_positions, actual_positions = positions, position_m
        else:
            wanted_positions, actual_positions = self.buffer.rows(measured[0])[0], measured[1]
        self.tracking_error_m = math.hypot(*(
            wanted - actual for wanted, actual in zip(wanted_positions[:count],
                                                      actual_positions[:count], strict=True)))
        self.max_tracking_error_m = max(self.max_tracking_error_m, self.tracking_error_m)
        period = 1.0 / self.settings.control_hz
        due = now - self._last_control_s >= period - 1e-9
        if not due and self._setpoint is not None:
            return self._setpoint
        dt = 0.0 if self._last_control_s == -math.inf else now - self._last_control_s
        self._last_control_s = now
        if self.kind == "aerial":
            setpoint = ("position", self.aerial.update_values(self.buffer, now))
        else:
            x, y = position_m[:2]
            twist = self.ground.update_values(positions, velocities, x, y, yaw, dt)
            setpoint = ("velocity", [twist.linear_m_s, twist.angular_rad_s])
            if len(positions) > len(GROUND_STATE_NAMES):
                self._arm_command = arm_command(now, self.settings.robot_id,
                                                positions[len(GROUND_STATE_NAMES):])
        self._setpoint = setpoint
        return setpoint

    def heartbeat(self, now_s: float, dropped: int = 0) -> schema.Heartbeat:
        """The agent's heartbeat now: status and a JSON detail (reason, plan, errors)."""
        trajectory = self.buffer.trajectory
        detail = AgentDetail.json_of(  # the text of AgentDetail(...).to_json(), cheaper
            reason=self.reason,
            plan_id=None if trajectory is None else trajectory.plan_id,
            plan_stamp=None if trajectory is None else trajectory.stamp,
            phase=None if trajectory is None else trajectory.phase,
            tracking_error_m=round(self.tracking_error_m, 6),
            max_tracking_error_m=round(self.max_tracking_error_m, 6),
            hold_since_s=None if self.hold is None else self.hold_since_s,
            rejected=self.rejected,
            future_stamps=self.future_stamps,
            dropped=dropped,
            stamp_jumps=self.stamp_jumps,
        )
        return schema.Heartbeat(max(now_s, 0.0), self.settings.robot_id, self.status, detail)
