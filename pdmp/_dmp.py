"""Dynamic movement primitives: canonical system, transformation system, single-demo DMP.

Notation (thesis eq. 2.1-2.4 and 3.1, with its typos fixed):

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
        ``a1`` of eq. (2.1) (1/s^2 after division by ``tau^2``, dimensionless here).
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
    """Canonical system in closed form, ``chi(t) = exp(-a_chi t / tau)`` (thesis eq. (2.4)).

    Parameters
    ----------
    t : float or np.ndarray, any shape
        Time since the start of the primitive [s].
    tau : float
        Execution time [s].
    gains : DMPGains
        Supplies ``a_chi`` (``phase_decay``).

    Returns
    -------
    np.ndarray, the shape of ``t``
        The phase ``chi``, in (0, 1] for ``t >= 0``.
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
    """Transformation system solved for ``qdd`` (thesis eq. (3.1), its typos fixed).

    ``qdd = (a1 (g - q) - a2 tau qd - a1 (g - q0) chi + a1 f) / tau^2``.

    Parameters
    ----------
    q : np.ndarray, shape (N,)
        Position (state variables, in their own units: m, rad).
    qd : np.ndarray, shape (N,)
        Velocity [unit/s].
    chi : float
        Phase.
    q0 : np.ndarray, shape (N,)
        Start of the primitive.
    goal : np.ndarray, shape (N,)
        Goal ``g``.
    forcing : np.ndarray, shape (N,)
        Forcing term ``f(chi)``, in position units.
    tau : float
        Execution time [s].
    gains : DMPGains
        ``a1`` and ``a2``.

    Returns
    -------
    np.ndarray, shape (N,)
        The acceleration [unit/s^2].
    """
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
    """One semi-implicit Euler step of the transformation system (velocity first, see the module).

    Parameters
    ----------
    q : np.ndarray, shape (N,)
        Position at step k.
    qd : np.ndarray, shape (N,)
        Velocity at step k [unit/s].
    chi : float
        Phase at step k.
    q0 : np.ndarray, shape (N,)
        Start of the primitive.
    goal : np.ndarray, shape (N,)
        Goal.
    forcing : np.ndarray, shape (N,)
        Forcing term at step k.
    tau : float
        Execution time [s].
    dt : float
        Step [s].
    gains : DMPGains
        The system's gains.

    Returns
    -------
    q_next : np.ndarray, shape (N,)
        ``q + dt * qd_next``.
    qd_next : np.ndarray, shape (N,)
        ``qd + dt * qdd``, ``qdd`` from :func:`acceleration`.
    """
    qd_next = qd + dt * acceleration(q, qd, chi, q0, goal, forcing, tau, gains)
    return q + dt * qd_next, qd_next


