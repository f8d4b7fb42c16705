"""Aerial-transport environments: the JSON file format, its validation, and the k = 8 features.

File format (JSON; one object or a list of them), world frame, metres and radians::

    {"start": [x, y, z, yaw], "goal": [x, y, z, yaw],
     "obstacles": [{"box": {"center": [x, y, z], "half_size": [hx, hy, hz]}},
                   {"cylinder": {"center": [x, y], "radius": r, "z_min": a, "z_max": b}}],
     "name": "optional label"}

``start``/``goal`` are object poses (centre and bar yaw). Parsing rejects a malformed file with a
``ValueError`` whose message names the field, e.g. ``env[2].obstacles[0].box.half_size: must be
positive``: missing or unknown keys, non-numbers, NaN/inf, wrong lengths, non-positive sizes,
``z_max <= z_min``, start/goal outside the planning bounds, and a start or goal whose collision
envelope penetrates an obstacle. Parsed environments are canonical plain dicts (floats in lists),
ready for ``json.dumps``.

Environment features (k = 8, :func:`features`), all from the *primary obstacle*: the nearest
obstacle ahead, i.e. among obstacles whose far edge lies beyond the start along the travel
direction, the one whose near edge is closest to the start (a cylinder counts by its exact
extent). The travel frame has its origin at the start, ``s`` along the horizontal start-to-goal
heading, ``l`` to its left, and ``z_line(s)`` the straight start-goal height profile:

====  ===============  =========================================================================
 0    near_edge_m      ``s`` of the obstacle's nearest edge (distance ahead of the start)
 1    far_edge_m       ``s`` of its far edge
 2    left_edge_m      ``l`` of its left edge (> 0: it reaches left of the start-goal line)
 3    right_edge_m     ``l`` of its right edge
 4    top_edge_m       top minus ``z_line`` at the obstacle centre (> 0: the line passes below)
 5    bottom_edge_m    bottom minus ``z_line`` at the obstacle centre
 6    start_yaw_rad    start yaw relative to the heading, wrapped to [-pi, pi)
 7    goal_yaw_rad     goal yaw relative to the heading, wrapped to [-pi, pi)
====  ===============  =========================================================================

The avoidance class is learnable from them: passing over costs about ``top_edge + r_s``, passing
left about ``left_edge + r_s`` and passing right about ``-right_edge + r_s`` (plus the bar's lateral
extent ``(L/2) |sin yaw|`` when yawed), so the class is a function of features 2, 4, 3 and 6-7.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._angles import wrap_angle
from pdmp._checks import json_number, json_vector
from planner.scenarios.aerial.geometry import Box, Cylinder, Obstacle, clearance
from planner.scenarios.aerial.settings import AerialGeometry, PlanningBounds

__all__ = [
    "FEATURE_NAMES",
    "parse_environment",
    "parse_environments",
    "load_environments",
    "save_environments",
    "obstacles_of",
    "obstacle_to_json",
    "pose_of",
    "travel_frame",
    "travel_extent",
    "primary_obstacle",
    "features",
    "features_matrix",
]

FEATURE_NAMES = (
    "near_edge_m",
    "far_edge_m",
    "left_edge_m",
    "right_edge_m",
    "top_edge_m",
    "bottom_edge_m",
    "start_yaw_rad",
    "goal_yaw_rad",
)

_TOP_KEYS = ("start", "goal", "obstacles")
_OPTIONAL_KEYS = ("name",)


def _table(value: Any, where: str, required: Sequence[str], optional: Sequence[str] = ()) -> dict:
    if not isinstance(value, Mapping):
        raise ValueError(f"{where}: expected an object, got {value!r}")
    for key in required:
        if key not in value:
            raise ValueError(f"{where}.{key}: missing")
    for key in value:
        if key not in required and key not in optional:
            raise ValueError(f"{where}.{key}: unknown key (expected {', '.join(required)})")
    return dict(value)


def _parse_obstacle(value: Any, where: str) -> dict:
    if not isinstance(value, Mapping) or len(value) != 1:
        raise ValueError(f"{where}: expected an object with exactly one key 'box' or 'cylinder'")
    (kind, body), = value.items()
    if kind == "box":
        table = _table(body, f"{where}.box", ("center", "half_size"))
        center = list(json_vector(table["center"], 3, f"{where}.box.center"))
        half_size = list(json_vector(table["half_size"], 3, f"{where}.box.half_size"))
        if any(h <= 0.0 for h in half_size):
            raise ValueError(f"{where}.box.half_size: must be > 0, got {half_size}")
        return {"box": {"center": center, "half_size": half_size}}
    if kind == "cylinder":
        table = _table(body, f"{where}.cylinder", ("center", "radius", "z_min", "z_max"))
        center = list(json_vector(table["center"], 2, f"{where}.cylinder.center"))
        radius = json_number(table["radius"], f"{where}.cylinder.radius")
        if radius <= 0.0:
            raise ValueError(f"{where}.cylinder.radius: must be > 0, got {radius}")
        z_min = json_number(table["z_min"], f"{where}.cylinder.z_min")
        z_max = json_number(table["z_max"], f"{where}.cylinder.z_max")
        if z_max <= z_min:
            raise ValueError(f"{where}.cylinder.z_max: must exceed z_min ({z_min}), got {z_max}")
        return {"cylinder": {"center": center, "radius": radius, "z_min": z_min, "z_max": z_max}}
    raise ValueError(f"{where}.{kind}: unknown obstacle type (expected 'box' or 'cylinder')")


def _parse_structure(data: Any, where: str) -> dict:
    """Check the keys, types and sizes of one environment; returns the canonical dict."""
    table = _table(data, where, _TOP_KEYS, _OPTIONAL_KEYS)
    env: dict[str, Any] = {
        "start": list(json_vector(table["start"], 4, f"{where}.start")),
        "goal": list(json_vector(table["goal"], 4, f"{where}.goal")),
    }
    obstacles = table["obstacles"]
    if not isinstance(obstacles, (list, tuple)):
        raise ValueError(f"{where}.obstacles: expected a list, got {obstacles!r}")
    env["obstacles"] = [_parse_obstacle(item, f"{where}.obstacles[{i}]")
                        for i, item in enumerate(obstacles)]
    if "name" in table:
        if not isinstance(table["name"], str):
            raise ValueError(f"{where}.name: expected a string, got {table['name']!r}")
        env["name"] = table["name"]
    return env


def obstacles_of(env: Mapping[str, Any]) -> tuple[Obstacle, ...]:
    """The geometric obstacles of a (parsed or raw) environment, in file order."""
    parsed = _parse_structure(env, "env")
    result: list[Obstacle] = []
    for item in parsed["obstacles"]:
        if "box" in item:
            result.append(Box(tuple(item["box"]["center"]), tuple(item["box"]["half_size"])))
        else:
            body = item["cylinder"]
            result.append(Cylinder(tuple(body["center"]), body["radius"], body["z_min"],
                                   body["z_max"]))
    return tuple(result)


def obstacle_to_json(obstacle: Obstacle) -> dict[str, Any]:
    """The environment-file object of an obstacle."""
    if isinstance(obstacle, Box):
        return {"box": {"center": [float(v) for v in obstacle.center],
                        "half_size": [float(v) for v in obstacle.half_size]}}
    return {"cylinder": {"center": [float(v) for v in obstacle.center],
                         "radius": float(obstacle.radius), "z_min": float(obstacle.z_min),
                         "z_max": float(obstacle.z_max)}}


def pose_of(env: Mapping[str, Any], key: str) -> np.ndarray:
    """``env[key]`` (``"start"`` or ``"goal"``) as a (4,) array ``[x, y, z, yaw]``."""
    return np.asarray(json_vector(env[key], 4, f"env.{key}"))


def parse_environment(
    data: Any,
    where: str = "env",
    geometry: AerialGeometry | None = None,
    bounds: PlanningBounds | None = None,
) -> dict:
    """Validate one environment object (see the module docstring) and return its canonical dict.

    Raises
    ------
    ValueError naming the field (prefixed by ``where``).
    """
    geometry = geometry or AerialGeometry()
    bounds = bounds or PlanningBounds()
    env = _parse_structure(data, where)
    obstacles = obstacles_of(env)
    names = ("x", "y", "z", "yaw")
    for key in ("start", "goal"):
        for axis, (value, (low, high)) in enumerate(zip(env[key], bounds.as_array_rows(),
                                                        strict=True)):
            if not low <= value <= high:
                raise ValueError(f"{where}.{key}[{axis}]: {names[axis]} = {value} is outside the "
                                 f"bounds [{low}, {high}]")
        pose = np.asarray(env[key])[None, :]
        for index, obstacle in enumerate(obstacles):
            gap = float(clearance(pose, [obstacle], geometry)[0])
            if gap < 0.0:
                raise ValueError(f"{where}.{key}: the transport envelope is inside "
                                 f"obstacles[{index}] (penetration {-gap:.3f} m)")
    return env


def parse_environments(
    data: Any, geometry: AerialGeometry | None = None, bounds: PlanningBounds | None = None
) -> list[dict]:
    """Validate one environment object (named ``env``) or a list of them (``env[i]``)."""
    if isinstance(data, Mapping):
        return [parse_environment(data, "env", geometry, bounds)]
    if isinstance(data, (list, tuple)):
        if not data:
            raise ValueError("env: the list of environments is empty")
        return [parse_environment(item, f"env[{i}]", geometry, bounds)
                for i, item in enumerate(data)]
    raise ValueError(f"env: expected an object or a list of objects, got {type(data).__name__}")


def load_environments(
    path: str | Path, geometry: AerialGeometry | None = None, bounds: PlanningBounds | None = None
) -> list[dict]:
    """Read and validate an environment file; errors are prefixed by the file name."""
    path = Path(path)
    from pdmp._config import parse_json

    try:
        data = parse_json(path.read_text(), str(path))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such environment file") from None
    try:
        return parse_environments(data, geometry, bounds)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None


def save_environments(envs: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """Write environments as a JSON list (canonical form)."""
    path = Path(path)
    canonical = [_parse_structure(env, f"env[{i}]") for i, env in enumerate(envs)]
    path.write_text(json.dumps(canonical, indent=1))
    return path


def travel_frame(env: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, float]:
    """Origin (start centre, (3,)), unit horizontal heading (2,) and horizontal travel length.

    A start and goal at the same (x, y) have no heading; +x is used then.
    """
    start, goal = pose_of(env, "start"), pose_of(env, "goal")
    horizontal = goal[:2] - start[:2]
    length = float(np.hypot(*horizontal))
    heading = horizontal / length if length > 1e-9 else np.array([1.0, 0.0])
    return start[:3], heading, length


def travel_extent(
    obstacle: Obstacle, origin: np.ndarray, heading: np.ndarray
) -> tuple[float, float, float, float, float, float]:
    """``(s_min, s_max, l_min, l_max, s_centre, l_centre)`` of an obstacle's footprint in the
    travel frame (origin (3,) and unit heading (2,) from :func:`travel_frame`), metres."""
    lateral = np.array([-heading[1], heading[0]])
    if isinstance(obstacle, Box):
        centre = np.asarray(obstacle.center[:2]) - origin[:2]
        half = np.asarray(obstacle.half_size[:2])
        s_half = abs(heading[0]) * half[0] + abs(heading[1]) * half[1]
        l_half = abs(lateral[0]) * half[0] + abs(lateral[1]) * half[1]
    else:
        centre = np.asarray(obstacle.center) - origin[:2]
        s_half = l_half = obstacle.radius
    s_centre, l_centre = float(centre @ heading), float(centre @ lateral)
    return (s_centre - s_half, s_centre + s_half, l_centre - l_half, l_centre + l_half,
            s_centre, l_centre)


def primary_obstacle(env: Mapping[str, Any]) -> tuple[int, Obstacle]:
    """Index and geometry of the nearest obstacle ahead of the start (module docstring).

    Raises
    ------
    ValueError if no obstacle reaches beyond the start along the travel direction.
    """
    obstacles = obstacles_of(env)
    origin, heading, _ = travel_frame(env)
    best_index, best_near = -1, math.inf
    for index, obstacle in enumerate(obstacles):
        near, far, *_ = travel_extent(obstacle, origin, heading)
        if far > 0.0 and near < best_near:
            best_index, best_near = index, near
    if best_index < 0:
        raise ValueError("env.obstacles: no obstacle ahead of the start; features need one")
    return best_index, obstacles[best_index]


def features(env: Mapping[str, Any]) -> np.ndarray:
    """The k = 8 environment parameters ``r`` of the module docstring, shape (8,), in the order of
    :data:`FEATURE_NAMES` (metres, radians)."""
    _, obstacle = primary_obstacle(env)
    origin, heading, length = travel_frame(env)
    start, goal = pose_of(env, "start"), pose_of(env, "goal")
    near, far, right, left, s_centre, _ = travel_extent(obstacle, origin, heading)
    fraction = min(max(s_centre / length, 0.0), 1.0) if length > 1e-9 else 0.0
    line_height = start[2] + fraction * (goal[2] - start[2])
    heading_yaw = math.atan2(heading[1], heading[0])
    return np.array([
        near,
        far,
        left,
        right,
        float(obstacle.upper[2]) - line_height,
        float(obstacle.lower[2]) - line_height,
        float(wrap_angle(start[3] - heading_yaw)),
        float(wrap_angle(goal[3] - heading_yaw)),
    ])


def features_matrix(envs: Sequence[Mapping[str, Any]]) -> np.ndarray:
    """Features of many environments, (M, 8)."""
    return np.stack([features(env) for env in envs]) if envs else np.zeros((0, 8))
