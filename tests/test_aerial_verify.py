"""Verification on the whole envelope, between the samples too (planner.scenarios.aerial.verify)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.scenarios.aerial.geometry import Box, Cylinder, envelope_clearance
from planner.scenarios.aerial.settings import AerialGeometry
from planner.scenarios.aerial.verify import EnvelopeVerifier, segment_bound

GEOMETRY = AerialGeometry()


def straight(count: int, yaw: float = 0.0) -> np.ndarray:
    """A straight pass at y = 0, z = 1 from x = -3 to 3 with constant yaw (count, 7)."""
    positions = np.zeros((count, 7))
    positions[:, 0] = np.linspace(-3.0, 3.0, count)
    positions[:, 2] = 1.0
    positions[:, 3] = yaw
    return positions


def test_a_collision_between_two_checked_samples_is_caught():
    # the bar across the travel, samples 0.6 m apart, a thin post between two of them that
    # neither sample touches
    positions = straight(11, yaw=np.pi / 2)  # x every 0.6 m: samples at ... 0.0, 0.6 ...
    post = Cylinder((0.3, 0.0), 0.05, 0.0, 2.0)
    at_samples = envelope_clearance(positions[:, :3], positions[:, 3], [post], GEOMETRY)
    assert np.min(at_samples) > 0.0  # no sample is in collision
    dense = straight(6001, yaw=np.pi / 2)
    assert np.min(envelope_clearance(dense[:, :3], dense[:, 3], [post], GEOMETRY)) < 0.0
    verifier = EnvelopeVerifier([post], GEOMETRY, 0.0)
    assert verifier.margin(positions) < 0.0
    assert verifier.certified_clearance(positions) < 0.0
    # the same motion sampled finely is refuted by an exact sample
    assert verifier.margin(dense) < 0.0


def test_a_yaw_sweep_between_samples_is_caught():
    # the bar turns by 90 degrees between two samples beside a post: only the turn hits it
    positions = np.array([[0.0, 0.0, 1.0, 0.0, 0, 0, 0], [0.0, 0.0, 1.0, np.pi / 2, 0, 0, 0]])
    post = Cylinder((0.4, 0.4), 0.05, 0.0, 2.0)
    ends = envelope_clearance(positions[:, :3], positions[:, 3], [post], GEOMETRY)
    assert np.min(ends) > 0.0
    turning = np.zeros((2001, 4))
    turning[:, 2] = 1.0
    turning[:, 3] = np.linspace(0.0, np.pi / 2, 2001)
    assert np.min(envelope_clearance(turning[:, :3], turning[:, 3], [post], GEOMETRY)) < 0.0
    assert EnvelopeVerifier([post], GEOMETRY, 0.0).margin(positions) < 0.0


@pytest.mark.parametrize("stride", [1, 4, 8, 32])
def test_accepts_exactly_what_the_fine_bound_proves(stride):
    rng = np.random.default_rng(3)
    for _ in range(20):
        box = Box((float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), 0.5),
                  (0.2, float(rng.uniform(0.1, 0.6)), 0.5))
        positions = straight(801, yaw=float(rng.uniform(-1.5, 1.5)))
        positions[:, 1] = 0.8 * np.sin(np.linspace(0.0, np.pi, 801)) * rng.choice([-1, 1])
        verifier = EnvelopeVerifier([box], GEOMETRY, 0.02, stride)
        certified = verifier.certified_clearance(positions)
        margin = verifier.margin(positions)
        assert (margin >= 0.0) == (certified >= 0.02) or abs(certified - 0.02) < 1e-9
        if margin >= 0.0:
            assert margin <= certified - 0.02 + 1e-9  # a lower bound of the excess
            dense = np.array([np.interp(np.linspace(0, 800, 8001), np.arange(801), column)
                              for column in positions[:, :4].T]).T
            exact = envelope_clearance(dense[:, :3], dense[:, 3], [box], GEOMETRY)
            assert np.min(exact) >= 0.02 - 1e-9


def test_segment_bound_is_the_lipschitz_bound():
    bound = segment_bound(np.array([1.0, 0.5, 2.0]), np.array([0.2, 1.0]))
    assert np.allclose(bound, [0.65, 0.75])


def test_the_horizontal_segment_box_distance_is_exact():
    from planner.scenarios.aerial.geometry import segment_box_signed_distance
    from planner.scenarios.aerial.verify import horizontal_segment_box_distance

    rng = np.random.default_rng(8)
    for _ in range(30):
        box = Box(tuple(rng.uniform(-1, 1, 3)), tuple(rng.uniform(0.1, 1.0, 3)))
        start = rng.uniform(-2, 2, (200, 3))
        end = start + np.column_stack([rng.uniform(-1.5, 1.5, (200, 2)), np.zeros(200)])
        end[:5] = start[:5]  # zero-length segments too
        expected, _ = segment_box_signed_distance(start, end, box)
        assert np.allclose(horizontal_segment_box_distance(start, end, box), expected,
                           rtol=0.0, atol=1e-12)
