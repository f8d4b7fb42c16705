"""Mission adapters and the planner's executive, without processes: time maps, phase switches,
re-plans on new obstacles, resuming mid-mission, determinism, and the real tracks and
aerial-transport adapters (the aerial one on the committed demonstration set)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from bus import schema
from planner.missions import MISSIONS, load_mission
from planner.missions.aerial import VehicleKinematics, inflate_obstacle
from planner.missions.base import NominalPlan, ObstacleObservation, PhaseSpan
from planner.missions.executive import ExecutiveSettings, MissionExecutive, TimeMap
from tests.test_stack_support import SyntheticMission


def state(t: float, x: float = 0.0, y: float = 0.0, robot: str = "g1", speed: float = 0.0
          ) -> schema.RobotState:
    return schema.RobotState(t, robot, [x, y, 0.0], [0.0, 0.0, 0.0, 1.0], [speed, 0.0, 0.0],
                             [0.0, 0.0, 0.0])


def outputs_of(kind: type, outputs):
    return [message for _, message in outputs if isinstance(message, kind)]


# ------------------------------------------------------------------ time map


def test_time_map_without_ramp_is_a_shift_and_with_ramp_is_smooth():
    plain = TimeMap(5.0, 0.0, 0.0)
    tau, rate = plain.mission_time(np.array([4.0, 5.0, 7.5]))
    np.testing.assert_allclose(tau, [0.0, 0.0, 2.5])
    np.testing.assert_allclose(rate, [0.0, 1.0, 1.0])
    assert plain.sim_time(2.5) == 7.5

    ramp = TimeMap(10.0, 3.0, 2.0)
    times = np.linspace(10.0, 14.0, 4001)
    tau, rate = ramp.mission_time(times)
    assert tau[0] == 3.0 and rate[0] == 0.0
    end = np.searchsorted(times, 12.0)
    assert tau[end] == pytest.approx(3.0 + 1.0) and rate[end] == pytest.approx(1.0)
    np.testing.assert_allclose(np.gradient(tau, times), rate, atol=2e-3)  # rate = d tau / dt
    assert np.all(np.diff(tau) >= 0)
    for t in (10.3, 11.0, 11.9, 12.5, 20.0):
        assert ramp.sim_time(float(ramp.mission_time(t)[0])) == pytest.approx(t, abs=1e-9)


# ------------------------------------------------------------------ executive


def run_mission(executive: MissionExecutive, stamps, obstacles_at=None, position=None):
    """Feed obstacles, a state and a clock per tick; returns all outputs in order.

    The robot tracks the newest trajectory perfectly, unless ``position(t) -> (x, y)`` says
    where it is.
    """
    from agents.controllers import TrajectoryBuffer

    buffer = TrajectoryBuffer("g1")
    outputs = []
    for step, t in enumerate(stamps):
        specs = [] if obstacles_at is None or t < obstacles_at else [{"box": {
            "center": [1.0, 0.0, 0.5], "half_size": [0.1, 0.1, 0.5]}}]
        executive.on_obstacles(schema.Obstacles(t, specs))
        if position is not None:
            x, y = position(t)
        elif buffer.trajectory is not None:
            x, y = buffer.sample(t).positions[:2]
        else:
            x, y = 0.0, 0.0
        executive.on_state(state(t, x, y))
        new = executive.on_clock(schema.Clock(t, step))
        for trajectory in outputs_of(schema.Trajectory, new):
            buffer.offer(trajectory)
        outputs += new
    return outputs


def test_executive_starts_switches_phases_replans_and_succeeds():
    adapter = SyntheticMission()
    executive = MissionExecutive(adapter, ExecutiveSettings(settle_timeout_s=2.0))
    assert executive.on_clock(schema.Clock(0.0, 0))[0][1].state == "idle"  # nothing received
    assert executive.heartbeat().status == "starting"
    stamps = [round(0.01 * k, 2) for k in range(0, 460)]
    outputs = run_mission(executive, stamps, obstacles_at=2.5)
    trajectories = outputs_of(schema.Trajectory, outputs)
    phases = outputs_of(schema.Phase, outputs)
    statuses = outputs_of(schema.MissionStatus, outputs)
    # Start at t = 0, phase switch at 2.0, obstacle at 2.5 (a re-plan and a new phase).
    assert [(p.stamp, p.phase, p.index) for p in phases] == [
        (0.0, "a", 0), (2.0, "b", 1), (2.5, "detour", 2)]
    assert phases[-1].sequence == ["a", "b", "detour"]
    assert [(t.stamp, t.plan_id, t.phase) for t in trajectories] == [
        (0.0, 0, "a"), (2.0, 1, "b"), (2.5, 2, "detour")]
    first = trajectories[0]
    assert first.state_names == ["x", "y", "heading"] and first.dt_s == 0.02
    np.testing.assert_allclose(first.positions[:, 0], 0.5 * first.times_s, atol=1e-12)
    detour = trajectories[-1]
    assert detour.t0_s == 2.5 and detour.positions[0, 1] == pytest.approx(0.0)
    assert detour.positions[-1, 1] == pytest.approx(0.5)
    assert executive.replans == 2
    final = statuses[-1]
    assert final.state == "succeeded" and final.stamp == pytest.approx(4.0)
    assert final.summary["sequence"] == ["a", "b", "detour"]
    assert final.summary["goal_error_m"] == pytest.approx(0.0, abs=1e-9)
    assert final.summary["tracking_error_m"]["g1"] == pytest.approx(0.0, abs=1e-9)
    assert executive.heartbeat().status == "ok"


def test_the_executive_measures_each_robots_deviation_from_its_reference():
    """The world-reported deviation, at the state's stamp, while running: 0.1 m to the side of
    a perfect x is 0.1 m; states before the first plan do not count."""
    executive = MissionExecutive(SyntheticMission(), ExecutiveSettings(settle_timeout_s=1.0))
    stamps = [round(0.01 * k, 2) for k in range(0, 300)]
    outputs = run_mission(executive, stamps, position=lambda t: (0.5 * t, 0.1))
    assert executive.tracking_error_m["g1"] == pytest.approx(0.1, abs=1e-9)
    assert executive.report().tracking_error_m == {"g1": pytest.approx(0.1, abs=1e-6)}
    assert outputs_of(schema.MissionStatus, outputs)[-1].summary["tracking_error_m"] == {
        "g1": pytest.approx(0.1, abs=1e-6)}
    # Lagging 0.2 s behind the reference at 0.5 m/s: 0.1 m along it.
    lagging = MissionExecutive(SyntheticMission(), ExecutiveSettings(settle_timeout_s=1.0))
    run_mission(lagging, stamps, position=lambda t: (max(0.5 * (t - 0.2), 0.0), 0.0))
    assert lagging.tracking_error_m["g1"] == pytest.approx(0.1, abs=1e-9)


def test_executive_fails_when_the_robot_does_not_arrive():
    executive = MissionExecutive(SyntheticMission(), ExecutiveSettings(settle_timeout_s=1.0))
    stamps = [round(0.01 * k, 2) for k in range(0, 520)]
    outputs = run_mission(executive, stamps, position=lambda t: (min(0.5 * t, 1.5), 0.0))
    final = outputs_of(schema.MissionStatus, outputs)[-1]
    assert final.state == "failed" and final.stamp == pytest.approx(5.0)
    assert "not at the goal" in final.summary["reason"]


class _UnsafeOnObstacle(SyntheticMission):
    """The synthetic mission whose plan fails its own check once an obstacle is known."""

    def plan(self, observations):
        plan = super().plan(observations)
        if observations:
            return dataclasses.replace(plan, safe=False, info={"clearance_m": -0.61})
        return plan


def test_a_plan_that_fails_its_own_check_is_never_flown():
    """An enlarged box: the planner knew its plan cleared by -0.61 m and flew it anyway."""
    executive = MissionExecutive(_UnsafeOnObstacle(), ExecutiveSettings(settle_timeout_s=2.0))
    stamps = [round(0.01 * k, 2) for k in range(0, 400)]
    outputs = run_mission(executive, stamps, obstacles_at=2.5)
    trajectories = outputs_of(schema.Trajectory, outputs)
    assert [t.stamp for t in trajectories] == [0.0, 2.0]  # nothing after the unsafe re-plan
    final = outputs_of(schema.MissionStatus, outputs)[-1]
    assert final.state == "unsafe"
    assert "fails the planner's own check" in final.summary["reason"]
    assert "-0.61" in final.summary["reason"] and final.summary["plan_safe"] is False
    assert executive.heartbeat().status == "holding"  # on which every agent holds at once
    unsafe_at = min(s.stamp for s in outputs_of(schema.MissionStatus, outputs)
                    if s.state == "unsafe")
    assert unsafe_at == pytest.approx(2.5)


class _NoPlanOnObstacle(SyntheticMission):
    """The synthetic mission whose planner cannot plan once an obstacle is known."""

    def plan(self, observations):
        if observations:
            raise ValueError("phase decision chose ['U', 'U', 'S'] for the courses ['U', 'P', 'S']")
        return super().plan(observations)


def test_a_plan_that_cannot_be_made_ends_the_mission_unsafe_not_a_crash_per_tick():
    executive = MissionExecutive(_NoPlanOnObstacle(), ExecutiveSettings(settle_timeout_s=2.0))
    stamps = [round(0.01 * k, 2) for k in range(0, 300)]
    outputs = run_mission(executive, stamps, obstacles_at=1.0)
    assert [t.stamp for t in outputs_of(schema.Trajectory, outputs)] == [0.0]
    final = outputs_of(schema.MissionStatus, outputs)[-1]
    assert final.state == "unsafe" and "no plan could be made" in final.summary["reason"]
    assert "phase decision chose" in final.summary["reason"]
    assert executive.heartbeat().status == "holding"


def test_executive_is_a_pure_function_of_its_inputs():
    def encoded():
        executive = MissionExecutive(SyntheticMission())
        outputs = run_mission(executive, [round(0.01 * k, 2) for k in range(450)],
                              obstacles_at=1.3)
        return [(key, schema.encode(message)) for key, message in outputs]

    first, second = encoded(), encoded()
    assert len(first) >= 10 and first == second


def test_executive_ignores_inputs_stamped_after_the_tick():
    executive = MissionExecutive(SyntheticMission())
    executive.on_obstacles(schema.Obstacles(0.0, []))
    executive.on_state(state(0.5))  # from the future of tick 0.0
    outputs = executive.on_clock(schema.Clock(0.0, 0))
    assert outputs_of(schema.Trajectory, outputs) == [] and executive.state == "waiting"
    assert outputs_of(schema.Trajectory, executive.on_clock(schema.Clock(0.5, 50)))


def test_a_restarted_planner_resumes_from_where_the_robot_holds():
    adapter = SyntheticMission()
    executive = MissionExecutive(adapter, ExecutiveSettings(resume_ramp_s=1.0))
    executive.on_obstacles(schema.Obstacles(30.0, []))
    executive.on_state(state(30.0, x=1.2))  # 1.2 m along the line: mission time 2.4 s
    outputs = executive.on_clock(schema.Clock(30.0, 3000))
    assert executive.resumed
    trajectory = outputs_of(schema.Trajectory, outputs)[0]
    assert outputs_of(schema.Phase, outputs)[0].phase == "b"
    assert trajectory.t0_s == 30.0
    assert trajectory.positions[0, 0] == pytest.approx(1.2)
    assert trajectory.velocities[0, 0] == pytest.approx(0.0)  # starts from rest...
    assert trajectory.velocities[50, 0] == pytest.approx(0.5)  # ... full speed after the ramp
    steps = np.abs(np.diff(trajectory.velocities[:-1, 0]))  # (the synthetic plan stops dead)
    assert steps.max() < 0.02  # smooth ramp, no jump
    # 1.6 s of plan left, plus half the ramp lost: ends at 30 + 1.0 + (1.6 - 0.5).
    assert trajectory.times_s[-1] == pytest.approx(32.1, abs=0.02)


def test_robots_left_behind_make_the_mission_resume_from_them():
    """An agent that held for a while (late planner heartbeats): the plan moved on without the
    robot; once it is more than divergence_m behind, the planner resumes from where it is."""
    executive = MissionExecutive(SyntheticMission(), ExecutiveSettings(divergence_m=0.3,
                                                                       resume_ramp_s=0.5))
    from agents.controllers import TrajectoryBuffer

    held_until = 1.6  # the robot tracks, but stands still at x = 0.4 from t = 0.8 to 1.6

    buffer = TrajectoryBuffer("g1")
    outputs, x = [], 0.0
    for step in range(700):
        t = round(0.01 * step, 2)
        executive.on_obstacles(schema.Obstacles(t, []))
        if t < held_until:
            x = min(0.5 * t, 0.4)
        elif buffer.trajectory is not None:
            x = float(buffer.sample(t).positions[0])
        executive.on_state(state(t, x))
        new = executive.on_clock(schema.Clock(t, step))
        for trajectory in outputs_of(schema.Trajectory, new):
            if trajectory.stamp >= 0.8 or trajectory.stamp == 0.0:  # planned after the hold
                buffer.offer(trajectory)
        outputs += new
    trajectories = outputs_of(schema.Trajectory, outputs)
    recovery = next(t for t in trajectories if t.stamp > 0.8 and t.positions[0, 0] < 0.45)
    # 0.3 m behind: the plan (0.02 s samples) is at x = 0.7 near t = 1.4, the robot at 0.4.
    assert 1.38 <= recovery.stamp <= 1.42
    assert recovery.positions[0, 0] == pytest.approx(0.4, abs=0.011)
    assert recovery.velocities[0, 0] == pytest.approx(0.0)
    final = outputs_of(schema.MissionStatus, outputs)[-1]
    assert final.state == "succeeded" and final.summary["recoveries"] == 1


def test_nominal_plan_checks_its_arrays_and_phases():
    positions = np.zeros((3, 3))
    with pytest.raises(ValueError, match="phases: must be consecutive"):
        NominalPlan(0.1, positions, {"g": positions}, {"g": positions},
                    (PhaseSpan("a", 0.0, 0.1), PhaseSpan("b", 0.15, 0.2)))
    with pytest.raises(ValueError, match="robot 'g' arrays"):
        NominalPlan(0.1, positions, {"g": positions[:2]}, {"g": positions[:2]},
                    (PhaseSpan("a", 0.0, 0.2),))
    plan = NominalPlan(0.1, positions, {"g": positions}, {"g": positions},
                       (PhaseSpan("a", 0.0, 0.1), PhaseSpan("b", 0.1, 0.2)))
    assert [plan.phase_index(t) for t in (0.0, 0.099, 0.1, 0.2)] == [0, 0, 1, 1]


# ------------------------------------------------------------------ tracks


@pytest.fixture(scope="module")
def tracks():
    mission = load_mission("tracks", {"environment": {"courses": [
        {"course": "U", "curvature": 0.8, "direction": "left"},
        {"course": "P", "curvature": 0.7, "direction": "right"},
        {"course": "S", "curvature": 0.9, "direction": "left"}]}})
    mission.prepare()
    return mission


def test_tracks_mission_plans_the_recombined_course_order(tracks):
    plan = tracks.plan([])
    assert plan.phase_names == ["U", "P", "S"]
    assert [r.robot_id for r in tracks.robots] == ["pioneer"]
    assert plan.robot_positions["pioneer"].shape == (plan.n_samples, 3)
    start, goal = tracks.scenario.start_goal(tracks.environment)
    np.testing.assert_allclose(plan.progress[0], start, atol=1e-9)
    np.testing.assert_allclose(plan.progress[-1, :2], goal[:2], atol=0.05)
    assert tracks.sim_setup().start_pose == tuple(start)
    assert plan.safe and plan.info["lane_clearance_m"] > 0.0
    assert tracks.plan([ObstacleObservation(1.0, {"box": {}})]) is plan  # no obstacles here
    sample = 300
    measured = plan.progress[sample] + [0.0, 0.0, 2 * math.pi]  # heading wraps
    distance = tracks.progress_distance(plan.progress, measured)
    assert int(np.argmin(distance)) == sample and distance[sample] == pytest.approx(0.0)
    evaluation = tracks.evaluate_path({"pioneer": plan.progress})
    assert evaluation["lane_clearance_m"] == pytest.approx(plan.info["lane_clearance_m"])


def test_mission_registry_and_settings_errors():
    assert set(MISSIONS) == {"tracks", "aerial-transport", "hang-dry"}
    with pytest.raises(ValueError, match="unknown 'boat'"):
        load_mission("boat", {})
    with pytest.raises(ValueError, match="mission.environment: missing"):
        load_mission("tracks", {})
    with pytest.raises(ValueError, match="unknown key"):
        load_mission("tracks", {"environment": {}, "colour": "red"})
    with pytest.raises(ValueError, match=r"mission.start: expected 4"):
        load_mission("aerial-transport", {"start": [0, 0, 1], "goal": [1, 0, 1, 0]})
    with pytest.raises(ValueError, match=r"mission.environment: missing"):
        load_mission("hang-dry", {})
    with pytest.raises(ValueError, match=r"mission.environment.obstacles: the boxes come"):
        load_mission("hang-dry", {"environment": {"obstacles": [{"center": [1, 0]}]}})


# ------------------------------------------------------------------ aerial transport

# Inflated by 0.1 m: the "over-then-left" boxes of planner.scenarios.aerial.twin (Fig. 3.7c).
LOW_WALL = {"name": "low_wall", "box": {"center": [-1.4, 0.0, 0.45],
                                        "half_size": [0.1, 1.8, 0.45]}}
TALL_BOX = {"name": "tall_box", "box": {"center": [1.4, -0.8, 0.9],
                                        "half_size": [0.1, 0.9, 0.9]}}


@pytest.fixture(scope="module")
def aerial():
    mission = load_mission("aerial-transport", {
        "start": [-3.0, 0.0, 1.0, 0.0], "goal": [3.0, 0.0, 1.0, 0.0], "obstacle_margin_m": 0.1})
    report = mission.prepare()  # the scenario's own planner, on its committed demonstrations
    assert report["demonstrations"] == 24
    assert sorted(report["classes"]) == ["left", "over", "right"]
    return mission


def test_inflated_obstacles_grow_but_not_below_the_floor():
    grown = inflate_obstacle(LOW_WALL, 0.1)["box"]
    np.testing.assert_allclose(grown["half_size"], [0.2, 1.9, 0.5])
    np.testing.assert_allclose(grown["center"], [-1.4, 0.0, 0.5])  # from z = 0 to 1.0
    floating = inflate_obstacle({"box": {"center": [0, 0, 2.0], "half_size": [1, 1, 0.5]}},
                                0.1)["box"]
    np.testing.assert_allclose(floating["half_size"], [1.1, 1.1, 0.6])
    cylinder = inflate_obstacle({"cylinder": {"center": [0, 0], "radius": 0.2, "z_min": 0.0,
                                              "z_max": 1.0}}, 0.1)["cylinder"]
    assert (cylinder["radius"], cylinder["z_min"], cylinder["z_max"]) == pytest.approx(
        (0.3, 0.0, 1.1))
    with pytest.raises(ValueError, match="box and cylinder"):
        inflate_obstacle({"hanger": {}}, 0.1)


def test_vehicle_kinematics_match_the_simulator_and_invert():
    from bus.models import HEXACOPTER_ARM_URDF, model_path
    from bus.properties import HexacopterProperties
    from sim.scenarios import aerial_vehicle_positions

    properties = HexacopterProperties.from_urdf(model_path(HEXACOPTER_ARM_URDF))
    for joints in ([0.0, 0.0], [0.6, 0.97]):
        kinematics = VehicleKinematics.from_sim_model(1.5, joints)
        bar = np.array([[0.4, -1.2, 1.3, 0.7]])
        expected = aerial_vehicle_positions(bar[0], kinematics.arm_joints_rad, properties, 1.5)
        np.testing.assert_allclose(kinematics.positions(bar)[0], expected, atol=1e-12)
        np.testing.assert_allclose(kinematics.bar_pose(expected), bar[0], atol=1e-12)
        # velocities are the time derivative of the positions
        times = np.linspace(0, 1, 201)
        path = np.column_stack([times, np.sin(times), 1 + 0.1 * times, 0.8 * times])
        rate = np.column_stack([np.ones_like(times), np.cos(times), np.full_like(times, 0.1),
                                np.full_like(times, 0.8)])
        numeric = np.gradient(kinematics.positions(path), times, axis=0)
        np.testing.assert_allclose(kinematics.velocities(path, rate)[1:-1], numeric[1:-1],
                                   atol=1e-4)


def test_aerial_mission_avoids_twin_obstacles_with_a_style_update(aerial):
    from planner.scenarios.aerial.collision import swept_clearance
    from planner.scenarios.aerial.environment import obstacles_of

    single = aerial.plan([ObstacleObservation(0.0, LOW_WALL)])
    assert single.phase_names == ["avoid-over"] and single.safe
    q_single, qd_single = aerial.configuration
    late = aerial.plan([ObstacleObservation(0.0, LOW_WALL), ObstacleObservation(2.0, TALL_BOX)])
    q_late, qd_late = aerial.configuration
    known = aerial.plan([ObstacleObservation(0.0, LOW_WALL),
                         ObstacleObservation(0.0, TALL_BOX)])
    for plan in (late, known):
        assert plan.phase_names == ["avoid-over", "avoid-left"]  # another class for the box
        assert plan.safe and plan.info["swept_clearance_inflated_m"] >= 0.0
    switch = late.phases[1].start_s
    assert known.phases[1].start_s == switch  # the switch comes when the wall is passed
    assert 2.0 < switch < 8.0
    k = int(round(switch / late.dt_s))
    # Causality: up to the switch the plan is the one-wall plan; the update continues the same
    # run of the primitive from the state there (position and velocity continuous).
    np.testing.assert_array_equal(q_late[:k + 1], q_single[:k + 1])
    np.testing.assert_array_equal(qd_late[k], qd_single[k])
    assert np.abs(qd_late[k + 1] - qd_late[k]).max() < 0.05
    # The one-wall plan would hit the box; the updated one does not.
    box = obstacles_of({"start": [-3, 0, 1, 0], "goal": [3, 0, 1, 0],
                        "obstacles": [inflate_obstacle(TALL_BOX, 0.1)]})
    assert swept_clearance(single.progress, box, aerial.geometry) < 0.0
    assert swept_clearance(late.progress, box, aerial.geometry) >= 0.0
    # The vehicles keep the bar's geometry at every sample, and the bar reaches the goal.
    first = late.robot_positions["hexacopter_1"][:, :3]
    second = late.robot_positions["hexacopter_2"][:, :3]
    np.testing.assert_allclose(np.linalg.norm(second - first, axis=1), 1.5, atol=1e-9)
    np.testing.assert_allclose(late.progress[-1, :3], [3.0, 0.0, 1.0], atol=0.05)


@pytest.fixture(scope="module")
def aerial_active():
    """The stack's own mission settings: the 200 demonstrations of the -wider active set."""
    mission = load_mission("aerial-transport", {
        "scenario_config": "aerial-transport-active-wider.toml", "start": [-3.0, 0.0, 1.0, 0.0],
        "goal": [3.0, 0.0, 1.0, 0.0], "obstacle_margin_m": 0.1})
    assert mission.prepare()["demonstrations"] == 200
    return mission


