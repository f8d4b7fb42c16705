"""PDMP learning: SVD style parameters, the energy rule, bad demonstrations."""

import numpy as np
import pytest

from pdmp._parametric import PDMP, styles_for_energy
from pdmp._rollout import ClosedForm


def bump_demos(heights, n=301, duration=2.0):
    t = np.linspace(0.0, duration, n)
    u = t / duration
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    demos = [
        np.column_stack(
            [3.0 * s, h * np.sin(np.pi * u) ** 2 + 0.2 * h * np.sin(2 * np.pi * u) ** 2]
        )
        for h in heights
    ]
    return [t] * len(heights), demos


def test_energy_rule():
    assert styles_for_energy(np.array([5.0, 4.0, 1.0]), 0.9) == 2
    assert styles_for_energy(np.array([9.0, 0.5, 0.5]), 0.9) == 1
    assert styles_for_energy(np.array([1.0, 1.0, 1.0]), 1.0) == 3
    assert styles_for_energy(np.zeros(3), 0.9) == 1
    with pytest.raises(ValueError, match="energy_threshold"):
        styles_for_energy(np.ones(3), 0.0)


def test_fit_shapes_and_style_rows_are_orthonormal_columns():
    times, demos = bump_demos([0.2, 0.5, 0.9, 1.3])
    pdmp = PDMP(2, n_phase_points=201, energy_threshold=0.999).fit(times, demos)
    assert pdmp.style_matrix_.shape == (4, pdmp.n_styles)
    for sl in pdmp.style_slices():
        block = pdmp.style_matrix_[:, sl]
        assert np.allclose(block.T @ block, np.eye(block.shape[1]), atol=1e-10)


def test_all_styles_kept_reproduces_every_demonstration():
    times, demos = bump_demos([0.2, 0.5, 0.9])
    pdmp = PDMP(
        2, n_phase_points=301, energy_threshold=1.0, basis_fit="least_squares", n_kernels=80
    ).fit(times, demos)
    closed = ClosedForm(pdmp, 2.0, 301)
    for m, demo in enumerate(demos):
        q = closed.positions(pdmp.style_matrix_[m], pdmp.starts_[m], pdmp.goals_[m])
        assert np.abs(q - demo).max() < 1e-3


def test_demonstrations_of_different_lengths_are_resampled():
    times, demos = bump_demos([0.2, 0.9])
    t_short = np.linspace(0.0, 2.0, 97)
    u = t_short / 2.0
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    short = np.column_stack(
        [3.0 * s, 0.5 * np.sin(np.pi * u) ** 2 + 0.1 * np.sin(2 * np.pi * u) ** 2]
    )
    pdmp = PDMP(2, n_phase_points=201).fit(
        [times[0], t_short, times[1]], [demos[0], short, demos[1]]
    )
    assert pdmp.n_demos == 3
    assert np.allclose(pdmp.durations_, 2.0)


def test_bad_demonstrations_are_rejected_with_their_index():
    times, demos = bump_demos([0.2, 0.5])
    with pytest.raises(ValueError, match="at least 2"):
        PDMP(2).fit(times[:1], demos[:1])
    broken = demos[1].copy()
    broken[10, 1] = np.nan
    with pytest.raises(ValueError, match="demonstration 1 positions.*NaN"):
        PDMP(2).fit(times, [demos[0], broken])
    with pytest.raises(ValueError, match="columns"):
        PDMP(3).fit(times, demos)
    with pytest.raises(ValueError, match="demonstrations but positions"):
        PDMP(2).fit(times, demos[:1])


def test_forcing_needs_fit_and_a_style_of_the_right_length():
    with pytest.raises(RuntimeError, match="fit"):
        PDMP(2).forcing(0.5, np.zeros(2))
    times, demos = bump_demos([0.2, 0.5, 0.9])
    pdmp = PDMP(2).fit(times, demos)
    with pytest.raises(ValueError, match="style"):
        pdmp.forcing(0.5, np.zeros(pdmp.n_styles + 1))


def test_round_trip_through_arrays():
    times, demos = bump_demos([0.2, 0.5, 0.9])
    pdmp = PDMP(2, basis_fit="least_squares").fit(times, demos)
    again = PDMP.from_arrays(pdmp.to_arrays())
    chi = np.linspace(0.01, 1, 40)
    style = pdmp.style_matrix_[1]
    assert np.array_equal(pdmp.forcing(chi, style), again.forcing(chi, style))
    assert again.basis_fit == "least_squares"
