"""A generalizing primitive: a PDMP plus the mapping from environment to style (thesis Fig. 3.1).

Offline: :func:`learn_primitive` fits the PDMP to the demonstrations and the mapping from their
environment parameters to their style vectors (and to their durations when those differ).
Online: :meth:`GeneralizedPrimitive.plan` turns environment parameters, a start and a goal into a
trajectory with one kernel vector, one (M x L) product and one closed-form matrix-vector product.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pdmp._checks import as_matrix, as_vector
from pdmp._mapping import GPRMapping, LinearMapping, LWRMapping, Prediction, make_mapping
from pdmp._parametric import PDMP
from pdmp._rollout import ClosedForm

__all__ = ["PrimitiveSettings", "PlanResult", "GeneralizedPrimitive", "learn_primitive"]

Mapping = GPRMapping | LinearMapping | LWRMapping


@dataclass(frozen=True)
class PrimitiveSettings:
    """``[primitive]`` of a scenario config: the PDMP and its GPR (see :func:`learn_primitive`).

    Scenarios with other defaults or extra settings subclass it.

    Attributes
    ----------
    n_phase_points : int
        ``Lbar``, samples per demonstration for the PDMP's fit (3 to 100000).
    energy_threshold : float
        Share of the singular-value sum kept per state variable, in (0, 1].
    n_kernels : int
        Gaussian kernels per basis function (2 to 10000).
    basis_fit : str
        ``"lwr"`` or ``"least_squares"``.
    mapping : str
        ``"gpr"``, the only mapping a model file holds.
    n_steps : int
        Samples of a planned trajectory (2 to 100000).
    max_gp_variance : float
        Largest normalized GP variance, in (0, 1], of a request the planner accepts as within
        the demonstrated range.

    Raises
    ------
    ValueError
        If a field is out of its range or not one of its choices.
    """

    n_phase_points: int = 201
    energy_threshold: float = 0.9
    n_kernels: int = 50
    basis_fit: str = "lwr"
    mapping: str = "gpr"
    n_steps: int = 1001
    max_gp_variance: float = 0.5

    def __post_init__(self) -> None:
        if not 0 < self.energy_threshold <= 1:
            raise ValueError("energy_threshold: must be in (0, 1]")
        if self.basis_fit not in ("lwr", "least_squares"):
            raise ValueError("basis_fit: expected 'lwr' or 'least_squares'")
        if self.mapping != "gpr":
            # the linear and LWR mappings stay in pdmp._mapping for comparisons; model files
            # hold GPR mappings only
            raise ValueError(f"mapping: only 'gpr' can be saved to a model file, got "
                             f"{self.mapping!r}")
        # upper bounds: a plan of 10^9 steps is a typo that would end in a MemoryError
        if not 2 <= self.n_steps <= 100_000:
            raise ValueError(f"n_steps: need 2 to 100000, got {self.n_steps}")
        if not 3 <= self.n_phase_points <= 100_000:
            raise ValueError(f"n_phase_points: need 3 to 100000, got {self.n_phase_points}")
        if not 2 <= self.n_kernels <= 10_000:
            raise ValueError(f"n_kernels: need 2 to 10000, got {self.n_kernels}")
        if not 0 < self.max_gp_variance <= 1:
            raise ValueError("max_gp_variance: must be in (0, 1]")


@dataclass(frozen=True)
class PlanResult:
    """One online plan.

    Attributes
    ----------
    times : np.ndarray, shape (K + 1,)
        Sample times from the start of the motion [s].
    positions : np.ndarray, shape (K + 1, N)
        Planned states.
    velocities : np.ndarray, shape (K + 1, N)
        Their velocities [unit/s].
    style : np.ndarray, shape (L,)
        Style vector used.
    gp_variance : float
        Normalized predictive variance in [0, 1] (NaN for non-GP mappings).
    duration_s : float
        Execution time ``tau`` [s].
    plan_time_ms : float
        Wall time of the online computation [ms].
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    style: np.ndarray
    gp_variance: float
    duration_s: float
    plan_time_ms: float


