"""Demonstrations and the evaluation of one motion: what the method learns from and reports."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["DemoSet", "Evaluation"]


@dataclass
class DemoSet:
    """M demonstrations with the environments they were made in.

    Attributes
    ----------
    envs : M scenario environments.
    times : M arrays (T_m,) seconds.
    positions : M arrays (T_m, N).
    labels : M strings (e.g. an avoidance class), or empty.
    """

    envs: list[Any]
    times: list[np.ndarray]
    positions: list[np.ndarray]
    labels: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.positions)


@dataclass(frozen=True)
class Evaluation:
    """Safety and quality of one trajectory in one environment.

    ``clearance_m`` is the smallest signed distance to any obstacle (negative: penetration);
    ``success`` means collision-free with the scenario's margin and at the goal.
    """

    clearance_m: float
    goal_error_m: float
    path_length_m: float
    success: bool
