"""The hang-dry demonstrator: one trajectory optimization per phase, with via-points.

Why casadi + IPOPT: each phase is a nonlinear program (unicycle bases, forward kinematics of the
arms inside the cloth and clearance constraints) with a few thousand variables; casadi gives
IPOPT exact first and second derivatives of every constraint, IPOPT's interior point copes with
the infeasible initial guesses (the guesses ignore the cloth), and its wheel bundles the solver.
The project's trust-region SCP (:mod:`pdmp._scp`) needs hand-written Jacobians and its QPs
were built for the point-robot scenarios; a nonholonomic 14-D problem of this size is IPOPT's
home ground (the thesis used iLQR, an equivalent optimal-control method).

Problem of one phase (``K`` intervals of ``h = T / K``; state ``x_k`` (14,) of the pair, controls
``u_k = [v_1, w_1, qd_1 (4), v_2, w_2, qd_2 (4)]``)::

    min  sum_k h (v_1^2 + v_2^2 + c_w (w_1^2 + w_2^2) + c_q |qd|^2)
           + c_s sum_k |u_k - u_(k-1)|^2 / h
    s.t. x_(k+1) = x_k + h f(x_k, u_k)      exact arcs: for each base with heading psi,
                                            [x, y] += v h sinc(w h / 2) [cos, sin](psi + w h / 2)
         x_0 = start, x_K = via-point (the phase's end), u_0 = u_(K-1) = 0 (rest at both ends)
         |v| <= v_max, |w| <= w_max, |qd| <= qd_max, |u_k - u_(k-1)| <= a_max h, joint limits
         outside every obstacle by margin m (smooth super-ellipsoids, see below)
         while held: slack_min^2 <= |E_1 - E_2|^2 <= (L - m_c)^2 (m_c: cloth_margin, 0 until
         the grasp's lift); in the hang, once the chord is below the bar's top b:
         |E_1 - b| + |b - E_2| <= L - m_c

Obstacles enter as super-ellipsoids ``(sum_i ((p_i - c_i) / a_i)^6)^(1/6) >= 1`` whose half
axes are the box's half sizes grown by the body's radius and the margin; they contain the exact
grown box, so a solution keeps at least the exact clearance (checked afterwards by
:class:`~planner.scenarios.hangdry.geometry.CollisionModel` at every 0.05 s sample; a solution
that fails is an error). Constraints per phase: the bases against each other, the pile, the
boxes and the hanger; the cloth's strip (three chords across its width) against the boxes; in the
grasp after the lift via-point, the cloth's lower edges against the pile; in the stretch, against
the bar and the posts; in the approach, the grippers never below their grasp height.

Initial guesses: cubic Hermite curves between the phase's end poses (headings as tangents) for
the team's centre, the left robot around the bar's left post and back (turning in place) for the
stretch; joints linear. Phase times come from the guess's travel at ``cruise_fraction`` of the
speed limits.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.scenarios.hangdry.body import SIDES, arm_joints_for, gripper_of
from planner.scenarios.hangdry.environment import HangDryEnv
from planner.scenarios.hangdry.geometry import CollisionModel
from planner.scenarios.hangdry.layout import Layout
from planner.scenarios.hangdry.settings import PHASES

__all__ = ["OPTIMIZER", "PhaseSolution", "PhaseOptimizer", "Demonstration",
           "demonstrate", "hermite_poses", "sample_solution"]

#: the demonstrator's name and version: part of the demonstration cache key
OPTIMIZER = "casadi-ipopt-2"

_N_CONTROLS = 12


@dataclass(frozen=True)
class PhaseSolution:
    """One optimized phase.

    Attributes
    ----------
    phase : its name.
    duration_s : ``T``.
    knots : (K + 1, 14) states at the knots; ``controls`` (K, 12).
    cost : the objective at the solution.
    solve_s : IPOPT's wall time.
    """

    phase: str
    duration_s: float
    knots: np.ndarray
    controls: np.ndarray
    cost: float
    solve_s: float


def _arc_step(state: np.ndarray, control: np.ndarray, dt: float) -> np.ndarray:
    """One exact step (numpy) of both unicycles and the joint integrators; (..., 14)."""
    out = np.array(state, dtype=float, copy=True)
    for i in range(2):
        v, w = control[..., 6 * i], control[..., 6 * i + 1]
        psi = state[..., 7 * i + 2]
        half = 0.5 * w * dt
        sinc = np.sinc(half / np.pi)
        out[..., 7 * i] += v * dt * sinc * np.cos(psi + half)
        out[..., 7 * i + 1] += v * dt * sinc * np.sin(psi + half)
        out[..., 7 * i + 2] += w * dt
        out[..., 7 * i + 3:7 * i + 7] += control[..., 6 * i + 2:6 * i + 6] * dt
    return out


def sample_solution(solution: PhaseSolution, sample_dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The phase on a uniform grid near ``sample_dt_s``: times (S,) and states (S, 14).

    Each sample is the exact motion under the knot's held control (so the samples obey the
    unicycle constraint and the last one is the via-point).
    """
    count = max(int(round(solution.duration_s / sample_dt_s)), 2) + 1
    times = np.linspace(0.0, solution.duration_s, count)
    h = solution.duration_s / len(solution.controls)
    index = np.minimum((times / h).astype(int), len(solution.controls) - 1)
    offset = times - index * h
    states = np.empty((count, solution.knots.shape[1]))
    for j, (k, dt) in enumerate(zip(index, offset, strict=True)):
        states[j] = _arc_step(solution.knots[k], solution.controls[k], float(dt))
    states[-1] = solution.knots[-1]
    return times, states


