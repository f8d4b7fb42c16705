"""Recording to MCAP in JSON (standard schemas, decodable without this project's code), reading
back the exact binary messages (also after SIGKILL or any cut), conversion of the former format,
and playback on the bus."""

import base64
import dataclasses
import io
import json
import math
import os
import signal
import struct
import subprocess
import sys
import threading
import time

import jsonschema
import numpy as np
import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from bus import keys, schema
from bus.node import Bus
from bus.recording import (
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    Player,
    Recorder,
    RecordingWriter,
    convert,
    main,
    read_recording,
)
from bus.reports import MissionReport, PayloadReport, PhysicsReport
from bus.session import free_loopback_port, session_config

WAIT_S = 20.0  # upper bound for traffic to show up; never reached when things work


def clock(step: int) -> schema.Clock:
    return schema.Clock(sim_time_s=step * 0.01, step=step)


def sample_messages() -> list[tuple[str, schema.Message]]:
    """One message of every type, with awkward floats (repr-exact only), on their keys."""
    return [
        (keys.clock(), clock(0)),
        (keys.robot_state("r1"), schema.RobotState(
            0.0, "r1", [0.1, 0.2, 1.0 / 3.0], [0.0, 0.0, math.sin(0.3), math.cos(0.3)],
            [-0.0, 5e-324, 1e308], [0, 0, 0], [0.7, -1.25])),
        (keys.planner_phase("main"), schema.Phase(0.0, "main", "approach", 0,
                                                  ["approach", "grasp"])),
        (keys.obstacles(), schema.Obstacles(0.01, [
            {"name": "wall", "box": {"center": [1.0, 0.0, 0.5], "half_size": [0.1, 2.0, 0.5]}},
            {"name": "post", "cylinder": {"center": [2.0, 1.0], "radius": 0.2, "z_min": 0.0,
                                          "z_max": 2.0}},
            {"name": "rack", "hanger": {"center": [3.0, 0.0], "yaw": 0.5, "bar_length": 1.2,
                                        "bar_height": 1.6, "bar_radius": 0.02,
                                        "post_radius": 0.03}}])),
        (keys.robot_trajectory("r1"), schema.Trajectory(
            0.01, "r1", 3, "approach", 0.01, 0.01, ["x", "y", "z", "yaw"],
            np.linspace(0.0, 1.0, 20).reshape(5, 4) + np.pi, np.full((5, 4), -1e-17))),
        (keys.robot_command("r1"), schema.Command(0.02, "r1", "hold", [])),
        (keys.robot_heartbeat("r1"), schema.Heartbeat(0.02, "r1", "ok", "déjà vu ✓")),
        (keys.mission_status("main"), schema.MissionStatus(0.02, "running", {
            "n": 3, "x": 3.0, "none": None, "nested": {"list": [1, 2.5, "a"], "ok": True}})),
        (keys.physics(), schema.PhysicsStatus(0.02, PhysicsReport(
            state="running", min_clearance_m=1.0 / 3.0, payloads={"bar": PayloadReport(
                position_m=[0.1, -0.0, 5e-324], held_by=["h1", "h2"])}))),
    ]


def sample_traffic() -> list[tuple[int, str, bytes]]:
    """(log_time_ns, key, payload) of a small mixed run, 10 ms apart, garbage included."""
    payloads = [(key, schema.encode(message)) for key, message in sample_messages()]
    payloads.insert(3, (keys.robot_state("r2"), b"garbage is recorded too"))
    payloads.append((keys.clock(), schema.encode(clock(1))))
    start = 1_700_000_000_000_000_000
    return [(start + i * 10_000_000, key, payload) for i, (key, payload) in enumerate(payloads)]


def write(path, traffic) -> None:
    with RecordingWriter(path) as writer:
        for log_time_ns, key, payload in traffic:
            writer.write(key, payload, log_time_ns)


