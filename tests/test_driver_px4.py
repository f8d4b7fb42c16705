"""drivers/px4.py: the MAVSDK offboard driver against the emulated PX4 vehicle.

Each test runs one :class:`sim.px4_endpoint.Px4Endpoint` with a point-mass body in a thread at
wall-clock pace, on a port of its own, and flies it through :class:`drivers.px4.Px4Driver`
exactly as a real vehicle would be flown (MAVSDK 4.x, udpin on loopback).
"""

from __future__ import annotations

import math
import random
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink
from scipy.spatial.transform import Rotation

from bus import schema
from drivers.base import (
    AerialSetpoint,
    DriverError,
    HoldSetpoint,
    aerial_command,
    hold_command,
)
from drivers.px4 import (
    Px4Driver,
    Px4DriverSettings,
    check_url,
    swap_attitude_frames,
    swap_vector_frames,
    swap_yaw_frames,
    world_angular_velocity,
)
from sim.px4_bodies import PointMassBody
from sim.px4_endpoint import EndpointThread, Px4Endpoint, Px4EndpointSettings, px4_custom_mode
from sim.px4_frames import ned_frd_rotation_from_enu_flu, swap_enu_ned

ROBOT = "uav1"


def free_port(taken: set[int]) -> int:
    """A free loopback UDP port that no earlier test of this session was given."""
    while True:
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
        probe.close()
        if port not in taken:
            taken.add(port)
            return port


@pytest.fixture(scope="session")
def taken_ports() -> set[int]:
    return set()


class Flight:
    """One emulated vehicle stepped in a thread, and the drivers flying it."""

    def __init__(self, port: int, endpoint_settings: Px4EndpointSettings,
                 driver_settings: Px4DriverSettings, arm_link=None) -> None:
        self.body = PointMassBody()
        self.endpoint = Px4Endpoint(ROBOT, port, self.body, endpoint_settings)
        self.loop = EndpointThread(self.endpoint, self.body.step).start()
        self.driver = Px4Driver(ROBOT, f"udpin://127.0.0.1:{port}", driver_settings, arm_link)
        self.port = port

    def position(self) -> np.ndarray:
        return self.loop.call(lambda _e: self.body.position_m.copy())

    def wait(self, condition, timeout_s: float, what: str) -> float:
        start = time.monotonic()
        while not condition():
            if time.monotonic() - start > timeout_s:
                raise AssertionError(f"not {what} within {timeout_s} s")
            time.sleep(0.02)
        return time.monotonic() - start

    def close(self) -> None:
        self.driver.close()
        self.loop.stop()


@pytest.fixture
def flight(taken_ports):
    flights = []

    def make(arm_link=None, driver=None, **endpoint_options) -> Flight:
        endpoint_options = {"takeoff_altitude_m": 1.0, "takeoff_speed_m_s": 2.0,
                            "land_speed_m_s": 1.5, **endpoint_options}
        driver_options = {"takeoff_altitude_m": 1.0, "connect_timeout_s": 5.0,
                          "telemetry_timeout_s": 0.5, "takeoff_timeout_s": 5.0,
                          "land_timeout_s": 5.0, "retry_pause_s": 0.05, **(driver or {})}
        flights.append(Flight(free_port(taken_ports), Px4EndpointSettings(**endpoint_options),
                              Px4DriverSettings(**driver_options), arm_link))
        return flights[-1]

    yield make
    for each in flights:
        each.close()


def go_to(position, yaw=0.0, stamp=0.0, arm=(0.1, -0.2)):
    return aerial_command(stamp, ROBOT, AerialSetpoint(np.array(position, float), yaw,
                                                       np.zeros(3), np.zeros(3), np.array(arm)))


