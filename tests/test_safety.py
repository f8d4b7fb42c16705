"""The style-space safety criterion: unsafe sets, exact membership, exact margins, eq. 4.9."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from pdmp._config import ConfigError, load_toml
from pdmp._primitive import learn_primitive
from pdmp._safety import (
    Ball,
    Bounds,
    Box,
    Cylinder,
    HalfSpace,
    PrimitiveSafety,
    SafetyCriterion,
    nearest_style_to_state,
    parse_unsafe_sets,
    preimage_distance,
    trajectory_signed_distances,
    unsafe_sets_to_json,
)
from planner.scenarios import load_scenario
from planner.scenarios.hurdle2d import HurdleConfig

REPO = Path(__file__).resolve().parent.parent
AERIAL_STATES = ("x_o", "y_o", "z_o", "psi_o", "eta11", "eta12", "eta21")


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def hurdle(tmp_path_factory):
    """hurdle-2d's three demonstrations and their primitive (one style per variable, L = 2)."""
    scenario = load_scenario("hurdle-2d")
    # a session-wide cache: the management tests make the same demonstrations
    demos = scenario.demonstrations(tmp_path_factory.getbasetemp() / "pdmp-demo-cache",
                                    progress=False)
    env_params = np.array([scenario.features(env) for env in demos.envs])
    primitive = learn_primitive(demos.times, demos.positions, env_params,
                                **scenario.primitive_settings())
    q0, goal = scenario.start_goal(demos.envs[0])
    return scenario, demos, primitive, q0, goal


def _reproduction(primitive, m, q0, goal):
    closed = primitive.closed_form()
    style = primitive.pdmp.style_matrix_[m]
    return closed, style, closed.positions(style, q0, goal)


# ----------------------------------------------------------------------------- specs
@pytest.mark.parametrize(
    ("item", "field"),
    [
        ({"type": "ball", "states": ["x", "y"], "center": [1, 0.5], "radius": -0.1},
         "unsafe_sets[0].radius"),
        ({"type": "ball", "states": ["x", "z"], "center": [1, 0.5], "radius": 0.1},
         "unsafe_sets[0].states[1]"),
        ({"type": "ball", "states": ["x", "y"], "center": [1, math.nan], "radius": 0.1},
         "unsafe_sets[0].center[1]"),
        ({"type": "box", "states": ["x", "y"], "lower": [0, 0], "upper": [1, math.nan]},
         "unsafe_sets[0].upper[1]"),
        ({"type": "bounds", "states": ["y_dot"], "lower": [math.nan], "upper": [1.0]},
         "unsafe_sets[0].lower[0]"),
        ({"type": "box", "states": ["x", "y"], "lower": [0, 0], "upper": [1, -1]},
         "unsafe_sets[0].upper[1]"),
        ({"type": "ball", "states": ["x", "y"], "center": [1, 0.5, 2], "radius": 0.1},
         "unsafe_sets[0].center"),
        ({"type": "ball", "states": ["x", "y"], "center": [1, 0.5]}, "unsafe_sets[0].radius"),
        ({"type": "sphere", "states": ["x"], "center": [1], "radius": 0.1},
         "unsafe_sets[0].type"),
        ({"type": "ball", "states": ["x", "y"], "center": [1, 0.5], "radius": 0.1,
          "colour": "red"}, "unknown field 'colour'"),
        ({"type": "half_space", "states": ["y"], "normal": [0.0], "offset": 1.0},
         "unsafe_sets[0].normal"),
        ({"type": "cylinder", "states": ["x", "y", "x_dot"], "center": [0, 0], "radius": 1},
         "unsafe_sets[0].axial_range"),
        ({"type": "ball", "states": ["x", "x"], "center": [0, 0], "radius": 1},
         "unsafe_sets[0].states"),
        ({"type": "ball", "states": ["x", "y"], "center": [0, 0], "radius": 1,
          "clearance": -0.5}, "unsafe_sets[0].clearance"),
        ({"type": "ball", "states": ["x", "y"], "center": [0, 0], "radius": "big"},
         "unsafe_sets[0].radius"),
    ],
)
def test_malformed_specs_are_rejected_naming_the_field(item, field):
    with pytest.raises(ValueError) as error:
        parse_unsafe_sets([item], ("x", "y"))
    assert field in str(error.value)


