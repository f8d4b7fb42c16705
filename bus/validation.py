"""Input checks of the stack's side, one module: the wire's (messages and the typed reports
they carry: :class:`MessageError`, :func:`real`, :func:`canonical_json`) and the processes'
(sim, drivers, command layouts: :func:`finite_number`, :func:`positive_number`,
:func:`positive_number_or_none`, :func:`non_negative_number`, :func:`finite_numbers`,
:func:`finite_vector`, which raise a plain ``ValueError``). One message style, the method's:
the field name, a colon, what was expected, then what was got
(``"speed: must be > 0, got -1"``). The method (``pdmp``) has its own module,
``pdmp._checks``, in that style: it imports nothing of the stack."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["MessageError", "real", "canonical_json", "str_keyed", "finite_number",
           "positive_number", "positive_number_or_none", "non_negative_number", "finite_numbers",
           "finite_vector"]


class MessageError(ValueError):
    """A message could not be encoded, decoded or constructed; the text says why."""


def real(value: Any, field_name: str) -> float:
    """``value`` as a finite float (an int or numpy number is taken; a bool is not).

    Raises
    ------
    MessageError
        ``<field_name>: must be a real number`` or ``<field_name>: must be finite``.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise MessageError(f"{field_name}: must be a real number, got {type(value).__name__}")
    number = float(value)
    if not math.isfinite(number):
        raise MessageError(f"{field_name}: must be finite, got {number}")
    return number


def canonical_json(value: Any, field_name: str) -> Any:
    """Return ``value`` as plain JSON types (dict with str keys, list, str, finite numbers)."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return real(value, field_name)
    if isinstance(value, np.ndarray):
        return canonical_json(value.tolist(), field_name)
    if isinstance(value, list | tuple):
        return [canonical_json(item, f"{field_name}[{i}]") for i, item in enumerate(value)]
    if isinstance(value, Mapping):
        return str_keyed(value, field_name, canonical_json)
    raise MessageError(f"{field_name}: must be JSON-able, got {type(value).__name__}")


def str_keyed(value: Any, field_name: str, check: Any) -> dict[str, Any]:
    """``value`` as a dict with str keys, each item passed through ``check(item, name)`` (its
    name ``<field_name>['<key>']``).

    Raises
    ------
    MessageError
        ``<field_name>: must be a dict`` or ``<field_name>: must have str keys``; or what
        ``check`` raises.
    """
    if not isinstance(value, Mapping):
        raise MessageError(f"{field_name}: must be a dict, got {type(value).__name__}")
    result = {}
    for key, item in value.items():
        if not isinstance(key, str):
            raise MessageError(f"{field_name}: must have str keys, got {key!r}")
        result[key] = check(item, f"{field_name}[{key!r}]")
    return result


def finite_number(value: object, field_name: str) -> float:
    """``value`` as a finite float; a bool, a string or anything not a real number is refused.

    Raises
    ------
    ValueError
    """
    try:
        return real(value, field_name)
    except MessageError:  # a file's or a process's input, not a message: a plain ValueError
        raise ValueError(f"{field_name}: must be a finite number, got {value!r}") from None


def positive_number(value: object, field_name: str) -> float:
    """``value`` as a finite float > 0, or ValueError."""
    number = finite_number(value, field_name)
    if number <= 0.0:
        raise ValueError(f"{field_name}: must be > 0, got {value!r}")
    return number


def positive_number_or_none(value: object, field_name: str, none: str = "None") -> float | None:
    """``value`` as a finite float > 0, or None for None (a speed: None for as fast as possible);
    else ValueError ``"<field_name>: must be a finite number > 0 or <none>, got <value>"``, where
    ``none`` says what None means (``"None (lockstep)"``)."""
    if value is None:
        return None
    try:
        return positive_number(value, field_name)
    except ValueError:  # not a number, or not one > 0: the message names None too
        raise ValueError(f"{field_name}: must be a finite number > 0 or {none}, "
                         f"got {value!r}") from None


def non_negative_number(value: object, field_name: str) -> float:
    """``value`` as a finite float >= 0, or ValueError."""
    number = finite_number(value, field_name)
    if number < 0.0:
        raise ValueError(f"{field_name}: must be >= 0, got {value!r}")
    return number


def finite_numbers(values: object, field_name: str) -> tuple[float, ...]:
    """``values``, a list or tuple of any length (a file's, parsed JSON), as finite floats; an
    entry is checked by :func:`finite_number` as ``<field_name>[i]``, or ValueError."""
    if not isinstance(values, list | tuple):
        raise ValueError(f"{field_name}: must be a list of finite numbers, got {values!r}")
    return tuple(finite_number(value, f"{field_name}[{i}]") for i, value in enumerate(values))


def finite_vector(values: object, length: int, field_name: str) -> np.ndarray:
    """``values`` as a float vector of ``length`` finite numbers, or ValueError.

    Returns
    -------
    np.ndarray, shape (length,)
    """
    try:
        vector = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{field_name}: must be {length} finite numbers, got {values!r}") from None
    if vector.shape != (length,):
        raise ValueError(f"{field_name}: must have shape ({length},), got {vector.shape}")
    if not np.all(np.isfinite(vector)):
        raise ValueError(f"{field_name}: must be finite, got {values!r}")
    return vector
