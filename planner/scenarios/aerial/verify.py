"""Verification of a planned motion on the whole envelope, between the samples too.

The envelope of :mod:`.geometry` is the bar's capsule (radius ``r_c`` around the segment between
the grasp points) and one sphere (radius ``r_s``) at each grasp point enclosing that vehicle, its
arm at any joint angles (the chain body -> shoulder -> elbow -> gripper is
``d_m + l_1 + l_2 = 0.30 m`` long with the default geometry, inside ``r_s = 0.35 m``) and its
rotors' hub. Its clearance to an obstacle is

.. math::

    c(q) = \\min\\left(sd(c_1) - r_s,\\; sd(c_2) - r_s,\\;
           \\min_{u \\in [0, 1]} sd((1 - u) c_1 + u c_2) - r_c\\right),
    \\qquad c_{1,2} = p \\mp \\tfrac{L}{2} [\\cos\\psi, \\sin\\psi, 0]^T.

Lipschitz bound. ``sd`` is 1-Lipschitz, and every point the minimum runs over (the grasp points
and the bar's segment points) lies within ``L/2`` of the centre, so a change ``(dp, dpsi)`` of the
pose moves each of them by at most ``|dp| + (L/2) |dpsi|`` and changes ``c`` by at most that. Along
the piecewise-linear motion between samples ``k`` and ``k + 1`` (the trajectory as sent), with
``D_k = |p_{k+1} - p_k| + (L/2) |psi_{k+1} - psi_k|``, every pose is within ``s`` of sample ``k``
and ``D_k - s`` of sample ``k + 1`` for some ``s in [0, D_k]``, hence

.. math::

    \\min_{\\text{segment } k} c \\ge \\tfrac12 \\left(c_k + c_{k+1} - D_k\\right).

The same holds for a run of samples ``[i, j]`` with ``D = sum_{k=i}^{j-1} D_k``: no collision can
hide between two checked samples.

Coarse to fine. :class:`EnvelopeVerifier` first bounds runs of ``stride`` samples from their end
samples only, with cheap bounds of ``c`` (five points along the bar below, the
spheres' and centre's own clearances above, the exact capsule only where those do not decide,
:meth:`EnvelopeVerifier._bounds`);
only the runs this does not prove are refined sample by sample. The answer is exact in sign: a
motion is accepted only when the bound proves ``min c >= required`` over the whole horizon, and
a sample whose *exact* clearance is below ``required`` rejects it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from planner.scenarios.aerial.geometry import (
    Box,
    Obstacle,
    obstacle_signed_distances,
    point_box_signed_distance,
    point_cylinder_signed_distance,
)
from planner.scenarios.aerial.settings import AerialGeometry

__all__ = ["EnvelopeVerifier", "segment_bound"]


def _point_distance(points: np.ndarray, obstacle: Obstacle) -> np.ndarray:
    if isinstance(obstacle, Box):
        return point_box_signed_distance(points, obstacle)
    return point_cylinder_signed_distance(points, obstacle)


def segment_bound(clearance: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Lower bounds (K,) of the clearance over each run between consecutive checked samples.

    Parameters
    ----------
    clearance : (K + 1,) lower bounds of the clearance at the checked samples, metres.
    steps : (K,) Lipschitz lengths ``D`` of the runs between them, metres.

    Returns
    -------
    (K,) ``(c_k + c_{k+1} - D_k) / 2`` (module docstring).
    """
    return 0.5 * (clearance[:-1] + clearance[1:] - steps)