def hermite_poses(start: np.ndarray, end: np.ndarray, count: int) -> np.ndarray:
    """Planar poses (count, 3) along the cubic Hermite curve between two poses ``[x, y, psi]``.

    Tangents point along each pose's heading with the length of the straight distance, so the
    curve leaves and arrives the way a car would; headings follow the curve's tangent (unwrapped,
    ending on ``end``'s).
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    scale = max(float(np.linalg.norm(end[:2] - start[:2])), 1e-3)
    s = np.linspace(0.0, 1.0, count)[:, None]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, \
        s**3 - s**2
    t0 = scale * np.array([math.cos(start[2]), math.sin(start[2])])
    t1 = scale * np.array([math.cos(end[2]), math.sin(end[2])])
    points = h00 * start[:2] + h10 * t0 + h01 * end[:2] + h11 * t1
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    tangent = d00 * start[:2] + d10 * t0 + d01 * end[:2] + d11 * t1
    heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    heading += start[2] - heading[0]
    if scale < 0.05:  # in place: turn linearly
        heading = np.linspace(start[2], end[2], count)
    return np.column_stack([points, heading])


def _polyline_poses(waypoints: list[np.ndarray], count: int, turn_weight_m: float = 0.3
                    ) -> np.ndarray:
    """Poses (count, 3) moving through pose waypoints (straight moves or turns in place),
    spaced uniformly in ``distance + turn_weight * |turn|``."""
    points = np.asarray(waypoints, dtype=float)
    effort = np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1) + turn_weight_m * np.abs(
        np.diff(points[:, 2]))
    cumulative = np.concatenate([[0.0], np.cumsum(effort)])
    targets = np.linspace(0.0, cumulative[-1], count)
    return np.column_stack([np.interp(targets, cumulative, points[:, j]) for j in range(3)])


@dataclass
class _Terms:
    """Constraint builders' shared symbols (casadi)."""

    opti: Any
    states: Any
    controls: Any
    grippers: list[list[tuple[Any, Any, Any]]] = field(default_factory=list)


