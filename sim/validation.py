"""Input checks shared by the simulator modules (clear messages that name the field)."""

from __future__ import annotations

import math

import numpy as np


def finite_vector(values: object, length: int, field_name: str) -> np.ndarray:
    """Return ``values`` as a float vector of ``length`` finite numbers, or raise ValueError.

    Returns
    -------
    np.ndarray, shape (length,)
    """
    try:
        vector = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{field_name} must be {length} finite numbers, got {values!r}") from error
    if vector.shape != (length,) or not np.all(np.isfinite(vector)):
        raise ValueError(f"{field_name} must be {length} finite numbers, got {values!r}")
    return vector


def finite_number(value: object, field_name: str) -> float:
    """Return ``value`` as a finite float, or raise ValueError."""
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as error:
        raise ValueError(f"{field_name} must be a finite number, got {value!r}") from error
    if not math.isfinite(number):
        raise ValueError(f"{field_name} must be a finite number, got {value!r}")
    return number


def positive_number(value: object, field_name: str) -> float:
    """Return ``value`` as a finite float > 0, or raise ValueError."""
    number = finite_number(value, field_name)
    if number <= 0.0:
        raise ValueError(f"{field_name} must be positive, got {value!r}")
    return number
