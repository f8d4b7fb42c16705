"""Aerial-transport demonstrations: OMPL plans, timing, labels, and the demonstration cache."""

from __future__ import annotations

import dataclasses
import math
import shutil
import tomllib

import numpy as np
import pytest

from pdmp._config import configs_dir
from planner.scenarios.aerial.demos import (
    AVOIDANCE_CASES,
    avoidance_label,
    cache_paths,
    committed_cache_dir,
    demo_cases,
    demo_settings_hash,
    generate_demonstrations,
    load_demonstrations,
    split_label,
    time_parameterize,
)
from planner.scenarios.aerial.environment import obstacles_of
from planner.scenarios.aerial.geometry import clearance
from planner.scenarios.aerial.planning import EnvelopeChecker, plan_path, plan_with_ompl
from planner.scenarios.aerial.settings import (
    AerialGeometry,
    AerialSettings,
    DemoSettings,
    PlanningBounds,
    load_settings,
)

SIMPLE = {"start": [-3.0, 0.0, 1.0, 0.0], "goal": [3.0, 0.0, 1.0, 0.0],
          "obstacles": [{"box": {"center": [0.0, 0.0, 0.5], "half_size": [0.3, 1.5, 0.5]}}]}
SIDE = {"start": [-3.0, 0.0, 1.0, 0.0], "goal": [3.0, 0.0, 1.0, 0.0],
        "obstacles": [{"box": {"center": [0.0, -0.725, 0.95], "half_size": [0.25, 0.875, 0.95]}}]}


@pytest.fixture(scope="module")
def settings() -> AerialSettings:
    path = configs_dir() / "aerial-transport.toml"
    with path.open("rb") as stream:
        return load_settings(tomllib.load(stream), str(path))


@pytest.fixture(scope="module")
def committed(settings):
    demos = load_demonstrations(settings, committed_cache_dir())
    assert demos is not None, "the committed demonstration cache does not match the config"
    return demos


def test_config_sections_load_and_errors_name_the_field(settings):
    assert settings == AerialSettings()  # the config spells out the defaults
    with pytest.raises(ValueError, match=r"demonstrations.budget_s: must be > 0, got -1.0"):
        load_settings({"demonstrations": {"budget_s": -1.0}})
    with pytest.raises(ValueError, match="unknown field 'geometry.sphere_radius'"):
        load_settings({"geometry": {"sphere_radius": 0.3}})
    with pytest.raises(ValueError, match="demonstrations.planner'?: expected one of"):
        load_settings({"demonstrations": {"planner": "RRT"}})
    with pytest.raises(ValueError, match=r"bounds.z_m: must be \[low, high\] with low < high, "
                                         r"got \[3.0, 0.3\]"):
        load_settings({"bounds": {"z_m": [3.0, 0.3]}})
    with pytest.raises(ValueError, match="geometry.arm_nominal_joints_rad: must sum to pi/2"):
        load_settings({"geometry": {"arm_nominal_joints_rad": [0.6, 0.6]}})
    with pytest.raises(ValueError, match=r"environment_family.endpoint_y_m: must lie inside "
                                         r"bounds.y_m .*, got \[-4.0, 1.0\]"):
        load_settings({"environment_family": {"endpoint_y_m": [-4.0, 1.0]}})
    # other tables of the scenario config are not this loader's business
    assert load_settings({"primitive": {"n_kernels": 3}}) == AerialSettings()


def test_one_real_ompl_plan_is_collision_free_and_short():
    geometry, bounds = AerialGeometry(), PlanningBounds()
    plan = plan_path(SIMPLE, "InformedRRTstar", 1.0, geometry, bounds, margin_m=0.05,
                     resolution_m=0.02)
    assert plan["solved"] and plan["valid"]
    poses = plan["poses"]
    np.testing.assert_allclose(poses[0], SIMPLE["start"])
    np.testing.assert_allclose(poses[-1], SIMPLE["goal"])
    checker = EnvelopeChecker(obstacles_of(SIMPLE), geometry, 0.05, 0.02)
    for pose_a, pose_b in zip(poses[:-1], poses[1:], strict=True):
        assert np.min(checker.clearance(checker.motion_poses(pose_a, pose_b))) >= 0.05
    # straight line 6 m; the climb over the 1 m box is about 6.1 m; going around it or climbing
    # to the ceiling would be over 7 m
    assert 6.0 < plan["cost"] < 6.6
    assert plan["cost"] <= plan["raw_cost"] + 1e-9
    assert plan["length_m"] <= plan["cost"] + 1e-9


