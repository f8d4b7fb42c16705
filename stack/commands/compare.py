"""``pdmp compare SCENARIO [--plot DIR]``: a scenario's method comparison (tracks: Table 5.2).

For ``tracks`` (thesis 5.5): a single DMP, a PDMP with 4 and with 64 demonstrations and the
seg-PDMP with 4, over every course setting, unseen curvatures, offsets, via-points and
recombined course orders; the report holds thesis Tables 5.1 and 5.2 with this run's numbers.
For ``hang-dry`` (thesis 6.2): Table 6.2, per phase N, demonstrations M, styles L, samples,
demonstration, learning and online times beside the thesis's, and the single-PDMP count
``prod M_p`` computed from the phases (``--heldout`` missions time the online planner).
A scenario takes part by providing ``compare_methods(cache_dir, plot_dir, n_heldout, seed)``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from planner.scenarios.demo_cache import default_cache_dir
from stack.commands.common import add_scenario_argument, scenario_from_args

NAME = "compare"
HELP = ("compare DMP / PDMP / seg-PDMP on a scenario (tracks: thesis Table 5.2; hang-dry: "
        "Table 6.2)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_argument(parser)
    parser.add_argument("--plot", type=Path, default=None,
                        help="directory for the PNG figures (tracks: thesis Fig. 5.3, 5.4, "
                             "5.6; hang-dry: Fig. 6.7, 6.8, 6.9)")
    parser.add_argument("--heldout", type=int, default=32,
                        help="missions with unseen curvatures (default: 32)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the held-out set")


def run(args: argparse.Namespace) -> dict[str, Any]:
    scenario = scenario_from_args(args)
    if not hasattr(scenario, "compare_methods"):
        raise ValueError(f"compare: scenario {scenario.name!r} has no method comparison; "
                         "'tracks' and 'hang-dry' have one")
    if args.heldout < 1:
        raise ValueError("--heldout: must be at least 1")
    return scenario.compare_methods(default_cache_dir(), args.plot, args.heldout, args.seed)