def test_spec_errors_name_the_file_and_duplicate_names():
    twice = [{"type": "ball", "name": "a", "states": ["x", "y"], "center": [0, 0], "radius": 1}] * 2
    with pytest.raises(ValueError, match=r"spec.json\[1\].name: 'a' is used twice"):
        parse_unsafe_sets(twice, ("x", "y"), source="spec.json")
    with pytest.raises(ValueError, match="unknown field 'sets'"):
        parse_unsafe_sets({"sets": []}, ("x", "y"))
    with pytest.raises(ValueError, match="missing field 'unsafe_sets'"):
        parse_unsafe_sets({}, ("x", "y"))


def test_example_specs_parse_and_round_trip():
    hurdle = parse_unsafe_sets(json.loads((REPO / "configs/unsafe/hurdle-limits.json")
                                          .read_text()), ("x", "y"))
    assert [s.kind for s in hurdle] == ["ball", "half_space", "bounds", "box"]
    assert hurdle[0].unsafe == "outside" and hurdle[0].clearance == 0.1
    assert hurdle[2].upper[1] == math.inf  # JSON null: no bound
    aerial = parse_unsafe_sets(json.loads((REPO / "configs/unsafe/aerial-transport-cylinder.json")
                                          .read_text()), AERIAL_STATES)
    assert aerial[0].axial_range == (0.0, 2.5)
    circle = parse_unsafe_sets(json.loads((REPO / "configs/unsafe/hurdle-circle.json")
                                          .read_text()), ("x", "y"))
    assert circle == [Ball(states=("x", "y"), center=(1.0, 0.55), radius=0.1, name="circle")]
    for sets, names in ((hurdle, ("x", "y")), (aerial, AERIAL_STATES)):
        text = json.dumps(unsafe_sets_to_json(sets))  # strict JSON: no inf
        assert parse_unsafe_sets(json.loads(text), names) == sets


@pytest.mark.parametrize("lower, upper", [
    ((-1.0, 0.0), (1.0, 2.5)),                          # finite
    ((-math.inf, -1.0), (1.0, math.inf)),               # unbounded below, unbounded above
    ((-math.inf, -math.inf), (0.5, 2.0)),               # upper bounds only
    ((0.0, -2.0), (math.inf, math.inf)),                # lower bounds only
])
def test_bounds_round_trip_through_strict_json_exactly(lower, upper):
    bounds = Bounds(states=("x", "y"), lower=lower, upper=upper, name="limits")
    text = json.dumps(unsafe_sets_to_json([bounds]), allow_nan=False)  # null, never Infinity
    assert parse_unsafe_sets(json.loads(text), ("x", "y")) == [bounds]


def test_bounds_null_is_no_bound_on_its_side():
    parsed = parse_unsafe_sets([{"type": "bounds", "states": ["x", "y"],
                                 "lower": [None, -1.0], "upper": [1.0, None]}], ("x", "y"))
    assert parsed[0].lower == (-math.inf, -1.0) and parsed[0].upper == (1.0, math.inf)
    assert parsed[0].to_json()["lower"] == [None, -1.0]
    assert parsed[0].to_json()["upper"] == [1.0, None]


