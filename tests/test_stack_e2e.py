"""The stack as real OS processes over Zenoh (headless, lockstep, faster than real time).

- both missions run to completion through ``pdmp up``: success, phase sequence, no collision in
  the physics, tracking error within 5 cm, the bar carried by both vehicles' grippers;
- one run is recorded (MCAP) and logged to Rerun (one merged ``.rrd`` from every process);
- killing the planner makes the agent hold within 200 ms of sim time, a restart resumes;
- every node fed garbage on its input keys keeps running and still does its job;
- no orphan survives Ctrl-C or SIGKILL of the launcher, and a crashing child stops the run.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from bus import keys, schema
from bus.recording import read_recording
from stack.launch import Launcher, LaunchOptions, load_stack
from tests.test_stack_support import Listener
from viz import rerun_command

GROUND_TRACKING_BOUND_M = 0.05
"""Stated tracking-error bound of a ground agent (PI on the base), metres."""
AERIAL_TRACKING_BOUND_M = 0.08
"""Stated tracking-error bound of an aerial agent (position, velocity and acceleration
set-points): the style update between two obstacles steps the reference's acceleration."""


def pdmp(*arguments: str, timeout: float = 240.0) -> tuple[int, dict, str]:
    """Run ``pdmp ARGS --json``; returns (exit code, last-line JSON, stderr).

    ``pdmp up`` saves a Rerun recording and a PNG by default: here into a temporary folder,
    never into the checkout's ``out/``.
    """
    if arguments[:1] == ("up",) and "--out" not in arguments:
        arguments = (*arguments, "--out", tempfile.mkdtemp(prefix="pdmp-up-"))
    result = subprocess.run([sys.executable, "-m", "stack.cli", *arguments, "--json"],
                            capture_output=True, text=True, timeout=timeout, check=False)
    lines = result.stdout.strip().splitlines()
    return result.returncode, json.loads(lines[-1]) if lines else {}, result.stderr


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead for our purpose (its parent has not reaped it yet).
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


# ------------------------------------------------------------------ whole missions


@pytest.mark.slow
def test_tracks_mission_through_every_process_recorded_and_logged_to_rerun(tmp_path):
    record, rrd = tmp_path / "tracks.mcap", tmp_path / "tracks.rrd"
    code, report, stderr = pdmp("up", "tracks", "--headless", "--speed", "max", "--record",
                                str(record), "--rerun", "save", str(rrd), "--log-dir",
                                str(tmp_path / "logs"))
    assert code == 0, (report, stderr[-2000:])
    assert report["success"] is True and report["mission_state"] == "succeeded"
    assert report["phases"] == ["U", "P", "S"]  # a recombined order (demonstrated: P, S, U)
    assert report["phase_sequence"] == ["U", "P", "S"]
    assert report["collision_free"] is True and report["contacts"] == 0
    assert report["lockstep"] is True
    assert report["max_tracking_error_m"]["pioneer"] < GROUND_TRACKING_BOUND_M
    assert report["evaluation"]["lane_clearance_m"] > 0.0  # the driven path stays in its lane
    assert report["goal_error_m"] < 0.15
    assert report["sim_time_s"] > 20.0
    assert set(report["exit_codes"].values()) == {0}
    assert report["undeclared_keys"] == []  # every key seen is an output of the stack file
    assert report["secured"] is True  # its own router, per-run credentials, access control
    users = Path(report["log_dir"]) / "zenoh" / "users.txt"
    assert (users.stat().st_mode & 0o777) == 0o600
    # The recording holds every stream of the run.
    counts: dict[str, int] = {}
    for _, key, payload in read_recording(record):
        counts[key] = counts.get(key, 0) + 1
        schema.decode(payload)
    for key in ("sim/world/clock", "sim/world/obstacles", "robot/pioneer/state",
                "robot/pioneer/command", "robot/pioneer/trajectory", "robot/pioneer/heartbeat",
                "planner/main/phase", "planner/main/heartbeat", "mission/main/status",
                "sim/world/physics"):
        assert counts.get(f"pdmp/{key}", 0) > 0, key
    # Start and two phase switches (plus one per recovery, if a hold ever left it behind).
    assert counts["pdmp/robot/pioneer/trajectory"] == 3 + report["recoveries"]
    # One Rerun recording, with the entities of every process.
    assert report["rerun"] == str(rrd) and rrd.is_file()
    printed = subprocess.run([*rerun_command(), "rrd", "print", str(rrd)], capture_output=True,
                             text=True, timeout=60, check=True).stdout
    for entity in ("/world/robots/pioneer", "/world/robots/pioneer/path", "/world/plans/pioneer",
                   "/planner/phases", "/planner/phase_index", "/agents/pioneer/tracking_error_m",
                   "/agents/pioneer/log"):
        assert entity in printed, entity
    recording_ids = set(re.findall(r'"pdmp-stack",\s*"([0-9a-f-]{36})"', printed))
    assert len(recording_ids) == 1


