"""Online reproduction of a PDMP: closed form (thesis 4.1, eq. 4.3-4.8) and step by step.

With the semi-implicit Euler step of :mod:`pdmp._dmp` the state of every variable obeys

.. math::

    x_{k+1} = A x_k + b\\, u_k, \\quad x = [q, \\dot q], \\quad
    A = \\begin{bmatrix} 1 - dt^2 c_1 & dt (1 - dt\\, c_2) \\\\
        -dt\\, c_1 & 1 - dt\\, c_2 \\end{bmatrix},
    \\quad b = \\begin{bmatrix} dt^2 \\\\ dt \\end{bmatrix}

with ``c1 = a1 / tau^2``, ``c2 = a2 / tau`` and the input (the drift of eq. 4.5 with its typo
fixed, plus the forcing term)

.. math::

    u_k = c_1 \\left(g - (g - q_0) \\chi_k\\right) + c_1\\, s_n^T b_n(\\chi_k).

The trajectory is therefore affine in the style vector, the initial state, the start and the goal:

.. math::

    \\tilde q = \\Phi s + \\Psi(q_{init}, \\dot q_{init}, q_0, g) \\qquad \\text{(eq. 4.6)}.

:class:`ClosedForm` precomputes ``Phi`` and the columns of ``Psi`` once per (duration, number of
steps) by running the linear recursion on every basis column at once (``scipy.signal.lfilter``);
a plan is then one matrix-vector product. :class:`Stepper` advances the same recursion one control
period at a time from a measured state, for closed-loop agents; both agree to round-off.

Exact discretization (``pdmp.rollout == "exact"``). Instead of the Euler step, the continuous
system ``x' = F x + G u(t)``, ``F = [[0, 1], [-c_1, -c_2]]``, ``G = [0, 1]^T``, is integrated
exactly for an input linear between samples (first-order hold):

.. math::

    x_{k+1} = e^{F dt} x_k + b_0 u_k + b_1 u_{k+1}, \\qquad
    \\exp\\left(\\begin{bmatrix} F & G & 0 \\\\ 0 & 0 & 1 \\\\ 0 & 0 & 0 \\end{bmatrix} dt\\right)
    = \\begin{bmatrix} e^{F dt} & \\Gamma_a & \\Gamma_b \\\\ \\cdot & \\cdot & \\cdot
    \\end{bmatrix}, \\quad b_1 = \\Gamma_b / dt, \\; b_0 = \\Gamma_a - b_1.

Still affine in the style (the same ``Phi s + Psi``), and the only error left is the input's
deviation from a line within one step, ``O(dt^2)`` and far below a millimetre for these motions
at 201 steps; the Euler step's error is first order. :class:`Stepper` takes the same exact step.

A rollout may start part-way through the primitive (``start_time_s > 0``, a re-plan from the
current state): the phase continues from ``chi(start_time_s)`` and ``q0`` stays the primitive's
start, so the motion is continuous in position and velocity.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from pdmp._checks import as_vector, check_positive
from pdmp._dmp import DMPGains, euler_step, phase
from pdmp._parametric import PDMP

__all__ = ["ClosedForm", "Stepper", "transition", "exact_transition"]


def exact_transition(dt: float, tau: float, gains: DMPGains
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact first-order-hold system ``x[k+1] = A x[k] + b0 u[k] + b1 u[k+1]`` (module docstring).

    The continuous transformation system of one state variable, ``x = [q, qd]``, integrated
    exactly over ``dt`` for an input linear between samples.

    Parameters
    ----------
    dt : float
        Step [s].
    tau : float
        Execution time of the primitive [s].
    gains : DMPGains
        ``a1`` and ``a2``.

    Returns
    -------
    A : np.ndarray, shape (2, 2)
        State transition ``exp(F dt)``.
    b0 : np.ndarray, shape (2,)
        Gain of the input at the step's start.
    b1 : np.ndarray, shape (2,)
        Gain of the input at the step's end.
    """
    from scipy.linalg import expm

    c1, c2 = gains.a1 / tau**2, gains.a2 / tau
    augmented = np.zeros((4, 4))
    augmented[:2, :2] = [[0.0, 1.0], [-c1, -c2]]
    augmented[1, 2] = 1.0
    augmented[2, 3] = 1.0
    exponential = expm(augmented * dt)
    b1 = exponential[:2, 3] / dt
    return exponential[:2, :2], exponential[:2, 2] - b1, b1


