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

Subdivision. Where a step's two samples clear the requirement but the bound of the step does
not (a slack of ``D_k / 2`` at most), its chord is cut into 4, then 16 pieces: the poses
interpolated linearly between the two samples, the motion the agents follow, each piece with
the bound above and ``D_k / m`` (an exact pose below the requirement refutes the motion). The
plan's sample count then costs acceptance nothing a finer grid would keep.

Coarse to fine. :class:`EnvelopeVerifier` first bounds runs of ``stride`` samples from their end
samples only, with a cheap lower bound of ``c`` (five points along the bar,
:meth:`EnvelopeVerifier._lower_bound`), the exact clearance only where that bound does not reach
what the runs beside the sample need; only the runs this does not prove are refined sample by
sample. The answer is exact in sign: a motion is accepted only when the bound proves
``min c >= required`` over the whole horizon, and a sample whose *exact* clearance is below
``required`` rejects it.

Cost. A plan is checked once per class tried, online, on about 130 coarse poses of a 1001-sample
motion among one or a few boxes: the time is the number of numpy calls, not their arithmetic.
Boxes keep their centre and half sizes as floats, the bar's points are built per coordinate
(no (5, P, 3) stack), the coarse sample indices are cached per motion length, and the planning
bounds check of the scenario reads the column extremes (:meth:`EnvelopeVerifier.margin` computes
the same values in the same order as before, to round-off of sums of three squares).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from pdmp._checks import non_negative_number
from planner.scenarios.aerial.geometry import (
    Box,
    Obstacle,
    obstacle_signed_distances,
    point_cylinder_signed_distance,
)
from planner.scenarios.aerial.settings import AerialGeometry

__all__ = ["EnvelopeVerifier", "segment_bound", "horizontal_segment_box_distance"]

_CROSSINGS = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))
_SUBDIVISIONS = (4, 16)  # pieces per step a step's chord is cut into, in turn


def horizontal_segment_box_distance(start: np.ndarray, end: np.ndarray, box: Box) -> np.ndarray:
    """Exact ``min_u sd_box((1 - u) start + u end)`` for horizontal segments, (T,).

    With the segment at height ``z`` the axial excess ``e_z = |z - c_z| - h_z`` is constant, so
    the 3-D minimum follows from the 2-D one ``s_2`` of the footprint rectangle:
    ``hypot(s_2, max(e_z, 0))`` when ``s_2 > 0``, else ``e_z`` when ``e_z > 0``, else
    ``max(s_2, e_z)``. ``s_2`` is attained at an end, at the projection of a rectangle corner (a
    segment outside a convex polygon is nearest it at an end or a vertex), or, inside, at a kink
    of ``max(|x - c_x| - h_x, |y - c_y| - h_y)``: a zero of ``x - c_x`` or ``y - c_y`` or a
    crossing of two of its four planes; all twelve are evaluated.

    Parameters
    ----------
    start, end : (T, 3) segment ends with equal z (world frame), metres.
    """
    box_floats = (*(float(v) for v in box.center), *(float(v) for v in box.half_size))
    return _segment_box_distance(start[:, 0], start[:, 1], end[:, 0], end[:, 1], start[:, 2],
                                 box_floats)


_CORNERS_X = np.array([1.0, 1.0, -1.0, -1.0])
_CORNERS_Y = np.array([1.0, -1.0, 1.0, -1.0])
_SIGNS_X = np.array([sign_x for sign_x, _ in _CROSSINGS])
_SIGNS_Y = np.array([sign_y for _, sign_y in _CROSSINGS])


