"""What a mission adapter tells the planner process about one scenario.

A *mission* is one run of a scenario by real (or simulated) robots. Its adapter answers, with
numpy in and numpy out (no bus, no clock):

- which robots take part (:class:`RobotSpec`) and how the simulator sets them up
  (:class:`SimSetup`, so the sim process and the planner cannot disagree on the start);
- the *nominal plan* (:class:`NominalPlan`) for the obstacles observed so far: the object-level
  plan turned into one trajectory per robot on a uniform grid of *mission time* ``tau``
  (seconds since the mission started), cut into named phases;
- where the robots are along that plan (:meth:`MissionAdapter.progress`), for a planner that
  (re)starts mid-mission, and how far they are from the goal.

Causality contract of :meth:`MissionAdapter.plan`: an observation made at mission time
``tau_obs`` may change the plan only after ``tau_obs``; everything before is identical to the
plan without it. The planner process relies on it to re-plan without jumps, and on the plan being
a pure function of its arguments to reproduce a run exactly from a recording.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bus import schema
from bus.setup import SimSetup
from pdmp._angles import wrap_angle  # the missions' one wrap convention, [-pi, pi)
from pdmp._checks import positive_number

__all__ = [
    "RobotSpec",
    "SimSetup",
    "PhaseSpan",
    "ObstacleObservation",
    "NominalPlan",
    "MissionAdapter",
    "wrap_angle",
]


@dataclass(frozen=True)
class RobotSpec:
    """One robot of a mission.

    Attributes
    ----------
    robot_id : str
        Its id on the bus (a key chunk) and in the simulator.
    kind : str
        ``"aerial"`` or ``"ground"``.
    state_names : tuple of str
        Variables of its trajectories (``agents.controllers.AERIAL_STATE_NAMES`` or
        ``GROUND_STATE_NAMES``).
    """

    robot_id: str
    kind: str
    state_names: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.kind not in ("aerial", "ground"):
            raise ValueError(f"RobotSpec.kind: must be 'aerial' or 'ground', got {self.kind!r}")


@dataclass(frozen=True)
class PhaseSpan:
    """One phase of a nominal plan, ``[start_s, end_s]`` in mission time."""

    phase: str
    start_s: float
    end_s: float


@dataclass(frozen=True)
class ObstacleObservation:
    """An obstacle and when it was first observed.

    Attributes
    ----------
    time_s : float
        Mission time of the first observation [s]; ``<= 0`` means known at the start.
    spec : dict
        Its spec as published on ``sim/world/obstacles`` (``{"box": {...}}``,
        ``{"cylinder": {...}}``, ..., optionally with ``"name"``), world frame, metres.
    """

    time_s: float
    spec: dict[str, Any]


@dataclass(frozen=True)
class NominalPlan:
    """A mission plan on a uniform grid of mission time.

    Attributes
    ----------
    dt_s : float
        Sample period [s].
    progress : ndarray, shape (T, m)
        The plan in the adapter's progress coordinates (compared with
        :meth:`MissionAdapter.progress` of measured states).
    robot_positions, robot_velocities : dict of str to ndarray, shape (T, n_r)
        Each robot's trajectory in its ``state_names`` order, and its rates.
    phases : tuple of PhaseSpan
        Consecutive phases covering ``[0, (T - 1) dt_s]``.
    info : dict
        JSON-able facts about the plan (classes chosen, GP variances, clearance...).
    safe : bool
        Whether the plan keeps the adapter's collision model's margin to every known obstacle.
    """

    dt_s: float
    progress: np.ndarray
    robot_positions: dict[str, np.ndarray]
    robot_velocities: dict[str, np.ndarray]
    phases: tuple[PhaseSpan, ...]
    info: dict[str, Any] = field(default_factory=dict)
    safe: bool = True

    def __post_init__(self) -> None:
        positive_number(self.dt_s, "NominalPlan.dt_s")
        samples = self.progress.shape[0]
        if samples < 2:
            raise ValueError("NominalPlan.progress: must have at least 2 samples")
        for robot_id, positions in self.robot_positions.items():
            velocities = self.robot_velocities.get(robot_id)
            if positions.shape[0] != samples or velocities is None or (
                    velocities.shape != positions.shape):
                raise ValueError(f"NominalPlan robot {robot_id!r} arrays: must have {samples} "
                                 "samples and equal shapes")
        if not self.phases or self.phases[0].start_s != 0.0:
            raise ValueError("NominalPlan.phases: must start at mission time 0")
        for before, after in zip(self.phases[:-1], self.phases[1:], strict=True):
            if after.start_s != before.end_s or after.start_s < before.start_s:
                raise ValueError("NominalPlan.phases: must be consecutive")

    @property
    def n_samples(self) -> int:
        """T."""
        return int(self.progress.shape[0])

    @property
    def duration_s(self) -> float:
        """Mission time of the last sample [s]."""
        return (self.n_samples - 1) * self.dt_s

    @property
    def phase_names(self) -> list[str]:
        """The phase sequence."""
        return [span.phase for span in self.phases]

    def phase_index(self, time_s: float) -> int:
        """Index of the phase that mission time ``time_s`` belongs to (a boundary starts the
        next phase)."""
        for index, span in enumerate(self.phases):
            if time_s < span.end_s - 1e-9:
                return index
        return len(self.phases) - 1


class MissionAdapter(abc.ABC):
    """One scenario as a mission of the stack (see the module docstring).

    Parameters
    ----------
    settings : dict
        The ``[mission]`` table of the stack file (adapter-specific keys).
    """

    name: str = ""

    def __init__(self, settings: Mapping[str, Any]) -> None:
        self.settings = dict(settings)

    # ------------------------------------------------------------ description
    @property
    @abc.abstractmethod
    def robots(self) -> tuple[RobotSpec, ...]:
        """The robots of the mission."""

    @abc.abstractmethod
    def sim_setup(self) -> SimSetup:
        """How the simulator builds the mission (cheap: no learning)."""

    @property
    def goal_tolerance_m(self) -> float:
        """Largest distance of the object (or robot) from the goal for success [m]."""
        return float(self.settings.get("goal_tolerance_m", 0.1))

    @property
    def settle_speed_m_s(self) -> float:
        """Speed below which the robots count as arrived [m/s]."""
        return float(self.settings.get("settle_speed_m_s", 0.1))

    def describe(self) -> dict[str, Any]:
        """JSON-able facts about the mission (for logs and summaries)."""
        return {"mission": self.name, "robots": [r.robot_id for r in self.robots]}

    def start_poses(self) -> dict[str, tuple[float, float, float]]:
        """Each ground robot's start pose ``(x, y, yaw)`` in W [m, rad] (a Pioneer driver's
        odometry origin); empty when the mission has none."""
        return {}

    # ------------------------------------------------------------ planning
    @abc.abstractmethod
    def prepare(self) -> dict[str, Any]:
        """Learn or load whatever :meth:`plan` needs (may take seconds); returns a report."""

    @abc.abstractmethod
    def plan(self, observations: Sequence[ObstacleObservation]) -> NominalPlan:
        """The nominal plan for these obstacle observations (see the causality contract)."""

    @property
    def supports_fallback(self) -> bool:
        """Whether :meth:`fallback_plan` can plan (default: no adapter fallback)."""
        return False

    def fallback_plan(self, observations: Sequence[ObstacleObservation],
                      states: Mapping[str, schema.RobotState]) -> NominalPlan | None:
        """A plan from where the robots are (at rest, holding) to the goal through every known
        obstacle, for when :meth:`plan` fails its own check; None when none is found.

        It may take seconds (an online sampling-based search): the planner node runs it on a
        worker thread while the robots hold (:class:`planner.missions.executive.
        MissionExecutive`). Its mission time starts at 0 where the robots are.
        """
        return None

    # ------------------------------------------------------------ measuring
    @abc.abstractmethod
    def progress(self, states: Mapping[str, schema.RobotState]) -> np.ndarray:
        """Measured progress coordinates (m,) from one state per robot."""

    @abc.abstractmethod
    def progress_distance(self, plan_progress: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """Distance (T,) of every plan sample (T, m) to a measured progress (m,)."""

    @abc.abstractmethod
    def goal_error_m(self, plan: NominalPlan, states: Mapping[str, schema.RobotState]) -> float:
        """Distance of the measured object (or robot) from the plan's final sample [m]."""

    def speed_m_s(self, states: Mapping[str, schema.RobotState]) -> float:
        """Largest robot speed [m/s]."""
        return max(float(np.linalg.norm(state.velocity_m_s)) for state in states.values())
