"""Who may say what: the run's router authenticates every session and enforces the stack file.

Real Zenoh routers and sessions (eclipse-zenoh's own usrpwd authentication and access control),
no mocks: the rules come from ``configs/stack/tracks.toml`` through :mod:`bus.security`.
"""

from __future__ import annotations

import json
import re
import threading
import time

import numpy as np
import pytest
import zenoh

from bus import keys, schema
from bus.node import Bus
from bus.reports import PhysicsReport
from bus.security import (
    LAUNCHER_USER,
    RunCredentials,
    access_control,
    client_config_dict,
    router_config_dict,
)
from bus.session import free_loopback_port, session_config
from bus.stackfile import load_stack

WAIT_S = 3.0


@pytest.fixture
def run(tmp_path):
    """A router for the tracks stack, and a function opening a Bus as one of its users."""
    stack = load_stack("tracks")
    credentials = RunCredentials.make([p.id for p in stack.processes], tmp_path / "zenoh",
                                      f"tcp/127.0.0.1:{free_loopback_port()}")
    router = zenoh.open(zenoh.Config.from_json5(json.dumps(
        router_config_dict(credentials, access_control(stack)))))
    opened: list[Bus] = []

    def as_user(user: str) -> Bus:
        bus = Bus(session_config(credentials.client_file(user), environ={}))
        opened.append(bus)
        return bus

    yield credentials, as_user
    for bus in opened:
        bus.close()
    router.close()


class Inbox:
    def __init__(self, bus: Bus, key: str, msg_type: type) -> None:
        self.messages: list = []
        self.arrived = threading.Event()
        bus.subscribe(key, self._on, msg_type)

    def _on(self, message) -> None:
        self.messages.append(message)
        self.arrived.set()


def trajectory(stamp: float, plan_id: int = 1) -> schema.Trajectory:
    samples = np.zeros((5, 3))
    return schema.Trajectory(stamp, "pioneer", plan_id, "U", 0.0, 0.1, ["x", "y", "heading"],
                             samples, samples)


def test_files_are_private_and_passwords_fresh(tmp_path):
    first = RunCredentials.make(["sim", "planner"], tmp_path / "a", "tcp/127.0.0.1:1")
    second = RunCredentials.make(["sim", "planner"], tmp_path / "b", "tcp/127.0.0.1:1")
    assert set(first.passwords) == {LAUNCHER_USER, "sim", "planner"}
    assert first.passwords["sim"] != second.passwords["sim"]
    assert (first.directory.stat().st_mode & 0o777) == 0o700
    for path in (first.dictionary_file, first.client_file("sim")):
        assert (path.stat().st_mode & 0o777) == 0o600
    assert json.loads(first.client_file("sim").read_text())["transport"]["auth"]["usrpwd"] == {
        "user": "sim", "password": first.passwords["sim"]}
    with pytest.raises(KeyError, match="no credentials"):
        first.client_file("intruder")


def test_a_session_without_the_runs_credentials_cannot_open(run):
    credentials, _ = run
    for config in (
        {"mode": "client", "connect": {"endpoints": [credentials.endpoint]},
         "scouting": {"multicast": {"enabled": False}}},
        {"mode": "peer", "connect": {"endpoints": [credentials.endpoint]},
         "listen": {"endpoints": []}, "scouting": {"multicast": {"enabled": False}}},
        client_config_dict(credentials.endpoint, "planner", "not-the-password"),
        client_config_dict(credentials.endpoint, "intruder", "anything"),
    ):
        try:
            session = zenoh.open(zenoh.Config.from_json5(json.dumps(config)))
        except zenoh.ZError:
            continue
        # a peer may open alone, but reaches nobody: the router refuses its link
        with Bus(session_config(credentials.client_file(LAUNCHER_USER), environ={})) as bus:
            inbox = Inbox(bus, keys.mission_status("main"), schema.MissionStatus)
            time.sleep(0.3)
            session.put(keys.mission_status("main"), schema.encode(
                schema.MissionStatus(1.0, "succeeded", {"forged": True})))
            assert not inbox.arrived.wait(1.0)
        session.close()


