"""The versioned binary message format every process of the stack speaks.

A message is one Zenoh payload: a small header followed by named numpy arrays sent as raw
little-endian bytes. Nothing numeric is ever text-encoded except the few scalars of the
metadata; decoding a megabyte of arrays makes views into the payload (``np.frombuffer``),
not copies.

Byte layout (format version 1, all integers little-endian)
-----------------------------------------------------------
::

    offset      size  field
    0           4     magic, the ASCII bytes b"PDMP"
    4           2     u16 format version (this module: FORMAT_VERSION = 1)
    6           2     u16 type version (version of the message type named below)
    8           8     f64 stamp [s], simulation time (finite, >= 0)
    16          2     u16 N, length of the type name
    18          4     u32 J, length of the metadata
    22          N     type name, ASCII, e.g. b"RobotState"
    22+N        J     metadata, UTF-8 JSON object (no NaN/Infinity), see below
    22+N+J      P     zero padding so that the array section starts at a multiple of 8
    D = 22+N+J+P      array section: the arrays one after the other, in the order listed in the
                      metadata, each C-ordered and zero-padded to a multiple of 8 bytes

The metadata object has exactly two members::

    {"fields": {<name>: <JSON value>, ...},                  # the message's non-array fields
     "arrays": [{"name": str, "dtype": "<f8", "shape": [int, ...]}, ...]}

Array ``i`` occupies ``prod(shape_i) * itemsize`` bytes at offset ``D + sum_{j<i} pad8(nbytes_j)``;
the payload ends exactly after the padded last array (trailing bytes are an error). Every array
of format version 1 has dtype ``"<f8"`` (IEEE-754 float64, little-endian). The encoder writes
the JSON compactly (separators ``,`` and ``:``, no ASCII escaping, fields in declaration
order); a decoder must accept any valid JSON.

Message types (type version 1 each)
-----------------------------------
``Clock``, ``Obstacles``, ``RobotState``, ``Trajectory``, ``Command``, ``Heartbeat``, ``Phase``,
``MissionStatus``: frozen dataclasses that validate every field on construction, on
:func:`encode` and on :func:`decode` (which constructs). Positions and velocities are in the
world frame W (z up) in SI units; quaternions are ``[x, y, z, w]`` and rotate the body frame B
into W. Arrays of decoded messages are read-only views into the payload.

Every failure raises :class:`MessageError` (a ``ValueError``) whose text names the field or the
part of the payload at fault: bad magic, unknown type, unsupported version, truncated payload,
wrong shape or dtype, non-finite value.

Compatibility rule: a change to a type's fields bumps its ``TYPE_VERSION``; a change to the
envelope above bumps ``FORMAT_VERSION``. A decoder accepts only the versions it knows.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any, ClassVar, Final

import numpy as np

from bus import keys
from bus.reports import MissionReport, PhysicsReport
from bus.validation import MessageError, canonical_json, real

MAGIC: Final = b"PDMP"
FORMAT_VERSION: Final = 1
MESSAGE_ENCODING: Final = "pdmp-bin/1"
"""Name of this wire format, e.g. for MCAP channels and Zenoh encodings."""

ARRAY_DTYPE: Final = "<f8"
ALIGNMENT: Final = 8

_PREFIX: Final = struct.Struct("<4sHHdHI")  # magic, format v., type v., stamp, N, J

COMMAND_KINDS: Final = ("position", "velocity", "hold", "arm")
HEARTBEAT_STATUSES: Final = ("starting", "ok", "holding", "stale", "error", "stopping")
MISSION_STATES: Final = ("idle", "running", "paused", "succeeded", "failed", "aborted", "unsafe")
"""``unsafe``: the planner's own check rejected every plan it could make; the robots hold."""

QUATERNION_NORM_TOLERANCE: Final = 1e-4


# ---------------------------------------------------------------- field checks

_real = real


def _stamp(value: Any, field_name: str) -> float:
    number = _real(value, field_name)
    if number < 0.0:
        raise MessageError(f"{field_name}: must be >= 0 s of simulation time, got {number}")
    return number


def _integer(value: Any, field_name: str, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise MessageError(f"{field_name}: must be an int, got {type(value).__name__}")
    number = int(value)
    if number < minimum:
        raise MessageError(f"{field_name}: must be >= {minimum}, got {number}")
    return number


def _text(value: Any, field_name: str, allow_empty: bool = True) -> str:
    if not isinstance(value, str):
        raise MessageError(f"{field_name}: must be a str, got {type(value).__name__}")
    if not allow_empty and not value:
        raise MessageError(f"{field_name}: must not be empty")
    return value


def _identifier(value: Any, field_name: str) -> str:
    """An id that also has to be a valid key chunk (robot ids become keys)."""
    try:
        return keys.validate_part(value, field_name)
    except ValueError as error:
        raise MessageError(str(error)) from None


def _choice(value: Any, field_name: str, allowed: tuple[str, ...]) -> str:
    _text(value, field_name)
    if value not in allowed:
        raise MessageError(f"{field_name}: must be one of {list(allowed)}, got {value!r}")
    return value


def _names(value: Any, field_name: str) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, list | tuple):
        raise MessageError(f"{field_name}: must be a list of str, got {type(value).__name__}")
    names = tuple(
        _text(name, f"{field_name}[{i}]", allow_empty=False) for i, name in enumerate(value)
    )
    return names


_canonical_json = canonical_json


_FLOAT64 = np.dtype(np.float64)


