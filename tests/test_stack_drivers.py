"""The stack with its robots driven through the real drivers (issue 12), as real OS processes.

The sim serves each robot through a protocol endpoint on a loopback port of its own: a PX4
vehicle over MAVLink (:mod:`sim.px4_endpoint`) or a Pioneer over ARIA/P2OS
(:mod:`sim.pioneer_endpoint`); each agent flies or drives it through :mod:`drivers.px4` or
:mod:`drivers.pioneer`, never through bus commands. Runs are real time (``--speed 1``).

- both missions succeed through ``pdmp up --drivers``, with the success criteria of the direct
  sim driver (``tests/test_stack_e2e.py``), the Pioneer's tracking bound aside (see
  :data:`PIONEER_TRACKING_BOUND_M`);
- an agent started by hand (``pdmp agent --driver pioneer --connect tcp://...``) drives its
  robot against a sim and planner that ``pdmp up --external-agent`` started separately;
- failsafes through the stack: stopping a PX4 agent leaves its vehicle to the vehicle's own
  offboard-loss failsafe (hold, then land), and killing the planner makes a PX4 agent hold,
  then land after ``hold_then_land_s``.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bus import keys, schema
from stack.launch import Launcher, LaunchOptions, load_stack
from stack.launch_drivers import DriverPlan
from tests.test_stack_e2e import AERIAL_TRACKING_BOUND_M, pdmp
from tests.test_stack_support import Listener

PIONEER_TRACKING_BOUND_M = 0.125
"""Tracking bound of a Pioneer agent [m]: half the lane's half-width (0.25 m). It measures
against its own state estimate (10 Hz SIP odometry dead-reckoned over its age, turn rates in
whole deg/s) on a wall-clock loop that shares two cores with the real-time sim: 0.05 m on an idle
machine, 0.092 m seen under CI load, where 0.08 m failed. The ground-truth deviation from the
lane is checked against the sim driver's as well."""

SIM_DRIVER_MAX_DEVIATION_M = 0.10
"""Largest deviation from the lane centre of the tracks mission with the direct sim driver
(0.094 m, ``evaluation.max_deviation_m``), rounded up."""

UP = ("--headless", "--rerun", "none", "--summary", "none")


def assert_driven_through_endpoints(report: dict, driver: str, robots: list[str]) -> None:
    """Every robot had ``driver``, an endpoint URL of its own, and its endpoint was driven."""
    assert report["drivers"] == {robot: driver for robot in robots}
    urls = report["endpoints"]
    scheme = "udpin://127.0.0.1:" if driver == "px4" else "tcp://127.0.0.1:"
    assert sorted(urls) == sorted(robots) and all(url.startswith(scheme) for url in urls.values())
    assert len(set(urls.values())) == len(robots)
    for robot in robots:
        status = report["endpoint_status"][robot]
        assert status["protocol"] == driver and status["url"] == urls[robot]
        if driver == "px4":
            assert status["setpoints"] > 500 and status["offboard_losses"] == 0
        else:
            assert status["packets"] > 500 and status["watchdog_stops"] == 0
    faults = {"link_lost", "refused", "offboard_lost", "disarmed", "stall", "motors_disabled"}
    for robot in robots:  # ("hold" is fine: the trajectory may end before the mission does)
        assert not faults & set(report["driver_events"][robot]), report["driver_events"]


@pytest.mark.slow
def test_aerial_transport_flies_both_vehicles_through_px4_and_lands_them(tmp_path):
    started = time.monotonic()
    code, report, stderr = pdmp("up", "aerial-transport", "--drivers", "px4", *UP, "--log-dir",
                                str(tmp_path / "logs"), timeout=150)
    wall = time.monotonic() - started
    assert code == 0, (report, stderr[-3000:])
    robots = ["hexacopter_1", "hexacopter_2"]
    assert_driven_through_endpoints(report, "px4", robots)
    # The direct sim driver's success criteria (tests/test_stack_e2e.py).
    assert report["success"] is True and report["lockstep"] is False
    assert report["phases"] == ["avoid-over", "avoid-left"]
    assert report["replans"] >= 2
    assert report["collision_free"] is True and report["min_clearance_m"] > 0.05
    for robot in robots:
        # The world's deviation from the reference is held to the aerial bound. The agent's
        # own figure is measured against its estimate from MAVLink telemetry on a wall-clock
        # loop: clock ticks and MAVSDK callbacks queue under load, which it cannot see, so
        # it is reported beside it, not bounded by it (0.06 m on an idle machine, spikes to
        # 0.27 m with a busy core beside the run, when the world saw 0.06 m).
        assert report["world_tracking_error_m"][robot] < AERIAL_TRACKING_BOUND_M
        assert 0.0 < report["max_tracking_error_m"][robot] < 1.0
    bar = report["payloads"]["bar"]
    assert bar["held_by"] == robots and bar["max_grasp_gap_m"] < 0.01
    np.testing.assert_allclose(bar["position_m"], [3.0, 0.0, 1.0], atol=0.15)
    assert report["evaluation"]["envelope_clearance_m"] > 0.0
    # At the mission's end the drivers landed and disarmed the vehicles.
    assert report["driver_finished"] == {robot: "landed and disarmed" for robot in robots}
    assert set(report["exit_codes"].values()) == {0}
    assert wall < 120, wall