def test_only_the_declared_writer_of_a_key_is_heard(run):
    _, as_user = run
    agent, planner, sim, launcher = (as_user(user) for user in (
        "agent-pioneer", "planner", "sim", LAUNCHER_USER))
    plans = Inbox(agent, keys.robot_trajectory("pioneer"), schema.Trajectory)
    status = Inbox(launcher, keys.mission_status("main"), schema.MissionStatus)
    physics = Inbox(launcher, keys.physics(), schema.PhysicsStatus)
    commands = Inbox(sim, keys.wildcard("robot", "command"), schema.Command)
    assert planner.wait_for_subscribers(keys.robot_trajectory("pioneer"), WAIT_S)

    # Forgeries by sessions that hold credentials, but not for these keys: all dropped.
    forger = as_user("agent-pioneer")
    forger.publish(keys.robot_trajectory("pioneer"), trajectory(1e9, plan_id=666))
    forger.publish(keys.mission_status("main"),
                   schema.MissionStatus(1.0, "succeeded", {"goal_error_m": 0.0}))
    as_user("planner").publish(keys.physics(), schema.PhysicsStatus(1.0, PhysicsReport(
        state="succeeded", collision_free=True)))
    as_user("planner").publish(keys.robot_command("pioneer"),
                               schema.Command(1.0, "pioneer", "velocity", [9.0, 0.0]))
    assert not plans.arrived.wait(1.0) and not status.arrived.is_set()
    assert not physics.arrived.is_set() and not commands.arrived.is_set()

    # The declared writers are heard.
    planner.publish(keys.robot_trajectory("pioneer"), trajectory(1.0))
    planner.publish(keys.mission_status("main"), schema.MissionStatus(1.0, "running", {}))
    sim.publish(keys.physics(), schema.PhysicsStatus(1.0, PhysicsReport(state="running")))
    assert agent.wait_for_subscribers(keys.robot_command("pioneer"), WAIT_S)
    agent.publish(keys.robot_command("pioneer"),
                  schema.Command(1.0, "pioneer", "velocity", [0.1, 0.0]))
    for inbox in (plans, status, physics, commands):
        assert inbox.arrived.wait(WAIT_S)
    assert [m.plan_id for m in plans.messages] == [1]
    assert [m.state for m in status.messages] == ["running"]
    assert [m.values[0] for m in commands.messages] == [0.1]


def test_a_process_receives_nothing_beyond_its_inputs(run):
    _, as_user = run
    sim, planner, agent = as_user("sim"), as_user("planner"), as_user("agent-pioneer")
    # the agent's bus is not held to its graph here: the router still sends it nothing
    spy = Inbox(agent, keys.obstacles(), schema.Obstacles)
    reader = Inbox(planner, keys.obstacles(), schema.Obstacles)
    assert sim.wait_for_subscribers(keys.obstacles(), WAIT_S)
    sim.publish(keys.obstacles(), schema.Obstacles(1.0, []))
    assert reader.arrived.wait(WAIT_S)
    assert not spy.arrived.wait(0.5)


# ------------------------------------------------------------------ each host's share


def _names(folder):
    return sorted(str(path.relative_to(folder)) for path in folder.rglob("*"))


def test_each_host_gets_only_its_share(tmp_path):
    from bus.security import HOSTS_DIR
    from bus.stackfile import stack_dir

    stack = load_stack(stack_dir() / "multihost" / "aerial-transport-multihost.toml")
    whole = RunCredentials.make_for_stack(stack, tmp_path / "c")
    shares = whole.directory / HOSTS_DIR
    assert sorted(path.name for path in shares.iterdir()) == sorted(stack.hosts)
    assert _names(shares / "uav1") == [
        "agent-hexacopter_1.json5", "credentials.json", "launcher.json5", "tls",
        "tls/agent-hexacopter_1.key", "tls/agent-hexacopter_1.pem", "tls/ca.pem",
        "tls/launcher.key", "tls/launcher.pem", "users.txt"]
    # the router host: its own certificate and the dictionary of every user, no client file
    assert _names(shares / "hub") == ["credentials.json", "tls", "tls/ca.pem",
                                      "tls/router-hub.key", "tls/router-hub.pem", "users.txt"]
    users = [line.partition(":")[0] for line in (shares / "hub" / "users.txt").read_text()
             .splitlines()]
    assert sorted(users) == sorted(whole.passwords)
    assert (shares / "uav1" / "users.txt").read_text() == "".join(
        f"{user}:{whole.passwords[user]}\n" for user in ("launcher", "agent-hexacopter_1"))
    for path in shares.rglob("*"):
        assert (path.stat().st_mode & 0o777) == (0o700 if path.is_dir() else 0o600), path
        if path.is_file():
            assert "PRIVATE KEY" not in path.read_text() or path.suffix == ".key", path
    assert not any(path.name.startswith("ca.") and path.suffix == ".key"
                   for path in whole.directory.rglob("*"))  # the CA's key is never kept
    uav1 = RunCredentials.load(shares / "uav1")
    assert uav1.host == "uav1" and uav1.own_users == ("launcher", "agent-hexacopter_1")
    client = json.loads(uav1.client_file("agent-hexacopter_1").read_text())
    assert client["transport"]["link"]["tls"]["connect_certificate"] == str(
        (shares / "uav1" / "tls" / "agent-hexacopter_1.pem").resolve())


