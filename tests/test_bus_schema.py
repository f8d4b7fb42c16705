"""The wire format of bus.schema: documented layout, round trips, every rejection."""

import dataclasses
import json
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from bus import keys, schema
from bus.reports import MissionReport, PhysicsReport
from bus.schema import MessageError

# ------------------------------------------------------------------ an independent encoder


def raw_payload(
    type_name,
    stamp,
    fields,
    arrays,
    *,
    type_version=1,
    format_version=1,
    magic=b"PDMP",
    dtype="<f8",
):
    """Build a payload from the layout written in the bus.schema docstring, by hand."""
    descriptors = [{"name": n, "dtype": dtype, "shape": list(np.shape(a))} for n, a in arrays]
    metadata = json.dumps(
        {"fields": fields, "arrays": descriptors}, separators=(",", ":"), ensure_ascii=False
    ).encode()
    name = type_name.encode()
    head = (
        struct.pack(
            "<4sHHdHI", magic, format_version, type_version, stamp, len(name), len(metadata)
        )
        + name
        + metadata
    )
    out = head + b"\0" * (-len(head) % 8)
    for _, array in arrays:
        data = np.asarray(array, dtype=dtype).tobytes()
        out += data + b"\0" * (-len(data) % 8)
    return out


def robot_state(**overrides):
    values = dict(
        stamp=1.25,
        robot_id="r1",
        position_m=[1.0, -2.0, 0.5],
        quaternion_xyzw=[0.0, 0.0, np.sin(0.3), np.cos(0.3)],
        velocity_m_s=[0.1, 0.0, 0.0],
        angular_velocity_rad_s=[0.0, 0.0, 0.2],
        joint_positions_rad=[0.3, -0.4],
    )
    values.update(overrides)
    return schema.RobotState(**values)


def trajectory(**overrides):
    values = dict(
        stamp=2.0,
        robot_id="r2",
        plan_id=4,
        phase="approach",
        t0_s=2.0,
        dt_s=0.01,
        state_names=["x", "y"],
        positions=np.arange(6.0).reshape(3, 2),
        velocities=np.ones((3, 2)),
    )
    values.update(overrides)
    return schema.Trajectory(**values)


ONE_OF_EACH = [
    schema.Clock(sim_time_s=3.5, step=350),
    schema.Obstacles(
        stamp=0.5,
        obstacles=[
            {"box": {"center": [1.0, 0.0, 1.0], "half_size": [0.2, 0.2, 0.5]}},
            {"cylinder": {"center": [0, 1, 0], "radius": 0.1, "height": 2.0}, "id": "c1"},
        ],
    ),
    robot_state(),
    trajectory(),
    schema.Command(stamp=1.0, robot_id="r1", kind="velocity", values=[0.5, 0.0, -0.1]),
    schema.Command(stamp=1.0, robot_id="r1", kind="hold", values=[]),
    schema.Heartbeat(stamp=4.0, node="r1", status="holding", detail="trajectory stale"),
    schema.Phase(
        stamp=5.0,
        planner_id="main",
        phase="avoid",
        index=2,
        sequence=["approach", "avoid", "avoid", "hang"],
    ),
    schema.MissionStatus(stamp=6.0, state="running", summary={"phases_done": 2, "ok": True}),
    schema.PhysicsStatus(stamp=7.0, report=PhysicsReport(
        state="running", contacts=1, contact_pairs={"bar|wall": 6.5}, min_clearance_m=0.04,
        min_clearance_pair=["bar", "wall"], sim_time_s=7.0, extra={"note": "adapter"})),
]


# ------------------------------------------------------------------ layout and round trips


@pytest.mark.parametrize("message", ONE_OF_EACH, ids=lambda m: type(m).__name__)
def test_every_type_round_trips_and_is_padded_to_8_bytes(message):
    payload = schema.encode(message)
    decoded = schema.decode(payload)
    assert type(decoded) is type(message)
    assert decoded == message
    assert len(payload) % 8 == 0
    assert payload[:4] == b"PDMP"


