"""Fuzz targets: every parser a user's file or a peer's message reaches, fed hostile input.

Each target takes one fuzzed input (bytes or text) and must either accept it or refuse it with
the error type its module documents (all :class:`ValueError` subclasses: ``MessageError``,
``ConfigError``, ``ModelFileError``, ``AriaError``); anything else is a crash. The suite runs a
few hundred cases of each (``tests/test_fuzz.py``), ``bench/fuzz.py`` at least 10,000 (so this
module lives beside the tests, which may import every package, not in one of them).

``message-flat`` is differential: :func:`bus.schema.decode_flat` must refuse what
:func:`bus.schema.decode` refuses, with the same error, and give what it gives otherwise.

Inputs are built by hypothesis from the real artefacts (a valid message, the shipped configs and
stack files, a saved model) mutated byte by byte, truncated and spliced, plus random bytes.
``stack-hosts`` mutates only the multi-host fields of the shipped multi-host stack file (its
``[hosts.*]`` and ``[routers]`` block, and each process's ``host =`` line, after a marker line)
and loads the whole file; ``stack-host-fields`` edits those fields as the input's bytes steer
(:func:`multihost_fields`: each case a valid TOML file with other hosts, addresses, routers,
ports, protocols and placements). ``router-config-tree`` checks a JSON tree (a JSON input itself,
or a seed configuration edited as the input's bytes steer, :func:`mutate_tree`) as
``pdmp router`` checks a configuration (:func:`stack.router.config_from_tree`, then
:func:`stack.router.check_router_config`); ``router-config-file`` checks any text as
``pdmp router --config FILE`` reads it.
"""

from __future__ import annotations

import io
import json
import random
import re
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

__all__ = ["FuzzTarget", "targets", "mutate"]


@dataclass(frozen=True)
class FuzzTarget:
    """One parser under fuzzing.

    Attributes
    ----------
    name : short name for reports.
    seeds : valid inputs that mutations start from.
    run : parses one input; may raise only ``refusals``.
    refusals : the exception types that count as a clear refusal.
    """

    name: str
    seeds: tuple[bytes, ...]
    run: Callable[[bytes], object]
    refusals: tuple[type[BaseException], ...] = (ValueError,)


def mutate(seed: bytes, flips: list[tuple[int, int]], cut: int | None, splice: bytes,
           where: int) -> bytes:
    """``seed`` with bytes replaced at ``flips`` (index, value), ``splice`` inserted at
    ``where`` and the result cut at ``cut`` (all indices taken modulo the length)."""
    data = bytearray(seed)
    for index, value in flips:
        if data:
            data[index % len(data)] = value
    if splice:
        at = where % (len(data) + 1)
        data[at:at] = splice
    if cut is not None and data:
        data = data[: cut % (len(data) + 1)]
    return bytes(data)


def _message_target() -> FuzzTarget:
    from bus import schema

    seeds = (
        schema.encode(schema.RobotState(1.0, "r1", [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0],
                                        [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.2])),
        schema.encode(schema.Heartbeat(1.0, "planner", "ok")),
        schema.encode(schema.Trajectory(0.0, "r1", 0, "U", 0.0, 0.1, ["x", "y"],
                                        np.zeros((3, 2)), np.zeros((3, 2)))),
    )
    return FuzzTarget("message", seeds, schema.decode, (schema.MessageError,))


def _message_flat_target() -> FuzzTarget:
    """The flat decoder against the full one, on the same input: both refuse it with the same
    error, or both accept it with the same type, fields, stamp and array values (an
    AssertionError, which no target refuses, is a crash)."""
    from bus import schema

    seeds = (
        schema.encode(schema.RobotState(1.0, "r1", [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0],
                                        [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.2])),
        schema.encode(schema.Command(1.0, "r1", "velocity", [0.5, -0.1])),
        schema.encode(schema.Heartbeat(1.0, "planner", "ok")),
    )

    def run(data: bytes) -> object:
        try:
            message = schema.decode(data)
        except schema.MessageError as error:
            try:
                schema.decode_flat(data)
            except schema.MessageError as flat_error:
                if str(flat_error) != str(error):
                    raise AssertionError(f"decode_flat refused with {flat_error!r}, "
                                         f"decode with {error!r}") from None
                raise
            raise AssertionError(f"decode_flat accepted what decode refused ({error})") from None
        like, stamp, values = schema.decode_flat(data)
        expected = tuple(value for name in type(message).ARRAYS
                         for value in getattr(message, name).ravel().tolist())
        if (type(like) is not type(message) or stamp != message.stamp_s or values != expected
                or like.scalar_fields() != message.scalar_fields()):
            raise AssertionError("decode_flat and decode disagree")
        return values

    return FuzzTarget("message-flat", seeds, run, (schema.MessageError,))


