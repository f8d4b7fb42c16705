"""Same results on every machine: decisions that do not flip on round-off.

The tests marked ``numerics`` are the numerically sensitive ones; ``.ci/run`` runs them again
under two other OpenBLAS kernels and thread counts. Each perturbs inputs by a relative 1e-9 (what
another CPU or BLAS kernel does to them) and checks that every decision stays the same: the
management loop's outcome, the safety verdicts, plan acceptance, the class and the phase chosen.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pdmp._management import ManagementError, manage_demonstrations
from pdmp._scp import solve_scp
from pdmp._ties import stable_argmin, stable_order, tie_groups
from planner.scenarios import load_scenario
from planner.scenarios.base import DemoSet

REPO = Path(__file__).resolve().parent.parent
UNSAFE = REPO / "configs/hurdle-2d-unsafe.toml"
FIG46 = REPO / "configs/hurdle-2d-fig46.toml"
RELATIVE = 1e-9

pytestmark = pytest.mark.numerics


def _perturbed(array: np.ndarray, seed: int) -> np.ndarray:
    """``array`` times ``1 + 1e-9 u`` with ``u`` uniform in [-1, 1] (fixed seed)."""
    noise = np.random.default_rng(seed).uniform(-1.0, 1.0, np.shape(array))
    return np.asarray(array, dtype=float) * (1.0 + RELATIVE * noise)


# ----------------------------------------------------------------------------- ties
def test_near_ties_go_to_the_lowest_index_whatever_the_round_off():
    values = np.array([3.0, 1.0 + 4e-9, 1.0, 2.0])
    assert stable_argmin(values) == 1  # 1 + 4e-9 and 1 tie: the first of them wins
    assert stable_argmin(values[::-1]) == 1  # reversed: index 1 holds 1.0, index 2 the other
    assert list(stable_order(values)) == [1, 2, 3, 0]
    assert list(tie_groups(values)) == [2, 0, 0, 1]
    # infinities are groups of their own (an infinite head's tolerance would swallow every
    # finite value), NaN sorts last
    assert list(tie_groups(np.array([3.0, 1.0, 1.0 + 1e-10, np.nan, np.inf, -np.inf, np.inf,
                                     2.0]))) == [3, 1, 1, 5, 4, 0, 4, 2]
    assert stable_argmin(np.array([1.0, 1.0 - 1e-6])) == 1  # a real difference still decides
    assert stable_argmin(np.array([np.inf, np.inf, 5.0])) == 2
    assert stable_argmin(np.array([np.nan, 2.0])) == 1
    with pytest.raises(ValueError, match="no value"):
        stable_argmin(np.array([]))
    rng = np.random.default_rng(0)
    for _ in range(200):  # an exact tie perturbed either way is broken the same way
        base = rng.uniform(0.1, 10.0, 5)
        base[3] = base[1] = base.min() - 0.05
        assert stable_argmin(_perturbed(base, int(rng.integers(1 << 30)))) == 1


# ----------------------------------------------------------------------------- the optimizer
def test_scp_solves_a_small_nonconvex_problem_to_its_optimum():
    # min |z - t|^2 outside the unit disk around c, t inside it: the optimum is the point of the
    # circle nearest t, c + (t - c) / |t - c|
    center, target = np.array([1.0, 0.1]), np.array([1.2, 0.1])

    def g(z):
        return np.array([np.linalg.norm(z - center) - 1.0])

    def jac(z):
        return ((z - center) / np.linalg.norm(z - center))[None]

    result = solve_scp(2.0 * np.eye(2), -2.0 * target, g, jac, np.array([1.3, 0.4]))
    assert result.converged and result.violation <= 1e-9
    np.testing.assert_allclose(result.z, [2.0, 0.1], atol=1e-6)


def test_scp_reports_an_infeasible_problem():
    def g(z):  # z >= 1 and z <= -1 at once
        return np.array([z[0] - 1.0, -1.0 - z[0]])

    def jac(z):
        return np.array([[1.0], [-1.0]])

    result = solve_scp(np.eye(1), np.zeros(1), g, jac, np.zeros(1), max_iterations=50)
    assert not result.converged and result.violation > 0.5


def test_hurdle_demonstrations_do_not_depend_on_round_off_of_their_reference():
    """The generator's answer moves by round-off when its input does (SLSQP jumped 6.6 cm)."""
    scenario = load_scenario("hurdle-2d", UNSAFE)
    circle = scenario.unsafe_sets()
    _, reference = scenario.make_demonstration({"height": 0.55})
    for height in (0.48442211055276385, 0.6336683417085427):
        _, first = scenario.make_demonstration({"height": height}, circle, reference)
        _, second = scenario.make_demonstration({"height": height * (1 + RELATIVE)}, circle,
                                                _perturbed(reference, 3))
        assert float(np.max(np.abs(first - second))) < 1e-6


