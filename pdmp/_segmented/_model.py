"""Seg-PDMP models (thesis 5.4-5.5, eq. 5.1-5.3): one PDMP and its GPRs per phase,
the mission planned phase by phase, and the model file.

Per phase
---------
The segments of each phase ``p`` (thesis 5.4) are expressed in the *phase frame* (a frame
anchored at the segment's first state, see :class:`FrameRule`; the identity by default), and

* a :class:`pdmp._parametric.PDMP` is fitted to them,
* a GPR maps the phase's environment parameters ``r`` (k_p,) to the style vector (L_p,),
* a GPR maps ``r`` to the execution time ``t_p`` (thesis eq. 5.1-5.2),
* a GPR maps ``r`` to the regional goal ``g_p`` (N,), the segment's final state (eq. 5.3),

each ``y_new = mean + K(r_new, R) K(R, R)^-1 (Y - mean)`` (the thesis's eq. 5.2-5.3 print
``K(R, r_new)^-1``; the inverse is of ``K(R, R)``), see :class:`pdmp._mapping.GPRMapping`.
Environment-parameter columns may be declared categorical (``class_columns``: a homotopy
class such as the side a course turns to): the phase's PDMP basis is shared, but each class
gets its own three GPRs over the remaining columns, so no regression blends two classes.

Continuity across a switch
--------------------------
The next phase starts from the previous phase's final state ``(q, qd)`` exactly: the closed form
(:class:`pdmp._rollout.ClosedForm`) is run with ``q_init = q0 = q`` and ``qd_init = qd``. A
demonstration segment that starts moving (velocity ``v0``) would make the target forcing term
(which assumes a start at rest) carry an impulse; instead the free response of the initial
velocity, ``x_k = A^k [0, v0]`` of the discrete system, is subtracted from the segment before the
PDMP is fitted (*velocity compensation*). The trajectory being affine in ``qd_init`` (eq. 4.6), a
rollout with ``qd_init = v0`` gives the demonstrated segment back; with another initial velocity it
blends smoothly from it. The mission is therefore one run of the semi-implicit Euler recursion
whose parameters switch at the phase boundaries: position and velocity are continuous.

Regional goals and via-points
-----------------------------
A phase's target end state is the GPR regional goal ``g_p``, or the via-point given with the
mission for the phase that ends there (the GPR goal is then ignored, thesis 5.5.1); a via-point may
fix only some state variables (a mask). Because the trajectory is affine in the goal ``g``, the
attractor ``g'`` that puts the *last sample* exactly on the target is one division per variable:
``g' = (target - Phi_K s - psi_K,init q_init - psi_K,vel qd_init - psi_K,q0 q0) / psi_K,goal``
(``hit_goal_exactly``; otherwise ``g' = target`` and the DMP's lag leaves about 2.5 % of the
goal offset). The next phase is anchored at the target.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pdmp._checks import as_matrix, as_vector, check_positive
from pdmp._dmp import DMPGains, resample_uniform
from pdmp._files import save_npz_atomically
from pdmp._mapping import GPRMapping
from pdmp._model_io import ModelFileError, arrays_hash, read_checked
from pdmp._parametric import PDMP
from pdmp._rollout import ClosedForm, transition
from pdmp._segmented._decision import PhaseDecider
from pdmp._segmented._frames import FrameRule
from pdmp._segmented._segmentation import PhaseData, Segment, collect_phase_data

__all__ = [
    "SegSettings",
    "PhasePrediction",
    "ClassMappings",
    "PhaseModel",
    "PhaseRequest",
    "PhasePlan",
    "MissionPlan",
    "SegPDMP",
    "velocity_free_response",
    "save_seg_model",
    "load_seg_model",
    "SegModelError",
]

SEG_FORMAT_NAME = "pdmp-seg-model"
SEG_FORMAT_VERSION = 1


class SegModelError(ModelFileError):
    """A seg-PDMP model file that cannot be used (format, version, scenario, config, damage);
    a :class:`pdmp._model_io.ModelFileError`, so callers handle both kinds of model alike."""


# ---------------------------------------------------------------------------------- model
@dataclass(frozen=True)
class SegSettings:
    """Learning and planning settings shared by every phase.

    Attributes
    ----------
    n_phase_points : int
        ``Lbar`` of each phase's PDMP (>= 3; see :class:`pdmp.PDMP`).
    energy_threshold : float
        Share of the singular-value sum kept per state variable, in (0, 1].
    n_kernels : int
        Gaussian kernels per basis function (>= 2).
    basis_fit : str
        ``"lwr"`` or ``"least_squares"``.
    velocity_compensation : bool
        Subtract each segment's initial-velocity free response before fitting (see the module
        docstring); off, a segment that starts moving is fitted as if at rest.
    hit_goal_exactly : bool
        Solve the attractor so that each phase's last sample is on its target.
    min_duration_fraction : float
        In (0, 1]: a predicted ``t_p`` is clipped below at this fraction of the shortest
        demonstrated one.

    Raises
    ------
    ValueError
        If a field is out of its range or ``basis_fit`` is unknown.
    """

    n_phase_points: int = 201
    energy_threshold: float = 0.9
    n_kernels: int = 50
    basis_fit: str = "lwr"
    velocity_compensation: bool = True
    hit_goal_exactly: bool = True
    min_duration_fraction: float = 0.25

    def __post_init__(self) -> None:
        if self.n_phase_points < 3:
            raise ValueError("n_phase_points: must be at least 3")
        if not 0.0 < self.energy_threshold <= 1.0:
            raise ValueError("energy_threshold: must be in (0, 1]")
        if self.n_kernels < 2:
            raise ValueError("n_kernels: must be at least 2")
        if self.basis_fit not in ("lwr", "least_squares"):
            raise ValueError("basis_fit: expected 'lwr' or 'least_squares'")
        if not 0.0 < self.min_duration_fraction <= 1.0:
            raise ValueError("min_duration_fraction: must be in (0, 1]")


def velocity_free_response(duration_s: float, n_samples: int, start_velocity: np.ndarray,
                           gains: DMPGains) -> np.ndarray:
    """Position part of the free response ``x_k = A^k [0, v0]`` on a uniform grid.

    ``A`` is the semi-implicit Euler step of :func:`pdmp.transition` at ``dt = tau /
    (n_samples - 1)``.

    Parameters
    ----------
    duration_s : float
        ``tau`` [s] (> 0); the grid is ``n_samples`` points over ``[0, tau]``.
    n_samples : int
        Grid points (>= 2).
    start_velocity : np.ndarray, shape (N,)
        ``v0`` [unit/s].
    gains : DMPGains
        The phase PDMP's gains.

    Returns
    -------
    np.ndarray, shape (n_samples, N)
        The positions of the free response, zero at k = 0.

    Raises
    ------
    ValueError
        If ``duration_s`` is not > 0 or ``start_velocity`` is not a finite vector.
    """
    check_positive(duration_s, "duration_s")
    start_velocity = as_vector(start_velocity, "start_velocity")
    dt = duration_s / (n_samples - 1)
    matrix, _ = transition(dt, duration_s, gains)
    state = np.array([0.0, 1.0])
    response = np.empty(n_samples)
    for k in range(n_samples):
        response[k] = state[0]
        state = matrix @ state
    return response[:, None] * start_velocity[None, :]


@dataclass(frozen=True)
class PhasePrediction:
    """GPR outputs for one phase in one environment.

    Attributes
    ----------
    style : np.ndarray, shape (L_p,)
        The style vector.
    duration_s : float
        ``t_p`` [s], clipped below at the phase's ``min_duration_s`` (eq. (5.2)).
    goal : np.ndarray, shape (N,)
        The regional goal ``g_p`` in the phase frame (eq. (5.3)).
    variance : float
        The normalized GP variance of the style prediction, in [0, 1].
    """

    style: np.ndarray
    duration_s: float
    goal: np.ndarray
    variance: float


class ClassMappings(NamedTuple):
    """The three GPRs of one class of a phase (from the continuous environment parameters).

    Attributes
    ----------
    style : GPRMapping
        To the style vector (L_p,).
    time : GPRMapping
        To the execution time ``t_p`` (1,) [s].
    goal : GPRMapping
        To the regional goal ``g_p`` (N,), in the phase frame.
    """

    style: GPRMapping
    time: GPRMapping
    goal: GPRMapping


def _class_key(values: np.ndarray) -> tuple[float, ...]:
    return tuple(float(round(v, 9)) for v in values)


class PhaseModel:
    """One phase: its PDMP and the GPRs for style, execution time and regional goal.

    Environment-parameter columns listed in ``class_columns`` are categorical (a homotopy class,
    such as the side a course turns to): the PDMP basis is shared by the whole phase, but each
    class has its own three GPRs over the remaining (continuous) columns, so a regression never
    blends two classes (thesis 3.4: decide the class first, then regress within it).

    Parameters
    ----------
    pdmp : PDMP
        Fitted on the phase's (velocity-compensated) segments, in the phase frame.
    mappings : Mapping of tuple of float to ClassMappings
        Class key (values of the class columns) -> the class's GPRs, each fitted from the
        continuous columns ``r_c`` to the style (L_p,), ``t_p`` (1,) and ``g_p`` (N,).
    env_params_train : np.ndarray, shape (M_p, k_p)
        The demonstrations' environment parameters, all columns.
    class_columns : sequence of int
        Indices of the categorical columns (empty: one class).
    min_duration_s : float
        Lower clip of predicted execution times [s].

    Raises
    ------
    ValueError
        If ``env_params_train`` is not a finite matrix.
    """

    def __init__(self, pdmp: PDMP, mappings: Mapping[tuple[float, ...], ClassMappings],
                 env_params_train: np.ndarray, class_columns: Sequence[int],
                 min_duration_s: float) -> None:
        self.pdmp = pdmp
        self.mappings = dict(mappings)
        self.env_params_train = as_matrix(env_params_train, "env_params_train")
        self.class_columns = tuple(int(c) for c in class_columns)
        self.continuous_columns = tuple(c for c in range(self.env_params_train.shape[1])
                                        if c not in self.class_columns)
        self.min_duration_s = float(min_duration_s)

    @property
    def n_env_params(self) -> int:
        return int(self.env_params_train.shape[1])

    @classmethod
    def fit(cls, data: PhaseData, settings: SegSettings, name: str = "phase",
            class_columns: Sequence[int] = ()) -> PhaseModel:
        """Fit the phase's PDMP (after velocity compensation) and its GPRs per class.

        Parameters
        ----------
        data : PhaseData
            The phase's segments in their phase frames.
        settings : SegSettings
            The learning settings.
        name : str
            The phase's name, for messages.
        class_columns : sequence of int
            Indices of the categorical environment-parameter columns.

        Returns
        -------
        PhaseModel
            The fitted phase.

        Raises
        ------
        ValueError
            With fewer than 2 segments (or fewer than 2 in a class), a class column out of range, no
            continuous column left, a segment that is not finite or of zero duration, or a GPR that
            cannot be fitted.
        """
        count = len(data.positions)
        if count < 2:
            raise ValueError(
                f"phase {name!r}: has {count} demonstration segment(s); a PDMP needs at least 2"
            )
        n_env = data.env_params.shape[1]
        class_columns = tuple(int(c) for c in class_columns)
        if any(not 0 <= c < n_env for c in class_columns):
            raise ValueError(f"class_columns: {list(class_columns)} outside the phase's {n_env} "
                             f"environment parameters")
        continuous = [c for c in range(n_env) if c not in class_columns]
        if not continuous:
            raise ValueError(f"phase {name!r}: needs at least one continuous environment "
                             "parameter besides the class columns")
        n_dims = as_matrix(data.positions[0], f"phase {name!r} segment 0").shape[1]
        pdmp = PDMP(n_dims, settings.n_phase_points, settings.energy_threshold,
                    settings.n_kernels, settings.basis_fit)
        grid_times, grid_positions, durations, goals = [], [], [], []
        for m, (seg_times, seg_positions) in enumerate(zip(data.times, data.positions,
                                                           strict=True)):
            seg_times = as_vector(seg_times, f"phase {name!r} segment {m} times")
            seg_positions = as_matrix(seg_positions, f"phase {name!r} segment {m} positions",
                                      n_cols=n_dims)
            duration = float(seg_times[-1] - seg_times[0])
            check_positive(duration, f"phase {name!r} segment {m} duration")
            resampled = resample_uniform(seg_times, seg_positions, settings.n_phase_points)
            if settings.velocity_compensation:
                resampled = resampled - velocity_free_response(
                    duration, settings.n_phase_points, data.start_velocities[m], pdmp.gains
                )
            grid_times.append(np.linspace(0.0, duration, settings.n_phase_points))
            grid_positions.append(resampled)
            durations.append(duration)
            goals.append(seg_positions[-1])
        pdmp.fit(grid_times, grid_positions)
        env = data.env_params
        durations_column = np.asarray(durations)[:, None]
        goals_matrix = np.vstack(goals)
        keys = [_class_key(row[list(class_columns)]) for row in env]
        mappings = {}
        for key in dict.fromkeys(keys):
            rows = [i for i, k in enumerate(keys) if k == key]
            label = f"phase {name!r}" + (f" class {key}" if class_columns else "")
            if len(rows) < 2:
                raise ValueError(f"{label}: has {len(rows)} demonstration segment; its GPRs "
                                 "need at least 2")
            inputs = env[np.ix_(rows, continuous)]
            try:
                mappings[key] = ClassMappings(
                    GPRMapping().fit(inputs, pdmp.style_matrix_[rows]),
                    GPRMapping().fit(inputs, durations_column[rows]),
                    GPRMapping().fit(inputs, goals_matrix[rows]),
                )
            except ValueError as error:
                raise ValueError(f"{label}: {error}") from None
        return cls(pdmp, mappings, env, class_columns,
                   settings.min_duration_fraction * float(np.min(durations)))

    def mappings_for(self, env_params: np.ndarray) -> tuple[ClassMappings, np.ndarray]:
        """The class's GPRs and the continuous inputs for one environment.

        Parameters
        ----------
        env_params : np.ndarray, shape (k_p,)
            The phase's environment parameters.

        Returns
        -------
        mappings : ClassMappings
            The GPRs of the class the class columns name.
        inputs : np.ndarray, shape (k_p - len(class_columns),)
            The continuous columns.

        Raises
        ------
        ValueError
            If ``env_params`` is not a finite vector of length k_p or its class was never
            demonstrated for this phase.
        """
        env_params = as_vector(env_params, "env_params", self.n_env_params)
        key = _class_key(env_params[list(self.class_columns)])
        if key not in self.mappings:
            raise ValueError(
                f"env_params: class {key} (columns {list(self.class_columns)}) was never "
                f"demonstrated for this phase; known classes {sorted(self.mappings)}"
            )
        return self.mappings[key], env_params[list(self.continuous_columns)]

    def predict(self, env_params: np.ndarray) -> PhasePrediction:
        """Style, ``t_p`` (eq. (5.2)) and ``g_p`` (eq. (5.3)) for one environment.

        Parameters
        ----------
        env_params : np.ndarray, shape (k_p,)
            The phase's environment parameters.

        Returns
        -------
        PhasePrediction
            The GPR outputs, ``t_p`` clipped below at ``min_duration_s``.

        Raises
        ------
        ValueError
            As :meth:`mappings_for`.
        """
        mappings, inputs = self.mappings_for(env_params)
        style = mappings.style.predict(inputs)
        duration = float(mappings.time.predict_mean(inputs)[0])
        goal = mappings.goal.predict_mean(inputs)
        return PhasePrediction(np.asarray(style.mean, dtype=float),
                               max(duration, self.min_duration_s), goal, float(style.variance))

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The phase as named arrays (for the model file).

        Returns
        -------
        dict of str to np.ndarray
            ``pdmp.*`` (:meth:`PDMP.to_arrays`), ``class_keys``, ``class_columns``,
            ``class<j>.{style,time,goal}_map.*`` (:meth:`GPRMapping.to_arrays`),
            ``env_params_train`` and ``min_duration_s``.
        """
        arrays = {f"pdmp.{k}": v for k, v in self.pdmp.to_arrays().items()}
        keys = list(self.mappings)
        arrays["class_keys"] = np.array(keys, dtype=float).reshape(len(keys), -1)
        arrays["class_columns"] = np.array(self.class_columns, dtype=np.int64)
        for j, key in enumerate(keys):
            for prefix, mapping in zip(("style_map", "time_map", "goal_map"), self.mappings[key],
                                       strict=True):
                arrays.update({f"class{j}.{prefix}.{k}": v for k, v in mapping.to_arrays().items()})
        arrays["env_params_train"] = self.env_params_train
        arrays["min_duration_s"] = np.array([self.min_duration_s])
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> PhaseModel:
        """Inverse of :meth:`to_arrays`.

        Parameters
        ----------
        arrays : dict of str to np.ndarray
            What :meth:`to_arrays` wrote.

        Returns
        -------
        PhaseModel
            The fitted phase.

        Raises
        ------
        ValueError
            If the style mappings' outputs do not match the PDMP's style length, or as
            :meth:`PDMP.from_arrays` and :meth:`GPRMapping.from_arrays`.
        """
        def part(prefix: str) -> dict[str, np.ndarray]:
            return {k[len(prefix) + 1:]: v for k, v in arrays.items()
                    if k.startswith(prefix + ".")}

        pdmp = PDMP.from_arrays(part("pdmp"))
        mappings = {}
        for j, row in enumerate(np.asarray(arrays["class_keys"], dtype=float)):
            maps = ClassMappings(*(GPRMapping.from_arrays(part(f"class{j}.{prefix}"))
                                   for prefix in ("style_map", "time_map", "goal_map")))
            if maps.style.alpha_.shape[1] != pdmp.n_styles:
                raise ValueError("style mapping outputs do not match the PDMP's style length")
            mappings[_class_key(row)] = maps
        return cls(pdmp, mappings, arrays["env_params_train"],
                   [int(c) for c in arrays["class_columns"]],
                   float(arrays["min_duration_s"][0]))


