"""The tracks scenario's configuration (``configs/tracks.toml``) as validated dataclasses."""

from __future__ import annotations

from dataclasses import dataclass, field

from planner.scenarios.base import PrimitiveSettings

COURSE_NAMES = ("P", "S", "U")
DIRECTIONS = {"left": 1.0, "right": -1.0}


# ---------------------------------------------------------------------------------- config
@dataclass(frozen=True)
class TrackSettings:
    """``origin``: world pose [x, y, heading] of the track start; lane and sampling sizes (m)."""

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lane_half_width_m: float = 0.25
    reference_spacing_m: float = 0.005

    def __post_init__(self) -> None:
        if self.lane_half_width_m <= 0:
            raise ValueError("lane_half_width_m: must be > 0")
        if not 0 < self.reference_spacing_m <= 0.1:
            raise ValueError("reference_spacing_m: must be in (0, 0.1]")


@dataclass(frozen=True)
class CourseShape:
    """One course type: its two demonstrated curvatures (1/m) and its geometry."""

    curvatures: tuple[float, float]
    arcs_deg: list[float]
    lead_m: float = 0.0
    tail_m: float = 0.0

    def __post_init__(self) -> None:
        if any(not c > 0 for c in self.curvatures):
            raise ValueError("curvatures: must be > 0 (1/m)")
        if self.curvatures[0] == self.curvatures[1]:
            raise ValueError("curvatures: the two demonstrated curvatures must differ")
        if not self.arcs_deg or any(a == 0 for a in self.arcs_deg):
            raise ValueError("arcs_deg: need at least one non-zero turning angle")
        for name in ("lead_m", "tail_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class CoursesSettings:
    P: CourseShape
    S: CourseShape
    U: CourseShape

    def shape(self, name: str) -> CourseShape:
        return getattr(self, name)


@dataclass(frozen=True)
class VehicleSettings:
    """Unicycle with a first-order yaw-rate actuator, tracked by the Kanayama controller."""

    cruise_speed: float = 1.0
    accel_time_s: float = 2.0
    decel_time_s: float = 2.0
    yaw_rate_time_constant_s: float = 0.1
    max_yaw_rate: float = 3.0
    tracker_gains: tuple[float, float, float] = (2.0, 4.0, 3.0)
    sim_dt_s: float = 0.01

    def __post_init__(self) -> None:
        for name in ("cruise_speed", "accel_time_s", "decel_time_s", "max_yaw_rate", "sim_dt_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0")
        if self.yaw_rate_time_constant_s < 0:
            raise ValueError("yaw_rate_time_constant_s: must be >= 0")
        if any(g < 0 for g in self.tracker_gains):
            raise ValueError("tracker_gains: must be >= 0")


@dataclass(frozen=True)
class DemoSettings:
    """The demonstrated missions: course order and, per mission, the setting of each course."""

    order: list[str]
    settings: list[list[int]]

    def __post_init__(self) -> None:
        if len(self.order) < 2:
            raise ValueError("order: need at least two courses")
        for i, name in enumerate(self.order):
            if name not in COURSE_NAMES:
                raise ValueError(f"order[{i}]: unknown course {name!r}; known: P, S, U")
        if len(self.settings) < 2:
            raise ValueError("settings: need at least two demonstrations")
        for m, row in enumerate(self.settings):
            if len(row) != len(self.order):
                raise ValueError(
                    f"settings[{m}]: {len(row)} settings for {len(self.order)} courses"
                )
            for i, value in enumerate(row):
                if not 0 <= value <= 3:
                    raise ValueError(f"settings[{m}][{i}]: must be a setting 0..3, got {value}")


@dataclass(frozen=True)
class SegmentationSettings:
    method: str = "labels"
    variable: int = 0
    level: float = 0.0
    threshold: float = 0.0
    min_phase_s: float = 0.5


@dataclass(frozen=True)
class SegPlanSettings:
    plan_dt_s: float = 0.02
    decision: str = "centroid"
    velocity_compensation: bool = True
    hit_goal_exactly: bool = True

    def __post_init__(self) -> None:
        if not self.plan_dt_s > 0:
            raise ValueError("plan_dt_s: must be > 0")
        if self.decision not in ("centroid", "named"):
            raise ValueError("decision: expected 'centroid' or 'named'")


@dataclass(frozen=True)
class ValidationSettings:
    goal_tolerance_m: float = 0.05
    via_point_tolerance_m: float = 0.05


@dataclass(frozen=True)
class CompareSettings:
    """Offsets and recombined orders of the comparison (thesis Fig. 5.3 and 5.6)."""

    start_offset: tuple[float, float, float] = (0.4, -0.3, 0.15)
    goal_offset: tuple[float, float, float] = (0.4, 0.4, 0.0)
    via_point_offset_m: tuple[float, float] = (0.4, -0.4)
    recombined: list[list[str]] = field(default_factory=lambda: [
        ["U", "P", "S"], ["S", "U", "P"], ["P", "P", "S"], ["U", "S"], ["S", "P", "U", "S", "U"],
    ])


@dataclass(frozen=True)
class TracksConfig:
    scenario: str
    track: TrackSettings
    courses: CoursesSettings
    vehicle: VehicleSettings
    demonstrations: DemoSettings
    segmentation: SegmentationSettings
    primitive: PrimitiveSettings
    seg: SegPlanSettings
    validation: ValidationSettings
    compare: CompareSettings = field(default_factory=CompareSettings)

    def __post_init__(self) -> None:
        if self.scenario != "tracks":
            raise ValueError(f"scenario: expected 'tracks', got {self.scenario!r}")
