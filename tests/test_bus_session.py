"""Session configuration, and real Zenoh traffic: in-process peers, a router with clients,
three OS processes with no router, and a subscriber that survives garbage."""

import json
import logging
import os
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
import zenoh

from bus import keys, schema
from bus.node import ZENOH_ENCODING, Bus
from bus.session import (
    COMPACT_RUNTIME,
    DEFAULT_PEER_PORT,
    ENV_RUNTIME,
    default_config_dict,
    describe,
    free_loopback_port,
    parse_endpoints,
    session_config,
    use_compact_runtime,
)

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "zenoh"
WAIT_S = 10.0  # upper bound for a message to arrive; never reached when things work


def state(robot_id: str = "r1", stamp: float = 1.0) -> schema.RobotState:
    return schema.RobotState(
        stamp,
        robot_id,
        [1.0, 2.0, 3.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.1, 0.2],
    )


# ------------------------------------------------------------------ configuration


def test_default_is_router_less_loopback_peer_without_multicast():
    summary = describe(session_config(environ={}))
    assert summary == {
        "mode": "peer",
        "connect": [f"tcp/127.0.0.1:{DEFAULT_PEER_PORT}"],
        "listen": [f"tcp/127.0.0.1:{DEFAULT_PEER_PORT}#exit_on_failure=false", "tcp/127.0.0.1:0"],
        "multicast": False,
    }


def test_shipped_peer_file_equals_the_built_in_default():
    from_file = zenoh.Config.from_file(str(CONFIGS / "peer.json5"))
    built_in = zenoh.Config.from_json5(json.dumps(default_config_dict()))
    for key in ("mode", "connect", "listen", "scouting/multicast", "scouting/gossip"):
        assert json.loads(from_file.get_json(key)) == json.loads(built_in.get_json(key)), key


def test_client_and_router_files_are_pure_configuration():
    client = describe(session_config(CONFIGS / "client.json5", environ={}))
    assert client == {
        "mode": "client",
        "connect": ["tcp/zenoh:7447"],
        "listen": [],
        "multicast": False,
    }
    router = zenoh.Config.from_file(str(CONFIGS / "router.json5"))
    assert describe(router)["mode"] == "router"
    assert describe(router)["listen"] == ["tcp/0.0.0.0:7447"]
    assert describe(router)["multicast"] is False


def test_environment_variables_and_their_precedence(tmp_path):
    environ = {"PDMP_ZENOH_PEER_PORT": "17001"}
    assert describe(session_config(environ=environ))["connect"] == ["tcp/127.0.0.1:17001"]
    assert describe(session_config(peer_port=17002, environ=environ))["connect"] == [
        "tcp/127.0.0.1:17002"
    ]

    environ = {
        "PDMP_ZENOH_MODE": "client",
        "PDMP_ZENOH_CONNECT": "tcp/127.0.0.1:7447, tcp/127.0.0.1:7449",
    }
    summary = describe(session_config(environ=environ))
    assert summary["mode"] == "client"
    assert summary["connect"] == ["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7449"]
    # Arguments win over the environment.
    summary = describe(session_config(mode="peer", connect="tcp/127.0.0.1:9", environ=environ))
    assert (summary["mode"], summary["connect"]) == ("peer", ["tcp/127.0.0.1:9"])

    environ = {"PDMP_ZENOH_LISTEN": "tcp/127.0.0.1:7500"}
    assert describe(session_config(environ=environ))["listen"] == ["tcp/127.0.0.1:7500"]

    # A file named by PDMP_ZENOH_CONFIG; its mode is used unless overridden.
    config_file = tmp_path / "mine.json5"
    config_file.write_text(
        '{mode: "client", connect: {endpoints: ["tcp/127.0.0.1:7600"]},'
        " scouting: {multicast: {enabled: false}}}"
    )
    environ = {"PDMP_ZENOH_CONFIG": str(config_file)}
    assert describe(session_config(environ=environ)) == {
        "mode": "client",
        "connect": ["tcp/127.0.0.1:7600"],
        "listen": [],
        "multicast": False,
    }
    assert describe(session_config(mode="peer", environ=environ))["mode"] == "peer"