class PhaseOptimizer:
    """Optimizes one phase of one environment (see the module docstring).

    Parameters
    ----------
    layout : the scenario's layout.
    env : the environment.
    """

    def __init__(self, layout: Layout, env: HangDryEnv) -> None:
        self.layout = layout
        self.env = env
        self.config = layout.config
        self.body = layout.body
        self.model = CollisionModel(layout, env)
        self.print_level = 0
        """IPOPT's verbosity (0 silent, 5 one line per iteration)."""

    # ------------------------------------------------------------ guesses
    def guess(self, phase: str, start: np.ndarray, end: np.ndarray, count: int,
              side: float = 1.0) -> np.ndarray:
        """An initial guess (count, 14) from ``start`` to ``end`` (see the module docstring)."""
        s = np.linspace(0.0, 1.0, count)[:, None]
        states = (1.0 - s) * start + s * end
        if phase == "stretch":
            return self._stretch_guess(start, end, count)
        if phase == "pass":
            box = self._box_of(start)
            clear = np.array([box.far_x + self.body.base_radius_m + 0.4, start[1], 0.0])
            centre_start = 0.5 * (start[[0, 1]] + start[[7, 8]])
            waypoint = np.array([clear[0], centre_start[1], 0.0])
            centre_end = 0.5 * (end[[0, 1]] + end[[7, 8]])
            first = int(0.35 * count)
            path = np.vstack([_polyline_poses([np.array([*centre_start, 0.0]), waypoint], first),
                              hermite_poses(waypoint, np.array([*centre_end, 0.0]),
                                            count - first)])
            return self._formation_along(path, start, end, s)
        for i in range(2):
            states[:, 7 * i:7 * i + 3] = hermite_poses(start[7 * i:7 * i + 3],
                                                       end[7 * i:7 * i + 3], count)
        return states

    def _stretch_guess(self, start: np.ndarray, end: np.ndarray, count: int) -> np.ndarray:
        """The stretch's guess: the right robot drives to its pose before the bar in the first
        half and holds; the left robot passes the bar's left post, turns in place, drives down
        behind the bar and turns to face back; both grippers point at each other at the
        stretch height, so the cloth is taut when it crosses over the bar."""
        x_h, y_h = self.env.hanger_center
        f = self.config.formation
        half = 0.5 * self.config.world.hanger_bar_length_m
        around = y_h + half + self.hanger_post_clearance()
        final = end[:3]
        keys = [(0.0, start[:3]), (0.5, np.array([x_h - 0.25, around, 0.0])),
                (0.72, np.array([final[0], around, 0.0])),
                (0.8, np.array([final[0], around, -0.5 * math.pi])),
                (0.93, np.array([final[0], final[1], -0.5 * math.pi])), (1.0, final)]
        s = np.linspace(0.0, 1.0, count)
        states = np.empty((count, 14))
        first_leg = s <= keys[1][0]
        states[first_leg, :3] = hermite_poses(keys[0][1], keys[1][1], int(first_leg.sum()))
        fractions = np.array([k[0] for k in keys[1:]])
        poses = np.array([k[1] for k in keys[1:]])
        for j in range(3):
            states[~first_leg, j] = np.interp(s[~first_leg], fractions, poses[:, j])
        arrive = s <= 0.5
        states[arrive, 7:10] = hermite_poses(start[7:10], end[7:10], int(arrive.sum()))
        states[~arrive, 7:10] = end[7:10]
        states[:, 3:7] = (1 - s[:, None]) * start[3:7] + s[:, None] * end[3:7]
        states[:, 10:14] = np.where(arrive[:, None], start[10:14] + (end[10:14] - start[10:14])
                                    * (s[:, None] / 0.5), end[10:14])
        for k in range(1, count - 1):  # grippers toward each other at the stretch height
            for i, side in enumerate(SIDES):
                other = 1 - i
                mine = states[k, 7 * i:7 * i + 3]
                partner = states[k, 7 * other:7 * other + 2]
                direction = partner - mine[:2]
                cos, sin = math.cos(mine[2]), math.sin(mine[2])
                local = np.array([cos * direction[0] + sin * direction[1],
                                  -sin * direction[0] + cos * direction[1]])
                mount = self.body.mount(side)
                aim = mount[:2] + f.stretch_reach_m * local / max(np.linalg.norm(local), 1e-6)
                try:
                    states[k, 7 * i + 3:7 * i + 7] = arm_joints_for(
                        np.array([*aim, f.stretch_height_m]), self.body, side,
                        self.config.robot.joint_limit_margin_rad)
                except ValueError:
                    pass
        states[:, 3:7] = np.unwrap(states[:, 3:7], axis=0)
        states[:, 10:14] = np.unwrap(states[:, 10:14], axis=0)
        return states

    def hanger_post_clearance(self) -> float:
        """How far beside the bar's end post the left robot's base centre passes [m]."""
        return (self.config.world.hanger_post_radius_m + self.body.base_radius_m
                + self.config.optimizer.margin_m + 0.1)

    def _box_of(self, start: np.ndarray):
        centre_x = 0.5 * (start[0] + start[7])
        for box in self.env.obstacles:
            if abs(box.center[0] - centre_x) < 1e-6 + box.half_size[0] + 1e-3:
                return box
        raise ValueError("pass: the phase must start beside an obstacle")

    @staticmethod
    def _formation_along(path: np.ndarray, start: np.ndarray, end: np.ndarray, s: np.ndarray
                         ) -> np.ndarray:
        """The formation (count, 14) whose centre follows ``path`` (count, 3), joints linear."""
        states = (1.0 - s) * start + s * end
        half = 0.5 * abs(start[1] - start[8])
        for i, sign in enumerate((1.0, -1.0)):
            states[:, 7 * i] = path[:, 0] - sign * half * np.sin(path[:, 2])
            states[:, 7 * i + 1] = path[:, 1] + sign * half * np.cos(path[:, 2])
            states[:, 7 * i + 2] = path[:, 2]
        return states

    def duration(self, guess: np.ndarray) -> float:
        """Phase time: the guess's largest travel at ``cruise_fraction`` of the limits."""
        r, o = self.config.robot, self.config.optimizer
        times = [o.min_phase_time_s]
        for i in range(2):
            poses = guess[:, 7 * i:7 * i + 3]
            travel = float(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1).sum())
            turn = float(np.abs(np.diff(poses[:, 2])).sum())
            joints = float(np.abs(guess[-1, 7 * i + 3:7 * i + 7]
                                  - guess[0, 7 * i + 3:7 * i + 7]).max())
            times.append(travel / (o.cruise_fraction * r.max_speed_m_s)
                         + turn / (o.cruise_fraction * r.max_turn_rate_rad_s))
            times.append(joints / (o.cruise_fraction * r.max_joint_speed_rad_s))
        return float(np.ceil(max(times) * 2.0) / 2.0)

    # ------------------------------------------------------------ the problem
    def solve(self, phase: str, start: np.ndarray, end: np.ndarray,
              vias: dict[float, np.ndarray] | None = None, side: float = 1.0) -> PhaseSolution:
        """Optimize ``phase`` from ``start`` to ``end`` (14,) through ``vias`` (fraction of the
        phase -> state (14,)).

        Raises
        ------
        RuntimeError
            IPOPT did not converge, or the solution fails the exact collision and cloth check.
        """
        import casadi as ca

        o, r = self.config.optimizer, self.config.robot
        n_intervals = o.intervals[PHASES.index(phase)]
        guess = self.guess(phase, start, end, n_intervals + 1, side)
        duration = self.duration(guess)
        h = duration / n_intervals
        opti = ca.Opti()
        states = opti.variable(14, n_intervals + 1)
        controls = opti.variable(_N_CONTROLS, n_intervals)
        terms = _Terms(opti, states, controls)
        opti.subject_to(states[:, 0] == start)
        opti.subject_to(states[:, -1] == end)
        for fraction, via in (vias or {}).items():
            opti.subject_to(states[:, int(round(fraction * n_intervals))] == via)
        for k in range(n_intervals):
            opti.subject_to(states[:, k + 1] == self._step(ca, states[:, k], controls[:, k], h))
        opti.subject_to(controls[:, 0] == 0)
        opti.subject_to(controls[:, -1] == 0)
        limits = np.tile(np.concatenate([[r.max_speed_m_s, r.max_turn_rate_rad_s],
                                         np.full(4, r.max_joint_speed_rad_s)]), 2)
        steps = np.tile(np.concatenate([[r.max_acceleration_m_s2,
                                         r.max_acceleration_m_s2 / 0.3],
                                         np.full(4, 2.0 * r.max_joint_speed_rad_s)]), 2) * h
        for k in range(n_intervals):
            opti.subject_to(opti.bounded(-limits, controls[:, k], limits))
            if k:
                opti.subject_to(opti.bounded(-steps, controls[:, k] - controls[:, k - 1], steps))
        margin = r.joint_limit_margin_rad
        for i in range(2):
            rows = slice(7 * i + 3, 7 * i + 7)
            for k in range(n_intervals + 1):
                opti.subject_to(opti.bounded(self.body.joint_lower_rad + margin, states[rows, k],
                                             self.body.joint_upper_rad - margin))
        terms.grippers = [[gripper_of(states[7 * i:7 * i + 7, k], self.body, side_i, ca.cos,
                                      ca.sin) for i, side_i in enumerate(SIDES)]
                          for k in range(n_intervals + 1)]
        self._obstacle_constraints(ca, terms, phase, vias)
        cost = 0
        for k in range(n_intervals):
            u = controls[:, k]
            cost += h * (u[0] ** 2 + u[6] ** 2 + o.weight_turn * (u[1] ** 2 + u[7] ** 2)
                         + o.weight_joint * (ca.sumsqr(u[2:6]) + ca.sumsqr(u[8:12])))
            if k:
                cost += o.weight_smooth * ca.sumsqr(u - controls[:, k - 1]) / h
        opti.minimize(cost)
        opti.set_initial(states, guess.T)
        opti.set_initial(controls, self._guess_controls(guess, h))
        opti.solver("ipopt", {"expand": True, "print_time": False},
                    {"print_level": self.print_level, "max_iter": o.max_iterations,
                     "tol": o.tolerance, "acceptable_tol": 1e-5, "sb": "yes",
                     "mu_strategy": "adaptive"})
        started = time.perf_counter()
        try:
            solved = opti.solve()
        except RuntimeError as error:
            raise RuntimeError(f"{phase}: IPOPT failed ({opti.stats().get('return_status')})"
                               ) from error
        elapsed = time.perf_counter() - started
        self.last_iterations = int(opti.stats().get("iter_count", -1))
        self.last_stats = opti.stats()
        solution = PhaseSolution(phase, duration, np.asarray(solved.value(states)).T,
                                 np.asarray(solved.value(controls)).T.reshape(n_intervals, -1),
                                 float(solved.value(cost)), elapsed)
        self._check(solution)
        return solution

    @staticmethod
    def _step(ca: Any, x: Any, u: Any, h: float) -> Any:
        rows = []
        for i in range(2):
            v, w = u[6 * i], u[6 * i + 1]
            psi = x[7 * i + 2]
            half = 0.5 * w * h
            sinc = 1 - half**2 / 6 + half**4 / 120  # |w h / 2| < 0.2: error < 1e-8
            rows += [x[7 * i] + v * h * sinc * ca.cos(psi + half),
                     x[7 * i + 1] + v * h * sinc * ca.sin(psi + half),
                     psi + w * h]
            rows += [x[7 * i + 3 + j] + u[6 * i + 2 + j] * h for j in range(4)]
        return ca.vertcat(*rows)

    @staticmethod
    def _guess_controls(guess: np.ndarray, h: float) -> np.ndarray:
        controls = np.zeros((_N_CONTROLS, len(guess) - 1))
        for i in range(2):
            poses = guess[:, 7 * i:7 * i + 3]
            step = np.diff(poses, axis=0)
            forward = step[:, 0] * np.cos(poses[:-1, 2]) + step[:, 1] * np.sin(poses[:-1, 2])
            controls[6 * i] = forward / h
            controls[6 * i + 1] = step[:, 2] / h
            controls[6 * i + 2:6 * i + 6] = np.diff(guess[:, 7 * i + 3:7 * i + 7], axis=0).T / h
        controls[:, 0] = 0.0
        controls[:, -1] = 0.0
        return controls

    # ------------------------------------------------------------ constraints
    @staticmethod
    def _outside(ca: Any, point: list[Any], centre: np.ndarray, half: np.ndarray) -> Any:
        """``(sum_i ((p_i - c_i) / a_i)^6)^(1/6) - 1`` (>= 0 outside the super-ellipsoid).

        The sixth root keeps the gradient of order ``1 / a`` at any distance (the bare sum's grows
        with the fifth power and leaves IPOPT's dual steps badly scaled)."""
        total = 1e-12
        for value, c, a in zip(point, centre, half, strict=True):
            total += ((value - float(c)) / float(a)) ** 6
        return total ** (1.0 / 6.0) - 1

    def _obstacle_constraints(self, ca: Any, terms: _Terms, phase: str,
                              vias: dict[float, np.ndarray] | None) -> None:
        opti, states = terms.opti, terms.states
        m = self.config.optimizer.margin_m
        radius = self.body.base_radius_m
        index = PHASES.index(phase)
        held = index >= PHASES.index("grasp")
        n_knots = states.shape[1]
        footprint = self.body.footprint_centre_m
        pile_c, pile_h = self.model.pile_centre, self.model.pile_half
        hanger = self.model.hanger
        bar_centre = hanger.bar.mean(axis=0)
        bar_half = np.array([hanger.bar_radius_m, 0.5 * np.ptp(hanger.bar[:, 1]),
                             hanger.bar_radius_m])
        posts = [(np.array([*post[0, :2], 0.5 * post[1, 2]]),
                  np.array([hanger.post_radius_m, hanger.post_radius_m, 0.5 * post[1, 2]]))
                 for post in hanger.posts]
        boxes = list(zip(self.model.box_centres, self.model.box_halves, strict=True))
        pile_m = self.config.optimizer.pile_margin_m
        planar = [(pile_c[:2], pile_h[:2], pile_m)] if phase in ("approach", "grasp") else []
        planar += [(c[:2], h[:2], m) for c, h in boxes]
        if phase in ("stretch", "hang"):
            planar += [(bar_centre[:2], bar_half[:2], m)]
            planar += [(c[:2], h[:2], m) for c, h in posts]
        lift_knot = None
        if phase == "grasp" and vias:
            lift_knot = int(round(min(vias) * (n_knots - 1)))
        half_width = self.model.cloth_half_width_m
        length = self.model.held_length_m
        slack = self.model.slack_min_m
        grasp_z = self.env.pile_height + self.config.cloth.hover_m
        for k in range(n_knots):
            centres = []
            for i in range(2):
                psi = states[7 * i + 2, k]
                cx = states[7 * i, k] + ca.cos(psi) * footprint[0] - ca.sin(psi) * footprint[1]
                cy = states[7 * i + 1, k] + ca.sin(psi) * footprint[0] + ca.cos(psi) * footprint[1]
                centres.append((cx, cy))
                for centre, half, grown in planar:
                    opti.subject_to(self._outside(ca, [cx, cy], centre, half + radius + grown)
                                    >= 0)
            opti.subject_to((centres[0][0] - centres[1][0]) ** 2
                            + (centres[0][1] - centres[1][1]) ** 2 >= (2 * radius + m) ** 2)
            grippers = terms.grippers[k]
            if phase == "approach":
                for gripper in grippers:
                    opti.subject_to(gripper[2] >= grasp_z - 1e-3)
            if not held or k == 0:
                continue
            first, second = grippers
            chord = [second[j] - first[j] for j in range(3)]
            distance2 = chord[0] ** 2 + chord[1] ** 2 + chord[2] ** 2
            lifted = lift_knot is None or k > lift_knot  # at the grasp the cloth is taut
            shorter = self.config.optimizer.cloth_margin_m if lifted else 0.0
            opti.subject_to(distance2 <= (length - shorter) ** 2)
            opti.subject_to(distance2 >= slack**2)
            norm = ca.sqrt(chord[0] ** 2 + chord[1] ** 2 + 1e-9)
            across = [-chord[1] / norm, chord[0] / norm]
            for s in (0.0, 0.25, 0.5, 0.75, 1.0):
                for w in (-half_width, half_width):
                    point = [first[j] + s * chord[j] + w * across[j] for j in range(2)]
                    for centre, half in boxes:
                        opti.subject_to(self._outside(ca, point, centre[:2], half[:2] + m) >= 0)
            sag = ca.sqrt(ca.fmax(0.25 * length**2 - 0.25 * distance2, 1e-9))
            bottom = [0.5 * (first[j] + second[j]) for j in range(3)]
            bottom[2] = bottom[2] - sag
            legs = [[first[j] + s * (bottom[j] - first[j]) for j in range(3)]
                    for s in (0.5, 1.0)] + [[bottom[j] + s * (second[j] - bottom[j])
                                             for j in range(3)] for s in (0.5,)]
            if lift_knot is not None and k <= lift_knot:
                # the cloth leaves the pile taut: its middle stays clear of the pile's top
                opti.subject_to(distance2 >= (length - 0.03) ** 2)
            if lift_knot is not None and k > lift_knot:
                for leg in legs:
                    for w in (-half_width, 0.0, half_width):
                        point = [leg[0] + w * across[0], leg[1] + w * across[1], leg[2]]
                        opti.subject_to(self._outside(ca, point, pile_c, pile_h + pile_m)
                                        >= 0)
            if phase == "stretch":
                for leg in legs:
                    for w in (-half_width, 0.0, half_width):
                        point = [leg[0] + w * across[0], leg[1] + w * across[1], leg[2]]
                        opti.subject_to(self._outside(ca, point, bar_centre, bar_half + m) >= 0)
                        for centre, half in posts:
                            opti.subject_to(self._outside(ca, point, centre, half + m) >= 0)
            if phase == "hang":
                # once the chord passes below the bar's top the cloth is forced over the bar and
                # needs |E_1 - b| + |b - E_2| of its length; above it, it hangs free (or rests)
                peak = [bar_centre[0], bar_centre[1], hanger.top_m]
                over = sum(ca.sqrt(sum((g[j] - peak[j]) ** 2 for j in range(3)) + 1e-12)
                           for g in grippers)
                s = (peak[0] - first[0]) / (chord[0] + 1e-9)
                chord_z = first[2] + s * chord[2]
                opti.subject_to(over - (length - shorter) <= 20.0 * ca.fmax(chord_z - peak[2],
                                                                            0))

    def _check(self, solution: PhaseSolution) -> None:
        times, states = sample_solution(solution, self.config.optimizer.sample_dt_s)
        phase = np.full(len(states), PHASES.index(solution.phase))
        clearances = self.model.evaluate(states, phase)
        if clearances.min_clearance_m < 0.0:
            worst = int(np.argmin(clearances.overall))
            raise RuntimeError(f"{solution.phase}: the optimized motion collides at "
                               f"{times[worst]:.2f} s (clearance "
                               f"{clearances.min_clearance_m:.3f} m)")
        if clearances.max_stretch_m > self.config.validation.stretch_tolerance_m:
            raise RuntimeError(f"{solution.phase}: the optimized motion over-stretches the "
                               f"cloth by {clearances.max_stretch_m:.4f} m")


