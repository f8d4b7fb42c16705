"""Demonstration management (thesis 4.3.2) of the aerial scenario, one homotopy class at a time.

:meth:`planner.scenarios.aerial.scenario.AerialTransport.manage_demonstrations` runs
:func:`pdmp._management.manage_demonstrations` once per class against the ``[safety]`` unsafe
sets, with :class:`ClassDemonstrator` as the generator (OMPL with the unsafe sets as obstacles,
walled into the class and onto the side of the set the loop continues from, or the side a
side-class names), so classes never mix there either (:func:`manage_classes`; with ``[classes]
split_by_unsafe_side`` the classes are side-classes, :mod:`.sides`, which may be seeded and
retired); :class:`ClassManagement` holds the outcome. The demonstrations it plans
(failures too) are cached as ``aerial-transport-managed-<key>.npz``
(:func:`.demos.save_managed_demo`) in ``write_dir``; the ones the thesis 4.3.2 run needs ship
read-only in the package's ``data/``, which is searched first and never written.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._classified import ClassifiedPrimitive
from pdmp._management import (
    ManagedDemo,
    ManagementError,
    ManagementResult,
    ManagementSettings,
    demonstration_clearance,
    manage_demonstrations,
)
from pdmp._safety import BodyCylinder as SafetyBodyCylinder
from pdmp._safety import Cylinder as SafetyCylinder
from pdmp._safety import UnsafeSet
from planner.scenarios.aerial.config import STATE_NAMES
from planner.scenarios.aerial.demos import (
    avoidance_label,
    committed_cache_dir,
    demo_settings_hash,
    load_managed_demo,
    managed_demo_path,
    plan_demonstration,
    save_managed_demo,
    split_label,
)
from planner.scenarios.aerial.environment import (
    FEATURE_NAMES,
    obstacle_to_json,
    parse_environment,
    primary_obstacle,
)
from planner.scenarios.aerial.geometry import Box, Cylinder
from planner.scenarios.aerial.sides import (
    base_class,
    direction_of,
    opposite_labels,
    parse_side_label,
    pillar_side,
    side_pillars,
)
from planner.scenarios.base import DemoSet

__all__ = ["ClassManagement", "ClassDemonstrator", "manage_classes"]


@dataclasses.dataclass
class ClassManagement:
    """Per-class demonstration management: the managed per-class primitive, each class's
    :class:`pdmp._management.ManagementResult`, how many demonstrations OMPL planned (the
    others came from the cache) and the names of the cache files the generator used."""

    primitive: ClassifiedPrimitive
    results: dict[str, ManagementResult]
    planned: dict[str, int] = dataclasses.field(default_factory=dict)
    cache_files: list[str] = dataclasses.field(default_factory=list)
    #: side-class -> what seeded it (:func:`manage_classes`): the environments, and the class
    #: whose unsafe demonstration there could not be replaced on its own side
    seeded: dict[str, list[dict[str, Any]]] = dataclasses.field(default_factory=dict)
    #: the seeding tries that failed on every side (environment, class, errors)
    seed_failures: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    #: side-classes given up (:func:`manage_classes`) -> the loop's error, its unsafe
    #: environments per iteration ``(iteration, demos, unsafe)``, its demonstrations, failures
    retired: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)

    @property
    def demos(self) -> DemoSet:
        """All managed demonstrations, class after class, with their labels."""
        envs, times, positions, labels = [], [], [], []
        for label, result in self.results.items():
            for record in result.records:
                envs.append(record.env)
                times.append(record.times)
                positions.append(record.positions)
                labels.append(record.label or label)
        return DemoSet(envs, times, positions, labels)

    @property
    def records(self) -> list[ManagedDemo]:
        return [record for result in self.results.values() for record in result.records]

    def report(self) -> dict[str, Any]:
        """Per-class counts and the totals (removed, added, unsafe before and after)."""
        keys = ("removed", "added", "iterations", "initial_unsafe", "final_unsafe",
                "final_demos", "criterion_s", "generator_s")
        per_class = {label: {key: result.report[key] for key in keys}
                     | {"initial_unsafe_demos": len(result.report["initial_unsafe_demos"]),
                        "seeded": len(self.seeded.get(label, ()))}
                     for label, result in self.results.items()}
        totals = {key: sum(entry[key] or 0 for entry in per_class.values())
                  for key in ("removed", "added", "initial_unsafe", "final_unsafe",
                              "final_demos", "initial_unsafe_demos", "seeded")}
        totals["iterations"] = max((entry["iterations"] or 0 for entry in per_class.values()),
                                   default=0)  # the classes are managed one after the other
        for key in ("criterion_s", "generator_s"):
            totals[key] = float(sum(entry[key] or 0.0 for entry in per_class.values()))
        return {"classes": per_class, **totals, "planned": dict(self.planned),
                "seed_failures": len(self.seed_failures),
                "retired": {label: {key: entry[key] for key in ("history", "demos")}
                            for label, entry in self.retired.items()}}


#: half thickness of the slab that closes one side of an unsafe set (thicker than the motion
#: check's resolution, thin enough to stay clear of the start and goal envelopes)
_SLAB_HALF_M = 0.05


class ClassDemonstrator:
    """One homotopy class as the management loop sees it (a ``ManagedScenario``).

    Its demonstration generator is the OMPL pipeline of :mod:`.demos` in the environment plus
    the scenario's fixed obstacles plus the unsafe sets as obstacles (:meth:`obstacles_for`),
    with walls that leave only this class's passage around the environment's primary box
    (:meth:`class_walls`), so a new demonstration never joins another class. A demonstration
    planned before for the same world, class and settings is read from the cache instead.

    Parameters
    ----------
    scenario : the :class:`planner.scenarios.aerial.scenario.AerialTransport` (its world: fixed
        obstacles, environment family).
    label : the class (``over``, ``left``, ``right``; with ``[classes] by = "case"`` the case,
        e.g. ``over-yaw``, which accepts every path of its direction: whether a path turns the
        bar follows from the environment's start and goal yaw, not from the walls); with
        ``[classes] split_by_unsafe_side`` a side-class, e.g. ``right/cylinder:left``
        (:mod:`.sides`), whose demonstrations pass each named pillar on that side.
    cache_dirs : folders searched for cached managed demonstrations.
    write_dir : where new ones are written (None: not kept).
    plan_missing : plan what no cache holds (else a missing entry raises ``RuntimeError``).
    ranges : the environment ranges sampled so far (shared by the classes of one management:
        the sample, with a path-existence check per environment, is the same for each).
    """

    def __init__(self, scenario: Any, label: str, cache_dirs: Sequence[Path] = (),
                 write_dir: Path | None = None, plan_missing: bool = True,
                 ranges: dict[tuple[int, int], list[dict]] | None = None) -> None:
        self.scenario = scenario
        self.label = label
        self.direction = direction_of(label)
        if self.direction not in ("over", "left", "right"):
            raise ValueError(f"label: unknown class {label!r}")
        self.sides = parse_side_label(label)[1]  # pillar label -> the side this class passes
        self.cache_dirs = [Path(d) for d in cache_dirs]
        self.write_dir = None if write_dir is None else Path(write_dir)
        self.plan_missing = bool(plan_missing)
        self.name = scenario.name
        self.state_names = scenario.state_names
        self.planned = 0  # worlds planned by OMPL in this run, failures included (not cached)
        self.used_files: set[str] = set()  # cache file names read or written
        self._settings_hash: str | None = None
        #: (count, seed) -> the environment range; the classes of one management share it
        self.ranges = {} if ranges is None else ranges

    # the scenario's side of the protocol
    def features(self, env: Any) -> np.ndarray:
        return self.scenario.features(env)

    def start_goal(self, env: Any) -> tuple[np.ndarray, np.ndarray]:
        return self.scenario.start_goal(env)

    def env_to_json(self, env: Any) -> dict[str, Any]:
        return self.scenario.env_to_json(env)

    def primitive_settings(self) -> dict[str, Any]:
        return self.scenario.primitive_settings()

    def sample_environments(self, count: int, rng: np.random.Generator) -> list[dict]:
        return self.scenario.sample_environments(count, rng)

    def environment_range(self, count: int, method: str, seed: int) -> list[dict]:
        """``count`` environments of the scenario's family (seeded sample); a grid over 8
        environment parameters is refused."""
        if method != "sample":
            raise ValueError(f"sampling: {method!r} over {len(FEATURE_NAMES)} environment "
                             "parameters is not feasible; use sampling = \"sample\"")
        key = (count, seed)
        if key not in self.ranges:
            self.ranges[key] = self.scenario.sample_environments(count,
                                                                 np.random.default_rng(seed))
        return list(self.ranges[key])

    # the generator
    def obstacles_for(self, unsafe_sets: Sequence[UnsafeSet], clearance_m: float) -> list[Cylinder]:
        """Obstacles that keep the motion ``clearance_m`` out of each unsafe set (the set's own
        ``clearance`` where it has one: the management loop's stricter try sets it).

        * A body set (:class:`pdmp._safety.BodyCylinder` over ``x_o, y_o, z_o, psi_o``: the
          envelope's parts against a vertical cylinder) becomes that cylinder itself, widened by
          ``clearance_m``: OMPL's checker already checks the whole envelope against it.
        * A centre set ``||(x_o, y_o) - c|| <= rho`` (a :class:`pdmp._safety.Cylinder` over
          ``x_o, y_o, z_o``) becomes the vertical cylinder of radius ``rho - r_c + clearance``:
          the object centre lies on the bar's capsule axis, so a capsule clear of that cylinder
          keeps the centre at least ``clearance`` outside the set.

        Both reach from below the floor to above the ceiling: demonstrations pass beside the
        set, never over it, so that passing over and passing beside never mix in one class.
        """
        radius_c = self.scenario.geometry.capsule_radius_m
        bounds = self.scenario.config.bounds
        obstacles = []
        for index, unsafe_set in enumerate(unsafe_sets):
            states = tuple(unsafe_set.states)
            clearance = clearance_m if unsafe_set.clearance is None else unsafe_set.clearance
            if isinstance(unsafe_set, SafetyBodyCylinder) \
                    and states == ("x_o", "y_o", "z_o", "psi_o"):
                radius = unsafe_set.radius + clearance
            elif isinstance(unsafe_set, SafetyCylinder) and states == ("x_o", "y_o", "z_o"):
                radius = unsafe_set.radius - radius_c + clearance
            else:
                raise ValueError(f"unsafe_sets[{index}]: the aerial generator takes vertical "
                                 "cylinders over (x_o, y_o, z_o) or body cylinders over "
                                 "(x_o, y_o, z_o, psi_o) only")
            obstacles.append(Cylinder(tuple(unsafe_set.center), radius,
                                      bounds.z_m[0] - 1.0, bounds.z_m[1] + 1.0))
        return obstacles

    def _wall(self, lower: Sequence[float], upper: Sequence[float]) -> Box:
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        return Box(tuple(0.5 * (lower + upper)), tuple(0.5 * (upper - lower)))

    def class_walls(self, env: Mapping[str, Any]) -> list[Box]:
        """Boxes that close every passage around the primary box but this class's.

        ``over``: walls beside and below the box (out to the y bounds, up to its top); ``left``
        (``right``): the box's column from floor to ceiling and a wall on its right (left). Axis
        aligned in the world frame (the travel direction of this family is +x).
        """
        _, box = primary_obstacle(env)
        bounds = self.scenario.config.bounds
        low, high = box.lower, box.upper
        y_min, y_max = bounds.y_m[0] - 1.0, bounds.y_m[1] + 1.0
        z_floor, z_top = bounds.z_m[0] - 1.0, bounds.z_m[1] + 1.0
        if self.direction == "over":
            walls = [self._wall([low[0], high[1], z_floor], [high[0], y_max, high[2]]),
                     self._wall([low[0], y_min, z_floor], [high[0], low[1], high[2]])]
            if low[2] > z_floor:
                walls.append(self._wall([low[0], low[1], z_floor], [high[0], high[1], low[2]]))
            return walls
        column = self._wall([low[0], low[1], z_floor], [high[0], high[1], z_top])
        if self.direction == "left":
            return [column, self._wall([low[0], y_min, z_floor], [high[0], low[1], z_top])]
        return [column, self._wall([low[0], high[1], z_floor], [high[0], y_max, z_top])]

    def side_walls(self, unsafe_sets: Sequence[UnsafeSet], clearance_m: float,
                   guess: np.ndarray | None) -> list[Box]:
        """Walls that make a new demonstration pass each unsafe set on one side.

        A set the class label names (a side-class, :mod:`.sides`): on the named side (``left``:
        +y of the set, the travel being +x; ``right``: -y), so every demonstration of the
        side-class passes it the same way. Else a centre set, and any set for ``over``: on
        ``guess``'s side, the sign of ``y_o - c_y`` averaged over the guess's samples within the
        set's x extent (without a guess, or one that never comes near, the generator is free). A
        body set (:class:`pdmp._safety.BodyCylinder`) for ``left`` and ``right``: on the class's
        own side (+y, -y: the side it passes the box), so the class stays one homotopy class
        around the box and the set together: with the whole envelope kept out of a set near the
        start, the gap between the set and a box beside it is often too narrow (OMPL finds no
        path on the guess's side there), and a class passing the set on one side here and on the
        other elsewhere cannot be generalized (the regression between the two crosses the set).
        The other side is closed by a thin slab (``2 * _SLAB_HALF_M`` thick, at the set's x) from
        the set's centre out to the y bound.
        """
        bounds = self.scenario.config.bounds
        walls = []
        for unsafe_set, obstacle in zip(unsafe_sets, self.obstacles_for(unsafe_sets, clearance_m),
                                        strict=True):
            if unsafe_set.label in self.sides:
                left = self.sides[unsafe_set.label] == "left"
            elif isinstance(unsafe_set, SafetyBodyCylinder) and self.direction != "over":
                left = self.direction == "left"
            else:
                if guess is None:
                    continue
                guess = np.asarray(guess, dtype=float)
                near = np.abs(guess[:, 0] - obstacle.center[0]) <= obstacle.radius
                if not np.any(near):
                    continue
                left = float(np.mean(guess[near, 1] - obstacle.center[1])) >= 0.0
            x_low, x_high = obstacle.center[0] - _SLAB_HALF_M, obstacle.center[0] + _SLAB_HALF_M
            y_low, y_high = ((bounds.y_m[0] - 1.0, obstacle.center[1]) if left
                             else (obstacle.center[1], bounds.y_m[1] + 1.0))
            walls.append(self._wall([x_low, y_low, bounds.z_m[0] - 1.0],
                                    [x_high, y_high, bounds.z_m[1] + 1.0]))
        return walls

    def _world(self, env: Mapping[str, Any], unsafe_sets: Sequence[UnsafeSet],
               guess: np.ndarray | None) -> dict:
        clearance = (self.scenario.config.safety.generator_clearance
                     if self.scenario.config.safety is not None else 0.03)
        world = self.scenario.world_environment(env)
        extra = (self.obstacles_for(unsafe_sets, clearance) + self.class_walls(env)
                 + self.side_walls(unsafe_sets, clearance, guess))
        world["obstacles"] = list(world["obstacles"]) + [obstacle_to_json(o) for o in extra]
        world.pop("name", None)
        return world

    def _key(self, world: Mapping[str, Any]) -> str:
        if self._settings_hash is None:  # the same for every world (and not cheap)
            self._settings_hash = demo_settings_hash(self.scenario.settings)
        plain = {"demonstrations": self._settings_hash,
                 "world": json.loads(json.dumps(world)), "class": self.label}
        if base_class(self.label) != self.direction:
            plain["accepts"] = "direction"  # a case class: accepts its direction (key of the rule)
        text = json.dumps(plain, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def make_demonstration(
        self,
        env: Any,
        unsafe_sets: Sequence[UnsafeSet] = (),
        initial_guess: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """A demonstration of this class in ``env`` that keeps out of ``unsafe_sets``.

        Walls fix the class around the box (:meth:`class_walls`) and the side of each unsafe set
        (:meth:`side_walls`: the side a side-class names, else the side of ``initial_guess``,
        the nearby demonstration the loop continues from, or for a body set the class's own
        side). Raises ``RuntimeError`` when OMPL finds no valid path or the path is not of this
        class (its direction, or the side of a pillar it names, :func:`.sides.pillar_side`).
        """
        world = self._world(env, unsafe_sets, initial_guess)
        key = self._key(world)
        self.used_files.add(managed_demo_path(Path("."), key).name)
        for folder in self.cache_dirs:
            cached = load_managed_demo(folder, key)
            if isinstance(cached, str):
                raise RuntimeError(f"{cached} (cached)")
            if cached is not None:
                return cached
        if not self.plan_missing:
            raise RuntimeError(f"no cached demonstration {key[:16]} and planning is off")
        try:
            parse_environment(world, "managed demonstration", self.scenario.geometry,
                              self.scenario.config.bounds)
            self.planned += 1
            plan = plan_demonstration(world, self.scenario.settings)
            label = avoidance_label(plan["states"], env,
                                    self.scenario.config.demonstrations.yaw_threshold_rad)
            # the walls steer the direction only; whether a path turns the bar follows from the
            # environment's start and goal yaw, so a case class accepts its direction's paths
            # (its range holds environments of both halves)
            if split_label(label)[0] != self.direction:
                raise RuntimeError(f"the demonstration passes {label}, not {self.label}")
            for name, center in side_pillars(unsafe_sets):
                side = pillar_side(plan["states"], center)
                if name in self.sides and side != self.sides[name]:
                    raise RuntimeError(f"the demonstration passes {name} on the {side}, not "
                                       f"the {self.sides[name]}")
        except (RuntimeError, ValueError) as error:
            # a failure is a result too: cached, so a re-run does not plan it again
            if self.write_dir is not None:
                save_managed_demo(self.write_dir, key, world, "", None, None, str(error))
            raise RuntimeError(str(error)) from None
        if self.write_dir is not None:
            save_managed_demo(self.write_dir, key, world, label, plan["times"], plan["states"])
        return plan["times"], plan["states"]


def manage_classes(scenario: Any, demos: DemoSet, unsafe_sets: Sequence[UnsafeSet],
                   settings: ManagementSettings, constrained: bool = False,
                   progress: bool = False, cache_dirs: Sequence[Path] = (),
                   write_dir: Path | None = None, plan_missing: bool = True) -> ClassManagement:
    """The body of :meth:`planner.scenarios.aerial.scenario.AerialTransport.manage_demonstrations`
    (its docstring has the parameters): one management loop per class, never across classes.

    With ``[classes] split_by_unsafe_side`` the classes are side-classes (:mod:`.sides`) of the
    pillars among ``unsafe_sets``, and a side-class no original demonstration falls in can be
    *seeded*: an original whose own path enters an unsafe set is first remade at its environment
    in its own side-class (the loop's replacement, which then comes from the cache); when OMPL
    finds no path there (a pillar and a box beside it can leave too narrow a gap on that side),
    it is made on the other side of one pillar (:func:`.sides.opposite_labels`), and that
    demonstration starts the other side-class (thesis 4.3.2: the new demonstrations are computed
    from the environments of the unsafe ones). A seeded class with a single demonstration gets a
    second at the next environment of the class it came from.

    A side-class whose loop fails (:class:`pdmp._management.ManagementError`) is *retired*: a
    side-class whose side some environments of the range close (the pillar and the box leave no
    passage there: OMPL finds no path of it) has no demonstration there, and its regression
    there, continuous in the environment, crosses the pillar; no demonstration of that class can
    mend it. Its environments (originals and seeds) are remade in the side-class on the other
    side of one pillar, which is managed (again, if it already was) with them; the model holds
    no motion of the retired class. When that one fails too, or without pillars, the error is
    raised. The report names every retired class with its loop's unsafe environments per
    iteration (:attr:`ClassManagement.retired`).
    """
    pillars = side_pillars(unsafe_sets) if scenario.config.classes.split_by_unsafe_side else []
    by_class: dict[str, list[int]] = {}
    for index, label in enumerate(demos.labels):
        by_class.setdefault(scenario.class_of(label, demos.positions[index], pillars),
                            []).append(index)
    # write_dir is searched too: the loop's strategies come back to a world it planned (or
    # failed on) earlier in the same run, and must not plan it again
    searched = [committed_cache_dir(), *cache_dirs]
    if write_dir is not None and write_dir not in searched:
        searched.append(write_dir)
    demonstrators: dict[str, ClassDemonstrator] = {}
    ranges: dict[tuple[int, int], list[dict]] = {}

    def demonstrator(label: str) -> ClassDemonstrator:
        if label not in demonstrators:
            demonstrators[label] = ClassDemonstrator(scenario, label, searched, write_dir,
                                                     plan_missing, ranges)
        return demonstrators[label]

    seeds: dict[str, list[ManagedDemo]] = {}
    seeded: dict[str, list[dict[str, Any]]] = {}
    seed_failures: list[dict[str, Any]] = []
    if pillars and not constrained:
        _seed_side_classes(scenario, demos, by_class, unsafe_sets, demonstrator, seeds, seeded,
                           seed_failures)
    results: dict[str, ManagementResult] = {}
    retired: dict[str, dict[str, Any]] = {}
    queue = list(by_class) + [label for label in seeds if label not in by_class]
    while queue:
        label = queue.pop(0)
        members = by_class.get(label, [])
        subset = DemoSet([demos.envs[i] for i in members], [demos.times[i] for i in members],
                         [demos.positions[i] for i in members],
                         [demos.labels[i] for i in members])
        try:
            results[label] = manage_demonstrations(demonstrator(label), subset, unsafe_sets,
                                                   settings, constrained=constrained,
                                                   progress=progress, seeds=seeds.get(label, ()))
        except ManagementError as error:
            others = [other for other in opposite_labels(label) if other not in retired] \
                if pillars else []
            if not others:
                raise
            retired[label] = {
                "error": str(error),
                "history": [(h["iteration"], h["demos"], h["unsafe_environments"])
                            for h in error.report.get("history", [])],
                "demos": len(members) + len(seeds.get(label, ())),
                "generator_failures": len(error.report.get("generator_failures", [])),
            }
            envs = [demos.envs[i] for i in members] + [seed.env for seed in seeds.get(label, ())]
            for target in _reseed(scenario, label, others, envs, unsafe_sets, demonstrator,
                                  seeds, seeded, seed_failures):
                if target in results:  # managed without these: again, with them
                    del results[target]
                if target not in queue:
                    queue.append(target)
    classes = scenario.config.classes
    primitive = ClassifiedPrimitive(
        {label: result.primitive for label, result in results.items()}, classes.decision,
        [STATE_NAMES.index(n) for n in classes.scaled_states], classes.scales,
        scenario.config.primitive.settle_fraction,
        [STATE_NAMES.index(n) for n in classes.timing_states], classes.timing_scales,
        classes.neighbours)
    used = set().union(*(d.used_files for d in demonstrators.values()))
    planned = {label: demonstrators[label].planned for label in results}
    planned |= {label: d.planned for label, d in demonstrators.items() if label not in planned}
    return ClassManagement(primitive, results, planned, sorted(used), seeded, seed_failures,
                           retired)


def _reseed(scenario: Any, label: str, others: Sequence[str], envs: Sequence[Any],
            unsafe_sets: Sequence[UnsafeSet], demonstrator: Any,
            seeds: dict[str, list[ManagedDemo]], seeded: dict[str, list[dict[str, Any]]],
            failures: list[dict[str, Any]]) -> list[str]:
    """The environments of a retired side-class ``label``, remade in the first of ``others``
    (the side-classes on the other side of one pillar) whose generator makes them, as seeds;
    environments a seed of another side-class already stands at are skipped (the retired
    class's own seeds are not: they are what is remade). Returns the side-classes seeded."""
    taken = {json.dumps(scenario.env_to_json(seed.env), sort_keys=True)
             for other, entries in seeds.items() if other != label for seed in entries}
    targets: list[str] = []
    for env in envs:
        key = json.dumps(scenario.env_to_json(env), sort_keys=True)
        if key in taken:
            continue
        errors: dict[str, str] = {}
        for other in others:
            made = _make_clear(scenario, demonstrator, other, env, unsafe_sets)
            if isinstance(made, str):
                errors[other] = made
                continue
            _add_seed(scenario, seeds, seeded, other, env, made, "class-conflict",
                      {"from": label, "retired": True})
            taken.add(key)
            if other not in targets:
                targets.append(other)
            break
        else:
            failures.append({"env": scenario.env_to_json(env), "class": label, "errors": errors})
    return targets


def _clear(scenario: Any, unsafe_sets: Sequence[UnsafeSet], times: np.ndarray,
           positions: np.ndarray) -> bool:
    """Whether a demonstration keeps out of every unsafe set."""
    values = demonstration_clearance(scenario, unsafe_sets, times, positions)
    return min(values.values()) > 0.0


def _make_clear(scenario: Any, demonstrator: Any, label: str, env: Any,
                unsafe_sets: Sequence[UnsafeSet]) -> tuple[np.ndarray, np.ndarray] | str:
    """A demonstration of class ``label`` at ``env`` that keeps out of the unsafe sets, or why
    there is none."""
    try:
        times, positions = demonstrator(label).make_demonstration(env, unsafe_sets)
    except (RuntimeError, ValueError) as error:
        return str(error)
    return ((times, positions) if _clear(scenario, unsafe_sets, times, positions)
            else "it enters an unsafe set")


def _add_seed(scenario: Any, seeds: dict[str, list[ManagedDemo]],
              seeded: dict[str, list[dict[str, Any]]], label: str, env: Any,
              made: tuple[np.ndarray, np.ndarray], origin: str, entry: dict[str, Any]) -> None:
    """Record ``made`` as a seed of side-class ``label`` (``origin``: the ManagedDemo's), and
    what seeded it (``entry`` beside its environment)."""
    seeds.setdefault(label, []).append(ManagedDemo(
        env, np.asarray(made[0], dtype=float), np.asarray(made[1], dtype=float), origin, True, 0))
    seeded.setdefault(label, []).append({"env": scenario.env_to_json(env), **entry})


def _seed_side_classes(scenario: Any, demos: DemoSet, by_class: dict[str, list[int]],
                       unsafe_sets: Sequence[UnsafeSet], demonstrator: Any,
                       seeds: dict[str, list[ManagedDemo]],
                       seeded: dict[str, list[dict[str, Any]]],
                       failures: list[dict[str, Any]]) -> None:
    """:func:`manage_classes`' seeding of the side-classes, into ``seeds``, ``seeded`` and
    ``failures``."""

    def make(label: str, env: Any) -> tuple[np.ndarray, np.ndarray] | str:
        return _make_clear(scenario, demonstrator, label, env, unsafe_sets)

    def seed(label: str, source: str, env: Any, made: tuple[np.ndarray, np.ndarray]) -> None:
        _add_seed(scenario, seeds, seeded, label, env, made, "replacement", {"from": source})

    for label, members in list(by_class.items()):
        for m in members:
            if _clear(scenario, unsafe_sets, demos.times[m], demos.positions[m]):
                continue
            own = make(label, demos.envs[m])
            if not isinstance(own, str):
                continue  # the loop's replacement (from the cache)
            errors = {label: own}
            for other in opposite_labels(label):
                made = make(other, demos.envs[m])
                if isinstance(made, str):
                    errors[other] = made
                    continue
                seed(other, label, demos.envs[m], made)
                break
            else:
                failures.append({"env": scenario.env_to_json(demos.envs[m]), "class": label,
                                 "errors": errors})
    for label in list(seeds):
        if label in by_class or len(seeds[label]) >= 2:
            continue
        source = seeded[label][0]["from"]
        taken = {json.dumps(entry["env"], sort_keys=True) for entry in seeded[label]}
        for m in by_class[source]:
            env = demos.envs[m]
            if json.dumps(scenario.env_to_json(env), sort_keys=True) in taken:
                continue
            made = make(label, env)
            if not isinstance(made, str):
                seed(label, source, env, made)
                break
            failures.append({"env": scenario.env_to_json(env), "class": source,
                             "errors": {label: made}})
