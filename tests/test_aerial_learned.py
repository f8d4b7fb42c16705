"""The learned model carries the family: the committed space-filling + active demonstration set
(``configs/aerial-transport-active.toml``) and the learned plan, on a seeded sample.

The 2,000-environment figure is ``bench/aerial.py``'s and ``pdmp validate``'s; here a small
seeded sample (never a demonstration seed) checks that the learned plan alone (no search) flies
most of the family, that every plan names its method, and that the fallbacks cover the rest.
"""

from __future__ import annotations

import dataclasses
import json
from collections import Counter

import numpy as np
import pytest

from pdmp._config import configs_dir
from planner.scenarios import load_scenario
from planner.scenarios.aerial.active import active_cache_paths, space_filling_environments
from planner.scenarios.aerial.demos import committed_cache_dir
from planner.workflow import validate

CONFIG = configs_dir() / "aerial-transport-active.toml"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("aerial-transport", CONFIG)


@pytest.fixture(scope="module")
def primitive(scenario):
    return scenario.learn_planner(scenario.demonstrations(None, progress=False))


def test_the_committed_active_set(scenario):
    result = scenario.load_active_set(None)  # the package's data/: never re-planned
    assert result is not None and len(result.demos) <= 200
    classes = Counter(scenario.class_of(label) for label in result.demos.labels)
    assert set(classes) >= {"over", "left", "right"}
    yaws = np.array([[env["start"][3], env["goal"][3]] for env in result.demos.env])
    assert np.max(np.abs(yaws)) > 1.2  # start and goal yaw up to +-pi/2 are demonstrated
    curve = result.curve
    assert curve[0]["demos"] == scenario.config.active.n_initial
    assert curve[-1]["learned_success"] > curve[0]["learned_success"]
    # every feature varies over the set, none is left constant as in Table 3.2
    features = np.array([scenario.features(env) for env in result.demos.env])
    assert np.all(np.ptp(features, axis=0) > 0.1)


def test_the_sobol_design_is_reproducible(scenario):
    first = space_filling_environments(scenario.settings, 5, seed=0)
    again = space_filling_environments(scenario.settings, 5, seed=0)
    assert first == again and first[0]["name"].startswith("sobol-")


@pytest.mark.slow
def test_learned_success_on_a_seeded_sample(scenario, primitive):
    envs = scenario.sample_environments(80, np.random.default_rng(4242))
    learned = [scenario.plan_learned(primitive, env) for env in envs]
    ok = [scenario.learned_ok(r) and scenario.evaluate(env, r.positions).success
          for r, env in zip(learned, envs, strict=True)]
    assert np.mean(ok) >= 0.7  # measured 0.80 on 300 environments (README)
    assert all(r.method == "learned" and r.scale == 1.0 and r.timing_scale == 1.0
               for r in learned)
    report, planned = validate(scenario, primitive, 40, seed=4243, progress=False)
    assert set(report["methods"]) <= {"learned", "search", "reversed", "online", "none"}
    assert sum(report["methods"].values()) == 40
    assert report["learned_success_rate"] >= 0.6
    flown = [p for p in planned if p.result.method != "none"]
    assert all(p.evaluation.success for p in flown)


TREND = configs_dir() / "aerial-transport-active-wider-trend.toml"


@pytest.fixture(scope="module")
def trend():
    scenario = load_scenario("aerial-transport", TREND)
    return scenario, scenario.learn_planner(scenario.demonstrations(None, progress=False))


def test_the_trend_config_differs_only_in_its_gpr_and_its_fast_path_is_the_gprs(trend):
    """aerial-transport-active-wider-trend: the wider set's 200 demonstrations, the linear-mean
    GPR with noise; the learned plan's fast path (_FastClass) predicts what the GPR predicts."""
    scenario, primitive = trend
    wider = load_scenario("aerial-transport", configs_dir() / "aerial-transport-active-wider.toml")
    assert scenario.active_key() == wider.active_key()  # the same committed set
    assert (scenario.config.primitive.gp_mean, scenario.config.primitive.gp_noise) == (
        "linear", 0.01)
    envs = scenario.sample_environments(20, np.random.default_rng(5150))
    for label, member in primitive.primitives.items():
        assert member.style_mapping.mean == "linear" and member.style_mapping.noise == 0.01
        assert np.any(member.style_mapping.trend_)
        fast = primitive._fast_class(label)
        for env in envs:
            features = scenario.features(env)
            style, variance = fast.style(features)
            expected = member.style_mapping.predict(features)
            np.testing.assert_allclose(style, expected.mean, rtol=1e-9, atol=1e-9)
            assert variance == pytest.approx(expected.variance, abs=1e-9)
            if member.duration_mapping is not None:
                assert fast.duration(features) == pytest.approx(
                    max(float(member.duration_mapping.predict(features).mean[0]),
                        0.1 * member.duration_s), rel=1e-9)


