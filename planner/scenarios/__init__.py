"""Scenario registry: one module per scenario, its settings in ``configs/<name>.toml``."""

from __future__ import annotations

import importlib
from pathlib import Path

from pdmp._config import configs_dir, load_toml
from planner.scenarios.base import DemoSet, Evaluation, Scenario

__all__ = ["SCENARIOS", "load_scenario", "DemoSet", "Evaluation", "Scenario"]

# name -> (module, scenario class, config class)
SCENARIOS: dict[str, tuple[str, str, str]] = {
    "hurdle-2d": ("planner.scenarios.hurdle2d", "Hurdle2D", "HurdleConfig"),
    "tracks": ("planner.scenarios.tracks", "Tracks", "TracksConfig"),
    "aerial-transport": ("planner.scenarios.aerial.scenario", "AerialTransport", "AerialConfig"),
    "hang-dry": ("planner.scenarios.hangdry.scenario", "HangDry", "HangDryConfig"),
}


def load_scenario(name: str, config_path: str | Path | None = None) -> Scenario:
    """The scenario ``name`` configured by ``config_path`` (default ``configs/<name>.toml``)."""
    if name not in SCENARIOS:
        raise ValueError(f"scenario: unknown {name!r}; known: {', '.join(sorted(SCENARIOS))}")
    module_name, class_name, config_name = SCENARIOS[name]
    module = importlib.import_module(module_name)
    path = Path(config_path) if config_path is not None else configs_dir() / f"{name}.toml"
    config = load_toml(getattr(module, config_name), path)
    return getattr(module, class_name)(config, path)
