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
    envs : list of M Any
        The scenario's environment objects, one per demonstration.
    times : list of M np.ndarray, each shape (T_m,)
        Sample times [s].
    positions : list of M np.ndarray, each shape (T_m, N)
        The demonstrations' states at those times.
    labels : list of str
        One label per demonstration (e.g. an avoidance class), or empty.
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

    Attributes
    ----------
    clearance_m : float
        Smallest signed distance to any obstacle [m] (negative: penetration).
    goal_error_m : float
        Distance of the trajectory's end from the goal [m].
    path_length_m : float
        Length of the path [m].
    success : bool
        Collision-free with the scenario's margin and at the goal.
    """

    clearance_m: float
    goal_error_m: float
    path_length_m: float
    success: bool
