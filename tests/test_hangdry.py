"""hang-dry (thesis 6.2): body model, cloth constraint, environment checks, seg-PDMP missions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planner.scenarios import load_scenario
from planner.scenarios.hangdry import HangDry, expected_sequence
from planner.scenarios.hangdry.body import (
    SIDES,
    arm_joints_for,
    arm_points,
    end_effectors,
    gripper_of,
)
from planner.scenarios.hangdry.environment import BoxObstacle
from planner.scenarios.hangdry.geometry import CollisionModel
from planner.scenarios.hangdry.settings import PHASES


@pytest.fixture(scope="module")
def scenario() -> HangDry:
    return load_scenario("hang-dry")


# ---------------------------------------------------------------------------- body model
def test_forward_kinematics_matches_hand_computed_poses(scenario: HangDry):
    body = scenario.layout.body
    # read from the URDF: mount (-0.045, 0, 0.237), shoulder 0.077 up, links 0.13, 0.124, 0.126
    assert body.mount_m == pytest.approx([-0.045, 0.0, 0.237])
    assert body.link_lengths_m == pytest.approx([0.13, 0.124, 0.126])
    delta = scenario.config.robot.arm_mount_offset_m
    # zero pose at the origin: link 2 up, links 3 and 4 forward; the left robot's mount is
    # offset toward its partner, i.e. to its right (-y)
    points = arm_points(np.zeros(7), body, SIDES[0])
    expected = [[-0.045, -delta, 0.237], [-0.045, -delta, 0.314], [-0.045, -delta, 0.444],
                [0.079, -delta, 0.444], [0.205, -delta, 0.444]]
    np.testing.assert_allclose(points, expected, atol=1e-12)
    # base at (1, 2) heading +90 deg, arm yawed +90 deg (pointing to world -x), link 2 tilted
    # forward by 90 deg (horizontal), link 3 turned back by 90 deg (in line with link 2), link 4
    # bent down by 90 deg: the mount at (1 - delta, 2 - 0.045) (right robot: offset to its
    # left, world -x), the arm reaching 0.13 + 0.124 along -x at the shoulder's height, then
    # 0.126 straight down
    q = np.array([1.0, 2.0, math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2])
    gripper = arm_points(q, body, SIDES[1])[-1]
    np.testing.assert_allclose(gripper, [1.0 - delta - 0.254, 2.0 - 0.045, 0.314 - 0.126],
                               atol=1e-12)
    np.testing.assert_allclose(gripper_of(q, body, SIDES[1]), gripper, atol=1e-12)


def test_inverse_kinematics_reaches_its_target_within_the_limits(scenario: HangDry):
    body = scenario.layout.body
    rng = np.random.default_rng(3)
    for _ in range(50):
        side = SIDES[int(rng.integers(2))]
        # a target the arm reaches (some joints inside the limits, link 4's elevation on the
        # IK's grid, elbow up): the IK must find joints that reach it
        posture = rng.uniform([-2.0, -0.2, -1.0], [2.0, 1.0, 0.2])
        elbow = rng.uniform(-1.2, -0.2)
        phi = math.radians(5.0 * rng.integers(-12, 13))
        q = np.array([0.0, 0.0, 0.0, posture[0], posture[1], elbow,
                      -phi - posture[1] - elbow])
        target = arm_points(q, body, side)[-1]
        joints = arm_joints_for(target, body, side, nominal_rad=(0.3, 0.0, 0.6))
        assert np.all(joints >= body.joint_lower_rad) and np.all(joints <= body.joint_upper_rad)
        q = np.array([0.0, 0.0, 0.0, *joints])
        np.testing.assert_allclose(arm_points(q, body, side)[-1], target, atol=1e-9)
    with pytest.raises(ValueError, match="out of the arm's reach"):
        arm_joints_for(np.array([0.6, 0.0, 0.3]), body, 1.0)


def test_the_body_model_is_the_simulated_robot(scenario: HangDry):
    """The planner's forward kinematics against PyBullet's on the simulator's model with the
    arm mounted toward the partner (one source of dimensions: the URDF)."""
    import pybullet as p

    from bus.models import PIONEER_ARM_URDF, mounted_arm_model
    from sim.pioneer import PioneerArm

    body = scenario.layout.body
    rng = np.random.default_rng(5)
    client = p.connect(p.DIRECT)
    try:
        for side in SIDES:
            urdf = mounted_arm_model(PIONEER_ARM_URDF, "arm_joint_1", side * body.mount_offset_m)
            robot = PioneerArm(client, f"robot{side}", [0.3, -0.2], 0.4, urdf_path=urdf)
            for _ in range(5):
                joints = rng.uniform(body.joint_lower_rad * 0.5, body.joint_upper_rad * 0.5)
                for index, angle in zip(robot.arm_joint_indices, joints, strict=True):
                    p.resetJointState(robot.body_id, index, float(angle), physicsClientId=client)
                state = robot.state(0.0)
                q = np.array([*state.position_m[:2], 0.4, *joints])
                np.testing.assert_allclose(gripper_of(q, body, side),
                                           robot.end_effector_position_m(), atol=2e-3)
    finally:
        p.disconnect(physicsClientId=client)


# ---------------------------------------------------------------------------- cloth
def test_the_cloth_constraint_flags_over_stretch_slack_and_the_bar(scenario: HangDry):
    layout = scenario.layout
    env = layout.demonstration_environments()[0]
    model = CollisionModel(layout, env)
    carry = layout.carry(2.0, 0.0)
    held = np.full(1, PHASES.index("avoid"))
    clearance = model.evaluate(carry[None], held)
    distance = np.linalg.norm(np.diff(end_effectors(carry, layout.body), axis=0))
    assert clearance.max_stretch_m == pytest.approx(distance - layout.held_length_m)
    assert clearance.max_stretch_m < 0.0 and clearance.min_slack_m > 0.0
    wide = carry.copy()  # the bases 0.3 m further apart: the cloth would have to stretch
    wide[1] += 0.15
    wide[8] -= 0.15
    assert model.evaluate(wide[None], held).max_stretch_m == pytest.approx(
        distance + 0.3 - layout.held_length_m)
    assert model.evaluate(wide[None], held).max_stretch_m > 0.0
    narrow = carry.copy()
    narrow[1] -= 0.25
    narrow[8] += 0.25
    assert model.evaluate(narrow[None], held).min_slack_m < 0.0
    # not held before the grasp: no length check at all
    assert math.isnan(model.evaluate(carry[None], np.zeros(1, dtype=int)).stretch_m[0])
    # forced over the bar: grippers lowered on both sides far from it need more than the cloth
    hang = layout.hang(env)
    ok = model.evaluate(hang[None], np.full(1, PHASES.index("hang")))
    assert ok.max_stretch_m < 0.0 and ok.min_clearance_m > 0.0
    apart = hang.copy()
    apart[0] += 0.3  # the left robot (behind the bar) backs off by 0.3 m
    assert model.evaluate(apart[None], np.full(1, PHASES.index("hang"))).max_stretch_m > 0.0


# ---------------------------------------------------------------------------- environments
def _env_json(scenario: HangDry) -> dict:
    return scenario.env_to_json(scenario.layout.demonstration_environments()[3])


@pytest.mark.parametrize("edit, field", [
    (lambda e: e["pile"].update(height=float("nan")),
     r"pile\.height: must be a finite number, got nan"),
    (lambda e: e["pile"].update(height=0.7), r"pile\.height: 0\.7 m is out of the arms' reach"),
    (lambda e: e["hanger"].update(height=0.45), r"hanger\.height: 0\.45 m is too high"),
    (lambda e: e["hanger"].update(center=[e["obstacles"][0]["center"][0] + 2.0, 0.0]),
     r"hanger\.center: the hanger is unreachable"),
    (lambda e: e["obstacles"][0].update(center=[0.6, 0.0]),
     r"obstacles\[0\]\.center: the box stands on the pile"),
    (lambda e: e["obstacles"].append({"center": [e["hanger"]["center"][0], 0.1],
                                      "half_size": [0.2, 0.2, 0.4]}),
     r"obstacles\[1\]\.center: the box stands on the hanger"),
    (lambda e: e["obstacles"][0].update(half_size=[0.1, -0.2, 0.3]),
     r"obstacles\[0\]\.half_size\[1\]: must be > 0"),
    (lambda e: e["starts"].update(left=[0.0, 0.2, 0.0]),
     r"starts\.left: the robot starts on the pile"),
    (lambda e: e.update(shelf=1), r"environment\.shelf: unknown field"),
])
def test_bad_environments_are_refused_naming_the_field(scenario: HangDry, edit, field):
    env = _env_json(scenario)
    edit(env)
    with pytest.raises(ValueError, match=field):
        scenario.parse_environments(json.loads(json.dumps(env)))


def test_environments_round_trip_and_the_family_is_valid(scenario: HangDry):
    env = scenario.layout.demonstration_environments()[5]
    assert scenario.parse_environments(scenario.env_to_json(env))[0] == env
    rng = np.random.default_rng(0)
    envs = scenario.sample_environments(40, rng)
    assert [len(e.obstacles) for e in envs[:8]] == [0, 1, 2, 3, 0, 1, 2, 3]
    for env in envs:
        scenario.layout.check(env)
    # obstacles given in any order are met by their near face
    shuffled = env.with_obstacles(tuple(reversed(envs[3].obstacles)))
    assert [b.near_x for b in shuffled.obstacles] == sorted(b.near_x for b in shuffled.obstacles)
    assert isinstance(shuffled.obstacles[0], BoxObstacle)


# ---------------------------------------------------------------------------- seg-PDMP
@pytest.fixture(scope="module")
def demos(scenario: HangDry):
    return scenario.demonstration_set(None, progress=False)


@pytest.fixture(scope="module")
def seg(scenario: HangDry, demos):
    return scenario.learn_planner(demos)


def test_twenty_demonstrations_give_the_thesis_phase_counts(scenario: HangDry, demos, seg):
    assert len(demos) == 20
    assert scenario.distinct_settings(demos) == {"approach": 16, "grasp": 2, "avoid": 20,
                                                 "pass": 20, "stretch": 4, "hang": 4}
    assert {name: model.pdmp.n_demos for name, model in seg.phases.items()} == {
        "approach": 16, "grasp": 2, "avoid": 20, "pass": 20, "stretch": 4, "hang": 4}
    # every demonstration keeps clear of everything and never over-stretches the cloth
    for env, times, positions, labels in zip(demos.envs, demos.times, demos.positions,
                                             demos.labels, strict=True):
        from pdmp._segmented import labels_from_runs

        phase = np.array([PHASES.index(label) for label in labels_from_runs(labels,
                                                                            len(times))])
        clearance = CollisionModel(scenario.layout, env).evaluate(positions, phase)
        assert clearance.min_clearance_m > 0.0
        assert clearance.max_stretch_m <= scenario.config.validation.stretch_tolerance_m


@pytest.mark.numerics  # decisions and plans must not hang on round-off
def test_two_obstacles_run_avoid_and_pass_twice(scenario: HangDry, seg):
    rng = np.random.default_rng(21)
    env = scenario.sample_environments(1, rng, 2)[0]
    mission = scenario.online(seg).plan(env)
    assert mission.completed, mission.reason
    assert [PHASES.index(p) + 1 for p in mission.sequence] == [1, 2, 3, 4, 3, 4, 5, 6]
    assert mission.sequence == expected_sequence(2)
    report = scenario.mission_report(env, mission)
    assert report["success"], report
    # continuity: each phase starts where the previous one ended
    for before, after in zip(mission.phases[:-1], mission.phases[1:], strict=True):
        np.testing.assert_allclose(after.positions[0], before.positions[-1], atol=1e-12)
        assert after.times[0] == pytest.approx(before.times[-1], abs=1e-12)


def test_an_obstacle_that_appears_makes_the_avoid_phases_run_again(scenario: HangDry, seg):
    rng = np.random.default_rng(8)
    env = scenario.sample_environments(1, rng, 2)[0]
    online = scenario.online(seg)
    first_only = online.plan(env.with_obstacles(env.obstacles[1:]))
    # the first box is sensed only once the team has left the pile
    grasp_end = [p for p in first_only.phases if p.phase == "grasp"][0].times[-1]
    seen_late = online.plan(env, appear_at={0: float(grasp_end) - 1.0})
    assert first_only.sequence == expected_sequence(1)
    assert seen_late.sequence == expected_sequence(2)
    assert seen_late.completed
    # what was decided before the box was sensed is unchanged
    for a, b in zip(first_only.phases[:2], seen_late.phases[:2], strict=True):
        np.testing.assert_allclose(a.positions, b.positions, atol=1e-12)


@pytest.mark.numerics  # decisions and plans must not hang on round-off
def test_fifty_held_out_missions_with_zero_to_three_obstacles(scenario: HangDry, seg):
    report, planned = scenario.validate_missions(seg, 50, seed=7, progress=False)
    assert report["success_rate"] == 1.0, report["failures"][:3]
    assert report["phase_order_rate"] == 1.0
    assert report["min_clearance_m"] >= 0.0
    assert report["max_cloth_stretch_m"] <= scenario.config.validation.stretch_tolerance_m
    assert set(report["phase_sequences"]) == {"1,2,5,6", "1,2,3,4,5,6", "1,2,3,4,3,4,5,6",
                                              "1,2,3,4,3,4,3,4,5,6"}
    assert sum(report["phase_sequences"].values()) == 50
    assert report["learned_plan_rate"] >= 0.9
    for env, mission in planned:
        assert mission.sequence == expected_sequence(len(env.obstacles))


def test_a_model_file_round_trips(scenario: HangDry, seg, tmp_path):
    path = scenario.save_planner(tmp_path / "hang-dry.npz", seg)
    loaded = scenario.load_planner(path)
    env = scenario.sample_environments(1, np.random.default_rng(2), 1)[0]
    a = scenario.online(seg).plan(env)
    b = scenario.online(loaded).plan(env)
    assert a.sequence == b.sequence
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-9)


def test_the_committed_demonstration_set_matches_the_current_settings():
    """A stale key would silently re-optimize all 20 demonstrations (minutes of IPOPT)."""
    from planner.scenarios import load_scenario
    from planner.scenarios.hangdry.demos import committed_dir, load_set, settings_hash

    scenario = load_scenario("hang-dry")
    key, _ = settings_hash(scenario.layout, scenario.urdf_paths)
    assert load_set(committed_dir(), key) is not None, (
        f"no committed set for key {key[:16]} in {committed_dir()}: regenerate with "
        "`pdmp demos hang-dry` and copy it into the package's data/ folder")
