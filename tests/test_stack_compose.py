"""docker-compose.yml (no Docker engine here): it is a valid Compose file by the compose-spec's
own JSON schema, and it runs exactly the processes, the commands and the Zenoh client
configuration that the plain launch (``pdmp up``) reads from the stack files, so the two cannot
drift apart.

The validator is ``check-jsonschema`` (dev dependency, from PyPI) with the compose-spec schema it
ships (``vendor.compose-spec``: ``schema/compose-spec.json`` of the compose-spec project,
Apache-2.0, licence beside it in the package), run as its command line and, for a file that must
fail, through the ``jsonschema`` library. Debian's ``docker-compose`` (1.29, ``docker-compose
config`` without an engine) was tried first: it rejects this valid file
(``build.dockerfile_inline`` is newer than its schema), so it is not used. PyYAML is a dev/test
dependency."""

from __future__ import annotations

import copy
import importlib.metadata
import importlib.resources
import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import yaml
import zenoh

from bus.session import describe, session_config
from stack.launch import NODE_MODULES, Launcher, LaunchOptions, load_stack, stack_dir

ROOT = Path(__file__).resolve().parents[1]


def compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def stacks():
    return [load_stack(path) for path in sorted(stack_dir().glob("*.toml"))]


def compose_spec_schema() -> dict:
    """The compose-spec JSON schema vendored by check-jsonschema."""
    vendor = importlib.resources.files("check_jsonschema.builtin_schemas.vendor")
    return json.loads(vendor.joinpath("compose-spec.json").read_text(encoding="utf-8"))


def test_compose_file_is_valid_by_the_compose_spec_schema():
    result = subprocess.run([sys.executable, "-m", "check_jsonschema", "--builtin-schema",
                             "vendor.compose-spec", str(ROOT / "docker-compose.yml")],
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "ok -- validation done" in result.stdout
    schema = compose_spec_schema()
    validator = jsonschema.validators.validator_for(schema)(schema)
    assert list(validator.iter_errors(compose())) == []
    # The same check catches what a typo does to a service (so the test above can fail).
    broken = copy.deepcopy(compose())
    broken["services"]["tracks-sim"]["comand"] = broken["services"]["tracks-sim"].pop("command")
    broken["services"]["zenoh"]["ports"] = "7447:7447"
    messages = [error.message for error in validator.iter_errors(broken)]
    assert any("comand" in message for message in messages), messages
    assert any("is not of type 'array'" in message for message in messages), messages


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
            plain = launcher.command(process)  # [python, -m, sim|planner|agents, <arguments>]
            sub_command = {module: name for name, module in NODE_MODULES.items()}[plain[2]]
            assert plain[1] == "-m" and process.command[0] == sub_command
            arguments = [relative if item == str(stack.path) else item for item in plain[3:]]
            if "--setup" in arguments:  # `pdmp sim-node` makes the set-up from the mission
                index = arguments.index("--setup")
                del arguments[index:index + 2]
            assert service["command"] == ["pdmp", sub_command, *arguments], name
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
