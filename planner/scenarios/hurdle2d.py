"""hurdle-2d (thesis 3.3.1): a point robot in the (x, y) plane jumps a hurdle of varying height.

World frame: x forward, y up, metres. The hurdle is the rectangle
``[x_h - w, x_h + w] x [0, h]``; its height ``h`` is the only environment parameter (k = 1).
Start and goal are fixed by the config.

Demonstrations come from a real trajectory optimizer: minimum acceleration energy plus a small
length (kinetic-energy) term over ``n_knots`` samples uniform in time, with fixed ends at rest and
the constraint that every knot keeps ``clearance`` from the hurdle (signed distance to the
rectangle), solved by sequential convex programming (:mod:`pdmp._scp`: the exact quadratic
cost, linearized constraints, proxsuite QPs) from an initial guess that goes over the hurdle.
SLSQP was used before and dropped: from the same input it reached different local optima on
different BLAS kernels (6.6 cm apart), so the managed model depended on the machine.

Unsafe sets (thesis 4.3.1, :mod:`pdmp._safety`) can be added as constraints: every knot and
segment midpoint, with its finite-difference velocity, keeps ``unsafe_clearance`` from each set.
A planar obstacle over ``(x, y)`` (a disk, a 2-D box) can be passed over or under; the side is
taken from a reference motion (``initial_guess``: the demonstration a new one continues from), so
a family of demonstrations stays in one homotopy class, and the initial guess is bent to that side.
The optional ``[safety]`` table (:class:`pdmp._management.SafetyConfig`) declares the sets.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdmp import path_length_cost
from pdmp._checks import finite_number, interval, json_number, non_negative_number, positive_number
from pdmp._config import to_plain
from pdmp._management import SafetyConfig
from pdmp._safety import Ball, Box, Cylinder, UnsafeSet, resolve_states, unsafe_sets_to_json
from pdmp._scp import solve_scp
from planner.scenarios.base import DemoSet, Evaluation, PrimitiveSettings, Scenario
from planner.scenarios.demo_cache import load_demos, save_demos

#: the demonstration optimizer, part of the demonstration cache key (a new one re-plans)
OPTIMIZER = "scp-1"

__all__ = ["HurdleConfig", "Hurdle2D", "rectangle_sdf", "optimize_hurdle_path", "STATE_NAMES"]

#: state variables of the point robot, world frame, metres
STATE_NAMES = ("x", "y")
#: how far below the ground (y = 0) the hurdle reaches for the optimizer and the unsafe check, m
GROUND_DEPTH = 10.0


@dataclass(frozen=True)
class RobotSettings:
    start: tuple[float, float]
    goal: tuple[float, float]


@dataclass(frozen=True)
class HurdleSettings:
    x: float
    half_width: float
    height_range: tuple[float, float]

    def __post_init__(self) -> None:
        finite_number(self.x, "x")
        positive_number(self.half_width, "half_width")
        low, _ = interval(self.height_range, "height_range")
        non_negative_number(low, "height_range[0]")


@dataclass(frozen=True)
class DemoSettings:
    heights: list[float]
    clearance: float
    duration: float
    n_knots: int
    length_weight: float = 1.0

    def __post_init__(self) -> None:
        if len(self.heights) < 2:
            raise ValueError("heights: need at least 2 demonstrations")
        for i, height in enumerate(self.heights):
            non_negative_number(height, f"heights[{i}]")
        positive_number(self.clearance, "clearance")
        positive_number(self.duration, "duration")
        if self.n_knots < 10:
            raise ValueError("n_knots: need at least 10")


@dataclass(frozen=True)
class ValidationSettings:
    min_clearance: float
    goal_tolerance: float


@dataclass(frozen=True)
class HurdleConfig:
    scenario: str
    robot: RobotSettings
    hurdle: HurdleSettings
    demonstrations: DemoSettings
    primitive: PrimitiveSettings
    validation: ValidationSettings
    safety: SafetyConfig | None = None

    def __post_init__(self) -> None:
        if self.scenario != "hurdle-2d":
            raise ValueError(f"scenario: expected 'hurdle-2d', got {self.scenario!r}")
        if self.safety is not None:
            self.safety.sets(STATE_NAMES)  # every state name must be x, y, x_dot or y_dot


def rectangle_sdf(points: np.ndarray, center: np.ndarray, half_size: np.ndarray) -> np.ndarray:
    """Signed distance of points (P, 2) to an axis-aligned rectangle; negative inside.

    Returns (P,) metres.
    """
    offset = np.abs(points - center) - half_size
    outside = np.linalg.norm(np.maximum(offset, 0.0), axis=-1)
    inside = np.minimum(np.max(offset, axis=-1), 0.0)
    return outside + inside


def _rectangle_sdf_gradient(
    points: np.ndarray, center: np.ndarray, half_size: np.ndarray
) -> np.ndarray:
    """Gradient (P, 2) of :func:`rectangle_sdf` (a sub-gradient on the medial axis)."""
    rel = points - center
    offset = np.abs(rel) - half_size
    sign = np.where(rel >= 0, 1.0, -1.0)
    positive = np.maximum(offset, 0.0)
    norm = np.linalg.norm(positive, axis=-1, keepdims=True)
    grad_out = np.where(norm > 1e-12, positive / np.maximum(norm, 1e-12), 0.0)
    inside = np.all(offset <= 0, axis=-1)
    grad_in = np.zeros_like(offset)
    idx = np.argmax(offset, axis=-1)
    grad_in[np.arange(len(points)), idx] = 1.0
    return sign * np.where(inside[:, None], grad_in, grad_out)


def _planar_extent(unsafe_set: UnsafeSet, x: np.ndarray) -> tuple[np.ndarray, ...] | None:
    """Bottom and top (P,) of a planar obstacle over ``(x, y)`` above each ``x`` (NaN outside),
    or None when the set is not a disk or box over exactly the positions ``x, y``."""
    if isinstance(unsafe_set, Ball) and unsafe_set.inside or (
            isinstance(unsafe_set, Cylinder) and unsafe_set.dims == 2):
        order = {name: i for i, name in enumerate(unsafe_set.states)}
        if set(order) != set(STATE_NAMES):
            return None
        cx, cy = unsafe_set.center[order["x"]], unsafe_set.center[order["y"]]
        half = np.sqrt(np.maximum(unsafe_set.radius**2 - (x - cx) ** 2, 0.0))
        inside = np.abs(x - cx) < unsafe_set.radius
        return np.where(inside, cy - half, np.nan), np.where(inside, cy + half, np.nan)
    if isinstance(unsafe_set, Box) and set(unsafe_set.states) == set(STATE_NAMES):
        order = {name: i for i, name in enumerate(unsafe_set.states)}
        low, high = np.asarray(unsafe_set.lower), np.asarray(unsafe_set.upper)
        ix, iy = order["x"], order["y"]
        inside = (x >= low[ix]) & (x <= high[ix])
        return np.where(inside, low[iy], np.nan), np.where(inside, high[iy], np.nan)
    return None


def _passes_over(unsafe_set: UnsafeSet, path: np.ndarray) -> bool | None:
    """Whether ``path`` (T, 2) passes over the planar obstacle (None: not planar / not reached)."""
    extent = _planar_extent(unsafe_set, path[:, 0])
    if extent is None:
        return None
    bottom, top = extent
    reached = ~np.isnan(bottom)
    if not np.any(reached):
        return None
    middle = 0.5 * (bottom[reached] + top[reached])
    return bool(np.mean(path[reached, 1] - middle) >= 0.0)


def _bend_guess(guess: np.ndarray, unsafe_sets: Sequence[UnsafeSet], margin: float,
                reference: np.ndarray | None) -> np.ndarray:
    """Push the initial guess over or under each planar obstacle, on the reference's side."""
    guess = guess.copy()
    for unsafe_set in unsafe_sets:
        extent = _planar_extent(unsafe_set, guess[:, 0])
        if extent is None:
            continue
        over = _passes_over(unsafe_set, guess if reference is None else reference)
        if over is None:
            over = _passes_over(unsafe_set, guess)
        if over is None:
            continue
        bottom, top = extent
        reached = ~np.isnan(bottom)
        if over:
            guess[reached, 1] = np.maximum(guess[reached, 1], top[reached] + 2.0 * margin)
        else:
            guess[reached, 1] = np.minimum(guess[reached, 1], bottom[reached] - 2.0 * margin)
    return guess


