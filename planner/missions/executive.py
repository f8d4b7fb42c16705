"""The planner process's decisions, as a pure function of its input messages.

:class:`MissionExecutive` consumes what the simulator (or a recording of it) publishes, the
``Obstacles``, ``RobotState`` and ``Clock`` messages, and returns the messages to publish:
one ``Trajectory`` per robot, ``Phase`` and ``MissionStatus``. Decisions are taken only on a
``Clock`` tick, from messages stamped no later than the tick, and depend only on the content of
the messages (stamps included), never on the wall clock or on arrival times. A recording of a
live run fed to a fresh executive therefore reproduces its outputs exactly (``pdmp replay``).

Mission time and sim time
-------------------------
The adapter plans on mission time ``tau``; a :class:`TimeMap` maps sim time ``t`` onto it.
A mission starts when a state of every robot and the obstacles have been received: the plan is
made, and the robots are located along it (:meth:`MissionAdapter.progress`). Within
``start_tolerance_m`` of the plan's start it is a fresh start, ``tau = t - t_start``. Otherwise
(a planner restarted mid-mission, the robots holding somewhere along the plan) the mission
resumes from the nearest plan sample ``tau*`` with a smooth speed ramp over ``resume_ramp_s``:

.. math::

    \\tau(t) = \\tau^* + T \\left(u^3 - u^4 / 2\\right), \\quad u = (t - t_r) / T \\in [0, 1],
    \\qquad \\dot\\tau = 3u^2 - 2u^3,

then ``tau = tau* + T/2 + (t - t_r - T)``. Trajectories are resampled on the sim-time grid:
``q(t) = q_plan(tau(t))``, ``q_dot(t) = q_dot_plan(tau(t)) tau_dot(t)``.

Re-planning
-----------
The plan is made again (and every robot's trajectory re-published from the tick on, with a new
``plan_id``) when the set of obstacles changes (an obstacle appears: it is observed at the
mission time of its message's stamp) and at every phase switch of the plan. When the robots are
more than ``divergence_m`` (progress distance) from where the plan is now, e.g. because their
agents held while the planner's heartbeat was late, the mission resumes from the nearest plan
sample not ahead of now, with the same speed ramp as a restart. After the plan's end
the mission *settles*: it succeeds when the object is within the adapter's goal tolerance and the
robots are slower than its settle speed, and fails after ``settle_timeout_s``.

Fallback while holding
----------------------
A plan that fails the planner's own check is never flown. When the adapter has a fallback
(:attr:`MissionAdapter.supports_fallback`, e.g. an online OMPL plan), the executive does not end
the mission: it turns ``holding`` (state ``holding``, mission state ``paused``, heartbeat
``holding``, on which every agent holds where it is), and offers a :class:`FallbackRequest`
(:meth:`MissionExecutive.take_fallback_request`) that the planner node runs on a worker thread
while ticks go on. The result comes back through :meth:`MissionExecutive.on_fallback` and is
taken at the next tick: a safe plan starts from where the robots held (a fresh start on its
own mission time) and is flown; none, an unsafe one, or no answer within
``fallback_timeout_s`` of sim time ends the mission ``unsafe`` with the reason. While a fallback
plan flies, a change of the obstacles asks for a new fallback plan from where the robots are
(the adapter's :meth:`MissionAdapter.plan` plans from the mission's start). The tick at which a
fallback plan arrives depends on the worker's wall time, so a replay reproduces a run's outputs
up to its first fallback request only.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from bus import keys, schema
from bus.frames import yaw_from_quaternion_xyzw
from bus.reports import MissionReport
from pdmp._checks import non_negative_number, positive_number
from pdmp._ties import stable_argmin
from planner.missions.base import MissionAdapter, NominalPlan, ObstacleObservation

__all__ = ["ExecutiveSettings", "TimeMap", "MissionExecutive", "EXECUTIVE_STATES",
           "FallbackRequest"]

EXECUTIVE_STATES = ("waiting", "running", "holding", "settling", "succeeded", "failed", "unsafe")
_MISSION_STATE = {"waiting": "idle", "running": "running", "holding": "paused",
                  "settling": "running", "succeeded": "succeeded", "failed": "failed",
                  "unsafe": "unsafe"}


@dataclass(frozen=True)
class ExecutiveSettings:
    """Settings of the planner's mission logic.

    Attributes
    ----------
    planner_id : str
        Entity id of the planner on the bus (``planner/<id>/...``).
    mission_id : str
        Entity id of its mission status (``mission/<id>/status``).
    namespace : str
        Key namespace.
    stack : str
        Name of the stack file, reported in the mission status.
    start_tolerance_m : float
        Robots this close to the plan's start (adapter's progress distance) start fresh.
    resume_ramp_s : float
        Speed ramp of a resumed mission [s, sim time].
    settle_timeout_s : float
        Time after the plan's end to reach the goal before failing [s, sim time].
    status_period_s : float
        Period of routine mission-status messages [s, sim time].
    path_period_s : float
        Period of the executed-path samples kept for the final evaluation [s, sim time].
    divergence_m : float
        Progress distance between the robots and the plan's current sample beyond which the
        mission resumes from where the robots are (see the module docstring).
    fallback_timeout_s : float
        Longest hold for the adapter's fallback plan before the mission ends ``unsafe``
        [s, sim time]; 0 turns the fallback off (a plan that fails its check ends the mission).
    """

    planner_id: str = "main"
    mission_id: str = "main"
    namespace: str = keys.DEFAULT_NAMESPACE
    stack: str = ""
    start_tolerance_m: float = 0.1
    resume_ramp_s: float = 2.0
    settle_timeout_s: float = 10.0
    status_period_s: float = 1.0
    path_period_s: float = 0.05
    divergence_m: float = 0.5
    fallback_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        keys.validate_part(self.planner_id, "planner_id")
        keys.validate_part(self.mission_id, "mission_id")
        for name in ("start_tolerance_m", "resume_ramp_s", "fallback_timeout_s"):
            non_negative_number(getattr(self, name), f"ExecutiveSettings.{name}")
        for name in ("settle_timeout_s", "status_period_s", "path_period_s", "divergence_m"):
            positive_number(getattr(self, name), f"ExecutiveSettings.{name}")


@dataclass(frozen=True)
class FallbackRequest:
    """What the adapter's fallback is asked to plan (:meth:`MissionAdapter.fallback_plan`).

    Attributes
    ----------
    request_id : int
        Counts the requests of one executive (a late answer to an older one is ignored).
    observations : list of ObstacleObservation
        Every obstacle known at the request.
    states : dict of str to RobotState
        Each robot's state at the request (where it holds).
    requested_s : float
        Sim time of the request [s].
    """

    request_id: int
    observations: list[ObstacleObservation]
    states: dict[str, schema.RobotState]
    requested_s: float


class TimeMap:
    """Mission time as a function of sim time (see the module docstring).

    Parameters
    ----------
    sim_start_s : float
        ``t_r``, sim time of the (re)start [s].
    mission_start_s : float
        ``tau*``, mission time at ``t_r`` [s].
    ramp_s : float
        ``T``, length of the speed ramp [s]; 0 for none.
    """

    def __init__(self, sim_start_s: float, mission_start_s: float, ramp_s: float) -> None:
        self.sim_start_s = float(sim_start_s)
        self.mission_start_s = float(mission_start_s)
        self.ramp_s = float(ramp_s)

    def mission_time(self, sim_time_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``tau(t)`` and ``tau_dot(t)``, element-wise."""
        t = np.asarray(sim_time_s, dtype=float) - self.sim_start_s
        ramp = self.ramp_s
        if ramp <= 0.0:
            after = np.maximum(t, 0.0)
            return self.mission_start_s + after, (t >= 0.0).astype(float)
        u = np.clip(t / ramp, 0.0, 1.0)
        tau = self.mission_start_s + np.where(t < ramp, ramp * (u**3 - u**4 / 2.0),
                                              ramp / 2.0 + (t - ramp))
        rate = np.where(t < ramp, 3.0 * u**2 - 2.0 * u**3, 1.0)
        return tau, rate

    def sim_time(self, mission_time_s: float) -> float:
        """``t(tau)``, the inverse (``t_r`` for ``tau <= tau*``)."""
        offset = float(mission_time_s) - self.mission_start_s
        if offset <= 0.0:
            return self.sim_start_s
        ramp = self.ramp_s
        if ramp <= 0.0:
            return self.sim_start_s + offset
        if offset >= ramp / 2.0:
            return self.sim_start_s + ramp + (offset - ramp / 2.0)
        low, high = 0.0, 1.0  # u^3 - u^4/2 is increasing on [0, 1]
        for _ in range(60):
            middle = 0.5 * (low + high)
            if ramp * (middle**3 - middle**4 / 2.0) < offset:
                low = middle
            else:
                high = middle
        return self.sim_start_s + ramp * 0.5 * (low + high)


