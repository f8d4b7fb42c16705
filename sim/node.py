"""The sim process: the PyBullet world of :mod:`sim.world` on the bus, on its own clock.

Each control step (``control_hz``; physics runs ``physics_hz / control_hz`` steps inside it) the
node applies the newest ``Command`` of every robot, steps the world, then publishes, in this
order: ``sim/world/obstacles`` (when the set changed, and every ``obstacle_period_s``), one
``RobotState`` per robot on ``robot/<id>/state`` (ground truth, like a motion-capture system, at
``mocap_hz``) and the ``Clock``. Everything is stamped with sim time.

Speed
-----
- ``speed = None``: lockstep, as fast as possible. After publishing the states of a step the node
  waits until every agent has answered them (a ``Command`` stamped with that time) and the
  planner has processed the tick (a heartbeat stamped with it). A node that does not answer
  within ``lockstep_timeout_wall_s`` of wall time is marked absent (logged) and not waited for
  until it answers again, so killing the planner does not stop the clock: the agents then see
  its heartbeat go stale in sim time and hold. While a node is absent the clock runs at real
  time (there is no point racing ahead while, say, the planner restarts).
- ``speed = X``: sim time runs X times faster than wall time; nobody is waited for.

Either way the node first waits at a start gate (obstacles, states and clock of ``t = 0``
re-published twice a second) until every expected agent has answered and the planner has started
the mission (heartbeat status ``ok``), or ``startup_timeout_wall_s`` passes.

Like the robots' own firmware (ARIA's watchdog, PX4's offboard timeout), a robot whose newest
command is older than ``command_timeout_s`` of sim time (its agent died, or stopped) holds:
a ground robot stops, an aerial robot hovers where it is. A base command stamped more than
``MAX_COMMAND_FUTURE_S`` ahead of the clock is refused (counted in ``command_errors``): the
newest stamp wins, so one from the future would drive the robot for good.

Protocol endpoints
------------------
A robot may instead be served by a protocol endpoint (:mod:`sim.endpoints`: a PX4 vehicle over
MAVLink for an aerial robot, a Pioneer over ARIA for a ground robot), stepped each control step
right before the physics. Its agent then drives it through :mod:`drivers.px4` or
:mod:`drivers.pioneer`, and for that robot the node

- applies no bus command to the base (only ``"arm"`` commands: joint targets of its arm);
- runs no command watchdog (the endpoint has the firmware's own: PX4's offboard loss, ARIA's
  watchdog);
- does not wait for its agent: endpoints need a real-time factor (``speed``), because
  drivers and firmware time out on wall time. The node still waits for the planner's tick (as
  in lockstep, at most ``lockstep_timeout_wall_s``), so a re-planning planner does not fall
  behind the robots; the world stands still meanwhile, the endpoints keep stepping on the wall
  clock (their clock is sim time plus those pauses), and the pace resumes after it.
  ``speed = 1`` is the safe choice; up to about 2 the protocols' timeouts still hold (PX4's
  offboard loss is 1 s of sim time against MAVSDK's 20 Hz re-send; the Pioneer's 2 s watchdog
  against the driver's 0.5 s wall-time re-send), but the set-point rate per second of sim time
  falls with the factor;
- counts its agent present at the start gate once the robot is driven (PX4 armed in OFFBOARD,
  Pioneer open with its motors on). The world stands still at the gate, but the endpoints are
  stepped at the control rate on the wall clock, so the drivers can connect, arm and start;
- after the mission's end keeps the world and the endpoints running until each such robot is
  released (PX4 landed and disarmed, Pioneer connection closed) or ``release_timeout_s`` of sim
  time has passed. The final physics report is that of the mission's end; the release is logged
  and returned in ``released``.

The mission ends when the planner's ``MissionStatus`` is terminal, after ``max_sim_time_s``, or
on ``stop``. The node then publishes its physics report (``PhysicsStatus``) on
``sim/world/physics``: contacts
(collisions) seen, minimum clearance between robots or payloads and obstacles, sim and wall time.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from bus import keys, schema
from bus.commands import AerialSetpoint, GroundSetpoint, HoldSetpoint, parse_command
from bus.node import Bus
from bus.reports import ClothReport, PayloadReport, PhysicsReport
from bus.setup import SimSetup
from bus.validation import non_negative_number, positive_number, positive_number_or_none
from sim.endpoints import EndpointSpec, RobotEndpoint, check_speed
from sim.hexacopter import Hexacopter
from sim.obstacles import BoxSpec, CylinderSpec, HangerSpec, PileSpec
from sim.payloads import Bar, Cloth
from sim.pioneer import PioneerArm
from sim.world import World
from sim.world_viz import WorldLog
from viz import Viz

__all__ = ["SimSettings", "SimNode", "build_world", "obstacle_spec"]

logger = logging.getLogger(__name__)

_TERMINAL = ("succeeded", "failed", "aborted", "unsafe")
_RELEASE_LINGER_S = 1.5
"""Sim time the endpoints keep running after the last robot's release [s]: two of a PX4
vehicle's 2 Hz heartbeats, so that its driver hears the disarm before the vehicle goes."""


