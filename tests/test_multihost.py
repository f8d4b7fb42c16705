"""Several hosts, for real: network namespaces that the test makes, one per host.

Each host of ``configs/stack/multihost/aerial-transport-multihost.toml`` is a network namespace
(``ip netns add``) joined to a bridge in a "switch" namespace by a veth pair, with the stack
file's private test address (10.231.0.x) on its end; nothing of this is visible outside the
namespaces, and the fixture deletes them all (and ends what it started) whatever happens.
Processes run inside them with ``ip netns exec``: ``pdmp router`` on ``hub`` (mutual TLS,
user/password, the stack's access control), ``pdmp up --host NAME`` on the others, each given
only its host's share of the credentials (``hosts/<host>/``). No router or network is mocked.
Skipped, saying why, where namespaces cannot be made (not root, no ``ip``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bus.security import HOSTS_DIR, RunCredentials, access_control, host_router_config_dict
from bus.stackfile import load_stack, stack_dir
from stack.netns import HostNamespaces, namespaces_unavailable

ROOT = Path(__file__).resolve().parents[1]
STACK = stack_dir() / "multihost" / "aerial-transport-multihost.toml"


class Namespaces(HostNamespaces):
    """:class:`stack.netns.HostNamespaces` whose processes run from the repository root."""

    def run(self, host: str, arguments: list[str], log: Path, **popen) -> subprocess.Popen:
        return super().run(host, arguments, log, cwd=ROOT, **popen)


@pytest.fixture
def hosts(tmp_path):
    """The stack's hosts as namespaces, its credentials (TLS), and the router running on hub."""
    reason = namespaces_unavailable()
    if reason is not None:
        pytest.skip(reason)
    stack = load_stack(STACK)
    credentials = RunCredentials.make_for_stack(stack, tmp_path / "credentials")
    network = Namespaces(stack.hosts)
    try:
        router = network.run("hub", ["-m", "stack", "router", "--stack", str(STACK),
                                     "--credentials", str(_share(credentials, "hub")),
                                     "--json"],
                             tmp_path / "router.log")
        _wait_for_line(tmp_path / "router.log", "pdmp router: listening on", router, 30.0)
        yield stack, credentials, network, router
    finally:
        network.close()


def _share(credentials: RunCredentials, host: str) -> Path:
    """The folder ``pdmp credentials`` made for ``host`` only (what that host is given)."""
    return credentials.directory / HOSTS_DIR / host


