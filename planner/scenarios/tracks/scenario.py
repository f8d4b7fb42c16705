"""The :class:`Tracks` scenario (thesis 5.5); see :mod:`planner.scenarios.tracks`."""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from pdmp._config import config_hash, to_plain
from pdmp._dmp import DMP
from pdmp._primitive import GeneralizedPrimitive, PlanResult, learn_primitive
from pdmp._segmented import (
    FrameRule,
    MissionPlan,
    PhaseDecider,
    PhaseRequest,
    SegmentationCriterion,
    SegPDMP,
    SegSettings,
    encode_label_runs,
    load_seg_model,
    save_seg_model,
    segment_demonstration,
)
from planner.scenarios.base import DemoSet, Evaluation, Scenario
from planner.scenarios.demo_cache import load_demos, save_demos
from planner.scenarios.tracks.compare import format_table_5_2, plot_comparison
from planner.scenarios.tracks.environment import (
    CourseSpec,
    Mission,
    ViaPoint,
    mission_to_json,
    parse_mission,
)
from planner.scenarios.tracks.geometry import (
    CoursePath,
    ReferenceCourse,
    TrackMetrics,
    course_elements,
)
from planner.scenarios.tracks.settings import COURSE_NAMES, TracksConfig
from planner.scenarios.tracks.vehicle import simulate_missions

__all__ = ["Tracks", "plan_single_pdmp"]


def plan_single_pdmp(
    primitive: GeneralizedPrimitive, env_params: np.ndarray, q0: np.ndarray, goal: np.ndarray,
    hit_goal_exactly: bool,
) -> PlanResult:
    """A whole-mission PDMP plan, optionally with the attractor solved so the last sample is on
    the goal (the same affine correction the seg-PDMP uses, for a fair comparison)."""
    if not hit_goal_exactly:
        return primitive.plan(env_params, q0, goal)
    started = time.perf_counter()
    prediction = primitive.style_for(env_params)
    style = np.asarray(prediction.mean, dtype=float)
    closed = primitive.closed_form(primitive.duration_for(env_params))
    n_dims = primitive.pdmp.n_dims
    psi_end = closed.psi_positions[-1]
    forced_end = closed.phi_positions_2d[-n_dims:] @ style
    attractor = (goal - forced_end - (psi_end[0] + psi_end[2]) * q0) / psi_end[3]
    positions = closed.positions(style, q0, attractor)
    velocities = closed.velocities(style, q0, attractor)
    variance = float("nan") if prediction.variance is None else float(prediction.variance)
    return PlanResult(closed.times.copy(), positions, velocities, style, variance,
                      closed.duration_s, (time.perf_counter() - started) * 1e3)