_LOGGED_REFUSALS: Final = 20
"""Refused commands logged one by one; after these, every thousandth (the count is in the
physics report's ``command_errors``)."""
MAX_COMMAND_FUTURE_S: Final = 1.0
"""A base set-point stamped further ahead of the sim's clock is refused [s, sim time]: agents
stamp each command with the state it answers, so only a forger or a broken clock gets here."""


@dataclass(frozen=True)
class SimSettings:
    """Settings of the sim process (the ``[sim]`` table of a stack file).

    Attributes
    ----------
    physics_hz, control_hz : int
        PyBullet step rate and control rate [Hz]; ``control_hz`` divides ``physics_hz``.
    mocap_hz : int
        Rate of the published ground-truth states [Hz]; divides ``control_hz``.
    max_sim_time_s : float
        The run stops (failed) after this much sim time [s].
    lockstep_timeout_wall_s : float
        Wall time to wait for a node's answer in lockstep before marking it absent [s].
    startup_timeout_wall_s : float
        Longest wall time at the start gate [s].
    obstacle_period_s : float
        Period of routine obstacle messages [s, sim time].
    clearance_period_s : float
        Period of the minimum-clearance measurement [s, sim time].
    status_period_s : float
        Period of routine physics reports [s, sim time].
    viz_period_s : float
        Period of Rerun logging of poses [s, sim time].
    linger_s : float
        Sim time to keep running after the mission's end [s].
    command_timeout_s : float
        A robot without a command for this long holds (the firmware watchdog) [s, sim time].
    release_timeout_s : float
        After the mission's end, the longest wait for robots with a protocol endpoint to land
        and disarm or disconnect [s, sim time].
    obstacle_timeline : tuple of (float, dict)
        Obstacles that appear during the run: ``(t_s, spec)`` (``sim.obstacles`` formats).
    """

    physics_hz: int = 400
    control_hz: int = 100
    mocap_hz: int = 100
    max_sim_time_s: float = 120.0
    lockstep_timeout_wall_s: float = 1.0
    startup_timeout_wall_s: float = 60.0
    obstacle_period_s: float = 1.0
    clearance_period_s: float = 0.05
    status_period_s: float = 1.0
    viz_period_s: float = 0.05
    linger_s: float = 0.2
    command_timeout_s: float = 0.5
    release_timeout_s: float = 15.0
    obstacle_timeline: tuple[tuple[float, dict], ...] = ()

    def __post_init__(self) -> None:
        for name in ("physics_hz", "control_hz", "mocap_hz"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"sim.{name}: must be a positive integer, got {value!r}")
        if self.control_hz % self.mocap_hz != 0:
            raise ValueError(f"sim.mocap_hz: must divide sim.control_hz ({self.control_hz}), "
                             f"got {self.mocap_hz}")
        for name in ("max_sim_time_s", "lockstep_timeout_wall_s", "startup_timeout_wall_s",
                     "obstacle_period_s", "clearance_period_s", "status_period_s",
                     "viz_period_s", "command_timeout_s", "release_timeout_s"):
            positive_number(getattr(self, name), f"sim.{name}")
        non_negative_number(self.linger_s, "sim.linger_s")

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> SimSettings:
        """Build from a ``[sim]`` table; ``obstacle_timeline`` is a list of
        ``{t_s = ..., spec = {...}}`` tables. Unknown keys are errors."""
        known = set(cls.__dataclass_fields__)
        unknown = set(table) - known
        if unknown:
            raise ValueError(f"sim: unknown key(s) {sorted(unknown)}; known: {sorted(known)}")
        values = dict(table)
        timeline = []
        for index, entry in enumerate(values.pop("obstacle_timeline", [])):
            if not isinstance(entry, Mapping) or set(entry) != {"t_s", "spec"}:
                raise ValueError(f"sim.obstacle_timeline[{index}]: expected "
                                 "{t_s = <seconds>, spec = {<obstacle>}}")
            timeline.append((float(entry["t_s"]), dict(entry["spec"])))
        return cls(**values, obstacle_timeline=tuple(timeline))


def obstacle_spec(name: str, shape: BoxSpec | CylinderSpec | HangerSpec | PileSpec
                  ) -> dict[str, Any]:
    """The bus spec dict (``bus.schema.Obstacles``) of a world obstacle."""
    if isinstance(shape, PileSpec):
        return {"name": name, "pile": {"center": shape.center_xy_m.tolist(),
                                       "half_size": shape.half_size_xy_m.tolist(),
                                       "height": shape.height_m}}
    if isinstance(shape, BoxSpec):
        return {"name": name, "box": {"center": shape.center_m.tolist(),
                                      "half_size": shape.half_size_m.tolist()}}
    if isinstance(shape, CylinderSpec):
        return {"name": name, "cylinder": {"center": shape.center_xy_m.tolist(),
                                           "radius": shape.radius_m, "z_min": shape.z_min_m,
                                           "z_max": shape.z_max_m}}
    return {"name": name, "hanger": {"center": shape.center_xy_m.tolist(), "yaw": shape.yaw_rad,
                                     "bar_length": shape.bar_length_m,
                                     "bar_height": shape.bar_height_m,
                                     "bar_radius": shape.bar_radius_m,
                                     "post_radius": shape.post_radius_m}}


