"""Settings of the aerial-transport scenario: geometry, bounds, random family, demonstrations.

Each TOML section of ``configs/aerial-transport.toml`` maps onto one frozen dataclass below:
``[geometry]`` -> :class:`AerialGeometry`, ``[bounds]`` -> :class:`PlanningBounds`,
``[environment_family]`` -> :class:`EnvironmentFamily`, ``[demonstrations]`` ->
:class:`DemoSettings`. The field types are the ones :func:`pdmp._config.from_dict` checks
(numbers, strings, booleans, fixed-length tuples); each ``__post_init__`` adds the range checks and
raises ``ValueError`` naming the field, so a dataclass built in code is validated the same way as
one read from a file. :func:`load_settings` reads the four sections out of a parsed config.

All lengths are metres, angles radians, times seconds; positions are in the world frame
(x forward from start to goal, y left, z up).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Literal

from pdmp._checks import check_inside, finite_number, interval, non_negative_number, positive_number
from pdmp._config import from_dict

__all__ = [
    "AerialGeometry",
    "PlanningBounds",
    "EnvironmentFamily",
    "DemoSettings",
    "AerialSettings",
    "OPTIMAL_PLANNERS",
    "CONTINUABLE_PLANNERS",
    "load_settings",
]

#: Asymptotically optimal OMPL planners usable for demonstrations (one ``solve`` per plan).
OPTIMAL_PLANNERS = ("RRTstar", "InformedRRTstar", "BITstar", "AORRTC")
#: The subset that may be asked to continue with a second ``solve()`` (AORRTC segfaults there).
CONTINUABLE_PLANNERS = ("RRTstar", "InformedRRTstar", "BITstar")


@dataclasses.dataclass(frozen=True)
class AerialGeometry:
    """Two hexacopters with 2-DoF arms rigidly holding the two ends of a horizontal bar.

    Parameters
    ----------
    grasp_separation_m : distance ``L`` between the two grasp points along the bar.
    capsule_radius_m : radius of the capsule around the bar segment between the grasp points.
    sphere_radius_m : radius of the sphere centred at each grasp point that encloses that vehicle
        and its compact arm.
    arm_mount_offset_m : body centre to shoulder joint, along the body's down axis.
    arm_link_lengths_m : (shoulder-elbow, elbow-gripper) link lengths.
    arm_nominal_joints_rad : (eta_1, eta_2) of a hovering vehicle; they must sum to pi/2 so that
        the gripper (last link) is horizontal when the body is level.
    gravity_m_s2 : gravity, used by the differential-flatness tilt of the arm rule.
    """

    grasp_separation_m: float = 1.5
    capsule_radius_m: float = 0.05
    sphere_radius_m: float = 0.35
    arm_mount_offset_m: float = 0.05
    arm_link_lengths_m: tuple[float, float] = (0.15, 0.10)
    arm_nominal_joints_rad: tuple[float, float] = (0.6, math.pi / 2 - 0.6)
    gravity_m_s2: float = 9.81

    def __post_init__(self) -> None:
        positive_number(self.grasp_separation_m, "grasp_separation_m")
        positive_number(self.capsule_radius_m, "capsule_radius_m")
        positive_number(self.sphere_radius_m, "sphere_radius_m")
        non_negative_number(self.arm_mount_offset_m, "arm_mount_offset_m")
        if len(self.arm_link_lengths_m) != 2:
            raise ValueError("arm_link_lengths_m: must be two link lengths, "
                             f"got {self.arm_link_lengths_m!r}")
        for i, length in enumerate(self.arm_link_lengths_m):
            positive_number(length, f"arm_link_lengths_m[{i}]")
        if len(self.arm_nominal_joints_rad) != 2:
            raise ValueError("arm_nominal_joints_rad: must be two joint angles, "
                             f"got {self.arm_nominal_joints_rad!r}")
        for i, angle in enumerate(self.arm_nominal_joints_rad):
            finite_number(angle, f"arm_nominal_joints_rad[{i}]")
        if abs(sum(self.arm_nominal_joints_rad) - math.pi / 2) > 1e-6:
            raise ValueError(
                "arm_nominal_joints_rad: must sum to pi/2 (horizontal gripper on a level body), "
                f"got sum {sum(self.arm_nominal_joints_rad)!r}"
            )
        positive_number(self.gravity_m_s2, "gravity_m_s2")

    @property
    def half_length_m(self) -> float:
        """``L / 2``: centre to each grasp point; also the yaw weight of the planning metric."""
        return 0.5 * self.grasp_separation_m

    @property
    def reach_m(self) -> float:
        """Largest distance of any envelope point from the object centre, ``L/2 + r_sphere``."""
        return self.half_length_m + max(self.sphere_radius_m, self.capsule_radius_m)


@dataclasses.dataclass(frozen=True)
class PlanningBounds:
    """Box of allowed object-centre positions and yaw (world frame)."""

    x_m: tuple[float, float] = (-3.5, 3.5)
    y_m: tuple[float, float] = (-3.0, 3.0)
    z_m: tuple[float, float] = (0.3, 3.0)
    yaw_rad: tuple[float, float] = (-math.pi, math.pi)

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "z_m", "yaw_rad"):
            interval(getattr(self, name), name)

    def as_array_rows(self) -> tuple[tuple[float, float], ...]:
        """The four (low, high) pairs in the order x, y, z, yaw."""
        return (self.x_m, self.y_m, self.z_m, self.yaw_rad)


@dataclasses.dataclass(frozen=True)
class EnvironmentFamily:
    """The random single-box environment family (thesis 3.3.2).

    Start at ``x = start_x_m``, goal at ``x = goal_x_m``; the start and goal y, z and yaw are drawn
    independently and uniformly from ``endpoint_*`` (each inside :class:`PlanningBounds`). One
    axis-aligned box lies entirely inside ``obstacle_x_m x obstacle_y_m x obstacle_z_m``: its half
    sizes are drawn uniformly in ``[half_size_min_m, half_size_max_m]`` (clipped to fit), then its
    centre uniformly where the box fits; with probability ``floor_probability`` it rests on the
    floor (``z_min = obstacle_z_m[0]``), otherwise it floats. Environments whose start or goal
    collide, or for which no path is found (:func:`planner.scenarios.aerial.planning.has_path`,
    OMPL budget ``feasibility_budget_s``), are rejected and drawn again.
    """

    start_x_m: float = -3.0
    goal_x_m: float = 3.0
    endpoint_y_m: tuple[float, float] = (-1.0, 1.0)
    endpoint_z_m: tuple[float, float] = (0.6, 1.6)
    endpoint_yaw_rad: tuple[float, float] = (-math.pi / 4, math.pi / 4)
    obstacle_x_m: tuple[float, float] = (-1.7, 1.7)
    obstacle_y_m: tuple[float, float] = (-2.0, 2.0)
    obstacle_z_m: tuple[float, float] = (0.0, 2.0)
    half_size_min_m: tuple[float, float, float] = (0.1, 0.1, 0.1)
    half_size_max_m: tuple[float, float, float] = (0.6, 1.2, 1.0)
    floor_probability: float = 0.5
    feasibility_budget_s: float = 0.5
    max_draws: int = 1000

    def __post_init__(self) -> None:
        finite_number(self.start_x_m, "start_x_m")
        finite_number(self.goal_x_m, "goal_x_m")
        if self.goal_x_m <= self.start_x_m:
            raise ValueError(f"goal_x_m: must exceed start_x_m, got {self.goal_x_m!r}")
        for name in ("endpoint_y_m", "endpoint_z_m", "endpoint_yaw_rad"):
            interval(getattr(self, name), name, strict=False)
        for name in ("obstacle_x_m", "obstacle_y_m", "obstacle_z_m"):
            interval(getattr(self, name), name)
        extents = (self.obstacle_x_m, self.obstacle_y_m, self.obstacle_z_m)
        for axis in range(3):
            low, high = self.half_size_min_m[axis], self.half_size_max_m[axis]
            positive_number(low, f"half_size_min_m[{axis}]")
            positive_number(high, f"half_size_max_m[{axis}]")
            if high < low:
                raise ValueError(f"half_size_max_m[{axis}]: must be >= half_size_min_m[{axis}]")
            if 2.0 * low > extents[axis][1] - extents[axis][0]:
                raise ValueError(f"half_size_min_m[{axis}]: a box this big does not fit the region")
        finite_number(self.floor_probability, "floor_probability")
        if not 0.0 <= self.floor_probability <= 1.0:
            raise ValueError(f"floor_probability: must be in [0, 1], got {self.floor_probability}")
        positive_number(self.feasibility_budget_s, "feasibility_budget_s")
        if self.max_draws < 1:
            raise ValueError(f"max_draws: must be at least 1, got {self.max_draws!r}")


@dataclasses.dataclass(frozen=True)
class DemoSettings:
    """How the 24 demonstrations are planned, smoothed, timed and labelled.

    Planning
        ``planner`` (an OMPL asymptotically optimal planner, :data:`OPTIMAL_PLANNERS`) runs for
        ``budget_s`` per demonstration in ``RealVectorStateSpace(4)`` over
        ``(x, y, z, (L/2) yaw)``; a state is valid when the envelope clearance is at least
        ``plan_margin_m``; motions are checked at steps where no envelope point moves more than
        ``motion_resolution_m``. With ``simplify`` the solution goes through OMPL's
        ``PathSimplifier.simplify`` (``simplify_budget_s``); with ``straighten`` then through
        :func:`planner.scenarios.aerial.planning.straighten_components`.
    Smoothing and timing
        The path is resampled every ``resample_step_m`` of arc length (planning metric),
        smoothed by a Gaussian of width ``smoothing_sigma_m`` (halved until the smooth path keeps
        clearance >= ``trajectory_margin_m``; the end points stay fixed), made a cubic spline over
        its arc length and timed by a minimum-jerk profile (zero velocity and acceleration at both
        ends) whose duration keeps the arc-length speed below ``max_speed_m_s`` and its
        acceleration below ``max_accel_m_s2`` (and is at least ``min_duration_s``); sampled every
        ~``sample_dt_s``.
    Labels
        A demonstration is "yaw" when its yaw range exceeds ``yaw_threshold_rad``.
    Environments
        ``environment_rule = "table-3.2"`` builds the 24-environment list of
        :func:`planner.scenarios.aerial.demos.demo_cases` from the ``rule_*`` fields;
        ``"explicit"`` uses ``environments`` (environment-file objects) instead.
    ``n_workers`` (0 = all cores) does not change the result and is not part of the cache key.
    """

    planner: Literal["RRTstar", "InformedRRTstar", "BITstar", "AORRTC"] = "InformedRRTstar"
    budget_s: float = 10.0
    simplify: bool = True
    simplify_budget_s: float = 1.0
    straighten: bool = True
    plan_margin_m: float = 0.05
    motion_resolution_m: float = 0.02
    resample_step_m: float = 0.01
    smoothing_sigma_m: float = 0.3
    trajectory_margin_m: float = 0.01
    max_attempts: int = 3
    seed: int = 0
    n_workers: int = 0
    max_speed_m_s: float = 1.0
    max_accel_m_s2: float = 1.0
    min_duration_s: float = 2.0
    sample_dt_s: float = 0.02
    yaw_threshold_rad: float = 0.8
    environment_rule: Literal["table-3.2", "explicit"] = "table-3.2"
    rule_cruise_z_m: float = 1.0
    rule_obstacle_x_m: tuple[float, float] = (-0.8, 0.8)
    rule_obstacle_half_depth_m: float = 0.25
    rule_over_tops_m: tuple[float, float] = (0.9, 1.3)
    rule_over_half_width_m: float = 1.8
    rule_side_edges_m: tuple[float, float] = (0.15, 0.5)
    rule_side_far_edge_m: float = 1.6
    rule_side_top_m: float = 1.9
    rule_yaw_change_rad: float = 1.2
    environments: tuple[dict[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.planner not in OPTIMAL_PLANNERS:
            raise ValueError(f"planner: expected one of {list(OPTIMAL_PLANNERS)}, "
                             f"got {self.planner!r}")
        positive_number(self.budget_s, "budget_s")
        positive_number(self.simplify_budget_s, "simplify_budget_s")
        non_negative_number(self.plan_margin_m, "plan_margin_m")
        positive_number(self.motion_resolution_m, "motion_resolution_m")
        if self.plan_margin_m < 0.5 * self.motion_resolution_m:
            # the signed distance is 1-Lipschitz in the envelope points: a margin of half a step
            # makes the sample-based motion check a continuous-motion guarantee
            raise ValueError("plan_margin_m: must be at least motion_resolution_m / 2")
        positive_number(self.resample_step_m, "resample_step_m")
        non_negative_number(self.smoothing_sigma_m, "smoothing_sigma_m")
        non_negative_number(self.trajectory_margin_m, "trajectory_margin_m")
        if not 0.5 * self.motion_resolution_m <= self.trajectory_margin_m <= self.plan_margin_m:
            raise ValueError("trajectory_margin_m: must lie in [motion_resolution_m / 2, "
                             "plan_margin_m]")
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts: must be at least 1, got {self.max_attempts!r}")
        if self.seed < 0:
            raise ValueError(f"seed: must be >= 0, got {self.seed!r}")
        if self.n_workers < 0:
            raise ValueError(f"n_workers: must be >= 0 (0 = all cores), got {self.n_workers!r}")
        positive_number(self.max_speed_m_s, "max_speed_m_s")
        positive_number(self.max_accel_m_s2, "max_accel_m_s2")
        positive_number(self.min_duration_s, "min_duration_s")
        positive_number(self.sample_dt_s, "sample_dt_s")
        positive_number(self.yaw_threshold_rad, "yaw_threshold_rad")
        if self.environment_rule not in ("table-3.2", "explicit"):
            raise ValueError(f"environment_rule: expected 'table-3.2' or 'explicit', got "
                             f"{self.environment_rule!r}")
        finite_number(self.rule_cruise_z_m, "rule_cruise_z_m")
        for i, value in enumerate(self.rule_obstacle_x_m):
            finite_number(value, f"rule_obstacle_x_m[{i}]")
        positive_number(self.rule_obstacle_half_depth_m, "rule_obstacle_half_depth_m")
        for i, value in enumerate(self.rule_over_tops_m):
            positive_number(value, f"rule_over_tops_m[{i}]")
        positive_number(self.rule_over_half_width_m, "rule_over_half_width_m")
        for i, value in enumerate(self.rule_side_edges_m):
            finite_number(value, f"rule_side_edges_m[{i}]")
            if value >= self.rule_side_far_edge_m:
                raise ValueError(f"rule_side_edges_m[{i}]: must be below rule_side_far_edge_m")
        positive_number(self.rule_side_far_edge_m, "rule_side_far_edge_m")
        positive_number(self.rule_side_top_m, "rule_side_top_m")
        positive_number(self.rule_yaw_change_rad, "rule_yaw_change_rad")
        if self.environment_rule == "explicit" and not self.environments:
            raise ValueError("environments: the 'explicit' rule needs at least one environment")
        for i, env in enumerate(self.environments):
            if not isinstance(env, Mapping):
                raise ValueError(f"environments[{i}]: expected a table, got {env!r}")


@dataclasses.dataclass(frozen=True)
class AerialSettings:
    """The four sections this scenario defines."""

    geometry: AerialGeometry = dataclasses.field(default_factory=AerialGeometry)
    bounds: PlanningBounds = dataclasses.field(default_factory=PlanningBounds)
    environment_family: EnvironmentFamily = dataclasses.field(default_factory=EnvironmentFamily)
    demonstrations: DemoSettings = dataclasses.field(default_factory=DemoSettings)

    def __post_init__(self) -> None:
        family, bounds = self.environment_family, self.bounds
        for name, bound_name in (("endpoint_y_m", "y_m"), ("endpoint_z_m", "z_m"),
                                 ("endpoint_yaw_rad", "yaw_rad")):
            check_inside(getattr(family, name), getattr(bounds, bound_name),
                    f"environment_family.{name}", f"bounds.{bound_name}")
        for name, value in (("start_x_m", family.start_x_m), ("goal_x_m", family.goal_x_m)):
            if not bounds.x_m[0] <= value <= bounds.x_m[1]:
                raise ValueError(f"environment_family.{name}: {value} is outside bounds.x_m")


def load_settings(config: Mapping[str, Any], source: str = "<config>") -> AerialSettings:
    """Validate the ``geometry``, ``bounds``, ``environment_family`` and ``demonstrations`` tables.

    Parameters
    ----------
    config : a parsed TOML document (other top-level tables are ignored); a missing section or
        field takes the dataclass default, an unknown field is an error.
    source : prefix of error messages, e.g. the file name.

    Raises
    ------
    ValueError (:class:`pdmp._config.ConfigError`) naming the field, e.g.
    ``"<config>: demonstrations.budget_s: must be positive, got -1.0"``.
    """
    if not isinstance(config, Mapping):
        raise ValueError(f"{source}: expected a table of sections, got {type(config).__name__}")
    sections = {name: config[name] for name in ("geometry", "bounds", "environment_family",
                                                 "demonstrations") if name in config}
    return from_dict(AerialSettings, dict(sections), source)
