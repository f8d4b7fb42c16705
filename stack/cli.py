"""The ``pdmp`` command line: parses arguments and calls library functions, nothing more.

Each command lives in :mod:`stack.commands` as a module with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> dict``. The dict is the command's report: printed
human-readably, and with ``--json`` as one JSON object on the last line of standard output.
"""

from __future__ import annotations

import argparse
import importlib
import logging
from typing import Any

from bus.runtime import finish

__all__ = ["COMMANDS", "main"]

# order = order in --help
COMMANDS = ["demo", "learn", "plan", "validate"]
OPTIONAL_COMMANDS = ["demos", "safety", "compare", "up", "agent", "replay", "record-repair",
                     "planner-node", "sim-node", "router", "credentials"]
# commands whose module is not stack.commands.<name>
MODULES = {"router": "stack.router"}


def _load_commands() -> dict[str, Any]:
    modules = {}
    for name in COMMANDS + OPTIONAL_COMMANDS:
        module_name = MODULES.get(name, "stack.commands." + name.replace("-", "_"))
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
    return finish(f"pdmp {args.command}", args, commands[args.command].run)

if __name__ == "__main__":
    raise SystemExit(main())
