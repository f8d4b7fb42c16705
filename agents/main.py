"""``pdmp agent --robot ID --driver sim|px4|pioneer [--connect URL] [--zenoh ENDPOINTS]``.

Runs one robot's agent, alone or as one process of `pdmp up`: it joins a running system over
Zenoh, tracks the planner's trajectory for its robot and sends set-points to its driver.

``--connect`` names what the driver connects to:

- ``--driver sim``: the Zenoh endpoint(s) of the running system (the simulator is reached over
  the bus), as ``--zenoh``;
- ``--driver px4``: the vehicle's MAVSDK URL, default ``udpin://127.0.0.1:14540`` (PX4 SITL
  sends there; a sim started with ``--drivers px4`` prints its ports), or
  ``serial:///dev/ttyACM0:921600`` for a flight controller on USB;
- ``--driver pioneer``: the robot's ARIA URL, default ``tcp://127.0.0.1:8101`` (MobileSim, or
  the sim's Pioneer endpoint), or ``serial:///dev/ttyUSB0?baud=9600`` for a real robot.

``--zenoh ENDPOINTS`` is always the Zenoh endpoint(s) (comma-separated, e.g.
``tcp/127.0.0.1:7448``); without it the loopback rendezvous of ``PDMP_ZENOH_PEER_PORT`` is used.
With ``px4`` or ``pioneer`` the agent runs :class:`agents.driven.DrivenAgentNode` (its own
control loop on the driver's telemetry). The stack's ``[agent.px4]`` or ``[agent.pioneer]``
table, if any, applies to agents of that driver: its :class:`agents.agent.AgentSettings` keys
override ``[agent]`` (such runs are real time: a re-planning planner is not waited for, so
``planner_timeout_s`` must allow for a re-plan), the others are
:class:`drivers.px4.Px4DriverSettings` or :class:`drivers.pioneer.PioneerSettings` fields
(``hold_then_land_s``, ``sip_timeout_s``, ...).
"""

from __future__ import annotations

import argparse
import gc
from typing import Any

NAME = "agent"
HELP = "run one robot's agent (trajectory tracking, stale-hold) against a running system"