class EnvelopeVerifier:
    """Proves (or refutes) ``min c >= required_m`` over a whole motion among obstacles.

    Parameters
    ----------
    obstacles : boxes and vertical cylinders (world frame).
    geometry : the envelope (``L``, ``r_s``, ``r_c``).
    required_m : clearance the whole motion must keep, metres.
    stride : samples per coarse run.
    """

    def __init__(self, obstacles: Sequence[Obstacle], geometry: AerialGeometry,
                 required_m: float, stride: int = 8) -> None:
        if not (math.isfinite(required_m) and required_m >= 0.0):
            raise ValueError(f"required_m: must be >= 0, got {required_m!r}")
        if int(stride) < 1:
            raise ValueError(f"stride: must be >= 1, got {stride!r}")
        self.obstacles = tuple(obstacles)
        self.geometry = geometry
        self.required_m = float(required_m)
        self.stride = int(stride)
        self._half = geometry.half_length_m
        self._fractions = geometry.half_length_m * np.linspace(-1.0, 1.0, 5)
        self._capsule_slack = geometry.half_length_m / 4.0 + geometry.capsule_radius_m

    def steps(self, positions: np.ndarray) -> np.ndarray:
        """(K,) ``D_k = |p_{k+1} - p_k| + (L/2) |psi_{k+1} - psi_k|`` of (K + 1, >= 4) poses."""
        delta = np.diff(positions[:, :4], axis=0)
        return np.sqrt(np.einsum("ij,ij->i", delta[:, :3], delta[:, :3])) \
            + self._half * np.abs(delta[:, 3])

    def exact(self, poses: np.ndarray) -> np.ndarray:
        """(P,) exact envelope clearance of poses (P, >= 4) to the nearest obstacle."""
        result = np.full(poses.shape[0], np.inf)
        for obstacle in self.obstacles:
            parts = obstacle_signed_distances(poses[:, :3], poses[:, 3], obstacle, self.geometry)
            result = np.minimum(result, parts.min(axis=1))
        return result

    def _bounds(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cheap (lower, upper) bounds (P,) of the clearance of poses (P, >= 4).

        Five points along the bar, ``u = 0, 1/4, ..., 1``: the two ends are the sphere centres
        (their clearances are exact parts of ``c``, so also upper bounds), and every segment
        point lies within ``L/8`` of one of the five, so ``min_j sd(p_j) - L/8 - r_c`` bounds the
        capsule part from below.
        """
        geometry = self.geometry
        count = poses.shape[0]
        lower = np.full(count, np.inf)
        upper = np.full(count, np.inf)
        direction = np.stack([np.cos(poses[:, 3]), np.sin(poses[:, 3]), np.zeros(count)], axis=1)
        points = poses[None, :, :3] + self._fractions[:, None, None] * direction[None]  # (5, P, 3)
        for obstacle in self.obstacles:
            distance = _point_distance(points, obstacle)  # (5, P)
            spheres = np.minimum(distance[0], distance[-1]) - geometry.sphere_radius_m
            capsule = distance.min(axis=0) - self._capsule_slack
            lower = np.minimum(lower, np.minimum(spheres, capsule))
            upper = np.minimum(upper, np.minimum(spheres,
                                                 distance[2] - geometry.capsule_radius_m))
        return lower, upper

    def _clearance(self, poses: np.ndarray, need: np.ndarray) -> np.ndarray:
        """Lower bounds of the clearance of poses (P, >= 4): the cheap lower bound where it
        reaches ``need`` (P,), the exact clearance elsewhere."""
        lower, upper = self._bounds(poses)
        result = lower.copy()
        open_ = lower < need
        if np.any(upper < need):
            # a sample whose upper bound fails either rejects the motion (exact below required)
            # or is refined below: its exact value is needed, and no other
            open_ |= upper < need
        if np.any(open_):
            result[open_] = self.exact(poses[open_])
        return result

    def margin(self, positions: np.ndarray) -> float:
        """A value with the sign of ``(proven min clearance) - required_m``.

        Parameters
        ----------
        positions : (K + 1, >= 4) the motion ``[x, y, z, psi, ...]`` (world frame).

        Returns
        -------
        ``>= 0``: the bound of the module docstring proves the whole piecewise-linear motion
        keeps ``required_m`` (the value is a lower bound of its excess); ``< 0``: not proven (an
        exact sample below ``required_m`` or a run the bound does not prove at full resolution).
        """
        if not self.obstacles:
            return math.inf
        positions = np.asarray(positions, dtype=float)
        steps = self.steps(positions)
        count = positions.shape[0]
        coarse = np.unique(np.append(np.arange(0, count, self.stride), count - 1))
        run_steps = np.add.reduceat(steps, coarse[:-1]) if len(coarse) > 1 else np.zeros(0)
        required = self.required_m
        # a coarse sample needs at least `required + D / 2` of the runs on either side
        halo = np.zeros(len(coarse))
        if len(run_steps):
            halo[:-1] = np.maximum(halo[:-1], run_steps)
            halo[1:] = np.maximum(halo[1:], run_steps)
        need = required + 0.5 * halo
        coarse_clearance = self._clearance(positions[coarse], need)
        if np.min(coarse_clearance) < required:  # exact there: the cheap bound never is
            return float(np.min(coarse_clearance) - required)
        if len(run_steps) == 0:
            return float(coarse_clearance[0] - required)
        run_bound = segment_bound(coarse_clearance, run_steps) - required
        value = float(np.min(run_bound[run_bound >= 0.0])) if np.any(run_bound >= 0.0) \
            else math.inf
        failing = np.flatnonzero(run_bound < 0.0)
        if failing.size == 0:
            return value
        # refine the runs left unproven, all at once: every sample in them, with its own need
        marks = np.zeros(count, dtype=int)
        np.add.at(marks, coarse[failing], 1)
        np.add.at(marks, coarse[failing + 1], -1)
        in_run = np.cumsum(marks)[:-1] > 0  # (K,) steps inside an unproven run
        samples = np.flatnonzero(np.append(in_run, False) | np.insert(in_run, 0, False))
        halo = np.maximum(np.append(steps, 0.0)[samples], np.insert(steps, 0, 0.0)[samples])
        fine = self._clearance(positions[samples], required + 0.5 * halo)
        if np.min(fine) < required:  # exact there
            return float(np.min(fine) - required)
        clearance = np.full(count, np.inf)
        clearance[samples] = fine
        bound = segment_bound(clearance, steps)[in_run] - required
        return min(value, float(np.min(bound)))

    def certified_clearance(self, positions: np.ndarray) -> float:
        """The bound of the module docstring at full resolution: a lower bound (m) of the
        clearance of the whole piecewise-linear motion (+inf without obstacles)."""
        if not self.obstacles:
            return math.inf
        positions = np.asarray(positions, dtype=float)
        clearance = self.exact(positions)
        if positions.shape[0] < 2:
            return float(clearance[0])
        return float(np.min(segment_bound(clearance, self.steps(positions))))
