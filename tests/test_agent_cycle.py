"""The agent's control cycle made cheap (issue 15, soak) without changing what it computes.

- The codec's fast paths (bus.schema: a plan per distinct metadata) give the bytes and messages
  of the full path, and refuse what it refuses, with its error.
- The trajectory sampling and the ground PI controller in scalar arithmetic are bit-identical
  to the numpy row arithmetic they replace (kept below as the reference).
- The driver's layout check still refuses every wrong layout with parse_command's error.
- bench/soak.py runs end to end through a real router (a few seconds; counts only).
"""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.controllers import (
    _LIST_ROWS_MAX_VALUES,
    DesiredState,
    GroundPIController,
    GroundPIGains,
    TrajectoryBuffer,
)
from bus import codec, schema
from bus.frames import yaw_from_quaternion_xyzw
from bus.schema import MessageError
from drivers.base import Driver, GroundSetpoint

ROOT = Path(__file__).resolve().parent.parent


# ---------------------------------------------------------------- codec fast paths


def _state(t: float, position=(1.0, 2.0, 3.0), quaternion=(0.0, 0.0, 0.0, 1.0)):
    return schema.RobotState(t, "r1", list(position), list(quaternion), [0.1, 0.2, 0.3],
                             [0.0, 0.0, 0.5])


def _messages(t: float) -> list[schema.Message]:
    return [
        _state(t),
        schema.RobotState(t, "r1", [1, 2, 3], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0], [0.1, 0.2]),
        schema.Command(t, "r1", "velocity", [0.5, -0.1]),
        schema.Command(t, "r1", "hold", np.zeros(0)),
        schema.Heartbeat(t, "main", "ok"),
        schema.Clock(t, 7),
        schema.Trajectory(t, "r1", 2, "U", 0.5, 0.1, ["x", "y", "heading"],
                          np.arange(12.0).reshape(4, 3), np.ones((4, 3))),
        schema.Phase(t, "main", "U", 0, ["U", "P"]),
        schema.MissionStatus(t, "running", {"phase": "U", "done": [1, 2]}),
        schema.Obstacles(t, [{"box": {"center": [1, 2, 3], "half_size": [1, 1, 1]}}]),
    ]


def test_fast_paths_give_the_bytes_and_messages_of_the_full_path():
    for first, second in zip(_messages(1.0), _messages(2.5), strict=True):
        schema.encode(first)  # makes the plans
        schema.decode(schema.encode(first))
        payload = schema.encode(second)  # the fast path from here on
        assert payload == codec._encode_validated(second)
        decoded = schema.decode(payload)
        assert decoded == second
        slow, _ = codec._decode_validated(memoryview(payload), len(payload))
        assert decoded == slow
        assert list(vars(decoded)) == list(vars(slow))  # the same fields, in the same order
        for name in type(second).ARRAYS:
            assert not getattr(decoded, name).flags.writeable


def _refusal(payload: bytes) -> str:
    with pytest.raises(MessageError) as caught:
        schema.decode(payload)
    return str(caught.value)


def _patch_double(payload: bytes, index: int, value: float) -> bytes:
    """Payload with the array section's double number ``index`` replaced."""
    _, _, _, _, name_length, metadata_length = struct.unpack_from("<4sHHdHI", payload)
    head_end = 22 + name_length + metadata_length
    start = head_end + (-head_end % 8) + 8 * index
    return payload[:start] + struct.pack("<d", value) + payload[start + 8:]


def test_fast_decode_refuses_what_the_full_path_refuses_with_its_error():
    schema.decode(schema.encode(_state(1.0)))  # a plan for this metadata exists
    good = schema.encode(_state(2.0))
    cases = {
        "nan position": _patch_double(good, 0, math.nan),
        "inf angular velocity": _patch_double(good, 12, math.inf),
        "not a unit quaternion": _patch_double(good, 6, 0.5),
        "negative stamp": good[:8] + struct.pack("<d", -1.0) + good[16:],
        "nan stamp": good[:8] + struct.pack("<d", math.nan) + good[16:],
        "truncated": good[:-8],
        "trailing bytes": good + bytes(8),
        "bad magic": b"XDMP" + good[4:],
    }
    for case, payload in cases.items():
        expected = None
        try:
            codec._decode_validated(memoryview(payload).cast("B"), len(payload))
        except MessageError as error:
            expected = str(error)
        assert expected is not None, case
        assert _refusal(payload) == expected, case


