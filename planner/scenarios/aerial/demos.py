"""Demonstrations of the bar transport from OMPL, their avoidance labels, and their disk cache.

Pipeline of one demonstration (one worker process each, OMPL objects are not picklable):

1. OMPL plans in ``(x, y, z, (L/2) psi)`` with the configured asymptotically optimal planner and
   budget (:func:`planner.scenarios.aerial.planning.plan_path`), then ``PathSimplifier.simplify``
   and a component-wise shortcut that removes the planner's residual wander in yaw, z and y
   (:func:`planner.scenarios.aerial.planning.straighten_components`; it never lengthens the path).
2. :func:`time_parameterize` turns the path into a smooth trajectory: resampling along the arc
   length ``s`` (planning metric), Gaussian smoothing (width halved until the smooth path keeps
   its clearance), a cubic spline ``P(s)`` and the minimum-jerk timing

       s(t) = S (10 tau^3 - 15 tau^4 + 6 tau^5),  tau = t / T,

   whose peak speed ``1.875 S / T`` and peak acceleration ``5.7735 S / T^2`` respect the limits;
   velocity and acceleration are zero at both ends.
3. Arm joints (:func:`planner.scenarios.aerial.geometry.arm_joints_for_tilt`): each body tilts by
   the flatness pitch ``theta = atan2(a . u, g + a_z)`` of the object-centre acceleration ``a``;
   the shoulders absorb it (``eta11 = eta1_nom + theta``, ``eta21 = eta1_nom - theta``,
   ``eta12 = eta2_nom``), so the grippers stay level and ``eta22 = eta2_nom`` by the grasp
   constraint.
4. :func:`avoidance_label` names the case of thesis Table 3.2 from the path geometry.

The 24 demonstration environments (:func:`demo_cases`) cross the three avoidance directions
(over / left / right), with and without yaw, two magnitudes and two obstacle distances. The start
is ``(-3, 0, z_c, psi_s)``, the goal ``(3, 0, z_c, psi_g)`` with ``z_c = rule_cruise_z_m``; the
obstacle is a floor box ``2 * rule_obstacle_half_depth_m`` deep centred at
``x = rule_obstacle_x_m[distance]``:

* over: spans ``|y| <= rule_over_half_width_m`` with top ``rule_over_tops_m[magnitude]``, so
  climbing is far shorter than going around;
* left: spans ``y in [-rule_side_far_edge_m, rule_side_edges_m[magnitude]]`` with top
  ``rule_side_top_m``, so passing left (+y) is the shortest;
* right: the mirror image, ``y in [-rule_side_edges_m[magnitude], rule_side_far_edge_m]``;
* without yaw ``psi_s = psi_g = 0``; with yaw the bar turns by ``rule_yaw_change_rad``
  (``psi_s = -sign * change / 2``, ``psi_g = +sign * change / 2``), positive for the near
  distance and negative for the far one (both yaw signs of Table 3.2 appear).

Cache: ``aerial-transport-demos-<hash16>.npz`` (arrays) + ``.json`` (settings, hash, environments,
labels, per-demonstration planner statistics). The hash covers the geometry, the bounds, every
demonstration setting except ``n_workers``, the environment list and :data:`FORMAT_VERSION`; a
cache made with other settings is never reused.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import time
import zipfile
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d

from pdmp._config import to_plain
from pdmp._files import save_npz_atomically, write_atomically
from planner.scenarios.aerial.environment import (
    features_matrix,
    obstacles_of,
    parse_environment,
    primary_obstacle,
    travel_extent,
    travel_frame,
)
from planner.scenarios.aerial.geometry import (
    Obstacle,
    arm_joints_for_tilt,
    envelope_clearance,
    flat_body_tilt,
)
from planner.scenarios.aerial.planning import (
    centre_path_length,
    from_planning,
    has_path,
    plan_path,
    to_planning,
)
from planner.scenarios.aerial.settings import AerialGeometry, AerialSettings, DemoSettings
from planner.scenarios.demo_cache import writable_cache_path

__all__ = [
    "FORMAT_VERSION",
    "AVOIDANCE_DIRECTIONS",
    "AVOIDANCE_CASES",
    "Trajectory",
    "DemoSet",
    "split_label",
    "demo_cases",
    "demo_environments",
    "time_parameterize",
    "avoidance_label",
    "plan_demonstration",
    "demo_settings_hash",
    "cache_paths",
    "committed_cache_dir",
    "load_managed_demo",
    "managed_demo_path",
    "save_managed_demo",
    "save_demonstrations",
    "load_demonstrations",
    "generate_demonstrations",
]

FORMAT_VERSION = 1
SCENARIO = "aerial-transport"
AVOIDANCE_DIRECTIONS = ("over", "left", "right")
#: The six cases of thesis Table 3.2 as labels: direction, then "yaw" or "noyaw".
AVOIDANCE_CASES = tuple(f"{d}-{y}" for d in AVOIDANCE_DIRECTIONS for y in ("noyaw", "yaw"))

# min-jerk profile: peak of ds/dt is 15/8 S/T, peak of |d2s/dt2| is 10/sqrt(3) S/T^2
_MIN_JERK_PEAK_SPEED = 15.0 / 8.0
_MIN_JERK_PEAK_ACCEL = 10.0 / math.sqrt(3.0)


def split_label(label: str) -> tuple[str, bool]:
    """``"left-yaw"`` -> ``("left", True)``; the direction may also be ``"under"``."""
    direction, _, yaw = label.partition("-")
    if yaw not in ("yaw", "noyaw"):
        raise ValueError(f"label: expected '<direction>-yaw' or '<direction>-noyaw', got {label!r}")
    return direction, yaw == "yaw"


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A timed demonstration.

    Attributes
    ----------
    times : (T,) seconds from 0 to ``duration``.
    states : (T, 7) ``[x_o, y_o, z_o, psi_o, eta11, eta12, eta21]``.
    duration : seconds.
    smoothing_sigma_m : Gaussian width actually used (0 = none).
    min_clearance_m : smallest envelope clearance along the smooth path (+inf without obstacles).
    """

    times: np.ndarray
    states: np.ndarray
    duration: float
    smoothing_sigma_m: float
    min_clearance_m: float


