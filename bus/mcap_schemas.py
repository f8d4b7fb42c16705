"""JSON forms of the bus messages for MCAP recordings, and Foxglove scene messages derived from
them: what standard tools (Foxglove, the ``mcap`` CLI and library, any JSON decoder) read.

The wire format on Zenoh stays the binary one of :mod:`bus.schema`; this module only says how a
recording stores it.

Message JSON (schema encoding ``jsonschema``, message encoding ``json``)
-----------------------------------------------------------------------
Each message type ``T`` of :data:`bus.schema.MESSAGE_TYPES` has one JSON schema, named
``pdmp.T`` and generated from its dataclass (:func:`message_json_schema`: field names, types,
fixed array lengths, allowed values and the field descriptions of its docstring). A message is one
JSON object with every dataclass field in declaration order: numbers as JSON numbers, arrays as
(nested) lists of numbers (``Trajectory.positions`` of shape (T, n) is a list of T lists of n),
``Obstacles.obstacles`` and ``MissionStatus.summary`` as they are, ``PhysicsStatus.report`` as
its ``to_dict()``. Units and frames are those of
:mod:`bus.schema` (SI, world frame W, quaternions ``[x, y, z, w]``).

Floats are written with Python's ``repr`` (what :func:`json.dumps` does), which round-trips a
float64 exactly, so :func:`message_from_json` followed by :func:`bus.schema.encode` gives back the
recorded binary payload byte for byte whenever that payload is :func:`bus.schema.encode`'s own
rendering of its message. The recorder checks that for every payload and stores the bytes as
:data:`RAW_SCHEMA_NAME` when it does not hold (garbage on a key, another encoder's spacing).

Foxglove well-known schemas (JSON-schema encoded, on extra ``foxglove/...`` topics)
-----------------------------------------------------------------------------------
- ``foxglove.FrameTransform`` on ``foxglove/tf``: ``world`` -> ``<robot_id>`` from every
  ``RobotState``;
- ``foxglove.PoseInFrame`` on ``foxglove/robot/<robot_id>/pose`` (frame ``world``);
- ``foxglove.SceneUpdate`` on ``foxglove/scene/obstacles`` (boxes as cubes, vertical cylinders,
  the hanger as its bar and two posts) from every ``Obstacles`` message, and on
  ``foxglove/robot/<robot_id>/plan`` (the planned path as a line strip) from every
  ``Trajectory``.

Their ``timestamp`` is the recording's log time (receive time, ns since the Unix epoch): the time
Foxglove plays the file by. Sim time is in the ``pdmp`` messages.
"""

from __future__ import annotations

import base64
import inspect
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, Final

import numpy as np

from bus import reports, schema

__all__ = [
    "SCHEMA_ENCODING",
    "MESSAGE_ENCODING",
    "SCHEMA_PREFIX",
    "RAW_SCHEMA_NAME",
    "FOXGLOVE_SCHEMAS",
    "Primitive",
    "message_schema_name",
    "message_json_schema",
    "raw_json_schema",
    "message_to_json",
    "message_from_json",
    "raw_to_json",
    "raw_from_json",
    "dumps",
    "trajectory_points",
    "obstacle_primitives",
    "foxglove_messages",
]

SCHEMA_ENCODING: Final = "jsonschema"
"""MCAP schema encoding of every channel (the MCAP registry's well-known name)."""
MESSAGE_ENCODING: Final = "json"
"""MCAP message encoding of every channel."""
SCHEMA_PREFIX: Final = "pdmp."
RAW_SCHEMA_NAME: Final = "pdmp.RawPayload"
"""Schema of payloads stored as bytes: not a valid message, or not re-encodable bit-exactly."""

# Allowed values of the text fields that bus.schema restricts (its validators hold the same
# tuples), so a JSON-schema validator rejects what the decoder would.
_ENUMS: Final[Mapping[tuple[str, str], tuple[str, ...]]] = {
    ("Command", "kind"): schema.COMMAND_KINDS,
    ("Heartbeat", "status"): schema.HEARTBEAT_STATUSES,
    ("MissionStatus", "state"): schema.MISSION_STATES,
}

_SCALAR_TYPES: Final[Mapping[str, dict[str, Any]]] = {
    "float": {"type": "number"},
    "int": {"type": "integer", "minimum": 0},
    "str": {"type": "string"},
    "list[str]": {"type": "array", "items": {"type": "string"}},
    "list[dict[str, Any]]": {"type": "array", "items": {"type": "object"}},
    "dict[str, Any]": {"type": "object"},
}


