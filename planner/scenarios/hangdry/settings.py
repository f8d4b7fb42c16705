"""Settings of the hang-dry scenario (``configs/hang-dry.toml``), validated when loaded.

Every TOML table maps onto one frozen dataclass; :func:`pdmp._config.load_toml` checks field
names and types, each ``__post_init__`` adds the range checks and raises ``ValueError`` naming the
field. Lengths are metres, angles radians, times seconds, speeds per second. The world frame has x
along the mission (from the pile to the hanger), y to the left, z up; the *lane* is the line
``y = y_pile`` the team carries the cloth along.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pdmp._checks import finite_number, interval, non_negative_number, positive_number
from planner.scenarios.base import PrimitiveSettings

__all__ = [
    "RobotSettings",
    "ClothSettings",
    "FormationSettings",
    "WorldSettings",
    "OptimizerSettings",
    "DemoSettings",
    "FamilySettings",
    "SegSettingsTable",
    "ValidationSettings",
    "HangDryConfig",
    "PHASES",
]

#: the six phases, in mission order (thesis 6.2); avoid and pass repeat once per obstacle
PHASES = ("approach", "grasp", "avoid", "pass", "stretch", "hang")


@dataclass(frozen=True)
class RobotSettings:
    """The two mobile manipulators.

    ``urdf``: the robot model, a path relative to the repository (the simulator loads the same
    file; every body dimension is read from it). ``arm_mount_offset_m``: sideways offset of the
    arm's mount from the top plate's middle toward the partner robot (thesis 2.3.2), m.
    Limits below are those the demonstrations respect (the URDF's are the hardware's).
    """

    urdf: str = "bus/models/pioneer_arm.urdf"
    arm_mount_offset_m: float = 0.1
    max_speed_m_s: float = 0.35
    max_turn_rate_rad_s: float = 0.9
    max_acceleration_m_s2: float = 0.25
    max_joint_speed_rad_s: float = 0.8
    joint_limit_margin_rad: float = 0.1

    def __post_init__(self) -> None:
        non_negative_number(self.arm_mount_offset_m, "robot.arm_mount_offset_m")
        for name in ("max_speed_m_s", "max_turn_rate_rad_s", "max_acceleration_m_s2",
                     "max_joint_speed_rad_s"):
            positive_number(getattr(self, name), f"robot.{name}")
        non_negative_number(self.joint_limit_margin_rad, "robot.joint_limit_margin_rad")


@dataclass(frozen=True)
class ClothSettings:
    """The cloth: ``urdf`` its model (rest length, width, thickness are read from it).

    ``grasp_inset_m``: each gripper pinches this far inside its free edge, so the held length is
    ``rest_length - 2 inset``. ``hover_m``: gripper centre above the cloth's mid-plane at the
    grasp. ``slack_min_m``: the grippers never come closer than this while holding it.
    """

    urdf: str = "bus/models/cloth.urdf"
    grasp_inset_m: float = 0.015
    hover_m: float = 0.03
    slack_min_m: float = 0.35

    def __post_init__(self) -> None:
        non_negative_number(self.grasp_inset_m, "cloth.grasp_inset_m")
        positive_number(self.hover_m, "cloth.hover_m")
        positive_number(self.slack_min_m, "cloth.slack_min_m")


@dataclass(frozen=True)
class FormationSettings:
    """Where the team stands at the via-points that end each phase.

    ``*_reach_m`` are horizontal distances from an arm's mount to its gripper; gripper
    distances are between the two grippers. ``exit_distance_m``: the team ends the grasp this far
    past the pile; ``lift_height_m``: grippers above the grasp height at the lift via-point of
    the grasp; ``side_margin_m``: clearance between the team's outline and an obstacle beside it;
    ``pass_distance_m``: the pass phase ends this far past an obstacle's far edge, back on the
    lane; ``stretch_gap_m``: distance of each gripper from the hanger's bar at the stretch;
    ``hang_gap_m``, ``hang_drop_m``: the same at the end of the hang, and how far below the bar.
    ``stow_reach_m``, ``stow_height_m``: the grippers at the mission start (arms toward the
    partner). ``nominal_joints_rad``: the posture ``[q2, q3, q4]`` every via-point's arm is
    solved nearest to (one elbow style all mission long).
    """

    stance_reach_m: float = 0.25
    exit_distance_m: float = 1.0
    lift_height_m: float = 0.15
    carry_gripper_distance_m: float = 0.75
    carry_height_m: float = 0.55
    carry_reach_m: float = 0.2
    side_margin_m: float = 0.15
    pass_distance_m: float = 1.8
    stretch_gap_m: float = 0.45
    stretch_height_m: float = 0.6
    stretch_reach_m: float = 0.2
    hang_gap_m: float = 0.36
    hang_drop_m: float = 0.1
    stow_reach_m: float = 0.12
    stow_height_m: float = 0.45
    nominal_joints_rad: tuple[float, float, float] = (0.3, 0.0, 0.6)

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            if name != "nominal_joints_rad":
                positive_number(getattr(self, name), f"formation.{name}")
        for i, value in enumerate(self.nominal_joints_rad):
            finite_number(value, f"formation.nominal_joints_rad[{i}]")


@dataclass(frozen=True)
class WorldSettings:
    """Fixed sizes of the world's things: the pile (a box the cloth lies flat on, its top
    ``pile_half_size_m`` = [x, y] half extents) and the hanger (a bar along world y on two
    posts)."""

    pile_half_size_m: tuple[float, float] = (0.2, 0.46)
    hanger_bar_length_m: float = 0.8
    hanger_bar_radius_m: float = 0.015
    hanger_post_radius_m: float = 0.02

    def __post_init__(self) -> None:
        for i, value in enumerate(self.pile_half_size_m):
            positive_number(value, f"world.pile_half_size_m[{i}]")
        for name in ("hanger_bar_length_m", "hanger_bar_radius_m", "hanger_post_radius_m"):
            positive_number(getattr(self, name), f"world.{name}")


@dataclass(frozen=True)
class OptimizerSettings:
    """The demonstration optimizer (casadi + IPOPT, see :mod:`.optimizer`).

    ``intervals``: control intervals per phase (six values, phase order); ``margin_m``: the
    clearance the optimizer keeps beyond contact (the validation requires only >= 0),
    ``pile_margin_m`` the smaller one at the pile, where the robots stand close to grasp;
    ``cloth_margin_m``: the grippers stay this much closer than the cloth's held length (once
    the cloth is lifted), the slack the generalized motions may use;
    ``cruise_fraction``: the phase time is the initial guess's travel over this fraction of the
    top speed; ``sample_dt_s``: the demonstrations are re-integrated at this period.
    """

    intervals: tuple[int, int, int, int, int, int] = (40, 30, 40, 40, 60, 20)
    margin_m: float = 0.08
    pile_margin_m: float = 0.03
    cloth_margin_m: float = 0.03
    cruise_fraction: float = 0.55
    min_phase_time_s: float = 4.0
    weight_turn: float = 0.3
    weight_joint: float = 0.2
    weight_smooth: float = 2.0
    sample_dt_s: float = 0.05
    max_iterations: int = 1000
    tolerance: float = 1e-7

    def __post_init__(self) -> None:
        if any(n < 4 for n in self.intervals):
            raise ValueError(f"optimizer.intervals: need at least 4 per phase, got "
                             f"{list(self.intervals)}")
        for name in ("margin_m", "pile_margin_m", "cloth_margin_m", "weight_turn",
                     "weight_joint", "weight_smooth"):
            non_negative_number(getattr(self, name), f"optimizer.{name}")
        for name in ("cruise_fraction", "min_phase_time_s", "sample_dt_s", "tolerance"):
            positive_number(getattr(self, name), f"optimizer.{name}")
        if self.cruise_fraction > 1.0:
            raise ValueError("optimizer.cruise_fraction: must be <= 1")
        if self.max_iterations < 10:
            raise ValueError("optimizer.max_iterations: must be at least 10")


@dataclass(frozen=True)
class DemoSettings:
    """The 20 demonstration environments, built from per-phase settings (thesis Table 6.1).

    Demonstration ``i`` uses ``starts[i % len(starts)]``, ``pile_heights[i % len]``,
    ``obstacles[i]`` and ``hangers[i % len]``; the pile stands at the origin.

    ``starts``: per row ``[dx, dy, dpsi]`` of the left then the right robot's start relative to its
    stance at the pile (dx backwards negative, dy away from the partner positive). ``obstacles``:
    per row ``[gap, offset, hx, hy, hz]``: the box's near edge ``gap`` ahead of where the team
    leaves the pile, its centre ``offset`` left (+) or right (-) of the lane, half sizes.
    ``hangers``: per row ``[gap, y, height]``: the hanger bar ``gap`` ahead of where the team
    ends passing the obstacle, ``y`` left of the lane, bar height.
    """

    starts: list[tuple[float, float, float, float, float, float]]
    pile_heights: list[float]
    obstacles: list[tuple[float, float, float, float, float]]
    hangers: list[tuple[float, float, float]]

    def __post_init__(self) -> None:
        for label, rows in (("starts", self.starts), ("pile_heights", self.pile_heights),
                            ("obstacles", self.obstacles), ("hangers", self.hangers)):
            if len(rows) < 2:
                raise ValueError(f"demonstrations.{label}: need at least 2 rows")
        if len(self.obstacles) < max(len(self.starts), len(self.pile_heights), len(self.hangers)):
            raise ValueError("demonstrations.obstacles: one row per demonstration; the other "
                             "lists may be shorter (they cycle)")
        for i, row in enumerate(self.obstacles):
            if min(row[2:]) <= 0:
                raise ValueError(f"demonstrations.obstacles[{i}]: must have half sizes > 0, "
                                 f"got {row!r}")

    @property
    def count(self) -> int:
        return len(self.obstacles)


@dataclass(frozen=True)
class FamilySettings:
    """Ranges of the random held-out environments (``pdmp validate``), each ``[low, high]``.

    Start offsets as in :class:`DemoSettings` (per robot, mirrored for the right one); obstacle
    gaps from where the team leaves the pile or ends passing the previous obstacle; obstacle
    ``offset`` magnitudes (the side is random); hanger gap from the last pass (or the pile).
    """

    pile_xy: tuple[float, float] = (-1.0, 1.0)
    start_dx: tuple[float, float] = (-3.0, -1.8)
    start_dy: tuple[float, float] = (-0.1, 0.8)
    start_dpsi: tuple[float, float] = (-0.3, 0.3)
    pile_height: tuple[float, float] = (0.24, 0.36)
    obstacle_gap: tuple[float, float] = (1.2, 2.4)
    obstacle_offset: tuple[float, float] = (0.35, 1.0)
    obstacle_half_x: tuple[float, float] = (0.1, 0.3)
    obstacle_half_y: tuple[float, float] = (0.1, 0.3)
    obstacle_half_z: tuple[float, float] = (0.3, 0.6)
    hanger_gap: tuple[float, float] = (2.0, 2.8)
    hanger_y: tuple[float, float] = (-0.3, 0.3)
    hanger_height: tuple[float, float] = (0.22, 0.3)
    max_obstacles: int = 3

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            if name != "max_obstacles":
                interval(getattr(self, name), f"family.{name}", strict=False)
        if not 0 <= self.max_obstacles <= 6:
            raise ValueError("family.max_obstacles: must be 0..6")


@dataclass(frozen=True)
class SegSettingsTable:
    """``[seg]``: ``plan_dt_s`` the mission's sample period for the stack; ``phase_samples``
    the samples of each phase's plan (phase order), fixed so each closed form is computed once;
    ``decision`` how the next phase is chosen (``centroid``: nearest centroid of the situation)."""

    plan_dt_s: float = 0.05
    phase_samples: tuple[int, int, int, int, int, int] = (121, 81, 101, 101, 141, 61)
    decision: str = "centroid"
    max_phases: int = 20

    def __post_init__(self) -> None:
        positive_number(self.plan_dt_s, "seg.plan_dt_s")
        if any(n < 3 for n in self.phase_samples):
            raise ValueError("seg.phase_samples: need at least 3 per phase")
        if self.decision not in ("centroid",):
            raise ValueError(f"seg.decision: expected 'centroid', got {self.decision!r}")
        if self.max_phases < 4:
            raise ValueError("seg.max_phases: must be at least 4")


@dataclass(frozen=True)
class ValidationSettings:
    """Success: clearance >= ``min_clearance_m`` everywhere, the cloth never longer than its
    held length by more than ``stretch_tolerance_m``, every phase goal reached within
    ``goal_tolerance_m``."""

    min_clearance_m: float = 0.0
    stretch_tolerance_m: float = 0.002
    goal_tolerance_m: float = 0.01

    def __post_init__(self) -> None:
        non_negative_number(self.stretch_tolerance_m, "validation.stretch_tolerance_m")
        positive_number(self.goal_tolerance_m, "validation.goal_tolerance_m")


@dataclass(frozen=True)
class HangDryConfig:
    scenario: str
    demonstrations: DemoSettings
    robot: RobotSettings = field(default_factory=RobotSettings)
    cloth: ClothSettings = field(default_factory=ClothSettings)
    formation: FormationSettings = field(default_factory=FormationSettings)
    world: WorldSettings = field(default_factory=WorldSettings)
    optimizer: OptimizerSettings = field(default_factory=OptimizerSettings)
    family: FamilySettings = field(default_factory=FamilySettings)
    primitive: PrimitiveSettings = field(default_factory=PrimitiveSettings)
    seg: SegSettingsTable = field(default_factory=SegSettingsTable)
    validation: ValidationSettings = field(default_factory=ValidationSettings)

    def __post_init__(self) -> None:
        if self.scenario != "hang-dry":
            raise ValueError(f"scenario: expected 'hang-dry', got {self.scenario!r}")
