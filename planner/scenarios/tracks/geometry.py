"""Course geometry: constant-curvature pieces, paths, the reference course, trajectory quality."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.scenarios.tracks.environment import CourseSpec
from planner.scenarios.tracks.settings import CourseShape


def course_elements(spec: CourseSpec, shape: CourseShape | None) -> list[tuple[float, float]]:
    """The course as ``(length_m, signed_curvature)`` pieces (curvature 0 for straights): its
    own lane geometry when unlabelled, else its shape's lead, arcs and tail."""
    if spec.elements is not None:
        return [tuple(e) for e in spec.elements]
    elements = []
    if shape.lead_m > 0:
        elements.append((shape.lead_m, 0.0))
    for angle_deg in shape.arcs_deg:
        angle = math.radians(angle_deg) * spec.sign
        elements.append((abs(angle) / spec.curvature, math.copysign(spec.curvature, angle)))
    if shape.tail_m > 0:
        elements.append((shape.tail_m, 0.0))
    return elements


class CoursePath:
    """A piecewise-constant-curvature path from a start pose (3,): poses at arc lengths.

    Parameters
    ----------
    elements : ``(length_m, signed_curvature)`` pieces.
    start : (3,) world pose [x, y, heading].
    """

    def __init__(self, elements: list[tuple[float, float]], start: np.ndarray) -> None:
        self.elements = [(float(length), float(kappa)) for length, kappa in elements]
        self.start = np.asarray(start, dtype=float).copy()
        poses = [self.start]
        for length, kappa in self.elements:
            poses.append(self._advance(poses[-1][None], np.array([length]), kappa)[0])
        self.knots = np.vstack(poses)  # (E + 1, 3) pose at the start of every element
        self.cumulative = np.concatenate([[0.0], np.cumsum([e[0] for e in self.elements])])

    @staticmethod
    def _advance(pose: np.ndarray, distance: np.ndarray, kappa: float) -> np.ndarray:
        """Poses (P, 3) after driving ``distance`` (P,) on curvature ``kappa`` from ``pose``."""
        x, y, heading = pose[:, 0], pose[:, 1], pose[:, 2]
        new_heading = heading + kappa * distance
        if abs(kappa) < 1e-12:
            return np.column_stack([x + distance * np.cos(heading),
                                    y + distance * np.sin(heading), new_heading])
        return np.column_stack([
            x + (np.sin(new_heading) - np.sin(heading)) / kappa,
            y - (np.cos(new_heading) - np.cos(heading)) / kappa,
            new_heading,
        ])

    @property
    def length(self) -> float:
        return float(self.cumulative[-1])

    @property
    def end(self) -> np.ndarray:
        return self.knots[-1].copy()

    def element_index(self, arc_length: np.ndarray) -> np.ndarray:
        s = np.clip(np.asarray(arc_length, dtype=float), 0.0, self.length)
        return np.clip(np.searchsorted(self.cumulative, s, side="right") - 1, 0,
                       len(self.elements) - 1)

    def poses(self, arc_length: np.ndarray) -> np.ndarray:
        """World poses (P, 3) at arc lengths (P,) clipped to ``[0, length]``."""
        s = np.clip(np.asarray(arc_length, dtype=float), 0.0, self.length)
        index = self.element_index(s)
        out = np.empty((len(s), 3))
        for e, (_, kappa) in enumerate(self.elements):
            mask = index == e
            if mask.any():
                out[mask] = self._advance(
                    np.repeat(self.knots[e][None], mask.sum(), axis=0),
                    s[mask] - self.cumulative[e], kappa,
                )
        return out

    def curvature(self, arc_length: np.ndarray) -> np.ndarray:
        """Signed curvature (P,) at arc lengths (P,)."""
        kappas = np.array([k for _, k in self.elements])
        return kappas[self.element_index(arc_length)]

    def polyline(self, spacing_m: float) -> np.ndarray:
        """(P, 2) points every ``spacing_m`` (and at both ends)."""
        count = max(int(math.ceil(self.length / spacing_m)) + 1, 2)
        return self.poses(np.linspace(0.0, self.length, count))[:, :2]


@dataclass(frozen=True)
class ReferenceCourse:
    """The exact course of a mission (world frame).

    Attributes
    ----------
    paths : one :class:`CoursePath` per course, re-anchored at via-points.
    start : (3,) vehicle start pose (track origin + start offset).
    goal : (3,) mission goal pose (end of the last course + goal offset).
    points : (P, 2) dense polyline of all courses; ``course_of_point`` (P,) their course index.
    allowance_m : lane half-width plus the largest commanded offset.
    """

    paths: list[CoursePath]
    start: np.ndarray
    goal: np.ndarray
    points: np.ndarray
    course_of_point: np.ndarray
    allowance_m: float
    tree: Any

    def deviations(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance (T,) of each sample's (x, y) to the course and the nearest course (T,)."""
        distance, index = self.tree.query(np.asarray(positions, dtype=float)[:, :2])
        return distance, self.course_of_point[index]


@dataclass(frozen=True)
class TrackMetrics:
    """Quality of one mission trajectory (metres)."""

    mean_deviation_m: float
    max_deviation_m: float
    course_mean_deviation_m: list[float]
    via_point_error_m: float
    goal_error_m: float
    clearance_m: float
    path_length_m: float
    success: bool

    def as_dict(self) -> dict[str, Any]:
        return {
            "mean_deviation_m": self.mean_deviation_m,
            "max_deviation_m": self.max_deviation_m,
            "course_mean_deviation_m": self.course_mean_deviation_m,
            "via_point_error_m": self.via_point_error_m,
            "goal_error_m": self.goal_error_m,
            "success": self.success,
        }

