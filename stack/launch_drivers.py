"""Which driver drives which robot of a launched stack: ``pdmp up --drivers``.

By default every agent of a stack file uses the driver its ``[[process]]`` command names
(``--driver sim``: set-points to the simulator over the bus). ``--drivers`` switches robots to a
robot protocol, served by the sim through an endpoint (:mod:`sim.endpoints`):

- ``px4``: every aerial robot is flown through :mod:`drivers.px4` (MAVLink) against a PX4
  endpoint of the sim;
- ``pioneer``: every ground robot is driven through :mod:`drivers.pioneer` (ARIA) against a
  Pioneer endpoint;
- ``px4,pioneer``: both; ``ROBOT=KIND`` items (``hexacopter_1=px4,hexacopter_2=sim``) choose per
  robot; ``sim`` changes nothing.

Each endpoint gets a loopback port: a free one (default), or, with ``fixed_ports``, PX4
``14540 + k`` and Pioneer ``8101 + k`` (``k`` counts that protocol's robots in stack order; the
ports of PX4 SITL and MobileSim). The sim is started with ``--endpoint ROBOT=PROTOCOL:PORT``,
each such agent with ``--driver KIND --connect URL`` (and ``--origin`` for a Pioneer: its
spawn pose, where its odometry starts). An *external* agent is not started: the launcher logs the
command that runs it (:meth:`DriverPlan.agent_command`), e.g. in a second terminal.
"""

from __future__ import annotations

import shlex
import socket
from dataclasses import dataclass, field
from typing import Any, Final

from sim.endpoints import EndpointSpec

__all__ = ["ROBOT_PROTOCOLS", "FIXED_PORT_BASES", "DriverPlan", "free_udp_port"]

ROBOT_PROTOCOLS: Final = {"px4": "aerial", "pioneer": "ground"}
"""The robot kind each protocol driver drives."""

FIXED_PORT_BASES: Final = {"px4": 14540, "pioneer": 8101}
"""First port of each protocol with ``fixed_ports`` (PX4 SITL's, MobileSim's)."""


