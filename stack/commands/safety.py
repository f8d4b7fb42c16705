"""``pdmp safety SCENARIO [--unsafe SPEC.json] [--out MODEL] [--plot DIR] [--json]``.

Runs the demonstration-management loop (thesis 4.2) against the unsafe sets of the scenario's
``[safety]`` table or of ``--unsafe``, saves the managed model (its demonstration set goes into
the model's metadata and into a demonstration file beside it), checks ``--validate`` random
held-out environments, and writes the thesis's Fig. 4.4 and 4.5 with ``--plot``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._config import config_hash
from pdmp._files import write_together
from pdmp._management import (
    ManagedScenario,
    ManagementSettings,
    manage_demonstrations,
    validate_safety,
)
from pdmp._model_io import model_arrays
from pdmp._safety import parse_unsafe_sets, unsafe_sets_to_json
from planner.scenarios.demo_cache import default_cache_dir, demo_arrays
from planner.workflow import default_model_path
from stack.commands.common import (
    add_scenario_argument,
    progress_enabled,
    read_json_file,
    scenario_from_args,
)

NAME = "safety"
HELP = ("check demonstrations and generalized motions against unsafe sets; remove unsafe "
        "demonstrations, add safe ones until every style over the range is safe; save the model")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_argument(parser)
    parser.add_argument("--unsafe", type=Path, default=None, metavar="SPEC.json",
                        help="unsafe sets (JSON, {\"unsafe_sets\": [...]}); default: the config's "
                             "[safety] table")
    parser.add_argument("--out", type=Path, default=None, metavar="MODEL",
                        help="managed model to write (default: beside the learned model, "
                             "'-managed' appended)")
    parser.add_argument("--plot", type=Path, default=None, metavar="DIR",
                        help="write the style-space (Fig. 4.4) and trajectory (Fig. 4.5) plots")
    parser.add_argument("--validate", type=int, default=1000, metavar="N",
                        help="random held-out environments checked at the end (0: none)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the validation sample")


def managed_model_path(scenario: Any) -> Path:
    """Default output: the learned model's path with ``-managed`` before the suffix."""
    path = default_model_path(scenario)
    return path.with_name(f"{path.stem}-managed{path.suffix}")


def _run_per_class(scenario: Any, args: argparse.Namespace) -> dict[str, Any]:
    """Scenarios with homotopy classes (aerial-transport) manage each class on its own."""
    if args.plot is not None:
        raise ValueError(
            f"--plot: the {scenario.name} management figures come from "
            f"`pdmp demos {scenario.name} --plot DIR`"
        )
    if hasattr(scenario, "with_cylinder") and not scenario.fixed_obstacles:
        scenario = scenario.with_cylinder()  # thesis 4.3.2: the new cylinder near the start
    if args.unsafe is not None:
        unsafe_sets = parse_unsafe_sets(read_json_file(args.unsafe, "--unsafe"),
                                        scenario.state_names, source=str(args.unsafe))
    else:
        unsafe_sets = scenario.unsafe_sets()
    progress = progress_enabled(args)
    demos = scenario.demonstrations(default_cache_dir(), progress=progress)
    result = scenario.manage_demonstrations(demos, unsafe_sets, progress=progress,
                                            write_dir=default_cache_dir())
    out = managed_model_path(scenario) if args.out is None else Path(args.out)
    report = result.report()
    scenario.save_planner(out, result.primitive, {
        "managed": True,
        "demo_envs": [scenario.env_to_json(record.env) for record in result.records],
        "unsafe_sets": unsafe_sets_to_json(unsafe_sets),
        "management": {key: report[key] for key in ("removed", "added", "iterations",
                                                    "final_unsafe")},
    })
    output: dict[str, Any] = {
        "scenario": scenario.name,
        "model": str(out),
        "unsafe_sets": [s.label for s in unsafe_sets],
        **report,
    }
    if args.validate > 0:
        from planner.workflow import validate

        validation, _ = validate(scenario, result.primitive, args.validate, args.seed,
                                 progress=progress)
        output["validation"] = {key: validation[key] for key in (
            "success_rate", "collision_free_rate", "min_clearance_m")}
        if validation["success_rate"] < 1.0:
            output["_exit_code"] = 1
    return output


