"""hang-dry through the stack: the arm's targets from the agent, the cloth grasped in the physics,
the whole mission as OS processes (``pdmp up hang-dry``)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.agent import Agent, AgentSettings
from bus import schema
from bus.robots import GROUND_ARM_STATE_NAMES
from planner.missions import load_mission
from planner.missions.base import ObstacleObservation
from sim.node import SimSettings, build_world
from stack.launch import load_stack
from tests.test_stack_e2e import GROUND_TRACKING_BOUND_M, pdmp


@pytest.fixture(scope="module")
def mission():
    stack = load_stack("hang-dry")
    return load_mission(stack.mission, stack.mission_settings)


def test_an_agent_tracks_the_base_and_passes_the_arm_targets_on():
    agent = Agent(AgentSettings("pioneer_left", control_hz=100.0))
    positions = np.array([[0.0, 0.0, 0.0, -1.5, 0.1, 0.2, 0.3],
                          [0.1, 0.0, 0.0, -1.5, 0.3, 0.2, 0.1]])
    trajectory = schema.Trajectory(0.0, "pioneer_left", 1, "approach", 0.0, 1.0,
                                   list(GROUND_ARM_STATE_NAMES), positions,
                                   np.array([[0.1, 0, 0, 0, 0.2, 0, -0.2]] * 2))
    assert agent.on_trajectory(trajectory)
    agent.on_planner_heartbeat(schema.Heartbeat(0.0, "main", "ok", ""))
    state = schema.RobotState(0.5, "pioneer_left", np.array([0.05, 0.0, 0.0]),
                              np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))
    agent.on_planner_heartbeat(schema.Heartbeat(0.5, "main", "ok", ""))
    step = agent.on_state(state)
    assert step.command.kind == "velocity"
    assert step.arm is not None and step.arm.kind == "arm"
    np.testing.assert_allclose(step.arm.values, [-1.5, 0.2, 0.2, 0.2])  # halfway
    assert step.arm.stamp == pytest.approx(0.5)
    # a ground robot without arm variables gets no arm command
    plain = Agent(AgentSettings("pioneer"))
    plain.on_trajectory(schema.Trajectory(0.0, "pioneer", 1, "P", 0.0, 1.0,
                                          ["x", "y", "heading"], positions[:, :3],
                                          np.zeros((2, 3))))
    plain.on_planner_heartbeat(schema.Heartbeat(0.5, "main", "ok", ""))
    assert plain.on_state(schema.RobotState(0.5, "pioneer", np.zeros(3),
                                            np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3),
                                            np.zeros(3))).arm is None


def test_the_grippers_pinch_the_cloth_on_its_pile_and_lift_it(mission):
    """The sim world of the mission: robots placed at their stance with the arms there (a test
    set-up), the grasp closes by itself, the arms then lift the cloth off the pile."""
    layout, env = mission.layout, mission.environment
    stance, lift = layout.stance(env), layout.lift(env)
    setup = mission.sim_setup()
    options = dict(setup.options)
    options["starts"] = [stance[0:3].tolist(), stance[7:10].tolist()]
    options["arm_joints_rad"] = [stance[3:7].tolist(), stance[10:14].tolist()]
    world = build_world(type(setup)("hang_dry", setup.start_pose, (), options), SimSettings())
    try:
        world.run_for(0.1)
        cloth = world.payloads["cloth"]
        assert sorted(cloth.holder_names.values()) == ["pioneer_left", "pioneer_right"]
        assert cloth.held_length_m == pytest.approx(layout.held_length_m, abs=0.01)
        for i, name in enumerate(("pioneer_left", "pioneer_right")):
            world.robots[name].set_arm_targets(lift[7 * i + 3:7 * i + 7])
        world.run_for(3.0)
        ends = cloth.end_points_m()
        assert np.all(ends[:, 2] > env.pile_height + 0.1)  # lifted with the grippers
        assert cloth.max_held_stretch_m < 0.005
        assert world.contacts() == []  # the cloth lay on its pile: no collision
    finally:
        world.close()


def test_the_mission_plan_repeats_avoid_and_pass_for_the_box_that_appears(mission):
    stack = load_stack("hang-dry")
    timeline = stack.sim_settings["obstacle_timeline"]
    first = [ObstacleObservation(e["t_s"], dict(e["spec"])) for e in timeline if e["t_s"] <= 0]
    later = [ObstacleObservation(e["t_s"], dict(e["spec"])) for e in timeline if e["t_s"] > 0]
    before = mission.plan(first)
    after = mission.plan(first + later)
    assert before.safe and after.safe
    assert before.phase_names == ["approach", "grasp", "avoid", "pass", "stretch", "hang"]
    assert after.phase_names == ["approach", "grasp", "avoid", "pass", "avoid", "pass",
                                 "stretch", "hang"]
    # causal: up to the box's appearance (12 s) the plan is the plan without it
    seen = int(later[0].time_s / after.dt_s)
    for robot in before.robot_positions:
        np.testing.assert_allclose(after.robot_positions[robot][:seen],
                                   before.robot_positions[robot][:seen], atol=1e-12)


def test_pioneer_drivers_get_each_robots_start_as_odometry_origin(mission):
    from stack.launch_drivers import DriverPlan

    plan = DriverPlan.make(load_stack("hang-dry"), "pioneer", fixed_ports=True)
    env = mission.environment
    assert plan.origins == {"pioneer_left": env.start_left, "pioneer_right": env.start_right}
    assert sorted(plan.endpoints) == ["pioneer_left", "pioneer_right"]
    # a start with negative coordinates reaches the agent's parser as the value of --origin
    arguments = plan.agent_arguments("pioneer_right", ["agent", "--driver", "sim"])
    from agents.main import parse_origin

    assert parse_origin(arguments[-1].split("=", 1)[1]) == pytest.approx(env.start_right)
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("--origin")
    assert parser.parse_args(arguments[-1:]).origin.startswith("-")


@pytest.mark.slow
def test_hang_dry_through_every_process(tmp_path):
    code, report, stderr = pdmp("up", "hang-dry", "--headless", "--speed", "max", "--log-dir",
                                str(tmp_path / "logs"), timeout=900.0)
    assert code == 0, (report, stderr[-2000:])
    assert report["success"] is True and report["mission_state"] == "succeeded"
    # the box that appears at 12 s is avoided by a repeated avoid + pass (phases 3 and 4)
    assert report["phases"] == ["approach", "grasp", "avoid", "pass", "avoid", "pass",
                                "stretch", "hang"]
    assert report["collision_free"] is True and report["contacts"] == 0
    cloth = report["cloth"]["cloth"]
    assert cloth["held_by"] == ["pioneer_left", "pioneer_right"]  # pinched in the physics
    assert cloth["max_held_stretch_m"] < 0.005  # never over-stretched (5 mm: the physics' slack)
    assert cloth["on_hanger"] is True
    for robot in ("pioneer_left", "pioneer_right"):
        assert report["max_tracking_error_m"][robot] < GROUND_TRACKING_BOUND_M
    evaluation = report["evaluation"]
    assert evaluation["within_tracking_bound"] is True
    assert evaluation["cloth_on_hanger_model"] is True
    assert report["min_clearance_m"] > 0.0
