"""Dynamic movement primitives: canonical system, transformation system, single-demo DMP.

Notation (DESIGN.md §1.1, thesis eq. 2.1-2.4 and 3.1 with its typos fixed):

.. math::

    \\tau \\dot\\chi = -a_\\chi \\chi, \\qquad \\chi(0) = 1

    \\tau^2 \\ddot q = a_1 (g - q) - a_2 \\tau \\dot q - a_1 (g - q_0) \\chi + a_1 f(\\chi)

``q`` is the state (N,), ``q0`` the start, ``g`` the goal, ``tau`` the execution time in seconds,
``chi`` the phase (1 at the start, ``exp(-a_chi)`` at ``t = tau``). The ``(g - q0) chi`` term keeps
the system well posed when ``g == q0``: nothing is divided by ``g - q0``.

Time is discretized with the semi-implicit Euler step (velocity first, then position with the new
velocity), which is stable for the stiff gains used here and keeps the trajectory affine in the
forcing term, the start and the goal (see :mod:`pdmp._rollout`)::

    qd[k+1] = qd[k] + dt * qdd[k]
    q[k+1]  = q[k]  + dt * qd[k+1]

The target forcing term of a demonstration is obtained by inverting exactly that discrete step, so
a demonstration sampled at the rollout's ``dt`` is reproduced to round-off by its own forcing term.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pdmp._basis import KernelBasis
from pdmp._checks import as_matrix, as_vector, check_positive

__all__ = [
    "DMPGains",
    "phase",
    "acceleration",
    "euler_step",
    "target_forcing",
    "spline_target_forcing",
    "resample_uniform",
    "resample_many",
    "DMP",
]


@dataclass(frozen=True)
class DMPGains:
    """Gains of the transformation and canonical systems.

    Parameters
    ----------
    spring : float
        ``a1`` of DESIGN.md §1.1 (1/s^2 after division by ``tau^2``, dimensionless here).
    damping : float or None
        ``a2``; ``None`` gives critical damping ``2 * sqrt(a1)``.
    phase_decay : float
        ``a_chi``; the default makes ``chi(tau) = 0.01``.
    """

    spring: float = 156.25
    damping: float | None = None
    phase_decay: float = float(np.log(100.0))

    def __post_init__(self) -> None:
        check_positive(self.spring, "spring")
        check_positive(self.phase_decay, "phase_decay")
        if self.damping is None:
            object.__setattr__(self, "damping", 2.0 * float(np.sqrt(self.spring)))
        check_positive(self.damping, "damping")

    @property
    def a1(self) -> float:
        return self.spring

    @property
    def a2(self) -> float:
        return float(self.damping)  # type: ignore[arg-type]


def phase(t: np.ndarray | float, tau: float, gains: DMPGains) -> np.ndarray:
    """Canonical system in closed form, ``chi(t) = exp(-a_chi t / tau)``.

    Parameters
    ----------
    t : array of shape (...,), seconds since the start of the primitive.
    tau : execution time in seconds.

    Returns
    -------
    chi : array of shape (...,), in (0, 1].
    """
    return np.exp(-gains.phase_decay * np.asarray(t, dtype=float) / tau)


def acceleration(
    q: np.ndarray,
    qd: np.ndarray,
    chi: float,
    q0: np.ndarray,
    goal: np.ndarray,
    forcing: np.ndarray,
    tau: float,
    gains: DMPGains,
) -> np.ndarray:
    """Transformation system solved for ``qdd`` (all arrays (N,) except ``chi``)."""
    a1, a2 = gains.a1, gains.a2
    return (a1 * (goal - q) - a2 * tau * qd - a1 * (goal - q0) * chi + a1 * forcing) / tau**2


def euler_step(
    q: np.ndarray,
    qd: np.ndarray,
    chi: float,
    q0: np.ndarray,
    goal: np.ndarray,
    forcing: np.ndarray,
    tau: float,
    dt: float,
    gains: DMPGains,
) -> tuple[np.ndarray, np.ndarray]:
    """One semi-implicit Euler step of the transformation system.

    Returns ``(q_next, qd_next)``, each (N,).
    """
    qd_next = qd + dt * acceleration(q, qd, chi, q0, goal, forcing, tau, gains)
    return q + dt * qd_next, qd_next


def target_forcing(
    positions: np.ndarray, tau: float, gains: DMPGains, goal: np.ndarray | None = None
) -> np.ndarray:
    """Target forcing term of a demonstration sampled uniformly over ``[0, tau]``.

    Inverts the discrete step exactly (DESIGN.md §1.1 with discrete derivatives)::

        qd[0] = 0,  qd[k] = (q[k] - q[k-1]) / dt,  qdd[k] = (qd[k+1] - qd[k]) / dt
        f[k]  = (tau^2 qdd[k] - a1 (g - q[k]) + a2 tau qd[k] + a1 (g - q0) chi[k]) / a1

    Parameters
    ----------
    positions : array of shape (K + 1, N), the demonstration at ``t_k = k tau / K``.
    tau : its duration in seconds.
    goal : (N,), defaults to the last sample.

    Returns
    -------
    forcing : array of shape (K, N), ``f`` at the phases ``chi(t_k)``, k = 0..K-1.
    """
    positions = as_matrix(positions, "positions")
    n_steps = positions.shape[0] - 1
    if n_steps < 2:
        raise ValueError("positions: a demonstration needs at least 3 samples")
    check_positive(tau, "tau")
    dt = tau / n_steps
    q0 = positions[0]
    goal = positions[-1] if goal is None else as_vector(goal, "goal", positions.shape[1])
    velocities = np.zeros_like(positions)
    velocities[1:] = np.diff(positions, axis=0) / dt
    accelerations = np.diff(velocities, axis=0) / dt  # (K, N)
    chi = phase(np.arange(n_steps) * dt, tau, gains)[:, None]
    q = positions[:-1]
    qd = velocities[:-1]
    a1, a2 = gains.a1, gains.a2
    return (tau**2 * accelerations - a1 * (goal - q) + a2 * tau * qd + a1 * (goal - q0) * chi) / a1


def spline_target_forcing(
    times: np.ndarray, positions: np.ndarray, n_samples: int, gains: DMPGains
) -> np.ndarray:
    """Target forcing term from continuous derivatives (DESIGN.md §1.1, no discrete step).

    A cubic spline ``q(t)`` (not-a-knot) through the demonstration's own samples gives ``q``,
    ``qd`` and ``qdd`` at ``n_samples`` times uniform over ``[t_0, t_end]``, and

        f(t) = (tau^2 qdd - a1 (g - q) + a2 tau qd + a1 (g - q0) chi(t)) / a1,

    with ``tau = t_end - t_0``, ``q0``, ``g`` the first and last samples. The continuous
    transformation system driven by this ``f`` reproduces the spline exactly, whatever step a
    rollout then takes.

    Parameters
    ----------
    times : (T,) strictly increasing seconds; positions : (T, N).
    n_samples : samples of the result (the fit grid).

    Returns
    -------
    (n_samples, N) ``f`` at the phases ``chi(t_j)``.
    """
    from scipy.interpolate import CubicSpline

    times = as_vector(times, "times")
    positions = as_matrix(positions, "positions")
    tau = float(times[-1] - times[0])
    check_positive(tau, "duration")
    spline = CubicSpline(times - times[0], positions, axis=0)
    grid = np.linspace(0.0, tau, n_samples)
    q, qd, qdd = spline(grid), spline(grid, 1), spline(grid, 2)
    q0, goal = positions[0], positions[-1]
    chi = phase(grid, tau, gains)[:, None]
    a1, a2 = gains.a1, gains.a2
    return (tau**2 * qdd - a1 * (goal - q) + a2 * tau * qd + a1 * (goal - q0) * chi) / a1


def resample_uniform(times: np.ndarray, positions: np.ndarray, n_samples: int) -> np.ndarray:
    """Resample a demonstration onto ``n_samples`` points uniform in time.

    A cubic spline (not-a-knot) through the samples keeps velocities and accelerations smooth,
    which matters because the target forcing term uses second differences.

    Parameters
    ----------
    times : (T,), strictly increasing seconds.
    positions : (T, N).

    Returns
    -------
    resampled : (n_samples, N), at ``linspace(times[0], times[-1], n_samples)``.
    """
    from scipy.interpolate import CubicSpline

    times = as_vector(times, "times")
    positions = as_matrix(positions, "positions")
    if positions.shape[0] != times.shape[0]:
        raise ValueError(
            f"positions: {positions.shape[0]} samples but times has {times.shape[0]}"
        )
    if times.shape[0] < 3:
        raise ValueError("times: a demonstration needs at least 3 samples")
    if np.any(np.diff(times) <= 0.0):
        raise ValueError("times: must be strictly increasing")
    grid = np.linspace(times[0], times[-1], n_samples)
    if times.shape[0] == n_samples and np.allclose(times, grid, rtol=0.0, atol=1e-12):
        return positions.copy()
    return CubicSpline(times, positions, axis=0)(grid)


def resample_many(
    times: list[np.ndarray], positions: list[np.ndarray], n_samples: int
) -> np.ndarray:
    """Resample M validated demonstrations onto ``n_samples`` points uniform in their own time.

    Demonstrations whose normalized time grids ``(t - t0) / (t_end - t0)`` coincide are resampled
    by one spline over all their columns at once (the usual case: demonstrations from one
    generator), which is several times faster than one spline each.

    Returns (M, n_samples, N).
    """
    from scipy.interpolate import CubicSpline

    n_dims = positions[0].shape[1]
    out = np.empty((len(positions), n_samples, n_dims))
    groups: dict[tuple[int, bytes], list[int]] = {}
    normalized = []
    for m, t in enumerate(times):
        u = (t - t[0]) / (t[-1] - t[0])
        normalized.append(u)
        groups.setdefault((len(u), np.round(u, 12).tobytes()), []).append(m)
    grid = np.linspace(0.0, 1.0, n_samples)
    for members in groups.values():
        u = normalized[members[0]]
        stacked = np.concatenate([positions[m] for m in members], axis=1)
        hits = np.clip(np.searchsorted(u, grid - 1e-12), 0, len(u) - 1)
        if np.allclose(u[hits], grid, rtol=0.0, atol=1e-12):
            values = stacked[hits]  # the grid is a subset of the samples: exact, no spline
        else:
            values = CubicSpline(u, stacked, axis=0)(grid)
        for j, m in enumerate(members):
            out[m] = values[:, j * n_dims:(j + 1) * n_dims]
    return out


class DMP:
    """Classic single-demonstration DMP with Gaussian kernels fitted by LWR (the baseline).

    Parameters
    ----------
    n_dims : number of state variables N.
    execution_time : tau in seconds.
    dt : integration step in seconds.
    n_weights_per_dim : Gaussian kernels per state variable (thesis eq. 2.2-2.3).
    gains : transformation/canonical system gains.

    Attributes
    ----------
    weights_ : (n_weights_per_dim, N), fitted by :meth:`imitate`.
    start_, goal_ : (N,), taken from the demonstration; change with :meth:`configure`.
    """

    def __init__(
        self,
        n_dims: int,
        execution_time: float = 1.0,
        dt: float = 0.01,
        n_weights_per_dim: int = 30,
        gains: DMPGains | None = None,
    ) -> None:
        if int(n_dims) < 1:
            raise ValueError("n_dims: must be at least 1")
        check_positive(execution_time, "execution_time")
        check_positive(dt, "dt")
        self.n_dims = int(n_dims)
        self.execution_time = float(execution_time)
        self.dt = float(dt)
        self.gains = gains or DMPGains()
        self.basis = KernelBasis(n_weights_per_dim, self.gains.phase_decay)
        self.weights_: np.ndarray | None = None
        self.start_ = np.zeros(self.n_dims)
        self.goal_ = np.zeros(self.n_dims)

    def imitate(self, times: np.ndarray, positions: np.ndarray) -> DMP:
        """Fit the forcing term to one demonstration.

        Parameters
        ----------
        times : (T,) seconds, strictly increasing; ``times[-1] - times[0]`` becomes tau.
        positions : (T, N).
        """
        times = as_vector(times, "times")
        positions = as_matrix(positions, "positions", n_cols=self.n_dims)
        self.execution_time = float(times[-1] - times[0])
        n_samples = max(int(round(self.execution_time / self.dt)) + 1, 3)
        resampled = resample_uniform(times, positions, n_samples)
        forcing = target_forcing(resampled, self.execution_time, self.gains)
        chi = phase(
            np.linspace(0.0, self.execution_time, n_samples)[:-1], self.execution_time, self.gains
        )
        self.weights_ = self.basis.fit(chi, forcing)
        self.start_ = resampled[0].copy()
        self.goal_ = resampled[-1].copy()
        return self

    def configure(self, start: np.ndarray | None = None, goal: np.ndarray | None = None) -> None:
        """Set a new start and/or goal (N,) for the next rollout."""
        if start is not None:
            self.start_ = as_vector(start, "start", self.n_dims)
        if goal is not None:
            self.goal_ = as_vector(goal, "goal", self.n_dims)

    def forcing(self, chi: np.ndarray | float) -> np.ndarray:
        """Forcing term ``f(chi)``: (N,) for a scalar phase, (P, N) for (P,) phases."""
        if self.weights_ is None:
            raise RuntimeError("DMP.forcing: call imitate() first")
        return self.basis.evaluate(chi) @ self.weights_

    def open_loop(self, run_t: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Integrate from the start, at rest, for ``run_t`` seconds (default: tau).

        Returns
        -------
        times : (K + 1,) seconds.
        positions : (K + 1, N).
        """
        run_t = self.execution_time if run_t is None else float(run_t)
        n_steps = max(int(round(run_t / self.dt)), 1)
        times = np.arange(n_steps + 1) * self.dt
        forcing = self.forcing(phase(times[:-1], self.execution_time, self.gains))
        positions = np.empty((n_steps + 1, self.n_dims))
        q, qd = self.start_.copy(), np.zeros(self.n_dims)
        positions[0] = q
        chi = phase(times[:-1], self.execution_time, self.gains)
        for k in range(n_steps):
            q, qd = euler_step(
                q, qd, chi[k], self.start_, self.goal_, forcing[k], self.execution_time,
                self.dt, self.gains,
            )
            positions[k + 1] = q
        return times, positions
