"""Driver benchmark: set-point to telemetry round trips through the PX4 and Pioneer drivers,
beside the bare loopback round trip, and the CPU of 8 PX4 agent processes at 50 Hz beside that of
8 bare drivers.

1. Round trip. One PX4 endpoint (:mod:`sim.px4_endpoint`) and one Pioneer endpoint
   (:mod:`sim.pioneer_endpoint`), each stepped at 1 kHz in a thread of this process, with a body
   that takes its set-point at once (no dynamics) and telemetry at 1 kHz (LOCAL_POSITION_NED; a
   SIP every 1 ms); :class:`drivers.px4.Px4Driver` and :class:`drivers.pioneer.PioneerDriver`
   connected to them over loopback as in the stack. A trial is the wall time from
   ``driver.send()`` of a new set-point (a position; a forward speed) to the first telemetry
   that shows it (``latest_state``; ``status``). Beside it, interleaved trial by trial in the
   same run: the bare loopback round trip of a 64-byte UDP datagram to an echo thread and back,
   and the same over a TCP connection (``TCP_NODELAY``). Reported: p50/p99 of each and the
   driver-over-loopback ratios (PX4 over UDP, Pioneer over TCP).
2. Fleet CPU, side by side in the same run (``--agents`` 8, ``--rate`` 50 Hz, ``--duration`` s
   of streaming each; start-up excluded). Each against its own endpoints process: 8 PX4
   endpoints (point-mass vehicles hovering 2 m up, stepped at 100 Hz, as the sim would).

   - ``fleet``: 8 real agent processes, as a user runs them: ``python -m stack.cli agent
     --robot bench_NN --driver px4 --connect udpin://127.0.0.1:PORT --kind aerial --stack
     FILE``, FILE being configs/stack/aerial-transport.toml with ``[agent] control_hz`` set to
     the rate (written in a temporary folder; its ``[agent.px4]`` table stays). This process
     stands in for the sim's clock and the planner on the Zenoh bus (a loopback rendezvous of
     its own): the clock and the planner's ``ok`` heartbeat at 100 Hz, and a trajectory per
     robot (a straight line at 0.1 m/s along +x, 2 m up) re-sent twice a second until every
     agent's heartbeat says ``ok`` with its driver in offboard; then the window starts (no
     plans in it). CPU: the agent processes' user + system time over the window (``/proc``),
     in % of one core, per agent and in all.
   - ``drivers_only``: the bare drivers, 8 ``Px4Driver`` instances in one process, each sending
     a position set-point and reading its telemetry at the rate; CPU that process's, per
     driver its eighth. ``agent_over_driver_cpu`` is the fleet's per agent over this.

   Both: the achieved set-point rate per agent (driver), counted at the endpoints
   (SET_POSITION_TARGET_LOCAL_NED taken) over the window, the endpoints' CPU, and errors: an
   endpoint refusing set-points, losing offboard or not in offboard at either end of the
   window; a driver that did not start; in the fleet also an agent that exited, a heartbeat not
   ``ok`` in offboard and a driver event in the window, malformed messages. Every child process
   is ended however the run ends.

    python bench/drivers.py [--trials 300] [--duration 10] [--agents 8]

The last line printed is a JSON object. No assertion: the numbers are for reading.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

# This script is bench/drivers.py: its own folder must not be on the import path, or `drivers`
# below would be this file instead of the package; the repository root leads it (bench._proc).
sys.path[:] = [str(Path(__file__).resolve().parent.parent)] + [
    entry for entry in sys.path if Path(entry or ".").resolve() != Path(__file__).resolve().parent]

from bench._args import refuse_bad  # noqa: E402
from bench._proc import cpu_seconds  # noqa: E402
from drivers.base import (  # noqa: E402
    AerialSetpoint,
    GroundSetpoint,
    aerial_command,
    ground_command,
)


def percentiles(samples_s: list[float]) -> dict[str, float]:
    values = np.asarray(samples_s) * 1e3
    return {"p50_ms": float(np.percentile(values, 50)), "p99_ms": float(np.percentile(values, 99)),
            "max_ms": float(values.max()), "count": int(values.size)}


# ---------------------------------------------------------------- bare loopback


class Echo:
    """A UDP and a TCP echo server on loopback, each served by a thread."""

    def __init__(self) -> None:
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", 0))
        self.tcp_server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.tcp_server.bind(("127.0.0.1", 0))
        self.tcp_server.listen(1)
        self._stop = threading.Event()
        threading.Thread(target=self._serve_udp, daemon=True).start()
        threading.Thread(target=self._serve_tcp, daemon=True).start()
        self.udp_client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp_client.connect(self.udp.getsockname())
        self.tcp_client = socket.create_connection(self.tcp_server.getsockname())
        self.tcp_client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.payload = bytes(64)

    def _serve_udp(self) -> None:
        while not self._stop.is_set():
            try:
                data, address = self.udp.recvfrom(2048)
            except OSError:
                return
            self.udp.sendto(data, address)

    def _serve_tcp(self) -> None:
        try:
            connection, _ = self.tcp_server.accept()
        except OSError:
            return
        connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        while not self._stop.is_set():
            try:
                data = connection.recv(2048)
            except OSError:
                return
            if not data:
                return
            connection.sendall(data)

    def udp_round_trip(self) -> float:
        started = time.perf_counter()
        self.udp_client.send(self.payload)
        self.udp_client.recv(2048)
        return time.perf_counter() - started

    def tcp_round_trip(self) -> float:
        started = time.perf_counter()
        self.tcp_client.sendall(self.payload)
        received = 0
        while received < len(self.payload):
            received += len(self.tcp_client.recv(2048))
        return time.perf_counter() - started

    def close(self) -> None:
        self._stop.set()
        for sock in (self.udp_client, self.tcp_client, self.udp, self.tcp_server):
            sock.close()


# ---------------------------------------------------------------- driver round trips


class TeleportBody:
    """A vehicle body that is wherever its last target was (no dynamics), level, at 2 m."""

    def __init__(self) -> None:
        self.position = np.array([0.0, 0.0, 2.0])

    def state(self):  # noqa: ANN201 - sim.px4_bodies.VehicleKinematics
        from sim.px4_bodies import VehicleKinematics

        return VehicleKinematics(self.position.copy(), np.zeros(3), np.array([0, 0, 0, 1.0]),
                                 np.zeros(3))

    def set_target(self, position_m, velocity_m_s, acceleration_m_s2, yaw_rad) -> None:
        if position_m is not None:
            self.position = np.array(position_m, dtype=float)

    def hold(self) -> None:
        pass


def _step_forever(step, stop: threading.Event, rate_hz: float) -> threading.Thread:
    def run() -> None:
        period, next_wall = 1.0 / rate_hz, time.monotonic()
        start = next_wall
        while not stop.is_set():
            step(time.monotonic() - start)
            next_wall += period
            delay = next_wall - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_wall = time.monotonic()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _wait(condition, timeout_s: float = 2.0) -> bool:
    deadline = time.perf_counter() + timeout_s
    while not condition():
        if time.perf_counter() > deadline:
            return False
        time.sleep(0.0001)
    return True


def round_trips(trials: int, warmup: int = 20) -> dict:
    from drivers.pioneer import PioneerDriver, PioneerSettings
    from drivers.px4 import Px4Driver, Px4DriverSettings
    from sim.pioneer_endpoint import MotionLimits, PioneerEndpoint, UnicycleBody
    from sim.px4_endpoint import Px4Endpoint, Px4EndpointSettings

    stop = threading.Event()
    port = _free_udp_port()
    vehicle = Px4Endpoint("bench_px4", port, TeleportBody(), Px4EndpointSettings(
        position_hz=1000.0, attitude_hz=1000.0))
    instant = MotionLimits(trans_accel_mm_s2=1e7, trans_decel_mm_s2=1e7, rot_accel_deg_s2=1e7,
                           rot_decel_deg_s2=1e7)
    robot = PioneerEndpoint(UnicycleBody(), port=0, name="bench_pioneer", sip_period_s=0.001,
                            limits=instant)
    lock = threading.Lock()

    def step(now: float) -> None:
        with lock:
            vehicle.step(now)
            robot.step(now)

    thread = _step_forever(step, stop, 1000.0)
    echo = Echo()
    px4 = Px4Driver("bench_px4", f"udpin://127.0.0.1:{port}",
                    Px4DriverSettings(telemetry_rate_hz=1000.0, connect_timeout_s=10.0))
    pioneer = PioneerDriver("bench_pioneer", f"tcp://127.0.0.1:{robot.port}",
                            PioneerSettings(min_send_interval_s=0.001))
    samples: dict[str, list[float]] = {"udp": [], "tcp": [], "px4": [], "pioneer": []}
    misses = {"px4": 0, "pioneer": 0}
    try:
        px4.start()
        pioneer.start()
        for trial in range(trials + warmup):
            keep = trial >= warmup
            udp, tcp = echo.udp_round_trip(), echo.tcp_round_trip()
            x = 0.001 * (trial % 500 + 1) * (1 if trial % 2 else -1)
            started = time.perf_counter()
            px4.send(aerial_command(0.0, "bench_px4", AerialSetpoint(
                np.array([x, 0.0, 2.0]), 0.0, np.zeros(3), np.zeros(3), np.zeros(2))))

            def seen(x: float = x) -> bool:
                state = px4.latest_state(0.0)
                return state is not None and abs(state.position_m[0] - x) < 5e-5

            px4_ok = _wait(seen)
            px4_s = time.perf_counter() - started
            speed = 0.1 + 0.001 * (trial % 300)
            started = time.perf_counter()
            pioneer.send(ground_command(0.0, "bench_pioneer", GroundSetpoint(speed, 0.0)))

            def moving(speed: float = speed) -> bool:
                status = pioneer.status()
                return status is not None and abs(status.v_m_s - speed) < 5e-4

            pioneer_ok = _wait(moving)
            pioneer_s = time.perf_counter() - started
            if keep:
                samples["udp"].append(udp)
                samples["tcp"].append(tcp)
                for name, ok, value in (("px4", px4_ok, px4_s), ("pioneer", pioneer_ok,
                                                                  pioneer_s)):
                    if ok:
                        samples[name].append(value)
                    else:
                        misses[name] += 1
            time.sleep(0.003)  # past the Pioneer driver's min_send_interval_s
    finally:
        px4.close()
        pioneer.close()
        stop.set()
        thread.join(5.0)
        vehicle.close()
        robot.close()
        echo.close()
    result = {name: percentiles(values) for name, values in samples.items()}
    result["misses"] = misses
    result["px4_p50_over_udp_p50"] = result["px4"]["p50_ms"] / result["udp"]["p50_ms"]
    result["px4_p99_over_udp_p99"] = result["px4"]["p99_ms"] / result["udp"]["p99_ms"]
    result["pioneer_p50_over_tcp_p50"] = result["pioneer"]["p50_ms"] / result["tcp"]["p50_ms"]
    result["pioneer_p99_over_tcp_p99"] = result["pioneer"]["p99_ms"] / result["tcp"]["p99_ms"]
    result["endpoint_step_hz"] = 1000.0
    return result


# ---------------------------------------------------------------- fleet CPU

ROOT = Path(__file__).resolve().parent.parent
BUS_HZ = 100.0
"""Rate of the clock and of the planner's heartbeats this process publishes [Hz]."""
LINE_SPEED_M_S = 0.1
"""Speed of the straight line each robot's trajectory follows along +x [m/s]."""