def test_config_safety_table_is_validated_with_the_file_name(tmp_path):
    text = (REPO / "configs/hurdle-2d-unsafe.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("radius = 0.1", "radius = -0.1"))
    with pytest.raises(ConfigError, match=r"bad.toml: safety.unsafe_sets\[0\].radius: must be > 0"):
        load_toml(HurdleConfig, bad)
    bad.write_text(text.replace('states = ["x", "y"]', 'states = ["x", "height"]'))
    with pytest.raises(ConfigError, match=r"safety.unsafe_sets\[0\].states\[1\]: unknown state"):
        load_toml(HurdleConfig, bad)
    bad.write_text(text.replace('sampling = "grid"', 'sampling = "dense"'))
    with pytest.raises(ConfigError, match=r"safety.management.sampling"):
        load_toml(HurdleConfig, bad)


# ----------------------------------------------------------------------------- signed distances
def test_signed_distances_match_their_definitions_and_gradients():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(400, 3)) * 1.5
    ball = Ball(states=("a", "b", "c"), center=(0.1, 0.2, 0.3), radius=0.7)
    np.testing.assert_allclose(ball.signed_distance(points),
                               np.linalg.norm(points - [0.1, 0.2, 0.3], axis=1) - 0.7)
    outside = Ball(states=("a", "b", "c"), center=(0.1, 0.2, 0.3), radius=0.7, unsafe="outside")
    np.testing.assert_allclose(outside.signed_distance(points), -ball.signed_distance(points))
    half = HalfSpace(states=("a", "b", "c"), normal=(1.0, 2.0, -1.0), offset=0.3)
    np.testing.assert_allclose(half.signed_distance(points),
                               (0.3 - points @ [1.0, 2.0, -1.0]) / math.sqrt(6.0))
    box = Box(states=("a", "b"), lower=(0.0, 0.0), upper=(1.0, 2.0))
    assert box.signed_distance(np.array([[2.0, 3.0]]))[0] == pytest.approx(math.sqrt(2.0))
    assert box.signed_distance(np.array([[0.5, 0.5]]))[0] == pytest.approx(-0.5)
    bounds = Bounds(states=("a", "b"), lower=(-1.0, -math.inf), upper=(1.0, 0.5))
    assert bounds.signed_distance(np.array([[0.0, 0.0]]))[0] == pytest.approx(0.5)
    assert bounds.signed_distance(np.array([[2.0, 1.5]]))[0] == pytest.approx(-math.sqrt(2.0))
    cylinder = Cylinder(states=("a", "b", "c"), center=(0.0, 0.0), radius=1.0,
                        axial_range=(0.0, 2.0))
    assert cylinder.signed_distance(np.array([[3.0, 0.0, 1.0]]))[0] == pytest.approx(2.0)
    assert cylinder.signed_distance(np.array([[0.0, 0.0, 5.0]]))[0] == pytest.approx(3.0)
    assert cylinder.signed_distance(np.array([[0.5, 0.0, 1.0]]))[0] == pytest.approx(-0.5)
    step = 1e-6
    for unsafe_set in (ball, outside, half, cylinder,
                       Box(states=("a", "b", "c"), lower=(-0.5, -0.2, 0), upper=(0.5, 0.4, 1)),
                       Bounds(states=("a", "b", "c"), lower=(-1, -math.inf, -0.5),
                              upper=(1, 0.7, math.inf))):
        sample = points[:100]
        gradient = unsafe_set.signed_distance_gradient(sample)
        numeric = np.column_stack([
            (unsafe_set.signed_distance(sample + step * e)
             - unsafe_set.signed_distance(sample - step * e)) / (2 * step) for e in np.eye(3)])
        assert np.mean(np.abs(gradient - numeric) < 1e-5) > 0.97, unsafe_set.kind  # kinks aside