@dataclass(frozen=True)
class PhaseRequest:
    """One step of a mission.

    Attributes
    ----------
    env_params : np.ndarray, shape (k_p,)
        Environment parameters of this phase.
    phase : str or None
        The phase name, or None to decide it online.
    decision_features : np.ndarray, shape (k_d,), or None
        Features for the centroid decision (when ``phase`` is None).
    goal : np.ndarray, shape (N,), or None
        World-frame target end state overriding the GPR regional goal (a via-point or the
        mission goal).
    goal_mask : np.ndarray of bool, shape (N,), or None
        Which entries of ``goal`` apply (default: all).
    """

    env_params: np.ndarray
    phase: str | None = None
    decision_features: np.ndarray | None = None
    goal: np.ndarray | None = None
    goal_mask: np.ndarray | None = None


@dataclass(frozen=True)
class PhasePlan:
    """One planned phase of a mission (world frame).

    Attributes
    ----------
    phase : str
        Its name.
    start_index, end_index : int
        Its first and last sample in the mission arrays.
    duration_s : float
        ``t_p`` used [s].
    target : np.ndarray, shape (N,)
        World-frame end state aimed at (GPR regional goal or override).
    used_override : bool
        Whether the target came from the request (via-point or mission goal).
    style : np.ndarray, shape (L_p,)
        The style vector used.
    gp_variance : float
        Normalized GP variance of the style prediction.
    plan_time_ms, decision_time_ms : float
        Wall time of the phase's plan and of its decision [ms].
    """

    phase: str
    start_index: int
    end_index: int
    duration_s: float
    target: np.ndarray
    used_override: bool
    style: np.ndarray
    gp_variance: float
    plan_time_ms: float
    decision_time_ms: float


