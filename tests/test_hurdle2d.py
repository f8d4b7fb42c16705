"""hurdle-2d end to end: optimizer demonstrations, zero empirical error, 200 held-out heights."""

import numpy as np
import pytest

from pdmp._primitive import learn_primitive
from planner.scenarios import load_scenario
from planner.scenarios.hurdle2d import optimize_hurdle_path, rectangle_sdf
from planner.workflow import plan_environment, validate


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("hurdle-2d")


@pytest.fixture(scope="module")
def demos(scenario, isolated_cache):
    return scenario.demonstrations(isolated_cache, progress=False)


@pytest.fixture(scope="module")
def primitive(scenario, demos):
    env_params = np.array([scenario.features(e) for e in demos.envs])
    return learn_primitive(
        demos.times, demos.positions, env_params, **scenario.primitive_settings()
    )


def test_rectangle_sdf_hand_cases():
    center, half = np.array([2.0, 0.5]), np.array([0.1, 0.5])
    points = np.array([[2.0, 1.5], [2.0, 0.5], [2.5, 0.5], [2.4, 1.4]])
    expected = [0.5, -0.1, 0.4, np.hypot(0.3, 0.4)]
    assert np.allclose(rectangle_sdf(points, center, half), expected)


def test_optimizer_demonstration_clears_the_hurdle_and_is_smooth():
    times, path = optimize_hurdle_path(
        np.zeros(2), np.array([4.0, 0.0]), 2.0, 0.1, 0.8, 0.15, 4.0, 81
    )
    sdf = rectangle_sdf(path, np.array([2.0, 0.4]), np.array([0.1, 0.4]))
    assert sdf.min() >= 0.15 - 1e-6
    assert np.allclose(path[0], [0, 0]) and np.allclose(path[-1], [4, 0])
    # optimal, not a detour: the top of the path sits just above the required clearance
    assert 0.8 + 0.15 - 1e-6 <= path[:, 1].max() < 0.8 + 0.15 + 0.05
    accel = np.diff(path, 2, axis=0) / (times[1] - times[0]) ** 2
    assert np.abs(accel).max() < 10.0


def test_demonstrations_are_cached_with_their_settings(scenario, demos, isolated_cache):
    files = list(isolated_cache.glob("demos-hurdle-2d-*.npz"))
    assert len(files) == 1
    again = scenario.demonstrations(isolated_cache, progress=False)
    assert all(np.array_equal(a, b) for a, b in zip(demos.positions, again.positions, strict=True))


def test_zero_empirical_error(scenario, demos, primitive):
    """Each training environment reproduces its own demonstration within 2 cm (LWR basis)."""
    for env, times, positions in zip(demos.envs, demos.times, demos.positions, strict=True):
        result = primitive.plan(scenario.features(env), *scenario.start_goal(env))
        reference = np.column_stack(
            [np.interp(result.times, times, positions[:, n]) for n in range(2)]
        )
        assert np.abs(result.positions - reference).max() < 0.02
        assert result.gp_variance < 1e-6
        # and the GP gives back exactly the demonstration's style
        style = primitive.style_for(scenario.features(env)).mean
        m = demos.envs.index(env)
        assert np.allclose(style, primitive.pdmp.style_matrix_[m], atol=1e-6)


def test_200_held_out_heights_all_cleared(scenario, primitive):
    report, planned = validate(scenario, primitive, 200, seed=7, progress=False)
    training = set(scenario.config.demonstrations.heights)
    assert not any(p.env["height"] in training for p in planned)
    assert report["success_rate"] == 1.0
    assert report["min_clearance_m"] >= scenario.config.validation.min_clearance
    assert report["flagged_out_of_range"] == 0


def test_far_outside_the_range_is_flagged(scenario, primitive):
    inside = plan_environment(scenario, primitive, {"height": 0.7})
    far = plan_environment(scenario, primitive, {"height": 3.0})
    assert inside.in_range and inside.evaluation.success
    assert not far.in_range
    assert far.result.gp_variance > inside.result.gp_variance


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        ({"height": float("nan")}, "height: must be a finite number, got nan"),
        ({"height": -0.2}, "height: must be >= 0"),
        ({"height": "tall"}, "height: must be a finite number, got 'tall'"),
        ({}, "height: missing"),
        ({"height": 0.5, "width": 1}, "unknown field 'width'"),
        ([], "empty list"),
    ],
)
def test_bad_environments_are_rejected(scenario, payload, message):
    with pytest.raises(ValueError, match=message):
        scenario.parse_environments(payload)


def test_wrong_number_of_env_params(primitive):
    with pytest.raises(ValueError, match="expected 1 values"):
        primitive.style_for(np.array([0.5, 0.5]))
    with pytest.raises(ValueError, match="NaN"):
        primitive.style_for(np.array([np.nan]))
