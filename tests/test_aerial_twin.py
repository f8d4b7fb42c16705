"""Twin obstacles: the style is re-computed after the first box and the motion stays continuous."""

from __future__ import annotations

import numpy as np
import pytest

from planner.scenarios import load_scenario
from planner.scenarios.aerial.collision import swept_clearance
from planner.scenarios.aerial.environment import obstacles_of
from planner.scenarios.aerial.twin import example_twin_environments, passed_index, plan_twin

TWINS = {name: env["obstacles"] for name, env in example_twin_environments().items()}


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("aerial-transport")


@pytest.fixture(scope="module")
def primitive(scenario):
    return scenario.learn_planner(scenario.demonstrations(None, progress=False))


def _env(scenario, obstacles):
    (env,) = scenario.parse_environments({"start": [-3.0, 0.0, 1.0, 0.0],
                                          "goal": [3.0, 0.0, 1.0, 0.0], "obstacles": obstacles})
    return env


@pytest.mark.parametrize("name", sorted(TWINS))
def test_the_re_plan_clears_both_boxes(scenario, primitive, name):
    env = _env(scenario, TWINS[name])
    first_box, second_box = obstacles_of(env)
    twin = plan_twin(scenario, primitive, env)
    geometry = scenario.geometry
    assert twin.accepted
    assert swept_clearance(twin.positions, [first_box, second_box], geometry) >= 0.02 - 1e-9
    k = twin.switch_index
    # the first plan alone, made before the second box was observed, would hit it ...
    assert swept_clearance(twin.first.positions, [second_box], geometry) < 0.0
    # ... but not before the switch: observing it there was in time
    assert swept_clearance(twin.first.positions[:k + 1], [second_box], geometry) > 0.0
    assert twin.second.class_label != twin.first.class_label or twin.second.scale != \
        twin.first.scale
    # the switch is where the object centre passes the first box's far edge
    assert k == passed_index(env, twin.first.positions, 0, scenario.config.twin.pass_margin_m)
    assert twin.positions[k - 1, 0] <= first_box.upper[0] < twin.positions[k, 0]
    evaluation = scenario.evaluate(env, twin.positions)
    assert evaluation.success and evaluation.goal_error_m < 0.05


def test_the_trajectory_is_continuous_at_the_switch(scenario, primitive):
    env = _env(scenario, TWINS["over-then-left"])
    twin = plan_twin(scenario, primitive, env)
    k = twin.switch_index
    times, positions, velocities = twin.times, twin.positions, twin.velocities
    # the re-plan starts from the state the first plan reached, exactly
    np.testing.assert_array_equal(twin.second.positions[0], twin.first.positions[k])
    np.testing.assert_allclose(twin.second.velocities[0], twin.first.velocities[k], atol=1e-12)
    assert twin.second.times[0] == pytest.approx(twin.first.times[k], abs=1e-9)
    dt = np.diff(times)
    np.testing.assert_allclose(dt, dt[0], rtol=1e-6)  # one uniform time grid
    # no jump: the step and velocity change across the switch are like their neighbours'
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    assert steps[k - 1] == pytest.approx(steps[k - 2], rel=0.05)
    accelerations = np.linalg.norm(np.diff(velocities, axis=0), axis=1) / dt[0]
    neighbourhood = np.concatenate([accelerations[k - 20:k - 1], accelerations[k + 1:k + 20]])
    assert accelerations[k - 1] <= 2.0 * neighbourhood.max()
    # the velocities are the derivative of the positions (semi-implicit Euler) across it too
    np.testing.assert_allclose((positions[k + 1] - positions[k]) / dt[0], velocities[k + 1],
                               atol=1e-9)
    # the style really was re-computed: over the first box, left of the second
    assert (twin.first.class_label, twin.second.class_label) == ("over", "left")


def test_twin_planning_needs_two_obstacles(scenario, primitive):
    env = _env(scenario, TWINS["over-then-left"][:1])
    with pytest.raises(ValueError, match="needs two obstacles"):
        plan_twin(scenario, primitive, env)


def test_with_the_active_set_the_re_plan_is_the_models_own_where_it_can_be():
    """configs/aerial-transport-active-wider.toml (learned plan first): the re-plan after the
    first box is the learned one that rejoins the class's motion ([classes] replan_join_*): in
    the horizontal plane for the left and right passes, in the vertical plane for the pass over
    (matched in y as well, left-then-over's fell back to the search). Both boxes cleared."""
    from pdmp._config import configs_dir

    active = load_scenario("aerial-transport", configs_dir() / "aerial-transport-active-wider.toml")
    model = active.learn_planner(active.demonstrations(None, progress=False))
    methods = {}
    for name, obstacles in sorted(TWINS.items()):
        env = _env(active, obstacles)
        twin = plan_twin(active, model, env)
        assert twin.accepted and active.evaluate(env, twin.positions).success, name
        np.testing.assert_array_equal(twin.second.positions[0],
                                      twin.first.positions[twin.switch_index])
        methods[name] = (twin.first.method, twin.second.method)
    assert methods == {"left-then-over": ("learned", "learned"),
                       "over-then-left": ("learned", "learned"),
                       "over-then-right": ("learned", "learned")}
