"""The binary codec of the bus messages: :func:`encode`, :func:`decode` and their fast paths.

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

Every failure raises :class:`MessageError` (a ``ValueError``) whose text names the field or the
part of the payload at fault: bad magic, unknown type, unsupported version, truncated payload,
wrong shape or dtype, non-finite value.

Compatibility rule: a change to a type's fields bumps its ``TYPE_VERSION``; a change to the
envelope above bumps ``FORMAT_VERSION``. A decoder accepts only the versions it knows.

The message types themselves (fields, validation) are in :mod:`bus.messages`; everything is
used through the facade :mod:`bus.schema`. Repeated metadata is encoded and decoded through
cached plans (see "fast paths" below) that give the same bytes and messages as the full path.

Small messages that repeat (a robot's states and commands, 100 times a second) also have a
*flat* form without numpy arrays: :func:`decode_flat` gives a payload's stamp and array values
as plain floats, :class:`FlatEncoder` writes them back; both check exactly what :func:`decode`
and :func:`encode` check. Why: an agent's control cycle runs after 10 ms of idle, when every
numpy call costs several microseconds (caches and branch predictors gone cold), and its state
and command would otherwise take about twenty of them.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import struct
import sys
from collections.abc import Mapping
from typing import Any, Final

import numpy as np

from bus.messages import MESSAGE_TYPES, Message, _stamp
from bus.validation import MessageError

__all__ = ["MAGIC", "FORMAT_VERSION", "MESSAGE_ENCODING", "ARRAY_DTYPE", "ALIGNMENT", "encode",
           "decode", "decode_flat", "FlatEncoder"]

MAGIC: Final = b"PDMP"
FORMAT_VERSION: Final = 1
MESSAGE_ENCODING: Final = "pdmp-bin/1"
"""Name of this wire format, e.g. for MCAP channels and Zenoh encodings."""

ARRAY_DTYPE: Final = "<f8"
ALIGNMENT: Final = 8

_PREFIX: Final = struct.Struct("<4sHHdHI")  # magic, format v., type v., stamp, N, J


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
    if key is not None and _second_sight(_ENCODE_SEEN, key):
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
# shapes) message after message; only the stamp and the array values change. A message is
# validated in full until its metadata has been met twice; then what the full path proved about
# the metadata is kept in a plan that checks, for the next ones, only what can differ (stamp,
# arrays' dtype, shape and finiteness, Message._contents_valid). Metadata met once (a
# heartbeat's detail, new every time) makes no plan and cannot push the repeating ones out.
# Any doubt (a check fails, an unusual type) falls back to the full path, which raises the
# error it always raised. Plans are bounded in number.

_PLAN_LIMIT: Final = 2048
_WIRE_DTYPE: Final = np.dtype(ARRAY_DTYPE)
_SMALL: Final = 64  # arrays of up to this many values are checked in scalar code
_IMMUTABLE: Final = (str, int, float, bool, type(None))
_SCALAR_NAMES: dict[type, tuple[str, ...]] = {}


def _second_sight(seen: dict, key: Any) -> bool:
    """Whether ``key`` was met before (noting it if not; bounded like the plans)."""
    if key in seen:
        return True
    if len(seen) >= _PLAN_LIMIT:
        seen.clear()
    seen[key] = None
    return False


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
                 "arrays", "lists", "copies", "contents", "like")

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
                       if self.count <= _SMALL else None)
        self.contents = cls._contents_valid is not Message._contents_valid
        self.like: Message | None = None  # decode_flat's message, made on its first use

    def flat(self, view: memoryview, size: int, stamp: float) -> tuple[float, ...] | None:
        """The array values of a payload with this header, checked as :meth:`build` checks
        them (None: the long way decides); only for plans with :attr:`unpack`."""
        if size != self.size or not 0.0 <= stamp < math.inf:
            return None
        values = self.unpack(view, self.start)
        if not all(map(math.isfinite, values)):
            return None
        if self.contents and not self.cls._flat_contents_valid(values):
            return None
        return values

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
_ENCODE_SEEN: dict[tuple, None] = {}  # metadata met once (keys of _second_sight)
_DECODE_SEEN: dict[tuple[int, int, int, int, bytes], None] = {}


_INT_LIMIT: Final = 2**63 - 1  # metadata integers are int64, both ways
_FLOAT_MAX: Final = sys.float_info.max  # an int beyond it has no float64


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


def _header(view: memoryview) -> tuple[bytes, float, tuple]:
    """The magic, the stamp and the plan key of a payload of at least ``_PREFIX.size`` bytes."""
    magic, format_version, type_version, stamp, name_length, metadata_length = (
        _PREFIX.unpack_from(view, 0))
    # the lengths belong to the key: the same bytes cut elsewhere are another header
    return magic, stamp, (format_version, type_version, name_length, metadata_length,
                          bytes(view[_PREFIX.size:_PREFIX.size + name_length + metadata_length]))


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
        magic, stamp, plan_key = _header(view)
        plan = _DECODE_PLANS.get(plan_key)
        if plan is not None and magic == MAGIC:
            message = plan.build(view, size, stamp)
            if message is not None:
                return message
        message, spans = _decode_validated(view, size)
        if _second_sight(_DECODE_SEEN, plan_key):
            try:
                _remember(_DECODE_PLANS, plan_key, _DecodePlan(message, size, spans))
            except TypeError:  # a field of a type the plans do not copy: always the long way
                pass
        return message
    return _decode_validated(view, size)[0]


def decode_flat(payload: bytes | bytearray | memoryview
                ) -> tuple[Message, float, tuple[float, ...]]:
    """Parse a payload into its metadata, stamp and array values, without building arrays.

    Validates exactly what :func:`decode` validates (it refuses what :func:`decode` refuses,
    with the same error), for small messages faster (see the module docstring).

    Parameters
    ----------
    payload : bytes or bytearray or memoryview
        One message in the wire format of the module docstring.

    Returns
    -------
    like : Message
        A message with this payload's type and scalar fields (``robot_id``, ...). It is shared
        by every payload with the same metadata: read it, never change it; its stamp and
        arrays are those of another payload.
    stamp : float
        This payload's stamp [s].
    values : tuple of float
        This payload's array values, every array flattened (C order), in the order of its
        type's ``ARRAYS``; e.g. a ``RobotState``'s ``position_m`` is ``values[0:3]`` and its
        ``quaternion_xyzw`` ``values[3:7]``.

    Raises
    ------
    MessageError
        As :func:`decode`.
    """
    if isinstance(payload, bytes | bytearray | memoryview):
        view = memoryview(payload).cast("B")
        size = len(view)
        if size >= _PREFIX.size:
            magic, stamp, plan_key = _header(view)
            plan = _DECODE_PLANS.get(plan_key)
            if plan is not None and magic == MAGIC and plan.like is not None:
                values = plan.flat(view, size, stamp)
                if values is not None:
                    return plan.like, stamp, values
            message = decode(payload)  # raises what it raises; makes the plan
            plan = _DECODE_PLANS.get(plan_key)
            if plan is not None and plan.like is None and plan.unpack is not None:
                plan.like = decode(bytes(view))  # its own: the caller may change its message
            return message, message.stamp_s, _flat_values(message)
    message = decode(payload)
    return message, message.stamp_s, _flat_values(message)


def _flat_values(message: Message) -> tuple[float, ...]:
    values = message.__dict__
    return tuple(value for name in type(message).ARRAYS
                 for value in values[name].ravel().tolist())


class FlatEncoder:
    """Encode messages that differ from one message only in their stamp and array values.

    ``FlatEncoder(like).encode(stamp, values)`` gives the bytes :func:`encode` gives for
    ``like`` with that stamp and those array values (flattened, in the order of the type's
    ``ARRAYS``, as :func:`decode_flat` returns them), and refuses what it refuses.

    Parameters
    ----------
    like : Message
        A valid message (validated here) whose arrays hold at most 64 values in all.

    Raises
    ------
    MessageError
        ``like`` is not valid.
    ValueError
        ``like``'s arrays hold more than 64 values.
    """

    __slots__ = ("cls", "count", "_plan", "_pack", "_contents")

    def __init__(self, like: Message) -> None:
        payload = encode(like)  # validates it
        cls = type(like)
        count = sum(array.size for array in like.arrays().values())
        if count > _SMALL:
            raise ValueError(f"like: must hold at most {_SMALL} array values, got {count}")
        self.cls = cls
        self.count = count
        self._plan = _EncodePlan(like, payload)  # its header: what encode's plans write
        self._pack = struct.Struct(f"<{count}d").pack
        self._contents = (cls._flat_contents_valid.__func__
                          is not Message._flat_contents_valid.__func__)

    def encode(self, stamp: float, values: tuple[float, ...] | list[float]) -> bytes:
        """The payload (see the class docstring).

        Raises
        ------
        MessageError
            A stamp that is not a number >= 0, a value that is not a finite float or an int
            (a bool, a numpy number and a float's subclass are refused), another
            number of values, or contents the type refuses (a ``RobotState``'s quaternion).
        """
        name = self.cls.TYPE_NAME
        if stamp.__class__ is not float or not 0.0 <= stamp < math.inf:
            stamp = _stamp(stamp, f"{name}.{self.cls.STAMP_FIELD}")  # raises, or a float
        if len(values) != self.count:
            raise MessageError(f"{name}: must have {self.count} array values, "
                               f"got {len(values)}")
        for value in values:
            kind = value.__class__
            if not ((kind is float and math.isfinite(value))
                    or (kind is int and -_FLOAT_MAX <= value <= _FLOAT_MAX)):
                raise MessageError(f"{name}: array values must be finite real numbers, "
                                   f"got {value!r}")
        if self._contents and not self.cls._flat_contents_valid(tuple(values)):
            raise MessageError(f"{name}: array values refused by its own checks")
        plan = self._plan
        return b"".join((_PREFIX.pack(MAGIC, FORMAT_VERSION, plan.type_version, stamp,
                                      plan.name_length, plan.metadata_length), plan.tail,
                         self._pack(*values)))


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
