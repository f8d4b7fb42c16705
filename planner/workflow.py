"""The generic offline/online workflow over any scenario: learn, plan, validate.

Library functions (no argument parsing, no printing): the CLI in :mod:`stack.cli` and the
planner process call them.
"""

from __future__ import annotations

import csv
import io
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._files import write_text_atomically
from pdmp._model_io import ModelFileError
from pdmp._primitive import PlanResult
from planner.scenarios import DemoSet, Evaluation, Scenario
from planner.scenarios.demo_cache import default_cache_dir

__all__ = [
    "PlannedEnvironment",
    "default_model_path",
    "learn",
    "load_or_learn",
    "plan_environment",
    "validate",
    "write_trajectory_csv",
    "demo_lengths",
]


@dataclass(frozen=True)
class PlannedEnvironment:
    """A plan in one environment with its evaluation and whether the request was in range."""

    env: Any
    result: PlanResult
    evaluation: Evaluation
    in_range: bool

    def summary(self) -> dict[str, Any]:
        return {
            "plan_time_ms": self.result.plan_time_ms,
            "path_length_m": self.evaluation.path_length_m,
            "collision_free": self.evaluation.clearance_m > 0.0,
            "min_clearance_m": self.evaluation.clearance_m,
            "goal_error_m": self.evaluation.goal_error_m,
            "success": self.evaluation.success,
            "gp_variance": self.result.gp_variance,
            "in_range": self.in_range,
            **({"method": self.result.method, "verified": bool(self.result.accepted)}
               if hasattr(self.result, "method") else {}),
        }


def default_model_path(scenario: Scenario) -> Path:
    """Where ``pdmp learn`` puts a scenario's model unless told otherwise."""
    return default_cache_dir() / f"model-{scenario.name}-{scenario.config_hash[:12]}.npz"


def learn(
    scenario: Scenario,
    out: Path | None = None,
    cache_dir: Path | None = None,
    progress: bool = True,
) -> tuple[Any, Path, dict[str, Any]]:
    """Generate (or load) the demonstrations, fit the scenario's planner and save it.

    Returns the planner, the model path and a report.
    """
    cache_dir = default_cache_dir() if cache_dir is None else cache_dir
    started = time.perf_counter()
    demos = scenario.demonstrations(cache_dir, progress=progress)
    demo_s = time.perf_counter() - started
    started = time.perf_counter()
    planner = scenario.learn_planner(demos)
    learn_ms = (time.perf_counter() - started) * 1e3
    out = default_model_path(scenario) if out is None else Path(out)
    extra = {"demo_envs": [scenario.env_to_json(env) for env in demos.envs]}
    scenario.save_planner(out, planner, extra)
    report = {
        "scenario": scenario.name,
        "model": str(out),
        "demos": len(demos),
        **scenario.describe_planner(planner),
        "demo_time_s": demo_s,
        "learn_ms": learn_ms,
    }
    return planner, out, report


def load_or_learn(
    scenario: Scenario, model: Path | None, progress: bool = True
) -> tuple[Any, Path, bool]:
    """Load ``model`` (or the default model); learn when no model was named and none is cached.

    Returns the planner, its path and whether it was learned just now. A named model that does
    not match the scenario or its config raises :class:`ModelFileError`.
    """
    if model is not None:
        return scenario.load_planner(Path(model)), Path(model), False
    path = default_model_path(scenario)
    if path.exists():
        try:
            return scenario.load_planner(path), path, False
        except ModelFileError:
            pass  # stale or damaged cache: learn again below
    planner, path, _ = learn(scenario, path, progress=progress)
    return planner, path, True


def plan_environment(scenario: Scenario, planner: Any, env: Any) -> PlannedEnvironment:
    """Plan in one environment with the scenario's planner and evaluate the result."""
    result = scenario.plan_with(planner, env)
    evaluation = scenario.evaluate(env, result.positions)
    in_range = not (result.gp_variance > scenario.max_gp_variance)
    return PlannedEnvironment(env, result, evaluation, in_range)


def demo_lengths(scenario: Scenario, demos: DemoSet) -> np.ndarray:
    """Path length (M,) of each demonstration, measured like a planned path."""
    return np.array(
        [scenario.evaluate(env, q).path_length_m for env, q in zip(demos.envs, demos.positions,
                                                                   strict=True)]
    )


def validate(
    scenario: Scenario,
    planner: Any,
    n_envs: int,
    seed: int,
    progress: bool = True,
) -> tuple[dict[str, Any], list[PlannedEnvironment]]:
    """Plan ``n_envs`` random held-out environments; report success and quality."""
    if n_envs < 1:
        raise ValueError("envs: must be at least 1")
    from tqdm import tqdm

    rng = np.random.default_rng(seed)
    envs = scenario.sample_environments(n_envs, rng)
    planned = [
        plan_environment(scenario, planner, env)
        for env in tqdm(envs, desc=f"validate {scenario.name}", disable=not progress, unit="env")
    ]
    clearances = np.array([p.evaluation.clearance_m for p in planned])
    lengths = np.array([p.evaluation.path_length_m for p in planned])
    times_ms = np.array([p.result.plan_time_ms for p in planned])
    demos = scenario.demonstrations(default_cache_dir(), progress=False)
    report = {
        "scenario": scenario.name,
        "envs": n_envs,
        "seed": seed,
        "success_rate": float(np.mean([p.evaluation.success for p in planned])),
        "collision_free_rate": float(np.mean(clearances > 0.0)),
        "min_clearance_m": float(clearances.min()),
        "path_length_m": {"mean": float(lengths.mean()), "max": float(lengths.max())},
        "demo_path_length_m": {
            "mean": float(demo_lengths(scenario, demos).mean()),
            "max": float(demo_lengths(scenario, demos).max()),
        },
        "plan_time_ms": {
            "p50": float(np.percentile(times_ms, 50)),
            "p90": float(np.percentile(times_ms, 90)),
            "p99": float(np.percentile(times_ms, 99)),
            "max": float(times_ms.max()),
        },
        "flagged_out_of_range": int(sum(not p.in_range for p in planned)),
        "failures": [scenario.env_to_json(p.env) for p in planned if not p.evaluation.success][:20],
    }
    report.update(scenario.summarize_validation(planned))
    return report, planned


def write_trajectory_csv(
    path: Path, times: np.ndarray, positions: np.ndarray, state_names: list[str] | tuple[str, ...],
    extra_columns: dict[str, np.ndarray] | None = None,
) -> Path:
    """CSV with header ``t`` then each state variable by name, then any extra (T,) columns."""
    extra_columns = extra_columns or {}
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ["t", *state_names, *extra_columns]
    columns = [np.asarray(times)[:, None], np.asarray(positions)]
    columns += [np.asarray(values, dtype=float).reshape(len(times), 1)
                for values in extra_columns.values()]
    table = np.hstack(columns)
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow(header)
    for row in table:
        writer.writerow([f"{v:.9g}" for v in row])
    # atomically: a full disk keeps the previous file instead of leaving a truncated one
    return write_text_atomically(path, text.getvalue())
