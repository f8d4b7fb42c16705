"""Exact one-step margin solvers (thesis 4.1, eq. 4.6): the least style change
that puts the motion in an unsafe set at one step.

Safety margin
-------------
The margin of a safe style ``s0`` is the smallest change of ``s`` that makes its motion unsafe,

.. math::

    d(s_0) = \\min_t \\min_s \\{ \\|s - s_0\\| : A_t s + b_t \\in U \\},

0 for an unsafe style. With ``z0 = A_t s0 + b_t`` and ``Delta = s - s0`` each step's problem is
solved exactly:

* half-space ``n.z >= c``: ``(c - n.z0) / ||A_t^T n||`` (projection onto a half-space);
  bounds: the least of these over the finite bounds;
* ball inside, a second-order cone: by the Lagrange conditions ``Delta = -mu A^T z`` with
  ``z = (I + mu A A^T)^-1 z0`` and ``mu >= 0`` the root of the secular equation
  ``||z(mu) - c|| = r``, written in the eigenbasis of ``A_t A_t^T`` (m x m) and found by bisection
  on a proven bracket: exact to round-off, no polyhedral approximation;
* ball outside (non-convex): one quadratic constraint, so the S-lemma applies and the same
  conditions hold with ``Delta = +nu A^T z``, ``nu in [0, 1 / sigma_max^2)`` (the trust-region
  "hard case" — an offset orthogonal to the top singular direction — is handled);
* cylinder (disk x slab): if the disk's projection meets the slab it is the optimum; else the
  optimum lies on the face that projection crosses (convexity), and is the disk's projection
  inside that hyperplane, again a secular equation;
* box: a QP with ``2 m`` linear inequalities. For ``m <= 3`` and a well-conditioned ``A_t A_t^T``
  it is solved exactly in ``z`` by enumerating the box's ``3^m`` faces (vectorized); otherwise by
  proxsuite through qpsolvers (with active-set polishing to round-off).
"""

from __future__ import annotations

import abc
import itertools
import math
from typing import Any

import numpy as np

# Nothing public: the sets (:mod:`pdmp._safety._sets`) build these, the criterion uses them.
__all__: list[str] = []

_NEWTON_STEPS = 60
_EIGEN_FLOOR = 1e-12  # eigenvalues of A A^T below this share of the largest count as zero


def _sum_of_squares(values: Any) -> np.ndarray:
    total = None
    for value in values:
        total = value * value if total is None else total + value * value
    return total


# ----------------------------------------------------------------------------- exact step solvers
class _Prepared(abc.ABC):
    """Per-step data of one set for the margin; ``offsets`` below are ``z0`` (P, m)."""

    #: the lower bounds are the exact per-step distances (no exact pass needed)
    exact_bounds = False

    @abc.abstractmethod
    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        """A lower bound (B, T) on each step's distance, from ``z0`` (B, T, m); cheap."""

    @abc.abstractmethod
    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Exact distances (P,) for pairs of ``z0`` (P, m) and step indices (P,)."""

    @abc.abstractmethod
    def delta(self, offset: np.ndarray, step: int) -> np.ndarray:
        """The style change (L,) of the nearest unsafe style at one step."""


def _eigen(jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (T, m) (small ones set to 0) and eigenvectors (T, m, m) of ``A_t A_t^T``."""
    gram = np.einsum("tml,tnl->tmn", jac, jac)
    values, vectors = np.linalg.eigh(gram)
    scale = max(float(values.max(initial=0.0)), 1e-300)
    values = np.where(values > _EIGEN_FLOOR * scale, values, 0.0)
    return values, vectors