@pytest.mark.slow
def test_aerial_transport_with_twin_obstacles_carries_the_bar(tmp_path):
    code, report, stderr = pdmp("up", "aerial-transport", "--headless", "--speed", "max",
                                "--log-dir", str(tmp_path / "logs"))
    assert code == 0, (report, stderr[-2000:])
    assert report["success"] is True
    assert report["undeclared_keys"] == []
    assert report["phases"] == ["avoid-over", "avoid-left"]  # over the wall, left of the box
    assert report["replans"] >= 2  # the box appeared, then the phase switch
    # both by the model (configs/aerial-transport-active-wider.toml): the wall by its fresh
    # plan, the box by the learned style update that rejoins the left class's motion
    assert report["plan_methods"] == ["learned", "learned"]
    assert report["collision_free"] is True
    assert report["min_clearance_m"] > 0.05  # physical clearance to the obstacles
    for robot in ("hexacopter_1", "hexacopter_2"):
        assert report["max_tracking_error_m"][robot] < AERIAL_TRACKING_BOUND_M
        # in lockstep the agent's state is the world's: both figures measure the same thing
        assert report["world_tracking_error_m"][robot] < AERIAL_TRACKING_BOUND_M
    bar = report["payloads"]["bar"]
    assert bar["held_by"] == ["hexacopter_1", "hexacopter_2"]
    assert bar["max_grasp_gap_m"] < 0.01  # both grippers held it all the way
    np.testing.assert_allclose(bar["position_m"], [3.0, 0.0, 1.0], atol=0.15)  # carried 6 m
    assert report["evaluation"]["envelope_clearance_m"] > 0.0
    _the_rerun_recording_shows_the_aerial_world(Path(report["rerun"]), report)


def _the_rerun_recording_shows_the_aerial_world(rrd: Path, report: dict) -> None:
    """The run's own ``.rrd`` (``pdmp up``'s default), read back: both obstacles (the box from
    when it appeared), each vehicle's and the bar's links moving, the plans with their
    re-plans, the phases and the clearances the sim measured."""
    from tests.test_viz import rows

    logged = rows(rrd)
    wall, box = logged["/world/obstacles/low_wall"], logged["/world/obstacles/tall_box"]
    assert wall[0]["sim_time_ns"] == 0 and len(box) == 1 and box[0]["sim_time_ns"] > 1e9
    assert box[0]["Boxes3D:half_sizes"][0] == pytest.approx([0.1, 0.9, 0.9])
    for body in ("robots/hexacopter_1", "robots/hexacopter_2", "payloads/bar"):
        entity = f"/world/{body}/body"
        assert len(logged[entity]) > 100, body  # its pose, through the flight
        assert any(name.startswith(entity + "/base_link/") for name in logged), body
        moved = [row["Transform3D:translation"][0] for row in logged[entity]]
        assert np.ptp(np.asarray(moved)[:, 0]) > 5.0, body  # carried 6 m along x
    for robot in ("hexacopter_1", "hexacopter_2"):
        assert len(logged[f"/world/plans/{robot}"]) == 1 + report["replans"]
        assert len(logged[f"/world/robots/{robot}/path"]) > 10
    phases = [row["TextLog:text"][0].split()[2] for row in logged["/planner/phases"]]
    assert phases[-1] == report["phases"][-1] and sorted(set(phases)) == sorted(report["phases"])
    # the sim's clearance of every body, never below what the physics report says
    clearance = [row["Scalars:scalars"][0] for body in ("bar", "hexacopter_1", "hexacopter_2")
                 for row in logged[f"/sim/clearance_m/{body}"]]
    assert len(clearance) > 300
    assert min(clearance) >= report["min_clearance_m"] - 1e-6 > 0.0


