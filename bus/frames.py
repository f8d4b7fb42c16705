"""Rotation helpers over numpy arrays (quaternions in PyBullet's x, y, z, w order).

Conventions: a rotation matrix ``R`` maps body-frame vectors to the world frame (ENU),
``v_world = R @ v_body``; yaw ``psi`` is the rotation about world z, counter-clockwise from x.
"""

from __future__ import annotations

import math

import numpy as np


def matrix_from_quaternion_xyzw(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion.

    Parameters
    ----------
    quaternion_xyzw : np.ndarray, shape (4,)
        Quaternion ``[x, y, z, w]``; it is normalized first.

    Returns
    -------
    np.ndarray, shape (3, 3)
        ``R`` with ``v_world = R @ v_body``.
    """
    q = np.asarray(quaternion_xyzw, dtype=float)
    norm = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"quaternion_xyzw: must be a finite non-zero 4-vector, got {q!r}")
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_xyzw_from_yaw(yaw_rad: float) -> np.ndarray:
    """Quaternion of a rotation by ``yaw_rad`` about world z.

    Returns
    -------
    np.ndarray, shape (4,)
        ``[0, 0, sin(psi/2), cos(psi/2)]``.
    """
    half = 0.5 * float(yaw_rad)
    return np.array([0.0, 0.0, np.sin(half), np.cos(half)])


def wrap_angle(angle_rad: float) -> float:
    """``angle_rad`` mapped into ``[-pi, pi)`` [rad]: the stack's one wrap, the convention of
    the method's ``pdmp.wrap_angle`` (scalar, as it runs in control cycles; bus imports nothing
    of pdmp). ``math.remainder`` is exact (IEEE remainder), so no round-off creeps in.
    """
    wrapped = math.remainder(angle_rad, math.tau)
    return -math.pi if wrapped == math.pi else wrapped


def yaw_from_quaternion_xyzw(quaternion_xyzw: np.ndarray) -> float:
    """Yaw (rotation about world z of the body x axis) of a unit quaternion, in ``(-pi, pi]``.

    ``psi = atan2(R[1, 0], R[0, 0]) = atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))``; scalar
    arithmetic, as it runs in every agent's control cycle.
    """
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_conjugate_xyzw(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion, shape (4,): ``[-x, -y, -z, w]``."""
    q = np.asarray(quaternion_xyzw, dtype=float)
    return np.array([-q[0], -q[1], -q[2], q[3]])


def vee(skew_matrix: np.ndarray) -> np.ndarray:
    """Vector ``a`` of a skew-symmetric matrix ``[a]_x`` (shape (3, 3) -> shape (3,))."""
    return np.array([skew_matrix[2, 1], skew_matrix[0, 2], skew_matrix[1, 0]])


def rotation_about_y(angle_rad: float) -> np.ndarray:
    """Rotation matrix about the y axis, shape (3, 3)."""
    cos_a, sin_a = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[cos_a, 0.0, sin_a], [0.0, 1.0, 0.0], [-sin_a, 0.0, cos_a]])


def rotation_about_z(angle_rad: float) -> np.ndarray:
    """Rotation matrix about the z axis, shape (3, 3)."""
    cos_a, sin_a = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[cos_a, -sin_a, 0.0], [sin_a, cos_a, 0.0], [0.0, 0.0, 1.0]])
