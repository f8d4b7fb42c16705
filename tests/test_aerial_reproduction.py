"""A reproduction that does not depend on the rollout step: continuous target derivatives and the
exact first-order-hold rollout (``PDMP(targets="spline", rollout="exact")``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from pdmp._parametric import PDMP
from pdmp._rollout import ClosedForm, Stepper
from planner.scenarios import load_scenario


@pytest.fixture(scope="module")
def left_demos():
    scenario = load_scenario("aerial-transport")
    demos = scenario.demonstrations(None, progress=False)  # the committed Table 3.2 set
    members = [i for i, label in enumerate(demos.labels) if label.startswith("left")]
    return [demos.times[i] for i in members], [demos.positions[i] for i in members]


def _worst_error_mm(pdmp: PDMP, times, positions, n_steps: int) -> float:
    worst = 0.0
    for m, (t, q) in enumerate(zip(times, positions, strict=True)):
        closed = ClosedForm(pdmp, float(t[-1]), n_steps)
        reproduced = closed.positions(pdmp.style_matrix_[m], q[0], q[-1])
        reference = CubicSpline(t, q, axis=0)(closed.times)
        worst = max(worst, float(np.max(np.abs(reproduced[:, :3] - reference[:, :3]))))
    return 1e3 * worst


def test_reproduction_within_a_millimetre_at_201_1001_and_4001_steps(left_demos):
    times, positions = left_demos
    pdmp = PDMP(7, 401, 0.999, 100, "least_squares", targets="spline",
                rollout="exact").fit(times, positions)
    errors = {n: _worst_error_mm(pdmp, times, positions, n) for n in (201, 1001, 4001)}
    assert all(error < 1.0 for error in errors.values()), errors
    # the Euler default moves by millimetres with the step count
    euler = PDMP(7, 401, 0.999, 100, "least_squares").fit(times, positions)
    spread = [_worst_error_mm(euler, times, positions, n) for n in (201, 1001, 4001)]
    assert max(spread) > 2.0


def test_the_stepper_takes_the_closed_forms_exact_step(left_demos):
    times, positions = left_demos
    pdmp = PDMP(7, 201, 0.99, 50, "least_squares", targets="spline",
                rollout="exact").fit(times, positions)
    tau, style = float(times[0][-1]), pdmp.style_matrix_[0]
    q0, goal = positions[0][0], positions[0][-1]
    closed = ClosedForm(pdmp, tau, 301)
    expected = closed.positions(style, q0, goal)
    stepper = Stepper(pdmp, style, q0, goal, tau)
    q, qd = q0.copy(), np.zeros(7)
    for k in range(300):
        q, qd = stepper.step(q, qd, float(closed.times[k]), closed.dt)
    assert np.max(np.abs(q - expected[-1])) < 1e-9


def test_model_files_keep_the_options(left_demos, tmp_path):
    times, positions = left_demos
    pdmp = PDMP(7, 201, 0.99, 50, "least_squares", targets="spline",
                rollout="exact").fit(times, positions)
    again = PDMP.from_arrays(pdmp.to_arrays())
    assert (again.targets, again.rollout) == ("spline", "exact")
    old = pdmp.to_arrays()
    old["settings"] = old["settings"][:9]  # a file from before the options
    assert (PDMP.from_arrays(old).targets, PDMP.from_arrays(old).rollout) == ("discrete", "euler")