@pytest.mark.slow
def test_tracks_drives_the_pioneer_through_aria(tmp_path):
    code, report, stderr = pdmp("up", "tracks", "--drivers", "pioneer", *UP, "--log-dir",
                                str(tmp_path / "logs"), timeout=150)
    assert code == 0, (report, stderr[-3000:])
    assert_driven_through_endpoints(report, "pioneer", ["pioneer"])
    assert report["success"] is True and report["mission_state"] == "succeeded"
    assert report["phases"] == ["U", "P", "S"] and report["phase_sequence"] == ["U", "P", "S"]
    assert report["collision_free"] is True and report["contacts"] == 0
    assert report["max_tracking_error_m"]["pioneer"] < PIONEER_TRACKING_BOUND_M
    assert report["evaluation"]["lane_clearance_m"] > 0.0
    assert report["evaluation"]["max_deviation_m"] < SIM_DRIVER_MAX_DEVIATION_M
    assert report["goal_error_m"] < 0.15
    assert report["sim_time_s"] > 20.0
    assert report["driver_finished"] == {"pioneer": "stopped"}
    assert set(report["exit_codes"].values()) == {0}


def clean_environment() -> dict[str, str]:
    """This process's environment without any Zenoh settings (the agent gets --zenoh)."""
    return {key: value for key, value in os.environ.items() if not key.startswith("PDMP_ZENOH")}


@pytest.mark.slow
def test_an_agent_started_by_hand_drives_its_robot_against_a_separately_started_sim(tmp_path):
    stderr_path, stdout_path = tmp_path / "up.stderr", tmp_path / "up.stdout"
    with open(stderr_path, "wb") as stderr, open(stdout_path, "wb") as stdout:
        up = subprocess.Popen([sys.executable, "-m", "stack.cli", "up", "tracks", "--drivers",
                               "pioneer", "--external-agent", "pioneer", *UP, "--log-dir",
                               str(tmp_path / "logs"), "--json"],
                              stdout=stdout, stderr=stderr, env=clean_environment())
    agent = None
    try:
        deadline, command = time.monotonic() + 60, None
        while command is None:
            assert time.monotonic() < deadline and up.poll() is None, stderr_path.read_text()
            lines = stderr_path.read_text().splitlines()
            for index, line in enumerate(lines[:-1]):
                if "the agent of pioneer is yours to run" in line:
                    command = shlex.split(lines[index + 1])
            time.sleep(0.1)
        # The printed command, as a user would type it in a second terminal: its own
        # credentials for the run's router first (PDMP_ZENOH_CONFIG=FILE), then pdmp agent.
        assignments = {}
        while command and "=" in command[0] and not command[0].startswith("-"):
            name, _, value = command.pop(0).partition("=")
            assignments[name] = value
        assert list(assignments) == ["PDMP_ZENOH_CONFIG"]
        assert command[:7] == ["pdmp", "agent", "--robot", "pioneer", "--driver", "pioneer",
                               "--stack"]
        assert "--connect" in command and "--zenoh" in command
        # One token, so that a negative start is not read as an option.
        origins = [token for token in command if token.startswith("--origin=")]
        assert len(origins) == 1 and len(origins[0].split("=", 1)[1].split(",")) == 3
        url = command[command.index("--connect") + 1]
        assert url.startswith("tcp://127.0.0.1:")
        with open(tmp_path / "agent.stdout", "wb") as agent_out, \
                open(tmp_path / "agent.stderr", "wb") as agent_err:
            agent = subprocess.Popen([sys.executable, "-m", "stack.cli", *command[1:],
                                      "--json"], stdout=agent_out, stderr=agent_err,
                                     env={**clean_environment(), **assignments})
        assert up.wait(150) == 0, (stdout_path.read_text()[-3000:],
                                   (tmp_path / "agent.stderr").read_text()[-3000:])
        assert agent.poll() is None  # the agent outlives the run; it is stopped like any
        agent.send_signal(signal.SIGTERM)
        assert agent.wait(20) == 0
    finally:
        for process in (up, agent):
            if process is not None and process.poll() is None:
                process.kill()
    report = json.loads(stdout_path.read_text().strip().splitlines()[-1])
    assert report["success"] is True and report["phases"] == ["U", "P", "S"]
    assert report["drivers"] == {"pioneer": "pioneer"} and report["endpoints"] == {"pioneer": url}
    assert list(report["external_agents"]) == ["pioneer"]
    assert "agent-pioneer" not in report["exit_codes"]  # not the launcher's
    assert report["max_tracking_error_m"]["pioneer"] < PIONEER_TRACKING_BOUND_M
    agent_report = json.loads((tmp_path / "agent.stdout").read_text().strip().splitlines()[-1])
    assert agent_report["driver"] == "pioneer" and agent_report["url"] == url
    assert agent_report["finished"] == "stopped" and agent_report["driver_events"] == {}


