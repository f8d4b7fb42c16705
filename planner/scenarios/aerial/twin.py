"""Twin obstacles (thesis 3.3.2, Fig. 3.7c-d): re-plan the style once the first box is passed.

Two obstacles lie in sequence along the travel direction. At the start only the first (the
primary obstacle, nearest ahead) is observed, and the plan is made for it alone. The first counts
as passed at the first sample ``k`` whose object centre lies beyond its far edge along the travel
direction by ``[twin] pass_margin_m``; the second is observed there and the style is re-computed
for the environment that holds the obstacles not yet passed (features relative to the original
start, as the thesis does). The new motion continues the *same* run of the primitive: its closed
form starts at ``t_k`` (``ClosedForm(start_time_s = t_k)``) from the current state
``(q_k, qd_k)`` with the original start, goal and execution time, so the phase carries on and the
trajectory is continuous in position and velocity by construction:

    q_new(t_k) = q_k,   qd_new(t_k) = qd_k.

The re-plan is checked against every obstacle (the rear of the bar is still beside the first box).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from pdmp._classified import ClassifiedPlanResult, ClassifiedPrimitive
from planner.scenarios.aerial.environment import (
    obstacles_of,
    primary_obstacle,
    travel_extent,
    travel_frame,
)

__all__ = ["TwinPlan", "passed_index", "plan_twin", "example_twin_environments"]


def _box(x_m: float, y_low_m: float, y_high_m: float, top_m: float) -> dict:
    return {"box": {"center": [x_m, 0.5 * (y_low_m + y_high_m), 0.5 * top_m],
                    "half_size": [0.2, 0.5 * (y_high_m - y_low_m), 0.5 * top_m]}}


def example_twin_environments() -> dict[str, dict]:
    """Two-box environments like thesis Fig. 3.7c-d: the second box needs another class.

    ``over-then-left``: a low wide box, then a tall one reaching left of the line;
    ``over-then-right``: a low wide box, then a tall one reaching right of it;
    ``left-then-over``: a tall box reaching right of the line, then a low wide one.
    Start ``(-3, 0, 1, 0)``, goal ``(3, 0, 1, 0)``.
    """
    ends = {"start": [-3.0, 0.0, 1.0, 0.0], "goal": [3.0, 0.0, 1.0, 0.0]}
    return {
        "over-then-left": {**ends, "obstacles": [_box(-1.4, -1.9, 1.9, 1.0),
                                                 _box(1.4, -1.8, 0.2, 1.9)]},
        "over-then-right": {**ends, "obstacles": [_box(-1.2, -1.9, 1.9, 0.9),
                                                  _box(1.4, -0.3, 1.9, 1.9)]},
        "left-then-over": {**ends, "obstacles": [_box(-1.4, -1.8, 0.2, 1.9),
                                                 _box(1.4, -1.9, 1.9, 1.0)]},
    }


@dataclasses.dataclass(frozen=True)
class TwinPlan:
    """A twin-obstacle motion: the first plan up to the switch, the re-plan after it.

    Attributes
    ----------
    times : (K + 1,) seconds.
    positions, velocities : (K + 1, 7) the executed motion.
    switch_index : ``k``, the first sample of the re-plan (the first plan's samples ``< k`` are
        kept).
    switch_time_s : ``t_k``.
    first : the plan for the first obstacle alone (over its whole horizon).
    second : the re-plan from ``t_k`` (its first sample is the state at ``t_k``).
    accepted : whether both plans were accepted by the collision model.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    switch_index: int
    switch_time_s: float
    first: ClassifiedPlanResult
    second: ClassifiedPlanResult
    accepted: bool


def _observed(env: Mapping[str, Any], keep: list[int]) -> dict:
    observed = copy.deepcopy(dict(env))
    observed["obstacles"] = [env["obstacles"][i] for i in keep]
    return observed


def passed_index(
    env: Mapping[str, Any], positions: np.ndarray, obstacle_index: int, pass_margin_m: float
) -> int | None:
    """The first sample whose object centre is beyond obstacle ``obstacle_index``'s far edge.

    Parameters
    ----------
    env : the environment (its start and goal define the travel frame).
    positions : (K + 1, >= 2) trajectory.
    obstacle_index : which obstacle of ``env``.
    pass_margin_m : the centre must be this far beyond the far edge.

    Returns
    -------
    int or None if the motion never passes it.
    """
    origin, heading, _ = travel_frame(env)
    obstacle = obstacles_of(env)[obstacle_index]
    _, far, *_ = travel_extent(obstacle, origin, heading)
    along = (np.asarray(positions, dtype=float)[:, :2] - origin[:2]) @ heading
    beyond = np.flatnonzero(along > far + pass_margin_m)
    return int(beyond[0]) if beyond.size else None


def plan_twin(
    scenario: Any, primitive: ClassifiedPrimitive, env: Mapping[str, Any]
) -> TwinPlan:
    """Plan a two-obstacle environment with the re-plan after the first (module docstring).

    Parameters
    ----------
    scenario : the aerial scenario (collision model, features, start and goal).
    primitive : the per-class primitive of :meth:`AerialTransport.learn_planner`.
    env : an environment with two or more obstacles in sequence.

    Raises
    ------
    ValueError if ``env`` has fewer than two obstacles or the first plan never passes the first.
    """
    obstacles = env.get("obstacles", [])
    if len(obstacles) < 2:
        raise ValueError(f"env.obstacles: twin planning needs two obstacles, got {len(obstacles)}")
    first_index, _ = primary_obstacle(env)
    first_env = _observed(env, [first_index])
    first = scenario.plan_with(primitive, first_env)
    switch = passed_index(env, first.positions, first_index, scenario.config.twin.pass_margin_m)
    if switch is None or switch < 1 or switch >= first.positions.shape[0] - 1:
        raise ValueError("env.obstacles: the first plan never passes the first obstacle")

    remaining = [i for i in range(len(obstacles)) if i != first_index]
    second_env = _observed(env, remaining)
    q0, goal = scenario.start_goal(env)
    switch_time = float(first.times[switch])
    steps = first.positions.shape[0] - switch
    # the same execution time and sample spacing as the running motion: its phase carries on;
    # the learned re-plan first where the config asks for the learned plan, as the stack's
    # mission does, then the search
    second = scenario.replan(primitive, scenario.features(second_env), q0, goal,
                             scenario.acceptance(env), switch_time, first.positions[switch],
                             first.velocities[switch], first.duration_s, steps)
    if not math.isclose(float(second.times[0]), switch_time, rel_tol=0.0, abs_tol=1e-9):
        raise RuntimeError("twin re-plan: its first sample is not at the switch time")
    return TwinPlan(
        times=np.concatenate([first.times[:switch], second.times]),
        positions=np.vstack([first.positions[:switch], second.positions]),
        velocities=np.vstack([first.velocities[:switch], second.velocities]),
        switch_index=switch,
        switch_time_s=switch_time,
        first=first,
        second=second,
        accepted=bool(first.accepted and second.accepted),
    )
