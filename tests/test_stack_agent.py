"""Agents and drivers without processes: trajectory buffer, controllers, stale-hold logic,
set-point layouts, and the sim driver on a real (in-process) bus."""

from __future__ import annotations

import json
import math
import threading
import types

import numpy as np
import pytest

from agents.agent import Agent, AgentSettings
from agents.controllers import (
    AerialSetpointController,
    GroundPIController,
    GroundPIGains,
    TrajectoryBuffer,
)
from bus import keys, schema
from bus.frames import yaw_from_quaternion_xyzw
from bus.node import Bus
from bus.robots import AERIAL_STATE_NAMES, GROUND_STATE_NAMES, robot_kind_of
from bus.session import free_loopback_port, session_config
from drivers.base import (
    AerialSetpoint,
    Driver,
    DriverError,
    GroundSetpoint,
    HoldSetpoint,
    aerial_command,
    ground_command,
    hold_command,
    parse_command,
)
from drivers.factory import make_driver
from drivers.sim import SimDriver


def quaternion(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def state(t: float, position=(0.0, 0.0, 0.0), yaw: float = 0.0, robot: str = "r1",
          velocity=(0.0, 0.0, 0.0)) -> schema.RobotState:
    return schema.RobotState(t, robot, np.asarray(position, float), quaternion(yaw),
                             np.asarray(velocity, float), np.zeros(3))


def ground_trajectory(stamp: float, plan_id: int, t0: float = 0.0, samples: int = 101,
                      dt: float = 0.1, speed: float = 0.5, robot: str = "r1"
                      ) -> schema.Trajectory:
    """Straight line along +x at ``speed`` m/s."""
    times = np.arange(samples) * dt
    positions = np.column_stack([speed * times, np.zeros(samples), np.zeros(samples)])
    velocities = np.column_stack([np.full(samples, speed), np.zeros(samples), np.zeros(samples)])
    return schema.Trajectory(stamp, robot, plan_id, "line", t0, dt, list(GROUND_STATE_NAMES),
                             positions, velocities)


def heartbeat(t: float, status: str = "ok") -> schema.Heartbeat:
    return schema.Heartbeat(t, "main", status)


# ------------------------------------------------------------------ trajectory buffer


def test_buffer_interpolates_and_newer_plans_supersede():
    buffer = TrajectoryBuffer("r1")
    first = ground_trajectory(1.0, 0, t0=1.0)
    assert buffer.offer(first)
    desired = buffer.sample(1.0 + 0.25)  # between samples 2 and 3
    np.testing.assert_allclose(desired.positions, [0.125, 0.0, 0.0])
    np.testing.assert_allclose(desired.velocities, [0.5, 0.0, 0.0])
    np.testing.assert_allclose(desired.accelerations, [0.0, 0.0, 0.0])
    assert not desired.finished
    assert buffer.end_time_s == pytest.approx(11.0)
    before = buffer.sample(0.0)  # before t0: the first sample
    np.testing.assert_allclose(before.positions, [0.0, 0.0, 0.0])
    after = buffer.sample(12.0)
    np.testing.assert_allclose(after.positions, [5.0, 0.0, 0.0])
    np.testing.assert_allclose(after.velocities, 0.0)
    assert after.finished
    # Older stamp, or same stamp and smaller plan id: refused. A restarted planner (plan id 0)
    # with a later stamp wins.
    assert not buffer.offer(ground_trajectory(0.5, 7))
    assert not buffer.offer(ground_trajectory(1.0, 0))
    assert buffer.offer(ground_trajectory(1.0, 1))
    assert buffer.offer(ground_trajectory(2.0, 0))
    assert buffer.trajectory.stamp == 2.0
    with pytest.raises(ValueError, match="for robot 'r2'"):
        buffer.offer(ground_trajectory(3.0, 0, robot="r2"))
    with pytest.raises(ValueError, match="no trajectory"):
        TrajectoryBuffer("x").sample(0.0)


def test_accelerations_are_the_velocity_slope_of_the_segment():
    samples, dt = 11, 0.1
    times = np.arange(samples) * dt
    positions = np.column_stack([times**2, np.zeros((samples, 5))])
    velocities = np.column_stack([2 * times, np.zeros((samples, 5))])
    buffer = TrajectoryBuffer("a1")
    buffer.offer(schema.Trajectory(0.0, "a1", 0, "p", 0.0, dt, list(AERIAL_STATE_NAMES),
                                   positions, velocities))
    np.testing.assert_allclose(buffer.sample(0.55).accelerations[0], 2.0)
    setpoint = AerialSetpointController().update(buffer, 0.55)
    np.testing.assert_allclose(setpoint.acceleration_m_s2, [2.0, 0.0, 0.0])
    np.testing.assert_allclose(setpoint.velocity_m_s, [1.1, 0.0, 0.0])
    ahead = AerialSetpointController(lookahead_s=0.1).update(buffer, 0.55)
    np.testing.assert_allclose(ahead.velocity_m_s, [1.3, 0.0, 0.0])


def test_robot_kind_and_yaw():
    assert robot_kind_of(GROUND_STATE_NAMES) == "ground"
    assert robot_kind_of(list(AERIAL_STATE_NAMES)) == "aerial"
    with pytest.raises(ValueError, match="neither aerial"):
        robot_kind_of(["x", "y"])
    for yaw in (0.0, 0.7, -2.5, 3.1):
        assert yaw_from_quaternion_xyzw(quaternion(yaw)) == pytest.approx(yaw)


# ------------------------------------------------------------------ ground PI controller


def drive(controller: GroundPIController, trajectory: schema.Trajectory, start_pose,
          duration_s: float, dt: float = 0.01, lag_s: float = 0.0) -> np.ndarray:
    """Close the loop on a unicycle (optionally with a first-order speed lag); errors (T,)."""
    buffer = TrajectoryBuffer(trajectory.robot_id)
    buffer.offer(trajectory)
    x, y, heading = start_pose
    v_actual = w_actual = 0.0
    errors = []
    for k in range(int(round(duration_s / dt))):
        t = k * dt
        desired = buffer.sample(t)
        errors.append(math.hypot(desired.positions[0] - x, desired.positions[1] - y))
        command = controller.update(desired, np.array([x, y]), heading, dt)
        if lag_s > 0:
            v_actual += (command.linear_m_s - v_actual) * dt / lag_s
            w_actual += (command.angular_rad_s - w_actual) * dt / lag_s
        else:
            v_actual, w_actual = command.linear_m_s, command.angular_rad_s
        x += v_actual * math.cos(heading) * dt
        y += v_actual * math.sin(heading) * dt
        heading += w_actual * dt
    return np.array(errors)


def test_ground_pi_follows_a_circle_and_cancels_a_start_offset():
    radius, speed, samples, dt = 1.5, 0.6, 601, 0.05
    times = np.arange(samples) * dt
    angle = speed / radius * times
    positions = np.column_stack([radius * np.sin(angle), radius * (1 - np.cos(angle)), angle])
    velocities = np.column_stack([speed * np.cos(angle), speed * np.sin(angle),
                                  np.full(samples, speed / radius)])
    circle = schema.Trajectory(0.0, "r1", 0, "circle", 0.0, dt, list(GROUND_STATE_NAMES),
                               positions, velocities)
    errors = drive(GroundPIController(), circle, (0.0, 0.0, 0.0), 25.0)
    assert errors.max() < 0.01  # exact feed-forward: follows from the start
    offset = drive(GroundPIController(), circle, (-0.2, 0.1, 0.3), 25.0)
    assert offset[0] > 0.2
    assert offset[-500:].max() < 0.01  # the error decays (kp = 2/s)
    lagged = drive(GroundPIController(), circle, (0.0, 0.0, 0.0), 25.0, lag_s=0.05)
    assert lagged[-500:].max() < 0.03


def test_ground_pi_at_rest_on_the_reference_commands_nothing_and_limits_speed():
    controller = GroundPIController(GroundPIGains(max_linear_m_s=0.5, max_angular_rad_s=1.0))
    still = ground_trajectory(0.0, 0, speed=0.0)
    command = controller.update(sampled(still, 0.3), np.zeros(2), 0.0, 0.01)
    assert (command.linear_m_s, command.angular_rad_s) == (0.0, 0.0)
    far = ground_trajectory(0.0, 0, speed=3.0)
    command = controller.update(sampled(far, 5.0), np.zeros(2), 0.0, 0.01)
    assert command.linear_m_s == 0.5 and abs(command.angular_rad_s) <= 1.0
    with pytest.raises(ValueError, match="lookahead_m"):
        GroundPIGains(lookahead_m=0.0)


def sampled(trajectory: schema.Trajectory, t: float):
    buffer = TrajectoryBuffer(trajectory.robot_id)
    buffer.offer(trajectory)
    return buffer.sample(t)


# ------------------------------------------------------------------ agent state machine


def test_agent_holds_until_the_planner_is_up_then_tracks():
    agent = Agent(AgentSettings("r1"))
    step = agent.on_state(state(0.0))
    assert step.command.kind == "hold" and agent.status == "holding"
    assert agent.reason == "waiting for the planner"
    assert step.heartbeat is not None and step.heartbeat.status == "holding"
    np.testing.assert_allclose(step.command.values, [0.0, 0.0, 0.0, 0.0])
    agent.on_planner_heartbeat(heartbeat(0.0, "starting"))
    assert agent.on_state(state(0.01)).command.kind == "hold"
    agent.on_planner_heartbeat(heartbeat(0.02))
    assert agent.on_state(state(0.02)).command.kind == "hold"  # no trajectory yet
    assert agent.on_trajectory(ground_trajectory(0.02, 0, t0=0.02))
    step = agent.on_state(state(0.03))
    assert step.command.kind == "velocity" and agent.status == "ok"
    assert step.command.stamp == 0.03
    assert step.heartbeat is not None and step.heartbeat.status == "ok"
    assert agent.kind == "ground"
    detail = json.loads(step.heartbeat.detail)
    assert detail["plan_id"] == 0 and detail["reason"] == "tracking"


def test_agent_holds_when_the_planner_goes_stale_and_resumes_on_a_newer_plan():
    agent = Agent(AgentSettings("r1", planner_timeout_s=0.1))
    agent.on_planner_heartbeat(heartbeat(0.0))
    agent.on_trajectory(ground_trajectory(0.0, 0))
    statuses = []
    for k in range(30):  # planner heartbeats stop after t = 0.05
        t = round(k * 0.01, 2)
        if t <= 0.05:
            agent.on_planner_heartbeat(heartbeat(t))
        step = agent.on_state(state(t, position=(0.5 * t, 0.0, 0.0)))
        statuses.append((t, agent.status, step.command.kind))
    first_hold = next(t for t, status, _ in statuses if status == "holding")
    assert first_hold == pytest.approx(0.16)  # first state more than 0.1 s after 0.05
    assert all(kind == "hold" for t, _, kind in statuses if t >= first_hold)
    held = [step for step in statuses if step[1] == "holding"]
    assert len(held) == 30 - 16
    pose = agent.hold.position_m.copy()
    np.testing.assert_allclose(pose, [0.5 * 0.16, 0.0, 0.0])
    # The planner returns but the old plan is not resumed...
    agent.on_planner_heartbeat(heartbeat(0.3))
    assert agent.on_state(state(0.3)).command.kind == "hold"
    assert "planned after the hold" in agent.reason
    np.testing.assert_allclose(agent.on_state(state(0.3)).command.values[:3], pose)
    # ... a plan made after the hold is.
    agent.on_trajectory(ground_trajectory(0.3, 0, t0=0.3))
    assert agent.on_state(state(0.31)).command.kind == "velocity"


def test_a_plan_or_heartbeat_from_the_future_takes_nothing_over():
    """Six trajectories stamped far in the future took both aerial agents over for good: the
    newest stamp wins, so every later re-plan was refused."""
    agent = Agent(AgentSettings("r1", max_future_s=1.0))
    agent.on_planner_heartbeat(heartbeat(0.0))
    agent.on_state(state(0.0))
    assert agent.on_trajectory(ground_trajectory(0.0, 0))
    forged = ground_trajectory(1e6, 999, speed=-3.0)
    assert not agent.on_trajectory(forged)
    agent.on_planner_heartbeat(heartbeat(1e6, "ok"))  # a forged heartbeat is not believed
    assert agent.planner_stamp == 0.0 and agent.future_stamps == 2
    for k in range(1, 6):
        t = round(0.1 * k, 2)
        agent.on_planner_heartbeat(heartbeat(t))
        assert agent.on_trajectory(ground_trajectory(t, k, t0=t))  # later plans still win
        step = agent.on_state(state(t, position=(0.5 * t, 0.0, 0.0)))
        assert step.command.kind == "velocity"
    assert agent.buffer.trajectory.plan_id == 5
    # a plan just ahead of the states (a restarted agent) is offered once they catch up
    late = Agent(AgentSettings("r1", max_future_s=1.0))
    late.on_planner_heartbeat(heartbeat(0.0))
    assert not late.on_trajectory(ground_trajectory(5.0, 7, t0=5.0))
    late.on_planner_heartbeat(heartbeat(5.0))
    late.on_state(state(4.5))
    assert late.buffer.trajectory is not None and late.buffer.trajectory.plan_id == 7


def test_agent_holds_after_its_trajectory_ends_and_refuses_foreign_plans():
    agent = Agent(AgentSettings("r1", trajectory_timeout_s=0.5))
    agent.on_trajectory(ground_trajectory(0.0, 0, samples=11, dt=0.1))  # ends at 1.0 s
    for t in (1.0, 1.5):
        agent.on_planner_heartbeat(heartbeat(t))
        assert agent.on_state(state(t, position=(0.5, 0.0, 0.0))).command.kind == "velocity"
    agent.on_planner_heartbeat(heartbeat(1.51))
    assert agent.on_state(state(1.51)).command.kind == "hold"
    assert "trajectory ended" in agent.reason
    assert not agent.on_trajectory(ground_trajectory(2.0, 1, robot="r2"))
    aerial = schema.Trajectory(2.0, "r1", 2, "p", 2.0, 0.1, list(AERIAL_STATE_NAMES),
                               np.zeros((3, 6)), np.zeros((3, 6)))
    assert not agent.on_trajectory(aerial)  # a ground robot does not take aerial plans
    assert agent.rejected == 2
    with pytest.raises(ValueError, match="state of robot 'r2'"):
        agent.on_state(state(2.0, robot="r2"))


def test_agent_computes_set_points_at_its_control_rate():
    agent = Agent(AgentSettings("r1", control_hz=50.0))
    agent.on_trajectory(ground_trajectory(0.0, 0))
    values = []
    for k in range(6):
        t = round(k * 0.01, 2)
        agent.on_planner_heartbeat(heartbeat(t))
        step = agent.on_state(state(t, position=(0.0, 0.01 * k, 0.0)))
        values.append(step.command.values.copy())
        assert step.command.stamp == t  # every state is answered, stamped with its time
    assert np.array_equal(values[0], values[1]) and np.array_equal(values[2], values[3])
    assert not np.array_equal(values[1], values[2])


def test_the_tracking_error_is_taken_at_the_measurements_time_not_the_predictions():
    """A driven agent dead-reckons its telemetry over its age; a prediction that scheduling
    jitter put 0.2 m off is not the robot's deviation: with ``measured``, the error is the
    telemetry's against the reference at the telemetry's time."""
    line = ground_trajectory(0.0, 0)  # +x at 0.5 m/s
    measured_agent, predicted_agent = Agent(AgentSettings("r1")), Agent(AgentSettings("r1"))
    for agent in (measured_agent, predicted_agent):
        agent.on_trajectory(line)
        agent.on_planner_heartbeat(heartbeat(1.0))
    # On the reference at 0.9 s (x = 0.45 m); predicted to 1.0 s, but 0.2 m beyond it.
    predicted = state(1.0, position=(0.7, 0.0, 0.0), velocity=(0.5, 0.0, 0.0))
    measured_agent.on_state(predicted, measured=(0.9, [0.45, 0.0, 0.0]))
    predicted_agent.on_state(predicted)
    assert measured_agent.status == predicted_agent.status == "ok"
    assert measured_agent.tracking_error_m == pytest.approx(0.0, abs=1e-12)
    assert predicted_agent.tracking_error_m == pytest.approx(0.2, abs=1e-12)
    # A measurement off the reference counts in full, and the maximum keeps it.
    measured_agent.on_state(state(1.01, position=(0.5, 0.0, 0.0)),
                            measured=(0.91, [0.455, 0.1, 0.0]))
    assert measured_agent.tracking_error_m == pytest.approx(0.1, abs=1e-12)
    assert measured_agent.max_tracking_error_m == pytest.approx(0.1, abs=1e-12)


def test_agent_settings_are_checked():
    with pytest.raises(ValueError, match="kind"):
        AgentSettings("r1", kind="boat")
    with pytest.raises(ValueError, match="planner_timeout_s"):
        AgentSettings("r1", planner_timeout_s=0.0)
    with pytest.raises(ValueError, match="robot_id"):
        AgentSettings("")


# ------------------------------------------------------------------ drivers


def test_set_point_layouts_round_trip():
    aerial = AerialSetpoint([1, 2, 3], 0.5, [0.1, 0.2, 0.3], [0.0, 0.0, -0.5], [0.2, -0.2])
    command = aerial_command(1.5, "a1", aerial)
    assert command.kind == "position" and command.values.shape == (12,)
    back = parse_command(command)
    np.testing.assert_allclose(back.position_m, [1, 2, 3])
    np.testing.assert_allclose(back.acceleration_m_s2, [0, 0, -0.5])
    assert back.yaw_rad == 0.5
    ground = parse_command(ground_command(1.0, "g1", GroundSetpoint(0.4, -0.3)))
    assert (ground.linear_m_s, ground.angular_rad_s) == (0.4, -0.3)
    hold = parse_command(hold_command(1.0, "g1", HoldSetpoint([1.0, 2.0, 0.0], 1.2)))
    assert isinstance(hold, HoldSetpoint) and hold.yaw_rad == 1.2
    with pytest.raises(ValueError, match="must have 2 values for kind 'velocity', got 3"):
        parse_command(schema.Command(0.0, "g1", "velocity", [1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="velocity_m_s"):
        AerialSetpoint([1, 2, 3], 0.0, [0, 0], [0, 0, 0], [0, 0])


@pytest.mark.parametrize("kind", ["position", "velocity", "hold", "arm"])
def test_parse_command_refuses_a_0_d_values_naming_the_field(kind):
    # a Command refuses 0-d values itself; parse_command takes anything with kind and values
    command = types.SimpleNamespace(kind=kind, values=np.float64(0.4))
    with pytest.raises(ValueError, match=r"^Command\.values: must have .*, got shape \(\)$"):
        parse_command(command)


@pytest.mark.parametrize("yaw", ["0.5", True, None, [0.5]])
def test_set_point_yaw_must_be_a_number(yaw):
    with pytest.raises(ValueError, match=r"^AerialSetpoint\.yaw_rad: must be a finite number, "
                                         r"got "):
        AerialSetpoint([1, 2, 3], yaw, [0, 0, 0], [0, 0, 0], [0, 0])
    with pytest.raises(ValueError, match=r"^HoldSetpoint\.yaw_rad: must be a finite number, "
                                         r"got "):
        HoldSetpoint([1.0, 2.0, 0.0], yaw)
    assert HoldSetpoint([1.0, 2.0, 0.0], np.float32(0.5)).yaw_rad == 0.5
    assert type(HoldSetpoint([1.0, 2.0, 0.0], 1).yaw_rad) is float


@pytest.mark.parametrize("value", ["0.5", True, math.nan])
def test_ground_set_point_must_be_numbers(value):
    with pytest.raises(ValueError, match=r"^GroundSetpoint\.linear_m_s: must be a finite number"):
        GroundSetpoint(value, 0.0)
    with pytest.raises(ValueError, match=r"^GroundSetpoint\.angular_rad_s: must be a finite "):
        GroundSetpoint(0.0, value)


class RecordingDriver(Driver):
    name = "test"
    command_kinds = ("velocity", "hold")

    def __init__(self, robot_id: str) -> None:
        super().__init__(robot_id)
        self.sent: list[schema.Command] = []

    def _send(self, command: schema.Command) -> None:
        self.sent.append(command)


def test_driver_interface_checks_robot_kind_layout_and_closing():
    driver = RecordingDriver("g1")
    driver.send(ground_command(0.0, "g1", GroundSetpoint(0.1, 0.0)))
    assert len(driver.sent) == 1
    with pytest.raises(DriverError, match="command for 'g2'"):
        driver.send(ground_command(0.0, "g2", GroundSetpoint(0.1, 0.0)))
    aerial = aerial_command(0.0, "g1", AerialSetpoint([0, 0, 1], 0, [0, 0, 0], [0, 0, 0],
                                                      [0, 0]))
    with pytest.raises(DriverError, match="does not accept 'position'"):
        driver.send(aerial)
    with pytest.raises(ValueError, match="must have 2 values"):
        driver.send(schema.Command(0.0, "g1", "velocity", [1.0]))
    driver.close()
    with pytest.raises(DriverError, match="closed"):
        driver.send(ground_command(0.0, "g1", GroundSetpoint(0.1, 0.0)))
    assert len(driver.sent) == 1


def test_make_driver_builds_every_driver_kind_and_checks_its_options():
    from drivers.pioneer import PioneerDriver
    from drivers.px4 import Px4Driver

    for kind, url, cls in (("px4", "udpin://127.0.0.1:14540", Px4Driver),
                           ("pioneer", "tcp://127.0.0.1:8101", PioneerDriver)):
        driver = make_driver(kind, "r1", url=url)
        assert isinstance(driver, cls) and driver.url == url  # not started: nothing opened
        driver.close()
        with pytest.raises(ValueError, match="needs url="):
            make_driver(kind, "r1")
    with pytest.raises(ValueError, match="driver: must be one of"):
        make_driver("ros", "r1")
    with pytest.raises(ValueError, match="needs bus="):
        make_driver("sim", "r1")


def test_sim_driver_publishes_commands_on_the_robots_command_key():
    port = free_loopback_port()
    received, arrived = [], threading.Event()
    with (
        Bus(session_config(peer_port=port, environ={})) as agent_bus,
        Bus(session_config(peer_port=port, environ={})) as sim_bus,
    ):
        sim_bus.subscribe(keys.wildcard("robot", "command"),
                          lambda message: (received.append(message), arrived.set()),
                          schema.Command)
        driver = make_driver("sim", "pioneer", bus=agent_bus)
        assert isinstance(driver, SimDriver)
        assert driver.key == "pdmp/robot/pioneer/command"
        assert agent_bus.wait_for_subscribers(driver.key, 10.0)
        driver.send(ground_command(2.5, "pioneer", GroundSetpoint(0.3, 0.1)))
        assert arrived.wait(10.0)
    assert received[0].stamp == 2.5 and received[0].kind == "velocity"
    np.testing.assert_allclose(received[0].values, [0.3, 0.1])
    assert driver.sent == 1
