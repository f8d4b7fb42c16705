"""The wire API of the stack in one import: the typed messages and their binary codec.

A deliberate facade: every process writes ``from bus import schema`` and uses
``schema.encode`` / ``schema.decode``, ``schema.RobotState`` and the other message types,
``schema.MESSAGE_TYPES`` and ``schema.MessageError``. The code lives in two modules, one per
idea, and neither imports this one:

- :mod:`bus.messages`: the message types (frozen dataclasses that validate every field on
  construction), :data:`MESSAGE_TYPES`, :data:`STREAM_TYPES` and :func:`message_type_for_key`;
- :mod:`bus.codec`: the versioned binary format (its byte layout is documented there),
  :func:`encode` and :func:`decode` with their cached fast paths; it imports the types.

Every failure raises :class:`MessageError` (a ``ValueError``, from :mod:`bus.validation`).
"""

from __future__ import annotations

from bus.codec import (
    ALIGNMENT,
    ARRAY_DTYPE,
    FORMAT_VERSION,
    MAGIC,
    MESSAGE_ENCODING,
    FlatEncoder,
    decode,
    decode_flat,
    encode,
)
from bus.messages import (
    COMMAND_KINDS,
    HEARTBEAT_STATUSES,
    MESSAGE_TYPES,
    MISSION_STATES,
    QUATERNION_NORM_TOLERANCE,
    STREAM_TYPES,
    Clock,
    Command,
    Heartbeat,
    Message,
    MissionStatus,
    Obstacles,
    Phase,
    PhysicsStatus,
    RobotState,
    Trajectory,
    message_type_for_key,
)
from bus.validation import MessageError

__all__ = [
    "MAGIC",
    "FORMAT_VERSION",
    "MESSAGE_ENCODING",
    "ARRAY_DTYPE",
    "ALIGNMENT",
    "COMMAND_KINDS",
    "HEARTBEAT_STATUSES",
    "MISSION_STATES",
    "QUATERNION_NORM_TOLERANCE",
    "MessageError",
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
    "encode",
    "decode",
    "decode_flat",
    "FlatEncoder",
]
