"""Demonstrations that cover the environment family: a space-filling design, then active learning.

The 24 demonstrations of thesis Table 3.2 start and end at ``y = 0, z = 1``, so several of the
k = 8 environment parameters never vary in training while the family varies them: a regression
from parameters to styles cannot learn what it never saw. This module chooses the demonstration
environments over the whole family instead.

1. **Space-filling design** (:func:`space_filling_environments`). A scrambled Sobol sequence
   (:class:`scipy.stats.qmc.Sobol`, ``d = 13``) is mapped onto the family's ranges: per point
   ``u in [0, 1)^13`` the start and goal ``(y, z, yaw)`` (``u_0..u_5``, uniform in the
   ``endpoint_*`` ranges), the box half sizes (``u_6..u_8``), its x and y centres where it fits
   (``u_9, u_10``), its floor flag (``u_11 < floor_probability``) and, floating, its z centre
   (``u_12``). A point whose start or goal collides, or that has no path, is skipped (the
   family's own rejection rule), and the sequence continues until ``n_initial`` are accepted.
2. **Active loop** (:func:`run_active`). Repeat: fit the model on the demonstrations so far;
   draw a fresh pool of ``pool_size`` environments of the family (seeded per round, never the
   validation seed); plan each with the learned plan alone
   (:meth:`planner.scenarios.aerial.scenario.AerialTransport.plan_learned`); the round's learned
   success is the share accepted with a GP variance within the gate. Add up to ``batch`` OMPL
   demonstrations at the pool's failures (in draw order) and, to fill the batch, at its highest
   GP variances; refit. Stop when the learned success reaches ``target_success`` or the set
   holds ``max_demos``.

Each demonstration is planned exactly as the Table 3.2 set (:func:`.demos.plan_demonstration`,
the ``[demonstrations]`` planner and budget), in a fresh process seeded from its index (OMPL's
RNG is seeded before first use, so a re-run plans the same paths), and labelled by its own path
(:func:`.demos.avoidance_label`). The set is cached as ``aerial-transport-active-<hash16>.npz``
+ ``.json`` (the JSON also holds the learning curve); the hash covers the geometry, bounds,
family, demonstration settings (but ``n_workers``), the ``[active]`` settings and
:data:`FORMAT_VERSION`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import multiprocessing
import time
import zipfile
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._checks import check
from pdmp._config import to_plain
from pdmp._files import write_atomically
from planner.scenarios.aerial.demos import DemoSet, _worker
from planner.scenarios.aerial.family import _acceptable
from planner.scenarios.aerial.settings import AerialSettings

__all__ = [
    "FORMAT_VERSION",
    "ActiveSettings",
    "ActiveResult",
    "space_filling_environments",
    "active_settings_hash",
    "active_cache_paths",
    "save_active",
    "load_active",
    "run_active",
    "plot_curve",
]

FORMAT_VERSION = 1
SCENARIO = "aerial-transport"
_DIMENSIONS = 13


@dataclasses.dataclass(frozen=True)
class ActiveSettings:
    """``[active]``: the space-filling design and the active loop (module docstring).

    Parameters
    ----------
    n_initial : demonstrations of the Sobol design.
    max_demos : demonstration budget of the whole set.
    batch : demonstrations added per round.
    pool_size : fresh environments planned per round to find failures.
    target_success : stop when the pool's learned success reaches this share.
    seed : Sobol scramble seed and pool seeds (``[seed, 1, round]``).
    n_workers : OMPL processes (not part of the cache key; 1 leaves the other cores free).
    """

    n_initial: int = 48
    max_demos: int = 200
    batch: int = 16
    pool_size: int = 300
    target_success: float = 0.995
    seed: int = 0
    n_workers: int = 1

    def __post_init__(self) -> None:
        check(self.n_initial >= 4, f"n_initial: must be >= 4, got {self.n_initial!r}")
        check(self.max_demos >= self.n_initial,
              f"max_demos: must be >= n_initial ({self.n_initial}), got {self.max_demos!r}")
        check(self.batch >= 1, f"batch: must be >= 1, got {self.batch!r}")
        check(self.pool_size >= 1, f"pool_size: must be >= 1, got {self.pool_size!r}")
        check(math.isfinite(self.target_success) and 0.0 < self.target_success <= 1.0,
              f"target_success: must be in (0, 1], got {self.target_success!r}")
        check(self.seed >= 0, f"seed: must be >= 0, got {self.seed!r}")
        check(self.n_workers >= 1, f"n_workers: must be >= 1, got {self.n_workers!r}")


@dataclasses.dataclass(frozen=True)
class ActiveResult:
    """The demonstration set and the learning curve.

    Attributes
    ----------
    demos : the demonstrations (:class:`.demos.DemoSet`).
    curve : one entry per round: ``demos`` (count fitted), ``learned_success`` (pool share),
        ``failures``, ``added``, ``pool_seed``, ``fit_s``, ``plan_s``.
    """

    demos: DemoSet
    curve: list[dict[str, Any]]


# ------------------------------------------------------------------------------ the design
def _environment_at(u: np.ndarray, settings: AerialSettings) -> dict:
    """The family member of one design point ``u`` (13,) in [0, 1) (module docstring)."""
    family = settings.environment_family

    def between(value: float, low: float, high: float) -> float:
        return float(low + value * (high - low))

    def endpoint(x: float, offset: int) -> list[float]:
        return [x, between(u[offset], *family.endpoint_y_m),
                between(u[offset + 1], *family.endpoint_z_m),
                between(u[offset + 2], *family.endpoint_yaw_rad)]

    regions = (family.obstacle_x_m, family.obstacle_y_m, family.obstacle_z_m)
    half = [between(u[6 + axis], family.half_size_min_m[axis],
                    min(family.half_size_max_m[axis], 0.5 * (regions[axis][1] - regions[axis][0])))
            for axis in range(3)]
    centre = [between(u[9], regions[0][0] + half[0], regions[0][1] - half[0]),
              between(u[10], regions[1][0] + half[1], regions[1][1] - half[1])]
    floor = u[11] < family.floor_probability
    centre.append(regions[2][0] + half[2] if floor
                  else between(u[12], regions[2][0] + half[2], regions[2][1] - half[2]))
    return {"start": endpoint(family.start_x_m, 0), "goal": endpoint(family.goal_x_m, 3),
            "obstacles": [{"box": {"center": centre, "half_size": half}}]}


def space_filling_environments(settings: AerialSettings, count: int, seed: int) -> list[dict]:
    """``count`` accepted environments of a scrambled Sobol design over the family.

    Parameters
    ----------
    settings : the scenario settings (family ranges, geometry, bounds).
    count : accepted environments wanted.
    seed : the scramble seed.

    Returns
    -------
    ``count`` environment dicts, named ``sobol-<index>`` (their index in the sequence).
    """
    from scipy.stats import qmc

    sampler = qmc.Sobol(_DIMENSIONS, scramble=True, seed=seed)
    envs: list[dict] = []
    index = 0
    limit = settings.environment_family.max_draws * max(count, 1)
    while len(envs) < count:
        points = sampler.random_base2(max(1, math.ceil(math.log2(max(count, 2)))))
        for u in points:
            env = _environment_at(u, settings)
            env["name"] = f"sobol-{index}"
            index += 1
            if _acceptable(env, settings):
                envs.append(env)
                if len(envs) == count:
                    break
        if index > limit:
            raise RuntimeError(f"active: only {len(envs)} of {count} design points acceptable")
    return envs


# ------------------------------------------------------------------------------ the cache
def _hashed(settings: AerialSettings, active: ActiveSettings) -> dict[str, Any]:
    demo = to_plain(settings.demonstrations)
    demo.pop("n_workers")
    plain_active = to_plain(active)
    plain_active.pop("n_workers")
    return {"format_version": FORMAT_VERSION, "geometry": to_plain(settings.geometry),
            "bounds": to_plain(settings.bounds),
            "environment_family": to_plain(settings.environment_family),
            "demonstrations": demo, "active": plain_active}


def active_settings_hash(settings: AerialSettings, active: ActiveSettings,
                         extra: dict[str, Any] | None = None) -> str:
    """SHA-256 (hex) of everything that determines the active set (module docstring); ``extra``
    (e.g. the ``[primitive]`` and ``[classes]`` tables the loop's model uses) is included."""
    plain = {**_hashed(settings, active), "model": extra or {}}
    text = json.dumps(json.loads(json.dumps(plain)), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def active_cache_paths(folder: str | Path, key: str) -> tuple[Path, Path]:
    """The ``.npz`` and ``.json`` files of an active set."""
    stem = Path(folder) / f"{SCENARIO}-active-{key[:16]}"
    return stem.with_suffix(".npz"), stem.with_suffix(".json")


#: every ``_DECIMATION``-th sample (and the last) is stored: 0.04 s between samples of a
#: minimum-jerk motion, which the fit's cubic spline interpolates to far below a micrometre
_DECIMATION = 2


def save_active(result: ActiveResult, key: str, folder: str | Path,
                settings: dict[str, Any]) -> tuple[Path, Path]:
    """Write the set and its curve: every second sample (:data:`_DECIMATION`), float32 states
    (0.1 um at these scales), so that the committed file stays small."""
    demos = result.demos
    npz_path, json_path = active_cache_paths(folder, key)
    arrays: dict[str, np.ndarray] = {"key": np.array(key)}
    for m in range(len(demos)):
        count = len(demos.times[m])
        keep = np.unique(np.append(np.arange(0, count, _DECIMATION), count - 1))
        arrays[f"times_{m}"] = np.asarray(demos.times[m], dtype=float)[keep]
        arrays[f"states_{m}"] = np.asarray(demos.states[m], dtype=np.float32)[keep]
        arrays[f"path_{m}"] = np.asarray(demos.paths[m], dtype=float)
    header = {"scenario": SCENARIO, "key": key, "settings": settings, "count": len(demos),
              "envs": demos.env, "labels": demos.labels, "info": demos.info,
              "curve": result.curve}
    write_atomically(npz_path, lambda stream: np.savez_compressed(stream, **arrays))
    write_atomically(json_path, lambda stream: stream.write(json.dumps(header, indent=1).encode()))
    return npz_path, json_path


def load_active(key: str, folder: str | Path) -> ActiveResult | None:
    """The cached active set of this key, or None (missing, unreadable, another key)."""
    npz_path, json_path = active_cache_paths(folder, key)
    if not (npz_path.exists() and json_path.exists()):
        return None
    try:
        header = json.loads(json_path.read_text())
        if header.get("key") != key:
            return None
        count = int(header["count"])
        with np.load(npz_path, allow_pickle=False) as archive:
            if str(archive["key"]) != key:
                return None
            times = [np.asarray(archive[f"times_{m}"], dtype=float) for m in range(count)]
            states = [np.asarray(archive[f"states_{m}"], dtype=float) for m in range(count)]
            paths = [np.asarray(archive[f"path_{m}"], dtype=float) for m in range(count)]
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile, json.JSONDecodeError):
        return None
    demos = DemoSet(env=header["envs"], times=times, states=states, labels=header["labels"],
                    paths=paths, info=header["info"], intended_labels=None, settings_hash=key)
    return ActiveResult(demos, list(header.get("curve", [])))


# ------------------------------------------------------------------------------ the loop
def _plan_all(envs: Sequence[dict], settings: AerialSettings, first_index: int, workers: int,
              progress: Any) -> list[dict[str, Any] | None]:
    """OMPL demonstrations of ``envs`` (None where the planner failed), one process each."""
    base_seed = 1000 * settings.demonstrations.seed + 1
    results: list[dict[str, Any] | None] = [None] * len(envs)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context,
                             max_tasks_per_child=1) as pool:
        futures = [pool.submit(_worker, env, settings, base_seed + first_index + i)
                   for i, env in enumerate(envs)]
        for i, future in enumerate(futures):
            try:
                results[i] = future.result()
            except RuntimeError:
                results[i] = None  # no valid path within the attempts: not a demonstration
            progress.update(1)
    return results


