"""The body set (:class:`pdmp._safety.BodyCylinder`): a rigid body placed by the state against a
vertical cylinder. Exact in sign (the body's real clearance at a style), its style-space margin a
Lipschitz lower bound (the yaw makes the bodies' positions non-affine in the style)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pdmp._safety import (
    BodyCylinder,
    SafetyCriterion,
    parse_unsafe_sets,
    preimage_distance,
    trajectory_signed_distances,
    unsafe_sets_to_json,
)
from planner.scenarios import load_scenario
from planner.scenarios.aerial.geometry import Cylinder as PillarGeometry
from planner.scenarios.aerial.verify import EnvelopeVerifier

POSE = ("x_o", "y_o", "z_o", "psi_o")
STATES = (*POSE, "eta11", "eta12", "eta21")
SPHERES = ({"offset": [-0.75, 0.0, 0.0], "radius": 0.35},
           {"offset": [0.75, 0.0, 0.0], "radius": 0.35})
CAPSULES = ({"start": [-0.75, 0.0, 0.0], "end": [0.75, 0.0, 0.0], "radius": 0.05},)


def _body(radius=0.2, axial_range=(0.0, 2.0), **kwargs):
    return BodyCylinder(states=POSE, center=(-1.5, -1.1), radius=radius, axial_range=axial_range,
                        spheres=SPHERES, capsules=CAPSULES, **kwargs)


def test_signed_distance_by_hand():
    body = _body()
    # centre on the pillar's x, yaw pi/2: vehicle 1 at (-1.5, -0.75), 0.35 from the axis, so its
    # sphere reaches 0.35 - 0.2 - 0.35 = -0.2 into the pillar
    assert body.signed_distance(np.array([[-1.5, 0.0, 1.0, math.pi / 2]]))[0] \
        == pytest.approx(-0.2)
    # yaw 0: the vehicles at (-2.25, 0) and (-0.75, 0), both hypot(0.75, 1.1) from the axis; the
    # bar's nearest point (-1.5, 0) is 1.1 from it
    spheres = math.hypot(0.75, 1.1) - 0.2 - 0.35
    assert body.signed_distance(np.array([[-1.5, 0.0, 1.0, 0.0]]))[0] == pytest.approx(spheres)
    # the bar alone decides: a pillar under the middle of the bar, 0.3 below it in y
    middle = BodyCylinder(states=POSE, center=(0.0, -0.3), radius=0.2, spheres=SPHERES,
                          capsules=CAPSULES)
    assert middle.signed_distance(np.array([[0.0, 0.0, 1.0, 0.0]]))[0] \
        == pytest.approx(0.3 - 0.2 - 0.05)
    # 1 m above the pillar's top, 0.15 m beside its rim
    assert body.signed_distance(np.array([[-1.5, 0.0, 3.0, math.pi / 2]]))[0] \
        == pytest.approx(math.hypot(0.15, 1.0) - 0.35)
    # the object centre inside the old centre set's 0.6 m disk, every body clear: safe here
    clear = np.array([[-1.5, -0.55, 1.0, 0.0]])  # 0.55 from the axis
    assert body.signed_distance(clear)[0] > 0.0


def test_sign_is_the_envelope_clearance():
    """Against the planner's own envelope model: the same value at every pose."""
    world = load_scenario("aerial-transport")
    body = _body()
    pillar = EnvelopeVerifier([PillarGeometry((-1.5, -1.1), 0.2, 0.0, 2.0)], world.geometry, 0.0)
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-3.0, 0.0, 2000), rng.uniform(-2.5, 0.5, 2000),
                             rng.uniform(0.0, 3.0, 2000), rng.uniform(-math.pi, math.pi, 2000)])
    np.testing.assert_allclose(body.signed_distance(poses), pillar.exact(poses), atol=1e-12)
    assert np.mean(body.signed_distance(poses) <= 0) > 0.1  # both signs are tested


def test_gradient_matches_finite_differences():
    body = _body()
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.normal(-1.5, 1.0, 300), rng.normal(-1.1, 1.0, 300),
                              rng.uniform(-0.5, 2.5, 300), rng.uniform(-3.0, 3.0, 300)])
    step = 1e-6
    numeric = np.column_stack([(body.signed_distance(points + step * e)
                                - body.signed_distance(points - step * e)) / (2 * step)
                               for e in np.eye(4)])
    gradient = body.signed_distance_gradient(points)
    assert np.mean(np.all(np.abs(gradient - numeric) < 1e-5, axis=1)) > 0.97  # kinks aside