def _home(index: int) -> np.ndarray:
    """Where vehicle ``index`` hovers at the start: 2 m apart along x, 2 m up (ENU) [m]."""
    return np.array([2.0 * index, 0.0, 2.0])


def _endpoints_child(ports: list[int]) -> None:
    """The sim's side: point-mass vehicles at 100 Hz until stdin closes. Each ``mark`` line on
    stdin is answered by a JSON line: CPU and wall time so far, and per endpoint the set-points
    taken (SET_POSITION_TARGET_LOCAL_NED), refused, offboard losses and flight mode."""
    import queue

    from sim.px4_bodies import PointMassBody
    from sim.px4_endpoint import Px4Endpoint

    bodies = [PointMassBody(position_m=_home(k)) for k in range(len(ports))]
    endpoints = [Px4Endpoint(f"uav{k}", port, body)
                 for k, (port, body) in enumerate(zip(ports, bodies, strict=True))]
    requests: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        for line in sys.stdin:
            requests.put(line.strip())
        requests.put(None)

    threading.Thread(target=read, daemon=True).start()
    print("ready", flush=True)
    start, step = time.monotonic(), 0
    running = True
    while running:
        step += 1
        now = step * 0.01
        for body, endpoint in zip(bodies, endpoints, strict=True):
            body.step(0.01)
            endpoint.step(now)
        while not requests.empty():
            if requests.get() is None:
                running = False
                break
            print(json.dumps({
                "cpu_s": time.process_time(), "wall_s": time.monotonic(),
                "setpoints": [e.stats["setpoints"] for e in endpoints],
                "rejected": [e.stats["setpoints_rejected"] for e in endpoints],
                "offboard_losses": [e.stats["offboard_losses"] for e in endpoints],
                "modes": [e.flight_mode for e in endpoints]}), flush=True)
        delay = start + now - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    for endpoint in endpoints:
        endpoint.close()


