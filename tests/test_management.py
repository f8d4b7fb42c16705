"""Demonstration management (thesis 4.2) on hurdle-2d: the unsafe circle, Fig. 4.6, the CLI."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pdmp._management import (
    ManagedScenario,
    ManagementError,
    ManagementSettings,
    demonstration_clearance,
    manage_demonstrations,
    validate_safety,
)
from pdmp._model_io import load_model
from pdmp._safety import Ball, Box
from planner.scenarios import load_scenario
from planner.scenarios.demo_cache import load_demos
from planner.scenarios.hurdle2d import Hurdle2D
from stack.cli import main

pytestmark = pytest.mark.numerics  # the loop's path is what round-off used to change

REPO = Path(__file__).resolve().parent.parent
UNSAFE = REPO / "configs/hurdle-2d-unsafe.toml"
FIG46 = REPO / "configs/hurdle-2d-fig46.toml"


@pytest.fixture(scope="session")
def demo_cache(tmp_path_factory) -> Path:
    """One demonstration cache for the session (the same optimizer runs are not repeated)."""
    return tmp_path_factory.getbasetemp() / "pdmp-demo-cache"


def _run(config: Path, cache: Path, **overrides):
    scenario = load_scenario("hurdle-2d", config)
    demos = scenario.demonstrations(cache, progress=False)
    settings = replace(scenario.config.safety.management, **overrides)
    result = manage_demonstrations(scenario, demos, scenario.unsafe_sets(), settings,
                                   constrained=scenario.config.safety.constrain_demonstrations)
    return scenario, demos, result


@pytest.fixture(scope="module")
def unsafe_run(demo_cache):
    return _run(UNSAFE, demo_cache)


@pytest.fixture(scope="module")
def fig46_run(demo_cache):
    return _run(FIG46, demo_cache)


# ----------------------------------------------------------------------------- the scenario side
def test_hurdle_is_a_managed_scenario_with_a_range():
    scenario = load_scenario("hurdle-2d", UNSAFE)
    assert isinstance(scenario, ManagedScenario)
    grid = scenario.environment_range(5, "grid", 0)
    assert [env["height"] for env in grid] == pytest.approx([0.1, 0.325, 0.55, 0.775, 1.0])
    sample = scenario.environment_range(50, "sample", 3)
    heights = np.array([env["height"] for env in sample])
    assert np.all((heights >= 0.1) & (heights <= 1.0)) and len(set(heights)) == 50
    assert scenario.environment_range(50, "sample", 3) == sample
    with pytest.raises(ValueError, match="method"):
        scenario.environment_range(5, "dense", 0)
    with pytest.raises(ValueError, match="sampling"):
        ManagementSettings(sampling="dense")
    with pytest.raises(ValueError, match="min_separation"):
        ManagementSettings(min_separation=0.0)


def test_generator_keeps_out_of_the_circle_on_the_reference_side():
    scenario = load_scenario("hurdle-2d", UNSAFE)
    circle = scenario.unsafe_sets()[0]
    env = {"height": 0.55}
    _, plain = scenario.make_demonstration(env)
    assert circle.signed_distance(plain).min() < 0  # the original demonstration invades it
    below = plain.copy()
    below[:, 1] = np.minimum(below[:, 1], 0.3)  # a reference passing under the circle
    above = plain + np.array([0.0, 0.4])  # and one passing over it
    for reference, over in ((below, False), (above, True)):
        times, positions = scenario.make_demonstration(env, [circle], reference)
        clearance = demonstration_clearance(scenario, [circle], times, positions)["circle"]
        assert clearance >= 0.9 * scenario.config.safety.generator_clearance
        at_circle = np.interp(1.0, positions[:, 0], positions[:, 1])
        assert (at_circle > 0.55) == over
        assert scenario.evaluate(env, positions).clearance_m >= 0.15 - 1e-6  # still clears


# ----------------------------------------------------------------------------- thesis 4.3.1
def test_unsafe_circle_removes_the_second_demonstration(unsafe_run):
    scenario, demos, result = unsafe_run
    report = result.report
    assert [env["height"] for env in demos.envs] == [0.1, 0.55, 1.0]
    assert report["initial_unsafe_demos"] == [{"height": 0.55}]  # only the second one invades
    first_removal = report["removed_demos"][0]
    assert first_removal == {"env": {"height": 0.55}, "reason": "unsafe", "origin": "original",
                             "iteration": 1}
    assert report["initial_unsafe"] > 0 and report["added"] >= 3 and report["removed"] >= 1
    assert report["removed"] == len(report["removed_demos"])
    assert report["added"] == len(report["added_demos"])
    assert len(result.demos) == 3 - report["removed"] + report["added"]
    assert report["final_unsafe"] == 0
    assert 1 <= report["iterations"] <= scenario.config.safety.management.max_iterations
    assert report["criterion_s"] > 0 and report["generator_s"] > 0
    assert report["final_min_margin"] > 0  # every style over the range keeps off the circle
    # every demonstration added was made with the circle as a constraint and is safe
    for record in result.records:
        if record.origin != "original":
            assert record.constrained
            clearance = demonstration_clearance(scenario, scenario.unsafe_sets(),
                                                record.times, record.positions)
            assert clearance["circle"] > 0


def test_after_management_1000_random_heights_clear_the_hurdle_and_the_circle(unsafe_run):
    scenario, _, result = unsafe_run
    before = validate_safety(scenario, result.initial_primitive, scenario.unsafe_sets(), 1000, 7)
    after = validate_safety(scenario, result.primitive, scenario.unsafe_sets(), 1000, 7)
    assert before["unsafe"] > 100  # the original primitive runs into the circle
    assert after["unsafe"] == 0  # exact check of every step against the circle
    assert after["failures"] == 0  # and the scenario's own check: clears the hurdle, at goal
    assert after["min_clearance_m"] >= scenario.config.validation.min_clearance
    assert after["min_unsafe_set_distance"] > 0


# ----------------------------------------------------------------------------- thesis Fig. 4.6
def test_fig46_every_demonstration_safe_but_generalization_unsafe_is_fixed(fig46_run):
    scenario, demos, result = fig46_run
    circle = scenario.unsafe_sets()
    for times, positions in zip(demos.times, demos.positions, strict=True):
        assert demonstration_clearance(scenario, circle, times, positions)["circle"] > 0
    report = result.report
    assert report["initial_unsafe_demos"] == []  # every style of a demonstration is safe too
    assert report["history"][0]["unsafe_environments"] > 10  # yet generalization is not
    unsafe_heights = validate_safety(scenario, result.initial_primitive, circle, 400, 3)
    assert unsafe_heights["unsafe"] > 0 and all(
        0.55 < env["height"] < 1.0 for env in unsafe_heights["unsafe_examples"])
    assert report["removed"] == 0 and report["added"] >= 1
    assert report["final_unsafe"] == 0
    after = validate_safety(scenario, result.primitive, circle, 1000, 11)
    assert after["unsafe"] == 0 and after["failures"] == 0


# ----------------------------------------------------------------------------- bounds and errors
def test_the_loop_stops_at_its_bound_with_what_remains(demo_cache):
    with pytest.raises(ManagementError) as error:
        _run(UNSAFE, demo_cache, max_iterations=1)
    message = str(error.value)
    assert "did not converge in 1 iterations" in message and "circle" in message
    assert error.value.report["iterations"] == 1 and len(error.value.report["history"]) == 1
    assert error.value.remaining and all(0.4 < env["height"] < 0.9
                                         for env in error.value.remaining)
    assert len(error.value.records) == 3
    assert "tried: 0 demonstration(s) removed, 0 added" in message  # stopped before any fix
    with pytest.raises(ManagementError) as error:
        _run(UNSAFE, demo_cache, max_iterations=2)
    message = str(error.value)
    assert "did not converge in 2 iterations" in message, message
    tried = message.split("tried: ", 1)[1]
    assert tried.startswith(f"{error.value.report['removed']} demonstration(s) removed, "
                            f"{error.value.report['added']} added (by request: "), tried
    assert "by strategy: " in tried and "from " in tried, tried  # e.g. "from the nearest ..."


class _CarelessHurdle(Hurdle2D):
    """A generator that ignores the unsafe sets it is given (e.g. an outdated planner)."""

    def make_demonstration(self, env, unsafe_sets=(), initial_guess=None):
        return super().make_demonstration(env)


def test_a_generator_that_cannot_produce_a_safe_demonstration_gives_a_clear_error(demo_cache):
    base = load_scenario("hurdle-2d", UNSAFE)
    scenario = _CarelessHurdle(base.config, base.config_path)
    demos = scenario.demonstrations(demo_cache, progress=False)
    with pytest.raises(ManagementError) as error:
        manage_demonstrations(scenario, demos, scenario.unsafe_sets(),
                              replace(base.config.safety.management, max_iterations=2))
    message = str(error.value)
    assert any(phrase in message for phrase in (
        "could not produce a safe demonstration", "safe demonstration(s) left",
        "the generator failed"))
    assert "its demonstration enters circle" in message
    failures = error.value.report["generator_failures"]
    assert failures and {"height": 0.55} in [f["env"] for f in failures]
    assert error.value.report["final_unsafe"] > 0


class _StubbornHurdle(Hurdle2D):
    """A generator that finds no path with the sets for heights in (0.5, 0.8)."""

    def make_demonstration(self, env, unsafe_sets=(), initial_guess=None):
        if unsafe_sets and 0.5 < env["height"] < 0.8:
            raise RuntimeError("no path here")
        return super().make_demonstration(env, unsafe_sets, initial_guess)


def test_a_neighbour_taken_for_a_failed_request_is_never_a_request_still_to_come(demo_cache):
    """On a coarse range, the nearest environment that keeps min_separation from the
    demonstrations made so far is often the very environment of a later request of the same
    iteration: it was then made twice, and the refit failed on a singular kernel matrix
    ("environments 3 and 4 are identical")."""
    base = load_scenario("hurdle-2d", UNSAFE)
    scenario = _StubbornHurdle(base.config, base.config_path)
    demos = scenario.demonstrations(demo_cache, progress=False)
    settings = replace(base.config.safety.management, n_environments=10, min_separation=0.05,
                       max_iterations=6)
    result = manage_demonstrations(scenario, demos, scenario.unsafe_sets(), settings)
    assert result.report["final_unsafe"] == 0
    heights = [env["height"] for env in result.demos.envs]
    assert len(set(heights)) == len(heights)
    assert any("neighbouring environment" in added["strategy"]
               for added in result.report["added_demos"])
    assert not any(0.5 < h < 0.8 for h in heights)


def test_the_real_optimizer_failing_everywhere_gives_a_clear_error(demo_cache):
    """An unsafe dock around the goal: no demonstration can end safely."""
    scenario = load_scenario("hurdle-2d", UNSAFE)
    demos = scenario.demonstrations(demo_cache, progress=False)
    dock = Box(states=("x", "y"), lower=(3.85, -0.3), upper=(4.3, 0.3), name="dock")
    settings = replace(scenario.config.safety.management, max_iterations=3, new_per_iteration=1)
    with pytest.raises(ManagementError) as error:
        manage_demonstrations(scenario, demos, [dock], settings)
    message = str(error.value)
    assert "only 0 safe demonstration(s) left" in message
    assert "the goal [4.0, 0.0] (at rest) lies in unsafe set 'dock'" in message
    assert error.value.report["history"][0]["unsafe_demos"] == [{"height": h}
                                                                for h in (0.1, 0.55, 1.0)]
    failures = error.value.report["generator_failures"]
    assert failures
    for failure in failures:  # each initial guess, then the stricter clearance, each with why
        tries = failure["error"].split("; from ")
        assert len(tries) >= 2 and failure["error"].startswith("from ")
        assert "clearance x2" in failure["error"] and "lies in unsafe set 'dock'" in tries[-1]


def test_management_needs_unsafe_sets_and_a_generator(demo_cache):
    scenario = load_scenario("hurdle-2d", UNSAFE)
    demos = scenario.demonstrations(demo_cache, progress=False)
    with pytest.raises(ValueError, match="no unsafe set"):
        manage_demonstrations(scenario, demos, [])

    class NoGenerator:
        name, state_names = "none", ("x", "y")

    with pytest.raises(TypeError, match="ManagedScenario"):
        manage_demonstrations(NoGenerator(), demos, [Ball(states=("x", "y"), center=(0, 0),
                                                          radius=1.0)])


# ----------------------------------------------------------------------------- the CLI
def _last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_cli_runs_the_loop_saves_the_model_and_plots(tmp_path, monkeypatch, capsys, demo_cache):
    monkeypatch.setenv("PDMP_CACHE_DIR", str(demo_cache))
    model = tmp_path / "managed.npz"
    code = main(["safety", "hurdle-2d", "--config", str(FIG46), "--out", str(model),
                 "--plot", str(tmp_path / "plots"), "--validate", "50", "--json"])
    report = _last_json(capsys)
    assert code == 0
    for key in ("removed", "added", "iterations", "final_unsafe", "criterion_s", "generator_s",
                "removed_demos", "added_demos", "validation", "plots"):
        assert key in report
    assert report["final_unsafe"] == 0 and report["removed"] == 0 and report["added"] >= 1
    assert report["validation"]["unsafe"] == 0 and report["validation"]["envs"] == 50
    scenario = load_scenario("hurdle-2d", FIG46)
    primitive, meta = load_model(model, "hurdle-2d", scenario.config_hash)
    extra = meta["extra"]
    assert extra["managed"] and len(extra["demo_envs"]) == report["final_demos"]
    assert extra["unsafe_sets"]["unsafe_sets"][0]["name"] == "circle"
    assert primitive.pdmp.n_demos == report["final_demos"]
    demos = load_demos(tmp_path / extra["demos_file"], "hurdle-2d", extra["demos_settings_hash"])
    assert demos is not None and len(demos["positions"]) == report["final_demos"]
    for name in ("style_space", "trajectories"):
        assert Path(report["plots"][name]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_rejects_a_bad_spec_and_a_missing_one(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PDMP_CACHE_DIR", str(tmp_path / "cache"))
    spec = tmp_path / "bad.json"
    spec.write_text(json.dumps({"unsafe_sets": [{"type": "ball", "states": ["x", "y"],
                                                 "center": [1, 0.5], "radius": -1}]}))
    assert main(["safety", "hurdle-2d", "--unsafe", str(spec), "--json"]) == 2
    assert "unsafe_sets[0].radius" in _last_json(capsys)["error"]
    assert main(["safety", "hurdle-2d", "--json"]) == 2  # hurdle-2d.toml has no [safety]
    assert "no unsafe sets" in _last_json(capsys)["error"]