def test_the_same_header_bytes_cut_elsewhere_are_another_header():
    schema.decode(schema.encode(_state(1.0)))
    good = schema.encode(_state(2.0))
    magic, fmt, version, stamp, name_length, metadata_length = struct.unpack_from(
        "<4sHHdHI", good)
    # one byte of the type name moved into the metadata: "RobotStat" + 'e{...'
    moved = struct.pack("<4sHHdHI", magic, fmt, version, stamp, name_length - 1,
                        metadata_length + 1) + good[22:]
    assert "unknown message type" in _refusal(moved)


def test_fast_encode_refuses_what_validation_refuses():
    schema.encode(_state(1.0))
    state = _state(2.0)
    state.position_m.setflags(write=True)
    state.position_m[1] = math.nan  # changed after construction: encode validates again
    with pytest.raises(MessageError, match="position_m: must be finite"):
        schema.encode(state)
    command = schema.Command(3.0, "r1", "velocity", [0.5, -0.1])
    schema.encode(command)
    object.__setattr__(command, "stamp", -1.0)
    with pytest.raises(MessageError, match="stamp: must be >= 0"):
        schema.encode(command)


def test_plans_keep_zero_and_negative_zero_apart():
    plus = schema.Trajectory(0.0, "r1", 1, "U", 0.0, 0.1, ["x"], np.zeros((2, 1)),
                             np.zeros((2, 1)))
    minus = schema.Trajectory(0.0, "r1", 1, "U", -0.0, 0.1, ["x"], np.zeros((2, 1)),
                              np.zeros((2, 1)))
    assert b'"t0_s":0.0' in schema.encode(plus)
    assert b'"t0_s":-0.0' in schema.encode(minus)


def test_plans_are_bounded():
    for index in range(codec._PLAN_LIMIT + 10):
        schema.decode(schema.encode(schema.Heartbeat(1.0, "r1", "ok", f"detail {index}")))
    assert len(codec._DECODE_PLANS) <= codec._PLAN_LIMIT
    assert len(codec._ENCODE_PLANS) <= codec._PLAN_LIMIT


def test_metadata_met_once_makes_no_plan_and_pushes_no_plan_out():
    """A plan is made for metadata met twice: heartbeats whose detail never repeats make none,
    and a robot's state keeps its plans through more of them than the plans may hold."""
    for step in range(3):
        schema.decode(schema.encode(schema.RobotState(0.01 * step, "keeper", [0, 0, 0],
                                                      [0, 0, 0, 1], [0, 0, 0], [0, 0, 0])))

    def state_planned() -> bool:
        return (any(key[0] is schema.RobotState and (str, "keeper") in key
                    for key in codec._ENCODE_PLANS)
                and any(b"keeper" in key[4] for key in codec._DECODE_PLANS))

    assert state_planned()
    for index in range(codec._PLAN_LIMIT + 10):
        schema.decode(schema.encode(schema.Heartbeat(1.0, "r1", "ok", f"once {index}")))
    assert state_planned()
    assert not any(b"once " in key[4] for key in codec._DECODE_PLANS)
    assert not any((str, "once 0") in key for key in codec._ENCODE_PLANS)


# ---------------------------------------------------------------- controllers, bit for bit


def reference_sample(buffer: TrajectoryBuffer, time_s: float) -> DesiredState:
    """TrajectoryBuffer.sample before issue 15 (numpy row arithmetic)."""
    trajectory = buffer.trajectory
    positions, velocities = trajectory.positions, trajectory.velocities
    last = positions.shape[0] - 1
    zeros = np.zeros(positions.shape[1])
    offset = (time_s - trajectory.t0_s) / trajectory.dt_s
    if offset >= last:
        return DesiredState(time_s, positions[last].copy(), zeros, zeros.copy(),
                            time_s > buffer.end_time_s + 1e-9)
    index = 0 if offset <= 0.0 else int(math.floor(offset))
    weight = 0.0 if offset <= 0.0 else offset - index
    return DesiredState(
        time_s,
        (1.0 - weight) * positions[index] + weight * positions[index + 1],
        (1.0 - weight) * velocities[index] + weight * velocities[index + 1],
        (velocities[index + 1] - velocities[index]) / trajectory.dt_s,
        False,
    )


