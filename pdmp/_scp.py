"""Sequential convex programming for a quadratic cost under smooth nonlinear inequalities.

Solves ::

    min_z  0.5 z^T P z + c^T z      s.t.  g(z) >= 0

by a trust-region SQP whose subproblems are strictly convex QPs (proxsuite through qpsolvers),
the scheme trajectory optimizers such as TrajOpt use: at the iterate ``z_k`` the constraints are
linearized, ``g(z_k) + J(z_k) d >= -s`` with slacks ``s >= 0`` priced by ``mu * sum(s)`` (an
exact l1 penalty, so an infeasible start is no problem), and the step is boxed, ``|d|_inf <= r``.
A step is taken when the merit ``f(z) + mu * sum(max(0, -g(z)))`` falls by at least 10 % of
what the model promised; the box grows on good steps and shrinks on bad ones.

Why not SLSQP: its BFGS update and active-set changes turn round-off into different local
optima (two OpenBLAS kernels gave two demonstrations 6.6 cm apart from the same input). Here the
cost's exact Hessian is used and every subproblem has a unique solution that depends
continuously on its data, so round-off differences stay round-off.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["ScpResult", "solve_scp"]


@dataclass(frozen=True)
class ScpResult:
    """Outcome of :func:`solve_scp`.

    Attributes
    ----------
    z : np.ndarray, shape (n,)
        The last accepted iterate.
    cost : float
        Its cost ``0.5 z^T P z + c^T z``.
    violation : float
        ``max(0, -min g(z))``, the worst constraint violation.
    iterations : int
        QPs solved.
    converged : bool
        The step became smaller than ``step_tol`` (or the model promised no decrease, or the
        trust region collapsed) with ``violation <= feasibility_tol``.
    message : str
        Why it stopped: ``"converged"``, ``"stalled infeasible"``, ``"trust region
        collapsed"``, ``"the QP subproblem failed"`` or ``"iteration limit"``.
    """

    z: np.ndarray
    cost: float
    violation: float
    iterations: int
    converged: bool
    message: str


def solve_scp(
    hessian: np.ndarray,
    linear: np.ndarray,
    constraint: Callable[[np.ndarray], np.ndarray],
    constraint_jacobian: Callable[[np.ndarray], np.ndarray],
    z0: np.ndarray,
    penalty: float = 1e4,
    trust_radius: float = 0.1,
    max_trust_radius: float = 1.0,
    step_tol: float = 1e-9,
    feasibility_tol: float = 1e-9,
    max_iterations: int = 300,
) -> ScpResult:
    """Minimize a convex quadratic under ``constraint(z) >= 0`` by trust-region SCP.

    Parameters
    ----------
    hessian : np.ndarray, shape (n, n)
        Symmetric positive definite ``P``.
    linear : np.ndarray, shape (n,)
        ``c``.
    constraint : callable
        ``g(z) -> (m,)``, feasible where every entry is >= 0.
    constraint_jacobian : callable
        ``J(z) -> (m, n)``, the Jacobian of ``g``.
    z0 : np.ndarray, shape (n,)
        Start (need not be feasible).
    penalty : float
        ``mu``, price of a unit of violation; must exceed the constraints' multipliers.
    trust_radius : float
        First step box half-width (units of ``z``).
    max_trust_radius : float
        Largest step box half-width.
    step_tol : float
        Stop when the step's largest entry is below this.
    feasibility_tol : float
        The violation allowed at convergence.
    max_iterations : int
        QPs at most.

    Returns
    -------
    ScpResult
        The last accepted iterate and why the loop stopped (a failure is a result, not an
        exception).

    Raises
    ------
    ValueError
        If ``hessian`` or ``linear`` does not fit the size of ``z0``.
    """
    from qpsolvers import solve_qp

    p_matrix = np.asarray(hessian, dtype=float)
    c_vector = np.asarray(linear, dtype=float)
    z = np.array(z0, dtype=float)
    n = z.size
    if p_matrix.shape != (n, n) or c_vector.shape != (n,):
        raise ValueError(f"solve_scp: hessian {p_matrix.shape} and linear {c_vector.shape} "
                         f"do not fit z0 of size {n}")

    def cost(point: np.ndarray) -> float:
        return float(0.5 * point @ p_matrix @ point + c_vector @ point)

    def merit(point: np.ndarray, values: np.ndarray) -> float:
        return cost(point) + penalty * float(np.sum(np.maximum(-values, 0.0)))

    values = np.asarray(constraint(z), dtype=float)
    m = values.size
    radius = float(trust_radius)
    iterations = 0
    message = "iteration limit"
    converged = False
    while iterations < max_iterations:
        iterations += 1
        jac = np.asarray(constraint_jacobian(z), dtype=float)
        gradient = p_matrix @ z + c_vector
        # Only constraints the boxed step can reach enter the QP: the linear model of any other
        # stays >= g - |J|_1 r > 0 anyway. Violated ones get a slack s >= 0 (so d = 0 is always
        # feasible); satisfied ones are hard.
        reach = np.sum(np.abs(jac), axis=1) * radius
        rows = np.flatnonzero(values - reach <= 0.0)
        violated = rows[values[rows] < 0.0]
        n_slack = len(violated)
        # g + J d + s >= 0  <=>  -J d - s <= g; slacks have a unit curvature beside their l1
        # price, which keeps the QP strictly convex (a unique answer) and well conditioned
        qp_hessian = np.zeros((n + n_slack, n + n_slack))
        qp_hessian[:n, :n] = p_matrix
        qp_hessian[n:, n:] = np.eye(n_slack)
        qp_linear = np.concatenate([gradient, np.full(n_slack, penalty)])
        inequalities = np.zeros((len(rows), n + n_slack))
        inequalities[:, :n] = -jac[rows]
        inequalities[np.searchsorted(rows, violated), n + np.arange(n_slack)] = -1.0
        lower = np.concatenate([np.full(n, -radius), np.zeros(n_slack)])
        upper = np.concatenate([np.full(n, radius), np.full(n_slack, 1e9)])  # proxsuite: no inf
        solution = solve_qp(qp_hessian, qp_linear, inequalities if len(rows) else None,
                            values[rows] if len(rows) else None, lb=lower, ub=upper,
                            solver="proxqp", eps_abs=1e-10, eps_rel=0.0)
        if solution is None:
            message = "the QP subproblem failed"
            break
        step, slack = solution[:n], np.maximum(solution[n:], 0.0)
        current = merit(z, values)
        model = (cost(z) + gradient @ step + 0.5 * step @ p_matrix @ step
                 + penalty * float(np.sum(slack)))
        predicted = current - model
        step_size = float(np.max(np.abs(step))) if n else 0.0
        violation = float(max(0.0, -np.min(values))) if m else 0.0
        if step_size < step_tol or predicted <= 1e-14 * max(1.0, abs(current)):
            converged = violation <= feasibility_tol
            message = "converged" if converged else "stalled infeasible"
            break
        trial = z + step
        trial_values = np.asarray(constraint(trial), dtype=float)
        actual = current - merit(trial, trial_values)
        if actual >= 0.1 * predicted:
            z, values = trial, trial_values
            if actual >= 0.75 * predicted and step_size >= 0.99 * radius:
                radius = min(2.0 * radius, max_trust_radius)
        else:
            radius = 0.25 * step_size
            if radius < step_tol:
                violation = float(max(0.0, -np.min(values))) if m else 0.0
                converged = violation <= feasibility_tol
                message = "converged" if converged else "trust region collapsed"
                break
    violation = float(max(0.0, -np.min(values))) if m else 0.0
    return ScpResult(z, cost(z), violation, iterations, converged, message)
