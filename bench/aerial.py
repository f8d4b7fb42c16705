"""Aerial transport: the learned plan alone, then OMPL's optimal planners against it.

First the learned plan (:meth:`AerialTransport.plan_learned`: the classes' regression styles,
closed form, one verification each, no search) on ``--learned-envs`` environments of the family
drawn with ``--learned-seed`` (never a demonstration seed): its success (verified, in the GP
variance gate, collision-free on the envelope: ``method = "learned"``), the methods the full
planner falls back to elsewhere, and its online time from features, start and goal to a
verified trajectory (median of ``--time-repeats`` per environment; p50 and p99 over the
environments; the feature extraction is timed separately).

Then on ``--envs`` seeded environments of the random family (thesis 3.3.2, Table 3.3):

* OMPL RRT* and a second asymptotically optimal planner (``--other``, default BIT*) via
  :func:`planner.scenarios.aerial.planning.plan_with_ompl`: time to the first solution and the
  best object-centre path length held after 1 s, 5 s and the budget (default 30 s), with the same
  collision model and margin the online planner must keep;
* the online plan (:meth:`AerialTransport.plan`: per-class GPR styles, closed form, acceptance
  by the collision model), its wall time (median of ``--repeats``) and object-centre length.

Modern OMPL finds a first, long path in milliseconds here, so the honest comparison is the time a
planner needs to reach a path as short as ours: its first recorded best path no longer than ours
(a run that never gets there counts as the full budget). Printed as medians over the
environments; the last line is a JSON object:

* ``length_over_rrt30`` — our length over RRT*'s best after the budget (target <= 1.05);
* ``rrt_match_over_online`` — RRT*'s time to a path no longer than ours over our plan time
  (target >= 1e4);
* ``rrt_first_over_online``, ``rrt_first_length_over_ours`` — for the record;
* ``rrt_within_s`` — RRT*'s median time to a path within 0.5, 1, 2 and 4 % of its own best after
  the budget (keys ``"1.005"`` ... ``"1.04"``): the ``rrt_match_over_online`` a plan that much
  longer than the budget's best would get is this over our plan time;
* the same four for the other planner under ``other``.

The JSON also carries ``learned_success``, ``overall_success``, ``methods``, ``demos``,
``learned_plan_ms_p50``, ``learned_plan_ms_p99``, ``features_ms_p50`` and ``length_over_rrt30_max``.

    python bench/aerial.py [--config configs/aerial-transport-active.toml] [--learned-envs 2000]
        [--learned-seed 7919] [--budget 30] [--envs 10] [--seed 0] [--other BITstar]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

# the repository root, not bench/, leads the import path: bench/drivers.py would shadow the
# drivers package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

import numpy as np

from bench._args import refuse_bad
from pdmp._config import configs_dir
from planner.scenarios import load_scenario
from planner.scenarios.aerial.geometry import centre_lengths
from planner.scenarios.aerial.planning import plan_with_ompl


def time_to_match(run: dict[str, Any], length_m: float) -> float:
    """Seconds until the planner held a path no longer than ``length_m``; its budget if never."""
    for elapsed, _, length in run["history"]:
        if length <= length_m + 1e-9:
            return float(elapsed)
    return float(run["budget_s"])


WITHIN_FACTORS = (1.005, 1.01, 1.02, 1.04)
"""Lengths over RRT*'s best after the budget at which its time is reported (``rrt_within_s``)."""


def compare(run: dict[str, Any], our_length: float, online_s: float) -> dict[str, float]:
    best = run["final_length_m"]
    return {
        "length_over_rrt30": our_length / best if run["solved"] else math.nan,
        "rrt_match_over_online": time_to_match(run, our_length) / online_s,
        "rrt_first_over_online": (run["time_to_first_s"] / online_s if run["solved"]
                                  else math.nan),
        "rrt_first_length_over_ours": (run["first_length_m"] / our_length if run["solved"]
                                       else math.nan),
    }


