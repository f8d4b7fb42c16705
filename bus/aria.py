"""The ARIA/P2OS packet protocol of Pioneer robots (and of MobileSim): the wire contract.

This module is shared by the host side (:mod:`drivers.pioneer`) and the robot side
(:mod:`sim.pioneer_endpoint`), so that neither imports the other. Pure Python.

Frame
-----
::

    FA FB | count | ID | args ... | chk_hi chk_lo

``count`` = 1 (ID) + len(args) + 2 (checksum), at most :data:`MAX_COUNT` (200, the protocol's
limit). The checksum (:func:`checksum`) adds the bytes from ID to the end of the args as
big-endian 16-bit words (mod 0x10000), XORs an odd trailing byte into the low byte, and is sent
high byte first. Argument integers are little-endian. A command carries at most one argument:
an integer (type byte :data:`ARG_INT` 0x3B for >= 0, :data:`ARG_NEG_INT` 0x1B for < 0 followed
by the magnitude as uint16) or a string (:data:`ARG_STR` 0x2B, a length byte, the characters).

Robot to host
-------------
The handshake echoes SYNC0, SYNC1 and SYNC2 (IDs 0, 1, 2, which are also PULSE, OPEN and
CLOSE once the connection is open); the SYNC2 reply carries three NUL-terminated strings: the
robot's name, class (``"Pioneer"``) and subclass (``"p3dx"``). When open, the robot sends a
server information packet (SIP, :class:`Sip`) every 100 ms: ID 0x32 (stopped) or 0x33 (moving).

Units
-----
A SIP carries raw robot units; :class:`RobotParams` holds the conversion factors (P3-DX values
from ARIA's ``params/p3dx.p`` in :data:`P3DX`) and converts to SI units in the robot's odometry
frame O. The x and y counters are 15 bits wide and wrap; :class:`OdometryUnwrapper` turns them
into a continuous position the way ARIA's ``processMotorPacket`` does (deltas beyond
+-0x1000 units are wraps of 0x8000).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final

from bus.frames import wrap_angle

__all__ = [
    "SYNC_BYTES",
    "MAX_COUNT",
    "MAX_PAYLOAD",
    "ARG_INT",
    "ARG_NEG_INT",
    "ARG_STR",
    "PULSE",
    "OPEN",
    "CLOSE",
    "SYNC0",
    "SYNC1",
    "SYNC2",
    "ENABLE",
    "SETA",
    "SETV",
    "SETO",
    "MOVE",
    "SETRV",
    "VEL",
    "HEAD",
    "DHEAD",
    "RVEL",
    "SETRA",
    "SONAR",
    "STOP",
    "VEL2",
    "BUMPSTALL",
    "ESTOP",
    "SIM_SET_POSE",
    "SIM_RESET",
    "SIM_STAT",
    "SIM_EXIT",
    "SIP_STOPPED",
    "SIP_MOVING",
    "SIP_IDS",
    "FLAG_MOTORS_ON",
    "FLAG_ESTOP",
    "AriaError",
    "Packet",
    "checksum",
    "encode_frame",
    "encode_packet",
    "encode_sync2_reply",
    "decode_sync2_reply",
    "PacketReader",
    "Sip",
    "encode_sip",
    "decode_sip",
    "RobotParams",
    "P3DX",
    "OdometryUnwrapper",
]

SYNC_BYTES: Final = b"\xfa\xfb"
MAX_COUNT: Final = 200
"""Largest ``count`` byte of a frame (the protocol's packet size limit)."""
MIN_COUNT: Final = 3
"""Smallest ``count``: an ID and the two checksum bytes."""
MAX_PAYLOAD: Final = MAX_COUNT - MIN_COUNT
"""Largest number of argument bytes after the ID."""

ARG_INT: Final = 0x3B
ARG_NEG_INT: Final = 0x1B
ARG_STR: Final = 0x2B
_MAX_INT_MAGNITUDE: Final = 0x7FFF  # P2OS integers are 16-bit signed
_MAX_STRING: Final = MAX_PAYLOAD - 2  # type byte and length byte

# ----------------------------------------------------------------- command ids (ArCommands.h)
PULSE: Final = 0
OPEN: Final = 1
CLOSE: Final = 2
SYNC0: Final = 0
SYNC1: Final = 1
SYNC2: Final = 2
ENABLE: Final = 4
SETA: Final = 5
SETV: Final = 6
SETO: Final = 7
MOVE: Final = 8
SETRV: Final = 10
VEL: Final = 11
HEAD: Final = 12
DHEAD: Final = 13
RVEL: Final = 21
SETRA: Final = 23
SONAR: Final = 28
STOP: Final = 29
VEL2: Final = 32
BUMPSTALL: Final = 44
ESTOP: Final = 55
SIM_SET_POSE: Final = 224
SIM_RESET: Final = 225
SIM_STAT: Final = 237
SIM_EXIT: Final = 239

SIP_STOPPED: Final = 0x32
SIP_MOVING: Final = 0x33
SIP_IDS: Final = frozenset(range(0x30, 0x35))
"""IDs accepted as a standard SIP (p2os accepts 0x30-0x34; ARIA sends 0x32 and 0x33)."""

FLAG_MOTORS_ON: Final = 0x0001
FLAG_ESTOP: Final = 0x0020

_POSITION_MASK: Final = 0x7FFF
_POSITION_MODULUS: Final = 0x8000
_POSITION_WRAP_THRESHOLD: Final = 0x1000


class AriaError(ValueError):
    """A packet could not be encoded or decoded; the text names the field at fault."""


def checksum(payload: bytes) -> int:
    """The ARIA checksum of the bytes from ID to the end of the arguments.

    Parameters
    ----------
    payload : bytes
        ID byte followed by the argument bytes.

    Returns
    -------
    int
        16-bit checksum, sent high byte first.
    """
    total = 0
    even = len(payload) - len(payload) % 2
    for i in range(0, even, 2):
        total = (total + ((payload[i] << 8) | payload[i + 1])) & 0xFFFF
    if even != len(payload):
        total ^= payload[-1]
    return total


@dataclass(frozen=True)
class Packet:
    """One decoded frame.

    Attributes
    ----------
    command_id : int
        The ID byte (a command id host to robot, a packet type robot to host).
    payload : bytes
        The argument bytes after the ID (checksum removed).
    """

    command_id: int
    payload: bytes = b""

    def to_bytes(self) -> bytes:
        """The complete frame."""
        return encode_frame(self.command_id, self.payload)

    def int_arg(self) -> int | None:
        """The integer argument (sign from the type byte), or ``None`` if there is none."""
        if len(self.payload) < 3 or self.payload[0] not in (ARG_INT, ARG_NEG_INT):
            return None
        magnitude = self.payload[1] | (self.payload[2] << 8)
        return magnitude if self.payload[0] == ARG_INT else -magnitude

    def str_arg(self) -> str | None:
        """The string argument, or ``None`` if there is none (or it is truncated)."""
        if len(self.payload) < 2 or self.payload[0] != ARG_STR:
            return None
        length = self.payload[1]
        if len(self.payload) < 2 + length:
            return None
        return self.payload[2:2 + length].decode("latin-1")


def encode_frame(command_id: int, payload: bytes = b"") -> bytes:
    """Frame an ID and raw argument bytes (header, count, checksum).

    Raises
    ------
    AriaError
        If ``command_id`` is not a byte or ``payload`` is longer than :data:`MAX_PAYLOAD`.
    """
    if isinstance(command_id, bool) or not isinstance(command_id, int) \
            or not 0 <= command_id <= 0xFF:
        raise AriaError(f"command_id: must be an int in [0, 255], got {command_id!r}")
    payload = bytes(payload)
    if len(payload) > MAX_PAYLOAD:
        raise AriaError(
            f"payload of command {command_id} has {len(payload)} bytes, more than "
            f"{MAX_PAYLOAD} (count would exceed {MAX_COUNT})"
        )
    body = bytes([command_id]) + payload
    check = checksum(body)
    return SYNC_BYTES + bytes([len(body) + 2]) + body + bytes([check >> 8, check & 0xFF])


def encode_packet(command_id: int, arg: int | str | None = None) -> bytes:
    """A host command frame with an optional integer or string argument.

    Parameters
    ----------
    command_id : int
        Command id (e.g. :data:`VEL`).
    arg : int or str, optional
        Integer in [-32767, 32767] (0x3B positive, 0x1B negative magnitude, uint16
        little-endian), or a Latin-1 string of at most 195 characters (0x2B, length, chars).

    Returns
    -------
    bytes
        The complete frame.

    Raises
    ------
    AriaError
        If the argument is out of range or of another type.
    """
    if arg is None:
        return encode_frame(command_id)
    if isinstance(arg, bool) or not isinstance(arg, int | str):
        raise AriaError(f"arg of command {command_id}: must be an int or a str, got "
                        f"{type(arg).__name__}")
    if isinstance(arg, int):
        if abs(arg) > _MAX_INT_MAGNITUDE:
            raise AriaError(f"arg of command {command_id}: must be in "
                            f"[-{_MAX_INT_MAGNITUDE}, {_MAX_INT_MAGNITUDE}], got {arg}")
        magnitude = abs(arg)
        kind = ARG_INT if arg >= 0 else ARG_NEG_INT
        return encode_frame(command_id, bytes([kind, magnitude & 0xFF, magnitude >> 8]))
    try:
        text = arg.encode("latin-1")
    except UnicodeEncodeError:
        raise AriaError(f"string arg of command {command_id}: must be Latin-1") from None
    if len(text) > _MAX_STRING:
        raise AriaError(f"string arg of command {command_id} has {len(text)} characters, "
                        f"more than {_MAX_STRING}")
    return encode_frame(command_id, bytes([ARG_STR, len(text)]) + text)


def encode_sync2_reply(name: str, robot_class: str = "Pioneer", subclass: str = "p3dx") -> bytes:
    """The robot's SYNC2 echo: ID 2 and the NUL-terminated name, class and subclass."""
    parts = []
    for field_name, text in (("name", name), ("robot_class", robot_class),
                             ("subclass", subclass)):
        if not isinstance(text, str) or "\0" in text:
            raise AriaError(f"SYNC2 {field_name}: must be a str without NUL, got {text!r}")
        parts.append(text.encode("latin-1") + b"\0")
    return encode_frame(SYNC2, b"".join(parts))


def decode_sync2_reply(packet: Packet) -> tuple[str, str, str]:
    """``(name, class, subclass)`` of a SYNC2 echo; missing strings are empty.

    Raises
    ------
    AriaError
        If the packet is not a SYNC2 echo.
    """
    if packet.command_id != SYNC2:
        raise AriaError(f"SYNC2 reply ID: must be {SYNC2}, got {packet.command_id}")
    strings = [chunk.decode("latin-1") for chunk in packet.payload.split(b"\0")]
    strings += ["", "", ""]
    return strings[0], strings[1], strings[2]


class PacketReader:
    """Incremental frame parser: feed it bytes as they arrive, get back the valid frames.

    It never raises on bytes. After a bad frame (count below 3 or above :data:`MAX_COUNT`,
    wrong checksum) it searches for the next ``FA FB`` from the byte after the bad header, so
    a valid frame that a corrupted one swallowed is still found. Incomplete frames wait for
    more bytes; the buffer never holds more than one frame.

    Attributes
    ----------
    stats : dict of str to int
        ``packets`` (valid frames), ``bad_checksum``, ``bad_count`` (count out of range),
        ``garbage_bytes`` (bytes skipped while looking for a header), ``bad_input`` (feeds
        that were not bytes-like).
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.stats = {"packets": 0, "bad_checksum": 0, "bad_count": 0, "garbage_bytes": 0,
                      "bad_input": 0}

    @property
    def rejects(self) -> int:
        """Number of frames rejected (bad count or bad checksum)."""
        return self.stats["bad_checksum"] + self.stats["bad_count"]

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._buffer)

    def reset(self) -> None:
        """Drop any partial frame (e.g. after a reconnect)."""
        self._buffer.clear()

    def feed(self, data: bytes | bytearray | memoryview) -> list[Packet]:
        """Append ``data`` and return the frames it completed, in order."""
        if not isinstance(data, bytes | bytearray | memoryview):
            self.stats["bad_input"] += 1
            return []
        buffer = self._buffer
        buffer += data
        packets: list[Packet] = []
        start = 0
        while True:
            header = buffer.find(SYNC_BYTES, start)
            if header < 0:
                # Keep a trailing FA: it may be the first half of the next header.
                keep = 1 if buffer[-1:] == SYNC_BYTES[:1] else 0
                self.stats["garbage_bytes"] += max(0, len(buffer) - keep - start)
                start = max(start, len(buffer) - keep)
                break
            self.stats["garbage_bytes"] += header - start
            start = header
            if len(buffer) < header + 3:
                break
            count = buffer[header + 2]
            if not MIN_COUNT <= count <= MAX_COUNT:
                self.stats["bad_count"] += 1
                start = header + 1
                continue
            end = header + 3 + count
            if len(buffer) < end:
                break
            body = bytes(buffer[header + 3:end - 2])
            if checksum(body) != (buffer[end - 2] << 8) | buffer[end - 1]:
                self.stats["bad_checksum"] += 1
                start = header + 1
                continue
            packets.append(Packet(body[0], body[1:]))
            self.stats["packets"] += 1
            start = end
        del buffer[:start]
        return packets


# ------------------------------------------------------------------------------------ SIP
def _u8(value: int, field_name: str) -> bytes:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFF:
        raise AriaError(f"SIP {field_name}: must be an int in [0, 255], got {value!r}")
    return bytes([value])


def _u16(value: int, field_name: str) -> bytes:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFFFF:
        raise AriaError(f"SIP {field_name}: must be an int in [0, 65535], got {value!r}")
    return value.to_bytes(2, "little")


def _i16(value: int, field_name: str) -> bytes:
    if isinstance(value, bool) or not isinstance(value, int) or not -0x8000 <= value <= 0x7FFF:
        raise AriaError(f"SIP {field_name}: must be an int in [-32768, 32767], got {value!r}")
    return value.to_bytes(2, "little", signed=True)


@dataclass(frozen=True)
class Sip:
    """A standard server information packet in raw robot units (ArRobot ``processMotorPacket``).

    Attributes
    ----------
    moving : bool
        ID 0x33 (moving) rather than 0x32 (stopped).
    x_raw, y_raw : int
        15-bit position counters in [0, 0x7FFF] (units of ``DistConvFactor`` mm, wrapping).
    theta_raw : int
        Heading, int16, units of ``AngleConvFactor`` rad.
    left_vel_raw, right_vel_raw : int
        Wheel speeds, int16, units of ``VelConvFactor`` mm/s.
    battery_dv : int
        Battery voltage [0.1 V], uint8.
    stall_bumpers : int
        uint16: low byte bit 0 left stall, bits 1-7 rear bumpers; high byte bit 0 right
        stall, bits 1-7 front bumpers.
    control_raw : int
        Heading set-point, int16, angle units.
    flags : int
        uint16: bit 0 motors on, bit 5 e-stop.
    compass_raw : int
        Compass heading [2 deg], uint8.
    sonars : tuple of (int, int)
        ``(index, range_raw)`` pairs of the new sonar readings.
    analog_port, analog, digital_in, digital_out : int or None
        Optional tail (all present or all ``None``).
    battery_dv16 : int or None
        Optional: battery voltage [0.1 V], uint16.
    charge_state : int or None
        Optional: charge state, uint8.
    rot_vel_raw : int or None
        Optional: rotational velocity [0.1 deg/s], int16.
    fault_flags : int or None
        Optional: fault flags, uint16.

    The optional fields are written in this order as far as they are not ``None``; a field
    after a ``None`` is not written.
    """

    moving: bool = False
    x_raw: int = 0
    y_raw: int = 0
    theta_raw: int = 0
    left_vel_raw: int = 0
    right_vel_raw: int = 0
    battery_dv: int = 0
    stall_bumpers: int = 0
    control_raw: int = 0
    flags: int = 0
    compass_raw: int = 0
    sonars: tuple[tuple[int, int], ...] = field(default_factory=tuple)
    analog_port: int | None = None
    analog: int | None = None
    digital_in: int | None = None
    digital_out: int | None = None
    battery_dv16: int | None = None
    charge_state: int | None = None
    rot_vel_raw: int | None = None
    fault_flags: int | None = None

    @property
    def left_stall(self) -> bool:
        """Left wheel stalled."""
        return bool(self.stall_bumpers & 0x0001)

    @property
    def right_stall(self) -> bool:
        """Right wheel stalled."""
        return bool(self.stall_bumpers & 0x0100)

    @property
    def rear_bumpers(self) -> int:
        """Rear bumper bits (bit i = bumper i)."""
        return (self.stall_bumpers & 0x00FE) >> 1

    @property
    def front_bumpers(self) -> int:
        """Front bumper bits (bit i = bumper i)."""
        return (self.stall_bumpers & 0xFE00) >> 9

    @property
    def motors_enabled(self) -> bool:
        """Motors on (flags bit 0)."""
        return bool(self.flags & FLAG_MOTORS_ON)

    @property
    def estop(self) -> bool:
        """E-stop engaged (flags bit 5)."""
        return bool(self.flags & FLAG_ESTOP)


_SIP_TAIL: Final = (("analog_port", _u16), ("analog", _u8), ("digital_in", _u8),
                    ("digital_out", _u8), ("battery_dv16", _u16), ("charge_state", _u8),
                    ("rot_vel_raw", _i16), ("fault_flags", _u16))
# The first four tail fields are read together by ARIA, the others one by one.
_SIP_TAIL_GROUP: Final = 4


def encode_sip(sip: Sip) -> bytes:
    """The complete frame of a SIP.

    Raises
    ------
    AriaError
        If a field is out of its type's range (named in the message) or the sonar list makes
        the packet too long.
    """
    if not 0 <= sip.x_raw <= _POSITION_MASK or not 0 <= sip.y_raw <= _POSITION_MASK:
        raise AriaError(f"SIP x_raw and y_raw: must be 15-bit (0..{_POSITION_MASK}), got "
                        f"{sip.x_raw}, {sip.y_raw}")
    parts = [
        _u16(sip.x_raw, "x_raw"), _u16(sip.y_raw, "y_raw"), _i16(sip.theta_raw, "theta_raw"),
        _i16(sip.left_vel_raw, "left_vel_raw"), _i16(sip.right_vel_raw, "right_vel_raw"),
        _u8(sip.battery_dv, "battery_dv"), _u16(sip.stall_bumpers, "stall_bumpers"),
        _i16(sip.control_raw, "control_raw"), _u16(sip.flags, "flags"),
        _u8(sip.compass_raw, "compass_raw"), _u8(len(sip.sonars), "len(sonars)"),
    ]
    for index, (sonar, distance) in enumerate(sip.sonars):
        parts += [_u8(sonar, f"sonars[{index}] index"), _u16(distance, f"sonars[{index}] range")]
    tail = [getattr(sip, name) for name, _ in _SIP_TAIL]
    group = tail[:_SIP_TAIL_GROUP]
    if any(value is None for value in group) and any(value is not None for value in group):
        raise AriaError("SIP analog_port, analog, digital_in and digital_out: must all be given "
                        "or all be None")
    for (name, encoder), value in zip(_SIP_TAIL, tail, strict=True):
        if value is None:
            break
        parts.append(encoder(value, name))
    return encode_frame(SIP_MOVING if sip.moving else SIP_STOPPED, b"".join(parts))


def _field_size(encoder: object) -> int:
    return 1 if encoder is _u8 else 2


class _Cursor:
    """Reads little-endian fields off a payload, naming the field that ran out."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.offset = 0

    @property
    def remaining(self) -> int:
        return len(self.data) - self.offset

    def take(self, size: int, field_name: str, signed: bool = False) -> int:
        if self.remaining < size:
            raise AriaError(f"SIP is truncated at {field_name} (offset {self.offset}, "
                            f"{len(self.data)} payload bytes)")
        chunk = self.data[self.offset:self.offset + size]
        self.offset += size
        return int.from_bytes(chunk, "little", signed=signed)


def decode_sip(packet: Packet) -> Sip:
    """The SIP a packet carries.

    Parameters
    ----------
    packet : Packet
        A packet with an ID in :data:`SIP_IDS`.

    Raises
    ------
    AriaError
        If the ID is not a SIP's or the payload is shorter than its fields (named).
    """
    if packet.command_id not in SIP_IDS:
        raise AriaError(f"SIP ID: must be in 0x30..0x34, got {packet.command_id:#04x}")
    cursor = _Cursor(packet.payload)
    values: dict[str, object] = {
        "moving": packet.command_id == SIP_MOVING,
        # The top bit of x and y is not part of the counter (ARIA masks it off).
        "x_raw": cursor.take(2, "x_raw") & _POSITION_MASK,
        "y_raw": cursor.take(2, "y_raw") & _POSITION_MASK,
        "theta_raw": cursor.take(2, "theta_raw", signed=True),
        "left_vel_raw": cursor.take(2, "left_vel_raw", signed=True),
        "right_vel_raw": cursor.take(2, "right_vel_raw", signed=True),
        "battery_dv": cursor.take(1, "battery_dv"),
        "stall_bumpers": cursor.take(2, "stall_bumpers"),
        "control_raw": cursor.take(2, "control_raw", signed=True),
        "flags": cursor.take(2, "flags"),
        "compass_raw": cursor.take(1, "compass_raw"),
    }
    count = cursor.take(1, "sonar count")
    values["sonars"] = tuple(
        (cursor.take(1, f"sonars[{i}] index"), cursor.take(2, f"sonars[{i}] range"))
        for i in range(count)
    )
    # The optional tail is read as far as whole fields remain; the first four fields come
    # together or not at all (ARIA reads them as a group).
    group_size = sum(_field_size(encoder) for _, encoder in _SIP_TAIL[:_SIP_TAIL_GROUP])
    if cursor.remaining >= group_size:
        for name, encoder in _SIP_TAIL:
            size = _field_size(encoder)
            if cursor.remaining < size:
                break
            values[name] = cursor.take(size, name, signed=encoder is _i16)
    return Sip(**values)  # type: ignore[arg-type]


# ----------------------------------------------------------------------- robot parameters
def _wrap_angle(angle_rad: float) -> float:
    """``angle_rad`` mapped into (-pi, pi]."""
    # The ARIA protocol's own convention (+pi stays +pi on the wire): the stack's wrap,
    # [-pi, pi), mirrored (the IEEE remainder is odd, so elsewhere it is the same number).
    return -wrap_angle(-angle_rad)


@dataclass(frozen=True)
class RobotParams:
    """Conversion factors and limits of one robot model (an ARIA ``.p`` parameter file).

    Attributes
    ----------
    dist_conv_mm : float
        Millimetres per x/y counter unit (``DistConvFactor``).
    angle_conv_rad : float
        Radians per heading unit (``AngleConvFactor``, 2 pi / 4096).
    vel_conv_mm_s : float
        mm/s per wheel speed unit (``VelConvFactor``).
    diff_conv_per_mm : float
        Turn rate [rad/s] per mm/s of half the wheel speed difference (``DiffConvFactor``):
        ``omega = (v_right - v_left) / 2 * diff_conv``, so the effective half track is
        ``1 / diff_conv`` mm.
    vel2_divisor_mm_s : float
        mm/s per unit of a VEL2 wheel byte (``Vel2Divisor``).
    max_velocity_mm_s : int
        Largest forward speed the host sends (``MaxVelocity``) [mm/s].
    max_rot_velocity_deg_s : int
        Largest turn rate the host sends (``MaxRVelocity``) [deg/s].
    robot_radius_mm : float
        Bounding radius (``RobotRadius``) [mm].
    """

    dist_conv_mm: float = 0.485
    angle_conv_rad: float = math.tau / 4096
    vel_conv_mm_s: float = 1.0
    diff_conv_per_mm: float = 0.0056
    vel2_divisor_mm_s: float = 20.0
    max_velocity_mm_s: int = 2200
    max_rot_velocity_deg_s: int = 500
    robot_radius_mm: float = 250.0

    def __post_init__(self) -> None:
        for name in ("dist_conv_mm", "angle_conv_rad", "vel_conv_mm_s", "diff_conv_per_mm",
                     "vel2_divisor_mm_s", "max_velocity_mm_s", "max_rot_velocity_deg_s",
                     "robot_radius_mm"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value) or value <= 0:
                raise ValueError(f"RobotParams.{name}: must be a positive number, got {value!r}")

    # The robot side (encode) and the host side (decode) of each SIP quantity.
    def position_raw(self, coordinate_m: float) -> int:
        """15-bit counter of an odometry coordinate [m] (wrapped modulo 0x8000)."""
        return round(coordinate_m * 1000.0 / self.dist_conv_mm) & _POSITION_MASK

    def heading_raw(self, yaw_rad: float) -> int:
        """Heading units of a yaw [rad], in [-2048, 2048)."""
        units_per_turn = round(math.tau / self.angle_conv_rad)
        raw = round(_wrap_angle(yaw_rad) / self.angle_conv_rad)
        return (raw + units_per_turn // 2) % units_per_turn - units_per_turn // 2

    def heading_rad(self, theta_raw: int) -> float:
        """Yaw [rad] in (-pi, pi] of a heading in robot units."""
        return _wrap_angle(theta_raw * self.angle_conv_rad)

    def wheel_speeds_raw(self, linear_m_s: float, angular_rad_s: float) -> tuple[int, int]:
        """``(left, right)`` wheel speed units of a body twist (``v`` [m/s], ``omega`` [rad/s]).

        Saturated to int16.
        """
        v_mm_s = linear_m_s * 1000.0
        half_difference = angular_rad_s / self.diff_conv_per_mm
        return tuple(  # type: ignore[return-value]
            max(-0x8000, min(0x7FFF, round(speed / self.vel_conv_mm_s)))
            for speed in (v_mm_s - half_difference, v_mm_s + half_difference)
        )

    def twist(self, left_vel_raw: int, right_vel_raw: int,
              rot_vel_raw: int | None = None) -> tuple[float, float]:
        """``(v [m/s], omega [rad/s])`` of the wheel speeds (and the SIP's rotvel if sent)."""
        left = left_vel_raw * self.vel_conv_mm_s
        right = right_vel_raw * self.vel_conv_mm_s
        linear = 0.5 * (left + right) / 1000.0
        if rot_vel_raw is not None:
            return linear, math.radians(rot_vel_raw / 10.0)
        return linear, 0.5 * (right - left) * self.diff_conv_per_mm


P3DX: Final = RobotParams()
"""Pioneer 3-DX (ARIA ``params/p3dx.p``: DistConvFactor 0.485, AngleConvFactor 0.00153,
VelConvFactor 1, DiffConvFactor 0.0056, Vel2Divisor 20, MaxVelocity 2200, MaxRVelocity 500,
RobotRadius 250)."""


class OdometryUnwrapper:
    """Continuous odometry position from the wrapping 15-bit x/y counters of SIPs.

    The first sample is read as a signed 15-bit value (so a robot at x = -1 m reads -1 m, not
    +14.9 m); every later sample adds the difference to the previous counter, taken as a wrap
    (+-0x8000 units) when it exceeds +-0x1000 units, like ARIA.

    Parameters
    ----------
    params : RobotParams
        Supplies ``dist_conv_mm``.
    """

    def __init__(self, params: RobotParams = P3DX) -> None:
        self.params = params
        self._last: tuple[int, int] | None = None
        self._units = (0, 0)

    def reset(self) -> None:
        """Forget the history: the next sample is read as a fresh start."""
        self._last = None

    @staticmethod
    def _delta(previous: int, current: int) -> int:
        delta = current - previous
        if delta > _POSITION_WRAP_THRESHOLD:
            delta -= _POSITION_MODULUS
        elif delta < -_POSITION_WRAP_THRESHOLD:
            delta += _POSITION_MODULUS
        return delta

    def update(self, x_raw: int, y_raw: int) -> tuple[float, float]:
        """The unwrapped ``(x, y)`` [m] in the odometry frame O after one SIP's counters."""
        x_raw &= _POSITION_MASK
        y_raw &= _POSITION_MASK
        if self._last is None:
            half = _POSITION_MODULUS // 2
            self._units = tuple(  # type: ignore[assignment]
                raw - _POSITION_MODULUS if raw >= half else raw for raw in (x_raw, y_raw))
        else:
            self._units = (self._units[0] + self._delta(self._last[0], x_raw),
                           self._units[1] + self._delta(self._last[1], y_raw))
        self._last = (x_raw, y_raw)
        scale = self.params.dist_conv_mm / 1000.0
        return self._units[0] * scale, self._units[1] * scale