# ---------------------------------------------------------------------------- frames
def test_enu_ned_round_trip_of_positions_velocities_yaws_and_attitudes():
    rng = np.random.default_rng(12)
    for _ in range(50):
        vector = rng.normal(size=3)
        np.testing.assert_allclose(swap_vector_frames(swap_vector_frames(vector)), vector)
        np.testing.assert_allclose(swap_vector_frames(vector), swap_enu_ned(vector))  # emulator
        yaw = rng.uniform(-math.pi, math.pi)
        assert math.remainder(swap_yaw_frames(swap_yaw_frames(yaw)) - yaw, math.tau) == (
            pytest.approx(0.0, abs=1e-12))
        quaternion = Rotation.random(random_state=rng).as_quat()
        back = swap_attitude_frames(swap_attitude_frames(quaternion))
        assert abs(float(back @ quaternion)) == pytest.approx(1.0)  # same rotation (q ~ -q)
        # The driver's quaternion route agrees with the emulator's matrix route.
        np.testing.assert_allclose(Rotation.from_quat(swap_attitude_frames(quaternion))
                                   .as_matrix(), ned_frd_rotation_from_enu_flu(quaternion),
                                   atol=1e-12)
        # Body rates: the emulator reports FRD rates of a world ENU angular velocity.
        omega = rng.normal(size=3)
        rates_frd = ned_frd_rotation_from_enu_flu(quaternion).T @ swap_enu_ned(omega)
        np.testing.assert_allclose(world_angular_velocity(quaternion, rates_frd), omega,
                                   atol=1e-12)
    # Fixed points: north is ENU y, "up" is NED -z, heading east is ENU yaw 0 = NED yaw pi/2.
    np.testing.assert_allclose(swap_vector_frames([1.0, 2.0, -3.0]), [2.0, 1.0, 3.0])
    assert swap_yaw_frames(0.0) == pytest.approx(math.pi / 2)
    level_north = swap_attitude_frames([0.0, 0.0, 0.0, 1.0])  # FRD aligned with NED
    np.testing.assert_allclose(Rotation.from_quat(level_north).apply([1.0, 0.0, 0.0]),
                               [0.0, 1.0, 0.0], atol=1e-12)  # FLU x points north (ENU y)


@pytest.mark.parametrize("url", ["udpin://127.0.0.1:14540", "udpin://:14540",
                                 "udpout://10.0.0.2:14580", "tcp://127.0.0.1:5760",
                                 "tcpout://127.0.0.1:5760", "serial:///dev/ttyUSB0:921600"])
def test_accepted_urls(url):
    assert check_url(url) == url


@pytest.mark.parametrize(("url", "message"), [
    ("udp://127.0.0.1:14540", "deprecated"), ("http://127.0.0.1:80", "scheme: must be one of"),
    ("127.0.0.1:14540", "look like"), ("udpin://127.0.0.1:0", "port"),
    ("udpin://127.0.0.1", "HOST:PORT"), ("udpout://:14540", "host"),
    ("serial:///dev/ttyUSB0", "DEVICE:BAUD"), (14540, "must be a str"),
])
def test_rejected_urls_name_the_problem(url, message):
    with pytest.raises(ValueError, match=message):
        check_url(url)
    with pytest.raises(ValueError, match=message):
        Px4Driver(ROBOT, url)


def test_no_vehicle_is_a_connect_timeout(taken_ports):
    driver = Px4Driver(ROBOT, f"udpin://127.0.0.1:{free_port(taken_ports)}",
                       Px4DriverSettings(connect_timeout_s=0.3))
    with pytest.raises(DriverError, match="connect failed: TIMEOUT: no autopilot heard"):
        driver.start()
    assert [e["kind"] for e in driver.pop_events()] == ["refused"]
    driver.close()


def test_settings_and_unstarted_driver():
    with pytest.raises(ValueError, match="Px4DriverSettings.telemetry_timeout_s"):
        Px4DriverSettings(telemetry_timeout_s=0.0)
    with pytest.raises(ValueError, match="Px4DriverSettings.retries"):
        Px4DriverSettings(retries=0)
    driver = Px4Driver(ROBOT, "udpin://127.0.0.1:14999")
    assert driver.name == "px4" and driver.command_kinds == ("position", "hold")
    with pytest.raises(DriverError, match="not started"):
        driver.send(go_to([0.0, 0.0, 1.0]))
    with pytest.raises(DriverError, match="does not accept 'velocity'"):
        driver.send(schema.Command(0.0, ROBOT, "velocity", np.zeros(2)))
    assert driver.latest_state(0.0) is None and not driver.link_ok
    driver.close()
    driver.close()
    driver.finish()  # closed: nothing to do
    assert driver.closed