def test_encoder_writes_the_documented_layout_byte_for_byte():
    state = robot_state()
    arrays = [(name, getattr(state, name)) for name in schema.RobotState.ARRAYS]
    expected = raw_payload("RobotState", 1.25, {"robot_id": "r1"}, arrays)
    payload = schema.encode(state)
    assert payload == expected
    # Spot-check fixed offsets of the header against the docstring table.
    assert struct.unpack_from("<HHd", payload, 4) == (1, 1, 1.25)
    name_length, metadata_length = struct.unpack_from("<HI", payload, 16)
    assert payload[22 : 22 + name_length] == b"RobotState"
    data_start = 22 + name_length + metadata_length
    data_start += -data_start % 8
    assert np.frombuffer(payload, "<f8", 3, data_start).tolist() == [1.0, -2.0, 0.5]


def test_clock_stamp_is_its_sim_time():
    payload = schema.encode(schema.Clock(sim_time_s=7.25, step=725))
    assert struct.unpack_from("<d", payload, 8) == (7.25,)
    assert payload == raw_payload("Clock", 7.25, {"step": 725}, [])


def test_decoding_a_megabyte_of_arrays_makes_read_only_views_not_copies():
    samples = 65536  # 65536 x 2 float64 = 1 MiB per array
    message = trajectory(
        positions=np.random.default_rng(0).normal(size=(samples, 2)),
        velocities=np.zeros((samples, 2)),
    )
    payload = schema.encode(message)
    decoded = schema.decode(payload)
    as_bytes = np.frombuffer(payload, np.uint8)
    for array in (decoded.positions, decoded.velocities):
        assert array.nbytes == 2**20
        assert not array.flags.owndata
        assert not array.flags.writeable
        assert np.shares_memory(array, as_bytes)
    np.testing.assert_array_equal(decoded.positions, message.positions)


def test_trajectory_sample_times():
    np.testing.assert_allclose(trajectory(t0_s=1.0, dt_s=0.5).times_s, [1.0, 1.5, 2.0])


finite = st.floats(-1e6, 1e6, allow_nan=False)
ids = st.text(st.characters(whitelist_categories=("Ll", "Nd")), min_size=1, max_size=8)


@settings(max_examples=60, deadline=None)
@given(
    stamp=st.floats(0, 1e6),
    position=hnp.arrays(np.float64, 3, elements=finite),
    joints=hnp.arrays(np.float64, st.integers(0, 12), elements=finite),
    axis=hnp.arrays(np.float64, 3, elements=st.floats(-1, 1)).filter(
        lambda v: np.linalg.norm(v) > 1e-3
    ),
    angle=st.floats(-np.pi, np.pi),
    robot_id=ids,
)
def test_robot_state_round_trip_property(stamp, position, joints, axis, angle, robot_id):
    axis = axis / np.linalg.norm(axis)
    quaternion = np.append(axis * np.sin(angle / 2), np.cos(angle / 2))
    message = schema.RobotState(
        stamp, robot_id, position, quaternion, position * 0.5, -position, joints
    )
    assert schema.decode(schema.encode(message)) == message


@settings(max_examples=40, deadline=None)
@given(
    shape=st.tuples(st.integers(1, 30), st.integers(1, 6)),
    data=st.data(),
    plan_id=st.integers(0, 2**40),
    dt_s=st.floats(1e-4, 1.0),
)
def test_trajectory_round_trip_property(shape, data, plan_id, dt_s):
    positions = data.draw(hnp.arrays(np.float64, shape, elements=finite))
    velocities = data.draw(hnp.arrays(np.float64, shape, elements=finite))
    names = [f"q{i}" for i in range(shape[1])]
    message = schema.Trajectory(1.0, "r1", plan_id, "pass", 0.5, dt_s, names, positions, velocities)
    assert schema.decode(schema.encode(message)) == message


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**53), 2**53) | finite | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)


#: the summary fields MissionReport types (checked on construction); any other key is free JSON
_TYPED_SUMMARY = tuple(spec.name for spec in dataclasses.fields(MissionReport)
                       if spec.name != "extra")


