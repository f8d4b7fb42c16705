"""``python -m sim --stack FILE --setup FILE [--speed X|max] [--endpoint ROBOT=PROTOCOL:PORT ...]``.

The simulator process of a stack (also ``pdmp sim-node``, which makes the set-up from the
mission itself). ``--setup`` is the mission's :class:`bus.setup.SimSetup` as JSON, written by
the launcher. ``--endpoint`` serves one robot through a protocol endpoint
(:mod:`sim.endpoints`): ``hexacopter_1=px4:14540`` makes the vehicle send MAVLink to the agent
listening on ``udpin://127.0.0.1:14540``; ``pioneer=pioneer:8101`` listens for an ARIA host on
``tcp://127.0.0.1:8101``. Such robots need a real-time factor (``--speed 1``), not ``max``.
"""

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
    parser.add_argument("--setup", default=None, metavar="FILE",
                        help="the mission's sim set-up (JSON, bus.setup.SimSetup); written by "
                             "`pdmp up`; `pdmp sim-node` makes it when left out")
    parser.add_argument("--speed", default="1.0",
                        help="real-time factor, or 'max' for lockstep as fast as possible")
    parser.add_argument("--connect", default=None,
                        help="Zenoh endpoint(s) to connect to, comma-separated")
    parser.add_argument("--endpoint", action="append", default=[], metavar="ROBOT=PROTOCOL:PORT",
                        help="serve ROBOT through a protocol endpoint on a loopback port: "
                             "px4 (aerial; the agent listens with --connect udpin://127.0.0.1:"
                             "PORT) or pioneer (ground; --connect tcp://127.0.0.1:PORT); "
                             "repeatable. Needs --speed X, not max")


def run(args: argparse.Namespace, setup: Any = None, stack: Any = None) -> dict[str, Any]:
    """Run the sim until the mission ends or a stop signal; its report.

    ``setup`` (a :class:`bus.setup.SimSetup`) replaces ``--setup``; ``stack``, the
    :class:`bus.stackfile.StackSpec` of ``--stack`` when the caller has loaded it already, saves
    loading it again.
    """
    from bus.runtime import NodeRuntime, open_bus, parse_speed
    from bus.session import session_config
    from bus.setup import SimSetup
    from bus.stackfile import load_stack
    from sim.endpoints import EndpointSpec, check_speed
    from sim.node import SimNode, SimSettings, build_world
    from viz import Viz

    runtime = NodeRuntime("sim")
    if stack is None:
        stack = load_stack(args.stack)
    speed = parse_speed(args.speed)
    endpoints = [EndpointSpec.parse(text) for text in args.endpoint]
    check_speed(speed, endpoints)
    settings = SimSettings.from_table(stack.sim_settings)
    if setup is None:
        if args.setup is None:
            raise ValueError("--setup FILE: the mission's sim set-up is needed (pdmp up writes "
                             "it; pdmp sim-node makes it from the stack's mission)")
        setup = SimSetup.load(args.setup)
    viz = Viz.from_environ("sim")
    world = build_world(setup, settings)
    try:
        with open_bus(session_config(connect=args.connect)) as bus:
            bus.declare_graph(*stack.declared(stack.by_role("sim")[0]))
            node = SimNode(bus, world, settings, stack.agent_robots, speed,
                           planner_id=stack.planner_id, mission_id=stack.mission_id,
                           namespace=stack.namespace, viz=viz, endpoints=endpoints)
            try:
                report = node.run(runtime.stop)
            finally:
                node.close()
    finally:
        world.close()
        viz.close()
    report.pop("mission_summary", None)
    report["_exit_code"] = 0
    return report


def main(argv: list[str] | None = None) -> int:
    """``python -m sim``."""
    from bus.runtime import node_main

    return node_main("python -m sim", HELP, add_arguments, run, argv)