@pytest.mark.slow
def test_the_trend_gpr_flies_more_of_the_family_than_the_constant_mean(trend):
    """Side by side on one seeded sample (neither a demonstration nor the tuning seed 31337):
    the linear-mean GPR with noise flies at least as much as the interpolating one, on the
    same 200 demonstrations (2,000 environments: 98.3 % against 96.55 %, README)."""
    scenario, primitive = trend
    wider = load_scenario("aerial-transport", configs_dir() / "aerial-transport-active-wider.toml")
    constant = wider.learn_planner(wider.demonstrations(None, progress=False))
    envs = scenario.sample_environments(150, np.random.default_rng(2718))

    def flown(model, planner) -> int:
        return sum(bool(model.learned_ok(r) and model.evaluate(env, r.positions).success)
                   for env in envs for r in [model.plan_learned(planner, env)])

    with_trend, without = flown(scenario, primitive), flown(wider, constant)
    # measured 147 and 145 of 150; one environment's margin may round either way on another
    # machine, so one is allowed
    assert with_trend + 1 >= without and with_trend >= 0.96 * len(envs), (with_trend, without)


CASES = configs_dir() / "aerial-transport-active-trend.toml"


@pytest.fixture(scope="module")
def cases():
    scenario = load_scenario("aerial-transport", CASES)
    return scenario, scenario.learn_planner(scenario.demonstrations(None, progress=False))


def test_the_case_config_has_its_own_committed_set_and_one_model_per_case(cases):
    """aerial-transport-active-trend: the trend config with its own active set ([active] seed
    1, planned with the trend GPR in the loop) and one PDMP + GPR per avoidance case (direction
    x yaw / no yaw) instead of per direction, plans of 401 samples. Nothing else differs."""
    scenario, primitive = cases
    trend = load_scenario("aerial-transport", TREND)
    assert scenario.config.active.seed == 1 and scenario.config.classes.by == "case"
    assert scenario.config.primitive.n_steps == 401
    assert dataclasses.replace(
        scenario.config, active=dataclasses.replace(scenario.config.active, seed=0),
        classes=dataclasses.replace(scenario.config.classes, by="direction"),
        primitive=dataclasses.replace(scenario.config.primitive, n_steps=1001),
    ) == trend.config
    assert scenario.active_key() != trend.active_key()
    result = scenario.load_active_set(None)  # the package's data/: never re-planned
    assert result is not None and len(result.demos) == 200
    # the loop planned with the trend GPR, by direction (recorded in the set, not keyed)
    _, set_json = active_cache_paths(committed_cache_dir(), scenario.active_key())
    recorded = json.loads(set_json.read_text())["settings"]["model"]
    assert recorded["primitive"]["gp_mean"] == "linear"
    assert recorded["classes"]["by"] == "direction"
    cases_met = Counter(result.demos.labels)
    assert set(primitive.primitives) == {label for label, n in cases_met.items() if n >= 2}
    assert {"over-yaw", "over-noyaw", "left-yaw", "left-noyaw", "right-yaw",
            "right-noyaw"} <= set(primitive.primitives)
    env = scenario.sample_environments(1, np.random.default_rng(77))[0]
    plan = scenario.plan_learned(primitive, env)
    assert plan.class_label in primitive.primitives and plan.method == "learned"


@pytest.mark.slow
def test_one_model_per_case_flies_at_least_as_much_as_one_per_direction(cases, trend):
    """Side by side on the sample of the test above (seed 2718, neither a demonstration, a pool
    nor the tuning seed 31337): one model per avoidance case on its own set against one per
    direction on -wider's (2,000 environments: 99.0 % against 98.3 %, README)."""
    by_case, by_direction = [], []
    for (scenario, primitive), counts in ((cases, by_case), (trend, by_direction)):
        for env in scenario.sample_environments(150, np.random.default_rng(2718)):
            plan = scenario.plan_learned(primitive, env)
            counts.append(bool(scenario.learned_ok(plan)
                               and scenario.evaluate(env, plan.positions).success))
    # measured 149 and 147 of 150; one margin may round either way on another machine
    assert sum(by_case) + 1 >= sum(by_direction) and sum(by_case) >= 0.97 * 150, (
        sum(by_case), sum(by_direction))
