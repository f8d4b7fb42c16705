"""Every Zenoh key expression of the stack, declared in one place.

A key has exactly four chunks::

    <namespace>/<entity>/<entity_id>/<stream>

``namespace`` separates independent stacks sharing one Zenoh network (default ``pdmp``),
``entity`` is the kind of thing that publishes (``sim``, ``robot``, ``planner``, ``mission``),
``entity_id`` names one of them (``world``, ``r1``, ``main``) and ``stream`` says what flows.
Only the (entity, stream) pairs listed in :data:`STREAMS` exist:

==========  ====================  ===================================================
entity      streams               carried by (``bus.schema``)
==========  ====================  ===================================================
sim         clock, obstacles,     ``Clock``, ``Obstacles``, ``PhysicsStatus`` (the
            physics               physics report; entity id ``world``)
robot       state, trajectory,    ``RobotState`` (ground truth, mocap-like),
            command, heartbeat    ``Trajectory`` (from the planner), ``Command``
                                  (set-point to a driver), ``Heartbeat`` (agent)
planner     phase, heartbeat      ``Phase``, ``Heartbeat``
mission     status                ``MissionStatus``
==========  ====================  ===================================================

Every chunk is validated: non-empty, and free of ``/`` (chunk separator) and of the Zenoh
wildcard and verbatim characters ``*``, ``$``, ``#``, ``?``. Use :func:`wildcard` to subscribe
to one stream of every entity (``pdmp/robot/*/state``) and :func:`everything` for ``pdmp/**``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

DEFAULT_NAMESPACE: Final = "pdmp"
"""Namespace used when none is given."""

SIM_WORLD_ID: Final = "world"
"""Entity id of the (single) simulated world."""

STREAMS: Final[dict[str, tuple[str, ...]]] = {
    "sim": ("clock", "obstacles", "physics"),
    "robot": ("state", "trajectory", "command", "heartbeat"),
    "planner": ("phase", "heartbeat"),
    "mission": ("status",),
}
"""The streams each entity kind may publish."""

KEY_TYPES: Final[dict[str, str]] = {
    "clock": "Clock",
    "obstacles": "Obstacles",
    "physics": "PhysicsStatus",
    "state": "RobotState",
    "trajectory": "Trajectory",
    "command": "Command",
    "heartbeat": "Heartbeat",
    "phase": "Phase",
    "status": "MissionStatus",
}
"""The ``bus.schema`` message class carried by each stream (whatever the entity): the one
statement of which type travels on which key (``docs/wire.md`` is generated from it)."""

_FORBIDDEN_CHARACTERS: Final = frozenset("/*$#?")


@dataclass(frozen=True)
class KeyParts:
    """The four chunks of a concrete key.

    Attributes
    ----------
    namespace : str
        Stack namespace, e.g. ``"pdmp"``.
    entity : str
        Entity kind, one of :data:`STREAMS`.
    entity_id : str
        Identifier of one entity, e.g. ``"r1"``.
    stream : str
        Stream name, one of ``STREAMS[entity]``.
    """

    namespace: str
    entity: str
    entity_id: str
    stream: str

    def __str__(self) -> str:
        return f"{self.namespace}/{self.entity}/{self.entity_id}/{self.stream}"


def validate_part(value: str, field: str) -> str:
    """Check one key chunk (or an identifier that will become one).

    Parameters
    ----------
    value : str
        The chunk, e.g. a robot id.
    field : str
        Name used in the error message, e.g. ``"robot_id"``.

    Returns
    -------
    str
        ``value`` unchanged.

    Raises
    ------
    ValueError
        If ``value`` is not a string, is empty, has surrounding whitespace, or contains one of
        ``/ * $ # ?``.
    """
    if not isinstance(value, str):
        raise ValueError(f"{field}: must be a str, got {type(value).__name__}")
    if value in _VALID_PARTS:  # robot ids repeat in every message: check each once
        return value
    _check_part(value, field)
    if len(_VALID_PARTS) < 4096:
        _VALID_PARTS.add(value)
    return value


_VALID_PARTS: set[str] = set()
"""Key chunks already found valid (a bounded cache of :func:`validate_part`)."""


def _check_part(value: str, field: str) -> None:
    if not value:
        raise ValueError(f"{field}: must not be empty")
    if value != value.strip():
        raise ValueError(f"{field}: must not start or end with whitespace, got {value!r}")
    bad = sorted(set(value) & _FORBIDDEN_CHARACTERS)
    if bad:
        raise ValueError(f"{field}: must not contain {' '.join(repr(c) for c in bad)}, "
                         f"got {value!r}")


def _validate_entity_stream(entity: str, stream: str) -> None:
    validate_part(entity, "entity")
    validate_part(stream, "stream")
    if entity not in STREAMS:
        raise ValueError(f"entity {entity!r} is unknown; known entities: {sorted(STREAMS)}")
    if stream not in STREAMS[entity]:
        raise ValueError(
            f"stream {stream!r} is unknown for entity {entity!r}; known: {list(STREAMS[entity])}"
        )


def build_key(entity: str, entity_id: str, stream: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Build a concrete key ``<namespace>/<entity>/<entity_id>/<stream>``.

    Parameters
    ----------
    entity : str
        Entity kind, one of :data:`STREAMS`.
    entity_id : str
        Identifier of the entity.
    stream : str
        One of ``STREAMS[entity]``.
    namespace : str
        Stack namespace.

    Returns
    -------
    str
        The key.

    Raises
    ------
    ValueError
        If a chunk is invalid or the (entity, stream) pair does not exist.
    """
    validate_part(namespace, "namespace")
    _validate_entity_stream(entity, stream)
    validate_part(entity_id, "entity_id")
    return f"{namespace}/{entity}/{entity_id}/{stream}"