# ----------------------------------------------------------------------------- exact step solvers
def test_one_step_distances_solvable_by_hand():
    a = np.diag([2.0, 1.0])
    ball = Ball(states=("p", "q"), center=(0.0, 0.0), radius=1.0)
    distance, delta = preimage_distance(ball, a, np.array([3.0, 0.0]))
    assert distance == pytest.approx(1.0)  # move p by 2 = style by 1
    np.testing.assert_allclose(delta, [-1.0, 0.0], atol=1e-12)
    # outside of the unit ball from (0, 0.5), gains 2 and 1: the S-lemma's hard case; by hand,
    # min d1^2 + d2^2 s.t. 4 d1^2 + (0.5 + d2)^2 = 1 gives d2 = 1/6 and a distance sqrt(1/6)
    outside = Ball(states=("p", "q"), center=(0.0, 0.0), radius=1.0, unsafe="outside")
    distance, delta = preimage_distance(outside, a, np.array([0.0, 0.5]))
    assert distance == pytest.approx(math.sqrt(1.0 / 6.0), rel=1e-12)
    assert abs(delta[1]) == pytest.approx(1.0 / 6.0, rel=1e-9)
    assert np.linalg.norm(a @ delta + [0.0, 0.5]) == pytest.approx(1.0, rel=1e-12)
    box = Box(states=("p", "q"), lower=(0.0, 0.0), upper=(1.0, 1.0))
    distance, _ = preimage_distance(box, np.eye(2), np.array([2.0, 2.0]))
    assert distance == pytest.approx(math.sqrt(2.0), rel=1e-12)  # to the corner
    cylinder = Cylinder(states=("p", "q", "r"), center=(0.0, 0.0), radius=1.0,
                        axial_range=(-1.0, 1.0))
    assert preimage_distance(cylinder, np.eye(3), np.array([2.0, 0.0, 0.0]))[0] == \
        pytest.approx(1.0)
    assert preimage_distance(cylinder, np.eye(3), np.array([2.0, 0.0, 3.0]))[0] == \
        pytest.approx(math.sqrt(5.0))  # radial 1 and axial 2
    half = HalfSpace(states=("p",), normal=(1.0,), offset=2.0)
    assert preimage_distance(half, np.array([[0.5, 0.0]]), np.array([1.0]))[0] == \
        pytest.approx(2.0)
    # unreachable: the style cannot move this coordinate
    assert preimage_distance(half, np.zeros((1, 2)), np.array([1.0]))[0] == math.inf


def _reference_distance(unsafe_set, jac, offset, rng):
    """Independent answer: SLSQP from many starts on the set's smooth constraints."""
    if isinstance(unsafe_set, Box):
        low, high = np.array(unsafe_set.lower), np.array(unsafe_set.upper)
        constraints = [{"type": "ineq", "fun": lambda d: np.r_[offset + jac @ d - low,
                                                               high - offset - jac @ d]}]
    elif isinstance(unsafe_set, Cylinder):
        center, radius = np.array(unsafe_set.center), unsafe_set.radius
        low, high = unsafe_set.axial_range
        constraints = [{"type": "ineq", "fun": lambda d: np.r_[
            radius**2 - np.sum((offset[:2] + jac[:2] @ d - center) ** 2),
            offset[2] + jac[2] @ d - low, high - offset[2] - jac[2] @ d]}]
    else:
        sign = 1.0 if unsafe_set.inside else -1.0
        center, radius = np.array(unsafe_set.center), unsafe_set.radius
        constraints = [{"type": "ineq", "fun": lambda d: sign * (
            radius**2 - np.sum((offset + jac @ d - center) ** 2))}]
    best = math.inf
    for _ in range(25):
        result = minimize(lambda d: d @ d, rng.normal(size=jac.shape[1]) * rng.uniform(0.1, 3),
                          jac=lambda d: 2 * d, constraints=constraints, method="SLSQP",
                          options={"maxiter": 500, "ftol": 1e-14})
        if result.success and unsafe_set.signed_distance((offset + jac @ result.x)[None])[0] \
                <= 1e-7:
            best = min(best, float(np.linalg.norm(result.x)))
    return best


@pytest.mark.parametrize("kind", ["ball", "outside", "cylinder", "box"])
def test_one_step_distances_match_an_independent_solver(kind):
    rng = np.random.default_rng({"ball": 1, "outside": 2, "cylinder": 3, "box": 4}[kind])
    checked = 0
    for _ in range(6):
        n_styles = int(rng.integers(2, 6))
        if kind in ("ball", "outside"):
            unsafe_set = Ball(states=("p", "q", "r"), center=tuple(rng.normal(size=3)),
                              radius=float(rng.uniform(0.3, 1.2)),
                              unsafe="inside" if kind == "ball" else "outside")
        elif kind == "cylinder":
            unsafe_set = Cylinder(states=("p", "q", "r"), center=tuple(rng.normal(size=2)),
                                  radius=float(rng.uniform(0.3, 1.0)), axial_range=(-0.5, 0.4))
        else:
            low = rng.normal(size=3)
            unsafe_set = Box(states=("p", "q", "r"), lower=tuple(low),
                             upper=tuple(low + rng.uniform(0.2, 1.0, 3)))
        jac = rng.normal(size=(3, n_styles))
        offset = rng.normal(size=3) * 2
        while unsafe_set.signed_distance(offset[None])[0] <= 0:
            offset = rng.normal(size=3) * 2
        distance, delta = preimage_distance(unsafe_set, jac, offset)
        reference = _reference_distance(unsafe_set, jac, offset, rng)
        if math.isfinite(distance):  # the returned style change reaches the set's boundary
            assert np.linalg.norm(delta) == pytest.approx(distance, rel=1e-9)
            assert abs(unsafe_set.signed_distance((offset + jac @ delta)[None])[0]) < 1e-9
        if math.isfinite(reference):
            assert distance == pytest.approx(reference, rel=1e-6, abs=1e-9)
            checked += 1
        else:
            assert distance >= 0  # the local solver failed; the exact answer stands alone
    assert checked >= 3