def run(args: argparse.Namespace) -> dict[str, Any]:
    scenario = scenario_from_args(args)
    if hasattr(scenario, "manage_demonstrations"):
        return _run_per_class(scenario, args)
    if not isinstance(scenario, ManagedScenario):
        raise ValueError(
            f"scenario {scenario.name!r} has no demonstration generator for the management loop "
            "(needs environment_range and make_demonstration(env, unsafe_sets, initial_guess))"
        )
    safety = getattr(scenario.config, "safety", None)
    if args.unsafe is not None:
        unsafe_sets = parse_unsafe_sets(read_json_file(args.unsafe, "--unsafe"),
                                        scenario.state_names, source=str(args.unsafe))
        constrained = False  # the scenario's demonstrations were not made with these sets
    elif safety is not None and safety.unsafe_sets:
        unsafe_sets = safety.sets(scenario.state_names)
        constrained = safety.constrain_demonstrations
    else:
        raise ValueError(
            f"no unsafe sets: give --unsafe SPEC.json or a [safety] table in {scenario.config_path}"
        )
    settings = safety.management if safety is not None else ManagementSettings()
    progress = progress_enabled(args)
    demos = scenario.demonstrations(default_cache_dir(), progress=progress)
    result = manage_demonstrations(scenario, demos, unsafe_sets, settings,
                                   constrained=constrained, progress=progress)

    out = managed_model_path(scenario) if args.out is None else Path(args.out)
    demos_path = out.with_name(f"{out.stem}.demos.npz")
    spec = unsafe_sets_to_json(unsafe_sets)
    records = result.records
    demo_settings = {
        "managed_from_config": scenario.config_hash,
        "unsafe_sets": spec,
        "origins": [r.origin for r in records],
        "iterations_added": [r.iteration for r in records],
    }
    env_json = [scenario.env_to_json(r.env) for r in records]
    demos_hash = config_hash(demo_settings)
    demos_arrays = demo_arrays(scenario.name, demos_hash, demo_settings, env_json,
                               [r.times for r in records], [r.positions for r in records],
                               list(result.demos.labels))
    report = result.report
    summary = {key: report[key] for key in (
        "removed", "added", "iterations", "initial_unsafe", "final_unsafe", "final_demos",
        "criterion_s", "generator_s")}
    arrays = model_arrays(
        result.primitive, scenario.name, scenario.config_hash, list(scenario.state_names),
        list(scenario.env_param_names),
        extra={
            "managed": True,
            "demo_envs": env_json,
            "demo_origins": [r.origin for r in records],
            "demos_file": demos_path.name,
            "demos_settings_hash": demos_hash,  # demo_cache.load_demos reads it back
            "unsafe_sets": spec,
            "management": summary,
        },
    )
    # the model and its demonstrations as one unit: a crash never leaves one without the other
    write_together({
        out: lambda stream: np.savez(stream, **arrays),
        demos_path: lambda stream: np.savez_compressed(stream, **demos_arrays),
    })
    output: dict[str, Any] = {
        "scenario": scenario.name,
        "model": str(out),
        "demos_file": str(demos_path),
        "unsafe_sets": [s.label for s in unsafe_sets],
        **{key: value for key, value in report.items() if key != "history"},
        "history": report["history"],
    }
    if args.validate > 0:
        output["validation"] = validate_safety(scenario, result.primitive, unsafe_sets,
                                               args.validate, args.seed)
    if args.plot is not None:
        from planner.safety_plots import plot_management

        paths = plot_management(args.plot, scenario, result, unsafe_sets)
        output["plots"] = {name: str(path) for name, path in paths.items()}
    validation = output.get("validation")
    if validation is not None and (validation["unsafe"] or validation["failures"]):
        output["_exit_code"] = 1
    return output