# Field annotations of the typed reports (bus.reports) a message may carry.
_REPORT_TYPES: Final[Mapping[str, dict[str, Any]]] = {
    "str": {"type": "string"},
    "bool": {"type": "boolean"},
    "int": {"type": "integer"},
    "float": {"type": "number"},
    "float | None": {"type": ["number", "null"]},
    "str | None": {"type": ["string", "null"]},
    "list[str]": {"type": "array", "items": {"type": "string"}},
    "list[float]": {"type": "array", "items": {"type": "number"}},
    "list[str] | None": {"type": ["array", "null"], "items": {"type": "string"}},
    "dict[str, float]": {"type": "object", "additionalProperties": {"type": "number"}},
    "dict[str, int]": {"type": "object", "additionalProperties": {"type": "integer"}},
    "dict[str, dict[str, Any]]": {"type": "object",
                                  "additionalProperties": {"type": "object"}},
}


def _report_schema(cls: type) -> dict[str, Any]:
    """The JSON schema of a typed report of :mod:`bus.reports` (its ``to_dict()`` form: fields
    left out when None or empty, unknown keys allowed)."""
    described = _field_descriptions(cls)
    properties: dict[str, Any] = {}
    for item in fields(cls):
        if item.name == "extra":
            continue
        annotation = str(item.type)
        nested = re.fullmatch(r"dict\[str, (\w+)\]", annotation)
        if annotation in _REPORT_TYPES:
            prop = dict(_REPORT_TYPES[annotation])
        elif nested and isinstance(getattr(reports, nested.group(1), None), type):
            prop = {"type": "object",
                    "additionalProperties": _report_schema(getattr(reports, nested.group(1)))}
        else:
            raise ValueError(f"{cls.__name__}.{item.name}: no JSON schema for type {annotation}")
        if item.name in described:
            prop["description"] = described[item.name]
        properties[item.name] = prop
    return {"type": "object", "properties": properties, "additionalProperties": True}


def dumps(value: Any) -> bytes:
    """Compact UTF-8 JSON; floats by ``repr`` (exact), NaN and infinity refused."""
    return json.dumps(value, allow_nan=False, ensure_ascii=False,
                      separators=(",", ":")).encode("utf-8")


# ---------------------------------------------------------------- pdmp message schemas


def message_schema_name(cls: type[schema.Message]) -> str:
    """``pdmp.<TYPE_NAME>``, e.g. ``pdmp.RobotState``."""
    return SCHEMA_PREFIX + cls.TYPE_NAME


def _field_descriptions(cls: type) -> dict[str, str]:
    """Descriptions of the numpydoc ``Attributes`` section of a class docstring."""
    text = inspect.cleandoc(cls.__doc__ or "")  # Python 3.13 dedents docstrings, 3.11 does not
    match = re.search(r"^Attributes\n-+\n(.*)", text, flags=re.S | re.M)
    if match is None:
        return {}
    descriptions: dict[str, str] = {}
    names: list[str] = []
    for line in match.group(1).splitlines():
        header = re.match(r"^(\w+(?:, \w+)*) : (.+)$", line)
        if header:
            names = header.group(1).split(", ")
            for name in names:
                descriptions[name] = ""
        elif line.strip() and names:
            for name in names:
                descriptions[name] += " " + line.strip()
    return {name: re.sub(r"\s+", " ", text).strip() for name, text in descriptions.items()
            if text.strip()}


def _array_schema(shape: tuple[int | None, ...]) -> dict[str, Any]:
    item: dict[str, Any] = {"type": "number"}
    for size in reversed(shape):
        item = {"type": "array", "items": item}
        if size is not None:
            item["minItems"] = item["maxItems"] = size
    return item