@dataclass(frozen=True)
class MissionPlan:
    """A whole mission on one uniform time grid (world frame).

    Attributes
    ----------
    times : np.ndarray, shape (T,)
        Seconds from the mission start.
    positions : np.ndarray, shape (T, N)
        The planned states.
    velocities : np.ndarray, shape (T, N)
        Their velocities [unit/s].
    phases : list of PhasePlan
        The planned phases in order.
    plan_time_ms : float
        Wall time of the whole plan, decisions included [ms].
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    phases: list[PhasePlan]
    plan_time_ms: float

    @property
    def switch_indices(self) -> list[int]:
        """Sample index of every phase switch (the last sample of each phase but the last)."""
        return [p.end_index for p in self.phases[:-1]]

    @property
    def phase_names(self) -> list[str]:
        return [p.phase for p in self.phases]

    def phase_column(self) -> np.ndarray:
        """Index of the phase each sample belongs to (a switch sample ends its phase).

        Returns
        -------
        np.ndarray, shape (T,)
            The phase index of each sample, as floats.
        """
        column = np.zeros(len(self.times))
        for i, item in enumerate(self.phases):
            column[item.start_index + (1 if i else 0):item.end_index + 1] = i
        return column


class SegPDMP:
    """Seg-PDMP: one :class:`PhaseModel` per phase plus the phase decision.

    Parameters
    ----------
    phases : Mapping of str to PhaseModel
        Phase name -> fitted model (at least one, all with the same N).
    decider : PhaseDecider
        The (fitted) phase decision.
    frame_rule : FrameRule
        The phase frames the models were learned in.
    settings : SegSettings
        The settings they were learned with.

    Raises
    ------
    ValueError
        If there is no phase or the phases' state dimensions differ.
    """

    def __init__(self, phases: Mapping[str, PhaseModel], decider: PhaseDecider,
                 frame_rule: FrameRule, settings: SegSettings) -> None:
        if not phases:
            raise ValueError("phases: a seg-PDMP needs at least one phase")
        dims = {model.pdmp.n_dims for model in phases.values()}
        if len(dims) != 1:
            raise ValueError(f"phases: different state dimensions {sorted(dims)}")
        self.phases = dict(phases)
        self.decider = decider
        self.frame_rule = frame_rule
        self.settings = settings
        self.n_dims = dims.pop()

    @classmethod
    def fit(
        cls,
        segments: Sequence[Sequence[Segment]],
        env_params: Sequence[Sequence[np.ndarray]],
        settings: SegSettings | None = None,
        frame_rule: FrameRule | None = None,
        decider: PhaseDecider | None = None,
        decision_features: Sequence[Sequence[np.ndarray]] | None = None,
        class_columns: Sequence[int] = (),
    ) -> SegPDMP:
        """Learn every phase from segmented demonstrations.

        Parameters
        ----------
        segments : sequence of sequence of Segment
            Per demonstration, its segments.
        env_params : sequence of sequence of np.ndarray, each shape (k_p,)
            Per demonstration, one vector per segment.
        settings : SegSettings, optional
            Learning settings (default ``SegSettings()``).
        frame_rule : FrameRule, optional
            Phase frames (default: world).
        decider : PhaseDecider, optional
            The (unfitted) phase decision (default: the mission names the phases).
        decision_features : sequence of sequence of np.ndarray, each shape (k_d,), optional
            Per demonstration, one vector per segment (centroid mode).
        class_columns : sequence of int
            Categorical environment-parameter columns of every phase (see :class:`PhaseModel`).

        Returns
        -------
        SegPDMP
            The fitted model.

        Raises
        ------
        ValueError
            With no demonstration, or as :func:`collect_phase_data`, :meth:`PhaseModel.fit` and
            :meth:`PhaseDecider.fit`.
        """
        settings = settings or SegSettings()
        frame_rule = frame_rule or FrameRule()
        decider = decider or PhaseDecider("named")
        if not segments:
            raise ValueError("segments: no demonstrations")
        data = collect_phase_data(segments, env_params, frame_rule, decision_features)
        models = {name: PhaseModel.fit(d, settings, name, class_columns)
                  for name, d in data.items()}
        decider.fit(segments, data)
        return cls(models, decider, frame_rule, settings)

    def summary(self) -> dict[str, Any]:
        """Per phase: demonstrations, styles per variable, classes; and the decision mode.

        Returns
        -------
        dict of str to Any
            ``phases`` (name -> ``demos``, ``styles_per_dim``, ``classes``), ``phase_decision``
            (the decider's mode) and ``frame`` (the frame rule's kind).
        """
        return {
            "phases": {name: {"demos": model.pdmp.n_demos,
                              "styles_per_dim": list(model.pdmp.styles_per_dim_),
                              "classes": len(model.mappings)}
                       for name, model in self.phases.items()},
            "phase_decision": self.decider.mode,
            "frame": self.frame_rule.kind,
        }

    # ------------------------------------------------------------------ online
    def _phase_model(self, phase: str) -> PhaseModel:
        if phase not in self.phases:
            raise ValueError(
                f"phase: unknown {phase!r}; this seg-PDMP knows {', '.join(self.phases)}"
            )
        return self.phases[phase]

    def plan_phase(
        self,
        phase: str,
        env_params: np.ndarray,
        q_init: np.ndarray,
        qd_init: np.ndarray,
        dt_s: float,
        target: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, PhasePrediction, np.ndarray]:
        """Plan one phase in its phase frame.

        Parameters
        ----------
        phase : str
            Its name.
        env_params : np.ndarray, shape (k_p,)
            The phase's environment parameters.
        q_init : np.ndarray, shape (N,)
            Initial position in the phase frame (also the primitive's ``q0``).
        qd_init : np.ndarray, shape (N,)
            Initial velocity in the phase frame [unit/s].
        dt_s : float
            Sample period [s] (> 0); the phase has ``round(t_p / dt_s) + 1`` samples (at least 3).
        target : np.ndarray, shape (N,), optional
            End state in the phase frame; default the GPR regional goal ``g_p``.

        Returns
        -------
        positions : np.ndarray, shape (K + 1, N)
            In the phase frame.
        velocities : np.ndarray, shape (K + 1, N)
            In the phase frame [unit/s].
        prediction : PhasePrediction
            The GPR outputs.
        target : np.ndarray, shape (N,)
            The end state aimed at.

        Raises
        ------
        ValueError
            If ``phase`` is unknown, ``dt_s`` is not > 0, or a vector is not finite or has the
            wrong length (or as :meth:`PhaseModel.predict`).
        """
        model = self._phase_model(phase)
        return self._rollout(model, model.predict(env_params), q_init, qd_init, dt_s, target)

    def _rollout(
        self,
        model: PhaseModel,
        prediction: PhasePrediction,
        q_init: np.ndarray,
        qd_init: np.ndarray,
        dt_s: float,
        target: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, PhasePrediction, np.ndarray]:
        """:meth:`plan_phase` after the GPR prediction."""
        q_init = as_vector(q_init, "q_init", self.n_dims)
        qd_init = as_vector(qd_init, "qd_init", self.n_dims)
        check_positive(dt_s, "dt_s")
        target = prediction.goal if target is None else as_vector(target, "target", self.n_dims)
        n_steps = max(int(round(prediction.duration_s / dt_s)) + 1, 3)
        closed = ClosedForm(model.pdmp, prediction.duration_s, n_steps,
                            end_time_s=(n_steps - 1) * dt_s)
        attractor = target
        if self.settings.hit_goal_exactly:
            psi_end = closed.psi_positions[-1]  # coefficients of [q_init, qd_init, q0, goal]
            forced_end = closed.phi_positions_2d[-self.n_dims:] @ prediction.style
            attractor = (target - forced_end - (psi_end[0] + psi_end[2]) * q_init
                         - psi_end[1] * qd_init) / psi_end[3]
        positions = closed.positions(prediction.style, q_init, attractor, q_init, qd_init)
        velocities = closed.velocities(prediction.style, q_init, attractor, q_init, qd_init)
        return positions, velocities, prediction, target

    def plan_mission(
        self,
        requests: Sequence[PhaseRequest],
        q_init: np.ndarray,
        qd_init: np.ndarray | None = None,
        anchor: np.ndarray | None = None,
        dt_s: float = 0.02,
    ) -> MissionPlan:
        """Plan a sequence of phases, each from the previous one's final state.

        Parameters
        ----------
        requests : sequence of PhaseRequest
            The mission's steps (a phase may repeat; any order).
        q_init : np.ndarray, shape (N,)
            World-frame initial position.
        qd_init : np.ndarray, shape (N,), optional
            World-frame initial velocity [unit/s] (default: rest).
        anchor : np.ndarray, shape (N,), optional
            World state the first phase frame is anchored at (default ``q_init``; a start offset is
            an anchor on the nominal start and ``q_init`` beside it).
        dt_s : float
            Sample period of the whole mission [s] (> 0).

        Returns
        -------
        MissionPlan
            On a uniform grid; consecutive phases share their switch sample.

        Raises
        ------
        ValueError
            If ``dt_s`` is not > 0, ``requests`` is empty, a vector is not finite or has the wrong
            length, or a request fails (the message names ``requests[i]``: an unknown or undecidable
            phase, a bad goal mask, or as :meth:`plan_phase`).
        """
        started = time.perf_counter()
        check_positive(dt_s, "dt_s")
        if not requests:
            raise ValueError("requests: a mission needs at least one phase")
        state_q = as_vector(q_init, "q_init", self.n_dims)
        state_qd = (np.zeros(self.n_dims) if qd_init is None
                    else as_vector(qd_init, "qd_init", self.n_dims))
        anchor = state_q if anchor is None else as_vector(anchor, "anchor", self.n_dims)
        pieces_q, pieces_v, phases = [], [], []
        n_samples, previous = 0, None
        for i, request in enumerate(requests):
            decided = time.perf_counter()
            try:
                if request.phase is None:
                    phase = self.decider.decide(previous, request.decision_features)
                else:
                    phase = request.phase
                    self._phase_model(phase)
            except ValueError as error:
                raise ValueError(f"requests[{i}]: {error}") from None
            decision_ms = (time.perf_counter() - decided) * 1e3
            planned = time.perf_counter()
            model = self.phases[phase]
            try:
                prediction = model.predict(request.env_params)
            except ValueError as error:
                raise ValueError(f"requests[{i}] (phase {phase!r}): {error}") from None
            frame = self.frame_rule.at(anchor)
            target_local = None
            if request.goal is not None:
                goal = as_vector(request.goal, f"requests[{i}].goal", self.n_dims)
                mask = (np.ones(self.n_dims, dtype=bool) if request.goal_mask is None
                        else np.asarray(request.goal_mask, dtype=bool))
                if mask.shape != (self.n_dims,):
                    raise ValueError(f"requests[{i}].goal_mask: expected {self.n_dims} flags")
                target_world = frame.positions_to_world(prediction.goal[None])[0]
                target_world[mask] = goal[mask]
                target_local = frame.positions_to_local(target_world[None])[0]
            local_q = frame.positions_to_local(state_q[None])[0]
            local_qd = frame.velocities_to_local(state_qd[None])[0]
            try:
                positions, velocities, prediction, target = self._rollout(
                    model, prediction, local_q, local_qd, dt_s, target_local
                )
            except ValueError as error:
                raise ValueError(f"requests[{i}] (phase {phase!r}): {error}") from None
            world_q = frame.positions_to_world(positions)
            world_v = frame.velocities_to_world(velocities)
            target_world = frame.positions_to_world(target[None])[0]
            skip = 0 if i == 0 else 1  # the switch sample is the previous phase's last one
            pieces_q.append(world_q[skip:])
            pieces_v.append(world_v[skip:])
            start_index = 0 if i == 0 else n_samples - 1
            n_samples += len(world_q) - skip
            phases.append(PhasePlan(
                phase=phase, start_index=start_index, end_index=n_samples - 1,
                duration_s=prediction.duration_s, target=target_world,
                used_override=request.goal is not None, style=prediction.style,
                gp_variance=prediction.variance,
                plan_time_ms=(time.perf_counter() - planned) * 1e3, decision_time_ms=decision_ms,
            ))
            state_q, state_qd = world_q[-1], world_v[-1]
            anchor = target_world
            previous = phase
        positions = np.vstack(pieces_q)
        velocities = np.vstack(pieces_v)
        times = np.arange(len(positions)) * dt_s
        return MissionPlan(times, positions, velocities, phases,
                           (time.perf_counter() - started) * 1e3)

    # ------------------------------------------------------------------ persistence
    def to_arrays(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The whole model as a JSON-able description and named arrays.

        Returns
        -------
        description : dict of str to Any
            ``phases`` (names in order), ``decider`` (:meth:`PhaseDecider.to_json`),
            ``frame_rule`` and ``settings`` (their fields).
        arrays : dict of str to np.ndarray
            ``phase<i>.*`` (:meth:`PhaseModel.to_arrays`) and ``decider.*`` (the centroids).
        """
        arrays: dict[str, np.ndarray] = {}
        names = list(self.phases)
        for i, name in enumerate(names):
            for key, value in self.phases[name].to_arrays().items():
                arrays[f"phase{i}.{key}"] = value
        for key, value in self.decider.centroid_arrays().items():
            arrays[f"decider.{key}"] = value
        description = {
            "phases": names,
            "decider": self.decider.to_json(),
            "frame_rule": {"kind": self.frame_rule.kind, "x_index": self.frame_rule.x_index,
                           "y_index": self.frame_rule.y_index,
                           "heading_index": self.frame_rule.heading_index,
                           "xy_pairs": [list(pair) for pair in self.frame_rule.xy_pairs]},
            "settings": {f: getattr(self.settings, f) for f in SegSettings.__dataclass_fields__},
        }
        return description, arrays

    @classmethod
    def from_arrays(cls, description: dict[str, Any], arrays: dict[str, np.ndarray]) -> SegPDMP:
        """Inverse of :meth:`to_arrays`.

        Parameters
        ----------
        description : dict of str to Any
            The description :meth:`to_arrays` wrote.
        arrays : dict of str to np.ndarray
            The arrays it wrote.

        Returns
        -------
        SegPDMP
            The fitted model.

        Raises
        ------
        ValueError
            As :meth:`PhaseModel.from_arrays` and the settings' classes (a ``KeyError`` or
            ``TypeError`` for a missing or unknown field).
        """
        phases = {}
        for i, name in enumerate(description["phases"]):
            prefix = f"phase{i}."
            phases[name] = PhaseModel.from_arrays(
                {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
            )
        decider_arrays = {k[len("decider."):]: v for k, v in arrays.items()
                          if k.startswith("decider.")}
        decider = PhaseDecider.from_json(description["decider"], decider_arrays)
        return cls(phases, decider, FrameRule(**description["frame_rule"]),
                   SegSettings(**description["settings"]))


# ---------------------------------------------------------------------------------- files
def save_seg_model(path: str | Path, model: SegPDMP, scenario: str, config_hash: str,
                   extra: dict[str, Any] | None = None) -> Path:
    """Write a seg-PDMP to an ``.npz`` (arrays + JSON ``meta``) atomically.

    Parameters
    ----------
    path : str or Path
        The file to write.
    model : SegPDMP
        The fitted model.
    scenario : str
        The scenario's name, checked on load.
    config_hash : str
        Hash of the configuration the model was learned from (:func:`pdmp.config_hash`),
        checked on load.
    extra : dict of str to Any, optional
        More JSON-able metadata, kept under ``meta["extra"]``.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    description, arrays = model.to_arrays()
    meta = {
        "format": SEG_FORMAT_NAME,
        "format_version": SEG_FORMAT_VERSION,
        "scenario": scenario,
        "config_hash": config_hash,
        "model": description,
        "arrays_sha256": arrays_hash(arrays),
        "extra": extra or {},
    }
    arrays = dict(arrays)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    return save_npz_atomically(path, arrays)


def load_seg_model(path: str | Path, scenario: str | None = None,
                   config_hash: str | None = None) -> tuple[SegPDMP, dict[str, Any]]:
    """Read a seg-PDMP model file; checks format, version, checksum, scenario and config.

    Parameters
    ----------
    path : str or Path
        The model file.
    scenario : str, optional
        The scenario it must have been learned for (None: any).
    config_hash : str, optional
        The configuration hash it must carry (None: any).

    Returns
    -------
    model : SegPDMP
        The model.
    meta : dict of str to Any
        The file's metadata (``format``, ``format_version``, ``scenario``, ``config_hash``,
        ``model``, ``arrays_sha256``, ``extra``).

    Raises
    ------
    SegModelError
        If the file is missing, damaged, of another format or version, for another scenario or
        configuration, or incomplete.
    """
    path = Path(path)
    meta, arrays = read_checked(path, SEG_FORMAT_NAME, SEG_FORMAT_VERSION, scenario, config_hash,
                                error=SegModelError)
    try:
        model = SegPDMP.from_arrays(meta["model"], arrays)
    except (KeyError, ValueError, IndexError, TypeError) as error:
        raise SegModelError(f"{path}: incomplete seg-PDMP model ({error})") from None
    return model, meta
