"""``pdmp agent``: one robot's agent (:mod:`agents.main`); a Pioneer's odometry origin defaults
to its start pose in the stack's mission."""

from __future__ import annotations

import argparse
from typing import Any

from agents.main import HELP, add_arguments

NAME = "agent"
__all__ = ["NAME", "HELP", "add_arguments", "run", "mission_origin"]


def mission_origin(stack: Any, robot_id: str) -> tuple[float, float, float] | None:
    """A ground robot's start pose ``(x, y, yaw)`` in a stack's mission, or None."""
    from planner.missions import load_mission

    return load_mission(stack.mission, stack.mission_settings).start_poses().get(robot_id)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from agents.main import run as run_agent

    return run_agent(args, mission_origin)
