"""tracks (thesis 5.5): a wheeled vehicle drives a P-, an S- and a U-shaped course in sequence.

State and frames
----------------
The vehicle state is ``q = [x, y, heading]`` (m, m, rad; heading unwrapped, counter-clockwise
from the world x axis) in the flat world frame. Each course is expressed in its *course frame*:
the pose where it begins (x forward, y to the left). Seg-PDMP phases are learned and planned in
that frame (:class:`pdmp._segmented.PlanarFrame`), so a course learned once runs after any
other course, in any order and any number of times.

Courses
-------
A course is a straight lead of ``lead_m``, a chain of circular arcs of the course's curvature
``kappa`` (1/m) whose turning angles are ``arcs_deg`` (P: 270; S: 180, -180; U: 180), then a
straight tail of ``tail_m``. Direction ``"left"`` keeps the signs of ``arcs_deg``, ``"right"``
flips them. Each course has two demonstrated curvatures x two directions: 4 *settings*, numbered
``setting = 2 * curvature_index + (0 for left, 1 for right)``. Consecutive courses join with
continuous position and heading (the next one starts where and as the previous one ends).

Demonstrations
--------------
Driven by a vehicle model, not drawn: a unicycle ``xd = v cos(heading)``, ``yd = v sin(heading)``,
``headingd = omega`` whose yaw rate follows the commanded one through a first-order actuator
(time constant ``yaw_rate_time_constant_s``, saturated at ``max_yaw_rate``), integrated by RK4 at
``sim_dt_s`` with the controls held over a step. The controller is the Kanayama trajectory
tracker following the exact course geometry at the time law below (curvature feedforward plus
feedback on the along-track, cross-track and heading errors in the vehicle frame)::

    v     = v_r cos(e_h) + k_x e_x
    omega = omega_r + v_r (k_y e_y + k_h sin(e_h)),   omega_r = kappa(s_r) v_r

The time law of the reference ``s_r(t)`` accelerates from rest over ``accel_time_s``
(smooth-step speed), cruises at ``cruise_speed`` and stops exactly at the mission's end over
``decel_time_s``. The actuator lag makes the demonstrations deviate from the exact course by a
few centimetres where the curvature jumps; that deviation is the floor every method is measured
against. The demonstrator emits the course it is on as a per-sample label (the index of the course
holding ``s_r(t)``), cached as a run-length string; the seg-PDMP segments by these labels.

Environment (the mission) — JSON
--------------------------------
::

    {
      "courses": [                                  # in driving order; any order, any count
        {"course": "P", "curvature": 1.0, "direction": "left"},
        {"course": "S", "curvature": 0.6, "direction": "right"},
        {"course": "U", "curvature": 0.8, "direction": "left"}
      ],
      "start_offset": [0.3, -0.2, 0.1],             # optional: vehicle start - track origin
      "goal_offset": [0.2, 0.3, 0.0],               # optional: mission goal - end of the course
      "via_points": [                                # optional: where course `after` must end
        {"after": 0, "position": [1.2, 5.1], "heading": 3.1}     # heading optional (rad)
      ]
    }

Offsets are ``[dx, dy, dheading]`` in the world frame (m, m, rad). The track itself is laid from the
config's ``track.origin``; an initial offset moves only the vehicle. A via-point re-anchors the
track: the next course begins at it (with its heading, or with the previous course's end heading).
The mission goal is the end of the last course plus ``goal_offset``.

Environment parameters
----------------------
* seg-PDMP, per phase (course): ``r_p = [radius = 1 / curvature (m), direction (+1 left, -1
  right)]``; the direction is a class (its own GPRs), the radius is regressed over.
* phase decision (nearest centroid): the turning profile of the course ahead,
  ``[|net turn| / pi, total |turn| / pi]`` (P: 1.5, 1.5; S: 0, 2; U: 1, 1).
* single PDMP over the whole mission (the baseline, and the generic ``pdmp learn`` workflow):
  ``[radius, direction]`` of every course in the demonstrated order (k = 6); it cannot take
  another order or count.

Workflow
--------
The generic workflow (:mod:`planner.workflow`) fits one whole-mission PDMP from
:meth:`Tracks.features` (the PDMP-4 baseline). The seg-PDMP is reached through the hooks
:meth:`Tracks.learn_planner`, :meth:`Tracks.save_planner`, :meth:`Tracks.load_planner` and
:meth:`Tracks.plan_with`; ``pdmp compare tracks`` (:meth:`Tracks.compare_methods`) runs all
methods side by side.

Quality
-------
Deviation = distance of each trajectory sample (x, y) to the reference course (the exact
geometry, re-anchored at via-points), from a polyline sampled every ``reference_spacing_m``.
The track is a lane of half-width ``lane_half_width_m``; ``clearance_m`` = allowance - max
deviation, the allowance being the lane plus the largest commanded offset (start, goal, via-point).
Success: clearance >= 0, goal error <= ``goal_tolerance_m``, every via-point error (nearest
sample) <= ``via_point_tolerance_m``.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from pdmp._checks import json_number as _number
from pdmp._checks import json_vector as _vector
from pdmp._config import config_hash, to_plain
from pdmp._dmp import DMP
from pdmp._primitive import GeneralizedPrimitive, PlanResult, learn_primitive
from pdmp._segmented import (
    FrameRule,
    MissionPlan,
    PhaseDecider,
    PhaseRequest,
    SegmentationCriterion,
    SegPDMP,
    SegSettings,
    encode_label_runs,
    load_seg_model,
    save_seg_model,
    segment_demonstration,
)
from planner.scenarios.base import DemoSet, Evaluation, PrimitiveSettings, Scenario
from planner.scenarios.demo_cache import load_demos, save_demos

__all__ = [
    "COURSE_NAMES",
    "DIRECTIONS",
    "TracksConfig",
    "CourseSpec",
    "ViaPoint",
    "Mission",
    "CoursePath",
    "ReferenceCourse",
    "TrackMetrics",
    "Tracks",
    "course_elements",
    "time_law",
    "simulate_missions",
    "plan_single_pdmp",
]

COURSE_NAMES = ("P", "S", "U")
DIRECTIONS = {"left": 1.0, "right": -1.0}


# ---------------------------------------------------------------------------------- config
@dataclass(frozen=True)
class TrackSettings:
    """``origin``: world pose [x, y, heading] of the track start; lane and sampling sizes (m)."""

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lane_half_width_m: float = 0.25
    reference_spacing_m: float = 0.005

    def __post_init__(self) -> None:
        if self.lane_half_width_m <= 0:
            raise ValueError("lane_half_width_m: must be > 0")
        if not 0 < self.reference_spacing_m <= 0.1:
            raise ValueError("reference_spacing_m: must be in (0, 0.1]")


@dataclass(frozen=True)
class CourseShape:
    """One course type: its two demonstrated curvatures (1/m) and its geometry."""

    curvatures: tuple[float, float]
    arcs_deg: list[float]
    lead_m: float = 0.0
    tail_m: float = 0.0

    def __post_init__(self) -> None:
        if any(not c > 0 for c in self.curvatures):
            raise ValueError("curvatures: must be > 0 (1/m)")
        if self.curvatures[0] == self.curvatures[1]:
            raise ValueError("curvatures: the two demonstrated curvatures must differ")
        if not self.arcs_deg or any(a == 0 for a in self.arcs_deg):
            raise ValueError("arcs_deg: need at least one non-zero turning angle")
        if self.lead_m < 0 or self.tail_m < 0:
            raise ValueError("lead_m: lead_m and tail_m must be >= 0")


@dataclass(frozen=True)
class CoursesSettings:
    P: CourseShape
    S: CourseShape
    U: CourseShape

    def shape(self, name: str) -> CourseShape:
        return getattr(self, name)


@dataclass(frozen=True)
class VehicleSettings:
    """Unicycle with a first-order yaw-rate actuator, tracked by the Kanayama controller."""

    cruise_speed: float = 1.0
    accel_time_s: float = 2.0
    decel_time_s: float = 2.0
    yaw_rate_time_constant_s: float = 0.1
    max_yaw_rate: float = 3.0
    tracker_gains: tuple[float, float, float] = (2.0, 4.0, 3.0)
    sim_dt_s: float = 0.01

    def __post_init__(self) -> None:
        for name in ("cruise_speed", "accel_time_s", "decel_time_s", "max_yaw_rate", "sim_dt_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0")
        if self.yaw_rate_time_constant_s < 0:
            raise ValueError("yaw_rate_time_constant_s: must be >= 0")
        if any(g < 0 for g in self.tracker_gains):
            raise ValueError("tracker_gains: must be >= 0")


@dataclass(frozen=True)
class DemoSettings:
    """The demonstrated missions: course order and, per mission, the setting of each course."""

    order: list[str]
    settings: list[list[int]]

    def __post_init__(self) -> None:
        if len(self.order) < 2:
            raise ValueError("order: need at least two courses")
        for i, name in enumerate(self.order):
            if name not in COURSE_NAMES:
                raise ValueError(f"order[{i}]: unknown course {name!r}; known: P, S, U")
        if len(self.settings) < 2:
            raise ValueError("settings: need at least two demonstrations")
        for m, row in enumerate(self.settings):
            if len(row) != len(self.order):
                raise ValueError(
                    f"settings[{m}]: {len(row)} settings for {len(self.order)} courses"
                )
            for i, value in enumerate(row):
                if not 0 <= value <= 3:
                    raise ValueError(f"settings[{m}][{i}]: setting must be 0..3, got {value}")


@dataclass(frozen=True)
class SegmentationSettings:
    method: str = "labels"
    variable: int = 0
    level: float = 0.0
    threshold: float = 0.0
    min_phase_s: float = 0.5


@dataclass(frozen=True)
class SegPlanSettings:
    plan_dt_s: float = 0.02
    decision: str = "centroid"
    velocity_compensation: bool = True
    hit_goal_exactly: bool = True

    def __post_init__(self) -> None:
        if not self.plan_dt_s > 0:
            raise ValueError("plan_dt_s: must be > 0")
        if self.decision not in ("centroid", "named"):
            raise ValueError("decision: expected 'centroid' or 'named'")


@dataclass(frozen=True)
class ValidationSettings:
    goal_tolerance_m: float = 0.05
    via_point_tolerance_m: float = 0.05


@dataclass(frozen=True)
class CompareSettings:
    """Offsets and recombined orders of the comparison (thesis Fig. 5.3 and 5.6)."""

    start_offset: tuple[float, float, float] = (0.4, -0.3, 0.15)
    goal_offset: tuple[float, float, float] = (0.4, 0.4, 0.0)
    via_point_offset_m: tuple[float, float] = (0.4, -0.4)
    recombined: list[list[str]] = field(default_factory=lambda: [
        ["U", "P", "S"], ["S", "U", "P"], ["P", "P", "S"], ["U", "S"], ["S", "P", "U", "S", "U"],
    ])


@dataclass(frozen=True)
class TracksConfig:
    scenario: str
    track: TrackSettings
    courses: CoursesSettings
    vehicle: VehicleSettings
    demonstrations: DemoSettings
    segmentation: SegmentationSettings
    primitive: PrimitiveSettings
    seg: SegPlanSettings
    validation: ValidationSettings
    compare: CompareSettings = field(default_factory=CompareSettings)

    def __post_init__(self) -> None:
        if self.scenario != "tracks":
            raise ValueError(f"scenario: expected 'tracks', got {self.scenario!r}")


# ---------------------------------------------------------------------------------- missions
@dataclass(frozen=True)
class CourseSpec:
    """One course of a mission: type, curvature (1/m) and direction ('left' or 'right').

    An *unlabelled* course has ``course = None`` and its lane geometry in ``elements``
    (``(length_m, signed_curvature)`` pieces); its curvature is the largest of its arcs' and its
    direction the side its first arc turns to. The planner decides which phase drives it from
    the lane's geometry alone (:meth:`Tracks.decision_features`).
    """

    course: str | None
    curvature: float
    direction: str
    elements: tuple[tuple[float, float], ...] | None = None

    @property
    def sign(self) -> float:
        return DIRECTIONS[self.direction]


@dataclass(frozen=True)
class ViaPoint:
    """World position (2,) where course ``after`` must end, optionally with a heading (rad)."""

    after: int
    position: tuple[float, float]
    heading: float | None = None


@dataclass(frozen=True)
class Mission:
    """A tracks environment: the courses in driving order, offsets (3,) and via-points."""

    courses: tuple[CourseSpec, ...]
    start_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    via_points: tuple[ViaPoint, ...] = ()

    @property
    def order(self) -> tuple[str | None, ...]:
        """The course names in driving order (None for an unlabelled course)."""
        return tuple(c.course for c in self.courses)


def _check_fields(item: dict, allowed: set[str], where: str) -> None:
    unknown = set(item) - allowed
    if unknown:
        raise ValueError(f"{where}: unknown field '{sorted(unknown)[0]}' "
                         f"(known: {', '.join(sorted(allowed))})")


def _unlabelled_course(course: dict, at: str) -> CourseSpec:
    """A course given by its lane geometry only: ``{"elements": [[length, curvature], ...]}``."""
    _check_fields(course, {"elements"}, at)
    items = course["elements"]
    if not isinstance(items, list) or not items:
        raise ValueError(f"{at}.elements: expected a non-empty list of [length_m, curvature]")
    elements = []
    for j, element in enumerate(items):
        length, kappa = _vector(element, 2, f"{at}.elements[{j}]")
        if length <= 0:
            raise ValueError(f"{at}.elements[{j}][0]: length must be > 0 m, got {length}")
        elements.append((length, kappa))
    arcs = [kappa for _, kappa in elements if kappa != 0.0]
    if not arcs:
        raise ValueError(f"{at}.elements: a course needs at least one arc (curvature != 0)")
    return CourseSpec(None, max(abs(k) for k in arcs), "left" if arcs[0] > 0 else "right",
                      tuple(elements))


def parse_mission(item: Any, where: str) -> Mission:
    """One mission from its JSON object (see the module docstring); errors name the field."""
    if not isinstance(item, dict):
        raise ValueError(f"{where}: expected an object with a 'courses' list")
    _check_fields(item, {"courses", "start_offset", "goal_offset", "via_points"}, where)
    if "courses" not in item:
        raise ValueError(f"{where}.courses: missing")
    courses_json = item["courses"]
    if not isinstance(courses_json, list) or not courses_json:
        raise ValueError(f"{where}.courses: expected a non-empty list of courses")
    courses = []
    for i, course in enumerate(courses_json):
        at = f"{where}.courses[{i}]"
        if not isinstance(course, dict):
            raise ValueError(f"{at}: expected an object like "
                             '{"course": "P", "curvature": 1.0, "direction": "left"}')
        if "elements" in course:
            courses.append(_unlabelled_course(course, at))
            continue
        _check_fields(course, {"course", "curvature", "direction"}, at)
        for key in ("course", "curvature", "direction"):
            if key not in course:
                raise ValueError(f"{at}.{key}: missing")
        if course["course"] not in COURSE_NAMES:
            raise ValueError(f"{at}.course: unknown course {course['course']!r}; "
                             f"known: {', '.join(COURSE_NAMES)}")
        curvature = _number(course["curvature"], f"{at}.curvature")
        if curvature <= 0:
            raise ValueError(f"{at}.curvature: must be > 0 (1/m), got {curvature}")
        if course["direction"] not in DIRECTIONS:
            raise ValueError(f"{at}.direction: expected 'left' or 'right', "
                             f"got {course['direction']!r}")
        courses.append(CourseSpec(course["course"], curvature, course["direction"]))
    offsets = {}
    for key in ("start_offset", "goal_offset"):
        offsets[key] = _vector(item.get(key, [0.0, 0.0, 0.0]), 3, f"{where}.{key}")
    via_json = item.get("via_points", [])
    if not isinstance(via_json, list):
        raise ValueError(f"{where}.via_points: expected a list")
    vias = []
    for j, via in enumerate(via_json):
        at = f"{where}.via_points[{j}]"
        if not isinstance(via, dict):
            raise ValueError(f"{at}: expected an object like "
                             '{"after": 0, "position": [x, y]}')
        _check_fields(via, {"after", "position", "heading"}, at)
        if "after" not in via or "position" not in via:
            raise ValueError(f"{at}: needs 'after' and 'position'")
        after = via["after"]
        if isinstance(after, bool) or not isinstance(after, int):
            raise ValueError(f"{at}.after: expected a course index, got {after!r}")
        if not 0 <= after < len(courses) - 1:
            raise ValueError(f"{at}.after: must be 0..{len(courses) - 2} (a course that another "
                             f"follows; the last one ends at the goal), got {after}")
        heading = None if via.get("heading") is None else _number(via["heading"],
                                                                  f"{at}.heading")
        vias.append(ViaPoint(after, _vector(via["position"], 2, f"{at}.position"), heading))
    if len({v.after for v in vias}) != len(vias):
        raise ValueError(f"{where}.via_points: two via-points end the same course")
    return Mission(tuple(courses), offsets["start_offset"], offsets["goal_offset"],
                   tuple(sorted(vias, key=lambda v: v.after)))


def mission_to_json(mission: Mission) -> dict[str, Any]:
    data: dict[str, Any] = {
        "courses": [{"course": c.course, "curvature": c.curvature, "direction": c.direction}
                    if c.elements is None else {"elements": [list(e) for e in c.elements]}
                    for c in mission.courses],
    }
    if any(mission.start_offset):
        data["start_offset"] = list(mission.start_offset)
    if any(mission.goal_offset):
        data["goal_offset"] = list(mission.goal_offset)
    if mission.via_points:
        data["via_points"] = [
            {"after": v.after, "position": list(v.position),
             **({} if v.heading is None else {"heading": v.heading})}
            for v in mission.via_points
        ]
    return data


# ---------------------------------------------------------------------------------- geometry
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


def time_law(total_length_m: float, vehicle: VehicleSettings,
             times: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Reference arc length and speed of a mission: accelerate, cruise, stop at the end.

    Speed ``v_c sigma(t / T_a)`` while accelerating, ``v_c`` cruising,
    ``v_c (1 - sigma((t - t_d) / T_d))`` stopping, with ``sigma(u) = 3u^2 - 2u^3``.

    Parameters
    ----------
    total_length_m : mission length S (m).
    times : (T,) seconds.

    Returns
    -------
    arc_length : (T,) m, clipped to S after the end.
    speed : (T,) m/s.
    duration_s : the time the reference reaches S.
    """
    v_c, t_a, t_d = vehicle.cruise_speed, vehicle.accel_time_s, vehicle.decel_time_s
    ramps = v_c * (t_a + t_d) / 2.0
    if total_length_m < ramps:
        raise ValueError(f"mission: {total_length_m:.2f} m is too short to accelerate and stop "
                         f"({ramps:.2f} m needed)")
    cruise = (total_length_m - ramps) / v_c
    decel_start = t_a + cruise
    duration = decel_start + t_d
    t = np.asarray(times, dtype=float)
    s = np.empty_like(t)
    v = np.empty_like(t)
    u = np.clip(t / t_a, 0.0, 1.0)
    accel = t < t_a
    s[accel] = v_c * t_a * (u[accel] ** 3 - u[accel] ** 4 / 2.0)
    v[accel] = v_c * (3 * u[accel] ** 2 - 2 * u[accel] ** 3)
    cruising = (t >= t_a) & (t < decel_start)
    s[cruising] = v_c * t_a / 2.0 + v_c * (t[cruising] - t_a)
    v[cruising] = v_c
    stopping = t >= decel_start
    w = np.clip((t[stopping] - decel_start) / t_d, 0.0, 1.0)
    s[stopping] = v_c * t_a / 2.0 + v_c * cruise + v_c * t_d * (w - w**3 + w**4 / 2.0)
    v[stopping] = v_c * (1.0 - (3 * w**2 - 2 * w**3))
    return np.minimum(s, total_length_m), v, duration


