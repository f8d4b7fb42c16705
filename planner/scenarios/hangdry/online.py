"""The online hang-dry planner: phase decisions from the situation, one learned phase at a time.

Each step of a mission (thesis 5.3, 6.2.2):

1. **decide** the next phase by the nearest centroid of the situation features of the current
   state (:func:`~planner.scenarios.hangdry.features.situation`): what lies ahead, never a label;
2. **aim** it at its via-point (:class:`~planner.scenarios.hangdry.layout.Layout`): the stance at
   the pile, the exit, beside the next obstacle, past it, across the hanger's bar, lowered;
3. **plan** it with the phase's PDMP: the GPRs give the style ``s`` and the time ``t_p`` from
   the phase's environment parameters, the attractor is solved so the last sample lies on the
   via-point, and the closed form ``q = Phi s + Psi (q_init, qd_init, q0, g')`` (computed once per
   phase for ``n_p`` samples of normalized time; positions do not depend on ``t_p``, velocities
   scale by ``1 / t_p``) gives the phase in the team's translation frame. An obstacle is planned
   on both sides (a few mat-vecs each) and the shorter motion that the collision model accepts is
   kept (``seg-pdmp``, or ``seg-pdmp-other-side`` when the nearer side's class was rejected);
4. **check** it with the exact collision and cloth model; a phase that fails is re-planned by the
   demonstration optimizer from where the team stands (``optimizer``: a search, counted apart).

The mission ends when the hang has put the cloth on the hanger. Continuity: every phase starts
from the previous one's last position and velocity.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from scipy.linalg import solve_triangular

from pdmp._rollout import ClosedForm
from pdmp._segmented import PhaseModel, SegPDMP
from planner.scenarios.hangdry.environment import HangDryEnv
from planner.scenarios.hangdry.features import (
    next_obstacle,
    phase_parameters,
    situation,
    team_centre,
)
from planner.scenarios.hangdry.geometry import Clearances, CollisionModel
from planner.scenarios.hangdry.layout import Layout
from planner.scenarios.hangdry.settings import PHASES

__all__ = ["METHODS", "PhasePlanned", "MissionResult", "HangDryPlanner", "cloth_on_hanger"]

#: how a phase was planned: learned (its class first, or the other class), or searched
METHODS = ("seg-pdmp", "seg-pdmp-other-side", "optimizer")
_XY = np.array([0, 1, 7, 8])


@dataclass(frozen=True)
class PhasePlanned:
    """One planned phase of a mission.

    Attributes
    ----------
    phase : its name; ``side`` the avoidance side (+1 left, -1 right, 0 none).
    times : (n,) seconds from the mission start; ``positions``, ``velocities`` (n, 14).
    target : (14,) the via-point it ends on.
    method : one of :data:`METHODS`.
    gp_variance : normalized GP variance of the style prediction (0 at a demonstration).
    clearance : its :class:`Clearances`.
    decision_ms : wall time of the phase decision.
    plan_ms : of the learned reproduction, every class tried: the GPRs (style, time) and the
        closed form's positions and end state (thesis Table 6.2's online time); the velocity
        profile for the agents is computed after, untimed.
    check_ms : of the collision and cloth checks; ``search_ms`` of an optimizer fallback;
        ``aim_ms`` of the via-points and environment parameters (inverse kinematics).
    """

    phase: str
    side: float
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    target: np.ndarray
    method: str
    gp_variance: float
    clearance: Clearances
    decision_ms: float
    plan_ms: float
    check_ms: float
    search_ms: float = 0.0
    aim_ms: float = 0.0


@dataclass
class MissionResult:
    """A whole mission: its phases in order, and whether it ended with the cloth hung."""

    phases: list[PhasePlanned] = field(default_factory=list)
    completed: bool = False
    reason: str = ""

    @property
    def sequence(self) -> list[str]:
        return [p.phase for p in self.phases]

    @property
    def times(self) -> np.ndarray:
        return np.concatenate([p.times if i == 0 else p.times[1:]
                               for i, p in enumerate(self.phases)])

    @property
    def positions(self) -> np.ndarray:
        return np.vstack([p.positions if i == 0 else p.positions[1:]
                          for i, p in enumerate(self.phases)])

    @property
    def velocities(self) -> np.ndarray:
        return np.vstack([p.velocities if i == 0 else p.velocities[1:]
                          for i, p in enumerate(self.phases)])

    @property
    def phase_index(self) -> np.ndarray:
        """(T,) index into :data:`PHASES` of each sample's phase (a switch sample ends its
        phase)."""
        return np.concatenate([np.full(len(p.times) - (1 if i else 0), PHASES.index(p.phase))
                               for i, p in enumerate(self.phases)])

    @property
    def plan_time_ms(self) -> float:
        return float(sum(p.decision_ms + p.plan_ms for p in self.phases))


def cloth_on_hanger(layout: Layout, env: HangDryEnv, q: np.ndarray) -> bool:
    """Whether the cloth hangs on the bar at state ``q`` (14,): both grippers below the bar's top
    on opposite sides of it, the chord's crossing on the bar's length less half the cloth's
    width, and the cloth long enough to go over the bar (``|E_1 - b| + |b - E_2| <= L``)."""
    from planner.scenarios.hangdry.body import end_effectors

    first, second = end_effectors(q, layout.body)
    hanger = layout.hanger(env)
    x_h = hanger.bar[0, 0]
    if (first[0] - x_h) * (second[0] - x_h) >= 0.0:
        return False
    if max(first[2], second[2]) >= hanger.top_m:
        return False
    s = (x_h - first[0]) / (second[0] - first[0])
    crossing = first + s * (second - first)
    half = 0.5 * layout.config.world.hanger_bar_length_m - 0.5 * layout.cloth.width_m
    if abs(crossing[1] - env.hanger_center[1]) > half:
        return False
    peak = np.array([x_h, crossing[1], hanger.top_m])
    return bool(np.linalg.norm(first - peak) + np.linalg.norm(second - peak)
                <= layout.held_length_m)


class _ClassGP:
    """One class's style and time GPRs of a phase, flattened for the one-environment path.

    Both regress on the same normalized training inputs ``R`` (M, k); with ``d = R - r`` and the
    fitted length scales ``l``: ``k_m = exp(-sum_n d_mn^2 / (2 l_n^2))``, ``s = mean_s + k_s
    alpha_s``, ``t = mean_t + k_t alpha_t``; the style's normalized variance ``1 - |C^-1 k_s|^2``
    uses the inverse Cholesky factor ``C^-1`` computed once (M <= 20).
    """

    def __init__(self, mappings: Any) -> None:
        style, duration = mappings.style, mappings.time
        if not (np.allclose(style.train_inputs_, duration.train_inputs_)
                and np.allclose(style.input_norm_.mean, duration.input_norm_.mean)):
            raise ValueError("the style and time GPRs of a class must share their inputs")
        if any(np.any(getattr(mapping, "trend_", 0.0)) for mapping in (style, duration)):
            raise ValueError("this path has the constant-mean GPR only (no linear trend)")
        self.mean, self.scale = style.input_norm_.mean, style.input_norm_.scale
        self.train = style.train_inputs_
        self.style_weights = 0.5 / style.lengthscales_**2
        self.time_weights = 0.5 / duration.lengthscales_**2
        self.style_mean, self.style_alpha = style.output_mean_, style.alpha_
        self.inverse_factor = solve_triangular(style.cholesky_, np.eye(len(style.cholesky_)),
                                               lower=True)
        self.time_offset = float(duration.output_mean_[0])
        self.time_alpha = np.ascontiguousarray(duration.alpha_[:, 0])

    def predict(self, inputs: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Style (L,), phase time [s] and normalized GP variance for continuous inputs (k,)."""
        diff = self.train - (inputs - self.mean) / self.scale
        squared = diff * diff
        cross = np.exp(-(squared @ self.style_weights))
        half = self.inverse_factor @ cross
        duration = self.time_offset + float(np.exp(-(squared @ self.time_weights))
                                            @ self.time_alpha)
        return (self.style_mean + cross @ self.style_alpha, duration,
                min(max(1.0 - float(half @ half), 0.0), 1.0))


