"""``pdmp compare SCENARIO [--plot DIR]``: a scenario's method comparison (tracks: Table 5.2).

For ``tracks`` (thesis 5.5): a single DMP, a PDMP with 4 and with 64 demonstrations and the
seg-PDMP with 4, over every course setting, unseen curvatures, offsets, via-points and
recombined course orders; the report holds thesis Tables 5.1 and 5.2 with this run's numbers.
A scenario takes part by providing ``compare_methods(cache_dir, plot_dir, n_heldout, seed)``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from planner.commands.common import add_scenario_argument, scenario_from_args
from planner.demo_cache import default_cache_dir

NAME = "compare"
HELP = "compare DMP / PDMP / seg-PDMP on a scenario (tracks: thesis Table 5.2 with numbers)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_argument(parser)
    parser.add_argument("--plot", type=Path, default=None,
                        help="directory for the PNG figures (thesis Fig. 5.3, 5.4, 5.6)")
    parser.add_argument("--heldout", type=int, default=32,
                        help="missions with unseen curvatures (default: 32)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the held-out set")


def run(args: argparse.Namespace) -> dict[str, Any]:
    scenario = scenario_from_args(args)
    if not hasattr(scenario, "compare_methods"):
        raise ValueError(f"compare: scenario {scenario.name!r} has no method comparison; "
                         "'tracks' has one")
    if args.heldout < 1:
        raise ValueError("--heldout: must be at least 1")
    return scenario.compare_methods(default_cache_dir(), args.plot, args.heldout, args.seed)