def _spec_key(spec: Mapping[str, Any]) -> str:
    return json.dumps(spec, sort_keys=True, separators=(",", ":"))


class MissionExecutive:
    """Run one mission from the simulator's messages (see the module docstring).

    Parameters
    ----------
    adapter : MissionAdapter
        The mission; its :meth:`~MissionAdapter.prepare` must have been called (or is called
        lazily at the first plan).
    settings : ExecutiveSettings
    """

    def __init__(self, adapter: MissionAdapter, settings: ExecutiveSettings | None = None) -> None:
        self.adapter = adapter
        self.settings = settings if settings is not None else ExecutiveSettings()
        self.robot_ids = [robot.robot_id for robot in adapter.robots]
        self._state_names = {robot.robot_id: list(robot.state_names) for robot in adapter.robots}
        self.state = "waiting"
        self.now_s = 0.0
        self.plan: NominalPlan | None = None
        self.time_map: TimeMap | None = None
        self.plan_id = -1
        self.phase_index = -1
        self.phase_sequence: list[str] = []
        self.replans = 0
        self.resumed = False
        self.recoveries = 0
        self.reason = "waiting for robot states and obstacles"
        self.evaluation: dict[str, Any] = {}
        self._states: dict[str, schema.RobotState] = {}
        self._obstacles: schema.Obstacles | None = None
        self._known: dict[str, ObstacleObservation] = {}
        self._next_path_s = -math.inf
        self._next_status_s = -math.inf
        self._settle_deadline_s = math.inf
        self._end_sim_s = math.inf
        self._paths: dict[str, list[np.ndarray]] = {robot_id: [] for robot_id in self.robot_ids}
        self._goal_error_m: float | None = None
        self._flying: dict[str, tuple[float, float, np.ndarray]] = {}
        """Per robot: (t0 [s], dt [s], positions (T, 2 or 3)) of the trajectory it flies."""
        self._measured_s: dict[str, float] = {}
        self.tracking_error_m: dict[str, float] = {}
        """Per robot: the largest world-reported deviation from its reference [m]."""
        self.fallbacks = 0
        """Fallback plans flown."""
        self._fallback_id = 0
        self._offered: FallbackRequest | None = None  # not yet taken by the node
        self._awaited_id: int | None = None  # the request whose answer counts
        self._answer: tuple[NominalPlan | None, str] | None = None
        self._fallback_deadline_s = math.inf
        self._on_fallback_plan = False  # the flying plan starts where the robots held
        self._changed_while_holding = False

    # ------------------------------------------------------------ inputs
    def on_state(self, state: schema.RobotState) -> None:
        """Keep the newest state of each mission robot (others are ignored)."""
        if state.robot_id not in self._paths:
            return
        held = self._states.get(state.robot_id)
        if held is None or state.stamp >= held.stamp:
            self._states[state.robot_id] = state

    def on_obstacles(self, obstacles: schema.Obstacles) -> None:
        """Keep the newest obstacle observation."""
        if self._obstacles is None or obstacles.stamp >= self._obstacles.stamp:
            self._obstacles = obstacles

    # ------------------------------------------------------------ helpers
    def _key(self, kind: str, entity_id: str) -> str:
        namespace = self.settings.namespace
        if kind == "trajectory":
            return keys.robot_trajectory(entity_id, namespace)
        if kind == "phase":
            return keys.planner_phase(entity_id, namespace)
        return keys.mission_status(entity_id, namespace)

    def _mission_time(self, sim_time_s: float) -> float:
        if self.time_map is None:
            return 0.0
        return float(self.time_map.mission_time(sim_time_s)[0])

    def _update_obstacles(self) -> bool:
        """Merge the newest observation into the known obstacles; True if the set changed."""
        message = self._obstacles
        if message is None or message.stamp > self.now_s:
            return False
        current = {_spec_key(spec): spec for spec in message.obstacles}
        if set(current) == set(self._known):
            return False
        observed_at = self._mission_time(message.stamp) if self.state != "waiting" else 0.0
        known = {key: obs for key, obs in self._known.items() if key in current}
        for key, spec in current.items():
            if key not in known:
                known[key] = ObstacleObservation(observed_at, dict(spec))
        self._known = known
        return True

    def _observations(self) -> list[ObstacleObservation]:
        return list(self._known.values())

    def _current_states(self) -> dict[str, schema.RobotState] | None:
        states = {robot_id: self._states.get(robot_id) for robot_id in self.robot_ids}
        if any(state is None or state.stamp > self.now_s for state in states.values()):
            return None
        return states  # type: ignore[return-value]

    # ------------------------------------------------------------ decisions
    def on_clock(self, clock: schema.Clock) -> list[tuple[str, schema.Message]]:
        """Decide at this tick; returns ``(key, message)`` pairs to publish in order."""
        self.now_s = clock.sim_time_s
        outputs: list[tuple[str, schema.Message]] = []
        changed = self._update_obstacles()
        if self.state == "waiting":
            states = self._current_states()
            if states is not None and self._obstacles is not None:
                self._start(states, outputs)
        elif self.state == "holding":
            self._changed_while_holding |= changed
            self._take_fallback_answer(outputs)
        elif self.state == "running":
            if changed:
                self._replan("the obstacles changed", outputs, obstacles_changed=True)
            elif self._switch_due():
                self._replan("phase switch", outputs)
            else:
                self._recover_if_behind(outputs)
            if self.state == "running" and self.now_s >= self._end_sim_s - 1e-9:
                self.state = "settling"
                self._settle_deadline_s = self.now_s + self.settings.settle_timeout_s
                self.reason = "plan finished; settling at the goal"
                self._status(outputs)
                self._settle(outputs)
        elif self.state == "settling":
            if not self._recover_if_behind(outputs):
                self._settle(outputs)
        if self.state == "running":
            self._measure_tracking()
        if self.state in ("running", "holding", "settling") and self.now_s >= self._next_path_s:
            self._record_paths()
            self._next_path_s = self.now_s + self.settings.path_period_s
        if self.now_s >= self._next_status_s:
            self._status(outputs)
        return outputs

    def _plan_or_refuse(self, reason: str, outputs: list[tuple[str, schema.Message]]
                        ) -> NominalPlan | None:
        """The adapter's plan, or None after ending the mission ``unsafe`` when none can be
        made (the adapter raised): nothing is flown, the robots hold, the reason is kept. The
        planner used to fail on every clock tick instead, and the mission never ended."""
        try:
            return self.adapter.plan(self._observations())
        except (ValueError, RuntimeError, ArithmeticError) as error:
            self.reason = reason
            self._finish("unsafe", f"{reason}: no plan could be made ({error}); the robots "
                                   "hold", outputs)
            return None

    def _start(self, states: Mapping[str, schema.RobotState],
               outputs: list[tuple[str, schema.Message]]) -> None:
        plan = self._plan_or_refuse("mission start", outputs)
        if plan is None:
            return
        located = self._locate(plan, states)
        self._start_time_map(plan, located)
        if located is None:
            self.reason = "mission started"
        else:
            nearest, distance_m = located
            self.resumed = True
            self.reason = (f"mission resumed at mission time {nearest * plan.dt_s:.2f} s "
                           f"({distance_m:.3f} m from the plan)")
        self.state = "running"
        self._emit(plan, outputs)
        self._status(outputs)

    def _locate(self, plan: NominalPlan, states: Mapping[str, schema.RobotState]
                ) -> tuple[int, float] | None:
        """Where the robots are along ``plan``: None within ``start_tolerance_m`` of its start,
        else its nearest sample and their distance from it [m]."""
        distance = self.adapter.progress_distance(plan.progress, self.adapter.progress(states))
        if distance[0] <= self.settings.start_tolerance_m:
            return None
        nearest = stable_argmin(distance)
        return nearest, float(distance[nearest])

    def _start_time_map(self, plan: NominalPlan, located: tuple[int, float] | None) -> None:
        """Fly ``plan`` from now: from its start, or (``located``) from the nearest sample with
        the speed ramp of a resume."""
        if located is None:
            self.time_map = TimeMap(self.now_s, 0.0, 0.0)
        else:
            self.time_map = TimeMap(self.now_s, located[0] * plan.dt_s,
                                    self.settings.resume_ramp_s)

    def _switch_due(self) -> bool:
        plan, time_map = self.plan, self.time_map
        if plan is None or time_map is None or self.phase_index >= len(plan.phases) - 1:
            return False
        switch_s = time_map.sim_time(plan.phases[self.phase_index].end_s)
        return self.now_s >= switch_s - 1e-9

    def _recover_if_behind(self, outputs: list[tuple[str, schema.Message]]) -> bool:
        """Resume from where the robots are when they fell more than ``divergence_m`` behind."""
        plan, time_map, states = self.plan, self.time_map, self._current_states()
        if plan is None or time_map is None or states is None:
            return False
        now = min(int(round(float(time_map.mission_time(self.now_s)[0]) / plan.dt_s)),
                  plan.n_samples - 1)
        measured = self.adapter.progress(states)
        distance = self.adapter.progress_distance(plan.progress[: now + 1], measured)
        if distance[now] <= self.settings.divergence_m:
            return False
        nearest = stable_argmin(distance)
        self.time_map = TimeMap(self.now_s, nearest * plan.dt_s, self.settings.resume_ramp_s)
        self.recoveries += 1
        self.state = "running"
        self._replan(f"robots {float(distance[now]):.2f} m behind the plan; resuming at mission "
                     f"time {nearest * plan.dt_s:.2f} s", outputs)
        self._status(outputs)
        return True

    def _replan(self, reason: str, outputs: list[tuple[str, schema.Message]],
                obstacles_changed: bool = False) -> None:
        if self._on_fallback_plan:
            # the adapter's own plan starts at the mission's start: from where the robots are,
            # only the fallback plans; a phase switch or a recovery keeps the plan flying
            self.replans += 1
            self.reason = reason
            if obstacles_changed:
                self._request_fallback(f"{reason} while a fallback plan flies", outputs)
            else:
                self._emit(self.plan, outputs)  # type: ignore[arg-type]
            return
        plan = self._plan_or_refuse(reason, outputs)
        if plan is None:
            return
        self.replans += 1
        self.reason = reason
        self._emit(plan, outputs)

    def _refuse_unsafe(self, plan: NominalPlan, outputs: list[tuple[str, schema.Message]]
                       ) -> None:
        """Never fly a plan the planner's own check rejected: end the mission ``unsafe``.

        No trajectory is published; the heartbeat turns ``holding`` (:meth:`heartbeat`), on
        which every agent holds at once (it does not wait for its old trajectory to end).
        """
        self.plan = plan
        self._finish("unsafe", f"{self.reason}: {self._check_failed(plan)}; the robots hold",
                     outputs)

    @staticmethod
    def _check_failed(plan: NominalPlan) -> str:
        """Why a plan is not flown, with the plan's scalar facts (clearances, flags)."""
        details = {key: value for key, value in (plan.info or {}).items()
                   if isinstance(value, int | float | str | bool)}
        return f"the plan fails the planner's own check ({details or 'no detail'})"

    # ------------------------------------------------------------ fallback
    def _fallback_enabled(self) -> bool:
        return self.settings.fallback_timeout_s > 0.0 and bool(
            getattr(self.adapter, "supports_fallback", False))

    def _request_fallback(self, reason: str, outputs: list[tuple[str, schema.Message]]) -> None:
        """Hold and ask for the adapter's fallback plan from where the robots are."""
        states = self._current_states()
        if states is None:  # cannot say where the robots are: nothing to plan from
            self._finish("unsafe", f"{reason}; no robot state to plan a fallback from; the "
                                   "robots hold", outputs)
            return
        self._fallback_id += 1
        request = FallbackRequest(self._fallback_id, self._observations(), dict(states),
                                  self.now_s)
        self._offered, self._awaited_id = request, request.request_id
        self._answer = None
        self._changed_while_holding = False
        self._fallback_deadline_s = self.now_s + self.settings.fallback_timeout_s
        self.state = "holding"
        self.reason = f"{reason}; the robots hold while the fallback plans from where they are"
        self._status(outputs)

    def take_fallback_request(self) -> FallbackRequest | None:
        """The fallback request to run now (once), or None: the planner node calls this after
        every tick and runs what it gets on a worker thread."""
        request, self._offered = self._offered, None
        return request

    def on_fallback(self, request_id: int, plan: NominalPlan | None, error: str = "") -> None:
        """The answer to a :class:`FallbackRequest` (None and the reason when none was found);
        taken at the next tick. An answer to an older request is ignored."""
        if request_id == self._awaited_id:
            self._answer = (plan, error)

    def _take_fallback_answer(self, outputs: list[tuple[str, schema.Message]]) -> None:
        answer = self._answer
        if answer is None:
            if self.now_s >= self._fallback_deadline_s - 1e-9:
                self._awaited_id = None
                self._finish("unsafe", f"{self.reason}; no fallback plan within "
                                       f"{self.settings.fallback_timeout_s:g} s", outputs)
            return
        self._answer, self._awaited_id = None, None
        plan, error = answer
        if self._changed_while_holding:  # planned for obstacles that changed since: again
            self._request_fallback("the obstacles changed while the fallback planned", outputs)
            return
        if plan is None or not plan.safe:
            why = error or ("it fails the planner's own check" if plan is not None
                            else "none found")
            if plan is not None:
                self.plan = plan
            self._finish("unsafe", f"{self.reason}; the fallback plan: {why}", outputs)
            return
        states = self._current_states()
        self._start_time_map(plan, None if states is None else self._locate(plan, states))
        self.state = "running"
        self.fallbacks += 1
        self._on_fallback_plan = True
        self.reason = "flying the fallback plan from where the robots held"
        self._emit(plan, outputs)
        self._status(outputs)

    def _emit(self, plan: NominalPlan, outputs: list[tuple[str, schema.Message]]) -> None:
        """Publish every robot's trajectory from now on, and the phase (or, for a plan the
        planner's own check rejected, nothing: :meth:`_refuse_unsafe`, or a hold while the
        adapter's fallback plans: :meth:`_request_fallback`)."""
        assert self.time_map is not None
        if not plan.safe:
            if self._fallback_enabled():
                self.plan = plan
                self._request_fallback(f"{self.reason}: {self._check_failed(plan)}", outputs)
                return
            self._refuse_unsafe(plan, outputs)
            return
        self.plan = plan
        self.plan_id += 1
        dt = plan.dt_s
        end_s = self.time_map.sim_time(plan.duration_s)
        self._end_sim_s = end_s
        count = max(int(math.ceil((end_s - self.now_s) / dt - 1e-9)) + 1, 2)
        sim_times = self.now_s + dt * np.arange(count)
        tau, rate = self.time_map.mission_time(sim_times)
        position = np.clip(tau / dt, 0.0, plan.n_samples - 1)
        lower = np.minimum(np.floor(position).astype(int), plan.n_samples - 2)
        weight = (position - lower)[:, None]
        index = plan.phase_index(float(tau[0]))
        sequence = plan.phase_names
        phase = sequence[index]
        for robot_id in self.robot_ids:
            positions = plan.robot_positions[robot_id]
            velocities = plan.robot_velocities[robot_id]
            sampled_q = (1.0 - weight) * positions[lower] + weight * positions[lower + 1]
            sampled_v = ((1.0 - weight) * velocities[lower] + weight * velocities[lower + 1]) \
                * rate[:, None]
            sampled_v[tau >= plan.duration_s] = 0.0
            outputs.append((self._key("trajectory", robot_id), schema.Trajectory(
                self.now_s, robot_id, self.plan_id, phase, self.now_s, dt,
                self._state_names[robot_id], sampled_q, sampled_v)))
            spatial = 3 if "z" in self._state_names[robot_id][:3] else 2
            self._flying[robot_id] = (self.now_s, dt, sampled_q[:, :spatial].copy())
        if index != self.phase_index or sequence != self.phase_sequence:
            self.phase_index, self.phase_sequence = index, list(sequence)
            outputs.append((self._key("phase", self.settings.planner_id), schema.Phase(
                self.now_s, self.settings.planner_id, phase, index, list(sequence))))

    def _settle(self, outputs: list[tuple[str, schema.Message]]) -> None:
        states = self._current_states()
        if states is None or self.plan is None:
            return
        error = self.adapter.goal_error_m(self.plan, states)
        speed = self.adapter.speed_m_s(states)
        self._goal_error_m = error
        if error <= self.adapter.goal_tolerance_m and speed <= self.adapter.settle_speed_m_s:
            self._finish("succeeded", f"at the goal ({error:.3f} m)", outputs)
        elif self.now_s >= self._settle_deadline_s:
            self._finish("failed", f"not at the goal {self.settings.settle_timeout_s:.1f} s "
                                   f"after the plan's end ({error:.3f} m, {speed:.3f} m/s)",
                         outputs)

    def _finish(self, state: str, reason: str, outputs: list[tuple[str, schema.Message]]) -> None:
        self._record_paths()
        evaluate = getattr(self.adapter, "evaluate_path", None)
        if evaluate is not None and all(self._paths.values()):
            self.evaluation = evaluate({robot_id: np.array(points)
                                        for robot_id, points in self._paths.items()})
        self.state = state
        self.reason = reason
        self._status(outputs)

    def _measure_tracking(self) -> None:
        """Each robot's newest state against its flying trajectory at the state's stamp (the
        world's positions; states from before that trajectory's start are not its to judge)."""
        for robot_id, (t0, dt, positions) in self._flying.items():
            state = self._states.get(robot_id)
            if state is None or state.stamp < t0 or state.stamp <= self._measured_s.get(
                    robot_id, -math.inf):
                continue
            self._measured_s[robot_id] = state.stamp
            position = min((state.stamp - t0) / dt, positions.shape[0] - 1.0)
            lower = min(int(position), positions.shape[0] - 2)  # _emit sends >= 2 samples
            weight = position - lower
            reference = positions[lower] if weight == 0.0 else (
                (1.0 - weight) * positions[lower] + weight * positions[lower + 1])
            error = float(np.linalg.norm(state.position_m[:positions.shape[1]] - reference))
            self.tracking_error_m[robot_id] = max(self.tracking_error_m.get(robot_id, 0.0),
                                                  error)

    def _record_paths(self) -> None:
        for robot_id in self.robot_ids:
            state = self._states.get(robot_id)
            if state is not None:
                # [x, y, z, yaw, joints...]: an adapter checking arms and payloads needs them
                self._paths[robot_id].append(np.concatenate([
                    state.position_m, [yaw_from_quaternion_xyzw(state.quaternion_xyzw)],
                    np.asarray(state.joint_positions_rad, dtype=float)]))

    # ------------------------------------------------------------ reports
    def report(self) -> MissionReport:
        """The mission status summary, typed (:class:`bus.reports.MissionReport`)."""
        plan = self.plan
        return MissionReport(
            stack=self.settings.stack,
            mission=self.adapter.name,
            state=self.state,
            reason=self.reason,
            plan_id=self.plan_id,
            replans=self.replans,
            resumed=self.resumed,
            recoveries=self.recoveries,
            phase=self.phase_sequence[self.phase_index] if self.phase_index >= 0 else None,
            index=self.phase_index,
            sequence=list(self.phase_sequence),
            mission_time_s=self._mission_time(self.now_s),
            plan_duration_s=None if plan is None else plan.duration_s,
            plan_safe=None if plan is None else plan.safe,
            obstacles_known=len(self._known),
            goal_error_m=self._goal_error_m,
            plan_info=None if plan is None else plan.info,
            evaluation=dict(self.evaluation),
            fallbacks=self.fallbacks if self._fallback_enabled() else None,
            tracking_error_m={robot_id: round(error, 6) for robot_id, error
                              in self.tracking_error_m.items()} or None,
        )

    def summary(self) -> dict[str, Any]:
        """The mission status summary (JSON-able): :meth:`report` as the wire's dict."""
        return self.report().to_dict()

    def _status(self, outputs: list[tuple[str, schema.Message]]) -> None:
        outputs.append((self._key("status", self.settings.mission_id), schema.MissionStatus(
            self.now_s, _MISSION_STATE[self.state], self.summary())))
        self._next_status_s = self.now_s + self.settings.status_period_s

    def heartbeat(self, detail: str = "") -> schema.Heartbeat:
        """The planner's heartbeat at the current tick: ``starting`` until the mission runs."""
        status = ("starting" if self.state == "waiting"
                  else "holding" if self.state in ("unsafe", "holding") else "ok")
        return schema.Heartbeat(self.now_s, self.settings.planner_id, status, detail)
