"""Fuzz targets: every parser a user's file or a peer's message reaches, fed hostile input.

Each target takes one fuzzed input (bytes or text) and must either accept it or refuse it with
the error type its module documents (all :class:`ValueError` subclasses: ``MessageError``,
``ConfigError``, ``ModelFileError``, ``AriaError``); anything else is a crash. The suite runs a
few hundred cases of each (``tests/test_fuzz.py``), ``bench/fuzz.py`` at least 10,000 (so this
module lives beside the tests, which may import every package, not in one of them).

Inputs are built by hypothesis from the real artefacts (a valid message, the shipped configs and
stack files, a saved model) mutated byte by byte, truncated and spliced, plus random bytes.
"""

from __future__ import annotations

import io
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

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

    from sim.px4_endpoint import PointMassBody, Px4Endpoint, Px4EndpointSettings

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


def targets() -> list[FuzzTarget]:
    """Every fuzz target (built fresh: each holds its own temporary state)."""
    return [_message_target(), _env_target(), _config_target(), _stack_target(),
            _model_target(), _aria_target(), _mavlink_target()]