def _env_target() -> FuzzTarget:
    from pdmp._config import parse_json
    from planner.scenarios import load_scenario

    scenarios = [load_scenario(name) for name in ("hurdle-2d", "tracks")]
    seeds = (b'{"height": 0.6}', b'[{"height": 0.2}, {"height": 0.9}]',
             b'{"courses": [{"course": "P", "curvature": 1.0, "direction": "up"}]}')

    def run(data: bytes) -> object:
        text = data.decode("utf-8", errors="replace")
        value = parse_json(text, "env")
        for scenario in scenarios:
            try:
                scenario.parse_environments(value, "env")
            except ValueError:
                pass
        return value

    return FuzzTarget("env-json", seeds, run)


def _config_target() -> FuzzTarget:
    import importlib

    from pdmp._config import configs_dir, load_toml
    from planner.scenarios import SCENARIOS

    files = {name: configs_dir() / f"{name}.toml" for name in ("hurdle-2d", "tracks")}
    classes = {}
    for name in files:
        module_name, _, config_name = SCENARIOS[name]
        classes[name] = getattr(importlib.import_module(module_name), config_name)
    seeds = tuple(path.read_bytes() for path in files.values())

    def run(data: bytes) -> object:
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "fuzzed.toml"
            path.write_bytes(data)
            for cls in classes.values():
                try:
                    load_toml(cls, path)
                except ValueError:
                    pass
        return None

    return FuzzTarget("config-toml", seeds, run)


def _stack_target() -> FuzzTarget:
    from stack.launch import load_stack, stack_dir

    seeds = tuple(path.read_bytes() for path in sorted(stack_dir().glob("*.toml")))

    def run(data: bytes) -> object:
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "fuzzed.toml"
            path.write_bytes(data)
            return load_stack(path)

    return FuzzTarget("stack-toml", seeds, run)


def _model_target() -> FuzzTarget:
    from pdmp._model_io import (
        FORMAT_NAME,
        FORMAT_VERSION,
        ModelFileError,
        model_arrays,
        read_checked,
    )
    from pdmp._primitive import learn_primitive

    times = np.linspace(0.0, 1.0, 21)
    demos = [np.column_stack([times, np.sin(times * (1 + k))]) for k in range(3)]
    primitive = learn_primitive([times] * 3, demos, np.array([[0.0], [0.5], [1.0]]),
                                n_phase_points=21, n_kernels=5, n_steps=21)
    buffer = io.BytesIO()
    np.savez(buffer, **model_arrays(primitive, "fuzz", "0" * 64, ["x", "y"], ["e"]))
    seeds = (buffer.getvalue(),)

    def run(data: bytes) -> object:
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "fuzzed.npz"
            path.write_bytes(data)
            return read_checked(path, FORMAT_NAME, FORMAT_VERSION)

    return FuzzTarget("model-file", seeds, run, (ModelFileError,))


def _aria_target() -> FuzzTarget:
    from bus import aria

    seeds = (aria.encode_packet(aria.VEL, 200), aria.encode_packet(aria.RVEL, -10),
             aria.encode_packet(aria.PULSE))

    def run(data: bytes) -> object:
        reader = aria.PacketReader()
        packets = reader.feed(data)  # must never raise
        for packet in packets:
            try:
                aria.decode_sip(packet)
            except aria.AriaError:
                pass
        return packets

    return FuzzTarget("aria-frame", seeds, run, ())


def _mavlink_target() -> FuzzTarget:
    from pymavlink.dialects.v20 import common as mavlink

    from sim.px4_bodies import PointMassBody
    from sim.px4_endpoint import Px4Endpoint, Px4EndpointSettings

    encoder = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    seeds = (
        encoder.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(encoder),
        encoder.heartbeat_encode(6, 8, 0, 0, 4).pack(encoder),
        encoder.set_position_target_local_ned_encode(0, 1, 1, 1, 0b110111111000, 1.0, 2.0,
                                                     -1.0, 0, 0, 0, 0, 0, 0, 0, 0).pack(encoder),
    )
    endpoint = Px4Endpoint("fuzz", 0, PointMassBody(np.zeros(3), 0.0),
                           Px4EndpointSettings(mode="udpin"))

    def run(data: bytes) -> object:
        endpoint._handle_datagram(data)  # must never raise: malformed input is counted
        return None

    return FuzzTarget("mavlink", seeds, run, ())