# ---------------------------------------------------------------------------- flights
def test_start_flies_setpoints_reports_enu_telemetry_and_finish_lands(flight):
    arm_calls = []
    f = flight(arm_link=lambda stamp, joints: arm_calls.append((stamp, joints.copy())))
    started = time.monotonic()
    f.driver.start()
    start_s = time.monotonic() - started
    assert f.driver.armed and f.driver.flight_mode == "offboard"
    assert f.position()[2] == pytest.approx(1.0, abs=0.15)  # took off from the ground

    target, yaw = np.array([1.0, -0.5, 1.6]), 0.7
    for k in range(200):  # 2 s of 100 Hz set-points
        f.driver.send(go_to(target, yaw, stamp=0.01 * k))
        time.sleep(0.01)
    np.testing.assert_allclose(f.position(), target, atol=0.03)
    assert len(arm_calls) == 200 and arm_calls[-1][0] == pytest.approx(1.99)
    np.testing.assert_allclose(arm_calls[-1][1], [0.1, -0.2])

    state = f.driver.latest_state(5.0)
    assert state is not None and state.robot_id == ROBOT and state.stamp == 5.0
    body = f.loop.call(lambda _e: f.body.state())
    np.testing.assert_allclose(state.position_m, body.position_m, atol=0.03)
    np.testing.assert_allclose(state.velocity_m_s, body.velocity_m_s, atol=0.05)
    assert abs(float(state.quaternion_xyzw @ body.quaternion_xyzw)) == pytest.approx(1.0,
                                                                                     abs=1e-4)
    heading = Rotation.from_quat(state.quaternion_xyzw).as_euler("ZYX")[0]
    assert heading == pytest.approx(yaw, abs=0.01)

    # Set-point round trip: command a step, time until telemetry shows the body moving.
    moved = target + [0.3, 0.0, 0.0]
    sent = time.monotonic()
    f.driver.send(go_to(moved, yaw))
    f.wait(lambda: f.driver.latest_state(0.0).velocity_m_s[0] > 0.05, 2.0, "moving")
    print(f"start {start_s:.2f} s; set-point to visible motion {time.monotonic() - sent:.3f} s")

    hold = HoldSetpoint(moved, yaw)
    for _ in range(100):
        f.driver.send(hold_command(0.0, ROBOT, hold))
        time.sleep(0.01)
    np.testing.assert_allclose(f.position(), moved, atol=0.05)
    assert f.driver.pop_events() == [] and f.driver.link_ok

    f.driver.finish()
    assert f.driver.closed and not f.endpoint.armed and f.endpoint.landed
    assert f.position()[2] == pytest.approx(0.0, abs=0.1)
    with pytest.raises(DriverError, match="closed"):
        f.driver.send(go_to(moved))


def test_link_loss_is_detected_within_the_timeout_and_recovers(flight):
    f = flight()
    f.driver.start()
    assert f.driver.link_ok
    f.loop.pause()  # the vehicle goes silent
    took = f.wait(lambda: not f.driver.link_ok, 2.0, "link lost")
    assert took <= 0.5 + 0.5  # timeout plus polling and scheduling slack
    events = f.driver.pop_events()
    assert [e["kind"] for e in events] == ["link_lost"]
    assert "no telemetry" in events[0]["reason"] and events[0]["robot_id"] == ROBOT
    assert f.driver.latest_state(0.0) is None
    f.loop.resume()
    f.wait(lambda: f.driver.link_ok, 2.0, "link back")
    assert [e["kind"] for e in f.driver.pop_events()] == ["link_restored"]
    assert f.driver.latest_state(0.0) is not None


def test_refused_offboard_is_a_driver_error_with_the_reason(flight):
    f = flight(deny=frozenset({"offboard"}), driver={"retries": 3})
    with pytest.raises(DriverError, match=r"offboard start failed: COMMAND_DENIED after 3 "
                                          r"attempts"):
        f.driver.start()
    assert not f.driver.started
    refused = [e for e in f.driver.pop_events() if e["kind"] == "refused"]
    assert refused and "COMMAND_DENIED" in refused[-1]["reason"]
    assert f.endpoint.stats["denied"] == 3
    assert f.endpoint.flight_mode == "hold"  # it took off, and hovers where it is


def test_refused_arm_is_a_driver_error(flight):
    f = flight(deny=frozenset({"arm"}))
    with pytest.raises(DriverError, match="arm failed: COMMAND_DENIED"):
        f.driver.start()
    assert f.endpoint.stats["denied"] == 1  # DENIED is not retried


def test_driver_gone_the_vehicle_holds_then_lands(flight):
    f = flight(land_after_s=1.0)
    f.driver.start()
    f.driver.send(go_to([0.5, 0.5, 1.2]))
    time.sleep(0.5)
    f.driver.close()  # MAVSDK stops streaming set-points, as if the companion computer died
    lost = f.wait(lambda: f.endpoint.flight_mode == "hold", 3.0, "holding")
    assert 0.8 <= lost <= 2.5  # COM_OF_LOSS_T = 1 s after the last streamed set-point
    f.wait(lambda: f.endpoint.flight_mode == "land", 2.0, "landing")
    f.wait(lambda: not f.endpoint.armed, 3.0, "disarmed")
    assert f.endpoint.landed and f.position()[2] == pytest.approx(0.0, abs=0.1)


