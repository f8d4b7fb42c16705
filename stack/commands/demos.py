"""``pdmp demos SCENARIO [--cache-dir DIR] [--workers N] [--force] [--plot DIR]``.

Runs the scenario's demonstration generator (for aerial-transport: OMPL, one process per
demonstration over all cores, with a progress bar) and caches the set on disk with the settings
that made it. A set already cached with the same settings is reported, not re-planned, unless
``--force``. ``--plot DIR`` writes the scenario's figures (aerial: thesis Fig. 3.5, 3.7, 4.7, 4.9).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path
from typing import Any

from planner.scenarios.demo_cache import default_cache_dir
from stack.commands.common import add_scenario_argument, progress_enabled, scenario_from_args

NAME = "demos"
HELP = "generate the scenario's demonstrations (in parallel, progress bar) and cache them"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_argument(parser)
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="cache folder (default: $PDMP_CACHE_DIR or ~/.cache/pdmp-stack)")
    parser.add_argument("--workers", type=int, default=None,
                        help="parallel planner processes (default: the config; 0 = all cores)")
    parser.add_argument("--force", action="store_true",
                        help="plan again even when a cached set with these settings exists")
    parser.add_argument("--plot", type=Path, default=None, metavar="DIR",
                        help="write the scenario's figures of its demonstrations and plans")
    parser.add_argument("--active", action="store_true",
                        help="aerial-transport: the space-filling + active-learning set of the "
                             "config's [active] section; writes its learning curve (JSON, PNG)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    scenario = scenario_from_args(args)
    cache_dir = Path(args.cache_dir) if args.cache_dir is not None else default_cache_dir()
    if args.workers is not None and args.workers < 0:
        raise ValueError(f"--workers: must be >= 0 (0 = all cores), got {args.workers}")
    started = time.perf_counter()
    generate = getattr(scenario, "generate_demonstrations", None)
    if args.active:
        active = getattr(scenario, "active_report", None)
        if active is None:
            raise ValueError(f"--active: scenario {scenario.name!r} has no active demonstrations")
        report = active(cache_dir, n_workers=args.workers, force=args.force,
                        progress=progress_enabled(args))
    elif generate is not None:
        report = generate(cache_dir, n_workers=args.workers, force=args.force,
                          progress=progress_enabled(args))
    else:
        demos = scenario.demonstrations(cache_dir, progress=progress_enabled(args))
        report = {"demos": len(demos), "labels": dict(Counter(demos.labels))}
    if args.plot is not None:
        write_figures = getattr(scenario, "write_figures", None)
        if write_figures is None:
            raise ValueError(f"--plot: scenario {scenario.name!r} has no figures")
        report["plots"] = {name: str(path) for name, path in write_figures(args.plot).items()}
    return {"scenario": scenario.name, "cache_dir": str(cache_dir), **report,
            "wall_time_s": time.perf_counter() - started}