class ReferencePI:
    """GroundPIController.update before issue 15 (2-vectors and np.clip)."""

    def __init__(self, gains: GroundPIGains) -> None:
        self.gains = gains
        self._integral = np.zeros(2)

    def update(self, desired, position_m, heading_rad, dt_s):
        gains = self.gains
        d = gains.lookahead_m
        x_r, y_r, heading_r = desired.positions[:3]
        vx_r, vy_r, rate_r = desired.velocities[:3]
        point_r = np.array([x_r + d * math.cos(heading_r), y_r + d * math.sin(heading_r)])
        point_rate_r = np.array([vx_r - d * rate_r * math.sin(heading_r),
                                 vy_r + d * rate_r * math.cos(heading_r)])
        cos_h, sin_h = math.cos(heading_rad), math.sin(heading_rad)
        point = np.asarray(position_m, dtype=float)[:2] + d * np.array([cos_h, sin_h])
        error = point_r - point
        candidate = np.clip(self._integral + error * max(dt_s, 0.0), -gains.integral_limit_m_s,
                            gains.integral_limit_m_s)
        u = point_rate_r + gains.kp_1_s * error + gains.ki_1_s2 * candidate
        linear = cos_h * u[0] + sin_h * u[1]
        angular = (-sin_h * u[0] + cos_h * u[1]) / d
        saturated = abs(linear) > gains.max_linear_m_s or abs(angular) > gains.max_angular_rad_s
        if not saturated:
            self._integral = candidate
        return GroundSetpoint(
            float(np.clip(linear, -gains.max_linear_m_s, gains.max_linear_m_s)),
            float(np.clip(angular, -gains.max_angular_rad_s, gains.max_angular_rad_s)),
        )


def _same(first: np.ndarray, second: np.ndarray) -> bool:
    return first.shape == second.shape and first.tobytes() == second.tobytes()


def _random_buffers(seed: int, min_samples: int):
    """50 buffers of random trajectories, each with 40 random times around it."""
    rng = np.random.default_rng(seed)
    for _ in range(50):
        samples, width = int(rng.integers(min_samples, 40)), int(rng.integers(1, 8))
        trajectory = schema.Trajectory(
            0.0, "r1", 0, "p", float(rng.normal()), float(rng.uniform(0.01, 0.3)),
            [f"v{i}" for i in range(width)], rng.normal(size=(samples, width)) * 10,
            rng.normal(size=(samples, width)))
        buffer = TrajectoryBuffer("r1")
        buffer.offer(trajectory)
        yield buffer, rng.uniform(trajectory.t0_s - 1, buffer.end_time_s + 1, 40)


def test_sampling_is_bit_identical_to_the_row_arithmetic():
    for buffer, times in _random_buffers(15, 2):
        for time_s in times:
            new, old = buffer.sample(float(time_s)), reference_sample(buffer, float(time_s))
            assert new.time_s == old.time_s and new.finished == old.finished
            for name in ("positions", "velocities", "accelerations"):
                assert _same(getattr(new, name), getattr(old, name)), name


def test_a_plan_of_one_sample_is_a_point_at_any_time():
    """(Sampling it before its start raised IndexError, before issue 15 too.)"""
    buffer = TrajectoryBuffer("r1")
    buffer.offer(schema.Trajectory(0.0, "r1", 0, "p", 1.0, 0.1, ["x", "y"], [[1.0, 2.0]],
                                   [[0.5, 0.5]]))
    for time_s in (0.0, 1.0, 5.0):
        desired = buffer.sample(time_s)
        assert desired.positions.tolist() == [1.0, 2.0]
        assert desired.velocities.tolist() == [0.0, 0.0]
        assert desired.finished == (time_s > 1.0)


def test_rows_are_the_samples_values_bit_for_bit():
    for buffer, times in _random_buffers(16, 1):
        for time_s in times:
            positions, velocities = buffer.rows(float(time_s))
            desired = buffer.sample(float(time_s))
            assert _same(np.array(positions), desired.positions)
            assert _same(np.array(velocities), desired.velocities)
            assert all(type(value) is float for value in positions + velocities)
    with pytest.raises(ValueError, match="no trajectory"):
        TrajectoryBuffer("r1").rows(0.0)


