"""The PX4-like MAVLink vehicle of sim/px4_endpoint.py, driven by pymavlink alone.

The endpoint is stepped by hand on a made-up simulation clock (no threads), so every timing
below is exact sim time; loopback UDP delivers a datagram before ``sendto`` returns.
"""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from bus.frames import quaternion_xyzw_from_yaw
from sim.px4_bodies import HexacopterBody, PointMassBody
from sim.px4_endpoint import (
    PX4_AUTO_LAND,
    PX4_AUTO_LOITER,
    PX4_AUTO_TAKEOFF,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    Px4Endpoint,
    Px4EndpointSettings,
    px4_custom_mode,
)
from sim.px4_frames import ned_frd_rotation_from_enu_flu, swap_enu_ned

GCS_SYSTEM, GCS_COMPONENT = 245, 190
DT = 0.01


class Client:
    """A pymavlink ground station on its own loopback port, stepping the endpoint by hand."""

    def __init__(self, settings: Px4EndpointSettings | None = None, body=None,
                 advance=None) -> None:
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1", 0))  # a fresh port per client: never shared
        self.socket.setblocking(False)
        self.body = body if body is not None else PointMassBody()
        self.advance = advance if advance is not None else self.body.step
        self.endpoint = Px4Endpoint("uav1", self.socket.getsockname()[1], self.body, settings)
        self.vehicle_address = self.endpoint._socket.getsockname()
        self.mav = mavlink.MAVLink(None, GCS_SYSTEM, GCS_COMPONENT)
        self.now = 0.0
        self.inbox: list = []

    def close(self) -> None:
        self.endpoint.close()
        self.socket.close()

    def send(self, message) -> None:
        self.send_bytes(message.pack(self.mav))

    def send_bytes(self, data: bytes) -> None:
        self.socket.sendto(data, self.vehicle_address)

    def run(self, seconds: float, setpoint=None, setpoint_hz: float = 20.0) -> None:
        """Step body and endpoint for ``seconds`` of sim time, optionally streaming a set-point."""
        steps = round(seconds / DT)
        every = max(1, round(1.0 / (setpoint_hz * DT)))
        for step in range(steps):
            if setpoint is not None and step % every == 0:
                self.send(setpoint)
            self.advance(DT)
            self.now += DT
            self.endpoint.step(self.now)
            self._drain()

    def _drain(self) -> None:
        while True:
            try:
                data = self.socket.recv(65535)
            except BlockingIOError:
                return
            parser = mavlink.MAVLink(None)
            self.inbox.extend(parser.parse_buffer(data) or [])

    def take(self, kind: str) -> list:
        """Received messages of a type since the last take (of any type)."""
        found = [m for m in self.inbox if m.get_type() == kind]
        self.inbox = [m for m in self.inbox if m.get_type() != kind]
        return found

    def command(self, command: int, *params: float, use_int: bool = False,
                target_system: int = 1):
        """Send a command, step once, and return its COMMAND_ACKs."""
        values = [*params, *[0.0] * (7 - len(params))]
        if use_int:
            message = mavlink.MAVLink_command_int_message(
                target_system, 1, mavlink.MAV_FRAME_GLOBAL, command, 0, 0, *values[:4],
                int(values[4]), int(values[5]), values[6])
        else:
            message = mavlink.MAVLink_command_long_message(target_system, 1, command, 0,
                                                           *values)
        self.take("COMMAND_ACK")
        self.send(message)
        self.run(DT)
        return [ack for ack in self.take("COMMAND_ACK") if ack.command == command]

    def result(self, command: int, *params: float, **options) -> int:
        acks = self.command(command, *params, **options)
        assert len(acks) == 1, f"expected one ACK of {command}, got {len(acks)}"
        ack = acks[0]
        assert (ack.target_system, ack.target_component) == (GCS_SYSTEM, GCS_COMPONENT)
        return ack.result

    def heartbeat(self):
        self.take("HEARTBEAT")
        self.run(0.6)
        beats = self.take("HEARTBEAT")
        assert beats, "no heartbeat in 0.6 s"
        return beats[-1]


@pytest.fixture
def client():
    made = []

    def make(**options) -> Client:
        body, advance = options.pop("body", None), options.pop("advance", None)
        options.setdefault("takeoff_altitude_m", 1.0)
        made.append(Client(Px4EndpointSettings(**options), body, advance))
        return made[-1]

    yield make
    for each in made:
        each.close()


