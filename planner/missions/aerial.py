"""The aerial-transport mission (thesis 3.3.2, 6.1): two hexacopters carry a rigid bar.

Planner
-------
The aerial-transport scenario itself (:class:`planner.scenarios.aerial.scenario.AerialTransport`):
its 24 OMPL demonstrations (the committed set, else the cache, else planned), one
GPR-generalized PDMP per homotopy class (:meth:`~AerialTransport.learn_planner`), and per
obstacle the shortest motion of any class that its swept-clearance check accepts
(:meth:`~AerialTransport.plan_with`).

Obstacles, one after the other (the thesis's twin obstacles)
-------------------------------------------------------------
The first phase avoids the nearest obstacle ahead (among those known at the start). An obstacle
is *passed* at the first sample whose bar centre lies beyond its far edge along the travel
direction (``[twin] pass_margin_m``, :func:`planner.scenarios.aerial.twin.passed_index`); from
the later of that sample and the moment the next obstacle was observed, the style is updated for
the obstacles still ahead: the same run of the primitive continues (``start_time_s``, the
current state ``(q_k, qd_k)``, the original start, goal and execution time), so position and
velocity are continuous (thesis Fig. 3.7c-d). An obstacle observed while another is being
avoided that lies nearer ahead takes over at once. Every phase is checked against every known
obstacle. Phases are named ``avoid-<class>`` (``transport`` with no obstacle).

Every obstacle is inflated by ``obstacle_margin_m`` before anything is computed: the planner's
envelope (a 0.35 m sphere at each grasp point) is smaller than the simulated vehicles (rotor
discs 0.42 m from the body axis) and tracking is not perfect.

Robots
------
Vehicle ``i`` (``hexacopter_1`` holds the bar end at ``-L/2``) flies at
``p_i = c + R_z(psi) a_i`` with ``a_i = (-1)^i [L/2, 0, 0] - t_i``, ``t_i`` its arm's tip offset
(``sim.hexacopter.arm_tip_offset_m``) for arm joints held at ``vehicle_arm_joints_rad``
*relative to a level body* (the simulated vehicles compensate their pitch), heading ``psi``.
Its trajectory is ``[x, y, z, yaw, eta_1, eta_2]``; velocities
``p_i_dot = c_dot + psi_dot R_z'(psi) a_i``. The default arms hang straight down (0, 0): the
simulated gripper's passive roll bearing then lies along the bar, as the model intends; with the
forearm horizontal that bearing would turn vertical and leave the bar free to yaw between the
vehicles. The planner's own arm model (``q``'s joints) only shapes its collision envelope.

``[mission_settings]`` keys: ``start``, ``goal`` (bar ``[x, y, z, yaw]``), ``scenario_config``
(the scenario's config file, a relative path under ``configs/``; default
``aerial-transport.toml``, thesis Table 3.2's 24 demonstrations), ``obstacle_margin_m``,
``goal_tolerance_m``, ``settle_speed_m_s``, ``vehicle_arm_joints_rad``, ``demonstrations_dir``
(load the demonstrations only from this cache folder; default: the scenario's own lookup).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bus import schema
from bus.robots import AERIAL_STATE_NAMES, AERIAL_TRANSPORT_ROBOTS
from pdmp._angles import wrap_angle
from pdmp._checks import non_negative_number
from planner.missions.base import (
    MissionAdapter,
    NominalPlan,
    ObstacleObservation,
    PhaseSpan,
    RobotSpec,
    SimSetup,
)

__all__ = ["AerialMission", "VehicleKinematics", "inflate_obstacle"]

ROBOT_IDS = AERIAL_TRANSPORT_ROBOTS
"""The simulator's names of the two vehicles (``sim.scenarios.AERIAL_NAMES``)."""

_MISSION_KEYS = {"start", "goal", "scenario_config", "obstacle_margin_m", "goal_tolerance_m",
                 "settle_speed_m_s", "vehicle_arm_joints_rad", "demonstrations_dir"}


