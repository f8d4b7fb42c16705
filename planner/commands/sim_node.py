"""``pdmp sim-node --stack FILE [--speed X|max]``: the simulator process of a stack."""

from __future__ import annotations

import argparse
import logging
from typing import Any

NAME = "sim-node"
HELP = "run the PyBullet world of a stack on the bus (one process of `pdmp up`)"

logger = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--stack", required=True,
                        help="stack name (configs/stack/NAME.toml) or path of a stack file")
    parser.add_argument("--speed", default="1.0",
                        help="real-time factor, or 'max' for lockstep as fast as possible")
    parser.add_argument("--connect", default=None,
                        help="Zenoh endpoint(s) to connect to, comma-separated")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from bus.session import session_config
    from planner.launch import NodeRuntime, load_stack, open_bus, parse_speed
    from planner.missions import load_mission
    from planner.viz import Viz
    from sim.node import SimNode, SimSettings, build_world

    runtime = NodeRuntime("sim")
    stack = load_stack(args.stack)
    speed = parse_speed(args.speed)
    settings = SimSettings.from_table(stack.sim_settings)
    setup = load_mission(stack.mission, stack.mission_settings).sim_setup()
    viz = Viz.from_environ("sim")
    world = build_world(setup, settings)
    try:
        with open_bus(session_config(connect=args.connect)) as bus:
            node = SimNode(bus, world, settings, stack.agent_robots, speed,
                           planner_id=stack.planner_id, mission_id=stack.mission_id,
                           namespace=stack.namespace, viz=viz)
            report = node.run(runtime.stop)
    finally:
        world.close()
        viz.close()
    report.pop("mission_summary", None)
    report["_exit_code"] = 0
    return report