def test_rows_follow_the_trajectory_the_buffer_keeps():
    """rows() reads a copy of the kept trajectory's samples: a newer plan replaces it, an
    older one (refused) does not."""
    buffer = TrajectoryBuffer("r1")

    def line(stamp: float, plan_id: int, start: float) -> schema.Trajectory:
        return schema.Trajectory(stamp, "r1", plan_id, "p", 0.0, 0.1, ["x", "y"],
                                 [[start, 0.0], [start + 1.0, 2.0]], [[10.0, 20.0]] * 2)

    assert buffer.offer(line(1.0, 0, 0.0))
    assert buffer.rows(0.05) == ([0.5, 1.0], [10.0, 20.0])
    assert buffer.offer(line(2.0, 1, 5.0))
    assert buffer.rows(0.05) == ([5.5, 1.0], [10.0, 20.0])
    assert not buffer.offer(line(1.5, 7, 9.0))
    assert buffer.rows(0.05) == ([5.5, 1.0], [10.0, 20.0])
    assert buffer.rows(-1.0) == ([5.0, 0.0], [10.0, 20.0])  # before the start: the first
    assert buffer.rows(0.5) == ([6.0, 2.0], [0.0, 0.0])  # past the end: the last, at rest


def test_rows_of_a_plan_too_large_for_lists_are_read_from_its_arrays():
    """Above _LIST_ROWS_MAX_VALUES the buffer keeps the arrays (no fourfold copy as Python
    floats) and rows() gives the same values, bit for bit."""
    samples = _LIST_ROWS_MAX_VALUES // 2 + 1  # two variables: one value over the bound
    rng = np.random.default_rng(4)
    trajectory = schema.Trajectory(1.0, "r1", 0, "p", 0.5, 0.01, ["x", "y"],
                                   rng.normal(size=(samples, 2)), rng.normal(size=(samples, 2)))
    buffer = TrajectoryBuffer("r1")
    buffer.offer(trajectory)
    assert isinstance(buffer._rows[0], np.ndarray)
    for time_s in (0.0, 0.5, 0.512345, 100.0, 0.5 + 0.01 * samples):
        positions, velocities = buffer.rows(time_s)
        desired = buffer.sample(time_s)
        assert _same(np.array(positions), desired.positions)
        assert _same(np.array(velocities), desired.velocities)
        assert all(type(value) is float for value in positions + velocities)
    small = TrajectoryBuffer("r1")
    small.offer(schema.Trajectory(1.0, "r1", 0, "p", 0.5, 0.01, ["x", "y"],
                                  trajectory.positions[:10], trajectory.velocities[:10]))
    assert isinstance(small._rows[0], list)
    final, _ = small.rows(100.0)
    final[0] = 99.0  # the caller's copy: the buffer's rows stay as they were
    assert small.rows(100.0)[0][0] == float(trajectory.positions[9, 0])


@pytest.mark.parametrize("names", [("x", "y", "heading"),
                                   ("x", "y", "heading", "q1", "q2", "q3", "q4"),
                                   ("x", "y", "z", "yaw", "q1", "q2")])