@pytest.mark.parametrize(
    ("kwargs", "environ", "reason"),
    [
        ({"mode": "router"}, {}, "mode argument: unknown Zenoh mode 'router'"),
        ({}, {"PDMP_ZENOH_MODE": "banana"}, "PDMP_ZENOH_MODE: unknown Zenoh mode 'banana'"),
        ({"connect": "127.0.0.1:7447"}, {},
         "connect argument: endpoint: must look like <protocol>/<address>"),
        ({}, {"PDMP_ZENOH_LISTEN": "tcp/127.0.0.1:1,"},
         "PDMP_ZENOH_LISTEN: endpoint: must look like"),
        ({"connect": []}, {}, "connect argument: no endpoint given"),
        ({"path": "missing.json5"}, {}, "path argument: Zenoh config file 'missing.json5'"),
        ({}, {"PDMP_ZENOH_CONFIG": "nowhere.json5"}, "PDMP_ZENOH_CONFIG: Zenoh config file"),
        ({}, {"PDMP_ZENOH_PEER_PORT": "seven"}, "PDMP_ZENOH_PEER_PORT: must be an integer port"),
        ({"peer_port": 70000}, {}, "peer port: must be an int in 1..65535"),
    ],
)
def test_invalid_configuration_is_rejected_with_its_source(kwargs, environ, reason):
    with pytest.raises(ValueError) as error:
        session_config(**kwargs, environ=environ)
    assert reason in str(error.value)


def test_router_mode_file_and_client_without_router_are_rejected(tmp_path):
    router_file = CONFIGS / "router.json5"
    with pytest.raises(ValueError, match="unknown Zenoh mode 'router'"):
        session_config(router_file, environ={})
    bare_client = tmp_path / "bare.json5"
    bare_client.write_text('{mode: "client"}')
    with pytest.raises(ValueError, match="client mode needs a router endpoint"):
        session_config(bare_client, environ={})
    broken = tmp_path / "broken.json5"
    broken.write_text("{mode: ")
    with pytest.raises(ValueError, match="cannot load Zenoh config"):
        session_config(broken, environ={})


def test_parse_endpoints():
    assert parse_endpoints(" tcp/127.0.0.1:1 ,udp/127.0.0.1:2", "x") == [
        "tcp/127.0.0.1:1",
        "udp/127.0.0.1:2",
    ]
    assert parse_endpoints(["tcp/[::1]:7447"], "x") == ["tcp/[::1]:7447"]


# ------------------------------------------------------------------ live traffic


def test_two_in_process_peers_exchange_a_message():
    port = free_loopback_port()
    received, arrived = [], threading.Event()
    with (
        Bus(session_config(peer_port=port, environ={})) as sender,
        Bus(session_config(peer_port=port, environ={})) as receiver,
    ):
        receiver.subscribe(
            keys.wildcard("robot", "state"),
            lambda message: (received.append(message), arrived.set()),
            schema.RobotState,
        )
        assert sender.wait_for_subscribers(keys.robot_state("r1"), WAIT_S)
        sender.publish(keys.robot_state("r1"), state())
        assert arrived.wait(WAIT_S)
    assert received == [state()]
    assert receiver.dropped == 0


def test_a_subscription_accounts_the_cpu_of_its_callbacks():
    """Every sample handled (decoded or dropped) is counted, with its thread's CPU time: a
    callback that burns CPU shows up in callback_cpu_s, one that sleeps does not."""
    import time

    port = free_loopback_port()
    done = threading.Event()

    def busy(message: schema.RobotState) -> None:
        end = time.thread_time() + 0.01  # 10 ms of CPU
        while time.thread_time() < end:
            pass
        if message.stamp >= 3.0:
            done.set()

    with (
        Bus(session_config(peer_port=port, environ={})) as sender,
        Bus(session_config(peer_port=port, environ={})) as receiver,
    ):
        burning = receiver.subscribe(keys.robot_state("r1"), busy, schema.RobotState)
        sleeping = receiver.subscribe(keys.robot_state("r1"), lambda _: time.sleep(0.01),
                                      schema.RobotState)
        assert (burning.callbacks, burning.callback_cpu_s) == (0, 0.0)
        assert sender.wait_for_subscribers(keys.robot_state("r1"), WAIT_S)
        for stamp in (1.0, 2.0, 3.0):
            sender.publish(keys.robot_state("r1"), state(stamp=stamp), block=True)
        assert done.wait(WAIT_S)
        deadline = time.monotonic() + WAIT_S
        while sleeping.callbacks < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert burning.callbacks == 3 and sleeping.callbacks == 3
    assert burning.callback_cpu_s >= 0.03
    assert sleeping.callback_cpu_s < 0.015  # sleeping is not CPU


