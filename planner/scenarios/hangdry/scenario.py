"""The hang-dry scenario (thesis 6.2) for the generic workflow and its own commands.

Planner: a seg-PDMP of six phases (:mod:`pdmp._segmented`), each phase's segments expressed in
the team's translation frame (the centroid of the two base origins at the phase's start), one
PDMP per phase with GPRs for its style, time and regional goal; column 0 of every phase's
environment parameters is its homotopy class (the avoidance side), so left and right passes are
never blended. Segmentation: by the demonstrator's labels. Phase decision: nearest centroid of
the situation (:mod:`.features`). Demonstration segments of a phase with the same environment
parameters are one setting (the 20 environments are built from 16 starts, 2 pile heights,
20 obstacles and 4 hangers), so phase ``p`` learns from its ``M_p`` distinct settings (thesis
Table 6.1: 16, 2, 20, 20, 4, 4).

Hooks: :meth:`HangDry.learn_planner`, :meth:`HangDry.plan_with` (one whole mission),
:meth:`HangDry.validate_missions` (``pdmp validate hang-dry --obstacles K``),
:meth:`HangDry.compare_methods` (``pdmp compare hang-dry``: thesis Table 6.2),
:meth:`HangDry.generate_demonstrations` (``pdmp demos hang-dry``) and
:meth:`HangDry.write_figures` (``--plot``: thesis Fig. 6.7-6.9).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._config import configs_dir
from pdmp._primitive import PlanResult
from pdmp._segmented import (
    FrameRule,
    PhaseDecider,
    SegmentationCriterion,
    SegPDMP,
    SegSettings,
    load_seg_model,
    save_seg_model,
    segment_demonstration,
)
from planner.scenarios.base import DemoSet, Evaluation, Scenario
from planner.scenarios.hangdry.body import STATE_NAMES, end_effectors, read_cloth, read_robot_body
from planner.scenarios.hangdry.demos import (
    HangDryDemos,
    committed_dir,
    default_workers,
    generate_set,
    load_set,
    settings_hash,
)
from planner.scenarios.hangdry.environment import (
    HangDryEnv,
    environment_to_json,
    parse_environment,
)
from planner.scenarios.hangdry.features import DECISION_NAMES, phase_parameters, situation
from planner.scenarios.hangdry.geometry import CollisionModel
from planner.scenarios.hangdry.layout import Layout
from planner.scenarios.hangdry.online import METHODS, HangDryPlanner, MissionResult
from planner.scenarios.hangdry.settings import PHASES, HangDryConfig

__all__ = ["HangDry", "MissionPlanResult", "expected_sequence", "THESIS_TABLE_6_2"]

#: thesis Table 6.1 and 6.2 (hang-dry rows): per phase M, L, time length (samples), learning and
#: online times (ms); the mission's demonstration time (s), learning and online times (ms)
THESIS_TABLE_6_2 = {
    "n_dims": 14, "demos": 20, "demonstrations_s": 156.24, "learning_ms": 44.57,
    "online_ms": 16.55,
    "phases": {
        "approach": {"M": 16, "L": 36, "samples": 230, "learning_ms": 5.88, "online_ms": 1.04},
        "grasp": {"M": 2, "L": 4, "samples": 50, "learning_ms": 1.25, "online_ms": 0.54},
        "avoid": {"M": 20, "L": 58, "samples": 750, "learning_ms": 12.29, "online_ms": 4.96},
        "pass": {"M": 20, "L": 79, "samples": 525, "learning_ms": 12.50, "online_ms": 5.25},
        "stretch": {"M": 4, "L": 53, "samples": 125, "learning_ms": 9.17, "online_ms": 3.16},
        "hang": {"M": 4, "L": 43, "samples": 175, "learning_ms": 4.47, "online_ms": 1.60},
    },
}


def expected_sequence(n_obstacles: int) -> list[str]:
    """The phases a mission with ``n_obstacles`` boxes must run, in order."""
    return ["approach", "grasp", *(["avoid", "pass"] * n_obstacles), "stretch", "hang"]


@dataclass(frozen=True)
class MissionPlanResult(PlanResult):
    """A whole-mission plan (:class:`pdmp._primitive.PlanResult`) with its phases.

    ``times`` are not uniform (each phase has its own sample period); ``mission`` holds the
    phases, their methods and clearances; ``method`` is ``optimizer`` when any phase needed the
    search, else ``seg-pdmp``."""

    mission: MissionResult | None = None
    method: str = METHODS[0]
    accepted: bool = True


class HangDry(Scenario):
    """Two mobile manipulators hang a cloth (see the module docstring)."""

    name = "hang-dry"
    state_names = STATE_NAMES
    env_param_names = ("pile_height", "hanger_gap", "hanger_y", "hanger_height", "obstacles")

    def __init__(self, config: HangDryConfig, config_path: Path) -> None:
        super().__init__(config, config_path)
        root = configs_dir().parent
        self.urdf_paths = (root / config.robot.urdf, root / config.cloth.urdf)
        try:
            body = read_robot_body(self.urdf_paths[0], config.robot.arm_mount_offset_m)
            cloth = read_cloth(self.urdf_paths[1])
        except ValueError as error:
            raise ValueError(f"{config_path}: robot.urdf / cloth.urdf: {error}") from None
        self.layout = Layout(config, body, cloth)
        self._planners: dict[int, HangDryPlanner] = {}

    # --------------------------------------------------------------- environments
    def parse_environments(self, data: Any, source: str = "environment") -> list[HangDryEnv]:
        items = data if isinstance(data, list) else [data]
        if not items:
            raise ValueError(f"{source}: empty list of environments")
        envs = []
        for i, item in enumerate(items):
            where = f"{source}[{i}]" if isinstance(data, list) else source
            env = parse_environment(item, where)
            self.layout.check(env, where)
            envs.append(env)
        return envs

    def env_to_json(self, env: HangDryEnv) -> dict[str, Any]:
        return environment_to_json(env)

    def sample_environments(self, count: int, rng: np.random.Generator,
                            n_obstacles: int | None = None) -> list[HangDryEnv]:
        """Random held-out environments (``k = i mod 4`` obstacles unless ``n_obstacles``)."""
        return self.layout.sample(count, rng, n_obstacles)

    def features(self, env: HangDryEnv) -> np.ndarray:
        """A summary of the environment (k = 5): pile height, the hanger's gap, y and height,
        and the obstacle count. The planner's own parameters are per phase
        (:func:`~planner.scenarios.hangdry.features.phase_parameters`); a single whole-mission
        PDMP cannot take a varying number of obstacles."""
        return np.array([env.pile_height, env.hanger_center[0] - env.pile_center[0],
                         env.hanger_center[1] - env.lane_y, env.hanger_height,
                         float(len(env.obstacles))])

    def start_goal(self, env: HangDryEnv) -> tuple[np.ndarray, np.ndarray]:
        return self.layout.start(env), self.layout.hang(env)

    # --------------------------------------------------------------- demonstrations
    def demonstration_set(self, cache_dir: Path | None, progress: bool = True,
                          workers: int | None = None, force: bool = False) -> HangDryDemos:
        """The 20 demonstrations: the committed set, else the cache, else optimized now."""
        key, settings = settings_hash(self.layout, self.urdf_paths)
        if not force:
            for folder in (committed_dir(), cache_dir):
                found = load_set(folder, key)
                if found is not None:
                    return found
        return generate_set(self.layout, self.layout.demonstration_environments(), key,
                            settings, cache_dir, default_workers(workers), progress)

    def demonstrations(self, cache_dir: Path | None, progress: bool = True) -> DemoSet:
        demos = self.demonstration_set(cache_dir, progress)
        return DemoSet(list(demos.envs), list(demos.times), list(demos.positions),
                       list(demos.labels))

    def generate_demonstrations(self, cache_dir: Path, n_workers: int | None = None,
                                force: bool = False, progress: bool = True) -> dict[str, Any]:
        """``pdmp demos hang-dry``: the set, its phase counts and the optimizer's times."""
        started = time.perf_counter()
        demos = self.demonstration_set(cache_dir, progress, n_workers, force)
        per_phase = {phase: float(sum(s.get(phase, 0.0) for s in demos.solve_s))
                     for phase in PHASES}
        sides = Counter(side for row in demos.sides for side in row)
        return {"demos": len(demos), "optimizer": "casadi+IPOPT (one NLP per phase)",
                "settings_hash": demos.settings_hash, "optimizer_s": per_phase,
                "optimizer_total_s": float(sum(per_phase.values())),
                "avoidance_sides": {"left": sides.get(1.0, 0), "right": sides.get(-1.0, 0)},
                "distinct_settings": self.distinct_settings(demos),
                "load_or_generate_s": time.perf_counter() - started}

    # --------------------------------------------------------------- learning
    def segmentation_criterion(self) -> SegmentationCriterion:
        return SegmentationCriterion("labels")

    def seg_settings(self) -> SegSettings:
        p = self.config.primitive
        return SegSettings(p.n_phase_points, p.energy_threshold, p.n_kernels, p.basis_fit,
                           velocity_compensation=True, hit_goal_exactly=True)

    def frame_rule(self) -> FrameRule:
        return FrameRule("translation", xy_pairs=((0, 1), (7, 8)))

    def segments(self, demos: DemoSet | HangDryDemos, distinct: bool = True
                 ) -> tuple[list, list, list]:
        """Per demonstration: its segments, their environment parameters and decision features;
        with ``distinct``, a segment whose phase setting was already seen is left out."""
        criterion = self.segmentation_criterion()
        sides = getattr(demos, "sides", None)
        seen: set[tuple] = set()
        segments, params, decisions = [], [], []
        for m, (env, times, positions) in enumerate(zip(demos.envs, demos.times,
                                                        demos.positions, strict=True)):
            found = segment_demonstration(times, positions, criterion, labels=demos.labels[m],
                                          name=f"demonstration {m}")
            names = [s.phase for s in found]
            if names != expected_sequence(len(env.obstacles)):
                raise ValueError(f"demonstration {m}: phases {names}, expected "
                                 f"{expected_sequence(len(env.obstacles))}")
            kept, kept_params, kept_decisions = [], [], []
            obstacle = 0
            for segment in found:
                start = segment.positions[0]
                side = 0.0
                if segment.phase == "avoid":
                    side = (sides[m][obstacle] if sides is not None
                            else self._side_reached(env, segment.positions[-1], obstacle))
                    obstacle += 1
                r = phase_parameters(self.layout, env, segment.phase, start, side)
                key = (segment.phase, *np.round(r, 6).tolist())
                if distinct and key in seen:
                    continue
                seen.add(key)
                kept.append(segment)
                kept_params.append(r)
                kept_decisions.append(situation(env, start))
            segments.append(kept)
            params.append(kept_params)
            decisions.append(kept_decisions)
        return segments, params, decisions

    @staticmethod
    def _side_reached(env: HangDryEnv, q_end: np.ndarray, obstacle: int) -> float:
        box = env.obstacles[obstacle]
        return 1.0 if 0.5 * (q_end[1] + q_end[8]) >= box.center[1] else -1.0

    def distinct_settings(self, demos: DemoSet | HangDryDemos) -> dict[str, int]:
        """``M_p``: the distinct settings each phase learns from."""
        segments, _, _ = self.segments(demos)
        counts = Counter(s.phase for demo in segments for s in demo)
        return {phase: counts.get(phase, 0) for phase in PHASES}

    def learn_planner(self, demos: DemoSet | HangDryDemos) -> SegPDMP:
        """Segment by labels and fit one PDMP and three GPRs per phase (and class)."""
        segments, params, decisions = self.segments(demos)
        return SegPDMP.fit(segments, params, self.seg_settings(), self.frame_rule(),
                           PhaseDecider("centroid"), decisions, class_columns=(0,))

    def save_planner(self, path: Path, planner: SegPDMP, extra: dict[str, Any] | None = None
                     ) -> Path:
        return save_seg_model(path, planner, self.name, self.config_hash, extra)

    def load_planner(self, path: Path) -> SegPDMP:
        return load_seg_model(path, self.name, self.config_hash)[0]

    def describe_planner(self, planner: SegPDMP) -> dict[str, Any]:
        summary = planner.summary()
        summary["decision_features"] = list(DECISION_NAMES)
        return summary

    def online(self, planner: SegPDMP, fallback: bool = True) -> HangDryPlanner:
        """The online planner of a learned seg-PDMP (its closed forms computed once)."""
        key = (id(planner), fallback)
        if key not in self._planners:
            self._planners[key] = HangDryPlanner(planner, self.layout, fallback)
        return self._planners[key]

    # --------------------------------------------------------------- planning
    def plan_with(self, planner: SegPDMP, env: HangDryEnv) -> MissionPlanResult:
        """One whole mission, phases decided online, as a :class:`MissionPlanResult`."""
        mission = self.online(planner).plan(env)
        if not mission.phases:
            raise ValueError(f"hang-dry: no phase could be planned ({mission.reason})")
        searched = any(p.method == METHODS[2] for p in mission.phases)
        return MissionPlanResult(
            times=mission.times, positions=mission.positions, velocities=mission.velocities,
            style=np.zeros(0),
            gp_variance=float(max(p.gp_variance for p in mission.phases)),
            duration_s=float(mission.times[-1]), plan_time_ms=mission.plan_time_ms,
            mission=mission, method=METHODS[2] if searched else METHODS[0],
            accepted=mission.completed)

    def phase_index_of(self, env: HangDryEnv, positions: np.ndarray) -> np.ndarray:
        """Phases (T,) inferred from a trajectory alone (for :meth:`evaluate`): approach until
        both grippers are at their grasp points, grasp until the cloth is lifted, carrying
        (avoid) after, hang once the grippers are on the two sides of the bar and lowering."""
        grippers = end_effectors(positions, self.layout.body)
        points = self.layout.grasp_points(env)
        points[:, 2] += self.config.cloth.hover_m
        at_pile = np.linalg.norm(grippers - points, axis=-1).max(axis=-1) < 0.02
        index = np.zeros(len(positions), dtype=int)
        if not at_pile.any():
            return index
        held = int(np.argmax(at_pile))
        index[held:] = PHASES.index("grasp")
        model = CollisionModel(self.layout, env)
        lifted = np.flatnonzero(grippers[held:, :, 2].min(axis=-1) > model.lift_level_m)
        if lifted.size:
            index[held + lifted[0]:] = PHASES.index("avoid")
        x_h = env.hanger_center[0]
        straddle = (grippers[:, 0, 0] - x_h) * (grippers[:, 1, 0] - x_h) < 0.0
        lowering = grippers[:, :, 2].max(axis=-1) < self.config.formation.stretch_height_m - 0.01
        hanging = np.flatnonzero(straddle & lowering & (np.arange(len(positions)) > held))
        if hanging.size:
            index[hanging[0]:] = PHASES.index("hang")
        return index

    def evaluate(self, env: HangDryEnv, positions: np.ndarray) -> Evaluation:
        """Clearance (every body, exact), goal error (the grippers at the end of the hang),
        travel of both bases, success (collision-free, never over-stretched, cloth hung)."""
        from planner.scenarios.hangdry.online import cloth_on_hanger

        positions = np.asarray(positions, dtype=float)
        phase = self.phase_index_of(env, positions)
        clearance = CollisionModel(self.layout, env).evaluate(positions, phase)
        goal = end_effectors(self.layout.hang(env), self.layout.body)
        goal_error = float(np.linalg.norm(end_effectors(positions[-1], self.layout.body) - goal,
                                          axis=-1).max())
        travel = float(sum(np.linalg.norm(np.diff(positions[:, 7 * i:7 * i + 2], axis=0),
                                          axis=1).sum() for i in range(2)))
        v = self.config.validation
        success = (clearance.min_clearance_m >= v.min_clearance_m
                   and clearance.max_stretch_m <= v.stretch_tolerance_m
                   and goal_error <= v.goal_tolerance_m
                   and cloth_on_hanger(self.layout, env, positions[-1]))
        return Evaluation(clearance.min_clearance_m, goal_error, travel, bool(success))

    # --------------------------------------------------------------- validation
    def mission_report(self, env: HangDryEnv, mission: MissionResult) -> dict[str, Any]:
        """Figures of one planned mission: sequence, order, clearance, stretch, goal errors,
        methods and times."""
        expected = expected_sequence(len(env.obstacles))
        clearance = min(p.clearance.min_clearance_m for p in mission.phases)
        stretch = max(p.clearance.max_stretch_m for p in mission.phases)
        slack = min(p.clearance.min_slack_m for p in mission.phases)
        goal_error = max(float(np.abs(p.positions[-1] - p.target).max())
                         for p in mission.phases)
        v = self.config.validation
        in_order = mission.sequence == expected
        success = (mission.completed and in_order and clearance >= v.min_clearance_m
                   and stretch <= v.stretch_tolerance_m and slack >= 0.0
                   and goal_error <= v.goal_tolerance_m)
        return {
            "success": bool(success), "completed": mission.completed, "in_order": in_order,
            "sequence": mission.sequence, "min_clearance_m": clearance,
            "max_cloth_stretch_m": stretch, "min_cloth_slack_m": slack,
            "goal_error": goal_error, "methods": [p.method for p in mission.phases],
            "gp_variance": max(p.gp_variance for p in mission.phases),
            "plan_ms": [(p.phase, p.plan_ms) for p in mission.phases],
            "decision_ms": [p.decision_ms for p in mission.phases],
            "check_ms": [p.check_ms for p in mission.phases],
            "aim_ms": [p.aim_ms for p in mission.phases],
            "search_ms": [p.search_ms for p in mission.phases],
            "reason": mission.reason,
        }

    def validate_missions(self, planner: SegPDMP, n_envs: int, seed: int,
                          n_obstacles: int | None = None, progress: bool = True,
                          fallback: bool = True) -> tuple[dict[str, Any], list[tuple]]:
        """``pdmp validate hang-dry``: ``n_envs`` random held-out missions (``k`` obstacles, or
        ``i mod 4``), every phase decided online. Returns the report and the (env, mission)
        pairs."""
        from tqdm import tqdm

        if n_envs < 1:
            raise ValueError("envs: must be at least 1")
        if n_obstacles is not None and not 0 <= n_obstacles <= 6:
            raise ValueError(f"obstacles: must be 0..6, got {n_obstacles}")
        rng = np.random.default_rng(seed)
        envs = self.sample_environments(n_envs, rng, n_obstacles)
        demonstrated = {repr(environment_to_json(e))
                        for e in self.layout.demonstration_environments()}
        online = self.online(planner, fallback)
        rows, planned = [], []
        for env in tqdm(envs, desc="validate hang-dry", disable=not progress, unit="mission"):
            if repr(environment_to_json(env)) in demonstrated:
                raise RuntimeError("validate: a random environment equals a demonstrated one")
            started = time.perf_counter()
            mission = online.plan(env)
            row = self.mission_report(env, mission)
            row["wall_ms"] = (time.perf_counter() - started) * 1e3
            row["obstacles"] = len(env.obstacles)
            rows.append(row)
            planned.append((env, mission))
        report = self.summarize_missions(rows, envs)
        report.update({"scenario": self.name, "envs": n_envs, "seed": seed,
                       "obstacles": "0..3 (i mod 4)" if n_obstacles is None else n_obstacles})
        return report, planned

    def summarize_missions(self, rows: list[dict[str, Any]], envs: list[HangDryEnv]
                           ) -> dict[str, Any]:
        """The validation report (keys in the README) from per-mission rows."""
        def rate(key: str) -> float:
            return float(np.mean([bool(r[key]) for r in rows]))

        clearances = np.array([r["min_clearance_m"] for r in rows])
        methods = Counter(m for r in rows for m in r["methods"])
        learned = [r for r in rows if METHODS[2] not in r["methods"]]
        plan_ms = np.array([sum(ms for _, ms in r["plan_ms"]) + sum(r["decision_ms"])
                            for r in rows])
        per_phase: dict[str, list[float]] = {}
        for r in rows:
            for phase, ms in r["plan_ms"]:
                per_phase.setdefault(phase, []).append(ms)

        def median_of(key: str) -> float:
            return float(np.median([ms for r in rows for ms in r[key]]))
        sequences = Counter(",".join(str(PHASES.index(p) + 1) for p in r["sequence"])
                            for r in rows)
        return {
            "success_rate": rate("success"),
            "completed_rate": rate("completed"),
            "phase_order_rate": rate("in_order"),
            "collision_free_rate": float(np.mean(clearances >= 0.0)),
            "min_clearance_m": float(clearances.min()),
            "max_cloth_stretch_m": float(max(r["max_cloth_stretch_m"] for r in rows)),
            "min_cloth_slack_m": float(min(r["min_cloth_slack_m"] for r in rows)),
            "max_goal_error": float(max(r["goal_error"] for r in rows)),
            "phase_sequences": dict(sorted(sequences.items())),
            "methods": {m: methods.get(m, 0) for m in (*METHODS, "rejected")
                        if methods.get(m, 0) or m in METHODS},
            "learned_plan_rate": len(learned) / len(rows),
            "learned_plans": len(learned),
            "searched_plans": len(rows) - len(learned),
            "plan_time_ms": {"p50": float(np.percentile(plan_ms, 50)),
                             "p90": float(np.percentile(plan_ms, 90)),
                             "p99": float(np.percentile(plan_ms, 99)),
                             "max": float(plan_ms.max())},
            "phase_plan_time_ms": {phase: float(np.median(per_phase[phase]))
                                   for phase in PHASES if phase in per_phase},
            "phase_plan_time_ms_p99": {phase: float(np.percentile(per_phase[phase], 99))
                                       for phase in PHASES if phase in per_phase},
            "decision_time_ms": median_of("decision_ms"),
            "check_time_ms": median_of("check_ms"),
            "aim_time_ms": median_of("aim_ms"),
            "search_time_s": float(sum(ms for r in rows for ms in r["search_ms"]) / 1e3),
            "flagged_out_of_range": int(sum(r["gp_variance"] > self.max_gp_variance
                                            for r in rows)),
            "failures": [{"environment": environment_to_json(env), "reason": r["reason"],
                          "sequence": r["sequence"], "min_clearance_m": r["min_clearance_m"],
                          "max_cloth_stretch_m": r["max_cloth_stretch_m"]}
                         for env, r in zip(envs, rows, strict=True) if not r["success"]][:20],
        }

    # --------------------------------------------------------------- Table 6.2
    def compare_methods(self, cache_dir: Path | None, plot_dir: Path | None = None,
                        n_heldout: int = 32, seed: int = 0) -> dict[str, Any]:
        """``pdmp compare hang-dry``: thesis Table 6.2 with this machine's numbers.

        Per phase: N, distinct demonstrations M_p, styles L_p, samples, the optimizer's time for
        the phase over all demonstrations, the phase's learning time, and its online time (the
        learned reproduction: GPRs and closed form, median of 20 warm repeats, median over the
        phase's instances in ``n_heldout`` held-out missions with 0..3 obstacles); the
        demonstrations a single PDMP would need, ``prod M_p``, computed from the phases (thesis
        Table 6.1: 204,800).
        """
        from pdmp._segmented import PhaseModel, collect_phase_data, demonstration_counts

        demos = self.demonstration_set(cache_dir, progress=False)
        started = time.perf_counter()
        planner = self.learn_planner(demos)
        learn_ms = (time.perf_counter() - started) * 1e3
        segments, params, decisions = self.segments(demos)
        data = collect_phase_data(segments, params, self.frame_rule(), decisions)
        learn_phase_ms = {}
        for phase in PHASES:
            begun = time.perf_counter()
            PhaseModel.fit(data[phase], self.seg_settings(), phase, (0,))
            learn_phase_ms[phase] = (time.perf_counter() - begun) * 1e3
        report, planned = self.validate_missions(planner, n_heldout, seed, None, progress=False)
        online_ms: dict[str, list[float]] = {}
        decision_ms: dict[str, list[float]] = {}
        rollouts = self.online(planner).rollouts
        for env, mission in planned:
            velocity = np.zeros(14)
            for p in mission.phases:
                # warm: the reproduction repeated (its first call in a mission also pays for
                # cold caches; the validation's plan_ms keeps that figure)
                params = phase_parameters(self.layout, env, p.phase, p.positions[0], p.side)
                rollout = rollouts[p.phase]
                repeats = []
                for _ in range(20):
                    begun = time.perf_counter()
                    rollout.plan(params, p.positions[0], velocity, p.target)
                    repeats.append((time.perf_counter() - begun) * 1e3)
                online_ms.setdefault(p.phase, []).append(float(np.median(repeats)))
                decision_ms.setdefault(p.phase, []).append(p.decision_ms)
                velocity = p.velocities[-1]
        distinct = self.distinct_settings(demos)
        counts = demonstration_counts([distinct[p] for p in PHASES])
        thesis_counts = demonstration_counts([THESIS_TABLE_6_2["phases"][p]["M"]
                                              for p in PHASES])
        rows = {}
        for phase in PHASES:
            model = planner.phases[phase]
            rows[phase] = {
                "N": model.pdmp.n_dims, "M": distinct[phase], "L": model.pdmp.n_styles,
                "samples": self.config.seg.phase_samples[PHASES.index(phase)],
                "demonstration_s": float(sum(s.get(phase, 0.0) for s in demos.solve_s)),
                "learning_ms": learn_phase_ms[phase],
                "online_ms": float(np.median(online_ms.get(phase, [float("nan")]))),
                "online_ms_p90": float(np.percentile(online_ms.get(phase, [float("nan")]),
                                                     90)),
                "decision_ms": float(np.median(decision_ms.get(phase, [float("nan")]))),
                "thesis": THESIS_TABLE_6_2["phases"][phase],
            }
        mission_online = [sum(p.plan_ms + p.decision_ms for p in m.phases) for _, m in planned]
        result = {
            "scenario": self.name,
            "demos": len(demos),
            "phases": rows,
            "demonstration_s": float(sum(sum(s.values()) for s in demos.solve_s)),
            "learning_ms": learn_ms,
            "mission_online_ms": float(np.median(mission_online)),
            "single_pdmp_demonstrations": counts["pdmp_fixed_order"],
            "seg_pdmp_demonstrations": len(demos),
            "thesis_single_pdmp_demonstrations": thesis_counts["pdmp_fixed_order"],
            "demonstration_counts": counts,
            "heldout_missions": {k: report[k] for k in ("envs", "success_rate",
                                                        "min_clearance_m",
                                                        "max_cloth_stretch_m",
                                                        "phase_sequences", "methods")},
            "thesis": {k: v for k, v in THESIS_TABLE_6_2.items() if k != "phases"},
        }
        result["table_6_2"] = format_table_6_2(result)
        if plot_dir is not None:
            result["plots"] = {k: str(v) for k, v in self.write_figures(
                Path(plot_dir), demos, planner, planned).items()}
        return result

    # --------------------------------------------------------------- figures
    def plot_validation(self, path: Path, planned: list[tuple[HangDryEnv, MissionResult]]
                        ) -> Path:
        """``pdmp validate hang-dry --plot FILE``: the first mission of each obstacle count with
        its phase bar (as Fig. 6.9), written to ``FILE``."""
        from planner.scenarios.hangdry.plots import plot_missions

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        written = plot_missions(path.parent, self, _first_of_each_count(planned))
        return written.replace(path)

    def write_figures(self, plot_dir: Path, demos: HangDryDemos | None = None,
                      planner: SegPDMP | None = None, planned: list | None = None
                      ) -> dict[str, Path]:
        """Thesis Fig. 6.7 (demonstrations), 6.8 (the six phases), 6.9 (one and three
        obstacles with the phase bar)."""
        from planner.scenarios.demo_cache import default_cache_dir
        from planner.scenarios.hangdry.plots import (
            plot_demonstrations,
            plot_missions,
            plot_phases,
        )

        demos = demos or self.demonstration_set(default_cache_dir(), progress=False)
        planner = planner or self.learn_planner(demos)
        plot_dir = Path(plot_dir)
        plot_dir.mkdir(parents=True, exist_ok=True)
        rng = np.random.default_rng(12)
        online = self.online(planner)
        missions = []
        for k in (1, 3):
            env = self.sample_environments(1, rng, k)[0]
            missions.append((env, online.plan(env)))
        return {
            "fig_6_7_demonstrations": plot_demonstrations(plot_dir, self, demos),
            "fig_6_8_phases": plot_phases(plot_dir, self, demos),
            "fig_6_9_missions": plot_missions(plot_dir, self, missions),
        }