@settings(max_examples=60, deadline=None)
@given(
    # hypothesis draws the string literals of the code under test too, such as "reason"
    summary=st.dictionaries(st.text(max_size=6).filter(lambda key: key not in _TYPED_SUMMARY),
                            json_values, max_size=5),
    state=st.sampled_from(schema.MISSION_STATES),
)
def test_mission_status_round_trip_property(summary, state):
    message = schema.MissionStatus(3.0, state, summary)
    assert schema.decode(schema.encode(message)).summary == summary


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(_TYPED_SUMMARY), value=json_values)
def test_a_typed_summary_field_round_trips_or_is_refused_by_name(name, value):
    """A declared MissionReport field of any JSON value: kept through the wire, or refused
    with an error naming the field (never another exception)."""
    try:
        message = schema.MissionStatus(3.0, "running", {name: value})
    except MessageError as error:
        assert f"MissionStatus.summary.{name}" in str(error)
        return
    assert schema.decode(schema.encode(message)).summary == message.summary


# ------------------------------------------------------------------ malformed payloads


def test_malformed_envelopes_are_rejected_with_their_reason():
    good = schema.encode(robot_state())
    cases = {
        "bad magic": b"XDMP" + good[4:],
        "truncated payload: 0 bytes": b"",
        "truncated payload: 10 bytes": good[:10],
        "unsupported format version 2": good[:4] + struct.pack("<H", 2) + good[6:],
        "unsupported version 3 of message type RobotState": (
            good[:6] + struct.pack("<H", 3) + good[8:]
        ),
        "unknown message type 'RobotStete'": good.replace(b"RobotState", b"RobotStete", 1),
        f"truncated payload: {len(good) - 1} bytes": good[:-1],
        "8 unexpected trailing bytes": good + bytes(8),
    }
    for reason, payload in cases.items():
        with pytest.raises(MessageError) as error:
            schema.decode(payload)
        assert reason in str(error.value), (reason, str(error.value))
    with pytest.raises(MessageError, match="payload: must be bytes"):
        schema.decode("PDMP")
    assert issubclass(MessageError, ValueError)


def test_truncation_anywhere_is_reported_as_truncated():
    good = schema.encode(trajectory())
    for cut in range(4, len(good)):
        with pytest.raises(MessageError, match="truncated payload"):
            schema.decode(good[:cut])


def state_arrays(**overrides):
    state = robot_state()
    arrays = {name: getattr(state, name) for name in schema.RobotState.ARRAYS}
    arrays.update(overrides)
    return list(arrays.items())


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (
            raw_payload("RobotState", 1.0, {"robot_id": "r1"}, state_arrays(), dtype="<f4"),
            "RobotState.position_m: must have dtype '<f8', got '<f4'",
        ),
        (
            raw_payload("RobotState", 1.0, {"robot_id": "r1"}, state_arrays(), dtype=">f8"),
            "must have dtype '<f8', got '>f8'",
        ),
        (
            raw_payload(
                "RobotState", 1.0, {"robot_id": "r1"}, state_arrays(position_m=np.zeros(4))
            ),
            "RobotState.position_m: must have shape (3,), got (4,)",
        ),
        (
            raw_payload(
                "RobotState", 1.0, {"robot_id": "r1"}, state_arrays(position_m=np.zeros((3, 1)))
            ),
            "RobotState.position_m: must have 1 dimensions",
        ),
        (
            raw_payload(
                "RobotState", 1.0, {"robot_id": "r1"}, state_arrays(velocity_m_s=[0.0, np.nan, 0.0])
            ),
            "RobotState.velocity_m_s: must be finite",
        ),
        (
            raw_payload(
                "RobotState", 1.0, {"robot_id": "r1"}, state_arrays(joint_positions_rad=[np.inf])
            ),
            "RobotState.joint_positions_rad: must be finite",
        ),
        (
            raw_payload("RobotState", float("nan"), {"robot_id": "r1"}, state_arrays()),
            "RobotState.stamp: must be finite",
        ),
        (
            raw_payload("RobotState", 1.0, {"robot_id": "r1"}, state_arrays()[::-1]),
            "arrays: must be ['position_m'",
        ),
        (raw_payload("RobotState", 1.0, {"robot_id": "r1"}, state_arrays()[:-1]),
         "arrays: must be"),
        (
            raw_payload("RobotState", 1.0, {}, state_arrays()),
            "fields mismatch: missing ['robot_id']",
        ),
        (
            raw_payload("RobotState", 1.0, {"robot_id": "r1", "mass": 2}, state_arrays()),
            "unexpected ['mass']",
        ),
        (
            raw_payload("RobotState", 1.0, {"robot_id": "r/1"}, state_arrays()),
            "RobotState.robot_id: must not contain '/', got 'r/1'",
        ),
        (
            raw_payload(
                "RobotState",
                1.0,
                {"robot_id": "r1"},
                state_arrays(quaternion_xyzw=[0.0, 0.0, 0.0, 2.0]),
            ),
            "quaternion_xyzw: must have unit norm",
        ),
        (
            raw_payload(
                "Trajectory",
                1.0,
                {
                    "robot_id": "r1",
                    "plan_id": 1,
                    "phase": "p",
                    "t0_s": 0.0,
                    "dt_s": 0.1,
                    "state_names": ["x"],
                },
                [("positions", np.zeros((2, 1))), ("velocities", np.zeros((3, 1)))],
            ),
            "Trajectory.velocities: must have the shape of positions (2, 1), got (3, 1)",
        ),
        (
            raw_payload("Command", 1.0, {"robot_id": "r1", "kind": "jump"}, [("values", [1.0])]),
            "Command.kind: must be one of ['position', 'velocity', 'hold', 'arm'], got 'jump'",
        ),
        (
            raw_payload("Heartbeat", 1.0, {"node": "r1", "status": "fine", "detail": ""}, []),
            "Heartbeat.status: must be one of",
        ),
    ],
)
def test_malformed_contents_are_rejected_with_their_reason(payload, reason):
    with pytest.raises(MessageError) as error:
        schema.decode(payload)
    assert reason in str(error.value)


