"""Driver benchmark: set-point to telemetry round trips through the PX4 and Pioneer drivers,
beside the bare loopback round trip, and the CPU of 8 PX4 agents streaming set-points.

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
2. Fleet CPU. 8 PX4 agents: 8 ``Px4Driver`` instances in one process against 8 endpoints in
   another (point-mass vehicles stepped at 100 Hz, as the sim would), each driver sending a
   position set-point and reading its telemetry at 50 Hz for ``--duration`` s. CPU is the
   agents' process user + system time over the streaming window (start-up excluded), in % of one
   core (and per driver); the endpoints' process likewise.

    python bench/drivers.py [--trials 300] [--duration 10] [--agents 8]

The last line printed is a JSON object. No assertion: the numbers are for reading.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

# This script is bench/drivers.py: its own folder must not be on the import path, or `drivers`
# below would be this file instead of the package.
sys.path[:] = [entry for entry in sys.path
               if Path(entry or ".").resolve() != Path(__file__).resolve().parent]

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

    def state(self):  # noqa: ANN201 - sim.px4_endpoint.VehicleKinematics
        from sim.px4_endpoint import VehicleKinematics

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


def _endpoints_child(ports: list[int]) -> None:
    """The sim's side: point-mass vehicles at 100 Hz until stdin closes; prints its CPU."""
    from sim.px4_endpoint import PointMassBody, Px4Endpoint

    bodies = [PointMassBody(position_m=np.array([2.0 * k, 0.0, 2.0])) for k in range(len(ports))]
    endpoints = [Px4Endpoint(f"uav{k}", port, body)
                 for k, (port, body) in enumerate(zip(ports, bodies, strict=True))]
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    print("ready", flush=True)
    start, step = time.monotonic(), 0
    cpu_start, wall_start = time.process_time(), time.monotonic()
    while not stop.is_set():
        step += 1
        now = step * 0.01
        for body, endpoint in zip(bodies, endpoints, strict=True):
            body.step(0.01)
            endpoint.step(now)
        delay = start + now - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    cpu, wall = time.process_time() - cpu_start, time.monotonic() - wall_start
    for endpoint in endpoints:
        endpoint.close()
    print(json.dumps({"cpu_s": cpu, "wall_s": wall,
                      "setpoints": sum(e.stats["setpoints"] for e in endpoints)}), flush=True)


def _agents_child(ports: list[int], duration_s: float, rate_hz: float) -> None:
    """8 agents' drivers: start them all, stream set-points for ``duration_s``; print CPU."""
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
    for driver in drivers:
        driver.close()
    print(json.dumps({"cpu_s": cpu, "wall_s": wall, "started": len(started), "errors": errors,
                      "setpoints_sent": sent, "states_missing": missing,
                      "achieved_rate_hz": tick / wall}), flush=True)


def fleet_cpu(agents: int, duration_s: float, rate_hz: float = 50.0) -> dict:
    ports = [_free_udp_port() for _ in range(agents)]
    while len(set(ports)) < agents:
        ports = [_free_udp_port() for _ in range(agents)]
    environment = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    script = [sys.executable, str(Path(__file__).resolve())]
    endpoints = subprocess.Popen([*script, "--child", "endpoints", "--ports",
                                  ",".join(map(str, ports))], stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, text=True, env=environment)
    try:
        assert endpoints.stdout.readline().strip() == "ready"
        agents_run = subprocess.run([*script, "--child", "agents", "--ports",
                                     ",".join(map(str, ports)), "--duration", str(duration_s),
                                     "--rate", str(rate_hz)], capture_output=True, text=True,
                                    env=environment, timeout=duration_s + 120, check=True)
        agents_report = json.loads(agents_run.stdout.strip().splitlines()[-1])
    finally:
        endpoints.stdin.close()
        endpoints_report = json.loads(endpoints.stdout.read().strip().splitlines()[-1])
        endpoints.wait(20)
    wall = agents_report["wall_s"]
    return {
        "agents": agents, "rate_hz": rate_hz, "duration_s": wall,
        "started": agents_report["started"], "errors": agents_report["errors"],
        "achieved_rate_hz": agents_report["achieved_rate_hz"],
        "setpoints_sent": agents_report["setpoints_sent"],
        "states_missing": agents_report["states_missing"],
        "agents_cpu_percent_of_one_core": 100.0 * agents_report["cpu_s"] / wall,
        "cpu_percent_per_agent": 100.0 * agents_report["cpu_s"] / wall / agents,
        "endpoints_cpu_percent_of_one_core": (100.0 * endpoints_report["cpu_s"]
                                              / endpoints_report["wall_s"]),
        "cores": os.cpu_count(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=300, help="round-trip trials")
    parser.add_argument("--duration", type=float, default=10.0,
                        help="seconds of streaming in the fleet run (default 10)")
    parser.add_argument("--agents", type=int, default=8)
    parser.add_argument("--rate", type=float, default=50.0, help="set-point rate [Hz]")
    parser.add_argument("--child", choices=["endpoints", "agents"], help=argparse.SUPPRESS)
    parser.add_argument("--ports", default="", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        ports = [int(port) for port in args.ports.split(",")]
        if args.child == "endpoints":
            _endpoints_child(ports)
        else:
            _agents_child(ports, args.duration, args.rate)
        return
    if args.trials < 2 or args.duration <= 0 or args.agents < 1 or args.rate <= 0:
        parser.error("need --trials >= 2, --duration > 0, --agents >= 1, --rate > 0")
    trips = round_trips(args.trials)
    fleet = fleet_cpu(args.agents, args.duration, args.rate)
    for name, base in (("px4", "udp"), ("pioneer", "tcp")):
        print(f"{name} set-point -> telemetry p50 {trips[name]['p50_ms']:.3f} ms, p99 "
              f"{trips[name]['p99_ms']:.3f} ms; bare loopback {base} p50 "
              f"{trips[base]['p50_ms']:.3f} ms, p99 {trips[base]['p99_ms']:.3f} ms; ratio p50 "
              f"{trips[name]['p50_ms'] / trips[base]['p50_ms']:.1f}, p99 "
              f"{trips[name]['p99_ms'] / trips[base]['p99_ms']:.1f}")
    print(f"{fleet['agents']} PX4 agents at {fleet['rate_hz']:.0f} Hz for "
          f"{fleet['duration_s']:.1f} s: {fleet['agents_cpu_percent_of_one_core']:.0f} % of one "
          f"core ({fleet['cpu_percent_per_agent']:.1f} % each); endpoints "
          f"{fleet['endpoints_cpu_percent_of_one_core']:.0f} %")
    print(json.dumps({"round_trip": trips, "fleet": fleet}))


if __name__ == "__main__":
    main()