class EndpointsProcess:
    """The endpoints child (``--child endpoints``) on ``ports``; :meth:`mark` snapshots it."""

    def __init__(self, ports: list[int], environment: dict[str, str]) -> None:
        self.ports = ports
        self.process = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--child", "endpoints", "--ports",
             ",".join(map(str, ports))], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True, env=environment)
        if self.process.stdout.readline().strip() != "ready":
            self.close()
            raise RuntimeError("the PX4 endpoints process did not start")

    def mark(self) -> dict:
        self.process.stdin.write("mark\n")
        self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError(f"the PX4 endpoints process exited ({self.process.poll()})")
        return json.loads(line)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.process.stdin.close()
        end_processes([self.process])


def end_processes(processes: list[subprocess.Popen]) -> None:
    """SIGTERM each process still running; SIGKILL those still there 20 s later."""
    running = [process for process in processes if process.poll() is None]
    for process in running:
        process.terminate()
    deadline = time.monotonic() + 20.0
    for process in running:
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(max(deadline - time.monotonic(), 0.1))
        if process.poll() is None:
            process.kill()
            process.wait()


def window_report(first: dict, last: dict, names: list[str], cpu_s: dict[str, float],
                  wall_s: float) -> dict:
    """The numbers both fleet runs share: set-point rates at the endpoints between two marks,
    the CPU of the measured processes (``cpu_s`` per agent or driver, over ``wall_s``) and of
    the endpoints; with the endpoints' own refusals and offboard losses as errors."""
    endpoint_wall = last["wall_s"] - first["wall_s"]
    counts = {name: last["setpoints"][k] - first["setpoints"][k]
              for k, name in enumerate(names)}
    rates = {name: count / endpoint_wall for name, count in counts.items()}
    errors = []
    for k, name in enumerate(names):
        for what in ("rejected", "offboard_losses"):
            if last[what][k] > first[what][k]:
                errors.append(f"{name}: {last[what][k] - first[what][k]} {what} at its endpoint")
        if first["modes"][k] != "offboard" or last["modes"][k] != "offboard":
            errors.append(f"{name}: endpoint in {first['modes'][k]}, then "
                          f"{last['modes'][k]}, not offboard")
    total = sum(cpu_s.values())
    return {
        "duration_s": wall_s, "errors": errors,
        "achieved_rate_hz": rates,
        "achieved_rate_hz_min": min(rates.values()),
        "achieved_rate_hz_mean": sum(rates.values()) / len(rates),
        "setpoints_at_endpoints": sum(counts.values()),
        "cpu_percent_of_one_core": 100.0 * total / wall_s,
        "cpu_percent_per_agent": 100.0 * total / wall_s / len(names),
        "cpu_percent_by_agent": {name: 100.0 * cpu / wall_s for name, cpu in cpu_s.items()},
        "endpoints_cpu_percent_of_one_core": (100.0 * (last["cpu_s"] - first["cpu_s"])
                                              / endpoint_wall),
    }


