"""``pdmp agent --robot ID --driver sim|px4|pioneer [--connect ENDPOINT] [--stack FILE]``.

Runs one robot's agent, alone or as one process of `pdmp up`: it joins a running system over
Zenoh (``--connect``, or the loopback rendezvous of ``PDMP_ZENOH_PEER_PORT``), tracks the
planner's trajectory for its robot and sends set-points to its driver.
"""

from __future__ import annotations

import argparse
from typing import Any

NAME = "agent"
HELP = "run one robot's agent (trajectory tracking, stale-hold) against a running system"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from drivers.base import DRIVER_KINDS

    parser.add_argument("--robot", required=True, help="robot id, e.g. pioneer, hexacopter_1")
    parser.add_argument("--driver", required=True, choices=DRIVER_KINDS,
                        help="sim (direct simulator driver); px4 and pioneer: not available yet")
    parser.add_argument("--connect", default=None,
                        help="Zenoh endpoint(s) of the running system, comma-separated "
                             "(e.g. tcp/127.0.0.1:7448)")
    parser.add_argument("--stack", default=None,
                        help="stack name or file whose [agent] table sets the agent's settings")
    parser.add_argument("--kind", default="auto", choices=["auto", "aerial", "ground"],
                        help="robot kind (default: from the trajectory's variables)")
    parser.add_argument("--namespace", default=None, help="key namespace (default: pdmp)")


def agent_settings(robot_id: str, kind: str, table: dict[str, Any]) -> Any:
    """:class:`AgentSettings` from a stack's ``[agent]`` table."""
    from agents.agent import AgentSettings
    from agents.controllers import GroundPIGains

    values = dict(table)
    known = set(AgentSettings.__dataclass_fields__) - {"robot_id", "kind"}
    unknown = set(values) - known
    if unknown:
        raise ValueError(f"agent: unknown key(s) {sorted(unknown)}")
    if "ground_gains" in values:
        values["ground_gains"] = GroundPIGains(**values["ground_gains"])
    return AgentSettings(robot_id=robot_id, kind=kind, **values)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from agents.agent import Agent
    from agents.node import AgentNode
    from bus import keys
    from bus.session import session_config
    from drivers.base import make_driver
    from planner.launch import NodeRuntime, load_stack, open_bus
    from planner.viz import Viz

    keys.validate_part(args.robot, "--robot")
    namespace = args.namespace or keys.DEFAULT_NAMESPACE
    table: dict[str, Any] = {}
    if args.stack is not None:
        stack = load_stack(args.stack)
        table = stack.agent_settings
        namespace = args.namespace or stack.namespace
    settings = agent_settings(args.robot, args.kind, table)
    if args.driver != "sim":
        make_driver(args.driver, args.robot)  # raises DriverUnavailable with a clear message
    runtime = NodeRuntime(f"agent-{args.robot}")
    viz = Viz.from_environ(f"agent-{args.robot}")
    try:
        with open_bus(session_config(connect=args.connect)) as bus:
            driver = make_driver(args.driver, args.robot, bus=bus, namespace=namespace)
            node = AgentNode(bus, Agent(settings), driver, namespace, viz)
            report = node.run(runtime.stop)
            driver.close()
    finally:
        viz.close()
    report["_exit_code"] = 0
    return report
