"""Input checks shared by the method modules: clear messages that name the offending argument.

One message style, also used by the scenarios' settings and environment readers
(``planner.scenarios``): the field name first, then what was expected, then what was got
(``"radius_m: must be > 0, got -1.0"``). A bool or a string is never a number. The stack's
processes have the same rules in ``bus.validation`` (the method imports nothing of the stack).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "as_vector",
    "as_matrix",
    "check",
    "check_positive",
    "check_finite",
    "finite_number",
    "positive_number",
    "non_negative_number",
    "interval",
    "check_inside",
    "json_number",
    "json_vector",
]

#: what counts as a number (``bool`` is an ``int`` subclass and is refused separately)
_REAL = (int, float, np.integer, np.floating)


def check_finite(values: np.ndarray, name: str) -> None:
    """Raise ``ValueError`` naming ``name`` and the first bad index if any entry is NaN or inf.

    Parameters
    ----------
    values : np.ndarray, any shape
        The float array to check.
    name : str
        The argument's name, first in the message.

    Raises
    ------
    ValueError
        If an entry is NaN or inf, naming the first such entry's index (one number in a
        vector, a tuple in a higher-dimensional array) and its value.
    """
    bad = ~np.isfinite(values)
    if np.any(bad):
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = index[0] if len(index) == 1 else index
        raise ValueError(f"{name}: entry {where} is {values[index]!r}; NaN and inf are not allowed")


def finite_number(value: object, name: str) -> float:
    """``value`` as a finite float, or ``ValueError`` naming ``name``.

    Python and numpy integers and floats are numbers; a bool, a string, NaN and inf are not.

    Parameters
    ----------
    value : object
        The value to check (a field read from a file, an argument).
    name : str
        The field's or argument's name, first in the message.

    Returns
    -------
    float
        ``float(value)``.

    Raises
    ------
    ValueError
        ``"<name>: must be a finite number, got <value>"`` for anything else.
    """
    if isinstance(value, bool) or not isinstance(value, _REAL) or not math.isfinite(value):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    return float(value)


def positive_number(value: object, name: str) -> float:
    """``value`` as a finite float > 0, or ``ValueError`` naming ``name``.

    Parameters
    ----------
    value : object
        The value to check.
    name : str
        The field's or argument's name, first in the message.

    Returns
    -------
    float
        ``float(value)``.

    Raises
    ------
    ValueError
        If ``value`` is not a finite number (:func:`finite_number`) or is <= 0
        (``"<name>: must be > 0, got <value>"``).
    """
    number = finite_number(value, name)
    if number <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {value!r}")
    return number


def non_negative_number(value: object, name: str) -> float:
    """``value`` as a finite float >= 0, or ``ValueError`` naming ``name``.

    Parameters
    ----------
    value : object
        The value to check.
    name : str
        The field's or argument's name, first in the message.

    Returns
    -------
    float
        ``float(value)``.

    Raises
    ------
    ValueError
        If ``value`` is not a finite number (:func:`finite_number`) or is < 0
        (``"<name>: must be >= 0, got <value>"``).
    """
    number = finite_number(value, name)
    if number < 0.0:
        raise ValueError(f"{name}: must be >= 0, got {value!r}")
    return number


def check(condition: bool, message: str) -> None:
    """Raise ``ValueError(message)`` unless ``condition``.

    For the checks the other helpers here do not cover.

    Parameters
    ----------
    condition : bool
        What must hold.
    message : str
        The error's text, in this module's style (``"<name>: must be ..., got ..."``).

    Raises
    ------
    ValueError
        With ``message`` when ``condition`` is false.
    """
    if not condition:
        raise ValueError(message)


def check_positive(value: float, name: str) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number > 0 (:func:`positive_number`).

    Parameters
    ----------
    value : float
        The value to check.
    name : str
        The argument's name, first in the message.

    Raises
    ------
    ValueError
        As :func:`positive_number`.
    """
    positive_number(value, name)


def interval(values: Sequence[float], name: str, strict: bool = True) -> tuple[float, float]:
    """``values`` as ``(low, high)`` of finite numbers with ``low < high``.

    Parameters
    ----------
    values : sequence of 2 floats or np.ndarray, shape (2,)
        ``[low, high]``; a string is not a sequence here.
    name : str
        The field's name; an entry is named ``name[0]`` or ``name[1]``.
    strict : bool
        Require ``low < high`` (default); ``False`` allows ``low == high``.

    Returns
    -------
    tuple of (float, float)
        ``(low, high)``.

    Raises
    ------
    ValueError
        If ``values`` is not a pair (``"<name>: must be [low, high], got ..."``), an entry is not a
        finite number, or ``high < low`` (or ``high == low`` when ``strict``).
    """
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence | np.ndarray) \
            or len(values) != 2:
        raise ValueError(f"{name}: must be [low, high], got {values!r}")
    low = finite_number(values[0], f"{name}[0]")
    high = finite_number(values[1], f"{name}[1]")
    if high < low or (strict and high == low):
        relation = "<" if strict else "<="
        raise ValueError(f"{name}: must be [low, high] with low {relation} high, "
                         f"got {[low, high]!r}")
    return low, high