def _append(demos: DemoSet, envs: Sequence[dict], planned: Sequence[dict[str, Any] | None],
            label_of: Callable[[np.ndarray, dict], str]) -> DemoSet:
    keep = [(env, plan) for env, plan in zip(envs, planned, strict=True) if plan is not None]
    return DemoSet(
        env=demos.env + [env for env, _ in keep],
        times=demos.times + [plan["times"] for _, plan in keep],
        states=demos.states + [plan["states"] for _, plan in keep],
        labels=demos.labels + [label_of(plan["states"], env) for env, plan in keep],
        paths=demos.paths + [plan["path"] for _, plan in keep],
        info=demos.info + [plan["info"] for _, plan in keep],
        intended_labels=None,
        settings_hash=demos.settings_hash,
    )


def run_active(
    scenario: Any,
    active: ActiveSettings,
    key: str,
    progress: bool = True,
    n_workers: int | None = None,
) -> ActiveResult:
    """Build the demonstration set of the module docstring (minutes of OMPL).

    Parameters
    ----------
    scenario : the :class:`planner.scenarios.aerial.scenario.AerialTransport` whose family,
        settings and learned plan are used.
    active : the loop's settings.
    key : the set's cache key (stored as its ``settings_hash``).
    progress : tqdm bar of the demonstrations planned, with the current learned success.
    n_workers : OMPL processes (default ``active.n_workers``).

    Returns
    -------
    :class:`ActiveResult`.
    """
    from tqdm import tqdm

    settings: AerialSettings = scenario.settings
    workers = active.n_workers if n_workers is None else max(1, int(n_workers))
    threshold = settings.demonstrations.yaw_threshold_rad

    def label_of(states: np.ndarray, env: dict) -> str:
        from planner.scenarios.aerial.demos import avoidance_label

        return avoidance_label(states, env, threshold)

    bar = tqdm(total=active.max_demos, desc="aerial active demos", disable=not progress,
               unit="demo")
    demos = DemoSet([], [], [], [], [], [], None, key)
    design = space_filling_environments(settings, active.n_initial, active.seed)
    demos = _append(demos, design, _plan_all(design, settings, 0, workers, bar), label_of)
    planned_count = len(design)
    curve: list[dict[str, Any]] = []
    round_index = 0
    while True:
        started = time.perf_counter()
        primitive = scenario.learn_planner(scenario.as_base_demos(demos))
        fit_s = time.perf_counter() - started
        pool_seed = [active.seed, 1, round_index]
        pool = scenario.sample_environments(active.pool_size, np.random.default_rng(pool_seed))
        started = time.perf_counter()
        outcomes = [scenario.plan_learned(primitive, env) for env in pool]
        plan_s = time.perf_counter() - started
        gate = scenario.max_gp_variance
        good = [bool(o.accepted and not o.gp_variance > gate) for o in outcomes]
        success = float(np.mean(good))
        entry = {"round": round_index, "demos": len(demos), "learned_success": success,
                 "failures": int(len(good) - sum(good)), "pool_seed": pool_seed,
                 "fit_s": fit_s, "plan_s": plan_s, "added": 0}
        curve.append(entry)
        bar.set_postfix(learned=f"{success:.3f}", demos=len(demos))
        room = active.max_demos - len(demos)
        if success >= active.target_success or room <= 0:
            break
        failures = [i for i, ok in enumerate(good) if not ok]
        variances = np.array([o.gp_variance if np.isfinite(o.gp_variance) else 1.0
                              for o in outcomes])
        rest = [int(i) for i in np.argsort(-variances, kind="stable") if good[int(i)]]
        chosen = (failures + rest)[:min(active.batch, room)]
        picked = [dict(pool[i], name=f"active-{round_index}-{i}") for i in chosen]
        added = _append(demos, picked, _plan_all(picked, settings, planned_count, workers, bar),
                        label_of)
        planned_count += len(picked)
        entry["added"] = len(added) - len(demos)
        demos = added
        round_index += 1
    bar.close()
    return ActiveResult(demos, curve)


def plot_curve(curve: Sequence[dict[str, Any]], path: str | Path,
               baseline: dict[str, float] | None = None) -> Path:
    """PNG of the learning curve: learned-plan success (pool share) against demonstrations.

    ``baseline`` (``{"demos": M, "learned_success": s}``, e.g. the Table 3.2 set) is drawn as a
    single marker for comparison.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(figsize=(6, 4))
    axes.plot([c["demos"] for c in curve], [100 * c["learned_success"] for c in curve], "o-",
              label="space-filling + active")
    if baseline is not None:
        axes.plot([baseline["demos"]], [100 * baseline["learned_success"]], "s",
                  label="Table 3.2 set")
    axes.set_xlabel("demonstrations")
    axes.set_ylabel("learned-plan success on a fresh pool [%]")
    axes.grid(alpha=0.3)
    axes.legend(loc="lower right")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path