def free_udp_ports(count: int) -> list[int]:
    ports = [_free_udp_port() for _ in range(count)]
    while len(set(ports)) < count:
        ports = [_free_udp_port() for _ in range(count)]
    return ports


def _drivers_child(ports: list[int], duration_s: float, rate_hz: float) -> None:
    """The bare drivers: start them all in this process, print ``start``, stream set-points
    for ``duration_s``, print the CPU of that window (then close them)."""
    from drivers.px4 import Px4Driver, Px4DriverSettings

    drivers = [Px4Driver(f"uav{k}", f"udpin://127.0.0.1:{port}",
                         Px4DriverSettings(connect_timeout_s=30.0))
               for k, port in enumerate(ports)]
    errors: list[str] = []

    def start(driver: Px4Driver) -> None:
        try:
            driver.start()
        except Exception as error:  # noqa: BLE001 - reported in the JSON
            errors.append(f"{driver.robot_id}: {error}")

    threads = [threading.Thread(target=start, args=(driver,)) for driver in drivers]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    started = [driver for driver in drivers if driver.started]
    homes = {driver.robot_id: driver.latest_state(0.0).position_m.copy() for driver in started}
    period, sent, missing = 1.0 / rate_hz, 0, 0
    print("start", flush=True)
    cpu_start, wall_start = time.process_time(), time.monotonic()
    tick = 0
    while time.monotonic() - wall_start < duration_s:
        tick += 1
        t = tick * period
        for driver in started:
            home = homes[driver.robot_id]
            target = home + 0.5 * np.array([math.cos(t) - 1.0, math.sin(t), 0.0])
            driver.send(aerial_command(t, driver.robot_id, AerialSetpoint(
                target, 0.0, np.zeros(3), np.zeros(3), np.zeros(2))))
            sent += 1
            missing += driver.latest_state(t) is None
        delay = wall_start + tick * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    cpu, wall = time.process_time() - cpu_start, time.monotonic() - wall_start
    print(json.dumps({"cpu_s": cpu, "wall_s": wall, "started": len(started), "errors": errors,
                      "setpoints_sent": sent, "states_missing": missing,
                      "loop_rate_hz": tick / wall}), flush=True)
    for driver in drivers:
        driver.close()