def _segment_box_distance(x1: np.ndarray, y1: np.ndarray, x2: np.ndarray, y2: np.ndarray,
                          z: np.ndarray, box: tuple[float, float, float, float, float, float]
                          ) -> np.ndarray:
    """:func:`horizontal_segment_box_distance` of segments given by their ends' coordinates
    (T,) each, the box as ``(c_x, c_y, c_z, h_x, h_y, h_z)``: the twelve candidates as one
    (T, 12) array."""
    c_x, c_y, c_z, h_x, h_y, h_z = box
    a_x, a_y = (x1 - c_x)[:, None], (y1 - c_y)[:, None]
    d_x, d_y = (x2 - x1)[:, None], (y2 - y1)[:, None]
    length_sq = d_x * d_x + d_y * d_y
    safe = np.where(length_sq > 0.0, length_sq, 1.0)
    u = np.empty((len(x1), 12))
    u[:, 0] = 0.0
    u[:, 1] = 1.0
    # the projections of the four corners, then the kinks (zeros and crossings)
    u[:, 2:6] = ((h_x * _CORNERS_X - a_x) * d_x + (h_y * _CORNERS_Y - a_y) * d_y) / safe
    with np.errstate(divide="ignore", invalid="ignore"):
        u[:, 6:7] = -a_x / d_x
        u[:, 7:8] = -a_y / d_y
        u[:, 8:] = (h_x - h_y - _SIGNS_X * a_x + _SIGNS_Y * a_y) / (_SIGNS_X * d_x
                                                                     - _SIGNS_Y * d_y)
    u = np.where(np.isfinite(u), np.clip(u, 0.0, 1.0), 0.0)  # (T, 12)
    e_x = np.abs(a_x + u * d_x) - h_x
    e_y = np.abs(a_y + u * d_y) - h_y
    p_x, p_y = np.maximum(e_x, 0.0), np.maximum(e_y, 0.0)
    planar = np.min(np.sqrt(p_x * p_x + p_y * p_y) + np.minimum(np.maximum(e_x, e_y), 0.0),
                    axis=1)
    axial = np.abs(z - c_z) - h_z
    return np.where(planar > 0.0, np.hypot(planar, np.maximum(axial, 0.0)),
                    np.where(axial > 0.0, axial, np.maximum(planar, axial)))


def _box_distance(x: np.ndarray, y: np.ndarray, z: np.ndarray,
                  box: tuple[float, float, float, float, float, float]) -> np.ndarray:
    """Signed distance to a box ``(c_x, c_y, c_z, h_x, h_y, h_z)`` of points given by their
    coordinates (broadcast together): :func:`_point_distance`'s formula per coordinate."""
    c_x, c_y, c_z, h_x, h_y, h_z = box
    e_x = np.abs(x - c_x) - h_x
    e_y = np.abs(y - c_y) - h_y
    e_z = np.abs(z - c_z) - h_z
    p_x, p_y, p_z = np.maximum(e_x, 0.0), np.maximum(e_y, 0.0), np.maximum(e_z, 0.0)
    outside = np.sqrt(p_x * p_x + p_y * p_y + p_z * p_z)
    return outside + np.minimum(np.maximum(np.maximum(e_x, e_y), e_z), 0.0)


def _point_distance(points: np.ndarray, obstacle: Obstacle) -> np.ndarray:
    """Signed distance of points (..., 3): :func:`.geometry.point_box_signed_distance` (the
    same formula without ``np.linalg.norm``'s overhead) or the cylinder's."""
    if isinstance(obstacle, Box):
        excess = np.abs(points - np.asarray(obstacle.center)) - np.asarray(obstacle.half_size)
        positive = np.maximum(excess, 0.0)
        return (np.sqrt(np.einsum("...i,...i->...", positive, positive))
                + np.minimum(np.max(excess, axis=-1), 0.0))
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


