"""The one angle-wrap convention of the method, the scenarios and the missions: [-pi, pi).

The ARIA protocol codec (``bus.aria``) keeps the protocol's own (-pi, pi]; the stack's other
processes, which may not import the method, wrap with ``math.remainder``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["wrap_angle"]


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles into ``[-pi, pi)`` [rad], elementwise.

    Parameters
    ----------
    angle : float or np.ndarray, any shape
        Angles [rad].

    Returns
    -------
    np.float64 or np.ndarray, the shape of ``angle``
        ``(angle + pi) mod 2 pi - pi``: ``pi`` maps to ``-pi``.
    """
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi
