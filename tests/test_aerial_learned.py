"""The learned model carries the family: the committed space-filling + active demonstration set
(``configs/aerial-transport-active.toml``) and the learned plan, on a seeded sample.

The 2,000-environment figure is ``bench/aerial.py``'s and ``pdmp validate``'s; here a small
seeded sample (never a demonstration seed) checks that the learned plan alone (no search) flies
most of the family, that every plan names its method, and that the fallbacks cover the rest.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from pdmp._config import configs_dir
from planner.scenarios import load_scenario
from planner.scenarios.aerial.active import space_filling_environments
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
