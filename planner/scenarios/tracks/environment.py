"""The tracks environment: a mission's JSON (courses, offsets, via-points), parsed and written."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pdmp._checks import json_number as _number
from pdmp._checks import json_vector as _vector
from planner.scenarios.tracks.settings import COURSE_NAMES, DIRECTIONS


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
            raise ValueError(f"{at}.elements[{j}][0]: must be a length > 0 m, got {length}")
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