def test_box_faces_and_proxsuite_agree():
    rng = np.random.default_rng(5)
    box = Box(states=("p", "q"), lower=(-0.3, 0.1), upper=(0.4, 0.6))
    for _ in range(10):
        jac = rng.normal(size=(2, 4))
        offset = rng.normal(size=2) * 2
        if box.signed_distance(offset[None])[0] <= 0:
            continue
        prepared = box._prepare(jac[None])
        exact = prepared.delta(offset, 0)
        solver = prepared.delta(offset, 0, use_solver=True)
        assert np.linalg.norm(exact) == pytest.approx(np.linalg.norm(solver), rel=1e-9)


# ----------------------------------------------------------------------------- the criterion
def test_a_demonstration_inside_a_set_is_found_and_one_1cm_outside_is_not(hurdle):
    scenario, _, primitive, q0, goal = hurdle
    closed, style, positions = _reproduction(primitive, 1, q0, goal)  # the 0.55 m demonstration
    peak = int(np.argmax(positions[:, 1]))
    center = positions[peak] + np.array([0.0, 0.08])  # a circle just above the path's top
    gap = float(np.min(np.linalg.norm(positions - center, axis=1)))
    inside = Ball(states=("x", "y"), center=tuple(center), radius=gap + 0.005, name="in")
    outside = Ball(states=("x", "y"), center=tuple(center), radius=gap - 0.01, name="out")
    criterion = SafetyCriterion(closed, [inside, outside], scenario.state_names)
    report = criterion.check(style, q0, goal)
    assert not report.safe
    assert peak in report.unsafe_steps["in"].tolist() or np.min(np.abs(
        report.unsafe_steps["in"] - peak)) < 30
    assert len(report.unsafe_steps["out"]) == 0
    assert report.signed_distance["out"] == pytest.approx(0.01, abs=1e-9)
    # the unsafe steps are exactly those whose sampled position is in the circle
    expected = np.flatnonzero(np.linalg.norm(positions - center, axis=1) <= gap + 0.005)
    np.testing.assert_array_equal(report.unsafe_steps["in"], expected)
    np.testing.assert_allclose(report.unsafe_times()["in"], closed.times[expected])
    # the batch path agrees, for all three demonstrations
    batch = criterion.evaluate(primitive.pdmp.style_matrix_, q0, goal)
    assert batch.unsafe_step_count[1, 0] == len(expected)
    assert batch.unsafe_step_count[1, 1] == 0
    assert batch.first_unsafe_step[1, 0] == expected[0]


def test_velocity_and_bound_sets_match_the_sampled_motion(hurdle):
    scenario, _, primitive, q0, goal = hurdle
    closed = primitive.closed_form()
    sets = [Ball(states=("x_dot", "y_dot"), center=(0.0, 0.0), radius=1.45, unsafe="outside",
                 name="speed"),
            Bounds(states=("y",), lower=(-math.inf,), upper=(0.9,), name="ceiling"),
            HalfSpace(states=("x_dot",), normal=(1.0,), offset=1.4, name="x-speed")]
    criterion = SafetyCriterion(closed, sets, scenario.state_names)
    result = criterion.evaluate(primitive.pdmp.style_matrix_, q0, goal)
    for m, style in enumerate(primitive.pdmp.style_matrix_):
        positions = closed.positions(style, q0, goal)
        velocities = closed.velocities(style, q0, goal)
        distances = trajectory_signed_distances(sets, scenario.state_names, positions,
                                                velocities)
        speed = np.linalg.norm(velocities, axis=1)
        assert result.unsafe_step_count[m, 0] == np.sum(speed >= 1.45)
        assert result.unsafe_step_count[m, 1] == np.sum(positions[:, 1] >= 0.9)
        assert result.unsafe_step_count[m, 2] == np.sum(velocities[:, 0] >= 1.4)
        for k, unsafe_set in enumerate(sets):
            assert result.signed_distance[m, k] == pytest.approx(distances[unsafe_set.label].min())
    assert result.unsafe_step_count[2, 1] > 0 and result.unsafe_step_count[0, 1] == 0


