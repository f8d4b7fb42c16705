"""Stack benchmark: re-plan latency through the real planner process, and 16 agents at 100 Hz.

1. Re-plan latency. A real planner process (aerial transport) is fed a simulator's traffic by
   this process, which also plays the agent. After the mission has started, each trial publishes
   one step in which the obstacle set changes (a second box appears, or goes again) and measures
   the wall time from publishing that ``Obstacles`` message to the arrival of the new
   ``Trajectory`` here. Beside it, in the same run, the bare Zenoh round trip between this
   process and an echo process (a ``Heartbeat`` out and back; both loopback peers of their own
   port: the run's secured router carries the stack's keys only). Reported: p50/p99 of both and
   ``replan_p99_over_zenoh_rtt`` (re-plan p99 over round-trip p99).
2. Fleet load (``bench/soak.py`` runs it for long, through a secured router). 16 real agent
   processes (``pdmp agent --driver sim``) track a trajectory each
   while this process plays the simulator: 16 ground-truth states every 10 ms (paced, dropping
   under congestion like the live simulator) and the planner's heartbeat. Dropped messages are
   the states that got no command back, plus malformed messages; CPU is the agents' user+system
   time during the run (start-up excluded) over its wall time.

    python bench/stack.py [--duration 60] [--agents 16] [--trials 100]

The last line printed is a JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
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
from bus import keys, schema
from bus.node import Bus
from bus.session import free_loopback_port, session_config
from stack.launch import Launcher, LaunchOptions, load_stack

TALL_BOX = {"name": "tall_box", "box": {"center": [1.4, -0.8, 0.9],
                                        "half_size": [0.1, 0.9, 0.9]}}

ECHO = textwrap.dedent("""
    import sys, threading
    from bus import keys, schema
    from bus.node import Bus
    from bus.session import session_config
    with Bus(session_config()) as bus:
        pong = keys.robot_heartbeat("bench_pong")
        bus.subscribe(keys.robot_heartbeat("bench_ping"),
                      lambda m: bus.publish(pong, schema.Heartbeat(m.stamp, "bench_pong", "ok"),
                                            block=True), schema.Heartbeat)
        print("ready", flush=True)
        sys.stdin.read()
