"""Closed form q = Phi s + Psi against step-by-step integration."""

import numpy as np
import pytest

from pdmp._parametric import PDMP
from pdmp._rollout import ClosedForm, Stepper
from tests.test_pdmp import bump_demos


@pytest.fixture(scope="module")
def pdmp():
    times, demos = bump_demos([0.2, 0.5, 0.9, 1.2])
    return PDMP(2, n_phase_points=201, energy_threshold=0.99).fit(times, demos)


def test_closed_form_equals_stepping(pdmp):
    closed = ClosedForm(pdmp, 2.0, 1001)
    style = pdmp.style_matrix_[2] * 1.1
    q0, goal = np.array([0.1, -0.2]), np.array([3.3, 0.4])
    expected = closed.positions(style, q0, goal)
    expected_v = closed.velocities(style, q0, goal)
    stepper = Stepper(pdmp, style, q0, goal, 2.0)
    q, qd = q0.copy(), np.zeros(2)
    stepped = [q]
    for k in range(1000):
        q, qd = stepper.step(q, qd, k * closed.dt, closed.dt)
        stepped.append(q)
    assert np.abs(np.array(stepped) - expected).max() < 1e-9
    assert np.abs(qd - expected_v[-1]).max() < 1e-9


def test_trajectory_is_affine_in_the_style(pdmp):
    closed = ClosedForm(pdmp, 2.0, 401)
    q0, goal = np.zeros(2), np.array([3.0, 0.0])
    a, b = pdmp.style_matrix_[0], pdmp.style_matrix_[3]
    mix = 0.3 * closed.positions(a, q0, goal) + 0.7 * closed.positions(b, q0, goal)
    assert np.allclose(closed.positions(0.3 * a + 0.7 * b, q0, goal), mix, atol=1e-12)
    psi_q, _ = closed.psi(q0, goal)
    phi = closed.phi_positions_2d @ a
    assert np.allclose(phi.reshape(401, 2) + psi_q, closed.positions(a, q0, goal))


def test_trajectory_converges_to_the_goal(pdmp):
    closed = ClosedForm(pdmp, 2.0, 2001, end_time_s=8.0)
    goal = np.array([2.5, 0.3])
    q = closed.positions(pdmp.style_matrix_[1], np.zeros(2), goal)
    v = closed.velocities(pdmp.style_matrix_[1], np.zeros(2), goal)
    error = np.abs(q - goal).max(axis=1)
    # past tau the forcing term fades with the phase: the error shrinks towards zero
    assert error[500] < 0.02  # t = tau
    assert error[1000] < 2e-3  # t = 2 tau
    assert error[-1] < 1e-5  # t = 4 tau
    assert np.abs(v[-1]).max() < 1e-4


def test_replan_from_mid_motion_is_continuous(pdmp):
    full = ClosedForm(pdmp, 2.0, 1001)
    style = pdmp.style_matrix_[1]
    q0, goal = np.zeros(2), np.array([3.0, 0.0])
    q, v = full.positions(style, q0, goal), full.velocities(style, q0, goal)
    tail = ClosedForm(pdmp, 2.0, 501, start_time_s=full.times[500])
    q_tail = tail.positions(style, q0, goal, q_init=q[500], qd_init=v[500])
    assert np.abs(q_tail - q[500:]).max() < 1e-9


def test_bad_arguments(pdmp):
    with pytest.raises(ValueError, match="duration_s"):
        ClosedForm(pdmp, 0.0)
    with pytest.raises(ValueError, match="n_steps"):
        ClosedForm(pdmp, 1.0, 1)
    closed = ClosedForm(pdmp, 1.0, 11)
    with pytest.raises(ValueError, match="q0"):
        closed.positions(pdmp.style_matrix_[0], np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="goal.*NaN"):
        closed.positions(pdmp.style_matrix_[0], np.zeros(2), np.array([np.nan, 0.0]))