DEFAULT_URLS = {"px4": "udpin://127.0.0.1:14540", "pioneer": "tcp://127.0.0.1:8101"}
"""Robot URLs of ``--connect`` when none is given: PX4 SITL's and MobileSim's."""
TCP_MIN_SEND_INTERVAL_S = 0.01
"""A Pioneer's ``min_send_interval_s`` over TCP [s, wall time] (serial: the driver's 0.1 s)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from drivers.base import DRIVER_KINDS

    parser.add_argument("--robot", required=True, help="robot id, e.g. pioneer, hexacopter_1")
    parser.add_argument("--driver", required=True, choices=DRIVER_KINDS,
                        help="sim: set-points to the simulator over the bus; px4: a PX4 "
                             "vehicle over MAVSDK (offboard); pioneer: a Pioneer 3-DX over ARIA")
    parser.add_argument("--connect", default=None, metavar="URL",
                        help="px4: MAVSDK URL of the vehicle (default "
                             f"{DEFAULT_URLS['px4']}; serial:///dev/ttyACM0:921600 for USB); "
                             f"pioneer: ARIA URL of the robot (default {DEFAULT_URLS['pioneer']}"
                             "; serial:///dev/ttyUSB0?baud=9600); sim: the Zenoh endpoint(s), "
                             "as --zenoh")
    parser.add_argument("--zenoh", default=None, metavar="ENDPOINTS",
                        help="Zenoh endpoint(s) of the running system, comma-separated (e.g. "
                             "tcp/127.0.0.1:7448); default: the loopback rendezvous")
    parser.add_argument("--stack", default=None,
                        help="stack name or file whose [agent] table sets the agent's settings")
    parser.add_argument("--kind", default="auto", choices=["auto", "aerial", "ground"],
                        help="robot kind (default: from the trajectory's variables)")
    parser.add_argument("--origin", default=None, metavar="X,Y,YAW",
                        help="pioneer: pose of the robot's odometry frame in the world frame "
                             "[m, m, rad] (where it was powered on); default: the start pose "
                             "of the --stack mission, else 0,0,0")
    parser.add_argument("--mission-id", default=None,
                        help="whose mission status ends the run (default: the stack's, or main)")
    parser.add_argument("--namespace", default=None, help="key namespace (default: pdmp)")


def agent_settings(robot_id: str, kind: str, table: dict[str, Any], driver: str = "sim") -> Any:
    """:class:`AgentSettings` from a stack's ``[agent]`` table, with the agent keys of its
    ``[agent.<driver>]`` table over them."""
    from agents.agent import AgentSettings
    from agents.controllers import GroundPIGains

    known = set(AgentSettings.__dataclass_fields__) - {"robot_id", "kind"}
    values = {key: value for key, value in table.items() if key not in ("px4", "pioneer")}
    overrides = table.get(driver, {}) if driver != "sim" else {}
    if not isinstance(overrides, dict):
        raise ValueError(f"agent.{driver}: expected a table")
    values.update({key: value for key, value in overrides.items() if key in known})
    unknown = set(values) - known
    if unknown:
        raise ValueError(f"agent: unknown key(s) {sorted(unknown)}")
    if "ground_gains" in values:
        values["ground_gains"] = GroundPIGains(**values["ground_gains"])
    return AgentSettings(robot_id=robot_id, kind=kind, **values)


def parse_origin(text: str) -> tuple[float, float, float]:
    """``--origin X,Y,YAW`` as three finite numbers.

    Raises
    ------
    ValueError
        Naming ``--origin``.
    """
    import math

    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(value) for value in values):
        raise ValueError(f"--origin: expected X,Y,YAW (m, m, rad), got {text!r}")
    return values  # type: ignore[return-value]


def driver_settings(kind: str, table: dict[str, Any], origin: tuple[float, float, float] | None,
                    url: str = "") -> Any:
    """The driver's settings from ``[agent.<kind>]`` (its keys that are not agent settings; and
    the Pioneer's origin; over a ``tcp://`` link its ``min_send_interval_s`` defaults to
    :data:`TCP_MIN_SEND_INTERVAL_S`)."""
    from agents.agent import AgentSettings

    table = table.get(kind, {})
    if not isinstance(table, dict):
        raise ValueError(f"agent.{kind}: expected a table of driver settings")
    values = {key: value for key, value in table.items()
              if key not in AgentSettings.__dataclass_fields__}
    if kind == "px4":
        from drivers.px4 import Px4DriverSettings

        try:
            return Px4DriverSettings(**values)
        except TypeError as error:
            raise ValueError(f"agent.px4: {error}") from None
    from drivers.pioneer import PioneerSettings

    if origin is not None:
        values["origin_pose"] = origin
    if url.startswith("tcp://"):
        # No 9600-baud line to spare over TCP (MobileSim, the sim's endpoint, a bridge): a
        # changed set-point may go out every control tick, not only once per robot cycle.
        values.setdefault("min_send_interval_s", TCP_MIN_SEND_INTERVAL_S)
    try:
        return PioneerSettings(**values)
    except TypeError as error:
        raise ValueError(f"agent.pioneer: {error}") from None


def run(args: argparse.Namespace, mission_origin: Any = None) -> dict[str, Any]:
    """Run the agent until stopped; its report. ``mission_origin(stack, robot)`` gives a
    Pioneer's odometry origin when ``--origin`` is left out (``pdmp agent``: the mission's)."""
    from agents.agent import Agent
    from bus import keys
    from bus.runtime import NodeRuntime, open_bus
    from bus.session import session_config, use_compact_runtime
    from bus.stackfile import load_stack
    from viz import Viz

    keys.validate_part(args.robot, "--robot")
    zenoh_runtime = use_compact_runtime()  # before the first session: Zenoh reads it once
    namespace = args.namespace or keys.DEFAULT_NAMESPACE
    table: dict[str, Any] = {}
    stack = None
    if args.stack is not None:
        stack = load_stack(args.stack)
        table = stack.agent_settings
        namespace = args.namespace or stack.namespace
    settings = agent_settings(args.robot, args.kind, table, args.driver)
    if args.driver == "sim":
        if args.connect is not None and args.zenoh is not None:
            raise ValueError("--driver sim: --connect and --zenoh both name the Zenoh "
                             "endpoint; give one")
        report = _run_sim(args, settings, args.zenoh or args.connect, namespace, stack)
        report["zenoh_runtime"] = zenoh_runtime
        return report
    url = args.connect or DEFAULT_URLS[args.driver]
    origin = None
    if args.driver == "pioneer":
        if args.origin is not None:
            origin = parse_origin(args.origin)
        elif stack is not None and mission_origin is not None:
            origin = mission_origin(stack, args.robot)
    options = {"url": url, "settings": driver_settings(args.driver, table, origin, url)}
    from drivers.factory import make_driver

    make_driver(args.driver, args.robot, **options).close()  # a bad URL fails here, exit 2
    mission_id = args.mission_id or (stack.mission_id if stack is not None else "main")
    from agents.driven import BusArmLink, DrivenAgentNode

    runtime = NodeRuntime(f"agent-{args.robot}")
    viz = Viz.from_environ(f"agent-{args.robot}")
    try:
        with open_bus(session_config(connect=args.zenoh)) as bus:
            declare_graph(bus, stack, args.robot)
            arm_link = BusArmLink(bus, args.robot, namespace)  # the arm's servos: in the sim
            node = DrivenAgentNode(
                bus, Agent(settings),
                lambda: make_driver(args.driver, args.robot, arm_link=arm_link, **options),
                namespace, mission_id, viz)
            _settle_heap()
            report = node.run(runtime.stop)
    finally:
        viz.close()
    report["url"] = url
    report["zenoh_runtime"] = zenoh_runtime
    report["_exit_code"] = 0
    return report


def _settle_heap() -> None:
    """Collect the start-up garbage, then keep what survived out of every later collection.

    What is alive once the node is set up (modules, classes, the bus) lives as long as the
    process; without this, each full collection walks it again from the control loop's
    thread (about 5 ms, every thousand cycles or so at 100 Hz).
    """
    gc.collect()
    gc.freeze()


def declare_graph(bus: Any, stack: Any, robot_id: str) -> None:
    """Hold the bus to the keys the stack file declares for this robot's agent (if any)."""
    process = stack.agent_process(robot_id) if stack is not None else None
    if process is not None:
        bus.declare_graph(*stack.declared(process))


def _run_sim(args: argparse.Namespace, settings: Any, zenoh: str | None,
             namespace: str, stack: Any = None) -> dict[str, Any]:
    from agents.agent import Agent
    from agents.node import AgentNode
    from bus.runtime import NodeRuntime, open_bus
    from bus.session import session_config
    from drivers.factory import make_driver
    from viz import Viz

    runtime = NodeRuntime(f"agent-{args.robot}")
    viz = Viz.from_environ(f"agent-{args.robot}")
    try:
        with open_bus(session_config(connect=zenoh)) as bus:
            declare_graph(bus, stack, args.robot)
            driver = make_driver("sim", args.robot, bus=bus, namespace=namespace)
            node = AgentNode(bus, Agent(settings), driver, namespace, viz)
            _settle_heap()
            report = node.run(runtime.stop)
            driver.close()
    finally:
        viz.close()
    report["_exit_code"] = 0
    return report


def main(argv: list[str] | None = None) -> int:
    """``python -m agents``."""
    from bus.runtime import node_main

    return node_main("python -m agents", HELP, add_arguments, run, argv)