def test_malformed_metadata_is_rejected():
    good = schema.encode(schema.Heartbeat(1.0, "r1", "ok"))
    start = 22 + len("Heartbeat")
    (length,) = struct.unpack_from("<I", good, 18)
    metadata = good[start : start + length]

    def with_metadata(text: bytes) -> bytes:
        assert len(text) == len(metadata)  # same length: the rest of the layout stays valid
        return good[:start] + text + good[start + length :]

    not_json = b"{" * len(metadata)
    with pytest.raises(MessageError, match="metadata is not valid JSON"):
        schema.decode(with_metadata(not_json))
    no_arrays = b'{"fields":{}}'.ljust(len(metadata))
    with pytest.raises(MessageError, match="exactly 'fields' and 'arrays'"):
        schema.decode(with_metadata(no_arrays))
    nan_text = b'{"fields":{"node":NaN},"arrays":[]}'.ljust(len(metadata))
    with pytest.raises(MessageError, match="must not contain NaN"):
        schema.decode(with_metadata(nan_text))


# ------------------------------------------------------------------ construction checks


@pytest.mark.parametrize(
    ("build", "reason"),
    [
        (lambda: schema.Clock(-1.0, 0), "Clock.sim_time_s: must be >= 0"),
        (lambda: schema.Clock(1.0, True), "Clock.step: must be an int"),
        (lambda: schema.Clock(1.0, -3), "Clock.step: must be >= 0"),
        (lambda: schema.Obstacles(0.0, {"box": {}}), "Obstacles.obstacles: must be a list"),
        (lambda: schema.Obstacles(0.0, [{}]), "Obstacles.obstacles[0]: must be a non-empty dict"),
        (lambda: schema.Obstacles(0.0, [{"sphere": {"radius": float("nan")}}]), "must be finite"),
        (lambda: schema.Obstacles(0.0, [{"sphere": {1: 2}}]), "must have str keys"),
        (lambda: schema.Obstacles(0.0, [{"sphere": object()}]), "must be JSON-able"),
        (lambda: robot_state(position_m=[1.0, 2.0]), "position_m: must have shape (3,)"),
        (lambda: robot_state(position_m=["a", "b", "c"]), "position_m: must hold real numbers"),
        (lambda: robot_state(velocity_m_s=[1j, 0, 0]), "velocity_m_s: must hold real numbers"),
        (lambda: robot_state(quaternion_xyzw=[0, 0, 0, 0.9]), "must have unit norm"),
        (lambda: robot_state(robot_id=""), "robot_id: must not be empty"),
        (lambda: robot_state(stamp="1"), "stamp: must be a real number"),
        (lambda: trajectory(dt_s=0.0), "Trajectory.dt_s: must be > 0"),
        (lambda: trajectory(state_names=["x", "x"]), "state_names: must be unique"),
        (lambda: trajectory(state_names="xy"), "state_names: must be a list of str"),
        (lambda: trajectory(state_names=["x", "y", "z"]), "positions: must have shape (n, 3)"),
        (
            lambda: trajectory(positions=np.zeros((0, 2)), velocities=np.zeros((0, 2))),
            "at least one sample",
        ),
        (lambda: trajectory(plan_id=-1), "plan_id: must be >= 0"),
        (lambda: trajectory(phase=""), "phase: must not be empty"),
        (lambda: schema.Command(0.0, "r1", "position", []), "must not be empty for kind"),
        (lambda: schema.Heartbeat(0.0, "a*b", "ok"), "node: must not contain '*', got 'a*b'"),
        (lambda: schema.Phase(0.0, "main", "hang", 3, ["a", "b"]), "index: must be < len"),
        (
            lambda: schema.Phase(0.0, "main", "hang", 0, ["a", "b"]),
            "Phase.phase: must equal sequence[0] = 'a', got 'hang'",
        ),
        (lambda: schema.MissionStatus(0.0, "done", {}), "MissionStatus.state: must be one of"),
        (lambda: schema.MissionStatus(0.0, "idle", []), "MissionStatus.summary: must be a dict"),
        (lambda: schema.PhysicsStatus(0.0, PhysicsReport(state="done")),
         "PhysicsStatus.report.state: must be one of"),
        (lambda: schema.PhysicsStatus(0.0, {"state": "running", "contacts": 1.5}),
         "PhysicsStatus.report.contacts: must be an int"),
        (lambda: schema.PhysicsStatus(0.0, []), "PhysicsStatus.report: must be a dict"),
    ],
)
def test_construction_validates_every_field(build, reason):
    with pytest.raises(MessageError) as error:
        build()
    assert reason in str(error.value)


