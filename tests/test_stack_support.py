"""Helpers shared by the stack tests (``tests/test_stack_*.py``); no tests here.

- :func:`derived_stack`: a copy of a stack file with changed ``[mission_settings]``;
- :func:`SyntheticMission`: a tiny mission adapter (one ground robot on a straight line) for the
  executive's logic, no learning;
- :class:`Listener`: collect typed messages from a bus in tests.
"""

from __future__ import annotations

import json
import re
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bus import schema
from bus.robots import GROUND_STATE_NAMES
from planner.missions.base import (
    MissionAdapter,
    NominalPlan,
    ObstacleObservation,
    PhaseSpan,
    RobotSpec,
    SimSetup,
    wrap_angle,
)
from stack.launch import stack_dir

DATA = Path(__file__).resolve().parent / "data"


def derived_stack(tmp_path: Path, name: str, **mission_settings: Any) -> Path:
    """Copy ``configs/stack/<name>.toml`` to ``tmp_path`` with ``[mission_settings]`` keys set
    (replaced where present, else added; values written as JSON literals, valid TOML for
    numbers and strings)."""
    text = (stack_dir() / f"{name}.toml").read_text()
    marker = "[mission_settings]\n"
    if marker not in text:
        raise ValueError(f"{name}: no [mission_settings] table")
    head, table = text.split(marker, 1)
    for key, value in mission_settings.items():
        line = f"{key} = {json.dumps(value)}"
        pattern = re.compile(rf"^{re.escape(key)} = .*$", re.MULTILINE)
        end = table.find("\n[")
        section = table if end < 0 else table[:end]
        if pattern.search(section):
            section = pattern.sub(line.replace("\\", "\\\\"), section, count=1)
        else:
            section = line + "\n" + section
        table = section if end < 0 else section + table[end:]
    path = tmp_path / f"{name}.toml"
    path.write_text(head + marker + table)
    return path


class SyntheticMission(MissionAdapter):
    """One ground robot ``g1`` driving +x at ``speed`` for ``duration_s``, phases ``a`` then
    ``b``; an obstacle observed at ``tau_obs`` adds a phase ``detour`` from then on (the path
    bends to ``y = 0.5``). Progress coordinates ``[x, y, heading]``."""

    name = "synthetic"

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        super().__init__(settings or {})
        self.duration_s = float(self.settings.get("duration_s", 4.0))
        self.speed = float(self.settings.get("speed", 0.5))
        self.dt = 0.02
        self.plans = 0

    @property
    def robots(self) -> tuple[RobotSpec, ...]:
        return (RobotSpec("g1", "ground", GROUND_STATE_NAMES),)

    def sim_setup(self) -> SimSetup:
        return SimSetup("tracks", (0.0, 0.0, 0.0))

    def prepare(self) -> dict[str, Any]:
        return {}

    def plan(self, observations: Sequence[ObstacleObservation]) -> NominalPlan:
        self.plans += 1
        count = int(round(self.duration_s / self.dt)) + 1
        tau = np.arange(count) * self.dt
        x = self.speed * tau
        y = np.zeros(count)
        phases = [PhaseSpan("a", 0.0, tau[-1] / 2), PhaseSpan("b", tau[-1] / 2, tau[-1])]
        if observations:
            first = min(max(obs.time_s, 0.0) for obs in observations)
            start = int(np.ceil(first / self.dt - 1e-9))
            y[start:] = 0.5 * (1 - np.cos(np.linspace(0, np.pi, count - start))) / 2
            cut = tau[start]
            phases = [span for span in phases if span.start_s < cut - 1e-9]
            phases[-1] = PhaseSpan(phases[-1].phase, phases[-1].start_s, cut)
            phases.append(PhaseSpan("detour", cut, tau[-1]))
        heading = np.zeros(count)
        positions = np.column_stack([x, y, heading])
        velocities = np.gradient(positions, self.dt, axis=0)
        return NominalPlan(self.dt, positions.copy(), {"g1": positions},
                           {"g1": velocities}, tuple(phases), {"obstacles": len(observations)})

    def progress(self, states: Mapping[str, schema.RobotState]) -> np.ndarray:
        state = states["g1"]
        q = state.quaternion_xyzw
        yaw = np.arctan2(2 * (q[3] * q[2] + q[0] * q[1]), 1 - 2 * (q[1] ** 2 + q[2] ** 2))
        return np.array([state.position_m[0], state.position_m[1], yaw])

    def progress_distance(self, plan_progress: np.ndarray, measured: np.ndarray) -> np.ndarray:
        return (np.hypot(plan_progress[:, 0] - measured[0], plan_progress[:, 1] - measured[1])
                + 0.1 * np.abs(wrap_angle(plan_progress[:, 2] - measured[2])))

    def goal_error_m(self, plan: NominalPlan, states: Mapping[str, schema.RobotState]) -> float:
        return float(np.hypot(*(states["g1"].position_m[:2] - plan.progress[-1, :2])))


class Listener:
    """Collect messages of one key expression from a bus (thread-safe)."""

    def __init__(self, bus: Any, key_expr: str, msg_type: type[schema.Message] | None = None
                 ) -> None:
        self.messages: list[schema.Message] = []
        self._condition = threading.Condition()
        bus.subscribe(key_expr, self._on_message, msg_type)

    def _on_message(self, message: schema.Message) -> None:
        with self._condition:
            self.messages.append(message)
            self._condition.notify_all()

    def wait_for(self, predicate: Any, timeout_s: float = 20.0) -> schema.Message | None:
        """The first collected message satisfying ``predicate`` (waits up to ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        with self._condition:
            while True:
                for message in self.messages:
                    if predicate(message):
                        return message
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._condition.wait(remaining)
