"""Recording to MCAP, reading back (also after SIGKILL or any cut), and playback on the bus."""

import io
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
import zenoh
from mcap.reader import make_reader

from bus import keys, schema
from bus.node import Bus
from bus.recording import (
    SCHEMA_ENCODING,
    SCHEMA_NAME,
    Player,
    Recorder,
    RecordingWriter,
    read_recording,
)
from bus.session import free_loopback_port, session_config

WAIT_S = 20.0  # upper bound for traffic to show up; never reached when things work


def clock(step: int) -> schema.Clock:
    return schema.Clock(sim_time_s=step * 0.01, step=step)


def sample_traffic() -> list[tuple[int, str, bytes]]:
    """(log_time_ns, key, payload) of a small mixed run, 10 ms apart."""
    payloads = [
        (keys.clock(), schema.encode(clock(0))),
        (
            keys.robot_state("r1"),
            schema.encode(
                schema.RobotState(0.0, "r1", [0, 0, 1], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0])
            ),
        ),
        (
            keys.planner_phase("main"),
            schema.encode(schema.Phase(0.0, "main", "approach", 0, ["approach", "grasp"])),
        ),
        (keys.robot_state("r2"), b"garbage is recorded too"),
        (keys.clock(), schema.encode(clock(1))),
        (
            keys.robot_state("r1"),
            schema.encode(
                schema.RobotState(0.01, "r1", [0, 0, 1.1], [0, 0, 0, 1], [0, 0, 10], [0, 0, 0])
            ),
        ),
    ]
    start = 1_700_000_000_000_000_000
    return [(start + i * 10_000_000, key, payload) for i, (key, payload) in enumerate(payloads)]


def write(path, traffic) -> None:
    with RecordingWriter(path) as writer:
        for log_time_ns, key, payload in traffic:
            writer.write(key, payload, log_time_ns)


def test_written_file_reads_back_and_is_a_complete_mcap(tmp_path):
    path = tmp_path / "run.mcap"
    traffic = sample_traffic()
    write(path, traffic)
    assert list(read_recording(path)) == traffic

    # Any MCAP tool reads it: summary, one schema registered once, one channel per key.
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        assert summary.statistics.message_count == len(traffic)
        assert [(s.name, s.encoding) for s in summary.schemas.values()] == [
            (SCHEMA_NAME, SCHEMA_ENCODING)
        ]
        assert b"Byte layout" in next(iter(summary.schemas.values())).data
        topics = sorted(channel.topic for channel in summary.channels.values())
        assert topics == sorted({key for _, key, _ in traffic})
        assert {c.message_encoding for c in summary.channels.values()} == {"pdmp-bin/1"}
        sequences = [(c.topic, m.sequence) for _, c, m in reader.iter_messages()]
    assert sequences[:5] == [
        (keys.clock(), 0),
        (keys.robot_state("r1"), 0),
        (keys.planner_phase("main"), 0),
        (keys.robot_state("r2"), 0),
        (keys.clock(), 1),
    ]


def test_a_recording_cut_anywhere_reads_back_up_to_the_cut(tmp_path):
    path = tmp_path / "run.mcap"
    traffic = sample_traffic()
    write(path, traffic)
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
    with pytest.raises(ValueError, match="log_time_ns must be an int >= 0"):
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
    traffic = sample_traffic()  # spans 50 ms of receive time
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
    assert played == len(states) == 3
    assert [(key, payload) for key, payload, _ in replay.samples] == states
    # Recorded gap between the first and last state is 40 ms; at half speed, >= 80 ms.
    assert elapsed >= 0.08

    with pytest.raises(ValueError, match="speed must be a finite number > 0"):
        Player(path, player_bus, speed=0.0)
    with pytest.raises(ValueError, match="patterns must be a sequence"):
        Player(path, player_bus, "pdmp/**")
    with pytest.raises(ValueError, match="does not exist"):
        Player(tmp_path / "missing.mcap", player_bus)


def test_player_stops_when_asked(tmp_path):
    path = tmp_path / "run.mcap"
    write(path, sample_traffic())
    stop = threading.Event()
    stop.set()
    with Bus(session_config(peer_port=free_loopback_port(), environ={})) as bus:
        assert Player(path, bus, speed=1.0).play(stop) == 0
