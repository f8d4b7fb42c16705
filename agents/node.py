"""The agent process: one robot's :class:`agents.agent.Agent` on the bus, with its driver.

Inputs (keys of :mod:`bus.keys`): ``robot/<id>/state`` (ground truth, mocap-like),
``robot/<id>/trajectory`` (from the planner), ``planner/*/heartbeat``.
Outputs: ``robot/<id>/command`` (through the driver), ``robot/<id>/heartbeat``.

Every state is answered by one command at once, inside the subscriber callback, so that a
simulator in lockstep waits one bus round trip per step. Everything the node publishes goes
through one lock: zenoh-python publishers must not be used by two threads at once (the
callback thread and the node's own loop both publish heartbeats and holds).

Planner heartbeats have no thread of their own: they wait in a ring (the newest 256,
:meth:`bus.node.Bus.subscribe_polled`) and are read, oldest first, when a state is answered,
right before the decision (so one thread wakes per cycle, not two; the decision sees the same
heartbeats a callback would have delivered by then). In fast lockstep ``planner_timeout_s`` of
sim time is only milliseconds of wall time, so before a tracking agent declares the planner
stale the node keeps reading for up to ``stale_grace_wall_s`` of wall time for a late heartbeat
(once per transition; holding is then immediate).

A malformed message on any input is logged and dropped by :class:`bus.node.Bus`; a well-formed
one that does not fit (another robot's trajectory, unknown variables) is refused by the agent;
neither stops the node. A state whose stamp jumps (back, or more than ``max_stamp_jump_s``
ahead) is answered with a hold and logged (the first, then every 1000th). If no state arrives
for ``state_timeout_wall_s`` of wall time (simulator or mocap gone), the agent sends a hold
and reports ``stale``.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

from agents.agent import Agent, AgentStep
from bus import keys, schema
from bus.node import Bus
from bus.reports import AgentDetail
from drivers.base import Driver, DriverError, hold_command
from viz import Viz

__all__ = ["AgentNode", "offer_trajectory"]

logger = logging.getLogger(__name__)

_PLANNER_POLL_WALL_S = 0.0005
"""How often a node waiting for a late planner heartbeat looks again [s, wall time]."""


def offer_trajectory(agent: Agent, lock: threading.Lock, viz: Viz,
                     trajectory: schema.Trajectory) -> bool:
    """Offer ``trajectory`` to ``agent`` (holding ``lock``) and log a kept one to Rerun; returns
    whether it was kept (shared by :class:`AgentNode` and :class:`agents.driven.DrivenAgentNode`).
    """
    with lock:
        kept = agent.on_trajectory(trajectory)
    if kept:
        robot_id = agent.settings.robot_id
        viz.set_time(trajectory.stamp)
        viz.text(f"{robot_id}: plan {trajectory.plan_id} ({trajectory.phase})",
                 entity=f"agents/{robot_id}/log")
    return kept


class AgentNode:
    """Wire an :class:`Agent` and a :class:`drivers.base.Driver` to a bus.

    Parameters
    ----------
    bus : bus.node.Bus
    agent : agents.agent.Agent
    driver : drivers.base.Driver
        Receives every command (its robot id must be the agent's).
    namespace : str
        Key namespace.
    viz : viz.Viz, optional
        Rerun logging (set-points, tracking error, status changes).
    state_timeout_wall_s : float
        Wall time without any state after which the node holds and reports ``stale`` [s].
    stale_grace_wall_s : float
        Longest wall time to wait for a late planner heartbeat before holding [s].
    """

    def __init__(
        self,
        bus: Bus,
        agent: Agent,
        driver: Driver,
        namespace: str = keys.DEFAULT_NAMESPACE,
        viz: Viz | None = None,
        state_timeout_wall_s: float = 2.0,
        stale_grace_wall_s: float = 0.05,
    ) -> None:
        robot_id = agent.settings.robot_id
        if driver.robot_id != robot_id:
            raise ValueError(f"driver is for {driver.robot_id!r}, agent for {robot_id!r}")
        self.bus = bus
        self.agent = agent
        self.driver = driver
        self.viz = viz if viz is not None else Viz.disabled()
        self.robot_id = robot_id
        self.heartbeat_key = keys.robot_heartbeat(robot_id, namespace)
        self.state_timeout_wall_s = float(state_timeout_wall_s)
        self.stale_grace_wall_s = float(stale_grace_wall_s)
        self._lock = threading.Lock()
        self._waiting = threading.Condition(self._lock)  # sleeps without the lock
        self._publish_lock = threading.Lock()
        self._closing = False
        self._last_state_wall = time.monotonic()
        self._last_stamp = 0.0
        self._stale_reported = False
        self._stamp_jumps = 0
        self.commands_sent = 0
        self.driver_errors = 0
        self._viz_status = ""
        # flat: a state is 13 floats; no array is built for them (bus.codec.decode_flat)
        self._states = bus.subscribe_flat(keys.robot_state(robot_id, namespace),
                                          self._on_state, schema.RobotState)
        bus.subscribe(keys.robot_trajectory(robot_id, namespace), self._on_trajectory,
                      schema.Trajectory)
        self._planner = bus.subscribe_polled(keys.wildcard("planner", "heartbeat", namespace),
                                             schema.Heartbeat)

    # ------------------------------------------------------------ publishing
    def _publish_heartbeat(self, heartbeat: schema.Heartbeat) -> None:
        with self._publish_lock:
            if not self._closing:
                self.bus.publish(self.heartbeat_key, heartbeat)

    def _send(self, command: schema.Command) -> bool:
        return self._to_driver(self.driver.send, command)

    def _send_step(self, step: AgentStep) -> bool:
        """:meth:`_send` of a step's set-point, as floats (:meth:`Driver.send_values`)."""
        return self._to_driver(self.driver.send_values, step.stamp, step.kind, step.values)

    def _to_driver(self, send: Callable[..., None], *arguments: object) -> bool:
        """``send(*arguments)`` under the publish lock; whether the driver took it."""
        with self._publish_lock:
            if self._closing:
                return False
            try:
                send(*arguments)
            except DriverError as problem:
                self.driver_errors += 1
                logger.warning("%s: driver refused a command: %s", self.robot_id, problem)
                return False
            return True

    # ------------------------------------------------------------ callbacks
    def _on_trajectory(self, trajectory: schema.Trajectory) -> None:
        offer_trajectory(self.agent, self._lock, self.viz, trajectory)

    def _read_planner(self) -> None:
        """The planner heartbeats that arrived, to the agent (holding ``_lock``)."""
        self._planner.poll_flat(self._on_planner)

    def _on_planner(self, heartbeat: schema.Heartbeat, stamp: float, _values: tuple) -> None:
        self.agent.on_planner_status(stamp, heartbeat.status)  # flat: shared, stamp apart

    def _wait_for_planner(self, stamp: float) -> None:
        """Read heartbeats until the planner is fresh at ``stamp`` or the grace is over."""
        deadline = time.monotonic() + self.stale_grace_wall_s
        while not self.agent.planner_fresh(stamp):
            left = deadline - time.monotonic()
            if left <= 0.0:
                return
            self._waiting.wait(min(left, _PLANNER_POLL_WALL_S))
            self._read_planner()

    def _on_state(self, state: schema.RobotState, stamp: float,
                  values: tuple[float, ...]) -> None:
        """One state, flat (:meth:`bus.node.Bus.subscribe_flat`): ``state`` carries its robot
        id, ``values`` its arrays (position ``[0:3]``, quaternion ``[3:7]``)."""
        if state.robot_id != self.robot_id:
            return
        with self._lock:
            self._read_planner()
            if self.agent.status == "ok" and not self.agent.planner_fresh(stamp):
                self._wait_for_planner(stamp)
            step = self.agent.on_state_values(stamp, values[0:3], values[3:7],
                                              self.bus.dropped)
            self._last_state_wall = time.monotonic()
            self._last_stamp = stamp
            self._stale_reported = False
            heartbeat = step.heartbeat
            status, reason = self.agent.status, self.agent.reason
            error = self.agent.tracking_error_m
            jumps = self.agent.stamp_jumps
        if jumps != self._stamp_jumps:  # a state refused for a jump in its stamp
            self._stamp_jumps = jumps
            if jumps == 1 or jumps % 1000 == 0:  # a flood must not fill the disk
                logger.warning("%s: %s (%d so far)", self.robot_id, reason, jumps)
        if step.arm is not None:
            self._send(step.arm)  # first: the sim applies it within the step the command answers
        if self._send_step(step):
            self.commands_sent += 1
        if heartbeat is not None:
            self._publish_heartbeat(heartbeat)
        self._log(stamp, status, reason, error)

    def _log(self, stamp: float, status: str, reason: str, error: float) -> None:
        if not self.viz.enabled:
            return
        self.viz.set_time(stamp)
        self.viz.scalar(f"agents/{self.robot_id}/tracking_error_m", error)
        if status != self._viz_status:
            self._viz_status = status
            level = "INFO" if status == "ok" else "WARN"
            self.viz.text(f"{self.robot_id}: {status} ({reason})",
                          entity=f"agents/{self.robot_id}/log", level=level)

    # ------------------------------------------------------------ loop
    def _check_states(self) -> None:
        with self._lock:
            silent_s = time.monotonic() - self._last_state_wall
            if silent_s <= self.state_timeout_wall_s or self._stale_reported:
                return
            self._stale_reported = True
            stamp = self._last_stamp
            hold = self.agent.hold
        detail = AgentDetail(reason=f"no state for {silent_s:.1f} s of wall time").to_json()
        self._publish_heartbeat(schema.Heartbeat(stamp, self.robot_id, "stale", detail))
        if hold is not None:
            self._send(hold_command(stamp, self.robot_id, hold))

    def run(self, stop: threading.Event) -> dict:
        """Serve until ``stop`` is set; returns a small report.

        Before the first state, a ``starting`` heartbeat is sent twice a second of wall time
        so that a simulator waiting at its start gate sees the agent.
        """
        while not stop.is_set():
            with self._lock:
                started = self.agent.status != "starting"
            if not started:
                self._publish_heartbeat(self.agent.heartbeat(0.0, self.bus.dropped))
                stop.wait(0.5)
                continue
            self._check_states()
            stop.wait(0.1)
        with self._lock:
            final = self.agent.heartbeat(self._last_stamp, self.bus.dropped)
        self._publish_heartbeat(schema.Heartbeat(final.stamp, final.node, "stopping",
                                                 final.detail))
        with self._publish_lock:
            self._closing = True  # late callbacks publish nothing while the bus closes
        return {
            "robot": self.robot_id,
            "status": self.agent.status,
            "commands_sent": self.commands_sent,
            "driver_errors": self.driver_errors,
            "rejected": self.agent.rejected,
            "dropped": self.bus.dropped,
            "max_tracking_error_m": (None if math.isinf(self.agent.max_tracking_error_m)
                                     else self.agent.max_tracking_error_m),
            # the thread CPU of one state's answer: decode, decide, encode and hand to Zenoh
            "state_cycle_cpu_ms": (1e3 * self._states.callback_cpu_s / self._states.callbacks
                                   if self._states.callbacks else None),
        }
