"""Stack files (``configs/stack/<name>.toml``): the one declaration of a stack's processes.

One file per runnable mission declares, dora-style, every process once with its command and
the keys it reads and writes (relative to the namespace), plus the settings tables the
processes read::

    name = "tracks"                 # the stack
    mission = "tracks"              # adapter in planner/missions
    namespace = "pdmp"
    [mission_settings] ...          # the adapter's settings
    [sim] ...                       # sim.node.SimSettings
    [planner] ...                   # planner.missions.executive.ExecutiveSettings fields
    [agent] ...                     # agents.agent.AgentSettings fields (all agents)
    [[process]]
    id = "sim"                      # unique; "sim", "planner" or "agent-<robot>"
    role = "sim"                    # sim | planner | agent
    command = ["sim-node"]          # the pdmp sub-command and its own arguments
    inputs = ["robot/*/command", ...]
    outputs = ["sim/world/clock", ...]
    host = "ground"                 # optional: the host it runs on (see below)

Several hosts (optional; a stack without ``[hosts]`` runs on one machine as before)::

    [hosts.hub]                     # a host name: its address (IP literal or DNS name)
    address = "10.231.0.1"
    [hosts.ground]
    address = "10.231.0.2"
    [routers]                       # the Zenoh router(s) every node reaches in client mode
    hosts = ["hub"]                 # one router, or two that connect to each other (a mesh)
    port = 7447                     # default 7447
    protocol = "tls"                # "tls" (default; mutual TLS) or "tcp"

With ``[hosts]`` every process names its ``host``, ``[routers]`` is required, and a node's
client configuration lists every router's endpoint, so a router restart loses no node for good
(:meth:`StackSpec.router_endpoints`, :mod:`bus.security`).

The launcher, the docker-compose test and every node read this file: a node subscribes to and
publishes exactly the keys its process declares (:meth:`StackSpec.declared`).
"""

from __future__ import annotations

import ipaddress
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from bus import keys

__all__ = ["ROLES", "ROUTER_PROTOCOLS", "ProcessSpec", "RoutersSpec", "StackSpec", "stack_dir",
           "load_stack"]

