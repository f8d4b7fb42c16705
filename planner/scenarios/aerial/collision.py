"""The aerial collision model: the swept clearance of a sampled motion.

The exact envelope clearance of :mod:`.geometry` at every sample, minus half of the largest
envelope-point displacement to a neighbouring sample, ``D_k = |p_{k+1} - p_k| + rho |psi_{k+1} -
psi_k|`` with ``rho = L/2 + r_s``: the signed distance is 1-Lipschitz, so this is a lower bound of
the clearance of the whole motion interpolated linearly between samples, not only at the samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pdmp._checks import as_matrix
from planner.scenarios.aerial.geometry import (
    Box,
    Obstacle,
    envelope_clearance,
    obstacle_signed_distances,
    point_box_signed_distance,
    point_cylinder_signed_distance,
)
from planner.scenarios.aerial.settings import AerialGeometry

__all__ = ["envelope_steps", "chord_samples", "swept_clearance", "swept_clearance_margin"]


def envelope_steps(positions: np.ndarray, geometry: AerialGeometry) -> np.ndarray:
    """Half the largest envelope-point displacement next to each sample.

    Parameters
    ----------
    positions : (K + 1, >= 4) trajectory.

    Returns
    -------
    (K + 1,) ``h_k = max(D_{k-1}, D_k) / 2`` with ``D_k = |p_{k+1} - p_k| + (L/2 + r_s)
    |psi_{k+1} - psi_k|`` (module docstring), metres.
    """
    positions = np.asarray(positions, dtype=float)
    if positions.shape[0] < 2:
        return np.zeros(positions.shape[0])
    steps = (np.linalg.norm(np.diff(positions[:, :3], axis=0), axis=1)
             + geometry.reach_m * np.abs(np.diff(positions[:, 3])))
    padded = np.concatenate([[0.0], steps, [0.0]])
    return 0.5 * np.maximum(padded[:-1], padded[1:])


def chord_samples(positions: np.ndarray, geometry: AerialGeometry,
                  max_step_m: float) -> np.ndarray:
    """The same piecewise-linear motion, sampled so that no step's ``D_k`` exceeds ``max_step_m``.

    Parameters
    ----------
    positions : np.ndarray, shape (K + 1, C)
        The motion (C >= 4: ``x, y, z, psi``, world frame), metres and radians.
    geometry : AerialGeometry
        The envelope (its reach weighs the yaw in ``D_k``, :func:`envelope_steps`).
    max_step_m : float
        Largest ``D_k`` left, metres (> 0; to a relative 1e-9).

    Returns
    -------
    np.ndarray, shape (M + 1, C)
        ``positions`` itself when every step is short enough; else each longer step cut into
        ``ceil(D_k / max_step_m)`` equal pieces of its chord (every column interpolated
        linearly, as the agents follow a plan), the original samples kept.
    """
    positions = as_matrix(positions, "positions")
    if not max_step_m > 0.0:
        raise ValueError(f"max_step_m: must be > 0, got {max_step_m!r}")
    if positions.shape[0] < 2:
        return positions
    steps = (np.linalg.norm(np.diff(positions[:, :3], axis=0), axis=1)
             + geometry.reach_m * np.abs(np.diff(positions[:, 3])))
    # a step within round-off of the limit stays whole (the bound holds either way)
    pieces = np.maximum(np.ceil(steps / max_step_m - 1e-9), 1.0).astype(int)
    if np.all(pieces == 1):
        return positions
    step_of = np.repeat(np.arange(len(steps)), pieces)
    first = np.repeat(np.cumsum(pieces) - pieces, pieces)
    fractions = (np.arange(len(step_of)) - first) / np.repeat(pieces, pieces)
    start = positions[step_of]
    dense = start + fractions[:, None] * (positions[step_of + 1] - start)
    return np.vstack([dense, positions[-1:]])


def swept_clearance(
    positions: np.ndarray, obstacles: Sequence[Obstacle], geometry: AerialGeometry,
    max_step_m: float | None = None,
) -> float:
    """Lower bound of the envelope clearance of the whole interpolated motion, metres.

    ``min_k (c_k - h_k)`` with ``c_k`` the exact clearance at sample k and ``h_k`` from
    :func:`envelope_steps`; +inf without obstacles. ``positions`` (K + 1, >= 4). With
    ``max_step_m``, on :func:`chord_samples` of the motion: the same motion, the bound's slack
    at most ``max_step_m / 2`` whatever the plan's sample count.
    """
    positions = as_matrix(positions, "positions")
    if not obstacles:
        return math.inf
    if max_step_m is not None:
        positions = chord_samples(positions, geometry, max_step_m)
    gaps = envelope_clearance(positions[:, :3], positions[:, 3], obstacles, geometry)
    return float(np.min(gaps - envelope_steps(positions, geometry)))


_COARSE_STRIDE = 10


def _point_distance(points: np.ndarray, obstacle: Obstacle) -> np.ndarray:
    if isinstance(obstacle, Box):
        return point_box_signed_distance(points, obstacle)
    return point_cylinder_signed_distance(points, obstacle)


def _upper_bounds(centre: np.ndarray, yaw: np.ndarray, obstacle: Obstacle,
                  geometry: AerialGeometry, at_centre: np.ndarray) -> np.ndarray:
    """(T,) clearances of envelope parts (both spheres, the centre on the capsule): each is an
    upper bound of the envelope clearance."""
    offset = geometry.half_length_m * np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)],
                                               axis=-1)
    spheres = np.minimum(_point_distance(centre - offset, obstacle),
                         _point_distance(centre + offset, obstacle)) - geometry.sphere_radius_m
    return np.minimum(spheres, at_centre - geometry.capsule_radius_m)


def _upper_bound_margin(poses: np.ndarray, obstacles: Sequence[Obstacle],
                        geometry: AerialGeometry, required_m: float) -> float:
    """Least upper bound minus ``required_m`` over some poses (P, 4): < 0 proves a rejection."""
    value = math.inf
    for obstacle in obstacles:
        at_centre = _point_distance(poses[:, :3], obstacle)
        upper = _upper_bounds(poses[:, :3], poses[:, 3], obstacle, geometry, at_centre)
        value = min(value, float(np.min(upper)) - required_m)
    return value


def swept_clearance_margin(
    positions: np.ndarray,
    obstacles: Sequence[Obstacle],
    geometry: AerialGeometry,
    required_m: float,
) -> float:
    """Fast acceptance value: ``>= 0`` exactly when ``swept_clearance >= required_m``.

    Cheap bounds decide most samples: all of the envelope lies within ``rho = L/2 + r_s`` of the
    object centre (``sd(centre) - rho`` is a lower bound of the clearance), and the two spheres
    and the centre itself are parts of the envelope (their clearances are upper bounds). A sample
    whose upper bound fails rejects the motion at once (the value returned is then an upper bound
    of the true one, below 0); only samples left undecided get the exact capsule distance.

    Parameters
    ----------
    positions : (K + 1, >= 4) trajectory.
    obstacles : the obstacles to clear.
    required_m : required swept clearance.

    Returns
    -------
    float with the sign of ``min_k(c_k - h_k) - required_m``: when >= 0 a lower bound of it,
    when < 0 an upper bound (the check stops at the first failing bound).
    """
    positions = np.asarray(positions, dtype=float)
    if not obstacles:
        return math.inf
    # most rejected motions fail the upper bounds clearly: try every tenth sample first
    coarse = positions[::_COARSE_STRIDE, :4]
    coarse_value = _upper_bound_margin(coarse, obstacles, geometry, required_m)
    if coarse_value < 0.0:
        return coarse_value
    half_steps = envelope_steps(positions, geometry)
    centre, yaw = positions[:, :3], positions[:, 3]
    need = required_m + half_steps
    value = math.inf
    for obstacle in obstacles:
        at_centre = _point_distance(centre, obstacle)
        upper = _upper_bounds(centre, yaw, obstacle, geometry, at_centre)
        if np.any(upper < need):
            return float(np.min(upper - need))
        lower = at_centre - geometry.reach_m
        undecided = lower < need
        decided_value = np.min(lower[~undecided] - need[~undecided]) if np.any(~undecided) \
            else math.inf
        value = min(value, float(decided_value))
        if np.any(undecided):
            exact = obstacle_signed_distances(centre[undecided], yaw[undecided], obstacle,
                                              geometry).min(axis=1)
            value = min(value, float(np.min(exact - need[undecided])))
    return value
