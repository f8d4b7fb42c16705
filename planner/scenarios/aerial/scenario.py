"""The aerial-transport scenario (thesis 3.3.2, 4.3.2) behind the generic workflow.

Two hexacopters with 2-DoF arms carry a rigid bar; ``q = [x_o, y_o, z_o, psi_o, eta11, eta12,
eta21]`` (N = 7, world frame: x from start to goal, y left, z up; metres, radians). Environments
are the JSON objects of :mod:`.environment` (start and goal poses, boxes and cylinders); their
k = 8 features are the primary obstacle's edges in the travel frame and the end yaws.

Generalization (DESIGN.md §1.3)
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
:meth:`AerialTransport.manage_demonstrations` runs :func:`pdmp._management.manage_demonstrations`
once per class against the ``[safety]`` unsafe sets, with :class:`ClassDemonstrator` as the
generator (OMPL with the unsafe sets as obstacles, walled into the class and onto the side of the
set the loop continues from), so classes never mix there either. The demonstrations it plans
(failures too) are cached as ``aerial-transport-managed-<key>.npz`` in ``write_dir`` (``pdmp
safety``: the cache directory); the ones the thesis 4.3.2 run needs ship read-only in the
package's ``data/``, which is searched first and never written.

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
import hashlib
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
from pdmp._management import (
    ManagedDemo,
    ManagementResult,
    ManagementSettings,
    manage_demonstrations,
)
from pdmp._mapping import make_mapping
from pdmp._parametric import PDMP
from pdmp._primitive import GeneralizedPrimitive, PlanResult, learn_primitive
from pdmp._safety import BodyCylinder as SafetyBodyCylinder
from pdmp._safety import Cylinder as SafetyCylinder
from pdmp._safety import UnsafeSet
from planner.scenarios.aerial.active import (
    ActiveResult,
    active_cache_paths,
    active_settings_hash,
    load_active,
    run_active,
    save_active,
)
from planner.scenarios.aerial.collision import (
    envelope_steps,
    swept_clearance,
    swept_clearance_margin,
)
from planner.scenarios.aerial.config import (
    STATE_NAMES,
    AerialConfig,
    ClassSettings,
    CylinderSettings,
    PrimitiveSettings,
    TwinSettings,
    ValidationSettings,
)
from planner.scenarios.aerial.demos import DemoSet as AerialDemoSet
from planner.scenarios.aerial.demos import (
    avoidance_label,
    cache_paths,
    committed_cache_dir,
    demo_environments,
    demo_settings_hash,
    generate_demonstrations,
    load_demonstrations,
    load_managed_demo,
    managed_demo_path,
    plan_demonstration,
    save_demonstrations,
    save_managed_demo,
    split_label,
)
from planner.scenarios.aerial.environment import (
    FEATURE_NAMES,
    features,
    obstacles_of,
    parse_environment,
    parse_environments,
    pose_of,
    primary_obstacle,
)
from planner.scenarios.aerial.family import sample_environments
from planner.scenarios.aerial.geometry import (
    Box,
    Cylinder,
    Obstacle,
    body_positions,
    centre_lengths,
    envelope_clearance,
)
from planner.scenarios.aerial.online import OnlineLearner, OnlineSettings
from planner.scenarios.aerial.planning import has_path
from planner.scenarios.aerial.settings import EnvironmentFamily
from planner.scenarios.aerial.verify import EnvelopeVerifier
from planner.scenarios.base import DemoSet, Evaluation, Scenario

__all__ = [
    "STATE_NAMES",
    "PrimitiveSettings",
    "ClassSettings",
    "ValidationSettings",
    "TwinSettings",
    "CylinderSettings",
    "AerialConfig",
    "AerialTransport",
    "envelope_steps",
    "swept_clearance",
    "swept_clearance_margin",
    "obstacle_to_json",
    "centre_lengths",
    "mirror_states",
    "mirror_environment",
    "reverse_trajectory",
    "ClassManagement",
    "ClassDemonstrator",
]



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


def obstacle_to_json(obstacle: Obstacle) -> dict[str, Any]:
    """The environment-file object of an obstacle."""
    if isinstance(obstacle, Box):
        return {"box": {"center": [float(v) for v in obstacle.center],
                        "half_size": [float(v) for v in obstacle.half_size]}}
    return {"cylinder": {"center": [float(v) for v in obstacle.center],
                         "radius": float(obstacle.radius), "z_min": float(obstacle.z_min),
                         "z_max": float(obstacle.z_max)}}


def mirror_states(states: np.ndarray) -> np.ndarray:
    """The mirror ``R`` of configurations (or velocities) (T, 7) across the plane ``x = 0``.

    ``x -> -x``, ``psi -> -psi`` (the bar direction ``(cos psi, sin psi)`` mirrors to
    ``(-cos psi, sin psi)``, which is the bar at ``-psi`` with the two vehicles swapped), and the
    vehicles' joints swap: ``eta11 <-> eta21``, ``eta12`` unchanged (the flatness tilt of
    :func:`.geometry.flat_body_tilt` changes sign, and ``eta11 = eta_nom + theta`` while
    ``eta21 = eta_nom - theta``). ``R`` is linear and its own inverse.
    """
    states = np.asarray(states, dtype=float)
    mirrored = states.copy()
    mirrored[..., 0] = -states[..., 0]
    mirrored[..., 3] = -states[..., 3]
    mirrored[..., 4], mirrored[..., 6] = states[..., 6], states[..., 4]
    return mirrored


def mirror_environment(env: Mapping[str, Any]) -> dict:
    """The mirrored environment: start and goal swapped, everything mirrored across ``x = 0``."""
    def pose(values: Sequence[float]) -> list[float]:
        return [-float(values[0]), float(values[1]), float(values[2]), -float(values[3])]

    mirrored = {"start": pose(env["goal"]), "goal": pose(env["start"]), "obstacles": []}
    for obstacle in obstacles_of(env):
        if isinstance(obstacle, Box):
            centre = (-obstacle.center[0], obstacle.center[1], obstacle.center[2])
            mirrored["obstacles"].append(obstacle_to_json(Box(centre, obstacle.half_size)))
        else:
            centre = (-obstacle.center[0], obstacle.center[1])
            mirrored["obstacles"].append(obstacle_to_json(
                Cylinder(centre, obstacle.radius, obstacle.z_min, obstacle.z_max)))
    return mirrored


def reverse_trajectory(
    positions: np.ndarray, start_state: np.ndarray, window: int
) -> tuple[np.ndarray, np.ndarray]:
    """Mirror and time-reverse a trajectory, then blend its beginning onto the start at rest.

    Parameters
    ----------
    positions : (K + 1, 7) the mirrored-environment motion ``q'``.
    start_state : (7,) the start of the original motion.
    window : samples ``W`` of the blend.

    Returns
    -------
    positions : (K + 1, 7) ``q_k = R q'_{K-k} + dp h00(k / W) + W dd h10(k / W)`` for ``k < W``
        (``h00 = 2u^3 - 3u^2 + 1``, ``h10 = u^3 - 2u^2 + u``, cubic Hermite), with
        ``dp = start - R q'_K`` and ``dd = -(R q'_{K-1} - R q'_K)`` (per-sample displacement):
        the first sample is the start and the first step is zero, as for a start at rest.
    correction_rate : (K + 1, 7) the blend's change per sample (divide by ``dt`` for velocity).
    """
    reversed_states = mirror_states(np.asarray(positions, dtype=float)[::-1])
    count = reversed_states.shape[0]
    window = int(min(max(window, 2), count - 1))
    offset = np.asarray(start_state, dtype=float) - reversed_states[0]
    step = -(reversed_states[1] - reversed_states[0])
    u = np.clip(np.arange(count) / window, 0.0, 1.0)
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    dh00, dh10 = (6 * u**2 - 6 * u) / window, 3 * u**2 - 4 * u + 1
    inside = (np.arange(count) < window)[:, None]
    correction = np.where(inside, offset * h00[:, None] + window * step * h10[:, None], 0.0)
    rate = np.where(inside, offset * dh00[:, None] + step * dh10[:, None], 0.0)
    return reversed_states + correction, rate


# ------------------------------------------------------------------------------- the scenario
class AerialTransport(Scenario):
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

    # --------------------------------------------------------------- demonstrations
    def _cached_demonstrations(self) -> AerialDemoSet | None:
        if self.config.active is not None:
            loaded = self.load_active_set(None)
            return None if loaded is None else loaded.demos
        return load_demonstrations(self.settings, committed_cache_dir())

    def active_key(self) -> str:
        """Cache key of the ``[active]`` demonstration set (:func:`.active.active_settings_hash`).

        The model settings the loop planned with (``[primitive]``, ``[classes]``) are recorded in
        the set's JSON but not keyed: tuning the online decision must not discard an hour of
        OMPL demonstrations.
        """
        if self.config.active is None:
            raise ValueError(f"{self.config_path}: no [active] section")
        return active_settings_hash(self.settings, self.config.active)

    def load_active_set(self, cache_dir: Path | None) -> ActiveResult | None:
        """The active set from the package's ``data/``, else ``cache_dir``; None if neither."""
        if getattr(self, "_active_result", None) is not None:
            return self._active_result
        key = self.active_key()
        for folder in (committed_cache_dir(), cache_dir):
            if folder is not None:
                loaded = load_active(key, folder)
                if loaded is not None:
                    self._active_result: ActiveResult | None = loaded
                    return loaded
        return None

    def active_set(self, cache_dir: Path | None, progress: bool = True,
                   n_workers: int | None = None, force: bool = False) -> tuple[ActiveResult, str]:
        """The ``[active]`` set and where it came from (``committed``, ``cache``, ``planned``);
        planned (minutes of OMPL, :func:`.active.run_active`) and written to ``cache_dir``
        when no cache holds it or with ``force``."""
        key = self.active_key()
        if not force:
            if load_active(key, committed_cache_dir()) is not None:
                return self.load_active_set(None), "committed"  # type: ignore[return-value]
            loaded = self.load_active_set(cache_dir)
            if loaded is not None:
                return loaded, "cache"
        result = run_active(self, self.config.active, key, progress, n_workers)
        if cache_dir is not None:
            save_active(result, key, cache_dir, {
                "hashed": json.loads(json.dumps(to_plain(self.settings))),
                "active": to_plain(self.config.active),
                "model": {"primitive": to_plain(self.config.primitive),
                          "classes": to_plain(self.config.classes)}})
        self._active_result = result
        return result, "planned"

    @staticmethod
    def as_base_demos(demos: AerialDemoSet) -> DemoSet:
        """The generic :class:`planner.scenarios.base.DemoSet` of an aerial set."""
        return DemoSet(list(demos.env), list(demos.times), list(demos.states), list(demos.labels))

    def demonstration_set(
        self,
        cache_dir: Path | None,
        progress: bool = True,
        generate: bool = True,
        n_workers: int | None = None,
    ) -> AerialDemoSet:
        """The 24 OMPL demonstrations with their paths and planner statistics.

        Looked up in the package's committed set, then in ``cache_dir``; planned in parallel (and
        written to ``cache_dir``) when neither holds them and ``generate`` is set.
        """
        if self.config.active is not None:
            loaded = self.load_active_set(cache_dir)
            if loaded is None:
                if not generate:
                    raise RuntimeError("aerial-transport: no cached active demonstration set "
                                       "for these settings; run `pdmp demos aerial-transport "
                                       "--active`")
                loaded, _ = self.active_set(cache_dir, progress, n_workers)
            return loaded.demos
        demos = self._cached_demonstrations()
        if demos is None and cache_dir is not None:
            demos = load_demonstrations(self.settings, cache_dir)
        if demos is None:
            if not generate:
                raise RuntimeError("aerial-transport: no cached demonstrations for these "
                                   "settings; run `pdmp demos aerial-transport`")
            demos = generate_demonstrations(self.settings, cache_dir, n_workers, progress)
        return demos

    def generate_demonstrations(
        self,
        cache_dir: Path,
        n_workers: int | None = None,
        force: bool = False,
        progress: bool = True,
    ) -> dict[str, Any]:
        """``pdmp demos``: plan the 24 demonstrations with OMPL in parallel and cache them.

        Parameters
        ----------
        cache_dir : where the set is written (``aerial-transport-demos-<hash>.npz/.json``).
        n_workers : processes (None: ``[demonstrations] n_workers``; 0 = all cores).
        force : plan even if the committed set or ``cache_dir`` already holds these settings.

        Returns
        -------
        A report: count, labels per case, whether it came from a cache, the files, planner
        statistics.
        """
        demos = None if force else self._cached_demonstrations()
        source = "committed" if demos is not None else None
        if demos is None and not force:
            demos = load_demonstrations(self.settings, cache_dir)
            source = "cache" if demos is not None else None
        if demos is None:
            demos = generate_demonstrations(self.settings, None, n_workers, progress)
            save_demonstrations(demos, self.settings, cache_dir)
            source = "planned"
        folder = committed_cache_dir() if source == "committed" else cache_dir
        npz_path, json_path = cache_paths(folder, demos.settings_hash)
        lengths = [info["length_m"] for info in demos.info]
        return {
            "demos": len(demos),
            "source": source,
            "files": [str(npz_path), str(json_path)],
            "settings_hash": demos.settings_hash,
            "labels": dict(sorted(Counter(demos.labels).items())),
            "labels_as_designed": demos.labels == demos.intended_labels,
            "planner": self.config.demonstrations.planner,
            "budget_s": self.config.demonstrations.budget_s,
            "solve_time_s_total": float(sum(info["solve_time_s"] for info in demos.info)),
            "path_length_m": {"min": float(min(lengths)), "max": float(max(lengths))},
        }

    def active_report(self, cache_dir: Path, n_workers: int | None = None, force: bool = False,
                      progress: bool = True) -> dict[str, Any]:
        """``pdmp demos --active``: the ``[active]`` set (planned if no cache holds it) and its
        learning curve, written as ``aerial-transport-active-<hash16>-curve.json`` and ``.png``
        into ``cache_dir``.

        Raises
        ------
        ValueError when the config has no ``[active]`` section.
        """
        from planner.scenarios.aerial.active import plot_curve

        if self.config.active is None:
            raise ValueError(f"{self.config_path}: no [active] section (use "
                             "configs/aerial-transport-active.toml)")
        result, source = self.active_set(cache_dir, progress, n_workers, force)
        key = self.active_key()
        cache_dir.mkdir(parents=True, exist_ok=True)
        curve_json = cache_dir / f"aerial-transport-active-{key[:16]}-curve.json"
        curve_json.write_text(json.dumps({"key": key, "curve": result.curve}, indent=1))
        curve_png = plot_curve(result.curve, curve_json.with_suffix(".png"))
        folder = committed_cache_dir() if source == "committed" else cache_dir
        labels = [self.class_of(label) for label in result.demos.labels]
        return {
            "demos": len(result.demos),
            "source": source,
            "files": [str(path) for path in active_cache_paths(folder, key)],
            "settings_hash": key,
            "classes": dict(sorted(Counter(labels).items())),
            "labels": dict(sorted(Counter(result.demos.labels).items())),
            "curve": result.curve,
            "curve_files": [str(curve_json), str(curve_png)],
            "final_learned_success": result.curve[-1]["learned_success"] if result.curve
            else None,
            "solve_time_s_total": float(sum(info["solve_time_s"] for info in result.demos.info)),
        }

    def write_figures(self, out_dir: Path) -> dict[str, Path]:
        """Thesis Fig. 3.5, 3.7, 4.7 and 4.9 as PNGs (:func:`.plots.write_figures`)."""
        from planner.scenarios.aerial.plots import write_figures

        return write_figures(out_dir, self)

    def demonstrations(self, cache_dir: Path | None, progress: bool = True) -> DemoSet:
        demos = self.demonstration_set(cache_dir, progress)
        return DemoSet(list(demos.env), list(demos.times), list(demos.states), list(demos.labels))

    def class_of(self, label: str) -> str:
        """The homotopy class of a demonstration label (``[classes] by``)."""
        direction, _ = split_label(label)
        return direction if self.config.classes.by == "direction" else label

    # --------------------------------------------------------------- learning and planning
    def learn_planner(self, demos: DemoSet) -> ClassifiedPrimitive:
        """One GPR-generalized PDMP per homotopy class (DESIGN.md §1.3), never blended."""
        if not demos.labels or len(demos.labels) != len(demos):
            raise ValueError("demos: every aerial demonstration needs its avoidance label")
        classes: dict[str, list[int]] = {}
        for index, label in enumerate(demos.labels):
            classes.setdefault(self.class_of(label), []).append(index)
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
            direction = label.partition("-")[0]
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
        into one :class:`ClassifiedPrimitive` like :meth:`learn_planner`'s.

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
        by_class: dict[str, list[int]] = {}
        for index, label in enumerate(demos.labels):
            by_class.setdefault(self.class_of(label), []).append(index)
        results: dict[str, ManagementResult] = {}
        planned: dict[str, int] = {}
        used: set[str] = set()
        for label, members in by_class.items():
            # write_dir is searched too: the loop's strategies come back to a world it planned
            # (or failed on) earlier in the same run, and must not plan it again
            searched = [committed_cache_dir(), *cache_dirs]
            if write_dir is not None and write_dir not in searched:
                searched.append(write_dir)
            demonstrator = ClassDemonstrator(self, label, searched, write_dir, plan_missing)
            subset = DemoSet([demos.envs[i] for i in members], [demos.times[i] for i in members],
                             [demos.positions[i] for i in members],
                             [demos.labels[i] for i in members])
            results[label] = manage_demonstrations(demonstrator, subset, unsafe_sets, settings,
                                                   constrained=constrained, progress=progress)
            planned[label] = demonstrator.planned
            used |= demonstrator.used_files
        classes = self.config.classes
        primitive = ClassifiedPrimitive(
            {label: result.primitive for label, result in results.items()}, classes.decision,
            [STATE_NAMES.index(n) for n in classes.scaled_states], classes.scales,
            self.config.primitive.settle_fraction,
            [STATE_NAMES.index(n) for n in classes.timing_states], classes.timing_scales,
            classes.neighbours)
        return ClassManagement(primitive, results, planned, sorted(used))

    # --------------------------------------------------------------- evaluation
    def evaluate(self, env: Mapping[str, Any], positions: np.ndarray) -> Evaluation:
        positions = as_matrix(positions, "positions", n_cols=len(STATE_NAMES))
        gap = swept_clearance(positions, self.obstacles(env), self.geometry)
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