def parse_key(key: str) -> KeyParts:
    """Split a concrete key back into its chunks, validating each.

    Parameters
    ----------
    key : str
        A key built by :func:`build_key`, e.g. ``"pdmp/robot/r1/state"``.

    Returns
    -------
    KeyParts
        The four chunks.

    Raises
    ------
    ValueError
        If ``key`` does not have exactly four valid chunks or names an unknown stream.
    """
    if not isinstance(key, str):
        raise ValueError(f"key: must be a str, got {type(key).__name__}")
    chunks = key.split("/")
    if len(chunks) != 4:
        raise ValueError(
            f"key: must have 4 chunks <namespace>/<entity>/<id>/<stream>, got {key!r} "
            f"({len(chunks)})"
        )
    namespace, entity, entity_id, stream = chunks
    build_key(entity, entity_id, stream, namespace)
    return KeyParts(namespace, entity, entity_id, stream)


def wildcard(entity: str, stream: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Key expression matching one stream of every entity of a kind.

    Parameters
    ----------
    entity : str
        Entity kind, e.g. ``"robot"``.
    stream : str
        Stream name, e.g. ``"state"``.
    namespace : str
        Stack namespace.

    Returns
    -------
    str
        E.g. ``"pdmp/robot/*/state"``.
    """
    validate_part(namespace, "namespace")
    _validate_entity_stream(entity, stream)
    return f"{namespace}/{entity}/*/{stream}"


def entity_streams(entity: str, entity_id: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Key expression matching every stream of one entity, e.g. ``"pdmp/robot/r1/*"``."""
    validate_part(namespace, "namespace")
    validate_part(entity, "entity")
    if entity not in STREAMS:
        raise ValueError(f"entity {entity!r} is unknown; known entities: {sorted(STREAMS)}")
    validate_part(entity_id, "entity_id")
    return f"{namespace}/{entity}/{entity_id}/*"


def everything(namespace: str = DEFAULT_NAMESPACE) -> str:
    """Key expression matching every key of a namespace, e.g. ``"pdmp/**"`` (for recorders)."""
    validate_part(namespace, "namespace")
    return f"{namespace}/**"


# One function per stream, so that no process spells a key by hand.


def clock(namespace: str = DEFAULT_NAMESPACE) -> str:
    """Simulation clock: ``<ns>/sim/world/clock``."""
    return build_key("sim", SIM_WORLD_ID, "clock", namespace)


def obstacles(namespace: str = DEFAULT_NAMESPACE) -> str:
    """Environment observations: ``<ns>/sim/world/obstacles``."""
    return build_key("sim", SIM_WORLD_ID, "obstacles", namespace)


def physics(namespace: str = DEFAULT_NAMESPACE) -> str:
    """``<ns>/sim/world/physics``: the sim's physics report (contacts, clearances, payloads)."""
    return build_key("sim", SIM_WORLD_ID, "physics", namespace)


def robot_state(robot_id: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Ground-truth (motion-capture-like) state of one robot: ``<ns>/robot/<id>/state``."""
    return build_key("robot", robot_id, "state", namespace)


def robot_trajectory(robot_id: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Trajectory the planner sends to one robot: ``<ns>/robot/<id>/trajectory``."""
    return build_key("robot", robot_id, "trajectory", namespace)


def robot_command(robot_id: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Set-point an agent sends to its driver: ``<ns>/robot/<id>/command``."""
    return build_key("robot", robot_id, "command", namespace)


def robot_heartbeat(robot_id: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Heartbeat and status of one robot's agent: ``<ns>/robot/<id>/heartbeat``."""
    return build_key("robot", robot_id, "heartbeat", namespace)


def planner_phase(planner_id: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Current phase of a planner: ``<ns>/planner/<id>/phase``."""
    return build_key("planner", planner_id, "phase", namespace)


def planner_heartbeat(planner_id: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Heartbeat of a planner: ``<ns>/planner/<id>/heartbeat``."""
    return build_key("planner", planner_id, "heartbeat", namespace)


def mission_status(mission_id: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Mission control and status: ``<ns>/mission/<id>/status``."""
    return build_key("mission", mission_id, "status", namespace)
