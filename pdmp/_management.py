"""Automatic demonstration management with the style-space safety criterion (thesis 4.2).

The loop, generic over scenarios (:class:`ManagedScenario`):

1. compute the generalized style of every environment of the range (a dense grid or a seeded
   sample, :class:`ManagementSettings`), and the style of every demonstration;
2. find the demonstrations whose motion is unsafe and the environments whose generalized motion
   is unsafe (:class:`pdmp._safety.PrimitiveSafety`, exact at every sampled step);
3. remove the unsafe demonstrations and ask the scenario's generator for new ones with the unsafe
   sets as constraints: at the removed demonstrations' environments, at the unsafe environments
   (spread by farthest-point selection, deepest first) and at the boundary of the safe region
   (safe environments next to unsafe ones);
4. refit and repeat until no style over the range is unsafe, or raise :class:`ManagementError`
   naming what remains unsafe after ``max_iterations`` checks.

Step 2 also catches the thesis's Fig. 4.6 case, where every demonstration is safe and the
generalized motion between them is not: those environments get new demonstrations in step 3.
A scenario may also declare each environment's own obstacles as unsafe sets
(``environment_unsafe_sets``); motions entering them count as unsafe too, so demonstrations
removed or bent around a new set cannot silently break the task itself.

Homotopy classes. A planar unsafe set (a disk in a 2-D position space) splits the motions into
classes (passing over or under it). A regression continuous in the environment cannot join two
demonstrations of different classes without crossing the set, so adding demonstrations between
them never ends. Two rules keep one class: every new demonstration is generated from the nearest
demonstration already made with the unsafe sets (``initial_guess``; for the first one, the
motion it replaces), and from the second iteration on a demonstration recorded before the unsafe
sets were declared that borders a remaining unsafe environment (among its ``neighbours`` nearest
demonstrations) is re-demonstrated with the constraints ("class-conflict"). Only the
demonstrations that need it are recomputed, not the whole set.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pdmp._demos import DemoSet
from pdmp._primitive import GeneralizedPrimitive, learn_primitive
from pdmp._safety import (
    PrimitiveSafety,
    SafetyResult,
    UnsafeSet,
    parse_unsafe_sets,
    trajectory_signed_distances,
)

__all__ = [
    "ManagementSettings",
    "SafetyConfig",
    "ManagedScenario",
    "ManagedDemo",
    "ORIGINS",
    "ManagementError",
    "ManagementResult",
    "manage_demonstrations",
    "check_range",
    "obstacle_distances",
    "demonstration_clearance",
    "validate_safety",
]

log = logging.getLogger(__name__)

#: where a demonstration of the managed set comes from (``ManagedDemo.origin``)
ORIGINS = ("original", "replacement", "class-conflict", "unsafe-environment", "boundary",
           "stricter-clearance")
#: a demonstration made with the unsafe sets whose reproduction is unsafe is made again at most
#: this often, each time with a stricter clearance (each refit changes the basis, too)
_MAX_REGENERATIONS = 2
#: a remade demonstration keeps this many times the clearance of the one it replaces
_CLEARANCE_GROWTH = 2.0
#: and at most this many times the generator's own clearance
_MAX_CLEARANCE_FACTOR = 8.0


# ----------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class ManagementSettings:
    """Knobs of the management loop (the ``[safety.management]`` config table).

    Attributes
    ----------
    sampling : str
        ``"grid"`` (a dense grid over the range; scenarios with few environment parameters) or
        ``"sample"`` (a seeded uniform sample).
    n_environments : int
        Environments of the range checked in every iteration (>= 2).
    seed : int
        Seed of the ``"sample"`` range.
    max_iterations : int
        At most this many checks, each followed by a fix when unsafe (>= 1).
    new_per_iteration : int
        New demonstrations per iteration at unsafe and boundary environments (>= 1;
        replacements of removed demonstrations come on top).
    min_separation : float
        Least distance of a new demonstration's environment to any other, in units of the
        range's span per environment parameter, in (0, 1) (the GP needs distinct inputs).
    neighbours : int
        Demonstrations nearest an unsafe environment that count as bordering it (class-conflict
        rule); 0 means k + 1 for k environment parameters.

    Raises
    ------
    ValueError
        If a field is out of its range or ``sampling`` is unknown.
    """

    sampling: str = "grid"
    n_environments: int = 200
    seed: int = 0
    max_iterations: int = 8
    new_per_iteration: int = 4
    min_separation: float = 0.02
    neighbours: int = 0

    def __post_init__(self) -> None:
        if self.sampling not in ("grid", "sample"):
            raise ValueError(f"sampling: expected 'grid' or 'sample', got {self.sampling!r}")
        if self.n_environments < 2:
            raise ValueError(f"n_environments: need at least 2, got {self.n_environments}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations: need at least 1, got {self.max_iterations}")
        if self.new_per_iteration < 1:
            raise ValueError(f"new_per_iteration: need at least 1, got {self.new_per_iteration}")
        if not 0 < self.min_separation < 1 or not math.isfinite(self.min_separation):
            raise ValueError(f"min_separation: must be in (0, 1), got {self.min_separation!r}")
        if self.neighbours < 0:
            raise ValueError(f"neighbours: must be >= 0, got {self.neighbours}")


@dataclass(frozen=True)
class SafetyConfig:
    """The ``[safety]`` table of a scenario config.

    Attributes
    ----------
    unsafe_sets : list of dict
        The unsafe sets, each a table as read by :func:`parse_unsafe_sets` (checked when built,
        without state names).
    generator_clearance : float
        Metres (or the set's units) the generator keeps from every set, so the PDMP's
        reproduction of a new demonstration stays out too (>= 0).
    constrain_demonstrations : bool
        The scenario's own demonstrations already respect the sets (the demonstrator knew them;
        thesis Fig. 4.6); otherwise they ignore them (a set declared after the demonstrations
        were made; thesis Fig. 4.3).
    management : ManagementSettings
        The loop's settings.

    Raises
    ------
    ValueError
        If an unsafe set is malformed or ``generator_clearance`` is not finite and >= 0.
    """

    unsafe_sets: list[dict[str, Any]] = field(default_factory=list)
    generator_clearance: float = 0.03
    constrain_demonstrations: bool = False
    management: ManagementSettings = field(default_factory=ManagementSettings)

    def __post_init__(self) -> None:
        parse_unsafe_sets(self.unsafe_sets, None, "unsafe_sets")
        clearance = self.generator_clearance
        if not clearance >= 0 or not math.isfinite(clearance):
            raise ValueError(f"generator_clearance: must be finite and >= 0, got {clearance!r}")

    def sets(self, state_names: Sequence[str]) -> list[UnsafeSet]:
        """The unsafe sets, their state names checked against ``state_names``.

        Parameters
        ----------
        state_names : sequence of str
            The scenario's state variables.

        Returns
        -------
        list of UnsafeSet
            The parsed sets.

        Raises
        ------
        ValueError
            If a set names an unknown state (``safety.unsafe_sets[i]...``).
        """
        return parse_unsafe_sets(self.unsafe_sets, state_names, "safety.unsafe_sets")


# ----------------------------------------------------------------------------- the protocol
@runtime_checkable
class ManagedScenario(Protocol):
    """What a scenario gives the loop.

    ``environment_range(count, method, seed)`` returns ``count`` environments covering the
    scenario's whole environment range (``method`` ``"grid"`` or ``"sample"``; a scenario may
    refuse ``"grid"`` when it has many parameters). ``make_demonstration(env, unsafe_sets,
    initial_guess)`` returns ``(times (T,), positions (T, N))`` of a demonstration that keeps out
    of ``unsafe_sets`` or raises ``RuntimeError``/``ValueError``; ``initial_guess`` (T', N) is a
    nearby demonstration to continue from (same duration), so the new one passes the sets the
    same way; a scenario may ignore it.

    Optional: ``environment_unsafe_sets(env) -> list[UnsafeSet]``, the environment's own
    obstacles (they move with the environment, e.g. a hurdle of that height); the loop then also
    treats a generalized motion that enters them as unsafe (the generator already avoids them).
    """

    name: str
    state_names: tuple[str, ...]

    def features(self, env: Any) -> np.ndarray:
        """The environment parameters ``r`` of an environment.

        Parameters
        ----------
        env : Any
            An environment of the scenario.

        Returns
        -------
        np.ndarray, shape (k,)
            Its k environment parameters.
        """

    def start_goal(self, env: Any) -> tuple[np.ndarray, np.ndarray]:
        """Start and goal of the motion in an environment.

        Parameters
        ----------
        env : Any
            An environment of the scenario.

        Returns
        -------
        q0 : np.ndarray, shape (N,)
            The start.
        goal : np.ndarray, shape (N,)
            The goal.
        """

    def env_to_json(self, env: Any) -> dict[str, Any]:
        """An environment as a JSON object, for reports (also its identity in the loop).

        Parameters
        ----------
        env : Any
            An environment of the scenario.

        Returns
        -------
        dict of str to Any
            Plain JSON values; two environments with the same object are the same.
        """

    def primitive_settings(self) -> dict[str, Any]:
        """The keyword arguments of :func:`pdmp.learn_primitive` for this scenario.

        Returns
        -------
        dict of str to Any
            E.g. ``n_phase_points``, ``n_kernels``, ``n_steps``.
        """

    def environment_range(self, count: int, method: str, seed: int) -> list[Any]:
        """Environments covering the scenario's whole environment range.

        Parameters
        ----------
        count : int
            How many.
        method : str
            ``"grid"`` or ``"sample"``; a scenario may refuse ``"grid"`` when it has many
            parameters.
        seed : int
            Seed of the ``"sample"`` range.

        Returns
        -------
        list of Any
            ``count`` environments.
        """

    def make_demonstration(
        self,
        env: Any,
        unsafe_sets: Sequence[UnsafeSet] = (),
        initial_guess: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """A demonstration in ``env`` that keeps out of ``unsafe_sets``.

        Parameters
        ----------
        env : Any
            An environment of the scenario.
        unsafe_sets : sequence of UnsafeSet
            Sets the demonstration must keep out of (each with its ``clearance``, else the
            scenario's ``generator_clearance``).
        initial_guess : np.ndarray, shape (T', N), optional
            A nearby demonstration to continue from (same duration), so the new one passes
            the sets the same way; a scenario may ignore it.

        Returns
        -------
        times : np.ndarray, shape (T,)
            Sample times [s].
        positions : np.ndarray, shape (T, N)
            The demonstration.

        Raises
        ------
        RuntimeError or ValueError
            When the generator finds no such demonstration.
        """


# ----------------------------------------------------------------------------- records
@dataclass
class ManagedDemo:
    """One demonstration of the managed set.

    Attributes
    ----------
    env : Any
        The scenario's environment it was made in.
    times : np.ndarray, shape (T,)
        Sample times [s].
    positions : np.ndarray, shape (T, N)
        The demonstration.
    origin : str
        One of :data:`ORIGINS`: ``original``, ``replacement`` (of an unsafe demonstration, same
        environment), ``class-conflict`` (an original re-demonstrated with the sets),
        ``unsafe-environment``, ``boundary`` or ``stricter-clearance`` (remade with a larger
        clearance after an unsafe reproduction).
    constrained : bool
        Whether it was made with the unsafe sets.
    iteration : int
        When it was added (0 for the originals).
    label : str
        The demonstration's label (e.g. an avoidance class), or "".
    """

    env: Any
    times: np.ndarray
    positions: np.ndarray
    origin: str
    constrained: bool
    iteration: int
    label: str = ""


class ManagementError(RuntimeError):
    """The loop could not make every style over the range safe.

    Parameters
    ----------
    message : str
        What remains unsafe and what was tried.
    remaining : list of dict
        JSON objects of (up to 20) environments that stay unsafe.
    report : dict of str to Any
        The report so far (see :func:`manage_demonstrations`).
    records : sequence of ManagedDemo
        The demonstration set when the loop stopped.

    Attributes
    ----------
    remaining, report, records
        The parameters of the same names (``records`` as a list).
    """

    def __init__(self, message: str, remaining: list[dict[str, Any]],
                 report: dict[str, Any], records: Sequence[ManagedDemo] = ()) -> None:
        super().__init__(message)
        self.remaining = remaining
        self.report = report
        self.records = list(records)


@dataclass
class ManagementResult:
    """The managed primitive and demonstrations, the starting point, and the report.

    Attributes
    ----------
    primitive : GeneralizedPrimitive
        Learned from the managed demonstrations.
    demos : DemoSet
        The managed demonstrations.
    records : list of ManagedDemo
        The same with where each came from.
    report : dict of str to Any
        See :func:`manage_demonstrations`.
    initial_primitive : GeneralizedPrimitive
        Learned from the starting demonstrations.
    initial_demos : DemoSet
        The starting demonstrations.
    range_envs : list of Any
        The environments of the range that were checked.
    """

    primitive: GeneralizedPrimitive
    demos: DemoSet
    records: list[ManagedDemo]
    report: dict[str, Any]
    initial_primitive: GeneralizedPrimitive
    initial_demos: DemoSet
    range_envs: list[Any]


@dataclass
class _Check:
    """One check of a demo set: its primitive and the safety of the range and of the demos.

    ``*_result`` are against the static unsafe sets; ``*_obstacles`` (B,) are the least signed
    distances to each environment's own unsafe sets (inf without any).
    """

    primitive: GeneralizedPrimitive
    range_styles: np.ndarray
    range_result: SafetyResult
    demo_result: SafetyResult
    range_obstacles: np.ndarray
    demo_obstacles: np.ndarray

    @property
    def range_unsafe(self) -> np.ndarray:
        return ~self.range_result.safe | (self.range_obstacles <= 0.0)

    @property
    def demo_unsafe(self) -> np.ndarray:
        return ~self.demo_result.safe | (self.demo_obstacles <= 0.0)

    @property
    def range_depth(self) -> np.ndarray:
        return np.maximum(self.range_result.depth, np.maximum(-self.range_obstacles, 0.0))

    @property
    def demo_depth(self) -> np.ndarray:
        return np.maximum(self.demo_result.depth, np.maximum(-self.demo_obstacles, 0.0))


# ----------------------------------------------------------------------------- helpers
class _Clock:
    def __init__(self) -> None:
        self.totals = {"criterion_s": 0.0, "generator_s": 0.0, "fit_s": 0.0}

    def add(self, key: str, started: float) -> None:
        self.totals[key] += time.perf_counter() - started


def _env_key(scenario: ManagedScenario, env: Any) -> str:
    return json.dumps(scenario.env_to_json(env), sort_keys=True)


def _fit(scenario: ManagedScenario, records: Sequence[ManagedDemo]) -> GeneralizedPrimitive:
    if len(records) < 2:
        raise ValueError(f"demonstrations: a PDMP needs at least 2, {len(records)} left")
    env_params = np.array([scenario.features(r.env) for r in records], dtype=float)
    return learn_primitive([r.times for r in records], [r.positions for r in records],
                           env_params, **scenario.primitive_settings())


def _starts_goals(scenario: ManagedScenario, envs: Sequence[Any]) -> tuple[np.ndarray, ...]:
    pairs = [scenario.start_goal(env) for env in envs]
    return (np.array([p[0] for p in pairs], dtype=float),
            np.array([p[1] for p in pairs], dtype=float))


def check_range(
    scenario: ManagedScenario,
    primitive: GeneralizedPrimitive,
    unsafe_sets: Sequence[UnsafeSet],
    envs: Sequence[Any],
    margins: bool = False,
) -> tuple[np.ndarray, SafetyResult]:
    """Generalized styles of ``envs`` and their safety (steps 1 and 2 of the loop).

    Parameters
    ----------
    scenario : ManagedScenario
        Features, start and goal of an environment.
    primitive : GeneralizedPrimitive
        The primitive to check.
    unsafe_sets : sequence of UnsafeSet
        The static unsafe sets.
    envs : sequence of Any
        B environments of the scenario.
    margins : bool
        Also compute the exact style-space margins.

    Returns
    -------
    styles : np.ndarray, shape (B, L)
        The generalized styles.
    result : SafetyResult
        Their safety against ``unsafe_sets``.
    """
    safety = PrimitiveSafety(primitive, unsafe_sets, scenario.state_names)
    features = np.array([scenario.features(env) for env in envs], dtype=float)
    q0, goal = _starts_goals(scenario, envs)
    return safety.evaluate_environments(features, q0, goal, margins=margins)


def obstacle_distances(
    scenario: Any,
    primitive: GeneralizedPrimitive,
    envs: Sequence[Any],
    styles: np.ndarray,
    durations_s: np.ndarray,
) -> np.ndarray:
    """Least signed distance of each style's motion to its environment's own unsafe sets.

    Uses the scenario's optional ``environment_unsafe_sets(env)`` (obstacles that depend on the
    environment, e.g. the hurdle of that height); inf for a scenario without it. Exact at every
    sampled step of the closed form, like the static criterion.

    Parameters
    ----------
    scenario : Any
        A :class:`ManagedScenario`, with or without ``environment_unsafe_sets``.
    primitive : GeneralizedPrimitive
        Supplies the closed forms.
    envs : sequence of Any
        B environments.
    styles : np.ndarray, shape (B, L)
        The style of each environment's motion.
    durations_s : np.ndarray, shape (B,)
        The duration of each motion [s].

    Returns
    -------
    np.ndarray, shape (B,)
        The least signed distance over every step and set, in the sets' units (<= 0: unsafe;
        inf for an environment without its own sets).
    """
    out = np.full(len(envs), np.inf)
    if not hasattr(scenario, "environment_unsafe_sets"):
        return out
    for b, env in enumerate(envs):
        env_sets = scenario.environment_unsafe_sets(env)
        if not env_sets:
            continue
        closed = primitive.closed_form(float(durations_s[b]))
        q0, goal = scenario.start_goal(env)
        positions = closed.positions(styles[b], q0, goal)
        velocities = closed.velocities(styles[b], q0, goal)
        distances = trajectory_signed_distances(env_sets, scenario.state_names, positions,
                                                velocities)
        out[b] = min(float(np.min(values)) for values in distances.values())
    return out


def _check(scenario: ManagedScenario, records: Sequence[ManagedDemo],
           unsafe_sets: Sequence[UnsafeSet], range_envs: Sequence[Any],
           clock: _Clock) -> _Check:
    started = time.perf_counter()
    primitive = _fit(scenario, records)
    clock.add("fit_s", started)
    started = time.perf_counter()
    styles, range_result = check_range(scenario, primitive, unsafe_sets, range_envs,
                                       margins=True)
    safety = PrimitiveSafety(primitive, unsafe_sets, scenario.state_names)
    demo_envs = [r.env for r in records]
    q0, goal = _starts_goals(scenario, demo_envs)
    pdmp = primitive.pdmp
    demo_result = safety.evaluate_styles(pdmp.style_matrix_, pdmp.durations_, q0, goal)
    range_durations = np.array([primitive.duration_for(scenario.features(env))
                                for env in range_envs])
    range_obstacles = obstacle_distances(scenario, primitive, range_envs, styles,
                                         range_durations)
    demo_obstacles = obstacle_distances(scenario, primitive, demo_envs, pdmp.style_matrix_,
                                        pdmp.durations_)
    clock.add("criterion_s", started)
    return _Check(primitive, styles, range_result, demo_result, range_obstacles, demo_obstacles)


def _velocities(times: np.ndarray, positions: np.ndarray) -> np.ndarray:
    return np.gradient(positions, times, axis=0)


def demonstration_clearance(
    scenario: ManagedScenario, unsafe_sets: Sequence[UnsafeSet], times: np.ndarray,
    positions: np.ndarray,
) -> dict[str, float]:
    """Least signed distance of a raw demonstration (its samples) to each unsafe set.

    Velocities, for sets over them, are the finite-difference gradient of the samples.

    Parameters
    ----------
    scenario : ManagedScenario
        Features, start and goal of an environment.
    unsafe_sets : sequence of UnsafeSet
        The sets.
    times : np.ndarray, shape (T,)
        Sample times [s].
    positions : np.ndarray, shape (T, N)
        The demonstration.

    Returns
    -------
    dict of str to float
        Each set's label to the least signed distance, in the set's units (<= 0: unsafe).
    """
    distances = trajectory_signed_distances(unsafe_sets, scenario.state_names, positions,
                                            _velocities(times, positions))
    return {name: float(values.min()) for name, values in distances.items()}


def _farthest_points(candidates: np.ndarray, points: np.ndarray, priority: np.ndarray,
                     taken: list[np.ndarray], budget: int, min_separation: float) -> list[int]:
    """Up to ``budget`` candidate indices, highest priority first, then farthest-point spread.

    ``points`` (B, k) are normalized environment parameters; a pick keeps ``min_separation``
    from every point in ``taken`` and from the other picks.
    """
    chosen: list[int] = []
    anchors = [np.asarray(t, dtype=float) for t in taken]
    remaining = list(candidates)
    while remaining and len(chosen) < budget:
        rem = np.array(remaining)
        if anchors:
            gaps = np.min(np.linalg.norm(points[rem][:, None, :] - np.array(anchors)[None],
                                         axis=2), axis=1)
        else:
            gaps = np.full(len(rem), np.inf)
        allowed = gaps >= min_separation
        if not np.any(allowed):
            break
        if not chosen:  # the first pick: the most critical environment
            score = np.where(allowed, priority[rem], -np.inf)
        else:  # then spread over the region
            score = np.where(allowed, gaps, -np.inf)
        best = int(rem[int(np.argmax(score))])
        chosen.append(best)
        anchors.append(points[best])
        remaining.remove(best)
    return chosen


# ----------------------------------------------------------------------------- the loop
def manage_demonstrations(
    scenario: ManagedScenario,
    demos: DemoSet,
    unsafe_sets: Sequence[UnsafeSet],
    settings: ManagementSettings | None = None,
    constrained: bool = False,
    progress: bool = False,
    seeds: Sequence[ManagedDemo] = (),
) -> ManagementResult:
    """Run the management loop (thesis 4.2) until no style over the environment range is unsafe.

    Parameters
    ----------
    scenario : ManagedScenario
        Environment range, features, start/goal and the demonstration generator.
    demos : DemoSet
        The starting demonstrations.
    unsafe_sets : sequence of UnsafeSet
        The unsafe sets, in the scenario's state variables (at least one).
    settings : ManagementSettings, optional
        The loop's knobs (default ``ManagementSettings()``).
    constrained : bool
        The starting demonstrations were made with these unsafe sets.
    progress : bool
        Log each iteration at INFO level.
    seeds : sequence of ManagedDemo
        Demonstrations already made with the unsafe sets elsewhere (e.g. a scenario's
        replacements of another class's unsafe demonstrations, which could not be made in that
        class), joined to the starting set as they are (their origin, ``constrained`` and label
        kept); ``demos`` may then hold fewer than 2.

    Returns
    -------
    ManagementResult
        Its ``report`` holds ``removed`` and ``added`` (counts) with ``removed_demos`` /
        ``added_demos`` (environment, reason, iteration), ``iterations``, ``initial_unsafe`` and
        ``final_unsafe`` (unsafe environments of the range at the first and last check),
        ``initial_unsafe_demos``, ``final_demos``, ``range_environments``, ``sampling``,
        ``criterion_s``, ``generator_s``, ``fit_s`` [s], ``final_min_margin`` (least style-space
        margin over the range), ``generator_failures`` and ``history``.

    Raises
    ------
    ValueError
        If ``unsafe_sets`` is empty.
    TypeError
        If ``scenario`` lacks the :class:`ManagedScenario` methods.
    ManagementError
        When unsafe environments remain after ``max_iterations`` checks, fewer than 2
        demonstrations are left, or the generator cannot produce a safe demonstration and
        nothing else can be done.
    """
    settings = settings or ManagementSettings()
    unsafe_sets = list(unsafe_sets)
    if not unsafe_sets:
        raise ValueError("unsafe_sets: nothing to manage, no unsafe set given")
    if not isinstance(scenario, ManagedScenario):
        raise TypeError(f"scenario: {type(scenario).__name__} lacks the ManagedScenario methods")
    range_envs = scenario.environment_range(settings.n_environments, settings.sampling,
                                            settings.seed)
    range_features = np.array([scenario.features(env) for env in range_envs], dtype=float)
    low, high = range_features.min(axis=0), range_features.max(axis=0)
    span = np.where(high - low > 0, high - low, 1.0)

    def normalized(features: np.ndarray) -> np.ndarray:
        return (np.asarray(features, dtype=float) - low) / span

    range_points = normalized(range_features)
    n_features = range_features.shape[1]
    neighbours = settings.neighbours or n_features + 1
    labels = list(demos.labels) if len(demos.labels) == len(demos) else [""] * len(demos)
    records = [ManagedDemo(env, np.asarray(t, dtype=float), np.asarray(q, dtype=float),
                           "original", constrained, 0, label)
               for env, t, q, label in zip(demos.envs, demos.times, demos.positions, labels,
                                           strict=True)]
    records += [replace(seed, times=np.asarray(seed.times, dtype=float),
                        positions=np.asarray(seed.positions, dtype=float)) for seed in seeds]
    clock = _Clock()
    removed: list[dict[str, Any]] = []
    added: list[dict[str, Any]] = []
    failures: list[dict[str, Any]] = []
    history: list[dict[str, Any]] = []
    regenerated: dict[str, int] = {}  # environment -> regenerations after an unsafe reproduction
    clearances: dict[str, float] = {}  # environment -> factor on the generator clearance
    base_clearance = _base_clearance(scenario)
    initial: _Check | None = None
    report: dict[str, Any] = {}

    def build_report(check: _Check, iterations: int) -> dict[str, Any]:
        margin = check.range_result.margin
        return {
            "removed": len(removed),
            "added": len(added),
            "iterations": iterations,
            "initial_unsafe": history[0]["unsafe_environments"] if history else None,
            "initial_unsafe_demos": list(history[0]["unsafe_demos"]) if history else [],
            "final_unsafe": int(np.sum(check.range_unsafe)),
            "final_demos": len(records),
            "final_min_margin": float(np.min(margin)) if margin is not None else None,
            "range_environments": len(range_envs),
            "sampling": settings.sampling,
            "criterion_s": clock.totals["criterion_s"],
            "generator_s": clock.totals["generator_s"],
            "fit_s": clock.totals["fit_s"],
            "removed_demos": removed,
            "added_demos": added,
            "generator_failures": failures,
            "history": history,
        }

    check = None
    for iteration in range(1, settings.max_iterations + 1):
        check = _check(scenario, records, unsafe_sets, range_envs, clock)
        if initial is None:
            initial = check
        unsafe_envs = np.flatnonzero(check.range_unsafe)
        unsafe_demos = np.flatnonzero(check.demo_unsafe)
        by_set = {unsafe_set.label: int(np.sum(check.range_result.unsafe_step_count[:, k] > 0))
                  for k, unsafe_set in enumerate(unsafe_sets)}
        by_set["environment obstacles"] = int(np.sum(check.range_obstacles <= 0.0))
        history.append({
            "iteration": iteration,
            "demos": len(records),
            "unsafe_environments": int(len(unsafe_envs)),
            "unsafe_by_set": by_set,
            "unsafe_demos": [scenario.env_to_json(records[m].env) for m in unsafe_demos],
            "min_margin": float(np.min(check.range_result.margin)),
        })
        if progress:
            log.info("iteration %d: %d demos, %d of %d environments unsafe, %d unsafe demos",
                     iteration, len(records), len(unsafe_envs), len(range_envs),
                     len(unsafe_demos))
        if len(unsafe_envs) == 0 and len(unsafe_demos) == 0:
            report = build_report(check, iteration)
            break
        if iteration == settings.max_iterations:
            report = build_report(check, iteration)
            remaining = [scenario.env_to_json(range_envs[i]) for i in unsafe_envs[:20]]
            entered = [name for name, count in by_set.items() if count]
            failed = ""
            if failures:
                failed = (f"; the generator failed {len(failures)} time(s), e.g. "
                          + "; ".join(f"{f['env']}: {f['error']}" for f in failures[-3:]))
            raise ManagementError(
                f"demonstration management did not converge in {settings.max_iterations} "
                f"iterations: {len(unsafe_envs)} of {len(range_envs)} environments of the range "
                f"and {len(unsafe_demos)} demonstrations remain unsafe (sets entered: "
                f"{', '.join(entered) or 'none'}); e.g. {remaining[:5]}; tried: "
                f"{_tried(removed, added)}{failed}",
                remaining, report, records,
            )
        progress_made = _fix(
            scenario, records, check, unsafe_sets, unsafe_envs, unsafe_demos, range_envs,
            range_points, normalized, neighbours, settings, iteration, clock, removed, added,
            failures, regenerated, clearances, base_clearance,
        )
        if len(records) < 2:
            report = build_report(check, iteration)
            raise ManagementError(
                f"only {len(records)} safe demonstration(s) left after removing the unsafe ones "
                "and the generator produced no replacement; a PDMP needs at least 2: "
                + "; ".join(f"{f['env']}: {f['error']}" for f in failures[-5:]),
                [scenario.env_to_json(range_envs[i]) for i in unsafe_envs[:20]], report,
                records,
            )
        if not progress_made:
            report = build_report(check, iteration)
            remaining = [scenario.env_to_json(range_envs[i]) for i in unsafe_envs[:20]]
            detail = "; ".join(f"{f['env']}: {f['error']}" for f in failures
                               if f["iteration"] == iteration) or (
                "nothing left to try (no demonstration is unsafe and every unsafe environment "
                "lies within min_separation of a demonstration remade at the largest clearance)")
            raise ManagementError(
                "the demonstration generator could not produce a safe demonstration for any "
                "unsafe environment; tried, per environment, each initial guess, a stricter "
                "clearance and a neighbouring environment"
                f" ({len(unsafe_envs)} of {len(range_envs)} unsafe, "
                f"{len(unsafe_demos)} unsafe demonstrations): {detail}",
                remaining, report, records,
            )
    assert check is not None and initial is not None
    final_demos = DemoSet([r.env for r in records], [r.times for r in records],
                          [r.positions for r in records],
                          [r.label for r in records] if demos.labels else [])
    return ManagementResult(check.primitive, final_demos, records, report, initial.primitive,
                            demos, list(range_envs))


def _fix(
    scenario: ManagedScenario,
    records: list[ManagedDemo],
    check: _Check,
    unsafe_sets: list[UnsafeSet],
    unsafe_envs: np.ndarray,
    unsafe_demos: np.ndarray,
    range_envs: Sequence[Any],
    range_points: np.ndarray,
    normalized: Any,
    neighbours: int,
    settings: ManagementSettings,
    iteration: int,
    clock: _Clock,
    removed: list[dict[str, Any]],
    added: list[dict[str, Any]],
    failures: list[dict[str, Any]],
    regenerated: dict[str, int],
    clearances: dict[str, float],
    base_clearance: float,
) -> bool:
    """Step 3: remove, replace and add demonstrations in place. Returns whether anything changed.

    ``regenerated`` counts, per environment, how often a demonstration made with the sets had to
    be made again; ``clearances`` holds the factor on the generator clearance each environment's
    demonstration is made with (1 unless remade stricter).
    """
    demo_points = normalized(np.array([scenario.features(r.env) for r in records]))
    requests: list[tuple[Any, str, np.ndarray | None]] = []  # env, origin, fallback guess
    to_remove: set[int] = set()
    depth = check.demo_depth
    for m in sorted(unsafe_demos, key=lambda m: -depth[m]):
        record = records[m]
        key = _env_key(scenario, record.env)
        regenerated[key] = regenerated.get(key, 0) + (1 if record.constrained else 0)
        if regenerated[key] > _MAX_REGENERATIONS:
            clearance = demonstration_clearance(scenario, unsafe_sets, record.times,
                                                record.positions)
            failures.append({
                "env": scenario.env_to_json(record.env), "iteration": iteration,
                "error": "the demonstration made with the unsafe sets is unsafe again as the "
                         "PDMP reproduces it, although it clears them by "
                         f"{min(clearance.values()):.3g}; the basis is too poor for the set "
                         "(raise [primitive] energy_threshold) or the generator's clearance too "
                         "small"})
        else:
            if record.constrained:  # its reproduction was unsafe: keep farther from the sets
                clearances[key] = min(clearances.get(key, 1.0) * _CLEARANCE_GROWTH,
                                      _MAX_CLEARANCE_FACTOR)
            requests.append((record.env, "replacement", record.positions))
        to_remove.add(int(m))
        removed.append({"env": scenario.env_to_json(record.env), "reason": "unsafe",
                        "origin": record.origin, "iteration": iteration})
    if iteration > 1 and len(unsafe_envs):
        # class-conflict: originals made without the sets that border a remaining unsafe region
        gaps = np.linalg.norm(range_points[unsafe_envs][:, None, :] - demo_points[None], axis=2)
        nearest = np.argsort(gaps, axis=1)[:, :neighbours]
        for m in sorted(set(nearest.ravel().tolist())):
            record = records[m]
            if record.constrained or m in to_remove:
                continue
            requests.append((record.env, "class-conflict", record.positions))
            to_remove.add(m)
            removed.append({"env": scenario.env_to_json(record.env), "reason": "class-conflict",
                            "origin": record.origin, "iteration": iteration})
    kept_points = [demo_points[m] for m in range(len(records)) if m not in to_remove]
    request_points = [normalized(scenario.features(env)) for env, _, _ in requests]
    # new environments: spread over the unsafe region, deepest first
    budget_unsafe = math.ceil(settings.new_per_iteration / 2)
    depth_range = check.range_depth
    picks = _farthest_points(unsafe_envs, range_points, depth_range,
                             kept_points + request_points, budget_unsafe,
                             settings.min_separation)
    for i in picks:
        requests.append((range_envs[i], "unsafe-environment", None))
        request_points.append(range_points[i])
    # the boundary of the safe region: safe environments with an unsafe neighbour in the range
    safe_envs = np.flatnonzero(~check.range_unsafe)
    if len(safe_envs) and len(unsafe_envs):
        gaps = np.linalg.norm(range_points[safe_envs][:, None, :]
                              - range_points[None, :, :], axis=2)
        order = np.argsort(gaps, axis=1)[:, 1:2 * len(range_points[0]) + 1]
        bordering = np.any(check.range_unsafe[order], axis=1)
        boundary = safe_envs[bordering]
        closeness = -np.min(np.linalg.norm(range_points[boundary][:, None, :]
                                           - range_points[unsafe_envs][None], axis=2), axis=1)
        budget = settings.new_per_iteration - len(picks)
        priority = np.full(len(range_points), -np.inf)
        priority[boundary] = closeness  # the first boundary pick: nearest the unsafe region
        for i in _farthest_points(boundary, range_points, priority,
                                  kept_points + request_points, budget,
                                  settings.min_separation):
            requests.append((range_envs[i], "boundary", None))
            request_points.append(range_points[i])
    if not requests and len(unsafe_envs):
        # The stall the separation rule can cause: every unsafe environment lies within
        # min_separation of a demonstration, and no demonstration is unsafe itself, so there is
        # nowhere to add one. The motions between those demonstrations come too close to the
        # sets: remake the nearest ones with a stricter clearance.
        requests.extend(_stricter_requests(scenario, records, unsafe_envs, range_points,
                                           demo_points, depth_range, clearances, settings,
                                           iteration, removed, to_remove, failures))
    # generate, each from the nearest demonstration already made with the unsafe sets
    constrained_pool = [(normalized(scenario.features(r.env)), r.positions)
                        for m, r in enumerate(records) if r.constrained and m not in to_remove]
    new_records: list[ManagedDemo] = []
    taken_points = [demo_points[m] for m in range(len(records)) if m not in to_remove]
    # a neighbour chosen for a request that failed must also keep away from the requests still
    # to come: one of them may be that very environment (two demonstrations at one environment
    # make the kernel matrix singular)
    pending_points = [normalized(scenario.features(env)) for env, _, _ in requests]
    for index, (env, origin, fallback) in enumerate(requests):
        point = pending_points[index]
        guesses: list[tuple[str, np.ndarray | None]] = []
        if constrained_pool:
            order = np.argsort([float(np.linalg.norm(point - p)) for p, _ in constrained_pool],
                               kind="stable")
            guesses.append(("nearest safe demonstration", constrained_pool[int(order[0])][1]))
            if len(order) > 1:
                guesses.append(("second-nearest safe demonstration",
                                constrained_pool[int(order[1])][1]))
        if fallback is not None:
            guesses.append(("the motion it replaces", fallback))
        guesses.append(("the generalized motion",
                        _generalized_positions(scenario, check.primitive, env)))
        factor = clearances.get(_env_key(scenario, env), 1.0)
        started = time.perf_counter()
        made, attempts = _generate(scenario, env, unsafe_sets, guesses, factor, base_clearance)
        if made is None and origin in ("unsafe-environment", "boundary"):
            # a neighbouring environment of the range, at least min_separation from the others
            neighbour = _neighbour(range_points, point,
                                   taken_points + pending_points[index + 1:],
                                   settings.min_separation)
            if neighbour is None:
                attempts.append("neighbouring environment: none of the range keeps "
                                "min_separation from the demonstrations")
            else:
                near_env = range_envs[neighbour]
                made, near_attempts = _generate(scenario, near_env, unsafe_sets, guesses, factor,
                                                base_clearance)
                if made is None:
                    attempts.append(f"neighbouring environment {scenario.env_to_json(near_env)}: "
                                    + "; ".join(near_attempts))
                else:
                    env, point = near_env, range_points[neighbour]
                    made = (made[0], made[1], f"neighbouring environment, {made[2]}")
        clock.add("generator_s", started)
        if made is None:
            failures.append({"env": scenario.env_to_json(env), "iteration": iteration,
                             "origin": origin, "error": "; ".join(attempts)})
            continue
        times, positions, strategy = made
        new_records.append(ManagedDemo(env, np.asarray(times, dtype=float),
                                       np.asarray(positions, dtype=float), origin, True,
                                       iteration))
        constrained_pool.append((point, np.asarray(positions, dtype=float)))
        taken_points.append(point)
        regenerated.setdefault(_env_key(scenario, env), 0)
        added.append({"env": scenario.env_to_json(env), "reason": origin,
                      "iteration": iteration, "strategy": strategy})
    survivors = [r for m, r in enumerate(records) if m not in to_remove]
    records[:] = survivors + new_records
    return bool(new_records) or bool(to_remove)


def _tried(removed: list[dict[str, Any]], added: list[dict[str, Any]]) -> str:
    """What the loop did, for an error: demonstrations removed, and those added by request
    (unsafe environment, boundary, replacement, stricter...) and by the strategy that made them
    (which initial guess, which clearance)."""
    def counted(items: list[str]) -> str:
        return ", ".join(f"{count} {name}" for name, count in Counter(items).items()) or "none"

    return (f"{len(removed)} demonstration(s) removed, {len(added)} added (by request: "
            f"{counted([str(a['reason']) for a in added])}; by strategy: "
            f"{counted([str(a['strategy']) for a in added])})")


def _base_clearance(scenario: Any) -> float:
    """The generator's own clearance from the unsafe sets (the ``[safety]`` table's)."""
    for owner in (scenario, getattr(scenario, "scenario", None)):
        safety = getattr(getattr(owner, "config", None), "safety", None)
        if safety is not None and hasattr(safety, "generator_clearance"):
            return float(safety.generator_clearance)
    return SafetyConfig().generator_clearance


def _with_clearance(unsafe_sets: Sequence[UnsafeSet], factor: float,
                    base: float) -> list[UnsafeSet]:
    """The sets with ``factor`` times their generator clearance (the set itself unchanged)."""
    if factor == 1.0:
        return list(unsafe_sets)
    return [replace(unsafe_set, clearance=factor * (base if unsafe_set.clearance is None
                                                    else unsafe_set.clearance))
            for unsafe_set in unsafe_sets]


def _generate(
    scenario: ManagedScenario,
    env: Any,
    unsafe_sets: Sequence[UnsafeSet],
    guesses: Sequence[tuple[str, np.ndarray | None]],
    factor: float,
    base: float,
) -> tuple[tuple[np.ndarray, np.ndarray, str] | None, list[str]]:
    """A safe demonstration at ``env``, trying each initial guess, then a stricter clearance.

    Returns ``((times, positions, strategy), attempts)`` or ``(None, attempts)``; ``attempts``
    says what each try did and why it failed.
    """
    attempts: list[str] = []
    tries = [(name, guess, factor) for name, guess in guesses]
    stricter = min(factor * _CLEARANCE_GROWTH, _MAX_CLEARANCE_FACTOR)
    if stricter > factor and guesses:
        tries.append((guesses[0][0], guesses[0][1], stricter))
    for name, guess, scale in tries:
        strategy = f"from {name}" + (f", clearance x{scale:g}" if scale != 1.0 else "")
        try:
            times, positions = scenario.make_demonstration(
                env, _with_clearance(unsafe_sets, scale, base), guess)
            clearance = demonstration_clearance(scenario, unsafe_sets, times, positions)
            entered = [label for label, value in clearance.items() if value <= 0.0]
            if entered:
                raise RuntimeError(f"its demonstration enters {', '.join(entered)}")
        except (RuntimeError, ValueError) as error:
            attempts.append(f"{strategy}: {error}")
            continue
        return (times, positions, strategy), attempts
    if not tries:
        attempts.append("no initial guess to start from")
    return None, attempts


def _neighbour(points: np.ndarray, point: np.ndarray, taken: Sequence[np.ndarray],
               min_separation: float) -> int | None:
    """The range environment nearest ``point`` (not itself) that keeps ``min_separation``."""
    gaps = np.linalg.norm(points - point, axis=1)
    if taken:
        spacing = np.min(np.linalg.norm(points[:, None, :] - np.array(taken)[None], axis=2),
                         axis=1)
    else:
        spacing = np.full(len(points), np.inf)
    allowed = (spacing >= min_separation) & (gaps > 0.0)
    if not np.any(allowed):
        return None
    return int(np.flatnonzero(allowed)[np.argmin(gaps[allowed])])


def _stricter_requests(
    scenario: ManagedScenario,
    records: list[ManagedDemo],
    unsafe_envs: np.ndarray,
    range_points: np.ndarray,
    demo_points: np.ndarray,
    depth: np.ndarray,
    clearances: dict[str, float],
    settings: ManagementSettings,
    iteration: int,
    removed: list[dict[str, Any]],
    to_remove: set[int],
    failures: list[dict[str, Any]],
) -> list[tuple[Any, str, np.ndarray | None]]:
    """Remake the demonstrations nearest the deepest unsafe environments, farther from the sets.

    Each unsafe environment (deepest first, ``new_per_iteration`` of them) names its two
    nearest demonstrations (one on each side, on a 1-D range); each is remade with
    ``_CLEARANCE_GROWTH`` times the clearance it was made with, up to ``_MAX_CLEARANCE_FACTOR``.
    """
    requests: list[tuple[Any, str, np.ndarray | None]] = []
    order = sorted(unsafe_envs.tolist(), key=lambda i: (-depth[i], i))
    for i in order[:settings.new_per_iteration]:
        gaps = np.linalg.norm(demo_points - range_points[i], axis=1)
        for m in np.argsort(gaps, kind="stable")[:2]:
            m = int(m)
            if m in to_remove:
                continue
            record = records[m]
            key = _env_key(scenario, record.env)
            factor = clearances.get(key, 1.0) * _CLEARANCE_GROWTH
            if factor > _MAX_CLEARANCE_FACTOR:
                failures.append({
                    "env": scenario.env_to_json(record.env), "iteration": iteration,
                    "origin": record.origin,
                    "error": f"stricter clearance: already remade with x{clearances[key]:g} the "
                             "generator clearance, the most allowed, and the motion next to it "
                             "is still unsafe"})
                continue
            clearances[key] = factor
            requests.append((record.env, "stricter-clearance", record.positions))
            to_remove.add(m)
            removed.append({"env": scenario.env_to_json(record.env),
                            "reason": "stricter-clearance", "origin": record.origin,
                            "iteration": iteration})
    return requests


def _generalized_positions(scenario: ManagedScenario, primitive: GeneralizedPrimitive,
                           env: Any) -> np.ndarray:
    q0, goal = scenario.start_goal(env)
    return primitive.plan(scenario.features(env), q0, goal).positions


# ----------------------------------------------------------------------------- validation
def validate_safety(
    scenario: Any,
    primitive: GeneralizedPrimitive,
    unsafe_sets: Sequence[UnsafeSet],
    n_envs: int,
    seed: int,
) -> dict[str, Any]:
    """Plan ``n_envs`` random held-out environments; count unsafe motions and scenario failures.

    Uses the scenario's ``sample_environments`` and, when it has one, ``evaluate`` (obstacle
    clearance and goal): ``unsafe`` counts motions entering an unsafe set (exact, every step),
    ``failures`` motions the scenario's own evaluation rejects.

    Parameters
    ----------
    scenario : Any
        A :class:`ManagedScenario` with ``sample_environments(count, rng)`` and optionally
        ``evaluate(env, positions) -> Evaluation``.
    primitive : GeneralizedPrimitive
        The primitive to validate.
    unsafe_sets : sequence of UnsafeSet
        The static unsafe sets.
    n_envs : int
        Environments to sample (>= 1).
    seed : int
        Seed of ``np.random.default_rng`` for the sample.

    Returns
    -------
    dict of str to Any
        ``envs``, ``seed``, ``unsafe`` and ``failures`` (counts), ``min_clearance_m`` (inf
        without ``evaluate``), ``min_unsafe_set_distance`` and ``unsafe_examples`` (up to 10
        environments as JSON).

    Raises
    ------
    ValueError
        If ``n_envs < 1``.
    """
    if n_envs < 1:
        raise ValueError(f"validate: need at least 1 environment, got {n_envs}")
    envs = scenario.sample_environments(n_envs, np.random.default_rng(seed))
    _, result = check_range(scenario, primitive, unsafe_sets, envs)
    failures = 0
    min_clearance = math.inf
    if hasattr(scenario, "evaluate"):
        for env in envs:
            q0, goal = scenario.start_goal(env)
            plan = primitive.plan(scenario.features(env), q0, goal)
            evaluation = scenario.evaluate(env, plan.positions)
            failures += int(not evaluation.success)
            min_clearance = min(min_clearance, evaluation.clearance_m)
    unsafe = np.flatnonzero(~result.safe)
    return {
        "envs": n_envs,
        "seed": seed,
        "unsafe": int(len(unsafe)),
        "failures": failures,
        "min_clearance_m": min_clearance,
        "min_unsafe_set_distance": float(np.min(result.signed_distance)),
        "unsafe_examples": [scenario.env_to_json(envs[i]) for i in unsafe[:10]],
    }