def _plain(value: Any) -> Any:
    """JSON-safe: NaN and inf become None, numpy scalars floats."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _median(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return statistics.median(finite) if finite else math.nan


def learned_figures(scenario: Any, primitive: Any, count: int, seed: int,
                    repeats: int) -> dict[str, Any]:
    """Learned-plan success, fallback methods and online times on ``count`` environments."""
    from collections import Counter

    envs = scenario.sample_environments(count, np.random.default_rng(seed))
    methods: Counter[str] = Counter()
    learned_ok, overall_ok, plan_ms, feature_ms, failures = 0, 0, [], [], []
    classes = scenario.config.classes
    failed = []
    for env in envs:
        # first pass, the fixed model alone: the learned figure and its online time (no
        # fallback has run yet, so no background refit competes for the CPU)
        result = scenario.plan_learned(primitive, env)
        evaluation = scenario.evaluate(env, result.positions)
        if scenario.learned_ok(result) and evaluation.success:
            learned_ok += 1
            methods["learned"] += 1
            overall_ok += 1
        else:
            failed.append(env)
        started = time.perf_counter()
        features = scenario.features(env)
        feature_ms.append((time.perf_counter() - started) * 1e3)
        q0, goal = scenario.start_goal(env)
        margin = scenario.acceptance(env)
        samples = []
        for _ in range(repeats):
            started = time.perf_counter()
            primitive.plan_learned(features, q0, goal, margin, classes.learned_order,
                                   classes.learned_max_rank or None)
            samples.append(time.perf_counter() - started)
        plan_ms.append(statistics.median(samples) * 1e3)
    # second pass: the fallbacks (search, reversed, online OMPL that learns) on the failures
    for env in failed:
        failures.append(scenario.env_to_json(env))
        result = scenario.plan_with(primitive, env)
        evaluation = scenario.evaluate(env, result.positions)
        methods[result.method] += 1
        overall_ok += bool(evaluation.success and result.method != "none")
    failures = failures[:20]
    return {
        "learned_envs": count,
        "learned_seed": seed,
        "learned_success": learned_ok / count,
        "overall_success": overall_ok / count,
        "methods": dict(sorted(methods.items())),
        "learned_plan_ms_p50": float(np.percentile(plan_ms, 50)),
        "learned_plan_ms_p99": float(np.percentile(plan_ms, 99)),
        "features_ms_p50": float(np.percentile(feature_ms, 50)),
        "failures": failures,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=30.0, help="OMPL seconds per planner")
    parser.add_argument("--envs", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=30, help="online plan repetitions")
    parser.add_argument("--other", default="BITstar", choices=["BITstar", "InformedRRTstar"],
                        help="the second asymptotically optimal OMPL planner")
    parser.add_argument("--config", default=str(configs_dir() / "aerial-transport-active.toml"))
    parser.add_argument("--learned-envs", type=int, default=2000)
    parser.add_argument("--learned-seed", type=int, default=7919,
                        help="seed of the learned-plan sample (never a demonstration seed)")
    parser.add_argument("--time-repeats", type=int, default=5)
    args = parser.parse_args()
    refuse_bad(parser, [("--budget", args.budget, "> 0"), ("--envs", args.envs, ">= 1"),
                        ("--repeats", args.repeats, ">= 1"),
                        ("--learned-envs", args.learned_envs, ">= 1"),
                        ("--time-repeats", args.time_repeats, ">= 1")])

    from ompl import util as ou

    ou.RNG.setSeed(1000 + args.seed)
    scenario = load_scenario("aerial-transport", args.config)
    demos = scenario.demonstrations(None, progress=False)
    primitive = scenario.learn_planner(demos)
    learned = learned_figures(scenario, primitive, args.learned_envs, args.learned_seed,
                              args.time_repeats)
    learned["demos"] = len(demos)
    print(json.dumps(_plain({k: v for k, v in learned.items() if k != "failures"})), flush=True)
    envs = scenario.sample_environments(args.envs, np.random.default_rng(args.seed))
    checkpoints = sorted({c for c in (1.0, 5.0) if c < args.budget} | {args.budget})
    margin = scenario.config.classes.accept_margin_m
    resolution = scenario.config.demonstrations.motion_resolution_m
    rows = []
    for index, env in enumerate(envs):
        result = scenario.plan_with(primitive, env)
        samples = []
        for _ in range(args.repeats):
            started = time.perf_counter()
            scenario.plan_with(primitive, env)
            samples.append(time.perf_counter() - started)
        online_s = statistics.median(samples)
        ours = float(centre_lengths(result.positions[None])[0])
        evaluation = scenario.evaluate(env, result.positions)
        runs = {}
        for name in ("RRTstar", args.other):
            runs[name] = plan_with_ompl(env, name, args.budget, checkpoints, scenario.geometry,
                                        scenario.config.bounds, margin, resolution)
        row = {
            "env": index,
            "online_ms": online_s * 1e3,
            "our_length_m": ours,
            "our_clearance_m": evaluation.clearance_m,
            "class": result.class_label,
            "variant": result.variant or "forward",
            "straight_m": scenario.straight_length(env),
        }
        for name, run in runs.items():
            key = "rrt" if name == "RRTstar" else "other"
            row[f"{key}_first_s"] = run["time_to_first_s"]
            row[f"{key}_first_length_m"] = run["first_length_m"]
            row[f"{key}_best_length_m"] = dict(zip([f"{c:g}s" for c in checkpoints],
                                                   run["best_length_m"], strict=True))
            row[f"{key}_match_s"] = time_to_match(run, ours)
            row[f"{key}_within_s"] = {f"{factor:g}": time_to_match(
                run, factor * run["final_length_m"]) if run["solved"] else math.nan
                for factor in WITHIN_FACTORS}
            row[key] = compare(run, ours, online_s)
        rows.append(row)
        print(f"env {index}: ours {ours:.3f} m in {online_s * 1e3:.2f} ms ({row['class']}, "
              f"{row['variant']}); RRT* first {row['rrt_first_s']:.3f} s "
              f"{row['rrt_first_length_m']:.3f} m, best {runs['RRTstar']['final_length_m']:.3f} m,"
              f" match {row['rrt_match_s']:.2f} s; {args.other} best "
              f"{runs[args.other]['final_length_m']:.3f} m, match {row['other_match_s']:.2f} s",
              flush=True)

    def medians(key: str) -> dict[str, float]:
        return {name: _median([row[key][name] for row in rows])
                for name in ("length_over_rrt30", "rrt_match_over_online",
                             "rrt_first_over_online", "rrt_first_length_over_ours")}

    summary: dict[str, Any] = {
        **learned,
        "length_over_rrt30_max": max((row["rrt"]["length_over_rrt30"] for row in rows
                                      if math.isfinite(row["rrt"]["length_over_rrt30"])),
                                     default=math.nan),
        "envs": args.envs,
        "seed": args.seed,
        "budget_s": args.budget,
        "margin_m": margin,
        **medians("rrt"),
        "rrt_within_s": {f"{factor:g}": _median([row["rrt_within_s"][f"{factor:g}"]
                                                 for row in rows])
                         for factor in WITHIN_FACTORS},
        "other": {"planner": args.other, **medians("other")},
        "online_ms_median": _median([row["online_ms"] for row in rows]),
        "our_length_m_median": _median([row["our_length_m"] for row in rows]),
        "rrt_best_length_m_median": _median([row["rrt_best_length_m"][f"{args.budget:g}s"]
                                             for row in rows]),
        "all_ours_collision_free": all(row["our_clearance_m"] >= 0.0 for row in rows),
        "targets": {"length_over_rrt30": "<= 1.05", "rrt_match_over_online": ">= 1e4",
                    "learned_success": ">= 0.99", "overall_success": "1.0",
                    "learned_plan_ms_p50": "<= 0.3", "learned_plan_ms_p99": "<= 1",
                    "demos": "<= 200"},
    }
    summary["met"] = {
        "length_over_rrt30": bool(summary["length_over_rrt30"] <= 1.05),
        "rrt_match_over_online": bool(summary["rrt_match_over_online"] >= 1e4),
        "learned_success": bool(summary["learned_success"] >= 0.99),
        "overall_success": bool(summary["overall_success"] >= 1.0),
        "learned_plan_ms_p50": bool(summary["learned_plan_ms_p50"] <= 0.3),
        "learned_plan_ms_p99": bool(summary["learned_plan_ms_p99"] <= 1.0),
        "demos": bool(summary["demos"] <= 200),
    }
    print(json.dumps(_plain({**summary, "rows": rows})))


if __name__ == "__main__":
    main()
