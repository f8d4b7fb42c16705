"""``pdmp plan SCENARIO --env ENV.json [--model MODEL] [--out DIR] [--plot PNG]``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from planner.workflow import load_or_learn, plan_environment, write_trajectory_csv
from stack.commands.common import (
    add_scenario_argument,
    progress_enabled,
    read_json_file,
    scenario_from_args,
)

#: plans drawn by --plot at most (the first ones)
MAX_PLOTTED = 200

NAME = "plan"
HELP = "plan one or more environments online; write trajectory CSVs and an optional plot"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_argument(parser)
    parser.add_argument("--env", type=Path, required=True,
                        help="JSON file with one environment or a list of them")
    parser.add_argument("--model", type=Path, default=None,
                        help="model file (default: the cached model, learned if missing)")
    parser.add_argument("--out", type=Path, default=Path("out/plans"),
                        help="directory for the trajectory CSVs (default: out/plans)")
    parser.add_argument("--plot", type=Path, default=None, help="write a PNG of the plans")


def run(args: argparse.Namespace) -> dict[str, Any]:
    scenario = scenario_from_args(args)
    envs = scenario.parse_environments(read_json_file(args.env, "--env"), source=str(args.env))
    primitive, model_path, learned = load_or_learn(scenario, args.model, progress_enabled(args))
    # Trajectories go to their CSV at once and are dropped (100k environments kept every plan,
    # ~145 KB each, in memory); only the few a plot shows are kept.
    planned, rows = [], []
    refused = 0
    from tqdm import tqdm

    for index, env in enumerate(tqdm(envs, desc=f"{scenario.name} plans", unit="plan",
                                     disable=not progress_enabled(args) or len(envs) < 50)):
        item = plan_environment(scenario, primitive, env)
        if args.plot is not None and len(planned) < MAX_PLOTTED:
            planned.append(item)
        if not getattr(item.result, "accepted", True):
            # failed verification after every fallback: never written out to be flown
            refused += 1
            rows.append({"env": scenario.env_to_json(env), "csv": None, **item.summary(),
                         "refused": "no motion passed the collision check"})
            continue
        extra = scenario.trajectory_columns(item.result.positions) if hasattr(
            scenario, "trajectory_columns") else None
        csv_path = write_trajectory_csv(
            args.out / f"{scenario.name}-{index:03d}.csv", item.result.times,
            item.result.positions, scenario.state_names, extra,
        )
        rows.append({"env": scenario.env_to_json(env), "csv": str(csv_path), **item.summary()})
    report: dict[str, Any] = {
        "scenario": scenario.name,
        "model": str(model_path),
        "learned_now": learned,
        "plans": rows,
    }
    if args.plot is not None:
        from planner.plotting import plot_plans

        demos = scenario.demonstrations(_cache(), progress=False)
        report["plot"] = str(plot_plans(args.plot, scenario, demos, planned))
    if refused:
        report["refused"] = refused
        report["_exit_code"] = 1
    if any(not row["in_range"] for row in rows):
        report["warning"] = (
            "some environments are far outside the demonstrated range (GP variance above "
            f"{scenario.max_gp_variance}); their plans are extrapolations"
        )
    return report


def _cache() -> Path:
    from planner.scenarios.demo_cache import default_cache_dir

    return default_cache_dir()
