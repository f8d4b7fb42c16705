"""The real drivers in the stack, piece by piece (no processes): the ``"arm"`` command, building
drivers by name, the sim's protocol endpoints, the launcher's driver plan and the driven agent.

The whole stack over these pieces is ``tests/test_stack_drivers.py``.
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from typing import Any

import numpy as np
import pytest

from agents.agent import Agent, AgentSettings
from agents.driven import BusArmLink, DrivenAgentNode, ground_twist, predict_state
from bus import keys, schema
from bus.robots import AERIAL_STATE_NAMES
from bus.setup import SimSetup
from drivers.base import (
    AerialSetpoint,
    ArmSetpoint,
    Driver,
    DriverError,
    aerial_command,
    arm_command,
    hold_command,
    parse_command,
)
from drivers.factory import make_driver
from drivers.pioneer import PioneerDriver
from drivers.px4 import Px4Driver, Px4DriverSettings
from sim.endpoints import EndpointSpec, check_speed
from sim.node import SimNode, SimSettings, build_world
from stack.launch import load_stack
from stack.launch_drivers import DriverPlan


class FakeBus:
    """Just enough of :class:`bus.node.Bus`: callbacks kept by key, publications recorded."""

    def __init__(self) -> None:
        self.callbacks: dict[str, Any] = {}
        self.published: list[tuple[str, schema.Message]] = []
        self.dropped = 0
        self._lock = threading.Lock()

    def subscribe(self, key: str, callback: Any, _type: Any = None) -> None:
        self.callbacks[key] = callback

    def publish(self, key: str, message: schema.Message, *, block: bool = False) -> None:
        schema.encode(message)  # what would go on the wire must encode
        with self._lock:
            self.published.append((key, message))

    def deliver(self, key: str, message: schema.Message) -> None:
        self.callbacks[key](message)

    def on(self, key: str) -> list[schema.Message]:
        with self._lock:
            return [message for published, message in self.published if published == key]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# ------------------------------------------------------------------ the arm command


def test_arm_commands_carry_two_or_four_joints_and_nothing_else():
    command = arm_command(1.5, "hexacopter_1", [0.2, -0.3])
    assert command.kind == "arm" and command.stamp == 1.5
    decoded = schema.decode(schema.encode(command))  # "arm" is a wire kind
    setpoint = parse_command(decoded)
    assert isinstance(setpoint, ArmSetpoint)
    np.testing.assert_allclose(setpoint.joints_rad, [0.2, -0.3])
    assert parse_command(arm_command(0.0, "pioneer", [0.0, 0.1, 0.2, 0.3])).joints_rad.shape == (4,)
    with pytest.raises(ValueError, match="2 \\(aerial\\) or 4 \\(ground\\)"):
        parse_command(schema.Command(0.0, "r", "arm", [0.1, 0.2, 0.3]))
    with pytest.raises(ValueError, match="ArmSetpoint.joints_rad"):
        arm_command(0.0, "r", [0.1, math.nan])
    with pytest.raises(ValueError, match="shape"):
        arm_command(0.0, "r", [0.1])


def test_the_sim_driver_takes_arm_commands_and_robot_drivers_do_not():
    sent = []

    class Recording(Driver):
        name = "sim"
        command_kinds = make_driver("sim", "r", bus=FakeBus()).command_kinds

        def _send(self, command: schema.Command) -> None:
            sent.append(command)

    Recording("r").send(arm_command(0.0, "r", [0.0, 0.0]))
    assert sent[0].kind == "arm"
    for driver in (Px4Driver("r", "udpin://127.0.0.1:14999"),
                   PioneerDriver("r", "tcp://127.0.0.1:8101")):
        with pytest.raises(DriverError, match="does not accept 'arm'"):
            driver.send(arm_command(0.0, "r", [0.0, 0.0]))
        driver.close()


def test_make_driver_builds_px4_and_pioneer_drivers_and_names_bad_options():
    px4 = make_driver("px4", "h1", url="udpin://127.0.0.1:14541",
                      settings=Px4DriverSettings(hold_then_land_s=2.0))
    assert isinstance(px4, Px4Driver) and px4.settings.hold_then_land_s == 2.0
    pioneer = make_driver("pioneer", "p1", url="tcp://127.0.0.1:8102",
                          settings={"origin_pose": (1.0, 2.0, 0.5)})
    assert isinstance(pioneer, PioneerDriver)
    assert pioneer.settings.origin_pose == (1.0, 2.0, 0.5)
    for driver in (px4, pioneer):
        assert not driver.started if hasattr(driver, "started") else True
        driver.close()
    with pytest.raises(ValueError, match="needs url="):
        make_driver("px4", "h1")
    with pytest.raises(ValueError, match="unknown \\['bus'\\]"):
        make_driver("pioneer", "p1", url="tcp://127.0.0.1:8101", bus=object())
    with pytest.raises(ValueError, match="deprecated"):
        make_driver("px4", "h1", url="udp://127.0.0.1:14540")
    with pytest.raises(ValueError, match="tcp:// or serial://"):
        make_driver("pioneer", "p1", url="http://127.0.0.1:8101")


# ------------------------------------------------------------------ the sim's endpoints


def test_endpoint_specs_parse_and_lockstep_is_refused():
    spec = EndpointSpec.parse("hexacopter_1=px4:14540")
    assert (spec.robot_id, spec.protocol, spec.port) == ("hexacopter_1", "px4", 14540)
    assert spec.url == "udpin://127.0.0.1:14540" and spec.option() == "hexacopter_1=px4:14540"
    assert EndpointSpec.parse("pioneer=pioneer:8101").url == "tcp://127.0.0.1:8101"
    for text in ("hexacopter_1", "h=px4", "h=px4:port", "h=mavros:14540"):
        with pytest.raises(ValueError, match="--endpoint|protocol: must be"):
            EndpointSpec.parse(text)
    with pytest.raises(ValueError, match="port: must be"):
        EndpointSpec("h", "px4", 0)
    with pytest.raises(ValueError, match="--speed: .*real-time factor"):
        check_speed(None, [spec])
    check_speed(None, [])
    check_speed(1.0, [spec])


@pytest.mark.parametrize("speed", [0.0, -1.0, math.inf, True, "1"])
def test_the_sim_node_speed_is_a_number_above_zero_or_none(speed):
    # the speed is the first thing SimNode checks: no world or bus needed
    with pytest.raises(ValueError) as error:
        SimNode(None, None, None, [], speed=speed)
    assert str(error.value) == (f"speed: must be a finite number > 0 or None (lockstep), "
                                f"got {speed!r}")


@pytest.fixture
def aerial_world():
    settings = SimSettings(command_timeout_s=0.05)
    world = build_world(SimSetup("aerial_transport", (-3.0, 0.0, 1.0, 0.0),
                                 ((0.0, 0.0), (0.0, 0.0))), settings)
    yield world, settings
    world.close()


def test_a_robot_with_an_endpoint_takes_only_arm_commands_and_gets_no_watchdog(aerial_world):
    world, settings = aerial_world
    bus = FakeBus()
    spec = EndpointSpec("hexacopter_1", "px4", free_udp_port())
    with pytest.raises(ValueError, match="--speed"):
        SimNode(bus, world, settings, ["hexacopter_1"], speed=None, endpoints=[spec])
    with pytest.raises(ValueError, match="no robot 'ghost'"):
        SimNode(bus, world, settings, [], speed=1.0, endpoints=[EndpointSpec("ghost", "px4",
                                                                             spec.port)])
    with pytest.raises(ValueError, match="Pioneer protocol drives ground robots"):
        SimNode(bus, world, settings, [], speed=1.0,
                endpoints=[EndpointSpec("hexacopter_2", "pioneer", spec.port)])
    node = SimNode(bus, world, settings, ["hexacopter_1", "hexacopter_2"], speed=1.0,
                   endpoints=[spec])
    try:
        robot = world.robots["hexacopter_1"]
        start = robot.state(0.0).position_m.copy()
        away = AerialSetpoint(start + [1.0, 0.0, 0.0], 0.0, np.zeros(3), np.zeros(3),
                              np.zeros(2))
        on_bus = bus.callbacks[keys.wildcard("robot", "command")]
        on_bus(aerial_command(0.0, "hexacopter_1", away))  # refused: the endpoint drives it
        assert node.command_errors == 1
        on_bus(arm_command(0.0, "hexacopter_1", [0.4, -0.3, 0.0, 0.0]))  # 4 joints: refused
        assert node.command_errors == 2
        on_bus(arm_command(0.0, "hexacopter_1", [0.4, -0.3]))
        on_bus(hold_command(0.0, "hexacopter_2", _hold(world, "hexacopter_2")))
        for _ in range(100):  # 1 s: far past command_timeout_s for hexacopter_2
            node._apply_commands()
            node._step_endpoints()
            world.step_control()
        state = robot.state(world.sim_time_s)
        # The servos went to the targets (relative to a level body, against the bar's load).
        np.testing.assert_allclose(state.joint_positions_rad, [0.4, -0.3], atol=0.1)
        # The refused set-point was 1 m away; the arm moving the bar shifts the vehicle a bit.
        assert np.linalg.norm(state.position_m - start) < 0.2
        # The sim-driven robot's watchdog tripped; the endpoint robot has none.
        assert node.watchdog_holds == {"hexacopter_2": 1}
        # Its agent is not present until its driver has started the vehicle.
        assert "hexacopter_1" not in node._agents_ready()
        status = node.report("running", 1.0)["endpoints"]["hexacopter_1"]
        assert status["protocol"] == "px4" and status["armed"] is False
        assert status["url"] == spec.url
    finally:
        node.close()


def _hold(world: Any, robot_id: str) -> Any:
    from drivers.base import HoldSetpoint

    state = world.robots[robot_id].state(0.0)
    return HoldSetpoint(state.position_m, state.yaw_rad)


def test_a_px4_driver_starts_the_endpoint_robot_and_flies_it_without_bus_commands(aerial_world):
    world, settings = aerial_world
    bus = FakeBus()
    spec = EndpointSpec("hexacopter_1", "px4", free_udp_port())
    node = SimNode(bus, world, settings, ["hexacopter_1"], speed=1.0, endpoints=[spec])
    stop = threading.Event()
    error: list[BaseException] = []

    def firmware() -> None:  # the start gate's stepping: world still, endpoints on wall time
        try:
            node._pause()
            while not stop.is_set() and not node.endpoints["hexacopter_1"].ready:
                node._step_endpoints()
                time.sleep(0.01)
            node._resume()
            while not stop.is_set():
                node._apply_commands()
                node._step_endpoints()
                world.step_control()
                time.sleep(0.005)
        except BaseException as problem:  # noqa: BLE001 - reported below
            error.append(problem)

    thread = threading.Thread(target=firmware, daemon=True)
    thread.start()
    driver = Px4Driver("hexacopter_1", spec.url,
                       Px4DriverSettings(connect_timeout_s=10.0, retry_pause_s=0.05))
    try:
        driver.start()
        deadline = time.monotonic() + 10.0
        while "hexacopter_1" not in node._agents_ready():
            assert time.monotonic() < deadline, "the endpoint never counted as driven"
            time.sleep(0.02)
        state = driver.latest_state(0.0)
        target = state.position_m + [0.0, 0.0, 0.3]
        deadline = time.monotonic() + 15.0
        while True:
            driver.send(aerial_command(0.0, "hexacopter_1", AerialSetpoint(
                target, 0.0, np.zeros(3), np.zeros(3), np.zeros(2))))
            truth = world.robots["hexacopter_1"].state(0.0).position_m
            if abs(truth[2] - target[2]) < 0.05:
                break
            assert time.monotonic() < deadline, f"the vehicle did not climb: {truth}"
            time.sleep(0.02)
        telemetry = driver.latest_state(0.0).position_m
        np.testing.assert_allclose(telemetry, truth, atol=0.05)  # same frame as the sim's
        assert node.endpoints["hexacopter_1"].status()["setpoints"] > 0
        assert not bus.on(keys.robot_command("hexacopter_1"))
        assert node.command_errors == 0 and not node.watchdog_holds
    finally:
        driver.close()
        stop.set()
        thread.join(10.0)
        node.close()
    assert not error, error


# ------------------------------------------------------------------ the launcher's plan


def test_driver_plans_choose_drivers_ports_and_agent_command_lines():
    aerial = load_stack("aerial-transport")
    plan = DriverPlan.make(aerial, "px4")
    assert plan.drivers == {"hexacopter_1": "px4", "hexacopter_2": "px4"}
    ports = [spec.port for spec in plan.endpoints.values()]
    assert len(set(ports)) == 2
    fixed = DriverPlan.make(aerial, "hexacopter_2=px4", fixed_ports=True,
                            external=["hexacopter_2"])
    assert fixed.drivers == {"hexacopter_1": "sim", "hexacopter_2": "px4"}
    assert fixed.endpoints["hexacopter_2"].port == 14540
    assert fixed.sim_arguments() == ["--endpoint", "hexacopter_2=px4:14540"]
    arguments = fixed.agent_arguments("hexacopter_2", ["agent", "--robot", "hexacopter_2",
                                                       "--driver", "sim", "--stack", "x.toml"])
    assert arguments == ["agent", "--robot", "hexacopter_2", "--driver", "px4", "--stack",
                         "x.toml", "--connect", "udpin://127.0.0.1:14540"]
    command = fixed.agent_command("hexacopter_2", arguments[:6], "tcp/127.0.0.1:7500")
    assert command.startswith("pdmp agent --robot hexacopter_2 --driver px4")
    assert command.endswith("--zenoh tcp/127.0.0.1:7500")
    assert fixed.agent_arguments("hexacopter_1", ["agent", "--driver", "sim"]) == [
        "agent", "--driver", "sim"]
    assert fixed.release_timeout_s > 0
    for drivers, message in (("pioneer", "has no ground robot"), ("ros", "must be one of"),
                             ("hexacopter_1=pioneer", "pioneer drives ground robots"),
                             ("ghost=px4", "no agent for robot 'ghost'")):
        with pytest.raises(ValueError, match=message):
            DriverPlan.make(aerial, drivers)
    with pytest.raises(ValueError, match="--external-agent"):
        DriverPlan.make(aerial, "px4", external=["ghost"])
    tracks = DriverPlan.make(load_stack("tracks"), "pioneer", fixed_ports=True)
    assert tracks.endpoints["pioneer"].url == "tcp://127.0.0.1:8101"
    assert tracks.origins == {"pioneer": (0.0, 0.0, 0.0)}
    assert tracks.agent_arguments("pioneer", ["agent", "--driver", "sim"])[-1:] == [
        "--origin=0.0,0.0,0.0"]
    assert DriverPlan.make(load_stack("tracks"), "sim").endpoints == {}


def test_agent_settings_of_a_driver_table_override_the_agent_table():
    from agents.main import agent_settings, driver_settings

    table = {"planner_timeout_s": 0.1, "px4": {"planner_timeout_s": 0.5, "hold_then_land_s": 3.0},
             "pioneer": {"sip_timeout_s": 0.7}}
    assert agent_settings("h", "auto", table).planner_timeout_s == 0.1
    assert agent_settings("h", "auto", table, "px4").planner_timeout_s == 0.5
    assert driver_settings("px4", table, None).hold_then_land_s == 3.0
    pioneer = driver_settings("pioneer", table, (1.0, 2.0, 0.0), "tcp://127.0.0.1:8101")
    assert pioneer.sip_timeout_s == 0.7 and pioneer.origin_pose == (1.0, 2.0, 0.0)
    assert pioneer.min_send_interval_s < 0.1  # over TCP
    serial = driver_settings("pioneer", table, None, "serial:///dev/ttyUSB0")
    assert serial.min_send_interval_s == 0.1
    with pytest.raises(ValueError, match="agent.px4"):
        driver_settings("px4", {"px4": {"no_such_setting": 1}}, None)


# ------------------------------------------------------------------ the driven agent


def test_prediction_dead_reckons_the_telemetry_over_its_age():
    yaw = 0.7
    state = schema.RobotState(1.0, "g", [1.0, 2.0, 0.0], [0, 0, math.sin(yaw / 2),
                                                          math.cos(yaw / 2)],
                              [math.cos(yaw), math.sin(yaw), 0.0], [0.0, 0.0, 0.5])
    # Commanded stop: the slower twist is zero, the pose stays.
    assert ground_twist(state, (0.0, 0.0)) == (0.0, 0.0)
    assert predict_state(state, 0.1, (0.0, 0.0)).position_m == pytest.approx([1.0, 2.0, 0.0])
    # Commanded faster than measured: the measured (slower) speed and turn are kept.
    twist = ground_twist(state, (2.0, 1.0))
    assert twist == pytest.approx((1.0, 0.5))
    ahead = predict_state(state, 0.1, twist)
    heading = yaw + 0.5 * 0.5 * 0.1
    np.testing.assert_allclose(ahead.position_m, [1.0 + 0.1 * math.cos(heading),
                                                  2.0 + 0.1 * math.sin(heading), 0.0])
    assert 2 * math.atan2(ahead.quaternion_xyzw[2], ahead.quaternion_xyzw[3]) == (
        pytest.approx(yaw + 0.05))
    # Aerial: along the measured velocity; the age is capped.
    flying = schema.RobotState(1.0, "a", [0.0, 0.0, 1.0], [0, 0, 0, 1], [1.0, 0.0, -0.5],
                               [0.0, 0.0, 0.0])
    np.testing.assert_allclose(predict_state(flying, 10.0).position_m, [0.25, 0.0, 0.875])
    assert predict_state(flying, math.inf) is flying


def test_the_bus_arm_link_sends_changes_at_once_and_the_rest_at_its_period():
    bus = FakeBus()
    link = BusArmLink(bus, "h1", period_s=0.2)
    for stamp in np.arange(0.0, 1.0, 0.01):
        link(float(stamp), np.array([0.1, 0.2]))
    link(1.0, np.array([0.1, 0.25]))
    sent = bus.on(keys.robot_command("h1"))
    assert all(message.kind == "arm" for message in sent)
    assert [round(message.stamp, 2) for message in sent] == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    np.testing.assert_allclose(sent[-1].values, [0.1, 0.25])


class FakePx4(Driver):
    """A PX4-like driver: telemetry from a point that jumps to each set-point."""

    name = "px4"
    command_kinds = ("position", "hold")
    starts = 0

    def __init__(self, robot_id: str, arm_link: Any, fail: bool) -> None:
        super().__init__(robot_id)
        self.url = "udpin://127.0.0.1:1"
        self.arm_link = arm_link
        self.fail = fail
        self.position = np.array([0.0, 0.0, 1.0])
        self.sent: list[schema.Command] = []
        self.holds: list[float] = []
        self.events: list[dict[str, str]] = []
        self.finished = False
        self.telemetry_age_s = 0.0
        self.link_ok = True
        self.flight_mode, self.armed = "offboard", True

    def start(self) -> None:
        FakePx4.starts += 1
        if self.fail:
            self.events.append({"kind": "refused", "reason": "arm: DENIED"})
            raise DriverError("px4 driver: arm failed: DENIED")

    def _send(self, command: schema.Command) -> None:
        self.sent.append(command)
        if command.kind == "position":
            self.position = np.array(command.values[:3])
            self.arm_link(command.stamp, command.values[10:12])

    def latest_state(self, now_s: float) -> schema.RobotState:
        return schema.RobotState(now_s, self.robot_id, self.position, [0, 0, 0, 1],
                                 np.zeros(3), np.zeros(3))

    def pop_events(self) -> list[dict[str, str]]:
        events, self.events = self.events, []
        return events

    def hold_then_land(self, now_s: float) -> str:
        self.holds.append(now_s)
        return "landing" if now_s - self.holds[0] >= 0.5 else "holding"

    def finish(self) -> None:
        self.finished = True
        self.close()


def test_the_driven_agent_starts_tracks_holds_then_lands_and_reports_driver_events():
    bus = FakeBus()
    drivers: list[FakePx4] = []
    arm = BusArmLink(bus, "h1")

    def make() -> FakePx4:
        drivers.append(FakePx4("h1", arm, fail=not drivers))  # the first start fails
        return drivers[-1]

    agent = Agent(AgentSettings("h1", planner_timeout_s=0.2, control_hz=100.0))
    node = DrivenAgentNode(bus, agent, make, mission_id="main", start_retry_wall_s=0.05)
    stop = threading.Event()
    result: dict[str, Any] = {}
    thread = threading.Thread(target=lambda: result.update(node.run(stop)), daemon=True)
    thread.start()
    samples = 400
    line = np.zeros((samples, 6))
    line[:, 0] = 0.01 * np.arange(samples)
    line[:, 2] = 1.0
    velocities = np.zeros_like(line)
    velocities[:, 0] = 1.0
    trajectory = schema.Trajectory(0.0, "h1", 1, "go", 0.0, 0.01, list(AERIAL_STATE_NAMES), line,
                                   velocities)
    clock, planner = keys.clock(), keys.wildcard("planner", "heartbeat")
    try:
        deadline = time.monotonic() + 10.0
        while len(drivers) < 2 or not drivers[1].sent:
            assert time.monotonic() < deadline, "the agent never started its second driver"
            bus.deliver(clock, schema.Clock(0.0, 0))
            time.sleep(0.01)
        bus.deliver(keys.robot_trajectory("h1"), trajectory)
        t = 0.0
        for step in range(150):  # tracking, with the planner alive
            t = 0.01 * step
            bus.deliver(planner, schema.Heartbeat(t, "main", "ok"))
            bus.deliver(clock, schema.Clock(t, step))
            time.sleep(0.01)
        driver = drivers[1]
        assert [c.kind for c in driver.sent[-10:]] == ["position"] * 10
        assert driver.position[0] > 0.5  # it followed the line
        assert bus.on(keys.robot_command("h1"))[0].kind == "arm"
        for step in range(150, 300):  # the planner is gone: hold, then land after 0.5 s
            bus.deliver(clock, schema.Clock(0.01 * step, step))
            time.sleep(0.01)
            if node._failsafe_landing:
                break
        assert driver.holds and node._failsafe_landing
        assert driver.holds[-1] - driver.holds[0] >= 0.5
        bus.deliver(keys.mission_status("main"), schema.MissionStatus(3.0, "aborted"))
        deadline = time.monotonic() + 5.0
        while not driver.finished:
            assert time.monotonic() < deadline, "the driver was not finished"
            time.sleep(0.01)
    finally:
        stop.set()
        thread.join(10.0)
    assert FakePx4.starts >= 2
    heartbeats = [json.loads(message.detail) | {"status": message.status}
                  for message in bus.on(keys.robot_heartbeat("h1"))]
    assert any(beat["status"] == "error" and "arm failed: DENIED" in beat["reason"]
               for beat in heartbeats)
    assert any(beat.get("driver_event", {}).get("kind") == "refused" for beat in heartbeats)
    assert any("failsafe landing" in beat["reason"] for beat in heartbeats)
    assert heartbeats[-1]["status"] == "stopping"
    assert heartbeats[-1]["driver"]["finished"] == "landed and disarmed"
    assert result["finished"] == "landed and disarmed" and result["start_attempts"] == 2
    assert result["driver_events"] == {"refused": 1}



class FaultyPx4(FakePx4):
    """A driver that can say it keeps its robot stopped (as a Pioneer does on a stall)."""

    fault: str | None = None


def test_the_driven_agent_holds_while_its_driver_keeps_the_robot_stopped():
    bus = FakeBus()
    drivers: list[FaultyPx4] = []

    def make() -> FaultyPx4:
        drivers.append(FaultyPx4("h1", BusArmLink(bus, "h1"), fail=False))
        return drivers[-1]

    agent = Agent(AgentSettings("h1", planner_timeout_s=0.2, control_hz=100.0,
                                heartbeat_period_s=10.0))  # only the announcements in between
    node = DrivenAgentNode(bus, agent, make, mission_id="main")
    stop = threading.Event()
    thread = threading.Thread(target=lambda: node.run(stop), daemon=True)
    thread.start()
    line = np.zeros((400, 6))
    line[:, 0], line[:, 2] = 0.01 * np.arange(400), 1.0
    trajectory = schema.Trajectory(0.0, "h1", 1, "go", 0.0, 0.01, list(AERIAL_STATE_NAMES), line,
                                   np.zeros_like(line))
    clock, planner = keys.clock(), keys.wildcard("planner", "heartbeat")

    def run(first: int, last: int) -> None:
        for step in range(first, last):
            bus.deliver(planner, schema.Heartbeat(0.01 * step, "main", "ok"))
            bus.deliver(clock, schema.Clock(0.01 * step, step))
            time.sleep(0.01)

    def statuses() -> list[tuple[str, str]]:
        return [(m.status, json.loads(m.detail)["reason"])
                for m in bus.on(keys.robot_heartbeat("h1"))]

    try:
        deadline = time.monotonic() + 10.0
        while not drivers or not drivers[0].sent:
            assert time.monotonic() < deadline, "the agent never started its driver"
            bus.deliver(clock, schema.Clock(0.0, 0))
            time.sleep(0.01)
        bus.deliver(keys.robot_trajectory("h1"), trajectory)
        run(1, 40)
        assert statuses()[-1][0] == "ok"
        drivers[0].fault = "a wheel stalled"
        run(40, 60)
        status, reason = statuses()[-1]
        assert status == "holding" and "keeps the robot stopped: a wheel stalled" in reason
        sent = len(drivers[0].sent)
        run(60, 70)
        assert len(drivers[0].sent) > sent  # set-points go on: the driver zeroes them itself
        drivers[0].fault = None
        run(70, 90)
        assert statuses()[-1][0] == "ok"  # announced when it ends too
    finally:
        stop.set()
        thread.join(10.0)
