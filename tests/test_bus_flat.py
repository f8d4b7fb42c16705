"""The flat form of small messages (bus.codec.decode_flat, FlatEncoder) and the agent's flat
control cycle: the same bytes, the same refusals and the same answers as the message path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.agent import Agent, AgentSettings
from bus import schema
from bus.schema import MessageError
from drivers.base import Driver, DriverError
from drivers.sim import SimDriver

_FINITE = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
_STAMPS = st.floats(0.0, 1e6, allow_nan=False, allow_infinity=False)


def _state(stamp: float, position=(1.0, 2.0, 3.0), quaternion=(0.0, 0.0, 0.0, 1.0),
           robot: str = "r1", joints=()) -> schema.RobotState:
    return schema.RobotState(stamp, robot, list(position), list(quaternion), [0.1, 0.2, 0.3],
                             [0.0, -0.1, 0.2], list(joints))


def _flattened(message: schema.Message) -> tuple[float, ...]:
    return tuple(value for name in type(message).ARRAYS
                 for value in getattr(message, name).ravel().tolist())


@settings(max_examples=60, deadline=None)
@given(stamp=_STAMPS, position=st.tuples(_FINITE, _FINITE, _FINITE),
       yaw=st.floats(-math.pi, math.pi), joints=st.lists(_FINITE, max_size=4))
def test_decode_flat_gives_what_decode_gives(stamp, position, yaw, joints):
    quaternion = (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))
    payload = schema.encode(_state(stamp, position, quaternion, joints=joints))
    message = schema.decode(payload)
    for _ in range(3):  # the first goes the long way, the next ones through the plan
        like, flat_stamp, values = schema.decode_flat(payload)
        assert type(like) is schema.RobotState and like.robot_id == "r1"
        assert flat_stamp == message.stamp
        assert values == _flattened(message)
        assert values[0:3] == tuple(position) and values[3:7] == tuple(
            message.quaternion_xyzw.tolist())


def test_decode_flat_refuses_what_decode_refuses_with_the_same_error():
    good = schema.encode(_state(1.0))
    schema.decode_flat(good)
    schema.decode_flat(good)  # the header is known: the next payloads take the flat plan
    position_at = len(good) - 13 * 8  # the array section: position, quaternion, ...
    not_finite = bytearray(good)
    not_finite[position_at:position_at + 8] = np.float64(np.nan).tobytes()
    not_unit = bytearray(good)
    not_unit[position_at + 3 * 8:position_at + 4 * 8] = np.float64(0.5).tobytes()  # q_x
    negative_stamp = bytearray(good)
    negative_stamp[8:16] = np.float64(-1.0).tobytes()
    for payload in (bytes(not_finite), bytes(not_unit), bytes(negative_stamp), good[:-8],
                    good + bytes(8), b"PDMP", b"", b"nonsense" * 4):
        with pytest.raises(MessageError) as full:
            schema.decode(payload)
        with pytest.raises(MessageError) as flat:
            schema.decode_flat(payload)
        assert str(flat.value) == str(full.value)
    with pytest.raises(MessageError, match="must be bytes"):
        schema.decode_flat("text")


def test_the_shared_like_is_not_a_message_any_caller_got():
    payload = schema.encode(_state(1.0, robot="shared"))
    first, _, _ = schema.decode_flat(payload)
    object.__setattr__(first, "robot_id", "changed")  # a reader changing its own message
    for _ in range(2):
        like, _, _ = schema.decode_flat(payload)
        assert like.robot_id == "shared"


def test_big_messages_come_back_flat_the_long_way():
    trajectory = schema.Trajectory(0.0, "r1", 1, "U", 0.0, 0.1, ["x", "y"],
                                   np.arange(200.0).reshape(100, 2), np.zeros((100, 2)))
    payload = schema.encode(trajectory)
    for _ in range(2):
        like, stamp, values = schema.decode_flat(payload)
        assert like.state_names == ["x", "y"] and stamp == 0.0
        assert values == _flattened(trajectory)


@settings(max_examples=60, deadline=None)
@given(stamp=_STAMPS, values=st.lists(_FINITE, min_size=2, max_size=2))
def test_flat_encoder_writes_the_bytes_encode_writes(stamp, values):
    like = schema.Command(0.0, "r1", "velocity", [0.0, 0.0])
    encoder = schema.FlatEncoder(like)
    assert encoder.encode(stamp, values) == schema.encode(
        schema.Command(stamp, "r1", "velocity", np.array(values)))
    assert encoder.encode(stamp, tuple(values)) == encoder.encode(stamp, values)


def test_flat_encoder_refuses_what_encode_refuses():
    encoder = schema.FlatEncoder(schema.Command(0.0, "r1", "velocity", [0.0, 0.0]))
    assert encoder.encode(1.0, [1, 0.5]) == schema.encode(
        schema.Command(1.0, "r1", "velocity", [1.0, 0.5]))  # an int is a number
    for stamp, values, message in [
            (1.0, [math.nan, 0.0], "must be finite real numbers, got nan"),
            (1.0, [math.inf, 0.0], "got inf"),
            (1.0, [True, 0.0], "got True"),
            (1.0, [np.float64(1.0), 0.0], "got np.float64"),
            (1.0, [10**400, 0.0], "must be finite real numbers"),
            (1.0, [0.0], "must have 2 array values, got 1"),
            (-1.0, [0.0, 0.0], "Command.stamp: must be >= 0"),
            (math.inf, [0.0, 0.0], "Command.stamp: must be finite"),
            ("1.0", [0.0, 0.0], "Command.stamp: must be a real number")]:
        with pytest.raises(MessageError, match=message):
            encoder.encode(stamp, values)
    state = schema.FlatEncoder(_state(0.0))
    values = _flattened(_state(0.0))
    assert state.encode(2.0, values) == schema.encode(_state(2.0))
    with pytest.raises(MessageError, match="refused by its own checks"):
        state.encode(2.0, (*values[:3], 0.0, 0.0, 0.0, 2.0, *values[7:]))  # |q| = 2
    with pytest.raises(ValueError, match="at most 64 array values"):
        schema.FlatEncoder(schema.Command(0.0, "r1", "hold", np.zeros(65)))


class _Recorder:
    """A stand-in for the bus that keeps what a SimDriver publishes."""

    def __init__(self) -> None:
        self.published: list[tuple[str, bytes]] = []

    def publish(self, key: str, message: schema.Message, *, block: bool = False) -> None:
        self.published.append((key, schema.encode(message)))

    def publish_raw(self, key: str, payload: bytes, *, block: bool = False) -> None:
        self.published.append((key, bytes(payload)))


def test_sim_driver_sends_values_as_the_commands_send_would():
    flat_bus, message_bus = _Recorder(), _Recorder()
    flat, reference = SimDriver("r1", flat_bus), SimDriver("r1", message_bus)
    for stamp, kind, values in [(0.0, "velocity", [0.1, 0.2]), (0.01, "velocity", [0.3, 0.4]),
                                (0.02, "hold", [1.0, 2.0, 0.0, 0.5]),
                                (0.03, "hold", [1.0, 2.0, 0.0, 0.5]),
                                (0.04, "velocity", [0.5, 0.6])]:
        flat.send_values(stamp, kind, values)
        reference.send(schema.Command(stamp, "r1", kind, np.array(values)))
    assert flat_bus.published == message_bus.published and flat.sent == 5
    with pytest.raises(ValueError, match="must have 2 values for kind 'velocity', got 3"):
        flat.send_values(0.05, "velocity", [0.1, 0.2, 0.3])
    with pytest.raises(MessageError, match="got nan"):
        flat.send_values(0.05, "velocity", [math.nan, 0.0])
    with pytest.raises(DriverError, match="does not accept 'position'"):
        _OnlyVelocity("r1").send_values(0.0, "position", [0.0] * 12)  # Driver's own
    flat.close()
    with pytest.raises(DriverError, match="closed"):
        flat.send_values(0.06, "velocity", [0.1, 0.2])
    assert flat.sent == 5


class _OnlyVelocity(Driver):
    name = "velocity-only"
    command_kinds = ("velocity", "hold")

    def _send(self, command: schema.Command) -> None:
        raise AssertionError("never reached")


def _trajectory(robot: str = "r1") -> schema.Trajectory:
    times = 0.1 * np.arange(101)
    positions = np.column_stack([0.3 * times, 0.1 * np.sin(times), 0.05 * times])
    return schema.Trajectory(0.0, robot, 1, "U", 0.0, 0.1, ["x", "y", "heading"], positions,
                             np.gradient(positions, 0.1, axis=0))


def test_the_agents_flat_answers_are_its_message_answers():
    """The node's flat cycle (on_state_values, step.values) and the message cycle (on_state,
    step.command) give the same commands bit for bit, tracking, holding and refusing."""
    by_message, by_values = Agent(AgentSettings("r1")), Agent(AgentSettings("r1"))
    for agent in (by_message, by_values):
        agent.on_planner_status(0.0, "ok")
        assert agent.on_trajectory(_trajectory())
    stamps = [0.01 * k for k in range(1, 400)] + [3.5, 9.0, 4.0]  # one back, a jump, on
    for index, stamp in enumerate(stamps):
        for agent in (by_message, by_values):
            if index % 10 == 0:
                agent.on_planner_status(stamp, "ok")
        state = _state(stamp, (0.3 * stamp + 0.01, 0.02, 0.0),
                       (0.0, 0.0, math.sin(0.05), math.cos(0.05)))
        message_step = by_message.on_state(state)
        values_step = by_values.on_state_values(stamp, state.position_m.tolist(),
                                                state.quaternion_xyzw.tolist())
        expected = message_step.command
        assert values_step.kind == expected.kind
        assert values_step.values == expected.values.tolist()
        assert values_step.stamp == expected.stamp == stamp
        assert (values_step.heartbeat is None) == (message_step.heartbeat is None)
    assert by_values.status == by_message.status == "holding"
    assert by_values.stamp_jumps == by_message.stamp_jumps == 2
    assert by_values.max_tracking_error_m == by_message.max_tracking_error_m