def message_json_schema(cls: type[schema.Message]) -> dict[str, Any]:
    """The JSON schema of one message type, generated from its dataclass.

    Parameters
    ----------
    cls : type
        One of :data:`bus.schema.MESSAGE_TYPES`.

    Returns
    -------
    dict
        Schema with ``title`` = :func:`message_schema_name`, one required property per field.

    Raises
    ------
    ValueError
        If a field has a type this generator does not know (a new message type needs its
        mapping here).
    """
    described = _field_descriptions(cls)
    properties: dict[str, Any] = {}
    for item in fields(cls):
        if item.name in cls.ARRAYS:
            prop = _array_schema(cls.ARRAYS[item.name])
        elif str(item.type) in _SCALAR_TYPES:
            prop = dict(_SCALAR_TYPES[str(item.type)])
        elif isinstance(getattr(reports, str(item.type), None), type):
            prop = _report_schema(getattr(reports, str(item.type)))
        else:
            raise ValueError(f"{cls.TYPE_NAME}.{item.name}: no JSON schema for type {item.type}")
        if item.name == cls.STAMP_FIELD:
            prop["minimum"] = 0
        if (cls.TYPE_NAME, item.name) in _ENUMS:
            prop["enum"] = list(_ENUMS[(cls.TYPE_NAME, item.name)])
        if item.name in described:
            prop["description"] = described[item.name]
        properties[item.name] = prop
    summary = (cls.__doc__ or cls.TYPE_NAME).strip().split("\n\n")[0]
    return {
        "title": message_schema_name(cls),
        "description": re.sub(r"\s+", " ", summary),
        "$comment": f"bus.schema {cls.TYPE_NAME} type version {cls.TYPE_VERSION}, wire format "
                    f"{schema.MESSAGE_ENCODING}",
        "type": "object",
        "properties": properties,
        "required": list(properties),
        "additionalProperties": False,
    }


def raw_json_schema() -> dict[str, Any]:
    """Schema of :data:`RAW_SCHEMA_NAME`: the payload in base64 and why it is raw."""
    return {
        "title": RAW_SCHEMA_NAME,
        "description": "A payload recorded as bytes: it is not a valid bus.schema message (or "
                       "its JSON form would not re-encode to the same bytes).",
        "type": "object",
        "properties": {
            "payload_base64": {"type": "string", "contentEncoding": "base64",
                               "description": "The payload exactly as received"},
            "reason": {"type": "string", "description": "Why it is not stored as JSON"},
        },
        "required": ["payload_base64", "reason"],
        "additionalProperties": False,
    }


def message_to_json(message: schema.Message) -> dict[str, Any]:
    """The JSON object of a message (plain Python types, field order kept)."""
    values: dict[str, Any] = {}
    for item in fields(message):
        value = getattr(message, item.name)
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif hasattr(value, "to_dict"):  # a typed report (bus.reports)
            value = value.to_dict()
        elif isinstance(value, tuple):
            value = list(value)
        values[item.name] = value
    return values


def message_from_json(type_name: str, values: Mapping[str, Any]) -> schema.Message:
    """Build (and validate) the message of type ``type_name`` from its JSON object.

    Raises
    ------
    bus.schema.MessageError
        Unknown type, missing or unexpected fields, or a field that does not validate.
    """
    cls = schema.MESSAGE_TYPES.get(type_name)
    if cls is None:
        raise schema.MessageError(f"unknown message type {type_name!r}; known: "
                                  f"{sorted(schema.MESSAGE_TYPES)}")
    if not isinstance(values, Mapping):
        raise schema.MessageError(f"{type_name} JSON: must be an object")
    expected = [item.name for item in fields(cls)]
    if set(values) != set(expected):
        raise schema.MessageError(
            f"{type_name} JSON fields mismatch: missing {sorted(set(expected) - set(values))}, "
            f"unexpected {sorted(set(values) - set(expected))}")
    arguments = {}
    for name in expected:
        value = values[name]
        if name in cls.ARRAYS:
            try:
                value = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError) as error:
                raise schema.MessageError(f"{type_name}.{name}: not an array of numbers: "
                                          f"{error}") from None
        arguments[name] = value
    try:
        return cls(**arguments)
    except schema.MessageError:
        raise
    except (TypeError, ValueError) as error:
        raise schema.MessageError(f"{type_name} could not be built: {error}") from None


def raw_to_json(payload: bytes, reason: str) -> dict[str, str]:
    """The :data:`RAW_SCHEMA_NAME` object of a payload."""
    return {"payload_base64": base64.b64encode(bytes(payload)).decode("ascii"),
            "reason": reason}


def raw_from_json(values: Mapping[str, Any]) -> bytes:
    """The payload bytes of a :data:`RAW_SCHEMA_NAME` object.

    Raises
    ------
    ValueError
        If ``payload_base64`` is missing or not base64.
    """
    text = values.get("payload_base64") if isinstance(values, Mapping) else None
    if not isinstance(text, str):
        raise ValueError("RawPayload.payload_base64: missing")
    try:
        return base64.b64decode(text, validate=True)
    except ValueError as error:
        raise ValueError(f"RawPayload.payload_base64: not base64 ({error})") from None


