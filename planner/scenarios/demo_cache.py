"""Demonstration sets cached on disk with the settings that made them.

A cache file is an ``.npz`` holding the demonstrations and a JSON header with the scenario name, the
hash of the generator settings and the settings themselves; a file made with other settings is not
reused. Writes are atomic (temporary file, then rename).

Everything written at run time goes under the cache directory (:func:`default_cache_dir`), never
into the source package: its ``data/`` folders hold shipped, read-only sets, and every cache
writer passes its target through :func:`writable_cache_path`, which refuses the package.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._files import save_npz_atomically

__all__ = ["PACKAGE_DIR", "default_cache_dir", "writable_cache_path", "save_demos",
           "load_demos"]

#: The source package (``planner/``): shipped data only, no run-time cache.
PACKAGE_DIR = Path(__file__).resolve().parents[1]


def default_cache_dir() -> Path:
    """``$PDMP_CACHE_DIR``, else ``$XDG_CACHE_HOME/pdmp-stack``, else ``~/.cache/pdmp-stack``."""
    if os.environ.get("PDMP_CACHE_DIR"):
        return Path(os.environ["PDMP_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pdmp-stack"


def writable_cache_path(path: str | Path) -> Path:
    """``path`` as a place to write a cache entry; ``ValueError`` when it lies in the package.

    To ship a set (read-only, like ``planner/scenarios/aerial/data``), write it to the cache
    directory and copy it into the package's ``data/`` by hand.
    """
    path = Path(path)
    if path.resolve().is_relative_to(PACKAGE_DIR):
        raise ValueError(f"{path}: run-time caches go under the cache directory "
                         f"(default_cache_dir(): $PDMP_CACHE_DIR, else ~/.cache/pdmp-stack), "
                         f"never into the package ({PACKAGE_DIR}: shipped, read-only data)")
    return path


def save_demos(
    path: Path,
    scenario: str,
    settings_hash: str,
    settings: Any,
    envs: list[dict[str, Any]],
    times: list[np.ndarray],
    positions: list[np.ndarray],
    labels: list[str],
) -> Path:
    """Write a demonstration set; ``envs`` are the environments' JSON objects."""
    arrays = demo_arrays(scenario, settings_hash, settings, envs, times, positions, labels)
    return save_npz_atomically(writable_cache_path(path), arrays, compressed=True)


def demo_arrays(
    scenario: str,
    settings_hash: str,
    settings: Any,
    envs: list[dict[str, Any]],
    times: list[np.ndarray],
    positions: list[np.ndarray],
    labels: list[str],
) -> dict[str, np.ndarray]:
    """The arrays of a demonstration file (see :func:`save_demos`)."""
    header = {
        "scenario": scenario,
        "settings_hash": settings_hash,
        "settings": settings,
        "envs": envs,
        "labels": labels,
        "count": len(positions),
    }
    arrays = {"header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    for m, (t, q) in enumerate(zip(times, positions, strict=True)):
        arrays[f"times_{m}"] = np.asarray(t, dtype=float)
        arrays[f"positions_{m}"] = np.asarray(q, dtype=float)
    return arrays


def load_demos(path: Path, scenario: str, settings_hash: str) -> dict[str, Any] | None:
    """The cached set as a dict (``envs``, ``times``, ``positions``, ``labels``), or None when the
    file is missing, unreadable or was made with other settings."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as archive:
            header = json.loads(archive["header"].tobytes().decode())
            if header.get("scenario") != scenario or header.get("settings_hash") != settings_hash:
                return None
            count = int(header["count"])
            times = [archive[f"times_{m}"] for m in range(count)]
            positions = [archive[f"positions_{m}"] for m in range(count)]
    except (zipfile.BadZipFile, OSError, ValueError, KeyError, json.JSONDecodeError):
        return None
    return {"envs": header["envs"], "times": times, "positions": positions,
            "labels": header.get("labels", [])}
