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
from planner.scenarios.aerial.geometry import Cylinder, envelope_clearance
from planner.scenarios.aerial.sides import parse_side_label, pillar_side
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
#: the cylinder case decided on the bodies, on side-classes (issue 10)
BODIES_CONFIG = BODIES.parent.parent / "aerial-transport-cylinder-bodies.toml"


@pytest.fixture(scope="module")
def bodies_world():
    return load_scenario("aerial-transport", BODIES_CONFIG).with_cylinder()


@pytest.fixture(scope="module")
def bodies_managed(bodies_world, demos):
    """The management on the bodies, from the committed cache only (nothing is planned)."""
    return bodies_world.manage_demonstrations(demos, bodies_world.unsafe_sets(),
                                              plan_missing=False)


def _certified(world, primitive, envs) -> dict[str, float]:
    """Per class the least certified clearance of its pure motion (regression style, no
    scaling, no search) to the cylinder itself over the envs, on the whole envelope between the
    samples too (the measurement of bench/aerial_cylinder.py)."""
    verifier = EnvelopeVerifier(world.fixed_obstacles, world.geometry, 0.0)
    least = {}
    for label, member in primitive.primitives.items():
        values = []
        for env in envs:
            q0, goal = world.start_goal(env)
            values.append(verifier.certified_clearance(
                member.plan(world.features(env), q0, goal).positions))
        least[label] = min(values)
    return least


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


def test_the_cylinder_case_on_the_bodies_converges_on_side_classes(bodies_world, bodies_managed):
    """The management decides on the bodies the verifier checks (both vehicle spheres and the
    bar's capsule of the scenario's geometry, against the cylinder + 10 cm; the parts of the
    bodies file, which inflates by 5 cm), every class split by the side it passes the cylinder:
    each kept side-class's loop ends with no unsafe style over its range, from the committed
    cache; the side-class the unsafe right demonstrations seeded on the cylinder's right does
    not converge within the cap and is retired."""
    (body,) = bodies_world.unsafe_sets()
    (from_file,) = parse_unsafe_sets(json.loads(BODIES.read_text()), bodies_world.state_names)
    geometry = bodies_world.geometry
    (cylinder,) = bodies_world.fixed_obstacles
    assert isinstance(body, BodyCylinder) and body.states == ("x_o", "y_o", "z_o", "psi_o")
    assert body.spheres == (((-geometry.half_length_m, 0.0, 0.0), geometry.sphere_radius_m),
                            ((geometry.half_length_m, 0.0, 0.0), geometry.sphere_radius_m))
    assert body.capsules == (((-geometry.half_length_m, 0.0, 0.0),
                              (geometry.half_length_m, 0.0, 0.0), geometry.capsule_radius_m),)
    assert (body.spheres, body.capsules, body.center) \
        == (from_file.spheres, from_file.capsules, from_file.center)
    assert body.center == cylinder.center
    assert body.radius == pytest.approx(cylinder.radius + 0.1)
    assert body.axial_range == pytest.approx((cylinder.z_min - 0.1, cylinder.z_max + 0.1))
    report = bodies_managed.report()
    assert report["final_unsafe"] == 0
    assert set(report["planned"].values()) == {0}  # all from the committed cache
    assert sorted(bodies_managed.primitive.labels) == ["left/cylinder:left", "over/cylinder:left",
                                                       "right/cylinder:left"]
    classes = report["classes"]
    assert classes["right/cylinder:left"]["initial_unsafe"] > 100  # of the 200 of the range
    assert classes["right/cylinder:left"]["removed"] >= 4
    assert classes["over/cylinder:left"]["initial_unsafe"] > 0  # the bodies see what the centre
    assert classes["over/cylinder:left"]["added"] > 0           # set did not (its 0, above)
    # the right originals at the near box (d0) enter the set, and OMPL finds no path of theirs
    # on the cylinder's left (the box and the cylinder + 10 cm leave too narrow a gap): they
    # seeded the cylinder's right, whose loop is still unsafe at the cap; they cannot be remade
    # on the left either (the 4 seed failures), and the model holds no motion of that class
    near_box = ["right-noyaw-m0-d0", "right-noyaw-m1-d0", "right-yaw-m0-d0", "right-yaw-m1-d0"]
    assert list(report["retired"]) == ["right/cylinder:right"]
    (last,) = report["retired"]["right/cylinder:right"]["history"][-1:]
    assert last[0] == bodies_world.config.safety.management.max_iterations and last[2] > 0
    assert sorted(entry["env"]["name"] for entry in bodies_managed.seeded["right/cylinder:right"]) \
        == near_box
    assert report["seed_failures"] == 4
    for label, result in bodies_managed.results.items():
        assert result.report["final_unsafe"] == 0, label
        (side,) = parse_side_label(label)[1].values()
        for record in result.records:  # every demonstration on its side-class's side
            assert pillar_side(record.positions, body.center) == side, label
            if record.constrained:  # the new ones clear the cylinder and their own box
                assert bodies_world.evaluate(record.env, record.positions).clearance_m >= 0.0
    names = {record.env.get("name") for record in bodies_managed.results["right/cylinder:left"]
             .records}
    assert not names & set(near_box)  # removed, not replaced there