@functools.lru_cache(maxsize=64)
def _coarse_samples(count: int, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The coarse sample indices (every ``stride``-th and the last) of a motion of ``count``
    samples, the starts of their runs and the run of each step (K,). Cached across verifiers:
    a verifier is made per environment, a motion's length repeats (read-only arrays)."""
    coarse = np.unique(np.append(np.arange(0, count, stride), count - 1))
    run_of_step = np.repeat(np.arange(len(coarse) - 1), np.diff(coarse))
    arrays = (coarse, coarse[:-1], run_of_step)
    for array in arrays:
        array.flags.writeable = False
    return arrays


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
        non_negative_number(required_m, "required_m")
        if int(stride) < 1:
            raise ValueError(f"stride: must be >= 1, got {stride!r}")
        self.obstacles = tuple(obstacles)
        self.geometry = geometry
        self.required_m = float(required_m)
        self.stride = int(stride)
        self._half = geometry.half_length_m
        self._fractions = geometry.half_length_m * np.linspace(-1.0, 1.0, 5)
        self._fraction_column = self._fractions[:, None]
        self._capsule_slack = geometry.half_length_m / 4.0 + geometry.capsule_radius_m
        # boxes as six floats (centre, half sizes): no conversion per call
        self._boxes = [None if not isinstance(o, Box) else
                       (*(float(v) for v in o.center), *(float(v) for v in o.half_size))
                       for o in self.obstacles]

    def steps(self, positions: np.ndarray) -> np.ndarray:
        """(K,) ``D_k = |p_{k+1} - p_k| + (L/2) |psi_{k+1} - psi_k|`` of (K + 1, >= 4) poses."""
        delta = np.diff(positions[:, :4], axis=0)
        d_x, d_y, d_z = delta[:, 0], delta[:, 1], delta[:, 2]
        return np.sqrt(d_x * d_x + d_y * d_y + d_z * d_z) + self._half * np.abs(delta[:, 3])

    def exact(self, poses: np.ndarray) -> np.ndarray:
        """(P,) exact envelope clearance of poses (P, >= 4) to the nearest obstacle."""
        result = np.full(poses.shape[0], np.inf)
        geometry = self.geometry
        # the grasp points (the bar's ends) per coordinate; z is the centre's
        offset_x, offset_y = self._half * np.cos(poses[:, 3]), self._half * np.sin(poses[:, 3])
        x1, y1 = poses[:, 0] - offset_x, poses[:, 1] - offset_y
        x2, y2 = poses[:, 0] + offset_x, poses[:, 1] + offset_y
        z = poses[:, 2]
        for obstacle, box in zip(self.obstacles, self._boxes, strict=True):
            if box is not None:
                spheres = np.minimum(_box_distance(x1, y1, z, box), _box_distance(x2, y2, z, box))
                capsule = _segment_box_distance(x1, y1, x2, y2, z, box)
                parts = np.minimum(spheres - geometry.sphere_radius_m,
                                   capsule - geometry.capsule_radius_m)
            else:
                parts = obstacle_signed_distances(poses[:, :3], poses[:, 3], obstacle,
                                                  geometry).min(axis=1)
            result = np.minimum(result, parts)
        return result

    def _bounds(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cheap (lower, upper) bounds (P,) of the clearance of poses (P, >= 4).

        Five points along the bar, ``u = 0, 1/4, ..., 1``: the two ends are the sphere centres
        (their clearances are exact parts of ``c``, so also upper bounds), and every segment
        point lies within ``L/8`` of one of the five, so ``min_j sd(p_j) - L/8 - r_c`` bounds the
        capsule part from below; ``sd`` of the middle point minus ``r_c`` bounds it from above.
        """
        lower, distances, _ = self._lower_bound(poses)
        upper = np.full(poses.shape[0], np.inf)
        for distance in distances:
            spheres = np.minimum(distance[0], distance[-1]) - self.geometry.sphere_radius_m
            upper = np.minimum(upper, np.minimum(spheres,
                                                 distance[2] - self.geometry.capsule_radius_m))
        return lower, upper

    def _lower_bound(self, poses: np.ndarray
                     ) -> tuple[np.ndarray, list[np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """The lower bound of :meth:`_bounds` (P,), the (5, P) signed distances of the five bar
        points to each obstacle, and the points' x and y (5, P) (their z is the centre's)."""
        cos, sin = np.cos(poses[:, 3]), np.sin(poses[:, 3])
        # the bar's points (5, P) per coordinate; z is the centre's (the bar is horizontal)
        x = poses[:, 0] + self._fraction_column * cos
        y = poses[:, 1] + self._fraction_column * sin
        z = poses[:, 2]
        lower = None
        kept = []
        for obstacle, box in zip(self.obstacles, self._boxes, strict=True):
            if box is None:
                points = np.stack([x, y, np.broadcast_to(z, x.shape)], axis=-1)
                distance = _point_distance(points, obstacle)  # (5, P)
            else:
                distance = _box_distance(x, y, z, box)
            kept.append(distance)
            spheres = np.minimum(distance[0], distance[-1]) - self.geometry.sphere_radius_m
            part = np.minimum(spheres, distance.min(axis=0) - self._capsule_slack)
            lower = part if lower is None else np.minimum(lower, part)
        return lower, kept, (x, y)

    def _refuted(self, bounds: tuple[np.ndarray, list[np.ndarray], tuple[np.ndarray, np.ndarray]]
                 ) -> float | None:
        """``min upper - required_m`` when the cheap upper bound of :meth:`_bounds` is below
        ``required_m`` at some pose of ``bounds`` (:meth:`_lower_bound`'s answer): then so is the
        exact clearance there, and the motion is refuted without an exact capsule distance.
        Else None."""
        _, distances, _ = bounds
        geometry = self.geometry
        upper = math.inf
        for distance in distances:
            spheres = min(float(distance[0].min()), float(distance[-1].min()))
            upper = min(upper, spheres - geometry.sphere_radius_m,
                        float(distance[2].min()) - geometry.capsule_radius_m)
        return upper - self.required_m if upper < self.required_m else None

    def _clearance(self, poses: np.ndarray, need: np.ndarray,
                   bounds: tuple[np.ndarray, list[np.ndarray], tuple[np.ndarray, np.ndarray]]
                   | None = None) -> np.ndarray:
        """Lower bounds of the clearance of poses (P, >= 4): the cheap lower bound where it
        reaches ``need`` (P,), the exact clearance elsewhere (``bounds``: :meth:`_lower_bound`
        of these poses, if made already).

        The exact value is needed exactly where the lower bound fails: a sample whose exact
        clearance is below ``required`` rejects the motion, one between is refined. (The
        upper bound of :meth:`_bounds` never opens another sample: per obstacle
        ``min_j sd(p_j) - L/8 - r_c <= sd(p_2) - r_c``, so lower <= upper.)
        """
        lower, distances, (x, y) = self._lower_bound(poses) if bounds is None else bounds
        result = lower.copy() if bounds is not None else lower
        open_ = np.flatnonzero(result < need)
        if not open_.size:
            return result
        if any(box is None for box in self._boxes):
            result[open_] = self.exact(poses[open_])
            return result
        # boxes: the bar's end points of the lower bound are the grasp points of :meth:`exact`
        # (``p + (-L/2) d`` and ``p + (L/2) d``, the same numbers), so their distances are the
        # spheres' parts already; only the capsule's segment distance is left to compute
        x1, y1, x2, y2 = x[0, open_], y[0, open_], x[-1, open_], y[-1, open_]
        z = poses[open_, 2]
        exact = None
        geometry = self.geometry
        for distance, box in zip(distances, self._boxes, strict=True):
            spheres = np.minimum(distance[0, open_], distance[-1, open_])
            capsule = _segment_box_distance(x1, y1, x2, y2, z, box)
            part = np.minimum(spheres - geometry.sphere_radius_m,
                              capsule - geometry.capsule_radius_m)
            exact = part if exact is None else np.minimum(exact, part)
        result[open_] = exact
        return result

    def _coarse_samples(self, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The coarse sample indices of a motion of ``count`` samples, the starts of their
        runs and the run of each step (:func:`_coarse_samples`)."""
        return _coarse_samples(count, self.stride)

    def margin(self, positions: np.ndarray) -> float:
        """A value with the sign of ``(proven min clearance) - required_m``.

        Parameters
        ----------
        positions : (K + 1, >= 4) the motion ``[x, y, z, psi, ...]`` (world frame).

        Returns
        -------
        ``>= 0``: the bound of the module docstring proves the whole piecewise-linear motion
        keeps ``required_m`` (the value is a lower bound of its excess); ``< 0``: not proven (a
        sample whose exact clearance, or an upper bound of it, is below ``required_m``: the
        value is that clearance minus ``required_m``; or a run the bound does not prove at full
        resolution).
        """
        if not self.obstacles:
            return math.inf
        positions = np.asarray(positions, dtype=float)
        count = positions.shape[0]
        coarse, starts, run_of_step = self._coarse_samples(count)
        required = self.required_m
        if len(coarse) == 1:
            return float(self._clearance(positions[coarse], np.full(1, required))[0]
                         - required)
        coarse_poses = positions[coarse]
        coarse_bounds = self._lower_bound(coarse_poses)
        refuted = self._refuted(coarse_bounds)  # a pose surely too close: no more work
        if refuted is not None:
            return refuted
        steps = self.steps(positions)
        run_steps = np.add.reduceat(steps, starts)
        # a coarse sample needs at least `required + D / 2` of the runs on either side
        halo = np.empty(len(coarse))
        halo[:-1] = run_steps
        halo[-1] = 0.0
        np.maximum(halo[1:], run_steps, out=halo[1:])
        need = required + 0.5 * halo
        coarse_clearance = self._clearance(coarse_poses, need, coarse_bounds)
        lowest = float(coarse_clearance.min())
        if lowest < required:  # exact there: the cheap bound never is
            return lowest - required
        run_bound = segment_bound(coarse_clearance, run_steps) - required
        proven = run_bound >= 0.0
        if proven.all():
            return float(run_bound.min())
        value = float(np.min(run_bound[proven])) if proven.any() else math.inf
        # refine the runs left unproven, all at once: every sample in them, with its own need
        in_run = ~proven[run_of_step]  # (K,) steps inside an unproven run
        chosen = np.zeros(count, dtype=bool)
        chosen[:-1] = in_run
        chosen[1:] |= in_run
        samples = np.flatnonzero(chosen)
        padded = np.zeros(count + 1)  # steps with a zero before the first and after the last
        padded[1:-1] = steps
        halo = np.maximum(padded[samples + 1], padded[samples])
        fine_poses = positions[samples]
        fine_bounds = self._lower_bound(fine_poses)
        refuted = self._refuted(fine_bounds)
        if refuted is not None:
            return refuted
        fine = self._clearance(fine_poses, required + 0.5 * halo, fine_bounds)
        if np.min(fine) < required:  # exact there
            return float(np.min(fine) - required)
        clearance = np.full(count, np.inf)
        clearance[samples] = fine
        bound = segment_bound(clearance, steps) - required
        run_steps_bound = bound[in_run]
        if np.all(run_steps_bound >= 0.0):
            return min(value, float(np.min(run_steps_bound)))
        value = min(value, float(np.min(run_steps_bound, initial=math.inf,
                                        where=run_steps_bound >= 0.0)))
        return min(value, self._subdivided(positions, np.flatnonzero(in_run & (bound < 0.0)),
                                           steps))

    def _subdivided(self, positions: np.ndarray, open_steps: np.ndarray,
                    steps: np.ndarray) -> float:
        """:meth:`margin` of the steps ``open_steps`` (S,) whose two samples clear ``required_m``
        but whose bound does not: each step's chord (the poses interpolated linearly between its
        two samples, the motion the agents follow) cut into ``m`` pieces, each bounded from the
        exact clearances at its ends with ``D_k / m`` (module docstring, "Subdivision")."""
        required = self.required_m
        value = math.inf
        for pieces in _SUBDIVISIONS:
            start = positions[open_steps, :4]
            change = positions[open_steps + 1, :4] - start
            fractions = np.arange(pieces + 1) / pieces
            poses = start[:, None, :] + fractions[None, :, None] * change[:, None, :]
            exact = self.exact(poses.reshape(-1, 4)).reshape(len(open_steps), pieces + 1)
            lowest = float(exact.min())
            if lowest < required:  # a pose of the flown chord itself is too close
                return lowest - required
            worst = (0.5 * (exact[:, :-1] + exact[:, 1:]
                            - (steps[open_steps] / pieces)[:, None])).min(axis=1) - required
            proven = worst >= 0.0
            if proven.any():
                value = min(value, float(worst[proven].min()))
            if proven.all():
                return value
            open_steps = open_steps[~proven]
            unproven = float(worst[~proven].min())
        return unproven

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