def _numerators(matrix: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Transfer-function numerators (in ``z^-1``) from an input entering as ``b u[k]`` to ``q``
    and ``qd`` (one-step delay)."""
    return (np.array([0.0, b[0], matrix[0, 1] * b[1] - matrix[1, 1] * b[0]]),
            np.array([0.0, b[1], matrix[1, 0] * b[0] - matrix[0, 0] * b[1]]))


def transition(dt: float, tau: float, gains: DMPGains) -> tuple[np.ndarray, np.ndarray]:
    """Per-variable discrete system ``x[k+1] = A x[k] + b u[k]`` of the semi-implicit Euler step.

    Thesis eq. (4.3)-(4.4) discretized as :func:`pdmp.euler_step` does, for one state variable,
    ``x = [q, qd]``.

    Parameters
    ----------
    dt : float
        Step [s].
    tau : float
        Execution time of the primitive [s].
    gains : DMPGains
        ``a1`` and ``a2``.

    Returns
    -------
    A : np.ndarray, shape (2, 2)
        State transition (module docstring).
    b : np.ndarray, shape (2,)
        Input gain ``[dt^2, dt]``.
    """
    c1 = gains.a1 / tau**2
    c2 = gains.a2 / tau
    matrix = np.array(
        [[1.0 - dt**2 * c1, dt * (1.0 - dt * c2)], [-dt * c1, 1.0 - dt * c2]], dtype=float
    )
    return matrix, np.array([dt**2, dt])


class ClosedForm:
    """``q = Phi s + Psi`` for one PDMP over a fixed time grid (thesis eq. (4.6)-(4.8)).

    Parameters
    ----------
    pdmp : PDMP
        A fitted primitive.
    duration_s : float
        ``tau``, the primitive's execution time [s] (> 0).
    n_steps : int
        Samples of the trajectory (K + 1), including the initial state (>= 2).
    start_time_s : float
        Time within the primitive of the first sample [s] (0 for a fresh start; > 0 for a
        re-plan part-way), in ``[0, end_time_s)``.
    end_time_s : float, optional
        Time of the last sample [s]; defaults to ``duration_s``.

    Attributes
    ----------
    times : np.ndarray, shape (K + 1,)
        Sample times since the primitive's start [s].
    dt : float
        Step between samples [s].
    phase : np.ndarray, shape (K + 1,)
        The phase at each sample.
    phi_positions : np.ndarray, shape (K + 1, N, L)
        ``Phi`` of the positions (eq. (4.7)): ``q[k, n] = phi_positions[k, n] @ s + ...``;
        block sparse.
    phi_positions_2d : np.ndarray, shape ((K + 1) N, L)
        The same as a C-contiguous matrix (t-major rows).
    phi_velocities, phi_velocities_2d : np.ndarray
        The same for the velocities.
    psi_positions : np.ndarray, shape (K + 1, 4)
        ``Psi`` of the positions (eq. (4.8)): the columns multiplying
        ``[q_init, qd_init, q0, goal]`` of each variable.
    psi_velocities : np.ndarray, shape (K + 1, 4)
        The same for the velocities.

    Raises
    ------
    ValueError
        If ``duration_s`` is not > 0, ``n_steps < 2`` or ``start_time_s`` is outside
        ``[0, end_time_s)``.
    RuntimeError
        If ``pdmp`` is not fitted.
    """

    def __init__(
        self,
        pdmp: PDMP,
        duration_s: float,
        n_steps: int = 1001,
        start_time_s: float = 0.0,
        end_time_s: float | None = None,
    ) -> None:
        check_positive(duration_s, "duration_s")
        if int(n_steps) < 2:
            raise ValueError("n_steps: need at least 2 samples")
        end_time_s = float(duration_s) if end_time_s is None else float(end_time_s)
        if not 0.0 <= start_time_s < end_time_s:
            raise ValueError(
                f"start_time_s: must be in [0, end_time_s={end_time_s}), got {start_time_s!r}"
            )
        pdmp._check_fitted()
        self.pdmp = pdmp
        self.duration_s = float(duration_s)
        self.n_steps = int(n_steps)
        self.start_time_s = float(start_time_s)
        self.dt = (end_time_s - self.start_time_s) / (self.n_steps - 1)
        n_intervals = self.n_steps - 1
        self.times = self.start_time_s + np.arange(self.n_steps) * self.dt
        chi = phase(self.times, self.duration_s, pdmp.gains)  # (K + 1,), last one unused
        self.phase = chi
        exact = getattr(pdmp, "rollout", "euler") == "exact"
        if exact:
            matrix, b, b_next = exact_transition(self.dt, self.duration_s, pdmp.gains)
        else:
            matrix, b = transition(self.dt, self.duration_s, pdmp.gains)
        c1 = pdmp.gains.a1 / self.duration_s**2
        trace, det = np.trace(matrix), np.linalg.det(matrix)
        denominator = np.array([1.0, -trace, det])
        # transfer functions from u to q and to qd (one-step delay: numerator[0] = 0)
        num_q, num_v = _numerators(matrix, b)

        basis = pdmp.basis_values(chi)  # N arrays (K + 1, L_n)
        inputs = [c1 * (1.0 - chi), c1 * chi]  # goal and start drift
        forcing_cols = np.hstack(basis) * c1  # (K + 1, L)
        stacked = np.column_stack([forcing_cols, *inputs])
        following = np.zeros_like(stacked)
        following[:-1] = stacked[1:]  # u[k + 1]: its last sample would act after the horizon
        stacked[-1] = 0.0  # the last sample's input never acts within the horizon
        response_q = lfilter(num_q, denominator, stacked, axis=0)
        response_v = lfilter(num_v, denominator, stacked, axis=0)
        if exact:
            next_q, next_v = _numerators(matrix, b_next)
            response_q += lfilter(next_q, denominator, following, axis=0)
            response_v += lfilter(next_v, denominator, following, axis=0)

        n_dims, n_styles = pdmp.n_dims, pdmp.n_styles
        self.phi_positions = np.zeros((self.n_steps, n_dims, n_styles))
        self.phi_velocities = np.zeros((self.n_steps, n_dims, n_styles))
        for n, sl in enumerate(pdmp.style_slices()):
            self.phi_positions[:, n, sl] = response_q[:, sl]
            self.phi_velocities[:, n, sl] = response_v[:, sl]
        self.phi_positions_2d = np.ascontiguousarray(
            self.phi_positions.reshape(self.n_steps * n_dims, n_styles)
        )
        self.phi_velocities_2d = np.ascontiguousarray(
            self.phi_velocities.reshape(self.n_steps * n_dims, n_styles)
        )

        free_q = self._free_response(matrix, denominator, n_intervals)  # (K + 1, 2, 2)
        self.psi_positions = np.column_stack(
            [free_q[:, 0, 0], free_q[:, 0, 1], response_q[:, -1], response_q[:, -2]]
        )
        self.psi_velocities = np.column_stack(
            [free_q[:, 1, 0], free_q[:, 1, 1], response_v[:, -1], response_v[:, -2]]
        )

    @staticmethod
    def _free_response(matrix: np.ndarray, denominator: np.ndarray, n_intervals: int) -> np.ndarray:
        """``A^k`` for k = 0..K as (K + 1, 2, 2), from the characteristic recursion."""
        out = np.empty((n_intervals + 1, 2, 2))
        for row in range(2):
            for col in range(2):
                seed = np.zeros(n_intervals + 1)
                first = 1.0 if row == col else 0.0
                seed[0] = first
                if n_intervals >= 1:
                    seed[1] = matrix[row, col] + denominator[1] * first
                out[:, row, col] = lfilter([1.0], denominator, seed)
        return out

    def _affine_inputs(
        self,
        q0: np.ndarray,
        goal: np.ndarray,
        q_init: np.ndarray | None,
        qd_init: np.ndarray | None,
    ) -> np.ndarray:
        n_dims = self.pdmp.n_dims
        q0 = as_vector(q0, "q0", n_dims)
        goal = as_vector(goal, "goal", n_dims)
        q_init = q0 if q_init is None else as_vector(q_init, "q_init", n_dims)
        qd_init = np.zeros(n_dims) if qd_init is None else as_vector(qd_init, "qd_init", n_dims)
        return np.vstack([q_init, qd_init, q0, goal])  # (4, N)

    def psi(
        self,
        q0: np.ndarray,
        goal: np.ndarray,
        q_init: np.ndarray | None = None,
        qd_init: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The style-independent parts ``Psi`` of positions and velocities (eq. (4.8)).

        Parameters
        ----------
        q0 : np.ndarray, shape (N,)
            Start of the primitive (the ``q0`` of its drift term).
        goal : np.ndarray, shape (N,)
            Goal.
        q_init : np.ndarray, shape (N,), optional
            Position at the first sample; defaults to ``q0``.
        qd_init : np.ndarray, shape (N,), optional
            Velocity at the first sample [unit/s]; defaults to 0 (a fresh start at rest).

        Returns
        -------
        positions : np.ndarray, shape (K + 1, N)
            ``Psi`` of the positions.
        velocities : np.ndarray, shape (K + 1, N)
            ``Psi`` of the velocities [unit/s].

        Raises
        ------
        ValueError
            If a vector is not finite or has the wrong length.
        """
        inputs = self._affine_inputs(q0, goal, q_init, qd_init)
        return self.psi_positions @ inputs, self.psi_velocities @ inputs

    def positions(
        self,
        style: np.ndarray,
        q0: np.ndarray,
        goal: np.ndarray,
        q_init: np.ndarray | None = None,
        qd_init: np.ndarray | None = None,
    ) -> np.ndarray:
        """Trajectory positions ``Phi s + Psi`` (thesis eq. (4.6)).

        Parameters
        ----------
        style : np.ndarray, shape (L,)
            Style vector.
        q0 : np.ndarray, shape (N,)
            Start of the primitive (the ``q0`` of its drift term).
        goal : np.ndarray, shape (N,)
            Goal.
        q_init : np.ndarray, shape (N,), optional
            Position at the first sample; defaults to ``q0``.
        qd_init : np.ndarray, shape (N,), optional
            Velocity at the first sample [unit/s]; defaults to 0 (a fresh start at rest).

        Returns
        -------
        np.ndarray, shape (K + 1, N)
            The positions at :attr:`times`.

        Raises
        ------
        ValueError
            If a vector is not finite or has the wrong length.
        """
        style = np.asarray(style, dtype=float)
        if style.shape != (self.pdmp.n_styles,):
            style = self.pdmp.check_style(style)
        inputs = self._affine_inputs(q0, goal, q_init, qd_init)
        shaped = (self.phi_positions_2d @ style).reshape(self.n_steps, self.pdmp.n_dims)
        return shaped + self.psi_positions @ inputs

    def velocities(
        self,
        style: np.ndarray,
        q0: np.ndarray,
        goal: np.ndarray,
        q_init: np.ndarray | None = None,
        qd_init: np.ndarray | None = None,
    ) -> np.ndarray:
        """Trajectory velocities ``Phi_v s + Psi_v``.

        Parameters
        ----------
        style : np.ndarray, shape (L,)
            Style vector.
        q0 : np.ndarray, shape (N,)
            Start of the primitive (the ``q0`` of its drift term).
        goal : np.ndarray, shape (N,)
            Goal.
        q_init : np.ndarray, shape (N,), optional
            Position at the first sample; defaults to ``q0``.
        qd_init : np.ndarray, shape (N,), optional
            Velocity at the first sample [unit/s]; defaults to 0 (a fresh start at rest).

        Returns
        -------
        np.ndarray, shape (K + 1, N)
            The velocities at :attr:`times` [unit/s].

        Raises
        ------
        ValueError
            If a vector is not finite or has the wrong length.
        """
        style = self.pdmp.check_style(style)
        inputs = self._affine_inputs(q0, goal, q_init, qd_init)
        shaped = (self.phi_velocities_2d @ style).reshape(self.n_steps, self.pdmp.n_dims)
        return shaped + self.psi_velocities @ inputs


class Stepper:
    """Advance a PDMP one control period at a time from a measured state (closed loop).

    Parameters
    ----------
    pdmp : PDMP
        A fitted primitive; its ``rollout`` option picks the Euler or the exact step.
    style : np.ndarray, shape (L,)
        Style vector.
    q0 : np.ndarray, shape (N,)
        Start of the primitive.
    goal : np.ndarray, shape (N,)
        Goal.
    duration_s : float
        ``tau`` [s] (> 0).

    Raises
    ------
    ValueError
        If ``duration_s`` is not > 0 or a vector is not finite or has the wrong length.
    """

    def __init__(
        self, pdmp: PDMP, style: np.ndarray, q0: np.ndarray, goal: np.ndarray, duration_s: float
    ) -> None:
        check_positive(duration_s, "duration_s")
        self.pdmp = pdmp
        self.style = pdmp.check_style(style)
        self.q0 = as_vector(q0, "q0", pdmp.n_dims)
        self.goal = as_vector(goal, "goal", pdmp.n_dims)
        self.duration_s = float(duration_s)
        self._exact: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def step(
        self, q: np.ndarray, qd: np.ndarray, t: float, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """State after one step of ``dt`` seconds from ``(q, qd)`` at time ``t``.

        Parameters
        ----------
        q : np.ndarray, shape (N,)
            Measured position.
        qd : np.ndarray, shape (N,)
            Measured velocity [unit/s].
        t : float
            Time since the primitive's start [s] (sets the phase).
        dt : float
            Step [s] (> 0).

        Returns
        -------
        q_next : np.ndarray, shape (N,)
            Position at ``t + dt``.
        qd_next : np.ndarray, shape (N,)
            Velocity at ``t + dt``.

        Raises
        ------
        ValueError
            If ``dt`` is not > 0.
        """
        check_positive(dt, "dt")
        chi = float(phase(t, self.duration_s, self.pdmp.gains))
        forcing = self.pdmp.forcing(chi, self.style)
        if getattr(self.pdmp, "rollout", "euler") == "exact":
            return self._exact_step(np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                                    chi, forcing, t, dt)
        return euler_step(
            np.asarray(q, dtype=float), np.asarray(qd, dtype=float), chi, self.q0, self.goal,
            forcing, self.duration_s, dt, self.pdmp.gains,
        )

    def _exact_step(self, q: np.ndarray, qd: np.ndarray, chi: float, forcing: np.ndarray,
                    t: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The closed form's exact first-order-hold step (module docstring)."""
        key = round(float(dt), 12)
        if key not in self._exact:
            if len(self._exact) > 16:
                self._exact.clear()
            self._exact[key] = exact_transition(dt, self.duration_s, self.pdmp.gains)
        matrix, b0, b1 = self._exact[key]
        c1 = self.pdmp.gains.a1 / self.duration_s**2
        chi_next = float(phase(t + dt, self.duration_s, self.pdmp.gains))
        forcing_next = self.pdmp.forcing(chi_next, self.style)

        def drive(phase_value: float, force: np.ndarray) -> np.ndarray:
            return c1 * (self.goal - (self.goal - self.q0) * phase_value + force)

        u_now, u_next = drive(chi, forcing), drive(chi_next, forcing_next)
        q_next = matrix[0, 0] * q + matrix[0, 1] * qd + b0[0] * u_now + b1[0] * u_next
        qd_next = matrix[1, 0] * q + matrix[1, 1] * qd + b0[1] * u_now + b1[1] * u_next
        return q_next, qd_next