def simulate_missions(
    paths: list[CoursePath], vehicle: VehicleSettings
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Drive the vehicle model along each path with the tracking controller (all at once).

    Parameters
    ----------
    paths : one :class:`CoursePath` per mission (all courses chained).

    Returns
    -------
    per mission ``(times (T_m,), positions (T_m, 3), reference_arc_length (T_m,))`` sampled at
    ``sim_dt_s``, until the reference has stopped at the end.
    """
    dt = vehicle.sim_dt_s
    durations = [time_law(p.length, vehicle, np.zeros(1))[2] for p in paths]
    counts = [int(math.ceil(d / dt)) + 1 for d in durations]
    n_steps = max(counts)
    times = np.arange(n_steps) * dt
    n_missions = len(paths)
    ref_pose = np.empty((n_steps, n_missions, 3))
    ref_speed = np.empty((n_steps, n_missions))
    ref_rate = np.empty((n_steps, n_missions))
    arc = np.empty((n_steps, n_missions))
    for m, path in enumerate(paths):
        s, v, _ = time_law(path.length, vehicle, times)
        arc[:, m] = s
        ref_pose[:, m] = path.poses(s)
        ref_speed[:, m] = v
        ref_rate[:, m] = path.curvature(s) * v
    k_x, k_y, k_h = vehicle.tracker_gains
    lag = vehicle.yaw_rate_time_constant_s

    def dynamics(state: np.ndarray, speed: np.ndarray, rate_cmd: np.ndarray) -> np.ndarray:
        heading, rate = state[:, 2], state[:, 3]
        rate_dot = (rate_cmd - rate) / lag if lag > 0 else np.zeros_like(rate)
        return np.column_stack([speed * np.cos(heading), speed * np.sin(heading),
                                rate if lag > 0 else rate_cmd, rate_dot])

    state = np.zeros((n_missions, 4))
    state[:, :3] = ref_pose[0]
    out = np.empty((n_steps, n_missions, 3))
    for k in range(n_steps):
        out[k] = state[:, :3]
        if k == n_steps - 1:
            break
        dx = ref_pose[k, :, 0] - state[:, 0]
        dy = ref_pose[k, :, 1] - state[:, 1]
        cos, sin = np.cos(state[:, 2]), np.sin(state[:, 2])
        e_x, e_y = cos * dx + sin * dy, -sin * dx + cos * dy
        e_h = ref_pose[k, :, 2] - state[:, 2]
        speed = ref_speed[k] * np.cos(e_h) + k_x * e_x
        rate_cmd = ref_rate[k] + ref_speed[k] * (k_y * e_y + k_h * np.sin(e_h))
        rate_cmd = np.clip(rate_cmd, -vehicle.max_yaw_rate, vehicle.max_yaw_rate)
        k1 = dynamics(state, speed, rate_cmd)
        k2 = dynamics(state + 0.5 * dt * k1, speed, rate_cmd)
        k3 = dynamics(state + 0.5 * dt * k2, speed, rate_cmd)
        k4 = dynamics(state + dt * k3, speed, rate_cmd)
        state = state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if lag == 0:
            state[:, 3] = rate_cmd
    return [(times[:count].copy(), out[:count, m].copy(), arc[:count, m].copy())
            for m, count in enumerate(counts)]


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


def plan_single_pdmp(
    primitive: GeneralizedPrimitive, env_params: np.ndarray, q0: np.ndarray, goal: np.ndarray,
    hit_goal_exactly: bool,
) -> PlanResult:
    """A whole-mission PDMP plan, optionally with the attractor solved so the last sample is on
    the goal (the same affine correction the seg-PDMP uses, for a fair comparison)."""
    if not hit_goal_exactly:
        return primitive.plan(env_params, q0, goal)
    started = time.perf_counter()
    prediction = primitive.style_for(env_params)
    style = np.asarray(prediction.mean, dtype=float)
    closed = primitive.closed_form(primitive.duration_for(env_params))
    n_dims = primitive.pdmp.n_dims
    psi_end = closed.psi_positions[-1]
    forced_end = closed.phi_positions_2d[-n_dims:] @ style
    attractor = (goal - forced_end - (psi_end[0] + psi_end[2]) * q0) / psi_end[3]
    positions = closed.positions(style, q0, attractor)
    velocities = closed.velocities(style, q0, attractor)
    variance = float("nan") if prediction.variance is None else float(prediction.variance)
    return PlanResult(closed.times.copy(), positions, velocities, style, variance,
                      closed.duration_s, (time.perf_counter() - started) * 1e3)


# ---------------------------------------------------------------------------------- scenario
class Tracks(Scenario):
    """The tracks scenario (thesis 5.5); environments are :class:`Mission` objects.

    The generic workflow (:mod:`planner.workflow`) learns a single whole-mission PDMP from
    :meth:`features`; the seg-PDMP goes through the hooks :meth:`learn_planner`,
    :meth:`save_planner`, :meth:`load_planner` and :meth:`plan_with`.
    """

    name = "tracks"
    state_names = ("x", "y", "heading")
    env_param_names = tuple(f"{p}_{q}" for p in COURSE_NAMES for q in ("radius", "direction"))

    def __init__(self, config: TracksConfig, config_path: Path) -> None:
        super().__init__(config, config_path)
        self.origin = np.asarray(config.track.origin, dtype=float)
        self.order = tuple(config.demonstrations.order)
        self.env_param_names = tuple(f"{name}_{quantity}" for name in self.order
                                     for quantity in ("radius", "direction"))

    # --------------------------------------------------------------- settings of courses
    def course_setting(self, name: str, setting: int) -> CourseSpec:
        """Course ``name`` in setting 0..3 (2 * curvature index + direction index)."""
        if not 0 <= setting <= 3:
            raise ValueError(f"setting: must be 0..3, got {setting}")
        shape = self.config.courses.shape(name)
        return CourseSpec(name, float(shape.curvatures[setting // 2]),
                          "left" if setting % 2 == 0 else "right")

    def mission_from_settings(self, settings: list[int] | tuple[int, ...],
                              order: tuple[str, ...] | None = None) -> Mission:
        order = self.order if order is None else order
        return Mission(tuple(self.course_setting(n, s) for n, s in zip(order, settings,
                                                                       strict=True)))

    def all_settings_missions(self) -> list[Mission]:
        """The 4^L missions of the demonstrated order: every setting of every course."""
        return [self.mission_from_settings(combo)
                for combo in itertools.product(range(4), repeat=len(self.order))]

    # --------------------------------------------------------------- environments
    def parse_environments(self, data: Any, source: str = "environment") -> list[Mission]:
        items = data if isinstance(data, list) else [data]
        if not items:
            raise ValueError(f"{source}: empty list of environments")
        return [parse_mission(item, f"{source}[{i}]" if isinstance(data, list) else source)
                for i, item in enumerate(items)]

    def env_to_json(self, env: Mission) -> dict[str, Any]:
        return mission_to_json(env)

    def sample_environments(self, count: int, rng: np.random.Generator) -> list[Mission]:
        """Missions in the demonstrated order, each curvature uniform between the course's two
        demonstrated ones, each direction at random."""
        missions = []
        for _ in range(count):
            courses = []
            for name in self.order:
                low, high = sorted(self.config.courses.shape(name).curvatures)
                courses.append(CourseSpec(name, float(rng.uniform(low, high)),
                                          "left" if rng.random() < 0.5 else "right"))
            missions.append(Mission(tuple(courses)))
        return missions

    def features(self, env: Mission) -> np.ndarray:
        """Whole-mission environment parameters for the single PDMP: [radius, direction] of
        every course in the demonstrated order (k = 2 x courses)."""
        if env.order != self.order:
            raise ValueError(
                f"environment: a single PDMP only takes the demonstrated course order "
                f"{list(self.order)}, got {list(env.order)}; use the seg-PDMP (pdmp compare "
                "tracks, or the scenario's plan_with hook) for other orders and counts"
            )
        return np.concatenate([self.phase_env_params(c) for c in env.courses])

    def phase_env_params(self, course: CourseSpec) -> np.ndarray:
        """Seg-PDMP environment parameters of one course: [radius 1/curvature (m), direction].

        The radius, not the curvature: a course's geometry (arc lengths, end pose) is affine in
        it, so interpolating between two demonstrated radii is nearly exact."""
        return np.array([1.0 / course.curvature, course.sign])

    def decision_features(self, lane: CoursePath | CourseSpec) -> np.ndarray:
        """Turning profile of the lane ahead, ``[|net turn| / pi, total |turn| / pi]``.

        Measured on the lane's geometry (the polyline of the course ahead, from where the vehicle
        starts it to where it ends): the headings of consecutive chords, unwrapped; the course's
        name never enters, so an unlabelled course is decided like a labelled one. A
        :class:`CourseSpec` is first laid out as its lane from the track's origin."""
        if isinstance(lane, CourseSpec):
            shape = None if lane.course is None else self.config.courses.shape(lane.course)
            lane = CoursePath(course_elements(lane, shape), self.origin)
        points = lane.polyline(self.config.track.reference_spacing_m * 10.0)
        steps = np.diff(points, axis=0)
        headings = np.unwrap(np.arctan2(steps[:, 1], steps[:, 0]))
        turns = np.diff(headings)
        return np.array([abs(turns.sum()) / math.pi, np.abs(turns).sum() / math.pi])

    def reference(self, env: Mission) -> ReferenceCourse:
        """The exact course of a mission, its start and goal, and its allowance."""
        spacing = self.config.track.reference_spacing_m
        paths: list[CoursePath] = []
        pose = self.origin.copy()
        vias = {v.after: v for v in env.via_points}
        largest_offset = max(float(np.hypot(*env.start_offset[:2])),
                             float(np.hypot(*env.goal_offset[:2])))
        for i, course in enumerate(env.courses):
            shape = None if course.course is None else self.config.courses.shape(course.course)
            path = CoursePath(course_elements(course, shape), pose)
            paths.append(path)
            pose = path.end
            if i in vias:
                via = vias[i]
                largest_offset = max(largest_offset,
                                     float(np.hypot(*(np.asarray(via.position) - pose[:2]))))
                pose = np.array([via.position[0], via.position[1],
                                 pose[2] if via.heading is None else via.heading])
        start = self.origin + np.asarray(env.start_offset)
        goal = paths[-1].end + np.asarray(env.goal_offset)
        polylines = [p.polyline(spacing) for p in paths]
        points = np.vstack(polylines)
        course_of_point = np.concatenate([np.full(len(p), i) for i, p in enumerate(polylines)])
        return ReferenceCourse(paths, start, goal, points, course_of_point,
                               self.config.track.lane_half_width_m + largest_offset,
                               cKDTree(points))

    def start_goal(self, env: Mission) -> tuple[np.ndarray, np.ndarray]:
        reference = self.reference(env)
        return reference.start.copy(), reference.goal.copy()

    # --------------------------------------------------------------- demonstrations
    def _demo_settings_hash(self, settings_rows: list[list[int]]) -> tuple[str, dict[str, Any]]:
        settings = {
            "track": to_plain(self.config.track),
            "courses": to_plain(self.config.courses),
            "vehicle": to_plain(self.config.vehicle),
            "order": list(self.order),
            "settings": [list(r) for r in settings_rows],
        }
        return config_hash(settings), settings

    def make_demonstrations(
        self, missions: list[Mission]
    ) -> tuple[list[np.ndarray], list[np.ndarray], list[str]]:
        """Drive every mission with the vehicle model: times, positions and label runs."""
        references = [self.reference(m) for m in missions]
        results = simulate_missions(
            [self._chained_path(r) for r in references], self.config.vehicle
        )
        times, positions, labels = [], [], []
        for mission, reference, (t, q, arc) in zip(missions, references, results, strict=True):
            bounds = np.cumsum([p.length for p in reference.paths])[:-1]
            course_index = np.searchsorted(bounds, arc, side="right")
            times.append(t)
            positions.append(q)
            labels.append(encode_label_runs([mission.courses[i].course for i in course_index]))
        return times, positions, labels

    @staticmethod
    def _chained_path(reference: ReferenceCourse) -> CoursePath:
        elements = [e for path in reference.paths for e in path.elements]
        return CoursePath(elements, reference.paths[0].start)

    def demonstrations_for(self, settings_rows: list[list[int]], cache_dir: Path | None,
                           progress: bool = True) -> DemoSet:
        """Demonstrations of the missions given by setting rows (cached on disk)."""
        settings_hash, settings = self._demo_settings_hash(settings_rows)
        missions = [self.mission_from_settings(row) for row in settings_rows]
        path = None
        if cache_dir is not None:
            path = Path(cache_dir) / f"demos-{self.name}-{settings_hash[:16]}.npz"
            cached = load_demos(path, self.name, settings_hash)
            if cached is not None:
                return DemoSet(self.parse_environments(cached["envs"]), cached["times"],
                               cached["positions"], cached["labels"])
        times, positions, labels = self.make_demonstrations(missions)
        if path is not None:
            save_demos(path, self.name, settings_hash, settings,
                       [self.env_to_json(m) for m in missions], times, positions, labels)
        return DemoSet(missions, times, positions, labels)

    def demonstrations(self, cache_dir: Path | None, progress: bool = True) -> DemoSet:
        """The configured demonstrations (4 by default: every setting of every course once)."""
        return self.demonstrations_for(self.config.demonstrations.settings, cache_dir, progress)

    def all_combination_demonstrations(self, cache_dir: Path | None) -> DemoSet:
        """4^L demonstrations, one per combination of course settings (the PDMP-64 set)."""
        rows = [list(c) for c in itertools.product(range(4), repeat=len(self.order))]
        return self.demonstrations_for(rows, cache_dir)

    # --------------------------------------------------------------- evaluation
    def metrics(self, env: Mission, positions: np.ndarray) -> TrackMetrics:
        """Deviation from the reference course, via-point and goal errors, success."""
        positions = np.asarray(positions, dtype=float)
        reference = self.reference(env)
        deviation, course = reference.deviations(positions)
        per_course = [float(deviation[course == i].mean()) if np.any(course == i)
                      else float("nan") for i in range(len(env.courses))]
        via_errors = [float(np.min(np.linalg.norm(positions[:, :2] - np.asarray(v.position),
                                                   axis=1))) for v in env.via_points]
        via_error = max(via_errors) if via_errors else 0.0
        goal_error = float(np.linalg.norm(positions[-1, :2] - reference.goal[:2]))
        clearance = reference.allowance_m - float(deviation.max())
        length = float(np.sum(np.linalg.norm(np.diff(positions[:, :2], axis=0), axis=1)))
        validation = self.config.validation
        success = (clearance >= 0.0 and goal_error <= validation.goal_tolerance_m
                   and via_error <= validation.via_point_tolerance_m)
        return TrackMetrics(float(deviation.mean()), float(deviation.max()), per_course,
                            via_error, goal_error, clearance, length, bool(success))

    def evaluate(self, env: Mission, positions: np.ndarray) -> Evaluation:
        metrics = self.metrics(env, positions)
        return Evaluation(metrics.clearance_m, metrics.goal_error_m, metrics.path_length_m,
                          metrics.success)

    def draw_environment(self, ax: Any, env: Mission, color: Any) -> None:
        """The reference course as a thick grey line, via-points as crosses."""
        reference = self.reference(env)
        for path in reference.paths:
            points = path.polyline(0.05)
            ax.plot(points[:, 0], points[:, 1], color="0.6", lw=5, alpha=0.5, zorder=0)
        for via in env.via_points:
            ax.plot(*via.position, "x", color=color, ms=8, mew=2, zorder=5)

    # --------------------------------------------------------------- seg-PDMP hooks
    def segmentation_criterion(self) -> SegmentationCriterion:
        s = self.config.segmentation
        return SegmentationCriterion(s.method, s.variable, s.level, s.threshold, s.min_phase_s)

    def seg_settings(self) -> SegSettings:
        p, s = self.config.primitive, self.config.seg
        return SegSettings(p.n_phase_points, p.energy_threshold, p.n_kernels, p.basis_fit,
                           s.velocity_compensation, s.hit_goal_exactly)

    def learn_planner(self, demos: DemoSet) -> SegPDMP:
        """Segment the demonstrations and fit the seg-PDMP (one PDMP + 3 GPRs per course)."""
        criterion = self.segmentation_criterion()
        segments, env_params, decision = [], [], []
        for m, (mission, times, positions) in enumerate(zip(demos.envs, demos.times,
                                                            demos.positions, strict=True)):
            labels = demos.labels[m] if demos.labels else None
            demo_segments = segment_demonstration(
                times, positions, criterion, labels=labels,
                phase_names=list(mission.order), name=f"demonstration {m}",
            )
            if len(demo_segments) != len(mission.courses):
                raise ValueError(f"demonstration {m}: {len(demo_segments)} phases for "
                                 f"{len(mission.courses)} courses")
            segments.append(demo_segments)
            env_params.append([self.phase_env_params(c) for c in mission.courses])
            decision.append([self.decision_features(path)
                             for path in self.reference(mission).paths])
        decider = PhaseDecider(self.config.seg.decision, criterion)
        # the turning direction is a homotopy class: regress over curvature within each side
        return SegPDMP.fit(segments, env_params, self.seg_settings(), FrameRule("planar"),
                           decider, decision, class_columns=(1,))

    def phase_requests(self, env: Mission) -> list[PhaseRequest]:
        """One request per course: its parameters, decision features and target override."""
        reference = self.reference(env)
        vias = {v.after: v for v in env.via_points}
        named = self.config.seg.decision == "named"
        requests = []
        for i, course in enumerate(env.courses):
            goal, mask = None, None
            if i == len(env.courses) - 1:
                goal, mask = reference.goal, np.ones(3, dtype=bool)
            elif i in vias:
                via = vias[i]
                goal = np.array([via.position[0], via.position[1],
                                 0.0 if via.heading is None else via.heading])
                mask = np.array([True, True, via.heading is not None])
            requests.append(PhaseRequest(
                self.phase_env_params(course), course.course if named else None,
                self.decision_features(reference.paths[i]), goal, mask,
            ))
        return requests

    def plan_mission(self, planner: SegPDMP, env: Mission) -> MissionPlan:
        """The seg-PDMP plan of a mission (phases decided online, anchored on the track)."""
        reference = self.reference(env)
        plan = planner.plan_mission(self.phase_requests(env), reference.start, None,
                                    anchor=self.origin, dt_s=self.config.seg.plan_dt_s)
        decided = plan.phase_names
        if any(name is not None and name != chosen for name, chosen in zip(env.order, decided,
                                                                          strict=True)):
            raise ValueError(f"phase decision chose {decided} for the courses {list(env.order)}")
        return plan

    def plan_with(self, planner: SegPDMP, env: Mission) -> PlanResult:
        """Hook for the workflow: the seg-PDMP plan as a :class:`PlanResult`."""
        plan = self.plan_mission(planner, env)
        return PlanResult(
            times=plan.times, positions=plan.positions, velocities=plan.velocities,
            style=np.concatenate([p.style for p in plan.phases]),
            gp_variance=float(max(p.gp_variance for p in plan.phases)),
            duration_s=float(plan.times[-1]), plan_time_ms=plan.plan_time_ms,
        )

    def save_planner(self, path: Path, planner: SegPDMP, extra: dict[str, Any] | None = None
                     ) -> Path:
        return save_seg_model(path, planner, self.name, self.config_hash, extra)

    def load_planner(self, path: Path) -> SegPDMP:
        return load_seg_model(path, self.name, self.config_hash)[0]

    def single_pdmp(self, demos: DemoSet) -> GeneralizedPrimitive:
        """A whole-mission PDMP (the baseline) from demonstrations in the demonstrated order."""
        env_params = np.array([self.features(env) for env in demos.envs])
        return learn_primitive(demos.times, demos.positions, env_params,
                               **self.primitive_settings())

    def primitive_settings(self) -> dict[str, Any]:
        """Generic-workflow settings: the whole-mission PDMP gets per-course resolution x L."""
        settings = super().primitive_settings()
        settings["n_kernels"] = self.config.primitive.n_kernels * len(self.order)
        settings["n_phase_points"] = self.config.primitive.n_phase_points * len(self.order)
        return settings

    # --------------------------------------------------------------- comparison (thesis 5.5)
    def with_via_points(self, mission: Mission, after: list[int],
                        offset_m: tuple[float, float]) -> Mission:
        """``mission`` with a via-point ``offset_m`` (world dx, dy) beside the nominal end of
        each course in ``after`` (placed in order, each on the track re-anchored by the last)."""
        for index in after:
            end = self.reference(mission).paths[index].end
            via = ViaPoint(index, (float(end[0] + offset_m[0]), float(end[1] + offset_m[1])))
            mission = Mission(mission.courses, mission.start_offset, mission.goal_offset,
                              tuple(sorted((*mission.via_points, via), key=lambda v: v.after)))
        return mission

    def offset_missions(self) -> dict[str, Mission]:
        """Thesis Fig. 5.3 on the first demonstrated mission: (a) an initial offset; (b) initial
        and terminal offsets and a via-point after the first course; (c) the same with a
        via-point after every course but the last."""
        compare = self.config.compare
        base = self.mission_from_settings(self.config.demonstrations.settings[0])
        start = Mission(base.courses, tuple(compare.start_offset))
        both = Mission(base.courses, tuple(compare.start_offset), tuple(compare.goal_offset))
        return {
            "a_initial_offset": start,
            "b_offsets_one_via_point": self.with_via_points(both, [0], compare.via_point_offset_m),
            "c_offsets_via_points": self.with_via_points(
                both, list(range(len(base.courses) - 1)), compare.via_point_offset_m),
        }

    def recombined_missions(self) -> list[Mission]:
        """Thesis Fig. 5.6: the configured orders (repeats allowed), settings cycling through
        the four, with the initial offset; orders of another length also get the terminal one."""
        compare = self.config.compare
        missions = []
        for j, order in enumerate(compare.recombined):
            for i, name in enumerate(order):
                if name not in COURSE_NAMES:
                    raise ValueError(f"compare.recombined[{j}][{i}]: unknown course {name!r}")
            settings = [(3 * i + j + 1) % 4 for i in range(len(order))]
            mission = self.mission_from_settings(settings, tuple(order))
            goal = compare.goal_offset if len(order) != len(self.order) else (0.0, 0.0, 0.0)
            missions.append(Mission(mission.courses, tuple(compare.start_offset), tuple(goal)))
        return missions

    def dmp_baseline(self, demos: DemoSet) -> DMP:
        """A classic single DMP imitating the first demonstration (thesis Table 5.2's DMP)."""
        dmp = DMP(3, dt=self.config.seg.plan_dt_s,
                  n_weights_per_dim=self.config.primitive.n_kernels * len(self.order))
        return dmp.imitate(demos.times[0], demos.positions[0])

    def compare_methods(self, cache_dir: Path | None, plot_dir: Path | None = None,
                        n_heldout: int = 32, seed: int = 0) -> dict[str, Any]:
        """Thesis 5.5 / Table 5.2 with numbers: DMP, PDMP-4, PDMP-64 and seg-PDMP-4.

        Generalization is measured over the 4^L missions of every course setting (thesis Fig.
        5.4's z-axis sweep) and over ``n_heldout`` missions with curvatures between the
        demonstrated ones; offsets and via-points on the Fig. 5.3 missions; recombination on the
        configured orders (Fig. 5.6), which only the seg-PDMP can take. Every method is given
        the mission's start and goal; the PDMPs' attractors are solved to end on the goal like
        the seg-PDMP's (``seg.hit_goal_exactly``).

        Per method: ``mean_deviation_m`` (mean over the sweep of each mission's mean deviation),
        ``max_deviation_m`` (worst sample of the sweep), ``via_point_error_m`` (worst via-point
        of the Fig. 5.3 missions, nearest sample), ``goal_error_m`` (worst over sweep and
        offsets), ``success_rate`` (share of the sweep and Fig. 5.3 missions that succeed),
        ``offset_other_courses_deviation_m`` (mean deviation of the courses after the first in
        the initial-offset mission), ``heldout_curvatures`` and ``recombination``.
        """
        from pdmp._segmented import demonstration_counts, max_steps, switch_jumps

        started = time.perf_counter()
        demos4 = self.demonstrations(cache_dir)
        demos_all = self.all_combination_demonstrations(cache_dir)
        demo_s = time.perf_counter() - started
        started = time.perf_counter()
        seg = self.learn_planner(demos4)
        seg_learn_ms = (time.perf_counter() - started) * 1e3
        pdmp4 = self.single_pdmp(demos4)
        started = time.perf_counter()
        pdmp_all = self.single_pdmp(demos_all)
        pdmp_all_learn_ms = (time.perf_counter() - started) * 1e3
        dmp = self.dmp_baseline(demos4)
        exact = self.config.seg.hit_goal_exactly
        seg_plans: list[Any] = []

        def plan_seg(env: Mission) -> tuple[np.ndarray, float]:
            plan = self.plan_mission(seg, env)
            seg_plans.append(plan)
            return plan.positions, plan.plan_time_ms

        def plan_pdmp(primitive: GeneralizedPrimitive):
            def run(env: Mission) -> tuple[np.ndarray, float]:
                q0, goal = self.start_goal(env)
                result = plan_single_pdmp(primitive, self.features(env), q0, goal, exact)
                return result.positions, result.plan_time_ms
            return run

        def plan_dmp(env: Mission) -> tuple[np.ndarray, float]:
            q0, goal = self.start_goal(env)
            begun = time.perf_counter()
            dmp.configure(start=q0, goal=goal)
            positions = dmp.open_loop()[1]
            return positions, (time.perf_counter() - begun) * 1e3

        methods = {"dmp": (1, plan_dmp), "pdmp4": (len(demos4), plan_pdmp(pdmp4)),
                   f"pdmp{len(demos_all)}": (len(demos_all), plan_pdmp(pdmp_all)),
                   f"seg{len(demos4)}": (len(demos4), plan_seg)}
        sweep = self.all_settings_missions()
        heldout = self.sample_environments(n_heldout, np.random.default_rng(seed))
        offsets = self.offset_missions()
        recombined = self.recombined_missions()
        results: dict[str, Any] = {}
        trajectories: dict[str, dict[str, list[np.ndarray]]] = {}
        for name, (n_demos, run) in methods.items():
            kept: dict[str, list[np.ndarray]] = {"sweep": [], "offsets": [], "recombined": []}
            sweep_metrics, times_ms = [], []
            for env in sweep:
                positions, elapsed = run(env)
                kept["sweep"].append(positions)
                sweep_metrics.append(self.metrics(env, positions))
                times_ms.append(elapsed)
            heldout_metrics = [self.metrics(env, run(env)[0]) for env in heldout]
            offset_metrics = {}
            for case, env in offsets.items():
                positions = run(env)[0]
                kept["offsets"].append(positions)
                offset_metrics[case] = self.metrics(env, positions)
            recombination: dict[str, Any]
            if name.startswith("seg"):
                rows = []
                for env in recombined:
                    positions = run(env)[0]
                    kept["recombined"].append(positions)
                    rows.append({"order": "".join(env.order),
                                 **self.metrics(env, positions).as_dict()})
                recombination = {
                    "able": True,
                    "success_rate": float(np.mean([r["success"] for r in rows])),
                    "max_deviation_m": float(max(r["max_deviation_m"] for r in rows)),
                    "missions": rows,
                }
            else:
                recombination = {"able": False, "reason": (
                    f"its environment parameters and demonstrations fix the order "
                    f"{''.join(self.order)}; another order or count needs new demonstrations")}
            via_cases = [m for case, m in offset_metrics.items() if offsets[case].via_points]
            start_case = offset_metrics["a_initial_offset"]
            counted = sweep_metrics + list(offset_metrics.values())
            results[name] = {
                "demos": n_demos,
                "mean_deviation_m": float(np.mean([m.mean_deviation_m for m in sweep_metrics])),
                "max_deviation_m": float(np.max([m.max_deviation_m for m in sweep_metrics])),
                "course_mean_deviation_m": dict(zip(
                    self.order, np.mean([m.course_mean_deviation_m for m in sweep_metrics],
                                        axis=0).tolist(), strict=True)),
                "via_point_error_m": float(max(m.via_point_error_m for m in via_cases)),
                "goal_error_m": float(max(m.goal_error_m for m in counted)),
                "success_rate": float(np.mean([m.success for m in counted])),
                "sweep_success_rate": float(np.mean([m.success for m in sweep_metrics])),
                "offset_other_courses_deviation_m": float(np.mean(
                    start_case.course_mean_deviation_m[1:])),
                "heldout_curvatures": {
                    "missions": len(heldout),
                    "mean_deviation_m": float(np.mean([m.mean_deviation_m
                                                       for m in heldout_metrics])),
                    "max_deviation_m": float(np.max([m.max_deviation_m for m in heldout_metrics])),
                    "success_rate": float(np.mean([m.success for m in heldout_metrics])),
                },
                "offsets": {case: m.as_dict() for case, m in offset_metrics.items()},
                "recombination": recombination,
                "plan_time_ms_median": float(np.median(times_ms)),
            }
            trajectories[name] = kept
        reference_steps = max_steps(demos4.positions, demos4.times, self.config.seg.plan_dt_s)
        jumps = [row for plan in seg_plans for row in switch_jumps(plan, *reference_steps)]
        demo_metrics = [self.metrics(env, q) for env, q in zip(demos_all.envs,
                                                                 demos_all.positions,
                                                                 strict=True)]
        seg_name, all_name = f"seg{len(demos4)}", f"pdmp{len(demos_all)}"
        report: dict[str, Any] = {
            "scenario": self.name,
            "courses": list(self.order),
            "settings_per_course": 4,
            "sweep_missions": len(sweep),
            "demonstration_deviation_m": {
                "mean": float(np.mean([m.mean_deviation_m for m in demo_metrics])),
                "max": float(np.max([m.max_deviation_m for m in demo_metrics])),
            },
            "table_5_1": {**demonstration_counts([4] * len(self.order)),
                          "thesis_pdmp_free_order": 1536,
                          "note": "the thesis prints 1536 = 64 x 4!; the formula of its Table "
                                  "5.1 gives 64 x 3! for three courses",
                          "recombined_missions": [
                              {"order": "".join(env.order),
                               **demonstration_counts([4] * len(env.courses))}
                              for env in recombined]},
            "methods": {"pdmp4": results["pdmp4"], "pdmp64": results[all_name],
                        "seg4": results[seg_name], "dmp": results["dmp"]},
            "seg_continuity": {
                "reference": "largest per-sample step of the demonstrations at the plan period",
                "switches": len(jumps),
                "max_position_step_ratio": float(max(r["position_ratio"] for r in jumps)),
                "max_velocity_step_ratio": float(max(r["velocity_ratio"] for r in jumps)),
            },
            "seg_phase_decision": seg.decider.mode,
            "timing": {"demonstrations_s": demo_s, "seg_learn_ms": seg_learn_ms,
                       "pdmp64_learn_ms": pdmp_all_learn_ms},
        }
        report["table_5_2"] = format_table_5_2(report)
        if plot_dir is not None:
            report["plots"] = plot_comparison(
                Path(plot_dir), self, demos4, sweep, offsets, recombined, trajectories)
        return report