def _wait_for_line(log: Path, text: str, child: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in log.read_text():
            return
        if child.poll() is not None:
            break
        time.sleep(0.1)
    raise AssertionError(f"no {text!r} in {log}:\n{log.read_text()}")


# A client process inside a host's namespace: opens a Bus with a client configuration, then
# listens or publishes; prints one JSON object per line.
CLIENT = r'''
import json, sys, time
import numpy as np
from bus import keys, schema
from bus.node import Bus
from bus.session import session_config
config, action, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
try:
    bus = Bus(session_config(config, environ={}))
except Exception as error:
    print(json.dumps({"opened": False, "error": type(error).__name__}), flush=True)
    raise SystemExit(0)
print(json.dumps({"opened": True}), flush=True)
key = keys.robot_trajectory("hexacopter_1")
if action == "listen":
    seen = []
    bus.subscribe(key, lambda message: seen.append(message.plan_id), schema.Trajectory)
    print(json.dumps({"listening": True}), flush=True)
    time.sleep(seconds)
    print(json.dumps({"plan_ids": sorted(set(seen))}), flush=True)
else:
    plan_id = int(action)
    samples = np.zeros((5, 7))
    names = ["x_o", "y_o", "z_o", "psi_o", "eta11", "eta12", "eta21"]
    matched = bus.wait_for_subscribers(key, 10.0)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        bus.publish(key, schema.Trajectory(1.0, "hexacopter_1", plan_id, "transport", 0.0, 0.1,
                                           names, samples, samples))
        time.sleep(0.1)
    print(json.dumps({"published": plan_id, "matched": matched}), flush=True)
bus.close()
'''


def _client(network, tmp_path, host, config, action, seconds, name):
    script = tmp_path / "client.py"
    if not script.exists():  # written once: rewriting it truncates the file under a child
        script.write_text(CLIENT)  # that is still reading it (it then ran an empty script)
    return network.run(host, [str(script), str(config), action, str(seconds)],
                       tmp_path / f"{name}.log", env={**os.environ, "PYTHONPATH": str(ROOT)})


def _lines(child: subprocess.Popen, timeout_s: float) -> list[dict]:
    out, _ = child.communicate(timeout=timeout_s)
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def _config(tmp_path: Path, name: str, tree: dict) -> Path:
    path = tmp_path / f"{name}.json5"
    path.write_text(json.dumps(tree))
    return path


def test_the_multihost_stack_is_aerial_transport_placed_on_hosts():
    placed, single = load_stack(STACK), load_stack("aerial-transport")
    assert [(p.id, p.role, p.command, p.inputs, p.outputs) for p in placed.processes] == [
        (p.id, p.role, p.command, p.inputs, p.outputs) for p in single.processes]
    for table in ("mission_settings", "sim_settings", "planner_settings", "agent_settings"):
        assert getattr(placed, table) == getattr(single, table), table
    assert placed.mission == single.mission and placed.namespace == single.namespace
    assert {p.host for p in placed.processes} == {"ground", "control", "uav1", "uav2"}
    assert placed.router_endpoints == ["tls/10.231.0.1:7447"]


def test_credentials_are_private_and_the_router_holds_certificates_to_users(tmp_path):
    stack = load_stack(STACK)
    credentials = RunCredentials.make_for_stack(stack, tmp_path / "c")
    files = [path for path in credentials.directory.rglob("*")]
    assert all((path.stat().st_mode & 0o777) == (0o700 if path.is_dir() else 0o600)
               for path in files)
    assert credentials.tls is not None and credentials.tls.ca.is_file()
    assert not (credentials.directory / "router-hub.json5").exists()  # a router is no client
    client = json.loads(credentials.client_file("planner").read_text())
    assert client["connect"]["endpoints"] == ["tls/10.231.0.1:7447"]
    assert client["transport"]["link"]["tls"]["enable_mtls"] is True
    router = host_router_config_dict(stack, credentials, "hub")
    subjects = {s["id"]: s for s in router["access_control"]["subjects"]}
    assert subjects["planner"] == {"id": "planner", "usernames": ["planner"],
                                   "cert_common_names": ["planner"]}
    assert router["access_control"] == access_control(stack, certificates=True)
    # a copied folder works where it is now
    moved = Path(shutil.copytree(credentials.directory, tmp_path / "moved"))
    loaded = RunCredentials.load(moved)
    assert json.loads(loaded.client_file("sim").read_text())["transport"]["link"]["tls"][
        "root_ca_certificate"] == str((moved / "tls" / "ca.pem").resolve())


def test_router_over_tls_holds_every_client_to_the_stack(hosts, tmp_path):
    """Router on hub; clients on the other hosts: the planner is heard by the agent, a forger
    with another process's credentials (or a certificate not matching its user) is dropped, a
    client without the run's certificate or password cannot open."""
    stack, credentials, network, _ = hosts
    listener = _client(network, tmp_path, "uav1", credentials.client_file("agent-hexacopter_1"),
                       "listen", 8.0, "listener")
    assert listener.stdout.readline().strip() == '{"opened": true}'
    assert json.loads(listener.stdout.readline()) == {"listening": True}
    tls = credentials.tls
    wrong_cert = credentials.client_config("planner")  # the planner's password, the sim's cert
    wrong_cert["transport"]["link"]["tls"]["connect_certificate"] = str(tls.certificate("sim"))
    wrong_cert["transport"]["link"]["tls"]["connect_private_key"] = str(tls.key("sim"))
    no_password = credentials.client_config("planner")
    del no_password["transport"]["auth"]
    no_certificate = credentials.client_config("planner")
    for field in ("connect_certificate", "connect_private_key"):
        del no_certificate["transport"]["link"]["tls"][field]
    wrong_password = credentials.client_config("planner")
    wrong_password["transport"]["auth"]["usrpwd"]["password"] = "guess"
    plain_tcp = {"mode": "client", "connect": {"endpoints": ["tcp/10.231.0.1:7447"]},
                 "scouting": {"multicast": {"enabled": False}}}
    runs = {
        "planner": ("control", credentials.client_file("planner"), "1"),
        "forger-agent": ("uav2", credentials.client_file("agent-hexacopter_2"), "666"),
        "forger-sim": ("ground", credentials.client_file("sim"), "667"),
        "forger-cert": ("ground", _config(tmp_path, "wrong-cert", wrong_cert), "668"),
    }
    refused = {"no-password": no_password, "no-certificate": no_certificate,
               "wrong-password": wrong_password, "plain-tcp": plain_tcp}
    children = {name: _client(network, tmp_path, host, config, plan, 4.0, name)
                for name, (host, config, plan) in runs.items()}
    for tree in refused.values():  # a node waits a minute for its router; these need not
        tree["connect"]["timeout_ms"] = 5000
    children.update({name: _client(network, tmp_path, "uav2", _config(tmp_path, name, tree),
                                   "669", 4.0, name) for name, tree in refused.items()})
    results = {name: _lines(child, 60.0) for name, child in children.items()}
    heard = _lines(listener, 30.0)[-1]
    assert heard == {"plan_ids": [1]}, (heard, results)
    for name in runs:
        assert results[name][0] == {"opened": True}, (name, results[name])
    for name in refused:
        assert results[name] == [{"opened": False, "error": "ZError"}], (name, results[name])


def _up(network, tmp_path, host, credentials, extra=()):
    return network.run(host, ["-m", "stack", "up", str(STACK), "--host", host, "--credentials",
                              str(_share(credentials, host)), "--speed", "max", "--headless",
                              "--rerun", "none", "--summary", "none", "--timeout", "240",
                              "--log-dir", str(tmp_path / f"logs-{host}"), "--json", *extra],
                       tmp_path / f"up-{host}.log")


def _report(child: subprocess.Popen, timeout_s: float, keep: Path | None = None) -> dict:
    out, _ = child.communicate(timeout=timeout_s)
    lines = [line for line in out.splitlines() if line.startswith("{")]
    assert lines, out
    if keep is not None:
        keep.write_text(lines[-1] + "\n")
    return json.loads(lines[-1])


ON_HOSTS = ("ground", "control", "uav1", "uav2")


@pytest.mark.slow
def test_aerial_transport_on_four_hosts_over_tls_with_access_control(hosts, tmp_path):
    stack, credentials, network, router = hosts
    launchers = {host: _up(network, tmp_path, host, credentials) for host in ON_HOSTS}
    reports = {host: _report(child, 300.0, tmp_path / f"report-{host}.json")
               for host, child in launchers.items()}
    codes = {host: child.returncode for host, child in launchers.items()}
    planner = reports["control"]
    assert planner["success"] is True, (planner, codes)
    assert planner["mission_state"] == "succeeded" and planner["collision_free"] is True
    assert planner["undeclared_keys"] == [] and planner["malformed_reports"] == 0
    for host, report in reports.items():
        assert report["host"] == host and report["secured"] is True
        assert report["processes"] == sorted(p.id for p in stack.processes_on(host))
        assert report["routers"] == ["tls/10.231.0.1:7447"]
        assert report["success"] is True and codes[host] == 0, (host, report)
    assert router.poll() is None  # the router serves on


def _clock_watcher(network, tmp_path, credentials):
    """The launcher's user on hub prints the sim clock (JSON lines) as it goes."""
    script = tmp_path / "clock.py"
    script.write_text(r'''
import json, sys, time
from bus import keys, schema
from bus.node import Bus
from bus.session import session_config
bus = Bus(session_config(sys.argv[1], environ={}))
last = [0.0]
def on_clock(message):
    if message.sim_time_s >= last[0] + 0.5:
        last[0] = message.sim_time_s
        print(json.dumps({"t": message.sim_time_s}), flush=True)
bus.subscribe(keys.clock(), on_clock, schema.Clock)
time.sleep(600)
''')
    return network.run("hub", [str(script), str(credentials.client_file("launcher"))],
                       tmp_path / "clock.log", env={**os.environ, "PYTHONPATH": str(ROOT)})


@pytest.mark.slow
def test_a_cut_link_holds_the_robot_and_the_mission_ends_safely(hosts, tmp_path):
    """uav1's link goes down for 2 s mid-flight: its robot holds (the sim's firmware watchdog
    latches its pose once its commands stop; the agent is marked absent), and the mission then
    resumes or ends without a collision and is not called a success unless it was one."""
    stack, credentials, network, _ = hosts
    watcher = _clock_watcher(network, tmp_path, credentials)
    launchers = {host: _up(network, tmp_path, host, credentials) for host in ON_HOSTS}
    cut_at: list[float] = []

    def cut() -> None:
        for line in watcher.stdout:
            if json.loads(line)["t"] >= 4.0:
                network.set_link("uav1", up=False)
                cut_at.append(time.monotonic())
                time.sleep(2.0)
                network.set_link("uav1", up=True)
                return

    thread = threading.Thread(target=cut, daemon=True)
    thread.start()
    reports = {host: _report(child, 300.0, tmp_path / f"report-{host}.json")
               for host, child in launchers.items()}
    thread.join(5.0)
    assert cut_at, "the mission ended before the cut"
    report = reports["ground"]  # the sim's host: the physics report is the sim's own
    assert report["collision_free"] is True, report
    assert report["watchdog_holds"].get("hexacopter_1", 0) >= 1, report
    assert report["absences"].get("hexacopter_1", 0) >= 1, report
    planner = reports["control"]
    if planner["success"]:
        assert planner["mission_state"] == "succeeded" and planner["evaluation"] is not None
    else:
        assert planner["failure"], planner


# ------------------------------------------------------------------ files and commands, no netns


def _stack_text(**replace: str) -> str:
    text = STACK.read_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


@pytest.mark.parametrize(("old", "new", "message"), [
    ('host = "uav1"\n', '', r"process\[2\]\.host: missing"),
    ('host = "uav1"', 'host = "uav9"', r"process\[2\]\.host: 'uav9' is not a \[hosts\] entry"),
    ('address = "10.231.0.4"', 'address = "10.231.0.999"', r"hosts\.uav1\.address: .* neither"),
    ('address = "10.231.0.4"', 'address = "10.231.0.3"', r"hosts: address '10.231.0.3' given"),
    ('hosts = ["hub"]', 'hosts = ["hub", "ground", "control"]', r"routers\.hosts: one host"),
    ('hosts = ["hub"]', 'hosts = ["moon"]', r"routers\.hosts: 'moon' is not"),
    ("port = 7447", "port = 70000", r"routers\.port: expected an integer in 1\.\.65535"),
    ('protocol = "tls"', 'protocol = "udp"', r"routers\.protocol: must be one of"),
    ("\n[routers]\n", "\n[routerz]\n", r"unknown top-level key\(s\) \['routerz'\]"),
])
def test_a_bad_hosts_or_routers_field_is_refused_by_name(tmp_path, old, new, message):
    path = tmp_path / "bad.toml"
    path.write_text(_stack_text(**{old: new}))
    with pytest.raises(ValueError, match=message):
        load_stack(path)


def test_without_routers_a_placed_stack_is_refused_and_single_host_stacks_are_unchanged(
        tmp_path):
    text = STACK.read_text()
    start, end = text.index("\n[routers]\n"), text.index("\n[mission_settings]")
    path = tmp_path / "no-routers.toml"
    path.write_text(text[:start] + text[end:])
    with pytest.raises(ValueError, match=r"routers: missing"):
        load_stack(path)
    for name in ("aerial-transport", "hang-dry", "tracks"):
        stack = load_stack(name)
        assert not stack.multihost and stack.routers is None and stack.router_endpoints == []
        assert {process.host for process in stack.processes} == {None}


def _pdmp(*arguments: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stack", *arguments], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, check=False)


def test_pdmp_router_refuses_a_bad_config_naming_the_field(tmp_path, capsys):
    from stack.cli import main

    bad = {
        '{mode: "peer", listen: {endpoints: ["tcp/127.0.0.1:0"]}}': "mode: must be \"router\"",
        '{mode: "router", listen: {endpoints: []}}': "listen/endpoints: no endpoint",
        '{mode: "router"}': "listen/endpoints: missing (Zenoh's default listens on every",
        '{mode: "routr"}': ":1:8: unknown variant `routr`",
        '{mode: "router", listen: {endpoints: ["tls/127.0.0.1:0"]}}':
            "transport/link/tls/listen_certificate: a tls/ listener needs it",
        '{mode: "router", listen: {endpoints: ["tcp/127.0.0.1:0"]}, transport: {auth: {usrpwd: '
        '{dictionary_file: "/nonexistent/users.txt"}}}}':
            "transport/auth/usrpwd/dictionary_file: no such file",
        '{mode: "router", listen: {endpoints: ["tcp/127.0.0.1:0"]}, access_control: {enabled: '
        'true, rules: [{id: "r", permission: "allow", flows: ["ingress"], messages: ["put"], '
        'key_exprs: ["a"]}], subjects: [{id: "s", usernames: ["u"]}], policies: [{rules: '
        '["r2"], subjects: ["s"]}]}}': "access_control/policies[0]/rules: unknown id 'r2'",
    }
    for index, (text, message) in enumerate(bad.items()):
        path = tmp_path / f"bad{index}.json5"
        path.write_text(text)
        code = main(["router", "--config", str(path)])  # in process: none of them opens
        error = capsys.readouterr().err
        assert code == 2, (text, error)
        assert message in error, (text, error)
        assert "/root/.cargo" not in error and "Traceback" not in error
    result = _pdmp("router", "--stack", "tracks", "--credentials", str(tmp_path))
    assert result.returncode == 2 and "declares no [hosts]" in result.stderr


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_pdmp_router_serves_until_a_signal_and_stops_cleanly(tmp_path, signum):
    from bus.session import free_loopback_port

    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    config = tmp_path / "router.json5"
    config.write_text(json.dumps({"mode": "router", "listen": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False}}}))
    log = tmp_path / "router.log"
    with open(log, "w") as stream:
        child = subprocess.Popen([sys.executable, "-m", "stack", "router", "--config",
                                  str(config), "--json"], stdout=subprocess.PIPE, stderr=stream,
                                 text=True, cwd=ROOT)
    try:
        _wait_for_line(log, "pdmp router: listening on", child, 30.0)
        import zenoh

        client = zenoh.open(zenoh.Config.from_json5(json.dumps({
            "mode": "client", "connect": {"endpoints": [endpoint]},
            "scouting": {"multicast": {"enabled": False}}})))
        assert [str(zid) for zid in client.info.routers_zid()]
        client.close()
        child.send_signal(signum)
        out, _ = child.communicate(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == 0, log.read_text()
    report = json.loads(out.splitlines()[-1])
    assert report["stopped_by"] == signal.Signals(signum).name
    assert report["listen"] == [endpoint] and report["access_control"] is False


def test_pdmp_credentials_writes_the_folder_and_refuses_a_single_host_stack(tmp_path):
    result = _pdmp("credentials", str(STACK), "--out", str(tmp_path / "c"), "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.splitlines()[-1])
    assert report["tls"] is True and report["routers"] == {"hub": "tls/10.231.0.1:7447"}
    assert "tls/ca.pem" in report["files"] and "tls/router-hub.key" in report["files"]
    assert "router-hub" in report["users"] and "launcher" in report["users"]
    assert report["hosts"]["uav1"]["users"] == ["launcher", "agent-hexacopter_1"]
    assert report["hosts"]["uav1"]["passwords"] == 2  # its own users' only
    assert report["hosts"]["hub"] == {"folder": str(tmp_path / "c" / "hosts" / "hub"),
                                      "users": ["router-hub"],
                                      "passwords": len(report["users"])}  # the dictionary
    result = _pdmp("credentials", "tracks", "--out", str(tmp_path / "d"))
    assert result.returncode == 2 and "declares no [hosts]" in result.stderr
    result = _pdmp("up", str(STACK), "--headless")
    assert result.returncode == 2 and "give --host NAME and --credentials DIR" in result.stderr


MESH_CLIENT = r'''
import json, sys, time
import numpy as np
from bus import keys, schema
from bus.node import Bus
from bus.session import session_config
config, action, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
stop_file = sys.argv[4] if len(sys.argv) > 4 else None
def running():
    import os
    return (time.monotonic() - start < seconds
            and not (stop_file and os.path.exists(stop_file)))
bus = Bus(session_config(config, environ={}))
key = keys.robot_trajectory("hexacopter_1")
start = time.monotonic()
if action == "listen":
    heard = []
    bus.subscribe(key, lambda m: heard.append(round(time.monotonic() - start, 2)),
                  schema.Trajectory)
    print(json.dumps({"listening": True}), flush=True)
    while running():
        time.sleep(0.05)
    print(json.dumps({"heard_at": heard}), flush=True)
else:
    samples = np.zeros((5, 7))
    names = ["x_o", "y_o", "z_o", "psi_o", "eta11", "eta12", "eta21"]
    plan = 0
    while running():
        plan += 1
        bus.publish(key, schema.Trajectory(1.0, "hexacopter_1", plan, "transport", 0.0, 0.1,
                                           names, samples, samples))
        time.sleep(0.1)
bus.close()
'''


@pytest.mark.slow
def test_a_mesh_of_two_routers_loses_no_node_when_either_restarts(tmp_path):
    """Routers on hub and ground connect to each other; the agent (uav1) keeps hearing the
    planner (control) while hub is stopped and restarted, then while ground is stopped."""
    reason = namespaces_unavailable()
    if reason is not None:
        pytest.skip(reason)
    path = tmp_path / "mesh.toml"
    path.write_text(_stack_text(**{'hosts = ["hub"]': 'hosts = ["hub", "ground"]'}))
    stack = load_stack(path)
    credentials = RunCredentials.make_for_stack(stack, tmp_path / "credentials")
    assert json.loads(credentials.client_file("planner").read_text())["connect"][
        "endpoints"] == ["tls/10.231.0.1:7447", "tls/10.231.0.2:7447"]
    script = tmp_path / "mesh_client.py"
    script.write_text(MESH_CLIENT)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    network = Namespaces(stack.hosts)

    def router(host: str, run: int) -> subprocess.Popen:
        log = tmp_path / f"router-{host}-{run}.log"
        child = network.run(host, ["-m", "stack", "router", "--stack", str(path), "--host", host,
                                   "--credentials", str(_share(credentials, host))], log)
        _wait_for_line(log, "pdmp router: listening on", child, 30.0)
        return child

    def stop(child: subprocess.Popen) -> None:
        child.send_signal(signal.SIGTERM)
        assert child.wait(20) == 0

    try:
        hub, ground = router("hub", 0), router("ground", 0)
        # both clients run until the test says stop (router restarts take a variable time
        # under load, so no fixed schedule), at most 120 s
        stop_file = tmp_path / "stop"
        listener = network.run("uav1", [str(script), str(credentials.client_file(
            "agent-hexacopter_1")), "listen", "120", str(stop_file)], tmp_path / "listener.log",
            env=env)
        assert json.loads(listener.stdout.readline()) == {"listening": True}
        start = time.monotonic()
        network.run("control", [str(script), str(credentials.client_file("planner")),
                                "publish", "120", str(stop_file)], tmp_path / "publisher.log",
                    env=env)
        marks = {}
        time.sleep(4.0)
        stop(hub)
        marks["hub_stopped"] = time.monotonic() - start
        time.sleep(4.0)
        hub = router("hub", 1)
        marks["hub_back"] = time.monotonic() - start
        time.sleep(4.0)
        stop(ground)
        marks["ground_stopped"] = time.monotonic() - start
        time.sleep(5.0)
        marks["end"] = time.monotonic() - start
        stop_file.touch()
        heard = _lines(listener, 60.0)[-1]["heard_at"]
    finally:
        network.close()
    # listener and publisher clocks start within a fraction of a second of each other: look
    # for messages well inside each window
    windows = {"both": (1.0, marks["hub_stopped"]),
               "hub down": (marks["hub_stopped"] + 2.5, marks["hub_back"]),
               "hub back": (marks["hub_back"] + 1.0, marks["ground_stopped"]),
               "ground down": (marks["ground_stopped"] + 2.5, marks["end"] - 0.5)}
    for name, (low, high) in windows.items():
        assert high - low > 0.5, (name, marks)
        count = sum(low <= t <= high for t in heard)
        assert count >= 3, (name, marks, count, heard)


def test_host_namespaces_are_made_linked_and_deleted(tmp_path):
    """stack.netns on its own: a host reaches another's TCP port, a pulled link stops it, and
    close() ends the children and deletes every namespace it made."""
    reason = namespaces_unavailable()
    if reason is not None:
        pytest.skip(reason)
    with pytest.raises(ValueError, match="hosts: at least one host"):
        HostNamespaces({})
    network = HostNamespaces({"a": "10.231.9.1", "b": "10.231.9.2"})
    serve = ("import socket\nserver = socket.create_server(('10.231.9.2', 7000))\n"
             "print('up', flush=True)\nwhile True:\n    server.accept()[0].close()\n")
    connect = ("import socket, sys\ntry:\n    socket.create_connection(('10.231.9.2', 7000), "
               "timeout=1.0).close()\nexcept OSError:\n    sys.exit(1)\n")
    try:
        server = network.run("b", ["-c", serve], tmp_path / "server.log")
        assert server.stdout.readline().strip() == "up"

        def reaches() -> bool:
            return subprocess.run([*network.prefix("a"), sys.executable, "-c", connect],
                                  capture_output=True, check=False, timeout=30).returncode == 0

        assert reaches()
        network.set_link("b", up=False)
        assert not reaches()
        network.set_link("b", up=True)
        assert any(reaches() for _ in range(5))  # (a link coming up may take a moment)
    finally:
        network.close()
    assert server.poll() is not None
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(name in listed for name in (*network.names.values(), network.switch))
    network.close()  # twice is fine
