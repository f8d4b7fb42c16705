"""Where the aerial scenario's demonstrations come from, and the caches they are kept in.

:class:`DemonstrationSources` is the demonstration side of
:class:`planner.scenarios.aerial.scenario.AerialTransport`: the 24 designed OMPL demonstrations
(:mod:`.demos`) or, with ``[active]``, the active-learning set (:mod:`.active`), each looked up
in the package's committed ``data/`` first, then in the cache directory, and planned (and
written to the cache directory) when neither holds them; ``pdmp demos`` reports on them.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._config import to_plain
from planner.scenarios.aerial.active import (
    ActiveResult,
    active_cache_paths,
    active_settings_hash,
    load_active,
    run_active,
    save_active,
)
from planner.scenarios.aerial.config import STATE_NAMES, AerialConfig
from planner.scenarios.aerial.demos import DemoSet as AerialDemoSet
from planner.scenarios.aerial.demos import (
    cache_paths,
    committed_cache_dir,
    generate_demonstrations,
    load_demonstrations,
    save_demonstrations,
    split_label,
)
from planner.scenarios.aerial.settings import AerialSettings
from planner.scenarios.aerial.sides import Pillar, side_label, side_pillars
from planner.scenarios.base import DemoSet

__all__ = ["DemonstrationSources"]


class DemonstrationSources:
    """The demonstration methods of the aerial scenario (a base class of
    :class:`planner.scenarios.aerial.scenario.AerialTransport`, which sets the attributes)."""

    config: AerialConfig
    config_path: Path
    settings: AerialSettings

    # --------------------------------------------------------------- demonstrations
    def _cached_demonstrations(self) -> AerialDemoSet | None:
        if self.config.active is not None:
            loaded = self.load_active_set(None)
            return None if loaded is None else loaded.demos
        return load_demonstrations(self.settings, committed_cache_dir())

    def active_key(self) -> str:
        """Cache key of the ``[active]`` demonstration set (:func:`.active.active_settings_hash`).

        The model settings the loop planned with (``[primitive]``, ``[classes]``) are recorded in
        the set's JSON but not keyed: tuning the online decision must not discard an hour of
        OMPL demonstrations.
        """
        if self.config.active is None:
            raise ValueError(f"{self.config_path}: no [active] section")
        return active_settings_hash(self.settings, self.config.active)

    def load_active_set(self, cache_dir: Path | None) -> ActiveResult | None:
        """The active set from the package's ``data/``, else ``cache_dir``; None if neither."""
        if getattr(self, "_active_result", None) is not None:
            return self._active_result
        key = self.active_key()
        for folder in (committed_cache_dir(), cache_dir):
            if folder is not None:
                loaded = load_active(key, folder)
                if loaded is not None:
                    self._active_result: ActiveResult | None = loaded
                    return loaded
        return None

    def active_set(self, cache_dir: Path | None, progress: bool = True,
                   n_workers: int | None = None, force: bool = False) -> tuple[ActiveResult, str]:
        """The ``[active]`` set and where it came from (``committed``, ``cache``, ``planned``);
        planned (minutes of OMPL, :func:`.active.run_active`) and written to ``cache_dir``
        when no cache holds it or with ``force``."""
        key = self.active_key()
        if not force:
            if load_active(key, committed_cache_dir()) is not None:
                return self.load_active_set(None), "committed"  # type: ignore[return-value]
            loaded = self.load_active_set(cache_dir)
            if loaded is not None:
                return loaded, "cache"
        result = run_active(self, self.config.active, key, progress, n_workers)
        if cache_dir is not None:
            save_active(result, key, cache_dir, {
                "hashed": json.loads(json.dumps(to_plain(self.settings))),
                "active": to_plain(self.config.active),
                "model": {"primitive": to_plain(self.config.primitive),
                          "classes": to_plain(self.config.classes)}})
        self._active_result = result
        return result, "planned"

    @staticmethod
    def as_base_demos(demos: AerialDemoSet) -> DemoSet:
        """The generic :class:`planner.scenarios.base.DemoSet` of an aerial set."""
        return DemoSet(list(demos.env), list(demos.times), list(demos.states), list(demos.labels))

    def demonstration_set(
        self,
        cache_dir: Path | None,
        progress: bool = True,
        generate: bool = True,
        n_workers: int | None = None,
    ) -> AerialDemoSet:
        """The 24 OMPL demonstrations with their paths and planner statistics.

        Looked up in the package's committed set, then in ``cache_dir``; planned in parallel (and
        written to ``cache_dir``) when neither holds them and ``generate`` is set.
        """
        if self.config.active is not None:
            loaded = self.load_active_set(cache_dir)
            if loaded is None:
                if not generate:
                    raise RuntimeError("aerial-transport: no cached active demonstration set "
                                       "for these settings; run `pdmp demos aerial-transport "
                                       "--active`")
                loaded, _ = self.active_set(cache_dir, progress, n_workers)
            return loaded.demos
        demos = self._cached_demonstrations()
        if demos is None and cache_dir is not None:
            demos = load_demonstrations(self.settings, cache_dir)
        if demos is None:
            if not generate:
                raise RuntimeError("aerial-transport: no cached demonstrations for these "
                                   "settings; run `pdmp demos aerial-transport`")
            demos = generate_demonstrations(self.settings, cache_dir, n_workers, progress)
        return demos

    def generate_demonstrations(
        self,
        cache_dir: Path,
        n_workers: int | None = None,
        force: bool = False,
        progress: bool = True,
    ) -> dict[str, Any]:
        """``pdmp demos``: plan the 24 demonstrations with OMPL in parallel and cache them.

        Parameters
        ----------
        cache_dir : where the set is written (``aerial-transport-demos-<hash>.npz/.json``).
        n_workers : processes (None: ``[demonstrations] n_workers``; 0 = all cores).
        force : plan even if the committed set or ``cache_dir`` already holds these settings.

        Returns
        -------
        A report: count, labels per case, whether it came from a cache, the files, planner
        statistics.
        """
        demos = None if force else self._cached_demonstrations()
        source = "committed" if demos is not None else None
        if demos is None and not force:
            demos = load_demonstrations(self.settings, cache_dir)
            source = "cache" if demos is not None else None
        if demos is None:
            demos = generate_demonstrations(self.settings, None, n_workers, progress)
            save_demonstrations(demos, self.settings, cache_dir)
            source = "planned"
        folder = committed_cache_dir() if source == "committed" else cache_dir
        npz_path, json_path = cache_paths(folder, demos.settings_hash)
        lengths = [info["length_m"] for info in demos.info]
        return {
            "demos": len(demos),
            "source": source,
            "files": [str(npz_path), str(json_path)],
            "settings_hash": demos.settings_hash,
            "labels": dict(sorted(Counter(demos.labels).items())),
            "labels_as_designed": demos.labels == demos.intended_labels,
            "planner": self.config.demonstrations.planner,
            "budget_s": self.config.demonstrations.budget_s,
            "solve_time_s_total": float(sum(info["solve_time_s"] for info in demos.info)),
            "path_length_m": {"min": float(min(lengths)), "max": float(max(lengths))},
        }

    def active_report(self, cache_dir: Path, n_workers: int | None = None, force: bool = False,
                      progress: bool = True) -> dict[str, Any]:
        """``pdmp demos --active``: the ``[active]`` set (planned if no cache holds it) and its
        learning curve, written as ``aerial-transport-active-<hash16>-curve.json`` and ``.png``
        into ``cache_dir``.

        Raises
        ------
        ValueError when the config has no ``[active]`` section.
        """
        from planner.scenarios.aerial.active import plot_curve

        if self.config.active is None:
            raise ValueError(f"{self.config_path}: no [active] section (use "
                             "configs/aerial-transport-active.toml)")
        result, source = self.active_set(cache_dir, progress, n_workers, force)
        key = self.active_key()
        cache_dir.mkdir(parents=True, exist_ok=True)
        curve_json = cache_dir / f"aerial-transport-active-{key[:16]}-curve.json"
        curve_json.write_text(json.dumps({"key": key, "curve": result.curve}, indent=1))
        curve_png = plot_curve(result.curve, curve_json.with_suffix(".png"))
        folder = committed_cache_dir() if source == "committed" else cache_dir
        labels = [self.class_of(label, states)
                  for label, states in zip(result.demos.labels, result.demos.states, strict=True)]
        return {
            "demos": len(result.demos),
            "source": source,
            "files": [str(path) for path in active_cache_paths(folder, key)],
            "settings_hash": key,
            "classes": dict(sorted(Counter(labels).items())),
            "labels": dict(sorted(Counter(result.demos.labels).items())),
            "curve": result.curve,
            "curve_files": [str(curve_json), str(curve_png)],
            "final_learned_success": result.curve[-1]["learned_success"] if result.curve
            else None,
            "solve_time_s_total": float(sum(info["solve_time_s"] for info in result.demos.info)),
        }

    def demonstrations(self, cache_dir: Path | None, progress: bool = True) -> DemoSet:
        demos = self.demonstration_set(cache_dir, progress)
        return DemoSet(list(demos.env), list(demos.times), list(demos.states), list(demos.labels))

    def class_of(self, label: str, positions: np.ndarray | None = None,
                 pillars: Sequence[Pillar] | None = None) -> str:
        """The homotopy class of a demonstration: its label's direction or case (``[classes]
        by``); with ``[classes] split_by_unsafe_side`` also the side its path ``positions``
        passes each pillar (:func:`.sides.side_label`), the pillars of ``pillars`` (default
        those of the config's ``[safety] unsafe_sets``, :meth:`side_pillars`).

        Raises
        ------
        ValueError
            If the label is not an avoidance label, or the split is on and ``positions`` is
            missing.
        """
        direction, _ = split_label(label)
        name = direction if self.config.classes.by == "direction" else label
        if not self.config.classes.split_by_unsafe_side:
            return name
        if positions is None:
            raise ValueError(f"{self.config_path}: classes.split_by_unsafe_side: the class of "
                             f"{label!r} needs the demonstration's path")
        return side_label(name, positions, self.side_pillars() if pillars is None else pillars)

    def side_pillars(self) -> list[Pillar]:
        """The pillars the classes are split by (:func:`.sides.side_pillars` of the ``[safety]``
        sets); none without ``[classes] split_by_unsafe_side``."""
        if not self.config.classes.split_by_unsafe_side or self.config.safety is None:
            return []
        return side_pillars(self.config.safety.sets(STATE_NAMES))