def drivers_only_cpu(count: int, duration_s: float, rate_hz: float = 50.0) -> dict:
    """``count`` bare ``Px4Driver`` instances in one process against ``count`` endpoints."""
    ports = free_udp_ports(count)
    environment = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    endpoints = EndpointsProcess(ports, environment)
    child = None
    try:
        child = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--child",
                                  "drivers", "--ports", ",".join(map(str, ports)), "--duration",
                                  str(duration_s), "--rate", str(rate_hz)],
                                 stdout=subprocess.PIPE, text=True, env=environment)
        if child.stdout.readline().strip() != "start":
            raise RuntimeError(f"the drivers process exited ({child.wait(20)}) before streaming")
        first = endpoints.mark()
        line = child.stdout.readline()
        last = endpoints.mark()
        if not line:
            raise RuntimeError(f"the drivers process exited ({child.wait(20)}) while streaming")
        report = json.loads(line)
        child.wait(60)
    finally:
        if child is not None:
            end_processes([child])
        endpoints.close()
    names = [f"uav{k}" for k in range(count)]
    cpu = {name: report["cpu_s"] / count for name in names}  # one process: shared evenly
    result = {"drivers": count, "rate_hz": rate_hz, "started": report["started"],
              **window_report(first, last, names, cpu, report["wall_s"]),
              "loop_rate_hz": report["loop_rate_hz"],
              "setpoints_sent": report["setpoints_sent"],
              "states_missing": report["states_missing"], "cores": os.cpu_count()}
    result["errors"] = report["errors"] + result["errors"]
    del result["cpu_percent_by_agent"]
    return result