def build_world(setup: SimSetup, settings: SimSettings) -> World:
    """A world with the mission's robots, payloads and obstacle timeline.

    Raises
    ------
    ValueError
        Unknown builder or invalid start.
    """
    from sim.scenarios import (
        build_aerial_transport,
        build_hang_dry,
        build_hang_dry_mission,
        build_tracks,
    )

    world = World(settings.physics_hz, settings.control_hz,
                  obstacle_timeline=settings.obstacle_timeline)
    try:
        if setup.builder == "aerial_transport":
            arms = setup.arm_joints_rad or ((0.0, 0.0), (0.0, 0.0))
            build_aerial_transport(world, setup.start_pose, arms)
        elif setup.builder == "tracks":
            build_tracks(world, setup.start_pose)
        elif setup.builder == "hang_dry" and setup.options:
            build_hang_dry_mission(world, **setup.options)  # the mission: cloth on its pile
        elif setup.builder == "hang_dry":
            build_hang_dry(world, setup.start_pose[0] if setup.start_pose else 0.0)
        else:
            raise ValueError(f"sim setup: unknown builder {setup.builder!r}; known: "
                             "aerial_transport, tracks, hang_dry")
    except BaseException:
        world.close()
        raise
    return world


class SimNode:
    """Run a world on the bus (see the module docstring).

    Parameters
    ----------
    bus : bus.node.Bus
    world : sim.world.World
    settings : SimSettings
    expected_agents : sequence of str
        Robot ids whose agents the start gate waits for (and lockstep waits on).
    speed : float or None
        Real-time factor, or None for lockstep as fast as possible.
    planner_id : str
        Whose heartbeats lockstep waits on, and whose ``mission/<id>/status`` ends the run.
    mission_id : str
        The planner's mission-status id.
    namespace : str
    viz : viz.Viz, optional
    endpoints : sequence of sim.endpoints.EndpointSpec
        Robots served by a protocol endpoint (see the module docstring); needs ``speed``.

    Raises
    ------
    ValueError
        A ``speed`` that is neither a finite number > 0 nor None, unknown agents or endpoint
        robots, an endpoint that does not fit its robot, or endpoints in lockstep.
    """

    def __init__(
        self,
        bus: Bus,
        world: World,
        settings: SimSettings,
        expected_agents: Sequence[str],
        speed: float | None = None,
        planner_id: str = "main",
        mission_id: str = "main",
        namespace: str = keys.DEFAULT_NAMESPACE,
        viz: Viz | None = None,
        endpoints: Sequence[EndpointSpec] = (),
    ) -> None:
        speed = positive_number_or_none(speed, "speed", "None (lockstep)")
        check_speed(speed, tuple(endpoints))
        self.bus = bus
        self.world = world
        self.settings = settings
        self.speed = speed
        self.namespace = namespace
        self.viz = viz if viz is not None else Viz.disabled()
        self.world_log = WorldLog(self.viz)
        self.robots = world.robots
        unknown = set(expected_agents) - set(self.robots)
        if unknown:
            raise ValueError(f"agents {sorted(unknown)} have no robot in the world "
                             f"({sorted(self.robots)})")
        self.expected_agents = list(expected_agents)
        self.endpoints: dict[str, RobotEndpoint] = {}
        for spec in endpoints:
            if spec.robot_id not in self.robots:
                raise ValueError(f"endpoint {spec.option()}: no robot {spec.robot_id!r} in the "
                                 f"world ({sorted(self.robots)})")
            if spec.robot_id in self.endpoints:
                raise ValueError(f"endpoint {spec.option()}: robot {spec.robot_id!r} has one "
                                 "already")
            try:
                self.endpoints[spec.robot_id] = RobotEndpoint(spec, self.robots[spec.robot_id])
            except BaseException:
                self.close()
                raise
            logger.info("%s: %s endpoint for %s (agent: --driver %s --connect %s)",
                        spec.robot_id, spec.protocol, spec.robot_id, spec.protocol, spec.url)
        # Endpoint time = offset + sim time; while the world waits (start gate, a planner
        # behind) it runs on with the wall clock from _pause_wall_start, and the offset grows.
        self._endpoint_offset_s = 0.0
        self._pause_wall_start: float | None = None
        self.paused_wall_s = 0.0
        self.released: dict[str, bool] = {}
        self.planner_id = planner_id
        self._condition = threading.Condition()
        self._commands: dict[str, schema.Command] = {}
        self._arm_commands: dict[str, schema.Command] = {}
        self._command_stamps: dict[str, float] = {}
        self._agents_present: set[str] = set()
        self._planner_stamp = -math.inf
        self._planner_present = False
        self._planner_status = ""
        self._mission_state: str | None = None
        self._mission_summary: dict[str, Any] = {}
        self._published_t = 0.0
        self.absences: dict[str, int] = {}
        self.command_errors = 0
        self.applied = 0
        self.watchdog_holds: dict[str, int] = {}
        self._watchdog_pose: dict[str, HoldSetpoint] = {}
        self._contact_pairs: dict[str, float] = {}
        self.contact_count = 0
        self.min_clearance: tuple[float, str, str] | None = None
        self.max_grasp_gap_m: dict[str, float] = {}
        self._obstacle_names: tuple[str, ...] = ()
        self._viz_obstacles: tuple[str, ...] = ()
        bus.subscribe(keys.wildcard("robot", "command", namespace), self._on_command,
                      schema.Command)
        bus.subscribe(keys.wildcard("robot", "heartbeat", namespace), self._on_agent_heartbeat,
                      schema.Heartbeat)
        bus.subscribe(keys.planner_heartbeat(planner_id, namespace), self._on_planner,
                      schema.Heartbeat)
        bus.subscribe(keys.mission_status(mission_id, namespace), self._on_mission,
                      schema.MissionStatus)

    # ------------------------------------------------------------ callbacks
    def _refusal(self, command: schema.Command) -> str | None:
        """Why a command cannot be applied (unknown robot, layout, kind), or None."""
        robot = self.robots.get(command.robot_id)
        if robot is None:
            return f"unknown robot {command.robot_id!r}"
        try:
            parse_command(command)
        except ValueError as error:
            return str(error)
        if command.kind == "arm":
            joints = 2 if isinstance(robot, Hexacopter) else 4
            if len(command.values) != joints:
                return (f"{command.robot_id} has {joints} arm joints, the arm command "
                        f"{len(command.values)}")
            return None
        endpoint = self.endpoints.get(command.robot_id)
        if endpoint is not None:
            return (f"{command.robot_id} is driven through its {endpoint.protocol} endpoint; "
                    f"{command.kind} commands on the bus are not applied to its base")
        accepted = ("position", "hold") if isinstance(robot, Hexacopter) else ("velocity", "hold")
        if command.kind not in accepted:
            return (f"{command.robot_id} takes {' or '.join(accepted)} set-points, "
                    f"not {command.kind}")
        if command.stamp > self._published_t + MAX_COMMAND_FUTURE_S:
            # the newest stamp wins and a command times out by its stamp: one from the future
            # would drive the robot for good and never trip the watchdog
            return (f"{command.robot_id}: command stamped {command.stamp:.3f} s, more than "
                    f"{MAX_COMMAND_FUTURE_S} s ahead of the clock ({self._published_t:.3f} s)")
        return None

    def _on_command(self, command: schema.Command) -> None:
        refusal = self._refusal(command)
        if refusal is not None:
            with self._condition:
                self.command_errors += 1
                errors = self.command_errors
            if errors <= _LOGGED_REFUSALS or errors % 1000 == 0:  # a flood must not fill the disk
                logger.warning("command refused (%d so far): %s", errors, refusal)
            return
        if command.kind == "arm":
            # Only the arm: never the answer of a lockstep step, never the base's watchdog.
            with self._condition:
                held = self._arm_commands.get(command.robot_id)
                if held is None or command.stamp >= held.stamp:
                    self._arm_commands[command.robot_id] = command
            return
        with self._condition:
            held = self._commands.get(command.robot_id)
            if held is None or command.stamp >= held.stamp:
                self._commands[command.robot_id] = command
            self._command_stamps[command.robot_id] = max(
                self._command_stamps.get(command.robot_id, -math.inf), command.stamp)
            if command.robot_id in self.expected_agents and (
                    command.stamp >= self._published_t - 1e-9):
                self._agents_present.add(command.robot_id)
            self._condition.notify_all()

    def _on_agent_heartbeat(self, heartbeat: schema.Heartbeat) -> None:
        if heartbeat.node in self.expected_agents and heartbeat.status == "stopping":
            with self._condition:
                self._agents_present.discard(heartbeat.node)
                self._condition.notify_all()

    def _on_planner(self, heartbeat: schema.Heartbeat) -> None:
        with self._condition:
            self._planner_status = heartbeat.status
            if heartbeat.status == "stopping":
                self._planner_present = False
            else:
                self._planner_stamp = max(self._planner_stamp, heartbeat.stamp)
                # Present again only once it answers the current tick (a restarted planner's
                # announcements are stamped 0; at the start gate that is the current tick).
                if heartbeat.stamp >= self._published_t - 1e-9:
                    self._planner_present = True
            self._condition.notify_all()

    def _on_mission(self, status: schema.MissionStatus) -> None:
        with self._condition:
            if status.state in _TERMINAL and self._mission_state is None:
                self._mission_state = status.state
                self._mission_summary = dict(status.summary)
            self._condition.notify_all()

    # ------------------------------------------------------------ commands
    def _apply_commands(self) -> None:
        with self._condition:
            commands = dict(self._commands)
            arms, self._arm_commands = self._arm_commands, {}
        for robot_id, command in arms.items():
            try:
                self.robots[robot_id].set_arm_targets(np.asarray(command.values, dtype=float))
            except ValueError as error:
                with self._condition:
                    self.command_errors += 1
                logger.warning("arm command for %s refused: %s", robot_id, error)
        now = self.world.sim_time_s
        silent = {robot_id for robot_id, command in commands.items()
                  if now - command.stamp > self.settings.command_timeout_s + 1e-9}
        mates = self._team_mates(silent)
        for robot_id, command in commands.items():
            robot = self.robots[robot_id]
            if robot_id in silent or robot_id in mates:
                self._watchdog(robot_id, robot, now, mates.get(robot_id))
                continue
            self._watchdog_pose.pop(robot_id, None)
            try:
                setpoint = parse_command(command)
                if isinstance(robot, Hexacopter):
                    self._apply_aerial(robot, setpoint)
                elif isinstance(robot, PioneerArm):
                    self._apply_ground(robot, setpoint)
                self.applied += 1
            except ValueError as error:
                with self._condition:
                    self.command_errors += 1
                    del self._commands[robot_id]
                logger.warning("command for %s refused: %s", robot_id, error)

    def _team_mates(self, robot_ids: set[str]) -> dict[str, set[str]]:
        """Robots (not in ``robot_ids``) that hold a payload (the bar, the cloth) together with
        some of ``robot_ids``: ``{mate: those of robot_ids it holds a payload with}``.

        A team carries its payload together: when one member's commands stop and the watchdog
        holds it, the others must hold too, or they drag the payload (and the held robot) along
        their plan into what the plan no longer avoids (a collision ``bench/faults.py`` found).
        """
        mates: dict[str, set[str]] = {}
        if not robot_ids:
            return mates
        for payload in self.world.payloads.values():
            holders = set(getattr(payload, "holder_names", {}).values())
            for mate in (holders - robot_ids) & set(self.robots):
                mates.setdefault(mate, set()).update(holders & robot_ids)
        return {mate: silent for mate, silent in mates.items() if silent}

    def _watchdog(self, robot_id: str, robot: Any, now: float,
                  with_mates_of: set[str] | None = None) -> None:
        """Hold a robot whose commands stopped (or whose team mate's did, ``with_mates_of``):
        latch its pose once, then keep holding it."""
        hold = self._watchdog_pose.get(robot_id)
        if hold is None:
            state = robot.state(now)
            hold = HoldSetpoint(state.position_m, state.yaw_rad)
            self._watchdog_pose[robot_id] = hold
            self.watchdog_holds[robot_id] = self.watchdog_holds.get(robot_id, 0) + 1
            if with_mates_of:
                logger.warning("%s: holding at %.3f s with its team mate(s) %s (no command from "
                               "them for %.2f s)", robot_id, now, ", ".join(sorted(with_mates_of)),
                               self.settings.command_timeout_s)
            else:
                logger.warning("%s: no command for %.2f s; holding at %.3f s", robot_id,
                               self.settings.command_timeout_s, now)
        if isinstance(robot, Hexacopter):
            self._apply_aerial(robot, hold)
        elif isinstance(robot, PioneerArm):
            self._apply_ground(robot, hold)

    @staticmethod
    def _apply_aerial(robot: Hexacopter, setpoint: Any) -> None:
        if isinstance(setpoint, AerialSetpoint):
            robot.set_position_target(setpoint.position_m, setpoint.velocity_m_s,
                                      setpoint.yaw_rad, setpoint.acceleration_m_s2)
            robot.set_arm_targets(setpoint.arm_joints_rad)
        elif isinstance(setpoint, HoldSetpoint):
            robot.set_position_target(setpoint.position_m, yaw_rad=setpoint.yaw_rad)
        else:
            raise ValueError(f"a hexacopter takes position or hold set-points, not "
                             f"{type(setpoint).__name__}")

    @staticmethod
    def _apply_ground(robot: PioneerArm, setpoint: Any) -> None:
        if isinstance(setpoint, GroundSetpoint):
            robot.set_velocity_command(setpoint.linear_m_s, setpoint.angular_rad_s)
        elif isinstance(setpoint, HoldSetpoint):
            robot.set_velocity_command(0.0, 0.0)
        else:
            raise ValueError(f"a ground robot takes velocity or hold set-points, not "
                             f"{type(setpoint).__name__}")

    # ------------------------------------------------------------ publishing
    def _obstacle_specs(self) -> list[dict[str, Any]]:
        return [obstacle_spec(name, obstacle.shape)
                for name, obstacle in self.world.obstacles.items()]

    def _publish_obstacles(self, t: float, force: bool) -> None:
        names = tuple(self.world.obstacles)
        if force or names != self._obstacle_names:
            if names != self._obstacle_names and self._obstacle_names:
                new = sorted(set(names) - set(self._obstacle_names))
                logger.info("obstacles appeared at %.3f s: %s", t, new)
                self.viz.set_time(t)
                self.viz.text(f"obstacles appeared: {', '.join(new)}", entity="sim/log",
                              level="WARN")
            self._obstacle_names = names
            specs = self._obstacle_specs()
            self.bus.publish(keys.obstacles(self.namespace), schema.Obstacles(t, specs),
                             block=True)
            if names != self._viz_obstacles:
                self._viz_obstacles = names
                self.viz.set_time(t)
                self.viz.obstacles(specs)

    def _publish_states(self, t: float) -> None:
        block = self.speed is None
        for robot_id, robot in self.robots.items():
            state = robot.state(t)
            quaternion = state.quaternion_xyzw / np.linalg.norm(state.quaternion_xyzw)
            self.bus.publish(keys.robot_state(robot_id, self.namespace), schema.RobotState(
                t, robot_id, state.position_m, quaternion, state.linear_velocity_mps,
                state.angular_velocity_radps, state.joint_positions_rad), block=block)

    def _publish_clock(self, t: float, step: int) -> None:
        with self._condition:
            self._published_t = t
        self.bus.publish(keys.clock(self.namespace), schema.Clock(t, step),
                         block=self.speed is None)

    def _log_poses(self, t: float) -> None:
        self.world_log.log(self.world, t)  # bodies, flown paths, clearances (a no-op when disabled)

    # ------------------------------------------------------------ physics checks
    def _check_physics(self, t: float, measure_clearance: bool) -> None:
        for contact in self.world.contacts():
            pair = f"{contact.body_a}|{contact.body_b}"
            self.contact_count += 1
            if pair not in self._contact_pairs:
                self._contact_pairs[pair] = t
                logger.warning("collision at %.3f s: %s touches %s (%.4f m)", t,
                               contact.body_a, contact.body_b, contact.distance_m)
                self.viz.set_time(t)
                self.viz.text(f"collision: {contact.body_a} touches {contact.body_b}",
                              entity="sim/log", level="ERROR")
        if measure_clearance:
            self._check_grasps()
            clearance = self.world.min_clearance()
            if clearance is not None and (self.min_clearance is None
                                          or clearance.distance_m < self.min_clearance[0]):
                self.min_clearance = (clearance.distance_m, clearance.body_a, clearance.body_b)

    def _check_grasps(self) -> None:
        """Largest distance between a bar's grasp points and its holders' grippers so far."""
        for name, payload in self.world.payloads.items():
            if not isinstance(payload, Bar) or not payload.holders:
                continue
            points = payload.grasp_points_m()
            gap = max(float(np.linalg.norm(holder.end_effector_position_m() - points[end]))
                      for end, holder in zip(payload.holder_names, payload.holders, strict=True))
            self.max_grasp_gap_m[name] = max(self.max_grasp_gap_m.get(name, 0.0), gap)

    def _cloth_report(self, cloth: Cloth) -> ClothReport:
        """Who holds the cloth, its largest length excess while held by both [m], and whether it
        touches a hanger now (hung)."""
        hangers = [o for o in self.world.obstacles.values() if o.shape.kind == "hanger"]
        stretch = cloth.max_held_stretch_m
        return ClothReport(held_by=sorted(cloth.holder_names.values()),
                           held_length_m=cloth.held_length_m,
                           max_held_stretch_m=None if not math.isfinite(stretch) else stretch,
                           on_hanger=any(cloth.touching(o.body_id) for o in hangers))

    def physics_report(self, state: str, wall_s: float) -> PhysicsReport:
        """The physics report, typed (:class:`bus.reports.PhysicsReport`)."""
        t = self.world.sim_time_s
        cloth = [payload for payload in self.world.payloads.values()
                 if isinstance(payload, Cloth)]
        return PhysicsReport(
            state=state,
            collision_free=not self._contact_pairs,
            contacts=self.contact_count,
            contact_pairs=dict(self._contact_pairs),
            min_clearance_m=None if self.min_clearance is None else self.min_clearance[0],
            min_clearance_pair=None if self.min_clearance is None
            else [self.min_clearance[1], self.min_clearance[2]],
            max_cloth_stretch=max((c.max_stretch for c in cloth), default=None),
            cloth={name: self._cloth_report(payload) for name, payload
                   in self.world.payloads.items() if isinstance(payload, Cloth)},
            payloads={
                name: PayloadReport(
                    position_m=payload.state(t).position_m.tolist(),
                    held_by=sorted(getattr(payload, "holder_names", {}).values()),
                    max_grasp_gap_m=self.max_grasp_gap_m.get(name))
                for name, payload in self.world.payloads.items() if isinstance(payload, Bar)
            },
            sim_time_s=t,
            steps=self.world.physics_step_count // self.world.physics_steps_per_control,
            wall_time_s=wall_s,
            real_time_factor=t / wall_s if wall_s > 0 else None,
            lockstep=self.speed is None,
            speed=self.speed,
            paused_wall_s=self.paused_wall_s,
            absences=dict(self.absences),
            watchdog_holds=dict(self.watchdog_holds),
            command_errors=self.command_errors,
            endpoints={robot_id: endpoint.status()
                       for robot_id, endpoint in self.endpoints.items()},
            dropped=self.bus.dropped,
            mission_state=self._mission_state,
        )

    def report(self, state: str, wall_s: float) -> dict[str, Any]:
        """The physics report (JSON-able): :meth:`physics_report` as the wire's dict."""
        return self.physics_report(state, wall_s).to_dict()

    def _publish_report(self, state: str, wall_s: float) -> dict[str, Any]:
        report = self.report(state, wall_s)
        self.bus.publish(keys.physics(self.namespace),
                         schema.PhysicsStatus(self.world.sim_time_s, report), block=True)
        return report

    # ------------------------------------------------------------ waiting
    def _degraded(self) -> bool:
        """Lockstep with a node absent (then the clock runs at real time)."""
        with self._condition:
            return not self._planner_present or not set(self.expected_agents) <= (
                self._agents_present)

    def _agents_ready(self) -> set[str]:
        """Agents that answered (bus commands), or whose robot is driven (endpoints)."""
        driven = {robot_id for robot_id, endpoint in self.endpoints.items() if endpoint.ready}
        return (self._agents_present - set(self.endpoints)) | driven

    def _gate_open(self) -> bool:
        # The planner must have *started* the mission (status ok): then it has received the
        # obstacles and states of t = 0, and the mission starts at t = 0 in every run.
        return (self._planner_present and self._planner_status == "ok"
                and set(self.expected_agents) <= self._agents_ready())

    def _endpoint_time(self) -> float:
        """The endpoints' clock [s]: sim time plus every wall-clock pause (times speed) of the
        world (the start gate, waits for the planner)."""
        paused = 0.0
        if self._pause_wall_start is not None:
            paused = (time.monotonic() - self._pause_wall_start) * (self.speed or 1.0)
        return self._endpoint_offset_s + self.world.sim_time_s + paused

    def _pause(self) -> None:
        """The world stops; the endpoints' clock runs on with the wall clock."""
        if self._pause_wall_start is None:
            self._pause_wall_start = time.monotonic()

    def _resume(self) -> None:
        if self._pause_wall_start is not None:
            paused_wall = time.monotonic() - self._pause_wall_start
            self._endpoint_offset_s += paused_wall * (self.speed or 1.0)
            self._pause_wall_start = None
            self.paused_wall_s += paused_wall

    def _wait_for_planner(self, t: float, stop: threading.Event) -> None:
        """With endpoints: the world waits for the planner's tick at ``t`` (so a re-planning
        planner never falls behind the robots), while the endpoints keep stepping on the wall
        clock, so that drivers and firmware see a live robot. After
        ``lockstep_timeout_wall_s`` the planner is marked absent and not waited for."""
        def answered() -> bool:
            return (not self._planner_present or self._planner_stamp >= t - 1e-9
                    or stop.is_set())

        with self._condition:
            if answered():
                return
        deadline = time.monotonic() + self.settings.lockstep_timeout_wall_s
        period = self.world.control_period_s / (self.speed or 1.0)
        self._pause()
        try:
            while True:
                with self._condition:
                    if self._condition.wait_for(answered, timeout=period):
                        return
                    if time.monotonic() > deadline:
                        self._planner_present = False
                        self.absences[self.planner_id] = self.absences.get(self.planner_id,
                                                                           0) + 1
                        logger.warning("planner did not answer at %.3f s; not waiting for it",
                                       t)
                        return
                self._step_endpoints()
        finally:
            self._resume()

    def _step_endpoints(self) -> None:
        now = self._endpoint_time()
        for endpoint in self.endpoints.values():
            endpoint.step(now)

    def _start_gate(self, stop: threading.Event) -> None:
        deadline = time.monotonic() + self.settings.startup_timeout_wall_s
        # With endpoints the robots' firmware runs at the control rate while the world waits.
        period = 0.5
        if self.endpoints:
            period = self.world.control_period_s / (self.speed or 1.0)
            self._pause()
        next_publish = time.monotonic()
        try:
            while not stop.is_set():
                if time.monotonic() >= next_publish:
                    self._publish_obstacles(0.0, force=True)
                    self._publish_states(0.0)
                    self._publish_clock(0.0, 0)
                    next_publish = time.monotonic() + 0.5
                self._step_endpoints()
                with self._condition:
                    self._condition.wait_for(
                        lambda: self._gate_open() or self._mission_state is not None,
                        timeout=period)
                    if self._gate_open() or self._mission_state is not None:
                        return  # started; or ended before it started (e.g. refused unsafe)
                    missing = sorted(set(self.expected_agents) - self._agents_ready())
                    planner = self._planner_present
                if time.monotonic() > deadline:
                    logger.warning("start gate timed out; missing agents %s, planner %s",
                                   missing, "up" if planner else "missing")
                    return
        finally:
            self._resume()
            self.paused_wall_s = 0.0  # the run's pauses count from the gate on

    def _barrier(self, t: float, stop: threading.Event) -> None:
        """Lockstep: wait for every present agent's command and the planner's tick at ``t``."""
        def answered() -> bool:
            agents = all(self._command_stamps.get(robot_id, -math.inf) >= t - 1e-9
                         for robot_id in self._agents_present)
            planner = (not self._planner_present) or self._planner_stamp >= t - 1e-9
            return (agents and planner) or stop.is_set()

        with self._condition:
            if self._condition.wait_for(answered, timeout=self.settings.lockstep_timeout_wall_s):
                return
            for robot_id in sorted(self._agents_present):
                if self._command_stamps.get(robot_id, -math.inf) < t - 1e-9:
                    self._agents_present.discard(robot_id)
                    self.absences[robot_id] = self.absences.get(robot_id, 0) + 1
                    logger.warning("agent %s did not answer at %.3f s; not waiting for it",
                                   robot_id, t)
            if self._planner_present and self._planner_stamp < t - 1e-9:
                self._planner_present = False
                self.absences[self.planner_id] = self.absences.get(self.planner_id, 0) + 1
                logger.warning("planner did not answer at %.3f s; not waiting for it", t)

    # ------------------------------------------------------------ loop
    def run(self, stop: threading.Event) -> dict[str, Any]:
        """Run the mission to its end (see the module docstring); returns the physics report."""
        settings = self.settings
        steps_per_mocap = settings.control_hz // settings.mocap_hz
        world = self.world
        period = world.control_period_s
        clearance_every = max(1, round(settings.clearance_period_s / period))
        status_every = max(1, round(settings.status_period_s / period))
        obstacles_every = max(1, round(settings.obstacle_period_s / period))
        viz_every = max(1, round(settings.viz_period_s / period))
        self._start_gate(stop)
        wall_start = time.monotonic()
        self._check_physics(0.0, True)
        self._log_poses(0.0)
        step, end_at = 0, None
        final = "aborted"
        while True:
            t = world.sim_time_s
            if self.speed is None and step % steps_per_mocap == 0:
                self._barrier(t, stop)
            elif self.endpoints and step % steps_per_mocap == 0:
                self._wait_for_planner(t, stop)
            if stop.is_set():
                final = "aborted"
                break
            step = self._control_step(step, steps_per_mocap, obstacles_every)
            t = world.sim_time_s
            self._check_physics(t, step % clearance_every == 0)
            if step % viz_every == 0:
                self._log_poses(t)
            if step % status_every == 0:
                self._publish_report("running", time.monotonic() - wall_start)
            if self.speed is not None:
                self._pace(stop, wall_start, t)
            elif self._degraded():
                stop.wait(period)
            with self._condition:
                mission = self._mission_state
            if mission is not None and end_at is None:
                end_at = t + settings.linger_s
            if end_at is not None and t >= end_at - 1e-9:
                final = "succeeded" if not self._contact_pairs and mission == "succeeded" \
                    else "failed"
                break
            if t >= settings.max_sim_time_s - 1e-9:
                logger.warning("max_sim_time_s %.1f s reached before the mission ended",
                               settings.max_sim_time_s)
                final = "failed"
                break
        self._check_physics(world.sim_time_s, True)
        report = self._publish_report(final, time.monotonic() - wall_start)
        report["mission_summary"] = self._mission_summary
        if self.endpoints:
            report["released"] = self._release(stop, wall_start, step)
            self.close()
        logger.info("sim done: %s", json.dumps({k: report[k] for k in (
            "state", "collision_free", "min_clearance_m", "sim_time_s", "wall_time_s")}))
        return report

    def _control_step(self, step: int, steps_per_mocap: int, obstacles_every: int) -> int:
        """Apply the commands, step the endpoints and the physics, then publish obstacles,
        states (every ``steps_per_mocap``) and the clock; returns the new step count."""
        self._apply_commands()
        self._step_endpoints()
        self.world.step_control()
        step += 1
        t = self.world.sim_time_s
        self._publish_obstacles(t, force=step % obstacles_every == 0)
        if step % steps_per_mocap == 0:
            self._publish_states(t)
        self._publish_clock(t, step)
        return step

    def _pace(self, stop: threading.Event, wall_start: float, t: float) -> None:
        """Real-time factor: wait until sim time ``t`` is due (pauses of the world excluded)."""
        delay = wall_start + self.paused_wall_s + t / (self.speed or 1.0) - time.monotonic()
        if delay > 0:
            stop.wait(delay)

    def _release(self, stop: threading.Event, wall_start: float, step: int) -> dict[str, bool]:
        """After the mission: run on until every endpoint robot is released (or the timeout).

        The drivers land and disarm (PX4) or close (Pioneer) when the mission ends; the world
        must keep moving meanwhile. Obstacles, states and clock are published as before; no
        report.
        """
        world = self.world
        steps_per_mocap = self.settings.control_hz // self.settings.mocap_hz
        obstacles_every = max(1, round(self.settings.obstacle_period_s / world.control_period_s))
        deadline = world.sim_time_s + self.settings.release_timeout_s
        released_at: float | None = None
        while not stop.is_set() and world.sim_time_s < deadline - 1e-9:
            if released_at is None and all(endpoint.released
                                           for endpoint in self.endpoints.values()):
                released_at = world.sim_time_s
            if released_at is not None and world.sim_time_s >= released_at + _RELEASE_LINGER_S:
                break
            step = self._control_step(step, steps_per_mocap, obstacles_every)
            self._pace(stop, wall_start, world.sim_time_s)
        self.released = {robot_id: endpoint.released
                         for robot_id, endpoint in self.endpoints.items()}
        for robot_id, endpoint in self.endpoints.items():
            status = endpoint.status()
            if endpoint.released:
                logger.info("%s released at %.2f s: %s", robot_id, world.sim_time_s, status)
            else:
                logger.warning("%s not released %.1f s after the mission: %s", robot_id,
                               self.settings.release_timeout_s, status)
        return dict(self.released)

    def close(self) -> None:
        """Close the protocol endpoints (idempotent); the world is the caller's."""
        for endpoint in self.endpoints.values():
            endpoint.close()
