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
        # what the bound proves at full resolution is accepted (subdivision accepts more)
        assert margin >= 0.0 or certified < 0.02 + 1e-9
        if margin >= 0.0:
            dense = np.array([np.interp(np.linspace(0, 800, 8001), np.arange(801), column)
                              for column in positions[:, :4].T]).T
            exact = envelope_clearance(dense[:, :3], dense[:, 3], [box], GEOMETRY)
            assert np.min(exact) >= 0.02 - 1e-9
            assert margin <= np.min(exact) - 0.02 + 1e-9  # a lower bound of the excess


def test_a_step_the_bound_leaves_open_is_proven_on_its_chord():
    # a pass beside a box, 0.5 m steps: every sample clears it by 5 cm, the bound of a step,
    # (c_k + c_k+1 - D_k) / 2, does not reach 0.02; the chord's pieces (D_k / 16) do. (A
    # collision on a chord between two clear samples is still refuted: the tests above.)
    positions = straight(13)
    box = Box((0.0, 0.7, 1.0), (2.0, 0.3, 1.0))  # its near face at y = 0.4
    clearance = envelope_clearance(positions[:, :3], positions[:, 3], [box], GEOMETRY)
    verifier = EnvelopeVerifier([box], GEOMETRY, 0.02, stride=4)
    assert np.min(clearance) == pytest.approx(0.05)
    assert verifier.certified_clearance(positions) < 0.02  # the plain bound: not proven
    margin = verifier.margin(positions)
    assert 0.0 <= margin
    dense = straight(6001)
    exact = envelope_clearance(dense[:, :3], dense[:, 3], [box], GEOMETRY)
    assert margin <= np.min(exact) - 0.02 + 1e-9
    # 3 cm nearer, the samples themselves are too close: refuted by an exact sample
    nearer = Box((0.0, 0.67, 1.0), (2.0, 0.3, 1.0))
    assert EnvelopeVerifier([nearer], GEOMETRY, 0.02, stride=4).margin(positions) < 0.0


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


def test_chord_samples_keep_the_motion_and_bound_every_step():
    from planner.scenarios.aerial.collision import chord_samples, swept_clearance

    positions = straight(7, yaw=0.3)  # 1 m steps
    positions[3, 3] = 0.9  # a turn at one sample
    dense = chord_samples(positions, GEOMETRY, 0.05)
    steps = (np.linalg.norm(np.diff(dense[:, :3], axis=0), axis=1)
             + GEOMETRY.reach_m * np.abs(np.diff(dense[:, 3])))
    assert np.max(steps) <= 0.05 * (1 + 1e-9)
    # every original sample is kept, in order, and every new one lies on its step's chord
    kept = [int(np.flatnonzero(np.all(np.isclose(dense, row), axis=1))[0]) for row in positions]
    assert kept == sorted(kept) and kept[0] == 0 and kept[-1] == len(dense) - 1
    for k in range(len(positions) - 1):
        between = dense[kept[k]:kept[k + 1] + 1]
        fractions = np.linspace(0.0, 1.0, len(between))
        assert np.allclose(between, positions[k] + fractions[:, None] * (positions[k + 1]
                                                                            - positions[k]))
    assert np.array_equal(chord_samples(dense, GEOMETRY, 0.05), dense)  # short steps: unchanged
    with pytest.raises(ValueError, match="max_step_m: must be > 0"):
        chord_samples(positions, GEOMETRY, 0.0)
    # the swept clearance on the chords: still a lower bound, never looser than without
    box = Box((0.0, 0.7, 1.0), (2.0, 0.3, 1.0))
    coarse = swept_clearance(positions, [box], GEOMETRY)
    fine = swept_clearance(positions, [box], GEOMETRY, 0.02)
    truth = chord_samples(positions, GEOMETRY, 0.001)
    exact = envelope_clearance(truth[:, :3], truth[:, 3], [box], GEOMETRY)
    assert coarse <= fine <= np.min(exact) + 1e-12


def test_a_motion_through_a_box_is_refuted_without_exact_capsules(monkeypatch):
    """A pose whose cheap upper bound is below the requirement refutes the motion at once: no
    exact capsule distance is computed, and the value is negative and no lower than the exact
    least clearance minus the requirement."""
    import planner.scenarios.aerial.verify as verify

    positions = straight(401)
    box = Box((0.0, 0.0, 1.0), (0.2, 0.3, 1.0))  # across the path
    exact = envelope_clearance(positions[:, :3], positions[:, 3], [box], GEOMETRY)
    calls = []
    real = verify._segment_box_distance
    monkeypatch.setattr(verify, "_segment_box_distance",
                        lambda *args: calls.append(1) or real(*args))
    value = EnvelopeVerifier([box], GEOMETRY, 0.02).margin(positions)
    assert np.min(exact) - 0.02 <= value < 0.0
    assert calls == []
    # a pass beside it that only the exact capsule can judge still computes it
    beside = Box((0.0, 0.7, 1.0), (2.0, 0.3, 1.0))
    assert EnvelopeVerifier([beside], GEOMETRY, 0.02).margin(positions) >= 0.0
    assert calls
