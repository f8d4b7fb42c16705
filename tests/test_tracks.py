"""tracks (thesis 5.5): courses, the vehicle-model demonstrations, seg-PDMP against PDMP."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from pdmp._config import ConfigError, configs_dir, from_dict, load_toml
from pdmp._primitive import PlanResult
from pdmp._segmented import (
    SegmentationError,
    SegModelError,
    labels_from_runs,
    max_steps,
    segment_demonstration,
    switch_jumps,
)
from planner.scenarios import load_scenario
from planner.scenarios.tracks import (
    CoursePath,
    CourseSpec,
    Mission,
    Tracks,
    TracksConfig,
    course_elements,
    plan_single_pdmp,
    time_law,
)


@pytest.fixture(scope="module")
def scenario() -> Tracks:
    return load_scenario("tracks")


@pytest.fixture(scope="module")
def demos(scenario: Tracks):
    return scenario.demonstrations(None, progress=False)


@pytest.fixture(scope="module")
def seg(scenario: Tracks, demos):
    return scenario.learn_planner(demos)


@pytest.fixture(scope="module")
def pdmp4(scenario: Tracks, demos):
    return scenario.single_pdmp(demos)


def pdmp_positions(scenario: Tracks, primitive, env: Mission) -> np.ndarray:
    q0, goal = scenario.start_goal(env)
    return plan_single_pdmp(primitive, scenario.features(env), q0, goal, True).positions


# ---------------------------------------------------------------------------- config, input
def test_the_config_loads_and_bad_fields_are_named(scenario: Tracks):
    assert scenario.config.demonstrations.order == ["P", "S", "U"]
    data = json.loads(json.dumps(dataclasses.asdict(scenario.config)))
    data["courses"]["S"]["curvatures"] = [0.5, 0.5]
    with pytest.raises(ConfigError, match="courses.S.curvatures: the two demonstrated"):
        from_dict(TracksConfig, data, "tracks.toml")
    data = json.loads(json.dumps(dataclasses.asdict(scenario.config)))
    data["demonstrations"]["settings"][1] = [0, 4, 1]
    with pytest.raises(ConfigError, match=r"settings\[1\]\[1\]: must be a setting 0..3"):
        from_dict(TracksConfig, data, "tracks.toml")
    assert load_toml(TracksConfig, configs_dir() / "tracks.toml") == scenario.config


@pytest.mark.parametrize(("mission", "message"), [
    ({"courses": []}, r"env.courses: expected a non-empty list"),
    ({"courses": [{"course": "Q", "curvature": 1.0, "direction": "left"}]},
     r"env.courses\[0\].course: unknown course 'Q'; known: P, S, U"),
    ({"courses": [{"course": "P", "curvature": -1.0, "direction": "left"}]},
     r"env.courses\[0\].curvature: must be > 0"),
    ({"courses": [{"course": "P", "curvature": 1.0, "direction": "up"}]},
     r"env.courses\[0\].direction: expected 'left' or 'right'"),
    ({"courses": [{"course": "P", "curvature": 1.0, "direction": "left"}], "speed": 2},
     r"env: unknown field 'speed'"),
    ({"courses": [{"course": "P", "curvature": 1.0, "direction": "left"}],
      "via_points": [{"after": 0, "position": [0, 0]}]}, r"via_points\[0\].after: must be 0..-1"),
    ({"courses": [{"course": "P", "curvature": 1.0, "direction": "left"}] * 2,
      "start_offset": [0.1, 0.2]},
     r"env.start_offset: must be a list of 3 finite numbers, got \[0.1, 0.2\]"),
])
def test_bad_missions_are_refused_naming_the_field(scenario: Tracks, mission, message):
    with pytest.raises(ValueError, match=message):
        scenario.parse_environments(mission, "env")


def test_missions_round_trip_through_json(scenario: Tracks):
    text = {"courses": [{"course": "U", "curvature": 0.8, "direction": "right"},
                        {"course": "P", "curvature": 1.0, "direction": "left"}],
            "start_offset": [0.1, -0.2, 0.05],
            "via_points": [{"after": 0, "position": [1.0, 2.0], "heading": 0.5}]}
    (mission,) = scenario.parse_environments(text)
    assert scenario.env_to_json(mission) == text
    assert mission.order == ("U", "P")


# ---------------------------------------------------------------------------- geometry
def test_course_end_poses_are_the_exact_geometry(scenario: Tracks):
    shapes = scenario.config.courses
    radius = 1.0 / 0.6
    p_path = CoursePath(course_elements(CourseSpec("P", 0.6, "left"), shapes.P), np.zeros(3))
    # lead, then a 270 degree left loop about (lead, R)
    np.testing.assert_allclose(p_path.end, [shapes.P.lead_m - radius, radius, 1.5 * math.pi],
                               atol=1e-12)
    s_path = CoursePath(course_elements(CourseSpec("S", 1.0, "left"), shapes.S), np.zeros(3))
    np.testing.assert_allclose(s_path.end, [shapes.S.lead_m, 4.0, 0.0], atol=1e-12)
    u_path = CoursePath(course_elements(CourseSpec("U", 0.5, "right"), shapes.U), np.zeros(3))
    np.testing.assert_allclose(u_path.end, [shapes.U.lead_m - shapes.U.tail_m, -4.0, -math.pi],
                               atol=1e-12)
    assert u_path.length == pytest.approx(shapes.U.lead_m + shapes.U.tail_m + 2.0 * math.pi)
    # poses along the arc stay on the circle
    poses = p_path.poses(np.linspace(shapes.P.lead_m, p_path.length, 50))
    np.testing.assert_allclose(np.hypot(poses[:, 0] - shapes.P.lead_m, poses[:, 1] - radius),
                               radius, atol=1e-12)


def test_the_time_law_starts_and_stops_at_rest(scenario: Tracks):
    vehicle = scenario.config.vehicle
    times = np.linspace(0.0, 30.0, 3001)
    arc, speed, duration = time_law(20.0, vehicle, times)
    assert duration == pytest.approx((20.0 - vehicle.cruise_speed * 2.0) / vehicle.cruise_speed
                                     + 4.0)
    assert arc[0] == 0.0 and speed[0] == 0.0
    assert np.all(np.diff(arc) >= -1e-12)
    after = times >= duration
    np.testing.assert_allclose(arc[after], 20.0, atol=1e-9)
    np.testing.assert_allclose(speed[after], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.gradient(arc, times)[10:-10], speed[10:-10], atol=2e-3)
    with pytest.raises(ValueError, match="too short to accelerate and stop"):
        time_law(1.0, vehicle, times)


# ---------------------------------------------------------------------------- demonstrations
def test_demonstrations_follow_the_course_and_carry_their_course_labels(scenario: Tracks, demos):
    assert len(demos) == 4
    settings = scenario.config.demonstrations.settings
    for m, (mission, times, positions, runs) in enumerate(zip(
            demos.envs, demos.times, demos.positions, demos.labels, strict=True)):
        assert mission == scenario.mission_from_settings(settings[m])
        metrics = scenario.metrics(mission, positions)
        # the vehicle model lags where the curvature jumps: centimetres, not more
        assert metrics.mean_deviation_m < 0.01
        assert metrics.max_deviation_m < 0.06
        assert metrics.goal_error_m < 0.01
        speed = np.linalg.norm(np.diff(positions[:, :2], axis=0), axis=1) / np.diff(times)
        assert speed[0] < 1e-3 and speed[-1] < 1e-2
        # the tracker speeds up a little to catch up after each curvature jump
        assert speed.max() == pytest.approx(scenario.config.vehicle.cruise_speed, rel=0.06)
        labels = labels_from_runs(runs, len(times))
        assert list(dict.fromkeys(labels)) == ["P", "S", "U"]
        # the label boundaries are where the reference crosses from one course to the next
        reference = scenario.reference(mission)
        bounds = np.cumsum([p.length for p in reference.paths])[:-1]
        arc = time_law(sum(p.length for p in reference.paths), scenario.config.vehicle,
                       times)[0]
        segments = segment_demonstration(times, positions, scenario.segmentation_criterion(),
                                         labels=runs, phase_names=["P", "S", "U"])
        for segment, bound in zip(segments[:-1], bounds, strict=True):
            assert arc[segment.end_index - 1] < bound <= arc[segment.end_index]


def test_demonstrations_are_cached_with_their_settings(scenario: Tracks, tmp_path, demos):
    first = scenario.demonstrations(tmp_path)
    assert len(list(tmp_path.glob("demos-tracks-*.npz"))) == 1
    second = scenario.demonstrations(tmp_path)
    assert second.labels == first.labels == demos.labels
    np.testing.assert_array_equal(second.positions[2], demos.positions[2])


def test_a_demonstration_without_boundaries_or_in_another_order_is_refused(scenario: Tracks,
                                                                          demos):
    broken = dataclasses.replace(demos, labels=[f"P:{len(demos.times[0])}", *demos.labels[1:]])
    with pytest.raises(SegmentationError, match="demonstration 0: no boundary detected"):
        scenario.learn_planner(broken)
    swapped = dataclasses.replace(demos, labels=[demos.labels[0].replace("S:", "X:"),
                                                 *demos.labels[1:]])
    with pytest.raises(SegmentationError, match=r"labels give phases \['P', 'X', 'U'\], "
                                                r"expected \['P', 'S', 'U'\]"):
        scenario.learn_planner(swapped)


# ---------------------------------------------------------------------------- seg vs PDMP
def test_seg_pdmp_4_beats_pdmp_4_over_every_track_setting(scenario: Tracks, seg, pdmp4):
    sweep = scenario.all_settings_missions()
    assert len(sweep) == 64
    seg_metrics = [scenario.metrics(env, scenario.plan_mission(seg, env).positions)
                   for env in sweep]
    pdmp_metrics = [scenario.metrics(env, pdmp_positions(scenario, pdmp4, env)) for env in sweep]
    seg_mean = np.mean([m.mean_deviation_m for m in seg_metrics])
    pdmp_mean = np.mean([m.mean_deviation_m for m in pdmp_metrics])
    assert seg_mean < 0.03  # a few centimetres: the demonstrations' own deviation is ~0.7 cm
    assert seg_mean < 0.1 * pdmp_mean
    assert all(m.success for m in seg_metrics)
    assert np.mean([m.success for m in pdmp_metrics]) < 0.25


def test_seg_pdmp_generalizes_to_unseen_curvatures(scenario: Tracks, seg):
    missions = scenario.sample_environments(12, np.random.default_rng(5))
    metrics = [scenario.metrics(env, scenario.plan_mission(seg, env).positions)
               for env in missions]
    assert all(m.success for m in metrics)
    assert np.mean([m.mean_deviation_m for m in metrics]) < 0.05


@pytest.mark.parametrize("order", [("U", "P", "S"), ("P", "P", "S"), ("S", "U", "U", "P", "S"),
                                   ("U",)])
def test_recombined_and_repeated_courses_run_through(scenario: Tracks, seg, order):
    settings = [(2 * i + 1) % 4 for i in range(len(order))]
    mission = scenario.mission_from_settings(settings, order)
    plan = scenario.plan_mission(seg, mission)
    assert plan.phase_names == list(order)  # decided online by the nearest centroid
    metrics = scenario.metrics(mission, plan.positions)
    assert metrics.success
    assert metrics.max_deviation_m < scenario.config.track.lane_half_width_m
    with pytest.raises(ValueError, match="a single PDMP only takes the demonstrated course order"):
        scenario.features(mission)


def test_the_phase_decision_recognises_every_course(scenario: Tracks, seg):
    for name in ("P", "S", "U"):
        for curvature in (0.45, 0.77, 1.3):
            for direction in ("left", "right"):
                course = CourseSpec(name, curvature, direction)
                assert seg.decider.decide(None, scenario.decision_features(course)) == name


def _unlabelled(scenario: Tracks, name: str, curvature: float, direction: str) -> dict:
    """The JSON of a course given by its lane geometry only (its name withheld)."""
    shape = scenario.config.courses.shape(name)
    return {"elements": [list(e) for e in course_elements(CourseSpec(name, curvature, direction),
                                                          shape)]}


def test_an_unlabelled_course_is_decided_from_the_lane_geometry(scenario: Tracks, seg):
    # a never-demonstrated order and curvatures, every course given as lane geometry only: the
    # decision sees the turning of the lane ahead, so it can be wrong, and must not be
    truth = [("U", 0.7, "right"), ("S", 0.85, "left"), ("P", 0.65, "left"), ("S", 0.7, "right")]
    env = scenario.parse_environments({"courses": [_unlabelled(scenario, *c) for c in truth]})[0]
    assert env.order == (None, None, None, None)
    plan = scenario.plan_mission(seg, env)
    assert plan.phase_names == [name for name, _, _ in truth]
    assert scenario.metrics(env, plan.positions).success
    # the same lanes, labelled, give the same plan (the label is never what decides)
    labelled = scenario.parse_environments({"courses": [
        {"course": n, "curvature": k, "direction": d} for n, k, d in truth]})[0]
    np.testing.assert_allclose(scenario.plan_mission(seg, labelled).positions, plan.positions,
                               atol=1e-9)
    # a lane that only looks like a U (half turn) is driven as one, whatever it is called
    u_like = {"courses": [{"elements": [[1.0, 0.0], [math.pi / 0.8, 0.8], [1.2, 0.0]]}]}
    lane = scenario.reference(scenario.parse_environments(u_like)[0]).paths[0]
    assert seg.decider.decide(None, scenario.decision_features(lane)) == "U"
    with pytest.raises(ValueError, match=r"courses\[0\]\.elements\[0\]\[0\]"):
        scenario.parse_environments({"courses": [{"elements": [[-1.0, 0.5]]}]})


def test_via_points_are_met_within_the_stated_tolerance(scenario: Tracks, seg, pdmp4):
    mission = scenario.offset_missions()["c_offsets_via_points"]
    assert len(mission.via_points) == 2
    plan = scenario.plan_mission(seg, mission)
    metrics = scenario.metrics(mission, plan.positions)
    # the phase ending at a via-point has it as its regional goal, hit exactly (affine goal)
    assert metrics.via_point_error_m < 1e-9
    assert metrics.goal_error_m < 1e-9
    assert metrics.success
    for via in mission.via_points:
        np.testing.assert_allclose(plan.positions[plan.phases[via.after].end_index, :2],
                                   via.position, atol=1e-9)
    # without the exact-goal correction the DMP's lag stays within the stated tolerance
    lagging = type(seg)(seg.phases, seg.decider, seg.frame_rule,
                        dataclasses.replace(seg.settings, hit_goal_exactly=False))
    lag_metrics = scenario.metrics(mission, scenario.plan_mission(lagging, mission).positions)
    assert lag_metrics.via_point_error_m < scenario.config.validation.via_point_tolerance_m
    # a single PDMP cannot honour them
    assert scenario.metrics(mission, pdmp_positions(scenario, pdmp4, mission)
                            ).via_point_error_m > 0.1


def test_an_initial_offset_is_absorbed_by_the_first_course(scenario: Tracks, seg, pdmp4):
    """Thesis 5.5.1: with seg-PDMPs the course the offset touches absorbs it; a single PDMP
    spreads it over the next courses too."""
    offset = scenario.offset_missions()["a_initial_offset"]
    nominal = Mission(offset.courses)

    def change(plan) -> np.ndarray:
        moved = scenario.metrics(offset, plan(offset)).course_mean_deviation_m
        still = scenario.metrics(nominal, plan(nominal)).course_mean_deviation_m
        return np.array(moved) - np.array(still)

    seg_change = change(lambda env: scenario.plan_mission(seg, env).positions)
    pdmp_change = change(lambda env: pdmp_positions(scenario, pdmp4, env))
    assert seg_change[0] > 0.05  # the first course joins the track from the offset start
    # the next courses only feel a slightly different entry velocity: millimetres
    assert np.all(np.abs(seg_change[1:]) < 0.01)
    assert pdmp_change[1] > 5 * abs(seg_change[1])


def test_the_mission_is_continuous_across_every_switch(scenario: Tracks, demos, seg):
    dt = scenario.config.seg.plan_dt_s
    reference = max_steps(demos.positions, demos.times, dt)
    demonstrated = [scenario.mission_from_settings(s) for s in ([0, 0, 0], [3, 2, 1], [1, 3, 2])]
    for mission in demonstrated + list(scenario.offset_missions().values()):
        for row in switch_jumps(scenario.plan_mission(seg, mission), *reference):
            assert row["position_ratio"] <= 1.05
            assert row["velocity_ratio"] <= 1.5
    # undemonstrated orders enter courses at speeds never demonstrated there: still continuous
    # (finite acceleration), so the steps halve with the period
    fine = dataclasses.replace(scenario.config, seg=dataclasses.replace(
        scenario.config.seg, plan_dt_s=dt / 2))
    fine_scenario = Tracks(fine, scenario.config_path)
    for mission in scenario.recombined_missions():
        coarse = switch_jumps(scenario.plan_mission(seg, mission))
        halved = switch_jumps(fine_scenario.plan_mission(seg, mission))
        for a, b in zip(coarse, halved, strict=True):
            assert max(b["velocity_step"]) <= 0.6 * max(a["velocity_step"])
    # the position step at a switch is one sample of motion at the plan's speed, no jump
    for mission in scenario.recombined_missions():
        plan = scenario.plan_mission(seg, mission)
        speed = np.abs(plan.velocities).max(axis=0)
        for row in switch_jumps(plan):
            assert np.all(np.array(row["position_step"]) <= 1.05 * dt * speed)


# ---------------------------------------------------------------------------- workflow hooks
def test_the_planner_hooks_save_load_and_plan(scenario: Tracks, seg, tmp_path):
    path = scenario.save_planner(tmp_path / "tracks-seg.npz", seg, {"note": "test"})
    loaded = scenario.load_planner(path)
    mission = scenario.recombined_missions()[0]
    result = scenario.plan_with(loaded, mission)
    assert isinstance(result, PlanResult)
    np.testing.assert_allclose(result.positions, scenario.plan_mission(seg, mission).positions,
                               atol=1e-12)
    assert result.positions.shape == result.velocities.shape == (len(result.times), 3)
    assert result.duration_s == pytest.approx(result.times[-1])
    other = Tracks(dataclasses.replace(scenario.config, validation=dataclasses.replace(
        scenario.config.validation, goal_tolerance_m=0.2)), scenario.config_path)
    with pytest.raises(SegModelError, match="another configuration"):
        other.load_planner(path)


def test_the_generic_workflow_learns_and_plans(scenario: Tracks, tmp_path):
    """The generic workflow goes through the scenario's planner hooks: it learns, saves,
    loads and plans the seg-PDMP, for the demonstrated order and for a recombined one."""
    from planner import workflow

    planner, path, report = workflow.learn(scenario, tmp_path / "model.npz", tmp_path,
                                           progress=False)
    assert report["demos"] == 4 and path.exists()
    assert sorted(report["phases"]) == ["P", "S", "U"]
    (mission,) = scenario.parse_environments({"courses": [
        {"course": "P", "curvature": 1.0, "direction": "left"},
        {"course": "S", "curvature": 0.6, "direction": "left"},
        {"course": "U", "curvature": 0.5, "direction": "left"}]})
    recombined = scenario.recombined_missions()[0]
    planned = workflow.plan_environment(scenario, planner, mission)
    assert planned.evaluation == scenario.evaluate(mission, planned.result.positions)
    loaded, _, learned_now = workflow.load_or_learn(scenario, path, progress=False)
    assert not learned_now
    np.testing.assert_allclose(planned.result.positions,
                               scenario.plan_with(loaded, mission).positions, atol=1e-12)
    assert workflow.plan_environment(scenario, planner, recombined).evaluation.success


def test_pdmp_compare_tracks_reports_table_5_2(capsys, tmp_path, monkeypatch):
    from stack.cli import main

    monkeypatch.setenv("PDMP_CACHE_DIR", str(tmp_path))
    assert main(["compare", "tracks", "--json", "--heldout", "4", "--plot",
                 str(tmp_path / "plots")]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    methods = report["methods"]
    for name, demos in (("pdmp4", 4), ("pdmp64", 64), ("seg4", 4)):
        entry = methods[name]
        assert entry["demos"] == demos
        for key in ("mean_deviation_m", "max_deviation_m", "via_point_error_m", "success_rate"):
            assert isinstance(entry[key], float)
    assert methods["seg4"]["mean_deviation_m"] < methods["pdmp4"]["mean_deviation_m"] / 10
    assert methods["seg4"]["via_point_error_m"] < 1e-6 < 0.1 < methods["pdmp64"][
        "via_point_error_m"]
    assert methods["seg4"]["recombination"]["able"] and methods["seg4"]["recombination"][
        "success_rate"] == 1.0
    assert not methods["pdmp64"]["recombination"]["able"]
    assert report["table_5_1"]["pdmp_fixed_order"] == 64
    assert report["table_5_1"]["pdmp_free_order"] == 384
    assert report["table_5_1"]["seg_pdmp"] == 4
    assert "seg-PDMP-4" in report["table_5_2"] and "re-combination" in report["table_5_2"]
    assert len(report["plots"]) == 3 and all((tmp_path / "plots").glob("*.png"))
    assert main(["compare", "hurdle-2d"]) == 2
    assert "has no method comparison" in capsys.readouterr().err
