"""Aerial-transport environments: file parsing, features, and the seeded random family."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from planner.scenarios.aerial.environment import (
    FEATURE_NAMES,
    features,
    load_environments,
    obstacles_of,
    parse_environments,
    primary_obstacle,
    save_environments,
)
from planner.scenarios.aerial.family import draw_environment, sample_environments
from planner.scenarios.aerial.geometry import Box, Cylinder, clearance
from planner.scenarios.aerial.planning import has_path
from planner.scenarios.aerial.settings import AerialSettings, EnvironmentFamily

VALID = {
    "start": [-3.0, 0.0, 1.0, 0.1],
    "goal": [3.0, 0.0, 1.0, -0.2],
    "obstacles": [
        {"box": {"center": [0.5, 0.3, 0.4], "half_size": [0.25, 0.5, 0.4]}},
        {"cylinder": {"center": [1.5, -1.5], "radius": 0.2, "z_min": 0.0, "z_max": 2.0}},
    ],
}


def mutated(path, value):
    """A copy of VALID with the entry at ``path`` (keys and indices) replaced or deleted."""
    env = copy.deepcopy(VALID)
    target = env
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return env


def test_a_valid_environment_parses_to_its_canonical_form():
    (env,) = parse_environments(VALID)
    assert env == VALID
    assert json.loads(json.dumps(env)) == env
    obstacles = obstacles_of(env)
    assert obstacles == (Box((0.5, 0.3, 0.4), (0.25, 0.5, 0.4)),
                         Cylinder((1.5, -1.5), 0.2, 0.0, 2.0))
    # integers are accepted and become floats
    env_int = mutated(("start",), [-3, 0, 1, 0])
    assert parse_environments(env_int)[0]["start"] == [-3.0, 0.0, 1.0, 0.0]


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("goal",), KeyError, "env.goal: missing"),
        (("obstacles",), KeyError, "env.obstacles: missing"),
        (("colour",), "red", "env.colour: unknown key"),
        (("start",), [0.0, 0.0, 1.0],
         r"env.start: must be a list of 4 finite numbers, got \[0.0, 0.0, 1.0\]"),
        (("start",), "here", "env.start: must be a list of 4 finite numbers, got 'here'"),
        (("start", 1), float("nan"), r"env.start\[1\]: must be a finite number, got nan"),
        (("goal", 2), float("inf"), r"env.goal\[2\]: must be a finite number, got inf"),
        (("goal", 3), True, r"env.goal\[3\]: must be a finite number, got True"),
        (("obstacles",), {"box": {}}, "env.obstacles: expected a list"),
        (("obstacles", 0, "box", "half_size"), [0.2, -0.1, 0.3],
         r"env.obstacles\[0\].box.half_size: must be > 0, got \["),
        (("obstacles", 0, "box", "half_size"), [0.2, 0.0, 0.3],
         r"env.obstacles\[0\].box.half_size: must be > 0, got \["),
        (("obstacles", 0, "box", "center"), [0.0, "x", 0.0],
         r"env.obstacles\[0\].box.center\[1\]: must be a finite number, got \'x\'"),
        (("obstacles", 0, "box", "center"), [0.0, 0.0],
         r"env.obstacles\[0\].box.center: must be a list of 3 finite numbers"),
        (("obstacles", 0, "box", "half_size"), KeyError,
         r"env.obstacles\[0\].box.half_size: missing"),
        (("obstacles", 1, "cylinder", "radius"), -0.2,
         r"env.obstacles\[1\].cylinder.radius: must be > 0, got -0.2"),
        (("obstacles", 1, "cylinder", "z_max"), -1.0,
         r"env.obstacles\[1\].cylinder.z_max: must exceed z_min"),
        (("obstacles", 1, "cylinder", "z_min"), float("nan"),
         r"env.obstacles\[1\].cylinder.z_min: must be a finite number, got nan"),
        (("obstacles", 1), {"sphere": {"center": [0, 0, 0]}},
         r"env.obstacles\[1\].sphere: unknown obstacle type"),
        (("obstacles", 1), {"box": {"center": [0, 0, 0], "half_size": [1, 1, 1]}, "cylinder": {}},
         r"env.obstacles\[1\]: expected an object with exactly one key"),
        (("goal", 0), 4.0, r"env.goal\[0\]: x = 4.0 is outside the bounds"),
        (("start", 2), 0.1, r"env.start\[2\]: z = 0.1 is outside the bounds"),
        (("start",), [0.5, 0.3, 0.7, 0.0],
         r"env.start: the transport envelope is inside obstacles\[0\]"),
        (("goal",), [1.5, -1.3, 1.0, 0.0],
         r"env.goal: the transport envelope is inside obstacles\[1\]"),
        (("name",), 3, "env.name: expected a string"),
    ],
)
def test_malformed_environments_are_rejected_naming_the_field(path, value, message):
    with pytest.raises(ValueError, match=message):
        parse_environments(mutated(path, value))


def test_errors_in_a_list_name_the_element():
    broken = mutated(("obstacles", 0, "box", "half_size"), [0.2, -0.1, 0.3])
    message = r"^env\[2\]\.obstacles\[0\]\.box\.half_size: must be > 0, got "
    with pytest.raises(ValueError, match=message):
        parse_environments([VALID, VALID, broken])
    with pytest.raises(ValueError, match="env: the list of environments is empty"):
        parse_environments([])
    with pytest.raises(ValueError, match="env: expected an object or a list"):
        parse_environments("start")


def test_environment_files_round_trip_and_report_the_file(tmp_path):
    path = save_environments([VALID, VALID], tmp_path / "envs.json")
    assert load_environments(path) == [VALID, VALID]
    bad = tmp_path / "bad.json"
    bad.write_text('{"start": [-3, NaN, 1, 0], "goal": [3, 0, 1, 0], "obstacles": []}')
    # strict JSON refuses the NaN before the field check (pdmp._config's reader)
    with pytest.raises(ValueError,
                       match=r"bad.json: .*(must be a finite number|NaN is not allowed)"):
        load_environments(bad)
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_environments(tmp_path / "broken.json")


def test_features_by_hand():
    # box x in [0.25, 0.75] (3.25..3.75 ahead of the start), y in [-0.2, 0.8], z in [0, 0.8];
    # the start-goal line is at y = 0, z = 1
    np.testing.assert_allclose(features(VALID), [3.25, 3.75, 0.8, -0.2, -0.2, -1.0, 0.1, -0.2],
                               atol=1e-12)
    assert len(FEATURE_NAMES) == 8


def test_features_use_the_nearest_obstacle_ahead():
    env = copy.deepcopy(VALID)
    env["obstacles"] = [
        {"box": {"center": [-3.4, 2.0, 0.5], "half_size": [0.05, 0.1, 0.5]}},   # behind the start
        {"box": {"center": [1.0, 0.0, 0.5], "half_size": [0.2, 0.2, 0.5]}},     # second ahead
        {"cylinder": {"center": [-1.0, 0.5], "radius": 0.3, "z_min": 0.2, "z_max": 1.5}},  # first
    ]
    index, obstacle = primary_obstacle(env)
    assert index == 2 and isinstance(obstacle, Cylinder)
    np.testing.assert_allclose(features(env), [1.7, 2.3, 0.8, 0.2, 0.5, -0.8, 0.1, -0.2],
                               atol=1e-12)
    env["obstacles"] = env["obstacles"][:1]
    with pytest.raises(ValueError, match="no obstacle ahead"):
        features(env)


def test_features_follow_the_travel_heading():
    # travelling along +y: "left" is -x; heights are relative to a rising start-goal line
    env = {"start": [0.0, -2.0, 1.0, math.pi / 2], "goal": [0.0, 2.0, 2.0, math.pi / 2],
           "obstacles": [{"box": {"center": [-0.5, 0.0, 0.5], "half_size": [0.3, 0.1, 0.5]}}]}
    np.testing.assert_allclose(features(env), [1.9, 2.1, 0.8, 0.2, -0.5, -1.5, 0.0, 0.0],
                               atol=1e-12)


def test_the_random_family_is_seeded_and_respects_its_ranges():
    settings = AerialSettings()
    family = settings.environment_family
    first = sample_environments(np.random.default_rng(11), 40, settings)
    again = sample_environments(np.random.default_rng(11), 40, settings)
    other = sample_environments(np.random.default_rng(12), 40, settings)
    assert first == again
    assert first != other
    on_floor = 0
    for env in first:
        parse_environments(env)  # valid, start and goal collision-free
        start, goal = np.array(env["start"]), np.array(env["goal"])
        assert start[0] == family.start_x_m and goal[0] == family.goal_x_m
        for pose in (start, goal):
            assert family.endpoint_y_m[0] <= pose[1] <= family.endpoint_y_m[1]
            assert family.endpoint_z_m[0] <= pose[2] <= family.endpoint_z_m[1]
            assert family.endpoint_yaw_rad[0] <= pose[3] <= family.endpoint_yaw_rad[1]
        (box,) = obstacles_of(env)
        region = np.array([family.obstacle_x_m, family.obstacle_y_m, family.obstacle_z_m])
        assert np.all(box.lower >= region[:, 0] - 1e-12)
        assert np.all(box.upper <= region[:, 1] + 1e-12)
        assert np.all(np.array(box.half_size) >= np.array(family.half_size_min_m))
        assert np.all(np.array(box.half_size) <= np.array(family.half_size_max_m))
        on_floor += box.lower[2] == family.obstacle_z_m[0]
        assert features(env).shape == (8,)
    assert 5 < on_floor < 35  # both resting and floating boxes occur


def test_held_out_sampling_excludes_the_training_environments():
    settings = AerialSettings()
    training = sample_environments(np.random.default_rng(5), 6, settings)
    held_out = sample_environments(np.random.default_rng(5), 6, settings, exclude=training)
    assert not any(env in training for env in held_out)
    # a seed stream that starts with the training draws skips exactly those
    distances = [np.min(np.linalg.norm([features(t) - features(h) for t in training], axis=1))
                 for h in held_out]
    assert min(distances) > 1e-6


def test_rejection_drops_colliding_starts():
    # obstacles allowed right next to the start: some draws collide and must be rejected
    family = EnvironmentFamily(obstacle_x_m=(-3.4, -2.0), obstacle_y_m=(-1.0, 1.0),
                               obstacle_z_m=(0.0, 2.0), endpoint_yaw_rad=(0.0, 0.0),
                               half_size_max_m=(0.6, 1.0, 1.0))
    settings = AerialSettings(environment_family=family)
    rng = np.random.default_rng(0)
    raw = [draw_environment(rng, settings) for _ in range(50)]
    colliding = [env for env in raw
                 if clearance(np.array([env["start"]]), obstacles_of(env))[0] < 0]
    assert len(colliding) > 5
    accepted = sample_environments(np.random.default_rng(0), 20, settings)
    for env in accepted:
        assert clearance(np.array([env["start"]]), obstacles_of(env))[0] >= 0


def test_path_existence():
    assert has_path(VALID)
    wall = copy.deepcopy(VALID)
    wall["obstacles"] = [{"box": {"center": [0.0, 0.0, 1.5], "half_size": [0.1, 4.0, 2.0]}}]
    assert not has_path(wall, budget_s=0.3)
    # a gap the bar fits through sideways only with yaw 0 is found by the OMPL fallback
    gap = copy.deepcopy(VALID)
    gap["obstacles"] = [
        {"box": {"center": [0.0, 2.0, 1.5], "half_size": [0.1, 1.5, 2.0]}},
        {"box": {"center": [0.0, -2.0, 1.5], "half_size": [0.1, 1.5, 2.0]}},
    ]
    assert has_path(gap, budget_s=2.0)
