"""A new cylinder near the start (thesis 4.3.2): per-class demonstration management.

The original 24 demonstrations ignore the cylinder; the style-space criterion finds the unsafe
ones, the management loop replaces them with OMPL demonstrations planned with the cylinder (from
the committed cache: nothing is re-planned here), adds boundary ones, and ends with no unsafe
style over the environment range; the managed model then plans collision-free with the cylinder.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pdmp._safety import BodyCylinder, PrimitiveSafety, parse_unsafe_sets
from planner.scenarios import load_scenario
from planner.scenarios.aerial.collision import swept_clearance
from planner.scenarios.aerial.verify import EnvelopeVerifier
from planner.workflow import validate


@pytest.fixture(scope="module")
def world():
    return load_scenario("aerial-transport").with_cylinder()


@pytest.fixture(scope="module")
def demos(world):
    return world.demonstrations(None, progress=False)


@pytest.fixture(scope="module")
def managed(world, demos):
    return world.manage_demonstrations(demos, world.unsafe_sets(), plan_missing=False)


BODIES = Path(__file__).resolve().parent.parent / "configs/unsafe/aerial-transport-bodies.json"


def _unsafe_styles(world, primitive, envs):
    """Environments (count per class) whose regression style enters an unsafe set."""
    features = np.array([world.features(env) for env in envs])
    starts = np.array([world.start_goal(env)[0] for env in envs])
    goals = np.array([world.start_goal(env)[1] for env in envs])
    counts = {}
    for label, member in primitive.primitives.items():
        _, result = PrimitiveSafety(member, world.unsafe_sets(), world.state_names) \
            .evaluate_environments(features, starts, goals)
        counts[label] = int(np.sum(~result.safe))
    return counts


def test_the_cylinder_world(world):
    (cylinder,) = world.fixed_obstacles
    assert cylinder.center == (-1.5, -1.1) and cylinder.radius == 0.2
    envs = world.sample_environments(20, np.random.default_rng(1))
    for env in envs:  # the demonstrations' start and goal, the family's box and yaws
        assert env["start"][1:3] == [0.0, 1.0] and env["goal"][1:3] == [0.0, 1.0]
        assert len(env["obstacles"]) == 1  # the cylinder is part of the world, not of the file
        assert len(world.obstacles(env)) == 2
    assert len({round(env["start"][3], 6) for env in envs}) == 20
    assert world.config_hash != load_scenario("aerial-transport").config_hash


def test_the_original_demonstrations_ignore_the_cylinder(world, demos, managed):
    (cylinder,) = world.fixed_obstacles
    hits = [env["name"] for env, states in zip(demos.envs, demos.positions, strict=True)
            if swept_clearance(states, [cylinder], world.geometry) < 0.0]
    assert sorted(hits) == ["right-noyaw-m1-d0", "right-noyaw-m1-d1", "right-yaw-m1-d0",
                            "right-yaw-m1-d1"]
    report = managed.report()
    unsafe = managed.results["right"].report["initial_unsafe_demos"]
    assert sorted(env["name"] for env in unsafe) == sorted(hits)  # the criterion finds them
    assert report["classes"]["over"]["initial_unsafe"] == 0
    assert report["classes"]["left"]["initial_unsafe"] == 0
    assert report["classes"]["right"]["initial_unsafe"] > 50  # of the 200 of the range


def test_management_ends_with_zero_unsafe_styles(world, managed):
    report = managed.report()
    assert report["planned"] == {"over": 0, "left": 0, "right": 0}  # all from the cache
    assert report["final_unsafe"] == 0
    assert all(entry["final_unsafe"] == 0 for entry in report["classes"].values())
    right = managed.results["right"].report
    assert right["removed"] >= 4 and right["added"] >= 4
    reasons = {entry["reason"] for entry in right["added_demos"]}
    assert {"replacement", "boundary"} <= reasons
    # the new demonstrations clear the cylinder and their own box
    for record in managed.results["right"].records:
        if record.constrained:
            assert world.evaluate(record.env, record.positions).clearance_m >= 0.0
    # the other classes were not touched
    assert managed.results["over"].report["added"] == 0


def test_the_managed_model_plans_collision_free_with_the_cylinder(world, demos, managed):
    envs = world.sample_environments(100, np.random.default_rng(77))  # not the managed range
    before = _unsafe_styles(world, world.learn_planner(demos), envs)
    after = _unsafe_styles(world, managed.primitive, envs)
    assert before["right"] > 10
    assert after == {"over": 0, "left": 0, "right": 0}
    report, planned = validate(world, managed.primitive, 100, seed=78, progress=False)
    assert report["success_rate"] == 1.0 and report["min_clearance_m"] >= 0.0
    (cylinder,) = world.fixed_obstacles
    assert min(swept_clearance(p.result.positions, [cylinder], world.geometry)
               for p in planned) >= 0.0


def test_figure_4_9(world, demos, managed, tmp_path):
    from planner.scenarios.aerial.plots import plot_demonstrations, plot_management

    original = world.learn_planner(demos)
    envs = [env for env in demos.envs if env["name"] in ("right-noyaw-m1-d1", "right-yaw-m1-d1")]
    before, after = [], []
    for env in envs:
        q0, goal = world.start_goal(env)
        before.append(original.primitives["right"].plan(world.features(env), q0, goal).positions)
        after.append(managed.primitive.primitives["right"].plan(world.features(env), q0,
                                                                goal).positions)
    (cylinder,) = world.fixed_obstacles
    assert all(swept_clearance(q, [cylinder], world.geometry) < 0.0 for q in before)
    assert all(swept_clearance(q, [cylinder], world.geometry) >= 0.0 for q in after)
    figure = plot_management(tmp_path / "fig4_9.png", world, envs, before, after)
    assert figure.stat().st_size > 20_000
    new = managed.demos
    figure = plot_demonstrations(tmp_path / "fig4_7.png", world, new.envs, new.positions,
                                 new.labels)
    assert figure.stat().st_size > 20_000


def test_pdmp_safety_command_manages_the_cylinder_case(tmp_path):
    """`pdmp safety aerial-transport` runs the per-class loop and saves a usable model."""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, PDMP_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.run(
        [sys.executable, "-m", "stack.cli", "safety", "aerial-transport", "--out",
         str(tmp_path / "managed.npz"), "--validate", "40", "--seed", "5", "--json"],
        capture_output=True, text=True, timeout=600, env=env,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["final_unsafe"] == 0 and report["removed"] >= 4 and report["added"] >= 4
    assert report["iterations"] >= 1
    assert report["validation"]["success_rate"] == 1.0
    assert (tmp_path / "managed.npz").exists()


def test_the_criterion_on_the_bodies_sees_what_the_centre_misses(world, demos, managed):
    """Issue 10: the body set (both vehicle spheres and the bar's capsule against the cylinder
    + 5 cm) flags the colliding demonstrations, and on the centre-managed model every pure motion
    that brings a body into the cylinder by the envelope's certified bound, which the centre
    criterion calls safe."""
    (body,) = parse_unsafe_sets(json.loads(BODIES.read_text()), world.state_names)
    assert isinstance(body, BodyCylinder)
    geometry = world.geometry
    assert body.spheres == (((-geometry.half_length_m, 0.0, 0.0), geometry.sphere_radius_m),
                            ((geometry.half_length_m, 0.0, 0.0), geometry.sphere_radius_m))
    assert body.capsules == (((-geometry.half_length_m, 0.0, 0.0),
                              (geometry.half_length_m, 0.0, 0.0), geometry.capsule_radius_m),)
    (cylinder,) = world.fixed_obstacles
    envs = world.sample_environments(100, np.random.default_rng(77))
    member = managed.primitive.primitives["right"]
    features = np.array([world.features(env) for env in envs])
    starts = np.array([world.start_goal(env)[0] for env in envs])
    goals = np.array([world.start_goal(env)[1] for env in envs])
    _, result = PrimitiveSafety(member, [body], world.state_names) \
        .evaluate_environments(features, starts, goals)
    verifier = EnvelopeVerifier([cylinder], geometry, 0.0)
    entering = np.array([verifier.certified_clearance(member.plan(f, q0, goal).positions) < 0.0
                         for f, q0, goal in zip(features, starts, goals, strict=True)])
    assert entering.sum() > 10  # what the centre criterion managed away is not the bodies' case
    assert np.all(~result.safe[entering])  # the body criterion calls each of them unsafe