def as_text(data: bytes) -> bytes:
    """``data`` if it is UTF-8, else its bytes read as Latin-1 and written as UTF-8: the text
    targets then spend their cases on the fields, not on the decoder's refusal of bad UTF-8
    (which ``stack-toml`` and the other byte targets exercise)."""
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1").encode("utf-8")
    return data


_PROCESSES_MARK: Final = b"\n#-- process host lines --\n"
_HOST_LINE: Final = re.compile(rb'^host = "[^"\n]*"\n', re.MULTILINE)


def multihost_stack_parts() -> tuple[bytes, bytes, list[bytes], list[bytes]]:
    """The shipped multi-host stack file cut into its head, its ``[hosts.*]`` and ``[routers]``
    block, the rest in pieces between the processes' ``host = ...`` lines, and those lines."""
    from bus.stackfile import stack_dir

    text = (stack_dir() / "multihost" / "aerial-transport-multihost.toml").read_bytes()
    start, end = text.index(b"[hosts."), text.index(b"[mission_settings]")
    rest = text[end:]
    lines = [match.group(0).rstrip(b"\n") for match in _HOST_LINE.finditer(rest)]
    return text[:start], text[start:end], _HOST_LINE.split(rest), lines


def multihost_stack_text(head: bytes, pieces: list[bytes], block: bytes,
                         lines: list[bytes]) -> bytes:
    """A stack file: ``head``, the fuzzed ``block``, and the rest with ``lines`` as the processes'
    host lines (a missing line leaves that process without ``host``)."""
    out = [head, block, b"\n"]
    for index, piece in enumerate(pieces):
        out.append(piece)
        if index < len(pieces) - 1:
            out.append((lines[index] if index < len(lines) else b"") + b"\n")
    return b"".join(out)


def _multihost_stack_target() -> FuzzTarget:
    from bus.stackfile import load_stack

    head, block, pieces, lines = multihost_stack_parts()
    mesh = block.replace(b'hosts = ["hub"]', b'hosts = ["hub", "ground"]')
    tcp = block.replace(b'protocol = "tls"', b'protocol = "tcp"').replace(b"port = 7447\n", b"")
    dns = block.replace(b'"10.231.0.1"', b'"hub.example.lan"').replace(b'"10.231.0.2"',
                                                                       b'"fd00::2"')
    seeds = tuple(variant + _PROCESSES_MARK + b"\n".join(lines)
                  for variant in (block, mesh, tcp, dns))

    def run(data: bytes) -> object:
        fuzzed, mark, rest = as_text(data).partition(_PROCESSES_MARK)
        placed = rest.split(b"\n") if mark else lines
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "fuzzed.toml"
            path.write_bytes(multihost_stack_text(head, pieces, fuzzed, placed))
            return load_stack(path)

    return FuzzTarget("stack-hosts", seeds, run)