def stack_file(folder: Path, control_hz: float) -> Path:
    """configs/stack/aerial-transport.toml with its ``[agent]`` table's ``control_hz`` set to
    ``control_hz``, written into ``folder``: the agents' ``--stack`` (its ``[agent.px4]``
    table, the planner time-out and hold-then-land of agents flying through PX4, stays)."""
    lines, table = [], ""
    for line in (ROOT / "configs" / "stack" / "aerial-transport.toml").read_text().splitlines():
        stripped = line.split("#", 1)[0].strip()
        if stripped.startswith("["):
            table = stripped
        elif table == "[agent]" and stripped.startswith("control_hz"):
            continue
        lines.append(line)
        if stripped == "[agent]":
            lines.append(f"control_hz = {float(control_hz)!r}")
    if f"control_hz = {float(control_hz)!r}" not in lines:
        raise RuntimeError("aerial-transport.toml has no [agent] table")
    path = folder / "bench-drivers.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


class PlannerStandIn:
    """This process as the sim's clock and the planner, for the agents of ``robots``: the clock
    and the planner's ``ok`` heartbeat at :data:`BUS_HZ`, and while :attr:`planning` is set a
    new plan for every robot twice a second (a straight line at :data:`LINE_SPEED_M_S` along
    +x from its home, 2 m up, level, arm joints at zero; the same line in every plan). Reads
    the agents' heartbeats: the newest per robot in :attr:`latest`, and every one that is not
    ``ok`` in offboard, while :attr:`watching`, in :attr:`problems`."""

    def __init__(self, bus, robots: list[str], horizon_s: float) -> None:  # noqa: ANN001
        from bus import keys, schema
        from bus.reports import AgentDetail

        self.bus, self.robots, self.horizon_s = bus, robots, horizon_s
        self.keys, self.schema, self.detail = keys, schema, AgentDetail
        self.latest: dict[str, tuple[str, dict]] = {}
        self.problems: dict[str, int] = {}  # what was wrong -> how many heartbeats said it
        self.planning, self.watching = threading.Event(), threading.Event()
        self.planning.set()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._plans = 0
        bus.subscribe(keys.wildcard("robot", "heartbeat"), self._on_heartbeat, schema.Heartbeat)
        self._thread = threading.Thread(target=self._run, name="planner-stand-in", daemon=True)
        self._thread.start()

    def _on_heartbeat(self, heartbeat) -> None:  # noqa: ANN001 - bus.schema.Heartbeat
        if heartbeat.node not in self.robots:
            return
        try:
            detail = self.detail.from_json(heartbeat.detail)
            mode = detail.driver.mode if detail.driver else None
            summary = {"mode": mode, "reason": detail.reason,
                       "events": dict(detail.driver.events) if detail.driver else {}}
        except self.schema.MessageError as error:
            summary = {"mode": None, "events": {}, "reason": f"bad detail: {error}"}
        with self._lock:
            self.latest[heartbeat.node] = (heartbeat.status, summary)
            if self.watching.is_set() and (heartbeat.status != "ok"
                                           or summary["mode"] != "offboard"):
                problem = (f"{heartbeat.node}: heartbeat {heartbeat.status} in "
                           f"{summary['mode']} ({summary['reason']})")
                self.problems[problem] = self.problems.get(problem, 0) + 1

    def ready(self) -> list[str]:
        """The robots whose newest heartbeat says ``ok``, driver in offboard."""
        with self._lock:
            return [robot for robot in self.robots if self.latest.get(robot, ("", {}))[0] == "ok"
                    and self.latest[robot][1]["mode"] == "offboard"]

    def events(self) -> dict[str, dict[str, int]]:
        with self._lock:
            return {robot: dict(self.latest.get(robot, ("", {"events": {}}))[1]["events"])
                    for robot in self.robots}

    def _plan(self, t: float) -> None:
        from bus.robots import AERIAL_STATE_NAMES

        times = t + np.arange(0.0, self.horizon_s + 0.25, 0.5)
        self._plans += 1
        for index, robot in enumerate(self.robots):
            positions = np.zeros((times.size, len(AERIAL_STATE_NAMES)))
            positions[:, :3] = _home(index)
            positions[:, 0] += LINE_SPEED_M_S * times
            velocities = np.zeros_like(positions)
            velocities[:, 0] = LINE_SPEED_M_S
            self.bus.publish(self.keys.robot_trajectory(robot), self.schema.Trajectory(
                t, robot, self._plans, "bench", float(times[0]), 0.5, list(AERIAL_STATE_NAMES),
                positions, velocities))

    def _run(self) -> None:
        keys, schema = self.keys, self.schema
        start, step, next_plan = time.monotonic(), 0, 0.0
        while not self._stop.is_set():
            step += 1
            t = round(step / BUS_HZ, 6)
            self.bus.publish(keys.clock(), schema.Clock(t, step))
            self.bus.publish(keys.planner_heartbeat("main"), schema.Heartbeat(t, "main", "ok"))
            if self.planning.is_set() and t >= next_plan:
                self._plan(t)
                next_plan = t + 0.5
            delay = start + step / BUS_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)