def check_inside(inner: Sequence[float], outer: Sequence[float], name: str, outer_name: str,
                 tolerance: float = 1e-12) -> None:
    """Raise ``ValueError`` naming ``name`` unless the interval ``inner`` lies inside ``outer``.

    Parameters
    ----------
    inner : sequence of 2 floats
        ``[low, high]`` to check.
    outer : sequence of 2 floats
        ``[low, high]`` it must lie in, ends included.
    name : str
        The name of ``inner``, first in the message.
    outer_name : str
        The name of ``outer``, in the message.
    tolerance : float
        How far ``inner`` may stick out of ``outer`` at either end (round-off), in their units.

    Raises
    ------
    ValueError
        ``"<name>: must lie inside <outer_name> [...], got [...]"``.
    """
    if inner[0] < outer[0] - tolerance or inner[1] > outer[1] + tolerance:
        raise ValueError(f"{name}: must lie inside {outer_name} {list(outer)!r}, "
                         f"got {list(inner)!r}")


def as_vector(values: object, name: str, length: int | None = None) -> np.ndarray:
    """Convert to a finite float vector of shape (length,) or raise naming ``name``.

    Parameters
    ----------
    values : array_like, shape (n,)
        Numbers (anything ``np.asarray(values, dtype=float)`` reads).
    name : str
        The argument's name, first in the message.
    length : int or None
        The required ``n``; None accepts any length.

    Returns
    -------
    np.ndarray, shape (n,)
        A float array (a copy unless ``values`` already is one).

    Raises
    ------
    ValueError
        If ``values`` is not numeric, not 1-D, not of ``length`` entries, or has a NaN or inf.
    """
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: not a numeric vector ({error})") from None
    if array.ndim != 1:
        raise ValueError(f"{name}: expected a vector, got shape {array.shape}")
    if length is not None and array.shape[0] != length:
        raise ValueError(f"{name}: expected {length} values, got {array.shape[0]}")
    check_finite(array, name)
    return array


def as_matrix(values: object, name: str, n_cols: int | None = None) -> np.ndarray:
    """Convert to a finite float matrix (rows, n_cols); a vector becomes one column.

    Parameters
    ----------
    values : array_like, shape (n_rows, n_cols) or (n_rows,)
        Numbers (anything ``np.asarray(values, dtype=float)`` reads).
    name : str
        The argument's name, first in the message.
    n_cols : int or None
        The required number of columns; None accepts any.

    Returns
    -------
    np.ndarray, shape (n_rows, n_cols)
        A float array; a vector is returned as one column.

    Raises
    ------
    ValueError
        If ``values`` is not numeric, not 1-D or 2-D, not of ``n_cols`` columns, or has a NaN or
        inf.
    """
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: not a numeric array ({error})") from None
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D array, got shape {array.shape}")
    if n_cols is not None and array.shape[1] != n_cols:
        raise ValueError(f"{name}: expected {n_cols} columns, got {array.shape[1]}")
    check_finite(array, name)
    return array


def json_number(value: object, where: str) -> float:
    """A finite number read from parsed JSON (a Python int or float; booleans refused).

    Errors name ``where``, in the style of :func:`finite_number`; unlike it, numpy scalars are
    refused (parsed JSON has none).

    Parameters
    ----------
    value : object
        The parsed value.
    where : str
        Its place in the document (``"env.goal[2]"``), first in the message.

    Returns
    -------
    float
        ``float(value)``.

    Raises
    ------
    ValueError
        ``"<where>: must be a finite number, got <value>"``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where}: must be a finite number, got {value!r}")
    return float(value)


def json_vector(value: object, length: int, where: str) -> tuple[float, ...]:
    """A list (or tuple) of ``length`` finite numbers read from parsed JSON.

    Parameters
    ----------
    value : object
        The parsed value, a list of numbers.
    length : int
        How many numbers it must hold.
    where : str
        Its place in the document; a bad entry is named ``where[i]``.

    Returns
    -------
    tuple of float
        The ``length`` numbers.

    Raises
    ------
    ValueError
        If ``value`` is not a list or tuple of ``length`` entries, or an entry is not a finite
        number (:func:`json_number`).
    """
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise ValueError(f"{where}: must be a list of {length} finite numbers, got {value!r}")
    return tuple(json_number(v, f"{where}[{i}]") for i, v in enumerate(value))