def format_table_5_2(report: dict[str, Any]) -> str:
    """Thesis Table 5.2 with this run's numbers (a text table)."""
    methods = report["methods"]
    columns = [("DMP", methods["dmp"]), ("PDMP-4", methods["pdmp4"]),
               ("PDMP-64", methods["pdmp64"]), ("seg-PDMP-4", methods["seg4"])]

    def row(label: str, cells: list[str]) -> str:
        return f"{label:<34}" + "".join(f"{c:>14}" for c in cells)

    def metres(value: float) -> str:
        return f"{value:.3f} m"

    lines = [
        "Table 5.2 (tracks): " + " / ".join(report["courses"]) + ", "
        f"{report['sweep_missions']} settings",
        row("", [c for c, _ in columns]),
        row("demonstrations", [str(m["demos"]) for _, m in columns]),
        row("offsets: other courses' mean dev.",
            [metres(m["offset_other_courses_deviation_m"]) for _, m in columns]),
        row("via-point error (max)", [metres(m["via_point_error_m"]) for _, m in columns]),
        row("generalization: mean deviation", [metres(m["mean_deviation_m"]) for _, m in columns]),
        row("generalization: max deviation", [metres(m["max_deviation_m"]) for _, m in columns]),
        row("generalization: success",
            [f"{100 * m['sweep_success_rate']:.0f} %" for _, m in columns]),
        row("unseen curvatures: mean dev.",
            [metres(m["heldout_curvatures"]["mean_deviation_m"]) for _, m in columns]),
        row("unseen curvatures: success",
            [f"{100 * m['heldout_curvatures']['success_rate']:.0f} %" for _, m in columns]),
        row("re-combination", [
            (f"able {100 * m['recombination']['success_rate']:.0f} %"
             if m["recombination"]["able"] else "unable") for _, m in columns]),
    ]
    return "\n" + "\n".join(lines)