def test_encode_validates_again_after_in_place_changes():
    state = robot_state()
    state.position_m[1] = np.nan
    with pytest.raises(MessageError, match="RobotState.position_m: must be finite"):
        schema.encode(state)
    with pytest.raises(MessageError, match="not a message type"):
        schema.encode(object())


def test_inputs_are_normalized_to_plain_types():
    message = schema.Obstacles(
        0.0, [{"box": {"center": np.array([1.0, 2.0, 3.0]), "half_size": (0.5, 0.5, 0.5)}}]
    )
    assert message.obstacles == [{"box": {"center": [1.0, 2.0, 3.0], "half_size": [0.5, 0.5, 0.5]}}]
    state = robot_state(position_m=[1, 2, 3])
    assert state.position_m.dtype == np.float64


def test_each_key_names_the_type_it_carries():
    assert schema.message_type_for_key(keys.robot_state("r1")) is schema.RobotState
    assert schema.message_type_for_key(keys.planner_heartbeat("p")) is schema.Heartbeat
    assert schema.message_type_for_key(keys.clock()) is schema.Clock
    covered = {(entity, stream) for entity, streams in keys.STREAMS.items() for stream in streams}
    assert set(schema.STREAM_TYPES) == covered
    with pytest.raises(ValueError, match="unknown"):
        schema.message_type_for_key("pdmp/robot/r1/phase")


def _with_metadata(good: bytes, type_name: str, text: bytes) -> bytes:
    """``good`` with its metadata replaced by ``text`` (the length field rewritten)."""
    start = 22 + len(type_name)
    (length,) = struct.unpack_from("<I", good, 18)
    head = bytearray(good[:start])
    struct.pack_into("<I", head, 18, len(text))
    rest = good[start + length:]
    # keep the arrays' 8-byte alignment: pad the metadata with spaces (valid JSON whitespace)
    pad = (-(start + len(text))) % 8 - (-(start + length)) % 8
    text = text + b" " * (pad % 8)
    struct.pack_into("<I", head, 18, len(text))
    return bytes(head) + text + rest