def test_clients_talk_through_a_router_configured_by_file():
    port = free_loopback_port()
    router_config = zenoh.Config.from_file(str(CONFIGS / "router.json5"))
    router_config.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    endpoint = f"tcp/127.0.0.1:{port}"
    received, arrived = [], threading.Event()
    with (
        zenoh.open(router_config),
        Bus(session_config(CONFIGS / "client.json5", connect=endpoint, environ={})) as one,
        Bus(session_config(mode="client", connect=endpoint, environ={})) as two,
    ):
        assert (
            describe(session_config(mode="client", connect=endpoint, environ={}))["mode"]
            == "client"
        )
        two.subscribe(
            keys.planner_phase("main"), lambda message: (received.append(message), arrived.set())
        )
        phase = schema.Phase(2.0, "main", "grasp", 1, ["approach", "grasp"])
        assert one.wait_for_subscribers(keys.planner_phase("main"), WAIT_S)
        one.publish(keys.planner_phase("main"), phase)
        assert arrived.wait(WAIT_S)
    assert received == [phase]


PROCESS_SCRIPT = textwrap.dedent("""
    import json, sys, threading, time
    from bus import keys, schema
    from bus.node import Bus
    from bus.session import session_config

    name, others = sys.argv[1], set(sys.argv[2].split(","))
    seen, lock = {}, threading.Lock()

    def on_heartbeat(message):
        if message.node == name:
            return  # a session also receives its own publications
        with lock:
            seen[message.node] = set(message.detail.split(",")) - {""}

    def done():  # every other process has itself seen everyone else
        with lock:
            return all(seen.get(o, set()) >= (others | {name}) - {o} for o in others)

    with Bus(session_config()) as bus:
        bus.subscribe(keys.wildcard("robot", "heartbeat"), on_heartbeat, schema.Heartbeat)
        deadline, linger, step = time.monotonic() + 30.0, 10, 0
        while time.monotonic() < deadline and linger > 0:
            with lock:
                detail = ",".join(sorted(set(seen) - {name}))
            bus.publish(keys.robot_heartbeat(name),
                        schema.Heartbeat(float(step), name, "ok", detail))
            step += 1
            if done():
                linger -= 1  # keep publishing a little so the others see our full list
            time.sleep(0.05)
        with lock:
            print(json.dumps({n: sorted(s) for n, s in seen.items()}), flush=True)
        print("dropped", bus.dropped, flush=True)
""")


