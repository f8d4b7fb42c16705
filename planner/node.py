"""The planner process: a :class:`planner.missions.executive.MissionExecutive` on the bus.

Inputs: ``sim/world/clock``, ``sim/world/obstacles``, ``robot/*/state`` (only the simulator's,
or a recording's, messages: the planner's decisions never depend on the agents, so a replay
of the simulator's traffic reproduces them). Outputs: ``robot/<id>/trajectory``,
``planner/<id>/phase``, ``planner/<id>/heartbeat`` (one per clock tick, stamped with it: a
simulator in lockstep waits for it), ``mission/<id>/status``.

All inputs come through *one* subscription (``<ns>/**``, filtered by key) into a FIFO that the
node's own thread works off: zenoh-python runs each subscriber's callbacks on a thread of its
own, so only a single subscription sees the simulator's messages in the order it published
them (obstacles, states, then the clock of each step), which the decisions rely on; and the
callback never blocks (the node's own publications come back through it).

Before its first tick the node sends a ``starting`` heartbeat (stamp 0) twice a second of wall
time so that a simulator at its start gate knows it is up; its detail is :data:`WAITING_FOR_AGENTS`
until clock ticks reach the executive, then :data:`WAITING_FOR_CLOCK` (a replay plays only then).
Clock ticks reach the executive only once every robot's trajectory key has a subscriber (or
``subscriber_timeout_s`` passed), so no agent misses the first plan (earlier ticks are
dropped); the simulator does not step before the mission has started, so the mission starts at
sim time 0 whenever the planner happens to come up. Malformed messages on any
input are logged, dropped and counted (heartbeat detail and summary); they never stop the node.

A fallback the executive asks for (:meth:`MissionExecutive.take_fallback_request`: a plan that
failed its own check, with an adapter that can plan online from where the robots hold) runs on
a worker thread, one at a time: ticks go on being answered (heartbeat ``holding``, on which the
agents hold), and the answer reaches the executive on the node's own thread at the next tick.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from typing import Any

from bus import keys, schema
from bus.node import Bus
from bus.reports import MissionReport
from planner.missions.executive import FallbackRequest, MissionExecutive
from viz import Viz

__all__ = ["PlannerNode"]

logger = logging.getLogger(__name__)


WAITING_FOR_AGENTS = "waiting for the agents' trajectory subscriptions"
"""Detail of a ``starting`` heartbeat while clock ticks would still be dropped."""
WAITING_FOR_CLOCK = "waiting for the simulator clock"
"""Detail of a ``starting`` heartbeat once the next clock tick reaches the executive."""

class PlannerNode:
    """Wire a mission executive to a bus.

    Parameters
    ----------
    bus : bus.node.Bus
    executive : MissionExecutive
    viz : viz.Viz, optional
        Rerun logging: planned paths, phase changes, mission status.
    subscriber_timeout_s : float
        Longest wall time to wait for every robot's trajectory subscriber before starting.
    """

    def __init__(self, bus: Bus, executive: MissionExecutive, viz: Viz | None = None,
                 subscriber_timeout_s: float = 30.0) -> None:
        self.bus = bus
        self.executive = executive
        self.viz = viz if viz is not None else Viz.disabled()
        self.viz.mission_scene(executive.adapter)
        settings = executive.settings
        namespace = settings.namespace
        self.heartbeat_key = keys.planner_heartbeat(settings.planner_id, namespace)
        self._clock_key = keys.clock(namespace)
        self._obstacles_key = keys.obstacles(namespace)
        self._namespace = namespace
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._ticked = False
        self._last_state = ""
        self.published = 0
        self.dropped = 0
        self._ready = threading.Event()
        self._announce_now = False
        self._answers: queue.SimpleQueue[tuple[int, Any, str]] = queue.SimpleQueue()
        self.fallback_threads: list[threading.Thread] = []
        trajectory_keys = [keys.robot_trajectory(robot_id, namespace)
                           for robot_id in executive.robot_ids]
        threading.Thread(target=self._wait_for_agents, args=(trajectory_keys,
                                                             subscriber_timeout_s),
                         name="wait-for-agents", daemon=True).start()
        # One subscription, so that the inbox keeps the arrival order across keys (a replay
        # reproduces the recorded decisions only then; three subscriptions let a clock tick
        # overtake the state of its step); held to the declared inputs (Bus.tap_inputs).
        bus.tap_inputs(keys.everything(namespace), self._enqueue)

    def _wait_for_agents(self, trajectory_keys: list[str], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        for key in trajectory_keys:
            if not self.bus.wait_for_subscribers(key, max(0.0, deadline - time.monotonic())):
                logger.warning("no subscriber on %s after %.0f s; starting anyway", key,
                               timeout_s)
        self._ready.set()
        self._announce_now = True  # say so at once, not half a second later

    # ------------------------------------------------------------ inputs
    def _input_type(self, key: str) -> type[schema.Message] | None:
        """The message type of an input key, or None for keys the planner does not read."""
        if key == self._clock_key:
            return schema.Clock
        if key == self._obstacles_key:
            return schema.Obstacles
        parts = key.split("/")
        if len(parts) == 4 and parts[0] == self._namespace and parts[1] == "robot" and (
                parts[3] == "state"):
            return schema.RobotState
        return None

    def _enqueue(self, key: str, payload: bytes, _receive_time_ns: int) -> None:
        if self._input_type(key) is not None:
            self._inbox.put((key, payload))

    def _drop(self, key: str, reason: str) -> None:
        self.dropped += 1
        logger.warning("dropped message on %s: %s", key, reason)

    def process(self, key: str, payload: bytes) -> None:
        """Decode one input and hand it to the executive (a tick publishes its outputs)."""
        expected = self._input_type(key)
        if expected is None:
            return
        try:
            message = schema.decode(payload)
        except schema.MessageError as error:
            self._drop(key, str(error))
            return
        if type(message) is not expected:
            self._drop(key, f"expected {expected.TYPE_NAME}, got {type(message).TYPE_NAME}")
            return
        if isinstance(message, schema.RobotState) and message.robot_id != key.split("/")[2]:
            self._drop(key, f"state of {message.robot_id!r} on another robot's key")
            return
        if isinstance(message, schema.Obstacles):
            self.executive.on_obstacles(message)
        elif isinstance(message, schema.RobotState):
            self.executive.on_state(message)
            self.viz.robot_state(message.robot_id, message.stamp, message.position_m)
        elif self._ready.is_set():
            self._tick(message)

    def _tick(self, clock: schema.Clock) -> None:
        while True:  # fallback answers: taken by the executive on this thread, at a tick
            try:
                self.executive.on_fallback(*self._answers.get_nowait())
            except queue.Empty:
                break
        outputs = self.executive.on_clock(clock)
        request = self.executive.take_fallback_request()
        if request is not None:
            thread = threading.Thread(target=self._run_fallback, args=(request,),
                                      name=f"fallback-{request.request_id}", daemon=True)
            self.fallback_threads.append(thread)
            thread.start()
        detail = ""
        if any(isinstance(message, schema.MissionStatus) for _, message in outputs):
            detail = json.dumps({"dropped": self.dropped,
                                 "callback_errors": self.bus.callback_errors})
        for key, message in outputs:
            self.bus.publish(key, message, block=True)
            self.published += 1
        self.bus.publish(self.heartbeat_key, self.executive.heartbeat(detail), block=True)
        self._ticked = True
        self._log(outputs)

    def _run_fallback(self, request: FallbackRequest) -> None:
        """The adapter's fallback plan, off the node's thread; the answer goes to the queue."""
        started = time.monotonic()
        try:
            plan = self.executive.adapter.fallback_plan(request.observations, request.states)
            error = "" if plan is not None else "none found"
        except Exception as failure:  # the answer must come, or the robots hold to the timeout
            logger.exception("planner: the fallback plan failed")
            plan, error = None, f"{type(failure).__name__}: {failure}"
        logger.info("planner: fallback %d answered in %.2f s of wall time (%s)",
                    request.request_id, time.monotonic() - started,
                    "safe" if plan is not None and plan.safe else error or "unsafe")
        self._answers.put((request.request_id, plan, error))

    def _log(self, outputs: list[tuple[str, schema.Message]]) -> None:
        viz = self.viz
        if not viz.enabled or not outputs:
            return
        viz.set_time(self.executive.now_s)
        for _, message in outputs:
            if isinstance(message, schema.Trajectory):
                viz.plan(message, reason=self.executive.reason)
            elif isinstance(message, schema.Phase):
                viz.phase(message.index, message.phase, message.sequence)
            elif isinstance(message, schema.MissionStatus) and message.state != self._last_state:
                self._last_state = message.state
                viz.text(f"mission {message.state}: {self._reason(message)}",
                         entity="planner/mission",
                         level="INFO" if message.state != "failed" else "ERROR")

    @staticmethod
    def _reason(message: schema.MissionStatus) -> str:
        """The ``reason`` of a mission status, read through its typed report (as the launcher
        reads it); a summary that does not parse is logged and gives ``""``."""
        try:
            return MissionReport.from_dict(message.summary, "mission status summary").reason
        except schema.MessageError as error:
            logger.warning("planner: malformed mission report: %s", error)
            return ""

    # ------------------------------------------------------------ loop
    def run(self, stop: threading.Event) -> dict[str, Any]:
        """Work off the inputs until ``stop`` is set; returns the final mission summary."""
        next_announce = 0.0
        while not stop.is_set():
            if not self._ticked and (time.monotonic() >= next_announce or self._announce_now):
                self._announce_now = False
                detail = WAITING_FOR_CLOCK if self._ready.is_set() else WAITING_FOR_AGENTS
                self.bus.publish(self.heartbeat_key,
                                 schema.Heartbeat(0.0, self.executive.settings.planner_id,
                                                  "starting", detail))
                next_announce = time.monotonic() + 0.5
            try:
                key, payload = self._inbox.get(timeout=0.1)
            except queue.Empty:
                continue
            try:
                self.process(key, payload)
            except Exception:  # a bug on one input must not stop the mission's planner
                logger.exception("planner: processing a message on %s failed", key)
        summary = self.executive.summary()
        heartbeat = self.executive.heartbeat()
        self.bus.publish(self.heartbeat_key, schema.Heartbeat(
            heartbeat.stamp, heartbeat.node, "stopping", json.dumps({"dropped": self.dropped})))
        summary["dropped"] = self.dropped
        return summary
