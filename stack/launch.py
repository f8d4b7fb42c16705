"""Launch and supervise the stack as plain OS processes; the stack files they are declared in.

The stack files are read by :mod:`bus.stackfile` (one declaration of every process and the
keys it reads and writes); this module starts what they declare.

Processes
---------
Each process runs ``python -m <package> ... --stack <file>`` (``sim``, ``planner`` or
``agents``, from the stack file's ``pdmp`` sub-command; the sim with ``--setup <file>``, the
mission's :class:`bus.setup.SimSetup` written into the log directory) in a session of its own
(``start_new_session``) with ``PDMP_ZENOH_PEER_PORT`` set to a port of this launch (runs never
cross-talk; or ``PDMP_ZENOH_CONFIG`` with ``zenoh_config``, e.g. clients of a router) and
``PDMP_PARENT_PID`` set to the launcher's pid. A child watches its parent
(:class:`NodeRuntime`: ``prctl(PR_SET_PDEATHSIG, SIGTERM)`` on Linux plus a poll of
``getppid``), so a launcher killed with SIGKILL leaves no orphan. The launcher stops its children
with SIGTERM to their process groups, then SIGKILL after ``stop_timeout_s``, on a normal end,
on Ctrl-C, on SIGTERM and when a child crashes.

Several hosts (a stack file with ``[hosts]``, ``pdmp up STACK --host NAME --credentials DIR``):
the launcher starts only the processes placed on host ``NAME``, opens no router of its own
(``pdmp router`` runs them), and gives every child the client configuration of its process
from the credentials folder (``pdmp credentials``: every router's endpoint, user/password and
mutual TLS); it watches the bus as ``launcher`` and reports the mission as on one host.

With ``LaunchOptions.drivers`` (``pdmp up --drivers``, :mod:`stack.launch_drivers`) the sim is
started with an ``--endpoint`` per robot driven through a robot protocol and those agents with
``--driver px4|pioneer --connect URL``; an external agent is not started, its command is logged.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from bus import keys
from bus.reports import AgentDetail, MissionReport, PhysicsReport
from bus.runtime import ENV_PARENT_PID, NodeRuntime, open_bus, parse_speed
from bus.security import LAUNCHER_USER
from bus.stackfile import ROLES, ProcessSpec, StackSpec, load_stack, stack_dir

__all__ = [
    "ROLES",
    "ProcessSpec",
    "StackSpec",
    "stack_dir",
    "load_stack",
    "check_stack_settings",
    "open_bus",
    "NodeRuntime",
    "parse_speed",
    "LaunchOptions",
    "Launcher",
]

logger = logging.getLogger(__name__)

# The pdmp sub-command of each node process in a stack file -> the package run as ``python -m``.
NODE_MODULES: Final = {"sim-node": "sim", "planner-node": "planner", "agent": "agents"}


def check_stack_settings(stack: StackSpec) -> None:
    """Build every process's settings from the stack file before any process starts.

    A wrong type in ``[sim]``, ``[planner]``, ``[agent]`` or ``[mission_settings]`` used to
    start the processes and fail inside one of them, its reason only in that child's log.

    Raises
    ------
    ValueError
        Naming the stack file and the table.
    """
    from agents.main import agent_settings
    from planner.main import executive_settings
    from planner.missions import load_mission
    from sim.node import SimSettings

    checks = [("[sim]", lambda: SimSettings.from_table(stack.sim_settings)),
              ("[planner]", lambda: executive_settings(stack)),
              ("[mission_settings]", lambda: load_mission(stack.mission, stack.mission_settings))]
    for robot in stack.agent_robots:
        for driver in ("sim", "px4", "pioneer"):
            checks.append((f"[agent] of {robot}",
                           lambda robot=robot, driver=driver: agent_settings(
                               robot, "auto", stack.agent_settings, driver)))
    for table, build in checks:
        try:
            build()
        except (TypeError, ValueError, KeyError, AttributeError) as error:
            text = str(error)
            if text.startswith(str(stack.path)):
                text = text[len(str(stack.path)):].lstrip(": ")
            raise ValueError(f"{stack.path}: {table}: {text}") from None


# ---------------------------------------------------------------- the launcher


@dataclass(frozen=True)
class LaunchOptions:
    """How to launch a stack.

    Attributes
    ----------
    speed : float or None
        Real-time factor of the simulator; None for lockstep as fast as possible.
    record : Path or None
        MCAP file recording every message.
    viz : viz.VizConfig or None
        Rerun sinks of the processes.
    rerun_output : Path or None
        Merged ``.rrd`` written at the end (Rerun ``save`` mode).
    summary_png : Path or None
        PNG summary of the run written at the end (:mod:`stack.run_summary`): top and side
        view with the obstacles, planned and flown paths, and the phase bar.
    timeout_s : float
        Wall-time limit of the whole run [s].
    stop_timeout_s : float
        Wall time between SIGTERM and SIGKILL when stopping [s].
    log_dir : Path or None
        Folder of the processes' log files (a temporary one by default).
    extra_env : dict
        More environment for every child.
    peer_port : int or None
        Zenoh rendezvous port (a free one by default).
    zenoh_config : Path or None
        Zenoh configuration file for every process (e.g. client mode against a router,
        ``configs/zenoh/client.json5``); default: router-less loopback peers on ``peer_port``.
    drivers : stack.launch_drivers.DriverPlan or None
        Which robots are driven through a robot protocol (``pdmp up --drivers``), and whose
        agent is left to the user; None: the drivers of the stack file.
    secure : bool
        Without ``zenoh_config``: one authenticating, access-controlled loopback router in the
        launcher that every process reaches as a client with credentials made for this run
        (:mod:`bus.security`; ``pdmp up --insecure`` turns it off). False: router-less
        loopback peers on ``peer_port``, which any local process can join.
    host : str or None
        Several hosts: start only the processes placed on this ``[hosts]`` entry.
    credentials : Path or None
        Several hosts: the folder made by ``pdmp credentials`` (copied to this host).
    """

    speed: float | None = 1.0
    record: Path | None = None
    viz: Any = None
    rerun_output: Path | None = None
    summary_png: Path | None = None
    timeout_s: float = 600.0
    stop_timeout_s: float = 15.0  # a loaded machine flushing Rerun recordings took over 5 s
    log_dir: Path | None = None
    extra_env: dict[str, str] = field(default_factory=dict)
    peer_port: int | None = None
    zenoh_config: Path | None = None
    drivers: Any = None
    secure: bool = True
    host: str | None = None
    credentials: Path | None = None


def check_host_options(stack: StackSpec, options: LaunchOptions) -> None:
    """``--host`` and ``--credentials`` against the stack file (before anything starts).

    Raises
    ------
    ValueError
        A stack placed on hosts without both, either of them for a single-host stack, an unknown
        host, or ``--zenoh-config`` / ``--insecure`` together with hosts.
    """
    if not stack.multihost:
        if options.host is not None or options.credentials is not None:
            raise ValueError(f"--host/--credentials: stack {stack.name!r} declares no [hosts] "
                             "(it runs on one machine)")
        return
    if options.host is None or options.credentials is None:
        raise ValueError(f"stack {stack.name!r} places its processes on hosts "
                         f"{sorted(stack.hosts)}: give --host NAME and --credentials DIR "
                         "(made by pdmp credentials)")
    stack.processes_on(options.host)  # raises naming the hosts
    if options.zenoh_config is not None or not options.secure:
        raise ValueError("--zenoh-config/--insecure: a stack on several hosts goes through its "
                         "routers with the credentials of --credentials")



def _plan_methods(mission: MissionReport | None) -> list[str] | None:
    """How each part of the final plan was made (``learned``, ``search``, ``reversed``,
    ``online``), where the mission's plan says (aerial transport: one per obstacle segment)."""
    info = mission.plan_info if mission is not None else None
    segments = info.get("segments") if isinstance(info, dict) else None
    if not isinstance(segments, list):
        return None
    return [str(segment.get("method", "")) for segment in segments if isinstance(segment, dict)]

