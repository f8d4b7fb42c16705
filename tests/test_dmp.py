"""Single-demonstration DMP, canonical system and the exact discrete inverse."""

import numpy as np
import pytest

from pdmp._basis import KernelBasis
from pdmp._dmp import DMP, DMPGains, euler_step, phase, resample_uniform, target_forcing


def min_jerk(t: np.ndarray) -> np.ndarray:
    return 10 * t**3 - 15 * t**4 + 6 * t**5


@pytest.fixture
def demo():
    t = np.linspace(0.0, 1.0, 1001)
    s = min_jerk(t)
    positions = np.column_stack([s, s + 0.5 * np.sin(np.pi * t) ** 2, -0.3 * s])
    return t, positions


def test_phase_decays_from_one_to_one_percent():
    gains = DMPGains()
    assert phase(0.0, 2.0, gains) == pytest.approx(1.0)
    assert phase(2.0, 2.0, gains) == pytest.approx(0.01)
    chi = phase(np.linspace(0, 2, 50), 2.0, gains)
    assert np.all(np.diff(chi) < 0)


def test_gains_default_to_critical_damping_and_reject_bad_values():
    assert DMPGains(spring=100.0).damping == pytest.approx(20.0)
    with pytest.raises(ValueError, match="spring"):
        DMPGains(spring=-1.0)
    with pytest.raises(ValueError, match="phase_decay"):
        DMPGains(phase_decay=float("nan"))


def test_target_forcing_inverts_the_discrete_step_exactly(demo):
    t, positions = demo
    gains = DMPGains()
    forcing = target_forcing(positions, 1.0, gains)
    dt = t[1] - t[0]
    q, qd = positions[0].copy(), np.zeros(3)
    chi = phase(t, 1.0, gains)
    for k in range(len(t) - 1):
        q, qd = euler_step(q, qd, chi[k], positions[0], positions[-1], forcing[k], 1.0, dt, gains)
    assert np.abs(q - positions[-1]).max() < 1e-9


def test_dmp_reproduces_its_demonstration(demo):
    t, positions = demo
    dmp = DMP(3, execution_time=1.0, dt=0.001, n_weights_per_dim=50).imitate(t, positions)
    times, reproduced = dmp.open_loop()
    assert times.shape == (1001,)
    # LWR smooths the forcing term; 5 mm on a motion of about 1 m
    assert np.abs(reproduced - positions).max() < 5e-3
    assert np.abs(reproduced[-1] - positions[-1]).max() < 2e-3


def test_dmp_adapts_to_new_start_and_goal(demo):
    t, positions = demo
    dmp = DMP(3, execution_time=1.0, dt=0.001, n_weights_per_dim=50).imitate(t, positions)
    dmp.configure(start=[0.5, 0.0, 0.2], goal=[2.0, -1.0, 1.0])
    _, reproduced = dmp.open_loop(run_t=2.0)  # longer than tau: settle on the attractor
    assert np.allclose(reproduced[0], [0.5, 0.0, 0.2])
    assert np.abs(reproduced[-1] - [2.0, -1.0, 1.0]).max() < 1e-2


def test_dmp_with_goal_equal_to_start_is_well_posed():
    t = np.linspace(0.0, 1.0, 501)
    loop = np.column_stack(
        [np.sin(2 * np.pi * t) * np.sin(np.pi * t), 0.3 * np.sin(np.pi * t) ** 2]
    )
    dmp = DMP(2, execution_time=1.0, dt=0.002, n_weights_per_dim=50).imitate(t, loop)
    _, reproduced = dmp.open_loop()
    assert np.all(np.isfinite(reproduced))
    assert np.abs(reproduced - loop).max() < 1e-2
    assert np.abs(reproduced[-1]).max() < 1e-2


def test_resample_rejects_bad_times_and_nan():
    with pytest.raises(ValueError, match="strictly increasing"):
        resample_uniform(np.array([0.0, 1.0, 1.0]), np.zeros((3, 2)), 5)
    with pytest.raises(ValueError, match="NaN"):
        resample_uniform(np.linspace(0, 1, 3), np.array([[0.0], [np.nan], [1.0]]), 5)


def test_kernel_basis_least_squares_is_more_accurate_than_lwr():
    basis = KernelBasis(30, float(np.log(100.0)))
    chi = np.exp(-np.log(100.0) * np.linspace(0, 1, 400))
    target = np.sin(6 * chi)[:, None] * chi[:, None]
    lwr = basis.evaluate(chi) @ basis.fit(chi, target)
    lsq = basis.evaluate(chi) @ basis.fit(chi, target, method="least_squares")
    err_lwr = np.abs(lwr - target).max()
    err_lsq = np.abs(lsq - target).max()
    assert err_lsq < 0.5 * err_lwr
    # LWR is accurate on average; its worst error sits at the sparse-kernel end chi ~ 1
    assert np.abs(lwr - target).mean() < 0.02
    with pytest.raises(ValueError, match="method"):
        basis.fit(chi, target, method="magic")
