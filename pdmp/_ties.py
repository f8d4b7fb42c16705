"""Choices among nearly equal numbers that do not depend on round-off.

A class, phase or candidate chosen by ``argmin`` flips when two values are equal up to the
last bits, and which one is smaller then depends on the CPU, the BLAS kernel and its thread
count. Here values within ``atol + rtol * |v|`` of each other count as tied, and ties go to the
lowest index, a rule every machine applies the same way. Only a genuine difference larger than
the tolerance decides.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TIE_RTOL", "TIE_ATOL", "tie_groups", "stable_order", "stable_argmin"]

TIE_RTOL = 1e-8
"""Relative tolerance under which two values count as tied: ten times the 1e-9 a kernel change
may move each input by, so that two values tied before are tied after."""
TIE_ATOL = 1e-12
"""Absolute tolerance under which two values count as tied (values near zero)."""


def tie_groups(values: np.ndarray, rtol: float = TIE_RTOL, atol: float = TIE_ATOL) -> np.ndarray:
    """Rank of each value where near-equal values share a rank.

    Scanning the values in ascending order, a new group starts at the first value more than
    ``atol + rtol * |first of the group|`` above the group's first value; ``-inf`` and ``+inf``
    are groups of their own.

    Parameters
    ----------
    values : np.ndarray, shape (n,)
        Finite or infinite numbers (NaN sorts last, in a group of its own); flattened.
    rtol : float
        Relative tie tolerance.
    atol : float
        Absolute tie tolerance.

    Returns
    -------
    np.ndarray of int, shape (n,)
        0 for the smallest group, then 1, ...
    """
    values = np.asarray(values, dtype=float).ravel()
    order = np.argsort(values, kind="stable").tolist()
    # Python floats: the same IEEE arithmetic as numpy's scalars, ten times faster per element
    # (this runs twice in every learned plan's class vote)
    items = values.tolist()
    ranks = [0] * len(items)
    group = -1
    head = math.nan
    for index in order:
        value = items[index]
        # neither is NaN; an infinite head ties only with itself (its tolerance is infinite)
        same = (group >= 0 and value == value and head == head
                and (value == head or (abs(head) < math.inf
                                       and value - head <= atol + rtol * abs(head))))
        if not same:
            group += 1
            head = value
        ranks[index] = group
    return np.array(ranks, dtype=int)


def stable_order(values: np.ndarray, rtol: float = TIE_RTOL, atol: float = TIE_ATOL
                 ) -> np.ndarray:
    """Indices sorting ``values`` ascending, near-ties in index order (see the module).

    Parameters
    ----------
    values : np.ndarray, shape (n,)
        The numbers to order; flattened.
    rtol : float
        Relative tie tolerance (:func:`tie_groups`).
    atol : float
        Absolute tie tolerance.

    Returns
    -------
    np.ndarray of int, shape (n,)
        The permutation: by tie group, then by index.
    """
    values = np.asarray(values, dtype=float).ravel()
    return np.lexsort((np.arange(len(values)), tie_groups(values, rtol, atol)))


def stable_argmin(values: np.ndarray, rtol: float = TIE_RTOL, atol: float = TIE_ATOL) -> int:
    """Lowest index whose value is within the tie tolerance of the minimum.

    Parameters
    ----------
    values : np.ndarray, shape (n,)
        The numbers to choose from; flattened; NaN entries are never chosen.
    rtol : float
        Relative tie tolerance: ``values <= min + atol + rtol * |min|`` count as tied.
    atol : float
        Absolute tie tolerance.

    Returns
    -------
    int
        The index; for an infinite minimum, the first index holding it.

    Raises
    ------
    ValueError
        For an empty array or one with no finite or infinite value (all NaN).
    """
    values = np.asarray(values, dtype=float).ravel()
    if values.size == 0 or np.all(np.isnan(values)):
        raise ValueError("stable_argmin: no value to choose from")
    low = float(np.nanmin(values))
    if np.isinf(low):
        return int(np.flatnonzero(values == low)[0])
    tied = values <= low + atol + rtol * abs(low)
    return int(np.flatnonzero(tied)[0])