def plot_comparison(plot_dir: Path, scenario: Tracks, demos: DemoSet, sweep: list[Mission],
                    offsets: dict[str, Mission], recombined: list[Mission],
                    trajectories: dict[str, dict[str, list[np.ndarray]]]) -> list[str]:
    """Thesis Fig. 5.3 (offsets), 5.4 (the settings sweep along z) and 5.6 (recombination)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plot_dir.mkdir(parents=True, exist_ok=True)
    colors = {"pdmp4": "#e377c2", "pdmp64": "#7b4ea3", "seg4": "#1f3d7a", "dmp": "#999999"}
    names = [n for n in trajectories if not n.startswith("seg")] + [
        n for n in trajectories if n.startswith("seg")]
    labels = {n: n.replace("pdmp", "PDMP-").replace("seg", "seg-PDMP-").replace("dmp", "DMP")
              for n in names}
    paths = []

    def draw(ax: Any, env: Mission) -> None:
        scenario.draw_environment(ax, env, "red")
        start, goal = scenario.start_goal(env)
        ax.plot(*start[:2], "o", color="red", ms=6, zorder=6)
        ax.plot(*goal[:2], "o", color="black", ms=6, zorder=6)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)

    fig, axes = plt.subplots(1, len(offsets), figsize=(6 * len(offsets), 5.5), dpi=110)
    for ax, (case, env), k in zip(np.atleast_1d(axes), offsets.items(), range(len(offsets)),
                                  strict=True):
        for q in demos.positions:
            ax.plot(q[:, 0], q[:, 1], color="0.85", lw=1, zorder=1)
        draw(ax, env)
        for name in names:
            q = trajectories[name]["offsets"][k]
            ax.plot(q[:, 0], q[:, 1], color=colors.get(name, "C0"), lw=1.5,
                    label=labels[name], zorder=3)
        ax.set_title(case.replace("_", " "))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.tight_layout()
    paths.append(plot_dir / "tracks_fig5_3_offsets.png")
    fig.savefig(paths[-1])
    plt.close(fig)

    shown = [n for n in names if n != "dmp"]
    fig = plt.figure(figsize=(6 * len(shown), 6), dpi=110)
    for j, name in enumerate(shown):
        ax = fig.add_subplot(1, len(shown), j + 1, projection="3d")
        for z, (env, q) in enumerate(zip(sweep, trajectories[name]["sweep"], strict=True)):
            reference = scenario.reference(env).points[::20]
            ax.plot(reference[:, 0], reference[:, 1], z, color="0.75", lw=2)
            ax.plot(q[:, 0], q[:, 1], z, color=colors.get(name, "C0"), lw=0.8)
        ax.set_title(f"{labels[name]}: all {len(sweep)} settings (z = setting)", pad=2)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("setting")
    fig.subplots_adjust(left=0.02, right=0.98, top=0.93, bottom=0.05, wspace=0.05)
    paths.append(plot_dir / "tracks_fig5_4_sweep.png")
    fig.savefig(paths[-1])
    plt.close(fig)

    seg_name = [n for n in names if n.startswith("seg")][0]
    fig, axes = plt.subplots(1, len(recombined), figsize=(5 * len(recombined), 5), dpi=110)
    for ax, env, q in zip(np.atleast_1d(axes), recombined,
                          trajectories[seg_name]["recombined"], strict=True):
        draw(ax, env)
        ax.plot(q[:, 0], q[:, 1], color=colors["seg4"], lw=1.5)
        ax.set_title("order " + "".join(env.order))
        ax.set_xlabel("x [m]")
    fig.tight_layout()
    paths.append(plot_dir / "tracks_fig5_6_recombined.png")
    fig.savefig(paths[-1])
    plt.close(fig)
    return [str(p) for p in paths]