def _safeguarded_newton(
    phi: Any, low: np.ndarray, high: np.ndarray, start: np.ndarray, increasing: bool,
    tolerance: float,
) -> np.ndarray:
    """Root (P,) of a monotone ``phi`` on brackets ``[low, high]`` by Newton with bisection.

    ``phi(x, rows)`` returns the value and derivative at ``x`` for the rows ``rows``; a Newton step
    that leaves the bracket is replaced by the bracket's geometric mean (``high / 16`` while
    ``low = 0``), so the bracket always shrinks and convergence is quadratic near the root (the
    secular functions here are smooth and nearly linear there). ``low >= 0`` is required. A row
    stops when ``|phi| <= tolerance`` or its step is at round-off.
    """
    out = start.copy()
    rows = np.arange(len(out))  # rows still iterating, with their x and bracket compacted
    x, low, high = start.copy(), low.copy(), high.copy()
    for _ in range(_NEWTON_STEPS):
        value, slope = phi(x, rows)
        # a bracket collapsing onto the root would push the next step off it: stop there
        going = np.abs(value) > tolerance
        below = (value < 0) if increasing else (value > 0)
        low = np.where(below, x, low)
        high = np.where(below, high, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = x - value / slope
        inside = (step > low) & (step < high) & np.isfinite(step)
        # fallback: bisect in log scale (roots span many decades), from 0 by shrinking the top
        fallback = np.where(low > 0, np.sqrt(low * high), high / 16.0)
        new = np.where(inside, step, fallback)
        # ||z||^-1 is linear in the multiplier for one component: a few steps suffice
        going &= np.abs(new - x) > 1e-13 * np.maximum(np.abs(new), 1e-300)
        out[rows] = np.where(np.abs(value) > tolerance, new, x)
        rows, x, low, high = rows[going], new[going], low[going], high[going]
        if len(rows) == 0:
            break
    return out


def _secular_inside(w: np.ndarray, lam: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Least ``||Delta||`` with ``||z0 + A Delta|| <= r``, in the eigenbasis of ``A A^T``.

    ``w`` (P, m) is ``U^T z0`` (offset from the centre), ``lam`` (P, m) the eigenvalues. Returns
    the distances (P,) (0 if already inside, inf if unreachable) and the multipliers ``mu`` (P,)
    of ``Delta = -mu A^T z``, ``z = (I + mu A A^T)^-1 z0``: the root of
    ``phi(mu) = ||z(mu)||^-1 - r^-1`` (increasing; ``mu`` lies in ``[0, mu_max]`` with
    ``mu_max = sqrt(sum w_i^2 / lam_i^2 / (r^2 - fixed))``).
    """
    w2 = w**2
    columns = range(w.shape[1])
    fixed = sum(np.where(lam[:, i] > 0, 0.0, w2[:, i]) for i in columns)  # offset the style
    total = sum(w2[:, i] for i in columns)  # cannot change, and the whole offset
    r2 = radius**2
    inside = total <= r2
    solve = ~inside & (fixed < r2)
    mu = np.zeros(len(w))
    distance = np.where(inside, 0.0, np.inf)
    if not np.any(solve):
        return distance, mu
    ws, ls, fs = w2[solve], lam[solve], fixed[solve]
    safe_l = np.where(ls > 0, ls, 1.0)
    bound = np.sqrt(sum(np.where(ls[:, i] > 0, ws[:, i] / safe_l[:, i] ** 2, 0.0)
                        for i in columns) / (r2 - fs))

    w_cols = [np.ascontiguousarray(ws[:, i]) for i in range(ws.shape[1])]
    l_cols = [np.ascontiguousarray(ls[:, i]) for i in range(ls.shape[1])]

    def phi(x: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # component by component (m <= 3): no reduction over a short axis
        value = np.zeros(len(rows))
        slope = np.zeros(len(rows))
        for w_i, l_i in zip(w_cols, l_cols, strict=True):
            weight, gain = w_i[rows], l_i[rows]
            inverse = 1.0 / (1.0 + x * gain)  # 1 for the fixed components
            term = weight * inverse * inverse
            value += term
            slope -= 2.0 * gain * term * inverse
        root = np.sqrt(value)
        return 1.0 / root - 1.0 / radius, -0.5 * slope / (value * root)

    mu_s = _safeguarded_newton(phi, np.zeros(len(ws)), bound, np.zeros(len(ws)), increasing=True,
                               tolerance=1e-14 / radius)
    cost = sum(mu_s**2 * ls[:, i] * ws[:, i] / (1.0 + mu_s * ls[:, i]) ** 2 for i in columns)
    mu[solve] = mu_s
    distance[solve] = np.sqrt(cost)
    return distance, mu


def _secular_outside(
    w: np.ndarray, lam: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least ``||Delta||`` with ``||z0 + A Delta|| >= r`` (the non-convex outside of a ball).

    ``Delta = nu A^T z`` with ``z = (I - nu A A^T)^-1 z0`` and ``nu in [0, 1 / lam_max)`` (the
    S-lemma's global optimality condition ``I - nu A^T A >= 0``), the root of
    ``phi(nu) = ||z(nu)||^-1 - r^-1`` (decreasing). In the hard case (``z0`` has no component on
    the top eigenvector and ``||z||`` stays below ``r`` as ``nu -> 1 / lam_max``) the rest of the
    way is a move ``tau`` along the top singular direction.

    Returns distances (P,), ``eps = 1 - nu lam_max`` (P,) and ``tau`` (P,) (0 outside the hard
    case).
    """
    w2 = w**2
    r2 = radius**2
    total = np.sum(w2, axis=1)
    top = lam[:, -1]
    already = total >= r2
    distance = np.where(already, 0.0, np.inf)
    pole = np.ones(len(w))
    tau = np.zeros(len(w))
    solve = ~already & (top > 0)
    if not np.any(solve):
        return distance, pole, tau
    ws, ls, tops = w2[solve], lam[solve], top[solve]
    is_top = ls >= tops[:, None] * (1.0 - 1e-10)
    top_weight = np.sum(np.where(is_top, ws, 0.0), axis=1)
    # ||z||^2 as nu -> 1 / lam_max without the top components (finite only in the hard case)
    ratio = np.where(is_top, 0.0, ls / tops[:, None])
    limit = np.sum(np.where(is_top, 0.0, ws / (1.0 - ratio) ** 2), axis=1)
    hard = (top_weight <= 1e-24 * np.maximum(total[solve], 1e-300)) & (limit <= r2)

    # solve in eps = 1 - nu lam_max, the distance to the pole, where the root often sits:
    # 1 - nu lam_i = 1 - rho_i + eps rho_i with rho_i = lam_i / lam_max
    rho = ls / tops[:, None]

    w_cols = [np.ascontiguousarray(ws[:, i]) for i in range(ws.shape[1])]
    rho_cols = [np.ascontiguousarray(rho[:, i]) for i in range(rho.shape[1])]

    def phi(x: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        value = np.zeros(len(rows))
        slope = np.zeros(len(rows))
        for w_i, rho_i in zip(w_cols, rho_cols, strict=True):
            weight, share = w_i[rows], rho_i[rows]
            inverse = 1.0 / np.maximum(1.0 - share + x * share, 1e-300)
            term = weight * inverse * inverse
            value += term
            slope -= 2.0 * share * term * inverse
        root = np.sqrt(value)
        return 1.0 / root - 1.0 / radius, -0.5 * slope / (value * root)

    ones = np.ones(len(ws))
    eps = _safeguarded_newton(phi, np.zeros(len(ws)), ones, ones, increasing=True,
                              tolerance=1e-14 / radius)
    eps = np.where(hard, 0.0, eps)
    nu_s = (1.0 - eps) / tops
    keep = ~(hard[:, None] & is_top)  # in the hard case the top components are moved apart
    denominator = np.where(keep, np.maximum(1.0 - rho + eps[:, None] * rho, 1e-150), 1.0)
    cost = np.sum(np.where(keep, nu_s[:, None] ** 2 * ls * ws / denominator**2, 0.0), axis=1)
    extra = np.where(hard, np.sqrt(np.maximum(r2 - limit, 0.0)), 0.0)
    cost = cost + extra**2 / tops
    distance[solve] = np.sqrt(cost)
    pole[solve] = eps
    tau[solve] = extra
    return distance, pole, tau


class _PreparedBall(_Prepared):
    def __init__(self, jac: np.ndarray, center: np.ndarray, radius: float, inside: bool) -> None:
        self.jac = jac
        self.center = center
        self.radius = radius
        self.inside = inside
        self.gram = np.einsum("tml,tnl->tmn", jac, jac)
        self.lam, self.vectors = _eigen(jac)
        self.sigma_max = np.sqrt(self.lam[:, -1])

    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        """Inside: the distance to the tangent half-space at the ball point nearest ``z0``,
        ``gap / ||A^T u||`` with ``u = (z0 - c) / ||z0 - c||``; outside: ``gap / sigma_max``."""
        rel = [offsets[..., i] - self.center[i] for i in range(offsets.shape[-1])]
        dist = np.sqrt(_sum_of_squares(rel))
        if self.inside:
            gap = np.maximum(dist - self.radius, 0.0)
            # ||A^T u||^2 = u^T G u, component by component (G (T, m, m) per step)
            quadratic = np.zeros_like(dist)
            for i, rel_i in enumerate(rel):
                for j, rel_j in enumerate(rel):
                    quadratic += rel_i * rel_j * self.gram[:, i, j]
            gain = np.sqrt(np.maximum(quadratic, 0.0)) / np.maximum(dist, 1e-300)
        else:
            gap = np.maximum(self.radius - dist, 0.0)
            gain = np.broadcast_to(self.sigma_max, gap.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = np.where(gap > 0, gap / gain, 0.0)
        return np.where(np.isnan(bound), np.inf, bound)

    def _rotated(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        return np.einsum("pmk,pm->pk", self.vectors[steps], offsets - self.center)

    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        w = self._rotated(offsets, steps)
        if self.inside:
            return _secular_inside(w, self.lam[steps], self.radius)[0]
        return _secular_outside(w, self.lam[steps], self.radius)[0]

    def delta(self, offset: np.ndarray, step: int) -> np.ndarray:
        steps = np.array([step])
        w = self._rotated(offset[None, :], steps)
        lam, vectors, jac = self.lam[step], self.vectors[step], self.jac[step]
        if self.inside:
            distance, mu = _secular_inside(w, lam[None, :], self.radius)
            if not np.isfinite(distance[0]) or distance[0] == 0:
                return np.zeros(jac.shape[1])
            z_eig = w[0] / (1.0 + mu[0] * lam)
            return -mu[0] * jac.T @ (vectors @ z_eig)
        distance, eps, tau = _secular_outside(w, lam[None, :], self.radius)
        if not np.isfinite(distance[0]) or distance[0] == 0:
            return np.zeros(jac.shape[1])
        is_top = lam >= lam[-1] * (1.0 - 1e-10)
        rho = lam / lam[-1]
        denominator = np.maximum(1.0 - rho + eps[0] * rho, 1e-300)
        z_eig = np.where(is_top & (tau[0] > 0), 0.0, w[0] / denominator)
        move = (1.0 - eps[0]) / lam[-1] * jac.T @ (vectors @ z_eig)
        if tau[0] > 0:  # hard case: the rest along the top singular direction
            top_dir = jac.T @ vectors[:, -1] / math.sqrt(lam[-1])
            move = move + tau[0] / math.sqrt(lam[-1]) * top_dir
        return move


class _PreparedHalfSpaces(_Prepared):
    """Union of half-spaces ``n_j . z >= c_j`` (one for a half-space, one per finite bound)."""

    exact_bounds = True

    def __init__(self, jac: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> None:
        self.jac = jac
        self.normals = normals  # (J, m)
        self.offsets = offsets  # (J,)
        self.rows = np.einsum("jm,tml->tjl", normals, jac)  # A_t^T n_j as (T, J, L)
        self.row_norms = np.linalg.norm(self.rows, axis=2)  # (T, J)

    def _piece_distances(self, offsets: np.ndarray, norms: np.ndarray) -> np.ndarray:
        room = self.offsets - offsets @ self.normals.T  # (..., J): > 0 where the piece is not met
        with np.errstate(divide="ignore", invalid="ignore"):
            dist = np.where(room > 0, room / norms, 0.0)
        return np.where(np.isnan(dist), np.inf, dist)

    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        """Exact per-step distances (B, T), piece by piece (no short trailing axes)."""
        coordinates = [offsets[..., i] for i in range(offsets.shape[-1])]
        out = None
        for j, (normal, limit) in enumerate(zip(self.normals, self.offsets, strict=True)):
            room = limit - sum(n * c for n, c in zip(normal, coordinates, strict=True) if n)
            with np.errstate(divide="ignore", invalid="ignore"):
                piece = np.where(room > 0, room / self.row_norms[:, j], 0.0)
            piece = np.where(np.isnan(piece), np.inf, piece)
            out = piece if out is None else np.minimum(out, piece)
        return out

    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        return np.min(self._piece_distances(offsets, self.row_norms[steps]), axis=-1)

    def delta(self, offset: np.ndarray, step: int) -> np.ndarray:
        pieces = self._piece_distances(offset[None, :], self.row_norms[step][None])[0]
        j = int(np.argmin(pieces))
        if not np.isfinite(pieces[j]) or pieces[j] == 0:
            return np.zeros(self.jac.shape[2])
        row = self.rows[step, j]
        return row * (self.offsets[j] - offset @ self.normals[j]) / (row @ row)


class _PreparedBox(_Prepared):
    """Box inside: the QP ``min ||Delta||, lower <= z0 + A Delta <= upper`` at each step.

    Where ``G = A A^T`` (m x m) is well conditioned and ``m <= 3`` the QP is solved exactly in
    ``z``: the optimum is ``Delta = A^T G^-1 d`` with ``d = z - z0`` minimizing ``d^T G^-1 d``
    over the box, which lies in the relative interior of one face; the minimizer on each face's
    affine hull is closed form, so the least feasible one over the ``3^m`` faces is the optimum
    (vectorized over styles and steps). Elsewhere proxsuite (through qpsolvers) solves it, with
    active-set polishing. A violated face gives the lower bound.
    """

    _MAX_ENUMERATED_DIMS = 3

    def __init__(self, jac: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        self.jac = jac
        self.lower = lower
        self.upper = upper
        self.row_norms = np.linalg.norm(jac, axis=2)  # (T, m)
        gram = np.einsum("tml,tnl->tmn", jac, jac)
        values = np.linalg.eigvalsh(gram)
        self.well_posed = (values[:, 0] > 1e-10 * np.maximum(values[:, -1], 1e-300)) & (
            jac.shape[1] <= self._MAX_ENUMERATED_DIMS)
        self.metric = np.zeros_like(gram)  # G^-1 where well posed
        if np.any(self.well_posed):
            self.metric[self.well_posed] = np.linalg.inv(gram[self.well_posed])
        dims = jac.shape[1]
        self.patterns = np.array(list(itertools.product((0, 1, 2), repeat=dims)))  # free/low/up

    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        violation = np.maximum(np.maximum(self.lower - offsets, offsets - self.upper), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            faces = np.where(violation > 0, violation / self.row_norms[None], 0.0)
        faces = np.where(np.isnan(faces), np.inf, faces)
        return np.max(faces, axis=-1)

    def _enumerate(self, offsets: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, ...]:
        """Exact distances (P,) and moves ``d`` (P, m) in z over the faces of the box."""
        metric = self.metric[steps]  # (P, m, m)
        best = np.full(len(offsets), np.inf)
        best_move = np.zeros_like(offsets)
        tolerance = 1e-12 * (1.0 + np.abs(self.lower) + np.abs(self.upper))
        for pattern in self.patterns:
            fixed = pattern > 0
            if not np.any(fixed):
                continue  # the interior: only when z0 is inside, handled by the caller
            target = np.where(pattern == 1, self.lower, self.upper)
            move = np.zeros_like(offsets)
            move[:, fixed] = target[fixed] - offsets[:, fixed]
            free = ~fixed
            if np.any(free):
                block = metric[:, free][:, :, free]  # (P, u, u)
                coupling = metric[:, free][:, :, fixed] @ move[:, fixed, None]  # (P, u, 1)
                move[:, free] = -np.linalg.solve(block, coupling)[:, :, 0]
            after = offsets + move
            ok = np.all((after >= self.lower - tolerance) & (after <= self.upper + tolerance),
                        axis=1)
            cost = np.sqrt(np.maximum(np.einsum("pm,pmn,pn->p", move, metric, move), 0.0))
            better = ok & (cost < best)
            best = np.where(better, cost, best)
            best_move[better] = move[better]
        return best, best_move

    def _solve(self, offset: np.ndarray, step: int) -> np.ndarray | None:
        """``argmin ||Delta||^2`` s.t. ``lower <= z0 + A Delta <= upper`` by proxsuite, or None."""
        from qpsolvers import solve_qp

        jac = self.jac[step]
        n_styles = jac.shape[1]
        inequalities = np.vstack([jac, -jac])
        limits = np.concatenate([self.upper - offset, offset - self.lower])
        solution = solve_qp(np.eye(n_styles), np.zeros(n_styles), inequalities, limits,
                            solver="proxqp", eps_abs=1e-10, eps_rel=0.0)
        if solution is None:
            return None
        return _polish(solution, inequalities, limits)

    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        out = np.empty(len(steps))
        inside = np.all((offsets >= self.lower) & (offsets <= self.upper), axis=1)
        out[inside] = 0.0
        fast = ~inside & self.well_posed[steps]
        if np.any(fast):
            out[fast] = self._enumerate(offsets[fast], steps[fast])[0]
        for p in np.flatnonzero(~inside & ~fast):
            solution = self._solve(offsets[p], int(steps[p]))
            out[p] = np.inf if solution is None else float(np.linalg.norm(solution))
        return out

    def delta(self, offset: np.ndarray, step: int, use_solver: bool = False) -> np.ndarray:
        """Nearest unsafe style change (L,); ``use_solver`` forces proxsuite (for checks)."""
        if np.all((offset >= self.lower) & (offset <= self.upper)):
            return np.zeros(self.jac.shape[2])
        if self.well_posed[step] and not use_solver:
            distance, move = self._enumerate(offset[None, :], np.array([step]))
            if not np.isfinite(distance[0]):
                return np.zeros(self.jac.shape[2])
            return self.jac[step].T @ (self.metric[step] @ move[0])
        solution = self._solve(offset, step)
        return np.zeros(self.jac.shape[2]) if solution is None else solution


def _polish(solution: np.ndarray, inequalities: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Exact optimum of ``min ||x||^2, G x <= h`` on the active set of an approximate solution.

    An augmented-Lagrangian solver stops with the active faces only nearly met; on the faces it
    identified, ``x = G_a^T nu`` with ``G_a G_a^T nu = h_a`` is the exact optimum when it is
    feasible and its multipliers ``-nu`` are >= 0 (KKT); otherwise the solver's ``x`` is kept.
    """
    scale = 1.0 + np.abs(limits)
    slack = inequalities @ solution - limits
    for threshold in (1e-8, 1e-6, 1e-4, 1e-3):  # any KKT point found is the optimum (convex)
        active = slack >= -threshold * scale
        if not np.any(active):
            continue
        rows, targets = inequalities[active], limits[active]
        nu, *_ = np.linalg.lstsq(rows @ rows.T, targets, rcond=None)
        candidate = rows.T @ nu
        feasible = np.all(inequalities @ candidate - limits <= 1e-10 * scale)
        on_faces = np.allclose(rows @ candidate, targets, atol=1e-10, rtol=1e-9)
        if feasible and on_faces and np.all(nu <= 1e-12):
            return candidate
    return solution


class _PreparedCylinder(_Prepared):
    def __init__(self, jac: np.ndarray, center: np.ndarray, radius: float,
                 axial_range: tuple[float, ...] | None) -> None:
        self.jac = jac
        self.center = center
        self.radius = radius
        self.disk = _PreparedBall(jac[:, :2], center, radius, inside=True)
        self.axial_range = axial_range
        if axial_range is None:
            return
        axis = jac[:, 2]  # (T, L), A_t^T e_axial
        self.axis = axis
        self.axis_norm2 = np.einsum("tl,tl->t", axis, axis)
        self.coupling = np.einsum("tml,tl->tm", jac[:, :2], axis)  # A_disk a (T, 2)
        safe = np.where(self.axis_norm2 > 0, self.axis_norm2, 1.0)
        # the disk rows restricted to the face hyperplane: A_disk (I - a a^T / |a|^2)
        face_jac = jac[:, :2] - self.coupling[:, :, None] * axis[:, None, :] / safe[:, None, None]
        self.face = _PreparedBall(face_jac, center, radius, inside=True)

    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        bound = self.disk.lower_bounds(offsets[..., :2])
        if self.axial_range is None:
            return bound
        low, high = self.axial_range
        axial = offsets[..., 2]
        violation = np.maximum(np.maximum(low - axial, axial - high), 0.0)
        norm = np.sqrt(self.axis_norm2)
        with np.errstate(divide="ignore", invalid="ignore"):
            face = np.where(violation > 0, violation / norm, 0.0)
        return np.maximum(bound, np.where(np.isnan(face), np.inf, face))

    def _solve(self, offsets: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances (P,) and the case of each (0: slab inactive, 1: lower face, 2: upper face).

        If the disk-only projection meets the slab it is the optimum (the slab only removes
        points). Otherwise the optimum lies on the face the projection crosses: were it below
        that face, moving toward the projection would stay feasible and lower the cost.
        """
        low, high = self.axial_range
        w = self.disk._rotated(offsets[:, :2], steps)
        lam = self.disk.lam[steps]
        free, mu = _secular_inside(w, lam, self.radius)
        # axial coordinate after the disk-only move: a . Delta = -mu (A_disk a)^T z(mu)
        coupling_eig = np.einsum("pmk,pm->pk", self.disk.vectors[steps], self.coupling[steps])
        z_eig = w / (1.0 + mu[:, None] * lam)
        moved = coupling_eig[:, 0] * z_eig[:, 0] + coupling_eig[:, 1] * z_eig[:, 1]
        axial_after = np.where(free == 0, offsets[:, 2], offsets[:, 2] - mu * moved)
        tolerance = 1e-12 * (1.0 + abs(low) + abs(high))
        above = axial_after > high + tolerance
        below = axial_after < low - tolerance
        distance = np.where(above | below, np.inf, free)
        case = np.zeros(len(steps), dtype=int)
        norm2 = self.axis_norm2[steps]
        for face, rows, label in ((low, below, 1), (high, above, 2)):
            rows = np.flatnonzero(rows & np.isfinite(free) & (norm2 > 0))
            if len(rows) == 0:
                continue
            shift = (face - offsets[rows, 2]) / norm2[rows]  # Delta_p = a * shift
            face_offsets = offsets[rows, :2] + self.coupling[steps[rows]] * shift[:, None]
            face_distance = self.face.distances(face_offsets, steps[rows])
            distance[rows] = np.sqrt(shift**2 * norm2[rows] + face_distance**2)
            case[rows] = label
        return distance, case

    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        if self.axial_range is None:
            return self.disk.distances(offsets[:, :2], steps)
        return self._solve(offsets, steps)[0]

    def delta(self, offset: np.ndarray, step: int) -> np.ndarray:
        if self.axial_range is None:
            return self.disk.delta(offset[:2], step)
        distance, case = self._solve(offset[None, :], np.array([step]))
        if not np.isfinite(distance[0]) or distance[0] == 0:
            return np.zeros(self.jac.shape[2])
        if case[0] == 0:
            return self.disk.delta(offset[:2], step)
        face = self.axial_range[case[0] - 1]
        shift = (face - offset[2]) / self.axis_norm2[step]
        face_offset = offset[:2] + self.coupling[step] * shift
        return self.axis[step] * shift + self.face.delta(face_offset, step)


class _PreparedBody(_Prepared):
    """A rigid body's parts against a set (:class:`pdmp._safety._sets.BodyCylinder`): a
    Lipschitz lower bound of the margin, not the exact one (the yaw makes the parts' positions
    non-affine in the style).

    A style change ``Delta`` moves the pose rows ``(x, y, z)`` of step ``t`` by ``A_t Delta`` and
    the yaw by ``a_t . Delta``; a point of the body at horizontal distance ``rho_j`` from the
    reference point then moves by at most ``|A_t Delta| + rho_j |a_t . Delta|`` (a rotation by
    ``delta`` about the vertical moves it by ``2 rho_j |sin(delta / 2)| <= rho_j |delta|``), and a
    part's clearance is 1-Lipschitz in its points. So ``c_j / K_tj`` with ``K_tj`` the Lipschitz
    constant of ``Delta -> |A_t Delta| + rho_j |a_t . Delta|`` bounds the style distance to the
    step's unsafe preimage from below. ``K_tj = sqrt(sigma_t^2 + rho_j^2 g_t^2)`` when the yaw row
    is orthogonal to the position rows (``A_t a_t = 0``: a block-diagonal ``Phi``, each variable
    on its own styles), ``sigma_t + rho_j g_t`` otherwise (``sigma_t = ||A_t||_2``,
    ``g_t = |a_t|``).

    Parameters
    ----------
    jac : (T, 4, L), rows ``x, y, z, yaw``.
    clearances : ``f(coordinates) -> list of (...)`` arrays, each part's exact clearance.
    reaches : (J,) each part's largest horizontal distance from the reference point.
    touching : ``f(offset (4,), part) -> translation (3,)``: the translation that makes that
        part touch the set.
    """

    exact_bounds = True

    def __init__(self, jac: np.ndarray, clearances: Any, reaches: np.ndarray,
                 touching: Any) -> None:
        self.jac = jac
        self.clearances = clearances
        self.touching = touching
        position, yaw = jac[:, :3, :], jac[:, 3, :]
        gram = np.einsum("tml,tnl->tmn", position, position)
        sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[:, -1], 0.0))  # (T,)
        gain = np.linalg.norm(yaw, axis=1)  # (T,)
        cross = np.linalg.norm(np.einsum("tml,tl->tm", position, yaw), axis=1)
        orthogonal = cross <= 1e-12 * np.maximum(sigma * gain, 1e-300)
        reaches = np.asarray(reaches, dtype=float)[None, :]  # (1, J)
        self.lipschitz = np.where(
            orthogonal[:, None],
            np.sqrt(sigma[:, None] ** 2 + (reaches * gain[:, None]) ** 2),
            sigma[:, None] + reaches * gain[:, None])  # (T, J)

    def _bound(self, offsets: np.ndarray, lipschitz: np.ndarray) -> np.ndarray:
        """``min_j c_j / K_j`` (0 inside; inf where no style moves a clear part)."""
        parts = self.clearances([offsets[..., i] for i in range(offsets.shape[-1])])
        out = None
        for j, clearance in enumerate(parts):
            with np.errstate(divide="ignore", invalid="ignore"):
                piece = np.where(clearance > 0, clearance / lipschitz[..., j], 0.0)
            piece = np.where(np.isnan(piece), np.inf, piece)
            out = piece if out is None else np.minimum(out, piece)
        return out

    def lower_bounds(self, offsets: np.ndarray) -> np.ndarray:
        return self._bound(offsets, self.lipschitz[None])

    def distances(self, offsets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        return self._bound(offsets, self.lipschitz[steps])

    def delta(self, offset: np.ndarray, step: int) -> np.ndarray:
        """A style change whose motion touches the set at ``step`` (an upper bound of the
        margin): the least change that translates the body onto the set with the yaw kept, if
        ``A_t`` reaches that translation (else the least-squares change)."""
        offset = np.asarray(offset, dtype=float)
        parts = self.clearances([offset[i:i + 1] for i in range(offset.shape[-1])])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios = [float(c[0]) / k for c, k in zip(parts, self.lipschitz[step], strict=True)]
        part = int(np.nanargmin(ratios)) if not np.all(np.isnan(ratios)) else 0
        target = np.append(self.touching(offset, part), 0.0)
        return np.linalg.lstsq(self.jac[step], target, rcond=None)[0]