def _pose(value: Any, field: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (4,) or not np.all(np.isfinite(array)):
        raise ValueError(f"mission.{field}: expected 4 finite numbers [x, y, z, yaw], "
                         f"got {value!r}")
    return array


def inflate_obstacle(spec: Mapping[str, Any], margin_m: float) -> dict[str, Any]:
    """An obstacle spec grown by ``margin_m`` on every side, never below the floor ``z = 0``.

    Parameters
    ----------
    spec : dict
        ``{"box": {"center", "half_size"}}`` or ``{"cylinder": {"center", "radius", "z_min",
        "z_max"}}`` (a ``"name"`` entry is dropped).
    margin_m : float
        Growth [m], >= 0.

    Returns
    -------
    dict
        The inflated spec in the aerial-transport environment format.

    Raises
    ------
    ValueError
        For another shape.
    """
    if "box" in spec:
        center = np.asarray(spec["box"]["center"], dtype=float)
        half = np.asarray(spec["box"]["half_size"], dtype=float) + margin_m
        low, high = center - half, center + half
        floor = center[2] - (half[2] - margin_m)
        low[2] = max(low[2], 0.0) if floor >= -1e-9 else low[2]
        return {"box": {"center": ((low + high) / 2).tolist(),
                        "half_size": ((high - low) / 2).tolist()}}
    if "cylinder" in spec:
        body = spec["cylinder"]
        z_min = float(body["z_min"])
        return {"cylinder": {"center": [float(v) for v in body["center"]],
                             "radius": float(body["radius"]) + margin_m,
                             "z_min": max(z_min - margin_m, 0.0) if z_min >= -1e-9
                             else z_min - margin_m,
                             "z_max": float(body["z_max"]) + margin_m}}
    raise ValueError(f"aerial transport handles box and cylinder obstacles, got {sorted(spec)}")


@dataclass(frozen=True)
class VehicleKinematics:
    """Where the two vehicles fly for a bar pose (see the module docstring).

    Attributes
    ----------
    offsets_body_m : ndarray, shape (2, 3)
        ``a_i`` in the bar's yaw frame [m].
    arm_joints_rad : ndarray, shape (2, 2)
        Arm joint targets of each vehicle relative to a level body [rad].
    """

    offsets_body_m: np.ndarray
    arm_joints_rad: np.ndarray

    @classmethod
    def from_sim_model(cls, grasp_separation_m: float, arm_joints_rad: Sequence[float]
                       ) -> VehicleKinematics:
        """The kinematics of the simulator's URDF for vehicle 2's arm joints ``arm_joints_rad``
        (relative to a level body); vehicle 1 (at ``-L/2``) mirrors them (negated), so a
        positive shoulder angle makes both arms reach inwards.
        """
        from bus.models import HEXACOPTER_ARM_URDF, model_path
        from bus.properties import HexacopterProperties, arm_tip_offset_m

        properties = HexacopterProperties.from_urdf(model_path(HEXACOPTER_ARM_URDF))
        joints = np.asarray(arm_joints_rad, dtype=float)
        if joints.shape != (2,) or not np.all(np.isfinite(joints)):
            raise ValueError(f"arm joints: must be 2 finite angles, got {arm_joints_rad!r}")
        arms = np.array([-joints, joints])
        half = 0.5 * grasp_separation_m
        offsets = []
        for index, side in enumerate((-1.0, 1.0)):
            tip = arm_tip_offset_m(properties.arm_mount_m, properties.arm_link_lengths_m,
                                   arms[index])
            offsets.append(np.array([side * half, 0.0, 0.0]) - tip)
        return cls(np.array(offsets), arms)

    def positions(self, bar: np.ndarray) -> np.ndarray:
        """Vehicle positions (T, 2, 3) for bar poses (T, 4) ``[x, y, z, psi]``."""
        cos, sin = np.cos(bar[:, 3]), np.sin(bar[:, 3])
        a = self.offsets_body_m
        x = cos[:, None] * a[None, :, 0] - sin[:, None] * a[None, :, 1]
        y = sin[:, None] * a[None, :, 0] + cos[:, None] * a[None, :, 1]
        return bar[:, None, :3] + np.stack([x, y, np.broadcast_to(a[None, :, 2], x.shape)],
                                           axis=-1)

    def velocities(self, bar: np.ndarray, bar_rate: np.ndarray) -> np.ndarray:
        """Vehicle velocities (T, 2, 3): ``c_dot + psi_dot R_z'(psi) a_i``."""
        cos, sin = np.cos(bar[:, 3]), np.sin(bar[:, 3])
        a = self.offsets_body_m
        rate = bar_rate[:, 3][:, None]
        x = rate * (-sin[:, None] * a[None, :, 0] - cos[:, None] * a[None, :, 1])
        y = rate * (cos[:, None] * a[None, :, 0] - sin[:, None] * a[None, :, 1])
        return bar_rate[:, None, :3] + np.stack([x, y, np.zeros_like(x)], axis=-1)

    def bar_pose(self, vehicle_positions: np.ndarray) -> np.ndarray:
        """Bar pose (4,) from the two vehicles' positions (2, 3) (inverse of
        :meth:`positions`)."""
        a = self.offsets_body_m
        baseline = vehicle_positions[1] - vehicle_positions[0]
        body_baseline = a[1] - a[0]
        psi = math.atan2(baseline[1], baseline[0]) - math.atan2(body_baseline[1],
                                                                body_baseline[0])
        mean_offset = a.mean(axis=0)
        cos, sin = math.cos(psi), math.sin(psi)
        rotated = np.array([cos * mean_offset[0] - sin * mean_offset[1],
                            sin * mean_offset[0] + cos * mean_offset[1], mean_offset[2]])
        return np.append(vehicle_positions.mean(axis=0) - rotated, float(wrap_angle(psi)))


@dataclass(frozen=True)
class _Segment:
    """One avoidance phase: from sample ``start_index``, for obstacle ``obstacle`` (an index
    into the observations in time order; None: no obstacle), made by class ``label``."""

    start_index: int
    obstacle: int | None
    label: str
    accepted: bool
    margin_m: float
    method: str = ""


class AerialMission(MissionAdapter):
    """The aerial-transport scenario as a mission (see the module docstring)."""

    name = "aerial-transport"

    def __init__(self, settings: Mapping[str, Any]) -> None:
        super().__init__(settings)
        from pdmp._config import configs_dir
        from planner.scenarios import load_scenario

        unknown = set(self.settings) - _MISSION_KEYS
        if unknown:
            raise ValueError(f"mission: unknown key(s) {sorted(unknown)} for aerial transport")
        for key in ("start", "goal"):
            if key not in self.settings:
                raise ValueError(f"mission.{key}: missing (bar pose [x, y, z, yaw])")
        self.start = _pose(self.settings["start"], "start")
        self.goal = _pose(self.settings["goal"], "goal")
        # relative to configs/, not to wherever the planner was started from
        config_path = configs_dir() / Path(self.settings.get("scenario_config",
                                                             "aerial-transport.toml"))
        self.scenario = load_scenario("aerial-transport", config_path)
        self.geometry = self.scenario.geometry
        self.obstacle_margin_m = non_negative_number(self.settings.get("obstacle_margin_m", 0.1),
                                                     "mission.obstacle_margin_m")
        nominal = np.asarray(self.geometry.arm_nominal_joints_rad, dtype=float)
        self.nominal_joints = np.array([nominal[0], nominal[1], nominal[0]])
        self.kinematics = VehicleKinematics.from_sim_model(
            self.geometry.grasp_separation_m,
            self.settings.get("vehicle_arm_joints_rad", [0.0, 0.0]))
        self.primitive: Any = None
        self._demos: Any = None
        self._observed_specs: list[dict[str, Any]] = []
        self.configuration: tuple[np.ndarray, np.ndarray] | None = None
        """The last plan's ``q`` (T, 7) and ``q_dot`` (T, 7), for diagnostics."""

    # ------------------------------------------------------------ description
    @property
    def robots(self) -> tuple[RobotSpec, ...]:
        return tuple(RobotSpec(robot_id, "aerial", AERIAL_STATE_NAMES) for robot_id in ROBOT_IDS)

    def sim_setup(self) -> SimSetup:
        arms = tuple(tuple(float(v) for v in row) for row in self.kinematics.arm_joints_rad)
        return SimSetup("aerial_transport", tuple(float(v) for v in self.start), arms)

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "start": self.start.tolist(), "goal": self.goal.tolist(),
                "obstacle_margin_m": self.obstacle_margin_m}

    # ------------------------------------------------------------ learning
    def prepare(self) -> dict[str, Any]:
        from planner.scenarios.aerial import load_demonstrations
        from planner.scenarios.base import DemoSet
        from planner.scenarios.demo_cache import default_cache_dir

        folder = self.settings.get("demonstrations_dir")
        if folder is not None:
            demos = load_demonstrations(self.scenario.settings, folder)
            if demos is None:
                raise ValueError(f"mission.demonstrations_dir: {folder} holds no demonstration "
                                 "set made with the settings of the scenario config")
        else:
            demos = self.scenario.demonstration_set(default_cache_dir(), progress=False)
        self._demos = DemoSet(list(demos.env), list(demos.times), list(demos.states),
                              list(demos.labels))
        self.primitive = self.scenario.learn_planner(self._demos)
        return {"demonstrations": len(demos), "settings_hash": demos.settings_hash,
                "classes": list(self.primitive.labels)}

    # ------------------------------------------------------------ planning
    def _environment(self, specs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        return {"start": self.start.tolist(), "goal": self.goal.tolist(),
                "obstacles": [dict(spec) for spec in specs]}

    def _ahead(self, specs: Sequence[dict], candidates: Sequence[int]) -> int | None:
        """The nearest obstacle ahead of the start among ``candidates`` (indices), or None."""
        from planner.scenarios.aerial.environment import primary_obstacle

        if not candidates:
            return None
        try:
            index, _ = primary_obstacle(self._environment([specs[i] for i in candidates]))
        except ValueError:  # none reaches beyond the start
            return None
        return candidates[index]

    def _first_phase(self, spec: dict | None) -> Any:
        """The scenario's plan for one obstacle (or the plain transfer without one)."""
        if spec is not None:  # the online OMPL plan runs off the tick: fallback_plan
            return self.scenario.plan_with(self.primitive, self._environment([spec]),
                                           online=False)
        from pdmp._classified import ClassifiedPlanResult

        # No obstacle: the primitive's spring-damper transfer (zero style, no forcing).
        primitive = next(iter(self.primitive.primitives.values()))
        duration = float(primitive.duration_s)
        closed = primitive.closed_form(duration)
        zeros = np.zeros(primitive.pdmp.n_styles)
        q0, goal = self.scenario.start_goal(self._environment([]))
        return ClassifiedPlanResult(
            times=closed.times.copy(), positions=closed.positions(zeros, q0, goal),
            velocities=closed.velocities(zeros, q0, goal), style=zeros,
            gp_variance=0.0, duration_s=duration, plan_time_ms=0.0, class_label="transport",
            accepted=True, margin=float("nan"), n_checked=0, start_time_s=0.0)

    def plan(self, observations: Sequence[ObstacleObservation]) -> NominalPlan:
        """Plan through the observed obstacles, one avoidance phase per obstacle met."""
        from planner.scenarios.aerial import features
        from planner.scenarios.aerial.twin import passed_index

        if self.primitive is None:
            self.prepare()
        # a fallback's demonstration may have refitted the model: plan with the newest
        self.primitive = self.scenario.latest_planner(self.primitive)
        ordered = [obs for _, obs in sorted(enumerate(observations),
                                            key=lambda item: (item[1].time_s, item[0]))]
        self._observed_specs = [dict(obs.spec) for obs in ordered]
        specs = [inflate_obstacle(obs.spec, self.obstacle_margin_m) for obs in ordered]
        known_at = [obs.time_s for obs in ordered]
        pass_margin = self.scenario.config.twin.pass_margin_m
        q0, goal = self.scenario.start_goal(self._environment([]))

        current = self._ahead(specs, [i for i, t in enumerate(known_at) if t <= 0.0])
        first = self._first_phase(None if current is None else specs[current])
        times, duration = first.times, first.duration_s
        dt = float(times[1] - times[0])
        positions, velocities = first.positions, first.velocities
        segments = [_Segment(0, current, first.class_label, bool(first.accepted),
                             float(first.margin), getattr(first, "method", ""))]
        seen = [max(0, int(math.ceil(t / dt - 1e-9))) for t in known_at]
        passed: set[int] = set()
        cursor = 0
        while True:
            # Next event: the current obstacle passed, or an observation after the cursor.
            pass_index = None
            if current is not None:
                everything = self._environment(specs)
                pass_index = passed_index(everything, positions, current, pass_margin)
            observed = sorted({k for k in seen if k > cursor})
            candidates = [k for k in (pass_index, *observed[:1]) if k is not None and k > cursor]
            if not candidates:
                break
            event = min(candidates)
            if pass_index is not None and event == pass_index:
                passed.add(current)
            known = [i for i, k in enumerate(seen) if k <= event and i not in passed]
            target = self._ahead(specs, known)
            cursor = event
            if target == current or target is None and pass_index != event:
                continue
            if target is None:  # nothing left ahead: the motion carries on to the goal
                current = None
                continue
            if event >= positions.shape[0] - 2:
                break
            everything_known = self._environment([specs[i] for i, k in enumerate(seen)
                                                  if k <= event])
            remaining = self._environment([specs[i] for i in known])
            accept = self.scenario.acceptance(everything_known)
            # the learned re-plan first (no search), then the search
            second = self.scenario.replan(
                self.primitive, features(remaining), q0, goal, accept, float(times[event]),
                positions[event], velocities[event], duration, positions.shape[0] - event)
            positions = np.vstack([positions[:event], second.positions])
            velocities = np.vstack([velocities[:event], second.velocities])
            segments.append(_Segment(event, target, second.class_label, bool(second.accepted),
                                     float(second.margin), second.method))
            current = target
        return self._nominal(positions, velocities, dt, segments, specs)

    @property
    def supports_fallback(self) -> bool:
        """With the scenario config's ``[online]`` enabled: an online OMPL plan from where the
        robots hold (:meth:`fallback_plan`)."""
        online = self.scenario.config.online
        return online is not None and online.enabled

    def fallback_plan(self, observations: Sequence[ObstacleObservation],
                      states: Mapping[str, schema.RobotState]) -> NominalPlan | None:
        """An online OMPL plan (``[online] planner`` and ``budget_s``) of the bar from where
        the robots hold to the goal through every known obstacle (inflated), timed, verified
        on the envelope like every plan (``method = "online"``); None when OMPL finds none.
        A plan from the mission's start also becomes a demonstration (``[online] learn``:
        the model is refitted in the background and used by later plans); one from
        mid-course does not (its start is not one of the family's)."""
        if not self.supports_fallback:
            return None
        if self.primitive is None:
            self.prepare()
        pose = np.asarray(self.progress(states), dtype=float)[:4]
        specs = [inflate_obstacle(obs.spec, self.obstacle_margin_m) for obs in observations]
        env = {"start": pose.tolist(), "goal": self.goal.tolist(), "obstacles": specs}
        learner = self.scenario.online_learner(self.primitive, self._demos)
        at_start = bool(np.allclose(pose, self.start, atol=1e-3))
        result = learner.plan(env, learn=None if at_start else False)
        if result is None:
            return None
        times = np.asarray(result.times, dtype=float)
        dt = float(times[1] - times[0])
        if not np.allclose(np.diff(times), dt, rtol=0.0, atol=1e-9):
            raise ValueError("the online plan is not on a uniform time grid")
        ahead = self._ahead(specs, list(range(len(specs))))
        segment = _Segment(0, ahead, result.class_label, bool(result.accepted),
                           float(result.margin), "online")
        return self._nominal(np.asarray(result.positions, dtype=float),
                             np.asarray(result.velocities, dtype=float), dt, [segment], specs)

    def _nominal(self, positions: np.ndarray, velocities: np.ndarray, dt: float,
                 segments: list[_Segment], specs: Sequence[dict]) -> NominalPlan:
        from planner.scenarios.aerial.environment import obstacles_of
        from planner.scenarios.aerial.scenario import swept_clearance

        n_samples = positions.shape[0]
        bar, bar_rate = positions[:, :4], velocities[:, :4]
        vehicles = self.kinematics.positions(bar)
        vehicle_rates = self.kinematics.velocities(bar, bar_rate)
        robot_positions, robot_velocities = {}, {}
        for index, robot_id in enumerate(ROBOT_IDS):
            arms = np.broadcast_to(self.kinematics.arm_joints_rad[index], (n_samples, 2))
            robot_positions[robot_id] = np.column_stack([vehicles[:, index], bar[:, 3], arms])
            robot_velocities[robot_id] = np.column_stack(
                [vehicle_rates[:, index], bar_rate[:, 3], np.zeros((n_samples, 2))])
        boundaries = [segment.start_index * dt for segment in segments] + [(n_samples - 1) * dt]
        phases = tuple(
            PhaseSpan("transport" if segment.obstacle is None else f"avoid-{segment.label}",
                      boundaries[i], boundaries[i + 1])
            for i, segment in enumerate(segments)
        )
        obstacles = obstacles_of(self._environment(specs)) if specs else ()
        clearance = float(swept_clearance(positions, obstacles, self.geometry)) if specs \
            else None
        info = {
            "segments": [{"start_s": segment.start_index * dt, "class": segment.label,
                          "obstacle": segment.obstacle, "accepted": segment.accepted,
                          "margin_m": segment.margin_m, "method": segment.method}
                         for segment in segments],
            "swept_clearance_inflated_m": clearance,
            "obstacles": len(specs),
        }
        self.configuration = (positions, velocities)
        return NominalPlan(dt, np.array(bar), robot_positions, robot_velocities, phases, info,
                           safe=all(segment.accepted for segment in segments)
                           and (clearance is None or clearance >= 0.0))

    # ------------------------------------------------------------ measuring
    def progress(self, states: Mapping[str, schema.RobotState]) -> np.ndarray:
        positions = np.array([states[robot_id].position_m for robot_id in ROBOT_IDS])
        return self.kinematics.bar_pose(positions)

    def progress_distance(self, plan_progress: np.ndarray, measured: np.ndarray) -> np.ndarray:
        position = np.linalg.norm(plan_progress[:, :3] - measured[:3], axis=1)
        yaw = np.abs(wrap_angle(plan_progress[:, 3] - measured[3]))
        return position + self.geometry.half_length_m * yaw

    def goal_error_m(self, plan: NominalPlan, states: Mapping[str, schema.RobotState]) -> float:
        return float(np.linalg.norm(self.progress(states)[:3] - plan.progress[-1, :3]))

    def evaluate_path(self, robot_paths: Mapping[str, np.ndarray]) -> dict[str, Any]:
        """Envelope clearance of the flown bar path to the observed (real, uninflated)
        obstacles, the bar pose estimated from both vehicles' paths (T, 3)."""
        from planner.scenarios.aerial import clearance
        from planner.scenarios.aerial.environment import obstacles_of

        first, second = (np.asarray(robot_paths[robot_id], dtype=float)[:, :3]
                         for robot_id in ROBOT_IDS)
        count = min(len(first), len(second))
        if not self._observed_specs or count == 0:
            return {"envelope_clearance_m": None}
        bars = np.array([self.kinematics.bar_pose(np.array([first[i], second[i]]))
                         for i in range(count)])
        obstacles = obstacles_of(self._environment(
            [inflate_obstacle(spec, 0.0) for spec in self._observed_specs]))
        return {"envelope_clearance_m": float(np.min(clearance(bars, obstacles,
                                                               self.geometry)))}