def test_baseline_runner_records_the_best_path_over_time():
    result = plan_with_ompl(SIMPLE, "RRTstar", 1.0, checkpoints_s=(0.3, 1.0, 5.0))
    assert result["solved"]
    assert 0.0 < result["time_to_first_s"] < 1.0
    costs = result["best_cost"]
    assert not math.isnan(costs[1]) and math.isnan(costs[2])  # 5 s is past the budget
    if not math.isnan(costs[0]):
        assert costs[1] <= costs[0] + 1e-12
    assert result["final_cost"] <= result["first_cost"] + 1e-12
    assert 6.0 < result["final_length_m"] <= result["first_length_m"] + 1e-9
    recorded = [entry[1] for entry in result["history"]]
    assert all(b <= a + 1e-12 for a, b in zip(recorded, recorded[1:], strict=False))
    with pytest.raises(ValueError, match="planner_name"):
        plan_with_ompl(SIMPLE, "AORRTC", 1.0)


def test_time_parameterization_of_a_straight_path():
    demo = DemoSettings()
    geometry = AerialGeometry()
    path = np.array([[-3.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 0.0], [3.0, 0.0, 1.0, 0.0]])
    trajectory = time_parameterize(path, demo, geometry)
    # S = 6 m: the speed limit decides, T = 1.875 S / v_max
    assert trajectory.duration == pytest.approx(1.875 * 6.0)
    times, states = trajectory.times, trajectory.states
    assert times[0] == 0.0 and times[-1] == pytest.approx(trajectory.duration)
    assert np.all(np.diff(times) <= demo.sample_dt_s + 1e-12)
    np.testing.assert_allclose(states[0, :4], path[0])
    np.testing.assert_allclose(states[-1, :4], path[-1])
    np.testing.assert_allclose(states[:, 1:4], 0.0 * states[:, 1:4] + [0.0, 1.0, 0.0], atol=1e-9)
    speed = np.gradient(states[:, 0], times)
    assert abs(speed[0]) < 1e-3 and abs(speed[-1]) < 1e-3
    assert np.max(speed) == pytest.approx(1.0, abs=1e-3)
    # the shoulders absorb the flatness tilt atan(a_x / g)
    acceleration = np.gradient(speed, times)
    tilt = np.arctan2(acceleration, geometry.gravity_m_s2)
    eta1, eta2 = geometry.arm_nominal_joints_rad
    np.testing.assert_allclose(states[5:-5, 4] - eta1, tilt[5:-5], atol=2e-4)
    np.testing.assert_allclose(states[:, 6], 2 * eta1 - states[:, 4], atol=1e-12)
    np.testing.assert_allclose(states[:, 5], eta2)


def test_smoothing_keeps_clearance_and_ends():
    demo, geometry = DemoSettings(), AerialGeometry()
    (box,) = obstacles_of(SIDE)
    # a polyline hugging the box at the planning margin: sideways while the bar (reach 1.1 m
    # along x) is still clear of the box, along its edge, then back; its corners are sharp
    lateral = box.upper[1] + geometry.sphere_radius_m + demo.plan_margin_m + 1e-3
    reach = geometry.reach_m + demo.plan_margin_m + 1e-3
    path = np.array([SIDE["start"], [box.lower[0] - reach, lateral, 1.0, 0.0],
                     [box.upper[0] + reach, lateral, 1.0, 0.0], SIDE["goal"]])
    checker = EnvelopeChecker([box], geometry, demo.plan_margin_m, demo.motion_resolution_m)
    assert all(checker.motion_valid(a, b) for a, b in zip(path[:-1], path[1:], strict=True))
    trajectory = time_parameterize(path, demo, geometry, [box])
    assert 0.0 < trajectory.smoothing_sigma_m <= demo.smoothing_sigma_m
    assert trajectory.min_clearance_m >= demo.trajectory_margin_m
    assert np.min(clearance(trajectory.states, [box])) >= demo.trajectory_margin_m
    np.testing.assert_allclose(trajectory.states[[0, -1], :4], path[[0, -1]])
    # the corners are rounded: the smooth path is shorter than the polyline
    polyline = np.sum(np.linalg.norm(np.diff(path[:, :3], axis=0), axis=1))
    smooth = np.sum(np.linalg.norm(np.diff(trajectory.states[:, :3], axis=0), axis=1))
    assert smooth < polyline - 1e-3


def test_avoidance_labels_of_synthetic_paths():
    x = np.linspace(-3.0, 3.0, 61)
    bump = np.exp(-(x / 0.8) ** 2)

    def path(y=0.0, z=1.0, yaw=0.0):
        return np.column_stack([x, y * bump, 1.0 + (z - 1.0) * bump, yaw * x / 3.0])

    assert avoidance_label(path(y=0.7), SIDE, 0.5) == "left-noyaw"
    assert avoidance_label(path(y=-2.3), SIDE, 0.5) == "right-noyaw"
    assert avoidance_label(path(z=2.4), SIDE, 0.5) == "over-noyaw"
    assert avoidance_label(path(y=0.7, yaw=0.5), SIDE, 0.5) == "left-yaw"
    assert avoidance_label(path(z=2.4, yaw=-0.3), SIDE, 0.5) == "over-yaw"
    assert split_label("right-yaw") == ("right", True)
    with pytest.raises(ValueError, match="label"):
        split_label("right")