@pytest.mark.slow
def test_killing_the_planner_makes_the_agent_hold_and_a_restart_resumes(tmp_path):
    stack = load_stack("tracks")
    launcher = Launcher(stack, LaunchOptions(speed=None, timeout_s=200, log_dir=tmp_path))
    try:
        launcher.start()
        deadline = time.monotonic() + 120
        while (launcher.last_planner_stamp or 0.0) < 4.0:
            assert time.monotonic() < deadline, "the mission did not start"
            time.sleep(0.02)
        launcher.signal_process("planner", signal.SIGKILL)
        assert launcher.wait_process("planner", 10.0) == -signal.SIGKILL
        last_heartbeat = launcher.last_planner_stamp
        hold = None
        while hold is None and time.monotonic() < deadline:
            hold = next((event for event in launcher.agent_events if event["status"] == "holding"
                         and event["stamp"] > last_heartbeat), None)
            time.sleep(0.02)
        assert hold is not None and "planner heartbeat stale" in hold["reason"], (
            last_heartbeat, launcher.agent_events, tmp_path)
        assert hold["stamp"] - last_heartbeat <= 0.2  # sim time
        launcher.start_process("planner")
        outcome = launcher.wait()
        launcher.finish(outcome)
    finally:
        launcher.stop()
    summary = launcher.summary(outcome)
    assert summary["success"] is True, summary["failure"]
    assert summary["resumed"] is True
    assert summary["phases"] == ["U", "P", "S"]
    resumed = [event for event in launcher.agent_events
               if event["status"] == "ok" and event["stamp"] > hold["stamp"]]
    assert resumed, "the agent never tracked again"


# ------------------------------------------------------------------ garbage on the inputs

GARBAGE = [b"", b"\x00" * 64, b"PDMP but not really", b"garbage" * 100]


