"""The ARIA packet codec of ``bus.aria``: frames, checksum, SIPs, odometry wrap, the reader."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bus import aria

# Frames computed by hand from the protocol (sum of big-endian words, odd byte XORed in).
HAND_FRAMES = [
    (aria.PULSE, None, "FA FB 03 00 00 00"),
    (aria.OPEN, None, "FA FB 03 01 00 01"),
    (aria.ENABLE, 1, "FA FB 06 04 3B 01 00 05 3B"),
    (aria.VEL, 200, "FA FB 06 0B 3B C8 00 D3 3B"),
    (aria.RVEL, -10, "FA FB 06 15 1B 0A 00 1F 1B"),
]


@pytest.mark.parametrize(("command", "arg", "expected"), HAND_FRAMES)
def test_frames_match_the_hand_computed_bytes(command, arg, expected):
    frame = aria.encode_packet(command, arg)
    assert frame == bytes.fromhex(expected)
    packets = aria.PacketReader().feed(frame)
    assert packets == [aria.Packet(command, frame[4:-2])]
    assert packets[0].int_arg() == arg


def test_checksum_of_odd_and_even_lengths():
    assert aria.checksum(b"") == 0
    assert aria.checksum(b"\x01") == 0x0001  # odd: the byte is XORed into the low byte
    assert aria.checksum(b"\x04\x3b\x01\x00") == 0x053B
    # 0x0102 + 0x0304 = 0x0406, then the odd 0x05 XORed in: 0x0403
    assert aria.checksum(b"\x01\x02\x03\x04\x05") == 0x0406 ^ 0x05
    # words wrap modulo 0x10000
    assert aria.checksum(b"\xff\xff\x00\x02") == 0x0001


def test_integer_and_string_arguments():
    assert aria.encode_packet(aria.VEL, -32767)[4:7] == bytes([aria.ARG_NEG_INT, 0xFF, 0x7F])
    assert aria.Packet(aria.VEL, bytes([aria.ARG_NEG_INT, 0xFF, 0x7F])).int_arg() == -32767
    frame = aria.encode_packet(aria.SONAR, "hello")
    packet = aria.PacketReader().feed(frame)[0]
    assert packet.payload[:2] == bytes([aria.ARG_STR, 5]) and packet.str_arg() == "hello"
    assert packet.int_arg() is None
    with pytest.raises(aria.AriaError, match="arg of command 11"):
        aria.encode_packet(aria.VEL, 40000)
    with pytest.raises(aria.AriaError, match="int or a str"):
        aria.encode_packet(aria.VEL, 1.5)
    with pytest.raises(aria.AriaError, match="more than 195"):
        aria.encode_packet(aria.SONAR, "x" * 196)
    with pytest.raises(aria.AriaError, match="command_id"):
        aria.encode_packet(256)


def test_sync2_reply_carries_name_class_and_subclass():
    frame = aria.encode_sync2_reply("r1", "Pioneer", "p3dx")
    assert frame[3] == aria.SYNC2 and frame[4:-2] == b"r1\0Pioneer\0p3dx\0"
    packet = aria.PacketReader().feed(frame)[0]
    assert aria.decode_sync2_reply(packet) == ("r1", "Pioneer", "p3dx")
    assert aria.decode_sync2_reply(aria.Packet(aria.SYNC2)) == ("", "", "")
    with pytest.raises(aria.AriaError, match="name"):
        aria.encode_sync2_reply("bad\0name")


sips = st.builds(
    aria.Sip,
    moving=st.booleans(),
    x_raw=st.integers(0, 0x7FFF),
    y_raw=st.integers(0, 0x7FFF),
    theta_raw=st.integers(-0x8000, 0x7FFF),
    left_vel_raw=st.integers(-0x8000, 0x7FFF),
    right_vel_raw=st.integers(-0x8000, 0x7FFF),
    battery_dv=st.integers(0, 255),
    stall_bumpers=st.integers(0, 0xFFFF),
    control_raw=st.integers(-0x8000, 0x7FFF),
    flags=st.integers(0, 0xFFFF),
    compass_raw=st.integers(0, 255),
    sonars=st.lists(st.tuples(st.integers(0, 255), st.integers(0, 0xFFFF)), max_size=16)
    .map(tuple),
)


@given(sip=sips, tail=st.integers(0, 5))
def test_sip_round_trip(sip, tail):
    optional = [("analog_port", 3), ("analog", 7), ("digital_in", 1), ("digital_out", 2),
                ("battery_dv16", 131), ("charge_state", 1), ("rot_vel_raw", -123),
                ("fault_flags", 4)]
    # tail 0: none; 1: the group of four; then one more field each
    kept = dict(optional[:0 if tail == 0 else 3 + tail])
    sip = aria.Sip(**{**sip.__dict__, **kept})
    packets = aria.PacketReader().feed(aria.encode_sip(sip))
    assert len(packets) == 1
    assert aria.decode_sip(packets[0]) == sip


def test_sip_flags_and_errors():
    sip = aria.Sip(stall_bumpers=0x0100 | 0x0001 | 0x0006 | 0x0A00, flags=0x0021)
    assert sip.left_stall and sip.right_stall and sip.motors_enabled and sip.estop
    assert sip.rear_bumpers == 0x03 and sip.front_bumpers == 0x05
    assert not aria.Sip().left_stall and not aria.Sip().motors_enabled
    with pytest.raises(aria.AriaError, match="left_vel_raw"):
        aria.encode_sip(aria.Sip(left_vel_raw=40000))
    with pytest.raises(aria.AriaError, match="15-bit"):
        aria.encode_sip(aria.Sip(x_raw=0x8000))
    with pytest.raises(aria.AriaError, match="all be given"):
        aria.encode_sip(aria.Sip(analog_port=1))
    with pytest.raises(aria.AriaError, match="truncated at theta_raw"):
        aria.decode_sip(aria.Packet(aria.SIP_STOPPED, b"\0\0\0\0\0"))
    with pytest.raises(aria.AriaError, match="0x30..0x34"):
        aria.decode_sip(aria.Packet(0x20, b""))
    # a partial tail field is not an error: the tail is optional
    full = aria.encode_sip(aria.Sip())[4:-2]
    assert aria.decode_sip(aria.Packet(aria.SIP_STOPPED, full + b"\1\2")).analog_port is None


def test_robot_params_conversions():
    params = aria.P3DX
    assert params.angle_conv_rad == pytest.approx(0.00153, abs=5e-6)
    assert params.position_raw(0.485) == 1000
    assert params.position_raw(-0.000485) == 0x7FFF  # wraps
    for yaw in (0.0, 1.0, -2.5, math.pi - 1e-4, 3 * math.pi):
        decoded = params.heading_rad(params.heading_raw(yaw))
        assert -math.pi < decoded <= math.pi
        assert abs(math.remainder(decoded - yaw, math.tau)) <= params.angle_conv_rad
    assert -2048 <= params.heading_raw(math.pi) < 2048
    left, right = params.wheel_speeds_raw(0.3, 0.5)
    v, omega = params.twist(left, right)
    assert v == pytest.approx(0.3, abs=1e-3) and omega == pytest.approx(0.5, abs=0.003)
    assert params.twist(0, 0, rot_vel_raw=-123) == (0.0, pytest.approx(math.radians(-12.3)))
    with pytest.raises(ValueError, match="dist_conv_mm"):
        aria.RobotParams(dist_conv_mm=0.0)


@pytest.mark.parametrize("direction", [1, -1])
def test_odometry_unwraps_the_15_bit_counters_in_both_directions(direction):
    params = aria.P3DX
    unwrapper = aria.OdometryUnwrapper(params)
    step_units = 700  # 0.34 m a sample: a fast robot, still under the 0x1000 threshold
    units = 0x7FFF - 3 * step_units if direction > 0 else 3 * step_units
    start = units - 0x8000 if units >= 0x4000 else units  # the first sample reads signed
    positions = []
    for _ in range(12):  # crosses 0x7FFF <-> 0 once
        raw = units & 0x7FFF
        positions.append(unwrapper.update(raw, (-units) & 0x7FFF))
        units += direction * step_units
    scale = params.dist_conv_mm / 1000.0
    for k, (x, y) in enumerate(positions):
        expected_units = start + direction * step_units * k
        assert x == pytest.approx(expected_units * scale)
        assert y == pytest.approx(-expected_units * scale)
    unwrapper.reset()
    assert unwrapper.update(0x7FFF, 5) == pytest.approx((-scale, 5 * scale))


# ------------------------------------------------------------------------ reader fuzzing
NO_SYNC = st.integers(0, 255).filter(lambda b: b != 0xFA)
"""Bytes that cannot start a header: garbage built of them can never look like a frame."""


ANY_BYTE = st.integers(0, 255)


def valid_frames(byte=ANY_BYTE):
    """Frames whose ID and argument bytes are drawn from ``byte``."""
    return st.builds(lambda command, payload: aria.encode_frame(command, bytes(payload)),
                     byte, st.lists(byte, max_size=aria.MAX_PAYLOAD))


def _bad_checksum(frame: bytes, high: int, low: int) -> bytes:
    """``frame`` with its checksum replaced by ``high, low`` (changed if that is correct)."""
    if (high << 8) | low == (frame[-2] << 8) | frame[-1]:
        low = 0xFB if low == 0xF9 else (low + 1) % 256
    return frame[:-2] + bytes([high, low])


def _completed_bad(prefix: bytes, filler: list[int]) -> bytes:
    """A truncated frame followed by enough filler to complete it, with its checksum wrong:
    the reader must wait for it, reject it, then resync."""
    count = prefix[2]
    needed = 3 + count - len(prefix)
    tail = bytearray(filler[:needed]) + bytearray(max(0, needed - len(filler)))
    frame = bytearray(prefix) + tail
    if aria.checksum(bytes(frame[3:-2])) == (frame[-2] << 8) | frame[-1]:
        frame[-1] = (frame[-1] + 1) % 256
        if frame[-1] == 0xFA:
            frame[-1] = 0xFB
    return bytes(frame)


@st.composite
def garbage(draw):
    """One chunk that holds no valid frame and no header past its first byte."""
    kind = draw(st.sampled_from(["random", "bad_checksum", "truncated", "oversized",
                                 "undersized"]))
    if kind == "random":
        return bytes(draw(st.lists(NO_SYNC, min_size=1, max_size=40)))
    if kind == "oversized":
        count = draw(st.integers(aria.MAX_COUNT + 1, 255).filter(lambda b: b != 0xFA))
        return aria.SYNC_BYTES + bytes([count])
    if kind == "undersized":
        return aria.SYNC_BYTES + bytes([draw(st.integers(0, 2))])
    frame = draw(valid_frames(NO_SYNC))
    if kind == "bad_checksum":
        return _bad_checksum(frame, draw(NO_SYNC), draw(NO_SYNC))
    cut = draw(st.integers(3, len(frame) - 1))
    filler = draw(st.lists(NO_SYNC, max_size=220))
    return _completed_bad(frame[:cut], filler)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(chunks=st.lists(st.one_of(valid_frames().map(lambda f: ("valid", f)),
                                 garbage().map(lambda g: ("garbage", g))), max_size=12),
       truncated_end=st.booleans(),
       cuts=st.lists(st.integers(0, 4000), max_size=12))
def test_reader_yields_exactly_the_valid_frames(chunks, truncated_end, cuts):
    stream = b"".join(data for _, data in chunks)
    if truncated_end and chunks:
        stream += aria.encode_frame(7, b"abc")[:5]  # the link died mid-frame
    expected = [aria.Packet(frame[3], frame[4:-2]) for kind, frame in chunks if kind == "valid"]
    reader = aria.PacketReader()
    got = []
    bounds = sorted({0, len(stream), *(c for c in cuts if c < len(stream))})
    for start, end in zip(bounds, bounds[1:], strict=False):
        got += reader.feed(stream[start:end])
    assert got == expected
    assert reader.stats["packets"] == len(expected)
    bad = sum(kind == "garbage" and data[:2] == aria.SYNC_BYTES for kind, data in chunks)
    assert reader.rejects >= bad
    assert reader.pending <= 3 + aria.MAX_COUNT


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=300), max_size=10))
def test_reader_never_raises_on_random_bytes(pieces):
    reader = aria.PacketReader()
    for piece in pieces:
        for packet in reader.feed(piece):
            assert isinstance(packet, aria.Packet)
    assert reader.pending <= 3 + aria.MAX_COUNT


def test_reader_counts_rejects_and_ignores_non_bytes():
    reader = aria.PacketReader()
    good = aria.encode_packet(aria.VEL, 100)
    stream = (b"junk" + _bad_checksum(good, good[-2], good[-1]) + aria.SYNC_BYTES + b"\xff"
              + aria.SYNC_BYTES + b"\x01" + good)
    assert reader.feed(stream) == [aria.Packet(aria.VEL, good[4:-2])]
    assert reader.stats["bad_checksum"] == 1 and reader.stats["bad_count"] == 2
    assert reader.stats["garbage_bytes"] >= 4
    assert reader.feed("not bytes") == [] and reader.stats["bad_input"] == 1  # type: ignore
    # a header split across feeds, right after the FA
    assert reader.feed(good[:1]) == [] and reader.feed(good[1:]) == [aria.Packet(
        aria.VEL, good[4:-2])]
