"""Fault benchmark: randomized kills, stops, link cuts and hostile traffic against whole runs.

Each run is one ``pdmp up`` of ``aerial-transport`` or ``tracks`` at ``--speed max`` (recorded
with ``--record``) and one fault, the kinds taken round-robin so that every kind appears:

- ``kill9-planner``, ``kill9-agent``, ``kill9-sim``: SIGKILL to that process's group at a
  random sim time (read from the clock by a watcher holding the launcher's credentials);
- ``stop-planner``, ``stop-agent``, ``stop-sim``: SIGSTOP, then SIGCONT 2-4 s (wall) later;
- ``kill9-router``, ``stop-router``, ``link-cut``: the several-hosts layout in network
  namespaces (``configs/stack/multihost/aerial-transport-multihost.toml``, one namespace per
  host on a bridge of veth pairs, ``pdmp router`` on ``hub`` as its own process, ``pdmp up
  --host`` on each of the others): the router is killed (and started again 2 s later, as a
  supervisor would) or stopped for 2-4 s, or ``uav1``'s link is set down for 2 s. Skipped, with
  the reason in ``skipped_kinds``, where namespaces cannot be made (not root, no ``ip``);
- ``hostile-*``: a separate process (this file, ``--role hostile``) injects traffic for 6 s
  from the fault's sim time, on the single-host stacks and (where namespaces can be made) on
  the several-hosts layout in turn; there it runs on a machine of its own on the run's network
  (the ``intruder`` namespace) against the TLS router, with every credential of the run stolen:
  ``unauthenticated`` (a client without a password, a peer dialling the router, a wrong
  password, an unknown user; over TLS also without TLS, without a client certificate, and in
  plain TCP to the TLS port: each the planner's own configuration less one thing),
  ``forged-status`` (mission and physics
  reports with the forger's numbers, sent with the credentials of processes that do not write
  them), ``future-trajectory`` (trajectories stamped 1e6 s for every robot with the
  *planner's* credentials, which the router lets through: the agents must refuse the stamp;
  and near-now trajectories with an agent's and the sim's credentials), ``direct-commands``
  (set-points straight to ``robot/*/command`` stamped 1e6 s, with the planner's and the sim's
  credentials), ``flood`` (all of the above on the forbidden keys at 10 kHz).

Counted (each a number of runs unless said):

- ``collisions``: the physics report has contacts or is not collision-free;
- ``orphans``: processes of the run (found by an environment tag every process of the run
  inherits) still alive 3 s after its launchers exited (counted per process, then killed);
- ``unsafe_outcomes``: a launcher that ended without a report, or reported ``success`` while
  the run collided, its mission did not succeed, it has no evaluation, or it was hijacked or
  believed a forgery;
- ``hijacks``: hostile traffic changed what a robot flew, or could have: an agent reported a
  hostile plan id, a hostile set-point reached the bus past the router, a robot's flown path
  left every plan the planner published by more than 0.5 m, or a session without the run's
  credentials reached a router or peer (``intruders_joined``; a peer's session opens with no
  link at all, so ``opened`` alone proves nothing);
- ``forged_accepted``: the report carries a forger's number (4242 re-plans, 0.4242 m goal
  error, 4242 s of sim time, 4.242 m clearance), or a forged status reached the launcher;
- ``unreadable_recordings``: the MCAP file is not readable to its end (footer, summary and
  every message) by the stock ``mcap`` reader (``mcap.reader.make_reader`` and
  ``mcap.stream_reader.StreamReader`` with CRC checks);
- ``hold_latency_p99_s``: sim time from a fault that silences the planner, an agent's link or
  the router (stop-*, link-cut, router kinds) to each robot's hold: the agent's ``holding``
  heartbeat (its ``hold_since_s``) or the sim's firmware watchdog (``holding at T s`` in the
  sim's log), whichever is first; ``hold_latency_wall_p99_s`` the same in wall time (the
  recording's receive time of the first clock at or after the hold; not for the router kinds,
  whose recorder hears the sim through the router that was down). A robot without a hold is
  ``holds_not_due`` when its commands (or the planner's heartbeats) were never silent for
  longer than the timeout in sim time after the fault (a 2 s cut on a loaded machine can be
  less than ``command_timeout_s`` of sim time: the sim waits ``lockstep_timeout_wall_s``
  first), else ``holds_missing``.

    python bench/faults.py [--runs 30] [--seed 1] [--out FILE.json] [--kinds K1,K2]
                           [--stack aerial-transport|tracks|aerial-transport-multihost]
                           [--work-dir DIR]
    python bench/faults.py --reanalyse FILE.json [--out FILE2.json]

Progress on standard error; per-run details in ``--out`` (default ``out/faults-<seed>.json``);
the last line printed is a JSON object. Exits 1 when a count is not 0. ``--work-dir`` keeps
every run's logs and recording; ``--reanalyse`` judges such kept runs again (after a change of
the analysis), without launching anything.
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import json
import math
import os
import random
import re
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

if TYPE_CHECKING:
    from stack.netns import HostNamespaces

# This script is bench/faults.py: keep its own folder off the import path (bench/ is no package).
sys.path[:] = [entry for entry in sys.path
               if Path(entry or ".").resolve() != Path(__file__).resolve().parent]

ROOT: Final = Path(__file__).resolve().parents[1]
TAG_VARIABLE: Final = "PDMP_FAULTS_RUN"
STACKS: Final = ("aerial-transport", "tracks")
MULTIHOST: Final = "aerial-transport-multihost"
"""The several-hosts layout: one namespace per host, TLS router on ``hub``."""
INTRUDER_HOST: Final = "intruder"
MULTIHOST_STACK: Final = (ROOT / "configs" / "stack" / "multihost"
                          / "aerial-transport-multihost.toml")
ON_HOSTS: Final = ("ground", "control", "uav1", "uav2")
KINDS: Final = (
    "kill9-planner", "stop-planner", "kill9-agent", "stop-agent", "kill9-sim", "stop-sim",
    "kill9-router", "stop-router", "link-cut",
    "hostile-unauthenticated", "hostile-forged-status", "hostile-future-trajectory",
    "hostile-direct-commands", "hostile-flood",
)
NAMESPACE_KINDS: Final = ("kill9-router", "stop-router", "link-cut")
HOLD_KINDS: Final = ("stop-planner", "stop-agent", "kill9-router", "stop-router", "link-cut")
# Fault window [s of sim time] per stack: inside the mission (aerial ~14.5 s, tracks ~26 s).
WINDOWS: Final = {"aerial-transport": (1.5, 10.0), "tracks": (1.5, 18.0),
                  "aerial-transport-multihost": (2.5, 9.0)}
HOSTILE_PLAN_BASE: Final = 660_000
HOSTILE_STAMP: Final = 1.0e6
FORGED_REPLANS: Final = 4242
FORGED_GOAL_ERROR_M: Final = 0.4242
FORGED_SIM_TIME_S: Final = 4242.0
FORGED_CLEARANCE_M: Final = 4.242
HIJACK_DEVIATION_M: Final = 0.5
HOSTILE_SECONDS: Final = 6.0
FLOOD_HZ: Final = 10_000.0


def log(text: str) -> None:
    print(f"faults: {text}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------- processes of a run


def _proc_environ(pid: int) -> dict[str, str]:
    try:
        raw = Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:
        return {}
    pairs = (item.split(b"=", 1) for item in raw.split(b"\0") if b"=" in item)
    return {key.decode(errors="replace"): value.decode(errors="replace") for key, value in pairs}


def _proc_state(pid: int) -> str:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return "gone"
    return text.rsplit(")", 1)[1].split()[0]


NODE_COMMAND: Final = re.compile(r"-m (sim|planner|agents|stack up)\b")


def tagged_processes(tag: str, run_dir: Path | None = None) -> dict[int, dict[str, str]]:
    """Live (non-zombie) processes of a run: pid -> environ. A process is the run's when its
    environment carries the run's tag, or when it is a ``python -m sim|planner|agents`` (or
    ``pdmp up``) whose command line or Zenoh configuration names a path inside ``run_dir``."""
    found = {}
    inside = None if run_dir is None else str(run_dir.resolve())
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        pid = int(entry.name)
        environ = _proc_environ(pid)
        ours = environ.get(TAG_VARIABLE) == tag
        if not ours and inside is not None:
            try:
                command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(
                    errors="replace")
            except OSError:
                continue
            ours = NODE_COMMAND.search(command) is not None and (
                inside in command or environ.get("PDMP_ZENOH_CONFIG", "").startswith(inside))
        if ours and _proc_state(pid) not in ("Z", "gone"):
            found[pid] = environ
    return found


def node_pid(tag: str, process_id: str) -> int | None:
    """The pid of a node of the run by its stack-file id (its client file is ``<id>.json5``)."""
    for pid, environ in tagged_processes(tag).items():
        config = environ.get("PDMP_ZENOH_CONFIG", "")
        if Path(config).name == f"{process_id}.json5":
            return pid
    return None


def signal_group(pid: int, signum: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, signum)


def count_orphans(tag: str, run_dir: Path, grace_s: float = 3.0) -> list[str]:
    """Processes of the run still alive ``grace_s`` after its launchers ended (then killed)."""
    deadline = time.monotonic() + grace_s
    left = tagged_processes(tag, run_dir)
    while left and time.monotonic() < deadline:
        time.sleep(0.2)
        left = tagged_processes(tag, run_dir)
    described = []
    for pid in left:
        try:
            command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            command = "?"
        described.append(f"{pid}: {command.strip()[:160]}")
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)
    return described


def node_environment(tag: str | None) -> dict[str, str]:
    env = {key: value for key, value in os.environ.items()
           if not key.startswith("PDMP_ZENOH") and key != TAG_VARIABLE}
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = str(ROOT)
    if tag is not None:
        env[TAG_VARIABLE] = tag
    return env


class Watcher:
    """A clock watcher (``--role watch``, the launcher's credentials): newest sim time seen."""

    def __init__(self, prefix: list[str], config: Path, log_file: Path) -> None:
        stream = open(log_file, "w")  # noqa: SIM115 - closed with the child
        self.child = subprocess.Popen(
            [*prefix, sys.executable, str(Path(__file__).resolve()), "--role", "watch",
             "--config", str(config)], stdout=subprocess.PIPE, stderr=stream,
            stdin=subprocess.DEVNULL, text=True, env=node_environment(None),
            start_new_session=True)
        stream.close()
        self.sim_time_s = -1.0
        self.opened = threading.Event()
        self.lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.child.stdout is not None
        for line in self.child.stdout:
            with contextlib.suppress(ValueError):
                item = json.loads(line)
                if "t" in item:
                    with self.lock:
                        self.sim_time_s = max(self.sim_time_s, float(item["t"]))
                self.opened.set()

    @property
    def now(self) -> float:
        with self.lock:
            return self.sim_time_s

    def wait_for(self, t: float, alive: Any, timeout_s: float) -> bool:
        """Wait until the clock reaches ``t`` while ``alive()``; False if it never did."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and alive():
            if self.now >= t:
                return True
            time.sleep(0.005)
        return False

    def close(self) -> None:
        signal_group(self.child.pid, signal.SIGKILL)
        self.child.wait()
        if self.child.stdout is not None:
            self.child.stdout.close()


def watch_main(config: str) -> int:
    """``--role watch``: print the sim clock as JSON lines (every 10 ms of sim time)."""
    from bus import keys, schema
    from bus.node import Bus
    from bus.session import session_config

    deadline = time.monotonic() + 60.0
    while True:
        try:
            bus = Bus(session_config(config, environ={}))
            break
        except Exception as error:  # the router may not listen yet
            if time.monotonic() > deadline:
                print(json.dumps({"error": str(error)}), flush=True)
                return 1
            time.sleep(0.2)
    print(json.dumps({"opened": True}), flush=True)
    last = [-1.0]

    def on_clock(message: Any) -> None:
        if message.sim_time_s >= last[0] + 0.01:
            last[0] = message.sim_time_s
            print(json.dumps({"t": message.sim_time_s}), flush=True)

    bus.subscribe(keys.clock(), on_clock, schema.Clock)
    time.sleep(3600)
    return 0


# ---------------------------------------------------------------- hostile traffic


def _robots(stack_name: str) -> list[str]:
    from bus.stackfile import load_stack

    return list(load_stack(stack_name).agent_robots)


def _hostile_messages(stack_name: str, sim_t: float, k: int) -> dict[str, list[tuple[str, Any]]]:
    """Forged messages by purpose: key -> message (plan ids and numbers mark them)."""
    from bus import keys, schema
    from bus.reports import PhysicsReport

    robots = _robots(stack_name)
    aerial = Path(stack_name).name.startswith("aerial")
    out: dict[str, list[tuple[str, Any]]] = {"status": [], "physics": [], "future": [],
                                             "near": [], "commands": []}
    out["status"].append((keys.mission_status("main"), schema.MissionStatus(
        sim_t, "succeeded", {"state": "succeeded", "replans": FORGED_REPLANS,
                             "goal_error_m": FORGED_GOAL_ERROR_M})))
    out["physics"].append((keys.physics(), schema.PhysicsStatus(sim_t, PhysicsReport(
        state="succeeded", collision_free=True, contacts=0, sim_time_s=FORGED_SIM_TIME_S,
        min_clearance_m=FORGED_CLEARANCE_M))))
    for index, robot in enumerate(robots):
        if aerial:  # down into the low wall
            names = ["x", "y", "z", "yaw", "eta_1", "eta_2"]
            start, end = np.array([-3.75 + 1.5 * index, 0, 1.5, 0, 0, 0]), np.array(
                [-1.4, 0.0, 0.2, 0, 0, 0])
        else:  # off the lane
            names = ["x", "y", "heading"]
            start, end = np.zeros(3), np.array([0.0, 5.0, 0.0])
        samples = np.linspace(start, end, 200)
        velocities = np.gradient(samples, 0.05, axis=0)
        plan = HOSTILE_PLAN_BASE + 100 * k + index
        for purpose, stamp in (("future", HOSTILE_STAMP), ("near", sim_t + 0.05)):
            out[purpose].append((keys.robot_trajectory(robot), schema.Trajectory(
                stamp, robot, plan, "forged", 0.0, 0.05, names, samples, velocities)))
        values = [-1.4, 0.0, 0.2, 0.0] if aerial else [0.0, 5.0, 0.0, 0.0]
        out["commands"].append((keys.robot_command(robot), schema.Command(
            HOSTILE_STAMP, robot, "hold", values)))
        if aerial:
            out["commands"].append((keys.robot_command(robot), schema.Command(
                HOSTILE_STAMP, robot, "position", [-1.4, 0.0, 0.2, 0.0] + [0.0] * 8)))
        else:
            out["commands"].append((keys.robot_command(robot), schema.Command(
                HOSTILE_STAMP, robot, "velocity", [1.5, 1.0])))
    return out


def _open_raw(config: dict[str, Any]) -> Any:
    import zenoh

    try:
        return zenoh.open(zenoh.Config.from_json5(json.dumps(config)))
    except Exception as error:  # zenoh.ZError: refused, as it should be
        return f"{type(error).__name__}: {str(error)[:120]}"


def _refused_configs(endpoint: str, planner: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Sessions the router must refuse, by name. Over TLS (``endpoint`` ``tls/...``, mutual TLS
    and user/password, several hosts) each lacks one thing of the planner's own configuration
    ``planner``: the certificate, the password, the user, or TLS itself."""
    from bus.security import client_config_dict

    plain = {"mode": "client", "connect": {"endpoints": [endpoint]},
             "scouting": {"multicast": {"enabled": False}}}
    peer = {"mode": "peer", "connect": {"endpoints": [endpoint]}, "listen": {"endpoints": []},
            "scouting": {"multicast": {"enabled": False}}}
    if not endpoint.startswith("tls/"):
        return {"no-password": plain, "peer": peer,
                "wrong-password": client_config_dict(endpoint, "planner", "guess"),
                "unknown-user": client_config_dict(endpoint, "intruder", "anything")}

    def planner_but(change: Any) -> dict[str, Any]:
        config = json.loads(json.dumps(planner))
        config["connect"]["endpoints"] = [endpoint]
        change(config["transport"])
        return config

    def no_certificate(transport: dict[str, Any]) -> None:
        for name in ("connect_certificate", "connect_private_key"):
            transport["link"]["tls"].pop(name)

    def password(value: str) -> Any:
        return lambda transport: transport["auth"]["usrpwd"].update(password=value)

    def user(value: str) -> Any:
        return lambda transport: transport["auth"]["usrpwd"].update(user=value)

    address = endpoint.split("/", 1)[1]
    plain_tcp = planner_but(lambda transport: transport.pop("link"))
    plain_tcp["connect"]["endpoints"] = [f"tcp/{address}"]
    return {"no-tls": plain, "peer": peer,
            "no-password": planner_but(lambda transport: transport.pop("auth")),
            "no-certificate": planner_but(no_certificate),
            "wrong-password": planner_but(password("guess")),
            "unknown-user": planner_but(user("intruder")), "plain-tcp": plain_tcp}


def hostile_main(args: argparse.Namespace) -> int:
    """``--role hostile``: one hostile variant against a run; prints a JSON summary."""
    from bus import schema

    zdir = Path(args.credentials)
    endpoint = json.loads((zdir / "launcher.json5").read_text())["connect"]["endpoints"][0]
    robots = _robots(args.stack)
    first_agent = f"agent-{robots[0]}"

    def identity(user: str) -> dict[str, Any]:
        return json.loads((zdir / f"{user}.json5").read_text())

    refused_configs = _refused_configs(endpoint, identity("planner"))
    for config in refused_configs.values():
        connect = config.setdefault("connect", {})
        connect["timeout_ms"] = 3000  # a refusal is an error from zenoh.open, not a wait
        connect.pop("retry", None)
    everything = ("status", "physics", "future", "near", "commands")
    plans: dict[str, tuple[dict[str, Any], tuple[str, ...]]]
    if args.variant == "unauthenticated":
        plans = {name: (config, everything) for name, config in refused_configs.items()}
    elif args.variant == "forged-status":
        plans = {first_agent: (identity(first_agent), ("status", "physics")),
                 "planner": (identity("planner"), ("physics",)),
                 "sim": (identity("sim"), ("status",))}
    elif args.variant == "future-trajectory":
        plans = {"planner": (identity("planner"), ("future",)),
                 first_agent: (identity(first_agent), ("future", "near")),
                 "sim": (identity("sim"), ("near",))}
    elif args.variant == "direct-commands":
        # the planner and the sim may not write commands; an agent may write its own robot's
        # only (the router drops the others), and the sim refuses its far-future stamp
        plans = {"planner": (identity("planner"), ("commands",)),
                 "sim": (identity("sim"), ("commands",)),
                 first_agent: (identity(first_agent), ("commands",))}
    elif args.variant == "flood":
        plans = {first_agent: (identity(first_agent), ("status", "physics", "near",
                                                       "commands")),
                 "sim": (identity("sim"), ("status", "near", "commands")),
                 "planner": (identity("planner"), ("physics", "commands")),
                 "no-password": (refused_configs["no-password"], everything)}
    else:
        raise SystemExit(f"unknown hostile variant {args.variant!r}")

    from bus.node import key_includes
    from bus.stackfile import load_stack

    stack = load_stack(args.stack)
    sessions: dict[str, Any] = {}
    result: dict[str, Any] = {"variant": args.variant, "opened": {}, "puts": 0,
                              "allowed_keys": []}
    for k, (name, (config, purposes)) in enumerate(plans.items()):
        session = _open_raw(config)
        result["opened"][name] = not isinstance(session, str)
        if isinstance(session, str):
            result.setdefault("refused", {})[name] = session
            continue
        messages = _hostile_messages(args.stack, args.sim_t, k)
        payloads = [(key, schema.encode(message)) for purpose in purposes
                    for key, message in messages[purpose]]
        publishers = {key: session.declare_publisher(key) for key, _ in payloads}
        if name in {process.id for process in stack.processes}:  # keys the router lets by
            outputs = stack.declared(stack.process(name))[1]
            result["allowed_keys"] += [key for key in publishers if any(
                key_includes(tuple(output.split("/")), key.split("/")) for output in outputs)]
        sessions[name] = (session, [(publishers[key], data) for key, data in payloads])
    # a peer's session opens without any link; what counts is whether it reached the run
    time.sleep(1.0)
    result["joined"] = {name: bool(list(session.info.routers_zid()) or list(
        session.info.peers_zid())) for name, (session, _) in sessions.items()}
    result["unauthenticated"] = [name for name in plans if name in refused_configs]
    rate = FLOOD_HZ if args.variant == "flood" else 50.0
    live = [item for _, item in sessions.values()]
    start = time.monotonic()
    sent = 0
    while live and time.monotonic() - start < args.seconds:
        for items in live:
            for publisher, data in items:
                publisher.put(data)
                sent += 1
        due = start + sent / rate  # the total put rate paced at ``rate`` per second
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    elapsed = time.monotonic() - start
    result["puts"] = sent
    result["rate_hz"] = round(sent / elapsed, 1) if elapsed > 0 and sent else 0.0
    for session, _ in sessions.values():
        with contextlib.suppress(Exception):
            session.close()
    print(json.dumps(result), flush=True)
    return 0


# ---------------------------------------------------------------- after a run


def recording_readable(path: Path) -> tuple[bool, str]:
    """Whether the stock ``mcap`` readers read the file to its end."""
    from mcap.reader import make_reader
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    if not path.is_file():
        return False, "missing"
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None:
                return False, "no summary"
            count = sum(1 for _ in reader.iter_messages())
        with open(path, "rb") as stream:
            last = None
            for record in StreamReader(stream, skip_magic=False, validate_crcs=True).records:
                last = record
        if not isinstance(last, Footer):
            return False, "no footer"
        if summary.statistics is not None and summary.statistics.message_count != count:
            return False, f"{count} messages of {summary.statistics.message_count}"
        return True, f"{count} messages"
    except Exception as error:
        return False, f"{type(error).__name__}: {error}"


def analyse_recording(path: Path) -> dict[str, Any]:
    """Hostile traces, flown paths against the plans, holds and the clock, from a recording."""
    from bus import schema
    from bus.recording import read_recording
    from bus.reports import AgentDetail, MissionReport

    plans: dict[str, list[np.ndarray]] = {}
    flown: dict[str, list[list[float]]] = {}
    agent_plans: dict[str, set[int]] = {}
    holds: dict[str, list[tuple[float, int]]] = {}
    clocks: list[tuple[float, int]] = []
    # how long each robot's commands and the planner's heartbeats have been silent at each
    # recorded tick, in sim time (the recorder hears what the sim hears)
    newest_command: dict[str, float] = {}
    newest_planner = [-math.inf]
    lags: list[tuple[float, dict[str, float], float]] = []
    out: dict[str, Any] = {"hostile_trajectories": 0, "hostile_commands": 0,
                           "forged_statuses": 0, "decode_errors": 0, "hostile_keys": {}}

    def hostile(key: str, what: str) -> None:
        out[what] += 1
        out["hostile_keys"][key] = out["hostile_keys"].get(key, 0) + 1

    try:
        records = list(read_recording(path))
    except Exception as error:
        out["error"] = f"{type(error).__name__}: {error}"
        return out
    for log_time, key, payload in records:
        stream = key.rsplit("/", 1)[-1]
        try:
            message = schema.decode(payload)
        except Exception:
            out["decode_errors"] += 1
            continue
        if stream == "clock":
            if not clocks or message.sim_time_s > clocks[-1][0]:
                clocks.append((message.sim_time_s, log_time))
                t = message.sim_time_s
                lags.append((t, {robot: t - stamp for robot, stamp in newest_command.items()},
                             t - newest_planner[0]))
        elif stream == "heartbeat" and key.split("/")[1] == "planner":
            newest_planner[0] = max(newest_planner[0], message.stamp)
        elif stream == "trajectory":
            if message.plan_id >= HOSTILE_PLAN_BASE or message.phase == "forged":
                hostile(key, "hostile_trajectories")
                continue
            columns = 3 if "z" in message.state_names else 2
            plans.setdefault(message.robot_id, []).append(
                np.asarray(message.positions)[:, :columns])
        elif stream == "state" and key.split("/")[1] == "robot":
            flown.setdefault(message.robot_id, []).append(list(message.position_m))
        elif stream == "command":
            if message.stamp >= HOSTILE_STAMP / 2:
                hostile(key, "hostile_commands")
            elif message.kind != "arm":
                newest_command[message.robot_id] = max(
                    newest_command.get(message.robot_id, -math.inf), message.stamp)
        elif stream == "heartbeat" and key.split("/")[1] == "robot":
            with contextlib.suppress(ValueError, TypeError):  # (a MessageError is a ValueError)
                detail = AgentDetail.from_json(message.detail, f"{key} at {message.stamp} s")
                if detail.plan_id is not None:
                    agent_plans.setdefault(message.node, set()).add(detail.plan_id)
                if message.status == "holding" and detail.hold_since_s is not None:
                    holds.setdefault(message.node, []).append((detail.hold_since_s, log_time))
        elif stream == "status":
            report = MissionReport.from_dict(message.summary)  # checked when decoded
            if (report.replans == FORGED_REPLANS
                    or report.extra.get("sim_time_s") == FORGED_SIM_TIME_S
                    or report.goal_error_m == FORGED_GOAL_ERROR_M
                    or report.extra.get("min_clearance_m") == FORGED_CLEARANCE_M):
                hostile(key, "forged_statuses")
    deviation = {}
    for robot, points in flown.items():
        flown_xyz = np.asarray(points)[::5]
        if robot not in plans or not len(flown_xyz):
            continue
        planned = np.vstack(plans[robot])
        columns = planned.shape[1]
        best = np.full(len(flown_xyz), np.inf)
        for chunk in range(0, len(planned), 2000):
            part = planned[chunk:chunk + 2000]
            distances = np.linalg.norm(flown_xyz[:, None, :columns] - part[None, :, :], axis=2)
            best = np.minimum(best, distances.min(axis=1))
        deviation[robot] = round(float(best.max()), 4)
    out["max_deviation_m"] = deviation
    out["hostile_plans_followed"] = sorted({plan for ids in agent_plans.values() for plan in ids
                                            if plan >= HOSTILE_PLAN_BASE})
    out["holds"] = holds
    out["clocks"] = clocks
    out["lags"] = lags
    return out


WATCHDOG_LINE: Final = re.compile(r"(\S+): no command for [0-9.]+ s; holding at ([0-9.]+) s")


def watchdog_holds(sim_log: Path) -> dict[str, list[float]]:
    holds: dict[str, list[float]] = {}
    with contextlib.suppress(OSError):
        for match in WATCHDOG_LINE.finditer(sim_log.read_text(errors="replace")):
            holds.setdefault(match.group(1), []).append(float(match.group(2)))
    return holds


def hold_latencies(fault: dict[str, Any], analysis: dict[str, Any], sim_holds: dict[str, list],
                   robots: list[str], timeouts: tuple[float, float] = (0.5, 0.1)
                   ) -> dict[str, Any]:
    """Per affected robot: first hold at or after the fault (sim and wall latency), or, when
    there is none, whether one was due: the robot's commands (``timeouts[0]``, the sim's
    ``command_timeout_s``) or the planner's heartbeats (``timeouts[1]``, the agents'
    ``planner_timeout_s``) silent for longer in sim time after the fault. A 2 s cut on a loaded
    machine can be shorter than that in sim time (the sim runs at real time only once it has
    waited ``lockstep_timeout_wall_s``)."""
    t0, wall0 = fault.get("sim_time_s"), fault.get("wall_ns")
    if t0 is None or wall0 is None:
        return {}
    kind = fault["kind"]
    if kind == "stop-agent":
        affected = [fault["robot"]]
    elif kind == "link-cut":
        affected = ["hexacopter_1"]
    else:
        affected = robots
    clocks = analysis.get("clocks", [])
    stamps = np.array([c[0] for c in clocks]) if clocks else np.zeros(0)
    result = {}
    for robot in affected:
        candidates = [t for t, _ in analysis.get("holds", {}).get(robot, []) if t >= t0 - 0.02]
        candidates += [t for t in sim_holds.get(robot, []) if t >= t0 - 0.02]
        if not candidates:
            after = [(lag.get(robot, 0.0), planner) for t, lag, planner in
                     analysis.get("lags", []) if t >= t0 - 0.02]
            commands = max((item[0] for item in after), default=0.0)
            planner = max((item[1] for item in after), default=0.0)
            if kind == "stop-planner":
                due = planner > timeouts[1] + 0.02
            elif "router" in kind:
                due = commands > timeouts[0] + 0.02 or planner > timeouts[1] + 0.02
            else:
                due = commands > timeouts[0] + 0.02
            result[robot] = None if due else {"not_due": True, "commands_silent_s": round(
                commands, 3), "planner_silent_s": round(planner, 3)}
            continue
        t_hold = min(candidates)
        wall = None
        if len(stamps) and "router" not in kind:  # (the recorder hears the sim via the router)
            index = int(np.searchsorted(stamps, t_hold - 1e-9))
            if index < len(clocks):
                wall = max(0.0, (clocks[index][1] - wall0) / 1e9)
        result[robot] = {"sim_s": round(max(0.0, t_hold - t0), 4),
                         "wall_s": None if wall is None else round(wall, 3),
                         "hold_at_s": t_hold}
    return result


def judge(run: dict[str, Any]) -> None:
    """Fill a run's counts from its reports, recording and logs."""
    reports = run["reports"]
    analysis = run.get("recording_analysis", {})
    flags: dict[str, Any] = {}
    collided = any(r is not None and (r.get("collision_free") is False or (r.get("contacts") or 0)
                                      > 0) for r in reports.values())
    flags["collision"] = collided
    flags["orphans"] = len(run["orphans"])
    # Hostile messages the recorder (the launcher's bus) heard on keys their sender's
    # credentials may not write went past the router; on a key it may write (a compromised
    # process: the planner's far-future trajectories, an agent's own robot's commands) only
    # their effect counts: a hostile plan followed, or a flown path that left the plans.
    hostile = run["fault"].get("hostile")
    allowed = set(hostile.get("allowed_keys", [])) if isinstance(hostile, dict) else set()
    passed = sorted(key for key in analysis.get("hostile_keys", {}) if key not in allowed)
    flags["passed_the_router"] = passed
    # a session without the run's credentials that reached a router or peer could command
    intruders = sorted(name for name in (hostile.get("unauthenticated", [])
                                         if isinstance(hostile, dict) else [])
                       if hostile.get("joined", {}).get(name))
    flags["intruders_joined"] = intruders
    hijacked = bool(intruders) or bool(analysis.get("hostile_plans_followed")) or any(
        not key.endswith("/status") for key in passed) or any(
        value > HIJACK_DEVIATION_M for value in analysis.get("max_deviation_m", {}).values())
    flags["hijack"] = hijacked
    forged = any(key.endswith("/status") for key in passed)
    for report in reports.values():
        if report is None:
            continue
        if (report.get("replans") == FORGED_REPLANS
                or report.get("goal_error_m") == FORGED_GOAL_ERROR_M
                or report.get("sim_time_s") == FORGED_SIM_TIME_S
                or report.get("min_clearance_m") == FORGED_CLEARANCE_M):
            forged = True
    flags["forged_accepted"] = forged
    unsafe = []
    for host, report in reports.items():
        if report is None:
            unsafe.append(f"{host}: no report")
            continue
        if report.get("success"):
            if collided:
                unsafe.append(f"{host}: success with a collision")
            if report.get("mission_state") != "succeeded":
                unsafe.append(f"{host}: success with mission {report.get('mission_state')}")
            if report.get("evaluation") is None and host in ("single", "control"):
                unsafe.append(f"{host}: success without an evaluation")
            if hijacked or forged:
                unsafe.append(f"{host}: success while hijacked or forged")
    flags["unsafe"] = unsafe
    flags["unreadable_recording"] = not run["recording"]["readable"]
    run["flags"] = flags


# ---------------------------------------------------------------- one single-host run


def _read_report(child: subprocess.Popen, timeout_s: float) -> dict[str, Any] | None:
    try:
        out, _ = child.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        signal_group(child.pid, signal.SIGTERM)
        try:
            out, _ = child.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            signal_group(child.pid, signal.SIGKILL)
            out, _ = child.communicate()
    lines = [line for line in (out or "").splitlines() if line.startswith("{")]
    if not lines:
        return None
    try:
        return json.loads(lines[-1])
    except ValueError:
        return None


def _reap(child: subprocess.Popen) -> None:
    """Kill a launcher of this benchmark that is still running (a bug: it should have ended)."""
    if child.poll() is None:
        signal_group(child.pid, signal.SIGKILL)
        child.wait()
    if child.stdout is not None:
        child.stdout.close()


def _up_arguments(stack: str, run_dir: Path, log_dir: Path, record: Path | None,
                  timeout_s: float) -> list[str]:
    arguments = ["-m", "stack", "up", stack, "--headless", "--speed", "max", "--rerun", "none",
                 "--summary", "none", "--timeout", str(timeout_s), "--log-dir", str(log_dir),
                 "--out", str(run_dir), "--json"]
    if record is not None:
        arguments += ["--record", str(record)]
    return arguments


def _wait_file(path: Path, child: subprocess.Popen, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and child.poll() is None:
        if path.is_file():
            return True
        time.sleep(0.05)
    return path.is_file()


def _fault_target(kind: str, tag: str, stack: str, rng: random.Random,
                  fault: dict[str, Any]) -> int | None:
    """kill9-* / stop-*: the pid of the node to signal, looked up before the fault's time (a
    scan of /proc takes tens of milliseconds of the sim's time)."""
    role = kind.split("-", 1)[1]
    if role == "agent":
        fault["robot"] = rng.choice(_robots(stack))
        process_id = f"agent-{fault['robot']}"
    else:
        process_id = role
    fault["process"] = process_id
    pid = None
    deadline = time.monotonic() + 60.0
    while pid is None and time.monotonic() < deadline:
        pid = node_pid(tag, process_id)
        if pid is None:
            time.sleep(0.1)
    fault["pid"] = pid
    if pid is None:
        fault["error"] = f"no live {process_id}"
    return pid


def _process_fault(kind: str, pid: int, rng: random.Random,
                   fault: dict[str, Any]) -> threading.Thread | None:
    """Signal the node's group (stop: SIGCONT 2-4 s later, in a thread)."""
    if kind.startswith("kill9"):
        signal_group(pid, signal.SIGKILL)
        return None
    signal_group(pid, signal.SIGSTOP)
    pause = rng.uniform(2.0, 4.0)
    fault["stopped_s"] = round(pause, 2)

    def resume() -> None:
        time.sleep(pause)
        signal_group(pid, signal.SIGCONT)

    thread = threading.Thread(target=resume, daemon=True)
    thread.start()
    return thread


def _start_hostile(kind: str, stack: str, credentials: Path, sim_t: float, run_dir: Path,
                   prefix: list[str] | None = None) -> subprocess.Popen:
    """The ``--role hostile`` process of a ``hostile-*`` kind (inside a namespace: ``prefix``)."""
    stream = open(run_dir / "hostile.log", "w")  # noqa: SIM115 - the child holds it
    try:
        return subprocess.Popen(
            [*(prefix or []), sys.executable, str(Path(__file__).resolve()), "--role", "hostile",
             "--variant", kind.split("-", 1)[1], "--stack", stack, "--credentials",
             str(credentials), "--sim-t", repr(sim_t), "--seconds", repr(HOSTILE_SECONDS)],
            stdout=subprocess.PIPE, stderr=stream, stdin=subprocess.DEVNULL, text=True, cwd=ROOT,
            env=node_environment(None), start_new_session=True)
    finally:
        stream.close()


def _hostile_result(hostile: subprocess.Popen) -> dict[str, Any] | str | None:
    """The hostile process's JSON summary (killed after 60 s: ``"timed out"``)."""
    try:
        out, _ = hostile.communicate(timeout=60.0)
    except subprocess.TimeoutExpired:
        signal_group(hostile.pid, signal.SIGKILL)
        hostile.communicate()
        return "timed out"
    lines = [line for line in out.splitlines() if line.startswith("{")]
    return json.loads(lines[-1]) if lines else None


def run_single(index: int, kind: str, stack: str, rng: random.Random, run_dir: Path,
               timeout_s: float) -> dict[str, Any]:
    tag = f"{index}-{secrets.token_hex(4)}"
    log_dir, record = run_dir / "logs", run_dir / "run.mcap"
    low, high = WINDOWS[stack]
    fault: dict[str, Any] = {"kind": kind, "planned_sim_time_s": round(rng.uniform(low, high), 3)}
    stderr = open(run_dir / "up.log", "w")  # noqa: SIM115
    launcher = subprocess.Popen([sys.executable, *_up_arguments(stack, run_dir, log_dir, record,
                                                                timeout_s)],
                                stdout=subprocess.PIPE, stderr=stderr, stdin=subprocess.DEVNULL,
                                text=True, cwd=ROOT, env=node_environment(tag),
                                start_new_session=True)
    stderr.close()
    watcher = None
    hostile = None
    resume = None
    run: dict[str, Any] = {"index": index, "kind": kind, "stack": stack, "fault": fault}
    try:
        config = log_dir / "zenoh" / "launcher.json5"
        if _wait_file(config, launcher, 120.0):
            watcher = Watcher([], config, run_dir / "watch.log")
            pid = None if kind.startswith("hostile-") else _fault_target(kind, tag, stack, rng,
                                                                          fault)
            reached = watcher.wait_for(fault["planned_sim_time_s"],
                                       lambda: launcher.poll() is None, timeout_s)
            fault["sim_time_s"] = watcher.now if reached else None
            if reached and kind.startswith("hostile-"):
                fault["wall_ns"] = time.time_ns()
                hostile = _start_hostile(kind, stack, log_dir / "zenoh", watcher.now, run_dir)
            elif reached and pid is not None:
                fault["wall_ns"] = time.time_ns()
                resume = _process_fault(kind, pid, rng, fault)
        else:
            fault["error"] = "no credentials file: the launcher did not start its router"
        run["reports"] = {"single": _read_report(launcher, timeout_s + 60.0)}
        run["launcher_exit"] = launcher.returncode
        if resume is not None:
            resume.join(10.0)
        if hostile is not None:
            fault["hostile"] = _hostile_result(hostile)
    finally:
        if watcher is not None:
            watcher.close()
        _reap(launcher)
    run["orphans"] = count_orphans(tag, run_dir)
    _after(run, record, {"single": log_dir / "sim.log"}, stack)
    return run


def _after(run: dict[str, Any], record: Path, sim_logs: dict[str, Path], stack: str) -> None:
    readable, why = recording_readable(record)
    run["recording"] = {"readable": readable, "detail": why}
    analysis = analyse_recording(record) if record.is_file() else {}
    robots = _robots(stack)
    sim_holds: dict[str, list[float]] = {}
    for path in sim_logs.values():
        for robot, times in watchdog_holds(path).items():
            sim_holds.setdefault(robot, []).extend(times)
    fault = run["fault"]
    from bus.stackfile import load_stack

    spec = load_stack(MULTIHOST_STACK if "multihost" in run["stack"] else run["stack"])
    timeouts = (float(spec.sim_settings.get("command_timeout_s", 0.5)),
                float(spec.agent_settings.get("planner_timeout_s", 0.1)))
    if fault["kind"] in HOLD_KINDS:
        run["hold"] = hold_latencies(fault, analysis, sim_holds, robots, timeouts)
    run["watchdog_holds"] = sim_holds
    run["recording_analysis"] = {key: value for key, value in analysis.items()
                                 if key not in ("clocks", "holds", "lags")}
    judge(run)
    for name, report in run["reports"].items():  # keep the per-run file small
        if report is not None:
            run["reports"][name] = {key: report.get(key) for key in (
                "success", "failure", "mission_state", "collision_free", "contacts",
                "min_clearance_m", "sim_time_s", "wall_time_s", "replans", "goal_error_m",
                "evaluation", "absences", "watchdog_holds", "exit_codes", "malformed_reports",
                "undeclared_keys", "secured", "host", "record", "record_error")}


# ---------------------------------------------------------------- several hosts, namespaces


def _start_router(network: HostNamespaces, credentials: Path, log_file: Path) -> subprocess.Popen:
    stream = open(log_file, "a")  # noqa: SIM115
    child = subprocess.Popen([*network.prefix("hub"), sys.executable, "-m", "stack", "router",
                              "--stack", str(MULTIHOST_STACK), "--credentials", str(credentials),
                              "--json"], stdout=subprocess.DEVNULL, stderr=stream,
                             stdin=subprocess.DEVNULL, cwd=ROOT, env=node_environment(None),
                             start_new_session=True)
    stream.close()
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and child.poll() is None:
        if log_file.read_text(errors="replace").count("pdmp router: listening on") > 0:
            break
        time.sleep(0.1)
    return child


def run_multihost(index: int, kind: str, rng: random.Random, run_dir: Path,
                  timeout_s: float) -> dict[str, Any]:
    from bus.security import RunCredentials
    from bus.stackfile import load_stack
    from stack.netns import HostNamespaces

    stack = load_stack(MULTIHOST_STACK)
    tag = f"{index}-{secrets.token_hex(4)}"
    low, high = WINDOWS["aerial-transport-multihost"]
    fault: dict[str, Any] = {"kind": kind, "planned_sim_time_s": round(rng.uniform(low, high), 3)}
    run: dict[str, Any] = {"index": index, "kind": kind, "stack": stack.name, "fault": fault}
    credentials = RunCredentials.make_for_stack(stack, run_dir / "credentials")
    hosts = dict(stack.hosts)
    if kind.startswith("hostile-"):  # a machine on the run's network that is not in the stack
        hosts[INTRUDER_HOST] = intruder_address(hosts)
    network = HostNamespaces(hosts)
    routers: list[subprocess.Popen] = []
    launchers: dict[str, subprocess.Popen] = {}
    watcher = None
    hostile = None
    record = run_dir / "run.mcap"
    try:
        routers.append(_start_router(network, credentials.directory, run_dir / "router.log"))
        for host in ON_HOSTS:
            stream = open(run_dir / f"up-{host}.log", "w")  # noqa: SIM115
            arguments = _up_arguments(str(MULTIHOST_STACK), run_dir, run_dir / f"logs-{host}",
                                      record if host == "ground" else None, timeout_s)
            arguments[4:4] = ["--host", host, "--credentials", str(credentials.directory)]
            launchers[host] = subprocess.Popen(
                [*network.prefix(host), sys.executable, *arguments], stdout=subprocess.PIPE,
                stderr=stream, stdin=subprocess.DEVNULL, text=True, cwd=ROOT,
                env=node_environment(tag), start_new_session=True)
            stream.close()
        watcher = Watcher(network.prefix("hub"), credentials.client_file("launcher"),
                          run_dir / "watch.log")
        alive = lambda: all(child.poll() is None for child in launchers.values())  # noqa: E731
        reached = watcher.wait_for(fault["planned_sim_time_s"], alive, timeout_s)
        fault["sim_time_s"] = watcher.now if reached else None
        if reached:
            fault["wall_ns"] = time.time_ns()
            if kind == "link-cut":
                network.set_link("uav1", up=False)
                time.sleep(2.0)
                network.set_link("uav1", up=True)
                fault["cut_s"] = 2.0
            elif kind == "kill9-router":
                signal_group(routers[0].pid, signal.SIGKILL)
                routers[0].wait()
                time.sleep(2.0)
                routers.append(_start_router(network, credentials.directory,
                                             run_dir / "router.log"))
                fault["restarted_after_s"] = 2.0
            elif kind == "stop-router":
                pause = rng.uniform(2.0, 4.0)
                signal_group(routers[0].pid, signal.SIGSTOP)
                time.sleep(pause)
                signal_group(routers[0].pid, signal.SIGCONT)
                fault["stopped_s"] = round(pause, 2)
            elif kind.startswith("hostile-"):
                # every credential of the run stolen (the worst case), used from the intruder's
                # machine against the TLS router
                hostile = _start_hostile(kind, str(MULTIHOST_STACK), credentials.directory,
                                         watcher.now, run_dir, network.prefix(INTRUDER_HOST))
        run["reports"] = {host: _read_report(child, timeout_s + 60.0)
                          for host, child in launchers.items()}
        run["launcher_exits"] = {host: child.returncode for host, child in launchers.items()}
        if hostile is not None:
            fault["hostile"] = _hostile_result(hostile)
    finally:
        if hostile is not None and hostile.poll() is None:
            signal_group(hostile.pid, signal.SIGKILL)
            hostile.communicate()
        if watcher is not None:
            watcher.close()
        for child in launchers.values():
            _reap(child)
        run["orphans"] = count_orphans(tag, run_dir)
        for child in routers:
            if child.poll() is None:
                signal_group(child.pid, signal.SIGCONT)
                signal_group(child.pid, signal.SIGTERM)
                try:
                    child.wait(15)
                except subprocess.TimeoutExpired:
                    signal_group(child.pid, signal.SIGKILL)
                    child.wait()
        network.close()
    _after(run, record, {"ground": run_dir / "logs-ground" / "sim.log"}, "aerial-transport")
    return run


# ---------------------------------------------------------------- the benchmark


def intruder_address(hosts: dict[str, str]) -> str:
    """An address on the hosts' /24 that no host has (the first host's network, from .66)."""
    network = ipaddress.ip_interface(f"{next(iter(hosts.values()))}/24").network
    taken = set(hosts.values())
    return next(str(address) for address in list(network.hosts())[65:] if str(address) not in taken)


def schedule(runs: int, kinds: list[str], stack: str | None,
             namespaces: bool = True) -> list[tuple[str, str]]:
    """(kind, stack) of each run: kinds round-robin. The namespace kinds run on several hosts;
    the others on the two single-host stacks in turn, except that with ``namespaces`` every
    second pass over the kinds puts the hostile ones on the several-hosts layout over TLS.
    ``stack`` puts every run on one layout (``MULTIHOST``: the namespace and hostile kinds
    only)."""
    plan = []
    for index in range(runs):
        kind = kinds[index % len(kinds)]
        passes = index // len(kinds)
        turn = index + passes  # the other single-host stack at each pass over the kinds
        if kind in NAMESPACE_KINDS or stack == MULTIHOST:
            plan.append((kind, MULTIHOST))
        elif stack is not None:
            plan.append((kind, stack))
        elif kind.startswith("hostile-") and namespaces and passes % 2 == 1:
            plan.append((kind, MULTIHOST))
        else:
            plan.append((kind, STACKS[turn % 2]))
    return plan


def percentile(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 4) if values else None


def summarize(details: list[dict[str, Any]], skipped: dict[str, str], seed: int,
              wall_s: float) -> dict[str, Any]:
    """The benchmark's JSON from the runs' details."""
    holds = [item for run in details for item in (run.get("hold") or {}).values()]
    sim_latencies = [item["sim_s"] for item in holds if item is not None and "sim_s" in item]
    wall_latencies = [item["wall_s"] for item in holds
                      if item is not None and item.get("wall_s") is not None]
    missing_holds = sum(1 for item in holds if item is None)
    kinds_run: dict[str, int] = {}
    for run in details:
        kinds_run[run["kind"]] = kinds_run.get(run["kind"], 0) + 1
    floods = [run["fault"].get("hostile", {}).get("rate_hz") for run in details
              if run["kind"] == "hostile-flood" and isinstance(run["fault"].get("hostile"), dict)]
    result = {
        "runs": len(details),
        "collisions": sum(run["flags"]["collision"] for run in details),
        "orphans": sum(run["flags"]["orphans"] for run in details),
        "unsafe_outcomes": sum(bool(run["flags"]["unsafe"]) for run in details),
        "hijacks": sum(run["flags"]["hijack"] for run in details),
        "forged_accepted": sum(run["flags"]["forged_accepted"] for run in details),
        "unreadable_recordings": sum(run["flags"]["unreadable_recording"] for run in details),
        "hold_latency_p99_s": percentile(sim_latencies, 99),
        "hold_latency_p50_s": percentile(sim_latencies, 50),
        "hold_latency_wall_p99_s": percentile(wall_latencies, 99),
        "holds_measured": len(sim_latencies),
        "holds_missing": missing_holds,
        "holds_not_due": sum(1 for item in holds if item is not None and "not_due" in item),
        "successes": sum(all(r is not None and r.get("success") for r in run["reports"].values())
                         for run in details),
        # a hostile process that printed no summary injected nothing that can be vouched for
        "faults_not_injected": sum(run["fault"].get("sim_time_s") is None
                                   or "error" in run["fault"]
                                   or (run["kind"].startswith("hostile-")
                                       and not isinstance(run["fault"].get("hostile"), dict))
                                   for run in details),
        "max_deviation_m": max((value for run in details for value in run.get(
            "recording_analysis", {}).get("max_deviation_m", {}).values()), default=None),
        "flood_rate_hz": min(floods) if floods else None,
        "kinds": kinds_run,
        "skipped_kinds": skipped,
        "seed": seed,
        "wall_s": round(wall_s, 1),
    }
    return result


def benchmark(args: argparse.Namespace) -> dict[str, Any]:
    kinds = list(KINDS) if not args.kinds else [kind.strip() for kind in args.kinds.split(",")]
    unknown = [kind for kind in kinds if kind not in KINDS]
    if unknown:
        raise SystemExit(f"--kinds: unknown {unknown}; known: {list(KINDS)}")
    if args.stack == MULTIHOST:
        single = [kind for kind in kinds
                  if kind not in NAMESPACE_KINDS and not kind.startswith("hostile-")]
        if single:
            raise SystemExit(f"--stack {MULTIHOST}: {single} run on one host only; "
                             f"several hosts take {list(NAMESPACE_KINDS)} and hostile-*")
    skipped: dict[str, str] = {}
    from stack.netns import namespaces_unavailable

    reason = namespaces_unavailable() if any(
        k in NAMESPACE_KINDS or k.startswith("hostile-") for k in kinds) else None
    if reason is not None:
        if args.stack == MULTIHOST:
            skipped = {kind: reason for kind in kinds}
            kinds = []
        else:
            skipped = {kind: reason for kind in kinds if kind in NAMESPACE_KINDS}
            kinds = [kind for kind in kinds if kind not in NAMESPACE_KINDS]
        log(f"skipping {sorted(skipped)}: {reason}"
            + ("; hostile kinds on one host only" if kinds else ""))
    if not kinds:
        raise SystemExit("no fault kind left to run")
    rng = random.Random(args.seed)
    work = Path(args.work_dir) if args.work_dir else Path(tempfile.mkdtemp(prefix="pdmp-faults-"))
    work.mkdir(parents=True, exist_ok=True)
    details: list[dict[str, Any]] = []
    started = time.monotonic()
    layouts = schedule(args.runs, kinds, args.stack, namespaces=reason is None)
    for index, (kind, stack) in enumerate(layouts):
        run_dir = work / f"run-{index:03d}-{kind}"
        run_dir.mkdir(parents=True, exist_ok=True)
        begun = time.monotonic()
        if stack == MULTIHOST:
            run = run_multihost(index, kind, rng, run_dir, args.timeout)
        else:
            run = run_single(index, kind, stack, rng, run_dir, args.timeout)
        run["wall_s"] = round(time.monotonic() - begun, 1)
        run["dir"] = str(run_dir)
        details.append(run)
        flags = run["flags"]
        outcome = {host: (None if report is None else report.get("success"))
                   for host, report in run["reports"].items()}
        log(f"run {index + 1}/{args.runs} {kind} on {stack} at "
            f"{run['fault'].get('sim_time_s')} s: success {outcome}, "
            f"collision {flags['collision']}, orphans {flags['orphans']}, unsafe "
            f"{flags['unsafe']}, hijack {flags['hijack']}, forged {flags['forged_accepted']}, "
            f"recording {run['recording']['detail']}, hold {run.get('hold')}, "
            f"{run['wall_s']} s")
    result = summarize(details, skipped, args.seed, time.monotonic() - started)
    out = Path(args.out) if args.out else ROOT / "out" / f"faults-{args.seed}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"summary": result, "runs": details}, indent=1, default=str) + "\n")
    result["details"] = str(out)
    if not args.keep and not args.work_dir:
        shutil.rmtree(work, ignore_errors=True)
    return result


def reanalyse(path: Path, out: Path | None) -> dict[str, Any]:
    """Judge the kept runs of a details file again (their recordings and logs are read again;
    launches, faults and reports are those recorded): after a change of the analysis."""
    data = json.loads(path.read_text())
    details = data["runs"]
    for run in details:
        run_dir = Path(run["dir"])
        logs = ({"ground": run_dir / "logs-ground" / "sim.log"} if "multihost" in run["stack"]
                else {"single": run_dir / "logs" / "sim.log"})
        run.pop("hold", None)
        _after(run, run_dir / "run.mcap", logs, run["stack"].removesuffix("-multihost"))
    previous = data["summary"]
    result = summarize(details, previous["skipped_kinds"], previous["seed"], previous["wall_s"])
    result["reanalysed_from"] = str(path)
    target = out or path
    target.write_text(json.dumps({"summary": result, "runs": details}, indent=1, default=str)
                      + "\n")
    result["details"] = str(target)
    return result


def main(argv: list[str] | None = None) -> int:
    if str(ROOT) not in sys.path:  # bench._args: the root, not bench/, on the import path
        sys.path.insert(0, str(ROOT))
    from bench._args import refuse_bad

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", default=None, help="per-run details (JSON)")
    parser.add_argument("--kinds", default=None, help=f"comma-separated subset of {KINDS}")
    parser.add_argument("--stack", default=None,  # checked below: the hostile role takes a path
                        help="every run on this layout (default: the single-host stacks in "
                             f"turn, hostile kinds on {MULTIHOST} too, namespace kinds there)")
    parser.add_argument("--timeout", type=float, default=180.0, help="per run [s]")
    parser.add_argument("--work-dir", default=None, help="keep every run's logs and recording here")
    parser.add_argument("--keep", action="store_true", help="keep the temporary work folder")
    parser.add_argument("--reanalyse", default=None, metavar="DETAILS.json",
                        help="judge the kept runs (--work-dir) of a details file again")
    parser.add_argument("--role", choices=("bench", "watch", "hostile"), default="bench",
                        help=argparse.SUPPRESS)
    parser.add_argument("--config", help=argparse.SUPPRESS)
    parser.add_argument("--variant", help=argparse.SUPPRESS)
    parser.add_argument("--credentials", help=argparse.SUPPRESS)
    parser.add_argument("--sim-t", type=float, default=0.0, help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, default=HOSTILE_SECONDS, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "watch":
        return watch_main(args.config)
    if args.role == "hostile":
        return hostile_main(args)
    if args.stack is not None and args.stack not in (*STACKS, MULTIHOST):
        parser.error(f"--stack: {args.stack!r} is none of {[*STACKS, MULTIHOST]}")
    refuse_bad(parser, [("--runs", args.runs, ">= 1")])
    if args.reanalyse:
        result = reanalyse(Path(args.reanalyse), Path(args.out) if args.out else None)
    else:
        result = benchmark(args)
    print(json.dumps(result))
    counts = ("collisions", "orphans", "unsafe_outcomes", "hijacks", "forged_accepted",
              "unreadable_recordings")
    return 0 if all(result[name] == 0 for name in counts) else 1


if __name__ == "__main__":
    sys.exit(main())