def _log_tail(path: Path, lines: int = 5) -> str:
    try:
        return " | ".join(path.read_text(errors="replace").strip().splitlines()[-lines:])
    except OSError:
        return ""


def fleet_cpu(agent_count: int, duration_s: float, rate_hz: float, folder: Path,
              startup_timeout_s: float = 120.0) -> dict:
    """``agent_count`` real agent processes (``pdmp agent --driver px4``), each against its
    endpoint, with this process as their clock and planner; see the module docstring."""
    from bus.node import Bus
    from bus.session import free_loopback_port, session_config

    port = free_loopback_port()
    environ = {name: value for name, value in os.environ.items()
               if not name.startswith(("PDMP_ZENOH_", "PDMP_RERUN_"))}
    environ.update(PDMP_ZENOH_PEER_PORT=str(port), OPENBLAS_NUM_THREADS="1",
                   PDMP_PARENT_PID=str(os.getpid()))
    robots = [f"bench_{index:02d}" for index in range(agent_count)]
    ports = free_udp_ports(agent_count)
    stack = stack_file(folder, rate_hz)
    endpoints = EndpointsProcess(ports, environ)
    agents: list[subprocess.Popen] = []
    bus = stand_in = None
    try:
        bus = Bus(session_config(peer_port=port, environ={}))
        stand_in = PlannerStandIn(bus, robots, startup_timeout_s + duration_s + 60.0)
        for robot, udp_port in zip(robots, ports, strict=True):
            with open(folder / f"{robot}.log", "wb") as log:
                agents.append(subprocess.Popen(
                    [sys.executable, "-m", "stack.cli", "agent", "--robot", robot, "--driver",
                     "px4", "--connect", f"udpin://127.0.0.1:{udp_port}", "--kind", "aerial",
                     "--stack", str(stack)], cwd=ROOT, env=environ, stdout=subprocess.DEVNULL,
                    stderr=log))
        launched = time.monotonic()

        def check_alive() -> None:
            for robot, agent in zip(robots, agents, strict=True):
                if agent.poll() is not None:
                    raise RuntimeError(f"agent {robot} exited ({agent.returncode}): "
                                       f"{_log_tail(folder / f'{robot}.log')}")

        while len(stand_in.ready()) < agent_count:  # every agent tracking, in offboard
            check_alive()
            if time.monotonic() - launched > startup_timeout_s:
                late = sorted(set(robots) - set(stand_in.ready()))
                raise RuntimeError(f"agents {late} not ok in offboard after "
                                   f"{startup_timeout_s:.0f} s: {stand_in.latest}; "
                                   f"{_log_tail(folder / f'{late[0]}.log')}")
            time.sleep(0.05)
        startup_s = time.monotonic() - launched
        stand_in.planning.clear()  # the plan in hand covers the window
        time.sleep(0.6)  # the plans in flight
        events_before = stand_in.events()
        stand_in.watching.set()
        pids = {robot: agent.pid for robot, agent in zip(robots, agents, strict=True)}
        cpu_start = {robot: cpu_seconds(pid) for robot, pid in pids.items()}
        first = endpoints.mark()
        wall_start = time.monotonic()
        while time.monotonic() - wall_start < duration_s:
            check_alive()
            time.sleep(min(0.1, max(duration_s - (time.monotonic() - wall_start), 0.0)))
        cpu = {robot: cpu_seconds(pid) - cpu_start[robot] for robot, pid in pids.items()}
        wall = time.monotonic() - wall_start
        last = endpoints.mark()
        stand_in.watching.clear()
        events_after = stand_in.events()
        check_alive()
    finally:
        end_processes(agents)
        if stand_in is not None:
            stand_in.close()
        if bus is not None:
            bus.close()
        endpoints.close()
    result = {"agents": agent_count, "rate_hz": rate_hz, "started": agent_count,
              "startup_s": startup_s, **window_report(first, last, robots, cpu, wall)}
    for robot in robots:
        for kind, count in events_after[robot].items():
            if count > events_before[robot].get(kind, 0):
                result["errors"].append(f"{robot}: driver event {kind} "
                                        f"x{count - events_before[robot].get(kind, 0)}")
    result["errors"] += [f"{problem} x{count}" for problem, count in stand_in.problems.items()]
    if bus.dropped:
        result["errors"].append(f"{bus.dropped} malformed messages on the bus")
    result.update(agent_pids=list(pids.values()), endpoints_pid=endpoints.process.pid,
                  cores=os.cpu_count())
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=300, help="round-trip trials")
    parser.add_argument("--duration", type=float, default=10.0,
                        help="seconds of streaming in each fleet run (default 10)")
    parser.add_argument("--agents", type=int, default=8)
    parser.add_argument("--rate", type=float, default=50.0,
                        help="set-point rate [Hz]: the agents' control_hz, the drivers' loop")
    parser.add_argument("--child", choices=["endpoints", "drivers"], help=argparse.SUPPRESS)
    parser.add_argument("--ports", default="", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        ports = [int(port) for port in args.ports.split(",")]
        if args.child == "endpoints":
            _endpoints_child(ports)
        else:
            _drivers_child(ports, args.duration, args.rate)
        return
    if args.trials < 2:
        parser.error(f"--trials: must be >= 2, got {args.trials!r}")
    refuse_bad(parser, [("--duration", args.duration, "> 0"), ("--agents", args.agents, ">= 1"),
                        ("--rate", args.rate, "> 0")])
    trips = round_trips(args.trials)
    drivers_only = drivers_only_cpu(args.agents, args.duration, args.rate)
    with tempfile.TemporaryDirectory(prefix="pdmp-bench-drivers-") as folder:
        fleet = fleet_cpu(args.agents, args.duration, args.rate, Path(folder))
    for name, base in (("px4", "udp"), ("pioneer", "tcp")):
        print(f"{name} set-point -> telemetry p50 {trips[name]['p50_ms']:.3f} ms, p99 "
              f"{trips[name]['p99_ms']:.3f} ms; bare loopback {base} p50 "
              f"{trips[base]['p50_ms']:.3f} ms, p99 {trips[base]['p99_ms']:.3f} ms; ratio p50 "
              f"{trips[name]['p50_ms'] / trips[base]['p50_ms']:.1f}, p99 "
              f"{trips[name]['p99_ms'] / trips[base]['p99_ms']:.1f}")
    print(f"{fleet['agents']} PX4 agent processes at {fleet['rate_hz']:.0f} Hz for "
          f"{fleet['duration_s']:.1f} s: {fleet['cpu_percent_of_one_core']:.0f} % of one core "
          f"({fleet['cpu_percent_per_agent']:.1f} % each), set-points "
          f"{fleet['achieved_rate_hz_min']:.1f} Hz or more at every endpoint, "
          f"{len(fleet['errors'])} errors; the bare drivers in one process "
          f"{drivers_only['cpu_percent_of_one_core']:.0f} % "
          f"({drivers_only['cpu_percent_per_agent']:.1f} % each, "
          f"{drivers_only['achieved_rate_hz_min']:.1f} Hz or more); endpoints "
          f"{fleet['endpoints_cpu_percent_of_one_core']:.0f} %")
    print(json.dumps({"round_trip": trips, "fleet": fleet, "drivers_only": drivers_only,
                      "agent_over_driver_cpu": (fleet["cpu_percent_per_agent"]
                                                / drivers_only["cpu_percent_per_agent"])}))


if __name__ == "__main__":
    main()