def position_setpoint(north: float, east: float, down: float, yaw: float = 0.0):
    mask = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, north, east, down, 0, 0, 0, 0, 0, 0, yaw, 0)


OFFBOARD = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_OFFBOARD, 0)
TAKEOFF = (mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, math.nan)  # NaN: "default"


def take_off(c: Client, altitude_m: float = 1.0) -> None:
    assert c.result(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert c.result(*TAKEOFF) == mavlink.MAV_RESULT_ACCEPTED
    c.run(altitude_m / c.endpoint.params["MPC_TKO_SPEED"] + 1.5)
    assert c.endpoint.flight_mode == "hold"
    assert c.body.position_m[2] == pytest.approx(altitude_m, abs=0.1)


# ---------------------------------------------------------------------------- heartbeat
def test_custom_mode_encoding():
    assert px4_custom_mode(PX4_MAIN_OFFBOARD) == 6 << 16
    assert px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND) == (4 << 16) | (6 << 24)
    assert px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF) == 0x02040000


def test_heartbeat_fields_rates_and_armed_mode(client):
    c = client(vehicle_type="hexarotor")
    c.run(2.0)
    beats = c.take("HEARTBEAT")
    assert len(beats) in (4, 5)  # 2 Hz over 2 s of sim time
    beat = beats[-1]
    assert (beat.get_srcSystem(), beat.get_srcComponent()) == (1, 1)
    assert beat.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert beat.type == mavlink.MAV_TYPE_HEXAROTOR
    assert beat.base_mode == mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert beat.custom_mode == px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER)
    positions = c.take("LOCAL_POSITION_NED")
    assert 95 <= len(positions) <= 101  # 50 Hz
    assert positions[-1].time_boot_ms == pytest.approx(2000, abs=20)
    assert 1 <= len(c.take("SYS_STATUS")) <= 3
    states = c.take("EXTENDED_SYS_STATE")
    assert states and states[-1].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND

    assert c.result(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    beat = c.heartbeat()
    assert beat.base_mode == (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                              | mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    assert beat.system_status == mavlink.MAV_STATE_ACTIVE

    quad = client(vehicle_type="quadrotor", system_id=7)
    beat = quad.heartbeat()
    assert beat.type == mavlink.MAV_TYPE_QUADROTOR and beat.get_srcSystem() == 7


def test_message_interval_changes_a_stream(client):
    c = client()
    interval_us = 1e6 / 5.0
    assert c.result(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                    interval_us) == mavlink.MAV_RESULT_ACCEPTED
    c.take("LOCAL_POSITION_NED")
    c.run(2.0)
    assert 9 <= len(c.take("LOCAL_POSITION_NED")) <= 11
    assert c.result(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1e5) == (
        mavlink.MAV_RESULT_UNSUPPORTED)


# ---------------------------------------------------------------------------- commands
@pytest.mark.parametrize("use_int", [False, True], ids=["command_long", "command_int"])
def test_every_command_is_acknowledged_to_its_sender(client, use_int):
    c = client()
    expected = [
        ((mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
         mavlink.MAV_RESULT_ACCEPTED),
        ((mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION),
         mavlink.MAV_RESULT_ACCEPTED),
        ((mavlink.MAV_CMD_REQUEST_MESSAGE, 12345), mavlink.MAV_RESULT_UNSUPPORTED),
        ((mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1), mavlink.MAV_RESULT_ACCEPTED),
        ((mavlink.MAV_CMD_GET_HOME_POSITION,), mavlink.MAV_RESULT_ACCEPTED),
        (TAKEOFF, mavlink.MAV_RESULT_DENIED),  # not armed
        ((mavlink.MAV_CMD_DO_SET_MODE, *OFFBOARD), mavlink.MAV_RESULT_DENIED),  # no set-point
        ((mavlink.MAV_CMD_DO_SET_MODE, 0, PX4_MAIN_AUTO, PX4_AUTO_LOITER),
         mavlink.MAV_RESULT_DENIED),  # custom mode flag missing
        ((mavlink.MAV_CMD_DO_SET_MODE, 1, 9, 0), mavlink.MAV_RESULT_UNSUPPORTED),
        ((mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), mavlink.MAV_RESULT_ACCEPTED),
        (TAKEOFF, mavlink.MAV_RESULT_ACCEPTED),
        ((mavlink.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_AUTO, PX4_AUTO_LOITER),
         mavlink.MAV_RESULT_ACCEPTED),
        ((mavlink.MAV_CMD_NAV_LAND,), mavlink.MAV_RESULT_ACCEPTED),
        ((mavlink.MAV_CMD_DO_REPOSITION,), mavlink.MAV_RESULT_UNSUPPORTED),
    ]
    for (command, *params), result in expected:
        assert c.result(command, *params, use_int=use_int) == result, (command, params)
    assert c.take("AUTOPILOT_VERSION")[0].capabilities & (
        mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
    homes = c.take("HOME_POSITION")
    assert len(homes) == 2 and homes[0].z == pytest.approx(0.0)
    stats = c.endpoint.stats
    assert stats["acks"] == len(expected)
    assert stats["denied"] == 3 and stats["unsupported"] == 3
    assert stats["commands"][mavlink.MAV_CMD_DO_SET_MODE] == 4

    # Addressed to another vehicle: not ours to answer.
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, target_system=9) == []
    assert c.endpoint.stats["ignored"] == 1


def test_disarm_in_the_air_needs_force(client):
    c = client()
    take_off(c)
    assert c.result(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_DENIED
    assert c.endpoint.armed
    assert c.result(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == (
        mavlink.MAV_RESULT_ACCEPTED)
    assert not c.endpoint.armed


def test_offboard_needs_a_recent_setpoint_and_flies_it_in_enu(client):
    c = client()
    take_off(c)
    assert c.result(mavlink.MAV_CMD_DO_SET_MODE, *OFFBOARD) == mavlink.MAV_RESULT_DENIED
    # North 1, east 2, down -1.5, heading north-east (NED yaw pi/4 = ENU yaw pi/4 as well).
    target = position_setpoint(1.0, 2.0, -1.5, math.pi / 4)
    c.run(0.2, setpoint=target)
    c.run(0.6)  # older than setpoint_fresh_s (0.5 s) now
    assert c.result(mavlink.MAV_CMD_DO_SET_MODE, *OFFBOARD) == mavlink.MAV_RESULT_DENIED
    c.run(0.2, setpoint=target)
    assert c.result(mavlink.MAV_CMD_DO_SET_MODE, *OFFBOARD) == mavlink.MAV_RESULT_ACCEPTED
    assert c.heartbeat().custom_mode == px4_custom_mode(PX4_MAIN_OFFBOARD)
    c.run(2.5, setpoint=target)
    np.testing.assert_allclose(c.body.position_m, [2.0, 1.0, 1.5], atol=0.02)
    assert c.body.yaw_rad == pytest.approx(math.pi / 4, abs=0.01)
    reported = c.take("LOCAL_POSITION_NED")[-1]
    np.testing.assert_allclose([reported.x, reported.y, reported.z], [1.0, 2.0, -1.5],
                               atol=0.02)
    attitude = c.take("ATTITUDE")[-1]
    assert attitude.yaw == pytest.approx(math.pi / 4, abs=0.01)
    assert c.endpoint.stats["setpoints"] > 0 and c.endpoint.stats["setpoints_rejected"] == 0


def test_offboard_loss_holds_then_lands_and_disarms(client):
    c = client(land_after_s=1.0, land_speed_m_s=1.0)
    take_off(c)
    target = position_setpoint(0.5, 0.5, -1.0)
    c.run(0.5, setpoint=target)
    assert c.result(mavlink.MAV_CMD_DO_SET_MODE, *OFFBOARD) == mavlink.MAV_RESULT_ACCEPTED
    c.run(1.0, setpoint=target)
    last_setpoint = c.now - c.endpoint.setpoint_age_s
    while c.endpoint.flight_mode == "offboard":
        c.run(DT)
    # COM_OF_LOSS_T = 1.0 s after the last set-point, to within a step.
    assert c.now - last_setpoint == pytest.approx(1.0, abs=2 * DT)
    assert c.endpoint.custom_mode == px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER)
    assert c.endpoint.stats["offboard_losses"] == 1
    held = c.body.position_m.copy()
    c.run(0.9)
    assert c.endpoint.flight_mode == "hold"
    np.testing.assert_allclose(c.body.position_m, held, atol=0.05)
    c.run(0.2)
    assert c.endpoint.flight_mode == "land"
    assert c.heartbeat().custom_mode == px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND)
    c.run(2.0)
    assert not c.endpoint.armed and c.endpoint.landed
    assert c.body.position_m[2] == pytest.approx(0.0, abs=0.1)
    assert c.heartbeat().base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED == 0
    assert c.take("EXTENDED_SYS_STATE")[-1].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND


def test_parameters_read_and_set(client):
    c = client()
    c.send(mavlink.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 1.6,
                                             mavlink.MAV_PARAM_TYPE_REAL32))
    c.send(mavlink.MAVLink_param_request_read_message(1, 1, b"COM_OF_LOSS_T", -1))
    c.send(mavlink.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    c.run(DT)
    values = {m.param_id: m.param_value for m in c.take("PARAM_VALUE")}
    assert values == {"MIS_TAKEOFF_ALT": pytest.approx(1.6), "COM_OF_LOSS_T": 1.0}
    c.send(mavlink.MAVLink_param_request_list_message(1, 1))
    c.run(DT)
    assert len(c.take("PARAM_VALUE")) == len(c.endpoint.params)
    take_off(c, altitude_m=1.6)


def test_restart_reboots_the_vehicle(client):
    c = client()
    take_off(c)
    assert c.take("LOCAL_POSITION_NED")[-1].time_boot_ms > 1000
    c.endpoint.restart()
    c.run(0.1)
    assert not c.endpoint.armed and c.endpoint.flight_mode == "hold"
    assert c.take("LOCAL_POSITION_NED")[-1].time_boot_ms <= 100
    assert c.endpoint.stats["restarts"] == 1
    # Disarmed in the air, the simulated vehicle hovers where it was.
    assert c.body.position_m[2] == pytest.approx(1.0, abs=0.1)
    assert c.result(mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert c.endpoint.stats["restarts"] == 2


def test_listening_mode_answers_whoever_talks_to_it():
    body = PointMassBody()
    endpoint = Px4Endpoint("uav1", 0, body, Px4EndpointSettings(mode="udpin"))
    ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ground.bind(("127.0.0.1", 0))
    ground.settimeout(1.0)
    try:
        assert endpoint.port > 0
        endpoint.step(0.0)  # nobody to send to yet: nothing happens
        gcs = mavlink.MAVLink(None, GCS_SYSTEM, GCS_COMPONENT)
        beat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS,
                                                 mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        ground.sendto(beat.pack(gcs), ("127.0.0.1", endpoint.port))
        endpoint.step(0.05)
        kinds = {m.get_type() for m in mavlink.MAVLink(None).parse_buffer(ground.recv(4096))}
        assert kinds & {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE"}
    finally:
        endpoint.close()
        ground.close()


def test_settings_name_the_bad_field():
    with pytest.raises(ValueError, match="Px4EndpointSettings.mode"):
        Px4EndpointSettings(mode="udp")
    with pytest.raises(ValueError, match="offboard_loss_timeout_s: must be > 0"):
        Px4EndpointSettings(offboard_loss_timeout_s=0.0)
    with pytest.raises(ValueError, match="deny"):
        Px4EndpointSettings(deny=frozenset({"fly"}))
    with pytest.raises(ValueError, match="port"):
        Px4Endpoint("uav1", 0, PointMassBody())


def test_telemetry_attitude_is_frd_in_ned():
    yaw_enu = 0.3
    rotation = ned_frd_rotation_from_enu_flu(quaternion_xyzw_from_yaw(yaw_enu))
    assert math.atan2(rotation[1, 0], rotation[0, 0]) == pytest.approx(math.pi / 2 - yaw_enu)
    np.testing.assert_allclose(rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-12)  # body z down
    np.testing.assert_allclose(swap_enu_ned(swap_enu_ned([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])


def test_hexacopter_body_flies_the_pybullet_vehicle(client):
    from sim.world import World

    with World(physics_hz=400, control_hz=100) as world:
        hexacopter = world.spawn_hexacopter("uav1", np.array([0.0, 0.0, 2.0]))
        c = client(body=HexacopterBody(hexacopter), advance=lambda _dt: world.step_control(),
                   land_speed_m_s=1.0)
        assert not c.endpoint.landed  # spawned hovering in the air
        c.run(0.5)
        np.testing.assert_allclose(c.body.state().position_m, [0.0, 0.0, 2.0], atol=0.05)
        assert c.result(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        target = position_setpoint(0.0, 1.0, -2.5, 0.0)  # 1 m east, 2.5 m up, facing north
        c.run(0.2, setpoint=target)
        assert c.result(mavlink.MAV_CMD_DO_SET_MODE, *OFFBOARD) == mavlink.MAV_RESULT_ACCEPTED
        c.run(3.0, setpoint=target)
        state = c.body.state()
        np.testing.assert_allclose(state.position_m, [1.0, 0.0, 2.5], atol=0.1)
        reported = c.take("ATTITUDE")[-1]
        assert reported.yaw == pytest.approx(0.0, abs=0.05)
        assert c.result(mavlink.MAV_CMD_NAV_LAND) == mavlink.MAV_RESULT_ACCEPTED
        landing_started = c.now
        while c.endpoint.armed and c.now - landing_started < 5.0:
            c.run(0.1)
        assert not c.endpoint.armed and c.endpoint.landed
        # The arm hangs below the base: touchdown (no more descent) with the base ~0.5 m up.
        state = c.body.state()
        assert state.position_m[2] < 0.7 and abs(state.velocity_m_s[2]) < 0.1


# ---------------------------------------------------------------------------- hostile input
class Fuzzed:
    """One endpoint reused across hypothesis examples (a function-scoped fixture would not be)."""

    client: Client | None = None

    @classmethod
    def get(cls) -> Client:
        if cls.client is None:
            cls.client = Client()
        return cls.client


@pytest.fixture(scope="module", autouse=True)
def _close_fuzzed():
    yield
    if Fuzzed.client is not None:
        Fuzzed.client.close()
        Fuzzed.client = None


def _valid_frames() -> list[bytes]:
    mav = mavlink.MAVLink(None, GCS_SYSTEM, GCS_COMPONENT)
    return [m.pack(mav) for m in (
        mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
        position_setpoint(1.0, 2.0, -3.0),
        mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
    )]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(garbage=st.lists(st.binary(min_size=1, max_size=300).filter(
    lambda data: data[0] not in (0xFD, 0xFE)), min_size=1, max_size=4))
def test_garbage_datagrams_are_counted_and_dropped(garbage):
    c = Fuzzed.get()
    before = c.endpoint.stats["malformed"]
    for data in garbage:
        c.send_bytes(data)
    c.run(DT)
    assert c.endpoint.stats["malformed"] - before == len(garbage)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frame=st.sampled_from(_valid_frames()), position=st.integers(0, 60),
       value=st.integers(0, 255), cut=st.integers(0, 60))
def test_damaged_frames_never_crash(frame, position, value, cut):
    c = Fuzzed.get()
    damaged = bytearray(frame)
    damaged[position % len(damaged)] = value
    c.send_bytes(bytes(damaged))
    c.send_bytes(frame[: cut % len(frame)] or b"\x00")
    c.run(DT)
    assert c.endpoint.stats["handler_errors"] == 0


floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(command=st.sampled_from([400, 22, 21, 176, 511, 512, 520, 410, 246, 31000]),
       params=st.lists(floats, min_size=7, max_size=7),
       mask=st.integers(0, 0xFFFF), target=st.lists(floats, min_size=12, max_size=12),
       frame=st.sampled_from([mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED, 99]))
def test_wellformed_messages_with_any_values_are_answered(command, params, mask, target, frame):
    c = Fuzzed.get()
    acks_before = c.endpoint.stats["acks"]
    mav = c.mav
    if command == 246 and params[0] == 1:
        params[0] = 0.0  # a reboot is fine, but it would reset the fuzzed vehicle's state
    c.send_bytes(mavlink.MAVLink_command_long_message(1, 1, command, 0, *params).pack(mav))
    c.send_bytes(mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, *target[:9], target[9], target[10]).pack(mav))
    c.send_bytes(mavlink.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", params[0], 9).pack(mav))
    c.run(DT)
    assert c.endpoint.stats["handler_errors"] == 0
    assert c.endpoint.stats["acks"] == acks_before + 1
    assert np.all(np.isfinite(c.body.position_m))
