"""docker-compose.yml (no Docker engine here): it parses, and it runs exactly the processes, the
commands and the Zenoh client configuration that the plain launch (``pdmp up``) reads from the
stack files, so the two cannot drift apart. PyYAML is a dev/test dependency."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import yaml
import zenoh

from bus.session import describe, session_config
from planner.launch import Launcher, LaunchOptions, load_stack, stack_dir

ROOT = Path(__file__).resolve().parents[1]


def compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def stacks():
    return [load_stack(path) for path in sorted(stack_dir().glob("*.toml"))]


def test_compose_file_parses_and_has_the_router():
    services = compose()["services"]
    router = services["zenoh"]
    image, tag = router["image"].split(":")
    assert image == "eclipse/zenoh"
    assert tag == importlib.metadata.version("eclipse-zenoh")  # router speaks the client's version
    assert router["command"] == ["-c", "/cfg/router.json5"]
    assert "./configs/zenoh:/cfg:ro" in router["volumes"]
    assert "7447:7447" in router["ports"]
    router_config = zenoh.Config.from_file(str(ROOT / "configs" / "zenoh" / "router.json5"))
    assert describe(router_config)["listen"] == ["tcp/0.0.0.0:7447"]


def test_every_stack_process_is_a_service_with_the_launchers_command(tmp_path):
    services = compose()["services"]
    expected = {"zenoh"}
    for stack in stacks():
        relative = stack.path.relative_to(ROOT).as_posix()
        launcher = Launcher(stack, LaunchOptions(speed=1.0, log_dir=tmp_path))
        for process in stack.processes:
            name = f"{stack.name}-{process.id}"
            expected.add(name)
            assert name in services, f"docker-compose.yml lacks service {name}"
            service = services[name]
            plain = launcher.command(process)  # [python, -m, planner.cli, <pdmp arguments>]
            assert plain[1:3] == ["-m", "planner.cli"]
            arguments = [relative if item == str(stack.path) else item for item in plain[3:]]
            assert service["command"] == ["pdmp", *arguments], name
            assert service["profiles"] == [stack.name]
            assert "zenoh" in service["depends_on"]
            environment = service["environment"]
            assert environment["PDMP_ZENOH_CONFIG"] == "/app/configs/zenoh/client.json5"
            assert service["working_dir"] == "/app"
    assert set(services) == expected  # nothing the stack files do not declare


def test_services_are_clients_of_the_router_by_configuration_only():
    client = describe(session_config(ROOT / "configs" / "zenoh" / "client.json5", environ={}))
    assert client == {"mode": "client", "connect": ["tcp/zenoh:7447"], "listen": [],
                      "multicast": False}
    # The same variable the compose services set selects it for any process of the stack.
    environ = {"PDMP_ZENOH_CONFIG": str(ROOT / "configs" / "zenoh" / "client.json5")}
    assert describe(session_config(environ=environ))["mode"] == "client"
