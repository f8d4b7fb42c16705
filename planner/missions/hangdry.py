"""The hang-dry mission (thesis 6.2): two Pioneer-sized ground robots with 4-DoF arms fetch a cloth
from its pile, carry it around the boxes the simulator shows them and hang it on the hanger.

Planner
-------
The hang-dry scenario's seg-PDMP (:mod:`planner.scenarios.hangdry`), learned at
:meth:`HangDryMission.prepare` from the 20 committed demonstrations, run by
:class:`~planner.scenarios.hangdry.online.HangDryPlanner`: every phase is decided from the
situation at its start (robots' states, the obstacles known by then, the pile and the hanger),
aimed at its via-point, planned in closed form and checked by the collision and cloth model (the
optimizer re-plans a rejected phase). An obstacle that appears during a phase is taken into
account at the next phase switch: if it lies ahead, the next phase is an avoid again (phases 3
and 4 repeat). Causality: decisions before an observation do not see it, so the plan up to it is
the plan without it.

Robots and trajectories
-----------------------
``pioneer_left`` (holds cloth end 0) and ``pioneer_right``; each trajectory is
``[x, y, heading, q1, q2, q3, q4]`` (:data:`agents.controllers.GROUND_ARM_STATE_NAMES`): the agent
tracks the base and sends the arm's joint targets as ``"arm"`` commands. The phases' samples
(each phase has its own period) are resampled to the ``[seg] plan_dt_s`` grid by linear
interpolation. The simulator builds the mission's world from :meth:`sim_setup`: the robots at
their starts with the arms mounted toward each other, the cloth flat on its pile (each gripper
pinches its end when it gets there), the pile and the hanger; the boxes come from the stack
file's ``obstacle_timeline``.

``[mission_settings]`` keys: ``environment`` (the hang-dry JSON without ``obstacles``: starts,
pile, hanger), ``scenario_config``, ``goal_tolerance_m``, ``settle_speed_m_s``,
``tracking_bound_m`` (the largest base tracking error the run may show, reported against),
``grasp_tolerance_m`` (how close a gripper closes on its cloth end in the simulator).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bus import schema
from bus.frames import yaw_from_quaternion_xyzw
from bus.robots import GROUND_ARM_STATE_NAMES, HANG_DRY_ROBOTS
from pdmp._angles import wrap_angle
from pdmp._checks import positive_number
from planner.missions.base import (
    MissionAdapter,
    NominalPlan,
    ObstacleObservation,
    PhaseSpan,
    RobotSpec,
    SimSetup,
)

__all__ = ["HangDryMission", "ROBOT_IDS"]

ROBOT_IDS = HANG_DRY_ROBOTS
"""The simulator's names of the two robots (``sim.scenarios.HANG_DRY_NAMES``)."""

_KEYS = {"environment", "scenario_config", "goal_tolerance_m", "settle_speed_m_s",
         "tracking_bound_m", "grasp_tolerance_m"}