def test_the_learned_style_update_rejoins_the_class_motion_at_the_second_obstacle(aerial_active):
    """With the active set both phases are learned: the wall by the fresh learned plan, the box
    seen at 2 s by a learned re-plan that rejoins the left class's own motion in the horizontal
    plane ([classes] replan_join_*). The plain continuation of the same style (no rejoin) lags
    the class's motion by half a metre sideways and clips the box: then the search took it."""
    import dataclasses

    observations = [ObstacleObservation(0.0, LOW_WALL), ObstacleObservation(2.0, TALL_BOX)]
    aerial_active.plan(observations[:1])
    q_single, qd_single = aerial_active.configuration
    late = aerial_active.plan(observations)
    q_late, qd_late = aerial_active.configuration
    segments = late.info["segments"]
    assert [s["method"] for s in segments] == ["learned", "learned"]
    assert [s["class"] for s in segments] == ["over", "left"]
    assert late.safe and all(s["accepted"] and s["margin_m"] >= 0.0 for s in segments)
    k = int(round(late.phases[1].start_s / late.dt_s))
    np.testing.assert_array_equal(q_late[:k + 1], q_single[:k + 1])  # causal, continuous
    np.testing.assert_array_equal(qd_late[k], qd_single[k])
    # gentle: the rejoin's added acceleration is penalized (the search's plans reach 7 m/s^2)
    for velocities in late.robot_velocities.values():
        assert np.abs(np.diff(velocities, axis=0)).max() / late.dt_s < 4.0
    np.testing.assert_allclose(late.progress[-1, :3], [3.0, 0.0, 1.0], atol=0.05)
    scenario = aerial_active.scenario
    joined = scenario.config.classes
    plain = dataclasses.replace(joined, replan_join_side_states=(),
                                replan_join_vertical_states=())
    scenario.config = dataclasses.replace(scenario.config, classes=plain)
    try:
        without = aerial_active.plan(observations)
    finally:
        scenario.config = dataclasses.replace(scenario.config, classes=joined)
    assert [s["method"] for s in without.info["segments"]] == ["learned", "search"]
    from pdmp import RejoinSettings

    with pytest.raises(ValueError, match="dims: need state-variable indices"):
        RejoinSettings(())
    with pytest.raises(ValueError, match="smoothing_s4: must be >= 0, got -1.0"):
        RejoinSettings((0,), smoothing_s4=-1.0)
    with pytest.raises(ValueError, match=r"join.dims: expected indices in \[0, 7\)"):
        aerial_active.primitive.replan_learned(
            np.zeros(8), np.zeros(7), np.zeros(7), lambda positions: 0.0, 1.0, np.zeros(7),
            np.zeros(7), 8.0, 100, RejoinSettings((7,)))


def test_an_obstacle_seen_too_late_or_impassable_is_flagged_unsafe(aerial):
    late = aerial.plan([ObstacleObservation(0.0, LOW_WALL), ObstacleObservation(7.0, TALL_BOX)])
    assert late.phases[1].start_s == pytest.approx(7.0, abs=0.02)
    assert not late.safe
    wall = {"box": {"center": [0.0, 0.0, 1.5], "half_size": [0.3, 2.9, 1.5]}}
    assert not aerial.plan([ObstacleObservation(0.0, wall)]).safe
    assert aerial.plan([]).phase_names == ["transport"]
    with pytest.raises(ValueError, match="demonstrations_dir"):
        load_mission("aerial-transport", {"start": [-3, 0, 1, 0], "goal": [3, 0, 1, 0],
                                          "demonstrations_dir": "no-such-folder"}).prepare()