def target_forcing(
    positions: np.ndarray, tau: float, gains: DMPGains, goal: np.ndarray | None = None
) -> np.ndarray:
    """Target forcing term of a demonstration sampled uniformly over ``[0, tau]``.

    Inverts the discrete step exactly (eq. (2.1) with discrete derivatives)::

        qd[0] = 0,  qd[k] = (q[k] - q[k-1]) / dt,  qdd[k] = (qd[k+1] - qd[k]) / dt
        f[k]  = (tau^2 qdd[k] - a1 (g - q[k]) + a2 tau qd[k] + a1 (g - q0) chi[k]) / a1

    Parameters
    ----------
    positions : np.ndarray, shape (K + 1, N)
        The demonstration at ``t_k = k tau / K`` (K >= 2).
    tau : float
        Its duration [s].
    gains : DMPGains
        The system's gains.
    goal : np.ndarray, shape (N,), optional
        Goal ``g``; defaults to the last sample.

    Returns
    -------
    np.ndarray, shape (K, N)
        ``f`` at the phases ``chi(t_k)``, k = 0..K-1.

    Raises
    ------
    ValueError
        If ``positions`` is not finite or has fewer than 3 samples, ``tau`` is not > 0, or
        ``goal`` has the wrong length.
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
    """Target forcing term from continuous derivatives (eq. (2.1), no discrete step).

    A cubic spline ``q(t)`` (not-a-knot) through the demonstration's own samples gives ``q``,
    ``qd`` and ``qdd`` at ``n_samples`` times uniform over ``[t_0, t_end]``, and

        f(t) = (tau^2 qdd - a1 (g - q) + a2 tau qd + a1 (g - q0) chi(t)) / a1,

    with ``tau = t_end - t_0``, ``q0``, ``g`` the first and last samples. The continuous
    transformation system driven by this ``f`` reproduces the spline exactly, whatever step a
    rollout then takes.

    Parameters
    ----------
    times : np.ndarray, shape (T,)
        Strictly increasing sample times [s].
    positions : np.ndarray, shape (T, N)
        The demonstration at those times.
    n_samples : int
        Samples of the result (the fit grid).
    gains : DMPGains
        The system's gains.

    Returns
    -------
    np.ndarray, shape (n_samples, N)
        ``f`` at the phases ``chi(t_j)``.

    Raises
    ------
    ValueError
        If ``times`` or ``positions`` is not finite or the duration is not > 0.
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
    times : np.ndarray, shape (T,)
        Strictly increasing sample times [s] (T >= 3).
    positions : np.ndarray, shape (T, N)
        The demonstration at those times.
    n_samples : int
        Samples of the result.

    Returns
    -------
    np.ndarray, shape (n_samples, N)
        The positions at ``linspace(times[0], times[-1], n_samples)`` (a copy of ``positions``
        when the samples already lie there).

    Raises
    ------
    ValueError
        If the arrays are not finite, their lengths differ, ``T < 3``, or ``times`` is not
        strictly increasing.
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
    generator), which is several times faster than one spline each. Nothing is checked here (see
    :func:`resample_uniform` for what the inputs must satisfy).

    Parameters
    ----------
    times : list of M np.ndarray, each shape (T_m,)
        Each demonstration's strictly increasing sample times [s].
    positions : list of M np.ndarray, each shape (T_m, N)
        Each demonstration's samples.
    n_samples : int
        Samples per demonstration of the result.

    Returns
    -------
    np.ndarray, shape (M, n_samples, N)
        Demonstration m at ``linspace(t_m[0], t_m[-1], n_samples)``.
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
    n_dims : int
        Number of state variables N (>= 1).
    execution_time : float
        ``tau`` [s] (> 0); :meth:`imitate` replaces it by the demonstration's duration.
    dt : float
        Integration step [s] (> 0).
    n_weights_per_dim : int
        Gaussian kernels per state variable (thesis eq. (2.2)-(2.3)).
    gains : DMPGains, optional
        Transformation and canonical system gains (default: ``DMPGains()``).

    Attributes
    ----------
    weights_ : np.ndarray, shape (n_weights_per_dim, N)
        Kernel weights, fitted by :meth:`imitate` (None before).
    start_, goal_ : np.ndarray, shape (N,)
        Taken from the demonstration; change them with :meth:`configure`.

    Raises
    ------
    ValueError
        If ``n_dims < 1`` or ``execution_time`` or ``dt`` is not a finite number > 0.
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

        The demonstration is resampled at ``dt``, its target forcing term (:func:`target_forcing`)
        fitted by LWR; its first and last samples become the start and the goal.

        Parameters
        ----------
        times : np.ndarray, shape (T,)
            Strictly increasing sample times [s]; ``times[-1] - times[0]`` becomes ``tau``.
        positions : np.ndarray, shape (T, N)
            The demonstration.

        Returns
        -------
        DMP
            ``self``, fitted.

        Raises
        ------
        ValueError
            If the arrays are not finite, do not match, or ``positions`` does not have N columns.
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
        """Set a new start and/or goal for the next rollout.

        Parameters
        ----------
        start : np.ndarray, shape (N,), optional
            New start; None keeps the current one.
        goal : np.ndarray, shape (N,), optional
            New goal; None keeps the current one.

        Raises
        ------
        ValueError
            If a given vector is not finite or not of length N.
        """
        if start is not None:
            self.start_ = as_vector(start, "start", self.n_dims)
        if goal is not None:
            self.goal_ = as_vector(goal, "goal", self.n_dims)

    def forcing(self, chi: np.ndarray | float) -> np.ndarray:
        """Forcing term ``f(chi)`` (thesis eq. (2.2)).

        Parameters
        ----------
        chi : float or np.ndarray, shape (P,)
            Phases.

        Returns
        -------
        np.ndarray, shape (N,) or (P, N)
            ``f`` for a scalar phase, one row per phase otherwise.

        Raises
        ------
        RuntimeError
            Before :meth:`imitate`.
        """
        if self.weights_ is None:
            raise RuntimeError("DMP.forcing: call imitate() first")
        return self.basis.evaluate(chi) @ self.weights_

    def open_loop(self, run_t: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Integrate from the start, at rest, for ``run_t`` seconds (default: tau).

        Parameters
        ----------
        run_t : float, optional
            Duration of the rollout [s]; None runs for ``tau``.

        Returns
        -------
        times : np.ndarray, shape (K + 1,)
            ``k * dt`` [s], ``K = round(run_t / dt)`` (at least 1).
        positions : np.ndarray, shape (K + 1, N)
            The rollout, by :func:`euler_step`.

        Raises
        ------
        RuntimeError
            Before :meth:`imitate`.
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