@dataclasses.dataclass(frozen=True)
class DemoSet:
    """M demonstrations with their environments.

    Attributes
    ----------
    env : M environment dicts (file format of :mod:`.environment`).
    times : M arrays (T_m,), seconds.
    states : M arrays (T_m, 7).
    labels : M avoidance labels computed from the paths (:data:`AVOIDANCE_CASES`).
    paths : M arrays (P_m, 4), the simplified OMPL paths ``[x, y, z, psi]``.
    info : M dicts of planner statistics (planner, solve time, costs, lengths, clearance...).
    intended_labels : the case each environment was designed for (None for explicit lists).
    settings_hash : the cache key of the settings that made them.
    """

    env: list[dict]
    times: list[np.ndarray]
    states: list[np.ndarray]
    labels: list[str]
    paths: list[np.ndarray]
    info: list[dict]
    intended_labels: list[str] | None
    settings_hash: str

    def __len__(self) -> int:
        return len(self.states)

    @property
    def durations(self) -> np.ndarray:
        """(M,) seconds."""
        return np.array([t[-1] for t in self.times])

    def features(self) -> np.ndarray:
        """(M, 8) environment features (:func:`planner.scenarios.aerial.environment.features`)."""
        return features_matrix(self.env)


# ---------------------------------------------------------------------------------------------
# The demonstration environments