def free_udp_port() -> int:
    """A UDP port of 127.0.0.1 that is free right now (bind to port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _free_port(protocol: str, taken: set[int]) -> int:
    from bus.session import free_loopback_port

    while True:
        port = free_udp_port() if protocol == "px4" else free_loopback_port()
        if port not in taken:
            return port


@dataclass(frozen=True)
class DriverPlan:
    """The drivers of one launch.

    Attributes
    ----------
    drivers : dict of str to str
        Robot id -> ``"sim"``, ``"px4"`` or ``"pioneer"``, for every agent of the stack.
    endpoints : dict of str to EndpointSpec
        The robots served through a protocol endpoint.
    origins : dict of str to tuple of float
        Pioneer robots: ``(x, y, yaw)`` of the odometry frame in W (the spawn pose).
    external : tuple of str
        Robots whose agent the launcher leaves to the user.
    release_timeout_s : float
        The sim's ``release_timeout_s`` [s, sim time] (landing after the mission).
    """

    drivers: dict[str, str]
    endpoints: dict[str, EndpointSpec] = field(default_factory=dict)
    origins: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    external: tuple[str, ...] = ()
    release_timeout_s: float = 0.0

    @classmethod
    def make(cls, stack: Any, drivers: str | None = None, fixed_ports: bool = False,
             external: tuple[str, ...] | list[str] = ()) -> DriverPlan:
        """Plan the drivers of ``stack`` from a ``--drivers`` value.

        Parameters
        ----------
        stack : stack.launch.StackSpec
        drivers : str, optional
            ``px4``, ``pioneer``, ``px4,pioneer``, ``sim`` or ``ROBOT=KIND`` items.
        fixed_ports : bool
            PX4 ``14540 + k``, Pioneer ``8101 + k`` instead of free ports.
        external : sequence of str
            Robots whose agent is not started (``--external-agent``).

        Raises
        ------
        ValueError
            Naming ``--drivers`` or ``--external-agent``: an unknown driver or robot, a
            protocol for a robot of the other kind, a protocol that fits no robot.
        """
        from drivers.base import DRIVER_KINDS

        robots = list(stack.agent_robots)
        unknown = sorted(set(external) - set(robots))
        if unknown:
            raise ValueError(f"--external-agent: stack {stack.name!r} has no agent for "
                             f"{unknown} (agents: {robots})")
        chosen = {robot: "sim" for robot in robots}
        items = [item.strip() for item in (drivers or "sim").split(",") if item.strip()]
        if not items:
            raise ValueError("--drivers: empty")
        adapter: list[Any] = []  # the mission adapter, loaded once when needed (about 1 s)

        def mission() -> Any:
            if not adapter:
                from planner.missions import load_mission

                adapter.append(load_mission(stack.mission, stack.mission_settings))
            return adapter[0]

        kinds: dict[str, str] | None = None
        for item in items:
            name, _, value = item.partition("=")
            kind = value if value else name
            if kind not in DRIVER_KINDS:
                raise ValueError(f"--drivers: driver: must be one of {list(DRIVER_KINDS)} or "
                                 f"ROBOT=DRIVER, got {item!r}")
            if kind != "sim" and kinds is None:
                kinds = {spec.robot_id: spec.kind for spec in mission().robots}
            if value:
                if name not in chosen:
                    raise ValueError(f"--drivers: stack {stack.name!r} has no agent for robot "
                                     f"{name!r} (agents: {robots})")
                if kind != "sim" and kinds.get(name) != ROBOT_PROTOCOLS[kind]:
                    raise ValueError(f"--drivers: {kind} drives {ROBOT_PROTOCOLS[kind]} robots; "
                                     f"{name} is {kinds.get(name, 'unknown')}")
                chosen[name] = kind
            elif kind != "sim":
                fitting = [robot for robot in robots if kinds.get(robot) == ROBOT_PROTOCOLS[kind]]
                if not fitting:
                    raise ValueError(f"--drivers {kind}: stack {stack.name!r} has no "
                                     f"{ROBOT_PROTOCOLS[kind]} robot (robots: "
                                     f"{ {robot: kinds.get(robot) for robot in robots} })")
                chosen.update({robot: kind for robot in fitting})
        endpoints: dict[str, EndpointSpec] = {}
        taken: set[int] = set()
        counts = {"px4": 0, "pioneer": 0}
        for robot in robots:
            kind = chosen[robot]
            if kind == "sim":
                continue
            if fixed_ports:
                port = FIXED_PORT_BASES[kind] + counts[kind]
            else:
                port = _free_port(kind, taken)
            counts[kind] += 1
            taken.add(port)
            endpoints[robot] = EndpointSpec(robot, kind, port)
        origins = {}
        if any(kind == "pioneer" for kind in chosen.values()):
            poses = mission().start_poses()
            for robot, kind in chosen.items():
                if kind != "pioneer":
                    continue
                if robot not in poses:
                    raise ValueError(f"--drivers pioneer: the mission {stack.mission!r} names "
                                     f"no ground start pose of {robot!r} for the Pioneer's "
                                     "odometry origin")
                origins[robot] = poses[robot]
        release = 0.0
        if endpoints:
            from sim.node import SimSettings

            release = SimSettings.from_table(stack.sim_settings).release_timeout_s
        return cls(chosen, endpoints, origins, tuple(external), release)

    @property
    def uses_endpoints(self) -> bool:
        """Whether any robot is driven through a protocol endpoint."""
        return bool(self.endpoints)

    def sim_arguments(self) -> list[str]:
        """``--endpoint ROBOT=PROTOCOL:PORT`` for each endpoint."""
        arguments: list[str] = []
        for spec in self.endpoints.values():
            arguments += ["--endpoint", spec.option()]
        return arguments

    def agent_arguments(self, robot: str, arguments: list[str]) -> list[str]:
        """An agent's command line with this plan's driver (``--driver``, ``--connect``,
        ``--origin``)."""
        kind = self.drivers.get(robot, "sim")
        if kind == "sim":
            return list(arguments)
        arguments = list(arguments)
        if "--driver" in arguments and arguments.index("--driver") + 1 < len(arguments):
            arguments[arguments.index("--driver") + 1] = kind
        else:
            arguments += ["--driver", kind]
        arguments += ["--connect", self.endpoints[robot].url]
        if robot in self.origins:
            # one token: a pose starting with a negative number would read as an option
            arguments += ["--origin=" + ",".join(repr(float(v)) for v in self.origins[robot])]
        return arguments

    def agent_command(self, robot: str, arguments: list[str], zenoh: str) -> str:
        """The shell command that runs an external agent against this launch."""
        full = ["pdmp", *self.agent_arguments(robot, arguments)]
        if zenoh:
            full += ["--zenoh", zenoh]
        return shlex.join(full)

    def report(self) -> dict[str, Any]:
        """JSON keys of the launcher's summary: ``drivers``, ``endpoints``, ``external_agents``."""
        return {"drivers": dict(self.drivers),
                "endpoints": {robot: spec.url for robot, spec in self.endpoints.items()},
                "external_agents": list(self.external)}