# ------------------------------------------------------------------------------- management
@dataclasses.dataclass
class ClassManagement:
    """Per-class demonstration management: the managed per-class primitive, each class's
    :class:`pdmp._management.ManagementResult`, how many demonstrations OMPL planned (the
    others came from the cache) and the names of the cache files the generator used."""

    primitive: ClassifiedPrimitive
    results: dict[str, ManagementResult]
    planned: dict[str, int] = dataclasses.field(default_factory=dict)
    cache_files: list[str] = dataclasses.field(default_factory=list)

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
                     | {"initial_unsafe_demos": len(result.report["initial_unsafe_demos"])}
                     for label, result in self.results.items()}
        totals = {key: sum(entry[key] or 0 for entry in per_class.values())
                  for key in ("removed", "added", "initial_unsafe", "final_unsafe",
                              "final_demos", "initial_unsafe_demos")}
        totals["iterations"] = max((entry["iterations"] or 0 for entry in per_class.values()),
                                   default=0)  # the classes are managed one after the other
        for key in ("criterion_s", "generator_s"):
            totals[key] = float(sum(entry[key] or 0.0 for entry in per_class.values()))
        return {"classes": per_class, **totals, "planned": dict(self.planned)}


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
    scenario : the aerial scenario (its world: fixed obstacles, environment family).
    label : the class (``over``, ``left``, ``right``; with ``[classes] by = "case"`` the case,
        e.g. ``over-yaw``, which accepts every path of its direction: whether a path turns the
        bar follows from the environment's start and goal yaw, not from the walls).
    cache_dirs : folders searched for cached managed demonstrations.
    write_dir : where new ones are written (None: not kept).
    plan_missing : plan what no cache holds (else a missing entry raises ``RuntimeError``).
    """

    def __init__(self, scenario: AerialTransport, label: str, cache_dirs: Sequence[Path] = (),
                 write_dir: Path | None = None, plan_missing: bool = True) -> None:
        self.scenario = scenario
        self.label = label
        self.direction = label.partition("-")[0]
        if self.direction not in ("over", "left", "right"):
            raise ValueError(f"label: unknown class {label!r}")
        self.cache_dirs = [Path(d) for d in cache_dirs]
        self.write_dir = None if write_dir is None else Path(write_dir)
        self.plan_missing = bool(plan_missing)
        self.name = scenario.name
        self.state_names = scenario.state_names
        self.planned = 0  # worlds planned by OMPL in this run, failures included (not cached)
        self.used_files: set[str] = set()  # cache file names read or written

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
        return self.scenario.sample_environments(count, np.random.default_rng(seed))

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

        A centre set, and any set for ``over``: on ``guess``'s side, the sign of ``y_o - c_y``
        averaged over the guess's samples within the set's x extent (without a guess, or one
        that never comes near, the generator is free). A body set
        (:class:`pdmp._safety.BodyCylinder`) for ``left`` and ``right``: on the class's own side
        (+y, -y: the side it passes the box), so the class stays one homotopy class around the box
        and the set together: with the whole envelope kept out of a set near the start, the gap
        between the set and a box beside it is often too narrow (OMPL finds no path on the
        guess's side there), and a class passing the set on one side here and on the other
        elsewhere cannot be generalized (the regression between the two crosses the set). The
        other side is closed by a thin slab (``2 * _SLAB_HALF_M`` thick, at the set's x) from the
        set's centre out to the y bound.
        """
        bounds = self.scenario.config.bounds
        walls = []
        for unsafe_set, obstacle in zip(unsafe_sets, self.obstacles_for(unsafe_sets, clearance_m),
                                        strict=True):
            if isinstance(unsafe_set, SafetyBodyCylinder) and self.direction != "over":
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
        plain = {"demonstrations": demo_settings_hash(self.scenario.settings),
                 "world": json.loads(json.dumps(world)), "class": self.label}
        if self.label != self.direction:  # a case class: accepts its direction (key of the rule)
            plain["accepts"] = "direction"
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
        (:meth:`side_walls`: the side of ``initial_guess``, the nearby demonstration the loop
        continues from, or for a body set the class's own side). Raises
        ``RuntimeError`` when OMPL finds no valid path or the path is not of this class.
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
        except (RuntimeError, ValueError) as error:
            # a failure is a result too: cached, so a re-run does not plan it again
            if self.write_dir is not None:
                save_managed_demo(self.write_dir, key, world, "", None, None, str(error))
            raise RuntimeError(str(error)) from None
        if self.write_dir is not None:
            save_managed_demo(self.write_dir, key, world, label, plan["times"], plan["states"])
        return plan["times"], plan["states"]