def test_loading_a_shared_folder_never_leaves_a_client_file_half_written(tmp_path):
    """Each launcher of a several-hosts run loads the credentials folder, which writes the
    client files for where the folder is. With hosts sharing one folder, a truncating write let
    one launcher read an empty ``launcher.json5`` while another wrote it (a fault bench run
    ended 'Empty config file'): a load that changes nothing writes nothing, and one that
    changes a file renames a complete one over it."""
    import shutil

    from bus.stackfile import stack_dir

    stack = load_stack(stack_dir() / "multihost" / "aerial-transport-multihost.toml")
    made = RunCredentials.make_for_stack(stack, tmp_path / "c")
    launcher = made.client_file("launcher")
    before = launcher.stat()
    RunCredentials.load(made.directory)
    after = launcher.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    moved = tmp_path / "moved"
    shutil.copytree(made.directory, moved)  # copied to a host: the paths inside change
    copied = (moved / launcher.name).stat()
    RunCredentials.load(moved)
    rewritten = (moved / launcher.name).stat()
    assert rewritten.st_ino != copied.st_ino  # a new file renamed into place, not truncated
    assert (rewritten.st_mode & 0o777) == 0o600
    config = json.loads((moved / launcher.name).read_text())
    assert config["transport"]["link"]["tls"]["root_ca_certificate"].startswith(str(moved))
    assert not [path for path in moved.iterdir() if path.name.startswith(".")]  # no temporaries


def test_a_user_missing_from_a_share_is_named_with_the_folder(tmp_path):
    import subprocess
    import sys

    from bus.security import HOSTS_DIR, MissingCredentials, host_router_config_dict
    from bus.stackfile import stack_dir

    path = stack_dir() / "multihost" / "aerial-transport-multihost.toml"
    stack = load_stack(path)
    shares = RunCredentials.make_for_stack(stack, tmp_path / "c").directory / HOSTS_DIR
    uav1 = RunCredentials.load(shares / "uav1")
    with pytest.raises(MissingCredentials, match=r"holds no credentials for user 'sim'"):
        uav1.client_file("sim")
    with pytest.raises(ValueError, match=re.escape(str(shares / "uav1"))):
        uav1.client_file("sim")
    # the router needs its share: an agent's has neither its certificate nor the dictionary
    with pytest.raises(ValueError, match=r"no user 'router-hub'"):
        host_router_config_dict(stack, uav1, "hub")
    hub = RunCredentials.load(shares / "hub")
    assert host_router_config_dict(stack, hub, "hub")["transport"]["auth"]["usrpwd"][
        "user"] == "router-hub"

    def pdmp(*arguments):
        return subprocess.run([sys.executable, "-m", "stack", *arguments], capture_output=True,
                              text=True, timeout=60, check=False)

    result = pdmp("up", str(path), "--host", "uav2", "--credentials", str(shares / "uav1"),
                  "--headless")
    assert result.returncode == 2 and "is the share of host 'uav1'" in result.stderr
    # a share without its process's credentials (the manifest says what it holds)
    manifest = shares / "uav1" / "credentials.json"
    tree = json.loads(manifest.read_text())
    manifest.write_text(json.dumps({**tree, "users": ["launcher"]}))
    result = pdmp("up", str(path), "--host", "uav1", "--credentials", str(shares / "uav1"),
                  "--headless")
    assert result.returncode == 2, result.stderr
    assert (f"{shares / 'uav1'} (the share of host 'uav1') holds no credentials for user "
            "'agent-hexacopter_1'") in result.stderr and "Traceback" not in result.stderr
    result = pdmp("router", "--stack", str(path), "--credentials", str(shares / "uav2"),
                  "--host", "hub", "--print-config")
    assert result.returncode == 2 and "no user 'router-hub'" in result.stderr
