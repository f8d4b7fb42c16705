"""Scenario configuration files (TOML under ``configs/``), validated when loaded.

Each scenario declares its settings as nested frozen dataclasses; :func:`from_dict` checks a parsed
TOML table against them: a missing or unknown field, or a value of the wrong type, is an error that
names the field and the file (``configs/hurdle-2d.toml: field 'demos.heights[2]': expected a
number, got 'high'``). Dataclass ``__post_init__`` hooks add range checks, raising ``ValueError``
with the field name; those messages get the file prefixed too.

The config hash (SHA-256 of the canonical JSON of the validated values) is stored in every model
and demonstration cache, so a changed setting never silently reuses stale results.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

__all__ = ["ConfigError", "from_dict", "load_toml", "config_hash", "to_plain", "configs_dir"]

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file that does not match its schema."""


def configs_dir() -> Path:
    """The repository's ``configs/`` folder (beside the packages in a source checkout).

    Returns
    -------
    Path
        The absolute path (it may not exist in an installed package).
    """
    return Path(__file__).resolve().parent.parent / "configs"


def _check_value(value: Any, annotation: Any, where: str) -> Any:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for option in args:
            if option is type(None):
                continue
            try:
                return _check_value(value, option, where)
            except ConfigError as error:
                errors.append(str(error))
        raise ConfigError(errors[0] if errors else f"field '{where}': invalid value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"field '{where}': expected one of {list(args)}, got {value!r}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, list):
            raise ConfigError(f"field '{where}': expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(
                    f"field '{where}': expected {len(args)} values, got {len(value)}"
                )
            pairs = enumerate(zip(value, args, strict=True))
            return tuple(_check_value(v, a, f"{where}[{i}]") for i, (v, a) in pairs)
        item = args[0] if args else Any
        checked = [_check_value(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(checked) if origin is tuple else checked
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"field '{where}': expected a table, got {value!r}")
        return dict(value)
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, dict):
            raise ConfigError(f"field '{where}': expected a table, got {value!r}")
        return _build(annotation, value, where)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"field '{where}': expected a number, got {value!r}")
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(f"field '{where}': must be finite, got {value!r}")
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"field '{where}': expected an integer, got {value!r}")
        if abs(value) >= 10**MAX_INT_DIGITS:
            raise ConfigError(f"field '{where}': {value} is out of range")
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"field '{where}': expected true or false, got {value!r}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"field '{where}': expected a string, got {value!r}")
        return value
    if annotation is Any:
        return value
    raise ConfigError(f"field '{where}': unsupported schema type {annotation!r}")


def _build(cls: type[T], data: dict[str, Any], prefix: str) -> T:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key in data:
        if key not in fields:
            where = f"{prefix}.{key}" if prefix else key
            raise ConfigError(f"unknown field '{where}' (known: {', '.join(sorted(fields))})")
    values = {}
    for name, field in fields.items():
        where = f"{prefix}.{name}" if prefix else name
        if name not in data:
            has_default = (
                field.default is not dataclasses.MISSING
                or field.default_factory is not dataclasses.MISSING
            )
            if has_default:
                continue
            raise ConfigError(f"missing field '{where}'")
        values[name] = _check_value(data[name], hints[name], where)
    try:
        return cls(**values)
    except ValueError as error:
        message = str(error)
        raise ConfigError(message if prefix == "" else f"{prefix}.{message}") from None


def from_dict(cls: type[T], data: dict[str, Any], source: str = "<config>") -> T:
    """Validate ``data`` against dataclass ``cls``; errors are prefixed by ``source``.

    Parameters
    ----------
    cls : type
        The (frozen) dataclass of the schema; nested dataclass fields are tables.
    data : dict of str to Any
        The parsed table (e.g. from TOML).
    source : str
        Where ``data`` came from (a file name), first in error messages.

    Returns
    -------
    T
        An instance of ``cls``.

    Raises
    ------
    ConfigError
        Naming ``source`` and the field: a missing or unknown field, a value of the wrong type,
        or a ``ValueError`` of a ``__post_init__`` range check.
    """
    try:
        return _build(cls, data, "")
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None


def load_toml(cls: type[T], path: str | Path) -> T:
    """Parse and validate a TOML file.

    Parameters
    ----------
    cls : type
        The dataclass of the schema (:func:`from_dict`).
    path : str or Path
        The TOML file.

    Returns
    -------
    T
        An instance of ``cls``.

    Raises
    ------
    ConfigError
        If the file is missing, not valid TOML, or does not match the schema.
    """
    path = Path(path)
    try:
        with path.open("rb") as stream:
            data = tomllib.load(stream)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: not valid TOML ({error})") from None
    return from_dict(cls, data, str(path))


#: integers in a user's file: more digits than float64 holds exactly is a mistake, never a value
MAX_INT_DIGITS = 15
#: JSON nested deeper than this is refused (Python's parser would hit its recursion limit)
MAX_JSON_DEPTH = 64


def _json_depth(text: str) -> int:
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def parse_json(text: str, source: str) -> Any:
    """Parse a user's JSON so that every bad value reaches the field checks that name it.

    ``NaN`` and ``Infinity`` become floats and an integer longer than ``MAX_INT_DIGITS``
    digits becomes an infinity (a 400-digit integer overflowed inside numpy with a traceback),
    so the scenario's own validation reports "<field>: must be finite". Nesting deeper than
    ``MAX_JSON_DEPTH`` is refused here.

    Raises
    ------
    ValueError
        Naming ``source``: not JSON, or nested too deeply (never ``RecursionError``).
    """

    def integer(literal: str) -> int | float:
        if len(literal.lstrip("-")) > MAX_INT_DIGITS:
            return float("-inf") if literal.startswith("-") else float("inf")
        return int(literal)

    if _json_depth(text) > MAX_JSON_DEPTH:
        raise ValueError(f"{source}: nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        return json.loads(text, parse_int=integer)
    except json.JSONDecodeError as error:
        raise ValueError(f"{source}: not valid JSON ({error})") from None
    except RecursionError:
        raise ValueError(f"{source}: nested too deeply") from None


def to_plain(config: Any) -> Any:
    """Dataclasses, tuples and lists to JSON-able dicts and lists.

    Parameters
    ----------
    config : Any
        A validated config (dataclasses nested in dicts, lists and tuples) or a plain value.

    Returns
    -------
    Any
        The same values as dicts (a dataclass by its field names), lists and scalars.
    """
    if dataclasses.is_dataclass(config):
        return {f.name: to_plain(getattr(config, f.name)) for f in dataclasses.fields(config)}
    if isinstance(config, (list, tuple)):
        return [to_plain(v) for v in config]
    if isinstance(config, dict):
        return {k: to_plain(v) for k, v in config.items()}
    return config


def config_hash(config: Any) -> str:
    """SHA-256 of the canonical JSON of a validated config.

    Parameters
    ----------
    config : Any
        A validated config (:func:`to_plain` makes it JSON).

    Returns
    -------
    str
        The hex digest, stored in every model and demonstration cache.
    """
    text = json.dumps(to_plain(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()