class _Rollout(NamedTuple):
    """One learned phase plan: positions (n, 14), end velocity (14,), style (L,), the closed
    form's inputs (4, 14) ``[q_init, qd_init tau, q0, g']`` (local frame), ``t_p`` [s] and the GP
    variance."""

    positions: np.ndarray
    end_velocity: np.ndarray
    style: np.ndarray
    inputs: np.ndarray
    duration: float
    variance: float


class _PhaseRollout:
    """One phase's closed form on ``n`` samples of normalized time, computed once, and its
    classes' GPRs (:class:`_ClassGP`)."""

    def __init__(self, model: PhaseModel, n_samples: int) -> None:
        if model.class_columns != (0,):
            raise ValueError("hang-dry phases keep their class in environment parameter 0")
        self.model = model
        closed = ClosedForm(model.pdmp, 1.0, n_samples)
        self.n_samples = n_samples
        self.n_dims = model.pdmp.n_dims
        self.phi_q = closed.phi_positions_2d
        self.phi_q_end = np.ascontiguousarray(closed.phi_positions_2d[-self.n_dims:])
        self.phi_v = closed.phi_velocities_2d
        self.phi_v_end = np.ascontiguousarray(closed.phi_velocities_2d[-self.n_dims:])
        self.psi_q = closed.psi_positions  # (n, 4): [q_init, qd_init, q0, goal]
        self.psi_v = closed.psi_velocities
        self.psi_v_end = np.ascontiguousarray(closed.psi_velocities[-1])
        # the last sample's coefficients of [q_init + q0, qd_init, goal]: the attractor g' that
        # puts it on the target (q_init = q0 here)
        self._start_gain = float(closed.psi_positions[-1, 0] + closed.psi_positions[-1, 2])
        self._rate_gain = float(closed.psi_positions[-1, 1])
        self._goal_gain = float(closed.psi_positions[-1, 3])
        self._unit_x = np.zeros(self.n_dims)
        self._unit_x[[0, 7]] = 1.0  # the two bases' x: the translation frame moves them
        self._unit_y = np.zeros(self.n_dims)
        self._unit_y[[1, 8]] = 1.0
        self.fraction = np.linspace(0.0, 1.0, n_samples)
        self.classes = {key[0]: _ClassGP(maps) for key, maps in model.mappings.items()}
        self.min_duration_s = model.min_duration_s

    def plan(self, env_params: np.ndarray, q_init: np.ndarray, qd_init: np.ndarray,
             target: np.ndarray) -> _Rollout:
        """The phase from ``(q_init, qd_init)`` (14,) to ``target`` (14,), in W: positions
        (n, 14), the last velocity (14,), the style (L,), the time ``t_p`` and the GP variance;
        the team's translation frame is anchored at ``q_init`` (its base origins' centroid)."""
        key = float(round(env_params[0], 9))
        gp = self.classes.get(key)
        if gp is None:
            raise ValueError(f"env_params: class {key} was never demonstrated for this phase")
        style, duration, variance = gp.predict(env_params[1:])
        duration = max(duration, self.min_duration_s)
        shift = (0.5 * (q_init[0] + q_init[7])) * self._unit_x + (
            0.5 * (q_init[1] + q_init[8])) * self._unit_y
        start = q_init - shift
        rate = qd_init * duration  # per unit of normalized time
        attractor = (target - shift - self.phi_q_end @ style - self._start_gain * start
                     - self._rate_gain * rate) / self._goal_gain
        inputs = np.array((start, rate, start, attractor))
        positions = (self.phi_q @ style).reshape(self.n_samples, self.n_dims)
        positions += self.psi_q @ inputs
        positions += shift
        end_velocity = (self.phi_v_end @ style + self.psi_v_end @ inputs) / duration
        return _Rollout(positions, end_velocity, style, inputs, duration, variance)

    def velocities(self, rollout: _Rollout) -> np.ndarray:
        """The whole velocity profile (n, 14) of a :meth:`plan` result (for the agents'
        feed-forward; the mission itself goes on from ``end_velocity``)."""
        return ((self.phi_v @ rollout.style).reshape(self.n_samples, self.n_dims)
                + self.psi_v @ rollout.inputs) / rollout.duration