def test_hostile_metadata_is_a_message_error_never_a_crash():
    """Deep nesting escaped the decode guard as RecursionError; a 400-digit stamp overflowed."""
    good = schema.encode(schema.Heartbeat(1.0, "r1", "ok"))
    deep = b'{"fields":{"node":"r1","status":"ok","detail":' + b"[" * 100_000 + b"]" * 100_000 \
        + b'},"arrays":[]}'
    with pytest.raises(MessageError):
        schema.decode(_with_metadata(good, "Heartbeat", deep))
    huge = b'{"fields":{"node":"r1","status":"ok","detail":"","x":' + b"9" * 400 + \
        b'},"arrays":[]}'
    with pytest.raises(MessageError, match="out of range|fields mismatch"):
        schema.decode(_with_metadata(good, "Heartbeat", huge))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=512), st.integers(0, 400), st.binary(max_size=16))
def test_fuzzed_payloads_are_refused_with_a_message_error(noise, cut, splice):
    """Random bytes, truncations and splices of valid payloads: MessageError or a message."""
    good = schema.encode(schema.RobotState(1.0, "r1", [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0],
                                           [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.2]))
    for payload in (noise, good[:cut], good[:cut] + splice + good[cut + len(splice):]):
        try:
            schema.decode(payload)
        except MessageError:
            pass


def test_cached_metadata_never_mixes_up_values():
    """Metadata is serialized and parsed once per distinct content (a 100 Hz agent's codec
    cost); values that hash alike must still serialize apart."""
    from bus.codec import _hashable, _metadata_bytes

    shapes = (("values", (1,)),)
    as_true = _metadata_bytes((("flag", _hashable(True)),), shapes)
    as_one = _metadata_bytes((("flag", _hashable(1)),), shapes)
    assert b'"flag":true' in as_true and b'"flag":1' in as_one
    first = schema.Trajectory(0.0, "r1", 3, "U", 0.0, 0.1, ["x", "y"], np.zeros((2, 2)),
                              np.zeros((2, 2)))
    second = schema.Trajectory(0.0, "r1", 3, "U", 0.0, 0.1, ["x", "z"], np.zeros((2, 2)),
                               np.zeros((2, 2)))
    assert list(schema.decode(schema.encode(first)).state_names) == ["x", "y"]
    assert list(schema.decode(schema.encode(second)).state_names) == ["x", "z"]
    summary = schema.MissionStatus(1.0, "running", {"phase": "U", "sequence": ["U", "P"]})
    decoded = schema.decode(schema.encode(summary))
    decoded.summary["phase"] = "changed"  # a reader mutating its copy ...
    assert schema.decode(schema.encode(summary)).summary["phase"] == "U"  # ... changes no other


def test_a_reader_changing_its_message_changes_no_later_one():
    trajectory = schema.Trajectory(0.0, "r1", 3, "U", 0.0, 0.1, ["x", "y"], np.zeros((2, 2)),
                                   np.zeros((2, 2)))
    payload = schema.encode(trajectory)
    first = schema.decode(payload)
    first.state_names.append("z")  # a careless reader
    assert list(schema.decode(payload).state_names) == ["x", "y"]


def test_a_mission_status_checks_the_reports_typed_fields_on_decode():
    """The summary is the planner's MissionReport: a known field of the wrong type is refused
    when the message is built and when it is decoded (naming the field); unknown keys pass."""
    good = schema.MissionStatus(1.0, "running", {"replans": 22, "phase": "U", "custom": [1]})
    wire = schema.encode(good)
    assert schema.decode(wire).summary["custom"] == [1]
    for field, value in (("replans", "two"), ("plan_safe", 1.5), ("sequence", "U"),
                         ("tracking_error_m", {"pioneer": "far"})):
        with pytest.raises(MessageError, match=f"MissionStatus.summary.{field}"):
            schema.MissionStatus(1.0, "running", {field: value})
    # the same bytes with a string in the place of the count (same length: the framing holds)
    assert wire.count(b'"replans":22') == 1
    with pytest.raises(MessageError, match="MissionStatus.summary.replans"):
        schema.decode(wire.replace(b'"replans":22', b'"replans":""'))
