"""Arguments and helpers shared by several commands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from planner.scenarios import SCENARIOS, Scenario, load_scenario

__all__ = ["add_scenario_argument", "scenario_from_args", "read_json_file", "progress_enabled"]


def add_scenario_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help=f"one of: {', '.join(SCENARIOS)}")
    parser.add_argument("--config", type=Path, default=None,
                        help="config file (default: configs/SCENARIO.toml)")


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    return load_scenario(args.scenario, args.config)


def read_json_file(path: Path, what: str) -> Any:
    """A user's JSON file, parsed strictly (:func:`pdmp._config.parse_json`)."""
    from pdmp._config import parse_json

    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise ValueError(f"{what}: no such file {path}") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f"{what}: cannot read {path} ({error})") from None
    return parse_json(text, f"{what} {path}")


def progress_enabled(args: argparse.Namespace) -> bool:
    """Progress bars go to stderr, and only to a terminal or when not in --json mode."""
    return not getattr(args, "json", False) or sys.stderr.isatty()