class Launcher:
    """Start a stack's processes, watch the bus, stop everything, and summarize.

    Parameters
    ----------
    stack : StackSpec
    options : LaunchOptions
    """

    def __init__(self, stack: StackSpec, options: LaunchOptions | None = None) -> None:
        from bus.session import free_loopback_port

        self.stack = stack
        self.options = options if options is not None else LaunchOptions()
        check_host_options(stack, self.options)
        self.peer_port = self.options.peer_port or free_loopback_port()
        self.log_dir = Path(self.options.log_dir) if self.options.log_dir else Path(
            tempfile.mkdtemp(prefix=f"pdmp-{stack.name}-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.processes: dict[str, subprocess.Popen] = {}
        self.exit_codes: dict[str, int | None] = {}
        self.crashed: list[str] = []
        self._bus = None
        self._recorder = None
        self._collector = None
        self._lock = threading.Lock()
        self._setup_file: Path | None = None
        self._undeclared_keys: set[str] = set()
        self.credentials: Any = None  # bus.security.RunCredentials of a secured run
        self._router: Any = None
        self._stand_in_for: tuple[str, ...] = ()
        self._mission: MissionReport | None = None
        self._mission_state: str | None = None
        self._physics: PhysicsReport | None = None
        self._physics_final = threading.Event()
        self._mission_done = threading.Event()
        self._phases: list[dict[str, Any]] = []
        self._agent_details: dict[str, AgentDetail] = {}
        self._agent_status: dict[str, str] = {}
        self.malformed_reports = 0
        """Mission, physics and heartbeat reports refused by :mod:`bus.reports` (logged)."""
        self._agent_events: list[dict[str, Any]] = []
        self._planner_stamps: list[float] = []
        self._stopped = False
        self._wall_start = time.monotonic()

    # ------------------------------------------------------------ environment
    @property
    def secured(self) -> bool:
        """Whether this run goes through an authenticating router: its own (see ``secure``), or
        the routers of a stack on several hosts."""
        return self.options.secure and self.options.zenoh_config is None

    @property
    def multihost(self) -> bool:
        """Whether this launcher runs one host's share of a stack placed on several hosts."""
        return self.stack.multihost

    def local_processes(self) -> list[ProcessSpec]:
        """The processes this launcher starts (those of ``--host`` on several hosts)."""
        if self.multihost:
            return self.stack.processes_on(str(self.options.host))
        return list(self.stack.processes)

    def _make_credentials(self) -> Any:
        """The run's credentials (made once; the router starts in :meth:`start`), or those of
        ``--credentials`` on several hosts."""
        if self.credentials is None and self.multihost:
            from bus.security import RunCredentials

            # the whole run's folder or this host's share: only this host's users are needed
            self.credentials = RunCredentials.load_for_host(
                Path(str(self.options.credentials)), self.stack, str(self.options.host))
        if self.credentials is None:
            from bus.security import RunCredentials

            self.credentials = RunCredentials.make(
                [process.id for process in self.stack.processes], self.log_dir / "zenoh",
                f"tcp/127.0.0.1:{self.peer_port}")
        return self.credentials

    def child_environment(self, process_id: str | None = None) -> dict[str, str]:
        """The environment every child gets."""
        from bus.session import ENV_CONFIG, ENV_CONNECT, ENV_LISTEN, ENV_MODE, ENV_PEER_PORT

        env = dict(os.environ)
        for variable in (ENV_CONFIG, ENV_CONNECT, ENV_LISTEN, ENV_MODE):
            env.pop(variable, None)  # this launch's own loopback peers only
        if self.secured and process_id is not None:
            env.pop(ENV_PEER_PORT, None)
            env[ENV_CONFIG] = str(self._make_credentials().client_file(process_id))
        else:
            env[ENV_PEER_PORT] = str(self.peer_port)
        if self.options.zenoh_config is not None:
            env[ENV_CONFIG] = str(Path(self.options.zenoh_config).resolve())
        env[ENV_PARENT_PID] = str(os.getpid())
        env["PYTHONUNBUFFERED"] = "1"
        # One BLAS thread per process: several processes share few cores.
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        env.setdefault("OMP_NUM_THREADS", "1")
        env.setdefault("MKL_NUM_THREADS", "1")
        if self.options.viz is not None:
            env.update(self.options.viz.to_environ())
        env.update(self.options.extra_env)
        return env

    @property
    def setup_file(self) -> Path:
        """The mission's sim set-up as JSON (the sim's ``--setup``), written once per launch."""
        if self._setup_file is None:
            from pdmp import write_text_atomically
            from planner.missions import load_mission

            setup = load_mission(self.stack.mission, self.stack.mission_settings).sim_setup()
            path = self.log_dir / "sim-setup.json"
            write_text_atomically(path, setup.to_json() + "\n")
            self._setup_file = path
        return self._setup_file

    def command(self, process: ProcessSpec) -> list[str]:
        """The full command line of a process."""
        arguments = self.stack.command_line(process)
        if process.role == "sim":
            speed = self.options.speed
            arguments += ["--speed", "max" if speed is None else repr(float(speed))]
        plan = self.options.drivers
        if plan is not None and process.role == "sim":
            arguments += plan.sim_arguments()
        elif plan is not None and process.role == "agent" and process.robot:
            arguments = plan.agent_arguments(process.robot, arguments)
        module = NODE_MODULES.get(arguments[0])
        if module is None:
            return [sys.executable, "-m", "stack", *arguments]
        if process.role == "sim":
            arguments += ["--setup", str(self.setup_file)]
        return [sys.executable, "-m", module, *arguments[1:]]

    def external_agents(self) -> dict[str, str]:
        """Robot -> the shell command of each agent left to the user (``--external-agent``)."""
        plan = self.options.drivers
        if plan is None:
            return {}
        zenoh = "" if self.options.zenoh_config is not None else f"tcp/127.0.0.1:{self.peer_port}"
        commands = {}
        for process in self.stack.by_role("agent"):
            if process.robot in plan.external:
                command = plan.agent_command(process.robot, self.stack.command_line(process),
                                             zenoh)
                if self.options.zenoh_config is not None:
                    command = (f"PDMP_ZENOH_CONFIG={Path(self.options.zenoh_config).resolve()} "
                               f"{command}")
                elif self.secured:  # its own credentials: the router knows no one else
                    command = (f"PDMP_ZENOH_CONFIG="
                               f"{self._make_credentials().client_file(process.id)} {command}")
                commands[process.robot] = command
        return commands

    # ------------------------------------------------------------ processes
    def start_process(self, process_id: str) -> subprocess.Popen:
        """Start (or restart) one process of the stack."""
        process = self.stack.process(process_id)
        log = open(self.log_dir / f"{process_id}.log", "ab")  # closed with the child
        child = subprocess.Popen(
            self.command(process), env=self.child_environment(process_id), stdout=log,
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True,
        )
        log.close()
        with self._lock:
            self.processes[process_id] = child
            self.exit_codes[process_id] = None
        logger.info("started %s (pid %d)", process_id, child.pid)
        return child

    def signal_process(self, process_id: str, signum: int = signal.SIGKILL) -> None:
        """Send a signal to a process's whole group (e.g. to kill the planner in a test)."""
        child = self.processes[process_id]
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(child.pid, signum)

    def wait_process(self, process_id: str, timeout_s: float) -> int | None:
        """Wait for a process to exit; its exit code, or None on timeout."""
        try:
            code = self.processes[process_id].wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None
        with self._lock:
            self.exit_codes[process_id] = code
        return code

    @property
    def bus(self) -> Any:
        """The launcher's own bus (monitor and recorder), once started."""
        return self._bus

    def _start_router(self, only: Sequence[str] | None) -> None:
        """Open the run's router: authentication and access control from the stack file; the
        launcher may publish the outputs of the processes it does not start (``only``)."""
        import zenoh

        from bus.security import access_control, router_config_dict

        credentials = self._make_credentials()
        self._stand_in_for = tuple(process.id for process in self.stack.processes
                                   if only is not None and process.id not in only)
        acl = access_control(self.stack, self._stand_in_for)
        config = zenoh.Config.from_json5(json.dumps(router_config_dict(credentials, acl)))
        try:
            self._router = zenoh.open(config)
        except zenoh.ZError as error:
            raise RuntimeError(f"cannot open the run's Zenoh router on {credentials.endpoint}: "
                               f"{error}") from None
        logger.info("router on %s: %d users, access control from %s", credentials.endpoint,
                    len(credentials.passwords), self.stack.path)

    def start(self, only: Sequence[str] | None = None) -> None:
        """Check the stack's settings, open the monitor (and recorder) bus, then start every
        process (or ``only`` these)."""
        from bus.recording import Recorder
        from bus.session import session_config

        check_stack_settings(self.stack)  # before any process: a bad value fails here, named

        self._wall_start = time.monotonic()
        if self.options.zenoh_config is not None:
            self._bus = open_bus(session_config(self.options.zenoh_config, environ={}))
        elif self.multihost:
            local = [process.id for process in self.local_processes()]
            only = local if only is None else [name for name in only if name in local]
            self._bus = open_bus(session_config(
                self._make_credentials().client_file(LAUNCHER_USER), environ={}))
            logger.info("host %s: %s through %s", self.options.host, only,
                        self.credentials.connect)
        elif self.secured:
            self._start_router(only)
            self._bus = open_bus(session_config(
                self.credentials.client_file(LAUNCHER_USER), environ={}))
        else:
            self._bus = open_bus(session_config(peer_port=self.peer_port, environ={}))
        if self.options.record is not None:
            Path(self.options.record).parent.mkdir(parents=True, exist_ok=True)
            self._recorder = Recorder(self.options.record, self._bus,
                                      keys.everything(self.stack.namespace))
        if self.options.summary_png is not None:
            from stack.run_summary import RunCollector

            self._collector = RunCollector(self.stack.name)
            self._collector.subscribe(self._bus, self.stack.namespace)
        self._subscribe(self._bus)
        external = self.external_agents()
        for process in self.stack.processes:
            if only is None and process.robot in external:
                logger.warning("not starting %s; run it yourself: %s", process.id,
                               external[process.robot])
            elif only is None or process.id in only:
                self.start_process(process.id)

    def _install_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return

        def on_signal(signum: int, _frame: object) -> None:
            raise KeyboardInterrupt(signal.Signals(signum).name)

        signal.signal(signal.SIGTERM, on_signal)

    def stop(self) -> None:
        """SIGTERM every process group, SIGKILL what is left after ``stop_timeout_s``
        (idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        for child in self.processes.values():
            if child.poll() is None:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(child.pid, signal.SIGTERM)
        deadline = time.monotonic() + self.options.stop_timeout_s
        for process_id, child in self.processes.items():
            try:
                code = child.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                logger.warning("%s did not stop; killing it", process_id)
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(child.pid, signal.SIGKILL)
                code = child.wait()
            with self._lock:
                if self.exit_codes.get(process_id) is None:
                    self.exit_codes[process_id] = code
        for child in self.processes.values():
            # Anything the child left in its group (it should leave nothing).
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(child.pid, signal.SIGKILL)
        if self._recorder is not None:
            self._recorder.close()
        if self._bus is not None:
            self._bus.close()
        if self._router is not None:
            self._router.close()
            self._router = None

    # ------------------------------------------------------------ monitoring
    def _subscribe(self, bus: Any) -> None:
        from bus import schema

        namespace = self.stack.namespace

        def refused(error: schema.MessageError) -> None:
            logger.warning("malformed report: %s", error)
            with self._lock:
                self.malformed_reports += 1

        def on_mission(message: schema.MissionStatus) -> None:
            try:
                report = MissionReport.from_dict(message.summary, "mission status summary")
            except schema.MessageError as error:
                refused(error)  # the state still counts; the last good report is kept
                report = None
            with self._lock:
                if report is not None:
                    self._mission = report
                self._mission_state = message.state
            if message.state in ("succeeded", "failed", "aborted", "unsafe"):
                self._mission_done.set()

        def on_physics(message: schema.PhysicsStatus) -> None:
            # typed on decode: a malformed report never gets here (the bus counts it dropped)
            with self._lock:
                self._physics = message.report
            if message.state != "running":
                self._physics_final.set()

        def on_phase(message: schema.Phase) -> None:
            with self._lock:
                self._phases.append({"stamp": message.stamp, "phase": message.phase,
                                     "index": message.index, "sequence": list(message.sequence)})

        def on_agent(message: schema.Heartbeat) -> None:
            try:
                detail = AgentDetail.from_json(message.detail,
                                               f"heartbeat detail of {message.node}")
            except schema.MessageError as error:
                refused(error)
                detail = AgentDetail(extra={"text": message.detail})
            with self._lock:
                previous = self._agent_status.get(message.node)
                self._agent_details[message.node] = detail
                self._agent_status[message.node] = message.status
                if message.status != previous:
                    self._agent_events.append({"robot": message.node, "status": message.status,
                                               "stamp": message.stamp,
                                               "reason": detail.reason or None})

        def on_planner(message: schema.Heartbeat) -> None:
            with self._lock:
                if message.status != "stopping":
                    self._planner_stamps.append(message.stamp)
                    del self._planner_stamps[:-2]

        bus.subscribe(keys.mission_status(self.stack.mission_id, namespace), on_mission,
                      schema.MissionStatus)
        bus.subscribe(keys.physics(namespace), on_physics, schema.PhysicsStatus)
        bus.subscribe(keys.planner_phase(self.stack.planner_id, namespace), on_phase,
                      schema.Phase)
        bus.subscribe(keys.wildcard("robot", "heartbeat", namespace), on_agent, schema.Heartbeat)
        bus.subscribe(keys.planner_heartbeat(self.stack.planner_id, namespace), on_planner,
                      schema.Heartbeat)

        # Every key seen on the bus, against the outputs the stack file declares: a node that
        # writes an undeclared key shows up in the report's ``undeclared_keys``.
        from bus.node import key_includes

        declared = [tuple(expression.split("/")) for process in self.stack.processes
                    for expression in self.stack.declared(process)[1]]
        seen: set[str] = set()

        def on_any(key: str, _payload: bytes, _time_ns: int) -> None:
            if key in seen:
                return
            seen.add(key)
            if not any(key_includes(output, key.split("/")) for output in declared):
                with self._lock:
                    self._undeclared_keys.add(key)

        bus.tap(keys.everything(namespace), on_any)

    @property
    def agent_events(self) -> list[dict[str, Any]]:
        """Status changes of the agents seen so far (robot, status, stamp, reason)."""
        with self._lock:
            return list(self._agent_events)

    @property
    def last_planner_stamp(self) -> float | None:
        """Stamp of the newest planner heartbeat seen."""
        with self._lock:
            return self._planner_stamps[-1] if self._planner_stamps else None

    def _crashed_process(self, ignore: Sequence[str] = ()) -> str | None:
        for process_id, child in self.processes.items():
            code = child.poll()
            if code is not None and process_id not in ignore:
                with self._lock:
                    self.exit_codes[process_id] = code
                if process_id == self.stack.by_role("sim")[0].id and code == 0:
                    continue  # the sim ends by itself at the mission's end
                return process_id
        return None

    def wait(self, ignore_exits: Sequence[str] = ()) -> str:
        """Block until the mission ends, a process crashes or the timeout passes.

        Returns
        -------
        str
            ``"finished"``, ``"crashed:<id>"`` or ``"timeout"``.
        """
        deadline = self._wall_start + self.options.timeout_s
        while time.monotonic() < deadline:
            if self._physics_final.wait(0.1):
                return "finished"
            crashed = self._crashed_process(ignore_exits)
            if crashed is not None:
                self.crashed.append(crashed)
                return f"crashed:{crashed}"
        return "timeout"

    def summary(self, outcome: str) -> dict[str, Any]:
        """The run's report (JSON-able)."""
        with self._lock:
            mission, physics = self._mission, self._physics
            phases = list(self._phases)
            agents = dict(self._agent_details)
            state = self._mission_state
            malformed = self.malformed_reports
        reached, sequence = [], list(mission.sequence) if mission is not None else []
        for item in phases:
            entry = {"phase": item["phase"], "index": item["index"], "stamp": item["stamp"]}
            if not reached or (reached[-1]["index"], reached[-1]["phase"]) != (item["index"],
                                                                               item["phase"]):
                reached.append(entry)
        tracking = {robot: detail.max_tracking_error_m for robot, detail in agents.items()
                    if robot in self.stack.agent_robots}
        drivers = {robot: detail.driver for robot, detail in agents.items()
                   if detail.driver is not None}
        driver_events = {robot: dict(driver.events) for robot, driver in drivers.items()
                         if robot in self.stack.agent_robots}
        clean = all(code == 0 for code in self.exit_codes.values())
        evaluation = mission.evaluation if mission is not None else {}
        # success needs the flown motion to pass the scenario's evaluation, not only the phases
        # to finish (a tracks run left its lane by 1.55 m and was called a success)
        evaluated = mission is None or mission.evaluation_passed
        collision_free = physics is not None and physics.collision_free
        success = (outcome == "finished" and state == "succeeded"
                   and collision_free and clean and evaluated)
        failure = None
        if not success:
            if outcome != "finished":
                failure = outcome
            elif state != "succeeded":
                failure = f"mission {state}: {mission.reason if mission is not None else None}"
            elif not collision_free:
                pairs = sorted(physics.contact_pairs) if physics is not None else []
                failure = f"collision: {pairs}"
            elif not evaluated:
                failure = f"evaluation failed: {evaluation}"
            else:
                failure = f"unclean exits: {self.exit_codes}"
        wall = time.monotonic() - self._wall_start
        m, p = mission, physics
        return {
            "stack": self.stack.name,
            "success": success,
            "failure": failure,
            "mission_state": state,
            "phases": [item["phase"] for item in reached],
            "phase_sequence": sequence,
            "phase_changes": reached,
            "replans": m.replans if m is not None else None,
            "resumed": m.resumed if m is not None else None,
            "recoveries": m.recoveries if m is not None else None,
            "fallbacks": m.fallbacks if m is not None else None,
            "plan_methods": _plan_methods(m),
            "goal_error_m": m.goal_error_m if m is not None else None,
            "evaluation": dict(m.evaluation) if m is not None and m.evaluation else None,
            "payloads": ({name: payload.to_dict() for name, payload in p.payloads.items()}
                         if p is not None else None),
            "cloth": ({name: cloth.to_dict() for name, cloth in p.cloth.items()}
                      if p is not None else None),
            "min_clearance_m": p.min_clearance_m if p is not None else None,
            "min_clearance_pair": p.min_clearance_pair if p is not None else None,
            "collision_free": p.collision_free if p is not None else None,
            "contacts": p.contacts if p is not None else None,
            "sim_time_s": p.sim_time_s if p is not None else None,
            "wall_time_s": wall,
            "sim_wall_time_s": p.wall_time_s if p is not None else None,
            "real_time_factor": p.real_time_factor if p is not None else None,
            "lockstep": p.lockstep if p is not None else None,
            "max_tracking_error_m": tracking,
            "world_tracking_error_m": (dict(m.tracking_error_m) if m is not None
                                       and m.tracking_error_m else None),
            "absences": dict(p.absences) if p is not None else None,
            "watchdog_holds": dict(p.watchdog_holds) if p is not None else None,
            "malformed_reports": malformed,
            "exit_codes": dict(self.exit_codes),
            "undeclared_keys": sorted(self._undeclared_keys),
            "secured": self.secured,
            "host": self.options.host,
            "processes": sorted(self.processes),
            "routers": self.stack.router_endpoints,
            "log_dir": str(self.log_dir),
            "record": None if self.options.record is None else str(self.options.record),
            "drivers": (self.options.drivers.report()["drivers"] if self.options.drivers
                        else {robot: "sim" for robot in self.stack.agent_robots}),
            "endpoints": (self.options.drivers.report()["endpoints"] if self.options.drivers
                          else {}),
            "endpoint_status": dict(p.endpoints) if p is not None else {},
            "external_agents": self.external_agents(),
            "driver_events": driver_events,
            "driver_finished": {robot: driver.finished for robot, driver in drivers.items()},
        }

    def finish(self, outcome: str) -> None:
        """Stop the run: after a finished mission first let the simulator exit by itself (it
        ends after its final report; a SIGTERM while Python finalizes would kill it)."""
        sim = self.stack.by_role("sim")[0].id
        if outcome == "finished" and sim in self.processes:
            timeout = self.options.stop_timeout_s
            plan = self.options.drivers
            if plan is not None and plan.uses_endpoints:
                # The sim runs on after its report until the robots have landed or disconnected.
                timeout += plan.release_timeout_s / (self.options.speed or 1.0)
            self.wait_process(sim, timeout)
        self.stop()

    def run(self) -> dict[str, Any]:
        """Start, wait for the end, stop everything, merge the Rerun parts; the summary."""
        outcome = "aborted"
        self._install_signal_handlers()  # SIGTERM stops the run like Ctrl-C
        try:
            self.start()
            outcome = self.wait()
        except KeyboardInterrupt:
            outcome = "interrupted"
        finally:
            try:
                self.finish(outcome)
            except KeyboardInterrupt:  # a second Ctrl-C: stop without waiting
                self.stop()
        report = self.summary(outcome)
        if self._recorder is not None and self._recorder.failure is not None:
            report["record_error"] = self._recorder.failure
        report["rerun"] = self._merge_rerun()
        report["summary_png"] = self._write_summary()
        return report

    def _write_summary(self) -> str | None:
        if self._collector is None or self.options.summary_png is None:
            return None
        from stack.run_summary import lanes_for_stack, write_summary_png

        data = self._collector.data()
        data.lanes = lanes_for_stack(self.stack)
        try:
            return write_summary_png(data, self.options.summary_png)["path"]
        except Exception:  # a drawing problem must not lose the run's report
            logger.warning("summary: could not write %s", self.options.summary_png,
                           exc_info=True)
            return None

    def _merge_rerun(self) -> str | None:
        viz, output = self.options.viz, self.options.rerun_output
        if viz is None or viz.mode != "save" or output is None:
            return None
        from viz import merge_parts

        try:
            return str(merge_parts(viz.save_dir, output))
        except RuntimeError as error:
            logger.warning("rerun: %s", error)
            return None