def _first_of_each_count(planned: list[tuple[HangDryEnv, MissionResult]]) -> list:
    chosen: dict[int, tuple] = {}
    for env, mission in planned:
        chosen.setdefault(len(env.obstacles), (env, mission))
    return [chosen[k] for k in sorted(chosen)]


def format_table_6_2(report: dict[str, Any]) -> str:
    """Thesis Table 6.2 (hang-dry) beside this run's numbers, as text."""
    header = (f"{'phase':<9}{'N':>4}{'M':>5}{'(th.)':>6}{'L':>5}{'(th.)':>6}{'samples':>9}"
              f"{'(th.)':>7}{'demos s':>9}{'learn ms':>10}{'(th.)':>7}{'online ms':>11}"
              f"{'(th.)':>7}")
    lines = ["Table 6.2 (hang-dry): this run (th. = thesis)", header]
    for phase, row in report["phases"].items():
        th = row["thesis"]
        lines.append(
            f"{phase:<9}{row['N']:>4}{row['M']:>5}{th['M']:>6}{row['L']:>5}{th['L']:>6}"
            f"{row['samples']:>9}{th['samples']:>7}{row['demonstration_s']:>9.1f}"
            f"{row['learning_ms']:>10.2f}{th['learning_ms']:>7.2f}{row['online_ms']:>11.4f}"
            f"{th['online_ms']:>7.2f}")
    thesis = report["thesis"]
    lines.append(
        f"mission: {report['demos']} demonstrations in {report['demonstration_s']:.1f} s "
        f"(thesis {thesis['demonstrations_s']} s, iLQR); learning {report['learning_ms']:.1f} ms "
        f"(thesis {thesis['learning_ms']}); online {report['mission_online_ms']:.3f} ms per "
        f"mission (thesis {thesis['online_ms']})")
    lines.append(
        f"demonstrations: seg-PDMP {report['seg_pdmp_demonstrations']}, a single PDMP "
        f"prod M_p = {report['single_pdmp_demonstrations']:,} (thesis's M_p give "
        f"{report['thesis_single_pdmp_demonstrations']:,})")
    return "\n" + "\n".join(lines)
