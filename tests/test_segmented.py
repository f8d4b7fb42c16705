"""Seg-PDMP library on synthetic demonstrations with known phase boundaries (thesis chapter 5)."""

from __future__ import annotations

import math
import types
import typing

import numpy as np
import pytest

from pdmp._segmented import (
    FrameRule,
    NearestCentroid,
    PhaseData,
    PhaseDecider,
    PhaseModel,
    PhaseMonitor,
    PhaseRequest,
    PlanarFrame,
    SegmentationCriterion,
    SegmentationError,
    SegModelError,
    SegPDMP,
    SegSettings,
    TranslationFrame,
    collect_phase_data,
    decode_label_runs,
    demonstration_counts,
    encode_label_runs,
    labels_from_runs,
    load_seg_model,
    max_steps,
    save_seg_model,
    segment_demonstration,
    switch_jumps,
)

N_SAMPLES = 401
DURATION_S = 4.0
# (amplitude a, lateral drift b) of the synthetic demonstrations
ENVIRONMENTS = [(1.0, 0.2), (2.0, 0.2), (1.0, 0.8), (2.0, 0.8)]
PHASES = ["out", "back", "out", "back"]


def reach_and_return(amplitude: float, drift: float) -> tuple[np.ndarray, np.ndarray]:
    """Two out-and-back strokes in x, a drift with a wiggle in y.

    ``x = a sin^2(2 pi u)``: its velocity crosses zero at u = 1/4, 1/2, 3/4, i.e. at samples
    100, 200 and 300; ``y = b u + 0.1 sin(2 pi u)`` keeps moving through those boundaries.
    """
    times = np.linspace(0.0, DURATION_S, N_SAMPLES)
    u = times / DURATION_S
    x = amplitude * np.sin(2 * np.pi * u) ** 2
    y = drift * u + 0.1 * np.sin(2 * np.pi * u)
    return times, np.column_stack([x, y])


ZCV = SegmentationCriterion("zcv", variable=0, threshold=0.02, min_phase_s=0.2)


def segmented_demos() -> list[list]:
    return [segment_demonstration(*reach_and_return(a, b), ZCV, phase_names=PHASES,
                                  name=f"demonstration {m}")
            for m, (a, b) in enumerate(ENVIRONMENTS)]