""")


def percentiles(samples_s: list[float]) -> dict[str, float]:
    values = np.asarray(samples_s) * 1e3
    return {"p50_ms": float(np.percentile(values, 50)), "p99_ms": float(np.percentile(values, 99)),
            "max_ms": float(values.max()), "count": int(values.size)}


def zenoh_round_trips(count: int) -> list[float]:
    """Seconds of ``count`` Heartbeat round trips to an echo process, both loopback peers on a
    port of their own: the bare transport. (The launcher's run is secured: its router lets no
    one but the declared writers publish, and bench keys are none of the stack's.)"""
    port = free_loopback_port()
    environ = {key: value for key, value in os.environ.items() if not key.startswith("PDMP_ZENOH")}
    environ["PDMP_ZENOH_PEER_PORT"] = str(port)
    echo = subprocess.Popen([sys.executable, "-c", ECHO], env=environ, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parent.parent)
    bus = Bus(session_config(peer_port=port, environ={}))
    try:
        assert echo.stdout.readline().strip() == "ready"
        arrived = threading.Event()
        bus.subscribe(keys.robot_heartbeat("bench_pong"), lambda _m: arrived.set(),
                      schema.Heartbeat)
        ping = keys.robot_heartbeat("bench_ping")
        if not bus.wait_for_subscribers(ping, 20):
            raise RuntimeError("echo process not reachable")
        samples = []
        for index in range(count + 20):
            arrived.clear()
            started = time.perf_counter()
            bus.publish(ping, schema.Heartbeat(float(index), "bench_ping", "ok"), block=True)
            if not arrived.wait(5.0):
                raise RuntimeError("echo timed out")
            if index >= 20:  # warm-up
                samples.append(time.perf_counter() - started)
        return samples
    finally:
        bus.close()
        echo.stdin.close()
        echo.wait(10)


def replan_latency(trials: int, folder: Path) -> dict:
    stack = load_stack("aerial-transport")
    launcher = Launcher(stack, LaunchOptions(log_dir=folder / "replan"))
    robots = ("hexacopter_1", "hexacopter_2")
    try:
        launcher.start(only=["planner"])
        bus = launcher.bus
        from planner.missions import load_mission

        adapter = load_mission(stack.mission, stack.mission_settings)
        setup = adapter.sim_setup()
        start = np.array(setup.start_pose)
        vehicles = adapter.kinematics.positions(start[None])[0]
        walls = [entry["spec"] for entry in stack.sim_settings["obstacle_timeline"]
                 if entry["t_s"] <= 0.0]
        arrivals: dict[float, float] = {}
        condition = threading.Condition()

        def on_trajectory(message: schema.Trajectory) -> None:
            with condition:
                arrivals.setdefault(message.stamp, time.perf_counter())
                condition.notify_all()

        bus.subscribe(keys.robot_trajectory(robots[0]), on_trajectory, schema.Trajectory)

        def step(t: float, obstacles: list[dict]) -> float:
            published = time.perf_counter()
            bus.publish(keys.obstacles(), schema.Obstacles(t, obstacles), block=True)
            for index, robot in enumerate(robots):
                bus.publish(keys.robot_state(robot), schema.RobotState(
                    t, robot, vehicles[index], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0]), block=True)
            bus.publish(keys.clock(), schema.Clock(t, int(round(t * 100))), block=True)
            return published

        deadline = time.monotonic() + 120
        while 0.0 not in arrivals:  # the mission starts
            if time.monotonic() > deadline:
                raise RuntimeError(f"the planner did not start; see {launcher.log_dir}")
            step(0.0, walls)
            with condition:
                condition.wait(0.2)
        latencies = []
        for trial in range(1, trials + 1):
            t = round(0.02 * trial, 2)
            obstacles = walls + ([TALL_BOX] if trial % 2 else [])
            published = step(t, obstacles)
            with condition:
                if not condition.wait_for(lambda t=t: t in arrivals, 10.0):
                    raise RuntimeError(f"no re-plan at {t}")
                latencies.append(arrivals[t] - published)
    finally:
        launcher.stop()
    round_trips = zenoh_round_trips(max(trials, 200))
    replan, rtt = percentiles(latencies), percentiles(round_trips)
    return {"replan": replan, "zenoh_rtt": rtt,
            "replan_p99_over_zenoh_rtt": replan["p99_ms"] / rtt["p99_ms"]}