class GeneralizedPrimitive:
    """PDMP + environment-to-style mapping + fixed output grid (thesis Fig. 3.1).

    Parameters
    ----------
    pdmp : PDMP
        The fitted primitive.
    style_mapping : GPRMapping or LinearMapping or LWRMapping
        Fitted mapping from environment parameters (k,) to the style vector (L,).
    env_params_train : np.ndarray, shape (M, k)
        Environment parameters of the demonstrations.
    duration_s : float
        The constant duration [s] when ``duration_mapping`` is None (also the floor's reference:
        a predicted duration is at least a tenth of it).
    n_steps : int
        Samples of a planned trajectory.
    duration_mapping : GPRMapping or LinearMapping or LWRMapping, optional
        Fitted mapping to the duration (1,) [s], or None for a constant duration.

    Raises
    ------
    ValueError
        If ``env_params_train`` is not a finite matrix.
    """

    def __init__(
        self,
        pdmp: PDMP,
        style_mapping: Mapping,
        env_params_train: np.ndarray,
        duration_s: float,
        n_steps: int = 1001,
        duration_mapping: Mapping | None = None,
    ) -> None:
        self.pdmp = pdmp
        self.style_mapping = style_mapping
        self.duration_mapping = duration_mapping
        self.env_params_train = as_matrix(env_params_train, "env_params_train")
        self.duration_s = float(duration_s)
        self.n_steps = int(n_steps)
        self._closed_forms: dict[float, ClosedForm] = {}

    @property
    def n_env_params(self) -> int:
        return int(self.env_params_train.shape[1])

    def closed_form(self, duration_s: float | None = None) -> ClosedForm:
        """The (cached) closed form for a duration.

        Parameters
        ----------
        duration_s : float, optional
            Execution time [s], rounded to 0.1 ms for the cache; None: the constant duration.

        Returns
        -------
        ClosedForm
            Over ``n_steps`` samples from 0 to the duration.
        """
        duration = round(self.duration_s if duration_s is None else float(duration_s), 4)
        if duration not in self._closed_forms:
            if len(self._closed_forms) > 64:
                self._closed_forms.clear()
            self._closed_forms[duration] = ClosedForm(self.pdmp, duration, self.n_steps)
        return self._closed_forms[duration]

    def style_for(self, env_params: np.ndarray) -> Prediction:
        """Style vector and GP variance for one environment (thesis eq. (3.6)).

        Parameters
        ----------
        env_params : np.ndarray, shape (k,)
            Environment parameters ``r``.

        Returns
        -------
        Prediction
            ``mean`` the style vector (L,), ``variance`` a float (None for non-GP mappings).

        Raises
        ------
        ValueError
            If ``env_params`` is not a finite vector of length k.
        """
        env_params = as_vector(env_params, "env_params", self.n_env_params)
        return self.style_mapping.predict(env_params)

    def duration_for(self, env_params: np.ndarray) -> float:
        """Execution time for one environment.

        Parameters
        ----------
        env_params : np.ndarray, shape (k,)
            Environment parameters ``r`` (not checked here).

        Returns
        -------
        float
            The duration mapping's prediction [s], at least a tenth of the constant duration; the
            constant duration without a duration mapping.
        """
        if self.duration_mapping is None:
            return self.duration_s
        predicted = float(self.duration_mapping.predict(env_params).mean[0])
        return max(predicted, 0.1 * self.duration_s)

    def plan(self, env_params: np.ndarray, q0: np.ndarray, goal: np.ndarray) -> PlanResult:
        """Plan for one environment: ``q = Phi s(r) + Psi(q0, g)`` (thesis eq. (3.6) and (4.6)).

        Parameters
        ----------
        env_params : np.ndarray, shape (k,)
            Environment parameters ``r``.
        q0 : np.ndarray, shape (N,)
            Start.
        goal : np.ndarray, shape (N,)
            Goal.

        Returns
        -------
        PlanResult
            The trajectory from ``q0`` at rest, its style, variance and duration.

        Raises
        ------
        ValueError
            If a vector is not finite or has the wrong length.
        """
        started = time.perf_counter()
        prediction = self.style_for(env_params)
        style = np.asarray(prediction.mean, dtype=float)
        closed = self.closed_form(self.duration_for(env_params))
        positions = closed.positions(style, q0, goal)
        velocities = closed.velocities(style, q0, goal)
        elapsed_ms = (time.perf_counter() - started) * 1e3
        variance = float("nan") if prediction.variance is None else float(prediction.variance)
        return PlanResult(
            times=closed.times.copy(),
            positions=positions,
            velocities=velocities,
            style=style,
            gp_variance=variance,
            duration_s=closed.duration_s,
            plan_time_ms=elapsed_ms,
        )


def learn_primitive(
    times: Sequence[np.ndarray],
    positions: Sequence[np.ndarray],
    env_params: np.ndarray,
    n_phase_points: int = 201,
    energy_threshold: float = 0.9,
    n_kernels: int = 50,
    basis_fit: str = "lwr",
    mapping: str = "gpr",
    n_steps: int = 1001,
) -> GeneralizedPrimitive:
    """Fit a PDMP and its mapping to M demonstrations.

    The style mapping is fitted to the PDMP's style matrix; a duration mapping only when the
    demonstrations' durations differ (relative spread > 1e-6), else the median duration is used.

    Parameters
    ----------
    times : sequence of M np.ndarray, each shape (T_m,)
        Sample times of each demonstration [s], strictly increasing.
    positions : sequence of M np.ndarray, each shape (T_m, N)
        The demonstrations.
    env_params : np.ndarray, shape (M, k)
        Environment parameters of each demonstration's environment.
    n_phase_points : int
        ``Lbar`` of the :class:`PDMP`.
    energy_threshold : float
        Share of the singular-value sum kept per state variable, in (0, 1].
    n_kernels : int
        Gaussian kernels per basis function.
    basis_fit : str
        ``"lwr"`` or ``"least_squares"``.
    mapping : str
        ``"gpr"`` (default), ``"linear"`` or ``"lwr"``.
    n_steps : int
        Samples of a planned trajectory.

    Returns
    -------
    GeneralizedPrimitive
        The learned primitive.

    Raises
    ------
    ValueError
        If ``env_params`` does not have one row per demonstration, or as :meth:`PDMP.fit` and
        the mappings' ``fit``.
    """
    env_params = as_matrix(env_params, "env_params")
    if env_params.shape[0] != len(positions):
        raise ValueError(
            f"env_params: {env_params.shape[0]} environments for {len(positions)} demonstrations"
        )
    n_dims = as_matrix(positions[0], "demonstration 0 positions").shape[1] if positions else 0
    pdmp = PDMP(n_dims, n_phase_points, energy_threshold, n_kernels, basis_fit).fit(
        times, positions
    )
    style_mapping = make_mapping(mapping).fit(env_params, pdmp.style_matrix_)
    durations = pdmp.durations_
    duration_mapping = None
    if np.ptp(durations) > 1e-6 * np.max(durations):
        duration_mapping = make_mapping(mapping).fit(env_params, durations[:, None])
    return GeneralizedPrimitive(
        pdmp, style_mapping, env_params, float(np.median(durations)), n_steps, duration_mapping
    )
