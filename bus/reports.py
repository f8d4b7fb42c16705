"""Typed reports carried inside messages: what one process tells another beyond the schema's
own fields.

Three payloads travel inside :mod:`bus.schema` messages and are read by other processes (the
launcher's run report, the run summary):

- :class:`MissionReport`: the planner's ``MissionStatus.summary`` on ``mission/<id>/status``;
- :class:`PhysicsReport`: the ``report`` field of the sim's ``PhysicsStatus`` on
  ``sim/world/physics``, checked by the message itself on construction and so on decode;
- :class:`AgentDetail`: an agent's ``Heartbeat.detail`` (a JSON text) on
  ``robot/<id>/heartbeat``.

The summary stays a JSON dict and the detail a JSON string (same message versions); a writer
builds the dataclass and sends :meth:`to_dict` (``to_json`` for the detail); a reader parses
with ``from_dict(data, source)``, which checks
every field (type, finiteness of numbers) and raises :class:`bus.schema.MessageError` naming
the source and the field. A key missing from the data takes the field's default (older
recordings lack newer keys); unknown keys are kept, in order, in ``extra`` (adapters add
scenario-specific numbers) and written back by :meth:`to_dict` after the declared fields.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar, Final, TypeVar

import numpy as np

from bus.validation import MessageError, str_keyed
from bus.validation import canonical_json as _canonical_json
from bus.validation import real as _real

__all__ = [
    "MissionReport",
    "PhysicsReport",
    "PayloadReport",
    "ClothReport",
    "AgentDetail",
    "DriverDetail",
    "DriverEvent",
]

_Report = TypeVar("_Report", bound="_Typed")
_Check = Callable[[Any, str], Any]


# ---------------------------------------------------------------- value checks


def _type_name(value: Any) -> str:
    return type(value).__name__


_float = _real
"""A finite number (an int is taken as a float); not a bool."""


def _int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise MessageError(f"{name}: must be an int, got {_type_name(value)}")
    return int(value)


def _bool(value: Any, name: str) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise MessageError(f"{name}: must be a bool, got {_type_name(value)}")
    return bool(value)


def _str(value: Any, name: str) -> str:
    if not isinstance(value, str):
        raise MessageError(f"{name}: must be a str, got {_type_name(value)}")
    return value


def _optional(check: _Check) -> _Check:
    def optional(value: Any, name: str) -> Any:
        return None if value is None else check(value, name)

    return optional


def _list_of(check: _Check) -> _Check:
    def items(value: Any, name: str) -> list[Any]:
        if not isinstance(value, list | tuple):
            raise MessageError(f"{name}: must be a list, got {_type_name(value)}")
        return [check(item, f"{name}[{index}]") for index, item in enumerate(value)]

    return items


def _dict_of(check: _Check) -> _Check:
    def entries(value: Any, name: str) -> dict[str, Any]:
        return str_keyed(value, name, check)

    return entries


def _json(value: Any, name: str) -> Any:
    """Any JSON value (str keys, finite numbers): free-form content nobody reads field by field."""
    return _canonical_json(value, name)


def _measure(value: Any, name: str) -> float | bool | None:
    """One number of an evaluation: a finite float, a bool or None."""
    if value is None or isinstance(value, bool | np.bool_):
        return None if value is None else bool(value)
    return _float(value, name)


def _evaluation(value: Any, name: str) -> dict[str, float | bool | None]:
    result = _dict_of(_measure)(value, name)
    if "success" in result and not (result["success"] is None
                                    or isinstance(result["success"], bool)):
        raise MessageError(f"{name}['success']: must be a bool or None, got "
                           f"{_type_name(result['success'])}")
    return result


def _pair(value: Any, name: str) -> list[str]:
    pair = _list_of(_str)(value, name)
    if len(pair) != 2:
        raise MessageError(f"{name}: must hold 2 names, got {len(pair)}")
    return pair


def _vector3(value: Any, name: str) -> list[float]:
    vector = _list_of(_float)(value, name)
    if len(vector) != 3:
        raise MessageError(f"{name}: must hold 3 numbers, got {len(vector)}")
    return vector


def _nested(cls: type[_Typed]) -> _Check:
    def nested(value: Any, name: str) -> Any:
        return cls.from_dict(value, name)

    return nested


def _spec(check: _Check, default: Any = MISSING, *, factory: Any = MISSING,
          omit: tuple[Any, ...] = ()) -> Any:
    """A report field: its check, its default, and the values (``None``, ``{}``) for which
    :meth:`to_dict` leaves it out (as the writer did before the report was typed)."""
    metadata = {"check": check, "omit": omit}
    if factory is not MISSING:
        return field(default_factory=factory, metadata=metadata)
    return field(default=default, metadata=metadata)


def _plain(value: Any) -> Any:
    """The JSON-able form of a field's value."""
    if isinstance(value, _Typed):
        return value.to_dict()
    if isinstance(value, Mapping):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    return value