def test_stale_trajectory_holds_then_lands(flight):
    f = flight()
    f.driver.start()
    f.driver.send(go_to([0.0, 0.3, 1.2]))
    time.sleep(0.8)
    held = f.driver.latest_state(0.0).position_m
    now = 10.0
    assert f.driver.hold_then_land(now) == "holding"
    for _ in range(20):
        now += 0.05
        assert f.driver.hold_then_land(now) == "holding"
        time.sleep(0.01)
    np.testing.assert_allclose(f.position(), held, atol=0.05)
    now = 10.0 + f.driver.settings.hold_then_land_s
    assert f.driver.hold_then_land(now) == "landing"
    assert f.driver.hold_then_land(now + 0.1) == "landing"  # the land command goes once
    f.wait(lambda: not f.endpoint.armed, 4.0, "landed")
    kinds = [e["kind"] for e in f.driver.pop_events()]
    assert kinds[:2] == ["hold", "land"] and "refused" not in kinds


def test_vehicle_restart_is_reported_and_start_recovers(flight):
    f = flight()
    f.driver.start()
    f.loop.call(lambda endpoint: endpoint.restart())
    f.wait(lambda: not f.driver.armed, 2.0, "disarm seen")
    f.wait(lambda: f.driver.flight_mode == "hold", 2.0, "hold seen")
    kinds = {e["kind"] for e in f.driver.pop_events()}
    assert {"disarmed", "offboard_lost"} <= kinds
    f.driver.start()  # same MAVSDK connection: re-arm and offboard, no take-off (in the air)
    assert f.driver.armed and f.driver.flight_mode == "offboard"
    assert f.endpoint.stats["commands"][22] == 1
    f.driver.send(go_to([0.2, 0.2, 1.3]))
    time.sleep(1.0)
    np.testing.assert_allclose(f.position(), [0.2, 0.2, 1.3], atol=0.05)
    f.driver.finish()
    assert not f.endpoint.armed


# ---------------------------------------------------------------------------- hostile input
FUZZ_SYSTEM = 99  # a ground station that is neither the vehicle (1) nor MAVSDK (245)


def vehicle_lies() -> list[bytes]:
    """Well-formed frames from the vehicle's own ids (1, 1) that would, if MAVSDK took them,
    put the vehicle 100 m away, upside down, disarmed in MANUAL, and landed."""
    mav = mavlink.MAVLink(None, 1, 1)
    return [message.pack(mav) for message in (
        mavlink.MAVLink_local_position_ned_message(0, 100.0, 100.0, -50.0, 9.0, 9.0, 9.0),
        mavlink.MAVLink_attitude_quaternion_message(0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                          mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                          px4_custom_mode(1), mavlink.MAV_STATE_STANDBY, 3),
        mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_ON_GROUND),
    )]


MAVLINK_FUZZ_KINDS = ("random", "magic_noise", "bad_crc", "truncated", "wrong_length",
                      "unknown_flags", "jumbo")


def malformed_mavlink(rng: random.Random, lies: list[bytes]) -> tuple[str, bytes]:
    """One hostile datagram: random bytes (now and then 2-60 kB of them), bytes after a
    MAVLink 1 or 2 start byte, or one of ``lies`` with a bit flipped after the start byte (its
    CRC fails), cut short, with a wrong length byte, or with an incompatibility flag no
    MAVLink version defines (CRC recomputed: it must be dropped all the same)."""
    kind = rng.choice(MAVLINK_FUZZ_KINDS[:-1]) if rng.random() > 0.02 else "jumbo"
    lie = bytearray(rng.choice(lies))
    if kind == "random":
        return kind, rng.randbytes(rng.randint(1, 300))
    if kind == "jumbo":
        return kind, rng.randbytes(rng.randint(2000, 60000))
    if kind == "magic_noise":
        return kind, bytes([rng.choice((0xFD, 0xFE))]) + rng.randbytes(rng.randint(0, 280))
    if kind == "bad_crc":
        lie[rng.randrange(1, len(lie))] ^= 1 << rng.randrange(8)
    elif kind == "truncated":
        del lie[rng.randrange(1, len(lie)):]
    elif kind == "wrong_length":
        lie[1] = rng.choice([value for value in range(256) if value != lie[1]])
    else:
        lie[2] |= rng.choice((0x02, 0x40, 0x80, 0xFE))
        message_id = int.from_bytes(lie[7:10], "little")
        crc = mavlink.x25crc(bytes(lie[1:-2]))
        crc.accumulate(bytes([mavlink.mavlink_map[message_id].crc_extra]))
        lie[-2:] = crc.crc.to_bytes(2, "little")
    return kind, bytes(lie)