def heartbeat_detail(message: schema.Heartbeat) -> dict:
    return json.loads(message.detail) if message.detail else {}


@pytest.mark.slow
def test_px4_failsafes_a_stopped_agent_and_a_killed_planner(tmp_path):
    stack = load_stack("aerial-transport")
    plan = DriverPlan.make(stack, "px4")
    launcher = Launcher(stack, LaunchOptions(speed=1.0, timeout_s=150, log_dir=tmp_path,
                                             drivers=plan))
    hold_then_land_s = stack.agent_settings["px4"]["hold_then_land_s"]
    planner_timeout_s = stack.agent_settings["px4"]["planner_timeout_s"]
    try:
        launcher.start()
        bus = launcher.bus
        physics = Listener(bus, keys.physics(), schema.PhysicsStatus)
        second = Listener(bus, keys.robot_heartbeat("hexacopter_2"), schema.Heartbeat)
        deadline = time.monotonic() + 90
        while (launcher.last_planner_stamp or 0.0) < 3.0:
            assert time.monotonic() < deadline, "the mission did not start"
            time.sleep(0.02)
        # Stop one agent (SIGTERM: it closes its driver without landing), kill the planner.
        launcher.signal_process("agent-hexacopter_1", signal.SIGTERM)
        launcher.signal_process("planner", signal.SIGKILL)
        assert launcher.wait_process("agent-hexacopter_1", 20) == 0
        assert launcher.wait_process("planner", 10) == -signal.SIGKILL
        last_planner = launcher.last_planner_stamp

        # hexacopter_2's agent: the planner went stale, so it holds, then lands.
        hold = second.wait_for(lambda m: m.status == "holding" and m.stamp > last_planner
                               and "planner heartbeat stale" in heartbeat_detail(m)["reason"], 30)
        assert hold is not None, [heartbeat_detail(m)["reason"] for m in second.messages[-5:]]
        assert hold.stamp - last_planner <= planner_timeout_s + 0.3  # sim time
        land = second.wait_for(lambda m: (heartbeat_detail(m).get("driver_event") or {}).get(
            "kind") == "land", 30)
        assert land is not None, heartbeat_detail(second.messages[-1])
        assert hold_then_land_s - 0.5 <= land.stamp - hold.stamp <= hold_then_land_s + 1.0

        def endpoint(message: schema.PhysicsStatus, robot: str) -> dict:
            return message.report.endpoints.get(robot, {})

        # hexacopter_1: nobody sends set-points; its own offboard-loss failsafe holds it.
        lost = physics.wait_for(lambda m: endpoint(m, "hexacopter_1").get(
            "offboard_losses", 0) >= 1, 20)
        assert lost is not None and endpoint(lost, "hexacopter_1")["mode"] in ("hold", "land")
        # ... and both vehicles end up on the ground, disarmed.
        down = physics.wait_for(lambda m: all(
            endpoint(m, robot).get("armed") is False and endpoint(m, robot).get("landed")
            for robot in ("hexacopter_1", "hexacopter_2")), 40)
        assert down is not None, [endpoint(physics.messages[-1], r) for r in ("hexacopter_1",
                                                                               "hexacopter_2")]
        assert endpoint(down, "hexacopter_2")["offboard_losses"] == 0  # its agent landed it
        assert launcher.processes["sim"].poll() is None  # the sim ran on all along
    finally:
        launcher.stop()
    assert launcher.exit_codes["agent-hexacopter_2"] == 0
    events = heartbeat_detail(second.messages[-1])["driver"]["events"]
    assert events.get("land") == 1 and events.get("hold", 0) >= 1


def test_up_refuses_drivers_that_do_not_fit_and_lockstep_with_endpoints(tmp_path):
    for arguments, message in ((["--drivers", "pioneer"], "has no ground robot"),
                               (["--drivers", "px4", "--speed", "max"], "real-time factor"),
                               (["--external-agent", "ghost"], "no agent for")):
        code, report, stderr = pdmp("up", "aerial-transport", *UP, "--log-dir",
                                    str(tmp_path / "logs"), *arguments, timeout=60)
        assert code == 2, (report, stderr[-2000:])
        assert message in report["error"]
    assert not Path(tmp_path / "logs").exists() or not any(Path(tmp_path / "logs").iterdir())