class JsonDecoderFactory(DecoderFactory):
    """What any MCAP user writes for JSON channels: no project code involved."""

    def decoder_for(self, message_encoding, schema_record):
        if message_encoding == "json" and schema_record is not None and (
                schema_record.encoding == "jsonschema"):
            return lambda data: json.loads(data)
        return None


def decoded(path) -> list[tuple[str, str, dict, dict]]:
    """(topic, schema name, JSON schema, message) of every message, via the mcap library."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[JsonDecoderFactory()])
        return [(channel.topic, schema_record.name, json.loads(schema_record.data), message)
                for schema_record, channel, _, message in reader.iter_decoded_messages()]


def test_written_file_reads_back_exactly_and_is_a_standard_json_mcap(tmp_path):
    path = tmp_path / "run.mcap"
    traffic = sample_traffic()
    write(path, traffic)
    assert list(read_recording(path)) == traffic  # the very bytes, garbage included

    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        assert {s.encoding for s in summary.schemas.values()} == {SCHEMA_ENCODING} == {
            "jsonschema"}
        assert {c.message_encoding for c in summary.channels.values()} == {MESSAGE_ENCODING} == {
            "json"}
        names = sorted(s.name for s in summary.schemas.values())
        assert names == sorted(["pdmp.Clock", "pdmp.RobotState", "pdmp.Phase", "pdmp.Obstacles",
                                "pdmp.Trajectory", "pdmp.Command", "pdmp.Heartbeat",
                                "pdmp.MissionStatus", "pdmp.PhysicsStatus",
                                "pdmp.RawPayload",
                                "foxglove.FrameTransform", "foxglove.PoseInFrame",
                                "foxglove.SceneUpdate"])  # each registered once
        topics = {channel.topic for channel in summary.channels.values()}
        assert topics == {key for _, key, _ in traffic} | {
            "foxglove/tf", "foxglove/robot/r1/pose", "foxglove/scene/obstacles",
            "foxglove/robot/r1/plan"}
        sequences = [(c.topic, m.sequence) for _, c, m in reader.iter_messages()
                     if not c.topic.startswith("foxglove/")]
    assert sequences[:5] == [
        (keys.clock(), 0),
        (keys.robot_state("r1"), 0),
        (keys.planner_phase("main"), 0),
        (keys.robot_state("r2"), 0),
        (keys.obstacles(), 0),
    ]


def test_a_generic_json_decoder_gets_every_field_as_published(tmp_path):
    path = tmp_path / "run.mcap"
    write(path, sample_traffic())
    messages = decoded(path)
    published = [(key, message) for key, message in sample_messages()] + [(keys.clock(),
                                                                            clock(1))]
    pdmp_messages = [(topic, name, message) for topic, name, json_schema, message in messages
                     if name.startswith("pdmp.") and name != "pdmp.RawPayload"]
    for _, _, json_schema, message in messages:
        jsonschema.validate(message, json_schema)  # each message matches its channel's schema
    assert len(pdmp_messages) == len(published)
    for (topic, name, message), (key, original) in zip(pdmp_messages, published, strict=True):
        assert (topic, name) == (key, f"pdmp.{original.TYPE_NAME}")
        for field_name, value in message.items():
            expected = getattr(original, field_name)
            if isinstance(expected, PhysicsReport):  # a typed report: its wire dict
                expected = expected.to_dict()
            if isinstance(expected, np.ndarray):
                np.testing.assert_array_equal(np.array(value, dtype=float).reshape(
                    expected.shape), expected)
            else:
                assert value == expected, (topic, field_name)
    published = dict(published)
    raw = [m for t, n, _, m in messages if n == "pdmp.RawPayload"]
    assert base64.b64decode(raw[0]["payload_base64"]) == b"garbage is recorded too"
    assert "bad magic" in raw[0]["reason"]
    by_topic = {}
    for topic, name, _, message in messages:
        by_topic.setdefault((topic, name), []).append(message)
    state = published[keys.robot_state("r1")]
    transform = by_topic[("foxglove/tf", "foxglove.FrameTransform")][0]
    assert (transform["parent_frame_id"], transform["child_frame_id"]) == ("world", "r1")
    assert [transform["translation"][a] for a in "xyz"] == state.position_m.tolist()
    assert [transform["rotation"][a] for a in "xyzw"] == state.quaternion_xyzw.tolist()
    pose = by_topic[("foxglove/robot/r1/pose", "foxglove.PoseInFrame")][0]
    assert pose["frame_id"] == "world" and pose["pose"]["position"] == transform["translation"]
    scene = by_topic[("foxglove/scene/obstacles", "foxglove.SceneUpdate")][0]
    entities = {entity["id"]: entity for entity in scene["entities"]}
    assert set(entities) == {"obstacle/wall", "obstacle/post", "obstacle/rack"}
    assert entities["obstacle/wall"]["cubes"][0]["size"] == {"x": 0.2, "y": 4.0, "z": 1.0}
    assert entities["obstacle/post"]["cylinders"][0]["pose"]["position"] == {
        "x": 2.0, "y": 1.0, "z": 1.0}
    assert len(entities["obstacle/rack"]["cylinders"]) == 3  # the bar and two posts
    plan = by_topic[("foxglove/robot/r1/plan", "foxglove.SceneUpdate")][0]["entities"][0]
    trajectory = published[keys.robot_trajectory("r1")]
    assert [[p["x"], p["y"], p["z"]] for p in plan["lines"][0]["points"]] == (
        trajectory.positions[:, :3].tolist())


FLOATS = st.floats(allow_nan=False, allow_infinity=False, width=64)
INT64 = st.integers(min_value=-(2**63 - 1), max_value=2**63 - 1)  # wider is refused to encode
_TYPED_SUMMARY = {spec.name for spec in dataclasses.fields(MissionReport)}


@settings(max_examples=60, deadline=None)
@given(position=st.lists(FLOATS, min_size=3, max_size=3),
       joints=st.lists(FLOATS, max_size=5),
       samples=st.lists(st.lists(FLOATS, min_size=2, max_size=2), min_size=1, max_size=6),
       stamp=st.floats(min_value=0.0, max_value=1e9),
       # free keys only: MissionReport types its own ("state", "phase", ...), and hypothesis
       # draws the code's string literals too
       extra=st.dictionaries(st.text(max_size=5).filter(lambda key: key not in _TYPED_SUMMARY),
                             st.one_of(FLOATS, INT64, st.text(max_size=5), st.none(),
                                       st.booleans()), max_size=4))
def test_json_round_trip_is_bit_exact_for_any_finite_floats(tmp_path_factory, position, joints,
                                                            samples, stamp, extra):
    messages = [
        (keys.robot_state("r1"), schema.RobotState(stamp, "r1", position, [0, 0, 0, 1], position,
                                                   position, joints)),
        (keys.robot_trajectory("r1"), schema.Trajectory(stamp, "r1", 0, "p", -stamp, 0.01,
                                                        ["x", "y"], samples, samples)),
        (keys.mission_status("main"), schema.MissionStatus(stamp, "running", extra)),
    ]
    traffic = [(i, key, schema.encode(message)) for i, (key, message) in enumerate(messages)]
    path = tmp_path_factory.mktemp("roundtrip") / "run.mcap"
    write(path, traffic)
    assert list(read_recording(path)) == traffic
    assert {name for _, name, _, _ in decoded(path)} >= {"pdmp.RobotState", "pdmp.Trajectory",
                                                         "pdmp.MissionStatus"}  # not raw


def test_a_valid_but_non_canonical_payload_is_kept_as_bytes(tmp_path):
    # The documented layout, with metadata JSON spaced differently from the encoder's: it
    # decodes, but its JSON form re-encodes to other bytes, so the file keeps the bytes.
    metadata = json.dumps({"fields": {"step": 7}, "arrays": []}).encode()
    head = struct.pack("<4sHHdHI", b"PDMP", 1, 1, 0.07, 5, len(metadata)) + b"Clock" + metadata
    payload = head + bytes(-len(head) % 8)
    assert schema.decode(payload) == clock(7) and schema.encode(clock(7)) != payload
    path = tmp_path / "run.mcap"
    write(path, [(5, keys.clock(), payload)])
    assert list(read_recording(path)) == [(5, keys.clock(), payload)]
    [(_, name, _, message)] = decoded(path)
    assert name == "pdmp.RawPayload" and "re-encode" in message["reason"]


def write_former_format(path, traffic) -> None:
    """A recording as the former bus.recording wrote it: raw pdmp-bin/1 payloads."""
    with open(path, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.NONE, use_chunking=False,
                        index_types=IndexType.NONE)
        writer.start(profile="pdmp", library="pdmp-stack bus.recording")
        schema_id = writer.register_schema(name="pdmp.bus.schema", encoding="pdmp-bin-doc",
                                           data=b"docs")
        channels = {}
        for log_time_ns, key, payload in traffic:
            if key not in channels:
                channels[key] = writer.register_channel(topic=key, message_encoding="pdmp-bin/1",
                                                        schema_id=schema_id)
            writer.add_message(channels[key], log_time_ns, payload, log_time_ns)
        writer.finish()


def test_a_former_pdmp_bin_recording_is_refused_and_converts_losslessly(tmp_path, capsys):
    old, new = tmp_path / "old.mcap", tmp_path / "new.mcap"
    traffic = sample_traffic()
    write_former_format(old, traffic)
    with pytest.raises(ValueError, match="former pdmp-bin/1 format.*bus.recording convert"):
        list(read_recording(old))
    assert main(["convert", str(old), str(new)]) == 0
    assert f"converted {len(traffic)} messages" in capsys.readouterr().out
    assert list(read_recording(new)) == traffic
    with open(new, "rb") as stream:  # offline copies are compressed chunks, still standard
        summary = make_reader(stream).get_summary()
        assert summary.chunk_indexes and summary.statistics.message_count > len(traffic)
    assert convert(new, tmp_path / "again.mcap", foxglove=False) == len(traffic)
    assert list(read_recording(tmp_path / "again.mcap")) == traffic
    with pytest.raises(ValueError, match="another file"):
        convert(new, new)


def test_a_recording_cut_anywhere_reads_back_up_to_the_cut(tmp_path):
    path = tmp_path / "run.mcap"
    # Small messages only, without the Foxglove topics: every one of the file's bytes is a cut.
    traffic = [sample for sample in sample_traffic() if sample[1] in (
        keys.clock(), keys.robot_state("r1"), keys.robot_state("r2"), keys.planner_phase("main"))]
    with RecordingWriter(path, foxglove=False) as writer:
        for log_time_ns, key, payload in traffic:
            writer.write(key, payload, log_time_ns)
    data = path.read_bytes()
    counts = []
    for cut in range(len(data) + 1):
        read = list(read_recording(io.BytesIO(data[:cut])))
        assert read == traffic[: len(read)], cut  # a prefix, never a damaged message
        counts.append(len(read))
    assert counts == sorted(counts)
    half, cut_file = data[: len(data) // 2], tmp_path / "cut.mcap"  # same through a file
    cut_file.write_bytes(half)
    assert list(read_recording(cut_file)) == traffic[: counts[len(half)]]
    assert counts[0] == 0 and counts[-1] == len(traffic)
    assert set(counts) == set(range(len(traffic) + 1))  # every prefix length occurs


def test_a_file_that_is_not_a_recording_is_rejected(tmp_path):
    path = tmp_path / "not.mcap"
    path.write_bytes(b"this is not an MCAP file at all")
    with pytest.raises(ValueError, match="not a readable MCAP recording"):
        list(read_recording(path))
    with pytest.raises(ValueError, match="log_time_ns: must be an int >= 0"):
        with RecordingWriter(tmp_path / "x.mcap") as writer:
            writer.write(keys.clock(), b"", -1)


def test_recorder_records_every_raw_sample_of_the_bus(tmp_path):
    port = free_loopback_port()
    path = tmp_path / "live.mcap"
    sent = [(keys.clock(), schema.encode(clock(step))) for step in range(20)]
    sent.append((keys.robot_state("r9"), b"\x00garbage"))
    with (
        Bus(session_config(peer_port=port, environ={})) as publisher,
        Bus(session_config(peer_port=port, environ={})) as recorder_bus,
    ):
        with Recorder(path, recorder_bus) as recorder:
            assert publisher.wait_for_subscribers(keys.clock(), WAIT_S)
            for key, payload in sent:
                publisher.publish_raw(key, payload, block=True)
            deadline = time.monotonic() + WAIT_S
            while recorder.count < len(sent) and time.monotonic() < deadline:
                time.sleep(0.01)
    recorded = list(read_recording(path))
    assert [(key, payload) for _, key, payload in recorded] == sent
    log_times = [log_time for log_time, _, _ in recorded]
    assert log_times == sorted(log_times)


def recorder_process(path, port) -> subprocess.Popen:
    environ = dict(os.environ, PDMP_ZENOH_PEER_PORT=str(port))
    for variable in (
        "PDMP_ZENOH_CONFIG",
        "PDMP_ZENOH_CONNECT",
        "PDMP_ZENOH_LISTEN",
        "PDMP_ZENOH_MODE",
    ):
        environ.pop(variable, None)
    return subprocess.Popen(
        [sys.executable, "-m", "bus.recording", "record", str(path)],
        env=environ,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def publish_and_wait_until_recorded(path, port, count) -> list[bytes]:
    payloads = [schema.encode(clock(step)) for step in range(count)]
    with Bus(session_config(peer_port=port, environ={})) as bus:
        assert bus.wait_for_subscribers(keys.clock(), WAIT_S)
        for payload in payloads:
            bus.publish_raw(keys.clock(), payload, block=True)
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            if path.exists() and len(list(read_recording(path))) == count:
                break
            time.sleep(0.02)
    return payloads


def test_recording_killed_with_sigkill_stays_readable_up_to_the_cut(tmp_path):
    path, port = tmp_path / "killed.mcap", free_loopback_port()
    process = recorder_process(path, port)
    try:
        payloads = publish_and_wait_until_recorded(path, port, 50)
    finally:
        os.kill(process.pid, signal.SIGKILL)
        process.communicate(timeout=WAIT_S)
    assert process.returncode == -signal.SIGKILL
    assert not path.read_bytes().endswith(b"\x89MCAP0\r\n")  # no footer: really cut off
    recorded = list(read_recording(path))
    assert [key for _, key, _ in recorded] == [keys.clock()] * 50
    assert [payload for _, _, payload in recorded] == payloads
    assert [schema.decode(p).step for _, _, p in recorded] == list(range(50))


def test_recorder_stopped_with_sigterm_finishes_the_file(tmp_path):
    path, port = tmp_path / "stopped.mcap", free_loopback_port()
    process = recorder_process(path, port)
    try:
        payloads = publish_and_wait_until_recorded(path, port, 5)
    finally:
        process.terminate()
        _, stderr = process.communicate(timeout=WAIT_S)
    assert process.returncode == 0, stderr
    assert path.read_bytes().endswith(b"\x89MCAP0\r\n")
    with open(path, "rb") as stream:
        assert make_reader(stream).get_summary().statistics.message_count == 5
    assert [payload for _, _, payload in read_recording(path)] == payloads


class Listener:
    """Collects (key, payload, encoding) of every sample, like any downstream node would see."""

    def __init__(self, bus: Bus, expected: int) -> None:
        self.samples: list[tuple[str, bytes, str]] = []
        self._expected = expected
        self.done = threading.Event()
        self._subscriber = bus.session.declare_subscriber(keys.everything(), self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.samples.append((str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding)))
        if len(self.samples) >= self._expected:
            self.done.set()


def test_player_republishes_exactly_what_was_live(tmp_path):
    port = free_loopback_port()
    path = tmp_path / "run.mcap"
    traffic = sample_traffic()
    write(path, traffic)
    with (
        Bus(session_config(peer_port=port, environ={})) as player_bus,
        Bus(session_config(peer_port=port, environ={})) as downstream,
    ):
        live = Listener(downstream, 1)
        assert player_bus.wait_for_subscribers(keys.robot_state("r1"), WAIT_S)
        player_bus.publish(keys.robot_state("r1"), schema.decode(traffic[1][2]))
        assert live.done.wait(WAIT_S)

        replay = Listener(downstream, len(traffic))
        assert Player(path, player_bus, speed=None).play() == len(traffic)
        assert replay.done.wait(WAIT_S)
    assert [(key, payload) for key, payload, _ in replay.samples] == [
        (key, payload) for _, key, payload in traffic
    ]
    # Same key, bytes and Zenoh encoding as the live publication of the same message.
    assert live.samples[0] == next(s for s in replay.samples if s[0] == keys.robot_state("r1"))


def test_player_filters_keys_and_paces_at_the_speed_factor(tmp_path):
    port = free_loopback_port()
    path = tmp_path / "run.mcap"
    traffic = sample_traffic()  # spans 90 ms of receive time
    write(path, traffic)
    states = [(key, payload) for _, key, payload in traffic if key.endswith("/state")]
    with (
        Bus(session_config(peer_port=port, environ={})) as player_bus,
        Bus(session_config(peer_port=port, environ={})) as downstream,
    ):
        replay = Listener(downstream, len(states))
        assert player_bus.wait_for_subscribers(keys.robot_state("r1"), WAIT_S)
        start = time.monotonic()
        played = Player(path, player_bus, [keys.wildcard("robot", "state")], speed=0.5).play()
        elapsed = time.monotonic() - start
        assert replay.done.wait(WAIT_S)
    assert played == len(states) == 2
    assert [(key, payload) for key, payload, _ in replay.samples] == states
    # Recorded gap between the first and last state is 20 ms; at half speed, >= 40 ms.
    assert elapsed >= 0.04

    with pytest.raises(ValueError, match="speed: must be a finite number > 0"):
        Player(path, player_bus, speed=0.0)
    with pytest.raises(ValueError, match="patterns: must be a sequence"):
        Player(path, player_bus, "pdmp/**")
    with pytest.raises(ValueError, match="does not exist"):
        Player(tmp_path / "missing.mcap", player_bus)


@pytest.mark.parametrize("speed", [0.0, -1, math.inf, math.nan, True, "2"])
def test_player_speed_is_a_number_above_zero_or_none(tmp_path, speed):
    # speed is checked before the file: no recording or bus needed
    with pytest.raises(ValueError) as error:
        Player(tmp_path / "missing.mcap", None, speed=speed)
    assert str(error.value) == f"speed: must be a finite number > 0 or None, got {speed!r}"
    for fine in (None, 2, 0.5, np.float32(2.0), np.int64(3)):
        with pytest.raises(ValueError, match="does not exist"):  # the speed passed
            Player(tmp_path / "missing.mcap", None, speed=fine)


def test_player_stops_when_asked(tmp_path):
    path = tmp_path / "run.mcap"
    write(path, sample_traffic())
    stop = threading.Event()
    stop.set()
    with Bus(session_config(peer_port=free_loopback_port(), environ={})) as bus:
        assert Player(path, bus, speed=1.0).play(stop) == 0


def test_a_recording_cut_by_a_kill_is_repaired_for_the_stock_reader(tmp_path):
    """SIGKILL leaves no summary or footer: the stock mcap reader refused such a file."""
    import shutil
    import subprocess
    import sys

    from mcap.reader import make_reader

    from bus import schema as wire
    from bus.recording import RecordingWriter

    live, cut = tmp_path / "live.mcap", tmp_path / "cut.mcap"
    writer = RecordingWriter(live)
    sent = []
    for i in range(40):
        state = wire.RobotState(float(i), "r1", [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0],
                                [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.2])
        sent.append(wire.encode(state))
        writer.write("pdmp/robot/r1/state", sent[-1], 10**9 + i)
    shutil.copy(live, cut)  # what a SIGKILL before close() leaves on disk ...
    writer.close()
    with open(cut, "ab") as stream:
        stream.write(b"\x05\x99\x00")  # ... plus a record cut in half
    with open(cut, "rb") as stream, pytest.raises(Exception):  # noqa: B017 - any refusal
        list(make_reader(stream).iter_messages())
    result = subprocess.run([sys.executable, "-m", "stack.cli", "record-repair", str(cut),
                             "--json"], capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.strip().splitlines()[-1])["messages"] == 40
    with open(cut, "rb") as stream:  # now any MCAP reader reads it, summary included
        reader = make_reader(stream)
        assert reader.get_summary() is not None
        states = [message for _, channel, message in reader.iter_messages()
                  if channel.topic == "pdmp/robot/r1/state"]
    assert len(states) == 40
    assert [p for _, k, p in read_recording(cut) if k == "pdmp/robot/r1/state"] == sent


@pytest.fixture
def tiny_filesystem(tmp_path):
    """A 256 KiB tmpfs: a disk that fills up during a recording (needs root to mount)."""
    folder = tmp_path / "tiny"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(folder)],
                             capture_output=True, text=True, check=False)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({mounted.stderr.strip()})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def test_a_full_disk_stops_the_recording_cleanly(tiny_filesystem):
    """Recording onto a full filesystem: closing raised ENOSPC, the bus was never closed, the
    process hung at exit with 10,656 tracebacks."""
    from bus import schema as wire

    port = free_loopback_port()
    path = tiny_filesystem / "run.mcap"
    with Bus(session_config(peer_port=port, environ={})) as bus:
        recorder = Recorder(path, bus)
        with Bus(session_config(peer_port=port, environ={})) as sender:
            assert sender.wait_for_subscribers("pdmp/robot/r1/state", 10.0)
            for i in range(3000):
                sender.publish("pdmp/robot/r1/state", wire.RobotState(
                    float(i), "r1", [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0],
                    [0.0, 0.0, 0.0], [0.1, 0.2]), block=True)
            deadline = time.monotonic() + 20.0
            while recorder.failure is None and time.monotonic() < deadline:
                time.sleep(0.05)
        recorder.close()  # never raises, and the bus closes after it
        assert recorder.failure is not None and "the disk is full" in recorder.failure
        assert recorder.errors == 0 and recorder.dropped > 0  # one failure, no traceback storm
        kept = recorder.count
    assert 0 < kept < 3000
    readable = len([k for _, k, _ in read_recording(path)])
    assert 0 < readable <= kept  # readable up to the cut (a batch cut in half is dropped)


def test_an_integer_beyond_int64_is_refused_when_encoded_and_when_decoded():
    with pytest.raises(schema.MessageError, match="int64"):
        schema.encode(schema.MissionStatus(0.0, "running", {"n": 2**63}))
    with pytest.raises(schema.MessageError, match="int64"):
        schema.encode(schema.MissionStatus(0.0, "running", {"deep": [{"n": -(2**64)}]}))
    fine = schema.encode(schema.MissionStatus(0.0, "running", {"n": 2**63 - 1}))
    assert schema.decode(fine).summary == {"n": 2**63 - 1}
    forged = fine.replace(str(2**63 - 1).encode(), str(2**63 + 1).encode())
    with pytest.raises(schema.MessageError, match="int64"):
        schema.decode(forged)
