"""Clearance and cloth checks of hang-dry trajectories (exact distances, numpy over time).

Bodies (world frame W, per sample of a pair trajectory ``q`` (T, 14)):

* each base: the disc of radius ``R`` around its footprint centre that covers the top plate,
  checked in the plane against the boxes, the pile, the hanger's posts and bar (the boxes are
  taller than the base; the bar is treated as reaching the ground, a conservative simplification);
* each arm: capsules of radius ``r_link`` along mount - shoulder - elbow - wrist - gripper,
  checked in 3-D against the boxes, the pile and the hanger;
* the cloth while held (from the grasp on): it cannot stretch, so it hangs inside the triangle of
  its grippers ``E_1, E_2`` and its lowest possible point ``(E_1 + E_2)/2 - sag(d) z``
  (:func:`~planner.scenarios.hangdry.layout.cloth_sag`, ``d = |E_1 - E_2|``), as wide as the
  strip across the chord (horizontally). Against the boxes: the chord's strip in the plane;
  against the hanger and the pile: points of the triangle's two lower edges across the width.
* the two bases against each other.

Exemptions that are the task, not collisions: the cloth on the pile until it is lifted (both
grippers within 2 cm of the grasp's lift via-point height), the cloth on the hanger's bar in the
hang.

Cloth length: while held, ``d <= L`` (the held length) and ``d >= slack_min``; when the cloth
is forced over the bar (grippers on the two sides of it, the crossing on the bar, the chord
below the bar's top there) it needs ``|E_1 - b| + |b - E_2| <= L`` with ``b`` the bar's top at
the crossing. :attr:`Clearances.stretch_m` is the larger of the two
lengths minus ``L`` (negative: slack).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from planner.scenarios.hangdry.body import SIDES, arm_points, end_effectors, footprint_centres
from planner.scenarios.hangdry.environment import HangDryEnv, as_box_arrays
from planner.scenarios.hangdry.layout import Layout, cloth_sag
from planner.scenarios.hangdry.settings import PHASES

__all__ = [
    "Clearances",
    "CollisionModel",
    "rectangle_distance",
    "box_distance",
    "segment_distance",
]

_GRASP, _HANG = PHASES.index("grasp"), PHASES.index("hang")


def rectangle_distance(points: np.ndarray, centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance of planar points (..., 2) to an axis-aligned rectangle (negative inside)."""
    offset = np.abs(np.asarray(points)[..., :2] - centre[:2]) - half[:2]
    outside = np.linalg.norm(np.maximum(offset, 0.0), axis=-1)
    return outside + np.minimum(offset.max(axis=-1), 0.0)


