"""``pdmp validate SCENARIO --envs N --seed S``: random held-out environments.

A scenario whose missions have a number of obstacles (``hang-dry``) takes ``--obstacles K``
(default: ``i mod 4`` obstacles for environment ``i``) through its ``validate_missions`` hook.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from planner.workflow import load_or_learn, validate
from stack.commands.common import add_scenario_argument, progress_enabled, scenario_from_args

NAME = "validate"
HELP = "plan N random held-out environments and report success rate, clearance, length, time"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_argument(parser)
    parser.add_argument("--envs", type=int, default=200, help="number of environments")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--model", type=Path, default=None, help="model file")
    parser.add_argument("--plot", type=Path, default=None,
                        help="write a PNG of (up to 25 of) the validation plans")
    parser.add_argument("--obstacles", type=int, default=None, metavar="K",
                        help="obstacles per mission (hang-dry; default: 0, 1, 2, 3 in turn)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    scenario = scenario_from_args(args)
    missions = getattr(scenario, "validate_missions", None)
    if args.obstacles is not None and missions is None:
        raise ValueError(f"--obstacles: scenario {scenario.name!r} has no obstacle count")
    primitive, model_path, _ = load_or_learn(scenario, args.model, progress_enabled(args))
    if missions is not None:
        report, planned = missions(primitive, args.envs, args.seed, args.obstacles,
                                   progress_enabled(args))
        report["model"] = str(model_path)
        if args.plot is not None:
            report["plot"] = str(scenario.plot_validation(args.plot, planned))
        if report["success_rate"] < 1.0:
            report["_exit_code"] = 1
        return report
    report, planned = validate(scenario, primitive, args.envs, args.seed, progress_enabled(args))
    report["model"] = str(model_path)
    if args.plot is not None:
        from planner.plotting import plot_plans
        from planner.scenarios.demo_cache import default_cache_dir

        demos = scenario.demonstrations(default_cache_dir(), progress=False)
        report["plot"] = str(plot_plans(args.plot, scenario, demos, planned[:25]))
    if report["success_rate"] < 1.0:
        report["_exit_code"] = 1
    return report