def fleet_load(agent_count: int, duration_s: float, folder: Path) -> dict:
    port = free_loopback_port()
    environ = dict(os.environ, PDMP_ZENOH_PEER_PORT=str(port), OPENBLAS_NUM_THREADS="1",
                   PDMP_PARENT_PID=str(os.getpid()))
    for variable in ("PDMP_ZENOH_CONFIG", "PDMP_ZENOH_CONNECT", "PDMP_ZENOH_LISTEN",
                     "PDMP_ZENOH_MODE"):
        environ.pop(variable, None)
    robots = [f"bench_{index:02d}" for index in range(agent_count)]
    received = {robot: set() for robot in robots}
    lock = threading.Lock()
    bus = Bus(session_config(peer_port=port, environ={}))

    def on_command(command: schema.Command) -> None:
        with lock:
            if command.robot_id in received:
                received[command.robot_id].add(round(command.stamp, 2))

    bus.subscribe(keys.wildcard("robot", "command"), on_command, schema.Command)
    agents = [subprocess.Popen([sys.executable, "-m", "stack.cli", "agent", "--robot", robot,
                                "--driver", "sim"], env=environ, stdout=subprocess.DEVNULL,
                               stderr=open(folder / f"{robot}.log", "wb"))
              for robot in robots]
    samples = 1001
    times = np.arange(samples) * 0.1
    sent: dict[str, list[float]] = {robot: [] for robot in robots}
    try:
        for robot in robots:  # agents up: each answered a state
            while True:
                t = 0.0
                bus.publish(keys.robot_state(robot), schema.RobotState(
                    t, robot, [0, 0, 0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0]))
                time.sleep(0.05)
                with lock:
                    if received[robot]:
                        break
                if any(agent.poll() is not None for agent in agents):
                    raise RuntimeError("an agent exited; see the logs in " + str(folder))
        for index, robot in enumerate(robots):
            line = np.column_stack([0.3 * times, np.full(samples, 0.5 * index),
                                    np.zeros(samples)])
            rate = np.tile([0.3, 0.0, 0.0], (samples, 1))
            bus.publish(keys.robot_trajectory(robot), schema.Trajectory(
                0.01, robot, 0, "bench", 0.0, 0.1, ["x", "y", "heading"], line, rate),
                block=True)
        pids = [agent.pid for agent in agents]
        cpu_start = sum(cpu_seconds(pid) for pid in pids)
        wall_start = time.monotonic()
        step = 0
        while time.monotonic() - wall_start < duration_s:
            step += 1
            t = round(step * 0.01, 2)
            bus.publish(keys.planner_heartbeat("main"), schema.Heartbeat(t, "main", "ok"))
            for index, robot in enumerate(robots):
                bus.publish(keys.robot_state(robot), schema.RobotState(
                    t, robot, [0.3 * t, 0.5 * index, 0.0], [0, 0, 0, 1], [0.3, 0, 0],
                    [0, 0, 0]))
                sent[robot].append(t)
            delay = wall_start + step * 0.01 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        wall = time.monotonic() - wall_start
        cpu_s = sum(cpu_seconds(pid) for pid in pids) - cpu_start
        time.sleep(1.0)  # the last commands in flight
    finally:
        for agent in agents:
            agent.terminate()
        for agent in agents:
            agent.wait(20)
        bus.close()
    with lock:
        missing = sum(len(set(stamps) - received[robot]) for robot, stamps in sent.items())
    states = sum(len(stamps) for stamps in sent.values())
    return {"agents": agent_count, "rate_hz": 100, "duration_s": wall, "states_sent": states,
            "dropped": missing + bus.dropped, "unanswered_states": missing,
            "malformed": bus.dropped, "achieved_rate_hz": step / wall,
            "agents_cpu_s": cpu_s, "agents_cpu_percent_of_one_core": 100.0 * cpu_s / wall,
            "cpu_percent_per_agent": 100.0 * cpu_s / wall / agent_count,
            # every state costs one agent one control cycle: decode, decide, encode, publish
            "agent_cycle_cpu_ms": 1e3 * cpu_s / max(states, 1),
            "achieved_rate_fraction": step / wall / 100.0,
            "cores": os.cpu_count()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0,
                        help="seconds of the fleet-load run (default 60)")
    parser.add_argument("--agents", type=int, default=16)
    parser.add_argument("--trials", type=int, default=100, help="re-plan trials")
    args = parser.parse_args()
    refuse_bad(parser, [("--duration", args.duration, "> 0"), ("--agents", args.agents, ">= 1")])
    if args.trials < 2:
        parser.error(f"--trials: must be >= 2, got {args.trials!r}")
    with tempfile.TemporaryDirectory(prefix="pdmp-bench-") as folder:
        replan = replan_latency(args.trials, Path(folder))
        fleet = fleet_load(args.agents, args.duration, Path(folder))
    report = {"replan_latency": replan["replan"], "zenoh_rtt": replan["zenoh_rtt"],
              "replan_p99_over_zenoh_rtt": replan["replan_p99_over_zenoh_rtt"],
              "fleet": fleet,
              "targets": {"fleet.dropped": 0, "fleet.achieved_rate_fraction": ">= 0.99",
                          "fleet.agent_cycle_cpu_ms": "<= 0.3"},
              "met": {"dropped": fleet["dropped"] == 0,
                      "achieved_rate": fleet["achieved_rate_fraction"] >= 0.99,
                      "agent_cycle": fleet["agent_cycle_cpu_ms"] <= 0.3}}
    report["target_met"] = all(report["met"].values())
    latency, rtt = replan["replan"], replan["zenoh_rtt"]
    print(f"re-plan p50 {latency['p50_ms']:.2f} ms, p99 {latency['p99_ms']:.2f} ms; Zenoh RTT "
          f"p50 {rtt['p50_ms']:.3f} ms, p99 {rtt['p99_ms']:.3f} ms; ratio "
          f"{replan['replan_p99_over_zenoh_rtt']:.1f}")
    print(f"{fleet['agents']} agents at 100 Hz for {fleet['duration_s']:.1f} s: dropped "
          f"{fleet['dropped']} of {fleet['states_sent']}, agents' CPU "
          f"{fleet['agents_cpu_percent_of_one_core']:.0f} % of one core, "
          f"{fleet['agent_cycle_cpu_ms']:.2f} ms of CPU a control cycle, "
          f"{100 * fleet['achieved_rate_fraction']:.0f} % of the 100 Hz rate achieved")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