def _array(value: Any, field_name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """A finite float64 array of the given shape (``None`` = any length on that axis).

    Arrays that already are float64 are kept as they are (no copy), so decoded views stay views.
    """
    if type(value) is np.ndarray and value.dtype == _FLOAT64 and value.ndim == len(shape) and (
            all(expected is None or actual == expected
                for actual, expected in zip(value.shape, shape, strict=True))):
        # the common case (every decoded array, every array built by our own code): only the
        # finiteness check is left; small arrays are checked faster in Python than by a ufunc
        finite = (all(map(math.isfinite, value.ravel().tolist())) if value.size <= 32
                  else bool(np.isfinite(value).all()))
        if not finite:
            raise MessageError(f"{field_name}: must be finite (no NaN or inf)")
        return value
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as error:
        raise MessageError(f"{field_name}: must be an array of numbers ({error})") from None
    if array.dtype.kind not in "iuf":
        raise MessageError(f"{field_name}: must hold real numbers, got dtype {array.dtype}")
    if array.dtype != np.float64:
        array = array.astype(np.float64)
    if array.ndim != len(shape) or any(
        expected is not None and actual != expected
        for actual, expected in zip(array.shape, shape, strict=True)
    ):
        expected_text = (
            "("
            + ", ".join("n" if s is None else str(s) for s in shape)
            + (",)" if len(shape) == 1 else ")")
        )
        raise MessageError(f"{field_name}: must have shape {expected_text}, got {array.shape}")
    if not np.isfinite(array).all():
        raise MessageError(f"{field_name}: must be finite (no NaN or inf)")
    return array


def _norm(vector: np.ndarray) -> float:
    """Euclidean norm of a short finite vector (one formula for every check of it)."""
    return math.hypot(*vector.tolist())


def _arrays_equal(first: Any, second: Any) -> bool:
    if isinstance(first, np.ndarray) or isinstance(second, np.ndarray):
        return (
            isinstance(first, np.ndarray)
            and isinstance(second, np.ndarray)
            and first.shape == second.shape
            and bool(np.array_equal(first, second))
        )
    return first == second


# ---------------------------------------------------------------- message types


@dataclass(frozen=True, eq=False)
class Message:
    """Base of every message type: naming, versioning, validation and field layout.

    Subclasses set ``TYPE_NAME``, ``TYPE_VERSION``, ``ARRAYS`` (array field name -> shape, with
    ``None`` for a free axis) and implement :meth:`validate`, which normalizes fields in place
    and raises :class:`MessageError`.
    """

    TYPE_NAME: ClassVar[str] = ""
    TYPE_VERSION: ClassVar[int] = 1
    STAMP_FIELD: ClassVar[str] = "stamp"
    ARRAYS: ClassVar[Mapping[str, tuple[int | None, ...]]] = MappingProxyType({})

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check (and normalize) every field; raise :class:`MessageError` on the first fault."""
        raise NotImplementedError

    def _contents_valid(self) -> bool:
        """The checks of :meth:`validate` that read array values beyond their finiteness.

        :func:`encode` and :func:`decode` validate a message in full the first time they meet
        its metadata (scalar fields and array shapes) and, for later messages with the same
        metadata, check only what can differ: the stamp, the arrays' dtype, shape and
        finiteness, and this (default: nothing more). A type whose :meth:`validate` reads
        array values must override it, with the same arithmetic.
        """
        return True

    @property
    def stamp_s(self) -> float:
        """Simulation time [s] the message refers to (the header stamp)."""
        return getattr(self, self.STAMP_FIELD)

    def _set(self, name: str, value: Any) -> None:
        # Frozen dataclass: normalization during validation writes through object.
        object.__setattr__(self, name, value)

    def _field(self, name: str) -> str:
        return f"{self.TYPE_NAME}.{name}"

    @classmethod
    def scalar_field_names(cls) -> tuple[str, ...]:
        """Names of the fields carried in the metadata JSON (neither stamp nor array)."""
        return tuple(
            f.name for f in fields(cls) if f.name != cls.STAMP_FIELD and f.name not in cls.ARRAYS
        )

    def scalar_fields(self) -> dict[str, Any]:
        """The metadata fields as plain JSON values."""
        values = {}
        for name in self.scalar_field_names():
            value = getattr(self, name)
            values[name] = list(value) if isinstance(value, tuple) else value
        return values

    def arrays(self) -> dict[str, np.ndarray]:
        """The array fields, in wire order."""
        return {name: getattr(self, name) for name in self.ARRAYS}

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(
            _arrays_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self)
        )

    __hash__ = None  # type: ignore[assignment]  # mutable arrays inside


@dataclass(frozen=True, eq=False)
class Clock(Message):
    """Simulation clock tick.

    Attributes
    ----------
    sim_time_s : float
        Simulation time [s], >= 0; also the header stamp.
    step : int
        Index of the simulation step, >= 0.
    """

    TYPE_NAME: ClassVar[str] = "Clock"
    STAMP_FIELD: ClassVar[str] = "sim_time_s"

    sim_time_s: float
    step: int

    def validate(self) -> None:
        self._set("sim_time_s", _stamp(self.sim_time_s, "Clock.sim_time_s"))
        self._set("step", _integer(self.step, "Clock.step"))


@dataclass(frozen=True, eq=False)
class Obstacles(Message):
    """Environment observation: the obstacles currently known.

    Attributes
    ----------
    stamp : float
        Simulation time [s] of the observation.
    obstacles : list of dict
        One JSON-able spec per obstacle, in the world frame W, e.g.
        ``{"box": {"center": [x, y, z], "half_size": [hx, hy, hz]}}`` [m]. Each spec is a
        non-empty dict with str keys; numbers must be finite. Interpretation of the specs
        belongs to the scenarios.
    """

    TYPE_NAME: ClassVar[str] = "Obstacles"

    stamp: float
    obstacles: list[dict[str, Any]]

    def validate(self) -> None:
        self._set("stamp", _stamp(self.stamp, "Obstacles.stamp"))
        name = "Obstacles.obstacles"
        if not isinstance(self.obstacles, list | tuple):
            raise MessageError(
                f"{name}: must be a list of dict, got {type(self.obstacles).__name__}"
            )
        specs = []
        for i, spec in enumerate(self.obstacles):
            if not isinstance(spec, Mapping) or not spec:
                raise MessageError(f"{name}[{i}]: must be a non-empty dict, got {spec!r}")
            specs.append(_canonical_json(spec, f"{name}[{i}]"))
        self._set("obstacles", specs)


@dataclass(frozen=True, eq=False)
class RobotState(Message):
    """Ground-truth state of one robot, as a motion-capture system would report it.

    Attributes
    ----------
    stamp : float
        Simulation time [s].
    robot_id : str
        Robot identifier (a valid key chunk).
    position_m : ndarray, shape (3,)
        Base position in the world frame W [m].
    quaternion_xyzw : ndarray, shape (4,)
        Base orientation, unit quaternion ``[x, y, z, w]`` rotating B into W.
    velocity_m_s : ndarray, shape (3,)
        Base linear velocity in W [m/s].
    angular_velocity_rad_s : ndarray, shape (3,)
        Base angular velocity in W [rad/s].
    joint_positions_rad : ndarray, shape (n,)
        Joint positions [rad] (n may be 0), in the robot model's joint order.
    """

    TYPE_NAME: ClassVar[str] = "RobotState"
    ARRAYS: ClassVar[Mapping[str, tuple[int | None, ...]]] = MappingProxyType(
        {
            "position_m": (3,),
            "quaternion_xyzw": (4,),
            "velocity_m_s": (3,),
            "angular_velocity_rad_s": (3,),
            "joint_positions_rad": (None,),
        }
    )

    stamp: float
    robot_id: str
    position_m: np.ndarray
    quaternion_xyzw: np.ndarray
    velocity_m_s: np.ndarray
    angular_velocity_rad_s: np.ndarray
    joint_positions_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def validate(self) -> None:
        self._set("stamp", _stamp(self.stamp, "RobotState.stamp"))
        self._set("robot_id", _identifier(self.robot_id, "RobotState.robot_id"))
        for name, shape in self.ARRAYS.items():
            self._set(name, _array(getattr(self, name), self._field(name), shape))
        norm = _norm(self.quaternion_xyzw)
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise MessageError(
                f"{'RobotState.quaternion_xyzw'}: must have unit norm, got norm {norm:.6g}"
            )

    def _contents_valid(self) -> bool:
        return abs(_norm(self.quaternion_xyzw) - 1.0) <= QUATERNION_NORM_TOLERANCE


@dataclass(frozen=True, eq=False)
class Trajectory(Message):
    """A trajectory the planner sends to one robot, sampled at a fixed period.

    Sample k is at time ``t_k = t0_s + k * dt_s`` (simulation time), k = 0..T-1.

    Attributes
    ----------
    stamp : float
        Simulation time [s] at which the plan was made.
    robot_id : str
        Robot that must follow it.
    plan_id : int
        Counter of the planner's plans (>= 0); a new plan supersedes older ones.
    phase : str
        Name of the (seg-PDMP) phase this trajectory belongs to, e.g. ``"approach"``.
    t0_s : float
        Simulation time [s] of the first sample.
    dt_s : float
        Sampling period [s], > 0.
    state_names : list of str
        Name of each of the n state variables (unique), e.g. ``["x_o", "y_o", ...]``.
    positions : ndarray, shape (T, n)
        Positions of the state variables (SI units of each variable), T >= 1, n >= 1.
    velocities : ndarray, shape (T, n)
        Their time derivatives.
    """

    TYPE_NAME: ClassVar[str] = "Trajectory"
    ARRAYS: ClassVar[Mapping[str, tuple[int | None, ...]]] = MappingProxyType(
        {
            "positions": (None, None),
            "velocities": (None, None),
        }
    )

    stamp: float
    robot_id: str
    plan_id: int
    phase: str
    t0_s: float
    dt_s: float
    state_names: list[str]
    positions: np.ndarray
    velocities: np.ndarray

    def validate(self) -> None:
        self._set("stamp", _stamp(self.stamp, "Trajectory.stamp"))
        self._set("robot_id", _identifier(self.robot_id, "Trajectory.robot_id"))
        self._set("plan_id", _integer(self.plan_id, "Trajectory.plan_id"))
        self._set("phase", _text(self.phase, "Trajectory.phase", allow_empty=False))
        self._set("t0_s", _real(self.t0_s, "Trajectory.t0_s"))
        dt_s = _real(self.dt_s, "Trajectory.dt_s")
        if dt_s <= 0.0:
            raise MessageError(f"{'Trajectory.dt_s'}: must be > 0, got {dt_s}")
        self._set("dt_s", dt_s)
        names = list(_names(self.state_names, "Trajectory.state_names"))
        if len(set(names)) != len(names):
            raise MessageError(f"{'Trajectory.state_names'}: must be unique, got {names}")
        self._set("state_names", names)
        n = len(names)
        if n == 0:
            raise MessageError(f"{'Trajectory.state_names'}: must name at least one variable")
        positions = _array(self.positions, "Trajectory.positions", (None, n))
        velocities = _array(self.velocities, "Trajectory.velocities", (None, n))
        if positions.shape[0] == 0:
            raise MessageError(f"{'Trajectory.positions'}: must have at least one sample")
        if velocities.shape != positions.shape:
            raise MessageError(
                f"{'Trajectory.velocities'}: must have the shape of positions "
                f"{positions.shape}, got {velocities.shape}"
            )
        self._set("positions", positions)
        self._set("velocities", velocities)

    @property
    def times_s(self) -> np.ndarray:
        """Sample times ``t0_s + k dt_s`` [s], shape (T,)."""
        return self.t0_s + self.dt_s * np.arange(self.positions.shape[0])


@dataclass(frozen=True, eq=False)
class Command(Message):
    """A set-point an agent sends to its robot's driver.

    Attributes
    ----------
    stamp : float
        Simulation time [s].
    robot_id : str
        Robot the command is for.
    kind : str
        ``"position"`` (values are target positions), ``"velocity"`` (target velocities),
        ``"hold"`` (keep the current pose; values may be empty or the pose to hold) or ``"arm"``
        (arm joint targets only; layouts in :mod:`drivers.base`).
    values : ndarray, shape (n,)
        The set-point, in the driver's variable order and SI units; n >= 1 unless ``"hold"``.
    """

    TYPE_NAME: ClassVar[str] = "Command"
    ARRAYS: ClassVar[Mapping[str, tuple[int | None, ...]]] = MappingProxyType(
        {
            "values": (None,),
        }
    )

    stamp: float
    robot_id: str
    kind: str
    values: np.ndarray

    def validate(self) -> None:
        self._set("stamp", _stamp(self.stamp, "Command.stamp"))
        self._set("robot_id", _identifier(self.robot_id, "Command.robot_id"))
        self._set("kind", _choice(self.kind, "Command.kind", COMMAND_KINDS))
        values = _array(self.values, "Command.values", (None,))
        if self.kind != "hold" and values.shape[0] == 0:
            raise MessageError(f"{'Command.values'}: must not be empty for kind {self.kind!r}")
        self._set("values", values)


@dataclass(frozen=True, eq=False)
class Heartbeat(Message):
    """Liveness and status of a node (agent or planner).

    Attributes
    ----------
    stamp : float
        Simulation time [s].
    node : str
        Name of the node (a valid key chunk), e.g. ``"r1"`` or ``"main"``.
    status : str
        One of :data:`HEARTBEAT_STATUSES`: ``"starting"``, ``"ok"``, ``"holding"`` (holding
        position safely), ``"stale"`` (its input went stale), ``"error"``, ``"stopping"``.
    detail : str
        Free text for humans (may be empty).
    """

    TYPE_NAME: ClassVar[str] = "Heartbeat"

    stamp: float
    node: str
    status: str
    detail: str = ""

    def validate(self) -> None:
        self._set("stamp", _stamp(self.stamp, "Heartbeat.stamp"))
        self._set("node", _identifier(self.node, "Heartbeat.node"))
        self._set("status", _choice(self.status, "Heartbeat.status", HEARTBEAT_STATUSES))
        self._set("detail", _text(self.detail, "Heartbeat.detail"))


@dataclass(frozen=True, eq=False)
class Phase(Message):
    """The phase a planner has decided, within its planned phase sequence.

    Attributes
    ----------
    stamp : float
        Simulation time [s] of the decision.
    planner_id : str
        Planner that decided (a valid key chunk).
    phase : str
        Name of the current phase; equals ``sequence[index]``.
    index : int
        Position of the current phase in ``sequence``.
    sequence : list of str
        The planned phase sequence (phases may repeat, e.g. one ``"avoid"`` per obstacle).
    """

    TYPE_NAME: ClassVar[str] = "Phase"

    stamp: float
    planner_id: str
    phase: str
    index: int
    sequence: list[str]

    def validate(self) -> None:
        self._set("stamp", _stamp(self.stamp, "Phase.stamp"))
        self._set("planner_id", _identifier(self.planner_id, "Phase.planner_id"))
        self._set("phase", _text(self.phase, "Phase.phase", allow_empty=False))
        sequence = list(_names(self.sequence, "Phase.sequence"))
        self._set("index", _integer(self.index, "Phase.index"))
        if self.index >= len(sequence):
            raise MessageError(
                f"{'Phase.index'}: must be < len(sequence) = {len(sequence)}, "
                f"got {self.index}"
            )
        if sequence[self.index] != self.phase:
            raise MessageError(
                f"{'Phase.phase'}: must equal sequence[{self.index}] "
                f"= {sequence[self.index]!r}, got {self.phase!r}"
            )
        self._set("sequence", sequence)


@dataclass(frozen=True, eq=False)
class MissionStatus(Message):
    """Mission control and status.

    Attributes
    ----------
    stamp : float
        Simulation time [s].
    state : str
        One of :data:`MISSION_STATES`.
    summary : dict
        The planner's mission report as JSON (str keys, finite numbers): every field
        :class:`bus.reports.MissionReport` declares is checked on construction, so on
        :func:`decode` (a wrong type names the field); keys it does not declare pass as they
        are. Readers take it typed with ``MissionReport.from_dict(summary)``.
    """

    TYPE_NAME: ClassVar[str] = "MissionStatus"

    stamp: float
    state: str
    summary: dict[str, Any] = field(default_factory=dict)

    def validate(self) -> None:
        self._set("stamp", _stamp(self.stamp, "MissionStatus.stamp"))
        self._set("state", _choice(self.state, "MissionStatus.state", MISSION_STATES))
        if not isinstance(self.summary, Mapping):
            raise MessageError(
                f"{'MissionStatus.summary'}: must be a dict, got {type(self.summary).__name__}"
            )
        self._set("summary", _canonical_json(self.summary, "MissionStatus.summary"))
        MissionReport.from_dict(self.summary, "MissionStatus.summary")  # typed fields checked


@dataclass(frozen=True, eq=False)
class PhysicsStatus(Message):
    """The sim's physics report: what the world saw (contacts, clearances, payloads, timing).

    Published by the sim routinely while the mission runs and once at its end. The report is a
    typed field: its every sub-field is checked on construction, so on :func:`decode`
    (:class:`bus.reports.PhysicsReport`, whose ``from_dict`` gives the missing keys their
    defaults and keeps unknown ones in ``extra``). On the wire it is its ``to_dict()`` inside
    the metadata JSON.

    Attributes
    ----------
    stamp : float
        Simulation time [s] of the report.
    report : PhysicsReport
        The report; ``report.state`` is one of :data:`MISSION_STATES` (``running`` until the
        final report).
    """

    TYPE_NAME: ClassVar[str] = "PhysicsStatus"

    stamp: float
    report: PhysicsReport

    def validate(self) -> None:
        self._set("stamp", _stamp(self.stamp, "PhysicsStatus.stamp"))
        report = self.report
        if isinstance(report, PhysicsReport):
            report = report.to_dict()  # checked again: a report may be built unchecked
        self._set("report", PhysicsReport.from_dict(report, "PhysicsStatus.report"))
        _choice(self.report.state, "PhysicsStatus.report.state", MISSION_STATES)

    @property
    def state(self) -> str:
        """The report's mission state (``running`` until the final report)."""
        return self.report.state

    def scalar_fields(self) -> dict[str, Any]:
        return {"report": self.report.to_dict()}


MESSAGE_TYPES: Final[Mapping[str, type[Message]]] = MappingProxyType(
    {
        cls.TYPE_NAME: cls
        for cls in (
            Clock,
            Obstacles,
            RobotState,
            Trajectory,
            Command,
            Heartbeat,
            Phase,
            MissionStatus,
            PhysicsStatus,
        )
    }
)
"""Every message type by its wire name."""

STREAM_TYPES: Final[Mapping[tuple[str, str], type[Message]]] = MappingProxyType(
    {
        ("sim", "clock"): Clock,
        ("sim", "obstacles"): Obstacles,
        ("sim", "physics"): PhysicsStatus,
        ("robot", "state"): RobotState,
        ("robot", "trajectory"): Trajectory,
        ("robot", "command"): Command,
        ("robot", "heartbeat"): Heartbeat,
        ("planner", "phase"): Phase,
        ("planner", "heartbeat"): Heartbeat,
        ("mission", "status"): MissionStatus,
    }
)
"""The message type each (entity, stream) of ``bus.keys.STREAMS`` carries."""


def message_type_for_key(key: str) -> type[Message]:
    """The message type a concrete key carries, e.g. ``RobotState`` for ``pdmp/robot/r1/state``.

    Raises
    ------
    ValueError
        If ``key`` is not a valid key of ``bus.keys``.
    """
    parts = keys.parse_key(key)
    return STREAM_TYPES[(parts.entity, parts.stream)]


# ---------------------------------------------------------------- encode / decode


def _padding(length: int) -> int:
    return -length % ALIGNMENT


def encode(message: Message) -> bytes:
    """Serialize a message to the wire format described in the module docstring.

    Parameters
    ----------
    message : Message
        An instance of one of :data:`MESSAGE_TYPES`; it is validated again (its arrays may
        have been modified since construction).

    Returns
    -------
    bytes
        The payload.

    Raises
    ------
    MessageError
        If the message is not a known type or a field is invalid.
    """
    cls = type(message)
    if MESSAGE_TYPES.get(getattr(cls, "TYPE_NAME", "")) is not cls:
        raise MessageError(f"cannot encode {cls.__name__}: not a message type of bus.schema")
    values = message.__dict__
    key = _encode_key(cls, values)
    if key is not None:
        plan = _ENCODE_PLANS.get(key)
        if plan is not None:
            payload = plan.encode(message, values)
            if payload is not None:
                return payload
    payload = _encode_validated(message)
    key = _encode_key(cls, values)  # of the validated (normalized) fields
    if key is not None:
        _remember(_ENCODE_PLANS, key, _EncodePlan(message, payload))
    return payload


def _encode_validated(message: Message) -> bytes:
    """:func:`encode` the long way: validate everything, then serialize."""
    cls = type(message)
    message.validate()
    arrays = [
        (name, np.ascontiguousarray(array, dtype=ARRAY_DTYPE))
        for name, array in message.arrays().items()
    ]
    scalars = message.scalar_fields()
    shapes = tuple((name, array.shape) for name, array in arrays)
    try:  # a robot's commands and states repeat their metadata: serialize it once
        metadata_bytes = _metadata_bytes(tuple((k, _hashable(v)) for k, v in scalars.items()),
                                         shapes)
    except TypeError:  # a dict or list field (a mission summary): not cacheable
        metadata_bytes = _dump_metadata(scalars, shapes)
    name_bytes = cls.TYPE_NAME.encode("ascii")
    head = (
        _PREFIX.pack(
            MAGIC,
            FORMAT_VERSION,
            cls.TYPE_VERSION,
            message.stamp_s,
            len(name_bytes),
            len(metadata_bytes),
        )
        + name_bytes
        + metadata_bytes
    )
    pieces: list[Any] = [head, bytes(_padding(len(head)))]
    for _, array in arrays:
        pieces.append(array.reshape(-1))  # buffer protocol: one copy, into the join
        pieces.append(bytes(_padding(array.nbytes)))
    return b"".join(pieces)


def _hashable(value: Any) -> Any:
    """A cache key for one metadata value: its type with it (``True`` and ``1`` hash alike but
    serialize differently; so do ``0.0`` and ``-0.0``, hence the sign of floats), lists of
    names as tuples; a dict or other list raises TypeError."""
    if isinstance(value, list):
        if not all(isinstance(item, str) for item in value):
            raise TypeError("not cacheable")
        return ("list", tuple(value))
    hash(value)
    if isinstance(value, float):
        return (type(value).__name__, value, math.copysign(1.0, value))
    return (type(value).__name__, value)


# ---------------------------------------------------------------- fast paths
#
# A robot's states, commands and heartbeats repeat their metadata (type, scalar fields, array
# shapes) message after message; only the stamp and the array values change. The first message
# with given metadata is validated in full; what it proved about the metadata is kept in a plan
# that checks, for the next ones, only what can differ (stamp, arrays' dtype, shape and
# finiteness, Message._contents_valid). Any doubt (a check fails, an unusual type) falls back
# to the full path, which raises the error it always raised. Plans are bounded in number.

_PLAN_LIMIT: Final = 2048
_WIRE_DTYPE: Final = np.dtype(ARRAY_DTYPE)
_SMALL: Final = 64  # arrays of up to this many values are checked in scalar code
_IMMUTABLE: Final = (str, int, float, bool, type(None))
_SCALAR_NAMES: dict[type, tuple[str, ...]] = {}


def _remember(plans: dict, key: Any, plan: Any) -> None:
    if len(plans) >= _PLAN_LIMIT:  # e.g. heartbeats whose detail changes every time
        plans.clear()
    plans[key] = plan


def _scalar_names(cls: type[Message]) -> tuple[str, ...]:
    names = _SCALAR_NAMES.get(cls)
    if names is None:
        names = _SCALAR_NAMES[cls] = cls.scalar_field_names()
    return names


def _encode_key(cls: type[Message], values: dict[str, Any]) -> tuple | None:
    """The metadata of a message as a hashable key, or None when it has no cacheable form (a
    dict field, an array that is not a float64 ndarray, a number of a numpy type)."""
    key: list[Any] = [cls]
    for name in _scalar_names(cls):
        value = values.get(name)
        kind = value.__class__
        if kind is list:
            if not all(item.__class__ is str for item in value):
                return None
            key.append((list, tuple(value)))
        elif kind is float:
            key.append((float, value, math.copysign(1.0, value)))
        elif kind in _IMMUTABLE:
            key.append((kind, value))
        else:
            return None
    for name in cls.ARRAYS:
        array = values.get(name)
        if array.__class__ is not np.ndarray or array.dtype != _WIRE_DTYPE:
            return None
        key.append(array.shape)
    return tuple(key)


class _EncodePlan:
    """Encode messages whose metadata equals that of one validated message."""

    __slots__ = ("stamp_field", "arrays", "type_version", "tail", "name_length",
                 "metadata_length", "contents")

    def __init__(self, message: Message, payload: bytes) -> None:
        cls = type(message)
        _, _, self.type_version, _, self.name_length, self.metadata_length = (
            _PREFIX.unpack_from(payload, 0))
        head_end = _PREFIX.size + self.name_length + self.metadata_length
        self.tail = bytes(payload[_PREFIX.size:head_end + _padding(head_end)])
        self.stamp_field = cls.STAMP_FIELD
        self.arrays = tuple(cls.ARRAYS)
        self.contents = cls._contents_valid is not Message._contents_valid

    def encode(self, message: Message, values: dict[str, Any]) -> bytes | None:
        stamp = values[self.stamp_field]
        if stamp.__class__ is not float or not 0.0 <= stamp < math.inf:
            return None
        pieces = [_PREFIX.pack(MAGIC, FORMAT_VERSION, self.type_version, stamp,
                               self.name_length, self.metadata_length), self.tail]
        for name in self.arrays:
            array = values[name]
            if array.size <= _SMALL:
                if not all(map(math.isfinite, array.ravel().tolist())):
                    return None
            elif not np.isfinite(array).all():
                return None
            pieces.append(array.tobytes())  # float64: a multiple of 8 bytes, no padding
        if self.contents and not message._contents_valid():
            return None
        return b"".join(pieces)


class _DecodePlan:
    """Build messages whose header (all but the stamp) equals that of one validated payload."""

    __slots__ = ("cls", "size", "template", "stamp_field", "start", "count", "unpack",
                 "arrays", "lists", "copies", "contents")

    def __init__(self, message: Message, size: int,
                 spans: list[tuple[str, tuple[int, ...], int]]) -> None:
        cls = type(message)
        template = dict(vars(message))
        self.lists: list[str] = []
        self.copies: list[str] = []
        for name in _scalar_names(cls):
            value = template[name]
            # the plan keeps copies of its own: the message it was made from is a reader's,
            # and a reader may change its message, never the plan
            if isinstance(value, list) and all(item.__class__ is str for item in value):
                self.lists.append(name)
                template[name] = list(value)
            elif isinstance(value, list | dict):
                self.copies.append(name)
                template[name] = copy.deepcopy(value)
            elif value.__class__ not in _IMMUTABLE:
                raise TypeError("not cacheable")
        self.cls = cls
        self.size = size
        self.stamp_field = cls.STAMP_FIELD
        template[cls.STAMP_FIELD] = None
        itemsize = _WIRE_DTYPE.itemsize
        self.start = spans[0][2] if spans else size
        self.arrays = []
        for name, shape, start in spans:
            template[name] = None
            begin = (start - self.start) // itemsize
            self.arrays.append((name, begin, begin + math.prod(shape),
                                None if len(shape) == 1 else shape))
        self.template = template
        self.count = (size - self.start) // itemsize
        self.unpack = (struct.Struct(f"<{self.count}d").unpack_from
                       if 0 < self.count <= _SMALL else None)
        self.contents = cls._contents_valid is not Message._contents_valid

    def build(self, view: memoryview, size: int, stamp: float) -> Message | None:
        if size != self.size or not 0.0 <= stamp < math.inf:
            return None
        values = self.template.copy()
        values[self.stamp_field] = stamp
        if self.arrays:
            if self.unpack is not None:
                if not all(map(math.isfinite, self.unpack(view, self.start))):
                    return None
                section = np.frombuffer(view, ARRAY_DTYPE, self.count, self.start)
            else:
                section = np.frombuffer(view, ARRAY_DTYPE, self.count, self.start)
                if not np.isfinite(section).all():
                    return None
            for name, begin, end, shape in self.arrays:
                part = section[begin:end]
                values[name] = part if shape is None else part.reshape(shape)
        for name in self.lists:
            values[name] = list(values[name])
        for name in self.copies:
            values[name] = copy.deepcopy(values[name])
        message = self.cls.__new__(self.cls)
        message.__dict__.update(values)
        if self.contents and not message._contents_valid():
            return None
        return message


_ENCODE_PLANS: dict[tuple, _EncodePlan] = {}
_DECODE_PLANS: dict[tuple[int, int, int, int, bytes], _DecodePlan] = {}


_INT_LIMIT: Final = 2**63 - 1  # metadata integers are int64, both ways


def _check_ints(value: Any, where: str) -> None:
    """Refuse integers a decoder would refuse (beyond int64), anywhere in a metadata value."""
    if isinstance(value, int) and not isinstance(value, bool):
        if abs(value) > _INT_LIMIT:
            raise MessageError(f"{where}: integer out of range (int64)")
    elif isinstance(value, dict):
        for key, item in value.items():
            _check_ints(item, f"{where}.{key}")
    elif isinstance(value, (list, tuple)):
        for index, item in enumerate(value):
            _check_ints(item, f"{where}[{index}]")


def _dump_metadata(scalars: Mapping[str, Any], shapes: tuple[tuple[str, tuple[int, ...]], ...]
                   ) -> bytes:
    for name, value in scalars.items():
        _check_ints(value, name)
    metadata = {
        "fields": dict(scalars),
        "arrays": [{"name": name, "dtype": ARRAY_DTYPE, "shape": list(shape)}
                   for name, shape in shapes],
    }
    return json.dumps(metadata, allow_nan=False, ensure_ascii=False,
                      separators=(",", ":")).encode("utf-8")


@functools.lru_cache(maxsize=1024)
def _metadata_bytes(scalar_items: tuple[tuple[str, Any], ...],
                    shapes: tuple[tuple[str, tuple[int, ...]], ...]) -> bytes:
    scalars = {name: list(value[1]) if value[0] == "list" else value[1]
               for name, value in scalar_items}
    return _dump_metadata(scalars, shapes)


def _reject_constant(constant: str) -> None:
    raise MessageError(f"metadata: must not contain {constant}")


def _bounded_int(literal: str) -> int:
    # int64, as the encoder enforces; 10**400 used to overflow later, as a float
    if len(literal.lstrip("-")) > 19 or abs(value := int(literal)) > _INT_LIMIT:
        raise MessageError(f"metadata integer {literal[:24]} is out of range (int64)")
    return value


def _parse_metadata(raw: memoryview, type_name: str) -> tuple[dict[str, Any], list[Any]]:
    try:
        metadata = json.loads(bytes(raw).decode("utf-8"), parse_constant=_reject_constant,
                              parse_int=_bounded_int)
    except UnicodeDecodeError as error:
        raise MessageError(f"{type_name} metadata is not UTF-8: {error}") from None
    except json.JSONDecodeError as error:
        raise MessageError(f"{type_name} metadata is not valid JSON: {error}") from None
    except RecursionError:
        raise MessageError(f"{type_name} metadata is nested too deeply") from None
    if not isinstance(metadata, dict) or set(metadata) != {"fields", "arrays"}:
        raise MessageError(
            f"{type_name} metadata: must be an object with exactly 'fields' and 'arrays'"
        )
    if not isinstance(metadata["fields"], dict):
        raise MessageError(f"{type_name} metadata 'fields': must be an object")
    if not isinstance(metadata["arrays"], list):
        raise MessageError(f"{type_name} metadata 'arrays': must be a list")
    return metadata["fields"], metadata["arrays"]


def _array_layout(descriptors: list[Any], cls: type[Message]) -> list[tuple[str, tuple[int, ...]]]:
    """Check the array descriptors against the type's array fields; return (name, shape)."""
    layout = []
    for i, descriptor in enumerate(descriptors):
        if not isinstance(descriptor, dict) or set(descriptor) != {"name", "dtype", "shape"}:
            raise MessageError(
                f"{cls.TYPE_NAME} array descriptor {i}: must have exactly name, dtype, shape"
            )
        name, dtype, shape = descriptor["name"], descriptor["dtype"], descriptor["shape"]
        if name not in cls.ARRAYS:
            raise MessageError(f"{cls.TYPE_NAME} has no array field {name!r}")
        if dtype != ARRAY_DTYPE:
            raise MessageError(
                f"{cls.TYPE_NAME}.{name}: must have dtype {ARRAY_DTYPE!r}, got {dtype!r}"
            )
        if not isinstance(shape, list) or not all(
            isinstance(size, int) and not isinstance(size, bool) and size >= 0 for size in shape
        ):
            raise MessageError(
                f"{cls.TYPE_NAME}.{name} shape: must be a list of ints >= 0, got {shape!r}"
            )
        if len(shape) != len(cls.ARRAYS[name]):
            raise MessageError(
                f"{cls.TYPE_NAME}.{name}: must have {len(cls.ARRAYS[name])} dimensions, "
                f"got shape {tuple(shape)}"
            )
        layout.append((name, tuple(shape)))
    names = [name for name, _ in layout]
    if names != list(cls.ARRAYS):
        raise MessageError(
            f"{cls.TYPE_NAME} arrays: must be {list(cls.ARRAYS)} in this order, got {names}"
        )
    return layout


_Layout = tuple[tuple[str, tuple[int, ...]], ...]


@functools.lru_cache(maxsize=1024)
def _checked_metadata(cls: type[Message], raw: bytes) -> tuple[tuple[tuple[str, Any], ...],
                                                               _Layout]:
    """The metadata's scalar fields and array layout, checked against ``cls``.

    Cached: a robot's states, commands and heartbeats carry the same metadata bytes again and
    again (only the stamp and the arrays change), and parsing them was half of a 100 Hz agent's
    decode time. Invalid metadata raises every time (exceptions are not cached); the cached
    values are never mutated (the message's validation builds new objects from them).
    """
    type_name = cls.TYPE_NAME
    scalar_values, descriptors = _parse_metadata(memoryview(raw), type_name)
    expected_fields = set(cls.scalar_field_names())
    if set(scalar_values) != expected_fields:
        missing = sorted(expected_fields - set(scalar_values))
        extra = sorted(set(scalar_values) - expected_fields)
        raise MessageError(f"{type_name} fields mismatch: missing {missing}, unexpected {extra}")
    layout = _array_layout(descriptors, cls)
    return tuple(scalar_values.items()), tuple(layout)


def decode(payload: bytes | bytearray | memoryview) -> Message:
    """Parse a payload back into its message, validating everything.

    Parameters
    ----------
    payload : bytes or bytearray or memoryview
        One message in the wire format of the module docstring.

    Returns
    -------
    Message
        The message; its arrays are read-only views into ``payload`` (no copy), so keep the
        payload alive as long as the arrays are (they hold a reference to it).

    Raises
    ------
    MessageError
        Bad magic, unsupported format or type version, unknown type, truncated or overlong
        payload, malformed metadata, wrong array names, dtypes or shapes, invalid fields.
    """
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise MessageError(f"payload: must be bytes, got {type(payload).__name__}")
    view = memoryview(payload).cast("B")
    size = len(view)
    if size >= _PREFIX.size:
        magic, format_version, type_version, stamp, name_length, metadata_length = (
            _PREFIX.unpack_from(view, 0))
        # the lengths belong to the key: the same bytes cut elsewhere are another header
        plan_key = (format_version, type_version, name_length, metadata_length,
                    bytes(view[_PREFIX.size:_PREFIX.size + name_length + metadata_length]))
        plan = _DECODE_PLANS.get(plan_key)
        if plan is not None and magic == MAGIC:
            message = plan.build(view, size, stamp)
            if message is not None:
                return message
        message, spans = _decode_validated(view, size)
        try:
            _remember(_DECODE_PLANS, plan_key, _DecodePlan(message, size, spans))
        except TypeError:  # a field of a type the plans do not copy: always the long way
            pass
        return message
    return _decode_validated(view, size)[0]


def _decode_validated(view: memoryview, size: int
                      ) -> tuple[Message, list[tuple[str, tuple[int, ...], int]]]:
    """:func:`decode` the long way: check everything, build (and validate) the message; with
    the (name, shape, offset) of each array."""
    head = bytes(view[: len(MAGIC)])
    if head != MAGIC[: len(head)]:
        raise MessageError(f"bad magic: expected {MAGIC!r}, got {head!r}")
    if size < _PREFIX.size:
        raise MessageError(
            f"truncated payload: {size} bytes, the header alone needs {_PREFIX.size}"
        )
    _, format_version, type_version, stamp, name_length, metadata_length = _PREFIX.unpack_from(
        view, 0
    )
    if format_version != FORMAT_VERSION:
        raise MessageError(
            f"unsupported format version {format_version} (this decoder knows {FORMAT_VERSION})"
        )
    metadata_start = _PREFIX.size + name_length
    head_end = metadata_start + metadata_length
    if size < head_end:
        raise MessageError(f"truncated payload: {size} bytes, the header needs {head_end}")
    try:
        type_name = bytes(view[_PREFIX.size : metadata_start]).decode("ascii")
    except UnicodeDecodeError:
        raise MessageError("message type name is not ASCII") from None
    cls = MESSAGE_TYPES.get(type_name)
    if cls is None:
        raise MessageError(f"unknown message type {type_name!r}; known: {sorted(MESSAGE_TYPES)}")
    if type_version != cls.TYPE_VERSION:
        raise MessageError(
            f"unsupported version {type_version} of message type {type_name} "
            f"(this decoder knows {cls.TYPE_VERSION})"
        )
    scalar_items, layout = _checked_metadata(cls, bytes(view[metadata_start:head_end]))
    # lists and dicts are copied: a reader may change its message, never the cache
    scalar_values = {name: copy.deepcopy(value) if isinstance(value, list | dict) else value
                     for name, value in scalar_items}

    itemsize = np.dtype(ARRAY_DTYPE).itemsize
    offset = head_end + _padding(head_end)
    spans = []
    for name, shape in layout:
        nbytes = math.prod(shape) * itemsize
        spans.append((name, shape, offset))
        offset += nbytes + _padding(nbytes)
    if size < offset:
        raise MessageError(f"truncated payload: {size} bytes, {type_name} needs {offset}")
    if size > offset:
        raise MessageError(f"{size - offset} unexpected trailing bytes after {type_name}")
    arrays = {
        name: np.frombuffer(view, dtype=ARRAY_DTYPE, count=math.prod(shape), offset=start).reshape(
            shape
        )
        for name, shape, start in spans
    }
    try:
        return cls(**{cls.STAMP_FIELD: stamp}, **scalar_values, **arrays), spans
    except MessageError:
        raise
    except (TypeError, ValueError, OverflowError, RecursionError) as error:
        raise MessageError(f"{type_name} could not be built: {error}") from None
