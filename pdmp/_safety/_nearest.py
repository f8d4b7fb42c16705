"""The thesis's QP (thesis 4.1, eq. 4.9): the style whose motion comes nearest an
unsafe state.

:func:`nearest_style_to_state` finds the style whose motion comes nearest a given unsafe state
``q_us``: ``J = 1/2 s^T H s + h^T s`` with ``H = 2 Phi^T Theta^T Theta Phi`` and
``h = 2 Phi^T Theta^T (Psi - q_us)``, summed over the chosen steps, solved by proxsuite.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pdmp._checks import as_vector, non_negative_number
from pdmp._rollout import ClosedForm
from pdmp._safety._sets import resolve_states

__all__ = [
    "NearestStyle",
    "nearest_style_to_state",
]


# ----------------------------------------------------------------------------- thesis eq. 4.9
@dataclass(frozen=True)
class NearestStyle:
    """Result of the thesis's QP (eq. (4.9)): the style whose motion comes nearest an unsafe state.

    Attributes
    ----------
    style : np.ndarray, shape (L,)
        The optimal style.
    step_distances : np.ndarray, shape (S,)
        Distance of its motion to the unsafe state at each chosen step, in the projected
        states' units.
    steps : np.ndarray of int, shape (S,)
        The chosen step indices.
    objective : float
        The sum of squares ``sum_t ||Theta(Phi_t s + Psi_t) - q_us,t||^2`` at the optimum
        (``J`` without its small regularization term).
    """

    style: np.ndarray
    step_distances: np.ndarray
    steps: np.ndarray
    objective: float

    @property
    def nearest_step(self) -> int:
        return int(self.steps[int(np.argmin(self.step_distances))])

    @property
    def distance(self) -> float:
        return float(np.min(self.step_distances))


def nearest_style_to_state(
    closed_form: ClosedForm,
    state_names: Sequence[str],
    states: Sequence[str],
    unsafe_state: np.ndarray,
    q0: np.ndarray,
    goal: np.ndarray,
    steps: Sequence[int] | np.ndarray | None = None,
    reference_style: np.ndarray | None = None,
    regularization: float = 1e-9,
    style_lower: np.ndarray | None = None,
    style_upper: np.ndarray | None = None,
) -> NearestStyle:
    r"""The thesis's QP (eq. (4.9)): the style whose motion comes nearest an unsafe state.

    Minimizes, over the style ``s`` (L,),

    .. math::

        J(s) = \sum_{t \in steps} \|\Theta(\Phi_t s + \Psi_t) - q_{us,t}\|^2
             + \epsilon \|s - s_{ref}\|^2
             = \tfrac12 s^T H s + h^T s + const,

    ``H = 2 Phi^T Theta^T Theta Phi + 2 eps I``, ``h = 2 Phi^T Theta^T (Psi - q_us) - 2 eps s_ref``
    (``Theta`` selects ``states``), solved by proxsuite through qpsolvers. The small ``eps`` picks,
    among equally near styles (``H`` is singular when fewer projected values than styles are
    constrained), the one nearest ``reference_style`` (default 0).

    Parameters
    ----------
    closed_form : ClosedForm
        The primitive's closed form (``Phi``, ``Psi``) for one duration and output grid.
    state_names : sequence of str
        The N state variables of the primitive, in order.
    states : sequence of str
        The m projected state names (positions and/or ``<name>_dot``).
    unsafe_state : np.ndarray, shape (m,) or (S, m)
        The same unsafe state at every chosen step, or one per step.
    q0 : np.ndarray, shape (N,)
        Start of the motion (a fresh start at rest).
    goal : np.ndarray, shape (N,)
        Goal.
    steps : sequence of int, optional
        The S step indices (default: every step, as in the thesis).
    reference_style : np.ndarray, shape (L,), optional
        ``s_ref`` (default 0).
    regularization : float
        ``eps`` (>= 0).
    style_lower : np.ndarray, shape (L,), optional
        Lower bounds on the style.
    style_upper : np.ndarray, shape (L,), optional
        Upper bounds on the style.

    Returns
    -------
    NearestStyle
        The optimal style, its distance at each chosen step and the sum of squares.

    Raises
    ------
    ValueError
        If a state name is unknown, ``steps`` is empty or out of range, ``unsafe_state`` has the
        wrong shape or is not finite, ``regularization`` is not a finite number >= 0, or a
        vector is not finite or of length L.
    RuntimeError
        If the QP solver finds no solution.
    """
    n_styles = closed_form.pdmp.n_styles
    columns, velocity = resolve_states(states, state_names, "states")
    chosen = np.arange(closed_form.n_steps) if steps is None else np.asarray(steps, dtype=int)
    if chosen.ndim != 1 or len(chosen) == 0:
        raise ValueError("steps: expected a non-empty list of step indices")
    if chosen.min() < 0 or chosen.max() >= closed_form.n_steps:
        raise ValueError(f"steps: indices must be in [0, {closed_form.n_steps - 1}]")
    target = np.asarray(unsafe_state, dtype=float)
    if target.shape == (len(columns),):
        target = np.broadcast_to(target, (len(chosen), len(columns)))
    if target.shape != (len(chosen), len(columns)):
        raise ValueError(
            f"unsafe_state: expected ({len(columns)},) or ({len(chosen)}, {len(columns)}), "
            f"got {np.shape(unsafe_state)}"
        )
    if not np.all(np.isfinite(target)):
        raise ValueError("unsafe_state: NaN or inf")
    regularization = non_negative_number(regularization, "regularization")
    reference = (np.zeros(n_styles) if reference_style is None
                 else as_vector(reference_style, "reference_style", n_styles))
    psi_q, psi_v = closed_form.psi(q0, goal)
    jac = np.where(velocity[None, :, None], closed_form.phi_velocities[chosen][:, columns, :],
                   closed_form.phi_positions[chosen][:, columns, :])  # (S, m, L)
    psi = np.where(velocity[None, :], psi_v[chosen][:, columns], psi_q[chosen][:, columns])
    stacked = jac.reshape(-1, n_styles)  # Theta Phi
    residual = (psi - target).ravel()  # Theta Psi - q_us
    hessian = 2.0 * stacked.T @ stacked + 2.0 * regularization * np.eye(n_styles)
    linear = 2.0 * stacked.T @ residual - 2.0 * regularization * reference
    from qpsolvers import solve_qp

    lower = None if style_lower is None else as_vector(style_lower, "style_lower", n_styles)
    upper = None if style_upper is None else as_vector(style_upper, "style_upper", n_styles)
    style = solve_qp(hessian, linear, lb=lower, ub=upper, solver="proxqp",
                     eps_abs=1e-12, eps_rel=0.0)
    if style is None:
        raise RuntimeError("nearest_style_to_state: the QP solver found no solution")
    motion = (jac @ style) + psi  # (S, m)
    distances = np.linalg.norm(motion - target, axis=1)
    return NearestStyle(style, distances, chosen, float(np.sum(distances**2)))