def test_three_os_processes_find_each_other_without_a_router():
    names = ["planner", "r1", "r2"]
    environ = dict(os.environ, PDMP_ZENOH_PEER_PORT=str(free_loopback_port()))
    for variable in (
        "PDMP_ZENOH_CONFIG",
        "PDMP_ZENOH_CONNECT",
        "PDMP_ZENOH_LISTEN",
        "PDMP_ZENOH_MODE",
    ):
        environ.pop(variable, None)
    processes = [
        subprocess.Popen(
            [sys.executable, "-c", PROCESS_SCRIPT, name, ",".join(set(names) - {name})],
            env=environ,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name in reversed(names)  # start order is irrelevant by design
    ]
    outputs = []
    try:
        for process in processes:
            stdout, stderr = process.communicate(timeout=60)
            assert process.returncode == 0, stderr
            outputs.append(stdout.splitlines())
    finally:
        for process in processes:
            if process.poll() is None:
                process.kill()
    for name, lines in zip(reversed(names), outputs, strict=True):
        seen = json.loads(lines[0])
        others = sorted(set(names) - {name})
        assert sorted(seen) == others, (name, seen)
        for other in others:  # each process saw every other one's complete view
            assert seen[other] == sorted(set(names) - {other})
        assert lines[1] == "dropped 0"


def test_subscriber_survives_garbage_wrong_types_and_versions(caplog):
    port = free_loopback_port()
    key = keys.robot_state("r1")
    received, arrived = [], threading.Event()

    def on_state(message):
        received.append(message)
        if message.stamp >= 2.0:
            arrived.set()
        if message.stamp == 1.5:
            raise RuntimeError("a buggy callback")

    good = schema.encode(state())
    wrong_version = good[:6] + (9).to_bytes(2, "little") + good[8:]
    heartbeat = schema.encode(schema.Heartbeat(1.0, "r1", "ok"))
    with caplog.at_level(logging.WARNING, logger="bus.node"):
        with (
            Bus(session_config(peer_port=port, environ={})) as sender,
            Bus(session_config(peer_port=port, environ={})) as receiver,
        ):
            receiver.subscribe(key, on_state, schema.RobotState)
            assert sender.wait_for_subscribers(key, WAIT_S)
            sender.publish_raw(key, b"not a message at all")
            sender.publish_raw(key, good[: len(good) // 2])
            sender.publish_raw(key, wrong_version)
            sender.publish_raw(key, heartbeat)
            sender.publish(key, state(stamp=1.5))  # its callback raises
            sender.publish(key, state(stamp=2.0))
            assert arrived.wait(WAIT_S)
            dropped, callback_errors = receiver.dropped, receiver.callback_errors
    assert [message.stamp for message in received] == [1.5, 2.0]
    assert (dropped, callback_errors) == (4, 1)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 4
    assert all(key in text for text in warnings)
    assert "bad magic" in warnings[0]
    assert "truncated payload" in warnings[1]
    assert "unsupported version 9 of message type RobotState" in warnings[2]
    assert "expected RobotState, got Heartbeat" in warnings[3]


def test_publish_checks_the_key_and_sets_the_stack_encoding():
    port = free_loopback_port()
    encodings, arrived = [], threading.Event()
    with Bus(session_config(peer_port=port, environ={})) as bus:
        with pytest.raises(ValueError, match="carries RobotState, got Heartbeat"):
            bus.publish(keys.robot_state("r1"), schema.Heartbeat(0.0, "r1", "ok"))
        with pytest.raises(ValueError, match="unknown"):
            bus.publish("pdmp/robot/r1/phase", state())
        with pytest.raises(ValueError, match="must be concrete"):
            bus.publish_raw("pdmp/robot/*/state", b"")
        with pytest.raises(ValueError, match="invalid key expression"):
            bus.subscribe("pdmp//x", print)
        bus.session.declare_subscriber(
            keys.robot_state("r1"),
            lambda sample: (encodings.append(str(sample.encoding)), arrived.set()),
        )
        bus.publish(keys.robot_state("r1"), state())
        assert arrived.wait(WAIT_S)
    assert encodings == [str(zenoh.Encoding(ZENOH_ENCODING))]


def test_closing_while_another_thread_publishes_is_clean():
    """Undeclaring a publisher another thread puts on raised 'Already borrowed' from zenoh."""
    port = free_loopback_port()
    for _ in range(10):
        outcomes: list[str] = []
        bus = Bus(session_config(peer_port=port, environ={}))
        started = threading.Event()

        def publish_until_closed(bus: Bus = bus, outcomes: list[str] = outcomes,
                                 started: threading.Event = started) -> None:
            try:
                while True:
                    bus.publish(keys.robot_state("r1"), state())
                    started.set()
            except RuntimeError as error:
                outcomes.append(str(error))
            finally:
                started.set()

        thread = threading.Thread(target=publish_until_closed)
        thread.start()
        assert started.wait(WAIT_S)
        bus.close()
        thread.join(WAIT_S)
        assert outcomes == ["bus is closed"]


@pytest.mark.parametrize(("declared", "key", "included"), [
    ("pdmp/robot/*/state", "pdmp/robot/r1/state", True),
    ("pdmp/robot/*/state", "pdmp/robot/*/state", True),
    ("pdmp/robot/r1/state", "pdmp/robot/*/state", False),  # a narrower key does not cover *
    ("pdmp/robot/*/state", "pdmp/robot/r1/command", False),
    ("pdmp/**", "pdmp/sim/world/clock", True),
    ("pdmp/robot/**", "pdmp/robot", True),
    ("pdmp/robot/*/state", "pdmp/**", False),
    ("pdmp/sim/world/clock", "other/sim/world/clock", False),
])
def test_key_includes_follows_zenoh(declared, key, included):
    from bus.node import key_includes

    assert key_includes(declared.split("/"), key.split("/")) is included
    assert zenoh.KeyExpr(declared).includes(zenoh.KeyExpr(key)) is included


def test_a_bus_held_to_its_declared_keys_refuses_the_others():
    port = free_loopback_port()
    with Bus(session_config(peer_port=port, environ={})) as bus:
        bus.declare_graph(inputs=["pdmp/robot/*/state"], outputs=["pdmp/robot/r1/heartbeat"])
        bus.publish(keys.robot_heartbeat("r1"), schema.Heartbeat(0.0, "r1", "ok"))
        with pytest.raises(ValueError, match="not an output this process declares"):
            bus.publish(keys.robot_heartbeat("r2"), schema.Heartbeat(0.0, "r2", "ok"))
        with pytest.raises(ValueError, match="not an output"):
            bus.publish_raw(keys.clock(), b"\x00")
        bus.subscribe(keys.robot_state("r7"), lambda message: None, schema.RobotState)
        with pytest.raises(ValueError, match="not an input this process declares"):
            bus.subscribe(keys.everything(), lambda message: None)
        with pytest.raises(ValueError, match="not an input"):
            bus.tap(keys.robot_command("r1"), lambda key, payload, t: None)


# ------------------------------------------------------------------ Zenoh's threads

_THREADS = textwrap.dedent("""
    import json, os, sys, time
    import zenoh
    from bus.session import session_config, use_compact_runtime
    if sys.argv[1] == "compact":
        use_compact_runtime()  # after the import, before the first session: as the agents do
    session = zenoh.open(session_config(mode="peer", listen="tcp/127.0.0.1:0",
                                        peer_port=int(sys.argv[2])))
    time.sleep(0.3)
    names = sorted(open(f"/proc/self/task/{task}/comm").read().strip()
                   for task in os.listdir("/proc/self/task"))
    session.close()
    print(json.dumps(names))
""")


def test_use_compact_runtime_keeps_a_users_own_value():
    environ: dict[str, str] = {}
    assert use_compact_runtime(environ) == COMPACT_RUNTIME
    assert environ == {ENV_RUNTIME: COMPACT_RUNTIME}
    own = {ENV_RUNTIME: "(app: (worker_threads: 2))"}
    assert use_compact_runtime(own) == "(app: (worker_threads: 2))"
    assert own == {ENV_RUNTIME: "(app: (worker_threads: 2))"}


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="thread names need Linux /proc")
@pytest.mark.parametrize("mode", ["compact", "default"])
def test_the_compact_runtime_leaves_zenoh_one_thread(mode):
    """Zenoh really reads the variable set from Python: with it, its tasks all run on ``app``
    (no ``net``/``acc``/``tx``/``rx`` threads); without it, they are there."""
    environ = {key: value for key, value in os.environ.items() if key != ENV_RUNTIME}
    environ["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    out = subprocess.run([sys.executable, "-c", _THREADS, mode, str(free_loopback_port())],
                         env=environ, capture_output=True, text=True, timeout=60, check=True)
    names = json.loads(out.stdout.strip().splitlines()[-1])
    zenoh_threads = {name.split("-")[0] for name in names if "-" in name}
    if mode == "compact":
        assert zenoh_threads == {"app"}, names
    else:
        assert {"app", "net", "acc"} <= zenoh_threads, names


def test_a_zenoh_runtime_zenoh_cannot_read_is_a_clear_error():
    """Zenoh panics on a bad ZENOH_RUNTIME (a BaseException from Rust); the agent exits 2
    naming the variable instead of a traceback."""
    environ = dict(os.environ, ZENOH_RUNTIME="(bogus: 1)",
                   PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    done = subprocess.run([sys.executable, "-m", "agents", "--robot", "r1", "--driver", "sim"],
                          env=environ, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr[-2000:]
    assert done.stderr.strip().splitlines()[-1] == (
        "python -m agents: error: ZENOH_RUNTIME: must be a Zenoh runtime configuration such as "
        f"{COMPACT_RUNTIME!r}, got '(bogus: 1)'")
