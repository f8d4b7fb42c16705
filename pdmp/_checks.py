"""Input checks shared by the method modules: clear messages that name the offending argument."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["as_vector", "as_matrix", "check_positive", "check_finite", "json_number", "json_vector"]


def check_finite(values: np.ndarray, name: str) -> None:
    """Raise ``ValueError`` naming ``name`` and the first bad index if any entry is NaN or inf."""
    bad = ~np.isfinite(values)
    if np.any(bad):
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = index[0] if len(index) == 1 else index
        raise ValueError(f"{name}: entry {where} is {values[index]!r}; NaN and inf are not allowed")


def check_positive(value: float, name: str) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number > 0."""
    if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    if value <= 0:
        raise ValueError(f"{name}: must be > 0, got {value!r}")


def as_vector(values: object, name: str, length: int | None = None) -> np.ndarray:
    """Convert to a finite float vector of shape (length,) or raise naming ``name``."""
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
    """Convert to a finite float matrix (rows, n_cols); a vector becomes one column."""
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
    """A finite number read from parsed JSON (booleans refused); errors name ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{where}: must be finite, got {value!r}")
    return float(value)


def json_vector(value: object, length: int, where: str) -> tuple[float, ...]:
    """A list of ``length`` finite numbers read from parsed JSON; errors name the entry."""
    if not isinstance(value, list) or len(value) != length:
        raise ValueError(f"{where}: expected a list of {length} numbers, got {value!r}")
    return tuple(json_number(v, f"{where}[{i}]") for i, v in enumerate(value))