@pytest.mark.parametrize("block_diagonal", [True, False])
def test_margin_is_a_lower_bound_and_the_nearest_style_touches(block_diagonal):
    body = _body()
    rng = np.random.default_rng(5 if block_diagonal else 6)
    checked = 0
    for _ in range(40):
        if block_diagonal:  # each pose variable on its own two styles, as a PDMP's Phi
            jac = np.zeros((4, 8))
            for i in range(4):
                jac[i, 2 * i:2 * i + 2] = rng.normal(size=2)
        else:
            jac = rng.normal(size=(4, 8))
        offset = np.array([rng.uniform(-3, 0), rng.uniform(-2.5, 0.5), 1.0,
                           rng.uniform(-math.pi, math.pi)])
        distance, delta = preimage_distance(body, jac, offset)
        if body.signed_distance(offset[None])[0] <= 0:
            assert distance == 0.0
            continue
        assert 0.0 < distance < math.inf
        # every style change shorter than the margin keeps the body clear
        directions = rng.normal(size=(1000, 8))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        lengths = distance * rng.uniform(0.0, 1.0, (1000, 1)) ** 0.2
        moved = offset + (directions * lengths) @ jac.T
        assert np.all(body.signed_distance(moved) > 0.0)
        # the reported nearest style's motion touches the set: the margin is at most its length
        assert abs(body.signed_distance((offset + jac @ delta)[None])[0]) < 1e-9
        assert np.linalg.norm(delta) >= distance * (1 - 1e-12)
        checked += 1
    assert checked >= 20


def test_the_criterion_on_a_primitive_decides_on_the_bodies():
    """Unsafe exactly where a body is in the cylinder at a sampled step of the closed form."""
    world = load_scenario("aerial-transport").with_cylinder()
    demos = world.demonstrations(None, progress=False)
    member = world.learn_planner(demos).primitives["right"]
    body = _body()
    envs = world.sample_environments(8, np.random.default_rng(11))
    styles = member.style_mapping.predict(np.array([world.features(e) for e in envs])).mean
    for env, style in zip(envs, np.atleast_2d(styles), strict=True):
        q0, goal = world.start_goal(env)
        closed = member.closed_form(member.duration_for(world.features(env)))
        criterion = SafetyCriterion(closed, [body], STATES)
        positions = closed.positions(style, q0, goal)
        inside = trajectory_signed_distances([body], STATES, positions)[body.label] <= 0
        result = criterion.check(style, q0, goal)
        np.testing.assert_array_equal(result.unsafe_steps[body.label], np.flatnonzero(inside))


def test_parse_round_trip_and_errors_name_the_field(tmp_path):
    body = _body(name="pillar", clearance=0.03)
    spec = unsafe_sets_to_json([body])
    again = parse_unsafe_sets(json.loads(json.dumps(spec)), STATES, source="spec.json")
    assert again == [body]
    assert again[0].spheres[0] == ((-0.75, 0.0, 0.0), 0.35)
    item = spec["unsafe_sets"][0]
    for change, message in (
        ({"spheres": [{"offset": [0, 0, 0], "radius": -1}]}, r"\[0\]\.spheres\[0\]\.radius"),
        ({"spheres": [{"offset": [0, 0], "radius": 1}]}, r"\[0\]\.spheres\[0\]\.offset"),
        ({"spheres": [{"offset": [0, 0, 0], "size": 1}]}, r"spheres\[0\]: unknown field 'size'"),
        ({"capsules": [{"start": [0, 0, 0], "end": [1, 0, 0.5], "radius": 0.1}]},
         r"capsules\[0\]\.end\[2\]: must equal start\[2\]"),
        ({"capsules": [{"start": [0, 0, 0], "radius": 0.1}]}, r"capsules\[0\]\.end: missing"),
        ({"spheres": [], "capsules": []}, r"spheres: the body needs at least one"),
        ({"states": ["x_o", "y_o", "z_o"]}, r"\[0\]\.states: a body needs 4 states"),
        ({"states": ["x_o", "y_o", "z_o", "yaw"]}, r"\[0\]\.states\[3\]: unknown state"),
        ({"radius": 0.0}, r"\[0\]\.radius: must be > 0"),
        ({"axial_range": [2.0, 1.0]}, r"\[0\]\.axial_range\[1\]"),
    ):
        with pytest.raises(ValueError, match=message):
            parse_unsafe_sets([{**item, **change}], STATES, source="spec.json")
