"""World and body frames of the simulator against MAVLink's: ENU/FLU <-> NED/FRD.

The simulator's world frame W is ENU (x east, y north, z up) and bodies are FLU. MAVLink's local
frame is NED with the *same origin* as W (``n = y, e = x, d = -z``, as :mod:`drivers.base`
documents) and bodies are FRD. With ``T`` the ENU<->NED axis swap and ``F = diag(1, -1, -1)``
the FLU<->FRD flip, ``R_ned_frd = T R_enu_flu F`` and ``yaw_ned = pi/2 - yaw_enu``.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from bus.frames import matrix_from_quaternion_xyzw

__all__ = ["swap_enu_ned", "ned_frd_rotation_from_enu_flu"]

# ENU <-> NED axis swap (its own inverse) and FLU <-> FRD body flip.
_SWAP_ENU_NED: Final = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLIP_FLU_FRD: Final = np.diag([1.0, -1.0, -1.0])


def swap_enu_ned(vector: np.ndarray) -> np.ndarray:
    """A world vector in the other frame: ENU -> NED or NED -> ENU (``[a, b, c] -> [b, a, -c]``;
    the swap is its own inverse).

    Parameters
    ----------
    vector : array-like, shape (3,)
        Position [m], velocity [m/s] or any other vector in one of the two frames.

    Returns
    -------
    np.ndarray, shape (3,)
        The same vector in the other frame.
    """
    return _SWAP_ENU_NED @ np.asarray(vector, dtype=float)


def ned_frd_rotation_from_enu_flu(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Attitude of a FRD body in NED from that of the same body (FLU) in ENU.

    Parameters
    ----------
    quaternion_xyzw : array-like, shape (4,)
        Rotation body FLU -> world ENU, ``[x, y, z, w]``.

    Returns
    -------
    np.ndarray, shape (3, 3)
        ``R_ned_frd = T R_enu_flu F`` (maps FRD body vectors to NED).
    """
    return _SWAP_ENU_NED @ matrix_from_quaternion_xyzw(quaternion_xyzw) @ _FLIP_FLU_FRD


def _quaternion_wxyz_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` (w >= 0) of a rotation matrix (Shepperd's method)."""
    r = rotation
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    candidates = np.array([trace, r[0, 0], r[1, 1], r[2, 2]])
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + trace, 1e-12))
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s,
                      (r[1, 0] - r[0, 1]) / s])
    elif k == 1:
        s = 2.0 * math.sqrt(max(1.0 + r[0, 0] - r[1, 1] - r[2, 2], 1e-12))
        q = np.array([(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s,
                      (r[0, 2] + r[2, 0]) / s])
    elif k == 2:
        s = 2.0 * math.sqrt(max(1.0 + r[1, 1] - r[0, 0] - r[2, 2], 1e-12))
        q = np.array([(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s,
                      (r[1, 2] + r[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(max(1.0 + r[2, 2] - r[0, 0] - r[1, 1], 1e-12))
        q = np.array([(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s,
                      (r[1, 2] + r[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q
