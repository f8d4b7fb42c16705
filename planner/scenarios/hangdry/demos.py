"""The hang-dry demonstration set: generation (in parallel, with a progress bar) and its cache.

A set is keyed by the SHA-256 of everything that shapes it: the optimizer's name, the robot,
cloth, formation, world, optimizer and demonstration settings, and the two URDF files' contents
(the body dimensions come from them). It is looked up in the package's committed ``data/``
folder, then in the cache folder; otherwise generated and written to the cache. Each
demonstration carries its per-sample phase labels (a run-length string) and, in a JSON beside the
``.npz``, the avoidance sides and the optimizer's time per phase.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._config import config_hash, to_plain
from pdmp._files import write_text_atomically
from pdmp._segmented import encode_label_runs
from planner.scenarios.demo_cache import load_demos, save_demos
from planner.scenarios.hangdry.environment import (
    HangDryEnv,
    environment_to_json,
    parse_environment,
)
from planner.scenarios.hangdry.layout import Layout
from planner.scenarios.hangdry.optimizer import OPTIMIZER, demonstrate

__all__ = ["HangDryDemos", "committed_dir", "settings_hash", "load_set", "generate_set"]

SCENARIO = "hang-dry"


@dataclass(frozen=True)
class HangDryDemos:
    """A demonstration set: environments, times (T_m,), positions (T_m, 14), label runs, the
    avoidance side of each obstacle, and the optimizer's seconds per phase of each demonstration.
    """

    envs: list[HangDryEnv]
    times: list[np.ndarray]
    positions: list[np.ndarray]
    labels: list[str]
    sides: list[list[float]]
    solve_s: list[dict[str, float]]
    settings_hash: str

    def __len__(self) -> int:
        return len(self.positions)


def committed_dir() -> Path:
    """The package's ``data/`` folder (a committed set, so tests need no optimizer run)."""
    return Path(__file__).resolve().parent / "data"


def _file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def settings_hash(layout: Layout, urdf_paths: tuple[Path, Path]) -> tuple[str, dict[str, Any]]:
    """The cache key and the settings it hashes (see the module docstring)."""
    config = layout.config
    # The URDFs are keyed by their content (urdf_sha256) and file name, not by where the
    # repository keeps them: moving the models folder must not orphan the committed set.
    robot, cloth = to_plain(config.robot), to_plain(config.cloth)
    robot["urdf"], cloth["urdf"] = Path(robot["urdf"]).name, Path(cloth["urdf"]).name
    settings = {
        "optimizer_name": OPTIMIZER,
        "robot": robot, "cloth": cloth,
        "formation": to_plain(config.formation), "world": to_plain(config.world),
        "optimizer": to_plain(config.optimizer), "validation": to_plain(config.validation),
        "demonstrations": to_plain(config.demonstrations),
        "urdf_sha256": [_file_digest(path) for path in urdf_paths],
    }
    return config_hash(settings), settings


def _paths(folder: Path, key: str) -> tuple[Path, Path]:
    stem = Path(folder) / f"demos-{SCENARIO}-{key[:16]}"
    return stem.with_suffix(".npz"), stem.with_suffix(".json")


def load_set(folder: Path | None, key: str) -> HangDryDemos | None:
    """The set cached in ``folder`` under ``key``, or None."""
    if folder is None:
        return None
    npz, side_file = _paths(folder, key)
    cached = load_demos(npz, SCENARIO, key)
    if cached is None or not side_file.exists():
        return None
    try:
        info = json.loads(side_file.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if info.get("settings_hash") != key:
        return None
    envs = [parse_environment(item, f"demonstration {m}") for m, item in enumerate(cached["envs"])]
    return HangDryDemos(envs, cached["times"], cached["positions"], cached["labels"],
                        info["sides"], info["solve_s"], key)


def _one(args: tuple[Layout, HangDryEnv]) -> tuple[np.ndarray, np.ndarray, str, list[float],
                                                   dict[str, float]]:
    layout, env = args
    demo = demonstrate(layout, env)
    solve: dict[str, float] = {}
    for solution in demo.solutions:
        solve[solution.phase] = solve.get(solution.phase, 0.0) + solution.solve_s
    return demo.times, demo.positions, encode_label_runs(demo.labels), demo.sides, solve


def generate_set(layout: Layout, envs: list[HangDryEnv], key: str, settings: dict[str, Any],
                 cache_dir: Path | None, workers: int = 1, progress: bool = True
                 ) -> HangDryDemos:
    """Optimize every demonstration (``workers`` processes) and cache the set in ``cache_dir``."""
    from tqdm import tqdm

    jobs = [(layout, env) for env in envs]
    started = time.perf_counter()
    bar = tqdm(total=len(jobs), desc="hang-dry demonstrations (casadi/IPOPT)", unit="demo",
               disable=not progress)
    results = []
    if workers <= 1:
        for job in jobs:
            results.append(_one(job))
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for result in pool.map(_one, jobs):
                results.append(result)
                bar.update()
    bar.close()
    times = [r[0] for r in results]
    positions = [r[1] for r in results]
    labels = [r[2] for r in results]
    sides = [r[3] for r in results]
    solve = [r[4] for r in results]
    if cache_dir is not None:
        npz, side_file = _paths(cache_dir, key)
        npz.parent.mkdir(parents=True, exist_ok=True)
        save_demos(npz, SCENARIO, key, settings, [environment_to_json(e) for e in envs], times,
                   positions, labels)
        write_text_atomically(side_file, json.dumps({
            "settings_hash": key, "sides": sides, "solve_s": solve,
            "wall_s": time.perf_counter() - started, "workers": workers}, indent=1))
    return HangDryDemos(list(envs), times, positions, labels, sides, solve, key)


def default_workers(requested: int | None) -> int:
    """``requested`` processes (0: all cores; None: one)."""
    if requested is None:
        return 1
    return os.cpu_count() or 1 if requested == 0 else int(requested)