def _sample_operators(n_knots: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities at the knots and segment midpoints as linear maps of the knots.

    Returns two (2 n_knots - 1, n_knots) matrices; knot velocities are central differences (0 at
    the two ends, where the path is at rest), midpoint velocities the segment's difference.
    """
    eye = np.eye(n_knots)
    positions = np.vstack([eye, 0.5 * (eye[:-1] + eye[1:])])
    central = np.zeros((n_knots, n_knots))
    rows = np.arange(1, n_knots - 1)
    central[rows, rows + 1] = 0.5 / dt
    central[rows, rows - 1] = -0.5 / dt
    velocities = np.vstack([central, (eye[1:] - eye[:-1]) / dt])
    return positions, velocities


def optimize_hurdle_path(
    start: np.ndarray,
    goal: np.ndarray,
    hurdle_x: float,
    half_width: float,
    height: float,
    clearance: float,
    duration: float,
    n_knots: int,
    length_weight: float = 1.0,
    unsafe_sets: Sequence[UnsafeSet] = (),
    unsafe_clearance: float = 0.0,
    initial_guess: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-acceleration path over the hurdle, by sequential convex programming.

    Minimizes ``sum |q''|^2 dt + length_weight * sum |q'|^2 dt`` over knots uniform in time,
    with ``q[0] = q[1] = start`` and ``q[-2] = q[-1] = goal`` (rest at both ends) and
    ``sdf(q[k]) >= clearance`` for every knot and every segment midpoint.

    Parameters
    ----------
    unsafe_sets : extra unsafe sets over ``x, y, x_dot, y_dot``; every knot and midpoint (with its
        finite-difference velocity) keeps the set's own ``clearance``, else ``unsafe_clearance``,
        from each.
    initial_guess : (T, 2) a reference path; planar obstacles are passed on its side.

    Returns
    -------
    times : (n_knots,) seconds.
    positions : (n_knots, 2) metres.

    Raises
    ------
    RuntimeError when the optimizer ends with a constraint violated.
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    dt = duration / (n_knots - 1)
    times = np.linspace(0.0, duration, n_knots)
    n_free = n_knots - 4
    # the hurdle stands on the ground: with unsafe sets (whose detours could slip a path under
    # it) it reaches GROUND_DEPTH below y = 0; without them the problem is the original one, so
    # the scenario's own demonstrations (and their cache) stay bit for bit the same
    depth = GROUND_DEPTH if unsafe_sets else 0.0
    center = np.array([hurdle_x, (height - depth) / 2.0])
    half = np.array([half_width, (height + depth) / 2.0])

    # initial guess: a smooth bump over the hurdle on a min-jerk x profile
    u = times / duration
    blend = 10 * u**3 - 15 * u**4 + 6 * u**5
    guess = start + (goal - start) * blend[:, None]
    bump = np.exp(-0.5 * ((guess[:, 0] - hurdle_x) / max(0.6, 3 * half_width)) ** 2)
    guess[:, 1] += (height + 2.0 * clearance) * bump
    reference = None if initial_guess is None else np.asarray(initial_guess, dtype=float)[:, :2]
    guess = _bend_guess(guess, unsafe_sets, max(unsafe_clearance, 0.02), reference)
    sample_ops = _sample_operators(n_knots, dt)
    set_columns = [resolve_states(unsafe_set.states, STATE_NAMES, f"unsafe_sets[{i}].states")
                   for i, unsafe_set in enumerate(unsafe_sets)]
    for unsafe_set, (columns, velocity) in zip(unsafe_sets, set_columns, strict=True):
        # the ends are fixed and at rest: inside a set, no path can be safe
        for label, point in (("start", start), ("goal", goal)):
            state = np.where(velocity, 0.0, point[columns])
            if unsafe_set.signed_distance(state[None])[0] <= 0.0:
                raise RuntimeError(
                    f"hurdle optimizer: the {label} {point.tolist()} (at rest) lies in unsafe "
                    f"set {unsafe_set.label!r}; no demonstration can avoid it"
                )

    second = np.zeros((n_knots - 2, n_knots))
    for k in range(n_knots - 2):
        second[k, k:k + 3] = [1.0, -2.0, 1.0]
    first = np.zeros((n_knots - 1, n_knots))
    for k in range(n_knots - 1):
        first[k, k:k + 2] = [-1.0, 1.0]
    hessian_1d = second.T @ second / dt**3 + length_weight * first.T @ first / dt
    free = slice(2, n_knots - 2)

    def full(z: np.ndarray) -> np.ndarray:
        q = np.empty((n_knots, 2))
        q[:2] = start
        q[-2:] = goal
        q[free] = z.reshape(n_free, 2)
        return q

    def objective(z: np.ndarray) -> tuple[float, np.ndarray]:
        q = full(z)
        hq = hessian_1d @ q
        return 0.5 * float(np.sum(q * hq)), hq[free].ravel()

    def points_and_jacobian(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = full(z)
        mids = 0.5 * (q[1:] + q[:-1])
        return np.vstack([q, mids]), q

    def constraint(z: np.ndarray) -> np.ndarray:
        points, _ = points_and_jacobian(z)
        return rectangle_sdf(points, center, half) - clearance

    def constraint_jacobian(z: np.ndarray) -> np.ndarray:
        points, _ = points_and_jacobian(z)
        grad = _rectangle_sdf_gradient(points, center, half)  # (P, 2)
        jac = np.zeros((len(points), n_knots, 2))
        idx = np.arange(n_knots)
        jac[idx, idx] = grad[:n_knots]
        mids = np.arange(n_knots - 1)
        jac[n_knots + mids, mids] = 0.5 * grad[n_knots:]
        jac[n_knots + mids, mids + 1] = 0.5 * grad[n_knots:]
        return jac[:, free, :].reshape(len(points), -1)

    def set_states(q: np.ndarray, index: int) -> tuple[np.ndarray, list[np.ndarray]]:
        columns, velocity = set_columns[index]
        operators = [sample_ops[1] if v else sample_ops[0] for v in velocity]
        states = np.column_stack([op @ q[:, c] for op, c in zip(operators, columns,
                                                                  strict=True)])
        return states, operators

    margins = [unsafe_clearance if unsafe_set.clearance is None else unsafe_set.clearance
               for unsafe_set in unsafe_sets]

    def unsafe_constraint(z: np.ndarray) -> np.ndarray:
        q = full(z)
        return np.concatenate([
            unsafe_set.signed_distance(set_states(q, i)[0]) - margins[i]
            for i, unsafe_set in enumerate(unsafe_sets)])

    def unsafe_jacobian(z: np.ndarray) -> np.ndarray:
        q = full(z)
        blocks = []
        for i, unsafe_set in enumerate(unsafe_sets):
            states, operators = set_states(q, i)
            grad = unsafe_set.signed_distance_gradient(states)  # (S, m)
            jac = np.zeros((len(states), n_knots, 2))
            for j, (op, column) in enumerate(zip(operators, set_columns[i][0], strict=True)):
                jac[:, :, column] += grad[:, j:j + 1] * op
            blocks.append(jac[:, free, :].reshape(len(states), -1))
        return np.vstack(blocks)

    def all_constraints(z: np.ndarray) -> np.ndarray:
        if not unsafe_sets:
            return constraint(z)
        return np.concatenate([constraint(z), unsafe_constraint(z)])

    def all_jacobians(z: np.ndarray) -> np.ndarray:
        if not unsafe_sets:
            return constraint_jacobian(z)
        return np.vstack([constraint_jacobian(z), unsafe_jacobian(z)])

    # the cost is exactly quadratic in the free knots z (row-major (n_free, 2)):
    # 0.5 z^T (H_FF kron I2) z + (H_FX q_X)^T z + const
    fixed = np.r_[0:2, n_knots - 2:n_knots]
    fixed_knots = np.vstack([np.tile(start, (2, 1)), np.tile(goal, (2, 1))])
    cost_hessian = np.kron(hessian_1d[free, free], np.eye(2))
    cost_linear = (hessian_1d[free][:, fixed] @ fixed_knots).ravel()
    result = solve_scp(cost_hessian, cost_linear, all_constraints, all_jacobians,
                       guess[free].ravel())
    path = full(result.z)
    worst = float(np.min(constraint(result.z)))
    if worst < -1e-6:
        raise RuntimeError(
            f"hurdle optimizer failed for height {height}: clearance violated by {-worst:.3g} m "
            f"({result.message} after {result.iterations} QPs)"
        )
    if unsafe_sets:
        # the clearance is a safety margin: a sliver of it may go (the optimizer's iteration limit
        # on long detours), the set itself may not be touched
        violation = unsafe_constraint(result.z)
        allowed = np.concatenate([np.full(2 * n_knots - 1, max(1e-6, 0.1 * m)) for m in margins])
        if np.any(violation < -allowed):
            worst = float(np.min(violation))
            raise RuntimeError(
                f"hurdle optimizer failed for height {height}: an unsafe set's clearance is "
                f"violated by {-worst:.3g} ({result.message} after {result.iterations} QPs)"
            )
    return times, path


class Hurdle2D(Scenario):
    """The hurdle-2d scenario; environments are ``{"height": h}``."""

    name = "hurdle-2d"
    state_names = STATE_NAMES
    env_param_names = ("height",)

    def __init__(self, config: HurdleConfig, config_path: Path) -> None:
        super().__init__(config, config_path)
        self.start = np.asarray(config.robot.start, dtype=float)
        self.goal = np.asarray(config.robot.goal, dtype=float)

    # --------------------------------------------------------------- environments
    def parse_environments(self, data: Any, source: str = "environment") -> list[dict[str, float]]:
        items = data if isinstance(data, list) else [data]
        if not items:
            raise ValueError(f"{source}: empty list of environments")
        envs = []
        for i, item in enumerate(items):
            where = f"{source}[{i}]" if isinstance(data, list) else source
            if not isinstance(item, dict):
                raise ValueError(f"{where}: expected an object like {{\"height\": 0.5}}")
            unknown = set(item) - {"height"}
            if unknown:
                raise ValueError(f"{where}: unknown field '{sorted(unknown)[0]}'")
            if "height" not in item:
                raise ValueError(f"{where}.height: missing")
            height = json_number(item["height"], f"{where}.height")
            envs.append({"height": non_negative_number(height, f"{where}.height")})
        return envs

    def env_to_json(self, env: dict[str, float]) -> dict[str, Any]:
        return {"height": float(env["height"])}

    def sample_environments(self, count: int, rng: np.random.Generator) -> list[dict[str, float]]:
        low, high = self.config.hurdle.height_range
        training = set(self.config.demonstrations.heights)
        envs = []
        while len(envs) < count:
            height = float(rng.uniform(low, high))
            if height not in training:
                envs.append({"height": height})
        return envs

    def environment_range(self, count: int, method: str = "grid",
                          seed: int = 0) -> list[dict[str, float]]:
        """``count`` heights over the whole range: a uniform grid or a seeded uniform sample."""
        if count < 2:
            raise ValueError(f"count: need at least 2 environments, got {count}")
        low, high = self.config.hurdle.height_range
        if method == "grid":
            heights = np.linspace(low, high, count)
        elif method == "sample":
            heights = np.sort(np.random.default_rng(seed).uniform(low, high, count))
        else:
            raise ValueError(f"method: expected 'grid' or 'sample', got {method!r}")
        return [{"height": float(h)} for h in heights]

    def features(self, env: dict[str, float]) -> np.ndarray:
        return np.array([env["height"]], dtype=float)

    def start_goal(self, env: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        return self.start.copy(), self.goal.copy()

    def environment_unsafe_sets(self, env: dict[str, float]) -> list[UnsafeSet]:
        """The hurdle of ``env`` grown by ``[validation] min_clearance``, as an unsafe box.

        It reaches ``GROUND_DEPTH`` below the ground, like the optimizer's. A box, so slightly
        conservative at the corners (the grown rectangle is rounded there);
        used by :mod:`pdmp._management` to check generalized motions against the
        environment's own obstacle, exactly at every sampled step.
        """
        center, half = self.hurdle_box(env)
        grown = half + self.config.validation.min_clearance
        lower = center - grown
        lower[1] = -GROUND_DEPTH  # standing on the ground: nothing passes under it
        return [Box(states=STATE_NAMES, lower=tuple(lower), upper=tuple(center + grown),
                    name="hurdle")]

    def hurdle_box(self, env: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """Centre (2,) and half size (2,) of the hurdle rectangle."""
        height = env["height"]
        return (
            np.array([self.config.hurdle.x, height / 2.0]),
            np.array([self.config.hurdle.half_width, height / 2.0]),
        )

    # --------------------------------------------------------------- demonstrations
    def demo_environments(self) -> list[dict[str, float]]:
        return [{"height": float(h)} for h in self.config.demonstrations.heights]

    def unsafe_sets(self) -> list[UnsafeSet]:
        """The unsafe sets of the config's ``[safety]`` table (none without one)."""
        return [] if self.config.safety is None else self.config.safety.sets(self.state_names)

    def make_demonstration(
        self,
        env: dict[str, float],
        unsafe_sets: Sequence[UnsafeSet] = (),
        initial_guess: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One optimal demonstration in ``env``: times (T,), positions (T, 2).

        With ``unsafe_sets`` the path keeps ``[safety] generator_clearance`` from each; planar
        obstacles are passed on the side ``initial_guess`` (T', 2) passes them (the generator of
        :class:`pdmp._management.ManagedScenario`).
        """
        demo = self.config.demonstrations
        safety = self.config.safety
        unsafe_clearance = (SafetyConfig().generator_clearance if safety is None
                            else safety.generator_clearance)
        return optimize_hurdle_path(
            self.start, self.goal, self.config.hurdle.x, self.config.hurdle.half_width,
            env["height"], demo.clearance, demo.duration, demo.n_knots, demo.length_weight,
            unsafe_sets=tuple(unsafe_sets), unsafe_clearance=unsafe_clearance if unsafe_sets
            else 0.0, initial_guess=initial_guess,
        )

    def demonstrations(self, cache_dir: Path | None, progress: bool = True) -> DemoSet:
        """The config's demonstrations; with ``[safety] constrain_demonstrations`` they keep out
        of the unsafe sets, each continuing from the previous one (one homotopy class)."""
        from pdmp._config import config_hash

        settings = {
            "optimizer": OPTIMIZER,
            "robot": to_plain(self.config.robot),
            "hurdle_x": self.config.hurdle.x,
            "half_width": self.config.hurdle.half_width,
            "demonstrations": to_plain(self.config.demonstrations),
        }
        constrained = self.config.safety is not None and self.config.safety.constrain_demonstrations
        unsafe_sets = self.unsafe_sets() if constrained else []
        if constrained:
            settings["unsafe_sets"] = unsafe_sets_to_json(unsafe_sets)
            settings["generator_clearance"] = self.config.safety.generator_clearance
        settings_hash = config_hash(settings)
        path = None
        if cache_dir is not None:
            path = Path(cache_dir) / f"demos-{self.name}-{settings_hash[:16]}.npz"
            cached = load_demos(path, self.name, settings_hash)
            if cached is not None:
                return DemoSet(
                    self.parse_environments(cached["envs"]), cached["times"],
                    cached["positions"], cached["labels"],
                )
        envs = self.demo_environments()
        times, positions = [], []
        from tqdm import tqdm

        for env in tqdm(envs, desc="hurdle-2d demonstrations", disable=not progress, unit="demo"):
            reference = positions[-1] if constrained and positions else None
            t, q = self.make_demonstration(env, unsafe_sets, reference)
            times.append(t)
            positions.append(q)
        if path is not None:
            save_demos(path, self.name, settings_hash, settings,
                       [self.env_to_json(e) for e in envs], times, positions, [])
        return DemoSet(envs, times, positions, [])

    # --------------------------------------------------------------- evaluation
    def clearance(self, env: dict[str, float], positions: np.ndarray) -> np.ndarray:
        """Signed distance (K + 1,) of every trajectory sample to the hurdle."""
        center, half = self.hurdle_box(env)
        return rectangle_sdf(np.asarray(positions, dtype=float)[:, :2], center, half)

    def evaluate(self, env: dict[str, float], positions: np.ndarray) -> Evaluation:
        positions = np.asarray(positions, dtype=float)
        # densify so a fast segment cannot jump the hurdle between two samples
        mids = 0.5 * (positions[1:] + positions[:-1])
        clearance = float(np.min(self.clearance(env, np.vstack([positions, mids]))))
        goal_error = float(np.linalg.norm(positions[-1] - self.goal))
        length = float(path_length_cost(positions[None])[0])
        success = (
            clearance >= self.config.validation.min_clearance
            and goal_error <= self.config.validation.goal_tolerance
        )
        return Evaluation(clearance, goal_error, length, bool(success))

    def draw_environment(self, ax: Any, env: dict[str, float], color: Any) -> None:
        """Draw the hurdle of ``env`` on a matplotlib axis (used by :mod:`planner.plotting`)."""
        from matplotlib.patches import Rectangle

        center, half = self.hurdle_box(env)
        ax.add_patch(Rectangle(tuple(center - half), 2 * half[0], 2 * half[1], facecolor=color,
                               edgecolor="none", alpha=0.35, zorder=2))