def test_margin_by_hand_for_a_ceiling(hurdle):
    """A ceiling ``y >= c``: with one style per variable the margin is, by hand,
    ``min_t (c - y_t) / |phi_y(t)|``."""
    scenario, _, primitive, q0, goal = hurdle
    closed, style, positions = _reproduction(primitive, 0, q0, goal)
    ceiling = 0.6
    criterion = SafetyCriterion(closed, [HalfSpace(states=("y",), normal=(1.0,),
                                                   offset=ceiling)], scenario.state_names)
    gain = np.abs(closed.phi_positions[:, 1, primitive.pdmp.style_slices()[1]][:, 0])
    with np.errstate(divide="ignore"):
        by_hand = np.min(np.where(gain > 0, (ceiling - positions[:, 1]) / gain, np.inf))
    margin = criterion.margin(style, q0, goal)
    assert margin.distance == pytest.approx(by_hand, rel=1e-12)
    touching = closed.positions(margin.nearest_style, q0, goal)
    assert touching[margin.step, 1] == pytest.approx(ceiling, abs=1e-12)
    assert np.max(touching[:, 1]) == pytest.approx(ceiling, abs=1e-9)


def test_margin_is_exact_and_its_nearest_style_touches_the_set(hurdle):
    scenario, _, primitive, q0, goal = hurdle
    closed, style, _ = _reproduction(primitive, 2, q0, goal)
    circle = Ball(states=("x", "y"), center=(1.0, 0.55), radius=0.1, name="circle")
    box = Box(states=("x", "y"), lower=(2.6, 0.0), upper=(2.9, 0.3), name="box")
    criterion = SafetyCriterion(closed, [circle, box], scenario.state_names)
    margin = criterion.margin(style, q0, goal)
    assert 0 < margin.distance < math.inf
    # evaluate the motion of the returned style: it touches the set, at the reported step
    touching = closed.positions(margin.nearest_style, q0, goal)
    unsafe_set = circle if margin.set_name == "circle" else box
    distances = unsafe_set.signed_distance(touching)
    assert abs(distances[margin.step]) < 1e-9 and distances.min() > -1e-9
    assert np.linalg.norm(margin.nearest_style - style) == pytest.approx(margin.distance)
    # no unsafe style is nearer: random styles strictly within the margin are all safe
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(400, style.size))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    near = style + 0.999 * margin.distance * directions * rng.uniform(0.5, 1, (400, 1)) ** 0.1
    assert np.all(criterion.evaluate(near, q0, goal).safe)
    # pruning never changes the answer: the least exact distance over every single step
    full = math.inf
    for k, unsafe_set in enumerate(criterion.unsafe_sets):
        states = criterion.projected_states(style[None], q0, goal, k)[0]
        jac = criterion._sets[k].jac
        for t in range(closed.n_steps):
            full = min(full, preimage_distance(unsafe_set, jac[t], states[t])[0])
    assert margin.distance == pytest.approx(full, rel=1e-12)


def test_batch_margins_equal_single_ones(hurdle):
    scenario, _, primitive, q0, goal = hurdle
    closed = primitive.closed_form()
    sets = [Ball(states=("x", "y"), center=(1.0, 0.55), radius=0.1),
            Ball(states=("x_dot", "y_dot"), center=(0.0, 0.0), radius=1.6, unsafe="outside"),
            Cylinder(states=("x", "y"), center=(3.0, 0.2), radius=0.1)]
    criterion = SafetyCriterion(closed, sets, scenario.state_names)
    heights = np.linspace(0.1, 1.0, 40)[:, None]
    styles = primitive.style_mapping.predict(heights).mean
    result = criterion.evaluate(styles, q0, goal, margins=True, chunk=7)
    assert np.any(~result.safe) and np.any(result.safe)
    assert np.all(result.margin[~result.safe] == 0.0)
    for b in range(0, 40, 3):
        single = criterion.margin(styles[b], q0, goal)
        assert result.margin[b] == pytest.approx(single.distance, rel=1e-12)


