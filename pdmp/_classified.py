"""Homotopy-class-aware generalization (thesis 3.4): decide the class, then regress within it.

Demonstrations that pass an obstacle on different sides (over, left, right) are different
homotopy classes. One regression over all of them interpolates between a left and a right pass
and drives straight through the obstacle. :class:`ClassifiedPrimitive` keeps one
:class:`pdmp._primitive.GeneralizedPrimitive` per class, each learned from that class's
demonstrations only; the classes share nothing but the interface. Online it never mixes styles
of two classes: every candidate motion is the output of exactly one class's primitive.

Candidates
----------
For a class ``c`` with predicted style ``s_c(r)`` the closed form gives
``q_c = Phi_c s_c + Psi_c`` (:mod:`pdmp._rollout`). Two groups of state variables may be
scaled: ``scaled_dims`` (those that carry the avoidance, e.g. the lateral, vertical and yaw
coordinates) by ``alpha`` and ``timing_dims`` (e.g. the travel coordinate, whose forcing term
shapes *when* the motion advances) by ``beta``. With ``b_c`` the style with both groups' slices
set to zero (for those variables the motion is then the straight spring-damper path from start to
goal), ``a_c`` the class style's avoidance slices and ``t_c`` its timing slices, the candidates of
the class are

.. math::

    s_c(\\alpha, \\beta) = b_c + \\alpha a_c + \\beta t_c, \\qquad
    q_c(\\alpha, \\beta) = \\Phi_c b_c + \\Psi_c + \\alpha \\Phi_c a_c + \\beta \\Phi_c t_c

(the motion is affine in the style: three matrix-vector products per class, then one vector
operation per candidate). ``alpha = beta = 1`` is the regression's own style; ``alpha < 1``
shrinks the avoidance (``alpha = 0``: none at all, Table 3.2's case 6), ``alpha > 1`` widens it
beyond the demonstrated magnitudes; ``beta != 1`` advances or delays the travel against the
avoidance (an obstacle nearer the start than any demonstrated one). The search runs in two stages:
``beta = 1`` with every ``alpha`` first, the other ``beta`` only if nothing was accepted.

Decision
--------
The scenario supplies the acceptance check ``margin(positions) -> float`` (accepted when
``>= 0``, e.g. the collision model's clearance minus a margin) and a batch cost
``cost(positions (B, K + 1, N)) -> (B,)`` (e.g. a path length).

* ``decision = "shortest"``: within a stage all candidates of all classes are sorted by cost and
  checked in that order; the first accepted one, i.e. the shortest motion the collision model
  accepts, is the plan. Only the candidates cheaper than the answer are checked.
* ``decision = "classifier"``: the classes are ordered by the distance of the request to each
  class's centroid of normalized environment parameters (nearest centroid); within the first class
  that has an accepted candidate the cheapest accepted one is the plan (a farther class is tried
  only when no candidate of a nearer one is accepted).

Without an acceptance check the nearest-centroid class and ``alpha = 1`` are used. When no
candidate is accepted the plan is the candidate with the largest margin, marked
``accepted = False``.

The learned plan (no search)
----------------------------
:meth:`ClassifiedPrimitive.plan_learned` is the model alone: the classes are ranked from the
environment parameters (``learned_order = "classifier"``: a distance-weighted k-nearest-neighbour
vote over the standardized parameters of all demonstrations, ties and classes without a vote by
the distance to their nearest member; ``"cost"``: by the length of each class's regression
motion), and each class in that order proposes its regression style ``s_c(r)`` unscaled
(``alpha = beta = 1``), one closed-form product and one acceptance check. The first accepted one
is the plan; with ``max_rank = 1`` only the first class is tried. At most one motion per class is
ever checked, so the cost is bounded by the number of classes, not by a grid of scales.

Rejoining the learned motion
----------------------------
A re-plan part-way (:meth:`ClassifiedPrimitive.replan_learned`, the style update at the next
obstacle) continues the same run of the primitive from the current state ``(q_init, qd_init)``
at ``t0`` with the class's regression style for the remaining environment. That style was
learned for a fresh start: its own motion ``q_hat`` is elsewhere at ``t0`` (the phase before
avoided another obstacle), and the spring-damper closes the gap only on the primitive's time
scale, so the running motion lags ``q_hat`` where it passes the next obstacle. With
:class:`RejoinSettings` the re-plan first proposes the style whose run from the current state
rejoins ``q_hat`` on the chosen variables from ``t0 + delay`` on: a ridge least-squares problem in
the style change, one per variable (the style matrix is block diagonal), closed form, no search;
then the plain continuation; each checked once.

Time grid
---------
A plan runs to ``(1 + settle_fraction) tau`` so that the spring-damper settles on the goal. With
``n_steps`` samples the discrete system depends on ``dt / tau`` only, so a fresh start at rest
reuses one closed form per class for every ``tau`` (times scale with ``tau``, velocities with
``1 / tau``); a re-plan part-way (``start_time_s > 0``) builds its own.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import get_lapack_funcs

from pdmp._checks import as_vector, check_positive, non_negative_number
from pdmp._primitive import GeneralizedPrimitive, PlanResult
from pdmp._rollout import ClosedForm
from pdmp._ties import stable_order, tie_groups

__all__ = ["DECISIONS", "ClassifiedPlanResult", "ClassifiedPrimitive", "RejoinSettings",
           "path_length_cost"]

#: How a :class:`ClassifiedPrimitive` chooses among its classes.
DECISIONS = ("shortest", "classifier")

Margin = Callable[[np.ndarray], float]
Cost = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class ClassifiedPlanResult(PlanResult):
    """A :class:`pdmp.PlanResult` plus the class decision.

    Attributes
    ----------
    class_label : str
        The class whose primitive made the motion.
    scale : float
        ``alpha``, the factor on the class's avoidance style (1 = the regression's style).
    timing_scale : float
        ``beta``, the factor on the class's timing style.
    variant : str
        How the motion was made, if not directly ("" = a rollout from the start; a scenario may
        name others, e.g. "reversed").
    accepted : bool
        Whether the acceptance check accepted the motion (True when there was no check).
    margin : float
        The acceptance margin of the motion (NaN without a check).
    n_checked : int
        How many candidates the acceptance check evaluated.
    start_time_s : float
        Time within the primitive of the first sample [s] (> 0 for a re-plan).
    method : str
        How the plan was found: ``"learned"`` (the model alone, :meth:`plan_learned`),
        ``"search"`` (the scaled candidates of :meth:`plan`), ``"reversed"``, ``"online"`` (a
        scenario's fallbacks) or ``"none"`` (nothing accepted: never to be flown).
    learned_rank : int
        Rank of the class the learned plan took in the class order (0 = first; -1: not a
        learned plan).
    """

    class_label: str = ""
    scale: float = 1.0
    timing_scale: float = 1.0
    variant: str = ""
    accepted: bool = True
    margin: float = float("nan")
    n_checked: int = 0
    start_time_s: float = 0.0
    method: str = "search"
    learned_rank: int = -1


def path_length_cost(positions: np.ndarray) -> np.ndarray:
    """Default batch cost: length of each polyline in the full state space.

    Parameters
    ----------
    positions : np.ndarray, shape (B, K + 1, N)
        Candidate trajectories.

    Returns
    -------
    np.ndarray, shape (B,)
        ``sum_k ||q_{k+1} - q_k||``, in the states' units (mixed when they differ).
    """
    steps = np.diff(np.asarray(positions, dtype=float), axis=1)
    return np.sum(np.linalg.norm(steps, axis=-1), axis=-1)


class _FastClass:
    """One class's learned plan with every product precomputed (the online fast path).

    The GPR mean and variance (:class:`pdmp._mapping.GPRMapping`, same equations, its arrays
    read once), the duration, and the closed form of a fresh start at rest packed per state
    variable: ``P[k, j] = Phi[k, n(j), j]`` with ``n(j)`` the variable style ``j`` drives, held
    as one (W + 2, K + 1) block per variable (zero-padded to the widest, W) whose last two rows
    are ``Psi``'s columns of ``q0`` and ``goal``, so that
    ``q[k, n] = sum_{j in n} P[k, j] s_j + Psi[k] [q0, 0, q0, g]_n`` is one stacked
    (N, 1, W + 2) @ (N, W + 2, K + 1) product: (K + 1) N (W + 2) instead of the dense
    (K + 1) N L, and sample-major rows make it a row-times-matrix product per variable (1.7x
    faster than the (N, K + 1, W) @ (N, W, 1) layout measured side by side for N = 7,
    K + 1 = 1001, W = 54). The same sums as ``ClosedForm.positions``, in another order: equal to
    round-off.
    """

    def __init__(self, primitive: GeneralizedPrimitive, closed: ClosedForm) -> None:
        self.primitive = primitive
        self.closed = closed
        slices = primitive.pdmp.style_slices()
        owner = np.concatenate([np.full(sl.stop - sl.start, n) for n, sl in enumerate(slices)])
        columns = np.arange(len(owner))
        # each variable's block padded to the widest one, W, then Psi's rows of q0 and goal
        width = max(sl.stop - sl.start for sl in slices)
        self.slot = columns - np.array([slices[n].start for n in owner])  # (L,) place in block
        self.owner = owner
        self.n_dims, self.width = len(slices), width
        n_samples = closed.phi_positions.shape[0]
        blocks_q = np.zeros((len(slices), width + 2, n_samples))
        blocks_v = np.zeros_like(blocks_q)
        blocks_q[owner, self.slot, :] = closed.phi_positions[:, owner, columns].T
        blocks_v[owner, self.slot, :] = closed.phi_velocities[:, owner, columns].T
        # [q_init, qd_init, q0, goal] with q_init = q0 at rest: Psi acts on [q0, goal] only
        blocks_q[:, width] = closed.psi_positions[:, [0, 2]].sum(axis=1)
        blocks_q[:, width + 1] = closed.psi_positions[:, 3]
        blocks_v[:, width] = closed.psi_velocities[:, [0, 2]].sum(axis=1)
        blocks_v[:, width + 1] = closed.psi_velocities[:, 3]
        self.blocks_q, self.blocks_v = blocks_q, blocks_v
        mapping = primitive.style_mapping
        self.gpr = hasattr(mapping, "alpha_") and hasattr(mapping, "cholesky_")
        if self.gpr:
            self.in_mean, self.in_scale = mapping.input_norm_.mean, mapping.input_norm_.scale
            self.train = mapping.train_inputs_ / mapping.lengthscales_
            self.lengthscales = mapping.lengthscales_
            self.alpha, self.out_mean = mapping.alpha_, mapping.output_mean_
            trend = getattr(mapping, "trend_", None)  # the linear mean's (k, L), if any
            self.trend = trend if trend is not None and np.any(trend) else None
            self.cholesky = mapping.cholesky_
            # scipy's solve_triangular(lower=True) without its wrapper: the same LAPACK trtrs
            # call (on the transpose for a C-ordered factor), hence the same numbers
            self._trtrs = get_lapack_funcs(("trtrs",), (self.cholesky,))[0]
            fortran = bool(self.cholesky.flags.f_contiguous)
            self._trtrs_matrix = self.cholesky if fortran else self.cholesky.T
            self._trtrs_lower, self._trtrs_trans = (1, 0) if fortran else (0, 1)
        timing = primitive.duration_mapping
        self.duration_gpr = timing is not None and hasattr(timing, "alpha_")
        if self.duration_gpr:
            self.d_mean, self.d_scale = timing.input_norm_.mean, timing.input_norm_.scale
            self.d_train = timing.train_inputs_ / timing.lengthscales_
            self.d_lengthscales = timing.lengthscales_
            self.d_alpha, self.d_out = timing.alpha_[:, 0], float(timing.output_mean_[0])
            trend = getattr(timing, "trend_", None)
            self.d_trend = trend[:, 0] if trend is not None and np.any(trend) else None

    def style(self, env_params: np.ndarray) -> tuple[np.ndarray, float]:
        """GPR mean style (L,) and normalized variance at ``env_params`` (k,)."""
        if not self.gpr:
            prediction = self.primitive.style_for(env_params)
            variance = float("nan") if prediction.variance is None else float(
                prediction.variance)
            return np.asarray(prediction.mean, dtype=float), variance
        normalized = (env_params - self.in_mean) / self.in_scale
        point = normalized / self.lengthscales
        diff = self.train - point
        cross = np.exp(-0.5 * np.einsum("ij,ij->i", diff, diff))
        half, info = self._trtrs(self._trtrs_matrix, cross, lower=self._trtrs_lower,
                                 trans=self._trtrs_trans)
        if info != 0:
            raise np.linalg.LinAlgError(f"GPR Cholesky factor: trtrs info {info}")
        mean = self.out_mean if self.trend is None else self.out_mean + normalized @ self.trend
        return mean + cross @ self.alpha, float(min(max(1.0 - half @ half, 0.0), 1.0))

    def duration(self, env_params: np.ndarray) -> float:
        """Execution time ``tau`` (:meth:`GeneralizedPrimitive.duration_for`), seconds."""
        if not self.duration_gpr:
            return float(self.primitive.duration_for(env_params))
        normalized = (env_params - self.d_mean) / self.d_scale
        diff = self.d_train - normalized / self.d_lengthscales
        mean = self.d_out if self.d_trend is None else self.d_out + float(
            normalized @ self.d_trend)
        predicted = mean + np.exp(-0.5 * np.einsum("ij,ij->i", diff, diff)) @ self.d_alpha
        return max(float(predicted), 0.1 * self.primitive.duration_s)

    def _blocked(self, style: np.ndarray, q0: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(N, 1, W + 2): per state variable its style slice (zero-padded), ``q0`` and goal."""
        blocked = np.zeros((self.n_dims, 1, self.width + 2))
        blocked[self.owner, 0, self.slot] = style
        blocked[:, 0, self.width] = q0
        blocked[:, 0, self.width + 1] = goal
        return blocked

    def positions(self, style: np.ndarray, q0: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(K + 1, N) positions of a fresh start at rest."""
        return np.matmul(self._blocked(style, q0, goal), self.blocks_q)[:, 0, :].T

    def velocities(self, style: np.ndarray, q0: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(K + 1, N) velocities on the reference grid (divide by the time scale)."""
        return np.matmul(self._blocked(style, q0, goal), self.blocks_v)[:, 0, :].T


@dataclass(frozen=True)
class _ClassCandidates:
    """The affine family of one class: ``q(alpha, beta) = q_base + alpha dq_avoid + beta dq_time``
    (each (K + 1, N)), with the styles it is made of ((L,) each)."""

    label: str
    base_style: np.ndarray
    avoid_style: np.ndarray
    timing_style: np.ndarray
    positions_base: np.ndarray
    positions_avoid: np.ndarray
    positions_timing: np.ndarray
    closed: ClosedForm
    time_scale: float
    duration_s: float
    inputs: tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]
    gp_variance: float

    def style(self, alpha: float, beta: float) -> np.ndarray:
        return self.base_style + alpha * self.avoid_style + beta * self.timing_style

    def positions(self, alpha: float, beta: float) -> np.ndarray:
        return self.positions_base + alpha * self.positions_avoid + beta * self.positions_timing

    def batch(self, pairs: np.ndarray, dims: Sequence[int] | slice = slice(None)) -> np.ndarray:
        """(B, K + 1, D) positions of (B, 2) ``(alpha, beta)`` pairs, state variables ``dims``."""
        return (self.positions_base[None, :, dims]
                + pairs[:, 0, None, None] * self.positions_avoid[None, :, dims]
                + pairs[:, 1, None, None] * self.positions_timing[None, :, dims])


@dataclass(frozen=True)
class RejoinSettings:
    """How a learned re-plan rejoins the class's own motion.

    Used by :meth:`ClassifiedPrimitive.replan_learned` (module docstring, "Rejoining the
    learned motion").

    Attributes
    ----------
    dims : tuple of int
        Indices (>= 0) of the state variables that rejoin it.
    delay_s : float
        Seconds after the re-plan from which the rejoined variables are matched (>= 0).
    weight : float
        Ridge weight on the style change, relative to each block's mean squared gain (>= 0).
    smoothing_s4 : float
        Weight [s^4] on the squared acceleration the change adds, summed over every sample
        (>= 0): a gentler rejoin, which the vehicles track more closely.

    Raises
    ------
    ValueError
        If ``dims`` is empty or has a negative index, or a number is not a finite number >= 0.
    """

    dims: tuple[int, ...]
    delay_s: float = 1.0
    weight: float = 1e-3
    smoothing_s4: float = 0.0

    def __post_init__(self) -> None:
        if not self.dims or any(int(d) < 0 for d in self.dims):
            raise ValueError(f"dims: need state-variable indices >= 0, got {self.dims!r}")
        object.__setattr__(self, "dims", tuple(int(d) for d in self.dims))
        for name in ("delay_s", "weight", "smoothing_s4"):
            object.__setattr__(self, name, non_negative_number(getattr(self, name), name))


class ClassifiedPrimitive:
    """One generalizing primitive per homotopy class and the rule that picks one (module doc).

    Parameters
    ----------
    primitives : Mapping of str to GeneralizedPrimitive
        Class label -> primitive learned from that class's demonstrations only; all must share
        the number of state variables and of environment parameters.
    decision : str
        ``"shortest"`` or ``"classifier"`` (module docstring).
    scaled_dims : sequence of int
        Indices of the state variables whose style slices are scaled by ``alpha``.
    scales : sequence of float
        The ``alpha`` values tried (non-negative, at least one); must contain 1.
    settle_fraction : float
        In [0, 1]: a plan runs to ``(1 + settle_fraction) tau`` so the spring-damper settles on
        the goal (at ``t = tau`` the phase is 0.01 and the motion still lags the goal when the
        request's start-goal offsets differ from the demonstrations').
    timing_dims : sequence of int
        Indices of the state variables whose style slices are scaled by ``beta`` (disjoint from
        ``scaled_dims``).
    timing_scales : sequence of float
        The ``beta`` values of the second stage (finite; 1 is always included).
    neighbours : int
        ``k`` of the k-nearest-neighbour class vote of :meth:`plan_learned` (>= 1).

    Raises
    ------
    ValueError
        If there is no class, a label or primitive is of the wrong type, the primitives do not
        share their sizes, or an option is out of range.
    """

    def __init__(
        self,
        primitives: Mapping[str, GeneralizedPrimitive],
        decision: str = "shortest",
        scaled_dims: Sequence[int] = (),
        scales: Sequence[float] = (1.0,),
        settle_fraction: float = 0.0,
        timing_dims: Sequence[int] = (),
        timing_scales: Sequence[float] = (1.0,),
        neighbours: int = 5,
    ) -> None:
        if not primitives:
            raise ValueError("primitives: need at least one class")
        for label, primitive in primitives.items():
            if not isinstance(label, str) or not label:
                raise ValueError(f"primitives: class labels must be non-empty strings, got "
                                 f"{label!r}")
            if not isinstance(primitive, GeneralizedPrimitive):
                raise ValueError(f"primitives[{label!r}]: expected a GeneralizedPrimitive, got "
                                 f"{type(primitive).__name__}")
        first = next(iter(primitives.values()))
        n_dims, n_env = first.pdmp.n_dims, first.n_env_params
        for label, primitive in primitives.items():
            if primitive.pdmp.n_dims != n_dims:
                raise ValueError(f"primitives[{label!r}]: {primitive.pdmp.n_dims} state variables,"
                                 f" the others have {n_dims}")
            if primitive.n_env_params != n_env:
                raise ValueError(f"primitives[{label!r}]: {primitive.n_env_params} environment "
                                 f"parameters, the others have {n_env}")
        if decision not in DECISIONS:
            raise ValueError(f"decision: expected one of {list(DECISIONS)}, got {decision!r}")
        dims = [int(d) for d in scaled_dims]
        if len(set(dims)) != len(dims) or any(not 0 <= d < n_dims for d in dims):
            raise ValueError(f"scaled_dims: expected distinct indices in [0, {n_dims}), got "
                             f"{list(scaled_dims)!r}")
        timing = [int(d) for d in timing_dims]
        if len(set(timing)) != len(timing) or any(not 0 <= d < n_dims for d in timing):
            raise ValueError(f"timing_dims: expected distinct indices in [0, {n_dims}), got "
                             f"{list(timing_dims)!r}")
        if set(timing) & set(dims):
            raise ValueError("timing_dims: must not overlap scaled_dims")
        timing_values = as_vector(timing_scales, "timing_scales")
        scale_values = as_vector(scales, "scales")
        if scale_values.size == 0 or np.any(scale_values < 0.0):
            raise ValueError(f"scales: expected non-negative values, got {list(scales)!r}")
        if not np.any(np.isclose(scale_values, 1.0, rtol=0.0, atol=1e-12)):
            raise ValueError("scales: must contain 1 (the regression's own style)")
        if not (np.isfinite(settle_fraction) and 0.0 <= settle_fraction <= 1.0):
            raise ValueError(f"settle_fraction: must be in [0, 1], got {settle_fraction!r}")
        self.primitives = dict(primitives)
        self.settle_fraction = float(settle_fraction)
        self.decision = decision
        self.scaled_dims = tuple(dims)
        self.scales = np.unique(scale_values) if dims else np.array([1.0])
        self.timing_dims = tuple(timing)
        self.timing_scales = (np.unique(np.concatenate([timing_values, [1.0]])) if timing
                              else np.array([1.0]))
        self._closed_forms: dict[tuple[str, float, float, int], ClosedForm] = {}
        self._fast: dict[str, _FastClass] = {}
        self._reference_forms: dict[tuple[str, int], ClosedForm] = {}
        # nearest-centroid classifier on environment parameters normalized over all classes
        pooled = np.vstack([p.env_params_train for p in self.primitives.values()])
        self._feature_mean = pooled.mean(axis=0)
        spread = pooled.std(axis=0)
        self._feature_scale = np.where(spread > 1e-12 * (1.0 + np.abs(self._feature_mean)),
                                       spread, 1.0)
        for label, primitive in self.primitives.items():
            # build the shared closed forms now, not in the first online plan
            self._closed_form(label, primitive.duration_s, 0.0, primitive.n_steps, True)
        self._centroids = np.stack([
            ((p.env_params_train - self._feature_mean) / self._feature_scale).mean(axis=0)
            for p in self.primitives.values()
        ])
        if int(neighbours) < 1:
            raise ValueError(f"neighbours: must be at least 1, got {neighbours!r}")
        self.neighbours = int(neighbours)
        # the vote ignores parameters no demonstration varies: their units would otherwise move
        # the distances (a constant column has no scale to standardize by)
        varies = pooled.std(axis=0) > 1e-12 * (1.0 + np.abs(self._feature_mean))
        self._vote_scale = np.where(varies, self._feature_scale, np.inf)
        self._pooled = (pooled - self._feature_mean) / self._vote_scale  # (M, k)
        self._pooled_class = np.concatenate([
            np.full(len(p.env_params_train), index)
            for index, p in enumerate(self.primitives.values())])  # (M,)
        # the classes' members are contiguous in the pool: each class's nearest member is one
        # minimum.reduceat over these starts
        self._member_starts = np.cumsum([0] + [len(p.env_params_train)
                                               for p in self.primitives.values()][:-1])
        self._class_index = np.arange(len(self.primitives))

    # ---------------------------------------------------------------- properties
    @property
    def labels(self) -> tuple[str, ...]:
        """The class labels, in the order given."""
        return tuple(self.primitives)

    @property
    def n_env_params(self) -> int:
        return next(iter(self.primitives.values())).n_env_params

    @property
    def n_dims(self) -> int:
        return next(iter(self.primitives.values())).pdmp.n_dims

    def describe(self) -> dict[str, object]:
        """Per-class sizes and the settings, for reports.

        Returns
        -------
        dict of str to object
            ``classes`` (label -> ``demos``, ``styles_per_dim`` (the ``L_n``), ``n_styles``
            (``L``)), then ``decision``, ``scaled_dims``, ``scales``, ``timing_dims``,
            ``timing_scales``, ``settle_fraction`` and ``neighbours``, as plain Python values.
        """
        return {
            "classes": {
                label: {"demos": p.pdmp.n_demos, "styles_per_dim": p.pdmp.styles_per_dim_,
                        "n_styles": p.pdmp.n_styles}
                for label, p in self.primitives.items()
            },
            "decision": self.decision,
            "scaled_dims": list(self.scaled_dims),
            "scales": self.scales.tolist(),
            "timing_dims": list(self.timing_dims),
            "timing_scales": self.timing_scales.tolist(),
            "settle_fraction": self.settle_fraction,
            "neighbours": self.neighbours,
        }

    # ---------------------------------------------------------------- classifier
    def class_order(self, env_params: np.ndarray) -> list[str]:
        """Classes from the nearest centroid to the farthest, for one request.

        Distance: Euclidean in environment parameters standardized over all demonstrations; near
        ties in index order (:func:`pdmp.stable_order`).

        Parameters
        ----------
        env_params : np.ndarray, shape (k,)
            Environment parameters ``r``.

        Returns
        -------
        list of str
            Every class label, nearest first.

        Raises
        ------
        ValueError
            If ``env_params`` is not a finite vector of length k.
        """
        env_params = as_vector(env_params, "env_params", self.n_env_params)
        point = (env_params - self._feature_mean) / self._feature_scale
        distances = np.linalg.norm(self._centroids - point, axis=1)
        return [self.labels[i] for i in stable_order(distances)]

    def vote_order(self, env_params: np.ndarray) -> list[str]:
        """Classes by a distance-weighted k-nearest-neighbour vote for one request.

        Over the ``neighbours`` demonstrations nearest in standardized environment parameters (all
        classes pooled; parameters constant over the demonstrations are left out), class ``c``
        scores ``sum_i [c_i = c] / (d_i + 1e-9)``; classes are ordered by score (high first),
        equal scores (and classes without a vote) by the distance to their nearest member.
        Scores within round-off count as tied (:func:`pdmp.tie_groups`), so the order is the
        same on every machine.

        Parameters
        ----------
        env_params : np.ndarray, shape (k,)
            Environment parameters ``r``.

        Returns
        -------
        list of str
            Every class label, the most voted first.

        Raises
        ------
        ValueError
            If ``env_params`` is not a finite vector of length k.
        """
        return self._vote_order(as_vector(env_params, "env_params", self.n_env_params))

    def _vote_order(self, env_params: np.ndarray) -> list[str]:
        """:meth:`vote_order` of checked parameters (k,)."""
        point = (env_params - self._feature_mean) / self._vote_scale
        offset = self._pooled - point
        distances = np.sqrt(np.einsum("ij,ij->i", offset, offset))
        nearest = np.argsort(distances, kind="stable")[:self.neighbours]
        scores = np.bincount(self._pooled_class[nearest], 1.0 / (distances[nearest] + 1e-9),
                             minlength=len(self._class_index))
        closest = np.minimum.reduceat(distances, self._member_starts)
        ranked = np.lexsort((self._class_index, tie_groups(closest), tie_groups(-scores)))
        labels = self.labels
        return [labels[i] for i in ranked.tolist()]

    # ---------------------------------------------------------------- planning
    def plan_learned(
        self,
        env_params: np.ndarray,
        q0: np.ndarray,
        goal: np.ndarray,
        margin: Margin,
        order: str = "classifier",
        max_rank: int | None = None,
        cost: Cost | None = None,
        cost_dims: Sequence[int] | None = None,
    ) -> ClassifiedPlanResult:
        """The model's own plan (module docstring, "The learned plan"): no scaling, no search.

        Parameters
        ----------
        env_params : np.ndarray, shape (k,)
            Environment parameters ``r``.
        q0 : np.ndarray, shape (N,)
            Start; the motion starts there at rest.
        goal : np.ndarray, shape (N,)
            Goal.
        margin : callable
            Acceptance check, positions (K + 1, N) -> float, accepted when >= 0.
        order : str
            ``"classifier"`` (:meth:`vote_order`) or ``"cost"`` (the classes' regression motions by
            ``cost``, shortest first).
        max_rank : int, optional
            Try at most this many classes (None: all; at least 1).
        cost : callable, optional
            Batch cost for ``order = "cost"``, positions (B, K + 1, D) -> (B,) (default
            :func:`path_length_cost`).
        cost_dims : sequence of int, optional
            The D state variables the cost sees (default all N).

        Returns
        -------
        ClassifiedPlanResult
            With ``method = "learned"``, ``scale = timing_scale = 1``, ``learned_rank`` the rank of
            the class taken; when no class is accepted, the motion of the largest margin with
            ``accepted = False``.

        Raises
        ------
        ValueError
            If ``env_params`` is not a finite vector of length k or ``order`` is unknown.
        """
        started = time.perf_counter()
        env_params = as_vector(env_params, "env_params", self.n_env_params)
        if order not in ("classifier", "cost"):
            raise ValueError(f"order: expected 'classifier' or 'cost', got {order!r}")
        limit = len(self.primitives) if max_rank is None else max(1, int(max_rank))
        q0 = np.asarray(q0, dtype=float)
        goal = np.asarray(goal, dtype=float)
        motions: dict[str, tuple[np.ndarray, float, float, _FastClass, float]] = {}

        def motion(label: str) -> tuple[np.ndarray, float, float, _FastClass, float]:
            if label not in motions:
                fast = self._fast_class(label)
                style, variance = fast.style(env_params)
                duration = fast.duration(env_params)
                motions[label] = (style, variance, float(duration), fast,
                                  float(duration) / fast.closed.duration_s)
            return motions[label]

        if order == "classifier":
            ranked = self._vote_order(env_params)
        else:
            dims: Sequence[int] | slice = (slice(None) if cost_dims is None
                                           else [int(d) for d in cost_dims])
            positions = np.stack([self._positions_of(motion(label), q0, goal)[:, dims]
                                  for label in self.labels])
            values = (path_length_cost if cost is None else cost)(positions)
            ranked = [self.labels[int(i)] for i in stable_order(values)]
        best: tuple[float, int, str, np.ndarray] | None = None
        checked = 0
        for rank, label in enumerate(ranked[:limit]):
            positions = self._positions_of(motion(label), q0, goal)
            checked += 1
            value = float(margin(positions))
            if value >= 0.0:
                return self._learned_result(label, motion(label), positions, q0, goal, True,
                                            value, checked, rank, started)
            if best is None or value > best[0]:
                best = (value, rank, label, positions)
        assert best is not None
        value, rank, label, positions = best
        return self._learned_result(label, motion(label), positions, q0, goal, False, value,
                                    checked, rank, started)

    def replan_learned(
        self,
        env_params: np.ndarray,
        q0: np.ndarray,
        goal: np.ndarray,
        margin: Margin,
        start_time_s: float,
        q_init: np.ndarray,
        qd_init: np.ndarray,
        duration_s: float,
        n_steps: int,
        join: RejoinSettings | Mapping[str, RejoinSettings] | None = None,
    ) -> ClassifiedPlanResult:
        r"""The learned plan of a re-plan part-way through a running motion.

        The same primitive run continues from ``(q_init, qd_init)`` at ``start_time_s`` (see
        :meth:`plan`): each class in :meth:`vote_order` with its regression style, no search; the
        first accepted is the plan (``method = "learned"``), else the one of largest margin with
        ``accepted = False``.

        Without ``join`` each class proposes its regression style ``s_c(r)`` unscaled, one check.
        With ``join`` (module docstring, "Rejoining the learned motion"; one setting for every
        class, or class label -> setting, a class not named continuing plainly) it first
        proposes the style that makes the running motion rejoin the class's own fresh motion
        ``q_hat`` for ``r`` on ``join.dims`` from ``start_time_s + join.delay_s`` on, then the
        plain one:

        .. math::

            s = s_c + \arg\min_{\Delta} \sum_{k: t_k \ge t_0 + d} \sum_{n \in J}
                (\Phi_{kn} \Delta - (\hat q_{kn} - q_{kn}(s_c)))^2
                + \lambda_n \lVert \Delta_n \rVert^2
            + \mu \sum_k \lVert \ddot q_{kn}(\Delta) \rVert^2

        one ridge solve per joined variable (``Phi`` is block diagonal), ``lambda_n =
        join.weight * trace(Phi_n^T Phi_n) / L_n``, ``mu = join.smoothing_s4`` on the second
        differences of the change over every sample; at most two checks per class.

        Parameters
        ----------
        env_params : np.ndarray, shape (k,)
            Environment parameters ``r``.
        q0 : np.ndarray, shape (N,)
            Start of the primitive.
        goal : np.ndarray, shape (N,)
            Goal.
        margin : callable
            Acceptance check, positions (K + 1, N) -> float, accepted when >= 0.
        start_time_s : float
            Time within the running primitive of the re-plan [s]; the rejoin is proposed only
            when > 0.
        q_init : np.ndarray, shape (N,)
            The current position.
        qd_init : np.ndarray, shape (N,)
            The current velocity [unit/s].
        duration_s : float
            The running motion's ``tau`` [s], so that its phase continues.
        n_steps : int
            Samples of the re-planned trajectory.
        join : RejoinSettings or Mapping of str to RejoinSettings, optional
            How to rejoin (for every class, or per class label); None: the plain continuation.

        Returns
        -------
        ClassifiedPlanResult
            With ``method = "learned"`` and ``learned_rank`` the rank of the class taken.

        Raises
        ------
        ValueError
            If ``env_params`` is not a finite vector of length k or a ``join.dims`` index is not a
            state variable.
        """
        started = time.perf_counter()
        env_params = as_vector(env_params, "env_params", self.n_env_params)
        joins = dict(join) if isinstance(join, Mapping) else {
            label: join for label in self.labels if join is not None}
        for settings in joins.values():
            if any(d >= self.n_dims for d in settings.dims):
                raise ValueError(f"join.dims: expected indices in [0, {self.n_dims}), got "
                                 f"{list(settings.dims)}")
        best: tuple[float, _ClassCandidates, int] | None = None
        checked = 0
        for rank, label in enumerate(self.vote_order(env_params)):
            family = self._candidates(label, env_params, q0, goal, float(start_time_s), q_init,
                                      qd_init, duration_s, int(n_steps))
            proposals = [family]
            if label in joins and float(start_time_s) > 0.0:
                proposals.insert(0, self._rejoined(family, joins[label]))
            for proposal in proposals:
                checked += 1
                value = float(margin(proposal.positions(1.0, 1.0)))
                if best is None or value > best[0]:
                    best = (value, proposal, rank)
                if value >= 0.0:
                    break
            if best[0] >= 0.0:
                break
        assert best is not None
        value, family, rank = best
        result = self._result(family, 1.0, 1.0, value >= 0.0, value, checked, started)
        return dataclasses.replace(result, method="learned", learned_rank=rank)

    def _rejoined(self, family: _ClassCandidates, join: RejoinSettings) -> _ClassCandidates:
        """``family`` with the style that rejoins the class's fresh motion (replan_learned)."""
        label = family.label
        primitive = self.primitives[label]
        closed = family.closed
        start_s = closed.start_time_s
        # the class's fresh motion for r on the same time grid: one closed form from 0 whose
        # last samples are the re-plan's (the exact rollout depends on the grid, so the grid
        # before t0 has the re-plan's step)
        before = int(round(start_s / closed.dt))
        end_s = float(closed.times[-1])
        fresh = ClosedForm(primitive.pdmp, closed.duration_s, before + closed.n_steps, 0.0, end_s)
        style = family.style(1.0, 1.0)
        q0, goal = family.inputs[0], family.inputs[1]
        target = fresh.positions(style, q0, goal)[before:]
        running = family.positions(1.0, 1.0)
        rows = closed.times >= start_s + join.delay_s
        change = np.zeros_like(style)
        slices = primitive.pdmp.style_slices()
        for dim in join.dims:
            gains = closed.phi_positions[:, dim, slices[dim]]  # (K + 1, L_n)
            block = gains[rows]
            gram = block.T @ block
            ridge = join.weight * float(np.trace(gram)) / max(gram.shape[0], 1)
            system = gram + ridge * np.eye(gram.shape[0])
            if join.smoothing_s4 > 0.0 and gains.shape[0] > 2:
                accelerations = np.diff(gains, 2, axis=0) / closed.dt**2  # (K - 1, L_n)
                system += join.smoothing_s4 * (accelerations.T @ accelerations)
            gap = target[rows, dim] - running[rows, dim]
            change[slices[dim]] = np.linalg.solve(system, block.T @ gap)
        moved = (closed.phi_positions_2d @ change).reshape(running.shape)
        return dataclasses.replace(family, base_style=family.base_style + change,
                                   positions_base=family.positions_base + moved)

    def _fast_class(self, label: str) -> _FastClass:
        if label not in self._fast:
            primitive = self.primitives[label]
            closed, _ = self._closed_form(label, primitive.duration_s, 0.0, primitive.n_steps,
                                          True)
            self._fast[label] = _FastClass(primitive, closed)
        return self._fast[label]

    @staticmethod
    def _positions_of(motion: tuple[np.ndarray, float, float, _FastClass, float],
                      q0: np.ndarray, goal: np.ndarray) -> np.ndarray:
        style, _, _, fast, _ = motion
        return fast.positions(style, q0, goal)

    def _learned_result(self, label: str, motion: tuple[np.ndarray, float, float, _FastClass,
                                                        float],
                        positions: np.ndarray, q0: np.ndarray, goal: np.ndarray, accepted: bool,
                        margin: float, n_checked: int, rank: int,
                        started: float) -> ClassifiedPlanResult:
        style, variance, duration, fast, time_scale = motion
        velocities = fast.velocities(style, q0, goal)  # a transposed view: C order below
        return ClassifiedPlanResult(
            times=fast.closed.times * time_scale,
            positions=np.ascontiguousarray(positions),
            velocities=np.divide(velocities, time_scale, out=np.empty(velocities.shape)),
            style=style,
            gp_variance=variance,
            duration_s=duration,
            plan_time_ms=(time.perf_counter() - started) * 1e3,
            class_label=label,
            accepted=bool(accepted),
            margin=float(margin),
            n_checked=int(n_checked),
            method="learned",
            learned_rank=int(rank),
        )

    def _closed_form(
        self, label: str, duration_s: float, start_time_s: float, n_steps: int, at_rest: bool
    ) -> tuple[ClosedForm, float]:
        """The closed form for a plan and the factor ``duration_s / closed.duration_s``.

        A fresh start at rest reuses one closed form per class: with ``dt = T / (n_steps - 1)``
        the discrete system depends on ``dt / tau`` only (``c1 dt^2 = a1 (dt / tau)^2``,
        ``c2 dt = a2 dt / tau``, ``chi = exp(-a_chi t / tau)``), so the positions per sample are
        the same for every ``tau``; times scale by the factor and velocities by its inverse.
        """
        primitive = self.primitives[label]
        end_fraction = 1.0 + self.settle_fraction
        if start_time_s == 0.0 and at_rest:
            key = (label, n_steps)
            if key not in self._reference_forms:
                self._reference_forms[key] = ClosedForm(
                    primitive.pdmp, primitive.duration_s, n_steps, 0.0,
                    end_fraction * primitive.duration_s)
            reference = self._reference_forms[key]
            return reference, duration_s / reference.duration_s
        key = (label, round(duration_s, 9), round(start_time_s, 9), n_steps)
        if key not in self._closed_forms:
            if len(self._closed_forms) > 32:
                self._closed_forms.clear()
            self._closed_forms[key] = ClosedForm(primitive.pdmp, duration_s, n_steps,
                                                 start_time_s, end_fraction * duration_s)
        return self._closed_forms[key], 1.0

    def _candidates(
        self,
        label: str,
        env_params: np.ndarray,
        q0: np.ndarray,
        goal: np.ndarray,
        start_time_s: float,
        q_init: np.ndarray | None,
        qd_init: np.ndarray | None,
        duration_s: float | None,
        n_steps: int | None,
    ) -> _ClassCandidates:
        primitive = self.primitives[label]
        prediction = primitive.style_for(env_params)
        style = np.asarray(prediction.mean, dtype=float)
        duration = primitive.duration_for(env_params) if duration_s is None else duration_s
        at_rest = qd_init is None or not np.any(np.asarray(qd_init, dtype=float))
        closed, time_scale = self._closed_form(
            label, float(duration), start_time_s,
            primitive.n_steps if n_steps is None else n_steps, at_rest)
        slices = primitive.pdmp.style_slices()
        avoid = np.zeros_like(style)
        timing = np.zeros_like(style)
        for dim in self.scaled_dims:
            avoid[slices[dim]] = style[slices[dim]]
        for dim in self.timing_dims:
            timing[slices[dim]] = style[slices[dim]]
        base = style - avoid - timing
        positions_base = closed.positions(base, q0, goal, q_init, qd_init)
        # the style-dependent part only: Psi belongs to the base
        positions_avoid = (closed.phi_positions_2d @ avoid).reshape(positions_base.shape)
        positions_timing = (closed.phi_positions_2d @ timing).reshape(positions_base.shape)
        variance = float("nan") if prediction.variance is None else float(prediction.variance)
        return _ClassCandidates(label, base, avoid, timing, positions_base, positions_avoid,
                                positions_timing, closed, time_scale, float(duration),
                                (q0, goal, q_init, qd_init), variance)

    def plan(
        self,
        env_params: np.ndarray,
        q0: np.ndarray,
        goal: np.ndarray,
        margin: Margin | None = None,
        cost: Cost | None = None,
        start_time_s: float = 0.0,
        q_init: np.ndarray | None = None,
        qd_init: np.ndarray | None = None,
        duration_s: float | None = None,
        n_steps: int | None = None,
        cost_dims: Sequence[int] | None = None,
    ) -> ClassifiedPlanResult:
        """Plan for one environment without blending classes (module docstring).

        Parameters
        ----------
        env_params : np.ndarray, shape (k,)
            Environment parameters ``r``.
        q0 : np.ndarray, shape (N,)
            Start of the primitive.
        goal : np.ndarray, shape (N,)
            Goal.
        margin : callable, optional
            Acceptance check, positions (K + 1, N) -> float, accepted when >= 0; None: no check
            (nearest-centroid class, ``alpha = 1``).
        cost : callable, optional
            Batch cost, positions (B, K + 1, D) -> (B,); default :func:`path_length_cost`.
        start_time_s : float
            Re-plan part-way: time within the primitive of the first sample [s] (>= 0).
        q_init : np.ndarray, shape (N,), optional
            The current position (default ``q0``).
        qd_init : np.ndarray, shape (N,), optional
            The current velocity [unit/s] (default at rest).
        duration_s : float, optional
            Execution time ``tau`` [s]; default each class's own prediction. A re-plan should pass
            the running motion's ``tau`` so its phase continues.
        n_steps : int, optional
            Samples of the trajectory (>= 2); default the primitives' own.
        cost_dims : sequence of int, optional
            The D state variables the cost sees (default all N); fewer is faster.

        Returns
        -------
        ClassifiedPlanResult
            The first accepted candidate in the decision's order (``method = "search"``), or the one
            of largest margin with ``accepted = False``.

        Raises
        ------
        ValueError
            If ``env_params`` is not a finite vector of length k, ``start_time_s < 0``,
            ``duration_s`` is not > 0, ``n_steps < 2``, ``cost_dims`` is empty or out of range, or
            ``cost`` does not return one finite value per candidate.
        """
        started = time.perf_counter()
        env_params = as_vector(env_params, "env_params", self.n_env_params)
        if not 0.0 <= float(start_time_s):
            raise ValueError(f"start_time_s: must be >= 0, got {start_time_s!r}")
        if duration_s is not None:
            check_positive(duration_s, "duration_s")
        if n_steps is not None and int(n_steps) < 2:
            raise ValueError(f"n_steps: need at least 2 samples, got {n_steps!r}")
        order = self.class_order(env_params)
        families = {label: self._candidates(label, env_params, q0, goal, float(start_time_s),
                                            q_init, qd_init, duration_s,
                                            None if n_steps is None else int(n_steps))
                    for label in (order if margin is not None else order[:1])}
        cost = path_length_cost if cost is None else cost
        dims: Sequence[int] | slice = slice(None) if cost_dims is None else [
            int(d) for d in cost_dims]
        if cost_dims is not None and (not dims or any(not 0 <= d < self.n_dims for d in dims)):
            raise ValueError(f"cost_dims: expected indices in [0, {self.n_dims}), got "
                             f"{list(cost_dims)!r}")

        if margin is None:
            return self._result(families[order[0]], 1.0, 1.0, True, float("nan"), 0, started)

        alphas = self.scales
        second = self.timing_scales[~np.isclose(self.timing_scales, 1.0, rtol=0.0, atol=1e-12)]
        stages = [np.column_stack([alphas, np.ones_like(alphas)])]
        if second.size:
            stages.append(np.array([(a, b) for b in second for a in alphas]))
        best: tuple[float, str, float, float] | None = None
        checked = 0
        for pairs in stages:
            # (class rank, cost, class, alpha, beta) in the order they are checked
            entries: list[tuple[int, float, str, float, float]] = []
            for rank, label in enumerate(order):
                costs = as_vector(cost(families[label].batch(pairs, dims)), "cost(positions)",
                                  len(pairs))
                group = rank if self.decision == "classifier" else 0
                entries += [(group, float(c), label, float(a), float(b))
                            for c, (a, b) in zip(costs, pairs, strict=True)]
            # by group, then cost; costs equal to round-off keep the order they were made in
            ties = tie_groups(np.array([entry[1] for entry in entries]))
            ranked = np.lexsort((np.arange(len(entries)), ties,
                                 np.array([entry[0] for entry in entries])))
            for _, _, label, alpha, beta in (entries[int(i)] for i in ranked):
                checked += 1
                value = float(margin(families[label].positions(alpha, beta)))
                if value >= 0.0:
                    return self._result(families[label], alpha, beta, True, value, checked,
                                        started)
                if best is None or value > best[0]:
                    best = (value, label, alpha, beta)
        assert best is not None  # at least one class and one scale
        value, label, alpha, beta = best
        return self._result(families[label], alpha, beta, False, value, checked, started)

    def _result(self, family: _ClassCandidates, alpha: float, beta: float, accepted: bool,
                margin: float, n_checked: int, started: float) -> ClassifiedPlanResult:
        style = family.style(alpha, beta)
        closed = family.closed
        velocities = closed.velocities(style, *family.inputs) / family.time_scale
        return ClassifiedPlanResult(
            times=closed.times * family.time_scale,
            positions=family.positions(alpha, beta),
            velocities=velocities,
            style=style,
            gp_variance=family.gp_variance,
            duration_s=family.duration_s,
            plan_time_ms=(time.perf_counter() - started) * 1e3,
            class_label=family.label,
            scale=float(alpha),
            timing_scale=float(beta),
            accepted=bool(accepted),
            margin=float(margin),
            n_checked=int(n_checked),
            start_time_s=float(closed.start_time_s * family.time_scale),
        )
