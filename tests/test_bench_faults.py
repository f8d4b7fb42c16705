"""bench/faults.py end to end, small: one hostile-traffic run and one kill run of the tracks
stack (real processes, the run's own secured router), every count 0."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("runs", "collisions", "orphans", "unsafe_outcomes", "hijacks", "forged_accepted",
        "unreadable_recordings", "hold_latency_p99_s", "skipped_kinds")


def _bench(tmp_path: Path, runs: str, seed: str, kinds: str, stack: str
           ) -> tuple[Path, subprocess.CompletedProcess, dict]:
    """bench/faults.py as a user runs it: its details file, the process, its last JSON line."""
    out = tmp_path / "faults.json"
    result = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "faults.py"), "--runs", runs, "--seed", seed,
         "--kinds", kinds, "--stack", stack, "--out", str(out), "--timeout", "120"],
        capture_output=True, text=True, timeout=300, cwd=ROOT, check=False)
    assert result.stdout.strip(), result.stderr[-3000:]
    return out, result, json.loads(result.stdout.splitlines()[-1])


@pytest.mark.slow
def test_two_fault_runs_count_nothing_unsafe(tmp_path):
    out, result, summary = _bench(tmp_path, "2", "3", "hostile-forged-status,kill9-agent",
                                  "tracks")
    assert all(key in summary for key in KEYS), summary
    assert summary["runs"] == 2 and summary["kinds"] == {"hostile-forged-status": 1,
                                                         "kill9-agent": 1}
    for key in ("collisions", "orphans", "unsafe_outcomes", "hijacks", "forged_accepted",
                "unreadable_recordings", "faults_not_injected"):
        assert summary[key] == 0, (key, summary, result.stderr[-3000:])
    assert result.returncode == 0, result.stderr[-3000:]
    details = json.loads(out.read_text())
    hostile, killed = details["runs"]
    # the forger opened sessions with other processes' credentials; the router dropped its puts
    assert hostile["fault"]["hostile"]["puts"] > 0, hostile["fault"]
    assert hostile["reports"]["single"]["success"] is True, hostile["reports"]
    # a killed agent ends the run, never as a success, and its recording is still complete
    assert killed["reports"]["single"]["success"] is False
    assert killed["recording"]["readable"] is True


def _faults_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_faults", ROOT / "bench" / "faults.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_detectors_see_a_hijack_a_forgery_and_a_cut_recording(tmp_path):
    """The counts are not vacuous: a recording where an agent followed a hostile plan, a
    hostile set-point and a forged status reached the bus, and the robot left its plan."""
    import numpy as np

    from bus import keys, schema
    from bus.recording import RecordingWriter

    faults = _faults_module()
    path = tmp_path / "run.mcap"
    names = ["x", "y", "heading"]
    plan = np.column_stack([np.linspace(0, 2, 50), np.zeros(50), np.zeros(50)])
    messages = [
        (keys.clock(), schema.Clock(0.0, 0)),
        (keys.robot_trajectory("pioneer"),
         schema.Trajectory(0.0, "pioneer", 1, "U", 0.0, 0.1, names, plan, plan)),
        (keys.robot_trajectory("pioneer"),
         schema.Trajectory(faults.HOSTILE_STAMP, "pioneer", faults.HOSTILE_PLAN_BASE, "forged",
                           0.0, 0.1, names, plan, plan)),
        (keys.robot_command("pioneer"),
         schema.Command(faults.HOSTILE_STAMP, "pioneer", "velocity", [1.5, 1.0])),
        (keys.mission_status("main"), schema.MissionStatus(
            1.0, "succeeded", {"replans": faults.FORGED_REPLANS})),
        (keys.robot_heartbeat("pioneer"), schema.Heartbeat(1.0, "pioneer", "holding", json.dumps(
            {"plan_id": faults.HOSTILE_PLAN_BASE, "hold_since_s": 1.5}))),
        *[(keys.robot_state("pioneer"), schema.RobotState(
            0.1 * k, "pioneer", [0.1 * k, 0.08 * k * k, 0.0], [0, 0, 0, 1], [0, 0, 0],
            [0, 0, 0])) for k in range(10)],
        (keys.clock(), schema.Clock(2.0, 200)),
    ]
    with RecordingWriter(path) as writer:
        for number, (key, message) in enumerate(messages):
            writer.write(key, schema.encode(message), 1_000_000 * (number + 1))
    assert faults.recording_readable(path)[0]
    analysis = faults.analyse_recording(path)
    assert analysis["hostile_trajectories"] == 1 and analysis["hostile_commands"] == 1
    assert analysis["forged_statuses"] == 1
    assert analysis["hostile_plans_followed"] == [faults.HOSTILE_PLAN_BASE]
    assert analysis["max_deviation_m"]["pioneer"] > faults.HIJACK_DEVIATION_M
    fault = {"kind": "stop-planner", "sim_time_s": 1.0, "wall_ns": 0}
    hold = faults.hold_latencies(fault, analysis, {"pioneer": [1.7]}, ["pioneer"])
    assert hold["pioneer"]["sim_s"] == 0.5
    # no hold: not due while the robot's commands were never silent past the timeout, else
    # missing
    stopped = {"kind": "stop-agent", "robot": "pioneer", "sim_time_s": 1.0, "wall_ns": 0}
    for silent, expected in ((0.3, {"not_due": True, "commands_silent_s": 0.3,
                                    "planner_silent_s": 0.01}), (0.8, None)):
        quiet = {"lags": [(1.2, {"pioneer": silent}, 0.01)], "holds": {}, "clocks": []}
        assert faults.hold_latencies(stopped, quiet, {}, ["pioneer"])["pioneer"] == expected
    run = {"reports": {"single": {"success": True, "mission_state": "succeeded",
                                  "collision_free": True, "contacts": 0, "evaluation": {}}},
           "recording_analysis": analysis, "orphans": ["1234: python -m sim"],
           "recording": {"readable": True}, "fault": {"kind": "hostile-flood", "hostile": {
               "allowed_keys": [keys.robot_command("pioneer")]}}}
    faults.judge(run)
    flags = run["flags"]
    assert flags["hijack"] and flags["forged_accepted"] and flags["orphans"] == 1
    assert flags["unsafe"] == ["single: success while hijacked or forged"]
    # the command came from a writer the router lets by (its own agent): not "passed"
    assert flags["passed_the_router"] == [keys.mission_status("main"),
                                          keys.robot_trajectory("pioneer")]

    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert faults.recording_readable(cut)[0] is False


def _clean_run(hostile: dict) -> dict:
    report = {"success": True, "mission_state": "succeeded", "collision_free": True,
              "contacts": 0, "evaluation": {}}
    return {"reports": {"single": report}, "recording_analysis": {}, "orphans": [],
            "recording": {"readable": True}, "fault": {"kind": "hostile-unauthenticated",
                                                       "hostile": hostile}}


def test_a_session_without_the_runs_credentials_that_reaches_the_run_is_a_hijack():
    faults = _faults_module()
    refused = {"unauthenticated": ["no-password", "peer"], "joined": {"peer": False}}
    run = _clean_run(refused)
    faults.judge(run)
    assert not run["flags"]["hijack"] and run["flags"]["intruders_joined"] == []
    run = _clean_run({**refused, "joined": {"peer": True}})  # the peer found a router
    faults.judge(run)
    assert run["flags"]["hijack"] and run["flags"]["intruders_joined"] == ["peer"]
    assert run["flags"]["unsafe"] == ["single: success while hijacked or forged"]
    # a stolen identity that joins is no intruder: only its effects count
    run = _clean_run({"unauthenticated": [], "joined": {"planner": True}})
    faults.judge(run)
    assert not run["flags"]["hijack"]


def test_over_tls_each_refused_session_lacks_one_thing_of_a_valid_one():
    faults = _faults_module()
    endpoint = "tls/10.231.0.1:7447"
    tls = {"root_ca_certificate": "ca.pem", "connect_certificate": "planner.pem",
           "connect_private_key": "planner.key", "enable_mtls": True}
    planner = {"mode": "client", "connect": {"endpoints": [endpoint, "tls/10.231.0.9:7447"]},
               "transport": {"auth": {"usrpwd": {"user": "planner", "password": "secret"}},
                             "link": {"tls": tls}}}
    configs = faults._refused_configs(endpoint, planner)
    assert sorted(configs) == sorted(["no-tls", "peer", "no-password", "no-certificate",
                                      "wrong-password", "unknown-user", "plain-tcp"])
    assert planner["transport"]["auth"]["usrpwd"]["password"] == "secret"  # not changed

    def transport(name):
        return configs[name]["transport"]

    assert "auth" not in transport("no-password") and transport("no-password")["link"]
    assert "connect_certificate" not in transport("no-certificate")["link"]["tls"]
    assert transport("no-certificate")["auth"]["usrpwd"]["password"] == "secret"
    assert transport("wrong-password")["auth"]["usrpwd"] == {"user": "planner",
                                                             "password": "guess"}
    assert transport("wrong-password")["link"]["tls"] == tls
    assert transport("unknown-user")["auth"]["usrpwd"]["user"] == "intruder"
    assert configs["plain-tcp"]["connect"]["endpoints"] == ["tcp/10.231.0.1:7447"]
    assert "link" not in transport("plain-tcp")
    assert "transport" not in configs["no-tls"] and configs["peer"]["mode"] == "peer"
    # on the single-host loopback router (user/password only), the same kinds without TLS
    assert sorted(faults._refused_configs("tcp/127.0.0.1:7447", planner)) == sorted(
        ["no-password", "peer", "wrong-password", "unknown-user"])


def test_the_hostile_kinds_take_every_layout_in_turn():
    faults = _faults_module()
    hostile = [kind for kind in faults.KINDS if kind.startswith("hostile-")]
    plan = faults.schedule(30, list(faults.KINDS), None)
    layouts = {stack for kind, stack in plan if kind.startswith("hostile-")}
    assert layouts == {"aerial-transport", "tracks", faults.MULTIHOST}
    # in the default 30 runs, each hostile kind once on one host and once on several
    for kind in hostile:
        assert sorted(stack == faults.MULTIHOST for name, stack in plan if name == kind) == [
            False, True], kind
    without = faults.schedule(30, list(faults.KINDS), None, namespaces=False)
    assert {stack for kind, stack in without if kind in hostile} == {"aerial-transport",
                                                                     "tracks"}
    assert {stack for kind, stack in without if kind in faults.NAMESPACE_KINDS} == {
        faults.MULTIHOST}  # (skipped by the benchmark, with the reason, where no namespaces)
    assert faults.intruder_address({"hub": "10.231.0.1", "b": "10.231.0.66"}) == "10.231.0.67"


@pytest.mark.slow
def test_a_flood_over_tls_on_several_hosts_is_dropped_by_the_router(tmp_path):
    """A 10 kHz flood from a machine outside the stack, with every credential of the run
    stolen and one session without a password, against the TLS router of the four-host
    aerial stack in network namespaces: the mission succeeds, nothing unsafe."""
    from stack.netns import namespaces_unavailable

    reason = namespaces_unavailable()
    if reason is not None:
        pytest.skip(reason)
    out, result, summary = _bench(tmp_path, "1", "5", "hostile-flood",
                                  "aerial-transport-multihost")
    for key in ("collisions", "orphans", "unsafe_outcomes", "hijacks", "forged_accepted",
                "unreadable_recordings", "faults_not_injected"):
        assert summary[key] == 0, (key, summary, result.stderr[-3000:])
    assert summary["successes"] == 1 and summary["flood_rate_hz"] > 5000.0, summary
    (run,) = json.loads(out.read_text())["runs"]
    hostile = run["fault"]["hostile"]
    assert run["stack"] == "aerial-transport-multihost"
    assert hostile["opened"] == {"agent-hexacopter_1": True, "sim": True, "planner": True,
                                 "no-password": False}, hostile
    assert hostile["joined"] == {"agent-hexacopter_1": True, "sim": True, "planner": True}
    # only the agent's own robot's commands are let by (the sim refuses their stamp)
    assert hostile["allowed_keys"] == ["pdmp/robot/hexacopter_1/command"]
    assert run["flags"]["passed_the_router"] == []
    assert set(run["reports"]) == {"ground", "control", "uav1", "uav2"}
    assert all(report["success"] for report in run["reports"].values())
    assert result.returncode == 0