def phase_env(env: tuple[float, float], phase_index: int) -> np.ndarray:
    """A phase's environment parameters: (a, b, stroke number) — the two strokes of one
    demonstration differ (the second starts higher in y), so their parameters must too."""
    return np.array([*env, phase_index // 2])


def env_rows() -> list[list[np.ndarray]]:
    return [[phase_env(env, i) for i in range(len(PHASES))] for env in ENVIRONMENTS]


@pytest.fixture(scope="module")
def model() -> SegPDMP:
    return SegPDMP.fit(segmented_demos(), env_rows(),
                       SegSettings(energy_threshold=1.0, basis_fit="least_squares"),
                       decider=PhaseDecider("criterion", ZCV))


# ---------------------------------------------------------------------------- segmentation
def test_zero_crossing_velocity_finds_the_known_boundaries():
    segments = segment_demonstration(*reach_and_return(1.5, 0.3), ZCV, phase_names=PHASES)
    assert [s.phase for s in segments] == PHASES
    assert [s.end_index for s in segments[:-1]] == [100, 200, 300]
    # consecutive segments share the boundary sample and restart their clock
    assert all(a.end_index == b.start_index for a, b in zip(segments, segments[1:],
                                                           strict=False))
    assert segments[1].times[0] == 0.0
    assert segments[1].duration_s == pytest.approx(1.0)


def test_zero_crossing_position_finds_the_known_boundaries():
    times = np.linspace(0.0, 3.0, 301)
    positions = np.column_stack([np.sin(2 * np.pi * times / 3.0), times])
    criterion = SegmentationCriterion("zcp", variable=0, level=0.5, threshold=0.02)
    segments = segment_demonstration(times, positions, criterion,
                                     phase_names=["below", "above", "below"])
    # sin(2 pi u) = 0.5 at u = 1/12 and 5/12: samples 25 and 125
    assert [s.end_index for s in segments[:-1]] == [25, 125]


def test_labels_give_the_boundaries_and_survive_run_length_encoding():
    labels = ["approach"] * 50 + ["grasp"] * 30 + ["lift"] * 21
    runs = encode_label_runs(labels)
    assert runs == "approach:50;grasp:30;lift:21"
    assert decode_label_runs(runs) == [("approach", 50), ("grasp", 30), ("lift", 21)]
    assert list(labels_from_runs(runs, 101)) == labels
    times = np.linspace(0.0, 1.0, 101)
    positions = np.column_stack([times, times**2])
    segments = segment_demonstration(times, positions, SegmentationCriterion("labels"),
                                     labels=runs)
    assert [(s.phase, s.start_index, s.end_index) for s in segments] == [
        ("approach", 0, 50), ("grasp", 50, 80), ("lift", 80, 100)]


def test_a_demonstration_without_a_boundary_is_refused_clearly():
    times = np.linspace(0.0, 2.0, 201)
    monotonic = np.column_stack([times**2, np.sin(times)])
    with pytest.raises(SegmentationError, match="demo 7: no boundary detected by zero-crossing "
                                                "velocity of variable 0"):
        segment_demonstration(times, monotonic, ZCV, phase_names=["a", "b"], name="demo 7")
    with pytest.raises(SegmentationError, match="no boundary detected"):
        segment_demonstration(times, monotonic, SegmentationCriterion("labels"),
                              labels=["only"] * 201)
    with pytest.raises(SegmentationError, match="carries no labels"):
        segment_demonstration(times, monotonic, SegmentationCriterion("labels"))


def test_phase_counts_that_do_not_match_are_refused_clearly():
    times, positions = reach_and_return(1.0, 0.2)
    with pytest.raises(SegmentationError, match="found 4 phases, phase_names lists 2"):
        segment_demonstration(times, positions, ZCV, phase_names=["out", "back"])
    with pytest.raises(SegmentationError, match=r"labels give phases \['a', 'b'\], expected"):
        segment_demonstration(times, positions, SegmentationCriterion("labels"),
                              labels=["a"] * 200 + ["b"] * 201, phase_names=["a", "b", "c"])
    segments = segmented_demos()
    rows = env_rows()
    rows[2] = rows[2][:3]
    with pytest.raises(ValueError, match="demonstration 2: 4 phases but 3 environment-parameter "
                                         "vectors"):
        collect_phase_data(segments, rows)
    with pytest.raises(ValueError, match="env_params: 3 rows for 2 segments"):
        PhaseData([times, times], [positions, positions], np.zeros((2, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="has 1 demonstration segment"):
        PhaseModel.fit(PhaseData([times], [positions], np.zeros((1, 2)), np.zeros((1, 2))),
                       SegSettings(), "lonely")


def test_criterion_settings_are_checked():
    with pytest.raises(ValueError, match="method: expected one of"):
        SegmentationCriterion("hmm")
    with pytest.raises(ValueError, match="threshold: must be finite and >= 0"):
        SegmentationCriterion("zcv", threshold=-1.0)
    with pytest.raises(SegmentationError, match="label 'a:b' may not contain"):
        encode_label_runs(["a:b"])
    with pytest.raises(SegmentationError, match="cover 3 samples but the demonstration has 4"):
        labels_from_runs("a:3", 4)


# ---------------------------------------------------------------------------- GPRs
def test_phase_time_and_goal_gprs_interpolate_their_data(model: SegPDMP):
    segments = segmented_demos()
    for phase_index, phase in enumerate(["out", "back"]):
        for m, env in enumerate(ENVIRONMENTS):
            segment = segments[m][phase_index]
            prediction = model.phases[phase].predict(phase_env(env, phase_index))
            assert prediction.duration_s == pytest.approx(segment.duration_s, abs=1e-6)
            # world frame: the regional goal is the segment's last state
            np.testing.assert_allclose(prediction.goal, segment.positions[-1], atol=1e-5)
            assert prediction.variance < 1e-6
    # between the demonstrations the goal lies between theirs (the x goal of "out" is a), and
    # far from all of them the GP says so
    middle = model.phases["out"].predict(np.array([1.5, 0.5, 0.0]))
    assert 1.4 < middle.goal[0] < 1.6
    assert model.phases["out"].predict(np.array([9.0, 9.0, 0.0])).variance > 0.5


# ---------------------------------------------------------------------------- planning
def demo_mission(model: SegPDMP, env: tuple[float, float], dt_s: float,
                 qd_init: np.ndarray | None = None) -> object:
    requests = [PhaseRequest(phase_env(env, i)) for i in range(len(PHASES))]  # by criterion
    return model.plan_mission(requests, np.zeros(2), qd_init, dt_s=dt_s)


def demo_steps(dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Largest per-sample position and velocity steps (2,) of the demonstrations at dt_s."""
    demos = [reach_and_return(*env) for env in ENVIRONMENTS]
    return max_steps([q for _, q in demos], [t for t, _ in demos], dt_s)


def test_a_demonstrated_mission_is_reproduced_with_continuous_switches(model: SegPDMP):
    dt = DURATION_S / (N_SAMPLES - 1)
    times, positions = reach_and_return(*ENVIRONMENTS[3])
    start_velocity = np.gradient(positions, times, axis=0)[0]  # this family starts moving
    plan = demo_mission(model, ENVIRONMENTS[3], dt, start_velocity)
    assert plan.phase_names == PHASES
    assert len(plan.times) == N_SAMPLES
    assert np.max(np.abs(plan.positions - positions)) < 0.005  # of a 2 m stroke
    for row in switch_jumps(plan, *demo_steps(dt)):
        assert row["position_ratio"] <= 1.05
        assert row["velocity_ratio"] <= 1.5


def _conforms(value: object, hint: object) -> bool:
    """Whether ``value`` is of the type ``hint`` (a class, a union, or list / dict of them)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is None:
        return isinstance(value, hint)
    if origin in (typing.Union, types.UnionType):
        return any(_conforms(value, arg) for arg in args)
    if origin is list:
        return isinstance(value, list) and all(_conforms(item, args[0]) for item in value)
    if origin is dict:
        return isinstance(value, dict) and all(_conforms(k, args[0]) and _conforms(v, args[1])
                                               for k, v in value.items())
    raise AssertionError(f"no check for {hint}")


def test_switch_jumps_returns_what_its_annotation_says(model: SegPDMP):
    from pdmp._segmented._model import MissionPlan

    dt = DURATION_S / (N_SAMPLES - 1)
    rows = switch_jumps(demo_mission(model, ENVIRONMENTS[3], dt))
    assert rows and len(rows[0]["position_step"]) == 2
    hint = typing.get_type_hints(switch_jumps, localns={"MissionPlan": MissionPlan})["return"]
    assert _conforms(rows, hint), (hint, rows[0])


def restarted_from_rest(model: SegPDMP, plan: object, env: tuple[float, float], dt: float
                        ) -> object:
    """The same phases, each planned from rest at the previous phase's end (a broken switch)."""
    q = np.zeros(2)
    pieces_q, pieces_v = [], []
    for i, phase in enumerate(plan.phase_names):
        positions, velocities, _, _ = model.plan_phase(phase, phase_env(env, i), q, np.zeros(2),
                                                       dt)
        pieces_q.append(positions[1 if i else 0:])
        pieces_v.append(velocities[1 if i else 0:])
        q = positions[-1]
    return type(plan)(np.arange(sum(len(p) for p in pieces_q)) * dt, np.vstack(pieces_q),
                      np.vstack(pieces_v), plan.phases, 0.0)


def test_restarting_a_phase_from_rest_breaks_continuity_and_is_detected(model: SegPDMP):
    """The continuity measures can fail: plan every phase from rest at the previous end."""
    env = (1.5, 0.5)
    largest = {}
    for dt in (0.01, 0.005):
        plan = demo_mission(model, env, dt)
        restarted = restarted_from_rest(model, plan, env, dt)
        reference = demo_steps(dt)
        assert max(r["velocity_ratio"] for r in switch_jumps(plan, *reference)) <= 1.5
        assert max(r["velocity_ratio"] for r in switch_jumps(restarted, *reference)) > 5.0
        largest[dt] = max(max(r["velocity_step"]) for r in switch_jumps(restarted))
    # a true jump does not shrink with the sample period
    assert largest[0.005] > 0.8 * largest[0.01]


def test_velocity_compensation_is_what_makes_moving_switches_smooth():
    """Fitted as if each segment started at rest, the forcing term carries the entry impulse
    and the velocity jumps at every switch where the demonstrations kept moving (y here)."""
    settings = dict(energy_threshold=1.0, basis_fit="least_squares")
    compensated = SegPDMP.fit(segmented_demos(), env_rows(), SegSettings(**settings))
    naive = SegPDMP.fit(segmented_demos(), env_rows(),
                        SegSettings(**settings, velocity_compensation=False))
    requests = [PhaseRequest(phase_env(ENVIRONMENTS[3], i), phase)
                for i, phase in enumerate(PHASES)]
    reference = demo_steps(0.01)
    worst = {}
    for label, seg in (("compensated", compensated), ("naive", naive)):
        plan = seg.plan_mission(requests, np.zeros(2), dt_s=0.01)
        worst[label] = max(r["velocity_ratio"] for r in switch_jumps(plan, *reference))
    assert worst["compensated"] <= 1.5
    assert worst["naive"] > 10.0


def test_each_phase_ends_exactly_on_its_target_or_within_the_dmp_lag(model: SegPDMP):
    offset = np.array([0.3, -0.2])
    env = phase_env(ENVIRONMENTS[0], 0)
    requests = [PhaseRequest(env, "out", goal=np.array([1.3, 0.2])), PhaseRequest(env, "back")]
    plan = model.plan_mission(requests, np.zeros(2), dt_s=0.01)
    for item in plan.phases:
        np.testing.assert_allclose(plan.positions[item.end_index], item.target, atol=1e-9)
    assert plan.phases[0].used_override and not plan.phases[1].used_override
    lagging = SegPDMP(model.phases, model.decider, model.frame_rule,
                      SegSettings(energy_threshold=1.0, basis_fit="least_squares",
                                  hit_goal_exactly=False))
    nominal = lagging.plan_mission([PhaseRequest(env, "out")], np.zeros(2), dt_s=0.01)
    regional = model.phases["out"].predict(env).goal
    shifted = lagging.plan_mission([PhaseRequest(env, "out", goal=regional + offset)],
                                   np.zeros(2), dt_s=0.01)
    moved = shifted.positions[-1] - nominal.positions[-1]
    # the plain DMP reaches about 97.5 % of a goal change by t = tau (module docstring)
    np.testing.assert_allclose(moved, 0.975 * offset, atol=0.01 * np.abs(offset).max())


def test_an_unknown_phase_in_a_sequence_is_refused(model: SegPDMP):
    env = phase_env(ENVIRONMENTS[0], 0)
    requests = [PhaseRequest(env, "out"), PhaseRequest(env, "jump")]
    with pytest.raises(ValueError, match=r"requests\[1\]: phase: unknown 'jump'; this seg-PDMP "
                                         "knows out, back"):
        model.plan_mission(requests, np.zeros(2))
    with pytest.raises(ValueError, match="env_params: expected 3 values"):
        model.plan_mission([PhaseRequest(np.array([1.0]), "out")], np.zeros(2))


def test_phases_repeat_and_recombine_in_undemonstrated_orders(model: SegPDMP):
    """An order never demonstrated enters phases with velocities they were not demonstrated
    with; the DMP absorbs the difference with a finite (critically damped) acceleration, so
    the position and velocity steps at every switch shrink in proportion to the period."""
    order = ["back", "back", "out", "out", "back"]
    steps = {}
    for dt in (0.01, 0.005):
        plan = model.plan_mission([PhaseRequest(np.array([1.2, 0.4, 0.0]), p) for p in order],
                                  np.array([1.2, 0.0]), dt_s=dt)
        assert plan.phase_names == order
        assert plan.phases[-1].end_index == len(plan.times) - 1
        speed = np.abs(plan.velocities).max(axis=0)
        for row in switch_jumps(plan):
            assert np.all(np.array(row["position_step"]) <= 1.05 * dt * speed)
        steps[dt] = np.array([max(r["velocity_step"]) for r in switch_jumps(plan)])
    assert np.all(steps[0.005] <= 0.6 * steps[0.01])


# ---------------------------------------------------------------------------- decisions
def test_the_criterion_decides_successors_and_a_monitor_tracks_a_state_stream(model: SegPDMP):
    decider = model.decider
    assert decider.successors_ == {"": ["out"], "out": ["back"], "back": ["out"]}
    assert decider.signatures_ == {"out": 1, "back": -1}
    assert decider.decide(None) == "out"
    assert decider.decide("out") == "back"
    assert decider.decide("back") == "out"
    branching = PhaseDecider("criterion", ZCV)
    branching.successors_ = {"a": ["b", "c"]}
    branching.signatures_ = {"a": 1, "b": 1, "c": -1}
    assert branching.decide("a") == "c"  # a crossing ended "a": the sign flips
    with pytest.raises(ValueError, match="no demonstrated phase follows 'c'"):
        branching.decide("c")
    times, positions = reach_and_return(1.7, 0.4)
    velocities = np.gradient(positions, times, axis=0)
    monitor = PhaseMonitor(decider)
    switched_at = [k for k in range(len(times)) if monitor.update(positions[k], velocities[k])]
    assert monitor.history == PHASES
    # the crossing is seen once the velocity leaves the hysteresis band: a few samples late
    assert np.all(np.abs(np.array(switched_at) - [100, 200, 300]) <= 3)
    with pytest.raises(ValueError, match="'criterion' needs a zero-crossing"):
        PhaseDecider("criterion", SegmentationCriterion("labels"))


def test_nearest_centroid_is_supervised_k_means():
    rng = np.random.default_rng(3)
    features = np.vstack([rng.normal([0.0, 0.0], 0.1, (10, 2)),
                          rng.normal([1.0, 3.0], 0.1, (10, 2))])
    labels = ["left"] * 10 + ["right"] * 10
    classifier = NearestCentroid().fit(features, labels)
    np.testing.assert_allclose(classifier.centroids_[0] * classifier.scale_ + classifier.mean_,
                               features[:10].mean(axis=0))
    assert classifier.predict(np.array([0.2, 0.5])) == "left"
    assert classifier.predict(np.array([0.9, 2.0])) == "right"
    assert classifier.predict(np.array([0.2, 0.5]), allowed=["right"]) == "right"
    with pytest.raises(ValueError, match="labels: 3 labels for 20"):
        NearestCentroid().fit(features, labels[:3])


# ---------------------------------------------------------------------------- frames, files
def test_a_planar_frame_maps_poses_and_velocities_both_ways():
    frame = PlanarFrame(np.array([1.0, 2.0, math.pi / 2]))
    world = np.array([[1.0, 3.0, math.pi / 2], [0.0, 2.0, math.pi]])
    local = frame.positions_to_local(world)
    np.testing.assert_allclose(local, [[1.0, 0.0, 0.0], [0.0, 1.0, math.pi / 2]], atol=1e-12)
    np.testing.assert_allclose(frame.positions_to_world(local), world, atol=1e-12)
    np.testing.assert_allclose(frame.velocities_to_local(np.array([[0.0, 1.0, 0.3]])),
                               [[1.0, 0.0, 0.3]], atol=1e-12)
    assert isinstance(FrameRule("planar").at(world[0]), PlanarFrame)
    with pytest.raises(ValueError, match="frame: expected 'world' or 'planar'"):
        FrameRule("spherical")


def test_a_translation_frame_moves_a_team_to_its_centroid():
    rule = FrameRule("translation", xy_pairs=((0, 1), (3, 4)))
    anchor = np.array([1.0, 2.0, 0.3, 3.0, -2.0, 0.1])  # two robots [x, y, heading]
    frame = rule.at(anchor)
    assert isinstance(frame, TranslationFrame)
    np.testing.assert_allclose(frame.origin, [2.0, 0.0])
    world = np.array([[2.5, 1.0, 0.4, 2.0, -1.0, -0.2]])
    local = frame.positions_to_local(world)
    np.testing.assert_allclose(local, [[0.5, 1.0, 0.4, 0.0, -1.0, -0.2]])  # headings kept
    np.testing.assert_allclose(frame.positions_to_world(local), world)
    np.testing.assert_allclose(frame.velocities_to_local(world), world)
    with pytest.raises(ValueError, match="xy_pairs"):
        FrameRule("translation")
    with pytest.raises(ValueError, match="xy_pairs"):
        FrameRule("translation", xy_pairs=((0, 9),)).at(anchor)


def test_demonstration_counts_are_table_5_1():
    assert demonstration_counts([4, 4, 4]) == {
        "sub_tasks": 3, "pdmp_fixed_order": 64, "pdmp_free_order": 384, "seg_pdmp": 4}
    counts = demonstration_counts([2, 5, 3, 4])
    assert (counts["pdmp_fixed_order"], counts["pdmp_free_order"], counts["seg_pdmp"]) == (
        120, 120 * 24, 5)
    with pytest.raises(ValueError, match="need positive counts"):
        demonstration_counts([4, 0])


def test_a_saved_model_plans_the_same_and_a_damaged_one_is_refused(model: SegPDMP, tmp_path):
    path = save_seg_model(tmp_path / "seg.npz", model, "synthetic", "hash-1")
    loaded, meta = load_seg_model(path, "synthetic", "hash-1")
    assert meta["model"]["phases"] == ["out", "back"]
    before = demo_mission(model, (1.3, 0.6), 0.01)
    after = demo_mission(loaded, (1.3, 0.6), 0.01)
    np.testing.assert_allclose(after.positions, before.positions, atol=1e-12)
    with pytest.raises(SegModelError, match="another configuration"):
        load_seg_model(path, "synthetic", "hash-2")
    with pytest.raises(SegModelError, match="model of scenario 'synthetic', not 'tracks'"):
        load_seg_model(path, "tracks")
    damaged = tmp_path / "damaged.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    damaged.write_bytes(bytes(data))
    with pytest.raises(SegModelError):
        load_seg_model(damaged)