ROLES: Final = ("sim", "planner", "agent")
ROUTER_PROTOCOLS: Final = ("tls", "tcp")
DEFAULT_ROUTER_PORT: Final = 7447
MAX_ROUTERS: Final = 2
_HOST_NAME: Final = re.compile(r"^[a-z][a-z0-9_-]{0,62}$")
_DNS_NAME: Final = re.compile(r"^(?=.{1,253}$)([A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)"
                              r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")


def stack_dir() -> Path:
    """``configs/stack/`` of the repository."""
    return Path(__file__).resolve().parent.parent / "configs" / "stack"


def _check_key(key: str, namespace: str, where: str) -> str:
    """A key relative to the namespace (``entity/id/stream``; ``*`` allowed as the id)."""
    if not isinstance(key, str):
        raise ValueError(f"{where}: expected a key string, got {key!r}")
    parts = key.split("/")
    if len(parts) != 3:
        raise ValueError(f"{where}: key: must be <entity>/<id>/<stream>, got {key!r}")
    entity, entity_id, stream = parts
    if key == "mission/physics/status":
        # the key of the physics report before it became a message type of its own
        raise ValueError(f"{where}: {key!r} is no longer used: the sim's physics report is a "
                         f"PhysicsStatus on 'sim/world/physics'; write that key instead")
    try:
        if entity_id == "*":
            keys.wildcard(entity, stream, namespace)
        else:
            keys.build_key(entity, entity_id, stream, namespace)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    return key


@dataclass(frozen=True)
class ProcessSpec:
    """One process of a stack.

    Attributes
    ----------
    id : str
        Unique name (also its Rerun part and log file name).
    role : str
        ``"sim"``, ``"planner"`` or ``"agent"``.
    command : tuple of str
        The ``pdmp`` sub-command and its arguments (``--stack`` is added by the launcher).
    inputs, outputs : tuple of str
        Keys read and written, relative to the namespace (``robot/*/state``).
    robot : str or None
        For agents: the robot id (from ``--robot`` in the command).
    host : str or None
        The ``[hosts]`` name it runs on; None in a single-host stack.
    """

    id: str
    role: str
    command: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    robot: str | None = None
    host: str | None = None


@dataclass(frozen=True)
class RoutersSpec:
    """The ``[routers]`` table: which hosts run a Zenoh router, on which port and protocol.

    Attributes
    ----------
    hosts : tuple of str
        One host, or two whose routers connect to each other.
    port : int
    protocol : str
        ``"tls"`` (mutual TLS) or ``"tcp"``.
    """

    hosts: tuple[str, ...]
    port: int = DEFAULT_ROUTER_PORT
    protocol: str = "tls"


@dataclass(frozen=True)
class StackSpec:
    """A parsed, checked stack file (see the module docstring).

    Attributes
    ----------
    name, mission, namespace : str
    path : Path
    processes : tuple of ProcessSpec
    mission_settings, sim_settings, planner_settings, agent_settings : dict
        The ``[mission]``, ``[sim]``, ``[planner]`` and ``[agent]`` tables.
    """

    name: str
    mission: str
    namespace: str
    path: Path
    processes: tuple[ProcessSpec, ...]
    mission_settings: dict[str, Any] = field(default_factory=dict)
    sim_settings: dict[str, Any] = field(default_factory=dict)
    planner_settings: dict[str, Any] = field(default_factory=dict)
    agent_settings: dict[str, Any] = field(default_factory=dict)
    hosts: dict[str, str] = field(default_factory=dict)
    """``[hosts]``: host name -> address (empty: one machine)."""
    routers: RoutersSpec | None = None

    @property
    def multihost(self) -> bool:
        """Whether the stack places its processes on hosts (``[hosts]``)."""
        return bool(self.hosts)

    def router_endpoint(self, host: str) -> str:
        """The Zenoh endpoint of the router on ``host`` (``tls/10.231.0.1:7447``)."""
        if self.routers is None or host not in self.routers.hosts:
            raise ValueError(f"stack {self.name!r}: no router on host {host!r}")
        address = self.hosts[host]
        if ":" in address:  # an IPv6 literal
            address = f"[{address}]"
        return f"{self.routers.protocol}/{address}:{self.routers.port}"

    @property
    def router_endpoints(self) -> list[str]:
        """Every router's endpoint, in ``[routers] hosts`` order (what each client connects to)."""
        return [] if self.routers is None else [self.router_endpoint(host)
                                                for host in self.routers.hosts]

    def processes_on(self, host: str) -> list[ProcessSpec]:
        """The processes placed on ``host``, in file order.

        Raises
        ------
        ValueError
            ``host`` is not a host of the stack.
        """
        if host not in self.hosts:
            raise ValueError(f"stack {self.name!r} has no host {host!r}; its hosts: "
                             f"{sorted(self.hosts)}")
        return [process for process in self.processes if process.host == host]

    def process(self, process_id: str) -> ProcessSpec:
        """The process named ``process_id``."""
        for process in self.processes:
            if process.id == process_id:
                return process
        raise ValueError(f"stack {self.name!r} has no process {process_id!r}; it has "
                         f"{[p.id for p in self.processes]}")

    def by_role(self, role: str) -> list[ProcessSpec]:
        """Processes of a role, in file order."""
        return [process for process in self.processes if process.role == role]

    @property
    def agent_robots(self) -> list[str]:
        """Robot ids that have an agent."""
        return [process.robot for process in self.by_role("agent") if process.robot]

    @property
    def planner_id(self) -> str:
        """The planner's entity id (``[planner] planner_id``, default ``main``)."""
        return str(self.planner_settings.get("planner_id", "main"))

    @property
    def mission_id(self) -> str:
        """The planner's mission-status id (``[planner] mission_id``, default ``main``)."""
        return str(self.planner_settings.get("mission_id", "main"))

    def declared(self, process: ProcessSpec) -> tuple[list[str], list[str]]:
        """A process's inputs and outputs as absolute key expressions (``pdmp/robot/*/state``),
        for :meth:`bus.node.Bus.declare_graph`."""
        return ([f"{self.namespace}/{key}" for key in process.inputs],
                [f"{self.namespace}/{key}" for key in process.outputs])

    def agent_process(self, robot_id: str) -> ProcessSpec | None:
        """The agent process of ``robot_id``, or None."""
        for process in self.by_role("agent"):
            if process.robot == robot_id:
                return process
        return None

    def command_line(self, process: ProcessSpec, stack_path: str | None = None) -> list[str]:
        """``pdmp`` arguments of a process: its command plus ``--stack``."""
        return [*process.command, "--stack", str(stack_path or self.path)]


def _strings(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
        raise ValueError(f"{where}: expected a list of strings, got {value!r}")
    return tuple(value)


def _check_table(entry: Any, allowed: set[str], required: tuple[str, ...], where: str) -> None:
    """A table with only ``allowed`` keys and every ``required`` one (errors name the field)."""
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: expected a table")
    extra = set(entry) - allowed
    if extra:
        raise ValueError(f"{where}: unknown key(s) {sorted(extra)}")
    for name in required:
        if name not in entry:
            raise ValueError(f"{where}.{name}: missing")


def _check_address(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"{where}: expected an IP address or DNS name string, got {value!r}")
    try:
        return str(ipaddress.ip_address(value))
    except ValueError:
        pass
    if not _DNS_NAME.match(value) or value.replace(".", "").isdigit():
        raise ValueError(f"{where}: {value!r} is neither an IP address nor a DNS name")
    return value


def _parse_hosts(document: dict[str, Any], source: str) -> dict[str, str]:
    table = document.get("hosts", {})
    if not isinstance(table, dict):
        raise ValueError(f"{source}: hosts: expected a table of [hosts.<name>] tables")
    hosts: dict[str, str] = {}
    for name, entry in table.items():
        where = f"{source}: hosts.{name}"
        if not _HOST_NAME.match(name):
            raise ValueError(f"{where}: a host name is lower-case letters, digits, '_' and '-', "
                             "starting with a letter")
        _check_table(entry, {"address"}, ("address",), where)
        hosts[name] = _check_address(entry["address"], f"{where}.address")
    addresses = list(hosts.values())
    for address in addresses:
        if addresses.count(address) > 1:
            raise ValueError(f"{source}: hosts: address {address!r} given to more than one host")
    return hosts


def _parse_routers(document: dict[str, Any], hosts: dict[str, str],
                   source: str) -> RoutersSpec | None:
    where = f"{source}: routers"
    if "routers" not in document:
        if hosts:
            raise ValueError(f"{where}: missing (processes placed on [hosts] reach each other "
                             "through one or two Zenoh routers: [routers] hosts = [\"...\"])")
        return None
    table = document["routers"]
    _check_table(table, {"hosts", "port", "protocol"}, ("hosts",), where)
    if not hosts:
        raise ValueError(f"{where}: needs [hosts.<name>] tables that give the routers' addresses")
    names = _strings(table["hosts"], f"{where}.hosts")
    if not 1 <= len(names) <= MAX_ROUTERS or len(set(names)) != len(names):
        raise ValueError(f"{where}.hosts: one host, or two different hosts (a mesh of two "
                         f"routers), got {list(names)}")
    for name in names:
        if name not in hosts:
            raise ValueError(f"{where}.hosts: {name!r} is not a [hosts] entry ({sorted(hosts)})")
    port = table.get("port", DEFAULT_ROUTER_PORT)
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"{where}.port: expected an integer in 1..65535, got {port!r}")
    protocol = table.get("protocol", "tls")
    if protocol not in ROUTER_PROTOCOLS:
        raise ValueError(f"{where}.protocol: must be one of {list(ROUTER_PROTOCOLS)}, got "
                         f"{protocol!r}")
    return RoutersSpec(names, port, protocol)


def load_stack(name_or_path: str | Path) -> StackSpec:
    """Read and check a stack file, by name (``configs/stack/<name>.toml``) or path.

    Raises
    ------
    ValueError
        Missing file, unknown or missing fields, duplicate ids, bad keys, not exactly one sim
        and one planner, an agent without ``--robot``; the message names the field and file.
    """
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = stack_dir() / f"{name_or_path}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in stack_dir().glob("*.toml"))
        raise ValueError(f"stack {str(name_or_path)!r}: no file {path} (known stacks: {known})")
    try:
        with open(path, "rb") as stream:
            document = tomllib.load(stream)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{path}: not valid TOML ({error})") from None
    source = str(path)
    allowed = {"name", "mission", "namespace", "description", "mission_settings", "sim",
               "planner", "agent", "process", "hosts", "routers"}
    document = dict(document)
    if "mission" in document and isinstance(document["mission"], dict):
        raise ValueError(f"{source}: mission: must be the adapter name (put its settings in "
                         "[mission_settings]), got a table")
    unknown = set(document) - allowed
    if unknown:
        raise ValueError(f"{source}: unknown top-level key(s) {sorted(unknown)}")
    for required in ("name", "mission", "process"):
        if required not in document:
            raise ValueError(f"{source}: {required}: missing")
    namespace = document.get("namespace", keys.DEFAULT_NAMESPACE)
    keys.validate_part(namespace, f"{source}: namespace")
    hosts = _parse_hosts(document, source)
    routers = _parse_routers(document, hosts, source)
    if not isinstance(document["process"], list):
        raise ValueError(f"{source}: process: expected [[process]] tables")
    processes = []
    seen: set[str] = set()
    for index, entry in enumerate(document["process"]):
        where = f"{source}: process[{index}]"
        _check_table(entry, {"id", "role", "command", "inputs", "outputs", "host"},
                     ("id", "role", "command", "inputs", "outputs"), where)
        process_id = entry["id"]
        keys.validate_part(process_id, f"{where}.id")
        if process_id in seen:
            raise ValueError(f"{where}.id: duplicate process id {process_id!r}")
        seen.add(process_id)
        if entry["role"] not in ROLES:
            raise ValueError(f"{where}.role: must be one of {list(ROLES)}, got {entry['role']!r}")
        command = _strings(entry["command"], f"{where}.command")
        if not command:
            raise ValueError(f"{where}.command: empty")
        robot = None
        if entry["role"] == "agent":
            if "--robot" not in command or command.index("--robot") + 1 >= len(command):
                raise ValueError(f"{where}.command: an agent needs --robot ID")
            robot = command[command.index("--robot") + 1]
            keys.validate_part(robot, f"{where}.command --robot")
        inputs = tuple(_check_key(key, namespace, f"{where}.inputs")
                       for key in _strings(entry["inputs"], f"{where}.inputs"))
        outputs = tuple(_check_key(key, namespace, f"{where}.outputs")
                        for key in _strings(entry["outputs"], f"{where}.outputs"))
        host = entry.get("host")
        if host is not None and not hosts:
            raise ValueError(f"{where}.host: {host!r}, but the stack declares no [hosts]")
        if hosts and host is None:
            raise ValueError(f"{where}.host: missing (the stack declares [hosts]; every process "
                             f"names the one it runs on: {sorted(hosts)})")
        if host is not None and (not isinstance(host, str) or host not in hosts):
            raise ValueError(f"{where}.host: {host!r} is not a [hosts] entry ({sorted(hosts)})")
        processes.append(ProcessSpec(process_id, entry["role"], command, inputs, outputs, robot,
                                     host))
    for role in ("sim", "planner"):
        count = sum(process.role == role for process in processes)
        if count != 1:
            raise ValueError(f"{source}: needs exactly one {role} process, has {count}")
    return StackSpec(
        name=str(document["name"]), mission=str(document["mission"]), namespace=namespace,
        path=path, processes=tuple(processes),
        mission_settings=dict(document.get("mission_settings", {})),
        sim_settings=dict(document.get("sim", {})),
        planner_settings=dict(document.get("planner", {})),
        agent_settings=dict(document.get("agent", {})),
        hosts=hosts, routers=routers,
    )
