"""The Pioneer driver against the simulated robot endpoint, over real TCP sockets.

The endpoint is stepped from a thread at 100 Hz with sim time = wall time, as the sim loop
would; every test gets its own free port.
"""

from __future__ import annotations

import math
import random
import socket
import threading
import time

import numpy as np
import pytest

from bus import aria, schema
from drivers.base import DriverError, DriverUnavailable, GroundSetpoint, ground_command
from drivers.pioneer import PioneerDriver, PioneerSettings, parse_pioneer_url
from sim.pioneer_endpoint import PioneerEndpoint, UnicycleBody

START_POSE = (1.0, 2.0, 0.5)
ROBOT = "p1"


class EndpointRunner:
    """Steps an endpoint (and advances its unicycle) at ``rate_hz`` of wall time."""

    def __init__(self, endpoint: PioneerEndpoint, body: UnicycleBody | None,
                 rate_hz: float = 100.0) -> None:
        self.endpoint = endpoint
        self.body = body
        self.period = 1.0 / rate_hz
        self.error: BaseException | None = None
        self.running = threading.Event()
        self.running.set()
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = 0.0
        try:
            while not self._stop.is_set():
                now = time.monotonic() - self._t0
                if self.running.is_set():
                    if self.body is not None:
                        self.body.advance(now - last)
                    self.endpoint.step(now)
                last = now
                time.sleep(self.period)
        except BaseException as error:  # surfaced by stop()
            self.error = error

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        if self.error is not None:
            raise self.error


@pytest.fixture
def sim():
    body = UnicycleBody(*START_POSE)
    endpoint = PioneerEndpoint(body, port=0, name="sim-p1", watchdog_s=1.0)
    runner = EndpointRunner(endpoint, body)
    yield endpoint, body, runner
    runner.stop()
    endpoint.close()


def make_driver(endpoint: PioneerEndpoint, **settings) -> PioneerDriver:
    options = {"origin_pose": START_POSE, "sip_timeout_s": 0.5, **settings}
    return PioneerDriver(ROBOT, f"tcp://127.0.0.1:{endpoint.port}", PioneerSettings(**options))


def velocity(v: float, omega: float) -> schema.Command:
    return ground_command(0.0, ROBOT, GroundSetpoint(v, omega))


