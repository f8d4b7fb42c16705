"""Input checks of the stack's processes (sim, drivers, command layouts), one message style:
``<field> must ...``, naming the field. The method (``pdmp``) has its own, in ``pdmp._checks``:
it imports nothing of the stack."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["finite_number", "positive_number", "finite_vector"]


def finite_number(value: object, field_name: str) -> float:
    """``value`` as a finite float; a bool, a string or anything not a real number is refused.

    Raises
    ------
    ValueError
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{field_name} must be a finite number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{field_name} must be a finite number, got {value!r}")
    return number


def positive_number(value: object, field_name: str) -> float:
    """``value`` as a finite float > 0, or ValueError."""
    number = finite_number(value, field_name)
    if number <= 0.0:
        raise ValueError(f"{field_name} must be positive, got {value!r}")
    return number


def finite_vector(values: object, length: int, field_name: str) -> np.ndarray:
    """``values`` as a float vector of ``length`` finite numbers, or ValueError.

    Returns
    -------
    np.ndarray, shape (length,)
    """
    try:
        vector = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{field_name} must be {length} finite numbers, got {values!r}") from None
    if vector.shape != (length,):
        raise ValueError(f"{field_name} must have shape ({length},), got {vector.shape}")
    if not np.all(np.isfinite(vector)):
        raise ValueError(f"{field_name} must be finite, got {values!r}")
    return vector
