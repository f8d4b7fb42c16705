"""The learned plan's fast paths compute what the plain code computes (issue 10, online time).

The envelope verifier's coarse pass reuses the five bar points' distances as the exact sphere
parts, and :class:`pdmp._classified._FastClass` packs the closed form per state variable with
``Psi`` folded in; both must agree with the definitions they shortcut to round-off.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.scenarios.aerial.geometry import Box, Cylinder, envelope_clearance
from planner.scenarios.aerial.settings import AerialGeometry
from planner.scenarios.aerial.verify import EnvelopeVerifier

GEOMETRY = AerialGeometry()


def random_poses(rng: np.random.Generator, count: int) -> np.ndarray:
    poses = np.zeros((count, 7))
    poses[:, :2] = rng.uniform(-2.5, 2.5, (count, 2))
    poses[:, 2] = rng.uniform(0.0, 2.5, count)
    poses[:, 3] = rng.uniform(-np.pi, np.pi, count)
    return poses


@pytest.mark.parametrize("with_cylinder", [False, True])
def test_the_coarse_clearance_is_exact_where_it_opens_and_a_lower_bound_elsewhere(with_cylinder):
    rng = np.random.default_rng(11)
    for _ in range(20):
        obstacles = [Box(tuple(rng.uniform(-1, 1, 3)), tuple(rng.uniform(0.1, 0.8, 3)))
                     for _ in range(int(rng.integers(1, 3)))]
        if with_cylinder:
            obstacles.append(Cylinder(tuple(rng.uniform(-1, 1, 2)), 0.2, 0.0, 2.0))
        verifier = EnvelopeVerifier(obstacles, GEOMETRY, 0.02)
        poses = random_poses(rng, 300)
        exact = verifier.exact(poses)
        # every pose opened: the exact clearance (the shortcut for boxes included)
        opened = verifier._clearance(poses, np.full(len(poses), np.inf))
        assert np.allclose(opened, exact, rtol=0.0, atol=1e-12)
        # none opened: the cheap bound, below the exact clearance
        cheap = verifier._clearance(poses, np.full(len(poses), -np.inf))
        assert np.all(cheap <= exact + 1e-12)
        # and the geometry's own envelope clearance at the samples
        reference = envelope_clearance(poses[:, :3], poses[:, 3], obstacles, GEOMETRY)
        assert np.allclose(exact, reference, rtol=0.0, atol=1e-9)


def test_the_lower_bound_never_exceeds_the_upper_bound():
    # why the coarse pass needs no upper bound: it would never open another sample
    rng = np.random.default_rng(12)
    for _ in range(20):
        box = Box(tuple(rng.uniform(-1, 1, 3)), tuple(rng.uniform(0.1, 0.8, 3)))
        lower, upper = EnvelopeVerifier([box], GEOMETRY, 0.0)._bounds(random_poses(rng, 200))
        assert np.all(lower <= upper)


def test_the_fast_class_matches_the_closed_form():
    from pdmp._classified import ClassifiedPrimitive
    from pdmp._primitive import learn_primitive

    rng = np.random.default_rng(5)
    times = [np.linspace(0.0, 2.0 + 0.1 * m, 60) for m in range(6)]
    positions = []
    for m, t in enumerate(times):
        phase = t / t[-1]
        positions.append(np.column_stack([
            phase * 3.0, (0.5 + 0.1 * m) * np.sin(np.pi * phase),
            0.2 * m * phase * (1 - phase), np.full_like(t, 0.3)]))
    env_params = rng.uniform(0.0, 1.0, (6, 2))
    primitive = learn_primitive(times, positions, env_params, n_steps=301)
    classified = ClassifiedPrimitive({"only": primitive}, settle_fraction=0.25)
    fast = classified._fast_class("only")
    q0, goal = np.array([0.0, 0.1, 0.0, 0.3]), np.array([3.0, -0.1, 0.2, 0.3])
    style, _ = fast.style(env_params[0] + 0.05)
    closed = fast.closed
    for mine, reference in ((fast.positions(style, q0, goal), closed.positions(style, q0, goal)),
                            (fast.velocities(style, q0, goal),
                             closed.velocities(style, q0, goal))):
        assert mine.shape == reference.shape
        assert np.max(np.abs(mine - reference)) <= 1e-12 * np.max(np.abs(reference))
