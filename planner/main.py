"""``python -m planner --stack FILE`` (or ``pdmp planner-node``): the central planner process."""

from __future__ import annotations

import argparse
from typing import Any

NAME = "planner-node"
HELP = "run the mission planner of a stack on the bus (one process of `pdmp up`)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--stack", required=True,
                        help="stack name (configs/stack/NAME.toml) or path of a stack file")
    parser.add_argument("--connect", default=None,
                        help="Zenoh endpoint(s) to connect to, comma-separated")


def executive_settings(stack: Any) -> Any:
    """The :class:`ExecutiveSettings` of a stack's ``[planner]`` table."""
    from planner.missions.executive import ExecutiveSettings

    table = dict(stack.planner_settings)
    known = set(ExecutiveSettings.__dataclass_fields__) - {"namespace", "stack"}
    unknown = set(table) - known
    if unknown:
        raise ValueError(f"{stack.path}: planner: unknown key(s) {sorted(unknown)}")
    return ExecutiveSettings(**table, namespace=stack.namespace, stack=stack.name)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run the planner until the mission ends or a stop signal; its summary."""
    from bus.runtime import NodeRuntime, open_bus
    from bus.session import session_config
    from bus.stackfile import load_stack
    from planner.missions import load_mission
    from planner.missions.executive import MissionExecutive
    from planner.node import PlannerNode
    from viz import Viz

    runtime = NodeRuntime("planner")
    stack = load_stack(args.stack)
    adapter = load_mission(stack.mission, stack.mission_settings)
    prepared = adapter.prepare()
    executive = MissionExecutive(adapter, executive_settings(stack))
    viz = Viz.from_environ("planner")
    try:
        with open_bus(session_config(connect=args.connect)) as bus:
            bus.declare_graph(*stack.declared(stack.by_role("planner")[0]))
            node = PlannerNode(bus, executive, viz)
            summary = node.run(runtime.stop)
    finally:
        viz.close()
    summary["prepared"] = prepared
    summary["_exit_code"] = 0
    return summary


def main(argv: list[str] | None = None) -> int:
    """``python -m planner``."""
    from bus.runtime import node_main

    return node_main("python -m planner", HELP, add_arguments, run, argv)
