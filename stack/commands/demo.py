"""``pdmp demo [SCENARIO]``: the quick start — learn, plan a few unseen environments, plot."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from planner.plotting import plot_plans
from planner.scenarios import SCENARIOS, load_scenario
from planner.scenarios.demo_cache import default_cache_dir
from planner.workflow import learn, plan_environment, write_trajectory_csv
from stack.commands.common import progress_enabled

NAME = "demo"
HELP = "learn a scenario on its embedded defaults, plan unseen environments, write a plot"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", nargs="?", default="hurdle-2d", metavar="SCENARIO",
                        help=f"one of: {', '.join(SCENARIOS)} (default: hurdle-2d)")
    parser.add_argument("--out", type=Path, default=Path("out/demo"),
                        help="output directory (default: out/demo)")
    parser.add_argument("--envs", type=int, default=6, help="unseen environments to plan")
    parser.add_argument("--seed", type=int, default=1, help="random seed")


def run(args: argparse.Namespace) -> dict[str, Any]:
    scenario = load_scenario(args.scenario)
    primitive, model_path, learn_report = learn(
        scenario, args.out / f"model-{scenario.name}.npz", progress=progress_enabled(args)
    )
    envs = scenario.sample_environments(args.envs, np.random.default_rng(args.seed))
    planned = [plan_environment(scenario, primitive, env) for env in envs]
    for index, item in enumerate(planned):
        write_trajectory_csv(args.out / f"{scenario.name}-{index:03d}.csv", item.result.times,
                             item.result.positions, scenario.state_names)
    demos = scenario.demonstrations(default_cache_dir(), progress=False)
    plot = plot_plans(args.out / f"{scenario.name}.png", scenario, demos, planned)
    return {
        "scenario": scenario.name,
        "model": str(model_path),
        "demos": learn_report["demos"],
        "plot": str(plot),
        "plans": [{"env": scenario.env_to_json(p.env), **p.summary()} for p in planned],
        "success_rate": float(np.mean([p.evaluation.success for p in planned])),
    }