def test_the_agents_commands_are_those_of_the_reference_arithmetic(names):
    """Agent._track on rows() and update_values(): every command, arm target and tracking
    error is, bit for bit, that of the numpy reference sampling and PI above."""
    from agents.agent import Agent, AgentSettings
    from bus.commands import aerial_command
    from bus.robots import AERIAL_STATE_NAMES

    aerial = len(names) == 6
    if aerial:
        names = AERIAL_STATE_NAMES
    rng = np.random.default_rng(len(names))
    samples = 60
    trajectory = schema.Trajectory(
        0.0, "r1", 0, "p", 0.0, 0.05, list(names),
        np.cumsum(rng.normal(size=(samples, len(names))) * 0.05, axis=0),
        rng.normal(size=(samples, len(names))) * 0.3)
    agent = Agent(AgentSettings("r1"))
    agent.on_trajectory(trajectory)
    reference = ReferencePI(agent.settings.ground_gains)
    buffer = agent.buffer
    tracked, last = 0, 0.0
    for step in range(400):  # 100 Hz states at the control rate, then past the end
        t = round(0.01 * step, 2)
        position = rng.normal(size=3) * 0.2
        yaw = float(rng.normal())
        agent.on_planner_heartbeat(schema.Heartbeat(t, "main", "ok"))
        answer = agent.on_state(schema.RobotState(
            t, "r1", position, [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)], [0, 0, 0],
            [0, 0, 0]))
        if agent.status != "ok":
            continue
        tracked += 1
        desired = reference_sample(buffer, t)
        count = 3 if aerial else 2
        assert agent.tracking_error_m == math.hypot(*(desired.positions[:count]
                                                      - position[:count]).tolist())
        if aerial:  # the scalar set-point is the array one's, bit for bit
            expected = aerial_command(t, "r1", agent.aerial.update(buffer, t)).values
            assert answer.command.kind == "position" and _same(answer.command.values,
                                                               expected), t
            continue
        heading = yaw_from_quaternion_xyzw(answer_quaternion(yaw))
        setpoint = reference.update(desired, position, heading, 0.0 if step == 0 else t - last)
        last = t
        assert _same(answer.command.values,
                     np.array([setpoint.linear_m_s, setpoint.angular_rad_s])), t
        assert (answer.arm is None) == (len(names) == 3)
        if answer.arm is not None:
            assert _same(answer.arm.values, desired.positions[3:])
    assert tracked > 250


def answer_quaternion(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


@pytest.mark.parametrize("limit", [0.2, 0.0])
def test_ground_pi_is_bit_identical_to_the_vector_form(limit):
    rng = np.random.default_rng(7)
    gains = GroundPIGains(integral_limit_m_s=limit, max_linear_m_s=0.8, max_angular_rad_s=2.0)
    new, old = GroundPIController(gains), ReferencePI(gains)
    for step in range(2000):
        scale = 0.05 if step % 3 else 3.0  # in and out of saturation
        desired = DesiredState(0.0, rng.normal(size=3) * scale, rng.normal(size=3) * scale,
                               np.zeros(3), False)
        position = rng.normal(size=3) * scale
        heading, dt = float(rng.normal()), float(rng.choice([0.0, 0.01, -0.01, 0.02]))
        position_arg = position if step % 2 else list(position)
        a = new.update(desired, position_arg, heading, dt)
        b = old.update(desired, position_arg, heading, dt)
        assert (a.linear_m_s, a.angular_rad_s) == (b.linear_m_s, b.angular_rad_s)
        assert _same(new._integral, old._integral)


# ---------------------------------------------------------------- driver layout check


class _Recorder(Driver):
    name = "test"
    command_kinds = ("position", "velocity", "hold", "arm")

    def __init__(self) -> None:
        super().__init__("r1")
        self.sent: list[schema.Command] = []

    def _send(self, command: schema.Command) -> None:
        self.sent.append(command)


def test_driver_layout_check_refuses_every_wrong_layout():
    driver = _Recorder()
    good = {"position": 12, "velocity": 2, "hold": 4, "arm": 2}
    for kind, length in good.items():
        driver.send(schema.Command(1.0, "r1", kind, np.zeros(length)))
    driver.send(schema.Command(1.0, "r1", "arm", np.zeros(4)))
    assert len(driver.sent) == 5
    for kind, length in [("position", 11), ("velocity", 3), ("hold", 0), ("arm", 3)]:
        with pytest.raises(ValueError, match=f"kind {kind!r}|kind 'arm'"):
            driver.send(schema.Command(1.0, "r1", kind, np.zeros(length)))
    assert len(driver.sent) == 5


# ---------------------------------------------------------------- the soak, end to end


@pytest.mark.slow
def test_soak_smoke_through_a_real_router():
    """One agent for a few seconds: the report has every key (no timing is asserted)."""
    result = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "soak.py"), "--agents", "1", "--duration", "3"],
        capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    for key in ("agents", "rate_hz", "duration_s", "dropped", "achieved_rate_fraction",
                "rss_growth_fraction", "cpu_percent", "agent_cycle_cpu_ms", "target_met",
                "transport_floor_cycle_cpu_ms", "commands_lost", "offered_rate_fraction",
                "agent_path_cycle_cpu_ms"):
        assert key in report, key
    path = report["agent_path_cycle_cpu_ms"]  # from the agent's own report
    assert path is not None and 0.0 < path["mean"] <= path["max"]
    assert report["agents"] == 1
    assert isinstance(report["dropped"], int) and report["dropped"] >= 0
    assert isinstance(report["commands_lost"], int) and report["commands_lost"] >= 0
    assert isinstance(report["target_met"], bool)
    assert {"total", "per_agent", "router"} <= set(report["cpu_percent"])
    assert report["agents_exited"] == []


