"""The tracks mission (thesis 5.5): one Pioneer-sized ground robot drives a course sequence.

Plan: the tracks scenario's seg-PDMP (:mod:`planner.scenarios.tracks`), learned from its four
demonstrations at :meth:`TracksMission.prepare`, plans the whole course sequence at once; each
course is a phase, decided online by the nearest-centroid rule at each phase switch. The robot's
trajectory is the plan itself, ``[x, y, heading]`` in the world frame. Tracks has no obstacles:
observations are accepted and ignored.

``[mission]`` keys of the stack file:

==================  =====================================================================
key                 meaning
==================  =====================================================================
environment         the tracks mission JSON (``courses``, optional ``start_offset``,
                    ``goal_offset``, ``via_points``), see :mod:`planner.scenarios.tracks`; a
                    course may be given unlabelled, as lane ``elements``: each phase is
                    decided from the lane geometry ahead, never from a course's name
scenario_config     scenario TOML (default ``configs/tracks.toml``)
goal_tolerance_m    success radius around the final pose [m] (default 0.1)
heading_weight_m    metres counted per radian of heading error when locating the robot along
                    the plan (default 0.3)
==================  =====================================================================
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bus import schema
from bus.frames import yaw_from_quaternion_xyzw
from bus.robots import GROUND_STATE_NAMES, TRACKS_ROBOT
from pdmp._angles import wrap_angle
from planner.missions.base import (
    MissionAdapter,
    NominalPlan,
    ObstacleObservation,
    PhaseSpan,
    RobotSpec,
    SimSetup,
)

__all__ = ["TracksMission"]

ROBOT_ID = TRACKS_ROBOT
"""The tracks robot's id, the simulator's name of it too (:data:`bus.robots.TRACKS_ROBOT`)."""


class TracksMission(MissionAdapter):
    """The tracks scenario as a mission (see the module docstring)."""

    name = "tracks"

    def __init__(self, settings: Mapping[str, Any]) -> None:
        super().__init__(settings)
        from planner.scenarios import load_scenario

        unknown = set(self.settings) - {"environment", "scenario_config", "goal_tolerance_m",
                                        "heading_weight_m", "settle_speed_m_s"}
        if unknown:
            raise ValueError(f"mission: unknown key(s) {sorted(unknown)} for the tracks mission")
        if "environment" not in self.settings:
            raise ValueError("mission.environment: missing (the tracks mission JSON)")
        config = self.settings.get("scenario_config")
        self.scenario = load_scenario("tracks", None if config is None else Path(config))
        self.environment = self.scenario.parse_environments(self.settings["environment"],
                                                            source="mission.environment")[0]
        self.heading_weight_m = float(self.settings.get("heading_weight_m", 0.3))
        if not self.heading_weight_m >= 0.0:
            raise ValueError("mission.heading_weight_m: must be >= 0")
        self._planner = None
        self._plan: NominalPlan | None = None

    @property
    def robots(self) -> tuple[RobotSpec, ...]:
        return (RobotSpec(ROBOT_ID, "ground", GROUND_STATE_NAMES),)

    def sim_setup(self) -> SimSetup:
        start, _ = self.scenario.start_goal(self.environment)
        return SimSetup("tracks", tuple(float(v) for v in start))

    def start_poses(self) -> dict[str, tuple[float, float, float]]:
        start, _ = self.scenario.start_goal(self.environment)
        return {ROBOT_ID: (float(start[0]), float(start[1]), float(start[2]))}

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "courses": list(self.environment.order),
                "environment": self.scenario.env_to_json(self.environment)}

    # ------------------------------------------------------------ planning
    def prepare(self) -> dict[str, Any]:
        from planner.scenarios.demo_cache import default_cache_dir

        demos = self.scenario.demonstrations(default_cache_dir(), progress=False)
        self._planner = self.scenario.learn_planner(demos)
        return {"demonstrations": len(demos), "phases": list(self._planner.phases)}

    def plan(self, observations: Sequence[ObstacleObservation]) -> NominalPlan:
        """The seg-PDMP plan of the course sequence (identical for any observations)."""
        del observations  # no obstacles on the tracks
        if self._plan is not None:
            return self._plan
        if self._planner is None:
            self.prepare()
        mission = self.scenario.plan_mission(self._planner, self.environment)
        times = mission.times
        dt = float(times[1] - times[0])
        spans = tuple(
            PhaseSpan(phase.phase, float(times[phase.start_index]), float(times[phase.end_index]))
            for phase in mission.phases
        )
        metrics = self.scenario.metrics(self.environment, mission.positions)
        self._plan = NominalPlan(
            dt_s=dt,
            progress=np.array(mission.positions),
            robot_positions={ROBOT_ID: np.array(mission.positions)},
            robot_velocities={ROBOT_ID: np.array(mission.velocities)},
            phases=spans,
            info={"lane_clearance_m": metrics.clearance_m,
                  "goal_error_m": metrics.goal_error_m,
                  "gp_variance": max(p.gp_variance for p in mission.phases)},
            safe=bool(metrics.clearance_m >= 0.0),
        )
        return self._plan

    # ------------------------------------------------------------ measuring
    def progress(self, states: Mapping[str, schema.RobotState]) -> np.ndarray:
        state = states[ROBOT_ID]
        return np.array([state.position_m[0], state.position_m[1],
                         yaw_from_quaternion_xyzw(state.quaternion_xyzw)])

    def progress_distance(self, plan_progress: np.ndarray, measured: np.ndarray) -> np.ndarray:
        position = np.hypot(plan_progress[:, 0] - measured[0], plan_progress[:, 1] - measured[1])
        heading = np.abs(wrap_angle(plan_progress[:, 2] - measured[2]))
        return position + self.heading_weight_m * heading

    def goal_error_m(self, plan: NominalPlan, states: Mapping[str, schema.RobotState]) -> float:
        final = plan.progress[-1]
        position = states[ROBOT_ID].position_m
        return float(np.hypot(position[0] - final[0], position[1] - final[1]))

    def evaluate_path(self, robot_paths: Mapping[str, np.ndarray]) -> dict[str, Any]:
        """Lane clearance and deviation of the driven path (T, 3) from the exact course."""
        path = np.asarray(robot_paths[ROBOT_ID], dtype=float)
        metrics = self.scenario.metrics(self.environment, path)
        return {"lane_clearance_m": metrics.clearance_m,
                "max_deviation_m": metrics.max_deviation_m,
                "mean_deviation_m": metrics.mean_deviation_m,
                "success": bool(metrics.clearance_m >= 0.0)}  # the driven path kept its lane