def demo_cases(settings: AerialSettings) -> list[tuple[dict, str | None]]:
    """The demonstration environments and the label each was designed for.

    With ``environment_rule = "table-3.2"`` the 24 environments of the module docstring in the
    order direction (over, left, right) > yaw (no, yes) > magnitude (0, 1) > distance (0, 1);
    with ``"explicit"`` the configured list, with no intended labels.
    """
    demo = settings.demonstrations
    if demo.environment_rule == "explicit":
        return [(parse_environment(env, f"demonstrations.environments[{i}]", settings.geometry,
                                   settings.bounds), None)
                for i, env in enumerate(demo.environments)]
    cases: list[tuple[dict, str | None]] = []
    family = settings.environment_family
    depth = demo.rule_obstacle_half_depth_m
    for direction in AVOIDANCE_DIRECTIONS:
        for yawing in (False, True):
            for magnitude in (0, 1):
                for distance in (0, 1):
                    x_centre = demo.rule_obstacle_x_m[distance]
                    if direction == "over":
                        top = demo.rule_over_tops_m[magnitude]
                        y_low, y_high = -demo.rule_over_half_width_m, demo.rule_over_half_width_m
                    else:
                        top = demo.rule_side_top_m
                        edge, far = demo.rule_side_edges_m[magnitude], demo.rule_side_far_edge_m
                        y_low, y_high = (-far, edge) if direction == "left" else (-edge, far)
                    sign = 1.0 if distance == 0 else -1.0
                    half_turn = 0.5 * sign * demo.rule_yaw_change_rad if yawing else 0.0
                    label = f"{direction}-{'yaw' if yawing else 'noyaw'}"
                    env = {
                        "start": [family.start_x_m, 0.0, demo.rule_cruise_z_m, -half_turn],
                        "goal": [family.goal_x_m, 0.0, demo.rule_cruise_z_m, half_turn],
                        "obstacles": [{"box": {
                            "center": [x_centre, 0.5 * (y_low + y_high), 0.5 * top],
                            "half_size": [depth, 0.5 * (y_high - y_low), 0.5 * top],
                        }}],
                        "name": f"{label}-m{magnitude}-d{distance}",
                    }
                    where = f"demonstrations[{len(cases)}]"
                    cases.append((parse_environment(env, where, settings.geometry,
                                                    settings.bounds), label))
    return cases


def demo_environments(settings: AerialSettings) -> list[dict]:
    """Just the environments of :func:`demo_cases`."""
    return [env for env, _ in demo_cases(settings)]


# ---------------------------------------------------------------------------------------------
# Path -> trajectory