def garbage_for(valid: bytes, wrong_type: bytes) -> list[bytes]:
    """Random bytes, a truncated message, an unknown version and a message of another type."""
    wrong_version = valid[:6] + (77).to_bytes(2, "little") + valid[8:]
    return [*GARBAGE, valid[: len(valid) // 2], wrong_version, wrong_type]


def test_the_planner_fed_garbage_keeps_running_and_plans(tmp_path):
    stack = load_stack("tracks")
    launcher = Launcher(stack, LaunchOptions(log_dir=tmp_path))
    try:
        launcher.start(only=["planner"])
        bus = launcher.bus
        heartbeats = Listener(bus, keys.planner_heartbeat("main"), schema.Heartbeat)
        trajectories = Listener(bus, keys.robot_trajectory("pioneer"), schema.Trajectory)
        assert heartbeats.wait_for(lambda m: m.status == "starting", 60)
        start = schema.RobotState(0.0, "pioneer", [0, 0, 0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0])
        heartbeat = schema.encode(schema.Heartbeat(0.0, "x", "ok"))
        sent = 0
        for key, valid in ((keys.clock(), schema.encode(schema.Clock(0.0, 0))),
                           (keys.obstacles(), schema.encode(schema.Obstacles(0.0, []))),
                           (keys.robot_state("pioneer"), schema.encode(start))):
            assert bus.wait_for_subscribers(key, 20)
            for payload in garbage_for(valid, heartbeat):
                bus.publish_raw(key, payload, block=True)
                sent += 1
        other = schema.RobotState(0.0, "intruder", [9, 9, 0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0])
        bus.publish_raw(keys.robot_state("pioneer"), schema.encode(other), block=True)
        sent += 1
        trajectory = None
        for _ in range(100):  # valid inputs: the mission starts
            bus.publish(keys.obstacles(), schema.Obstacles(0.0, []), block=True)
            bus.publish(keys.robot_state("pioneer"), start, block=True)
            bus.publish(keys.clock(), schema.Clock(0.0, 0), block=True)
            trajectory = trajectories.wait_for(lambda m: True, 0.2)
            if trajectory is not None:
                break
        assert trajectory is not None and trajectory.phase == "U"
        assert heartbeats.wait_for(lambda m: m.status == "ok", 10)
        assert launcher.processes["planner"].poll() is None  # still running
    finally:
        launcher.stop()
    assert launcher.exit_codes["planner"] == 0
    final = heartbeats.wait_for(lambda m: m.status == "stopping", 10)
    assert json.loads(final.detail)["dropped"] == sent


def test_the_agent_fed_garbage_keeps_running_and_tracks(tmp_path):
    stack = load_stack("tracks")
    launcher = Launcher(stack, LaunchOptions(log_dir=tmp_path))
    try:
        launcher.start(only=["agent-pioneer"])
        bus = launcher.bus
        commands = Listener(bus, keys.robot_command("pioneer"), schema.Command)
        heartbeats = Listener(bus, keys.robot_heartbeat("pioneer"), schema.Heartbeat)
        assert heartbeats.wait_for(lambda m: m.status == "starting", 60)

        def state(t):
            return schema.RobotState(t, "pioneer", [0, 0, 0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0])

        samples = 50
        line = schema.Trajectory(0.01, "pioneer", 0, "U", 0.0, 0.1, ["x", "y", "heading"],
                                 np.column_stack([0.1 * np.arange(samples),
                                                  np.zeros((samples, 2))]),
                                 np.tile([1.0, 0.0, 0.0], (samples, 1)))
        clock = schema.encode(schema.Clock(0.0, 0))
        sent = 0
        for key, valid in ((keys.robot_state("pioneer"), schema.encode(state(0.0))),
                           (keys.robot_trajectory("pioneer"), schema.encode(line)),
                           (keys.planner_heartbeat("main"),
                            schema.encode(schema.Heartbeat(0.0, "main", "ok")))):
            assert bus.wait_for_subscribers(key, 20)
            for payload in garbage_for(valid, clock):
                bus.publish_raw(key, payload, block=True)
                sent += 1
        foreign = schema.Trajectory(0.02, "other", 5, "U", 0.0, 0.1, ["x", "y", "heading"],
                                    np.zeros((2, 3)), np.zeros((2, 3)))
        bus.publish_raw(keys.robot_trajectory("pioneer"), schema.encode(foreign), block=True)
        bus.publish(keys.robot_state("pioneer"), state(0.0), block=True)
        hold = commands.wait_for(lambda m: m.stamp == 0.0, 20)
        assert hold is not None and hold.kind == "hold"
        bus.publish(keys.planner_heartbeat("main"), schema.Heartbeat(0.01, "main", "ok"),
                    block=True)
        bus.publish(keys.robot_trajectory("pioneer"), line, block=True)
        tracking = None
        for step in range(2, 100):
            bus.publish(keys.planner_heartbeat("main"),
                        schema.Heartbeat(0.01 * step, "main", "ok"), block=True)
            bus.publish(keys.robot_state("pioneer"), state(0.01 * step), block=True)
            tracking = commands.wait_for(lambda m: m.kind == "velocity", 0.1)
            if tracking is not None:
                break
        assert tracking is not None and tracking.values[0] > 0.5  # drives forward along +x
        assert launcher.processes["agent-pioneer"].poll() is None
    finally:
        launcher.stop()
    assert launcher.exit_codes["agent-pioneer"] == 0
    final = heartbeats.wait_for(lambda m: m.status == "stopping", 10)
    detail = json.loads(final.detail)
    assert detail["dropped"] == sent and detail["rejected"] == 1


def test_the_simulator_fed_garbage_keeps_running_and_applies_commands(tmp_path):
    stack = load_stack("tracks")
    launcher = Launcher(stack, LaunchOptions(speed=None, log_dir=tmp_path))
    try:
        launcher.start(only=["sim"])
        bus = launcher.bus
        states = Listener(bus, keys.robot_state("pioneer"), schema.RobotState)
        physics = Listener(bus, keys.physics(), schema.PhysicsStatus)
        assert states.wait_for(lambda m: m.stamp == 0.0, 60)  # at its start gate
        command = schema.encode(schema.Command(0.0, "pioneer", "velocity", [0.5, 0.0]))
        heartbeat = schema.encode(schema.Heartbeat(0.0, "main", "ok"))
        status = schema.encode(schema.MissionStatus(0.0, "running"))
        sent = 0
        for key, valid, wrong in (
                (keys.robot_command("pioneer"), command, heartbeat),
                (keys.robot_heartbeat("pioneer"), heartbeat, command),
                (keys.planner_heartbeat("main"), heartbeat, status),
                (keys.mission_status("main"), status, heartbeat)):
            assert bus.wait_for_subscribers(key, 20)
            for payload in garbage_for(valid, wrong):
                bus.publish_raw(key, payload, block=True)
                sent += 1
        # Well-formed but impossible: an unknown robot, a position set-point for a ground robot.
        bus.publish(keys.robot_command("ghost"), schema.Command(0.0, "ghost", "velocity",
                                                                [1.0, 0.0]), block=True)
        aerial = schema.Command(0.0, "pioneer", "position", np.zeros(12))
        bus.publish(keys.robot_command("pioneer"), aerial, block=True)
        time.sleep(0.2)
        # Play planner and agent: the gate opens, the robot drives forward.
        bus.publish(keys.planner_heartbeat("main"), schema.Heartbeat(0.0, "main", "ok"),
                    block=True)
        bus.publish(keys.robot_command("pioneer"),
                    schema.Command(0.0, "pioneer", "velocity", [0.5, 0.0]), block=True)
        moving = states.wait_for(lambda m: m.position_m[0] > 0.05, 60)
        assert moving is not None and moving.stamp > 0.0
        # Its only command goes stale after command_timeout_s (0.5 s): the watchdog stops it
        # about 0.25 m ahead.
        later = states.wait_for(lambda m: m.stamp > 1.5, 60)
        assert 0.15 < later.position_m[0] < 0.35 and abs(later.velocity_m_s[0]) < 0.02
        assert launcher.processes["sim"].poll() is None
        bus.publish(keys.mission_status("main"), schema.MissionStatus(later.stamp, "succeeded"),
                    block=True)
        final = physics.wait_for(lambda m: m.state != "running", 60)
        assert launcher.wait_process("sim", 20) == 0  # it ends by itself
    finally:
        launcher.stop()
    report = final.report
    assert report.state == "succeeded" and report.mission_state == "succeeded"
    assert report.dropped == sent
    # the aerial set-point for a ground robot; the ghost's command never reaches the sim: no
    # process of the stack may write robot/ghost/command, so the run's router drops it
    assert report.command_errors == 1
    assert report.watchdog_holds == {"pioneer": 1}


@pytest.mark.slow
def test_the_stack_runs_as_clients_of_a_router_by_configuration_only(tmp_path):
    import zenoh

    from bus.session import free_loopback_port

    root = Path(__file__).resolve().parents[1] / "configs" / "zenoh"
    port = free_loopback_port()
    router_config = zenoh.Config.from_file(str(root / "router.json5"))
    router_config.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    client = tmp_path / "client.json5"  # configs/zenoh/client.json5, pointed at this router
    client.write_text((root / "client.json5").read_text().replace(
        "tcp/zenoh:7447", f"tcp/127.0.0.1:{port}"))
    # Clients never talk to each other directly: the mission can only succeed through the router.
    with zenoh.open(router_config):
        code, report, stderr = pdmp("up", "tracks", "--headless", "--speed", "max",
                                    "--zenoh-config", str(client))
    assert code == 0, (report, stderr[-2000:])
    assert report["success"] is True and report["phases"] == ["U", "P", "S"]


@pytest.mark.slow
def test_rerun_connect_streams_every_process_into_one_recording(tmp_path):
    from bus.session import free_loopback_port

    port, served = free_loopback_port(), tmp_path / "served.rrd"
    server = subprocess.Popen([*rerun_command(), "--serve-grpc", "--bind", "127.0.0.1",
                               "--port", str(port), "--save", str(served)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        code, report, stderr = pdmp("up", "tracks", "--headless", "--speed", "max", "--rerun",
                                    "connect", f"rerun+http://127.0.0.1:{port}/proxy")
        assert code == 0, (report, stderr[-2000:])
    finally:
        server.send_signal(signal.SIGINT)  # the server finishes its file on Ctrl-C
        server.wait(30)
    printed = subprocess.run([*rerun_command(), "rrd", "print", str(served)],
                             capture_output=True, text=True, timeout=60, check=True).stdout
    for entity in ("/world/robots/pioneer", "/world/plans/pioneer", "/planner/phases",
                   "/agents/pioneer/tracking_error_m"):
        assert entity in printed, entity
    assert len(set(re.findall(r'"pdmp-stack",\s*"([0-9a-f-]{36})"', printed))) == 1


def test_an_agent_joins_a_running_system_with_connect(tmp_path):
    from bus.node import Bus
    from bus.session import free_loopback_port, session_config

    port = free_loopback_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    environ = {key: value for key, value in os.environ.items()
               if not key.startswith("PDMP_ZENOH")}
    # The "running system": one peer listening on its own port (its connect list points at
    # itself so that it reaches nobody else's default rendezvous port).
    with Bus(session_config(listen=[endpoint], connect=[endpoint], environ={})) as bus:
        heartbeats = Listener(bus, keys.robot_heartbeat("scout"), schema.Heartbeat)
        agent = subprocess.Popen([sys.executable, "-m", "stack.cli", "agent", "--robot",
                                  "scout", "--driver", "sim", "--connect", endpoint],
                                 env=environ, stdout=subprocess.DEVNULL,
                                 stderr=open(tmp_path / "agent.log", "wb"))
        try:
            assert heartbeats.wait_for(lambda m: m.status == "starting", 60), (
                (tmp_path / "agent.log").read_text()[-2000:])
        finally:
            agent.terminate()
            assert agent.wait(20) == 0


def test_px4_and_pioneer_agents_refuse_a_bad_robot_url_before_anything_starts():
    # The agents themselves run against the sim's endpoints in tests/test_stack_drivers.py.
    for driver, url, message in (("px4", "udp://127.0.0.1:14540", "deprecated"),
                                 ("pioneer", "http://127.0.0.1:8101", "tcp:// or serial://")):
        code, report, stderr = pdmp("agent", "--robot", "r1", "--driver", driver, "--connect",
                                    url, timeout=60)
        assert code == 2
        assert message in report["error"] and message in stderr


# ------------------------------------------------------------------ no orphans


def start_up(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen, Path, list[int]]:
    """Start ``pdmp up tracks`` in the background; returns it, its stderr file and the pids of
    its three children once they run."""
    stderr_path = tmp_path / "up.stderr"
    with open(stderr_path, "wb") as stderr, open(tmp_path / "up.stdout", "wb") as stdout:
        process = subprocess.Popen(
            [sys.executable, "-m", "stack.cli", "up", "tracks", "--headless", "--speed", "0.5",
             "--log-dir", str(tmp_path / "logs"), "--out", str(tmp_path / "out"), *extra],
            stdout=stdout, stderr=stderr)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        pids = [int(pid) for pid in re.findall(r"started \S+ \(pid (\d+)\)",
                                               stderr_path.read_text())]
        if len(pids) == 3:
            return process, stderr_path, pids
        time.sleep(0.1)
    process.kill()
    raise AssertionError("pdmp up did not start its processes")


def wait_gone(pids: list[int], timeout_s: float = 20.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(alive(pid) for pid in pids):
        time.sleep(0.1)
    return [pid for pid in pids if alive(pid)]


def test_ctrl_c_on_the_launcher_stops_every_process(tmp_path):
    process, _, pids = start_up(tmp_path)
    time.sleep(3.0)  # the children are importing and connecting
    process.send_signal(signal.SIGINT)
    assert process.wait(30) != 0  # interrupted: no success
    assert wait_gone(pids) == []


def test_a_killed_launcher_leaves_no_orphan_and_a_readable_recording(tmp_path):
    record = tmp_path / "cut.mcap"
    process, _, pids = start_up(tmp_path, "--record", str(record))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (
            not record.exists() or sum(1 for _ in read_recording(record)) < 200):
        time.sleep(0.2)
    process.kill()  # SIGKILL: no handler runs; the children notice their parent's death
    process.wait(10)
    assert wait_gone(pids) == []
    messages = list(read_recording(record))  # cut anywhere, still readable up to the cut
    assert len(messages) >= 200
    assert all(schema.decode(payload) is not None for _, _, payload in messages)


def test_a_crashing_process_stops_the_whole_run(tmp_path):
    process, _, pids = start_up(tmp_path, "--json")
    time.sleep(4.0)
    agent = pids[2]  # started in stack order: sim, planner, agent-pioneer
    os.kill(agent, signal.SIGKILL)
    assert process.wait(60) == 1
    assert wait_gone(pids) == []
    report = json.loads((tmp_path / "up.stdout").read_text().strip().splitlines()[-1])
    assert report["success"] is False and report["failure"] == "crashed:agent-pioneer"
    assert report["exit_codes"]["agent-pioneer"] == -signal.SIGKILL