class HangDryPlanner:
    """Plans hang-dry missions with a learned seg-PDMP (see the module docstring).

    Parameters
    ----------
    seg : the learned seg-PDMP (six phases, centroid decision).
    layout : the scenario's layout.
    fallback : re-plan a rejected phase with the optimizer (else the mission fails there).
    """

    def __init__(self, seg: SegPDMP, layout: Layout, fallback: bool = True) -> None:
        self.seg = seg
        self.layout = layout
        self.config = layout.config
        self.fallback = fallback
        samples = self.config.seg.phase_samples
        self.rollouts = {name: _PhaseRollout(seg.phases[name], samples[PHASES.index(name)])
                         for name in PHASES}

    # ------------------------------------------------------------ one phase
    def target(self, env: HangDryEnv, phase: str, q: np.ndarray, side: float) -> np.ndarray:
        """The via-point (14,) ``phase`` ends on when started at ``q``."""
        lay = self.layout
        if phase == "approach":
            return lay.stance(env)
        if phase == "grasp":
            return lay.exit(env)
        if phase in ("avoid", "pass"):
            box = next_obstacle(env, q)
            if box is None:
                raise ValueError(f"{phase}: decided with no obstacle ahead")
            return lay.beside(box, side) if phase == "avoid" else lay.past(env, box)
        if phase == "stretch":
            return lay.stretch(env)
        return lay.hang(env)

    def _accepted(self, clearance: Clearances) -> bool:
        v = self.config.validation
        return (clearance.min_clearance_m >= v.min_clearance_m
                and clearance.max_stretch_m <= v.stretch_tolerance_m
                and clearance.min_slack_m >= 0.0)

    def _sides(self, env: HangDryEnv, phase: str, q: np.ndarray) -> list[float]:
        """Classes to try, nearer first: for avoid the side needing the smaller shift."""
        if phase != "avoid":
            if phase == "pass":
                box = next_obstacle(env, q)
                return [1.0 if team_centre(q)[1] >= box.center[1] else -1.0]
            return [0.0]
        box = next_obstacle(env, q)
        y = team_centre(q)[1]
        shifts = {side: abs(self.layout.beside_y(box, side) - y) for side in (1.0, -1.0)}
        return sorted(shifts, key=lambda side: (round(shifts[side], 9), -side))

    def plan_phase(self, env: HangDryEnv, phase: str, q: np.ndarray, qd: np.ndarray,
                   start_time: float, decision_ms: float, model: CollisionModel
                   ) -> PhasePlanned:
        """Plan, check and (if needed) search one phase from state ``(q, qd)``."""
        rollout = self.rollouts[phase]
        index = PHASES.index(phase)
        candidates, timing = [], {"aim": 0.0, "plan": 0.0, "check": 0.0}
        for rank, side in enumerate(self._sides(env, phase, q)):
            if candidates and self._accepted(candidates[-1][3]):
                break  # the nearer class is accepted: the other one would only be longer
            aimed = time.perf_counter()
            target = self.target(env, phase, q, side)
            params = phase_parameters(self.layout, env, phase, q, side)
            planned = time.perf_counter()
            result = rollout.plan(params, q, qd, target)
            checked = time.perf_counter()
            clearance = model.evaluate(result.positions, np.full(rollout.n_samples, index))
            done = time.perf_counter()
            timing["aim"] += (planned - aimed) * 1e3
            timing["plan"] += (checked - planned) * 1e3
            timing["check"] += (done - checked) * 1e3
            candidates.append((rank, side, result, clearance, target))
        accepted = [c for c in candidates if self._accepted(c[3])]
        chosen = None
        if accepted:
            chosen = accepted[0]
            method = METHODS[0] if chosen[0] == 0 else METHODS[1]
        elif not self.fallback:
            chosen, method = candidates[0], "rejected"
        if chosen is None:
            return self._search(env, phase, q, candidates[0][1], start_time, decision_ms,
                                timing, candidates[0][2].variance, model)
        _, side, result, clearance, target = chosen
        times = start_time + result.duration * rollout.fraction
        velocities = rollout.velocities(result)
        return PhasePlanned(phase, side, times, result.positions, velocities, target, method,
                            result.variance, clearance, decision_ms, timing["plan"],
                            timing["check"], aim_ms=timing["aim"])

    def _search(self, env: HangDryEnv, phase: str, q: np.ndarray, side: float,
                start_time: float, decision_ms: float, timing: dict[str, float],
                variance: float, model: CollisionModel) -> PhasePlanned:
        from planner.scenarios.hangdry.optimizer import PhaseOptimizer, sample_solution

        searched = time.perf_counter()
        optimizer = PhaseOptimizer(self.layout, env)
        target = self.target(env, phase, q, side)
        vias = {0.35: self.layout.lift(env)} if phase == "grasp" else None
        solution = optimizer.solve(phase, q, target, vias=vias, side=side)
        times, positions = sample_solution(solution, self.config.optimizer.sample_dt_s)
        velocities = np.gradient(positions, times, axis=0)
        clearance = model.evaluate(positions, np.full(len(positions), PHASES.index(phase)))
        return PhasePlanned(phase, side, start_time + times, positions, velocities, target,
                            METHODS[2], variance, clearance, decision_ms, timing["plan"],
                            timing["check"], (time.perf_counter() - searched) * 1e3,
                            timing["aim"])

    # ------------------------------------------------------------ a mission
    def decide(self, env: HangDryEnv, q: np.ndarray, previous: str | None) -> str:
        """The next phase from the situation at ``q`` (nearest centroid)."""
        return self.seg.decider.decide(previous, situation(env, q))

    def plan(self, env: HangDryEnv, start: np.ndarray | None = None,
             appear_at: dict[int, float] | None = None) -> MissionResult:
        """Plan a whole mission.

        Parameters
        ----------
        env : the environment (all its obstacles).
        start : (14,) the start state (default: the environment's, arms stowed).
        appear_at : obstacle index -> the mission time it is first sensed (default: all known
            at the start); a decision at time ``t`` sees only the obstacles sensed by ``t``.
        """
        q = self.layout.start(env) if start is None else np.asarray(start, dtype=float)
        qd = np.zeros_like(q)
        appear_at = appear_at or {}
        result = MissionResult()
        previous, now = None, 0.0
        for _ in range(self.config.seg.max_phases):
            known = tuple(box for i, box in enumerate(env.obstacles)
                          if appear_at.get(i, 0.0) <= now + 1e-9)
            seen = env.with_obstacles(known)
            decided = time.perf_counter()
            phase = self.decide(seen, q, previous)
            decision_ms = (time.perf_counter() - decided) * 1e3
            try:
                planned = self.plan_phase(seen, phase, q, qd, now, decision_ms,
                                          CollisionModel(self.layout, seen))
            except (ValueError, RuntimeError) as error:
                result.reason = f"{phase}: {error}"
                return result
            result.phases.append(planned)
            q, qd, now = planned.positions[-1], planned.velocities[-1], float(planned.times[-1])
            previous = phase
            if phase == "hang" and cloth_on_hanger(self.layout, env, q):
                result.completed = True
                return result
        result.reason = f"no hang after {self.config.seg.max_phases} phases"
        return result