def test_the_designed_environments_cover_table_3_2(settings):
    cases = demo_cases(settings)
    assert len(cases) == 24
    labels = [label for _, label in cases]
    assert sorted(set(labels)) == sorted(AVOIDANCE_CASES)
    assert all(labels.count(case) == 4 for case in AVOIDANCE_CASES)
    assert len({str(env) for env, _ in cases}) == 24  # all different


def test_committed_demonstrations_cover_the_six_cases(committed, settings):
    assert len(committed) == 24
    assert committed.labels == committed.intended_labels  # the planner produced the design
    assert all(committed.labels.count(case) == 4 for case in AVOIDANCE_CASES)
    geometry = settings.geometry
    eta1, eta2 = geometry.arm_nominal_joints_rad
    for env, times, states, info in zip(committed.env, committed.times, committed.states,
                                        committed.info, strict=True):
        assert states.shape == (times.shape[0], 7)
        assert times[0] == 0.0 and np.all(np.diff(times) > 0)
        np.testing.assert_allclose(states[0, :4], env["start"], atol=1e-12)
        np.testing.assert_allclose(states[-1, :4], env["goal"], atol=1e-12)
        velocity = np.diff(states[:, :4], axis=0) / np.diff(times)[:, None]
        assert np.max(np.abs(velocity[[0, -1]])) < 1e-3  # at rest at both ends
        gaps = clearance(states, obstacles_of(env), geometry)
        assert np.min(gaps) >= settings.demonstrations.trajectory_margin_m - 1e-9
        assert info["min_clearance_m"] >= settings.demonstrations.trajectory_margin_m
        assert info["planner"] == settings.demonstrations.planner
        np.testing.assert_allclose(states[:, 4] + states[:, 6], 2 * eta1, atol=1e-12)
        np.testing.assert_allclose(states[:, 5], eta2, atol=1e-12)
    assert committed.features().shape == (24, 8)


def test_the_avoidance_direction_is_learnable_from_the_features(committed):
    # leave-one-out nearest neighbour on standardized features recovers every direction
    r = committed.features()
    r = (r - r.mean(axis=0)) / np.where(r.std(axis=0) > 0, r.std(axis=0), 1.0)
    directions = [split_label(label)[0] for label in committed.labels]
    for m in range(len(r)):
        distance = np.linalg.norm(r - r[m], axis=1)
        distance[m] = np.inf
        assert directions[int(np.argmin(distance))] == directions[m]


def test_the_cache_key_follows_the_settings(settings):
    key = demo_settings_hash(settings)
    demo = settings.demonstrations
    changed = [
        dataclasses.replace(settings, demonstrations=dataclasses.replace(demo, budget_s=11.0)),
        dataclasses.replace(settings, demonstrations=dataclasses.replace(demo, planner="BITstar")),
        dataclasses.replace(settings, demonstrations=dataclasses.replace(
            demo, rule_over_tops_m=(0.9, 1.2))),
        dataclasses.replace(settings, geometry=dataclasses.replace(settings.geometry,
                                                                   sphere_radius_m=0.3)),
        dataclasses.replace(settings, bounds=dataclasses.replace(settings.bounds, z_m=(0.4, 3.0))),
    ]
    keys = {demo_settings_hash(s) for s in changed}
    assert key not in keys and len(keys) == len(changed)
    same = dataclasses.replace(settings, demonstrations=dataclasses.replace(demo, n_workers=7))
    assert demo_settings_hash(same) == key


def test_a_cache_made_with_other_settings_is_not_reused(settings, tmp_path):
    for path in cache_paths(committed_cache_dir(), demo_settings_hash(settings)):
        shutil.copy(path, tmp_path / path.name)
    assert load_demonstrations(settings, tmp_path) is not None
    other = dataclasses.replace(settings, demonstrations=dataclasses.replace(
        settings.demonstrations, budget_s=9.0))
    assert load_demonstrations(other, tmp_path) is None
    # a tampered header is rejected too
    _, header = cache_paths(tmp_path, demo_settings_hash(settings))
    header.write_text(header.read_text().replace('"budget_s": 10.0', '"budget_s": 12.0'))
    assert load_demonstrations(settings, tmp_path) is None


def test_generation_plans_in_workers_and_caches(tmp_path):
    demo = DemoSettings(environment_rule="explicit", environments=(SIDE,), budget_s=0.5,
                        simplify_budget_s=0.2, n_workers=1)
    settings = AerialSettings(demonstrations=demo)
    made = generate_demonstrations(settings, tmp_path, progress=False)
    assert len(made) == 1 and made.intended_labels is None
    assert made.labels[0].split("-")[0] in ("left", "right", "over")
    assert all(path.exists() for path in cache_paths(tmp_path, made.settings_hash))
    np.testing.assert_allclose(made.states[0][0, :4], SIDE["start"])
    assert np.min(clearance(made.states[0], obstacles_of(SIDE))) >= demo.trajectory_margin_m
    again = generate_demonstrations(settings, tmp_path, progress=False)  # from the cache
    np.testing.assert_array_equal(again.states[0], made.states[0])
    assert again.labels == made.labels and again.info == made.info