def test_malformed_mavlink_toward_the_driver_port_never_breaks_the_link(flight):
    """Hostile datagrams on the driver's ``udpin`` port, from a second socket, mid-flight.

    The driver never sees bytes: MAVSDK owns the socket, parses every datagram that arrives
    on it, whoever sent it, and hands the driver decoded telemetry. What is exercised is that
    stack, MAVSDK's parser and the driver's callbacks behind it: while the fuzz runs, the link
    must stay up, telemetry keep coming, the vehicle stay armed in offboard, set-points keep
    reaching the vehicle, and none of the lies inside the broken frames reach the driver's
    state or events. A valid HEARTBEAT of a ground station first makes MAVSDK take the fuzzing
    socket as a peer (from then on it sends its heartbeats and set-points there too): proof
    that the socket's datagrams reach MAVSDK's parser on this port. Run with the lies sent
    intact, the test fails (the state jumps 100 m or turns upside down; a disarm is reported).
    """
    f = flight()
    f.driver.start()
    fuzzer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fuzzer.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 17)
    fuzzer.bind(("127.0.0.1", 0))
    fuzzer.setblocking(False)
    driver_port = ("127.0.0.1", f.port)
    try:
        ground_station = mavlink.MAVLink(None, FUZZ_SYSTEM, 190)
        fuzzer.sendto(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3).pack(ground_station),
            driver_port)
        rng, lies = random.Random(12), vehicle_lies()
        sent = dict.fromkeys(MAVLINK_FUZZ_KINDS, 0)
        answers, ages, sends = [], [], 0
        setpoints_before = f.endpoint.stats["setpoints"]
        target = np.array([0.5, -0.3, 1.4])
        started = time.monotonic()
        while time.monotonic() - started < 2.5:
            kind, datagram = malformed_mavlink(rng, lies)
            try:
                fuzzer.sendto(datagram, driver_port)
                sent[kind] += 1
            except BlockingIOError:
                pass
            f.driver.send(go_to(target))
            sends += 1
            state = f.driver.latest_state(0.0)
            assert state is not None, "telemetry lost while fuzzed"
            assert np.all(np.abs(state.position_m[:2]) < 1.0) and 0.7 < state.position_m[2] < 1.7
            assert np.all(np.abs(state.quaternion_xyzw[:2]) < 0.1)  # level, not upside down
            ages.append(f.driver.telemetry_age_s)
            while True:
                try:
                    answers.append(fuzzer.recv(65535))
                except BlockingIOError:
                    break
            time.sleep(0.004)
    finally:
        fuzzer.close()
    assert all(sent.values()) and sum(sent.values()) > 200
    assert answers and all(answer[0] == 0xFD for answer in answers)  # MAVSDK heard us
    assert max(ages) < 0.3  # telemetry comes every 20 ms; 0.5 s of silence is a lost link
    assert f.driver.link_ok and f.driver.pop_events() == []
    assert f.driver.armed and f.driver.flight_mode == "offboard"
    assert f.endpoint.armed and f.endpoint.flight_mode == "offboard"
    assert f.endpoint.stats["setpoints"] - setpoints_before > 0.5 * sends
    np.testing.assert_allclose(f.position(), target, atol=0.05)


def test_mavsdk_s_log_callback_is_installed_once_per_process(monkeypatch):
    """MAVSDK has one log callback per process and frees the old one on a new subscribe while
    its threads may still call it: several drivers in one process, each installing it on start,
    crashed one start in ten. The first driver installs it; later ones leave it."""
    from drivers import px4

    installed = []
    monkeypatch.setattr(px4, "log_subscribe", installed.append)
    monkeypatch.setitem(px4._MAVSDK_LOG, "installed", False)
    for _ in range(3):
        px4._silence_mavsdk()
    assert installed == [px4._forward_mavsdk_log]
    assert installed[0](None, "a line", None, 0) is True  # MAVSDK's own printing suppressed