class Tracks(Scenario):
    """The tracks scenario (thesis 5.5); environments are :class:`Mission` objects.

    The generic workflow (:mod:`planner.workflow`) learns a single whole-mission PDMP from
    :meth:`features`; the seg-PDMP goes through the hooks :meth:`learn_planner`,
    :meth:`save_planner`, :meth:`load_planner` and :meth:`plan_with`.
    """

    name = "tracks"
    state_names = ("x", "y", "heading")
    env_param_names = tuple(f"{p}_{q}" for p in COURSE_NAMES for q in ("radius", "direction"))

    def __init__(self, config: TracksConfig, config_path: Path) -> None:
        super().__init__(config, config_path)
        self.origin = np.asarray(config.track.origin, dtype=float)
        self.order = tuple(config.demonstrations.order)
        self.env_param_names = tuple(f"{name}_{quantity}" for name in self.order
                                     for quantity in ("radius", "direction"))

    # --------------------------------------------------------------- settings of courses
    def course_setting(self, name: str, setting: int) -> CourseSpec:
        """Course ``name`` in setting 0..3 (2 * curvature index + direction index)."""
        if not 0 <= setting <= 3:
            raise ValueError(f"setting: must be 0..3, got {setting}")
        shape = self.config.courses.shape(name)
        return CourseSpec(name, float(shape.curvatures[setting // 2]),
                          "left" if setting % 2 == 0 else "right")

    def mission_from_settings(self, settings: list[int] | tuple[int, ...],
                              order: tuple[str, ...] | None = None) -> Mission:
        order = self.order if order is None else order
        return Mission(tuple(self.course_setting(n, s) for n, s in zip(order, settings,
                                                                       strict=True)))

    def all_settings_missions(self) -> list[Mission]:
        """The 4^L missions of the demonstrated order: every setting of every course."""
        return [self.mission_from_settings(combo)
                for combo in itertools.product(range(4), repeat=len(self.order))]

    # --------------------------------------------------------------- environments
    def parse_environments(self, data: Any, source: str = "environment") -> list[Mission]:
        items = data if isinstance(data, list) else [data]
        if not items:
            raise ValueError(f"{source}: empty list of environments")
        return [parse_mission(item, f"{source}[{i}]" if isinstance(data, list) else source)
                for i, item in enumerate(items)]

    def env_to_json(self, env: Mission) -> dict[str, Any]:
        return mission_to_json(env)

    def sample_environments(self, count: int, rng: np.random.Generator) -> list[Mission]:
        """Missions in the demonstrated order, each curvature uniform between the course's two
        demonstrated ones, each direction at random."""
        missions = []
        for _ in range(count):
            courses = []
            for name in self.order:
                low, high = sorted(self.config.courses.shape(name).curvatures)
                courses.append(CourseSpec(name, float(rng.uniform(low, high)),
                                          "left" if rng.random() < 0.5 else "right"))
            missions.append(Mission(tuple(courses)))
        return missions

    def features(self, env: Mission) -> np.ndarray:
        """Whole-mission environment parameters for the single PDMP: [radius, direction] of
        every course in the demonstrated order (k = 2 x courses)."""
        if env.order != self.order:
            raise ValueError(
                f"environment: a single PDMP only takes the demonstrated course order "
                f"{list(self.order)}, got {list(env.order)}; use the seg-PDMP (pdmp compare "
                "tracks, or the scenario's plan_with hook) for other orders and counts"
            )
        return np.concatenate([self.phase_env_params(c) for c in env.courses])

    def phase_env_params(self, course: CourseSpec) -> np.ndarray:
        """Seg-PDMP environment parameters of one course: [radius 1/curvature (m), direction].

        The radius, not the curvature: a course's geometry (arc lengths, end pose) is affine in
        it, so interpolating between two demonstrated radii is nearly exact."""
        return np.array([1.0 / course.curvature, course.sign])

    def decision_features(self, lane: CoursePath | CourseSpec) -> np.ndarray:
        """Turning profile of the lane ahead, ``[|net turn| / pi, total |turn| / pi]``.

        Measured on the lane's geometry (the polyline of the course ahead, from where the vehicle
        starts it to where it ends): the headings of consecutive chords, unwrapped; the course's
        name never enters, so an unlabelled course is decided like a labelled one. A
        :class:`CourseSpec` is first laid out as its lane from the track's origin."""
        if isinstance(lane, CourseSpec):
            shape = None if lane.course is None else self.config.courses.shape(lane.course)
            lane = CoursePath(course_elements(lane, shape), self.origin)
        points = lane.polyline(self.config.track.reference_spacing_m * 10.0)
        steps = np.diff(points, axis=0)
        headings = np.unwrap(np.arctan2(steps[:, 1], steps[:, 0]))
        turns = np.diff(headings)
        return np.array([abs(turns.sum()) / math.pi, np.abs(turns).sum() / math.pi])

    def reference(self, env: Mission) -> ReferenceCourse:
        """The exact course of a mission, its start and goal, and its allowance."""
        spacing = self.config.track.reference_spacing_m
        paths: list[CoursePath] = []
        pose = self.origin.copy()
        vias = {v.after: v for v in env.via_points}
        largest_offset = max(float(np.hypot(*env.start_offset[:2])),
                             float(np.hypot(*env.goal_offset[:2])))
        for i, course in enumerate(env.courses):
            shape = None if course.course is None else self.config.courses.shape(course.course)
            path = CoursePath(course_elements(course, shape), pose)
            paths.append(path)
            pose = path.end
            if i in vias:
                via = vias[i]
                largest_offset = max(largest_offset,
                                     float(np.hypot(*(np.asarray(via.position) - pose[:2]))))
                pose = np.array([via.position[0], via.position[1],
                                 pose[2] if via.heading is None else via.heading])
        start = self.origin + np.asarray(env.start_offset)
        goal = paths[-1].end + np.asarray(env.goal_offset)
        polylines = [p.polyline(spacing) for p in paths]
        points = np.vstack(polylines)
        course_of_point = np.concatenate([np.full(len(p), i) for i, p in enumerate(polylines)])
        return ReferenceCourse(paths, start, goal, points, course_of_point,
                               self.config.track.lane_half_width_m + largest_offset,
                               cKDTree(points))

    def start_goal(self, env: Mission) -> tuple[np.ndarray, np.ndarray]:
        reference = self.reference(env)
        return reference.start.copy(), reference.goal.copy()

    # --------------------------------------------------------------- demonstrations
    def _demo_settings_hash(self, settings_rows: list[list[int]]) -> tuple[str, dict[str, Any]]:
        settings = {
            "track": to_plain(self.config.track),
            "courses": to_plain(self.config.courses),
            "vehicle": to_plain(self.config.vehicle),
            "order": list(self.order),
            "settings": [list(r) for r in settings_rows],
        }
        return config_hash(settings), settings

    def make_demonstrations(
        self, missions: list[Mission]
    ) -> tuple[list[np.ndarray], list[np.ndarray], list[str]]:
        """Drive every mission with the vehicle model: times, positions and label runs."""
        references = [self.reference(m) for m in missions]
        results = simulate_missions(
            [self._chained_path(r) for r in references], self.config.vehicle
        )
        times, positions, labels = [], [], []
        for mission, reference, (t, q, arc) in zip(missions, references, results, strict=True):
            bounds = np.cumsum([p.length for p in reference.paths])[:-1]
            course_index = np.searchsorted(bounds, arc, side="right")
            times.append(t)
            positions.append(q)
            labels.append(encode_label_runs([mission.courses[i].course for i in course_index]))
        return times, positions, labels

    @staticmethod
    def _chained_path(reference: ReferenceCourse) -> CoursePath:
        elements = [e for path in reference.paths for e in path.elements]
        return CoursePath(elements, reference.paths[0].start)

    def demonstrations_for(self, settings_rows: list[list[int]], cache_dir: Path | None,
                           progress: bool = True) -> DemoSet:
        """Demonstrations of the missions given by setting rows (cached on disk)."""
        settings_hash, settings = self._demo_settings_hash(settings_rows)
        missions = [self.mission_from_settings(row) for row in settings_rows]
        path = None
        if cache_dir is not None:
            path = Path(cache_dir) / f"demos-{self.name}-{settings_hash[:16]}.npz"
            cached = load_demos(path, self.name, settings_hash)
            if cached is not None:
                return DemoSet(self.parse_environments(cached["envs"]), cached["times"],
                               cached["positions"], cached["labels"])
        times, positions, labels = self.make_demonstrations(missions)
        if path is not None:
            save_demos(path, self.name, settings_hash, settings,
                       [self.env_to_json(m) for m in missions], times, positions, labels)
        return DemoSet(missions, times, positions, labels)

    def demonstrations(self, cache_dir: Path | None, progress: bool = True) -> DemoSet:
        """The configured demonstrations (4 by default: every setting of every course once)."""
        return self.demonstrations_for(self.config.demonstrations.settings, cache_dir, progress)

    def all_combination_demonstrations(self, cache_dir: Path | None) -> DemoSet:
        """4^L demonstrations, one per combination of course settings (the PDMP-64 set)."""
        rows = [list(c) for c in itertools.product(range(4), repeat=len(self.order))]
        return self.demonstrations_for(rows, cache_dir)

    # --------------------------------------------------------------- evaluation
    def metrics(self, env: Mission, positions: np.ndarray) -> TrackMetrics:
        """Deviation from the reference course, via-point and goal errors, success."""
        positions = np.asarray(positions, dtype=float)
        reference = self.reference(env)
        deviation, course = reference.deviations(positions)
        per_course = [float(deviation[course == i].mean()) if np.any(course == i)
                      else float("nan") for i in range(len(env.courses))]
        via_errors = [float(np.min(np.linalg.norm(positions[:, :2] - np.asarray(v.position),
                                                   axis=1))) for v in env.via_points]
        via_error = max(via_errors) if via_errors else 0.0
        goal_error = float(np.linalg.norm(positions[-1, :2] - reference.goal[:2]))
        clearance = reference.allowance_m - float(deviation.max())
        length = float(np.sum(np.linalg.norm(np.diff(positions[:, :2], axis=0), axis=1)))
        validation = self.config.validation
        success = (clearance >= 0.0 and goal_error <= validation.goal_tolerance_m
                   and via_error <= validation.via_point_tolerance_m)
        return TrackMetrics(float(deviation.mean()), float(deviation.max()), per_course,
                            via_error, goal_error, clearance, length, bool(success))

    def evaluate(self, env: Mission, positions: np.ndarray) -> Evaluation:
        metrics = self.metrics(env, positions)
        return Evaluation(metrics.clearance_m, metrics.goal_error_m, metrics.path_length_m,
                          metrics.success)

    def draw_environment(self, ax: Any, env: Mission, color: Any) -> None:
        """The reference course as a thick grey line, via-points as crosses."""
        reference = self.reference(env)
        for path in reference.paths:
            points = path.polyline(0.05)
            ax.plot(points[:, 0], points[:, 1], color="0.6", lw=5, alpha=0.5, zorder=0)
        for via in env.via_points:
            ax.plot(*via.position, "x", color=color, ms=8, mew=2, zorder=5)

    # --------------------------------------------------------------- seg-PDMP hooks
    def segmentation_criterion(self) -> SegmentationCriterion:
        s = self.config.segmentation
        return SegmentationCriterion(s.method, s.variable, s.level, s.threshold, s.min_phase_s)

    def seg_settings(self) -> SegSettings:
        p, s = self.config.primitive, self.config.seg
        return SegSettings(p.n_phase_points, p.energy_threshold, p.n_kernels, p.basis_fit,
                           s.velocity_compensation, s.hit_goal_exactly)

    def learn_planner(self, demos: DemoSet) -> SegPDMP:
        """Segment the demonstrations and fit the seg-PDMP (one PDMP + 3 GPRs per course)."""
        criterion = self.segmentation_criterion()
        segments, env_params, decision = [], [], []
        for m, (mission, times, positions) in enumerate(zip(demos.envs, demos.times,
                                                            demos.positions, strict=True)):
            labels = demos.labels[m] if demos.labels else None
            demo_segments = segment_demonstration(
                times, positions, criterion, labels=labels,
                phase_names=list(mission.order), name=f"demonstration {m}",
            )
            if len(demo_segments) != len(mission.courses):
                raise ValueError(f"demonstration {m}: {len(demo_segments)} phases for "
                                 f"{len(mission.courses)} courses")
            segments.append(demo_segments)
            env_params.append([self.phase_env_params(c) for c in mission.courses])
            decision.append([self.decision_features(path)
                             for path in self.reference(mission).paths])
        decider = PhaseDecider(self.config.seg.decision, criterion)
        # the turning direction is a homotopy class: regress over curvature within each side
        return SegPDMP.fit(segments, env_params, self.seg_settings(), FrameRule("planar"),
                           decider, decision, class_columns=(1,))

    def phase_requests(self, env: Mission) -> list[PhaseRequest]:
        """One request per course: its parameters, decision features and target override."""
        reference = self.reference(env)
        vias = {v.after: v for v in env.via_points}
        named = self.config.seg.decision == "named"
        requests = []
        for i, course in enumerate(env.courses):
            goal, mask = None, None
            if i == len(env.courses) - 1:
                goal, mask = reference.goal, np.ones(3, dtype=bool)
            elif i in vias:
                via = vias[i]
                goal = np.array([via.position[0], via.position[1],
                                 0.0 if via.heading is None else via.heading])
                mask = np.array([True, True, via.heading is not None])
            requests.append(PhaseRequest(
                self.phase_env_params(course), course.course if named else None,
                self.decision_features(reference.paths[i]), goal, mask,
            ))
        return requests

    def plan_mission(self, planner: SegPDMP, env: Mission) -> MissionPlan:
        """The seg-PDMP plan of a mission (phases decided online, anchored on the track)."""
        reference = self.reference(env)
        plan = planner.plan_mission(self.phase_requests(env), reference.start, None,
                                    anchor=self.origin, dt_s=self.config.seg.plan_dt_s)
        decided = plan.phase_names
        if any(name is not None and name != chosen for name, chosen in zip(env.order, decided,
                                                                          strict=True)):
            raise ValueError(f"phase decision chose {decided} for the courses {list(env.order)}")
        return plan

    def plan_with(self, planner: SegPDMP, env: Mission) -> PlanResult:
        """Hook for the workflow: the seg-PDMP plan as a :class:`PlanResult`."""
        plan = self.plan_mission(planner, env)
        return PlanResult(
            times=plan.times, positions=plan.positions, velocities=plan.velocities,
            style=np.concatenate([p.style for p in plan.phases]),
            gp_variance=float(max(p.gp_variance for p in plan.phases)),
            duration_s=float(plan.times[-1]), plan_time_ms=plan.plan_time_ms,
        )

    def save_planner(self, path: Path, planner: SegPDMP, extra: dict[str, Any] | None = None
                     ) -> Path:
        return save_seg_model(path, planner, self.name, self.config_hash, extra)

    def load_planner(self, path: Path) -> SegPDMP:
        return load_seg_model(path, self.name, self.config_hash)[0]

    def single_pdmp(self, demos: DemoSet) -> GeneralizedPrimitive:
        """A whole-mission PDMP (the baseline) from demonstrations in the demonstrated order."""
        env_params = np.array([self.features(env) for env in demos.envs])
        return learn_primitive(demos.times, demos.positions, env_params,
                               **self.primitive_settings())

    def primitive_settings(self) -> dict[str, Any]:
        """Generic-workflow settings: the whole-mission PDMP gets per-course resolution x L."""
        settings = super().primitive_settings()
        settings["n_kernels"] = self.config.primitive.n_kernels * len(self.order)
        settings["n_phase_points"] = self.config.primitive.n_phase_points * len(self.order)
        return settings

    # --------------------------------------------------------------- comparison (thesis 5.5)
    def with_via_points(self, mission: Mission, after: list[int],
                        offset_m: tuple[float, float]) -> Mission:
        """``mission`` with a via-point ``offset_m`` (world dx, dy) beside the nominal end of
        each course in ``after`` (placed in order, each on the track re-anchored by the last)."""
        for index in after:
            end = self.reference(mission).paths[index].end
            via = ViaPoint(index, (float(end[0] + offset_m[0]), float(end[1] + offset_m[1])))
            mission = Mission(mission.courses, mission.start_offset, mission.goal_offset,
                              tuple(sorted((*mission.via_points, via), key=lambda v: v.after)))
        return mission

    def offset_missions(self) -> dict[str, Mission]:
        """Thesis Fig. 5.3 on the first demonstrated mission: (a) an initial offset; (b) initial
        and terminal offsets and a via-point after the first course; (c) the same with a
        via-point after every course but the last."""
        compare = self.config.compare
        base = self.mission_from_settings(self.config.demonstrations.settings[0])
        start = Mission(base.courses, tuple(compare.start_offset))
        both = Mission(base.courses, tuple(compare.start_offset), tuple(compare.goal_offset))
        return {
            "a_initial_offset": start,
            "b_offsets_one_via_point": self.with_via_points(both, [0], compare.via_point_offset_m),
            "c_offsets_via_points": self.with_via_points(
                both, list(range(len(base.courses) - 1)), compare.via_point_offset_m),
        }

    def recombined_missions(self) -> list[Mission]:
        """Thesis Fig. 5.6: the configured orders (repeats allowed), settings cycling through
        the four, with the initial offset; orders of another length also get the terminal one."""
        compare = self.config.compare
        missions = []
        for j, order in enumerate(compare.recombined):
            for i, name in enumerate(order):
                if name not in COURSE_NAMES:
                    raise ValueError(f"compare.recombined[{j}][{i}]: unknown course {name!r}")
            settings = [(3 * i + j + 1) % 4 for i in range(len(order))]
            mission = self.mission_from_settings(settings, tuple(order))
            goal = compare.goal_offset if len(order) != len(self.order) else (0.0, 0.0, 0.0)
            missions.append(Mission(mission.courses, tuple(compare.start_offset), tuple(goal)))
        return missions

    def dmp_baseline(self, demos: DemoSet) -> DMP:
        """A classic single DMP imitating the first demonstration (thesis Table 5.2's DMP)."""
        dmp = DMP(3, dt=self.config.seg.plan_dt_s,
                  n_weights_per_dim=self.config.primitive.n_kernels * len(self.order))
        return dmp.imitate(demos.times[0], demos.positions[0])

    def compare_methods(self, cache_dir: Path | None, plot_dir: Path | None = None,
                        n_heldout: int = 32, seed: int = 0) -> dict[str, Any]:
        """Thesis 5.5 / Table 5.2 with numbers: DMP, PDMP-4, PDMP-64 and seg-PDMP-4.

        Generalization is measured over the 4^L missions of every course setting (thesis Fig.
        5.4's z-axis sweep) and over ``n_heldout`` missions with curvatures between the
        demonstrated ones; offsets and via-points on the Fig. 5.3 missions; recombination on the
        configured orders (Fig. 5.6), which only the seg-PDMP can take. Every method is given
        the mission's start and goal; the PDMPs' attractors are solved to end on the goal like
        the seg-PDMP's (``seg.hit_goal_exactly``).

        Per method: ``mean_deviation_m`` (mean over the sweep of each mission's mean deviation),
        ``max_deviation_m`` (worst sample of the sweep), ``via_point_error_m`` (worst via-point
        of the Fig. 5.3 missions, nearest sample), ``goal_error_m`` (worst over sweep and
        offsets), ``success_rate`` (share of the sweep and Fig. 5.3 missions that succeed),
        ``offset_other_courses_deviation_m`` (mean deviation of the courses after the first in
        the initial-offset mission), ``heldout_curvatures`` and ``recombination``.
        """
        from pdmp._segmented import demonstration_counts, max_steps, switch_jumps

        started = time.perf_counter()
        demos4 = self.demonstrations(cache_dir)
        demos_all = self.all_combination_demonstrations(cache_dir)
        demo_s = time.perf_counter() - started
        started = time.perf_counter()
        seg = self.learn_planner(demos4)
        seg_learn_ms = (time.perf_counter() - started) * 1e3
        pdmp4 = self.single_pdmp(demos4)
        started = time.perf_counter()
        pdmp_all = self.single_pdmp(demos_all)
        pdmp_all_learn_ms = (time.perf_counter() - started) * 1e3
        dmp = self.dmp_baseline(demos4)
        exact = self.config.seg.hit_goal_exactly
        seg_plans: list[Any] = []

        def plan_seg(env: Mission) -> tuple[np.ndarray, float]:
            plan = self.plan_mission(seg, env)
            seg_plans.append(plan)
            return plan.positions, plan.plan_time_ms

        def plan_pdmp(primitive: GeneralizedPrimitive):
            def run(env: Mission) -> tuple[np.ndarray, float]:
                q0, goal = self.start_goal(env)
                result = plan_single_pdmp(primitive, self.features(env), q0, goal, exact)
                return result.positions, result.plan_time_ms
            return run

        def plan_dmp(env: Mission) -> tuple[np.ndarray, float]:
            q0, goal = self.start_goal(env)
            begun = time.perf_counter()
            dmp.configure(start=q0, goal=goal)
            positions = dmp.open_loop()[1]
            return positions, (time.perf_counter() - begun) * 1e3

        methods = {"dmp": (1, plan_dmp), "pdmp4": (len(demos4), plan_pdmp(pdmp4)),
                   f"pdmp{len(demos_all)}": (len(demos_all), plan_pdmp(pdmp_all)),
                   f"seg{len(demos4)}": (len(demos4), plan_seg)}
        sweep = self.all_settings_missions()
        heldout = self.sample_environments(n_heldout, np.random.default_rng(seed))
        offsets = self.offset_missions()
        recombined = self.recombined_missions()
        results: dict[str, Any] = {}
        trajectories: dict[str, dict[str, list[np.ndarray]]] = {}
        for name, (n_demos, run) in methods.items():
            kept: dict[str, list[np.ndarray]] = {"sweep": [], "offsets": [], "recombined": []}
            sweep_metrics, times_ms = [], []
            for env in sweep:
                positions, elapsed = run(env)
                kept["sweep"].append(positions)
                sweep_metrics.append(self.metrics(env, positions))
                times_ms.append(elapsed)
            heldout_metrics = [self.metrics(env, run(env)[0]) for env in heldout]
            offset_metrics = {}
            for case, env in offsets.items():
                positions = run(env)[0]
                kept["offsets"].append(positions)
                offset_metrics[case] = self.metrics(env, positions)
            recombination: dict[str, Any]
            if name.startswith("seg"):
                rows = []
                for env in recombined:
                    positions = run(env)[0]
                    kept["recombined"].append(positions)
                    rows.append({"order": "".join(env.order),
                                 **self.metrics(env, positions).as_dict()})
                recombination = {
                    "able": True,
                    "success_rate": float(np.mean([r["success"] for r in rows])),
                    "max_deviation_m": float(max(r["max_deviation_m"] for r in rows)),
                    "missions": rows,
                }
            else:
                recombination = {"able": False, "reason": (
                    f"its environment parameters and demonstrations fix the order "
                    f"{''.join(self.order)}; another order or count needs new demonstrations")}
            via_cases = [m for case, m in offset_metrics.items() if offsets[case].via_points]
            start_case = offset_metrics["a_initial_offset"]
            counted = sweep_metrics + list(offset_metrics.values())
            results[name] = {
                "demos": n_demos,
                "mean_deviation_m": float(np.mean([m.mean_deviation_m for m in sweep_metrics])),
                "max_deviation_m": float(np.max([m.max_deviation_m for m in sweep_metrics])),
                "course_mean_deviation_m": dict(zip(
                    self.order, np.mean([m.course_mean_deviation_m for m in sweep_metrics],
                                        axis=0).tolist(), strict=True)),
                "via_point_error_m": float(max(m.via_point_error_m for m in via_cases)),
                "goal_error_m": float(max(m.goal_error_m for m in counted)),
                "success_rate": float(np.mean([m.success for m in counted])),
                "sweep_success_rate": float(np.mean([m.success for m in sweep_metrics])),
                "offset_other_courses_deviation_m": float(np.mean(
                    start_case.course_mean_deviation_m[1:])),
                "heldout_curvatures": {
                    "missions": len(heldout),
                    "mean_deviation_m": float(np.mean([m.mean_deviation_m
                                                       for m in heldout_metrics])),
                    "max_deviation_m": float(np.max([m.max_deviation_m for m in heldout_metrics])),
                    "success_rate": float(np.mean([m.success for m in heldout_metrics])),
                },
                "offsets": {case: m.as_dict() for case, m in offset_metrics.items()},
                "recombination": recombination,
                "plan_time_ms_median": float(np.median(times_ms)),
            }
            trajectories[name] = kept
        reference_steps = max_steps(demos4.positions, demos4.times, self.config.seg.plan_dt_s)
        jumps = [row for plan in seg_plans for row in switch_jumps(plan, *reference_steps)]
        demo_metrics = [self.metrics(env, q) for env, q in zip(demos_all.envs,
                                                                 demos_all.positions,
                                                                 strict=True)]
        seg_name, all_name = f"seg{len(demos4)}", f"pdmp{len(demos_all)}"
        report: dict[str, Any] = {
            "scenario": self.name,
            "courses": list(self.order),
            "settings_per_course": 4,
            "sweep_missions": len(sweep),
            "demonstration_deviation_m": {
                "mean": float(np.mean([m.mean_deviation_m for m in demo_metrics])),
                "max": float(np.max([m.max_deviation_m for m in demo_metrics])),
            },
            "table_5_1": {**demonstration_counts([4] * len(self.order)),
                          "thesis_pdmp_free_order": 1536,
                          "note": "the thesis prints 1536 = 64 x 4!; the formula of its Table "
                                  "5.1 gives 64 x 3! for three courses",
                          "recombined_missions": [
                              {"order": "".join(env.order),
                               **demonstration_counts([4] * len(env.courses))}
                              for env in recombined]},
            "methods": {"pdmp4": results["pdmp4"], "pdmp64": results[all_name],
                        "seg4": results[seg_name], "dmp": results["dmp"]},
            "seg_continuity": {
                "reference": "largest per-sample step of the demonstrations at the plan period",
                "switches": len(jumps),
                "max_position_step_ratio": float(max(r["position_ratio"] for r in jumps)),
                "max_velocity_step_ratio": float(max(r["velocity_ratio"] for r in jumps)),
            },
            "seg_phase_decision": seg.decider.mode,
            "timing": {"demonstrations_s": demo_s, "seg_learn_ms": seg_learn_ms,
                       "pdmp64_learn_ms": pdmp_all_learn_ms},
        }
        report["table_5_2"] = format_table_5_2(report)
        if plot_dir is not None:
            report["plots"] = plot_comparison(
                Path(plot_dir), self, demos4, sweep, offsets, recombined, trajectories)
        return report
