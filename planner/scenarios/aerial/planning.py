"""OMPL planning of the bar transport: problem set-up, demonstration plans, the baseline runner.

State space: ``RealVectorStateSpace(4)`` over ``(x, y, z, (L/2) psi)`` (object centre and scaled
yaw). Scaling the yaw by the half bar length makes the Euclidean path length the RMS travel of the
two bar ends, so OMPL's ``PathLengthOptimizationObjective`` is the transport effort and the
informed planners (which need a real-vector space) apply.

Collision checking uses the exact envelope clearance of :mod:`.geometry`: a state is valid when the
clearance is at least ``margin_m``. A motion is checked at ``n`` evenly spaced states with
``n`` chosen so that no envelope point moves more than ``resolution_m`` between two of them (a
point at distance ``rho <= L/2 + r_s`` from the centre moves at most ``|dp| + rho |dpsi|``). The
signed distance is 1-Lipschitz in the point positions, so with ``margin_m >= resolution_m / 2`` the
whole continuous motion is collision-free; with a smaller margin the check is at that resolution,
well below the 0.1 m diameter of the bar capsule.

OMPL objects are not picklable: build and solve inside the process that uses them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pdmp._checks import non_negative_number, positive_number
from planner.scenarios.aerial.environment import obstacles_of, pose_of
from planner.scenarios.aerial.geometry import (
    Box,
    Obstacle,
    centre_lengths,
    envelope_clearance,
    point_box_signed_distance,
    point_cylinder_signed_distance,
)
from planner.scenarios.aerial.settings import (
    CONTINUABLE_PLANNERS,
    OPTIMAL_PLANNERS,
    AerialGeometry,
    PlanningBounds,
)

__all__ = [
    "EnvelopeChecker",
    "to_planning",
    "from_planning",
    "centre_path_length",
    "straighten_components",
    "plan_path",
    "plan_with_ompl",
    "has_path",
]


def to_planning(pose: np.ndarray, geometry: AerialGeometry) -> np.ndarray:
    """Poses ``[x, y, z, psi]`` (..., 4) -> planning states ``[x, y, z, (L/2) psi]``."""
    state = np.array(pose, dtype=float)
    state[..., 3] *= geometry.half_length_m
    return state


def from_planning(state: np.ndarray, geometry: AerialGeometry) -> np.ndarray:
    """Planning states ``[x, y, z, (L/2) psi]`` (..., 4) -> poses ``[x, y, z, psi]``."""
    pose = np.array(state, dtype=float)
    pose[..., 3] /= geometry.half_length_m
    return pose


def centre_path_length(poses: np.ndarray) -> float:
    """Length of the object-centre polyline, ``sum_k |p_{k+1} - p_k|``, from (P, >= 3) poses."""
    poses = np.asarray(poses, dtype=float)
    if poses.shape[0] < 2:
        return 0.0
    return float(centre_lengths(poses[None])[0])


class EnvelopeChecker:
    """State and motion validity of the transport envelope among fixed obstacles.

    Parameters
    ----------
    obstacles : boxes and cylinders.
    geometry : the envelope.
    margin_m : a pose is valid when its clearance is >= this.
    resolution_m : largest envelope-point displacement between two checked poses of a motion.
    """

    def __init__(
        self,
        obstacles: Sequence[Obstacle],
        geometry: AerialGeometry,
        margin_m: float,
        resolution_m: float,
    ) -> None:
        non_negative_number(margin_m, "margin_m")
        positive_number(resolution_m, "resolution_m")
        self.obstacles = tuple(obstacles)
        self.geometry = geometry
        self.margin_m = float(margin_m)
        self.resolution_m = float(resolution_m)

    def clearance(self, poses: np.ndarray) -> np.ndarray:
        """(T,) envelope clearance of poses (T, 4) ``[x, y, z, psi]``."""
        poses = np.atleast_2d(poses)
        return envelope_clearance(poses[:, :3], poses[:, 3], self.obstacles, self.geometry)

    def poses_valid(self, poses: np.ndarray) -> bool:
        """True when every pose (T, 4) has clearance >= margin.

        A cheap bound decides most calls: the whole envelope lies within ``reach`` of the centre
        and the centre itself lies on the capsule.
        """
        poses = np.atleast_2d(poses)
        centre_distance = np.full(poses.shape[0], np.inf)
        for obstacle in self.obstacles:
            if isinstance(obstacle, Box):
                distance = point_box_signed_distance(poses[:, :3], obstacle)
            else:
                distance = point_cylinder_signed_distance(poses[:, :3], obstacle)
            centre_distance = np.minimum(centre_distance, distance)
        if np.any(centre_distance - self.geometry.capsule_radius_m < self.margin_m):
            return False
        undecided = centre_distance - self.geometry.reach_m < self.margin_m
        if not np.any(undecided):
            return True
        return bool(np.all(self.clearance(poses[undecided]) >= self.margin_m))

    def motion_poses(self, pose_a: np.ndarray, pose_b: np.ndarray) -> np.ndarray:
        """Poses (n + 1, 4) along the straight planning-space motion ``pose_a`` -> ``pose_b``."""
        pose_a, pose_b = np.asarray(pose_a, dtype=float), np.asarray(pose_b, dtype=float)
        displacement = (np.linalg.norm(pose_b[:3] - pose_a[:3])
                        + self.geometry.reach_m * abs(pose_b[3] - pose_a[3]))
        steps = max(1, math.ceil(displacement / self.resolution_m))
        fraction = np.linspace(0.0, 1.0, steps + 1)[:, None]
        return pose_a + fraction * (pose_b - pose_a)

    def motion_valid(self, pose_a: np.ndarray, pose_b: np.ndarray) -> bool:
        """True when the straight motion between two poses keeps clearance >= margin."""
        return self.poses_valid(self.motion_poses(pose_a, pose_b))


def _blend_component(states: np.ndarray, component: int, first: int, last: int) -> np.ndarray:
    """Copy of ``states`` whose ``component`` between rows ``first`` and ``last`` is linear in the
    arc length of the other components (so that it changes in proportion to their travel)."""
    result = states.copy()
    others = np.delete(states[first:last + 1], component, axis=1)
    travel = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(others, axis=0), axis=1))])
    if travel[-1] <= 1e-12:
        return result
    fraction = travel / travel[-1]
    low, high = states[first, component], states[last, component]
    result[first:last + 1, component] = low + fraction * (high - low)
    return result


def straighten_components(
    poses: np.ndarray, checker: EnvelopeChecker, components: Sequence[int] = (3, 2, 1)
) -> np.ndarray:
    """Component-wise shortcutting of a path in the planning metric.

    Sampling planners leave the path wandering in directions the cost barely sees (a yaw excursion
    of 0.2 rad over 3 m adds about 4 mm). For each component in turn (yaw, z, y by default) and
    each vertex span ``[i, j]``, longest spans first, the component between vertices i and j is
    replaced by a blend linear in the travel of the other components; the change is kept if every
    motion stays valid. With increments ``a_k`` of the other components and ``b_k`` of this one,
    ``sum_k |(a_k, b_k)| >= |(sum_k a_k, sum_k b_k)|`` (Minkowski), and the blend reaches the
    right-hand side on the span, so the planning-metric length never increases.

    Parameters
    ----------
    poses : (P, 4) path ``[x, y, z, psi]``; its end points are kept.
    checker : validity of the motions (its margin applies).
    components : indices into the planning state ``[x, y, z, (L/2) psi]``.

    Returns
    -------
    (P, 4) path.
    """
    geometry = checker.geometry
    states = to_planning(np.asarray(poses, dtype=float), geometry)
    count = states.shape[0]

    def valid(candidate: np.ndarray, first: int, last: int) -> bool:
        path = from_planning(candidate, geometry)
        return all(checker.motion_valid(path[k], path[k + 1]) for k in range(first, last))

    for component in components:
        for span in range(count - 1, 1, -1):
            for first in range(0, count - span):
                last = first + span
                candidate = _blend_component(states, component, first, last)
                if np.allclose(candidate, states, atol=1e-12, rtol=0.0):
                    continue
                if valid(candidate, first, last):
                    states = candidate
    return from_planning(states, geometry)


class _Problem:
    """One OMPL problem: space, space information, problem definition (and the Python objects the
    C++ side refers to, kept alive here)."""

    def __init__(
        self,
        checker: EnvelopeChecker,
        start: np.ndarray,
        goal: np.ndarray,
        bounds: PlanningBounds,
    ) -> None:
        from ompl import base as ob
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_WARN)
        geometry = checker.geometry
        self.checker = checker
        self.space = ob.RealVectorStateSpace(4)
        limits = ob.RealVectorBounds(4)
        rows = list(bounds.as_array_rows())
        rows[3] = (rows[3][0] * geometry.half_length_m, rows[3][1] * geometry.half_length_m)
        for axis, (low, high) in enumerate(rows):
            limits.setLow(axis, low)
            limits.setHigh(axis, high)
        self.space.setBounds(limits)
        self.info = ob.SpaceInformation(self.space)
        # the callbacks must not refer back to this object or to OMPL objects: a cycle through
        # the C++ side is invisible to Python's garbage collector
        self.info.setStateValidityChecker(_state_validity_function(checker))
        self.motion_validator = _make_motion_validator(ob, self.info, checker)
        self.info.setMotionValidator(self.motion_validator)
        self.info.setup()
        self.definition = ob.ProblemDefinition(self.info)
        self.start_state = self._state(to_planning(start, geometry))
        self.goal_state = self._state(to_planning(goal, geometry))
        self.definition.setStartAndGoalStates(self.start_state, self.goal_state)
        self.objective = ob.PathLengthOptimizationObjective(self.info)
        self.definition.setOptimizationObjective(self.objective)

    def _state(self, values: np.ndarray):
        state = self.info.allocState()
        for axis in range(4):
            state[axis] = float(values[axis])
        return state

    def pose(self, state) -> np.ndarray:
        """A planning state as a pose ``[x, y, z, psi]``."""
        return _state_pose(state, self.checker.geometry)

    def path_poses(self, path) -> np.ndarray:
        """(P, 4) poses of a ``PathGeometric``."""
        return np.stack([self.pose(state) for state in path.getStates()])

    def solution_poses(self) -> np.ndarray | None:
        """Poses of the current exact solution, or None."""
        if not self.definition.hasExactSolution():
            return None
        return self.path_poses(self.definition.getSolutionPath())


def _state_pose(state: Any, geometry: AerialGeometry) -> np.ndarray:
    return np.array([state[0], state[1], state[2], state[3] / geometry.half_length_m])


def _state_validity_function(checker: EnvelopeChecker) -> Any:
    def state_valid(state: Any) -> bool:
        return checker.poses_valid(_state_pose(state, checker.geometry)[None, :])

    return state_valid


def _make_motion_validator(ob: Any, info: Any, checker: EnvelopeChecker) -> Any:
    class EnvelopeMotionValidator(ob.MotionValidator):
        """Checks a straight planning-space motion with :meth:`EnvelopeChecker.motion_valid`."""

        def checkMotion(self, state_a, state_b) -> bool:  # noqa: N802 (OMPL's name)
            geometry = checker.geometry
            return checker.motion_valid(_state_pose(state_a, geometry),
                                        _state_pose(state_b, geometry))

    return EnvelopeMotionValidator(info)


def _make_planner(name: str, info: Any) -> Any:
    from ompl import geometric as og

    if name not in OPTIMAL_PLANNERS + ("RRTConnect",):
        raise ValueError(f"planner_name: expected one of {list(OPTIMAL_PLANNERS)}, got {name!r}")
    return getattr(og, name)(info)


def _checked_env(env: Mapping[str, Any]) -> tuple[tuple[Obstacle, ...], np.ndarray, np.ndarray]:
    return obstacles_of(env), pose_of(env, "start"), pose_of(env, "goal")


def plan_path(
    env: Mapping[str, Any],
    planner_name: str,
    budget_s: float,
    geometry: AerialGeometry,
    bounds: PlanningBounds,
    margin_m: float,
    resolution_m: float,
    simplify_budget_s: float | None = 1.0,
    straighten: bool = True,
) -> dict[str, Any]:
    """Plan once with an OMPL optimal planner, then simplify with OMPL's path simplifier and
    (optionally) :func:`straighten_components`.

    Parameters
    ----------
    env : environment dict (see :mod:`.environment`).
    planner_name : one of :data:`OPTIMAL_PLANNERS`.
    budget_s : wall-clock budget of the single ``solve``.
    margin_m, resolution_m : see :class:`EnvelopeChecker`.
    simplify_budget_s : budget of ``PathSimplifier.simplify`` (shortcutting, vertex reduction);
        None skips it.
    straighten : run :func:`straighten_components` (yaw, z, y) on the simplified path.

    Returns
    -------
    dict with ``solved`` (bool), ``raw_poses`` (P, 4) and ``poses`` (Q, 4) (simplified; both
    ``[x, y, z, psi]``), ``raw_cost``/``cost`` (planning-metric length), ``raw_length_m``/
    ``length_m`` (object-centre length), ``solve_time_s`` (real elapsed), ``simplify_time_s``.
    """
    from ompl import geometric as og

    obstacles, start, goal = _checked_env(env)
    checker = EnvelopeChecker(obstacles, geometry, margin_m, resolution_m)
    problem = _Problem(checker, start, goal, bounds)
    planner = _make_planner(planner_name, problem.info)
    planner.setProblemDefinition(problem.definition)
    planner.setup()
    began = time.perf_counter()
    planner.solve(float(budget_s))
    solve_time = time.perf_counter() - began
    result: dict[str, Any] = {"planner": planner_name, "solved": False, "solve_time_s": solve_time}
    if not problem.definition.hasExactSolution():
        return result
    path = problem.definition.getSolutionPath()
    raw_poses = problem.path_poses(path)
    result.update(solved=True, raw_poses=raw_poses, raw_cost=float(path.length()),
                  raw_length_m=centre_path_length(raw_poses))
    began = time.perf_counter()
    if simplify_budget_s is not None:
        simplifier = og.PathSimplifier(problem.info)
        simplifier.simplify(path, float(simplify_budget_s))
    poses = problem.path_poses(path)
    if straighten:
        poses = straighten_components(poses, checker)
    result["simplify_time_s"] = time.perf_counter() - began
    cost = float(np.sum(np.linalg.norm(np.diff(to_planning(poses, geometry), axis=0), axis=1)))
    result.update(poses=poses, cost=cost, length_m=centre_path_length(poses),
                  valid=bool(all(checker.motion_valid(a, b) for a, b in zip(poses[:-1], poses[1:],
                                                                             strict=True))))
    return result


def plan_with_ompl(
    env: Mapping[str, Any],
    planner_name: str,
    budget_s: float,
    checkpoints_s: Sequence[float] = (1.0, 5.0, 30.0),
    geometry: AerialGeometry | None = None,
    bounds: PlanningBounds | None = None,
    margin_m: float = 0.0,
    resolution_m: float = 0.02,
    increment_s: float = 0.05,
) -> dict[str, Any]:
    """Baseline: run an OMPL optimal planner for ``budget_s`` and record its best cost over time.

    The planner first runs until its first exact solution (or the budget), then ``solve`` is
    called again in increments of ``increment_s`` (these planners continue their search, AORRTC
    cannot) until the budget is spent. After every call the current best path is recorded; the
    value at a checkpoint is the best path the planner held at that time.

    Parameters
    ----------
    env : environment dict.
    planner_name : one of :data:`CONTINUABLE_PLANNERS` (RRTstar, InformedRRTstar, BITstar).
    budget_s : total planning time, seconds.
    checkpoints_s : times at which to report the best path; a checkpoint after the real elapsed
        time reports NaN.
    margin_m, resolution_m : collision model (:class:`EnvelopeChecker`); the default margin 0 is
        the bare envelope.
    increment_s : length of each continued ``solve``.

    Returns
    -------
    dict with ``planner``, ``solved``, ``time_to_first_s`` (NaN if none), ``first_length_m`` and
    ``first_cost`` (object-centre length and planning-metric cost of the first solution),
    ``checkpoints_s`` (list), ``best_length_m`` and ``best_cost`` (lists, one per checkpoint),
    ``final_length_m``, ``final_cost``, ``elapsed_s`` (real, planners may overrun) and
    ``history`` (list of ``(elapsed_s, cost, length_m)`` after each call).
    """
    from ompl import base as ob

    if planner_name not in CONTINUABLE_PLANNERS:
        raise ValueError(f"planner_name: expected one of {list(CONTINUABLE_PLANNERS)} (planners "
                         f"that can continue a search), got {planner_name!r}")
    positive_number(budget_s, "budget_s")
    positive_number(increment_s, "increment_s")
    checkpoints = [positive_number(c, f"checkpoints_s[{i}]") for i, c in enumerate(checkpoints_s)]
    geometry = geometry or AerialGeometry()
    bounds = bounds or PlanningBounds()
    obstacles, start, goal = _checked_env(env)
    checker = EnvelopeChecker(obstacles, geometry, margin_m, resolution_m)
    problem = _Problem(checker, start, goal, bounds)
    planner = _make_planner(planner_name, problem.info)
    planner.setProblemDefinition(problem.definition)
    planner.setup()

    began = time.perf_counter()

    def first_found_or_spent() -> bool:
        # the problem definition only learns of a solution when solve() returns; the planner's
        # own best cost is current
        return (planner.bestCost().value() < math.inf
                or time.perf_counter() - began >= budget_s)

    history: list[tuple[float, float, float]] = []

    def record() -> None:
        if problem.definition.hasExactSolution():
            path = problem.definition.getSolutionPath()
            history.append((time.perf_counter() - began, float(path.length()),
                            centre_path_length(problem.path_poses(path))))

    planner.solve(ob.PlannerTerminationCondition(first_found_or_spent))
    record()
    result: dict[str, Any] = {"planner": planner_name, "budget_s": float(budget_s)}
    if history:
        result.update(time_to_first_s=history[0][0], first_cost=history[0][1],
                      first_length_m=history[0][2])
    else:
        result.update(time_to_first_s=math.nan, first_cost=math.nan, first_length_m=math.nan)
    while time.perf_counter() - began < budget_s:
        remaining = budget_s - (time.perf_counter() - began)
        planner.solve(float(min(increment_s, remaining)))
        record()
    elapsed = time.perf_counter() - began
    best_length, best_cost = [], []
    for checkpoint in checkpoints:
        held = [entry for entry in history if entry[0] <= checkpoint]
        if checkpoint > elapsed or not held:
            best_length.append(math.nan)
            best_cost.append(math.nan)
        else:
            best_length.append(held[-1][2])
            best_cost.append(held[-1][1])
    result.update(
        solved=bool(history),
        checkpoints_s=checkpoints,
        best_length_m=best_length,
        best_cost=best_cost,
        final_length_m=history[-1][2] if history else math.nan,
        final_cost=history[-1][1] if history else math.nan,
        elapsed_s=elapsed,
        history=history,
    )
    return result


def _witness_paths(start: np.ndarray, goal: np.ndarray, bounds: PlanningBounds) -> list[np.ndarray]:
    """Simple candidate paths (K, 4): climb to near the ceiling and cross; or go around either
    side at the lateral bounds."""
    ceiling = bounds.z_m[1] - 1e-6
    over = [start, [*start[:2], ceiling, start[3]], [*goal[:2], ceiling, goal[3]], goal]
    paths = [np.array(over)]
    for lateral in (bounds.y_m[1] - 1e-6, bounds.y_m[0] + 1e-6):
        paths.append(np.array([start, [start[0], lateral, start[2], start[3]],
                               [goal[0], lateral, goal[2], goal[3]], goal]))
    return paths


def has_path(
    env: Mapping[str, Any],
    geometry: AerialGeometry | None = None,
    bounds: PlanningBounds | None = None,
    budget_s: float = 0.5,
    resolution_m: float = 0.02,
) -> bool:
    """Whether a collision-free path (clearance >= 0) from start to goal is known to exist.

    First a few witness paths are checked exactly (over the top near the ceiling, around either
    side); if none is free, OMPL's RRTConnect searches for ``budget_s``. A False answer therefore
    means "none found", which is the rejection rule of the random family.
    """
    geometry = geometry or AerialGeometry()
    bounds = bounds or PlanningBounds()
    obstacles, start, goal = _checked_env(env)
    checker = EnvelopeChecker(obstacles, geometry, 0.0, resolution_m)
    if not (checker.poses_valid(start) and checker.poses_valid(goal)):
        return False
    for witness in _witness_paths(start, goal, bounds):
        if all(checker.motion_valid(a, b) for a, b in zip(witness[:-1], witness[1:], strict=True)):
            return True
    problem = _Problem(checker, start, goal, bounds)
    planner = _make_planner("RRTConnect", problem.info)
    planner.setProblemDefinition(problem.definition)
    planner.setup()
    planner.solve(float(budget_s))
    return bool(problem.definition.hasExactSolution())
