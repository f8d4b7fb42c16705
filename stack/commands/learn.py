"""``pdmp learn SCENARIO [--out MODEL]``: demonstrations -> PDMP + GPR -> model file."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from planner.workflow import learn
from stack.commands.common import add_scenario_argument, progress_enabled, scenario_from_args

NAME = "learn"
HELP = "generate or load the demonstrations, learn the PDMP and its mapping, save the model"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_argument(parser)
    parser.add_argument("--out", type=Path, default=None,
                        help="model file to write (default: in the cache directory)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    scenario = scenario_from_args(args)
    _, _, report = learn(scenario, args.out, progress=progress_enabled(args))
    return report