# ---------------------------------------------------------------- scene geometry


@dataclass(frozen=True)
class Primitive:
    """One solid of an obstacle, world frame W.

    Attributes
    ----------
    name : str
        Obstacle name (parts of one obstacle share it; ``part`` tells them apart).
    part : str
        ``"body"``, or ``"bar"``, ``"post_0"``, ``"post_1"`` for the hanger.
    kind : str
        ``"box"`` or ``"cylinder"`` (axis along the primitive's z axis).
    center_m : ndarray, shape (3,)
        Centre [m].
    size_m : ndarray, shape (3,)
        Full extents along the primitive's own x, y, z [m] (cylinder: diameter, diameter,
        length).
    quaternion_xyzw : ndarray, shape (4,)
        Orientation of the primitive in W.
    """

    name: str
    part: str
    kind: str
    center_m: np.ndarray
    size_m: np.ndarray
    quaternion_xyzw: np.ndarray


_IDENTITY: Final = np.array([0.0, 0.0, 0.0, 1.0])


def obstacle_primitives(specs: Sequence[Mapping[str, Any]]) -> list[Primitive]:
    """Solids of obstacle specs (the ``bus.schema.Obstacles`` / ``sim.obstacles`` formats).

    Unnamed obstacles are called ``obstacle_<i>``; specs of an unknown shape are skipped (they
    are the scenarios' business, not the viewer's).
    """
    solids: list[Primitive] = []
    for index, spec in enumerate(specs):
        name = str(spec.get("name") or f"obstacle_{index}")
        if "box" in spec:
            box = spec["box"]
            solids.append(Primitive(name, "body", "box", np.asarray(box["center"], float),
                                    2.0 * np.asarray(box["half_size"], float), _IDENTITY))
        elif "cylinder" in spec:
            cylinder = spec["cylinder"]
            z_min, z_max = float(cylinder["z_min"]), float(cylinder["z_max"])
            diameter = 2.0 * float(cylinder["radius"])
            solids.append(Primitive(
                name, "body", "cylinder",
                np.array([*cylinder["center"], 0.5 * (z_min + z_max)], dtype=float),
                np.array([diameter, diameter, z_max - z_min]), _IDENTITY))
        elif "hanger" in spec:
            solids.extend(_hanger_primitives(name, spec["hanger"]))
        elif "pile" in spec:  # a box standing on the ground, its top at ``height``
            pile = spec["pile"]
            height = float(pile["height"])
            solids.append(Primitive(name, "body", "box",
                                    np.array([*pile["center"], 0.5 * height], dtype=float),
                                    np.array([*(2.0 * np.asarray(pile["half_size"], float)),
                                              height]), _IDENTITY))
    return solids


def _hanger_primitives(name: str, hanger: Mapping[str, Any]) -> list[Primitive]:
    yaw, height = float(hanger["yaw"]), float(hanger["bar_height"])
    length = float(hanger["bar_length"])
    direction = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    middle = np.array([*hanger["center"], height], dtype=float)
    # The bar's axis is the cylinder's z turned by 90 degrees about the horizontal normal.
    axis = np.cross([0.0, 0.0, 1.0], direction)
    bar_rotation = np.array([*(math.sin(math.pi / 4) * axis), math.cos(math.pi / 4)])
    bar_diameter = 2.0 * float(hanger["bar_radius"])
    post_diameter = 2.0 * float(hanger["post_radius"])
    solids = [Primitive(name, "bar", "cylinder", middle,
                        np.array([bar_diameter, bar_diameter, length]), bar_rotation)]
    for end, sign in enumerate((-1.0, 1.0)):
        foot = middle + sign * 0.5 * length * direction
        solids.append(Primitive(name, f"post_{end}", "cylinder",
                                np.array([foot[0], foot[1], 0.5 * height]),
                                np.array([post_diameter, post_diameter, height]), _IDENTITY))
    return solids


def trajectory_points(trajectory: schema.Trajectory) -> np.ndarray:
    """Path of a trajectory in W, shape (T, 3) [m]: its ``x``, ``y`` and ``z`` variables
    (``z = 0`` for a ground robot, whose trajectories have none)."""
    names = list(trajectory.state_names)
    points = np.zeros((trajectory.positions.shape[0], 3))
    for axis, name in enumerate(("x", "y", "z")):
        if name in names:
            points[:, axis] = trajectory.positions[:, names.index(name)]
    return points