def _resample(states: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` of arc length along a polyline (P, D) -> (n, D), ends included."""
    segment = np.linalg.norm(np.diff(states, axis=0), axis=1)
    keep = np.concatenate([[True], segment > 1e-12])
    states, segment = states[keep], segment[segment > 1e-12]
    if states.shape[0] < 2:
        return np.repeat(states, 2, axis=0)
    arc = np.concatenate([[0.0], np.cumsum(segment)])
    count = max(2, math.ceil(arc[-1] / step) + 1)
    grid = np.linspace(0.0, arc[-1], count)
    return np.stack([np.interp(grid, arc, states[:, k]) for k in range(states.shape[1])], axis=1)


def _smooth(points: np.ndarray, sigma_samples: float) -> np.ndarray:
    """Gaussian smoothing along the rows with odd reflection about both ends, which keeps the end
    points and any straight end segment unchanged."""
    if sigma_samples < 0.5 or points.shape[0] < 3:
        return points.copy()
    sigma_samples = min(sigma_samples, (points.shape[0] - 2) / 4.5)
    pad = int(4.0 * sigma_samples + 0.5) + 1
    head = 2.0 * points[0] - points[pad:0:-1]
    tail = 2.0 * points[-1] - points[-2:-pad - 2:-1]
    extended = np.concatenate([head, points, tail])
    smoothed = gaussian_filter1d(extended, sigma_samples, axis=0, mode="nearest", truncate=4.0)
    smoothed = smoothed[pad:pad + points.shape[0]]
    smoothed[0], smoothed[-1] = points[0], points[-1]
    return smoothed


def _arc_spline(points: np.ndarray) -> tuple[CubicSpline, float]:
    segment = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate([[True], segment > 1e-9])
    points = points[keep]
    arc = np.concatenate([[0.0], np.cumsum(segment[segment > 1e-9])])
    if points.shape[0] < 2:
        raise ValueError("poses: the path has zero length")
    return CubicSpline(arc, points, axis=0, bc_type="not-a-knot"), float(arc[-1])


def _clearance_along(spline: CubicSpline, length: float, obstacles: Sequence[Obstacle],
                     geometry: AerialGeometry, resolution: float) -> float:
    # a planning-metric step ds moves envelope points at most sqrt(1 + (reach / (L/2))^2) ds
    stretch = math.hypot(1.0, geometry.reach_m / geometry.half_length_m)
    count = max(2, math.ceil(length * stretch / resolution) + 1)
    poses = from_planning(spline(np.linspace(0.0, length, count)), geometry)
    return float(np.min(envelope_clearance(poses[:, :3], poses[:, 3], obstacles, geometry)))


def time_parameterize(
    poses: np.ndarray,
    settings: DemoSettings,
    geometry: AerialGeometry,
    obstacles: Sequence[Obstacle] = (),
) -> Trajectory:
    """Smooth, time and complete a path into a demonstration (module docstring, steps 2-3).

    Parameters
    ----------
    poses : (P, 4) path ``[x, y, z, psi]`` from start to goal.
    settings : smoothing and timing settings (``resample_step_m``, ``smoothing_sigma_m``,
        ``trajectory_margin_m``, ``motion_resolution_m``, ``max_speed_m_s``, ``max_accel_m_s2``,
        ``min_duration_s``, ``sample_dt_s``).
    obstacles : the smoothing width is halved (at most 6 times, then no smoothing) until the
        smooth path keeps clearance >= ``trajectory_margin_m``; no obstacles, no check.

    Returns
    -------
    :class:`Trajectory`; its first and last states equal the path ends (joints from the arm rule),
    with zero velocity there.
    """
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 4 or poses.shape[0] < 2:
        raise ValueError(f"poses: expected shape (P >= 2, 4), got {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise ValueError("poses: NaN or inf in the path")
    dense = _resample(to_planning(poses, geometry), settings.resample_step_m)
    widths = [settings.smoothing_sigma_m / 2.0**k for k in range(7)] + [0.0]
    for sigma in widths:
        spline, length = _arc_spline(_smooth(dense, sigma / settings.resample_step_m))
        gap = (_clearance_along(spline, length, obstacles, geometry, settings.motion_resolution_m)
               if obstacles else math.inf)
        if gap >= settings.trajectory_margin_m or sigma == 0.0:
            break
    duration = max(
        settings.min_duration_s,
        _MIN_JERK_PEAK_SPEED * length / settings.max_speed_m_s,
        math.sqrt(_MIN_JERK_PEAK_ACCEL * length / settings.max_accel_m_s2),
    )
    count = max(2, math.ceil(duration / settings.sample_dt_s) + 1)
    times = np.linspace(0.0, duration, count)
    tau = times / duration
    arc = length * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    arc_rate = length / duration * (30 * tau**2 - 60 * tau**3 + 30 * tau**4)
    arc_accel = length / duration**2 * (60 * tau - 180 * tau**2 + 120 * tau**3)
    arc = np.clip(arc, 0.0, length)
    position = spline(arc)
    acceleration = spline(arc, 2) * arc_rate[:, None] ** 2 + spline(arc, 1) * arc_accel[:, None]
    pose = from_planning(position, geometry)
    pose[0], pose[-1] = poses[0], poses[-1]
    tilt = flat_body_tilt(acceleration[:, :3], pose[:, 3], geometry)
    states = np.concatenate([pose, arm_joints_for_tilt(tilt, geometry)], axis=1)
    return Trajectory(times, states, float(duration), float(sigma), float(gap))


# ---------------------------------------------------------------------------------------------
# Labels


def avoidance_label(states: np.ndarray, env: Mapping[str, Any], yaw_threshold_rad: float) -> str:
    """The avoidance case of a path relative to the environment's primary obstacle.

    Over the steps where the object centre is within the obstacle's extent along the travel
    direction (the nearest step to its centre if none), the mean margins ``z - top``
    (``over``), ``l - l_max`` (``left``), ``l_min - l`` (``right``) and ``bottom - z``
    (``under``) are compared and the largest names the direction. The motion is ``yaw`` when the
    range of the bar yaw over the path is at least ``yaw_threshold_rad``.

    Parameters
    ----------
    states : (T, >= 4) path or trajectory ``[x, y, z, psi, ...]``.
    env : environment dict.

    Returns
    -------
    e.g. ``"over-noyaw"`` or ``"left-yaw"`` (:data:`AVOIDANCE_CASES`, or ``"under-..."``).
    """
    states = np.atleast_2d(np.asarray(states, dtype=float))
    _, obstacle = primary_obstacle(env)
    origin, heading, _ = travel_frame(env)
    near, far, right, left, s_centre, _ = travel_extent(obstacle, origin, heading)
    lateral_axis = np.array([-heading[1], heading[0]])
    offset = states[:, :2] - origin[:2]
    along, lateral = offset @ heading, offset @ lateral_axis
    inside = (along >= near) & (along <= far)
    if not np.any(inside):
        inside = np.zeros_like(inside)
        inside[np.argmin(np.abs(along - s_centre))] = True
    height = states[inside, 2]
    margins = {
        "over": float(np.mean(height - obstacle.upper[2])),
        "left": float(np.mean(lateral[inside] - left)),
        "right": float(np.mean(right - lateral[inside])),
        "under": float(np.mean(obstacle.lower[2] - height)),
    }
    direction = max(margins, key=margins.__getitem__)
    yaw_range = float(np.max(states[:, 3]) - np.min(states[:, 3]))
    return f"{direction}-{'yaw' if yaw_range >= yaw_threshold_rad else 'noyaw'}"


# ---------------------------------------------------------------------------------------------
# Planning one demonstration (runs in a worker process)


def plan_demonstration(env: Mapping[str, Any], settings: AerialSettings) -> dict[str, Any]:
    """Plan, simplify, smooth and time one demonstration; retries up to ``max_attempts``.

    Returns
    -------
    dict with ``times`` (T,), ``states`` (T, 7), ``path`` (P, 4), ``label`` and ``info``
    (JSON-able planner statistics).

    Raises
    ------
    RuntimeError when no attempt gives a valid trajectory.
    """
    demo, geometry = settings.demonstrations, settings.geometry
    obstacles = obstacles_of(env)
    began = time.perf_counter()
    failures = []
    for attempt in range(1, demo.max_attempts + 1):
        plan = plan_path(env, demo.planner, demo.budget_s, geometry, settings.bounds,
                         demo.plan_margin_m, demo.motion_resolution_m,
                         demo.simplify_budget_s if demo.simplify else None, demo.straighten)
        if not plan["solved"] or not plan["valid"]:
            failures.append("no exact solution" if not plan["solved"] else "invalid path")
            if not plan["solved"] and attempt < demo.max_attempts and not has_path(
                    env, geometry, settings.bounds,
                    settings.environment_family.feasibility_budget_s, demo.motion_resolution_m):
                # the optimal planner found nothing in its whole budget and the family's own
                # feasibility search (witness paths, then RRTConnect) finds no path either: the
                # world is taken as having none, as the family rejects such draws, instead of
                # spending the remaining attempts' budgets on it
                failures.append("no path found by the feasibility search "
                                f"({settings.environment_family.feasibility_budget_s:g} s "
                                "RRTConnect) either: given up")
                break
            continue
        trajectory = time_parameterize(plan["poses"], demo, geometry, obstacles)
        if trajectory.min_clearance_m < demo.trajectory_margin_m:
            failures.append(f"trajectory clearance {trajectory.min_clearance_m:.3f} m")
            continue
        info = {
            "planner": demo.planner,
            "attempts": attempt,
            "solve_time_s": plan["solve_time_s"],
            "simplify_time_s": plan["simplify_time_s"],
            "wall_time_s": time.perf_counter() - began,
            "raw_cost": plan["raw_cost"],
            "raw_length_m": plan["raw_length_m"],
            "cost": plan["cost"],
            "length_m": plan["length_m"],
            "trajectory_length_m": centre_path_length(trajectory.states),
            "duration_s": trajectory.duration,
            "smoothing_sigma_m": trajectory.smoothing_sigma_m,
            "min_clearance_m": trajectory.min_clearance_m,
        }
        return {"times": trajectory.times, "states": trajectory.states, "path": plan["poses"],
                "label": avoidance_label(trajectory.states, env, demo.yaw_threshold_rad),
                "info": info}
    raise RuntimeError(f"{env.get('name', 'environment')}: no valid demonstration after "
                       f"{attempt} of {demo.max_attempts} attempts ({'; '.join(failures)})")


def _worker(env: dict, settings: AerialSettings, seed: int) -> dict[str, Any]:
    from ompl import util as ou

    # a fresh process per task (max_tasks_per_child=1): OMPL takes the seed before its first RNG
    ou.RNG.setSeed(seed)
    return plan_demonstration(env, settings)


# ---------------------------------------------------------------------------------------------
# Cache


def _hashed_settings(settings: AerialSettings, envs: Sequence[Mapping[str, Any]]) -> dict:
    demo = to_plain(settings.demonstrations)
    demo.pop("n_workers")  # parallelism does not change the demonstrations
    return {
        "format_version": FORMAT_VERSION,
        "geometry": to_plain(settings.geometry),
        "bounds": to_plain(settings.bounds),
        "demonstrations": demo,
        "environments": [dict(env) for env in envs],
    }


def demo_settings_hash(settings: AerialSettings) -> str:
    """SHA-256 (hex) of everything that determines the demonstrations (module docstring)."""
    plain = _hashed_settings(settings, demo_environments(settings))
    text = json.dumps(plain, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def cache_paths(cache_dir: str | Path, settings_hash: str) -> tuple[Path, Path]:
    """The ``.npz`` and ``.json`` files of a cache entry."""
    stem = Path(cache_dir) / f"{SCENARIO}-demos-{settings_hash[:16]}"
    return stem.with_suffix(".npz"), stem.with_suffix(".json")


def committed_cache_dir() -> Path:
    """The package's ``data/`` folder: the committed (shipped, read-only) demonstration sets.

    Searched before the cache directory; nothing writes there at run time
    (:func:`planner.scenarios.demo_cache.writable_cache_path`)."""
    return Path(__file__).resolve().parent / "data"


def managed_demo_path(folder: Path, key: str) -> Path:
    """The file of one managed demonstration (:class:`.management.ClassDemonstrator`)."""
    return Path(folder) / f"aerial-transport-managed-{key[:16]}.npz"


def load_managed_demo(folder: Path, key: str) -> tuple[np.ndarray, np.ndarray] | str | None:
    """The cached demonstration ``(times, states)``, the cached failure message, or None."""
    path = managed_demo_path(folder, key)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as archive:
            header = json.loads(archive["header"].tobytes().decode())
            if header.get("key") != key:
                return None
            if header.get("error"):
                return str(header["error"])
            return np.asarray(archive["times"], dtype=float), np.asarray(archive["states"],
                                                                         dtype=float)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return None


def save_managed_demo(folder: Path, key: str, world: Mapping[str, Any], label: str,
                      times: np.ndarray | None, states: np.ndarray | None,
                      error: str = "") -> Path:
    """Write one managed demonstration (or, with ``error``, the generator's failure) into
    ``folder``, a cache directory (never the package's ``data/``: :func:`writable_cache_path`)."""
    path = managed_demo_path(writable_cache_path(folder), key)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = {"scenario": "aerial-transport", "key": key, "world": world, "label": label,
              "error": error}
    arrays = {"header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    if times is not None and states is not None:
        arrays["times"] = np.asarray(times, dtype=float)
        arrays["states"] = np.asarray(states, dtype=float)
    return save_npz_atomically(path, arrays, compressed=True)


def save_demonstrations(
    demos: DemoSet, settings: AerialSettings, cache_dir: str | Path
) -> tuple[Path, Path]:
    """Write a demonstration set under its settings hash; returns (npz, json) paths."""
    key = demo_settings_hash(settings)
    if demos.settings_hash != key:
        raise ValueError("demos: made with other settings than the ones given")
    npz_path, json_path = cache_paths(writable_cache_path(cache_dir), key)
    arrays: dict[str, np.ndarray] = {"settings_hash": np.array(key)}
    for m in range(len(demos)):
        arrays[f"times_{m}"] = np.asarray(demos.times[m], dtype=float)
        arrays[f"states_{m}"] = np.asarray(demos.states[m], dtype=float)
        arrays[f"path_{m}"] = np.asarray(demos.paths[m], dtype=float)
    header = {
        "scenario": SCENARIO,
        "settings_hash": key,
        "settings": _hashed_settings(settings, demos.env),
        "count": len(demos),
        "envs": demos.env,
        "labels": demos.labels,
        "intended_labels": demos.intended_labels,
        "info": demos.info,
    }
    write_atomically(npz_path, lambda stream: np.savez_compressed(stream, **arrays))
    write_atomically(json_path, lambda stream: stream.write(json.dumps(header, indent=1).encode()))
    return npz_path, json_path


def load_demonstrations(settings: AerialSettings, cache_dir: str | Path) -> DemoSet | None:
    """The cached set made with exactly these settings, or None (missing, unreadable, or made with
    other settings)."""
    key = demo_settings_hash(settings)
    npz_path, json_path = cache_paths(cache_dir, key)
    if not (npz_path.exists() and json_path.exists()):
        return None
    try:
        header = json.loads(json_path.read_text())
        expected = json.loads(json.dumps(_hashed_settings(settings, demo_environments(settings))))
        if header.get("settings_hash") != key or header.get("settings") != expected:
            return None
        count = int(header["count"])
        with np.load(npz_path, allow_pickle=False) as archive:
            if str(archive["settings_hash"]) != key:
                return None
            times = [archive[f"times_{m}"] for m in range(count)]
            states = [archive[f"states_{m}"] for m in range(count)]
            paths = [archive[f"path_{m}"] for m in range(count)]
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile, json.JSONDecodeError):
        return None
    return DemoSet(env=header["envs"], times=times, states=states, labels=header["labels"],
                   paths=paths, info=header["info"], intended_labels=header["intended_labels"],
                   settings_hash=key)


def generate_demonstrations(
    settings: AerialSettings,
    cache_dir: str | Path | None,
    n_workers: int | None = None,
    progress: bool = True,
) -> DemoSet:
    """The demonstration set for these settings: from the cache when it holds them, else planned
    in parallel (one fresh process per demonstration) and written to the cache.

    Parameters
    ----------
    settings : the scenario settings (``demonstrations`` section drives the generation).
    cache_dir : folder of the cache (None: no cache, always plan).
    n_workers : parallel processes; None takes ``demonstrations.n_workers`` (0 = all cores).
    progress : show a tqdm progress bar.
    """
    from tqdm import tqdm

    if cache_dir is not None:
        cached = load_demonstrations(settings, cache_dir)
        if cached is not None:
            return cached
    cases = demo_cases(settings)
    workers = n_workers if n_workers is not None else settings.demonstrations.n_workers
    if workers < 0:
        raise ValueError(f"n_workers: must be >= 0 (0 = all cores), got {workers!r}")
    workers = workers or os.cpu_count() or 1
    base_seed = 1000 * settings.demonstrations.seed + 1  # OMPL ignores a zero seed
    results: list[dict[str, Any] | None] = [None] * len(cases)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context,
                             max_tasks_per_child=1) as pool:
        futures = {pool.submit(_worker, env, settings, base_seed + index): index
                   for index, (env, _) in enumerate(cases)}
        for future in tqdm(as_completed(futures), total=len(futures), desc="aerial demos",
                           disable=not progress):
            results[futures[future]] = future.result()
    done = [r for r in results if r is not None]
    intended = [label for _, label in cases]
    demos = DemoSet(
        env=[env for env, _ in cases],
        times=[r["times"] for r in done],
        states=[r["states"] for r in done],
        labels=[r["label"] for r in done],
        paths=[r["path"] for r in done],
        info=[r["info"] for r in done],
        intended_labels=None if any(label is None for label in intended) else intended,
        settings_hash=demo_settings_hash(settings),
    )
    if cache_dir is not None:
        save_demonstrations(demos, settings, cache_dir)
    return demos
