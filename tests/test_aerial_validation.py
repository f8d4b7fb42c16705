"""Held-out validation of the aerial transport: every random environment collision-free."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner.scenarios import load_scenario
from planner.scenarios.aerial.demos import demo_environments
from planner.scenarios.aerial.environment import features_matrix
from planner.scenarios.aerial.verify import EnvelopeVerifier
from planner.workflow import validate
from stack.cli import main as pdmp_main


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("aerial-transport")


@pytest.fixture(scope="module")
def primitive(scenario):
    return scenario.learn_planner(scenario.demonstrations(None, progress=False))


def _check_report(report, planned, scenario, n_envs):
    assert report["envs"] == n_envs and len(planned) == n_envs
    assert report["success_rate"] == 1.0, report["failures"]
    assert report["collision_free_rate"] == 1.0
    # the reported clearance is swept_clearance's bound (exact at the samples, minus half the
    # largest step); acceptance proves accept_margin_m with EnvelopeVerifier's tighter bound, so
    # the report may sit a little below the margin: what acceptance guarantees is checked here
    assert report["min_clearance_m"] > 0.0
    margin = scenario.config.classes.accept_margin_m
    for item in planned:
        verifier = EnvelopeVerifier(scenario.obstacles(item.env), scenario.geometry, margin)
        assert verifier.margin(item.result.positions) >= 0.0
    assert report["failures"] == []
    assert report["accepted_rate"] == 1.0
    # object-centre path length against the straight start-goal line
    ratios = report["path_over_straight"]
    assert 1.0 <= ratios["p50"] <= ratios["mean"] <= ratios["max"] < 1.8
    assert ratios["p50"] < 1.05
    assert sum(report["classes_chosen"].values()) == n_envs
    assert set(report["classes_chosen"]) == {"over", "left", "right"}
    # held out: no environment is (numerically) a training environment
    training = features_matrix(demo_environments(scenario.settings))
    tested = features_matrix([p.env for p in planned])
    gaps = np.linalg.norm(tested[:, None, :] - training[None], axis=2)
    assert gaps.min() > 1e-3
    for item in planned:
        assert item.evaluation.goal_error_m <= scenario.config.validation.goal_tolerance_m


def test_200_random_environments_are_collision_free(scenario, primitive):
    report, planned = validate(scenario, primitive, 200, seed=11, progress=False)
    _check_report(report, planned, scenario, 200)
    # the validation is not trivial: most environments need a class decision and many an
    # avoidance beyond the regression's own style
    assert report["scale"]["widened"] > 20
    assert report["flagged_out_of_range"] > 0  # far from the 24 demonstrations in feature space


def test_validate_command(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PDMP_CACHE_DIR", str(tmp_path))
    code = pdmp_main(["validate", "aerial-transport", "--envs", "40", "--seed", "5", "--json"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0
    assert report["success_rate"] == 1.0 and report["envs"] == 40
    assert report["min_clearance_m"] >= 0.0
    assert "path_over_straight" in report and report["demo_path_length_m"]["max"] < 6.6


@pytest.mark.slow
def test_2000_random_environments_are_collision_free(scenario, primitive):
    report, planned = validate(scenario, primitive, 2000, seed=2000, progress=False)
    _check_report(report, planned, scenario, 2000)