# ---------------------------------------------------------------- the node on a real bus


def test_the_agent_node_reads_planner_heartbeats_when_it_answers_a_state():
    """One callback thread per cycle: the planner's heartbeats wait in a ring and are read
    before each decision. The node answers each state as the bare agent does, and a malformed
    heartbeat is counted and skipped."""
    import threading
    import time

    from agents.agent import Agent, AgentSettings
    from agents.node import AgentNode
    from bus import keys
    from bus.node import Bus
    from bus.session import free_loopback_port, session_config
    from tests.test_stack_agent import ground_trajectory, heartbeat, state

    class Answers(_Recorder):
        def __init__(self) -> None:
            super().__init__()
            self.arrived = threading.Condition()

        def _send(self, command: schema.Command) -> None:
            with self.arrived:
                super()._send(command)
                self.arrived.notify_all()

    port = free_loopback_port()
    driver = Answers()
    twin = Agent(AgentSettings("r1"))
    with (
        Bus(session_config(peer_port=port, environ={})) as agent_bus,
        Bus(session_config(peer_port=port, environ={})) as sim_bus,
    ):
        node = AgentNode(agent_bus, Agent(AgentSettings("r1")), driver)
        state_key = keys.robot_state("r1")
        planner_key = keys.planner_heartbeat("main")
        assert sim_bus.wait_for_subscribers(state_key, 10.0)
        assert sim_bus.wait_for_subscribers(planner_key, 10.0)
        assert sim_bus.wait_for_subscribers(keys.robot_trajectory("r1"), 10.0)
        plan = ground_trajectory(0.0, 0)
        sim_bus.publish(keys.robot_trajectory("r1"), plan, block=True)
        deadline = time.monotonic() + 10.0
        while node.agent.buffer.trajectory is None:
            assert time.monotonic() < deadline, "the plan never arrived"
            time.sleep(0.01)
        twin.on_trajectory(plan)
        sim_bus.publish_raw(planner_key, b"not a message", block=True)
        for step in range(60):
            t = round(0.01 * step, 2)
            sim_bus.publish(planner_key, heartbeat(t), block=True)
            sim_bus.publish(state_key, state(t, position=(0.45 * t, 0.01, 0.0)), block=True)
            with driver.arrived:
                assert driver.arrived.wait_for(lambda n=step + 1: len(driver.sent) >= n, 10.0)
            twin.on_planner_heartbeat(heartbeat(t))
            expected = twin.on_state(state(t, position=(0.45 * t, 0.01, 0.0))).command
            assert driver.sent[-1] == expected, t
        assert driver.sent[-1].kind == "velocity" and node.agent.status == "ok"
        assert agent_bus.dropped == 1
        assert node.agent.planner_stamp == 0.59


def test_the_aerial_set_point_values_are_the_set_points_bit_for_bit():
    """AerialSetpointController.update_values (the agent's cycle) against update() and
    aerial_command (the validated set-point) with a look-ahead, before the first sample,
    between samples, at a sample and past the end."""
    from agents.controllers import AerialSetpointController
    from bus.commands import aerial_command
    from bus.robots import AERIAL_STATE_NAMES

    rng = np.random.default_rng(6)
    buffer = TrajectoryBuffer("r1")
    buffer.offer(schema.Trajectory(
        1.0, "r1", 0, "p", 0.5, 0.05, list(AERIAL_STATE_NAMES),
        np.cumsum(rng.normal(size=(40, 6)) * 0.05, axis=0), rng.normal(size=(40, 6)) * 0.3))
    for lookahead in (0.0, 0.07):
        controller = AerialSetpointController(lookahead)
        for time_s in (-1.0, 0.5, 0.51, 0.55, 1.2345, *rng.uniform(0.0, 3.0, 50), 2.45, 9.0):
            expected = aerial_command(0.0, "r1", controller.update(buffer, float(time_s))).values
            values = np.array(controller.update_values(buffer, float(time_s)))
            assert _same(values, expected), (lookahead, time_s)
