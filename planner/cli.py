"""The ``pdmp`` command line: parses arguments and calls library functions, nothing more.

Each command lives in :mod:`planner.commands` as a module with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> dict``. The dict is the command's report: printed
human-readably, and with ``--json`` as one JSON object on the last line of standard output.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
from typing import Any

import numpy as np

__all__ = ["COMMANDS", "main"]

# order = order in --help
COMMANDS = ["demo", "learn", "plan", "validate"]
OPTIONAL_COMMANDS = ["demos", "safety", "compare", "up", "agent", "replay", "record-repair",
                     "planner-node", "sim-node"]


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _print_report(report: dict[str, Any], indent: str = "") -> None:
    for key, value in report.items():
        if isinstance(value, dict):
            print(f"{indent}{key}:")
            _print_report(value, indent + "  ")
        elif isinstance(value, float):
            print(f"{indent}{key}: {value:.6g}")
        elif isinstance(value, list) and len(value) > 8:
            print(f"{indent}{key}: [{len(value)} items]")
        else:
            print(f"{indent}{key}: {value}")


def _load_commands() -> dict[str, Any]:
    modules = {}
    for name in COMMANDS + OPTIONAL_COMMANDS:
        module_name = "planner.commands." + name.replace("-", "_")
        try:
            modules[name] = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name != module_name:
                raise
    return modules


def build_parser(commands: dict[str, Any]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pdmp",
        description="Parametric DMPs: learn from demonstrations, generalize online, run robots.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module in commands.items():
        command = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.add_argument("--json", action="store_true",
                             help="print the report as one JSON object on the last line")
    return parser


def main(argv: list[str] | None = None) -> int:
    commands = _load_commands()
    args = build_parser(commands).parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        report = commands[args.command].run(args)
    except (ValueError, RuntimeError, OSError) as error:
        if args.json:
            print(json.dumps({"error": str(error)}))
        print(f"pdmp {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pdmp {args.command}: interrupted", file=sys.stderr)
        return 130
    report = _jsonable(report)
    exit_code = int(report.pop("_exit_code", 0)) if isinstance(report, dict) else 0
    if args.json:
        print(json.dumps(report))
    else:
        _print_report(report)
    return exit_code


if __name__ == "__main__":
    raise SystemExit(main())