def wait_for(condition, timeout_s: float, period_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(period_s)
    return condition()


def kinds(events) -> list[str]:
    return [event["kind"] for event in events]


class RawHost:
    """A hand-driven host socket, for what the driver would never send."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.reader = aria.PacketReader()
        self.packets: list[aria.Packet] = []

    def send(self, command: int, arg: int | None = None) -> None:
        self.sock.sendall(aria.encode_packet(command, arg))

    def receive(self, until, timeout_s: float = 2.0) -> bool:
        deadline = time.monotonic() + timeout_s
        self.sock.settimeout(0.05)
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                data = b""
            self.packets += self.reader.feed(data)
            if until(self.packets):
                return True
        return False

    def open(self) -> None:
        for sync in (aria.SYNC0, aria.SYNC1, aria.SYNC2):
            self.send(sync)
            assert self.receive(lambda packets, s=sync: any(p.command_id == s for p in packets))
        self.send(aria.OPEN)
        assert self.receive(lambda packets: any(p.command_id in aria.SIP_IDS for p in packets))

    def close(self) -> None:
        self.sock.close()


# ------------------------------------------------------------------------------ tests
def test_handshake_enable_and_first_state(sim):
    endpoint, body, _ = sim
    with make_driver(endpoint) as driver:
        assert driver.start() is driver
        assert (driver.robot_name, driver.robot_class, driver.robot_subclass) == (
            "sim-p1", "Pioneer", "p3dx")
        assert endpoint.session == "open" and endpoint.motors_enabled
        assert driver.stats["handshake_attempts"] == 1 and driver.stats["resyncs"] == 0
        assert driver.link_ok
        state = driver.latest_state(12.5)
        assert isinstance(state, schema.RobotState)
        assert state.stamp == 12.5 and state.robot_id == ROBOT
        np.testing.assert_allclose(state.position_m, [1.0, 2.0, 0.0], atol=1e-3)
        np.testing.assert_allclose(state.quaternion_xyzw,
                                   [0, 0, math.sin(0.25), math.cos(0.25)], atol=2e-3)
        assert driver.status().battery_v == pytest.approx(12.5)
        assert driver.pop_events() == []
        time.sleep(1.3)  # idle, no set-point yet: PULSE every 0.5 s feeds the 1 s watchdog
        assert driver.stats["pulses_sent"] >= 2 and driver.stats["motion_sent"] == 0
        assert endpoint.stats["watchdog_stops"] == 0
        driver.start()  # idempotent
    assert driver.closed
    assert wait_for(lambda: endpoint.stats["closes"] == 1 and not endpoint.client_connected, 2.0)


def test_velocity_drives_the_body_and_the_sip_pose_follows(sim):
    endpoint, body, _ = sim
    with make_driver(endpoint).start() as driver:
        for _ in range(40):  # the agent's control rate: 20 Hz for 2 s
            driver.send(velocity(0.3, 0.2))
            time.sleep(0.05)
        assert endpoint.targets == pytest.approx((0.3, math.radians(11)), abs=1e-9)  # rounded
        moving = driver.status()
        assert moving.v_m_s == pytest.approx(0.3, abs=0.01)
        assert moving.omega_rad_s == pytest.approx(math.radians(11), abs=0.01)
        assert driver.stats["motion_sent"] < 40  # rate-limited to the robot's cycle
        driver.send(velocity(0.0, 0.0))
        assert wait_for(lambda: body.command == (0.0, 0.0), 3.0)
        time.sleep(0.3)  # a couple of SIPs of the robot at rest
        x, y, yaw = body.pose()
        assert math.hypot(x - START_POSE[0], y - START_POSE[1]) > 0.4
        state = driver.latest_state(0.0)
        np.testing.assert_allclose(state.position_m[:2], [x, y], atol=2e-3)
        yaw_state = 2.0 * math.atan2(state.quaternion_xyzw[2], state.quaternion_xyzw[3])
        assert abs(math.remainder(yaw_state - yaw, math.tau)) < 3e-3
        np.testing.assert_allclose(state.velocity_m_s, 0.0, atol=1e-9)


def test_resend_keeps_moving_while_the_robot_watchdog_stops_a_silent_host(sim):
    endpoint, body, _ = sim
    with make_driver(endpoint).start() as driver:
        driver.send(velocity(0.2, 0.0))  # once: the keep-alive re-sends it every 0.5 s
        time.sleep(2.5)  # more than twice the endpoint's 1 s watchdog
        assert not endpoint.watchdog_tripped
        assert body.command[0] == pytest.approx(0.2)
        assert endpoint.stats["watchdog_stops"] == 0

    assert wait_for(lambda: not endpoint.client_connected, 2.0)
    host = RawHost(endpoint.port)  # a host that sends one VEL and then nothing
    try:
        host.open()
        host.send(aria.ENABLE, 1)
        host.send(aria.VEL, 200)
        silent_since = time.monotonic()
        assert wait_for(lambda: body.command[0] == pytest.approx(0.2), 2.0)
        assert wait_for(lambda: endpoint.watchdog_tripped, 3.0)
        assert 0.9 < time.monotonic() - silent_since < 1.5  # the endpoint's 1 s watchdog
        assert wait_for(lambda: body.command == (0.0, 0.0), 2.0)  # decelerated to rest
        assert endpoint.stats["watchdog_stops"] == 1
        host.send(aria.PULSE)  # the host is back: stopped until it commands motion again
        assert wait_for(lambda: not endpoint.watchdog_tripped, 1.0)
        assert body.command == (0.0, 0.0)
    finally:
        host.close()


def test_link_loss_is_detected_and_recovery_reported(sim):
    endpoint, _, runner = sim
    with make_driver(endpoint).start() as driver:
        runner.running.clear()  # the robot stops answering: no more SIPs
        assert wait_for(lambda: not driver.link_ok, 2.0)
        assert driver.latest_state(1.0) is None
        events = driver.pop_events()
        assert kinds(events) == ["link_lost"] and "no SIP" in events[0]["reason"]
        runner.running.set()
        assert wait_for(lambda: driver.link_ok, 2.0)
        assert kinds(driver.pop_events()) == ["link_restored"]
        assert driver.latest_state(2.0) is not None

        runner.stop()
        endpoint.close()  # the robot goes away altogether
        assert wait_for(lambda: "link_lost" in kinds(driver.pop_events()), 2.0)
        with pytest.raises(DriverError, match="down"):
            driver.send(velocity(0.1, 0.0))
    runner.error = None


def test_stall_stops_the_robot_and_is_reported(sim):
    endpoint, body, _ = sim
    settings = {"fault_hold_s": 0.5}
    with make_driver(endpoint, **settings).start() as driver:
        driver.send(velocity(0.3, 0.0))
        assert wait_for(lambda: body.command[0] > 0.1, 2.0)
        body.set_stalled(True, False)
        assert wait_for(lambda: "stall" in kinds(driver.pop_events()), 1.0)
        assert wait_for(lambda: endpoint.targets == (0.0, 0.0), 0.5)
        for _ in range(10):  # the agent keeps asking: the driver keeps the robot stopped
            driver.send(velocity(0.3, 0.0))
            time.sleep(0.05)
        assert endpoint.targets == (0.0, 0.0)
        assert driver.status().left_stall and not driver.status().right_stall
        assert driver.fault == "a wheel stalled"  # what the agent reports while it lasts
        body.set_stalled(False, False)
        time.sleep(0.25)
        assert endpoint.targets == (0.0, 0.0)  # held for fault_hold_s after the stall
        assert driver.fault is not None and "after a fault" in driver.fault
        assert wait_for(lambda: endpoint.targets[0] == pytest.approx(0.3), 2.0)
        assert driver.fault is None


def test_motors_disabled_on_the_robot_stops_and_is_reported(sim):
    endpoint, body, _ = sim
    with make_driver(endpoint).start() as driver:
        driver.send(velocity(0.2, 0.1))
        assert wait_for(lambda: body.command[0] > 0.05, 2.0)
        endpoint.set_motors_enabled(False)  # someone pressed the motor button
        assert wait_for(lambda: "motors_disabled" in kinds(driver.pop_events()), 1.0)
        assert driver.fault == "the motors are off"
        assert body.command == (0.0, 0.0)
        endpoint.set_motors_enabled(True)
        assert wait_for(lambda: driver.status().motors_enabled, 1.0)
        time.sleep(0.3)
        assert endpoint.targets == (0.0, 0.0)  # still the stop: motion only after the hold
        assert wait_for(lambda: endpoint.targets[0] == pytest.approx(0.2), 2.5)


def test_fuzzed_bytes_never_crash_the_endpoint(sim):
    endpoint, _, runner = sim
    rng = random.Random(12)
    valid = aria.encode_packet(aria.VEL, 100)
    blobs = [
        bytes(rng.randrange(256) for _ in range(5000)),
        aria.SYNC_BYTES + b"\xff" * 300,  # oversized count
        valid[:-3],  # truncated
        valid[:-1] + bytes([valid[-1] ^ 1]),  # bad checksum
        aria.encode_frame(aria.VEL, b""),  # VEL without its argument
        aria.encode_frame(aria.VEL2, b"\x3b"),  # truncated argument
        aria.encode_frame(200, b"\x01\x02"),  # unknown command
        (aria.SYNC_BYTES + bytes([aria.MAX_COUNT]) + bytes(rng.randrange(256)
                                                          for _ in range(aria.MAX_COUNT))),
    ]
    for round_ in range(3):
        host = RawHost(endpoint.port)
        try:
            if round_ == 1:
                host.open()  # the same garbage, this time to an open connection
            for blob in blobs:
                for start in range(0, len(blob), 700):
                    host.sock.sendall(blob[start:start + 700])
                time.sleep(0.01)
            time.sleep(0.15)
        finally:
            host.close()
        assert wait_for(lambda: not endpoint.client_connected, 2.0)
    stats = endpoint.stats
    assert stats["bad_checksum"] > 0 and stats["bad_count"] > 0
    assert stats["garbage_bytes"] > 1000 and stats["bad_args"] >= 1
    assert stats["unknown_commands"] >= 1 and stats["clients_accepted"] == 3
    assert runner.error is None
    with make_driver(endpoint).start() as driver:  # still serves a proper host
        assert driver.link_ok


# A P3-DX SIP's fixed part: x, y, theta, left and right wheel speeds, battery, stall and bumpers,
# control, flags, compass (18 bytes), then the sonar count.
SIP_FIXED_BYTES = 18
FUZZ_KINDS = ("random", "bad_checksum", "truncated", "oversized_count", "undersized_count",
              "malformed_sip", "sonar_overrun", "other_packet")


def fuzzed_sip_stream(rng: random.Random, rounds: int):
    """A robot's byte stream: ``rounds`` valid SIPs, each followed by one to three bad items.

    The valid SIPs move the robot along x and y, across the 15-bit wrap of the x counter.
    Returns ``(items, sips, counts)``: the byte strings in sending order, the valid SIPs in
    order, and how many bad items of each of :data:`FUZZ_KINDS` there are.
    """
    items: list[bytes] = []
    sips: list[aria.Sip] = []
    counts = dict.fromkeys(FUZZ_KINDS, 0)
    for i in range(rounds):
        sip = aria.Sip(moving=True, x_raw=(0x7F00 + 7 * i) & 0x7FFF, y_raw=2000 + 3 * i,
                       theta_raw=(5 * i) % 2048, left_vel_raw=195, right_vel_raw=205,
                       battery_dv=125, flags=aria.FLAG_MOTORS_ON)
        frame = aria.encode_sip(sip)
        items.append(frame)
        sips.append(sip)
        payload = frame[4:-2]
        for _ in range(rng.randint(1, 3)):
            kind = rng.choice(FUZZ_KINDS)
            counts[kind] += 1
            if kind == "random":
                items.append(rng.randbytes(rng.randint(1, 300)))
            elif kind == "bad_checksum":  # one bit flipped after the count byte
                damaged = bytearray(frame)
                damaged[rng.randrange(3, len(damaged))] ^= 1 << rng.randrange(8)
                items.append(bytes(damaged))
            elif kind == "truncated":  # shorter than its count says (the next bytes fill it)
                items.append(frame[:rng.randrange(3, len(frame))])
            elif kind == "oversized_count":
                items.append(aria.SYNC_BYTES + bytes([rng.randint(aria.MAX_COUNT + 1, 255)])
                             + rng.randbytes(rng.randint(0, 60)))
            elif kind == "undersized_count":
                items.append(aria.SYNC_BYTES + bytes([rng.randint(0, aria.MIN_COUNT - 1)])
                             + rng.randbytes(rng.randint(0, 4)))
            elif kind == "malformed_sip":  # a well-framed SIP cut short inside its fields
                items.append(aria.encode_frame(rng.choice(sorted(aria.SIP_IDS)),
                                               payload[:rng.randrange(SIP_FIXED_BYTES)]))
            elif kind == "sonar_overrun":  # more sonar readings announced than sent
                announced = rng.randint(1, 20)
                items.append(aria.encode_frame(aria.SIP_MOVING, payload[:SIP_FIXED_BYTES]
                                               + bytes([announced])
                                               + rng.randbytes(3 * rng.randrange(announced))))
            else:
                command = rng.choice([c for c in range(256) if c not in aria.SIP_IDS])
                items.append(aria.encode_frame(command, rng.randbytes(rng.randint(0, 20))))
    return items, sips, counts


class FuzzingRobot:
    """A fake robot on a TCP port of its own: a P3-DX's handshake echoes, then, once the host
    sent ``OPEN``, ``items`` one after the other ``pace_s`` apart, then a copy of the last valid
    SIP every 20 ms until :meth:`stop_sips`.

    ``from_host`` holds the host's packets, ``host_packets_at_end`` how many had come when the
    items were all sent, ``valid_sips_sent`` the valid SIPs sent (items' and copies).
    """

    def __init__(self, items: list[bytes], last_sip: aria.Sip, valid_in_items: int,
                 pace_s: float = 0.004) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.items, self.last_sip, self.pace_s = items, last_sip, pace_s
        self.from_host: list[aria.Packet] = []
        self.host_packets_at_end = 0
        self.valid_sips_sent = 0
        self._valid_in_items = valid_in_items
        self.items_sent = threading.Event()
        self.error: BaseException | None = None
        self._reader = aria.PacketReader()
        self._handshake = 0  # SYNCs echoed; 4 once OPEN came
        self._sending = threading.Event()
        self._sending.set()
        self._sips_stopped = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _receive(self, connection: socket.socket) -> bool:
        """Read what the host sent, echo the SYNCs before OPEN; False once the host closed."""
        while True:
            try:
                data = connection.recv(4096)
            except (BlockingIOError, TimeoutError):
                return True
            if not data:
                return False
            for packet in self._reader.feed(data):
                self.from_host.append(packet)
                # SYNC0, SYNC1, SYNC2 in turn are echoed, then OPEN (SYNC1's id) opens.
                if self._handshake < 3 and packet.command_id == self._handshake:
                    connection.sendall(aria.encode_sync2_reply("fuzz-p1")
                                       if packet.command_id == aria.SYNC2
                                       else aria.encode_packet(packet.command_id))
                    self._handshake += 1
                elif self._handshake == 3 and packet.command_id == aria.OPEN:
                    self._handshake = 4

    def _serve(self) -> None:
        try:
            self.server.settimeout(5.0)
            connection, _ = self.server.accept()
            with connection:
                connection.settimeout(0.01)
                deadline = time.monotonic() + 5.0
                while self._handshake < 4:
                    assert time.monotonic() < deadline, "no OPEN from the host"
                    assert self._receive(connection), "the host closed during the handshake"
                connection.setblocking(False)
                for item in self.items:
                    connection.sendall(item)
                    time.sleep(self.pace_s)
                    self._receive(connection)
                self.valid_sips_sent = self._valid_in_items
                self.host_packets_at_end = len(self.from_host)
                self.items_sent.set()
                copy = aria.encode_sip(self.last_sip)
                while self._sending.is_set():
                    connection.sendall(copy)
                    self.valid_sips_sent += 1
                    time.sleep(0.02)
                    if not self._receive(connection):
                        break
                self._sips_stopped.set()
                while self._receive(connection):
                    time.sleep(0.01)
        except BaseException as error:  # surfaced by close()
            self.error = error
        finally:
            self.items_sent.set()
            self._sips_stopped.set()

    def stop_sips(self) -> None:
        self._sending.clear()
        assert self._sips_stopped.wait(2.0)

    def close(self) -> None:
        self._sending.clear()
        self.server.close()
        self._thread.join(timeout=5.0)
        if self.error is not None:
            raise self.error


def test_fuzzed_frames_between_sips_never_crash_the_driver(monkeypatch):
    """After a valid handshake the robot sends 150 valid SIPs with random bytes, bad
    checksums, truncated frames, byte counts out of range, malformed SIPs and unknown packets
    between them (seeded): no exception in any thread, both driver threads alive, every valid
    SIP parsed into the state, every bad SIP and frame counted, set-points still sent."""
    thread_errors = []
    monkeypatch.setattr(threading, "excepthook", thread_errors.append)
    items, sips, counts = fuzzed_sip_stream(random.Random(12), rounds=150)
    assert all(counts.values())  # every kind is in the stream
    robot = FuzzingRobot(items, sips[-1], len(sips))
    try:
        driver = PioneerDriver(ROBOT, f"tcp://127.0.0.1:{robot.port}",
                               PioneerSettings(sip_timeout_s=0.5))
        with driver.start():
            assert driver.robot_name == "fuzz-p1"
            sip_counts = []
            deadline = time.monotonic() + 5.0
            while not robot.items_sent.is_set() and time.monotonic() < deadline:
                driver.send(velocity(0.2, 0.0))
                sip_counts.append(driver.status().sip_count)
                time.sleep(0.02)
            assert robot.items_sent.is_set() and robot.error is None
            # The state kept updating while the garbage came, and every valid SIP was parsed.
            assert len(sip_counts) > 5 and len(set(sip_counts)) > 0.25 * len(sip_counts)
            assert wait_for(lambda: driver.status().sip_count >= len(sips), 1.0)
            unwrapper = aria.OdometryUnwrapper(aria.P3DX)
            for sip in sips:
                x, y = unwrapper.update(sip.x_raw, sip.y_raw)
            status = driver.status()
            assert (status.x_m, status.y_m) == pytest.approx((x, y), abs=1e-9)
            assert x > 0.3  # x crossed the counter's wrap and was unwrapped
            assert status.yaw_rad == pytest.approx(aria.P3DX.heading_rad(sips[-1].theta_raw))
            assert status.v_m_s == pytest.approx(0.2) and status.motors_enabled
            # Both threads are alive: set-points still go out and the link is up.
            assert all(thread.is_alive() for thread in driver._threads)
            driver.send(velocity(0.1, math.radians(17)))
            assert wait_for(lambda: {(p.command_id, p.int_arg())
                                     for p in robot.from_host[robot.host_packets_at_end:]}
                            >= {(aria.VEL, 100), (aria.RVEL, 17)}, 1.0)
            assert driver.link_ok and driver.pop_events() == []
            robot.stop_sips()
            time.sleep(0.15)
            # Valid SIPs counted exactly; malformed ones and other packets as errors, exactly.
            assert driver.stats["sips"] == robot.valid_sips_sent
            assert driver.stats["sip_errors"] == counts["malformed_sip"] + counts["sonar_overrun"]
            assert driver.stats["other_packets"] == counts["other_packet"]
            framing = driver._reader.stats  # the frame parser's own counters
            assert framing["bad_checksum"] >= counts["bad_checksum"] + counts["truncated"]
            assert framing["bad_count"] >= counts["oversized_count"] + counts["undersized_count"]
            assert framing["garbage_bytes"] > 1000
    finally:
        robot.close()
    assert thread_errors == []


class CorruptingProxy:
    """TCP proxy between driver and endpoint that turns the first SYNC0 echo into a SYNC1."""

    def __init__(self, target_port: int) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.target_port = target_port
        self.to_robot: list[aria.Packet] = []
        self.corrupted = 0
        self._threads = [threading.Thread(target=self._serve, daemon=True)]
        self._threads[0].start()

    def _serve(self) -> None:
        host, _ = self.server.accept()
        robot = socket.create_connection(("127.0.0.1", self.target_port))
        threading.Thread(target=self._pump, args=(host, robot, True), daemon=True).start()
        self._pump(robot, host, False)

    def _pump(self, source: socket.socket, sink: socket.socket, upstream: bool) -> None:
        reader = aria.PacketReader()
        try:
            while data := source.recv(4096):
                for packet in reader.feed(data):
                    if upstream:
                        self.to_robot.append(packet)
                    elif packet.command_id == aria.SYNC0 and not self.corrupted:
                        self.corrupted += 1
                        packet = aria.Packet(aria.SYNC1)
                    sink.sendall(packet.to_bytes())
        except OSError:
            pass
        finally:
            for end in (source, sink):
                try:
                    end.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def close(self) -> None:
        self.server.close()


def test_wrong_sync_echo_triggers_close_and_resync(sim):
    endpoint, _, _ = sim
    proxy = CorruptingProxy(endpoint.port)
    try:
        driver = PioneerDriver(ROBOT, f"tcp://127.0.0.1:{proxy.port}",
                               PioneerSettings(origin_pose=START_POSE))
        with driver.start():
            assert proxy.corrupted == 1
            assert driver.stats["resyncs"] == 1 and driver.stats["handshake_attempts"] == 2
            assert driver.robot_subclass == "p3dx" and driver.link_ok
            ids = [packet.command_id for packet in proxy.to_robot]
            # SYNC0, (wrong echo) CLOSE, then the full sequence, OPEN, PULSE, ENABLE
            assert ids[:7] == [aria.SYNC0, aria.CLOSE, aria.SYNC0, aria.SYNC1, aria.SYNC2,
                               aria.OPEN, aria.PULSE]
            assert proxy.to_robot[7] == aria.Packet(aria.ENABLE, bytes([aria.ARG_INT, 1, 0]))
    finally:
        proxy.close()


def test_handshake_gives_up_on_a_silent_port():
    silent = socket.create_server(("127.0.0.1", 0))
    try:
        driver = PioneerDriver(ROBOT, f"tcp://127.0.0.1:{silent.getsockname()[1]}",
                               PioneerSettings(sync_timeout_s=0.1, handshake_attempts=2))
        with pytest.raises(DriverError, match="handshake .* failed after 2 attempts: no reply"):
            driver.start()
        driver.close()
        driver.close()  # idempotent
    finally:
        silent.close()
    unused = socket.create_server(("127.0.0.1", 0))
    port = unused.getsockname()[1]
    unused.close()
    with pytest.raises(DriverError, match="cannot connect"):
        PioneerDriver(ROBOT, f"tcp://127.0.0.1:{port}").start()


def test_commands_urls_settings_and_arm_link_are_checked(sim):
    endpoint, _, _ = sim
    driver = make_driver(endpoint)
    with pytest.raises(DriverError, match="not started"):
        driver.send(velocity(0.1, 0.0))
    received = []
    arm = PioneerDriver(ROBOT, "tcp://localhost", arm_link=lambda t, q: received.append((t, q)))
    arm.send_arm(1.5, [0.1, 0.2])
    assert received[0][0] == 1.5 and received[0][1].tolist() == [0.1, 0.2]
    with pytest.raises(DriverUnavailable, match="no arm_link"):
        driver.send_arm(0.0, [0.0])
    with driver.start():
        with pytest.raises(DriverError, match="does not accept 'position'"):
            driver.send(schema.Command(0.0, ROBOT, "position", np.zeros(12)))
        with pytest.raises(DriverError, match="command for 'other'"):
            driver.send(schema.Command(0.0, "other", "velocity", np.zeros(2)))
        driver.send(velocity(5.0, -20.0))  # clamped to MaxVelocity and MaxRVelocity
        assert wait_for(lambda: endpoint.targets == pytest.approx(
            (2.2, -math.radians(500))), 1.0)
        driver.send(schema.Command(0.0, ROBOT, "hold", np.array([1.0, 2.0, 0.0, 0.5])))
        assert wait_for(lambda: endpoint.targets == (0.0, 0.0), 1.0)
    with pytest.raises(DriverError, match="closed"):
        driver.start()

    assert parse_pioneer_url("tcp://robot.local").port == 8101
    assert parse_pioneer_url("tcp://10.0.0.2:8102").host == "10.0.0.2"
    serial_url = parse_pioneer_url("serial:///dev/ttyUSB0?baud=38400")
    assert (serial_url.kind, serial_url.device, serial_url.baud) == ("serial", "/dev/ttyUSB0",
                                                                     38400)
    assert parse_pioneer_url("serial:///dev/ttyS0").baud == 9600
    for bad, message in [("", "non-empty"), ("udp://x:1", "tcp:// or serial://"),
                         ("tcp://:8101", "no host"), ("tcp://h:99999", "port"),
                         ("tcp://h:1/path", "nothing more"), ("serial://", "no device"),
                         ("serial:///dev/ttyS0?baud=fast", "baud"),
                         ("serial:///dev/ttyS0?speed=1", "only serial option")]:
        with pytest.raises(ValueError, match=message):
            PioneerDriver(ROBOT, bad)
    with pytest.raises(ValueError, match="resend_s"):
        PioneerSettings(resend_s=0.0)
    with pytest.raises(ValueError, match="origin_pose"):
        PioneerSettings(origin_pose=(0.0, 1.0))
    with pytest.raises(ValueError, match="settings"):
        PioneerDriver(ROBOT, "tcp://h", settings={"no_such": 1})
    assert PioneerDriver(ROBOT, "tcp://h", settings={"resend_s": 0.25}).settings.resend_s == 0.25


def test_pybullet_pioneer_behind_the_endpoint_drives_and_stalls_at_a_wall():
    from sim.pioneer_endpoint import PioneerBody
    from sim.world import World

    with World(physics_hz=400, control_hz=100) as world:
        robot = world.spawn_pioneer(ROBOT, [0.0, 0.0], yaw_rad=0.0)
        world.add_obstacle({"box": {"center": [1.0, 0.0, 0.3], "half_size": [0.05, 1.0, 0.3]}})
        world.run_for(0.3)  # settle on the wheels
        body = PioneerBody(robot)
        start = body.pose()
        endpoint = PioneerEndpoint(body, port=0)
        stop = threading.Event()

        def sim_loop() -> None:  # the sim node's part: endpoint first, then the physics
            wall0, sim0 = time.monotonic(), world.sim_time_s
            while not stop.is_set():
                endpoint.step(world.sim_time_s)
                world.step_control(1)
                ahead = (world.sim_time_s - sim0) - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)

        loop = threading.Thread(target=sim_loop, daemon=True)
        loop.start()
        try:
            with PioneerDriver(ROBOT, f"tcp://127.0.0.1:{endpoint.port}",
                               PioneerSettings(origin_pose=start)).start() as driver:
                driver.send(velocity(0.3, 0.0))
                assert wait_for(lambda: driver.status().x_m > 0.3, 4.0)
                assert driver.status().v_m_s == pytest.approx(0.3, abs=0.03)
                assert abs(driver.status().y_m) < 0.01
                assert wait_for(lambda: "stall" in kinds(driver.pop_events()), 5.0)
                assert wait_for(lambda: endpoint.commanded == (0.0, 0.0), 2.0)
                time.sleep(0.3)
                stop.set()
                loop.join(timeout=5.0)
                reported = driver.status()
                x, y, _ = body.pose()
                assert 0.6 < x < 0.9  # at the wall, 1 m ahead less the robot's front
                assert math.hypot(reported.x_m - x, reported.y_m - y) < 0.02
        finally:
            stop.set()
            loop.join(timeout=5.0)
            endpoint.close()


def drive_pioneer_body(segments, wall_x_m=None):
    """Drive a :class:`PioneerBody` on a PyBullet Pioneer through ``segments`` of
    ``(duration [s], v [m/s], omega [rad/s])`` targets, ramped as the simulated firmware ramps
    them (:data:`sim.endpoints.SIMULATED_PIONEER_LIMITS`), asking for the stall flags once per
    SIP (0.1 s) as the endpoint does; returns ``[(t, (left, right), x)]`` per SIP."""
    from sim.endpoints import SIMULATED_PIONEER_LIMITS as limits
    from sim.pioneer_endpoint import PioneerBody, _approach
    from sim.world import World

    with World(physics_hz=400, control_hz=100) as world:
        robot = world.spawn_pioneer(ROBOT, [0.0, 0.0], yaw_rad=0.0)
        if wall_x_m is not None:
            world.add_obstacle({"box": {"center": [wall_x_m, 0.0, 0.3],
                                        "half_size": [0.05, 1.0, 0.3]}})
        world.run_for(0.3)
        body = PioneerBody(robot)
        v = omega = 0.0
        readings, step = [], 0
        for duration, target_v, target_omega in segments:
            for _ in range(round(duration * 100)):
                v = _approach(v, target_v, limits.trans_accel_mm_s2 / 1000,
                              limits.trans_decel_mm_s2 / 1000, 0.01)
                omega = _approach(omega, target_omega, math.radians(limits.rot_accel_deg_s2),
                                  math.radians(limits.rot_decel_deg_s2), 0.01)
                body.set_velocity(v, omega)
                if step % 10 == 0:
                    readings.append((step / 100, body.stalled(), body.pose()[0]))
                world.step_control(1)
                step += 1
        return readings


@pytest.mark.parametrize("correction_m_s", [-0.053, 0.053])
def test_the_pitch_after_a_hard_stop_is_no_stall_but_a_wall_is(correction_m_s):
    # The end of the tracks plan as the sim saw it: 1 m/s on an arc, the plan's stop (20 m/s^2),
    # then the agent's small correction held while its finish is late. The chassis pitches
    # forward about 25 degrees and falls back 0.6 s later; with a signed 0.3 s average the
    # wheels turning freely at the correction's speed were reported stalled (0.2 s after it
    # backwards, at the fall-back forwards).
    cruise = [(1.5, 1.0, 0.0), (1.5, 1.0, -0.9)]
    readings = drive_pioneer_body(cruise + [(1.5, correction_m_s, 0.0)])
    assert [t for t, flags, _ in readings if any(flags)] == []
    # A real block still is one: into a wall at 0.3 m/s (the robot's front reaches it at
    # x = 0.7 m), a wheel (one or the other: the robot twists as it pushes) stalled within
    # 0.5 s and for most of the time it pushes.
    readings = drive_pioneer_body([(5.0, 0.3, 0.0)], wall_x_m=1.0)
    contact = next(t for t, _, x in readings if x > 0.7)
    pushing = [any(flags) for t, flags, _ in readings if t > contact + 0.5 - 1e-9]
    assert len(pushing) > 15 and pushing[0]
    assert sum(pushing) >= 0.8 * len(pushing)
    assert max(x for _, _, x in readings) < 0.75


def test_driving_backwards_across_the_odometry_origin_unwraps_the_counters(sim):
    endpoint, body, _ = sim
    with make_driver(endpoint).start() as driver:
        for _ in range(20):  # x and y of the odometry frame go negative: counters wrap
            driver.send(velocity(-0.4, -0.3))
            time.sleep(0.1)
        driver.send(velocity(0.0, 0.0))
        assert wait_for(lambda: body.command == (0.0, 0.0), 3.0)
        time.sleep(0.3)
        x, y, _ = body.pose()
        assert math.hypot(x - START_POSE[0], y - START_POSE[1]) > 0.3
        state = driver.latest_state(0.0)
        np.testing.assert_allclose(state.position_m[:2], [x, y], atol=2e-3)


def test_endpoint_limits_vel2_stops_seto_and_close_from_a_raw_host(sim):
    endpoint, body, _ = sim

    def last_sip(host: RawHost) -> aria.Sip:
        """A SIP sent after what the host sent so far was handled."""
        host.receive(lambda packets: False, timeout_s=0.15)  # drain the SIPs queued meanwhile
        count = len(host.packets)
        assert host.receive(lambda packets: len(packets) > count)
        return aria.decode_sip(next(p for p in reversed(host.packets)
                                    if p.command_id in aria.SIP_IDS))

    host = RawHost(endpoint.port)
    try:
        host.open()
        name = next(p for p in host.packets if p.command_id == aria.SYNC2)
        assert aria.decode_sync2_reply(name) == ("sim-p1", "Pioneer", "p3dx")
        assert not last_sip(host).motors_enabled
        host.send(aria.VEL, 300)  # motors off: ignored
        time.sleep(0.1)
        assert endpoint.commanded == (0.0, 0.0)
        host.send(aria.ENABLE, 1)
        host.send(aria.SETV, 100)
        host.send(aria.VEL, 300)
        assert wait_for(lambda: endpoint.commanded[0] == pytest.approx(0.1), 1.5)
        time.sleep(0.2)
        assert endpoint.commanded[0] == pytest.approx(0.1)  # capped by SETV
        assert last_sip(host).motors_enabled
        host.send(aria.SETA, 2000)
        host.send(aria.SETV, 2200)
        host.send(aria.VEL, 500)
        assert wait_for(lambda: endpoint.commanded[0] == pytest.approx(0.5), 1.0)
        host.send(aria.ESTOP)
        assert wait_for(lambda: endpoint.commanded == (0.0, 0.0), 0.3)

        host.send(aria.SETRV, 20)
        left, right = -5, 5  # VEL2: left wheel in the high byte, right in the low byte
        host.send(aria.VEL2, ((left & 0xFF) << 8 | right) - (0x10000 if left < 0 else 0))
        omega = 0.5 * (5 * 20 - (-5 * 20)) * aria.P3DX.diff_conv_per_mm
        assert wait_for(lambda: endpoint.targets == pytest.approx((0.0, omega)), 0.5)
        assert wait_for(lambda: endpoint.commanded[1] == pytest.approx(math.radians(20)), 1.5)
        host.send(aria.STOP)
        assert wait_for(lambda: endpoint.commanded == (0.0, 0.0), 1.0)

        x, y, yaw = body.pose()
        assert math.hypot(x - START_POSE[0], y - START_POSE[1]) > 0.1
        host.send(aria.SETO)  # odometry reset where the robot stands
        sip = last_sip(host)
        assert sip.x_raw in (0, 0x7FFF) and sip.y_raw in (0, 0x7FFF) and abs(sip.theta_raw) <= 1
        host.send(aria.ENABLE, 0)
        assert wait_for(lambda: not endpoint.motors_enabled, 0.5)
        assert not last_sip(host).motors_enabled
        host.send(aria.CLOSE)
        assert wait_for(lambda: endpoint.session == "sync0", 0.5)
        count = len(host.packets)
        time.sleep(0.3)
        host.receive(lambda packets: False, timeout_s=0.1)
        assert len(host.packets) <= count + 1  # at most one SIP that was on its way
        assert endpoint.stats["bad_args"] == 0 and endpoint.stats["unknown_commands"] == 0
    finally:
        host.close()


@pytest.mark.parametrize("origin, message", [
    ((0.0, 1.0), "PioneerSettings.origin_pose: must be three finite numbers (x [m], y [m], "
                 "yaw [rad]), got (0.0, 1.0)"),
    ("0 0 0", "PioneerSettings.origin_pose: must be three finite numbers (x [m], y [m], "
              "yaw [rad]), got '0 0 0'"),
    ((0.0, 1.0, True), "PioneerSettings.origin_pose[2]: must be a finite number, got True"),
    ((0.0, "1", 0.0), "PioneerSettings.origin_pose[1]: must be a finite number, got '1'"),
    ((math.nan, 1.0, 0.0), "PioneerSettings.origin_pose[0]: must be a finite number, got nan"),
])
def test_the_pioneer_origin_pose_is_three_finite_numbers(origin, message):
    with pytest.raises(ValueError) as error:
        PioneerSettings(origin_pose=origin)
    assert str(error.value) == message
    pose = PioneerSettings(origin_pose=[np.float32(1.5), np.int64(2), 0]).origin_pose
    assert pose == (1.5, 2.0, 0.0) and all(type(v) is float for v in pose)


@pytest.mark.parametrize("dt_s, message", [
    (-0.1, "UnicycleBody.advance dt_s: must be >= 0, got -0.1"),
    (math.inf, "UnicycleBody.advance dt_s: must be a finite number, got inf"),
    (True, "UnicycleBody.advance dt_s: must be a finite number, got True"),
    ("0.1", "UnicycleBody.advance dt_s: must be a finite number, got '0.1'"),
])
def test_the_unicycle_body_advances_by_a_finite_time_at_least_zero(dt_s, message):
    body = UnicycleBody()
    body.set_velocity(1.0, 0.0)
    with pytest.raises(ValueError) as error:
        body.advance(dt_s)
    assert str(error.value) == message
    body.advance(np.float32(0.5))
    body.advance(0)
    assert body.pose()[0] == pytest.approx(0.5)


def test_endpoint_and_bodies_check_their_inputs():
    from sim.pioneer_endpoint import MotionLimits

    body = UnicycleBody()
    for options, message in [({"port": -1}, "port"), ({"watchdog_s": 0.0}, "watchdog_s"),
                             ({"battery_v": 30.0}, "battery_v"),
                             ({"odometry_origin": (0.0, 1.0)}, "odometry_origin"),
                             ({"name": "a\0b"}, "name")]:
        with pytest.raises(ValueError, match=message):
            PioneerEndpoint(body, **{"port": 0, **options})
    with pytest.raises(ValueError, match="trans_accel_mm_s2"):
        MotionLimits(trans_accel_mm_s2=-1.0)
    with pytest.raises(ValueError, match="yaw_rad"):
        UnicycleBody(yaw_rad=math.nan)
    with pytest.raises(ValueError, match="dt_s"):
        body.advance(-0.1)
    with PioneerEndpoint(body, port=0) as endpoint:
        endpoint.step(0.0)
        with pytest.raises(ValueError, match="now_s"):
            endpoint.step(math.inf)
    endpoint.step(1.0)  # closed: a no-op


@pytest.mark.parametrize("v, omega, message", [
    (math.nan, 0.0, "UnicycleBody.set_velocity v_m_s: must be a finite number, got nan"),
    (0.1, math.inf, "UnicycleBody.set_velocity omega_rad_s: must be a finite number, got inf"),
    ("0.1", 0.0, "UnicycleBody.set_velocity v_m_s: must be a finite number, got '0.1'"),
    (0.1, True, "UnicycleBody.set_velocity omega_rad_s: must be a finite number, got True"),
])
def test_the_unicycle_body_takes_finite_numbers_only(v, omega, message):
    body = UnicycleBody()
    with pytest.raises(ValueError) as error:
        body.set_velocity(v, omega)
    assert str(error.value) == message
    body.set_velocity(np.float32(0.5), 0)
    body.advance(1.0)
    assert body.pose()[0] == pytest.approx(0.5)