def box_distance(points: np.ndarray, centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance of points (..., 3) to an axis-aligned box (negative inside)."""
    offset = np.abs(np.asarray(points) - centre) - half
    outside = np.linalg.norm(np.maximum(offset, 0.0), axis=-1)
    return outside + np.minimum(offset.max(axis=-1), 0.0)


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                     ) -> np.ndarray:
    """Distance (...,) between segments ``[p0, p1]`` and ``[q0, q1]`` (broadcast (..., 3)).

    The closest points minimize ``|p0 + s u - q0 - t v|`` over ``s, t`` in [0, 1]: ``s`` is solved
    with ``t`` free and clipped, ``t`` then follows and is clipped, and ``s`` is recomputed
    (exact for segments; parallel ones take ``s = 0``).
    """
    u, v, w = p1 - p0, q1 - q0, p0 - q0
    a, b, c = (u * u).sum(-1), (u * v).sum(-1), (v * v).sum(-1)
    d, e = (u * w).sum(-1), (v * w).sum(-1)
    denominator = a * c - b * b
    safe = denominator > 1e-12 * np.maximum(a * c, 1e-30)
    s = np.where(safe, (b * e - c * d) / np.where(safe, denominator, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = np.clip((b * s + e) / np.maximum(c, 1e-30), 0.0, 1.0)
    s = np.clip((b * t - d) / np.maximum(a, 1e-30), 0.0, 1.0)
    gap = w + s[..., None] * u - t[..., None] * v
    return np.linalg.norm(gap, axis=-1)


#: clearances beyond this are reported as this [m]: farther obstacles are not even measured
NEAR_M = 1.0


class _Near(NamedTuple):
    """Which obstacles a trajectory comes near: box indices, the pile, the hanger."""

    boxes: tuple[int, ...]
    pile: bool
    hanger: bool


@dataclass(frozen=True)
class Clearances:
    """Per-sample clearances (T,) [m] by body, and the cloth's length excess.

    ``base``, ``arm``, ``cloth``: the smallest distance of that body to any obstacle (boxes,
    pile, hanger), exact up to ``NEAR_M`` and ``NEAR_M`` beyond; ``robots``: between the two
    bases; ``stretch_m``: the cloth's needed length
    minus its held length (<= 0: never over-stretched; nan while not held); ``slack_m``: gripper
    distance minus the slack minimum (>= 0 wanted; nan while not held).
    """

    base: np.ndarray
    arm: np.ndarray
    cloth: np.ndarray
    robots: np.ndarray
    stretch_m: np.ndarray
    slack_m: np.ndarray

    @property
    def overall(self) -> np.ndarray:
        """(T,) the smallest of all body clearances."""
        return np.minimum.reduce([self.base, self.arm, self.cloth, self.robots])

    @property
    def min_clearance_m(self) -> float:
        return float(self.overall.min())

    @property
    def max_stretch_m(self) -> float:
        held = self.stretch_m[np.isfinite(self.stretch_m)]
        return float(held.max()) if held.size else float("-inf")

    @property
    def min_slack_m(self) -> float:
        held = self.slack_m[np.isfinite(self.slack_m)]
        return float(held.min()) if held.size else float("inf")


class CollisionModel:
    """The collision and cloth model of one environment (see the module docstring).

    Parameters
    ----------
    layout : the scenario's layout (body, cloth, settings).
    env : the environment.
    """

    def __init__(self, layout: Layout, env: HangDryEnv) -> None:
        self.layout = layout
        self.env = env
        self.body = layout.body
        self.box_centres, self.box_halves = as_box_arrays(env)
        self.pile_centre, self.pile_half = layout.pile_box(env)
        self.hanger = layout.hanger(env)
        self.held_length_m = layout.held_length_m
        self.cloth_half_width_m = 0.5 * layout.cloth.width_m
        self.slack_min_m = layout.config.cloth.slack_min_m
        self.lift_level_m = (env.pile_height + layout.config.cloth.hover_m
                             + layout.config.formation.lift_height_m - 0.02)

    # ------------------------------------------------------------ bodies
    def _base(self, q: np.ndarray, near: _Near) -> np.ndarray:
        centres = footprint_centres(q, self.body)  # (T, 2, 2)
        radius = self.body.base_radius_m
        distances = [np.full(centres.shape[:2], NEAR_M + radius)]
        if near.pile:
            distances.append(rectangle_distance(centres, self.pile_centre, self.pile_half))
        for index in near.boxes:
            distances.append(rectangle_distance(centres, self.box_centres[index],
                                                self.box_halves[index]))
        if near.hanger:
            posts = self.hanger.posts[:, 0, :2]  # (2, 2)
            distances.append(np.linalg.norm(centres[:, :, None, :] - posts, axis=-1)
                             .min(axis=-1) - self.hanger.post_radius_m)
            flat = np.concatenate([centres, np.zeros(centres.shape[:-1] + (1,))], axis=-1)
            ground_bar = self.hanger.bar.copy()
            ground_bar[:, 2] = 0.0
            distances.append(segment_distance(flat, flat, ground_bar[0], ground_bar[1])
                             - self.hanger.bar_radius_m)
        return np.min(distances, axis=0).min(axis=-1) - radius

    def _arm(self, q: np.ndarray, near: _Near) -> np.ndarray:
        samples = np.linspace(0.0, 1.0, 5)
        radius = self.body.link_radius_m
        per_robot = []
        for i, side in enumerate(SIDES):
            points = arm_points(q[:, 7 * i:7 * i + 7], self.body, side)  # (T, 5, 3)
            start, end = points[:, :-1], points[:, 1:]
            along = start[:, :, None, :] + samples[:, None] * (end - start)[:, :, None, :]
            along = along.reshape(len(q), -1, 3)  # (T, 16, 3)
            distances = [np.full(along.shape[:2], NEAR_M + radius)]
            if near.pile:
                distances.append(box_distance(along, self.pile_centre, self.pile_half))
            for index in near.boxes:
                distances.append(box_distance(along, self.box_centres[index],
                                              self.box_halves[index]))
            nearest = np.min(distances, axis=0).min(axis=-1)
            if near.hanger:
                hanger = self.hanger
                links = [segment_distance(start, end, post[0], post[1]) - hanger.post_radius_m
                         for post in hanger.posts]
                links.append(segment_distance(start, end, hanger.bar[0], hanger.bar[1])
                             - hanger.bar_radius_m)
                nearest = np.minimum(nearest, np.min(links, axis=0).min(axis=-1))
            per_robot.append(nearest)
        return np.minimum(*per_robot) - radius

    def cloth_triangle(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grippers ``E_1, E_2`` (T, 3) and the cloth's lowest possible point (T, 3)."""
        grippers = end_effectors(q, self.body)
        first, second = grippers[:, 0], grippers[:, 1]
        sag = cloth_sag(self.held_length_m, np.linalg.norm(second - first, axis=-1))
        bottom = 0.5 * (first + second)
        bottom[:, 2] -= sag
        return first, second, bottom

    def _across(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """Horizontal unit vectors (T, 3) across the chord (the strip's width direction)."""
        chord = second - first
        across = np.stack([-chord[:, 1], chord[:, 0], np.zeros(len(chord))], axis=-1)
        norm = np.linalg.norm(across, axis=-1, keepdims=True)
        return np.where(norm > 1e-9, across / np.maximum(norm, 1e-9), [1.0, 0.0, 0.0])

    def _cloth(self, q: np.ndarray, phase: np.ndarray, near: _Near) -> np.ndarray:
        first, second, bottom = self.cloth_triangle(q)
        across = self._across(first, second)[:, None, :]
        widths = np.array([-1.0, 0.0, 1.0])[None, :, None] * self.cloth_half_width_m
        edge = np.linspace(0.0, 1.0, 7)[None, :, None]
        legs = np.concatenate([first[:, None] + edge * (bottom - first)[:, None],
                               bottom[:, None] + edge * (second - bottom)[:, None]], axis=1)
        sheet = (legs[:, :, None, :] + widths[:, None] * across[:, None]).reshape(len(q), -1, 3)
        chord = np.linspace(0.0, 1.0, 11)[None, :, None]
        strip = first[:, None] + chord * (second - first)[:, None]
        strip = (strip[:, :, None, :] + widths[:, None] * across[:, None]).reshape(len(q), -1, 3)
        distances = [np.full(len(q), NEAR_M)]
        for index in near.boxes:
            distances.append(rectangle_distance(strip, self.box_centres[index],
                                                self.box_halves[index]).min(axis=-1))
        if near.pile:
            lifted = (phase > _GRASP) | (np.minimum(first[:, 2], second[:, 2])
                                         > self.lift_level_m)
            pile = box_distance(sheet, self.pile_centre, self.pile_half).min(axis=-1)
            distances.append(np.where(lifted, pile, NEAR_M))
        if near.hanger:
            hanger = self.hanger
            posts = np.min([segment_distance(sheet, sheet, post[0], post[1])
                            for post in hanger.posts], axis=0).min(axis=-1)
            bar = segment_distance(sheet, sheet, hanger.bar[0], hanger.bar[1]).min(axis=-1)
            posts -= hanger.post_radius_m
            bar -= hanger.bar_radius_m
            distances.append(np.where(phase == _HANG, posts, np.minimum(posts, bar)))
        held = phase >= _GRASP
        return np.where(held, np.min(distances, axis=0), NEAR_M)

    def _cloth_length(self, q: np.ndarray, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        first, second, bottom = self.cloth_triangle(q)
        distance = np.linalg.norm(second - first, axis=-1)
        needed = distance.copy()
        x_h, (y_low, y_high) = self.hanger.bar[0, 0], np.sort(self.hanger.bar[:, 1])
        dx = second[:, 0] - first[:, 0]
        crosses = (first[:, 0] - x_h) * (second[:, 0] - x_h) < 0.0
        s = np.where(crosses, (x_h - first[:, 0]) / np.where(np.abs(dx) > 1e-12, dx, 1.0), 0.5)
        crossing = first + s[:, None] * (second - first)
        top = self.hanger.top_m
        # a chord below the bar's top forces the cloth over the bar (above it, it hangs free)
        draped = (crosses & (crossing[:, 1] >= y_low) & (crossing[:, 1] <= y_high)
                  & (crossing[:, 2] < top))
        peak = np.column_stack([np.full(len(q), x_h), crossing[:, 1], np.full(len(q), top)])
        over_bar = (np.linalg.norm(first - peak, axis=-1)
                    + np.linalg.norm(second - peak, axis=-1))
        needed = np.where(draped, np.maximum(needed, over_bar), needed)
        held = phase >= _GRASP
        return (np.where(held, needed - self.held_length_m, np.nan),
                np.where(held, distance - self.slack_min_m, np.nan))

    def _robots(self, q: np.ndarray) -> np.ndarray:
        centres = footprint_centres(q, self.body)
        return np.linalg.norm(centres[:, 0] - centres[:, 1], axis=-1) - 2.0 * (
            self.body.base_radius_m)

    def evaluate(self, q: np.ndarray, phase: np.ndarray) -> Clearances:
        """Clearances of a pair trajectory.

        Parameters
        ----------
        q : (T, 14) pair states in W.
        phase : (T,) index of each sample's phase in :data:`PHASES`.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        phase = np.broadcast_to(np.asarray(phase, dtype=int), (len(q),))
        near = self._near(q)
        stretch, slack = self._cloth_length(q, phase)
        return Clearances(np.minimum(self._base(q, near), NEAR_M),
                          np.minimum(self._arm(q, near), NEAR_M),
                          np.minimum(self._cloth(q, phase, near), NEAR_M), self._robots(q),
                          stretch, slack)

    def _near(self, q: np.ndarray) -> _Near:
        """The obstacles within ``NEAR_M`` of the reach of some body of the trajectory (the
        bases' footprint centres' box grown by a base radius, an arm's reach and the cloth)."""
        centres = footprint_centres(q, self.body).reshape(-1, 2)
        grow = NEAR_M + self.body.base_radius_m + self.body.reach_m + self.held_length_m
        low, high = centres.min(axis=0) - grow, centres.max(axis=0) + grow

        def overlaps(centre: np.ndarray, half: np.ndarray) -> bool:
            return bool(np.all(centre[:2] + half[:2] >= low) and np.all(centre[:2] - half[:2]
                                                                     <= high))

        bar = self.hanger.bar
        hanger_centre = bar.mean(axis=0)
        hanger_half = np.array([self.hanger.post_radius_m,
                                0.5 * np.ptp(bar[:, 1]) + self.hanger.post_radius_m])
        return _Near(tuple(i for i, (c, h) in enumerate(zip(self.box_centres, self.box_halves,
                                                            strict=True)) if overlaps(c, h)),
                     overlaps(self.pile_centre, self.pile_half),
                     overlaps(hanger_centre, hanger_half))
