"""The typed messages of the bus: frozen dataclasses that validate every field.

Message types (type version 1 each)
-----------------------------------
``Clock``, ``Obstacles``, ``RobotState``, ``Trajectory``, ``Command``, ``Heartbeat``, ``Phase``,
``MissionStatus``, ``PhysicsStatus``: frozen dataclasses that validate every field on
construction, on :func:`~bus.codec.encode` and on :func:`~bus.codec.decode` (which constructs).
Positions and velocities are in the world frame W (z up) in SI units; quaternions are
``[x, y, z, w]`` and rotate the body frame B into W. Arrays of decoded messages are read-only
views into the payload.

A field at fault raises :class:`~bus.validation.MessageError` (a ``ValueError``) naming it.
:data:`MESSAGE_TYPES` names every type by its wire name, :data:`STREAM_TYPES` says which one
each stream of :mod:`bus.keys` carries. The byte layout is :mod:`bus.codec`'s; both are used
through the facade :mod:`bus.schema`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any, ClassVar, Final

import numpy as np

from bus import keys
from bus.reports import MissionReport, PhysicsReport
from bus.validation import MessageError, canonical_json, real

__all__ = [
    "COMMAND_KINDS",
    "HEARTBEAT_STATUSES",
    "MISSION_STATES",
    "QUATERNION_NORM_TOLERANCE",
    "Message",
    "Clock",
    "Obstacles",
    "RobotState",
    "Trajectory",
    "Command",
    "Heartbeat",
    "Phase",
    "MissionStatus",
    "PhysicsStatus",
    "MESSAGE_TYPES",
    "STREAM_TYPES",
    "message_type_for_key",
]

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


def _unit_norm(quaternion_xyzw: Sequence[float]) -> bool:
    """Whether 4 floats have unit norm within QUATERNION_NORM_TOLERANCE (the arithmetic of
    :func:`_norm`)."""
    return abs(math.hypot(*quaternion_xyzw) - 1.0) <= QUATERNION_NORM_TOLERANCE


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


@functools.cache
def _scalar_field_names(cls: type[Message]) -> tuple[str, ...]:
    # per class, once: dataclasses.fields is not cached, and every new heartbeat detail is
    # encoded the long way
    return tuple(
        f.name for f in fields(cls) if f.name != cls.STAMP_FIELD and f.name not in cls.ARRAYS
    )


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

        :func:`~bus.codec.encode` and :func:`~bus.codec.decode` validate a message in full the
        first time they meet its metadata (scalar fields and array shapes) and, for later
        messages with the same metadata, check only what can differ: the stamp, the arrays'
        dtype, shape and finiteness, and this (default: nothing more). A type whose
        :meth:`validate` reads array values must override it, with the same arithmetic.
        """
        return True

    @classmethod
    def _flat_contents_valid(cls, values: tuple[float, ...]) -> bool:
        """:meth:`_contents_valid` on the array values as floats in wire order (every array
        flattened, one after the other; :func:`bus.codec.decode_flat`), with the same
        arithmetic."""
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
        return _scalar_field_names(cls)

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
        return _unit_norm(self.quaternion_xyzw.tolist())

    @classmethod
    def _flat_contents_valid(cls, values: tuple[float, ...]) -> bool:
        return _unit_norm(values[3:7])  # position_m is values[0:3] (ARRAYS' order)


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
        :func:`~bus.codec.decode` (a wrong type names the field); keys it does not declare pass
        as they are. Readers take it typed with ``MissionReport.from_dict(summary)``.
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
    typed field: its every sub-field is checked on construction, so on :func:`~bus.codec.decode`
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