def test_the_body_criterion_decides_on_the_envelope_at_the_planned_yaw(bodies_world,
                                                                       bodies_managed):
    """The criterion's decision is the envelope's own (the verifier's geometry, not the
    criterion's code) against the cylinder + 10 cm at every sampled step of the closed form,
    with the yaw as planned: exact at the samples, no linearized yaw (pdmp._safety._criterion)."""
    (body,) = bodies_world.unsafe_sets()
    inflated = Cylinder(tuple(body.center), body.radius, *body.axial_range)
    envs = bodies_world.sample_environments(40, np.random.default_rng(91))
    features = np.array([bodies_world.features(env) for env in envs])
    starts = np.array([bodies_world.start_goal(env)[0] for env in envs])
    goals = np.array([bodies_world.start_goal(env)[1] for env in envs])
    member = bodies_managed.results["right/cylinder:left"].initial_primitive  # many enter
    styles, result = PrimitiveSafety(member, [body], bodies_world.state_names) \
        .evaluate_environments(features, starts, goals)
    least = []
    for b, f in enumerate(features):
        q = member.closed_form(member.duration_for(f)).positions(styles[b], starts[b], goals[b])
        least.append(float(envelope_clearance(q[:, :3], q[:, 3], [inflated],
                                              bodies_world.geometry).min()))
    least = np.array(least)
    assert 5 < np.sum(least < 0.0) < len(envs)  # both cases occur
    decided = np.abs(least) > 1e-9
    assert np.array_equal(result.safe[decided], least[decided] > 0.0)


def test_the_side_classes_pure_motions_clear_the_cylinder(world, bodies_world, managed,
                                                         bodies_managed):
    """Issue 10: after the management no class's pure motion brings a body into the cylinder,
    by the envelope's certified bound (held-out environments, not the managed range). The same
    check fails on the per-direction management on the object centre."""
    envs = bodies_world.sample_environments(60, np.random.default_rng(77))
    least = _certified(bodies_world, bodies_managed.primitive, envs)
    assert min(least.values()) >= 0.0, least
    assert _certified(world, managed.primitive, envs)["right"] < 0.0


def test_the_learned_plan_takes_the_side_classes(bodies_world, bodies_managed):
    """plan_learned ranks and checks the side-classes like any class; the re-plan's rejoin
    settings follow each side-class's direction."""
    primitive = bodies_managed.primitive
    envs = bodies_world.sample_environments(20, np.random.default_rng(5))
    plans = [bodies_world.plan_learned(primitive, env) for env in envs]
    assert all(plan.method == "learned" for plan in plans)
    accepted = [plan for plan in plans if plan.accepted]
    assert len(accepted) >= 10
    assert {plan.class_label for plan in accepted} <= set(primitive.labels)
    for env, plan in zip(envs, plans, strict=True):
        if plan.accepted:
            assert bodies_world.evaluate(env, plan.positions).success
    joins = bodies_world.rejoin_settings(primitive.labels)
    side = bodies_world.config.classes.replan_join_side_states
    vertical = bodies_world.config.classes.replan_join_vertical_states
    names = bodies_world.state_names
    assert [names[i] for i in joins["right/cylinder:left"].dims] == list(side)
    assert [names[i] for i in joins["over/cylinder:left"].dims] == list(vertical)