def toml_value(value: object) -> str:
    """A TOML value: strings, integers, booleans, lists; anything else as a string."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(item) for item in value) + "]"
    return json.dumps(str(value), ensure_ascii=False)


def multihost_block(hosts: object, routers: object, extra: dict | None = None) -> bytes:
    """``[hosts.<name>]`` tables (or ``hosts = VALUE`` if not a dict) and ``[routers]`` (left out
    if None) as TOML; ``extra`` are top-level keys written first."""
    lines = [f"{key} = {toml_value(value)}" for key, value in (extra or {}).items()]
    if not isinstance(hosts, dict):
        lines.append(f"hosts = {toml_value(hosts)}")
    if routers is not None and not isinstance(routers, dict):
        lines.append(f"routers = {toml_value(routers)}")
    entries = sorted(hosts.items() if isinstance(hosts, dict) else (),
                     key=lambda item: isinstance(item[1], dict))  # dotted keys before tables
    for name, entry in entries:
        if isinstance(entry, dict):
            lines.append(f"[hosts.{json.dumps(str(name), ensure_ascii=False)}]")
            lines += [f"{key} = {toml_value(value)}" for key, value in entry.items()]
        else:
            lines.append(f"hosts.{json.dumps(str(name), ensure_ascii=False)} = "
                         f"{toml_value(entry)}")
    if isinstance(routers, dict):
        lines.append("[routers]")
        lines += [f"{key} = {toml_value(value)}" for key, value in routers.items()]
    return ("\n".join(lines) + "\n").encode()


_NAMES: Final = ("hub", "ground", "control", "uav1", "uav2", "moon", "Hub", "1x", "", "a-b_c",
                 "x" * 70, "ü")
_FIELD_VALUES: Final = ("10.231.0.1", "10.231.0.6", "fd00::1", "::1", "hub.example.lan", "-bad-",
                        "1.2.3", "10.231.0.999", "", "a..b", "x" * 300, 0, -1, 1, 7447, 65535,
                        65536, True, "tls", "tcp", "udp", "TLS", [], ["hub"], ["hub", "hub"],
                        ["hub", "ground"], ["hub", "ground", "control"], ["moon"], [1])


def multihost_fields(rng: random.Random, edits: int) -> tuple[bytes, list[bytes]]:
    """The shipped multi-host fields with ``edits`` edits drawn by ``rng`` (a host's address,
    a host added, renamed or dropped, an unknown key, the routers' hosts, port and protocol, a
    table that is a value, a process's ``host`` changed or dropped): the block and host lines
    for :func:`multihost_stack_text`."""
    hosts: dict = {"hub": {"address": "10.231.0.1"}, "ground": {"address": "10.231.0.2"},
                   "control": {"address": "10.231.0.3"}, "uav1": {"address": "10.231.0.4"},
                   "uav2": {"address": "10.231.0.5"}}
    routers: object = {"hosts": ["hub"], "port": 7447, "protocol": "tls"}
    placed: list = ["ground", "control", "uav1", "uav2"]
    hosts_value: object = hosts

    def value() -> object:
        return rng.choice(_FIELD_VALUES + _NAMES)

    for _ in range(edits):
        action = rng.randrange(10)
        name = rng.choice(list(hosts) or ["hub"])
        table = isinstance(hosts.get(name), dict)
        if action == 0 and table:
            hosts[name]["address"] = value()
        elif action == 1:
            hosts[rng.choice(_NAMES)] = {"address": value()}
        elif action == 2:
            hosts.pop(name, None)
        elif action == 3 and table:
            hosts[name][rng.choice(["port", "addr", "address"])] = value()
        elif action == 4 and name in hosts:
            hosts[rng.choice(_NAMES)] = hosts.pop(name) if rng.random() < 0.5 else value()
        elif action == 5 and isinstance(routers, dict):
            routers[rng.choice(["hosts", "port", "protocol", "extra"])] = value()
        elif action == 6:
            routers = None if rng.random() < 0.5 else value()
        elif action == 7 and isinstance(routers, dict):
            routers.pop(rng.choice(["hosts", "port", "protocol"]), None)
        elif action == 8:
            index = rng.randrange(len(placed))
            placed[index] = None if rng.random() < 0.3 else value()
        elif action == 9 and rng.random() < 0.2:
            hosts_value = value()
    lines = [b"" if where is None else f"host = {toml_value(where)}".encode()
             for where in placed]
    return multihost_block(hosts_value, routers), lines


def _multihost_fields_target() -> FuzzTarget:
    from bus.stackfile import load_stack

    head, _, pieces, _ = multihost_stack_parts()
    seeds = (b"shipped",)  # this input makes no edit: the shipped fields; any other does

    def run(data: bytes) -> object:
        rng = random.Random(data)
        block, lines = multihost_fields(rng, 0 if data == seeds[0] else rng.randrange(1, 6))
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "fuzzed.toml"
            path.write_bytes(multihost_stack_text(head, pieces, block, lines))
            return load_stack(path)

    return FuzzTarget("stack-host-fields", seeds, run)


def router_config_seeds(folder: Path) -> list[dict]:
    """Router configurations for ``pdmp router --config``: the one ``pdmp router --stack`` makes
    for the multi-host stack (its TLS files and dictionary written under ``folder``), a mesh
    router's, a plain tcp one and one with a small access control."""
    from bus.security import RunCredentials, host_router_config_dict
    from bus.stackfile import load_stack, stack_dir

    stack = load_stack(stack_dir() / "multihost" / "aerial-transport-multihost.toml")
    credentials = RunCredentials.make_for_stack(stack, folder / "credentials")
    tree = host_router_config_dict(stack, credentials, "hub")
    acl = {"enabled": True, "default_permission": "deny",
           "rules": [{"id": "r", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": ["pdmp/**"]}],
           "subjects": [{"id": "s", "usernames": ["u"]}],
           "policies": [{"rules": ["r"], "subjects": ["s"]}]}
    return [tree,
            {**tree, "connect": {"endpoints": ["tls/10.231.0.2:7447"]}},
            {"mode": "router", "listen": {"endpoints": ["tcp/127.0.0.1:7447"]},
             "scouting": {"multicast": {"enabled": False}}},
            {"mode": "router", "listen": {"endpoints": {"router": ["tcp/127.0.0.1:0"]}},
             "transport": {"auth": {"usrpwd": {"user": "router", "password": "p",
                                               "dictionary_file": str(
                                                   credentials.dictionary_file)}}},
             "access_control": acl}]


_TREE_VALUES: Final = (None, True, False, 0, -1, 7447, 65536, 1.5, "", "router", "peer", "client",
                       "tls/10.0.0.1:7447", "tcp/[::]:7447", "nonsense", "r", "s", "pdmp/**", [],
                       {}, ["x"], {"a": 1}, [{"id": "r"}], {"router": ["tcp/127.0.0.1:0"]})


def mutate_tree(tree: object, rng: random.Random, files: list[str]) -> object:
    """A copy of a JSON ``tree`` with one to four edits drawn by ``rng``: a value replaced (by a
    scalar, a list, a map, an existing or missing file), a key deleted or added, a list item
    repeated or dropped."""
    tree = json.loads(json.dumps(tree))
    for _ in range(rng.randrange(1, 5)):
        places: list[tuple[object, object]] = []
        stack = [tree]
        while stack:
            node = stack.pop()
            items = node.items() if isinstance(node, dict) else enumerate(node)
            for key, value in items:
                places.append((node, key))
                if isinstance(value, dict | list):
                    stack.append(value)
        if not places:
            return rng.choice(_TREE_VALUES)
        parent, key = rng.choice(places)
        action = rng.randrange(4)
        if action == 0:
            parent[key] = rng.choice(files) if rng.random() < 0.3 else rng.choice(_TREE_VALUES)
        elif action == 1:
            del parent[key]
        elif action == 2 and isinstance(parent, dict):
            parent[rng.choice(["id", "enabled", "endpoints", "x", str(key) + "_"])] = rng.choice(
                _TREE_VALUES)
        elif isinstance(parent, list):
            parent.insert(rng.randrange(len(parent) + 1), parent[key])
        else:
            parent[key] = json.loads(json.dumps(parent[key])) if rng.random() < 0.5 else []
    return tree


def _router_targets() -> list[FuzzTarget]:
    from stack.router import check_router_config, config_from_tree, load_config_file

    folder = tempfile.TemporaryDirectory(prefix="pdmp-fuzz-router-")
    trees = router_config_seeds(Path(folder.name))
    dict_seeds = tuple(json.dumps(tree).encode() for tree in trees)
    json5 = (b'{\n  // zenohd JSON5\n  mode: "router",\n  listen: {endpoints: '
             b'["tcp/127.0.0.1:7447"]},\n  scouting: {multicast: {enabled: false}},\n}\n')
    text_seeds = (*(json.dumps(tree, indent=2).encode() for tree in trees), json5)

    files = [*(str(path) for path in Path(folder.name).rglob("*")),
             str(Path(folder.name) / "missing.pem")]

    def run_tree(data: bytes) -> object:
        _ = folder  # the seeds' files live as long as the target
        try:
            tree = json.loads(data)  # a JSON input is the tree itself
        except ValueError:  # any other input steers edits of a seed tree
            rng = random.Random(data)
            tree = mutate_tree(trees[data[0] % len(trees)] if data else trees[0], rng, files)
        return check_router_config(config_from_tree(tree, "fuzzed"), "fuzzed")

    def run_text(data: bytes) -> object:
        _ = folder
        with tempfile.TemporaryDirectory() as scratch:
            path = Path(scratch) / "fuzzed.json5"
            path.write_bytes(as_text(data))
            return check_router_config(load_config_file(path), str(path))

    return [FuzzTarget("router-config-tree", dict_seeds, run_tree),
            FuzzTarget("router-config-file", text_seeds, run_text)]


def targets() -> list[FuzzTarget]:
    """Every fuzz target (built fresh: each holds its own temporary state)."""
    return [_message_target(), _message_flat_target(), _env_target(), _config_target(),
            _stack_target(), _model_target(), _aria_target(), _mavlink_target(),
            _multihost_stack_target(), _multihost_fields_target(), *_router_targets()]