# ----------------------------------------------------------------------------- management
def _perturbed_demos(demos: DemoSet, seed: int) -> DemoSet:
    return DemoSet(demos.envs, demos.times,
                   [_perturbed(q, seed + i) for i, q in enumerate(demos.positions)], demos.labels)


@pytest.mark.parametrize("config", [UNSAFE, FIG46], ids=["unsafe-circle", "fig46"])
def test_the_management_outcome_survives_perturbed_demonstrations(config):
    scenario = load_scenario("hurdle-2d", config)
    demos = scenario.demonstrations(None, progress=False)
    safety = scenario.config.safety
    outcomes = []
    for seed in (None, 11):
        start = demos if seed is None else _perturbed_demos(demos, seed)
        result = manage_demonstrations(scenario, start, scenario.unsafe_sets(),
                                       safety.management,
                                       constrained=safety.constrain_demonstrations)
        report = result.report
        outcomes.append((report["final_unsafe"], report["removed"], report["added"]))
    (unsafe_a, removed_a, added_a), (unsafe_b, removed_b, added_b) = outcomes
    assert unsafe_a == unsafe_b == 0
    assert abs(removed_a - removed_b) <= 1 and abs(added_a - added_b) <= 1


def _tight_hurdle(clearance_m: float):
    scenario = load_scenario("hurdle-2d", UNSAFE)
    safety = replace(scenario.config.safety, generator_clearance=clearance_m)
    scenario.config = replace(scenario.config, safety=safety)
    return scenario


def test_a_stall_next_to_demonstrations_is_fixed_by_a_stricter_clearance():
    """The hole behind the 'could not produce ... :' error with nothing after the colon.

    Demonstrations that pass the circle by 1 mm, spread at least 15 % of the range apart: soon
    every unsafe environment lies next to a demonstration and none is unsafe itself, so nothing
    can be added. The loop used to give up there with an empty reason; now it remakes the
    neighbours farther from the circle and converges.
    """
    scenario = _tight_hurdle(0.001)
    demos = scenario.demonstrations(None, progress=False)
    settings = replace(scenario.config.safety.management, min_separation=0.15,
                       max_iterations=10, new_per_iteration=2)
    result = manage_demonstrations(scenario, demos, scenario.unsafe_sets(), settings)
    report = result.report
    assert report["final_unsafe"] == 0
    stricter = [entry for entry in report["added_demos"] if entry["reason"] == "stricter-clearance"]
    assert stricter and all("clearance x" in entry["strategy"] for entry in stricter)
    assert {"stricter-clearance"} <= {entry["reason"] for entry in report["removed_demos"]}


def test_a_stall_that_cannot_be_fixed_says_what_was_tried():
    scenario = _tight_hurdle(0.001)
    demos = scenario.demonstrations(None, progress=False)
    settings = replace(scenario.config.safety.management, min_separation=0.3,
                       max_iterations=10, new_per_iteration=2)
    with pytest.raises(ManagementError) as error:
        manage_demonstrations(scenario, demos, scenario.unsafe_sets(), settings)
    message = str(error.value)
    assert not message.rstrip().endswith(":")
    assert "tried, per environment, each initial guess, a stricter clearance" in message
    assert "already remade with x8 the generator clearance" in message


# ----------------------------------------------------------------------------- verdicts
def test_safety_verdicts_and_plan_acceptance_survive_perturbed_inputs():
    from pdmp._management import check_range
    from pdmp._primitive import learn_primitive

    scenario = load_scenario("hurdle-2d", UNSAFE)
    demos = scenario.demonstrations(None, progress=False)
    features = np.array([scenario.features(env) for env in demos.envs])
    settings = scenario.primitive_settings()
    primitive = learn_primitive(demos.times, demos.positions, features, **settings)
    shaken = learn_primitive(demos.times, [_perturbed(q, 5) for q in demos.positions],
                             _perturbed(features, 6), **settings)
    envs = scenario.environment_range(200, "grid", 0)
    _, base = check_range(scenario, primitive, scenario.unsafe_sets(), envs)
    _, other = check_range(scenario, shaken, scenario.unsafe_sets(), envs)
    assert 0 < int(np.sum(~base.safe)) < len(envs)  # a real mix of verdicts
    np.testing.assert_array_equal(base.safe, other.safe)
    for env in envs[::10]:
        q0, goal = scenario.start_goal(env)
        a = scenario.evaluate(env, primitive.plan(scenario.features(env), q0, goal).positions)
        b = scenario.evaluate(env, shaken.plan(_perturbed(scenario.features(env), 7), q0,
                                               goal).positions)
        assert a.success == b.success