# ---------------------------------------------------------------- Foxglove schemas

_COLOR_SCHEMA: Final = {"type": "object", "properties": {
    channel: {"type": "number", "minimum": 0, "maximum": 1} for channel in "rgba"}}


def _time_schema(description: str) -> dict[str, Any]:
    return {"type": "object", "title": "time", "description": description, "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}


def _numbers(title: str, axes: str) -> dict[str, Any]:
    return {"title": title, "type": "object",
            "properties": {axis: {"type": "number"} for axis in axes}}


_VECTOR3: Final = _numbers("foxglove.Vector3", "xyz")
_POINT3: Final = _numbers("foxglove.Point3", "xyz")
_QUATERNION: Final = _numbers("foxglove.Quaternion", "xyzw")
_POSE: Final = {"title": "foxglove.Pose", "type": "object",
                "properties": {"position": _VECTOR3, "orientation": _QUATERNION}}


def _solid_schema(title: str, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    properties = {"pose": _POSE, "size": _VECTOR3, **(extra or {}),
                  "color": {"title": "foxglove.Color", **_COLOR_SCHEMA}}
    return {"title": title, "type": "object", "properties": properties}


_LINE: Final = {"title": "foxglove.LinePrimitive", "type": "object", "properties": {
    "type": {"type": "integer", "enum": [0, 1, 2],
             "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
    "pose": _POSE, "thickness": {"type": "number"}, "scale_invariant": {"type": "boolean"},
    "points": {"type": "array", "items": _POINT3},
    "color": {"title": "foxglove.Color", **_COLOR_SCHEMA},
    "colors": {"type": "array", "items": {"title": "foxglove.Color", **_COLOR_SCHEMA}},
    "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}}}

_SCENE_ENTITY: Final = {"title": "foxglove.SceneEntity", "type": "object", "properties": {
    "timestamp": _time_schema("Timestamp of the entity"),
    "frame_id": {"type": "string"},
    "id": {"type": "string"},
    "lifetime": {"type": "object", "title": "duration", "properties": {
        "sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0,
                                             "maximum": 999_999_999}}},
    "frame_locked": {"type": "boolean"},
    "metadata": {"type": "array", "items": {"title": "foxglove.KeyValuePair", "type": "object",
                                            "properties": {"key": {"type": "string"},
                                                           "value": {"type": "string"}}}},
    "arrows": {"type": "array"},
    "cubes": {"type": "array", "items": _solid_schema("foxglove.CubePrimitive")},
    "spheres": {"type": "array", "items": _solid_schema("foxglove.SpherePrimitive")},
    "cylinders": {"type": "array", "items": _solid_schema(
        "foxglove.CylinderPrimitive",
        {"bottom_scale": {"type": "number"}, "top_scale": {"type": "number"}})},
    "lines": {"type": "array", "items": _LINE},
    "triangles": {"type": "array"},
    "texts": {"type": "array"},
    "models": {"type": "array"}}}

FOXGLOVE_SCHEMAS: Final[Mapping[str, dict[str, Any]]] = {
    "foxglove.FrameTransform": {
        "title": "foxglove.FrameTransform",
        "description": "A transform between two reference frames in 3D space",
        "type": "object",
        "properties": {"timestamp": _time_schema("Timestamp of transform"),
                       "parent_frame_id": {"type": "string"},
                       "child_frame_id": {"type": "string"},
                       "translation": _VECTOR3, "rotation": _QUATERNION}},
    "foxglove.PoseInFrame": {
        "title": "foxglove.PoseInFrame",
        "description": "A timestamped pose for an object or reference frame in 3D space",
        "type": "object",
        "properties": {"timestamp": _time_schema("Timestamp of pose"),
                       "frame_id": {"type": "string"}, "pose": _POSE}},
    "foxglove.SceneUpdate": {
        "title": "foxglove.SceneUpdate",
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {
                "title": "foxglove.SceneEntityDeletion", "type": "object", "properties": {
                    "timestamp": _time_schema("Only matching entities earlier than this are "
                                              "deleted"),
                    "type": {"type": "integer", "enum": [0, 1],
                             "description": "0 MATCHING_ID, 1 ALL"},
                    "id": {"type": "string"}}}},
            "entities": {"type": "array", "items": _SCENE_ENTITY}}},
}
"""The Foxglove well-known schemas this module writes (the subset of their fields it uses)."""

WORLD_FRAME: Final = "world"
_OBSTACLE_COLOR: Final = {"r": 0.55, "g": 0.55, "b": 0.6, "a": 0.8}
_PLAN_COLOR: Final = {"r": 0.9, "g": 0.35, "b": 0.25, "a": 1.0}


def _time(log_time_ns: int) -> dict[str, int]:
    return {"sec": log_time_ns // 1_000_000_000, "nsec": log_time_ns % 1_000_000_000}


def _xyz(vector: Sequence[float]) -> dict[str, float]:
    return {"x": float(vector[0]), "y": float(vector[1]), "z": float(vector[2])}


def _pose(position: Sequence[float], quaternion_xyzw: Sequence[float]) -> dict[str, Any]:
    x, y, z, w = (float(value) for value in quaternion_xyzw)
    return {"position": _xyz(position), "orientation": {"x": x, "y": y, "z": z, "w": w}}


def _obstacle_scene(message: schema.Obstacles, stamp: dict[str, int]) -> dict[str, Any]:
    entities: dict[str, dict[str, Any]] = {}
    for solid in obstacle_primitives(message.obstacles):
        entity = entities.setdefault(solid.name, {
            "timestamp": stamp, "frame_id": WORLD_FRAME, "id": f"obstacle/{solid.name}",
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
            "cubes": [], "cylinders": []})
        primitive = {"pose": _pose(solid.center_m, solid.quaternion_xyzw),
                     "size": _xyz(solid.size_m), "color": _OBSTACLE_COLOR}
        if solid.kind == "box":
            entity["cubes"].append(primitive)
        else:
            entity["cylinders"].append({**primitive, "bottom_scale": 1.0, "top_scale": 1.0})
    # Replace the whole scene: obstacles that are gone must disappear.
    return {"deletions": [{"timestamp": stamp, "type": 1, "id": ""}],
            "entities": list(entities.values())}


def _plan_scene(message: schema.Trajectory, stamp: dict[str, int]) -> dict[str, Any]:
    points = [_xyz(point) for point in trajectory_points(message)]
    return {"deletions": [], "entities": [{
        "timestamp": stamp, "frame_id": WORLD_FRAME, "id": f"plan/{message.robot_id}",
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
        "metadata": [{"key": "phase", "value": message.phase},
                     {"key": "plan_id", "value": str(message.plan_id)}],
        "lines": [{"type": 0, "pose": _pose([0, 0, 0], [0, 0, 0, 1]), "thickness": 0.02,
                   "scale_invariant": False, "points": points, "color": _PLAN_COLOR,
                   "colors": [], "indices": []}]}]}


def foxglove_messages(message: schema.Message, log_time_ns: int, namespace: str = "pdmp"
                      ) -> list[tuple[str, str, dict[str, Any]]]:
    """The Foxglove messages derived from one bus message.

    Parameters
    ----------
    message : bus.schema.Message
    log_time_ns : int
        Its log time [ns since the Unix epoch], the Foxglove ``timestamp``.
    namespace : str
        Key namespace; a namespace other than ``pdmp`` prefixes the topics
        (``<namespace>/foxglove/...``) so that two stacks in one file stay apart.

    Returns
    -------
    list of (topic, schema name, JSON object)
        Empty for message types without a Foxglove counterpart.
    """
    prefix = "foxglove" if namespace == "pdmp" else f"{namespace}/foxglove"
    stamp = _time(log_time_ns)
    if isinstance(message, schema.RobotState):
        pose = _pose(message.position_m, message.quaternion_xyzw)
        return [
            (f"{prefix}/tf", "foxglove.FrameTransform", {
                "timestamp": stamp, "parent_frame_id": WORLD_FRAME,
                "child_frame_id": message.robot_id, "translation": pose["position"],
                "rotation": pose["orientation"]}),
            (f"{prefix}/robot/{message.robot_id}/pose", "foxglove.PoseInFrame", {
                "timestamp": stamp, "frame_id": WORLD_FRAME, "pose": pose}),
        ]
    if isinstance(message, schema.Obstacles):
        return [(f"{prefix}/scene/obstacles", "foxglove.SceneUpdate",
                 _obstacle_scene(message, stamp))]
    if isinstance(message, schema.Trajectory):
        return [(f"{prefix}/robot/{message.robot_id}/plan", "foxglove.SceneUpdate",
                 _plan_scene(message, stamp))]
    return []
