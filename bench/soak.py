"""Soak: N real agent processes at 100 Hz for a long run, through a real secured Zenoh router.

The design of ``pdmp up``'s secured run (``bus/security.py``): one Zenoh router on a loopback
port (its own process here) with user/password authentication and access control made from a
stack file; every process reaches it in client mode with its own credentials. The stack file
(written for the run) declares a sim, a planner, the N agents ``agent-soak_NN`` and one
``floor`` process. This process stands in for the sim and the planner (as the launcher does,
user ``launcher``): every 10 ms it publishes the planner's heartbeat and one ground-truth state
per robot (dropping under congestion, like the live simulator), and every 10 s a new plan per
robot (a straight line covering the next 30 s). The agents are ``pdmp agent --driver sim
--stack FILE --json`` (as ``pdmp up`` starts them): each answers every state with one
command.

Every agent runs Zenoh on one thread (``bus.session.use_compact_runtime``, as ``pdmp up``'s
agents do) and so does ``floor``; ``--control K`` runs the last K agents on Zenoh's default
runtime instead, reported apart (``control``: ``agents``, ``zenoh_runtime`` (as each group's
agents report it, like the top-level ``zenoh_runtime``),
``agent_cycle_cpu_ms``, ``agent_path_cycle_cpu_ms``, ``runtime_cycle_ratio`` = the others'
cycle over theirs, measured side by side in one run); ``agent_cycle_cpu_ms`` and the target are
those of the others.

With ``--baseline REV`` the ``--control`` agents instead run the code of git revision ``REV``
(exported to a temporary folder) on the same one-thread runtime: ``control`` then also carries
``revision`` and ``baseline_cycle_ratio`` (the others' cycle over theirs) in place of
``runtime_cycle_ratio``, a code change measured side by side in one run.

``floor`` is a control: a bare Zenoh client with the same two subscriptions as an agent (its
state, the planner's heartbeats) that answers each state with a fixed payload and does nothing
else. Its CPU per state (``transport_floor_cycle_cpu_ms``) is what the transport itself costs on
this machine under this load, beside the agents' ``agent_cycle_cpu_ms`` (every state costs an
agent one cycle: receive and decode, decide, encode and publish).

Reported (JSON last line): ``agents``, ``rate_hz``, ``duration_s``, ``states_sent``,
``dropped`` (states no command answered, plus malformed messages; ``commands_lost`` says how many of
those the agents did answer, by their own reports), ``achieved_rate_fraction``
(min over agents of answered commands per second over ``rate_hz``), ``offered_rate_fraction``
(states this process managed to send), ``rss_growth_fraction`` (max over agents of the resident
memory growth from the end of the warm-up to the end), ``cpu_percent`` (``total`` of the agents,
``per_agent`` mean and max, ``router``, ``driver`` (this process)), ``agent_cycle_cpu_ms``,
``agent_path_cycle_cpu_ms`` (``mean`` and ``max`` over the agents of their own
``state_cycle_cpu_ms``: the CPU of the thread answering a state, decode, decide, encode and the
hand-over to Zenoh, by ``time.thread_time``), ``transport_floor_cycle_cpu_ms``, ``target`` and
``target_met`` (achieved >= 0.99, dropped ==
0, RSS growth < 0.05, cycle < 0.3 ms).

    python bench/soak.py [--agents 16] [--rate 100] [--duration 600] [--warmup S] [--control K]
        [--baseline REV]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

# the repository root, not bench/, leads the import path: bench/drivers.py would shadow the
# drivers package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

import numpy as np

from bench._args import refuse_bad
from bench._proc import cpu_seconds
from bench._revision import export
from bus import keys, schema
from bus.node import Bus
from bus.security import LAUNCHER_USER, RunCredentials, access_control, router_config_dict
from bus.session import ENV_RUNTIME, free_loopback_port, session_config
from bus.stackfile import load_stack

NAMESPACE = "pdmp"
FLOOR_ROBOT = "soak_floor"
PLAN_PERIOD_S = 10.0
PLAN_HORIZON_S = 30.0
PLAN_DT_S = 0.1
SPEED_M_S = 0.3

DEFAULT_RUNTIME = "()"
"""``ZENOH_RUNTIME`` of the ``--control`` agents: an empty runtime configuration, Zenoh's own
defaults (a receive, a transmit, a network and an accept thread beside the application's)."""

TARGET = {"achieved_rate_fraction": ">= 0.99", "dropped": "== 0",
          "rss_growth_fraction": "< 0.05", "agent_cycle_cpu_ms": "< 0.3"}

ROUTER = textwrap.dedent("""
    import json, sys, zenoh
    router = zenoh.open(zenoh.Config.from_json5(open(sys.argv[1]).read()))
    print("ready", flush=True)
    sys.stdin.read()
    router.close()
""")

# The transport floor: an agent's two subscriptions, one fixed answer per state, nothing else.
FLOOR = textwrap.dedent("""
    import sys, zenoh
    from bus.session import session_config, use_compact_runtime
    state_key, heartbeat_key, command_key, answer = sys.argv[1:5]
    use_compact_runtime()  # the agents' transport (agents.main does the same)
    session = zenoh.open(session_config(environ={"PDMP_ZENOH_CONFIG": sys.argv[5]}))
    publisher = session.declare_publisher(
        command_key, congestion_control=zenoh.CongestionControl.BLOCK)
    payload = bytes.fromhex(answer)
    subscribers = [
        session.declare_subscriber(state_key, lambda sample: (sample.payload.to_bytes(),
                                                               publisher.put(payload))),
        session.declare_subscriber(heartbeat_key, lambda sample: sample.payload.to_bytes()),
    ]
    print("ready", flush=True)
    sys.stdin.read()
    session.close()
""")


def robot_ids(count: int) -> list[str]:
    return [f"soak_{index:02d}" for index in range(count)]


def stack_text(robots: list[str]) -> str:
    """A stack file for the soak: the sim and planner this process stands in for, the agents
    and the floor process."""
    agent_inputs = ["robot/{r}/state", "robot/{r}/trajectory", "planner/*/heartbeat"]
    agent_outputs = ["robot/{r}/command", "robot/{r}/heartbeat"]
    lines = [
        'name = "soak"', 'mission = "tracks"', f'namespace = "{NAMESPACE}"', "",
        "[agent]", "control_hz = 100.0", "planner_timeout_s = 0.1",
        "trajectory_timeout_s = 1.0", "",
        "[[process]]", 'id = "sim"', 'role = "sim"', 'command = ["sim-node"]',
        'inputs = ["robot/*/command", "robot/*/heartbeat", "planner/main/heartbeat"]',
        "outputs = [" + ", ".join(f'"robot/{r}/state"' for r in [*robots, FLOOR_ROBOT]) + "]",
        "",
        "[[process]]", 'id = "planner"', 'role = "planner"', 'command = ["planner-node"]',
        'inputs = ["robot/*/state"]',
        "outputs = [" + ", ".join(f'"robot/{r}/trajectory"' for r in robots)
        + ', "planner/main/heartbeat"]', "",
    ]
    for robot in [*robots, FLOOR_ROBOT]:
        role = "agent"
        lines += ["[[process]]", f'id = "agent-{robot}"', f'role = "{role}"',
                  f'command = ["agent", "--robot", "{robot}", "--driver", "sim"]',
                  "inputs = [" + ", ".join(f'"{k.format(r=robot)}"' for k in agent_inputs) + "]",
                  "outputs = [" + ", ".join(f'"{k.format(r=robot)}"' for k in agent_outputs)
                  + "]", ""]
    return "\n".join(lines)


def rss_bytes(pid: int) -> int:
    """Resident set size of a running process [bytes]."""
    with open(f"/proc/{pid}/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def plan(robot: str, index: int, plan_id: int, t: float) -> schema.Trajectory:
    """The straight line robot ``index`` follows, from ``t`` for the next 30 s."""
    samples = int(round(PLAN_HORIZON_S / PLAN_DT_S)) + 1
    times = t + PLAN_DT_S * np.arange(samples)
    line = np.column_stack([SPEED_M_S * times, np.full(samples, 0.5 * index),
                            np.zeros(samples)])
    rate = np.tile([SPEED_M_S, 0.0, 0.0], (samples, 1))
    return schema.Trajectory(t, robot, plan_id, "soak", t, PLAN_DT_S, ["x", "y", "heading"],
                             line, rate)


AGENT_PACKAGES = ("agents", "bus", "drivers", "viz")
"""What an agent process imports of the repository (``--baseline`` exports these)."""


def soak(agent_count: int, rate_hz: float, duration_s: float, warmup_s: float,
         folder: Path, control: int = 0, baseline: Path | None = None,
         revision: str = "") -> dict:
    robots = robot_ids(agent_count)
    controls = set(robots[agent_count - control:]) if control else set()
    stack_file = folder / "soak.toml"
    stack_file.write_text(stack_text(robots))
    stack = load_stack(stack_file)
    credentials = RunCredentials.make([p.id for p in stack.processes], folder / "zenoh",
                                      f"tcp/127.0.0.1:{free_loopback_port()}")
    router_file = folder / "router.json5"
    router_file.write_text(json.dumps(router_config_dict(
        credentials, access_control(stack, stand_in_for=["sim", "planner"]))))
    environ = dict(os.environ, OPENBLAS_NUM_THREADS="1", PDMP_PARENT_PID=str(os.getpid()))
    for variable in ("PDMP_ZENOH_CONFIG", "PDMP_ZENOH_CONNECT", "PDMP_ZENOH_LISTEN",
                     "PDMP_ZENOH_MODE", "PDMP_ZENOH_PEER_PORT"):
        environ.pop(variable, None)
    children: list[subprocess.Popen] = []

    def start(command: list[str], user: str | None, log: str,
              extra: dict[str, str] | None = None, cwd: Path | None = None
              ) -> subprocess.Popen:
        env = dict(environ, **(extra or {}))
        if user is not None:
            env["PDMP_ZENOH_CONFIG"] = str(credentials.client_file(user))
        stdout = (subprocess.PIPE if log == "ready"
                  else open(folder / f"{user}.out", "w"))  # an agent's --json report
        child = subprocess.Popen(command, env=env, stdin=subprocess.PIPE, stdout=stdout,
                                 stderr=open(folder / f"{user or 'router'}.log", "wb"), text=True,
                                 cwd=cwd)  # -m agents: the packages of cwd come first
        children.append(child)
        if log == "ready" and child.stdout.readline().strip() != "ready":
            raise RuntimeError(f"{command[:3]} did not start; see {folder}")
        return child

    router = start([sys.executable, "-c", ROUTER, str(router_file)], None, "ready")
    bus = Bus(session_config(credentials.client_file(LAUNCHER_USER), environ={}))
    rate_period = 1.0 / rate_hz
    answered = {robot: bytearray() for robot in robots}  # answered[robot][step] = 1
    floor_answers = [0]
    commands_received = [0]  # every agent's command, start-up included
    lock = threading.Lock()

    def on_command(command: schema.Command) -> None:
        step = int(round(command.stamp / rate_period))
        with lock:
            marks = answered.get(command.robot_id)
            if marks is None:
                return
            commands_received[0] += 1
            if step >= len(marks):
                marks.extend(bytes(step + 1 - len(marks) + 4096))
            marks[step] = 1

    def on_floor(_key: str, _payload: bytes, _t: int) -> None:
        with lock:
            floor_answers[0] += 1

    bus.subscribe(keys.wildcard("robot", "command", NAMESPACE), on_command, schema.Command)
    bus.tap(keys.robot_command(FLOOR_ROBOT, NAMESPACE), on_floor)
    answer = schema.encode(schema.Command(0.0, FLOOR_ROBOT, "velocity", np.zeros(2)))
    floor = start([sys.executable, "-c", FLOOR, keys.robot_state(FLOOR_ROBOT, NAMESPACE),
                   keys.wildcard("planner", "heartbeat", NAMESPACE),
                   keys.robot_command(FLOOR_ROBOT, NAMESPACE), answer.hex(),
                   str(credentials.client_file(f"agent-{FLOOR_ROBOT}"))],
                  f"agent-{FLOOR_ROBOT}", "ready")
    agents = [start([sys.executable, "-m", "agents", "--robot", robot, "--driver", "sim",
                     "--stack", str(stack_file), "--json"], f"agent-{robot}", "log",
                    {ENV_RUNTIME: DEFAULT_RUNTIME} if robot in controls and baseline is None
                    else None, baseline if robot in controls else None)
              for robot in robots]
    heartbeat_key = keys.planner_heartbeat("main", NAMESPACE)
    state_keys = {robot: keys.robot_state(robot, NAMESPACE) for robot in [*robots,
                                                                          FLOOR_ROBOT]}
    try:
        deadline = time.monotonic() + 300
        for robot in robots:  # agents up: each answered a state at t = 0
            while True:
                bus.publish(state_keys[robot], schema.RobotState(
                    0.0, robot, [0, 0, 0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0]))
                time.sleep(0.05)
                with lock:
                    if answered[robot][:1] == b"\x01":
                        break
                if any(agent.poll() is not None for agent in agents):
                    raise RuntimeError(f"an agent exited; see the logs in {folder}")
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the agents did not start; see {folder}")
        with lock:
            for marks in answered.values():
                marks[:] = bytes(len(marks))  # the start-up answers are not counted
            floor_answers[0] = 0
        agent_pids = [agent.pid for agent in agents]
        plan_id = 0

        def publish_plans(t: float) -> None:
            for index, robot in enumerate(robots):
                bus.publish(keys.robot_trajectory(robot, NAMESPACE),
                            plan(robot, index, plan_id, t), block=True)

        publish_plans(0.0)
        wall_start = time.monotonic()
        cpu_start = {pid: cpu_seconds(pid) for pid in [*agent_pids, router.pid, floor.pid]}
        driver_cpu_start = time.process_time()
        rss_warm: dict[int, int] = {}
        rss_period = min(5.0, duration_s / 4)
        next_rss = wall_start + rss_period
        step = 0
        sent = 0
        floor_sent = 0
        stop_at = wall_start + duration_s
        while True:
            now = time.monotonic()
            if now >= stop_at:
                break
            step += 1
            t = step * rate_period
            bus.publish(heartbeat_key, schema.Heartbeat(t, "main", "ok"))
            for index, robot in enumerate(robots):
                bus.publish(state_keys[robot], schema.RobotState(
                    t, robot, [SPEED_M_S * t, 0.5 * index, 0.0], [0, 0, 0, 1],
                    [SPEED_M_S, 0, 0], [0, 0, 0]))
            sent += agent_count
            bus.publish(state_keys[FLOOR_ROBOT], schema.RobotState(
                t, FLOOR_ROBOT, [0, 0, 0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0]))
            floor_sent += 1
            if step % int(round(PLAN_PERIOD_S * rate_hz)) == 0:
                plan_id += 1
                publish_plans(t)
            if now >= next_rss:
                next_rss += rss_period
                if not rss_warm and now - wall_start >= warmup_s:
                    rss_warm = {pid: rss_bytes(pid) for pid in agent_pids}
            delay = wall_start + step * rate_period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        wall = time.monotonic() - wall_start
        cpu = {pid: cpu_seconds(pid) - start for pid, start in cpu_start.items()}
        driver_cpu = time.process_time() - driver_cpu_start
        rss_end = {pid: rss_bytes(pid) for pid in agent_pids}
        if not rss_warm:  # a run too short for a baseline after the warm-up
            rss_warm = dict(rss_end)
        time.sleep(1.0)  # the last commands in flight
        exited = [agent.args[4] for agent in agents if agent.poll() is not None]
    finally:
        for child in children:
            if child.poll() is None and child.stdin is not None:
                child.stdin.close()
        for agent in agents:
            agent.terminate()
        for child in children:
            try:
                child.wait(20)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait(5)
        bus.close()
    with lock:
        counts = {robot: sum(marks[1:step + 1]) for robot, marks in answered.items()}
        floor_count = floor_answers[0]
        received = commands_received[0]
    commands_sent, path_ms = 0, {True: [], False: []}
    runtimes: dict[bool, set[str]] = {True: set(), False: set()}  # as the agents report them
    for robot in robots:  # each agent's own count and its answer's thread CPU, from its report
        lines = (folder / f"agent-{robot}.out").read_text().strip().splitlines()
        own = json.loads(lines[-1]) if lines else {}
        commands_sent += own.get("commands_sent", 0)
        if own.get("state_cycle_cpu_ms") is not None:
            path_ms[robot in controls].append(float(own["state_cycle_cpu_ms"]))
        if own.get("zenoh_runtime") is not None:
            runtimes[robot in controls].add(own["zenoh_runtime"])
    unanswered = sum(step - count for count in counts.values())
    agent_cpu = [cpu[pid] for pid in agent_pids]

    def group_cycle_ms(in_control: bool) -> float:
        """CPU a cycle of the agents in the group (every agent gets a state a step)."""
        group = [cpu[agent.pid] for agent, robot in zip(agents, robots, strict=True)
                 if (robot in controls) == in_control]
        return 1e3 * sum(group) / max(len(group) * step, 1)

    def reported(in_control: bool) -> str | list[str]:
        """The runtime the group's agents say they ran on (a list if they disagree)."""
        values = sorted(runtimes[in_control])
        return values[0] if len(values) == 1 else values

    def path_summary(values: list[float]) -> dict[str, float] | None:
        return {"mean": statistics.mean(values), "max": max(values)} if values else None

    cycle_ms = group_cycle_ms(False)
    control_report = None
    if controls:
        control_ms = group_cycle_ms(True)
        control_report = {"agents": len(controls), "zenoh_runtime": reported(True),
                          "agent_cycle_cpu_ms": control_ms,
                          "agent_path_cycle_cpu_ms": path_summary(path_ms[True])}
        ratio = cycle_ms / control_ms if control_ms else None
        if baseline is None:
            control_report["runtime_cycle_ratio"] = ratio
        else:
            control_report.update(revision=revision, baseline_cycle_ratio=ratio)
    achieved = min(counts.values()) / wall / rate_hz
    growth = max((rss_end[pid] - rss_warm[pid]) / rss_warm[pid] for pid in agent_pids)
    report = {
        "agents": agent_count, "rate_hz": rate_hz, "duration_s": wall, "warmup_s": warmup_s,
        "states_sent": sent, "dropped": unanswered + bus.dropped,
        "unanswered_states": unanswered, "malformed": bus.dropped,
        # of the unanswered states, commands the agents sent that never arrived here
        "agent_commands_sent": commands_sent, "commands_received": received,
        "commands_lost": max(commands_sent - received, 0),
        "achieved_rate_fraction": achieved,
        "offered_rate_fraction": step / wall / rate_hz,
        "rss_growth_fraction": growth,
        "rss_agent_mean_mb": statistics.mean(rss_end.values()) / 2**20,
        "cpu_percent": {
            "total": 100.0 * sum(agent_cpu) / wall,
            "per_agent": {"mean": 100.0 * statistics.mean(agent_cpu) / wall,
                          "max": 100.0 * max(agent_cpu) / wall},
            "router": 100.0 * cpu[router.pid] / wall,
            "driver": 100.0 * driver_cpu / wall,
            "floor": 100.0 * cpu[floor.pid] / wall},
        "agent_cycle_cpu_ms": cycle_ms,
        # of it, the thread that answers a state: decode, decide, encode, hand to Zenoh
        "agent_path_cycle_cpu_ms": path_summary(path_ms[False]),
        "zenoh_runtime": reported(False),
        "control": control_report,
        "transport_floor_cycle_cpu_ms": 1e3 * cpu[floor.pid] / max(floor_sent, 1),
        "floor_unanswered": floor_sent - floor_count,
        "agents_exited": exited,
        "cores": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "target": TARGET,
    }
    report["target_met"] = bool(achieved >= 0.99 and report["dropped"] == 0
                                and growth < 0.05 and cycle_ms < 0.3)
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=16)
    parser.add_argument("--rate", type=float, default=100.0, help="state rate [Hz]")
    parser.add_argument("--duration", type=float, default=600.0,
                        help="seconds of the measured run (default 600)")
    parser.add_argument("--warmup", type=float, default=None,
                        help="seconds before the memory baseline (default: min(60, duration/5))")
    parser.add_argument("--control", type=int, default=0,
                        help="of the agents, how many run on Zenoh's default runtime (or the "
                             "--baseline code), measured apart (default 0)")
    parser.add_argument("--baseline", default="",
                        help="git revision whose code the --control agents run instead")
    args = parser.parse_args(argv)
    refuse_bad(parser, [("--agents", args.agents, ">= 1"), ("--rate", args.rate, "> 0"),
                        ("--duration", args.duration, "> 0")])
    if not 0 <= args.control < args.agents:
        parser.error(f"--control: must be >= 0 and < --agents ({args.agents}), "
                     f"got {args.control!r}")
    if args.baseline and not args.control:
        parser.error("--baseline: needs --control K >= 1 (the agents that run it)")
    warmup = min(60.0, args.duration / 5) if args.warmup is None else args.warmup
    with tempfile.TemporaryDirectory(prefix="pdmp-soak-") as folder:
        baseline = None
        if args.baseline:
            try:
                baseline = export(args.baseline, Path(folder) / "baseline", AGENT_PACKAGES)
            except subprocess.CalledProcessError as error:
                parser.error(f"--baseline: no git revision {args.baseline!r} here "
                             f"({error.stderr.decode(errors='replace').strip()})")
        report = soak(args.agents, args.rate, args.duration, warmup, Path(folder),
                      args.control, baseline, args.baseline)
    print(f"{report['agents']} agents at {report['rate_hz']:g} Hz for "
          f"{report['duration_s']:.0f} s through a router: dropped {report['dropped']} of "
          f"{report['states_sent']}, {100 * report['achieved_rate_fraction']:.1f} % of the rate "
          f"achieved, RSS growth {100 * report['rss_growth_fraction']:.2f} %, agents' CPU "
          f"{report['cpu_percent']['total']:.0f} % of one core, "
          f"{report['agent_cycle_cpu_ms']:.3f} ms a cycle (of it the answering thread "
          f"{(report['agent_path_cycle_cpu_ms'] or {}).get('mean', float('nan')):.3f} ms; "
          f"transport floor {report['transport_floor_cycle_cpu_ms']:.3f} ms); target met: "
          f"{report['target_met']}", file=sys.stderr)
    control = report["control"]
    if control is not None:
        if "revision" in control:
            print(f"beside {control['agents']} agents on the code of {control['revision']}: "
                  f"{control['agent_cycle_cpu_ms']:.3f} ms a cycle; this code over it "
                  f"{control['baseline_cycle_ratio']:.3f}", file=sys.stderr)
        else:
            print(f"beside {control['agents']} agents on Zenoh's default runtime: "
                  f"{control['agent_cycle_cpu_ms']:.3f} ms a cycle; compact over default "
                  f"{control['runtime_cycle_ratio']:.3f}", file=sys.stderr)
    print(json.dumps(report))


if __name__ == "__main__":
    main()
