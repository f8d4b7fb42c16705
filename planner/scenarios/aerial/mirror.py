"""The mirror symmetry of the aerial scenario behind its time-reversed fallback.

The scenario is symmetric under the mirror ``x -> -x`` with start and goal swapped: a motion
planned in the mirrored environment (:func:`mirror_environment`), mirrored back
(:func:`mirror_states`) and run backwards (:func:`reverse_trajectory`) goes from the start to the
goal through the same free space
(:meth:`planner.scenarios.aerial.scenario.AerialTransport.plan_reversed`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from planner.scenarios.aerial.environment import obstacle_to_json, obstacles_of
from planner.scenarios.aerial.geometry import Box, Cylinder

__all__ = ["mirror_states", "mirror_environment", "reverse_trajectory"]


def mirror_states(states: np.ndarray) -> np.ndarray:
    """The mirror ``R`` of configurations (or velocities) (T, 7) across the plane ``x = 0``.

    ``x -> -x``, ``psi -> -psi`` (the bar direction ``(cos psi, sin psi)`` mirrors to
    ``(-cos psi, sin psi)``, which is the bar at ``-psi`` with the two vehicles swapped), and the
    vehicles' joints swap: ``eta11 <-> eta21``, ``eta12`` unchanged (the flatness tilt of
    :func:`.geometry.flat_body_tilt` changes sign, and ``eta11 = eta_nom + theta`` while
    ``eta21 = eta_nom - theta``). ``R`` is linear and its own inverse.
    """
    states = np.asarray(states, dtype=float)
    mirrored = states.copy()
    mirrored[..., 0] = -states[..., 0]
    mirrored[..., 3] = -states[..., 3]
    mirrored[..., 4], mirrored[..., 6] = states[..., 6], states[..., 4]
    return mirrored


def mirror_environment(env: Mapping[str, Any]) -> dict:
    """The mirrored environment: start and goal swapped, everything mirrored across ``x = 0``."""
    def pose(values: Sequence[float]) -> list[float]:
        return [-float(values[0]), float(values[1]), float(values[2]), -float(values[3])]

    mirrored = {"start": pose(env["goal"]), "goal": pose(env["start"]), "obstacles": []}
    for obstacle in obstacles_of(env):
        if isinstance(obstacle, Box):
            centre = (-obstacle.center[0], obstacle.center[1], obstacle.center[2])
            mirrored["obstacles"].append(obstacle_to_json(Box(centre, obstacle.half_size)))
        else:
            centre = (-obstacle.center[0], obstacle.center[1])
            mirrored["obstacles"].append(obstacle_to_json(
                Cylinder(centre, obstacle.radius, obstacle.z_min, obstacle.z_max)))
    return mirrored


def reverse_trajectory(
    positions: np.ndarray, start_state: np.ndarray, window: int
) -> tuple[np.ndarray, np.ndarray]:
    """Mirror and time-reverse a trajectory, then blend its beginning onto the start at rest.

    Parameters
    ----------
    positions : (K + 1, 7) the mirrored-environment motion ``q'``.
    start_state : (7,) the start of the original motion.
    window : samples ``W`` of the blend.

    Returns
    -------
    positions : (K + 1, 7) ``q_k = R q'_{K-k} + dp h00(k / W) + W dd h10(k / W)`` for ``k < W``
        (``h00 = 2u^3 - 3u^2 + 1``, ``h10 = u^3 - 2u^2 + u``, cubic Hermite), with
        ``dp = start - R q'_K`` and ``dd = -(R q'_{K-1} - R q'_K)`` (per-sample displacement):
        the first sample is the start and the first step is zero, as for a start at rest.
    correction_rate : (K + 1, 7) the blend's change per sample (divide by ``dt`` for velocity).
    """
    reversed_states = mirror_states(np.asarray(positions, dtype=float)[::-1])
    count = reversed_states.shape[0]
    window = int(min(max(window, 2), count - 1))
    offset = np.asarray(start_state, dtype=float) - reversed_states[0]
    step = -(reversed_states[1] - reversed_states[0])
    u = np.clip(np.arange(count) / window, 0.0, 1.0)
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    dh00, dh10 = (6 * u**2 - 6 * u) / window, 3 * u**2 - 4 * u + 1
    inside = (np.arange(count) < window)[:, None]
    correction = np.where(inside, offset * h00[:, None] + window * step * h10[:, None], 0.0)
    rate = np.where(inside, offset * dh00[:, None] + step * dh10[:, None], 0.0)
    return reversed_states + correction, rate
