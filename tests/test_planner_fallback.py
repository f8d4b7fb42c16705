"""The fallback while holding (issue 10): a plan that fails the planner's own check is never
flown; the robots hold while the adapter's fallback plans from where they are, off the planner's
thread; its safe plan is then flown from the hold; none, an unsafe one or no answer in time ends
the mission unsafe with the reason."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from bus import schema
from planner.missions.base import NominalPlan, PhaseSpan
from planner.missions.executive import ExecutiveSettings, MissionExecutive
from tests.test_stack_missions import outputs_of, state
from tests.test_stack_support import SyntheticMission

GOAL = np.array([2.0, 0.5])


class _FallbackMission(SyntheticMission):
    """The synthetic mission whose own plan fails its check once an obstacle is known, with a
    fallback: a straight line from where the robot is to ``GOAL`` (or ``answer`` instead)."""

    supports_fallback = True

    def __init__(self, answer: str = "plan", delay_s: float = 0.0) -> None:
        super().__init__()
        self.answer = answer
        self.delay_s = delay_s
        self.requests: list[tuple[int, np.ndarray]] = []

    def plan(self, observations):
        plan = super().plan(observations)
        if observations:
            return dataclasses.replace(plan, safe=False, info={"clearance_m": -0.61})
        return plan

    def fallback_plan(self, observations, states):
        time.sleep(self.delay_s)
        start = self.progress(states)[:2]
        self.requests.append((len(observations), start))
        if self.answer == "none":
            return None
        if self.answer == "raise":
            raise RuntimeError("OMPL exploded")
        count = 101
        u = np.linspace(0.0, 1.0, count)[:, None]
        xy = (1.0 - u) * start + u * GOAL
        positions = np.column_stack([xy, np.zeros(count)])
        velocities = np.gradient(positions, self.dt, axis=0)
        end = (count - 1) * self.dt
        return NominalPlan(self.dt, positions.copy(), {"g1": positions}, {"g1": velocities},
                           (PhaseSpan("fallback", 0.0, end),), {"method": "online"},
                           safe=self.answer != "unsafe")


def fly(executive: MissionExecutive, answer_after_s: float | None, until_s: float = 9.0,
        obstacles_at: float = 1.0) -> tuple[list, list[float], list[str]]:
    """Tick at 100 Hz; the robot follows the newest trajectory, and holds where it is while the
    planner's heartbeat says ``holding`` (as every agent does). A fallback request is answered
    (by calling the adapter here) ``answer_after_s`` of sim time after it was taken."""
    from agents.controllers import TrajectoryBuffer

    buffer = TrajectoryBuffer("g1")
    outputs, held_at, heartbeats = [], [], []
    x = y = 0.0
    pending = None
    for step in range(int(round(until_s / 0.01)) + 1):
        t = round(0.01 * step, 2)
        specs = [] if t < obstacles_at else [{"box": {"center": [1.0, 0.0, 0.5],
                                                       "half_size": [0.1, 0.1, 0.5]}}]
        executive.on_obstacles(schema.Obstacles(t, specs))
        holding = executive.heartbeat().status == "holding"
        if holding:
            held_at.append(t)
        elif buffer.trajectory is not None:
            x, y = buffer.sample(t).positions[:2]
        executive.on_state(state(t, x, y))
        if pending is not None and answer_after_s is not None and (
                t >= pending[1] + answer_after_s - 1e-9):
            request = pending[0]
            try:
                plan = executive.adapter.fallback_plan(request.observations, request.states)
                error = "" if plan is not None else "none found"
            except RuntimeError as failure:
                plan, error = None, f"RuntimeError: {failure}"
            executive.on_fallback(request.request_id, plan, error)
            pending = None
        new = executive.on_clock(schema.Clock(t, step))
        heartbeats.append(executive.heartbeat().status)
        request = executive.take_fallback_request()
        if request is not None:
            pending = (request, t)
        for trajectory in outputs_of(schema.Trajectory, new):
            buffer.offer(trajectory)
        outputs += new
    return outputs, held_at, heartbeats


def first_unsafe_s(outputs) -> float:
    return min(s.stamp for s in outputs_of(schema.MissionStatus, outputs) if s.state == "unsafe")


def test_the_robots_hold_while_the_fallback_plans_then_fly_its_plan_from_the_hold():
    adapter = _FallbackMission()
    executive = MissionExecutive(adapter, ExecutiveSettings(settle_timeout_s=2.0))
    outputs, held_at, _ = fly(executive, answer_after_s=0.5)
    trajectories = outputs_of(schema.Trajectory, outputs)
    # the start plan, then (the unsafe re-plan at 1.0 s never flown) the fallback's at 1.5 s
    assert [t.stamp for t in trajectories] == [0.0, pytest.approx(1.5)]
    assert held_at[0] == pytest.approx(1.01) and held_at[-1] == pytest.approx(1.5)
    (count, start), = adapter.requests
    assert count == 1 and start == pytest.approx([0.5, 0.0])  # where the robot held
    fallback = trajectories[-1]
    np.testing.assert_allclose(fallback.positions[0, :2], start)  # flown from the hold
    np.testing.assert_allclose(fallback.positions[-1, :2], GOAL)
    statuses = outputs_of(schema.MissionStatus, outputs)
    paused = [s for s in statuses if s.state == "paused"]
    assert paused and paused[0].stamp == pytest.approx(1.0)
    assert "fails the planner's own check" in paused[0].summary["reason"]
    final = statuses[-1]
    assert final.state == "succeeded", final.summary["reason"]
    assert final.summary["fallbacks"] == 1 and final.summary["plan_safe"] is True


@pytest.mark.parametrize(("answer", "reason"), [
    ("none", "the fallback plan: none found"),
    ("raise", "the fallback plan: RuntimeError: OMPL exploded"),
    ("unsafe", "the fallback plan: it fails the planner's own check"),
])
def test_a_fallback_without_a_safe_plan_ends_the_mission_unsafe(answer, reason):
    executive = MissionExecutive(_FallbackMission(answer), ExecutiveSettings(settle_timeout_s=2.0))
    outputs, held_at, heartbeats = fly(executive, answer_after_s=0.3, until_s=3.0)
    assert [t.stamp for t in outputs_of(schema.Trajectory, outputs)] == [0.0]  # nothing else
    final = outputs_of(schema.MissionStatus, outputs)[-1]
    assert final.state == "unsafe" and reason in final.summary["reason"]
    assert first_unsafe_s(outputs) == pytest.approx(1.3)
    assert heartbeats[-1] == "holding" and held_at[-1] == pytest.approx(3.0)


def test_no_answer_within_the_timeout_ends_the_mission_unsafe_and_a_late_one_is_ignored():
    adapter = _FallbackMission()
    executive = MissionExecutive(adapter, ExecutiveSettings(fallback_timeout_s=0.5))
    outputs, _, _ = fly(executive, answer_after_s=None, until_s=2.5)
    final = outputs_of(schema.MissionStatus, outputs)[-1]
    assert final.state == "unsafe" and "no fallback plan within 0.5 s" in final.summary["reason"]
    assert first_unsafe_s(outputs) == pytest.approx(1.5)
    executive.on_fallback(1, adapter.fallback_plan([], {"g1": state(2.5, 0.5)}))  # too late
    assert executive.on_clock(schema.Clock(2.6, 260)) == [] or executive.state == "unsafe"
    assert executive.state == "unsafe"


def test_without_a_fallback_the_plan_that_fails_its_check_still_ends_the_mission():
    adapter = _FallbackMission()
    executive = MissionExecutive(adapter, ExecutiveSettings(fallback_timeout_s=0.0))
    outputs, _, _ = fly(executive, answer_after_s=0.1, until_s=2.0)
    final = outputs_of(schema.MissionStatus, outputs)[-1]
    assert final.state == "unsafe" and "fails the planner's own check" in final.summary["reason"]
    assert not adapter.requests and "fallbacks" not in final.summary


class _Bus:
    """Just enough of bus.node.Bus for a PlannerNode."""

    def __init__(self) -> None:
        self.published: list[tuple[str, schema.Message]] = []
        self.callback_errors = 0

    def tap_inputs(self, _key, _callback) -> None:
        pass

    def wait_for_subscribers(self, _key, _timeout) -> bool:
        return True

    def publish(self, key, message, block=False) -> None:
        self.published.append((key, message))


def test_the_planner_node_answers_every_tick_while_the_fallback_runs_on_its_thread():
    from planner.node import PlannerNode

    adapter = _FallbackMission(delay_s=0.5)  # wall seconds: the search off the node's thread
    executive = MissionExecutive(adapter, ExecutiveSettings())
    bus = _Bus()
    node = PlannerNode(bus, executive)  # type: ignore[arg-type]
    assert node._ready.wait(5)
    step, x = 0, 0.0
    requested_wall = None
    beats = 0
    while executive.fallbacks == 0:
        t = round(0.01 * step, 2)
        specs = [] if t < 0.2 else [{"box": {"center": [1.0, 0.0, 0.5],
                                              "half_size": [0.1, 0.1, 0.5]}}]
        executive.on_obstacles(schema.Obstacles(t, specs))
        executive.on_state(state(t, x, 0.0))
        started = time.monotonic()
        node._tick(schema.Clock(t, step))
        assert time.monotonic() - started < 0.2  # a tick never waits for the fallback
        if node.fallback_threads and requested_wall is None:
            requested_wall = time.monotonic()
        if requested_wall is not None:
            beats += 1
            assert time.monotonic() - requested_wall < 10, "the fallback never answered"
        step += 1
        time.sleep(0.01)
    heartbeats = [m.status for _, m in bus.published if isinstance(m, schema.Heartbeat)]
    assert heartbeats.count("holding") >= 20 and heartbeats[-1] == "ok"  # ticked all along
    assert beats >= 20 and len(node.fallback_threads) == 1
    node.fallback_threads[0].join(5)
    assert not node.fallback_threads[0].is_alive()
    flown = [m for _, m in bus.published if isinstance(m, schema.Trajectory)]
    assert [m.plan_id for m in flown] == [0, 1]  # the start plan, then the fallback's


def test_the_aerial_fallback_plans_online_from_where_the_robots_hold(tmp_path):
    """The tall box seen too late (5.8 s): the mission's own plan cannot avoid it; the fallback,
    an online OMPL plan (the active config's [online]) from the pose the team holds at, can,
    and is verified on the envelope like every plan. Not learned from (mid-course start)."""
    from bus.frames import quaternion_xyzw_from_yaw
    from pdmp._config import configs_dir
    from planner.missions import load_mission
    from planner.missions.base import ObstacleObservation
    from tests.test_stack_missions import LOW_WALL, TALL_BOX

    mission = load_mission("aerial-transport", {
        "start": [-3.0, 0.0, 1.0, 0.0], "goal": [3.0, 0.0, 1.0, 0.0], "obstacle_margin_m": 0.1,
        "scenario_config": str(configs_dir() / "aerial-transport-active.toml")})
    assert mission.supports_fallback
    mission.prepare()
    mission.scenario.online_learner(mission.primitive, mission._demos, model_dir=tmp_path)
    observations = [ObstacleObservation(0.0, LOW_WALL), ObstacleObservation(5.8, TALL_BOX)]
    late = mission.plan(observations)
    assert not late.safe
    k = int(round(5.8 / late.dt_s))
    states = {}
    for robot_id, positions in late.robot_positions.items():
        x, y, z, yaw = positions[k, :4]
        states[robot_id] = schema.RobotState(
            5.8, robot_id, [x, y, z], quaternion_xyzw_from_yaw(float(yaw)), [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0], list(positions[k, 4:]))
    held = mission.progress(states)
    np.testing.assert_allclose(held, late.progress[k, :4], atol=1e-9)
    plan = mission.fallback_plan(observations, states)
    assert plan is not None and plan.safe, None if plan is None else plan.info
    assert plan.info["segments"][0]["method"] == "online"
    assert plan.info["swept_clearance_inflated_m"] >= 0.0
    np.testing.assert_allclose(plan.progress[0, :4], held, atol=1e-6)  # from the hold
    np.testing.assert_allclose(plan.progress[-1, :3], [3.0, 0.0, 1.0], atol=0.05)
    assert not mission.scenario.online_learner(mission.primitive).versions  # nothing learned