@dataclass(frozen=True)
class Demonstration:
    """One whole-mission demonstration.

    Attributes
    ----------
    times : (T,) seconds; ``positions`` (T, 14).
    labels : (T,) the phase of each sample (a boundary sample is labelled with the phase it
        starts).
    sides : the avoidance side (+1 left, -1 right) of each obstacle.
    solutions : the phases' optimizer results.
    """

    times: np.ndarray
    positions: np.ndarray
    labels: list[str]
    sides: list[float]
    solutions: list[PhaseSolution]

    @property
    def solve_s(self) -> float:
        return float(sum(s.solve_s for s in self.solutions))


def demonstrate(layout: Layout, env: HangDryEnv) -> Demonstration:
    """Optimize a whole mission phase by phase; each obstacle is passed on the side whose avoid
    and pass phases cost less (both are solved)."""
    optimizer = PhaseOptimizer(layout, env)
    solutions = [optimizer.solve("approach", layout.start(env), layout.stance(env))]
    solutions.append(optimizer.solve("grasp", layout.stance(env), layout.exit(env),
                                     vias={0.35: layout.lift(env)}))
    current = layout.exit(env)
    sides = []
    for box in env.obstacles:
        candidates = []
        for side in (1.0, -1.0):
            try:
                avoid = optimizer.solve("avoid", current, layout.beside(box, side), side=side)
                passing = optimizer.solve("pass", layout.beside(box, side), layout.past(env, box),
                                          side=side)
            except RuntimeError:
                continue
            candidates.append((avoid.cost + passing.cost, side, avoid, passing))
        if not candidates:
            raise RuntimeError(f"no side of the box at {box.center} can be passed")
        _, side, avoid, passing = min(candidates, key=lambda c: (round(c[0], 9), -c[1]))
        sides.append(side)
        solutions += [avoid, passing]
        current = layout.past(env, box)
    solutions.append(optimizer.solve("stretch", current, layout.stretch(env)))
    solutions.append(optimizer.solve("hang", layout.stretch(env), layout.hang(env)))
    dt = layout.config.optimizer.sample_dt_s
    times, positions, labels = [np.zeros(1)], [solutions[0].knots[:1]], [solutions[0].phase]
    for solution in solutions:
        t, q = sample_solution(solution, dt)
        labels[-1] = solution.phase  # the shared boundary sample starts this phase
        times.append(times[-1][-1] + t[1:])
        positions.append(q[1:])
        labels += [solution.phase] * (len(t) - 1)
    return Demonstration(np.concatenate(times), np.vstack(positions), labels, sides, solutions)
