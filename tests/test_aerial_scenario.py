"""The aerial-transport scenario: config, per-class primitives, the class decision, the collision
model, model files, the time-reversed fallback, CSV columns and the ``pdmp demos`` command."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest

from pdmp._classified import ClassifiedPrimitive
from pdmp._config import ConfigError, configs_dir, from_dict, load_toml
from pdmp._model_io import load_model, save_model
from pdmp._primitive import learn_primitive
from pdmp._rollout import ClosedForm
from planner.scenarios import load_scenario
from planner.scenarios.aerial.collision import swept_clearance, swept_clearance_margin
from planner.scenarios.aerial.config import AerialConfig
from planner.scenarios.aerial.geometry import Box, body_positions
from planner.scenarios.aerial.mirror import mirror_environment, mirror_states, reverse_trajectory
from planner.workflow import write_trajectory_csv
from stack.cli import main as pdmp_main

CENTRED = {"start": [-3.0, 0.0, 1.0, 0.0], "goal": [3.0, 0.0, 1.0, 0.0],
           "obstacles": [{"box": {"center": [0.0, 0.0, 0.95], "half_size": [0.25, 0.6, 0.95]}}]}
# a wide box just before the goal: nearer the goal than any demonstrated obstacle
NEAR_GOAL = {"start": [-3.0, 0.0, 1.0, 0.0], "goal": [3.0, 0.0, 1.0, 0.0],
             "obstacles": [{"box": {"center": [1.45, 0.0, 0.75],
                                    "half_size": [0.25, 1.15, 0.75]}}]}


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("aerial-transport")


@pytest.fixture(scope="module")
def demos(scenario):
    return scenario.demonstrations(None, progress=False)  # the committed set, never re-planned


@pytest.fixture(scope="module")
def primitive(scenario, demos):
    return scenario.learn_planner(demos)


def test_config_loads_and_errors_name_the_field(scenario, tmp_path):
    config = scenario.config
    assert config.scenario == "aerial-transport" and config.primitive.n_steps == 1001
    assert scenario.state_names == ("x_o", "y_o", "z_o", "psi_o", "eta11", "eta12", "eta21")
    assert len(scenario.env_param_names) == 8
    with pytest.raises(ConfigError, match="classes.scales: must contain 1.0"):
        from_dict(AerialConfig, {"scenario": "aerial-transport", "classes": {"scales": [0.5, 2.0]}})
    with pytest.raises(ConfigError, match="classes.scaled_states\\[0\\]: unknown state 'yaw'"):
        from_dict(AerialConfig, {"scenario": "aerial-transport",
                                 "classes": {"scaled_states": ["yaw"]}})
    with pytest.raises(ConfigError, match="scenario: expected 'aerial-transport'"):
        from_dict(AerialConfig, {"scenario": "hurdle-2d"})
    with pytest.raises(ConfigError,
                       match="classes.replan_join_side_states\\[1\\]: unknown state 'y'"):
        from_dict(AerialConfig, {"scenario": "aerial-transport",
                                 "classes": {"replan_join_side_states": ["x_o", "y"]}})
    with pytest.raises(ConfigError, match="classes.replan_join_delay_s"):
        from_dict(AerialConfig, {"scenario": "aerial-transport",
                                 "classes": {"replan_join_delay_s": -1.0}})
    with pytest.raises(ConfigError, match="cylinder.radius_m|radius: must be > 0"):
        from_dict(AerialConfig, {"scenario": "aerial-transport", "cylinder": {"radius_m": -1.0}})
    with pytest.raises(ConfigError, match="primitive.gp_mean"):
        from_dict(AerialConfig, {"scenario": "aerial-transport",
                                 "primitive": {"gp_mean": "quadratic"}})
    with pytest.raises(ConfigError, match="primitive.gp_noise: must be in \\[0, 1\\]"):
        from_dict(AerialConfig, {"scenario": "aerial-transport", "primitive": {"gp_noise": 2.0}})
    broken = tmp_path / "broken.toml"
    broken.write_text((configs_dir() / "aerial-transport.toml").read_text()
                      .replace("accept_margin_m = 0.02", "accept_margin_m = -0.02"))
    with pytest.raises(ConfigError, match="broken.toml: classes.accept_margin_m: must be >= 0"):
        load_toml(AerialConfig, broken)


def test_one_primitive_per_class_reproduces_its_demonstrations(scenario, demos, primitive):
    assert isinstance(primitive, ClassifiedPrimitive)
    assert primitive.labels == ("over", "left", "right")
    assert all(p.pdmp.n_demos == 8 for p in primitive.primitives.values())
    for env, times, states, label in zip(demos.envs, demos.times, demos.positions, demos.labels,
                                         strict=True):
        member = primitive.primitives[scenario.class_of(label)]
        q0, goal = scenario.start_goal(env)
        np.testing.assert_allclose(q0, states[0], atol=1e-12)
        plan = member.plan(scenario.features(env), q0, goal)
        assert plan.duration_s == pytest.approx(times[-1], rel=1e-5)  # GP interpolates
        phase = np.linspace(0.0, 1.0, plan.positions.shape[0])
        reference = np.column_stack([np.interp(phase, times / times[-1], states[:, n])
                                     for n in range(4)])
        assert np.max(np.abs(plan.positions[:, :4] - reference)) < 0.03
    # the nearest-centroid classifier puts every training environment in its own class
    for env, label in zip(demos.envs, demos.labels, strict=True):
        assert primitive.class_order(scenario.features(env))[0] == scenario.class_of(label)


def test_the_class_decision_never_blends(scenario, demos, primitive):
    """A box across the line: left and right (and over) demonstrations all exist nearby."""
    (env,) = scenario.parse_environments(CENTRED)
    obstacles, geometry = scenario.obstacles(env), scenario.geometry
    q0, goal = scenario.start_goal(env)
    # one regression over all 24 demonstrations drives into the box
    features = np.array([scenario.features(e) for e in demos.envs])
    blended = learn_primitive(demos.times, demos.positions, features,
                              **scenario.primitive_settings())
    assert swept_clearance(blended.plan(scenario.features(env), q0, goal).positions,
                           obstacles, geometry) < -0.3
    result = scenario.plan_with(primitive, env)
    assert result.accepted and result.variant == ""
    assert swept_clearance(result.positions, obstacles, geometry) >= 0.02 - 1e-9
    # the motion is exactly one class's closed form with one style of that class's length
    member = primitive.primitives[result.class_label]
    assert result.style.shape == (member.pdmp.n_styles,)
    end = (1.0 + primitive.settle_fraction) * result.duration_s
    closed = ClosedForm(member.pdmp, result.duration_s, member.n_steps, 0.0, end)
    np.testing.assert_allclose(result.positions, closed.positions(result.style, q0, goal),
                               atol=1e-9)
    np.testing.assert_allclose(result.velocities, closed.velocities(result.style, q0, goal),
                               atol=1e-9)
    np.testing.assert_allclose(result.times, closed.times, atol=1e-9)


def test_classifier_decision_takes_the_nearest_class_first(scenario, demos, primitive):
    classifier = dataclasses.replace(scenario.config.classes, decision="classifier")
    config = dataclasses.replace(scenario.config, classes=classifier)
    other = type(scenario)(config, scenario.config_path)
    decided = other.learn_planner(demos)
    env = demos.envs[9]  # a left demonstration's environment
    result = other.plan_with(decided, env)
    assert result.class_label == "left" and result.accepted
    # without an acceptance check: the nearest class at its regression style
    q0, goal = scenario.start_goal(env)
    plain = decided.plan(scenario.features(env), q0, goal)
    assert plain.class_label == "left" and plain.scale == 1.0 and plain.n_checked == 0


def test_swept_margin_has_the_sign_of_the_exact_clearance(scenario):
    geometry = scenario.geometry
    box = Box((0.0, 0.0, 1.0), (0.3, 0.5, 0.4))
    rng = np.random.default_rng(4)
    rejected = 0
    for _ in range(60):
        offset = rng.uniform([-2.5, -2.0, -0.5], [2.5, 2.0, 2.0])
        x = np.linspace(-3.0, 3.0, 301)
        bump = np.exp(-(x / 1.0) ** 2)
        path = np.column_stack([x, offset[0] * bump + offset[1] * (1 - bump),
                                1.0 + offset[2] * bump, 0.6 * np.sin(x), np.zeros((301, 3))])
        exact = swept_clearance(path, [box], geometry)
        fast = swept_clearance_margin(path, [box], geometry, 0.02)
        assert (fast >= 0.0) == (exact >= 0.02)
        # accepted: a lower bound of the true margin; rejected: an upper bound (both below 0)
        if fast >= 0.0:
            assert fast <= exact - 0.02 + 1e-9
        else:
            assert fast >= exact - 0.02 - 1e-9
            rejected += 1
    assert 10 < rejected < 50, rejected  # both outcomes were exercised


def test_model_file_round_trip_keeps_every_class(scenario, primitive, tmp_path):
    path = save_model(tmp_path / "aerial.npz", primitive, scenario.name, scenario.config_hash,
                      list(scenario.state_names), list(scenario.env_param_names))
    loaded, meta = load_model(path, scenario.name, scenario.config_hash)
    assert isinstance(loaded, ClassifiedPrimitive) and meta["classified"]["labels"] == list(
        primitive.labels)
    assert loaded.timing_dims == primitive.timing_dims
    np.testing.assert_array_equal(loaded.scales, primitive.scales)
    (env,) = scenario.parse_environments(CENTRED)
    a, b = scenario.plan_with(primitive, env), scenario.plan_with(loaded, env)
    assert (a.class_label, a.scale, a.timing_scale) == (b.class_label, b.scale, b.timing_scale)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_mirror_and_reverse_are_exact(scenario):
    rng = np.random.default_rng(2)
    states = rng.normal(size=(50, 7))
    np.testing.assert_array_equal(mirror_states(mirror_states(states)), states)
    mirrored = mirror_environment(NEAR_GOAL)
    assert mirrored["start"] == [-3.0, 0.0, 1.0, -0.0]
    assert mirrored["obstacles"][0]["box"]["center"] == [-1.45, 0.0, 0.75]
    start = np.array([-3.0, 0.1, 1.0, 0.2, 0.6, 0.97, 0.6])
    path = start + 0.01 + np.cumsum(rng.normal(scale=0.01, size=(200, 7)), axis=0)
    reversed_path, rate = reverse_trajectory(path, start, 40)
    plain = mirror_states(path[::-1])
    np.testing.assert_allclose(reversed_path[0], start, atol=1e-12)
    # the blend cancels the first step's displacement rate: the motion starts at rest
    np.testing.assert_allclose((plain[1] - plain[0]) + rate[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(reversed_path[40:], plain[40:], atol=1e-12)
    np.testing.assert_allclose(rate[40:], 0.0)


def test_an_obstacle_near_the_goal_is_passed_by_the_reversed_motion(scenario, primitive):
    (env,) = scenario.parse_environments(NEAR_GOAL)
    forward = primitive.plan(scenario.features(env), *scenario.start_goal(env),
                             margin=scenario.acceptance(env))
    assert not forward.accepted  # no forward motion of any class clears it
    result = scenario.plan_with(primitive, env)
    assert result.accepted and result.variant == "reversed"
    evaluation = scenario.evaluate(env, result.positions)
    assert evaluation.success and evaluation.clearance_m >= 0.02 - 1e-9
    q0, goal = scenario.start_goal(env)
    np.testing.assert_allclose(result.positions[0], q0, atol=1e-12)
    np.testing.assert_allclose(result.velocities[0], 0.0, atol=1e-9)
    assert evaluation.goal_error_m < 0.05
    # smooth: no step much larger than its neighbours
    steps = np.linalg.norm(np.diff(result.positions[:, :3], axis=0), axis=1)
    assert np.max(np.abs(np.diff(steps))) < 0.1 * np.max(steps)


def test_trajectory_csv_has_the_body_columns(scenario, primitive, tmp_path):
    (env,) = scenario.parse_environments(CENTRED)
    result = scenario.plan_with(primitive, env)
    columns = scenario.trajectory_columns(result.positions)
    assert list(columns) == [f"body{i}_{a}" for i in (1, 2) for a in "xyz"]
    bodies = body_positions(result.positions, scenario.geometry)
    np.testing.assert_allclose(columns["body2_y"], bodies[:, 1, 1])
    path = write_trajectory_csv(tmp_path / "plan.csv", result.times, result.positions,
                                scenario.state_names, columns)
    with path.open() as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ["t", "x_o", "y_o", "z_o", "psi_o", "eta11", "eta12", "eta21",
                       "body1_x", "body1_y", "body1_z", "body2_x", "body2_y", "body2_z"]
    assert len(rows) == 1 + result.times.shape[0]
    assert float(rows[-1][0]) == pytest.approx(result.times[-1], rel=1e-8)


def test_demos_command_reports_the_committed_set(tmp_path, capsys):
    code = pdmp_main(["demos", "aerial-transport", "--cache-dir", str(tmp_path), "--json"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and report["demos"] == 24 and report["source"] == "committed"
    assert report["labels_as_designed"] is True
    assert report["labels"] == {case: 4 for case in ("left-noyaw", "left-yaw", "over-noyaw",
                                                     "over-yaw", "right-noyaw", "right-yaw")}


def test_plan_command_writes_body_columns(tmp_path, capsys):
    envs = tmp_path / "envs.json"
    envs.write_text(json.dumps([CENTRED, NEAR_GOAL]))
    code = pdmp_main(["plan", "aerial-transport", "--env", str(envs), "--out",
                      str(tmp_path / "plans"), "--json"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and len(report["plans"]) == 2
    assert all(row["success"] and row["collision_free"] for row in report["plans"])
    with open(report["plans"][0]["csv"]) as stream:
        assert next(csv.reader(stream))[-1] == "body2_z"