class HangDryMission(MissionAdapter):
    """The hang-dry scenario as a mission of the stack (see the module docstring)."""

    name = "hang-dry"

    def __init__(self, settings: Mapping[str, Any]) -> None:
        super().__init__(settings)
        from planner.scenarios import load_scenario

        unknown = set(self.settings) - _KEYS
        if unknown:
            raise ValueError(f"mission: unknown key(s) {sorted(unknown)} for hang-dry")
        if "environment" not in self.settings:
            raise ValueError("mission.environment: missing (starts, pile and hanger)")
        environment = dict(self.settings["environment"])
        if environment.get("obstacles"):
            raise ValueError("mission.environment.obstacles: the boxes come from the sim's "
                             "obstacle_timeline, not from the mission")
        config = self.settings.get("scenario_config")
        self.scenario = load_scenario("hang-dry", None if config is None else Path(config))
        self.environment = self.scenario.parse_environments(environment,
                                                            source="mission.environment")[0]
        for key, default in (("tracking_bound_m", 0.15), ("grasp_tolerance_m", 0.04)):
            positive_number(self.settings.get(key, default), f"mission.{key}")
        self.tracking_bound_m = float(self.settings.get("tracking_bound_m", 0.15))
        self.layout = self.scenario.layout
        self._online: Any = None
        self._cache: dict[str, NominalPlan] = {}
        self.mission: Any = None
        """The last plan's :class:`~planner.scenarios.hangdry.online.MissionResult`."""
        self.planned_environment = self.environment
        """The environment (with the boxes observed) of the last plan."""

    # ------------------------------------------------------------ description
    @property
    def robots(self) -> tuple[RobotSpec, ...]:
        return tuple(RobotSpec(robot_id, "ground", GROUND_ARM_STATE_NAMES)
                     for robot_id in ROBOT_IDS)

    def sim_setup(self) -> SimSetup:
        env, lay = self.environment, self.layout
        start = lay.start(env)
        centre, half = lay.pile_box(env)
        x_h, y_h = env.hanger_center
        world = lay.config.world
        arms = (tuple(float(v) for v in start[3:7]), tuple(float(v) for v in start[10:14]))
        options = {
            "starts": [list(env.start_left), list(env.start_right)],
            "arm_joints_rad": [list(a) for a in arms],
            "arm_mount_offset_m": lay.body.mount_offset_m,
            "pile": {"center": centre[:2].tolist(), "half_size": half[:2].tolist(),
                     "height": float(2.0 * half[2])},
            "cloth_height_m": env.pile_height,
            "hanger": {"hanger": {"center": [x_h, y_h], "yaw": 0.5 * math.pi,
                                  "bar_length": world.hanger_bar_length_m,
                                  "bar_height": env.hanger_height,
                                  "bar_radius": world.hanger_bar_radius_m,
                                  "post_radius": world.hanger_post_radius_m}},
            "grasp_tolerance_m": float(self.settings.get("grasp_tolerance_m", 0.04)),
        }
        return SimSetup("hang_dry", tuple(float(v) for v in env.start_left), arms, options)

    def start_poses(self) -> dict[str, tuple[float, float, float]]:
        env = self.environment
        return {ROBOT_IDS[0]: tuple(float(v) for v in env.start_left),
                ROBOT_IDS[1]: tuple(float(v) for v in env.start_right)}

    def describe(self) -> dict[str, Any]:
        return {**super().describe(),
                "environment": self.scenario.env_to_json(self.environment),
                "tracking_bound_m": self.tracking_bound_m}

    # ------------------------------------------------------------ planning
    def prepare(self) -> dict[str, Any]:
        from planner.scenarios.demo_cache import default_cache_dir

        demos = self.scenario.demonstration_set(default_cache_dir(), progress=False)
        seg = self.scenario.learn_planner(demos)
        self._online = self.scenario.online(seg)
        return {"demonstrations": len(demos), "settings_hash": demos.settings_hash,
                "phases": list(seg.phases)}

    def _boxes(self, observations: Sequence[ObstacleObservation]):
        from planner.scenarios.hangdry.environment import BoxObstacle

        boxes = []
        for observation in sorted(observations, key=lambda o: (o.time_s, json.dumps(
                o.spec, sort_keys=True))):
            if "box" not in observation.spec:  # the pile and the hanger are the mission's own
                continue
            box = observation.spec["box"]
            boxes.append((BoxObstacle(tuple(float(v) for v in box["center"][:2]),
                                      tuple(float(v) for v in box["half_size"])),
                          max(float(observation.time_s), 0.0)))
        return boxes

    def plan(self, observations: Sequence[ObstacleObservation]) -> NominalPlan:
        """The whole mission for the boxes observed so far, each seen from its observation time
        on (see the module docstring)."""
        boxes = self._boxes(observations)
        key = json.dumps([[list(b.center), list(b.half_size), t] for b, t in boxes])
        if key in self._cache:
            return self._cache[key]
        if self._online is None:
            self.prepare()
        env = self.environment.with_obstacles(tuple(b for b, _ in boxes))
        seen_at = {}
        for index, box in enumerate(env.obstacles):
            seen_at[index] = min(t for b, t in boxes if b == box)
        mission = self._online.plan(env, appear_at=seen_at)
        self.mission, self.planned_environment = mission, env
        plan = self._nominal(env, mission)
        self._cache[key] = plan
        return plan

    def _nominal(self, env: Any, mission: Any) -> NominalPlan:
        dt = float(self.layout.config.seg.plan_dt_s)
        times = mission.times
        count = int(math.ceil(times[-1] / dt - 1e-9)) + 1
        grid = np.arange(count) * dt
        positions = np.column_stack([np.interp(grid, times, mission.positions[:, j])
                                     for j in range(14)])
        velocities = np.column_stack([np.interp(grid, times, mission.velocities[:, j])
                                      for j in range(14)])
        spans, start = [], 0.0
        for index, planned in enumerate(mission.phases):
            end = grid[-1] if index == len(mission.phases) - 1 else float(planned.times[-1])
            spans.append(PhaseSpan(planned.phase, start, end))
            start = end
        clearance = min(p.clearance.min_clearance_m for p in mission.phases)
        stretch = max(p.clearance.max_stretch_m for p in mission.phases)
        validation = self.layout.config.validation
        info = {
            "sequence": mission.sequence,
            "methods": [p.method for p in mission.phases],
            "sides": [p.side for p in mission.phases],
            "completed": mission.completed,
            "reason": mission.reason,
            "min_clearance_m": clearance,
            "max_cloth_stretch_m": stretch,
            "gp_variance": max(p.gp_variance for p in mission.phases),
            "phase_plan_ms": [p.plan_ms for p in mission.phases],
            "obstacles": len(env.obstacles),
        }
        safe = (mission.completed and clearance >= validation.min_clearance_m
                and stretch <= validation.stretch_tolerance_m)
        progress = positions[:, [0, 1, 2, 7, 8, 9]]
        return NominalPlan(
            dt_s=dt, progress=progress,
            robot_positions={robot_id: positions[:, 7 * i:7 * i + 7].copy()
                             for i, robot_id in enumerate(ROBOT_IDS)},
            robot_velocities={robot_id: velocities[:, 7 * i:7 * i + 7].copy()
                              for i, robot_id in enumerate(ROBOT_IDS)},
            phases=tuple(spans), info=info, safe=bool(safe))

    # ------------------------------------------------------------ measuring
    def progress(self, states: Mapping[str, schema.RobotState]) -> np.ndarray:
        values = []
        for robot_id in ROBOT_IDS:
            state = states[robot_id]
            values += [state.position_m[0], state.position_m[1],
                       yaw_from_quaternion_xyzw(state.quaternion_xyzw)]
        return np.array(values)

    def progress_distance(self, plan_progress: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """Mean of the two bases' position distances plus 0.3 m per radian of heading."""
        total = np.zeros(len(plan_progress))
        for i in range(2):
            position = np.hypot(plan_progress[:, 3 * i] - measured[3 * i],
                                plan_progress[:, 3 * i + 1] - measured[3 * i + 1])
            heading = np.abs(wrap_angle(plan_progress[:, 3 * i + 2] - measured[3 * i + 2]))
            total += 0.5 * (position + 0.3 * heading)
        return total

    def goal_error_m(self, plan: NominalPlan, states: Mapping[str, schema.RobotState]) -> float:
        final = plan.progress[-1]
        return float(max(np.hypot(states[r].position_m[0] - final[3 * i],
                                  states[r].position_m[1] - final[3 * i + 1])
                         for i, r in enumerate(ROBOT_IDS)))

    def evaluate_path(self, robot_paths: Mapping[str, np.ndarray]) -> dict[str, Any]:
        """The executed motion (both robots' ``[x, y, z, yaw, q1..q4]`` samples) through the
        planner's collision and cloth model, and the largest distance between it and the plan
        (base positions at the same mission time are not compared: the plan may have been
        resumed; the distance is to the nearest planned sample)."""
        from planner.scenarios.hangdry.geometry import CollisionModel
        from planner.scenarios.hangdry.online import cloth_on_hanger

        paths = [np.asarray(robot_paths[r], dtype=float) for r in ROBOT_IDS]
        count = min(len(p) for p in paths)
        if count == 0 or paths[0].shape[1] < 8:
            return {}
        q = np.column_stack([paths[0][:count, [0, 1, 3, 4, 5, 6, 7]],
                             paths[1][:count, [0, 1, 3, 4, 5, 6, 7]]])
        env = self.planned_environment
        phases = self.scenario.phase_index_of(env, q)
        clearance = CollisionModel(self.layout, env).evaluate(q, phases)
        deviation = None
        if self.mission is not None and self.mission.phases:
            planned = self.mission.positions[:, [0, 1, 7, 8]]
            deviation = float(max(np.min(np.hypot(planned[:, 2 * i] - q[k, 7 * i],
                                                  planned[:, 2 * i + 1] - q[k, 7 * i + 1]))
                                  for k in range(count) for i in range(2)))
        hung = bool(cloth_on_hanger(self.layout, env, q[-1]))
        within = None if deviation is None else bool(deviation <= self.tracking_bound_m)
        def finite(value: float) -> float | None:
            return float(value) if math.isfinite(value) else None

        return {"model_min_clearance_m": finite(clearance.min_clearance_m),
                "model_max_cloth_stretch_m": finite(clearance.max_stretch_m),
                "cloth_on_hanger_model": hung,
                "max_path_deviation_m": deviation,
                "tracking_bound_m": self.tracking_bound_m,
                "within_tracking_bound": within,
                "success": bool(hung and within is not False)}
