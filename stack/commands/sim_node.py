"""``pdmp sim-node``: the sim process (:mod:`sim.main`), its set-up made from the mission."""

from __future__ import annotations

import argparse
from typing import Any

from sim.main import HELP, add_arguments

NAME = "sim-node"
__all__ = ["NAME", "HELP", "add_arguments", "run"]


def run(args: argparse.Namespace) -> dict[str, Any]:
    from bus.stackfile import load_stack
    from planner.missions import load_mission
    from sim.main import run as run_sim

    stack = load_stack(args.stack)  # once: the sim gets the loaded stack, not the name again
    setup = None
    if args.setup is None:
        setup = load_mission(stack.mission, stack.mission_settings).sim_setup()
    return run_sim(args, setup, stack)
