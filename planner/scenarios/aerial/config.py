"""The sections the aerial scenario adds to :mod:`.settings` and the whole config.

``[primitive]``, ``[classes]``, ``[validation]``, ``[twin]``, ``[cylinder]`` (with ``[safety]``,
``[active]`` and ``[online]`` from :mod:`pdmp._management`, :mod:`.active` and :mod:`.online`)
as validated dataclasses, and :class:`AerialConfig` (``configs/aerial-transport.toml``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from pdmp._checks import check, finite_number, interval, non_negative_number, positive_number
from pdmp._management import SafetyConfig
from planner.scenarios.aerial.active import ActiveSettings
from planner.scenarios.aerial.geometry import Cylinder
from planner.scenarios.aerial.online import OnlineSettings
from planner.scenarios.aerial.settings import (
    AerialGeometry,
    AerialSettings,
    DemoSettings,
    EnvironmentFamily,
    PlanningBounds,
)
from planner.scenarios.aerial.sides import side_pillars
from planner.scenarios.base import PrimitiveSettings as BasePrimitiveSettings

STATE_NAMES = ("x_o", "y_o", "z_o", "psi_o", "eta11", "eta12", "eta21")


def _check_state_names(names: tuple[str, ...], field: str) -> None:
    """Distinct names of :data:`STATE_NAMES`, or ``ValueError`` naming ``field`` and the entry."""
    for i, name in enumerate(names):
        check(name in STATE_NAMES, f"{field}[{i}]: unknown state {name!r} (known: "
                                   f"{', '.join(STATE_NAMES)})")
    check(len(set(names)) == len(names), f"{field}: names must be distinct")


@dataclasses.dataclass(frozen=True)
class PrimitiveSettings(BasePrimitiveSettings):
    """``[primitive]``: the PDMP of each class and its GPR (see :func:`learn_primitive`).

    A plan runs to ``(1 + settle_fraction) tau`` so that the motion settles on the goal.
    ``energy_threshold`` is higher than the thesis's 0.9: the OMPL demonstrations keep only
    ``trajectory_margin_m`` (1 cm) of clearance, and at 0.9 the reproduced training motions lose
    up to 0.2 m of their shape and touch their own obstacles.
    ``targets = "spline"`` and ``rollout = "exact"`` (:class:`pdmp._parametric.PDMP`) make a
    reproduction independent of the step count (continuous target derivatives, exact
    first-order-hold integration): within 1 mm of the demonstration at 201, 1001 and 4001 steps
    with ``energy_threshold = 0.999`` and 100 kernels.
    ``drop_constant_features``: an environment parameter that no demonstration of a class varies
    (Table 3.2's ``bottom_edge_m``) gets no weight in that class's GPRs, instead of a length scale
    in its raw units (a query 1 m off in it would lose the regression).
    ``gp_mean`` and ``gp_noise``: the GPRs' mean function (``"constant"``, the thesis's, or
    ``"linear"``, a ridge trend in the normalized features) and relative noise variance (0:
    interpolating); see :class:`pdmp._mapping.GPRMapping`.
    """

    n_phase_points: int = 401
    energy_threshold: float = 0.99
    n_kernels: int = 50
    basis_fit: str = "least_squares"
    mapping: str = "gpr"
    n_steps: int = 1001
    settle_fraction: float = 0.25
    max_gp_variance: float = 0.9
    targets: Literal["discrete", "spline"] = "discrete"
    rollout: Literal["euler", "exact"] = "euler"
    drop_constant_features: bool = False
    gp_mean: Literal["constant", "linear"] = "constant"
    gp_noise: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.gp_mean in ("constant", "linear"),
              f"gp_mean: expected 'constant' or 'linear', got {self.gp_mean!r}")
        check(math.isfinite(self.gp_noise) and 0.0 <= self.gp_noise <= 1.0,
              f"gp_noise: must be in [0, 1], got {self.gp_noise!r}")
        # (mapping is 'gpr' here: the base settings refuse another, model files keep only GPRs)
        check(self.targets in ("discrete", "spline"),
              f"targets: expected 'discrete' or 'spline', got {self.targets!r}")
        check(self.rollout in ("euler", "exact"),
              f"rollout: expected 'euler' or 'exact', got {self.rollout!r}")
        check(math.isfinite(self.settle_fraction) and 0.0 <= self.settle_fraction <= 1.0,
              f"settle_fraction: must be in [0, 1], got {self.settle_fraction!r}")


@dataclasses.dataclass(frozen=True)
class ClassSettings:
    """``[classes]``: homotopy classes and how one is chosen online (module docstring).

    Parameters
    ----------
    by : ``"direction"`` (over / left / right) or ``"case"`` (the six cases of Table 3.2).
    decision : ``"shortest"`` (shortest accepted motion of any class) or ``"classifier"``
        (nearest centroid first, the next class only if none of its motions is accepted).
    scaled_states : state names whose style slices carry the avoidance and are scaled.
    scales : the ``alpha`` values tried for each class (must contain 1).
    timing_states : state names whose style slices set when the motion advances (``beta``).
    timing_scales : the ``beta`` values of the second stage, tried when no ``beta = 1`` motion is
        accepted (an obstacle nearer the start than any demonstrated one).
    reversed_fallback : when no forward motion is accepted, plan the mirrored environment and
        reverse the motion in time (:meth:`AerialTransport.plan_reversed`): an obstacle nearer the
        goal than any demonstrated one becomes one near the start.
    accept_margin_m : a motion is accepted when its swept clearance is at least this.
    learned : try the learned plan first (:meth:`AerialTransport.plan_learned`: the classes'
        regression styles unscaled, one check each); the search runs only when it fails.
    learned_order : ``"classifier"`` (k-nearest-neighbour vote) or ``"cost"`` (the classes'
        regression motions by length) (:meth:`ClassifiedPrimitive.plan_learned`).
    neighbours : ``k`` of the vote.
    learned_max_rank : classes the learned plan may try (0: all).
    replan_join_side_states : state names on which a learned re-plan part-way (the stack's style
        update at the next obstacle) by a class passing beside (``left``, ``right``) rejoins
        the class's own motion for the remaining environment
        (:class:`pdmp._classified.RejoinSettings`), then the plain continuation; empty: the
        plain continuation only. The horizontal plane by default: where the bar passes the next
        obstacle; z, still high from a phase that went over, keeps the running motion (matched
        too, it pulls the bar down into a dive at the box).
    replan_join_vertical_states : the same for the classes passing over or under: the vertical
        plane along the travel by default (matched in y too, the re-plan after a left pass
        misses the box over it).
    replan_join_delay_s : seconds after the re-plan from which they are matched.
    replan_join_weight : ridge weight on the style change (relative).
    replan_join_smoothing_s4 : weight on the acceleration the rejoin adds (s^4).
    split_by_unsafe_side : also split every class by the side its object-centre path passes each
        vertical-cylinder unsafe set (:mod:`.sides`: ``right`` becomes ``right/cylinder:left``
        and ``right/cylinder:right``, each its own PDMP and GPR). The sets are the
        ``[safety] unsafe_sets`` (for the management, the sets it runs against); with the option
        on, ``[safety]`` must hold at least one. Off by default: the classes are the directions
        or cases alone.
    """

    by: Literal["direction", "case"] = "direction"
    decision: Literal["shortest", "classifier"] = "shortest"
    scaled_states: tuple[str, ...] = ("y_o", "z_o", "psi_o")
    scales: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 3.5,
                                 4.0, 5.0, 6.0, 8.0)
    timing_states: tuple[str, ...] = ("x_o",)
    timing_scales: tuple[float, ...] = (0.5, 0.75, 1.25, 1.5, 2.0)
    reversed_fallback: bool = True
    accept_margin_m: float = 0.02
    learned: bool = False
    learned_order: Literal["classifier", "cost"] = "classifier"
    neighbours: int = 5
    learned_max_rank: int = 0
    replan_join_side_states: tuple[str, ...] = ("x_o", "y_o")
    replan_join_vertical_states: tuple[str, ...] = ("x_o", "z_o")
    replan_join_delay_s: float = 1.0
    replan_join_weight: float = 1e-3
    replan_join_smoothing_s4: float = 0.01
    split_by_unsafe_side: bool = False

    def __post_init__(self) -> None:
        check(isinstance(self.split_by_unsafe_side, bool),
              f"split_by_unsafe_side: expected true or false, got {self.split_by_unsafe_side!r}")
        check(self.by in ("direction", "case"), "by: expected 'direction' or 'case'")
        for field in ("replan_join_side_states", "replan_join_vertical_states"):
            _check_state_names(getattr(self, field), field)
        non_negative_number(self.replan_join_delay_s, "replan_join_delay_s")
        non_negative_number(self.replan_join_weight, "replan_join_weight")
        non_negative_number(self.replan_join_smoothing_s4, "replan_join_smoothing_s4")
        check(self.learned_order in ("classifier", "cost"),
              "learned_order: expected 'classifier' or 'cost'")
        check(self.neighbours >= 1, f"neighbours: must be >= 1, got {self.neighbours!r}")
        check(self.learned_max_rank >= 0,
              f"learned_max_rank: must be >= 0 (0 = all classes), got {self.learned_max_rank!r}")
        check(self.decision in ("shortest", "classifier"),
              "decision: expected 'shortest' or 'classifier'")
        _check_state_names(self.scaled_states, "scaled_states")
        for i, name in enumerate(self.timing_states):
            check(name in STATE_NAMES, f"timing_states[{i}]: unknown state {name!r}")
            check(name not in self.scaled_states,
                  f"timing_states[{i}]: {name!r} is also in scaled_states")
        for i, value in enumerate(self.timing_scales):
            finite_number(value, f"timing_scales[{i}]")
        check(len(self.scales) >= 1, "scales: need at least one value")
        for i, value in enumerate(self.scales):
            non_negative_number(value, f"scales[{i}]")
        check(any(abs(value - 1.0) < 1e-12 for value in self.scales),
              "scales: must contain 1.0 (the regression's own style)")
        non_negative_number(self.accept_margin_m, "accept_margin_m")


@dataclasses.dataclass(frozen=True)
class ValidationSettings:
    """``[validation]``: success means swept clearance >= ``min_clearance_m`` and the final pose
    within ``goal_tolerance_m`` of the goal (planning metric ``[x, y, z, (L/2) psi]``)."""

    min_clearance_m: float = 0.0
    goal_tolerance_m: float = 0.05

    def __post_init__(self) -> None:
        non_negative_number(self.min_clearance_m, "min_clearance_m")
        positive_number(self.goal_tolerance_m, "goal_tolerance_m")


@dataclasses.dataclass(frozen=True)
class TwinSettings:
    """``[twin]``: two boxes in sequence, the second observed after passing the first.

    The first box counts as passed at the first sample where every envelope point is beyond its
    far edge by ``pass_margin_m`` along the travel direction (object-centre ``s`` exceeds the far
    edge plus ``L/2 + r_s`` plus this margin); the style is re-computed there.
    """

    pass_margin_m: float = 0.0

    def __post_init__(self) -> None:
        non_negative_number(self.pass_margin_m, "pass_margin_m")


@dataclasses.dataclass(frozen=True)
class CylinderSettings:
    """``[cylinder]``: the new vertical cylinder near the start (thesis 4.3.2, Fig. 4.7).

    In the cylinder world every environment also holds this cylinder. Its environments start and
    end where the demonstrations do (``endpoint_y_m``, ``endpoint_z_m``; the yaws still vary): the
    features describe the box relative to the start, so only with a fixed start do they also fix
    where the cylinder lies relative to the motion, which a mapping from features to styles needs
    to keep away from it.
    """

    center: tuple[float, float] = (-1.5, -1.1)
    radius_m: float = 0.2
    z_min_m: float = 0.0
    z_max_m: float = 2.0
    endpoint_y_m: tuple[float, float] = (0.0, 0.0)
    endpoint_z_m: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        Cylinder(tuple(self.center), self.radius_m, self.z_min_m, self.z_max_m)  # validates
        for name in ("endpoint_y_m", "endpoint_z_m"):
            interval(getattr(self, name), name, strict=False)

    def obstacle(self) -> Cylinder:
        return Cylinder(tuple(self.center), self.radius_m, self.z_min_m, self.z_max_m)


@dataclasses.dataclass(frozen=True)
class AerialConfig:
    """``configs/aerial-transport.toml``: the four sections of :mod:`.settings` plus the ones the
    scenario adds (``scenario``, ``primitive``, ``classes``, ``validation``, ``twin``,
    ``cylinder``, ``safety``)."""

    scenario: str
    geometry: AerialGeometry = dataclasses.field(default_factory=AerialGeometry)
    bounds: PlanningBounds = dataclasses.field(default_factory=PlanningBounds)
    environment_family: EnvironmentFamily = dataclasses.field(default_factory=EnvironmentFamily)
    demonstrations: DemoSettings = dataclasses.field(default_factory=DemoSettings)
    primitive: PrimitiveSettings = dataclasses.field(default_factory=PrimitiveSettings)
    classes: ClassSettings = dataclasses.field(default_factory=ClassSettings)
    validation: ValidationSettings = dataclasses.field(default_factory=ValidationSettings)
    twin: TwinSettings = dataclasses.field(default_factory=TwinSettings)
    cylinder: CylinderSettings = dataclasses.field(default_factory=CylinderSettings)
    safety: SafetyConfig | None = None
    active: ActiveSettings | None = None
    online: OnlineSettings | None = None

    def __post_init__(self) -> None:
        check(self.scenario == "aerial-transport",
              f"scenario: expected 'aerial-transport', got {self.scenario!r}")
        self.settings()  # the cross-section checks of AerialSettings
        if self.safety is not None:
            self.safety.sets(STATE_NAMES)  # every unsafe set names states of q
        if self.classes.split_by_unsafe_side:
            sets = self.safety.sets(STATE_NAMES) if self.safety is not None else []
            check(bool(side_pillars(sets)),
                  "classes.split_by_unsafe_side: needs a vertical cylinder among [safety] "
                  "unsafe_sets (a 'cylinder' over x_o, y_o, z_o or a 'body_cylinder' over "
                  "x_o, y_o, z_o, psi_o) to split the classes by")

    def settings(self) -> AerialSettings:
        """The sections :mod:`.demos`, :mod:`.family` and :mod:`.planning` read."""
        return AerialSettings(self.geometry, self.bounds, self.environment_family,
                              self.demonstrations)