def test_the_aerial_class_choice_survives_perturbed_features():
    scenario = load_scenario("aerial-transport")
    planner = scenario.learn_planner(scenario.demonstrations(None, progress=False))
    envs = scenario.sample_environments(40, np.random.default_rng(123))
    orders = set()
    for i, env in enumerate(envs):
        features = scenario.features(env)
        order = planner.class_order(features)
        assert order == planner.class_order(_perturbed(features, i))
        orders.add(order[0])
    assert len(orders) > 1  # the sample exercises more than one class


def _perturbed_env(env, seed: int):
    """Every number of an environment (start, goal, obstacles) moved by 1e-9 relative."""
    rng = np.random.default_rng(seed)

    def move(value):
        if isinstance(value, dict):
            return {key: move(item) for key, item in value.items()}
        if isinstance(value, list):
            return [move(item) for item in value]
        if isinstance(value, float):
            return value * (1.0 + 1e-9 * rng.uniform(-1.0, 1.0))
        return value

    return move(json.loads(json.dumps(env)))


def test_the_aerial_learned_plans_acceptance_survives_perturbed_environments():
    """The learned plan's class, its verification on the bodies and the variance gate decide
    the same on environments moved by 1e-9 relative (a plan whose certified clearance lay
    within round-off of the margin could flip either way, both safe: the margin is > 0)."""
    scenario = load_scenario("aerial-transport")
    planner = scenario.learn_planner(scenario.demonstrations(None, progress=False))
    envs = scenario.sample_environments(30, np.random.default_rng(321))
    outcomes = []
    for i, env in enumerate(envs):
        decided = []
        for version in (env, _perturbed_env(env, i)):
            result = scenario.plan_learned(planner, version)
            decided.append((result.class_label, bool(result.accepted),
                            scenario.learned_ok(result)))
        assert decided[0] == decided[1], (i, decided)
        outcomes.append(decided[0])
    assert {accepted for _, accepted, _ in outcomes} == {True, False}  # both sides are exercised
    assert len({label for label, _, _ in outcomes}) > 1


def test_the_tracks_phase_decision_survives_perturbed_features():
    from pdmp._segmented import NearestCentroid

    rng = np.random.default_rng(2)
    features = rng.normal(size=(12, 3))
    labels = ["U", "P", "S", "U"] * 3
    decider = NearestCentroid().fit(features, labels)
    for i, sample in enumerate(rng.normal(size=(200, 3))):
        assert decider.predict(sample) == decider.predict(_perturbed(sample, i))
    # an exact tie between two centroids is broken by their order, not by round-off
    tie = NearestCentroid().fit(np.array([[-1.0], [1.0]]), ["left", "right"])
    for seed in range(20):
        assert tie.predict(_perturbed(np.array([1e-14]), seed)) == "left"


def test_the_aerial_cylinder_management_survives_perturbed_demonstrations():
    """Thesis 4.3.2 from the committed cache: the same outcome from round-off-perturbed demos.

    A different path through the loop would ask for demonstrations no cache holds (planning is
    off here), so this also checks that the loop's requests do not depend on round-off.
    """
    world = load_scenario("aerial-transport").with_cylinder()
    demos = world.demonstrations(None, progress=False)
    outcomes = []
    for start in (demos, _perturbed_demos(demos, 21)):
        managed = world.manage_demonstrations(start, world.unsafe_sets(), plan_missing=False)
        outcomes.append({label: (result.report["final_unsafe"], result.report["removed"],
                                 result.report["added"])
                         for label, result in managed.results.items()})
    assert outcomes[0] == outcomes[1]
    assert all(final == 0 for final, _, _ in outcomes[0].values())
    assert outcomes[0]["right"][1] >= 1  # the right-class demonstrations were replaced
