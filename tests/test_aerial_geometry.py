"""Aerial-transport geometry: kinematics and exact signed distances against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.scenarios.aerial.geometry import (
    Box,
    Cylinder,
    arm_chains,
    arm_joints,
    arm_joints_for_tilt,
    body_positions,
    body_tilts,
    clearance,
    end_effectors,
    flat_body_tilt,
    grasp_points,
    in_collision,
    obstacle_signed_distances,
    point_box_signed_distance,
    point_cylinder_signed_distance,
    segment_box_signed_distance,
    segment_cylinder_signed_distance,
)
from planner.scenarios.aerial.settings import AerialGeometry

ETA1, ETA2 = 0.6, math.pi / 2 - 0.6
UNIT_BOX = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))


def nominal(x=0.0, y=0.0, z=1.0, yaw=0.0):
    return np.array([x, y, z, yaw, ETA1, ETA2, ETA1])


def test_grasp_points_are_half_a_bar_from_the_centre_along_the_yaw():
    q = np.stack([nominal(1.0, 2.0, 1.5, 0.0), nominal(0.0, 0.0, 1.0, math.pi / 2)])
    points = grasp_points(q)
    assert points.shape == (2, 2, 3)
    np.testing.assert_allclose(points[0], [[0.25, 2.0, 1.5], [1.75, 2.0, 1.5]], atol=1e-12)
    np.testing.assert_allclose(points[1], [[0.0, -0.75, 1.0], [0.0, 0.75, 1.0]], atol=1e-12)
    # a single configuration is one time step; pose-only input works too
    assert grasp_points(nominal()).shape == (1, 2, 3)
    np.testing.assert_allclose(grasp_points(q[:, :4]), points)


def test_grasp_constraint_gives_the_fourth_joint():
    q = np.array([[0.0, 0.0, 1.0, 0.0, 0.7, 0.8, 0.5]])
    joints = arm_joints(q)
    np.testing.assert_allclose(joints[0], [[0.7, 0.8], [0.5, math.pi - 0.7 - 0.8 - 0.5]])
    # one rigid combined system: the two bodies tilt by opposite angles in their own frames
    tilts = body_tilts(q)
    np.testing.assert_allclose(tilts[0, 0], -tilts[0, 1])
    np.testing.assert_allclose(tilts[0, 0], 0.7 + 0.8 - math.pi / 2)


def test_nominal_bodies_sit_above_and_outboard_of_the_grasp_points():
    # arm vector body -> gripper at the hover pose: 0.05 down, link 1 at 0.6 rad from down
    # towards the bar centre, link 2 horizontal inward
    inward = 0.15 * math.sin(0.6) + 0.10
    down = 0.05 + 0.15 * math.cos(0.6)
    bodies = body_positions(nominal(x=0.0, y=0.5, z=1.0, yaw=0.0))[0]
    np.testing.assert_allclose(bodies[0], [-0.75 - inward, 0.5, 1.0 + down], atol=1e-12)
    np.testing.assert_allclose(bodies[1], [0.75 + inward, 0.5, 1.0 + down], atol=1e-12)
    assert np.all(np.linalg.norm(bodies - grasp_points(nominal(y=0.5))[0], axis=1) < 0.35)


def test_forward_kinematics_reaches_the_grasp_points_with_rigid_links():
    rng = np.random.default_rng(3)
    tilt = rng.uniform(-0.2, 0.2, 50)
    poses = np.column_stack([rng.uniform(-2, 2, (50, 3)), rng.uniform(-3, 3, 50)])
    q = np.column_stack([poses, arm_joints_for_tilt(tilt)])
    np.testing.assert_allclose(end_effectors(q), grasp_points(q), atol=1e-12)
    chains = arm_chains(q)
    lengths = np.linalg.norm(np.diff(chains, axis=2), axis=-1)  # (T, 2, 3)
    np.testing.assert_allclose(lengths, np.broadcast_to([0.05, 0.15, 0.10], lengths.shape),
                               atol=1e-12)
    # the gripper link stays horizontal (it holds the horizontal bar rigidly)
    np.testing.assert_allclose(chains[:, :, 2, 2], chains[:, :, 3, 2], atol=1e-12)
    # the arm rule keeps eta22 at its nominal value
    np.testing.assert_allclose(arm_joints(q)[:, 1, 1], ETA2, atol=1e-12)


def test_flatness_tilt_of_an_acceleration_along_the_bar():
    g = AerialGeometry().gravity_m_s2
    acceleration = np.array([[g * math.tan(0.2), 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    tilt = flat_body_tilt(acceleration, np.array([0.0, math.pi / 2, 0.3]))
    np.testing.assert_allclose(tilt, [0.2, 0.0, 0.0], atol=1e-12)


def test_point_box_signed_distance_by_hand():
    points = np.array([[2.0, 0.0, 0.0], [2.0, 2.0, 0.0], [2.0, 3.0, 3.0], [0.5, 0.0, 0.0],
                       [0.0, 0.0, 0.0], [1.0, 0.2, -0.3]])
    expected = [1.0, math.sqrt(2.0), math.sqrt(1 + 4 + 4), -0.5, -1.0, 0.0]
    np.testing.assert_allclose(point_box_signed_distance(points, UNIT_BOX), expected, atol=1e-12)
    shifted = Box((1.0, 2.0, 3.0), (0.5, 0.25, 2.0))
    np.testing.assert_allclose(point_box_signed_distance([[1.0, 3.0, 3.0]], shifted), [0.75])


@pytest.mark.parametrize(
    ("start", "end", "distance", "parameter"),
    [
        ((-3, 2, 0), (3, 2, 0), 1.0, None),            # passes beside a face
        ((3, 0, 0), (5, 0, 0), 2.0, 0.0),              # closest at an end
        ((0, 3, 0), (3, 0, 0), math.sqrt(0.5), 0.5),   # skew, closest to an edge
        ((2, -1, 3), (2, 1, 3), math.sqrt(5.0), None),  # parallel to an edge
        ((-3, 0, 0), (3, 0, 0), -1.0, 0.5),            # through the centre: depth 1
        ((-3, 0.5, 0), (3, 0.5, 0), -0.5, None),       # through, off centre: depth 0.5
        ((0.2, 0.3, 0.0), (0.2, 0.3, 0.0), -0.7, 0.0),  # a point inside
    ],
)
def test_segment_box_signed_distance_by_hand(start, end, distance, parameter):
    value, t = segment_box_signed_distance(np.array([start], float), np.array([end], float),
                                           UNIT_BOX)
    np.testing.assert_allclose(value, [distance], atol=1e-12)
    if parameter is not None:
        np.testing.assert_allclose(t, [parameter], atol=1e-9)


def test_segment_box_distance_is_the_minimum_over_the_segment():
    rng = np.random.default_rng(7)
    fine = np.linspace(0.0, 1.0, 4001)
    for _ in range(40):
        box = Box(tuple(rng.uniform(-1, 1, 3)), tuple(rng.uniform(0.05, 1.0, 3)))
        start, end = rng.uniform(-2, 2, (8, 3)), rng.uniform(-2, 2, (8, 3))
        value, t = segment_box_signed_distance(start, end, box)
        points = start[:, None] + fine[None, :, None] * (end - start)[:, None]
        sampled = point_box_signed_distance(points, box).min(axis=1)
        assert np.all(value <= sampled + 1e-12)  # never above any sampled point
        assert np.all(sampled - value < 2e-3)    # and reached within the sampling step
        closest = start + t[:, None] * (end - start)
        np.testing.assert_allclose(point_box_signed_distance(closest, box), value, atol=1e-12)


def test_cylinder_signed_distances_by_hand():
    cylinder = Cylinder((0.0, 0.0), 1.0, 0.0, 1.0)
    points = np.array([[3.0, 0.0, 0.5], [0.0, 0.0, 3.0], [2.0, 0.0, 2.0], [0.0, 0.0, 0.5],
                       [0.0, 0.9, 0.5]])
    expected = [2.0, 2.0, math.sqrt(2.0), -0.5, -0.1]
    np.testing.assert_allclose(point_cylinder_signed_distance(points, cylinder), expected,
                               atol=1e-12)
    value, t = segment_cylinder_signed_distance(np.array([[-3.0, 2.0, 0.5], [2.0, 0.0, 3.0]]),
                                                np.array([[3.0, 2.0, 0.5], [4.0, 0.0, 3.0]]),
                                                cylinder)
    np.testing.assert_allclose(value, [1.0, math.sqrt(1.0 + 4.0)], atol=1e-12)
    np.testing.assert_allclose(t, [0.5, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="horizontal"):
        segment_cylinder_signed_distance(np.array([[0, 2, 0.0]]), np.array([[0, 2, 1.0]]),
                                         cylinder)


def test_envelope_clearance_by_hand():
    floor_slab = Box((0.0, 0.0, 0.25), (5.0, 5.0, 0.25))  # top at z = 0.5
    # the spheres (radius 0.35) come within 1 - 0.5 - 0.35 = 0.15; the capsule within 0.45
    q = nominal(z=1.0)
    np.testing.assert_allclose(obstacle_signed_distances(q[None, :3], q[None, 3], floor_slab),
                               [[0.15, 0.15, 0.45]], atol=1e-12)
    np.testing.assert_allclose(clearance(q, [floor_slab]), [0.15], atol=1e-12)
    pole = Cylinder((0.0, 0.0), 0.2, 0.0, 2.0)
    # bar along x at y = 1: capsule 1 - 0.2 - 0.05; spheres hypot(0.75, 1) - 0.2 - 0.35
    np.testing.assert_allclose(clearance(nominal(y=1.0), [pole]), [0.70], atol=1e-12)
    np.testing.assert_allclose(clearance(nominal(y=1.0), [pole, floor_slab]), [0.15], atol=1e-12)
    assert clearance(nominal(), []) == np.inf


def test_penetration_and_collision_flags():
    thin_wall = Box((0.0, 0.0, 1.0), (0.01, 2.0, 2.0))
    # the capsule crosses the wall at the bar centre: depth 0.01 + 0.05; the spheres clear it
    q = np.stack([nominal(yaw=0.0), nominal(x=-2.0), nominal(x=-1.1 - 0.75 + 0.05)])
    gaps = clearance(q, [thin_wall])
    np.testing.assert_allclose(gaps[:2], [-0.06, 2.0 - 0.75 - 0.35 - 0.01], atol=1e-12)
    assert gaps[2] > 0
    np.testing.assert_array_equal(in_collision(q, [thin_wall]), [True, False, False])
    np.testing.assert_array_equal(in_collision(q, [thin_wall], margin_m=1.0), [True, True, True])


def test_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match="q: expected shape"):
        body_positions(np.zeros((3, 4)))
    with pytest.raises(ValueError, match=r"half_size\[1\]: must be > 0, got -1.0"):
        Box((0.0, 0.0, 0.0), (1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="radius: must be > 0, got 0.0"):
        Cylinder((0.0, 0.0), 0.0, 0.0, 1.0)