@functools.cache
def _declared(cls: type) -> tuple[tuple[str, bool, bool], ...]:
    """``(name, omit None, omit {})`` of a report class's declared fields, in order (an agent
    sends its detail ten times a second: ``dataclasses.fields`` is not cached)."""
    return tuple((spec.name, None in spec.metadata["omit"], {} in spec.metadata["omit"])
                 for spec in fields(cls) if spec.name != "extra")


@functools.cache
def _defaults(cls: type) -> dict[str, Any]:
    """The defaults of a report class's declared fields (all have one but ``extra``)."""
    return {spec.name: spec.default for spec in fields(cls) if spec.name != "extra"}


_PLAIN: Final = (str, int, float, type(None))
_COMPACT_JSON = json.JSONEncoder(separators=(",", ":")).encode  # json.dumps(.., separators)


class _Typed:
    """``to_dict`` / ``from_dict`` of a frozen report dataclass (fields made with :func:`_spec`
    and a last field ``extra``)."""

    SOURCE: ClassVar[str] = "report"

    @classmethod
    def from_dict(cls: type[_Report], data: Any, source: str | None = None) -> _Report:
        """Parse and check ``data``; a missing key takes the field's default, unknown keys go
        to ``extra``.

        Raises
        ------
        bus.schema.MessageError
            ``data`` is not a dict, or a field has the wrong type or a non-finite number; the
            text names ``source`` and the field.
        """
        source = cls.SOURCE if source is None else source
        if not isinstance(data, Mapping):
            raise MessageError(f"{source}: must be a dict, got {_type_name(data)}")
        values: dict[str, Any] = {}
        declared = set()
        for spec in fields(cls):  # type: ignore[arg-type]
            if spec.name == "extra":
                continue
            declared.add(spec.name)
            if spec.name in data:
                values[spec.name] = spec.metadata["check"](data[spec.name],
                                                           f"{source}.{spec.name}")
        extra = {}
        for key, value in data.items():
            if not isinstance(key, str):
                raise MessageError(f"{source}: must have str keys, got {key!r}")
            if key not in declared:
                extra[key] = _json(value, f"{source}.{key}")
        return cls(**values, extra=extra)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-able dict sent on the wire: declared fields in order, then ``extra``."""
        result: dict[str, Any] = {}
        for name, omit_none, omit_empty in _declared(type(self)):
            value = getattr(self, name)
            if (omit_none and value is None) or (omit_empty and value == {}):
                continue
            result[name] = _plain(value)
        for key, value in self.extra.items():  # type: ignore[attr-defined]
            result.setdefault(key, _plain(value))
        return result


# ---------------------------------------------------------------- the planner's mission


@dataclass(frozen=True)
class MissionReport(_Typed):
    """The planner's mission status summary (``MissionStatus.summary`` on
    ``mission/<id>/status``), written by :meth:`planner.missions.MissionExecutive.summary`.

    Attributes
    ----------
    stack : str
        Name of the stack file the run was launched from ("" if unknown).
    mission : str
        Name of the mission adapter.
    state : str
        The executive's state: waiting, running, settling, succeeded, failed or unsafe.
    reason : str
        Why it is in that state (for humans).
    plan_id : int
        Id of the current plan (-1 before the first).
    replans : int
        Plans made after the first.
    resumed : bool
        Whether the mission resumed along the plan (restart or divergence) at least once.
    recoveries : int or None
        Resumptions after the robots diverged from the plan (None, and left out, in older
        recordings).
    phase : str or None
        Name of the current phase (None before the first plan).
    index : int
        Index of the current phase in ``sequence`` (-1 before the first plan).
    sequence : list of str
        Phase names of the current plan, in order.
    mission_time_s : float
        Mission time ``tau`` now [s].
    plan_duration_s : float or None
        Duration of the current plan [s, mission time] (None before the first).
    plan_safe : bool or None
        Whether the adapter judged the current plan safe (None before the first).
    obstacles_known : int
        Obstacles the plan takes into account.
    goal_error_m : float or None
        Distance of the object (or robot) from the plan's final sample at the last settle
        check [m] (None before the plan's end).
    plan_info : dict or None
        The adapter's free-form facts about the plan (JSON; not read field by field; left out
        before the first plan).
    evaluation : dict of str to (float, bool or None)
        The adapter's evaluation of the flown path at the mission's end (``evaluate_path``:
        clearances and deviations [m], flags); its optional ``success`` (bool or None) says
        whether the flown motion passed; empty (and left out) until the end.
    fallbacks : int or None
        Fallback plans flown (the adapter's fallback from where the robots held, after a plan
        failed the planner's own check); None (left out) when the mission has no fallback.
    tracking_error_m : dict of str to float or None
        Per robot, the largest distance [m, world frame W; x, y and z if the robot has z] of
        its position, as the world reports it, from its flying trajectory's reference at the
        state's stamp, while the mission runs: the world's view of how closely each robot
        followed its plan, whatever its own estimate said. None (left out) before the first
        measurement and in older recordings.
    extra : dict
        Keys the reader does not know (e.g. ``dropped`` of the planner's own report).
    """

    SOURCE: ClassVar[str] = "MissionStatus.summary"

    stack: str = _spec(_str, "")
    mission: str = _spec(_str, "")
    state: str = _spec(_str, "")
    reason: str = _spec(_str, "")
    plan_id: int = _spec(_int, -1)
    replans: int = _spec(_int, 0)
    resumed: bool = _spec(_bool, False)
    recoveries: int | None = _spec(_optional(_int), None, omit=(None,))
    phase: str | None = _spec(_optional(_str), None)
    index: int = _spec(_int, -1)
    sequence: list[str] = _spec(_list_of(_str), factory=list)
    mission_time_s: float = _spec(_float, 0.0)
    plan_duration_s: float | None = _spec(_optional(_float), None)
    plan_safe: bool | None = _spec(_optional(_bool), None)
    obstacles_known: int = _spec(_int, 0)
    goal_error_m: float | None = _spec(_optional(_float), None)
    plan_info: dict[str, Any] | None = _spec(_optional(_dict_of(_json)), None, omit=(None,))
    evaluation: dict[str, float | bool | None] = _spec(_evaluation, factory=dict, omit=({},))
    fallbacks: int | None = _spec(_optional(_int), None, omit=(None,))
    tracking_error_m: dict[str, float] | None = _spec(_optional(_dict_of(_float)), None,
                                                      omit=(None,))
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def evaluation_passed(self) -> bool:
        """False only if the evaluation says ``success: false`` (no evaluation passes)."""
        return self.evaluation.get("success") is not False


# ---------------------------------------------------------------- the sim's physics


@dataclass(frozen=True)
class PayloadReport(_Typed):
    """One carried bar of the physics report.

    Attributes
    ----------
    position_m : list of 3 float
        Its position in the world frame W [m].
    held_by : list of str
        Robots holding it, sorted.
    max_grasp_gap_m : float or None
        Largest distance between a grasp point and its holder's gripper so far [m].
    extra : dict
        Keys the reader does not know.
    """

    SOURCE: ClassVar[str] = "payload"

    position_m: list[float] = _spec(_vector3, factory=lambda: [0.0, 0.0, 0.0])
    held_by: list[str] = _spec(_list_of(_str), factory=list)
    max_grasp_gap_m: float | None = _spec(_optional(_float), None)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ClothReport(_Typed):
    """One cloth of the physics report.

    Attributes
    ----------
    held_by : list of str
        Robots holding it, sorted.
    held_length_m : float or None
        Strip length between the two pinch points [m] (None unless both ends are held).
    max_held_stretch_m : float or None
        Largest length excess while held by both ends [m] (None if never held by both).
    on_hanger : bool
        Whether it touches a hanger now (hung).
    extra : dict
        Keys the reader does not know.
    """

    SOURCE: ClassVar[str] = "cloth"

    held_by: list[str] = _spec(_list_of(_str), factory=list)
    held_length_m: float | None = _spec(_optional(_float), None)
    max_held_stretch_m: float | None = _spec(_optional(_float), None)
    on_hanger: bool = _spec(_bool, False)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PhysicsReport(_Typed):
    """The sim's physics report (``PhysicsStatus.report`` on ``sim/world/physics``),
    written by :meth:`sim.node.SimNode.report`: routinely while the mission runs and once at
    its end (state not ``running``).

    Attributes
    ----------
    state : str
        The report's mission state (``running`` until the final report).
    collision_free : bool
        No contact between a robot or payload and an obstacle (or another robot) was seen.
    contacts : int
        Contacts seen (every physics check counts each touching pair).
    contact_pairs : dict of str to float
        ``"body_a|body_b"`` -> sim time of its first contact [s].
    min_clearance_m : float or None
        Smallest clearance between robots or payloads and obstacles seen [m] (None before the
        first measurement).
    min_clearance_pair : list of 2 str or None
        The bodies of that clearance.
    max_cloth_stretch : float or None
        Largest relative stretch of any cloth seen [-] (None without cloth).
    cloth : dict of str to ClothReport
        Every cloth payload, by name.
    payloads : dict of str to PayloadReport
        Every carried bar, by name.
    sim_time_s : float
        Sim time of the report [s].
    steps : int
        Control steps simulated.
    wall_time_s : float
        Wall time since the sim's start [s].
    real_time_factor : float or None
        ``sim_time_s / wall_time_s`` [-] (None at wall time 0).
    lockstep : bool
        Whether the sim ran in lockstep with the planner and agents.
    speed : float or None
        Requested real-time factor (None in lockstep).
    paused_wall_s : float
        Wall time the world stood still waiting for the planner or agents [s].
    absences : dict of str to int
        Node -> times it was found absent (lockstep).
    watchdog_holds : dict of str to int
        Robot -> times the command watchdog held it.
    command_errors : int
        Commands refused as malformed or for the wrong robot.
    endpoints : dict of str to dict
        Robot -> its protocol endpoint's free-form status (JSON: mode, armed, counters).
    dropped : int
        Malformed messages the sim's bus dropped.
    mission_state : str or None
        Terminal state of the planner's mission seen by the sim (None while it runs).
    extra : dict
        Keys the reader does not know.
    """

    SOURCE: ClassVar[str] = "physics report"

    state: str = _spec(_str, "")
    collision_free: bool = _spec(_bool, False)
    contacts: int = _spec(_int, 0)
    contact_pairs: dict[str, float] = _spec(_dict_of(_float), factory=dict)
    min_clearance_m: float | None = _spec(_optional(_float), None)
    min_clearance_pair: list[str] | None = _spec(_optional(_pair), None)
    max_cloth_stretch: float | None = _spec(_optional(_float), None)
    cloth: dict[str, ClothReport] = _spec(_dict_of(_nested(ClothReport)), factory=dict)
    payloads: dict[str, PayloadReport] = _spec(_dict_of(_nested(PayloadReport)), factory=dict)
    sim_time_s: float = _spec(_float, 0.0)
    steps: int = _spec(_int, 0)
    wall_time_s: float = _spec(_float, 0.0)
    real_time_factor: float | None = _spec(_optional(_float), None)
    lockstep: bool = _spec(_bool, False)
    speed: float | None = _spec(_optional(_float), None)
    paused_wall_s: float = _spec(_float, 0.0)
    absences: dict[str, int] = _spec(_dict_of(_int), factory=dict)
    watchdog_holds: dict[str, int] = _spec(_dict_of(_int), factory=dict)
    command_errors: int = _spec(_int, 0)
    endpoints: dict[str, dict[str, Any]] = _spec(_dict_of(_dict_of(_json)), factory=dict)
    dropped: int = _spec(_int, 0)
    mission_state: str | None = _spec(_optional(_str), None)
    extra: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------- the agents' heartbeats


@dataclass(frozen=True)
class DriverEvent(_Typed):
    """One event of a robot driver (link lost, refused, landed, ...).

    Attributes
    ----------
    kind : str
        ``link_lost``, ``link_restored``, ``refused``, ``offboard_lost``, ``disarmed``,
        ``hold``, ``land``, ``stall``, ``motors_disabled`` or ``unknown``.
    reason : str
        The driver's text.
    stamp : float
        Stack-clock time of the event [s].
    extra : dict
        Keys the reader does not know.
    """

    SOURCE: ClassVar[str] = "driver event"

    kind: str = _spec(_str, "unknown")
    reason: str = _spec(_str, "")
    stamp: float = _spec(_float, 0.0)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DriverDetail(_Typed):
    """What a driven agent's heartbeat says about its robot driver (PX4 or Pioneer).

    Attributes
    ----------
    name : str
        Driver name: ``px4`` or ``pioneer``.
    url : str or None
        Where it connects.
    link_ok : bool
        Whether its telemetry link is up.
    events : dict of str to int
        Event kind -> count so far.
    last_event : DriverEvent or None
        The newest event.
    failsafe_landing : bool
        Whether a PX4 failsafe landing was commanded.
    finished : str or None
        How the driver finished after the mission (None while it runs).
    mode : str or None
        PX4 flight mode (left out for a Pioneer).
    armed : bool or None
        PX4 armed (left out for a Pioneer).
    extra : dict
        Keys the reader does not know.
    """

    SOURCE: ClassVar[str] = "driver"

    name: str = _spec(_str, "")
    url: str | None = _spec(_optional(_str), None)
    link_ok: bool = _spec(_bool, False)
    events: dict[str, int] = _spec(_dict_of(_int), factory=dict)
    last_event: DriverEvent | None = _spec(_optional(_nested(DriverEvent)), None)
    failsafe_landing: bool = _spec(_bool, False)
    finished: str | None = _spec(_optional(_str), None)
    mode: str | None = _spec(_optional(_str), None, omit=(None,))
    armed: bool | None = _spec(_optional(_bool), None, omit=(None,))
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class AgentDetail(_Typed):
    """An agent's ``Heartbeat.detail`` (compact JSON), written by
    :meth:`agents.agent.Agent.heartbeat`, the agent node (a ``stale`` heartbeat carries only
    ``reason``) and the driven agent (``driver``, ``driver_event``; both left out of the JSON
    when None).

    Attributes
    ----------
    reason : str
        Why the agent is in its status (for humans).
    plan_id : int or None
        Id of the trajectory it follows.
    plan_stamp : float or None
        Stamp of that trajectory [s].
    phase : str or None
        Phase of that trajectory.
    tracking_error_m : float or None
        Current position tracking error [m].
    max_tracking_error_m : float or None
        Largest tracking error so far [m].
    hold_since_s : float or None
        Stack-clock time since which it holds [s].
    rejected : int or None
        Trajectories it refused.
    future_stamps : int or None
        States stamped ahead of the clock it saw.
    stamp_jumps : int or None
        States (or clock ticks) refused because their stamp jumped (back, or ahead by more
        than the agent's ``max_stamp_jump_s``).
    dropped : int or None
        Malformed messages its bus dropped.
    driver : DriverDetail or None
        Its robot driver's state (driven agents only).
    driver_event : DriverEvent or None
        The event this heartbeat announces (driven agents only).
    extra : dict
        Keys the reader does not know.
    """

    SOURCE: ClassVar[str] = "Heartbeat.detail"

    reason: str = _spec(_str, "")
    plan_id: int | None = _spec(_optional(_int), None)
    plan_stamp: float | None = _spec(_optional(_float), None)
    phase: str | None = _spec(_optional(_str), None)
    tracking_error_m: float | None = _spec(_optional(_float), None)
    max_tracking_error_m: float | None = _spec(_optional(_float), None)
    hold_since_s: float | None = _spec(_optional(_float), None)
    rejected: int | None = _spec(_optional(_int), None)
    future_stamps: int | None = _spec(_optional(_int), None)
    stamp_jumps: int | None = _spec(_optional(_int), None)
    dropped: int | None = _spec(_optional(_int), None)
    driver: DriverDetail | None = _spec(_optional(_nested(DriverDetail)), None, omit=(None,))
    driver_event: DriverEvent | None = _spec(_optional(_nested(DriverEvent)), None, omit=(None,))
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        """The compact JSON text sent as ``Heartbeat.detail``."""
        return json.dumps(self.to_dict(), separators=(",", ":"))

    @classmethod
    def json_of(cls, **values: str | int | float | None) -> str:
        """``AgentDetail(**values).to_json()``, the same text, without building the detail
        when every value is a plain str, int, float or None (an agent sends one ten times a
        second; building it costs about 180 us of CPU on a cold cache, the text alone 11).

        Raises
        ------
        TypeError
            A name that is not a field (as the constructor).
        """
        names = _defaults(cls)
        if not values.keys() <= names.keys():
            unknown = sorted(set(values) - set(names))
            raise TypeError(f"AgentDetail.json_of: unknown fields {unknown}")
        result: dict[str, Any] = {}
        for name, omit_none, _ in _declared(cls):
            value = values[name] if name in values else names[name]
            if value.__class__ not in _PLAIN:
                return cls(**values).to_json()  # nested or numpy values: the long way
            if not (omit_none and value is None):
                result[name] = value
        return _COMPACT_JSON(result)

    @classmethod
    def from_json(cls, text: str, source: str | None = None) -> AgentDetail:
        """Parse a ``Heartbeat.detail``: empty text is an empty detail.

        Raises
        ------
        bus.schema.MessageError
            Not JSON, not an object, or a field of the wrong type (named).
        """
        source = cls.SOURCE if source is None else source
        if not text:
            return cls()
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as error:
            raise MessageError(f"{source} is not JSON: {error}") from None
        return cls.from_dict(data, source)