def test_thesis_qp_at_one_step_by_hand(hurdle):
    """Eq. 4.9 at one step with one style per variable: ``s_n = (q_us,n - psi_n) / phi_n``."""
    scenario, _, primitive, q0, goal = hurdle
    closed = primitive.closed_form()
    step, target = 400, np.array([1.4, 0.8])
    psi, _ = closed.psi(q0, goal)
    slices = primitive.pdmp.style_slices()
    gains = np.array([closed.phi_positions[step, n, slices[n]][0] for n in range(2)])
    by_hand = (target - psi[step]) / gains
    nearest = nearest_style_to_state(closed, scenario.state_names, ["x", "y"], target, q0, goal,
                                     steps=[step], regularization=0.0)
    np.testing.assert_allclose(nearest.style, by_hand, rtol=1e-8)
    np.testing.assert_allclose(closed.positions(nearest.style, q0, goal)[step], target,
                               atol=1e-8)
    assert nearest.distance < 1e-8 and nearest.nearest_step == step


@pytest.mark.parametrize("regularization, message", [
    (-1e-3, "regularization: must be >= 0, got -0.001"),
    (math.inf, "regularization: must be a finite number, got inf"),
    (True, "regularization: must be a finite number, got True"),
    ("1e-9", "regularization: must be a finite number, got '1e-9'"),
])
def test_thesis_qp_regularization_is_a_number_at_least_zero(hurdle, regularization, message):
    scenario, _, primitive, q0, goal = hurdle
    closed = primitive.closed_form()
    with pytest.raises(ValueError) as error:
        nearest_style_to_state(closed, scenario.state_names, ["x", "y"], np.array([1.0, 0.5]),
                               q0, goal, steps=[400], regularization=regularization)
    assert str(error.value) == message


def test_thesis_qp_over_all_steps_is_optimal(hurdle):
    scenario, _, primitive, q0, goal = hurdle
    closed = primitive.closed_form()
    target = np.array([1.0, 0.55])
    nearest = nearest_style_to_state(closed, scenario.state_names, ["x", "y"], target, q0, goal)

    def objective(style):  # J + const: the sum over steps of squared distances
        return float(np.sum((closed.positions(style, q0, goal) - target) ** 2))

    assert nearest.objective == pytest.approx(objective(nearest.style), rel=1e-9)
    for direction in np.eye(nearest.style.size):
        for step in (1e-3, -1e-3):
            assert objective(nearest.style + step * direction) > nearest.objective
    with pytest.raises(ValueError, match="unsafe_state"):
        nearest_style_to_state(closed, scenario.state_names, ["x", "y"], [1.0], q0, goal)
    with pytest.raises(ValueError, match="unknown state"):
        nearest_style_to_state(closed, scenario.state_names, ["x", "z"], target, q0, goal)


def test_primitive_safety_uses_the_gpr_styles(hurdle):
    scenario, _, primitive, q0, goal = hurdle
    circle = Ball(states=("x", "y"), center=(1.0, 0.55), radius=0.1)
    safety = PrimitiveSafety(primitive, [circle], scenario.state_names)
    heights = np.array([[0.1], [0.55], [0.7], [1.0]])
    styles, result = safety.evaluate_environments(heights, np.tile(q0, (4, 1)),
                                                  np.tile(goal, (4, 1)))
    for b, height in enumerate(heights[:, 0]):
        plan = primitive.plan(np.array([height]), q0, goal)
        np.testing.assert_allclose(styles[b], plan.style)
        inside = np.linalg.norm(plan.positions - [1.0, 0.55], axis=1) <= 0.1
        assert result.safe[b] == (not inside.any())
    assert result.safe.tolist() == [True, False, False, True]
