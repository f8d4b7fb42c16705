"""The aerial-transport scenario (thesis 3.3.2, 4.3.2) behind the generic workflow.

Two hexacopters with 2-DoF arms carry a rigid bar; ``q = [x_o, y_o, z_o, psi_o, eta11, eta12,
eta21]`` (N = 7, world frame: x from start to goal, y left, z up; metres, radians). Environments
are the JSON objects of :mod:`.environment` (start and goal poses, boxes and cylinders); their
k = 8 features are the primary obstacle's edges in the travel frame and the end yaws.

Generalization (thesis 3.4)
-------------------------------
The 24 OMPL demonstrations (:mod:`.demos`) pass their obstacle over, left or right: three
homotopy classes. One GPR over all of them would blend a left and a right pass into a motion
through the obstacle, so :meth:`AerialTransport.learn_planner` learns one
:class:`pdmp._primitive.GeneralizedPrimitive` per class and wraps them in a
:class:`pdmp._classified.ClassifiedPrimitive`. Online (:meth:`AerialTransport.plan`) every
class proposes its regressed motion and the same motion with its avoidance (the y, z and yaw
style slices) scaled by ``alpha`` from ``[classes] scales``; the shortest candidate whose swept
clearance (:func:`swept_clearance`) is at least ``accept_margin_m``, with the object centre inside
the planning bounds, is the plan. Two fallbacks cover obstacles outside the demonstrated
distances: when no candidate is accepted, the travel (x) style is scaled by ``beta`` from
``[classes] timing_scales`` (an obstacle nearer the start than any demonstrated one); and then,
with ``reversed_fallback``, the mirrored environment is planned and its motion run backwards
(:meth:`AerialTransport.plan_reversed`: an obstacle near the goal becomes one near the start).

Demonstration management (thesis 4.3.2)
---------------------------------------
:meth:`AerialTransport.with_cylinder` is the world with the ``[cylinder]``;
:meth:`AerialTransport.manage_demonstrations` manages the demonstrations of each homotopy class
on its own against the ``[safety]`` unsafe sets, with :class:`.management.ClassDemonstrator` as
the generator, which caches what it plans (:mod:`.management`).

Collision model
---------------
:func:`.collision.swept_clearance`: the exact envelope clearance at every sample minus half the
envelope's displacement to a neighbouring sample, a lower bound of the clearance of the whole
interpolated motion (:mod:`.collision`).

Fixed obstacles
---------------
:meth:`AerialTransport.with_fixed_obstacles` returns the scenario in a world with extra obstacles
present in every environment (thesis 4.3.2: a cylinder near the start that the original
demonstrations ignore). They take part in every collision check and in the demonstrations planned
for that world, never in the features (those describe the varying box).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._checks import as_matrix
from pdmp._classified import ClassifiedPlanResult, ClassifiedPrimitive, RejoinSettings
from pdmp._config import config_hash, to_plain
from pdmp._management import ManagementSettings
from pdmp._mapping import make_mapping
from pdmp._parametric import PDMP
from pdmp._primitive import GeneralizedPrimitive, PlanResult, learn_primitive
from pdmp._safety import UnsafeSet
from planner.scenarios.aerial.collision import swept_clearance
from planner.scenarios.aerial.config import STATE_NAMES, AerialConfig
from planner.scenarios.aerial.demos import demo_environments
from planner.scenarios.aerial.environment import (
    FEATURE_NAMES,
    features,
    obstacle_to_json,
    obstacles_of,
    parse_environments,
    pose_of,
)
from planner.scenarios.aerial.family import sample_environments
from planner.scenarios.aerial.geometry import (
    Box,
    Obstacle,
    body_positions,
    centre_lengths,
    envelope_clearance,
)
from planner.scenarios.aerial.management import ClassManagement, manage_classes
from planner.scenarios.aerial.mirror import mirror_environment, mirror_states, reverse_trajectory
from planner.scenarios.aerial.online import OnlineLearner, OnlineSettings
from planner.scenarios.aerial.planning import has_path
from planner.scenarios.aerial.settings import EnvironmentFamily
from planner.scenarios.aerial.sides import direction_of
from planner.scenarios.aerial.sources import DemonstrationSources
from planner.scenarios.aerial.verify import EnvelopeVerifier
from planner.scenarios.base import DemoSet, Evaluation, Scenario

__all__ = ["AerialTransport"]


def _ignore_constant_inputs(mapping: Any, env_params: np.ndarray) -> None:
    """Give the inputs (columns of ``env_params`` (M, k)) that are constant over the training
    set no influence on a fitted GPR: their normalization scale becomes huge, so every query
    maps to the training value 0 there (the training inputs, all 0 in that column, are
    unchanged; the stored scale keeps it in model files)."""
    if not hasattr(mapping, "input_norm_"):
        return
    spread = np.ptp(np.asarray(env_params, dtype=float), axis=0)
    constant = spread <= 1e-12 * (1.0 + np.abs(mapping.input_norm_.mean))
    mapping.input_norm_.scale = np.where(constant, 1e300, mapping.input_norm_.scale)


# ------------------------------------------------------------------------------- the scenario
class AerialTransport(DemonstrationSources, Scenario):
    """aerial-transport: environments are the dicts of :mod:`.environment`.

    Parameters
    ----------
    config : the validated config.
    config_path : where it was read from.
    fixed_obstacles : obstacles present in every environment (:meth:`with_fixed_obstacles`).
    """

    name = "aerial-transport"
    state_names = STATE_NAMES
    env_param_names = FEATURE_NAMES

    def __init__(
        self,
        config: AerialConfig,
        config_path: Path,
        fixed_obstacles: Sequence[Obstacle] = (),
        family: EnvironmentFamily | None = None,
    ) -> None:
        super().__init__(config, config_path)
        settings = config.settings()
        self.settings = settings if family is None else dataclasses.replace(
            settings, environment_family=family)
        self.geometry = config.geometry
        self.fixed_obstacles: tuple[Obstacle, ...] = tuple(fixed_obstacles)
        if self.fixed_obstacles or family is not None:
            # a different world is a different model: the model cache key includes it
            self.config_hash = config_hash({
                "config": to_plain(config),
                "fixed_obstacles": [obstacle_to_json(o) for o in self.fixed_obstacles],
                "family": to_plain(self.settings.environment_family),
            })

    def with_fixed_obstacles(
        self, obstacles: Sequence[Obstacle], family: EnvironmentFamily | None = None
    ) -> AerialTransport:
        """This scenario in a world that also holds ``obstacles`` (e.g. the cylinder), optionally
        with another environment family."""
        return AerialTransport(self.config, self.config_path,
                               self.fixed_obstacles + tuple(obstacles),
                               family or self.settings.environment_family)

    def with_cylinder(self) -> AerialTransport:
        """The world of thesis 4.3.2: the ``[cylinder]`` is always present and the environments
        start and end where the demonstrations do (:class:`CylinderSettings`)."""
        cylinder = self.config.cylinder
        family = dataclasses.replace(self.settings.environment_family,
                                     endpoint_y_m=tuple(cylinder.endpoint_y_m),
                                     endpoint_z_m=tuple(cylinder.endpoint_z_m))
        return self.with_fixed_obstacles([cylinder.obstacle()], family)

    # --------------------------------------------------------------- environments
    def parse_environments(self, data: Any, source: str = "environment") -> list[dict]:
        try:
            return parse_environments(data, self.geometry, self.config.bounds)
        except ValueError as error:
            raise ValueError(f"{source}: {error}") from None

    def env_to_json(self, env: Mapping[str, Any]) -> dict[str, Any]:
        return json.loads(json.dumps(dict(env)))

    def demo_environments(self) -> list[dict]:
        """The training environments: the 24 designed ones (:func:`.demos.demo_environments`),
        or with ``[active]`` those of the cached active set (none before it exists)."""
        if self.config.active is not None:
            loaded = self.load_active_set(None)
            return [] if loaded is None else list(loaded.demos.env)
        return demo_environments(self.settings)

    def sample_environments(self, count: int, rng: np.random.Generator) -> list[dict]:
        """``count`` held-out environments of the family (never a training environment).

        In a world with fixed obstacles a draw is kept only if its start and goal are clear of
        them and a path is known to exist around all obstacles.
        """
        if count < 0:
            raise ValueError(f"count: must be >= 0, got {count!r}")
        exclude = self.demo_environments()
        envs: list[dict] = []
        while len(envs) < count:
            batch = sample_environments(rng, count - len(envs), self.settings, exclude=exclude)
            envs += [env for env in batch if not self.fixed_obstacles or self._feasible(env)]
        return envs

    def _feasible(self, env: Mapping[str, Any]) -> bool:
        return self._ends_clear(env) and has_path(
            self.world_environment(env), self.geometry, self.config.bounds,
            self.config.environment_family.feasibility_budget_s,
            self.config.demonstrations.motion_resolution_m)

    def _ends_clear(self, env: Mapping[str, Any]) -> bool:
        poses = np.stack([pose_of(env, "start"), pose_of(env, "goal")])
        return bool(np.all(envelope_clearance(poses[:, :3], poses[:, 3], self.fixed_obstacles,
                                              self.geometry) > 0.0))

    def features(self, env: Mapping[str, Any]) -> np.ndarray:
        return features(env)

    def start_goal(self, env: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        """``q0``, ``g`` (7,): the start and goal poses with the arms in their hover pose."""
        shoulder, elbow = self.geometry.arm_nominal_joints_rad
        joints = np.array([shoulder, elbow, shoulder])
        return (np.concatenate([pose_of(env, "start"), joints]),
                np.concatenate([pose_of(env, "goal"), joints]))

    def obstacles(self, env: Mapping[str, Any]) -> tuple[Obstacle, ...]:
        """Every obstacle of ``env`` plus the fixed ones."""
        return obstacles_of(env) + self.fixed_obstacles

    def world_environment(self, env: Mapping[str, Any]) -> dict:
        """``env`` with the fixed obstacles written into its obstacle list (for OMPL)."""
        world = copy.deepcopy(dict(env))
        world["obstacles"] = list(world["obstacles"]) + [obstacle_to_json(o)
                                                         for o in self.fixed_obstacles]
        return world


    # --------------------------------------------------------------- learning and planning
    def learn_planner(self, demos: DemoSet) -> ClassifiedPrimitive:
        """One GPR-generalized PDMP per homotopy class (thesis 3.4), never blended."""
        if not demos.labels or len(demos.labels) != len(demos):
            raise ValueError("demos: every aerial demonstration needs its avoidance label")
        classes: dict[str, list[int]] = {}
        for index, label in enumerate(demos.labels):
            classes.setdefault(self.class_of(label, demos.positions[index]), []).append(index)
        settings = self.primitive_settings()
        primitives: dict[str, GeneralizedPrimitive] = {}
        if self.config.active is not None:
            # a class the loop has met once cannot be a PDMP yet; its next demonstration makes it
            classes = {label: members for label, members in classes.items() if len(members) >= 2}
        for label, members in classes.items():
            if len(members) < 2:
                raise ValueError(f"demos: class {label!r} has {len(members)} demonstration; a "
                                 "PDMP needs at least 2")
            env_params = np.stack([self.features(demos.envs[i]) for i in members])
            primitives[label] = self._learn_class([demos.times[i] for i in members],
                                                  [demos.positions[i] for i in members],
                                                  env_params, settings)
        classes_config = self.config.classes
        scaled = [STATE_NAMES.index(name) for name in classes_config.scaled_states]
        timing = [STATE_NAMES.index(name) for name in classes_config.timing_states]
        return ClassifiedPrimitive(primitives, classes_config.decision, scaled,
                                   classes_config.scales, self.config.primitive.settle_fraction,
                                   timing, classes_config.timing_scales,
                                   classes_config.neighbours)

    def _learn_class(self, times: list[np.ndarray], positions: list[np.ndarray],
                     env_params: np.ndarray, settings: dict[str, Any]) -> GeneralizedPrimitive:
        """One class's PDMP and GPR (:func:`pdmp._primitive.learn_primitive` with the
        ``[primitive] targets`` and ``rollout`` options of :class:`pdmp._parametric.PDMP`)."""
        primitive = self.config.primitive
        if (primitive.targets, primitive.rollout, primitive.drop_constant_features,
                primitive.gp_mean, primitive.gp_noise) == ("discrete", "euler", False,
                                                           "constant", 0.0):
            return learn_primitive(times, positions, env_params, **settings)
        pdmp = PDMP(len(STATE_NAMES), settings["n_phase_points"], settings["energy_threshold"],
                    settings["n_kernels"], settings["basis_fit"], targets=primitive.targets,
                    rollout=primitive.rollout).fit(times, positions)
        options = {"mean": primitive.gp_mean, "noise": primitive.gp_noise}  # ([primitive]: gpr)
        style_mapping = make_mapping(settings["mapping"], **options).fit(env_params,
                                                                         pdmp.style_matrix_)
        durations = pdmp.durations_
        duration_mapping = None
        if np.ptp(durations) > 1e-6 * np.max(durations):
            duration_mapping = make_mapping(settings["mapping"], **options).fit(
                env_params, durations[:, None])
        if primitive.drop_constant_features:
            _ignore_constant_inputs(style_mapping, env_params)
            if duration_mapping is not None:
                _ignore_constant_inputs(duration_mapping, env_params)
        return GeneralizedPrimitive(pdmp, style_mapping, env_params, float(np.median(durations)),
                                    settings["n_steps"], duration_mapping)

    def acceptance(self, env: Mapping[str, Any]) -> Callable[[np.ndarray], float]:
        """The scenario's acceptance check for ``env``: the whole envelope keeps
        ``accept_margin_m`` over the whole horizon, between the samples too
        (:class:`.verify.EnvelopeVerifier`), with the object centre inside the planning
        bounds."""
        obstacles = self.obstacles(env)
        required = self.config.classes.accept_margin_m
        verifier = EnvelopeVerifier(obstacles, self.geometry, required)
        bounds = self.config.bounds
        low = [float(bounds.x_m[0]), float(bounds.y_m[0]), float(bounds.z_m[0])]
        high = [float(bounds.x_m[1]), float(bounds.y_m[1]), float(bounds.z_m[1])]

        def margin(positions: np.ndarray) -> float:
            # the object centre stays inside the planning bounds (z >= z_low keeps the bar above
            # the floor); the bounds are convex, so samples inside mean the whole motion is.
            # min_k (c_k - low) = min_k c_k - low exactly (rounding is monotone): the column
            # extremes decide
            centre = positions[:, :3]
            least, most = centre.min(axis=0).tolist(), centre.max(axis=0).tolist()
            inside = min(min(c - b for c, b in zip(least, low, strict=True)),
                         min(b - c for c, b in zip(most, high, strict=True)))
            if inside < 0.0:  # rejected either way; the worse of the two ranks failed motions
                return min(inside, verifier.margin(positions))
            return verifier.margin(positions)

        return margin

    def plan_learned(self, primitive: ClassifiedPrimitive,
                     env: Mapping[str, Any]) -> ClassifiedPlanResult:
        """The model's own plan: the classes' regression styles unscaled, one verification each
        (:meth:`ClassifiedPrimitive.plan_learned`, ``[classes] learned_order``)."""
        q0, goal = self.start_goal(env)
        classes = self.config.classes
        return primitive.plan_learned(
            self.features(env), q0, goal, self.acceptance(env), classes.learned_order,
            classes.learned_max_rank or None, cost=centre_lengths, cost_dims=(0, 1, 2))

    def rejoin_settings(self, labels: Sequence[str]) -> dict[str, RejoinSettings]:
        """How a learned re-plan part-way rejoins each class's motion (``[classes]
        replan_join_*``): class label (of ``labels``) -> settings, by the class's direction; a
        class whose states are empty is left out (its plain continuation only)."""
        classes = self.config.classes
        out = {}
        for label in labels:
            direction = direction_of(label)
            names = (classes.replan_join_side_states if direction in ("left", "right")
                     else classes.replan_join_vertical_states)
            if names:
                out[label] = RejoinSettings(tuple(STATE_NAMES.index(n) for n in names),
                                            classes.replan_join_delay_s,
                                            classes.replan_join_weight,
                                            classes.replan_join_smoothing_s4)
        return out

    def replan(self, primitive: ClassifiedPrimitive, features: np.ndarray, q0: np.ndarray,
               goal: np.ndarray, margin: Callable[[np.ndarray], float], start_time_s: float,
               q_init: np.ndarray, qd_init: np.ndarray, duration_s: float,
               n_steps: int) -> ClassifiedPlanResult:
        """A re-plan part-way through a running motion (the same primitive run continues from
        ``(q_init, qd_init)`` at ``start_time_s``): with ``[classes] learned`` the learned one
        first (:meth:`ClassifiedPrimitive.replan_learned`, rejoining each class's motion by
        :meth:`rejoin_settings`) if it is verified and in range, else the scaled search of
        :meth:`ClassifiedPrimitive.plan`. The stack's mission and :func:`.twin.plan_twin`."""
        if self.config.classes.learned:
            learned = primitive.replan_learned(
                features, q0, goal, margin, start_time_s, q_init, qd_init, duration_s, n_steps,
                self.rejoin_settings(primitive.labels))
            if self.learned_ok(learned):
                return learned
        return primitive.plan(features, q0, goal, margin=margin, cost=centre_lengths,
                              cost_dims=(0, 1, 2), start_time_s=start_time_s, q_init=q_init,
                              qd_init=qd_init, duration_s=duration_s, n_steps=n_steps)

    def learned_ok(self, result: ClassifiedPlanResult) -> bool:
        """A learned plan is flown when verified and within the GP variance gate."""
        return bool(result.accepted and not result.gp_variance > self.max_gp_variance)

    def plan_with(self, primitive: ClassifiedPrimitive | GeneralizedPrimitive,
                  env: Mapping[str, Any], online: bool = True
                  ) -> ClassifiedPlanResult | PlanResult:
        """Plan ``env``: with ``[classes] learned`` the learned plan when it is verified and in
        range (``method = "learned"``); else the shortest accepted motion of the scaled search
        (module docstring, ``"search"``), else (with ``reversed_fallback``) the reversed motion
        of the mirrored environment (``"reversed"``), else (with ``[online]`` and ``online``)
        an online OMPL plan (``"online"``). Nothing accepted: ``method = "none"``. The planner
        node passes ``online=False`` and runs the online plan off its thread instead
        (:meth:`planner.missions.aerial.AerialMission.fallback_plan`)."""
        started = time.perf_counter()
        q0, goal = self.start_goal(env)
        if not isinstance(primitive, ClassifiedPrimitive):
            return primitive.plan(self.features(env), q0, goal)
        primitive = self.latest_planner(primitive)
        learned = None
        if self.config.classes.learned:
            learned = self.plan_learned(primitive, env)
            if self.learned_ok(learned):
                return learned
        result = primitive.plan(self.features(env), q0, goal, margin=self.acceptance(env),
                                cost=centre_lengths, cost_dims=(0, 1, 2))
        result = dataclasses.replace(result, method="search")
        if not result.accepted and self.config.classes.reversed_fallback:
            reverse = dataclasses.replace(self.plan_reversed(primitive, env), method="reversed")
            result = reverse if reverse.accepted or reverse.margin > result.margin else result
        if not result.accepted and learned is not None and learned.accepted:
            result = learned  # verified but out of the variance gate, nothing better found
        settings = self.config.online
        if not result.accepted and online and settings is not None and settings.enabled:
            planned = self.online_learner(primitive).plan(env)
            if planned is not None and (planned.accepted or planned.margin > result.margin):
                result = planned
        if not result.accepted:
            result = dataclasses.replace(result, method="none")
        return dataclasses.replace(result, plan_time_ms=(time.perf_counter() - started) * 1e3)

    _online_learner: OnlineLearner | None = None

    def latest_planner(self, primitive: ClassifiedPrimitive) -> ClassifiedPrimitive:
        """``primitive``, or the newer model an online demonstration refitted from it
        (:meth:`.online.OnlineLearner.latest`)."""
        learner = self._online_learner
        return primitive if learner is None else learner.latest(primitive)

    def online_learner(self, primitive: ClassifiedPrimitive,
                       demos: DemoSet | None = None,
                       model_dir: Path | None = None) -> OnlineLearner:
        """The scenario's :class:`.online.OnlineLearner` (made on first use from ``demos``,
        default the scenario's own set, and ``primitive``; versions go to ``model_dir``, default
        ``[online] model_dir`` or ``<cache>/aerial-online``)."""
        if self._online_learner is None:
            from planner.scenarios.demo_cache import default_cache_dir

            if demos is None:
                demos = self.demonstrations(default_cache_dir(), progress=False)
            settings = self.config.online or OnlineSettings()
            folder = model_dir or (Path(settings.model_dir) if settings.model_dir
                                   else default_cache_dir() / "aerial-online")
            self._online_learner = OnlineLearner(self, demos, primitive, folder)
        return self._online_learner

    def plan_reversed(self, primitive: ClassifiedPrimitive,
                      env: Mapping[str, Any]) -> ClassifiedPlanResult:
        """The time reverse of a plan in the mirrored environment (``variant = "reversed"``).

        The scenario is symmetric under the mirror ``x -> -x`` with start and goal swapped
        (:func:`mirror_environment`); a motion ``q'(t)`` from the mirrored start to the mirrored
        goal, mirrored back and run backwards, ``q(t) = R q'(T - t)``, goes from the start to the
        goal through the same free space (``R``: :func:`mirror_states`). Its first sample is the
        mirrored primitive's last, which lags the goal by millimetres: a cubic Hermite blend over
        the first ``settle_fraction / (1 + settle_fraction)`` of the samples moves it onto the
        start at rest (position and velocity exactly the start's, continuous and smooth after).
        The acceptance check runs on the final motion in ``env``.
        """
        started = time.perf_counter()
        mirrored = mirror_environment(env)
        q0, goal = self.start_goal(mirrored)
        start_state, _ = self.start_goal(env)
        accept = self.acceptance(env)
        window = self._blend_window(primitive)

        def margin(positions: np.ndarray) -> float:
            return accept(reverse_trajectory(positions, start_state, window)[0])

        result = primitive.plan(self.features(mirrored), q0, goal, margin=margin,
                                cost=centre_lengths, cost_dims=(0, 1, 2))
        positions, correction = reverse_trajectory(result.positions, start_state, window)
        dt = float(result.times[1] - result.times[0])
        velocities = -mirror_states(result.velocities[::-1]) + correction / dt
        return dataclasses.replace(
            result, positions=positions, velocities=velocities, variant="reversed",
            plan_time_ms=(time.perf_counter() - started) * 1e3)

    def _blend_window(self, primitive: ClassifiedPrimitive) -> int:
        steps = next(iter(primitive.primitives.values())).n_steps - 1
        settle = primitive.settle_fraction
        return max(2, int(round(steps * max(settle, 0.1) / (1.0 + max(settle, 0.1)))))

    # --------------------------------------------------------------- demonstration management
    def unsafe_sets(self) -> list[UnsafeSet]:
        """The ``[safety] unsafe_sets`` in the state variables of ``q``."""
        if self.config.safety is None or not self.config.safety.unsafe_sets:
            raise ValueError(f"{self.config_path}: no [safety] unsafe_sets")
        return self.config.safety.sets(self.state_names)

    def manage_demonstrations(
        self,
        demos: DemoSet,
        unsafe_sets: Sequence[UnsafeSet],
        settings: ManagementSettings | None = None,
        constrained: bool = False,
        progress: bool = False,
        cache_dirs: Sequence[Path] = (),
        write_dir: Path | None = None,
        plan_missing: bool = True,
    ) -> ClassManagement:
        """Demonstration management (thesis 4.2) per homotopy class, never across classes.

        Each class runs :func:`pdmp._management.manage_demonstrations` on its own
        demonstrations with :class:`ClassDemonstrator` as the generator (OMPL with the unsafe
        sets as obstacles, forced into the class); the managed class primitives are combined
        into one :class:`ClassifiedPrimitive` like :meth:`learn_planner`'s
        (:func:`.management.manage_classes`). With ``[classes] split_by_unsafe_side`` the
        classes are the side-classes of the pillars among ``unsafe_sets`` (:mod:`.sides`), and
        a side-class no original falls in may be seeded by the replacements of another's unsafe
        demonstrations.

        Parameters
        ----------
        demos : the demonstrations (with their avoidance labels).
        unsafe_sets : body cylinders over ``x_o, y_o, z_o, psi_o`` (the envelope's parts) or
            vertical cylinders over ``x_o, y_o, z_o`` (:meth:`ClassDemonstrator.obstacles_for`).
        settings : the loop's settings (default the config's ``[safety.management]``).
        constrained : whether ``demos`` were made with the unsafe sets.
        cache_dirs : folders searched for already planned managed demonstrations (the package's
            ``data/`` is always searched first, ``write_dir`` last).
        write_dir : where newly planned ones are written (None: not kept); a cache directory,
            never the package (:func:`planner.scenarios.demo_cache.writable_cache_path`).
        plan_missing : plan with OMPL what no cache holds; False makes a missing entry a
            generator failure instead (tests: never re-plan).
        """
        if settings is None:
            settings = (self.config.safety.management if self.config.safety is not None
                        else ManagementSettings())
        return manage_classes(self, demos, unsafe_sets, settings, constrained, progress,
                              cache_dirs, write_dir, plan_missing)

    # --------------------------------------------------------------- evaluation
    def evaluate(self, env: Mapping[str, Any], positions: np.ndarray) -> Evaluation:
        positions = as_matrix(positions, "positions", n_cols=len(STATE_NAMES))
        # the flown chords at the demonstrations' resolution: the verdict does not depend on
        # the plan's sample count
        gap = swept_clearance(positions, self.obstacles(env), self.geometry,
                              self.config.demonstrations.motion_resolution_m)
        _, goal = self.start_goal(env)
        weights = np.array([1.0, 1.0, 1.0, self.geometry.half_length_m])
        goal_error = float(np.linalg.norm((positions[-1, :4] - goal[:4]) * weights))
        length = float(centre_lengths(positions[None])[0])
        validation = self.config.validation
        success = gap >= validation.min_clearance_m and goal_error <= validation.goal_tolerance_m
        return Evaluation(gap, goal_error, length, bool(success))

    def straight_length(self, env: Mapping[str, Any]) -> float:
        """Object-centre distance from start to goal, metres."""
        return float(np.linalg.norm(pose_of(env, "goal")[:3] - pose_of(env, "start")[:3]))

    def summarize_validation(self, planned: Sequence[Any]) -> dict[str, Any]:
        """Extra validation figures: path length over the straight line, the classes chosen."""
        ratios = np.array([p.evaluation.path_length_m / self.straight_length(p.env)
                           for p in planned])
        results = [p.result for p in planned]
        labels = Counter(getattr(r, "class_label", "") for r in results)
        scales = np.array([getattr(r, "scale", 1.0) for r in results])
        return {
            "path_over_straight": {"mean": float(ratios.mean()),
                                   "p50": float(np.median(ratios)),
                                   "max": float(ratios.max())},
            "classes_chosen": dict(sorted(labels.items())),
            "scale": {"at_regression": int(np.sum(np.isclose(scales, 1.0))),
                      "shrunk": int(np.sum(scales < 1.0 - 1e-9)),
                      "widened": int(np.sum(scales > 1.0 + 1e-9))},
            "retimed": int(sum(abs(getattr(r, "timing_scale", 1.0) - 1.0) > 1e-9
                               for r in results)),
            "reversed": int(sum(getattr(r, "variant", "") == "reversed" for r in results)),
            "methods": dict(sorted(Counter(getattr(r, "method", "search") for r in results)
                                   .items())),
            "learned_success_rate": float(np.mean([
                getattr(p.result, "method", "") == "learned" and p.evaluation.success
                for p in planned])),
            "accepted_rate": float(np.mean([getattr(r, "accepted", True) for r in results])),
            "checks_per_plan": float(np.mean([getattr(r, "n_checked", 0) for r in results])),
        }

    def trajectory_columns(self, positions: np.ndarray) -> dict[str, np.ndarray]:
        """Body positions of both vehicles for the CSV: ``body1_x`` ... ``body2_z`` (T,)."""
        bodies = body_positions(np.asarray(positions, dtype=float), self.geometry)
        return {f"body{i + 1}_{axis}": bodies[:, i, a]
                for i in range(2) for a, axis in enumerate("xyz")}

    def write_figures(self, out_dir: Path) -> dict[str, Path]:
        """Thesis Fig. 3.5, 3.7, 4.7 and 4.9 as PNGs (:func:`.plots.write_figures`)."""
        from planner.scenarios.aerial.plots import write_figures

        return write_figures(out_dir, self)

    def draw_environment(self, ax: Any, env: Mapping[str, Any], color: Any) -> None:
        """Obstacle footprints in the x-y plane (used by :func:`planner.plotting.plot_plans`)."""
        from matplotlib.patches import Circle, Rectangle

        for obstacle in self.obstacles(env):
            if isinstance(obstacle, Box):
                lower, upper = obstacle.lower, obstacle.upper
                ax.add_patch(Rectangle((lower[0], lower[1]), upper[0] - lower[0],
                                       upper[1] - lower[1], facecolor=color, edgecolor="none",
                                       alpha=0.3, zorder=2))
            else:
                ax.add_patch(Circle(tuple(obstacle.center), obstacle.radius, facecolor=color,
                                    edgecolor="none", alpha=0.3, zorder=2))

